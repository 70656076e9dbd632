"""The study's figures, made only from the tables under results/tables/.

Each `fig_*` function takes {table name: path} and an output stem and writes
<stem>.png and <stem>.pdf. Snakemake calls `main(snakemake)`; tests import this
file and call the functions on copies of the tables alone.
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

PAPER_U_REF = 0.47
PAPER_COEF = 13.63
MODE_STYLE = {"F": dict(marker="o", color="tab:blue"), "C": dict(marker="s", color="tab:red")}


def _open(path):
    with xr.open_dataset(path) as ds:
        return ds.load()


def _save(fig, stem):
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(stem.with_suffix(".png"), dpi=150, bbox_inches="tight")
    fig.savefig(stem.with_suffix(".pdf"), bbox_inches="tight")
    plt.close(fig)


def _footer(fig, ds):
    fig.text(0.01, -0.03, f"mps {ds.attrs.get('mps_version', '?')}  commit "
             f"{str(ds.attrs.get('git_commit', '?'))[:12]}  {ds.attrs.get('created_utc', '')}",
             fontsize=6, color="0.5")


def _optimal_k_axes(ax, opt, fits, with_theory=False):
    l0 = opt.l0_mm.values
    k = opt.k_opt.values
    kerr = np.nan_to_num(opt.k_opt_std.values, nan=0.0)
    modes = opt["mode"].values.astype(str)
    status = opt.search_status.values.astype(str)
    for m in ("F", "C"):
        sel = modes == m
        ax.errorbar(l0[sel], k[sel], yerr=kerr[sel], ls="none", capsize=3,
                    label=f"Mode {m}", **MODE_STYLE[m])
    irr = status == "irregular"
    if irr.any():
        ax.plot(l0[irr], k[irr], ls="none", marker="o", ms=13, mfc="none", mec="k",
                label="irregular (perturbed starts: mean, bar = std)")
    for m in ("F", "C"):
        f = fits.sel(mode=m)
        members = [float(v) for v in str(f.members.values).split(",") if v]
        if len(members) < 2 or not np.isfinite(float(f.slope)):
            continue
        x = np.geomspace(min(members) / 1.15, max(members) * 1.15, 50)
        ax.plot(x, float(f.prefactor) * x ** float(f.slope), color=MODE_STYLE[m]["color"], lw=1.2,
                label=f"fit {m}: k = {float(f.prefactor):.3g} l0^{float(f.slope):.2f}, "
                      f"R² = {float(f.r_squared):.3f}")
    if with_theory:
        coef = float(fits.theory_coefficient)
        x = np.geomspace(l0.min() / 1.2, l0.max() * 1.2, 50)
        ax.plot(x, coef * x ** 2, "k--", lw=1.2,
                label=f"theory (eq. 18): k = {coef:.2f} l0² (paper {PAPER_COEF})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("initial particle distance l0 [mm]")
    ax.set_ylabel("optimal roughness parameter k")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)


def fig3(tables, stem):
    opt, fits = _open(tables["optimal_k"]), _open(tables["mode_fits"])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    _optimal_k_axes(ax, opt, fits)
    agree = "agrees" if int(fits.split_agrees_with_paper) else "does not agree"
    ax.set_title(f"Optimal k against l0 (target {opt.attrs['target_velocity_m_s']:.3g} m/s); "
                 f"best split: {int(fits.split_n_small)} smallest l0 ({agree} with the paper)", fontsize=8)
    _footer(fig, opt)
    _save(fig, stem)


def fig5(tables, stem):
    opt, fits = _open(tables["optimal_k"]), _open(tables["mode_fits"])
    fig, ax = plt.subplots(figsize=(6, 4.5))
    _optimal_k_axes(ax, opt, fits, with_theory=True)
    ax.set_title("Optimal k and the Mode C theory line (eq. 18-19, solver constants)", fontsize=8)
    _footer(fig, opt)
    _save(fig, stem)


def fig_search(tables, stem):
    opt, runs = _open(tables["optimal_k"]), _open(tables["optimal_k_runs"])
    target = float(opt.attrs["target_velocity_m_s"])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    cmap = plt.get_cmap("viridis")
    l0s = opt.l0_mm.values
    for i, l0 in enumerate(l0s):
        sel = runs.l0_mm.values == l0
        k = runs.k.values[sel]
        u = runs.terminal_velocity.values[sel]
        seed = runs.seed.values[sel]
        col = cmap(i / max(1, len(l0s) - 1))
        base = seed == 0
        order = np.argsort(k[base])
        ax.plot(k[base][order], u[base][order], "-o", ms=3, color=col, label=f"l0 = {l0:.3f} mm")
        if (~base).any():
            ax.plot(k[~base], u[~base], "x", ms=4, color=col)
        ko = float(opt.k_opt.sel(l0_mm=l0))
        if np.isfinite(ko):
            ax.plot([ko], [float(opt.velocity_at_k_opt.sel(l0_mm=l0))], "*", ms=10, color=col, mec="k")
    ax.axhline(target, color="k", ls="--", lw=1, label=f"target {target:.3g} m/s")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("roughness parameter k")
    ax.set_ylabel("terminal velocity [m/s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    ax.set_title("Optimal-k searches: every run (x: perturbed starts, *: k_opt)", fontsize=8)
    _footer(fig, opt)
    _save(fig, stem)


def fig_angle_k(tables, stem):
    ak = _open(tables["angle_k"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for k in ak.k.values:
        sub = ak.sel(k=k)
        a1.plot(ak.angle_deg, sub.terminal_velocity, "-o", label=f"k = {k:g}")
        line, = a2.plot(ak.angle_deg, sub.advancing_angle, "-^", label=f"advancing, k = {k:g}")
        a2.plot(ak.angle_deg, sub.receding_angle, "--v", color=line.get_color(), label=f"receding, k = {k:g}")
    a1.set_xlabel("slope angle α [deg]")
    a1.set_ylabel("terminal velocity [m/s]")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=7)
    a2.set_xlabel("slope angle α [deg]")
    a2.set_ylabel("contact angle [deg]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=6, ncol=2)
    l0 = float(ak.l0_mm)
    fig.suptitle(f"Droplet at l0 = {l0:.3f} mm: terminal velocity and contact angles against α and k",
                 fontsize=9)
    _footer(fig, ak)
    _save(fig, stem)


def fig4(tables, stem):
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle
    sh = _open(tables["shapes"])
    n = sh.sizes["l0_mm"]
    l0s = sh.l0_mm.values
    xs, ys = sh.x.values, sh.y.values
    pad = np.max(l0s)
    xlim = (np.nanmin(xs) - pad, np.nanmax(xs) + pad)
    ytop = np.nanmax(ys + l0s[:, None] / 2) + 0.3
    vx = sh.vx.values
    norm = matplotlib.colors.Normalize(np.nanmin(vx), np.nanmax(vx))
    width = 7.0
    height = n * (0.75 * width * (ytop + 0.3) / (xlim[1] - xlim[0]) + 0.45) + 0.6
    fig, axes = plt.subplots(n, 1, figsize=(width, height), sharex=True, squeeze=False)
    coll = None
    for ax, l0 in zip(axes[:, 0], l0s, strict=True):
        s = sh.sel(l0_mm=l0)
        x, y, v = s.x.values, s.y.values, s.vx.values
        ok = np.isfinite(x)
        # every particle a disc of diameter l0 (its share of the volume, l0^2)
        coll = PatchCollection([Circle((a, b), l0 / 2) for a, b in zip(x[ok], y[ok], strict=True)],
                               cmap="viridis", norm=norm, edgecolor="k", linewidth=0.3)
        coll.set_array(v[ok])
        ax.add_collection(coll)
        ax.axhline(0.0, color="k", lw=1.5)
        ax.set_xlim(*xlim)
        ax.set_ylim(-0.3, ytop)
        ax.set_aspect("equal")
        adv, rec = float(s.advancing_angle), float(s.receding_angle)
        ang = "" if not np.isfinite(adv) else f", advancing {adv:.0f}°, receding {rec:.0f}°"
        ax.set_title(f"l0 = {l0:.3f} mm, N = {int(s.n_particles)}, k = {float(s.k):.3g}, "
                     f"wall contact {float(s.contact_fraction):.2f}{ang}", fontsize=7)
        ax.set_ylabel("y [mm]")
    axes[-1, 0].set_xlabel("x - centroid [mm] (down the slope →)")
    if coll is not None:
        fig.colorbar(coll, ax=axes[:, 0].tolist(), shrink=0.6, label="particle x-velocity [m/s]")
    fig.suptitle(f"Droplet shapes at t = {sh.attrs['snapshot_time_s']:g} s", fontsize=9)
    _footer(fig, sh)
    _save(fig, stem)


def _flow_points(fl, sel):
    return (fl.vx_mean.values[sel], np.nan_to_num(fl.vx_std.values[sel]), fl.n_m.values[sel])


def fig7(tables, stem, inflow=83.3):
    fl = _open(tables["flow_stats"])
    if "fig7_inflow_mm2_s" in fl.attrs:
        inflow = float(fl.attrs["fig7_inflow_mm2_s"])
    sel = np.isclose(fl.inflow_mm2_s.values, inflow, rtol=1e-3)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    l0 = fl.l0_mm.values[sel]
    m, s, nm = _flow_points(fl, sel)
    ax.errorbar(l0, m, yerr=s, fmt="o", capsize=4)
    for x, y, e, n in zip(l0, m, s, nm, strict=True):
        ax.annotate(f"N_m = {int(n)}", (x, (y if np.isfinite(y) else 0) + e), textcoords="offset points",
                    xytext=(4, 4), fontsize=7)
    ax.axhline(PAPER_U_REF, color="0.5", ls=":", lw=1, label="0.47 m/s (droplet reference)")
    ax.set_xscale("log")
    ax.set_xlabel("initial particle distance l0 [mm]")
    ax.set_ylabel("x-velocity at the line [m/s]")
    ax.set_title(f"Flow velocity at the line, inflow {inflow:g} mm²/s (mean ± std over all seeds)",
                 fontsize=8)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    _footer(fig, fl)
    _save(fig, stem)


def fig8(tables, stem, l0s=(1.0, 4.254, 0.5)):
    fl = _open(tables["flow_stats"])
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, l0 in enumerate(l0s):
        sel = np.isclose(fl.l0_mm.values, l0, rtol=1e-4)
        if not sel.any():
            continue
        q = fl.inflow_mm2_s.values[sel]
        order = np.argsort(q)
        m, s, nm = (a[order] for a in _flow_points(fl, sel))
        q = q[order]
        hard = fl.hard_case.values[sel][order].astype(bool)
        off = 1.0 + 0.02 * (i - 1)
        eb = ax.errorbar(q * off, m, yerr=s, fmt="-o", capsize=4, label=f"l0 = {l0:.3f} mm")
        if hard.any():
            ax.plot(q[hard] * off, m[hard], "o", ms=11, mfc="none", mec=eb[0].get_color())
        for x, y, e, n in zip(q * off, m, s, nm, strict=True):
            ax.annotate(f"{int(n)}", (x, (y if np.isfinite(y) else 0) + e), textcoords="offset points",
                        xytext=(2, 3), fontsize=6, color=eb[0].get_color())
    ax.set_xlabel("inflow [mm²/s]")
    ax.set_ylabel("x-velocity at the line [m/s]")
    ax.set_title("Flow velocity against inflow (mean ± std, numbers: N_m; ringed: not in Table 3)",
                 fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _footer(fig, fl)
    _save(fig, stem)


FIGURES = {"fig3": fig3, "fig4": fig4, "fig5": fig5, "fig7": fig7, "fig8": fig8,
           "fig_angle_k": fig_angle_k, "fig_search": fig_search}


def main(sm):
    name = sm.params.figure
    tables = {k: v for k, v in sm.input.items()}
    stem = Path(sm.output.png).with_suffix("")
    kwargs = {}
    if name == "fig7":
        kwargs["inflow"] = float(sm.config["flow"]["fig7_inflow_mm2_s"])
    with open(sm.log[0], "w") as log:
        print(json.dumps({"figure": name, "tables": tables}), file=log)
        FIGURES[name](tables, stem, **kwargs)
        if Path(sm.output.pdf).with_suffix("") != stem:
            raise RuntimeError("png and pdf outputs must share a stem")


if "snakemake" in globals():
    main(snakemake)  # noqa: F821
elif __name__ == "__main__":
    # python figures.py NAME OUT_STEM table=path ...
    FIGURES[sys.argv[1]]({a.split("=", 1)[0]: a.split("=", 1)[1] for a in sys.argv[3:]}, sys.argv[2])
