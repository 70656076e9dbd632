"""Figures of the flow against the reference, made only from the tables.

fig_flow_distributions: per inflow, the crossing-velocity distribution of the
reference (l0 = 0.2 mm) beside each coarse resolution, with the Wasserstein-1
distance. fig_flow_regime: mean +- std against inflow per resolution, the
laminar film's Q^(2/3), and what crosses (fraction of one-layer clusters).
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mps.figures import open_table, save_png_pdf  # noqa: E402
from mps.process import freeze_long_lived, quiet_interrupt  # noqa: E402

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("flow_reference_figures.py")  # Ctrl-C: one line and exit 130, no traceback

COLOURS = {0.2: "black", 0.5: "tab:blue", 1.0: "tab:orange", 4.254: "tab:red"}


def _colour(l0):
    return COLOURS.get(round(float(l0), 3), "tab:green")


def fig_distributions(reference, regime, versus, png, pdf):
    qs = sorted(set(np.round(reference.inflow_mm2_s.values, 3).tolist()))
    fig, axes = plt.subplots(1, len(qs), figsize=(3.4 * len(qs), 4.2), sharey=True, squeeze=False)
    centres = reference.velocity_bin.values
    width = centres[1] - centres[0]
    for ax, q in zip(axes[0], qs, strict=True):
        cases = [(reference, i) for i in range(reference.sizes["case"])
                 if round(float(reference.inflow_mm2_s[i]), 3) == q]
        cases += [(regime, i) for i in range(regime.sizes["case"])
                  if round(float(regime.inflow_mm2_s[i]), 3) == q
                  and round(float(regime.l0_mm[i]), 3) != round(float(reference.l0_mm[0]), 3)]
        for tab, i in cases:
            l0 = float(tab.l0_mm[i])
            h = tab.velocity_histogram.values[i].astype(float)
            if h.sum() == 0:
                continue
            dens = h / (h.sum() * width)
            w1 = ""
            sel = (np.round(versus.l0_mm.values, 3) == round(l0, 3)) & (
                np.round(versus.inflow_mm2_s.values, 3) == q)
            if sel.any():
                w1 = f", W1 {1e3 * float(versus.wasserstein1_m_s.values[sel][0]):.0f} mm/s"
            ax.step(centres, dens, where="mid", color=_colour(l0), lw=1.4 if l0 > 0.25 else 2.2,
                    label=f"l0 {l0:g} mm (N={int(tab.n_m[i])}{w1})")
        ax.set_title(f"Q = {q:g} mm$^2$/s", fontsize=9)
        ax.set_xlabel("x-velocity at the line (m/s)")
        ax.set_xlim(0.0, 1.2)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.22), frameon=False)
    axes[0][0].set_ylabel("probability density (s/m)")
    axes[0][0].set_yscale("log")
    fig.suptitle("Crossing velocities: reference (l0 = 0.2 mm, black) and coarse resolutions",
                 fontsize=10)
    fig.tight_layout()
    save_png_pdf(fig, png, pdf, table=versus)


def fig_regime(regime, exponents, png, pdf):
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    l0s = sorted(set(np.round(regime.l0_mm.values, 3).tolist()))
    for l0 in l0s:
        sel = np.round(regime.l0_mm.values, 3) == l0
        q = regime.inflow_mm2_s.values[sel]
        order = np.argsort(q)
        q = q[order]
        m = regime.vx_mean.values[sel][order]
        s = regime.vx_std.values[sel][order]
        lab = f"l0 {l0:g} mm, k {float(regime.k.values[sel][0]):.4g}"
        a.errorbar(q, m, yerr=s, color=_colour(l0), marker="o", ms=4, capsize=3, label=lab)
        b.plot(q, regime.one_layer_fraction.values[sel][order], color=_colour(l0), marker="o", ms=4,
               label=lab)
        if l0 in np.round(exponents.l0_mm.values, 3):
            cap = float(exponents.one_layer_capacity_mm2_s.sel(l0_mm=l0, method="nearest"))
            if 50.0 < cap < 1500.0:
                a.axvline(cap, color=_colour(l0), ls=":", lw=1)
    qq = np.geomspace(60, 1200, 50)
    h = (3e-6 * qq * 1e-6 / (9.8 * np.sin(np.radians(50)))) ** (1 / 3)
    a.plot(qq, qq * 1e-6 / h, color="0.6", ls="--", label="laminar film (Nusselt), ~Q$^{2/3}$")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("inflow Q (mm$^2$/s)")
        ax.set_xticks([83.3, 167, 333, 700, 1000])
        ax.set_xticklabels(["83.3", "167", "333", "700", "1000"])
    a.set_ylabel("mean x-velocity at the line +- std (m/s)")
    a.set_title("Flow velocity against inflow (dotted: one-layer capacity u$_1$ l0)", fontsize=9)
    b.set_ylabel("fraction of crossings in one-layer clusters")
    b.set_ylim(-0.05, 1.05)
    b.set_title("What crosses: chains on the wall (1) or stacked droplets (0)", fontsize=9)
    a.legend(fontsize=7)
    fig.tight_layout()
    save_png_pdf(fig, png, pdf, table=regime)


def main(sm):
    reference = open_table(sm.input.reference)
    versus = open_table(sm.input.versus)
    regime = open_table(sm.input.regime)
    fig_distributions(reference, regime, versus, sm.output.distributions, sm.output.distributions_pdf)
    fig_regime(regime, open_table(sm.input.exponents), sm.output.regime, sm.output.regime_pdf)


if "snakemake" in globals():
    log = open(snakemake.log[0], "w")  # noqa: F821
    sys.stdout = sys.stderr = log
    main(snakemake)  # noqa: F821
