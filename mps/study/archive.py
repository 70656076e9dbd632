"""The tables on disk: netCDF (the archive) and plain CSV copies.

Each CSV is one table: line 1 is the header, one row per record, nothing else;
its units, long names and provenance sit beside it in `<name>.csv.json`, which
also names the netCDF file it was made from. Every file is written atomically.

    python -m mps.tools.rewrite_csvs results/tables     # rewrite the CSVs from the .nc files
"""

import json
from pathlib import Path

import pandas as pd
import xarray as xr

from ..provenance import write_netcdf, write_text

# The dims of each table's main CSV (<stem>.csv); variables on other dims go to
# <stem>_<their other dims>.csv. Tables not listed: the dims of the most variables.
TABLE_DIMS = {
    "mode_fits": ("mode",),
    "shapes": ("l0_mm", "particle"),
    "flow_stats": ("case",),
    "drift": ("l0_mm", "time"),
    "speed_error": ("droplet",),
    "dims_compare": ("dim", "l0_mm"),
}
_PROVENANCE = ("title", "mps_version", "git_commit", "created_utc", "history")


def csv_paths(nc_path, ds, main_dims=None):
    """{CSV path: [variable names]} of the CSV copies of `ds`: `<stem>.csv` holds every
    variable whose dims lie within the main dims (`main_dims`, else TABLE_DIMS of the
    stem, else the dims of the most variables, ties to the fewest dims), broadcast;
    any other group of dims gets `<stem>_<its dims not in main>.csv`."""
    nc_path = Path(nc_path)
    groups = {}
    for name, var in ds.data_vars.items():
        groups.setdefault(tuple(var.dims), []).append(name)
    if main_dims is None:
        main_dims = TABLE_DIMS.get(nc_path.stem)
    if main_dims is not None:
        main = tuple(main_dims)
    else:
        main = max(groups, key=lambda d: (len(groups[d]), -len(d))) if groups else ()
    out = {nc_path.with_suffix(".csv"): []}
    for dims, names in groups.items():
        if set(dims) <= set(main):
            out[nc_path.with_suffix(".csv")] += names
        else:
            extra = "_".join(d for d in dims if d not in main)
            out.setdefault(nc_path.with_name(f"{nc_path.stem}_{extra}.csv"), []).extend(names)
    return out


def _frame(ds, names):
    sub = ds[names]
    if any(sub[n].ndim for n in names):
        df = sub.to_dataframe()
        df = df[[c for c in df.columns if c in names or c in sub.coords]]
        # a row that holds no value is the netCDF's padding (a case of fewer seeds than the
        # others, on a (case, seed) grid): not a row of the table
        full = max(sub[n].ndim for n in names)       # a case's own values repeat on every row
        data = df[[c for c in df.columns if c in names and sub[c].ndim == full]]
        empty = (data.isna() | data.astype(object).eq("")).all(axis=1)
        return df[~empty.to_numpy()].reset_index()
    return pd.DataFrame([{n: sub[n].values.item() for n in names}])


def sidecar(ds, nc_path, columns):
    """The CSV's metadata: the netCDF it copies, units and long name per column, provenance."""
    cols = {}
    for c in columns:
        attrs = ds[c].attrs if c in ds.variables else {}
        cols[c] = {k: attrs[k] for k in ("units", "long_name", "standard_name") if k in attrs}
    meta = {"source": Path(nc_path).name, "columns": cols}
    meta.update({k: ds.attrs[k] for k in _PROVENANCE if k in ds.attrs})
    return json.dumps(meta, indent=1, default=str) + "\n"


def write_csvs(ds, nc_path, main_dims=None):
    """The plain CSV copies of `ds` (see csv_paths) and their .csv.json sidecars; returns the CSV paths."""
    written = []
    for path, names in csv_paths(nc_path, ds, main_dims).items():
        df = _frame(ds, names)
        write_text(df.to_csv(index=False), path)
        write_text(sidecar(ds, nc_path, list(df.columns)), path.with_name(path.name + ".json"))
        written.append(path)
    return written


def write_table(ds, nc_path, main_dims=None, declared_csvs=None):
    """netCDF (atomic) and its CSV copies. Returns the CSV paths.

    declared_csvs: the CSV paths a rule declares; a different set written is an error
    (a rule's outputs and the table's dims must agree)."""
    write_netcdf(ds, nc_path)
    written = write_csvs(ds, nc_path, main_dims)
    if declared_csvs is not None and {str(p) for p in written} != {str(p) for p in declared_csvs}:
        raise RuntimeError(f"table {nc_path}: CSVs {sorted(map(str, written))} != declared "
                           f"{sorted(map(str, declared_csvs))}")
    return written


def rewrite_csvs(tables_dir):
    """Rewrite the CSV copies of every .nc under `tables_dir` (the .nc files are only read)."""
    out = []
    for nc in sorted(Path(tables_dir).glob("*.nc")):
        with xr.open_dataset(nc) as ds:
            ds = ds.load()
        out += write_csvs(ds, nc)
    return out

