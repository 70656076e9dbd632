"""A GIF of a flow run's frames (mps.frames): particles coloured by their x-velocity.

One row per view: the whole slope (heights stretched so that a droplet shows), then
each window (x range in mm) at true aspect, every particle a disc of diameter l0.
The title of each frame gives the time, the particles alive and the crossings of
the line so far with their mean velocity, all read from the run file. The GIF
carries its parameters, units and provenance as its comment, and beside it
<name>.json holds the same (atomic writes: a temporary file, then a rename).
"""

import json
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from .frames import frame_arrays  # noqa: E402
from .provenance import atomic_path, provenance_attrs, write_text  # noqa: E402

CMAP = "viridis"


class _GifWriter(PillowWriter):
    """PillowWriter that saves as GIF whatever the file name, with a comment."""

    def __init__(self, *args, comment="", **kwargs):
        super().__init__(*args, **kwargs)
        self.comment = comment

    def finish(self):
        self._frames[0].save(self.outfile, format="GIF", save_all=True,
                             append_images=self._frames[1:], duration=int(1000 / self.fps),
                             loop=0, comment=self.comment.encode()[:60000])


def _run_summary(ds):
    p = {k: float(ds.attrs[f"param_{k}"]) for k in ("l0_mm", "k", "angle_deg")}
    return {**p,
            "inflow_mm2_s": float(ds.attrs["inflow_mm2_s"]), "seed": int(ds.attrs["seed"]),
            "inlet": str(ds.attrs.get("inlet_inlet", "")), "line_mm": float(ds.attrs["line_mm"]),
            "t_end_s": float(ds.attrs["t_end_s"]), "status": str(ds.attrs["status"]),
            "frame_dt_s": float(ds.attrs["frame_dt_s"]), "frames": int(ds.sizes["frame"]),
            "line_vx_mean_m_s": float(ds.line_vx_mean), "line_vx_std_m_s": float(ds.line_vx_std),
            "line_count": int(ds.line_count), "wall_time_s": float(ds.wall_time_s),
            "particles_max": int(ds.frame_count.max()) if ds.sizes["frame"] else 0,
            "run_git_commit": str(ds.attrs.get("git_commit", "")),
            "run_created_utc": str(ds.attrs.get("created_utc", ""))}


def metadata(ds, source, windows_mm, vmax_m_s, fps, dpi):
    """The GIF's parameters, units and provenance (its comment and its .json sidecar)."""
    return {"what": "animation of a flow run: particles coloured by x-velocity (down the slope)",
            "source": str(source), "run": _run_summary(ds),
            "views": {"whole slope": "x 0 .. end of the slope (mm), height stretched",
                      "windows_mm": [[float(a), float(b)] for a, b in windows_mm]},
            "colour": {"variable": "frame_vx", "units": "m s-1", "vmin": 0.0, "vmax": float(vmax_m_s),
                       "cmap": CMAP},
            "units": {"x": "mm", "y": "mm (height above the wall)", "time": "s"},
            "fps": float(fps), "dpi": float(dpi), "provenance": provenance_attrs()}


def render_gif(ds, path, source="", windows_mm=((0, 30), (475, 505)), vmax_m_s=0.8, fps=10, dpi=80,
               width_in=8.0):
    """Write the GIF of dataset `ds` (a flow run with frames) to `path`; returns the metadata."""
    path = Path(path)
    meta = metadata(ds, source, windows_mm, vmax_m_s, fps, dpi)
    run = meta["run"]
    l0 = run["l0_mm"]
    x_end = 1e3 * float(ds.attrs.get("inlet_x_end_m", run["line_mm"] * 1e-3 + 0.01))
    n_frames = ds.sizes["frame"]
    frames = [frame_arrays(ds, i) for i in range(n_frames)]
    y_all = np.concatenate([f[1] for f in frames]) * 1e3 if n_frames else np.zeros(1)
    y_top = max(4.0 * l0, float(np.nanpercentile(y_all, 99.9)) + l0) if y_all.size else 4.0 * l0
    ct = ds.crossing_time.values
    cvx = ds.crossing_vx.values
    windows = [(float(a), float(b)) for a, b in windows_mm]
    heights = [1.2] + [max(0.5, width_in * y_top / (b - a)) for a, b in windows]
    fig, axes = plt.subplots(len(heights), 1, figsize=(width_in, sum(heights) + 1.2),
                             gridspec_kw={"height_ratios": heights}, squeeze=False,
                             layout="constrained")
    axes = axes[:, 0]
    norm = matplotlib.colors.Normalize(0.0, vmax_m_s)
    whole = axes[0]
    whole.set_xlim(-5, x_end)
    whole.set_ylim(0, y_top)
    whole.set_ylabel("y [mm]\n(stretched)")
    whole.axvline(run["line_mm"], color="r", ls="--", lw=0.8)
    whole.text(run["line_mm"], y_top, " line", color="r", fontsize=7, va="top")
    for a, b in windows:
        whole.axvspan(a, b, color="0.85", zorder=0)
    for ax, (a, b) in zip(axes[1:], windows, strict=True):
        ax.set_xlim(a, b)
        ax.set_ylim(0, y_top)
        ax.set_aspect("equal")
        ax.set_ylabel("y [mm]")
        if a <= run["line_mm"] <= b:
            ax.axvline(run["line_mm"], color="r", ls="--", lw=0.8)
    for ax in axes:
        ax.axhline(0, color="k", lw=1.5)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("x along the slope [mm] (down →)")
    empty = np.zeros((0, 2))
    scat = [ax.scatter(empty[:, 0], empty[:, 1], c=np.zeros(0), s=3.0, cmap=CMAP, norm=norm,
                       linewidths=0) for ax in axes]
    fig.colorbar(scat[0], ax=list(axes), location="right", shrink=0.8, label="x-velocity [m/s]")
    title = fig.suptitle("\n", fontsize=8)
    fig.canvas.draw()
    # a disc of diameter l0 in the true-aspect windows: its size in points, squared
    for ax, sc, (a, b) in zip(axes[1:], scat[1:], windows, strict=True):
        sc.set_sizes([(ax.get_window_extent().width * 72.0 / fig.dpi * l0 / (b - a)) ** 2])
    fig.set_layout_engine("none")   # the layout is fixed now: no layout pass per frame

    def draw(i):
        x, y, vx, _vy = frames[i]
        t = float(ds.frame_time.values[i])
        xy = np.column_stack([x * 1e3, y * 1e3])
        for sc in scat:
            sc.set_offsets(xy)
            sc.set_array(vx)
        done = ct <= t + 1e-12
        line = (f"{int(done.sum())} crossings, mean {cvx[done].mean():.3f} m/s" if done.any()
                else "no crossing yet")
        title.set_text(f"l0 = {l0:g} mm, k = {run['k']:.4g}, Q = {run['inflow_mm2_s']:g} mm²/s, "
                       f"{run['inlet']} inlet, seed {run['seed']}, slope {run['angle_deg']:g}°\n"
                       f"t = {t:.2f} s: {len(x)} particles; line at {run['line_mm']:g} mm: {line}")
        return [*scat, title]

    anim = FuncAnimation(fig, draw, frames=n_frames, blit=False)
    tmp = atomic_path(path)
    try:
        anim.save(tmp, writer=_GifWriter(fps=fps, comment=json.dumps(meta, default=str)), dpi=dpi)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
        plt.close(fig)
    write_text(json.dumps(meta, indent=1, default=str) + "\n", path.with_name(path.name + ".json"))
    return meta
