"""Print the flow-against-the-reference tables as Markdown (the README's figures).

    python -m mps.tools.flow_reference_report results/tables
"""

import argparse
import sys

import numpy as np
import xarray as xr

from mps.tools import existing_dir


def _open(path):
    with xr.open_dataset(path) as ds:
        return ds.load()


def _row(cells):
    return "| " + " | ".join(cells) + " |"


def line_rows(ds, with_inlet=False):
    head = (["inlet"] if with_inlet else []) + [
        "l0 (mm)", "k", "Q (mm²/s)", "runs ok", "mean (m/s)", "seed scatter (m/s)", "std (m/s)", "N_m",
        "median cluster",
        "median layers", "one-layer", "ejected / fast", "delivered (mm²/s)", "wall time/run (s)"]
    out = [_row(head), _row(["---"] * len(head))]
    for i in range(ds.sizes["case"]):
        c = ds.isel(case=i)
        cells = ([str(c.inlet.item())] if with_inlet else []) + [
            f"{float(c.l0_mm):g}", f"{float(c.k):.4g}", f"{float(c.inflow_mm2_s):g}",
            f"{int(c.runs_ok)}/{int(c.runs)}", f"{float(c.vx_mean):.4f}",
            _fmt(float(c.seed_mean_std) if "seed_mean_std" in c else np.nan, ".4f"), f"{float(c.vx_std):.4f}",
            f"{int(c.n_m)}", f"{float(c.cluster_size_median):.0f}", f"{float(c.layers_median):.0f}",
            f"{float(c.one_layer_fraction):.2f}", f"{int(c.ejections_total)} / {int(c.fast_total)}",
            f"{float(c.delivered_inflow_mean):.1f}", f"{float(c.wall_time_mean_s):.0f}"]
        out.append(_row(cells))
    return out


def versus_rows(ds, with_inlet=False):
    head = (["inlet"] if with_inlet else []) + [
        "l0 (mm)", "Q (mm²/s)", "mean (m/s)", "reference mean", "error of the mean (± s.e. from the seeds)",
        "std", "reference std",
        "W1 (m/s)", "reference / case wall time"]
    out = [_row(head), _row(["---"] * len(head))]
    for i in range(ds.sizes["case"]):
        c = ds.isel(case=i)
        cells = ([str(c.inlet.item())] if with_inlet else []) + [
            f"{float(c.l0_mm):g}", f"{float(c.inflow_mm2_s):g}", f"{float(c.vx_mean):.4f}",
            f"{float(c.reference_vx_mean):.4f}", _error_cell(c),
            f"{float(c.vx_std):.4f}", f"{float(c.reference_vx_std):.4f}",
            f"{float(c.wasserstein1_m_s):.4f}", f"{float(c.wall_time_ratio):.0f}"]
        out.append(_row(cells))
    return out


def _fmt(v, fmt):
    return "–" if not np.isfinite(v) else format(v, fmt)


def _error_cell(c):
    """Error of the mean in %, with its standard error where both cases have 2 seeds or more."""
    se = float(c.mean_error_se) if "mean_error_se" in c else np.nan
    cell = f"{100 * float(c.mean_error):+.1f}"
    return f"{cell} ± {100 * se:.1f} %" if np.isfinite(se) else f"{cell} %"


def exponent_rows(ds):
    head = ["l0 (mm)", "k", "u_single (m/s)", "one-layer capacity (mm²/s)", "onset (mm²/s)",
            "b from the onset", "b over all Q"]
    out = [_row(head), _row(["---"] * len(head))]
    for i in range(ds.sizes["l0_mm"]):
        c = ds.isel(l0_mm=i)
        out.append(_row([f"{float(c.l0_mm):g}", f"{float(c.k):.4g}", f"{float(c.single_speed_m_s):.4f}",
                         f"{float(c.one_layer_capacity_mm2_s):.0f}", _fmt(float(c.onset_inflow_mm2_s), "g"),
                         _fmt(float(c.b_growth), ".2f"), _fmt(float(c.b_all), ".2f")]))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tables", nargs="?", default="results/tables",
                    help="the tables directory (default %(default)s)")
    a = ap.parse_args(argv)
    tables = existing_dir(ap, a.tables, "tables directory", "*.nc")
    shown = 0
    for name, fn, kw in (("reference_flow", line_rows, {}), ("flow_vs_reference", versus_rows, {}),
                         ("flow_regime", line_rows, {}), ("flow_regime_exponents", exponent_rows, {}),
                         ("flow_inlets", line_rows, {"with_inlet": True}),
                         ("flow_inlets_vs_reference", versus_rows, {"with_inlet": True})):
        path = tables / f"{name}.nc"
        if not path.exists():
            continue
        print(f"\n{name} ({path}):\n")
        print("\n".join(fn(_open(path), **kw)))
        shown += 1
    if not shown:
        ap.error(f"{tables} holds none of the flow reference's tables (reference_flow.nc, "
                 "flow_regime.nc, flow_inlets.nc, ...: made by `snakemake flow_reference_all`)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
