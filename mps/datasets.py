"""The run outputs as xarray Datasets: a droplet's time series and terminal velocity,
a flow's line crossings and bookkeeping (the builders behind mps.api's run_droplet and
run_flow; metadata from mps.variables)."""

import numpy as np
import xarray as xr

from . import params as P
from .linefit import line_fit
from .scenes.droplet_observables import SAMPLE_FIELDS, SAMPLE_FIELDS_3D
from .variables import describe, finish_dataset

FLOW_SAMPLE_FIELDS = ("n_alive", "n_created", "n_crossed", "mean_vx")


# A droplet whose main cluster holds fewer than this fraction of its particles somewhere in the
# terminal window has broken apart: its terminal velocity is a fragment's (a 9.6 mm droplet at
# l0 = 0.5 mm, k = 17.6 ends as 86 of 290 particles), said in the file and by `mps droplet`.
BREAKUP_NOTE_FRACTION = 0.9
# what gives a run without a terminal velocity one (`mps droplet` puts its options' names in)
NO_VALUE_REMEDY = "a longer t_end or a shorter sample_dt"


def terminal_velocity(times, vx, window_s):
    """Mean of vx over the final window (t_end - window, t_end], and its drift.

    Returns (mean, drift_m_s2, window_start_s); drift is the least-squares
    slope of vx over the window, so |drift| * window / mean says how far from
    terminal the droplet still is.
    """
    t_end = times[-1]
    start = t_end - window_s
    sel = times > start + 1e-12
    if sel.sum() < 2:
        return float("nan"), float("nan"), start
    t = times[sel]
    v = vx[sel]
    slope = line_fit(t, v)[0]
    return float(v.mean()), float(slope), float(start)


def stepped_times(t_end_s, sample_dt_s, dt_s):
    """The run steps whole time steps (Simulation.run: round(t / dt) of them): where the end
    or the sample interval asked for is not a whole number of steps, the attributes say what
    was run (t_end_s_stepped, sample_dt_s_stepped) beside what was asked (t_end_s, sample_dt_s)."""
    out = {}
    for name, t in (("t_end_s", t_end_s), ("sample_dt_s", sample_dt_s)):
        n = max(1, int(round(t / dt_s)))
        if abs(n * dt_s - t) > 1e-9 * t:
            out[f"{name}_stepped"] = float(n * dt_s)
    return out


def main_cluster_k(sim):
    """The k of the main cluster's particles at the end of a run (size model)."""
    parent = sim.work.parent[:sim.n]
    if sim.n == 0:
        return float("nan")
    roots, counts = np.unique(parent, return_counts=True)
    main = roots[np.argmax(counts)]
    return float(np.mean(sim.particle_k()[parent == main]))


def droplet_dataset(sim, p, times, rows, t_end_s, sample_dt_s, terminal_window_s):
    status, div_step = sim.status()
    three = sim.cfg.dim == 3
    fields = SAMPLE_FIELDS_3D if three else SAMPLE_FIELDS
    window = P.terminal_window(terminal_window_s, t_end_s)
    vx = rows[:, SAMPLE_FIELDS.index("vx")]
    if status == "ok":
        u_term, drift, w_start = terminal_velocity(times, vx, window)
    else:
        u_term, drift, w_start = float("nan"), float("nan"), t_end_s - window
    n_det = rows[:, SAMPLE_FIELDS.index("n_detached")]
    contact = rows[:, SAMPLE_FIELDS.index("contact_fraction")]
    sel = times > w_start + 1e-12
    stats = sim.stats()
    data = {name: ("time", rows[:, idx]) for idx, name in enumerate(fields)}
    ds = xr.Dataset(data, coords={"time": ("time", times)})
    w_end = float(times[-1]) if len(times) else 0.0
    # how far from terminal: the change of vx across the window the drift implies, over u
    change = drift * (w_end - w_start) / u_term if np.isfinite(u_term) and u_term != 0 else float("nan")
    # how steady: the samples' spread about the mean, over u (a drift of zero can hide a
    # droplet that swings between two states, as on a wall near 90 deg)
    spread = (float(np.std(vx[sel]) / abs(u_term))
              if np.isfinite(u_term) and u_term != 0 and sel.sum() >= 2 else float("nan"))
    ds["terminal_velocity"] = ((), u_term, {
        "window_start_s": w_start, "window_end_s": w_end, "change_over_window": float(change),
        "spread_over_window": spread})
    if window < terminal_window_s:
        ds["terminal_velocity"].attrs["window_note"] = (
            f"the terminal window {terminal_window_s:g} s was cut to half the run ({window:g} s)")
    n_main = rows[sel, SAMPLE_FIELDS.index("n_main")]
    if status == "ok" and len(n_main) and sim.n:
        held = int(n_main.min())
        split = float(np.mean(n_main < BREAKUP_NOTE_FRACTION * sim.n))
        ds["terminal_velocity"].attrs["main_cluster_fraction_min"] = held / sim.n
        ds["terminal_velocity"].attrs["split_sample_fraction"] = split
        if split > 0.0:
            # a large droplet may split and join again many times (9.6 mm at l0 = 0.2 mm)
            ds["terminal_velocity"].attrs["breakup_note"] = (
                f"the droplet came apart in the terminal window: its main cluster held as few as "
                f"{held} of its {sim.n} particles ({100 * held / sim.n:.0f} %), below "
                f"{100 * BREAKUP_NOTE_FRACTION:.0f} % in {100 * split:.0f} % of the window's samples, "
                "and the terminal velocity is that cluster's (the time series n_main, n_detached "
                "say when)")
    if status == "ok" and not np.isfinite(u_term):
        # said in the file, not only by `mps droplet`: an API user reads a NaN without a why
        ds["terminal_velocity"].attrs["no_value_note"] = (
            f"the terminal window ({w_start:g}, {w_end:g}] s holds fewer than 2 samples, so no "
            f"terminal velocity: {NO_VALUE_REMEDY} gives one")
    ds["terminal_drift"] = ((), drift)
    ds["contact_fraction_terminal"] = ((), float(np.mean(contact[sel])) if sel.any() else np.nan)
    ds["n_particles"] = ((), sim.n)
    ds["n_detached_max"] = ((), int(n_det.max()) if len(n_det) else 0)
    if three:
        ds["volume_mm3"] = ((), sim.n * (p.l0_m * 1e3) ** 3)
    else:
        ds["volume_mm2"] = ((), sim.n * (p.l0_m * 1e3) ** 2)
    ds["steps"] = ((), stats["steps"])
    ds["wall_time_s"] = ((), sim.wall_time_s)
    ds["particle_steps_per_s"] = ((), sim.n * stats["steps"] / max(sim.wall_time_s, 1e-12))
    ds["cg_iterations_mean"] = ((), stats["cg_iterations_mean"])
    ds.attrs.update({
        "scene": "droplet",
        "t_end_s": float(t_end_s),
        "sample_dt_s": float(sample_dt_s),
        **stepped_times(t_end_s, sample_dt_s, p.numerics.dt_s),
        "terminal_window_s": float(window),
        "status": status,
        "diverged_step": -1 if div_step is None else div_step,
        "diverged_time_s": -1.0 if div_step is None else div_step * p.numerics.dt_s,
    })
    ds.attrs.update({f"stat_{k}": v for k, v in stats.items()})
    if three:
        ds.attrs["dim"] = 3
        return finish_dataset(ds, "MPS droplet sliding on an inclined plane (3D)", params=p,
                              writer="mps.api", context="droplet3d")
    return finish_dataset(ds, "MPS droplet sliding on an inclined wall", params=p, writer="mps.api")


def flow_dataset(sim, p, times, rows, l0_mm, inflow_mm2_s, seed, line_mm, t_end_s, dt_s, sample_dt_s,
                 k_table=None, k_attrs=None):
    """The Dataset of a finished flow run (sim: a mps.scenes.flow.FlowSimulation)."""
    from .scenes.flow_compiled import (
        F_CREATED,
        F_DEFERRED,
        F_EJECTED,
        F_FAST,
        F_MAX_QUEUE,
        F_QUEUE,
        F_REMOVED_END,
        F_REMOVED_OUT,
    )
    status, div_step = sim.status()
    cr = sim.crossings()
    ct, cid, cvx, cvy, ch = cr.t, cr.pid, cr.vx, cr.vy, cr.h
    fs = sim.fstat
    data = {name: ("time", rows[:, i]) for i, name in enumerate(FLOW_SAMPLE_FIELDS)}
    ds = xr.Dataset(data, coords={"time": ("time", times)})
    for name, arr in (("crossing_time", ct), ("crossing_id", cid), ("crossing_vx", cvx),
                      ("crossing_vy", cvy), ("crossing_height", ch),
                      ("crossing_cluster_size", cr.cluster_size),
                      ("crossing_cluster_top", cr.cluster_top)):
        ds[name] = ("crossing", arr)
    t_run = float(times[-1]) if len(times) else 0.0
    created = int(fs[F_CREATED])
    scalars = {
        "line_vx_mean": float(np.mean(cvx)) if len(cvx) else np.nan,
        "line_vx_std": float(np.std(cvx)) if len(cvx) else np.nan,
        "line_count": len(cvx),
        "created": created,
        "scheduled": int(np.sum(sim.sched_step < int(round(t_run / dt_s))))
        * sim.layout["particles_per_creation"],
        "alive": sim.n,
        "removed_end": int(fs[F_REMOVED_END]),
        "removed_out": int(fs[F_REMOVED_OUT]),
        "ejections": int(fs[F_EJECTED]),
        "fast_particles": int(fs[F_FAST]),
        "deferred": int(fs[F_DEFERRED]),
        "queue_end": int(fs[F_QUEUE]),
        "queue_max": int(fs[F_MAX_QUEUE]),
        "delivered_inflow_mm2_s": created * l0_mm ** 2 / t_run if t_run > 0 else np.nan,
        "steps": int(sim.counters[0]),
        "wall_time_s": sim.wall_time_s,
        "particle_steps_per_s": float(np.sum(rows[1:, 0])) * round(sample_dt_s / dt_s)
        / max(sim.wall_time_s, 1e-12),
    }
    for name, v in scalars.items():
        ds[name] = ((), v)
    if created != sim.n + int(fs[F_REMOVED_END]) + int(fs[F_REMOVED_OUT]):
        raise RuntimeError("flow bookkeeping: created != alive + removed")  # nothing lost
    ds.attrs.update({f"inlet_{kk}": v for kk, v in sim.layout.items()})
    if k_table is not None:
        from .roughness import k_of_size
        ds.attrs.update(k_attrs)
        ds["crossing_k"] = ("crossing", np.array([k_of_size(k_table, int(m)) for m in cr.cluster_size],
                                                 dtype=float))
        describe(ds)
    ds.attrs.update({
        "scene": "flow",
        "inflow_mm2_s": float(inflow_mm2_s), "seed": int(seed), "line_mm": float(line_mm),
        "t_end_s": float(t_end_s), "status": status,
        "diverged_step": -1 if div_step is None else div_step,
        **stepped_times(t_end_s, sample_dt_s, dt_s),
    })
    ds.attrs.update({f"stat_{kk}": v for kk, v in sim.stats().items()})
    return finish_dataset(ds, "MPS water flow on an inclined wall", params=p, writer="mps.api")
