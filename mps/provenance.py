"""Provenance attributes for every output file, and atomic writes."""

import datetime
import os
import platform
import subprocess
import tempfile
from pathlib import Path

from ._version import __version__


def git_commit():
    """The commit of the source tree this package runs from, or 'unknown'."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        if out.returncode == 0:
            commit = out.stdout.strip()
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                   cwd=here, capture_output=True, text=True, timeout=5)
            return commit + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return os.environ.get("MPS_GIT_COMMIT", "unknown")


def provenance_attrs():
    import numba
    import numpy
    return {
        "mps_version": __version__,
        "git_commit": git_commit(),
        "created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "python_version": platform.python_version(),
        "numpy_version": numpy.__version__,
        "numba_version": numba.__version__,
        "host": platform.node(),
    }


def check_writable(path, kind="file"):
    """Raise ParameterError (naming what is wrong) when a `kind` ("file" or "directory")
    cannot be made at path: a file where a directory is, or a parent that is a file or not
    writable. Called before a run, so that its result is not lost at the write."""
    from .errors import ParameterError
    if str(path) == "":
        raise ParameterError(f"the output {kind}'s name is empty")
    p = Path(path)
    if kind == "file" and p.is_dir():
        raise ParameterError(f"output {path} is a directory: give a file name")
    if kind == "file" and (p.exists() or p.is_symlink()) and not p.is_file():
        # the write renames a finished temporary file over the path: it would replace a
        # device, a FIFO or a socket (/dev/null, /dev/stdout) with a regular file
        raise ParameterError(f"output {path} exists and is not a regular file (a device, FIFO or "
                             "socket): give a file name")
    if kind == "directory" and p.exists() and not p.is_dir():
        raise ParameterError(f"output directory {path} is an existing file")
    # the nearest existing directory must take a file: probed by making one (os.access says
    # yes to root everywhere, also on /sys and /proc, where the write then failed)
    places = ([p] if kind == "directory" and p.is_dir() else []) + list(p.absolute().parents)
    for parent in places:
        if parent.exists():
            if not parent.is_dir():
                raise ParameterError(f"output {path}: {parent} is a file, not a directory")
            try:
                fd, probe = tempfile.mkstemp(prefix=".mps-write-probe.", dir=parent)
            except OSError as e:
                raise ParameterError(f"output {path}: {parent} is not writable "
                                     f"({type(e).__name__}: {e.strerror or e})") from None
            os.close(fd)
            os.unlink(probe)
            return


def atomic_path(path):
    """A temporary path beside `path`; rename it over `path` when complete. Refuses a path
    that exists and is not a regular file: the rename would replace a device or a FIFO."""
    path = Path(path)
    if (path.exists() or path.is_symlink()) and not path.is_file():
        raise OSError(f"{path} exists and is not a regular file (a device, FIFO, socket or "
                      "directory): not replaced")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)   # mkstemp makes the file private (0600); give it the usual mode
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return Path(tmp)


def write_netcdf(ds, path):
    """Write an xarray Dataset atomically (temp file, then rename)."""
    from .errors import OutputError
    path = Path(path)
    tmp = None
    try:
        tmp = atomic_path(path)
        ds.to_netcdf(tmp, engine="netcdf4")
        os.replace(tmp, path)
    except (OSError, RuntimeError) as e:
        # netCDF4 reports a full disk as RuntimeError("NetCDF: HDF error")
        raise OutputError(f"could not write {path} ({type(e).__name__}: {e}; a full disk or a "
                          "file system that is not writable?): nothing of it was left") from e
    finally:
        if tmp is not None and tmp.exists():
            tmp.unlink()
    return path


def write_text(text, path):
    from .errors import OutputError
    path = Path(path)
    tmp = None
    try:
        tmp = atomic_path(path)
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as e:
        raise OutputError(f"could not write {path} ({type(e).__name__}: {e}): nothing of it was "
                          "left") from e
    finally:
        if tmp is not None and tmp.exists():
            tmp.unlink()
    return path
