"""Print the size-aware k's tables as Markdown (the README's figures).

    python -m mps.tools.size_k_report results/tables
"""

import argparse

import numpy as np

from mps.tools import existing_dir

from .flow_reference_report import _open, _row


def reference_rows(ref):
    head = ["D (mm)", "N at l0 = 0.2 mm", "u_ref (m/s)", "scatter (m/s)", "exact start (m/s)",
            "contact", "held out", "wall time/start (s)"]
    out = [_row(head), _row(["---"] * len(head))]
    for d in ref.diameter_mm.values:
        r = ref.sel(diameter_mm=d)
        out.append(_row([f"{d:g}", f"{int(r.n_particles)}", f"{float(r.u_ref):.4f}",
                         f"{float(r.u_ref_std):.4f}", f"{float(r.u_ref_exact):.4f}",
                         f"{float(np.nanmean(r.start_contact_fraction)):.2f}",
                         "yes" if bool(r.held_out) else ("curve only" if bool(r.get("curve_only", False))
                                                         else ""),
                         f"{float(np.nanmean(r.start_wall_time_s)):.0f}"]))
    return out


def map_rows(km):
    ds_ = km.diameter_mm.values
    head = ["l0 (mm)"] + [f"D = {d:g} mm" for d in ds_]
    out = [_row(head), _row(["---"] * len(head))]
    mark = {"reference": "ʳ", "single_particle": "¹", "search": "", "no_particle": ""}
    for l0 in km.l0_mm.values:
        cells = [f"{l0:g}"]
        for d in ds_:
            e = km.sel(l0_mm=l0, diameter_mm=d)
            k = float(e.k_opt)
            if not np.isfinite(k):
                cells.append("–")
                continue
            irr = {"irregular": "*", "no_root": "†"}.get(str(e.search_status.item()), "")
            cells.append(f"{k:.4g}{mark[str(e.method.item())]}{irr} (N={int(e.n_particles)})")
        out.append(_row(cells))
    out.append(_row(["Mode C slope"] + [f"{float(km.mode_c_slope.sel(diameter_mm=d)):.2f}" for d in ds_]))
    out.append(_row(["Mode C from l0 (mm)"] + [f"{float(km.mode_c_first_l0_mm.sel(diameter_mm=d)):g}"
                                              for d in ds_]))
    return out


def single_rows(km):
    """The lone particle's node of the size model at each l0 (eq. 18, u_ref at D_eq)."""
    head = ["l0 (mm)", "D_eq = sqrt(4/π) l0 (mm)", "u_ref(D_eq) (m/s)", "k of a lone particle"]
    out = [_row(head), _row(["---"] * len(head))]
    for l0 in km.l0_mm.values:
        e = km.sel(l0_mm=l0)
        if np.isfinite(float(e.k_single)):
            out.append(_row([f"{l0:g}", f"{(4 / np.pi) ** 0.5 * l0:.3g}", f"{float(e.u_ref_single):.4f}",
                             f"{float(e.k_single):.4g}"]))
    return out


def check_rows(chk):
    head = ["D (mm)", "u_ref (m/s)", "l0 (mm)", "N", "N l0² / (π D²/4)", "constant k", "u constant (m/s)",
            "error", "size-aware k", "u size (m/s)", "error"]
    out = [_row(head), _row(["---"] * len(head))]
    for d in chk.diameter_mm.values:
        for l0 in chk.l0_mm.values:
            c = chk.sel(diameter_mm=d, l0_mm=l0)
            cells = [f"{d:g}", f"{float(c.u_ref):.4f}", f"{l0:g}", f"{int(c.n_particles.max())}",
                     f"{float(c.volume_ratio.max()):.2f}"]
            for m in ("constant", "size"):
                if m not in chk.k_model.values:
                    cells += ["", "", ""]
                    continue
                cm = c.sel(k_model=m)
                ok = "" if bool(cm.within_scatter) else " ✗"
                spread = (f" ± {float(cm.terminal_velocity_std):.4f}"
                          if int(cm.get("n_starts", 1)) > 1 else "")
                cells += [f"{float(cm.k_used):.4g}", f"{float(cm.terminal_velocity):.4f}{spread}",
                          f"{100 * float(cm.error_rel):+.1f} %{ok}"]
            out.append(_row(cells))
    return out


def summary(chk):
    lines = []
    for m in chk.k_model.values:
        e = np.abs(chk.error_rel.sel(k_model=m).values)
        w = chk.within_scatter.sel(k_model=m).values
        ok = np.isfinite(e)
        lines.append(f"- {m}: within the scatter {int(w[ok].sum())} of {int(ok.sum())}; median |error| "
                     f"{100 * np.nanmedian(e):.1f} %, largest {100 * np.nanmax(e):.1f} %")
    return lines


def _se(c):
    """' ± x.x' : the standard error of the error of the mean, from both cases' seeds."""
    se = float(c.mean_error_se) if "mean_error_se" in c else float("nan")
    return f" ± {100 * se:.1f}" if np.isfinite(se) else ""


def flow_rows(fl):
    head = ["k model", "l0 (mm)", "Q (mm²/s)", "mean (m/s)", "reference (m/s)", "error of mean",
            "std (m/s)", "reference std", "W1 (mm/s)"]
    out = [_row(head), _row(["---"] * len(head))]
    order = np.lexsort((fl.inflow_mm2_s.values, fl.l0_mm.values, fl.k_model.values))
    for i in order:
        c = fl.isel(case=i)
        out.append(_row([str(c.k_model.item()), f"{float(c.l0_mm):g}", f"{float(c.inflow_mm2_s):g}",
                         f"{float(c.vx_mean):.4f}", f"{float(c.reference_vx_mean):.4f}",
                         f"{100 * float(c.mean_error):+.1f}{_se(c)} %", f"{float(c.vx_std):.4f}",
                         f"{float(c.reference_vx_std):.4f}", f"{1e3 * float(c.wasserstein1_m_s):.0f}"]))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("tables", nargs="?", default="results/tables",
                    help="the tables directory (default %(default)s)")
    a = ap.parse_args(argv)
    tables = existing_dir(ap, a.tables, "tables directory", "*.nc")
    blocks = []
    if (tables / "size_reference.nc").exists():
        blocks.append(reference_rows(_open(tables / "size_reference.nc")))
    if (tables / "k_map.nc").exists():
        km = _open(tables / "k_map.nc")
        blocks.append(map_rows(km))
        if "k_single" in km:
            blocks.append(single_rows(km))
    if (tables / "size_check.nc").exists():
        chk = _open(tables / "size_check.nc")
        blocks.append(check_rows(chk))
        blocks.append(summary(chk))
    if (tables / "flow_size_k.nc").exists():
        blocks.append(flow_rows(_open(tables / "flow_size_k.nc")))
    if not blocks:
        ap.error(f"{tables} holds none of size_reference.nc, k_map.nc, size_check.nc, flow_size_k.nc "
                 "(made by `snakemake size_k`)")
    print("\n\n".join("\n".join(b) for b in blocks))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
