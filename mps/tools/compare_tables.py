"""Are two runs of the study the same? Every variable of every netCDF table compared.

    python -m mps.tools.compare_tables BEFORE_DIR AFTER_DIR [--runs]
    python -m mps.tools.compare_tables --digest TABLES_DIR > digests.json

Data are compared exactly (values, dtype, dims, coordinates); attributes are
not (metadata and provenance may change), nor the wall-clock variables (they
time the machine, not the study). --runs also compares every run file below
runs/. The digest (sha256 of each variable's data) is what
tests/data/quick_tables.json keeps of the quick study.
"""

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from mps.tools import existing_dir

TIMING = ("wall_time_s", "particle_steps_per_s")


def timing(name):
    return any(t in name for t in TIMING)


def _load(path):
    with xr.open_dataset(path) as ds:
        return ds.load()


def digest(var):
    """sha256 of a variable's dims, dtype and values (strings as UTF-8)."""
    h = hashlib.sha256(json.dumps([list(var.dims), str(var.dtype)]).encode())
    vals = var.values
    if vals.dtype.kind in "OUS":
        h.update("\x1f".join(str(v) for v in vals.ravel()).encode())
    else:
        h.update(np.ascontiguousarray(vals).tobytes())
    return h.hexdigest()


def digests(tables_dir):
    """{table: {variable: sha256}} of every .nc under tables_dir (timing variables left out)."""
    out = {}
    for nc in sorted(Path(tables_dir).glob("*.nc")):
        ds = _load(nc)
        out[nc.stem] = {n: digest(v) for n, v in sorted(ds.variables.items()) if not timing(n)}
    return out


def compare(a_dir, b_dir, pattern="*.nc"):
    """Differences between the netCDF files of two directories: a list of strings (empty: identical)."""
    a_dir, b_dir = Path(a_dir), Path(b_dir)
    a = {p.relative_to(a_dir) for p in a_dir.rglob(pattern)}
    b = {p.relative_to(b_dir) for p in b_dir.rglob(pattern)}
    diffs = [f"only in {a_dir}: {p}" for p in sorted(a - b)]
    diffs += [f"only in {b_dir}: {p}" for p in sorted(b - a)]
    for rel in sorted(a & b):
        da, db = _load(a_dir / rel), _load(b_dir / rel)
        names_a = {n for n in da.variables if not timing(n)}
        names_b = {n for n in db.variables if not timing(n)}
        if names_a != names_b:
            diffs.append(f"{rel}: variables differ: {sorted(names_a ^ names_b)}")
        for n in sorted(names_a & names_b):
            va, vb = da[n].variable, db[n].variable
            if va.dims != vb.dims or va.dtype != vb.dtype or not va.equals(vb, equiv=_same):
                diffs.append(f"{rel}: {n} differs")
    return diffs


def _same(x, y):
    x, y = np.asarray(x), np.asarray(y)
    if x.dtype.kind in "fc":
        return x.shape == y.shape and bool(np.all((x == y) | (np.isnan(x) & np.isnan(y))))
    return x.shape == y.shape and bool(np.all(x == y))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", help="BEFORE AFTER (results dirs), or TABLES_DIR with --digest")
    ap.add_argument("--runs", action="store_true", help="also every run file below runs/")
    ap.add_argument("--digest", action="store_true", help="print the digests of TABLES_DIR as JSON")
    a = ap.parse_args(argv)
    if a.digest:
        if len(a.dirs) != 1:
            ap.error("--digest takes one TABLES_DIR")
        tables = existing_dir(ap, a.dirs[0], "TABLES_DIR", "*.nc")
        print(json.dumps(digests(tables), indent=1, sort_keys=True))
        return 0
    if len(a.dirs) != 2:
        ap.error("give two results directories, BEFORE AFTER")
    before, after = (existing_dir(ap, Path(d) / "tables", "results tables directory", "*.nc")
                     .parent for d in a.dirs)
    diffs = compare(before / "tables", after / "tables")
    n_runs = 0
    if a.runs:
        diffs += compare(before / "runs", after / "runs")
        n_runs = len(list((before / "runs").rglob("*.nc")))
    n_tables = len(list((before / "tables").glob("*.nc")))
    runs = f", {n_runs} run files" if a.runs else ""
    print("\n".join(diffs) if diffs else f"identical: {n_tables} tables{runs} (data; timing aside)")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
