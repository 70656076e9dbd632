"""Drift figure: vx(t) per l0 at its optimal k, terminal window shaded."""
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import xarray as xr  # noqa: E402

from mps.provenance import atomic_path  # noqa: E402

sm = snakemake  # noqa: F821
ds = xr.open_dataset(sm.input[0])
fig, ax = plt.subplots(figsize=(8, 5))
cmap = plt.get_cmap("viridis")
n = ds.sizes["l0_mm"]
for i, l0 in enumerate(ds.l0_mm.values):
    d = ds.sel(l0_mm=l0)
    ax.plot(ds.time, d.vx, color=cmap(i / max(n - 1, 1)), lw=1,
            label=f"l0={l0:g} mm, k={float(d.k):.3g}: {float(d.terminal_velocity):.3f} m/s, "
                  f"change {100 * float(d.relative_change):+.1f} %")
w0 = float(ds.window_start_s.min())
w1 = float(ds.window_end_s.max())
ax.axvspan(w0, w1, color="0.9", zorder=0, label="terminal window")
ax.set(xlabel="time (s)", ylabel="droplet x-velocity (m/s)",
       title="Droplet velocity at the optimal k of each l0 (alpha = 50 deg)")
ax.legend(fontsize=7, loc="lower right")
fig.tight_layout()
for out in (sm.output.png, sm.output.pdf):
    tmp = atomic_path(out)
    fig.savefig(tmp, format="png" if str(out).endswith(".png") else "pdf", dpi=130)
    os.replace(tmp, out)
