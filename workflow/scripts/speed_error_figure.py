"""Speed against error: wall time against |error| (droplets, flow) and the dt study."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from mps.provenance import atomic_path  # noqa: E402

sm = snakemake  # noqa: F821
ds = xr.open_dataset(sm.input[0])
fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
marks = {"opt": "o", "theory": "s", "refk": "*"}
for kind, m in marks.items():
    # the finest run is the reference itself (error 0): it is named in the title instead
    sel = (ds.droplet_k_kind.values == kind) & (ds.droplet_rel_error.values != 0)
    if sel.any():
        err = np.abs(ds.droplet_rel_error.values[sel]) * 100
        ax[0].scatter(ds.droplet_wall_time_s.values[sel], np.maximum(err, 1e-3), marker=m,
                      label={"opt": "optimal k", "theory": "eq. 18 k", "refk": "reference k"}[kind])
        for x, y, l0 in zip(ds.droplet_wall_time_s.values[sel], np.maximum(err, 1e-3),
                            ds.droplet_l0_mm.values[sel], strict=True):
            ax[0].annotate(f"{l0:g}", (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
ax[0].set(xscale="log", yscale="log", xlabel="wall time of one droplet run (s)",
          ylabel="|terminal velocity error| vs finest (%)",
          title=f"droplets vs l0 = {ds.attrs['finest_l0_mm']:g} mm "
                f"({ds.attrs['finest_terminal_velocity_m_s']:.3f} m/s)")
ax[0].legend(fontsize=8)
for l0 in np.unique(ds.dt_l0_mm.values):
    sel = ds.dt_l0_mm.values == l0
    dt = ds.dt_dt_s.values[sel]
    err = np.abs(ds.dt_rel_error.values[sel]) * 100
    st = ds.dt_stable.values[sel].astype(bool) & (err != 0)   # err 0: the smallest dt itself
    ax[1].plot(dt[st], np.maximum(err[st], 1e-3), "o-", label=f"l0 = {l0:g} mm")
    bad = ~ds.dt_stable.values[sel].astype(bool)
    if bad.any():
        ax[1].plot(dt[bad], np.full(bad.sum(), 1e2), "x", color="k")
ax[1].set(xscale="log", yscale="log", xlabel="dt (s)", ylabel="|error| vs smallest dt (%)",
          title="time step (x: diverged)")
ax[1].legend(fontsize=8)
if "flow_l0_mm" in ds:
    for q in np.unique(ds.flow_inflow_mm2_s.values):
        sel = (ds.flow_inflow_mm2_s.values == q) & np.isfinite(ds.flow_rel_deviation.values) & (
            ds.flow_rel_deviation.values != 0)
        ax[2].scatter(ds.flow_wall_time_s.values[sel],
                      np.maximum(np.abs(ds.flow_rel_deviation.values[sel]) * 100, 1e-3),
                      label=f"Q = {q:g} mm2/s")
        for x, y, l0 in zip(ds.flow_wall_time_s.values[sel],
                            np.maximum(np.abs(ds.flow_rel_deviation.values[sel]) * 100, 1e-3),
                            ds.flow_l0_mm.values[sel], strict=True):
            ax[2].annotate(f"{l0:g}", (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax[2].set(xscale="log", yscale="log", xlabel="wall time of one flow run (s)",
              ylabel="|mean line velocity deviation| vs finest l0 (%)", title="flow")
    ax[2].legend(fontsize=8)
fig.tight_layout()
for out in (sm.output.png, sm.output.pdf):
    tmp = atomic_path(out)
    fmt = "png" if str(out).endswith(".png") else "pdf"
    fig.savefig(tmp, format=fmt, dpi=130,
                metadata={"Title": "speed against error"} if fmt == "pdf" else None)
    import os
    os.replace(tmp, out)
