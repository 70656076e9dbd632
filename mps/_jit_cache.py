"""Numba's on-disk cache made safe across edits and upgrades of this package.

Numba keys a cached function on its *own* source file only: a compiled function is not
compiled again when a function it calls in another module changes (the Numba docs'
"Cache invalidation"; seen here: `git pull` of a solver change to mps/timestep.py left
the flow's cached step loop in mps/scenes/flow_compiled.py running the old step). So the
package keeps one stamp, the sha256 of all its .py sources, and when the sources differ
from the stamp every cached compiled file of the package (*.nbi, *.nbc) is removed before
any is loaded, then the stamp is written (atomically). Checked at `import mps` (a few ms:
the sources are ~0.7 MB); nothing to do when they match. Covers the in-tree caches
(`mps/**/__pycache__`) and, when NUMBA_CACHE_DIR is set, the package's directories there
(named as Numba names them: the directory's name, "_", the sha1 of its absolute path). A
read-only tree is left as it is (nothing can be written there either).
"""

import hashlib
import os
from pathlib import Path

STAMP_NAME = "mps_sources.sha256"


def sources_digest(package_dir):
    """sha256 over the package's .py files (relative path and bytes, in sorted order)."""
    root = Path(package_dir)
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        h.update(str(f.relative_to(root)).encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def _cache_dirs(package_dir, numba_cache_dir):
    root = Path(package_dir)
    dirs = [d for d in root.rglob("__pycache__") if d.is_dir()]
    if numba_cache_dir:
        for sub in [root] + [d for d in root.rglob("*") if d.is_dir() and d.name != "__pycache__"]:
            path = os.path.abspath(sub)
            hashed = hashlib.sha1(path.encode()).hexdigest()
            d = Path(numba_cache_dir) / f"{os.path.basename(path)}_{hashed}"
            if d.is_dir():
                dirs.append(d)
    return dirs


def ensure_fresh_cache(package_dir=None, numba_cache_dir=None):
    """Remove the package's cached compiled functions if its sources changed since they
    were cached. Returns the number of files removed (0 when the stamp matched), or -1
    when the stamp could not be written (read-only tree)."""
    root = Path(package_dir or Path(__file__).parent)
    if numba_cache_dir is None:
        numba_cache_dir = os.environ.get("NUMBA_CACHE_DIR", "")
    stamp = root / "__pycache__" / STAMP_NAME
    digest = sources_digest(root)
    try:
        if stamp.read_text().strip() == digest:
            return 0
    except OSError:
        pass
    removed = 0
    for d in _cache_dirs(root, numba_cache_dir):
        for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
            try:
                f.unlink()
                removed += 1
            except FileNotFoundError:
                pass
            except OSError:
                return -1
    try:
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{STAMP_NAME}.{os.getpid()}.tmp")
        tmp.write_text(digest + "\n")
        os.replace(tmp, stamp)
    except OSError:
        return -1
    return removed
