"""The study's figures, made only from the tables under results/tables/.

FIGURES is the registry: name -> the function, the tables it reads and its place
in the Snakemake report. One rule (workflow/rules/figures.smk) makes every
figure from it; `make(name, tables, stem)` writes <stem>.png and <stem>.pdf in
the one size and font scheme (STYLE, WIDTH_IN). Log axes spanning less than
about two decades get decimal ticks (0.2, 0.5, 1, 2) instead of 2x10^-1; point
labels are placed where they overlap no other label.
"""
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .params import U_F_REFERENCE_M_S
from .provenance import atomic_path, provenance_attrs

PAPER_COEF = 13.63            # the paper's eq. 19 coefficient, k / l0^2 (l0 in mm)
MODE_STYLE = {"F": dict(marker="o", color="tab:blue"), "C": dict(marker="s", color="tab:red")}
WIDTH_IN = {"single": 4.8, "double": 9.6}   # one column, the whole page
STYLE = {"font.size": 8, "axes.titlesize": 8, "figure.titlesize": 9, "axes.labelsize": 8,
         "legend.fontsize": 7,
         "xtick.labelsize": 7, "ytick.labelsize": 7, "figure.dpi": 100, "savefig.dpi": 200,
         "axes.grid": True, "grid.alpha": 0.3, "lines.markersize": 5}


def _pyplot():
    """matplotlib.pyplot on the Agg backend, imported when a figure is made: the
    Snakefile reads FIGURES in every Snakemake process and needs no matplotlib."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def open_table(path):
    """A table (netCDF), loaded and closed."""
    import xarray as xr
    with xr.open_dataset(path) as ds:
        return ds.load()


_open = open_table


def save_png_pdf(fig, png, pdf, dpi=150, table=None):
    """Save a figure to the two paths a rule declares (atomic: temp file, then rename), with
    figure_metadata (table: the table it was drawn from, if the figure has no footer naming it)."""
    if table is not None:
        fig._mps_table = dict(table.attrs)
    for path in (png, pdf):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name("." + path.name + ".tmp" + path.suffix)
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", metadata=figure_metadata(fig, path.suffix[1:]))
        os.replace(tmp, path)
    _pyplot().close(fig)


def figure_metadata(fig, fmt):
    """What a figure file says of itself: the code that drew it (mps version, git commit, UTC
    time) and the table it was drawn from (that table's version, commit and time, as its
    footer prints them), as PNG text chunks (Software, Creation Time, Source) or PDF fields
    (Creator, Subject, Keywords): the footer's provenance, readable without looking."""
    prov = provenance_attrs()
    drawn = f"mps {prov['mps_version']} (commit {prov['git_commit']})"
    table = getattr(fig, "_mps_table", None)
    source = ("table made by mps {} (commit {}) at {}".format(
        table.get("mps_version", "?"), table.get("git_commit", "?"), table.get("created_utc", "?"))
        if table else "no table named")
    if fmt == "png":
        return {"Software": drawn, "Creation Time": prov["created_utc"], "Source": source}
    if fmt == "pdf":
        return {"Creator": drawn, "Subject": source, "Keywords": f"drawn {prov['created_utc']}"}
    return None


def _figure(width="single", aspect=0.72, ncols=1, **kw):
    w = WIDTH_IN[width]
    return _pyplot().subplots(1, ncols, figsize=(w, w * aspect / (1 if ncols == 1 else ncols * 0.8)), **kw)


def _save(fig, stem):
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "pdf"):
        out = stem.with_suffix(f".{ext}")
        tmp = atomic_path(out)
        try:
            fig.savefig(tmp, format=ext, bbox_inches="tight", metadata=figure_metadata(fig, ext))
            os.replace(tmp, out)
        finally:
            if tmp.exists():
                tmp.unlink()
    _pyplot().close(fig)


def _footer(fig, ds):
    fig._mps_table = dict(ds.attrs)   # for figure_metadata
    fig.text(0.01, -0.03, f"mps {ds.attrs.get('mps_version', '?')}  commit "
             f"{str(ds.attrs.get('git_commit', '?'))[:12]}  {ds.attrs.get('created_utc', '')}",
             fontsize=6, color="0.5")


def _fmt_tick(v, _pos=None):
    return f"{v:.10g}"


def decimal_log_ticks(ax, axis="x", max_decades=2.0):
    """Decimal labels on a log axis that spans few decades: ticks at 1, 2, 5 x 10^n
    (1, 2, 3, 5 on less than one decade; 1-9, then evenly spaced values, on shorter
    ranges, so that at least two show), no minor labels. Longer axes keep 10^n labels."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullFormatter
    lo, hi = ax.get_xlim() if axis == "x" else ax.get_ylim()
    if not (lo > 0 and hi > lo) or np.log10(hi / lo) > max_decades:
        return
    exps = range(int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi))) + 1)
    ticks = []
    for mant in ((1, 2, 5), (1, 2, 3, 5), tuple(range(1, 10))):
        if mant == (1, 2, 5) and np.log10(hi / lo) < 1:
            continue
        ticks = [m * 10.0 ** e for e in exps for m in mant if lo <= m * 10.0 ** e <= hi]
        if len(ticks) >= 2:
            break
    if len(ticks) < 2:
        ticks = [t for t in MaxNLocator(nbins=4).tick_values(lo, hi) if lo <= t <= hi]
    target = ax.xaxis if axis == "x" else ax.yaxis
    target.set_major_locator(FixedLocator(ticks))
    target.set_major_formatter(FuncFormatter(_fmt_tick))
    target.set_minor_formatter(NullFormatter())


def place_labels(ax, xs, ys, texts, colors=None, **kw):
    """Annotate points, each label at the first of a few offsets where it overlaps no
    label already placed (nor its own point's neighbours' labels); a label that fits
    nowhere is left out and counted in the returned number."""
    fig = ax.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    offsets = [(4, 3), (4, -9), (-4, 3), (-4, -9), (4, 12), (-4, 12), (4, -18), (-4, -18)]
    from matplotlib.transforms import Bbox
    pts = [ax.transData.transform((x, y)) for x, y in zip(xs, ys, strict=True)
           if np.isfinite(x) and np.isfinite(y)]
    placed = [Bbox.from_extents(px - 3, py - 3, px + 3, py + 3) for px, py in pts]   # the markers
    skipped = 0
    colors = colors if colors is not None else [None] * len(texts)
    for x, y, t, c in zip(xs, ys, texts, colors, strict=True):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        for dx, dy in offsets:
            ann = ax.annotate(t, (x, y), xytext=(dx, dy), textcoords="offset points",
                              ha="left" if dx > 0 else "right", **({} if c is None else {"color": c}), **kw)
            box = ann.get_window_extent(renderer).expanded(1.05, 1.1)
            if not any(box.overlaps(b) for b in placed):
                placed.append(box)
                break
            ann.remove()
        else:
            skipped += 1
    return skipped


def _optimal_k_axes(ax, opt, fits, with_theory=False):
    l0 = opt.l0_mm.values
    k = opt.k_opt.values
    if not (np.isfinite(k) & (k > 0)).any():   # every search failed: log axes would be empty
        states = ", ".join(sorted(set(opt.search_status.values.astype(str))))
        _no_pairs(ax, f"no optimal k was found (search status: {states}; optimal_k table)")
        return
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
        r2 = f"R² = {float(f.r_squared):.3f}" if len(members) > 2 else "2 points: no R²"
        ax.plot(x, float(f.prefactor) * x ** float(f.slope), color=MODE_STYLE[m]["color"], lw=1.2,
                label=f"fit {m}: k = {float(f.prefactor):.3g} l0^{float(f.slope):.2f}, {r2}")
    if with_theory:
        coef = float(fits.theory_coefficient)
        x = np.geomspace(l0.min() / 1.2, l0.max() * 1.2, 50)
        beside = f"paper {PAPER_COEF}" if _dim(opt) == 2 else f"3D, d = 3; the paper's 2D: {PAPER_COEF}"
        ax.plot(x, coef * x ** 2, "k--", lw=1.2, label=f"theory (eq. 18): k = {coef:.2f} l0² ({beside})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("initial particle distance l0 [mm]")
    ax.set_ylabel("optimal roughness parameter k")
    ax.grid(True, which="both", alpha=0.3)
    decimal_log_ticks(ax, "x")
    decimal_log_ticks(ax, "y")
    ax.legend(loc="upper left")


def _dim(ds):
    """2, or 3 for a table of the 3D study (its attribute dim)."""
    return int(ds.attrs.get("dim", 2))


def _dim_tag(ds):
    return "" if _dim(ds) == 2 else "3D: "


def fig3(tables, stem):
    opt, fits = _open(tables["optimal_k"]), _open(tables["mode_fits"])
    fig, ax = _figure()
    _optimal_k_axes(ax, opt, fits)
    agree = "agrees" if int(fits.split_agrees_with_paper) else "does not agree"
    n_small = int(fits.split_n_small)
    split = (f"best split: {n_small} smallest l0 ({agree} with the paper)" if n_small >= 0
             else "no Mode F / C split (too few l0 with a k)")
    ax.set_title(f"{_dim_tag(opt)}Optimal k against l0 (target {opt.attrs['target_velocity_m_s']:.3g} m/s); "
                 f"{split}")
    _footer(fig, opt)
    _save(fig, stem)


def fig5(tables, stem):
    opt, fits = _open(tables["optimal_k"]), _open(tables["mode_fits"])
    fig, ax = _figure()
    _optimal_k_axes(ax, opt, fits, with_theory=True)
    ax.set_title(f"{_dim_tag(opt)}Optimal k and the Mode C theory line (eq. 18-19, solver constants)")
    _footer(fig, opt)
    _save(fig, stem)


def fig_search(tables, stem):
    opt, runs = _open(tables["optimal_k"]), _open(tables["optimal_k_runs"])
    target = float(opt.attrs["target_velocity_m_s"])
    fig, ax = _figure()
    cmap = _pyplot().get_cmap("viridis")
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
    u_all = runs.terminal_velocity.values
    if not (np.isfinite(u_all) & (u_all > 0)).any():   # no run gave a terminal velocity
        _no_pairs(ax, "no search run gave a terminal velocity (runs too short for the terminal "
                      "window, or diverged: optimal_k_runs table)")
        ax.set_title("Optimal-k searches: every run")
        _footer(fig, opt)
        _save(fig, stem)
        return
    ax.axhline(target, color="k", ls="--", lw=1, label=f"target {target:.3g} m/s")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("roughness parameter k")
    ax.set_ylabel("terminal velocity [m/s]")
    ax.grid(True, which="both", alpha=0.3)
    decimal_log_ticks(ax, "x", max_decades=3.0)   # k from ~5 to ~500: 5, 10, 20, 50, ...
    decimal_log_ticks(ax, "y")
    ax.legend(fontsize=6, ncol=2)
    ax.set_title("Optimal-k searches: every run (x: perturbed starts, *: k_opt)")
    _footer(fig, opt)
    _save(fig, stem)


def fig_angle_k(tables, stem):
    ak = _open(tables["angle_k"])
    fig, (a1, a2) = _figure("double", 0.8, ncols=2)
    for k in ak.k.values:
        sub = ak.sel(k=k)
        a1.plot(ak.angle_deg, sub.terminal_velocity, "-o", label=f"k = {k:g}")
        line, = a2.plot(ak.angle_deg, sub.advancing_angle, "-^", label=f"advancing, k = {k:g}")
        a2.plot(ak.angle_deg, sub.receding_angle, "--v", color=line.get_color(), label=f"receding, k = {k:g}")
    a1.set_xlabel("slope angle α [deg]")
    a1.set_ylabel("terminal velocity [m/s]")
    a1.grid(alpha=0.3)
    a1.legend()
    a2.set_xlabel("slope angle α [deg]")
    a2.set_ylabel("contact angle [deg]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=6, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    l0 = float(ak.l0_mm)
    fig.suptitle(f"Droplet at l0 = {l0:.3f} mm: terminal velocity and contact angles against α and k")
    _footer(fig, ak)
    _save(fig, stem)


def fig4(tables, stem):
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle
    sh = _open(tables["shapes"])
    n = sh.sizes["l0_mm"]
    l0s = sh.l0_mm.values
    xs, ys = sh.x.values, sh.y.values
    pad = np.max(l0s)
    xlim = (np.nanmin(xs) - pad, np.nanmax(xs) + pad)
    ytop = np.nanmax(ys + l0s[:, None] / 2) + 0.3
    vx = sh.vx.values
    norm = Normalize(np.nanmin(vx), np.nanmax(vx))
    width = WIDTH_IN["single"]
    # each panel: the axes at equal aspect plus a line of title; then x label, colour bar, title
    height = n * (0.85 * width * (ytop + 0.3) / (xlim[1] - xlim[0]) + 0.3) + 1.3
    plt = _pyplot()
    fig, axes = plt.subplots(n, 1, figsize=(width, height), sharex=True, squeeze=False, layout="constrained")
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
        ang = "" if not np.isfinite(adv) else f"; advancing {adv:.0f}°, receding {rec:.0f}°"
        ax.set_title(f"l0 = {l0:.3f} mm, N = {int(s.n_particles)}, k = {float(s.k):.3g}; "
                     f"contact {float(s.contact_fraction):.2f}{ang}", fontsize=7)
        ax.set_ylabel("y [mm]")
    axes[-1, 0].set_xlabel("x - centroid [mm] (down the slope →)")
    if coll is not None:
        fig.colorbar(coll, ax=axes[:, 0].tolist(), location="bottom", shrink=0.7, aspect=40,
                     label="particle x-velocity [m/s]")
    fig.suptitle(f"Droplet shapes at t = {sh.attrs['snapshot_time_s']:g} s")
    _footer(fig, sh)
    _save(fig, stem)


def _flow_points(fl, sel):
    return (fl.vx_mean.values[sel], np.nan_to_num(fl.vx_std.values[sel]), fl.n_m.values[sel])


REFERENCE_STYLE = dict(marker="*", ms=11, color="k", mfc="gold", mec="k", capsize=4)


def _reference_flow(tables):
    """The reference-flow table (results/tables/reference_flow.nc) if the figure reads it, and
    its legend label (l0, k, runs per inflow); (None, None) for the figures of the default target."""
    if "reference_flow" not in tables:
        return None, None
    ref = _open(tables["reference_flow"])
    runs = sorted({int(v) for v in ref.runs_ok.values})
    label = (f"reference l0 = {float(ref.l0_mm.values[0]):g} mm, k = {float(ref.k.values[0]):.4g}, "
             f"{'/'.join(map(str, runs))} run{'s' if runs != [1] else ''}/inflow")
    return ref, label


def fig7(tables, stem, inflow=None):
    """Paper Fig. 7: line velocity against l0 at one inflow; with the reference_flow table
    among `tables` (fig7_reference) the fine-resolution reference too, as a star."""
    fl = _open(tables["flow_stats"])
    ref, ref_label = _reference_flow(tables)
    if inflow is None:
        from .study.defaults import default
        inflow = float(fl.attrs.get("fig7_inflow_mm2_s", default("flow", "fig7_inflow_mm2_s")))
    sel = np.isclose(fl.inflow_mm2_s.values, inflow, rtol=1e-3)
    fig, ax = _figure()
    l0 = fl.l0_mm.values[sel]
    m, s, nm = _flow_points(fl, sel)
    ax.errorbar(l0, m, yerr=s, fmt="o", capsize=4, label="Table 3 cases (the paper's k)" if ref else None)
    xs, ys, texts = list(l0), list(np.where(np.isfinite(m), m, 0) + s), [f"N_m = {int(n)}" for n in nm]
    if ref is not None:
        rsel = np.isclose(ref.inflow_mm2_s.values, inflow, rtol=1e-3)
        if rsel.any():
            rl0 = ref.l0_mm.values[rsel]
            rm, rs, rn = _flow_points(ref, rsel)
            ax.errorbar(rl0, rm, yerr=rs, ls="none", label=ref_label, **REFERENCE_STYLE)
            xs += list(rl0)
            ys += list(np.where(np.isfinite(rm), rm, 0) + rs)
            texts += [f"reference, N_m = {int(n)}" for n in rn]
    means = np.concatenate([m, rm]) if ref is not None and rsel.any() else np.asarray(m)
    if not np.isfinite(means).any():
        _no_pairs(ax, f"no particle crossed the line at inflow {inflow:g} mm²/s in any case "
                      "(N_m = 0: flow.t_end_s too short, or flow.line_mm too far)")
        ax.set_title(f"Flow velocity at the line, inflow {inflow:g} mm²/s")
        _footer(fig, fl)
        _save(fig, stem)
        return
    ax.axhline(U_F_REFERENCE_M_S, color="0.5", ls=":", lw=1,
               label=f"{U_F_REFERENCE_M_S:g} m/s (droplet reference)")
    ax.set_xscale("log")
    decimal_log_ticks(ax, "x")
    place_labels(ax, xs, ys, texts, fontsize=7)
    ax.set_xlabel("initial particle distance l0 [mm]")
    ax.set_ylabel("x-velocity at the line [m/s]")
    ax.set_title(f"Flow velocity at the line, inflow {inflow:g} mm²/s (mean ± std over all seeds)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(**({} if ref is None else {"fontsize": 6, "loc": "lower right"}))
    _footer(fig, fl)
    _save(fig, stem)


FIG8_PAPER_L0_MM = (1.0, 4.254)  # the paper's Fig. 8 series, drawn first (its colours)


def fig8_l0s(fl):
    """The l0 that fig8 draws: every l0 of flow_stats with more than one inflow, the paper's
    two first, then the others from fine to coarse (a config with other flow cases shows them)."""
    l0 = fl.l0_mm.values
    many = [float(v) for v in np.unique(l0) if np.unique(fl.inflow_mm2_s.values[np.isclose(l0, v)]).size > 1]
    first = [v for v in FIG8_PAPER_L0_MM if any(np.isclose(v, m, rtol=1e-4) for m in many)]
    return first + [m for m in many if not any(np.isclose(m, f, rtol=1e-4) for f in first)]


def fig8(tables, stem, l0s=None):
    """Paper Fig. 8: line velocity against inflow per l0 (fig8_l0s); with the reference_flow
    table among `tables` (fig8_reference) the fine-resolution reference as a series of its own."""
    fl = _open(tables["flow_stats"])
    if l0s is None:
        l0s = fig8_l0s(fl)
    ref, ref_label = _reference_flow(tables)
    fig, ax = _figure()
    labels = ([], [], [], [])   # x, y, text, colour of every N_m label

    def series(q, m, s, nm, off, **kw):
        eb = ax.errorbar(q * off, m, yerr=s, **kw)
        colour = kw.get("color") or eb[0].get_color()
        for x, y, e, n in zip(q * off, m, s, nm, strict=True):
            for lst, v in zip(labels, (x, (y if np.isfinite(y) else 0) + e, f"{int(n)}", colour),
                              strict=True):
                lst.append(v)
        return eb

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
        eb = series(q, m, s, nm, off, fmt="-o", capsize=4, label=f"l0 = {l0:.3f} mm")
        if hard.any():
            ax.plot(q[hard] * off, m[hard], "o", ms=11, mfc="none", mec=eb[0].get_color())
    if ref is not None:
        q = ref.inflow_mm2_s.values
        order = np.argsort(q)
        m, s, nm = (a[order] for a in _flow_points(ref, slice(None)))
        series(q[order], m, s, nm, 1.0 + 0.02 * (len(l0s) - 1), ls="-", lw=1.2, label=ref_label,
               **REFERENCE_STYLE)
    if ref is not None:   # room below the bars for the longer legend, above them for N_m
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo - 0.25 * (hi - lo), hi + 0.06 * (hi - lo))
    place_labels(ax, *labels, fontsize=6)
    ax.set_xlabel("inflow [mm²/s]")
    ax.set_ylabel("x-velocity at the line [m/s]")
    ax.set_title("Flow velocity against inflow (mean ± std, numbers: N_m; ringed: not in Table 3)")
    ax.grid(alpha=0.3)
    if labels[0]:
        ax.legend(**({} if ref is None else {"fontsize": 6, "loc": "lower center", "ncol": 2}))
    else:   # a config whose flow cases give no l0 two inflows: say so rather than draw nothing
        _centre_note(ax, "no l0 with two or more inflows among the flow cases", fontsize=8)
    _footer(fig, fl)
    _save(fig, stem)


def drift_title(ds):
    """fig_drift's title, with the runs' slope angle (the table's angle_deg) where it has one."""
    angle = f" (alpha = {float(ds.attrs['angle_deg']):g} deg)" if "angle_deg" in ds.attrs else ""
    return f"Droplet velocity at the optimal k of each l0{angle}"


def fig_drift(tables, stem):
    """vx(t) per l0 at its optimal k, the terminal window shaded."""
    ds = _open(tables["drift"])
    fig, ax = _figure("double", 0.5)
    cmap = _pyplot().get_cmap("viridis")
    n = ds.sizes["l0_mm"]
    for i, l0 in enumerate(ds.l0_mm.values):
        d = ds.sel(l0_mm=l0)
        ax.plot(ds.time, d.vx, color=cmap(i / max(n - 1, 1)), lw=1,
                label=f"l0={l0:g} mm, k={float(d.k):.3g}: {float(d.terminal_velocity):.3f} m/s, "
                      f"change {100 * float(d.relative_change):+.1f} %")
    ax.axvspan(float(ds.window_start_s.min()), float(ds.window_end_s.max()), color="0.9", zorder=0,
               label="terminal window")
    ax.set(xlabel="time (s)", ylabel="droplet x-velocity (m/s)", title=drift_title(ds))
    ax.legend(loc="lower right")
    _footer(fig, ds)
    _save(fig, stem)


SE_KINDS = {"opt": ("o", "optimal k"), "theory": ("s", "eq. 18 k"), "refk": ("*", "reference k")}


def _centre_note(ax, text, fontsize=7):
    """A panel with nothing to draw says why, in its middle."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=fontsize,
            wrap=True)


def _no_pairs(ax, text):
    """A speed-against-error panel with nothing to compare (its log axes would be empty):
    linear axes, no ticks, the reason in the middle."""
    ax.set(xscale="linear", yscale="linear", xticks=[], yticks=[])
    _centre_note(ax, text)


def _se_droplets(ax, ds):
    xs, ys, texts, colors = [], [], [], []
    for kind, (marker, label) in SE_KINDS.items():
        # the finest run is the reference itself (error 0): it is named in the title instead
        sel = (ds.droplet_k_kind.values == kind) & (ds.droplet_rel_error.values != 0)
        if not sel.any():
            continue
        x = ds.droplet_wall_time_s.values[sel]
        y = np.maximum(np.abs(ds.droplet_rel_error.values[sel]) * 100, 1e-3)
        pts = ax.scatter(x, y, marker=marker, label=label)
        xs += list(x)
        ys += list(y)
        texts += [f"{v:g}" for v in ds.droplet_l0_mm.values[sel]]
        colors += [pts.get_facecolor()[0]] * int(sel.sum())
    ax.set(xscale="log", yscale="log", xlabel="wall time of one droplet run (s)",
           ylabel="|terminal velocity error| vs finest (%)",
           title=f"droplets vs l0 = {ds.attrs['finest_l0_mm']:g} mm "
                 f"({ds.attrs['finest_terminal_velocity_m_s']:.3f} m/s); labels: l0 (mm)")
    if xs:
        ax.legend()
    else:
        _no_pairs(ax, "no droplet run besides the finest")
    return xs, ys, texts, colors


def _se_dt(ax, ds):
    drawn = 0
    for l0 in np.unique(ds.dt_l0_mm.values):
        sel = ds.dt_l0_mm.values == l0
        dt = ds.dt_dt_s.values[sel]
        err = np.abs(ds.dt_rel_error.values[sel]) * 100
        st = ds.dt_stable.values[sel].astype(bool) & (err != 0)   # err 0: the smallest dt itself
        ax.plot(dt[st], np.maximum(err[st], 1e-3), "o-", label=f"l0 = {l0:g} mm")
        bad = ~ds.dt_stable.values[sel].astype(bool)
        if bad.any():
            ax.plot(dt[bad], np.full(bad.sum(), 1e2), "x", color="k")
        drawn += int(st.sum() + bad.sum())
    ax.set(xscale="log", yscale="log", xlabel="dt (s)", ylabel="|error| vs smallest dt (%)",
           title="time step (x: diverged)")
    if drawn:
        ax.legend()
    else:
        _no_pairs(ax, "needs two time steps at one l0 (speed_error.dt_s)")


def _se_flow(ax, ds):
    xs, ys, texts, colors = [], [], [], []
    if "flow_l0_mm" not in ds:
        ax.set_visible(False)
        return xs, ys, texts, colors
    dev = ds.flow_rel_deviation.values
    for q in np.unique(ds.flow_inflow_mm2_s.values):
        sel = (ds.flow_inflow_mm2_s.values == q) & np.isfinite(dev) & (dev != 0)
        x = ds.flow_wall_time_s.values[sel]
        y = np.maximum(np.abs(dev[sel]) * 100, 1e-3)
        pts = ax.scatter(x, y, label=f"Q = {q:g} mm²/s")
        xs += list(x)
        ys += list(y)
        texts += [f"{v:g}" for v in ds.flow_l0_mm.values[sel]]
        colors += [pts.get_facecolor()[0]] * int(sel.sum())
    ax.set(xscale="log", yscale="log", xlabel="wall time of one flow run (s)",
           ylabel="|mean line velocity deviation| vs finest l0 (%)", title="flow; labels: l0 (mm)")
    if xs:
        ax.legend()
    else:
        _no_pairs(ax, "needs two flow cases of different l0 at one inflow")
    return xs, ys, texts, colors


def fig_speed_error(tables, stem):
    """Wall time against |error|: droplets, the time step, the flow."""
    ds = _open(tables["speed_error"])
    fig, ax = _figure("double", 0.95, ncols=3)
    drop = _se_droplets(ax[0], ds)
    _se_dt(ax[1], ds)
    flow = _se_flow(ax[2], ds)
    for a in ax:
        decimal_log_ticks(a, "x")
        decimal_log_ticks(a, "y")
    fig.tight_layout()
    place_labels(ax[0], *drop, fontsize=6)
    place_labels(ax[2], *flow, fontsize=6)
    _footer(fig, ds)
    _save(fig, stem)


DTC_STYLE = {"either": dict(marker="o", color="k"), "per-step": dict(marker="s", color="tab:red"),
             "scaled": dict(marker="^", color="tab:blue")}


def fig_dt_convergence(tables, stem):
    """Terminal velocity against dt per l0: mean ± std over the starts, the relaxation per
    step and scaled (joined to the runs at and above the reference step); numbers: the
    most particles detached from the main cluster, where any."""
    from .study.dt_convergence import summarise, table_rows
    ds = _open(tables["dt_convergence"])
    summary = summarise(table_rows(ds))
    l0s = sorted({s["l0_mm"] for s in summary})
    fig, axes = _figure("double" if len(l0s) > 1 else "single", 0.75, ncols=max(len(l0s), 1),
                        sharey=True, squeeze=False)
    axes = axes[0]
    for ax, l0 in zip(axes, l0s, strict=False):
        sub = [s for s in summary if s["l0_mm"] == l0]
        both = [s for s in sub if s["relaxation"] == "either"]
        for mode, off in (("per-step", 0.97), ("scaled", 1.03)):
            pts = sorted(both + [s for s in sub if s["relaxation"] == mode], key=lambda s: s["dt_s"])
            dt = np.array([s["dt_s"] for s in pts])
            ax.errorbar(dt * np.where([s["relaxation"] == "either" for s in pts], 1.0, off),
                        [s["mean_m_s"] for s in pts], yerr=[s["std_m_s"] for s in pts], capsize=3,
                        ls="-", lw=1, label=f"relaxation {mode}", **DTC_STYLE[mode])
            for s in pts:
                if s["detached_max"] > 0 and s["relaxation"] == mode:
                    ax.annotate(f"{s['detached_max']}", (s["dt_s"] * off, s["mean_m_s"]), fontsize=6,
                                xytext=(3, -9), textcoords="offset points", color=DTC_STYLE[mode]["color"])
        ax.plot([s["dt_s"] for s in both], [s["mean_m_s"] for s in both], ls="none",
                **DTC_STYLE["either"])
        ax.axvline(float(ds.attrs.get("reference_dt_s", np.nan)), color="0.6", ls=":", lw=1)
        ax.set_xscale("log")
        decimal_log_ticks(ax, "x")
        ax.set_xlabel("time step dt [s]")
        ax.set_title(f"l0 = {l0:g} mm, k = {sub[0]['k']:g}, {len(sub[0]['velocities_m_s'])} starts")
    axes[0].set_ylabel("terminal velocity [m/s] (mean ± std over starts)")
    axes[0].legend(fontsize=6, title="numbers: most detached", title_fontsize=6)
    fig.suptitle("Terminal velocity against the time step (dotted: the reference step of the "
                 "scaled relaxation)")
    fig.tight_layout()
    _footer(fig, ds)
    _save(fig, stem)


DIM_STYLE = {2: dict(marker="o", color="tab:blue"), 3: dict(marker="^", color="tab:green")}


def fig_dims(tables, stem):
    """The optimal k in 2D beside 3D, each with its own eq. 18 line; right: k_opt over
    that line (1 where Mode C follows its eq. 18)."""
    ds = _open(tables["dims_compare"])
    fig, (a1, a2) = _figure("double", 0.75, ncols=2)
    l0 = ds.l0_mm.values
    x = np.geomspace(np.nanmin(l0) / 1.2, np.nanmax(l0) * 1.2, 50)
    for d in ds.dim.values:
        sub = ds.sel(dim=d)
        st = DIM_STYLE[int(d)]
        k = sub.k_opt.values
        a1.errorbar(l0, k, yerr=np.nan_to_num(sub.k_opt_std.values, nan=0.0), ls="none", capsize=3,
                    label=f"{int(d)}D k_opt", **st)
        coef = float(sub.theory_coefficient)
        a1.plot(x, coef * x ** 2, ls="--", color=st["color"], lw=1.0,
                label=f"{int(d)}D eq. 18: k = {coef:.2f} l0²")
        split = float(sub.split_l0_boundary)   # each fit drawn on its side of the data-driven split
        for m, ls in (("F", ":"), ("C", "-")):
            f = sub.sel(mode=m)
            xm = x if not np.isfinite(split) else (x[x <= 1.5 * split] if m == "F" else x[x >= split / 1.5])
            if int(f.fit_n) >= 2 and np.isfinite(float(f.fit_slope)):
                a1.plot(xm, float(f.fit_prefactor) * xm ** float(f.fit_slope), ls=ls, color=st["color"],
                        lw=0.8, alpha=0.7, label=f"{int(d)}D fit {m}: slope {float(f.fit_slope):.2f}, "
                                         f"R² {float(f.fit_r_squared):.3f}")
        a2.plot(l0, sub.theory_ratio.values, ls="-", label=f"{int(d)}D", **st)
    a2.axhline(1.0, color="k", lw=0.8)
    for a in (a1, a2):
        a.set_xscale("log")
        a.set_yscale("log")
        a.set_xlabel("initial particle distance l0 [mm]")
        decimal_log_ticks(a, "x")
        decimal_log_ticks(a, "y")
    a1.set_ylabel("optimal roughness parameter k")
    a2.set_ylabel("k_opt / (eq. 18 coefficient l0²)")
    a1.legend(fontsize=6)
    a2.legend()
    a1.set_title("Optimal k: 2D (the paper's study) beside 3D")
    a2.set_title("Mode C follows its own eq. 18 where the ratio is 1")
    fig.tight_layout()
    _footer(fig, ds)
    _save(fig, stem)


@dataclass(frozen=True)
class Figure:
    make: object                 # function (tables: {name: path}, stem)
    tables: tuple                # the tables (results/tables/<name>.nc) it reads
    category: str                # its place in the Snakemake report
    subcategory: str | None = None
    needs: str | None = None     # "shapes" / "flow" / "dims": made only when the config has them
    target: str = "all"          # the Snakemake target it belongs to


FIGURES = {
    "fig3": Figure(fig3, ("optimal_k", "mode_fits"), "Droplet", "optimal k"),
    "fig5": Figure(fig5, ("optimal_k", "mode_fits"), "Droplet", "optimal k"),
    "fig_search": Figure(fig_search, ("optimal_k", "optimal_k_runs"), "Droplet", "optimal k"),
    "fig_angle_k": Figure(fig_angle_k, ("angle_k",), "Droplet", "angle x k"),
    "fig4": Figure(fig4, ("shapes",), "Droplet", "shapes", needs="shapes"),
    "fig7": Figure(fig7, ("flow_stats",), "Flow", "flow", needs="flow"),
    "fig8": Figure(fig8, ("flow_stats",), "Flow", "flow", needs="flow"),
    "fig_drift": Figure(fig_drift, ("drift",), "Droplet", "terminal velocity"),
    "fig_dims": Figure(fig_dims, ("dims_compare",), "Droplet", "2D beside 3D", needs="dims"),
    # Figs. 7 and 8 with the fine-resolution reference flow beside them (target reference_flow:
    # the default study does not run the reference, so fig7 / fig8 do not read its table)
    "fig7_reference": Figure(fig7, ("flow_stats", "reference_flow"), "Flow", "flow against the reference",
                             needs="flow", target="reference_flow"),
    "fig8_reference": Figure(fig8, ("flow_stats", "reference_flow"), "Flow", "flow against the reference",
                             needs="flow", target="reference_flow"),
    "fig_speed_error": Figure(fig_speed_error, ("speed_error",), "Speed against error", target="speed_error"),
    "fig_dt_convergence": Figure(fig_dt_convergence, ("dt_convergence",), "Speed against error",
                                 "time step", target="dt_convergence"),
}


def make(name, tables, stem, **kwargs):
    """Figure `name` from {table name: path} into <stem>.png and <stem>.pdf, in the STYLE scheme."""
    with _pyplot().rc_context(STYLE):
        FIGURES[name].make(tables, stem, **kwargs)
