"""mps/_jit_cache.py: the compiled cache is dropped when any source of the package changes,
kept while none does (Numba itself sees only a function's own file)."""

import hashlib
import os

from mps import _jit_cache as J


def _tree(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    return pkg


def _cached(pkg):
    for d in (pkg / "__pycache__", pkg / "sub" / "__pycache__"):
        (d / "f-1.py311.nbi").write_bytes(b"i")
        (d / "f-1.py311.1.nbc").write_bytes(b"c")
    (pkg / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"p")


def test_cache_dropped_when_any_source_changes_and_kept_otherwise(tmp_path):
    pkg = _tree(tmp_path)
    _cached(pkg)
    assert J.ensure_fresh_cache(pkg, "") == 4          # no stamp yet: whatever is cached goes
    assert (pkg / "__pycache__" / J.STAMP_NAME).read_text().strip() == J.sources_digest(pkg)
    assert (pkg / "__pycache__" / "a.cpython-311.pyc").exists()   # Python's own cache stays
    _cached(pkg)
    assert J.ensure_fresh_cache(pkg, "") == 0          # nothing changed: the cache stays
    assert len(list(pkg.rglob("*.nb[ic]"))) == 4
    (pkg / "sub" / "b.py").write_text("y = 3\n")      # a change in another module
    assert J.ensure_fresh_cache(pkg, "") == 4
    assert not list(pkg.rglob("*.nb[ic]"))
    (pkg / "sub" / "c.py").write_text("")              # a new file is a change too
    _cached(pkg)
    assert J.ensure_fresh_cache(pkg, "") == 4


def test_numba_cache_dir_is_cleaned_too(tmp_path):
    pkg = _tree(tmp_path)
    user = tmp_path / "numba_cache"
    path = os.path.abspath(pkg / "sub")
    d = user / f"sub_{hashlib.sha1(path.encode()).hexdigest()}"   # Numba's name for it
    d.mkdir(parents=True)
    (d / "g-3.py311.nbi").write_bytes(b"i")
    other = user / "elsewhere_0123"
    other.mkdir()
    (other / "h-1.py311.nbi").write_bytes(b"i")
    assert J.ensure_fresh_cache(pkg, str(user)) == 1
    assert not (d / "g-3.py311.nbi").exists() and (other / "h-1.py311.nbi").exists()


def test_package_stamp_matches_its_sources():
    import mps
    root = os.path.dirname(mps.__file__)
    assert J.ensure_fresh_cache() in (0, -1)            # checked at import: now current
    stamp = os.path.join(root, "__pycache__", J.STAMP_NAME)
    if os.path.exists(stamp):
        assert open(stamp).read().strip() == J.sources_digest(root)
