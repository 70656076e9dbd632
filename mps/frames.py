"""Particle frames of a run (positions and velocities every frame_dt), for pictures.

FrameRecorder is an on_frame callback of Simulation.run: at each frame it keeps
every live particle (or those inside an x window) as float32 x, y, vx, vy and its
id. `variables()` gives them as a CF contiguous ragged array: dim `frame` (time,
particle count, start offset), dim `frame_particle` (all frames' particles one
after another), so a frame's particles are frame_particle[start : start + count].
A run with frames kept stores them beside its usual output (run_flow(frame_dt_s=...)).
"""

import numpy as np

FRAME_VARIABLES = ("frame_time", "frame_count", "frame_start", "frame_x", "frame_y", "frame_vx",
                   "frame_vy", "frame_id")


class FrameRecorder:
    """Collects frames; x_range_m (lo, hi) keeps only particles with lo <= x <= hi."""

    def __init__(self, x_range_m=None):
        if x_range_m is not None:
            lo, hi = (float(v) for v in x_range_m)
            if not hi > lo:
                raise ValueError(f"frame x range {x_range_m!r}: the end must exceed the start")
            x_range_m = (lo, hi)
        self.x_range_m = x_range_m
        self.times, self.counts, self.chunks = [], [], []

    def frame(self, sim, time_s):
        n = sim.n
        pos, vel = sim.pos[:n], sim.vel[:n]
        ids = getattr(sim, "ids", None)
        ids = np.arange(n, dtype=np.int64) if ids is None else ids[:n]
        keep = slice(None)
        if self.x_range_m is not None:
            keep = (pos[:, 0] >= self.x_range_m[0]) & (pos[:, 0] <= self.x_range_m[1])
        chunk = np.column_stack([pos[keep], vel[keep]]).astype(np.float32)
        self.times.append(float(time_s))
        self.counts.append(len(chunk))
        self.chunks.append((chunk, np.asarray(ids[keep], dtype=np.int64).copy()))

    def variables(self):
        """{name: (dims, array)} of the frames, for an xarray Dataset."""
        counts = np.asarray(self.counts, dtype=np.int64)
        start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        data = (np.concatenate([c for c, _ in self.chunks]) if self.chunks
                else np.zeros((0, 4), np.float32))
        ids = (np.concatenate([i for _, i in self.chunks]) if self.chunks
               else np.zeros(0, np.int64))
        out = {"frame_time": ("frame", np.asarray(self.times, dtype=np.float64)),
               "frame_count": ("frame", counts), "frame_start": ("frame", start)}
        for j, name in enumerate(("frame_x", "frame_y", "frame_vx", "frame_vy")):
            out[name] = ("frame_particle", data[:, j])
        out["frame_id"] = ("frame_particle", ids)
        return out


def frame_arrays(ds, i):
    """(x, y, vx, vy) of frame i of a dataset with frames (numpy arrays, m and m/s)."""
    s, c = int(ds.frame_start.values[i]), int(ds.frame_count.values[i])
    return tuple(ds[n].values[s:s + c] for n in ("frame_x", "frame_y", "frame_vx", "frame_vy"))
