"""Figures of the size-aware k, made only from its tables.

fig_size_reference: u_ref(D) against D (every start, the mean and its scatter).
fig_k_map: k_opt against l0 per D, with eq. 18's single-particle line per D.
fig_size_check: held-out sizes' error against l0 (constant vs size-aware k), and the
flow's mean line velocity against inflow with both models beside the reference.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mps.figures import open_table, save_png_pdf  # noqa: E402
from mps.k_map import u_ref_interpolant  # noqa: E402
from mps.process import freeze_long_lived, quiet_interrupt  # noqa: E402

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("size_k_figures.py")  # Ctrl-C: one line and exit 130, no traceback

sm = snakemake  # noqa: F821


def fig_reference(ref):
    fig, ax = plt.subplots(figsize=(4.6, 3.4))
    d = ref.diameter_mm.values
    for j in range(ref.sizes["seed"]):
        ax.plot(d, ref.start_velocity.values[:, j], "o", ms=3, color="0.6",
                label="each start" if j == 0 else None)
    held = ref.held_out.values.astype(bool)
    curve_only = ref.curve_only.values.astype(bool) if "curve_only" in ref else np.zeros_like(held)
    curve = u_ref_interpolant(d[~held], ref.u_ref.values[~held])
    dd = np.geomspace(d[~held].min(), d[~held].max(), 200)
    ax.plot(dd, [curve(x) for x in dd], "-", color="k", lw=0.8,
            label="the curve the size model follows\n(monotone cubic in log-log)")
    cal = ~held & ~curve_only
    ax.errorbar(d[cal], ref.u_ref.values[cal], yerr=ref.u_ref_std.values[cal], fmt="s", color="k",
                capsize=3, label="u_ref(D), calibrated (k searched)")
    if curve_only.any():
        ax.errorbar(d[curve_only], ref.u_ref.values[curve_only], yerr=ref.u_ref_std.values[curve_only],
                    fmt="o", color="k", mfc="none", capsize=3, label="u_ref(D), curve only")
    ax.errorbar(d[held], ref.u_ref.values[held], yerr=ref.u_ref_std.values[held], fmt="D", color="tab:red",
                mfc="none", capsize=3, label="u_ref(D), held out")
    ax.set_xscale("log")
    ax.set_xticks(d)
    ax.set_xticklabels([f"{v:g}" for v in d], rotation=60, fontsize=7)
    ax.minorticks_off()
    ax.set_xlabel("droplet diameter D (mm)")
    ax.set_ylabel("terminal velocity (m/s)")
    ax.set_title(f"reference: l0 = {ref.attrs['l0_mm']:g} mm, k = {ref.attrs['k']:.4g}", fontsize=9)
    ax.legend(fontsize=7, loc="center right")
    ax.grid(alpha=0.3)
    save_png_pdf(fig, sm.output.u_ref, sm.output.u_ref_pdf, table=ref)


def fig_map(km):
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    l0 = km.l0_mm.values
    colours = plt.cm.viridis(np.linspace(0, 0.9, km.sizes["diameter_mm"]))
    for j, d in enumerate(km.diameter_mm.values):
        k = km.k_opt.values[:, j]
        meth = km.method.values[:, j]
        c = colours[j]
        ok = np.isfinite(k)
        ax.plot(l0[ok], k[ok], "-", color=c, lw=1, label=f"D = {d:g} mm")
        single = meth == "single_particle"
        irregular = np.isin(km.search_status.values[:, j], ("irregular", "no_root"))
        ax.plot(l0[ok & ~single], k[ok & ~single], "o", color=c, ms=4)
        ax.plot(l0[single], k[single], "^", color=c, ms=6, mfc="none")
        ax.plot(l0[irregular], k[irregular], "x", color="tab:red", ms=7)
        ax.plot(l0, km.k_theory_single.values[:, j], ":", color=c, lw=0.8)
    ax.plot([], [], "k^", mfc="none", label="one particle: eq. 18")
    ax.plot([], [], "k:", lw=0.8, label="eq. 18 with u_ref(D)")
    ax.plot([], [], "x", color="tab:red", label="irregular search (or no root)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(l0)
    ax.set_xticklabels([f"{v:g}" for v in l0], rotation=60, fontsize=7)
    ax.minorticks_off()
    ax.set_xlabel("l0 (mm)")
    ax.set_ylabel("k_opt")
    ax.legend(fontsize=6.5, ncol=2, loc="upper left")
    ax.grid(alpha=0.3, which="both")
    save_png_pdf(fig, sm.output.k_map, sm.output.k_map_pdf, table=km)


def fig_check(chk, flow):
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.0, 3.6))
    style = {"constant": ("o--", "constant k"), "size": ("s-", "size-aware k")}
    colours = {d: c for d, c in zip(chk.diameter_mm.values, ("tab:blue", "tab:orange", "tab:green"),
                                    strict=False)}
    for m in chk.k_model.values:
        for d in chk.diameter_mm.values:
            c = chk.sel(k_model=m, diameter_mm=d)
            e = c.error_rel.values
            ok = np.isfinite(e)
            # bars: the scatter of the held-out droplet's own starts (none in an older table)
            bar = (100 * c.terminal_velocity_std.values / float(c.u_ref) if "terminal_velocity_std" in c
                   else np.zeros_like(e))
            a1.errorbar(chk.l0_mm.values[ok], 100 * e[ok], yerr=bar[ok], fmt=style[m][0],
                        color=colours.get(d, "k"), ms=4, capsize=2, lw=1,
                        label=f"D = {d:g} mm, {style[m][1]}")
    for d in chk.diameter_mm.values:
        ref = chk.sel(diameter_mm=d)
        tol = 100 * float(ref.within_scatter_tolerance) / float(ref.u_ref)
        a1.axhspan(-tol, tol, color=colours.get(d, "k"), alpha=0.08)
    a1.axhline(0, color="k", lw=0.6)
    a1.set_xscale("log")
    a1.set_xticks(chk.l0_mm.values)
    a1.set_xticklabels([f"{v:g}" for v in chk.l0_mm.values], rotation=60, fontsize=7)
    a1.minorticks_off()
    a1.set_xlabel("l0 (mm)")
    a1.set_ylabel("error of the terminal velocity against u_ref(D) (%)")
    lo, hi = a1.get_ylim()
    a1.set_ylim(lo, hi + 0.4 * (hi - lo))     # room above the lines for the legend
    a1.legend(fontsize=6.5, loc="upper center", ncol=2, title="constant k: the 4.8 mm droplet's k_opt",
              title_fontsize=6.5)
    a1.grid(alpha=0.3)
    l0_colour = {l0: c for l0, c in zip(sorted(set(np.round(flow.l0_mm.values, 3))),
                                         ("tab:blue", "tab:orange", "tab:red", "tab:green"), strict=False)}
    for m, mk in (("constant", "o--"), ("size", "s-")):
        for l0 in sorted(set(np.round(flow.l0_mm.values, 3))):
            sel = (flow.k_model.values == m) & (np.round(flow.l0_mm.values, 3) == l0)
            if not sel.any():
                continue
            q = flow.inflow_mm2_s.values[sel]
            o = np.argsort(q)
            a2.plot(q[o], flow.vx_mean.values[sel][o], mk, ms=4, color=l0_colour[l0],
                    label=f"l0 = {l0:g} mm, {m} k")
    qs = flow.inflow_mm2_s.values
    o = np.argsort(qs)
    a2.plot(qs[o], flow.reference_vx_mean.values[o], "k*-", ms=8, label="reference (l0 = 0.2 mm)")
    a2.set_xlabel("inflow Q (mm$^2$/s)")
    a2.set_ylabel("mean crossing velocity at the line (m/s)")
    lo, hi = a2.get_ylim()
    a2.set_ylim(lo, hi + 0.45 * (hi - lo))     # room above the lines for the legend
    a2.legend(fontsize=6.5, loc="upper center", ncol=2)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    save_png_pdf(fig, sm.output.check, sm.output.check_pdf, table=chk)


fig_reference(open_table(sm.input.reference))
fig_map(open_table(sm.input.k_map))
fig_check(open_table(sm.input.check), open_table(sm.input.flow))
