"""What the flow's ejected particles are: numerical kicks or splashes at the water's own speed.

    python -m mps.tools.ejections --l0 0.5 --k 19 --inflow 1000 --seed 0 [--t-end 2]
        [--out FILE.nc] [--history-ms 20] [--follow ID,...] [mps flow's numerics flags]
    snakemake --workflow-profile workflow/profiles/default flow_ejections   (table flow_ejections)

A flow run counts a particle as ejected (`ejections`, mps/scenes/flow_compiled.py
mark_ejections) when it is faster than 1.41 m/s (3 x 0.47) while detached, or ever higher
than the band (the inlet's top port + 10 mm, applied anywhere on the slope). Whether such
a particle was *kicked* (the paper's "ejected at high speed", Kushiya et al., section 4:
energy the method put in) or thrown off by water that already moved that fast, the count
cannot say. This tool runs the flow one step at a time (FlowSimulation.advance(1), the
same numbers as a whole run) and, for every particle at the step it is first flagged,
records:

- where and when (x, height above the wall, time since its creation);
- its speed, and the **energy bound**: the speed a frictionless slide from where it was
  created, at the inlet's speed u_in, would give it: sqrt(u_in^2 + 2 g (sin(a) dx - cos(a) dy)).
  More than 1 % faster than that (KICK_MARGIN; a free flight keeps its energy to rounding),
  it has energy gravity did not give it along its path: from the method (a kick), or from
  the water around it (pressure work moves energy between particles, so the bound is
  necessary for a kick, not proof of one; --follow shows which: a kick is a jump of tenths
  of a m/s in one step with a neighbour closer than l0); below it, the water could have
  carried it there;
- the water it left: the fastest and the mean speed of the particles within NEAR_L0 = 5 l0 at that
  step, and its own fastest speed over the previous `history-ms`.

It prints a summary, writes one entry per ejection to --out (netCDF), and with --follow
prints the given particles' largest single-step speed changes (with their pressure and
nearest particle) up to their flag. The flow is the one `mps flow` runs with the same
arguments (the column inlet, mps.params' defaults, the same numerics flags). Cost: one
Python call a step; the traced jobs of `snakemake flow_ejections` took 1.3-1.8 times the
loop time of the same runs in `flow_regime` (their benchmark files against its
wall_time_mean_s; not back to back).
"""

import argparse
import sys

import numpy as np

from . import params as P
from .api import make_params
from .scenes import flow_compiled as F
from .scenes.flow import FlowSimulation, validate_flow

KICK_MARGIN = 1.01  # above_energy_bound: speed > KICK_MARGIN x the bound
NEAR_L0 = 5.0       # "the water it left": the particles within NEAR_L0 l0 of it


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="python -m mps.tools.ejections", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--l0", type=float, required=True, help="particle spacing, mm")
    ap.add_argument("--k", type=float, required=True, help="roughness k")
    ap.add_argument("--inflow", type=float, required=True, help="inflow, mm^2/s")
    ap.add_argument("--seed", type=int, default=0, help="seed of the inlet schedule (default 0)")
    ap.add_argument("--t-end", type=float, default=P.T_END_S,
                    help="simulated time, s (default %(default)g)")
    ap.add_argument("--line-mm", type=float, default=P.FLOW_LINE_MM,
                    help="measurement line, mm down the slope (default %(default)g)")
    ap.add_argument("--angle", type=float, default=P.ALPHA_REFERENCE_DEG,
                    help="slope angle, degrees (default %(default)g)")
    ap.add_argument("--history-ms", type=float, default=20.0,
                    help="how far back each particle's own fastest speed is looked for (default 20)")
    ap.add_argument("--follow", default="", metavar="ID[,ID...]",
                    help="print, for these particle ids, the largest single-step speed changes "
                         "before their flag, with pressure and nearest particle")
    from .cli import _add_numerics
    _add_numerics(ap)  # the stabilisers and numerics of mps flow, the same flags
    ap.add_argument("--out", default=None,
                    help="netCDF file, one entry per ejected particle (default: none written)")
    return ap.parse_args(argv)


def energy_bound_m_s(u_in_m_s, g_m_s2, angle_deg, dx_m, dy_m):
    """Speed of a frictionless slide from (0, 0) at u_in to (dx, dy) on a slope of angle_deg
    (x down the slope, y away from the wall); 0 where the bound is negative."""
    a = np.radians(angle_deg)
    v2 = u_in_m_s ** 2 + 2.0 * g_m_s2 * (np.sin(a) * dx_m - np.cos(a) * dy_m)
    return np.sqrt(np.maximum(v2, 0.0))


def trace(l0_mm, k, inflow_mm2_s, seed, t_end_s=P.T_END_S, line_mm=P.FLOW_LINE_MM,
          angle_deg=P.ALPHA_REFERENCE_DEG, history_ms=20.0, follow=(), **numerics):
    """Run the flow `mps flow` would run and return (ejection records (dicts), the simulation);
    numerics: make_params keywords (dt_s=..., the stabilisers)."""
    p = make_params(l0_mm, k, angle_deg=angle_deg, **numerics)
    P.validate(p)  # the checks of mps flow: a clear error, nothing run, nothing written
    validate_flow(l0_mm, inflow_mm2_s, line_mm, P.FLOW_PORTS, P.FLOW_CLEARANCE_L0, t_end_s)
    sim = FlowSimulation(p, l0_mm * 1e-3, inflow_mm2_s * 1e-6, seed, t_end_s, line_mm * 1e-3)
    return trace_simulation(sim, int(round(t_end_s / p.numerics.dt_s)), history_ms, follow), sim


def _distances(pos, i):
    """Distance of every particle to particle i (2D: the flow scene)."""
    return np.hypot(pos[:, 0] - pos[i, 0], pos[:, 1] - pos[i, 1])


def trace_simulation(sim, steps, history_ms=20.0, follow=()):
    """Advance a FlowSimulation `steps` steps one at a time; one record per particle at the
    step the run first flags it as ejected. A particle's start (for the energy bound) is
    where it was after the step it appeared in. follow: ids whose every step is kept in
    sim.follow_history[id] (rows: time s, x mm, height mm, speed m/s, speed change since the
    step before m/s, pressure Pa, nearest particle in l0, flagged yet)."""
    p = sim.params
    angle_deg = p.physics.angle_deg
    l0_m = p.l0_m
    dt = p.numerics.dt_s
    hist = max(1, int(round(history_ms * 1e-3 / dt)))
    cap = sim.ids.shape[0]
    seen = np.zeros(cap, dtype=bool)
    born_step = np.full(cap, -1, dtype=np.int64)
    site = np.zeros((cap, 2))
    speed_ring = np.zeros((hist, cap))  # each id's speed over the last `hist` steps
    u_in = float(sim.layout["inlet_velocity_m_s"])
    g = p.physics.g_m_s2
    records = []
    sim.untraced = 0  # flagged in the step they left the domain (removed before they are seen)
    sim.follow_history = {int(f): [] for f in follow}
    last_v = {}
    for step in range(steps):
        before = int(sim.fstat[F.F_EJECTED])
        if not sim.advance(1):
            break
        n = sim.n
        ids = sim.ids[:n]
        vel = sim.vel[:n]
        pos = sim.pos[:n]
        speed = np.hypot(vel[:, 0], vel[:, 1])
        new_born = born_step[ids] < 0
        if new_born.any():
            born_step[ids[new_born]] = step
            site[ids[new_born]] = pos[new_born]
        flagged = sim.ejected[ids] & ~seen[ids]
        for i in np.flatnonzero(flagged):
            pid = int(ids[i])
            seen[pid] = True
            d = _distances(pos, i)
            near = (d < NEAR_L0 * l0_m) & (d > 0.0)
            bound = float(energy_bound_m_s(u_in, g, angle_deg, pos[i, 0] - site[pid, 0],
                                           pos[i, 1] - site[pid, 1]))
            records.append({
                "id": pid, "time_s": (step + 1) * dt, "age_s": (step - born_step[pid]) * dt,
                "x_mm": pos[i, 0] * 1e3, "height_mm": pos[i, 1] * 1e3,
                "speed_m_s": float(speed[i]), "vx_m_s": float(vel[i, 0]), "vy_m_s": float(vel[i, 1]),
                "energy_bound_m_s": bound, "above_energy_bound": bool(speed[i] > KICK_MARGIN * bound),
                "near_n": int(near.sum()),
                "near_speed_max_m_s": float(speed[near].max()) if near.any() else np.nan,
                "near_speed_mean_m_s": float(speed[near].mean()) if near.any() else np.nan,
                "own_speed_max_before_m_s": float(speed_ring[:, pid].max()),
            })
        sim.untraced += int(sim.fstat[F.F_EJECTED]) - before - int(flagged.sum())
        for fid, rows in sim.follow_history.items():
            w = np.flatnonzero(ids == fid)
            if len(w) == 0:
                continue
            i = w[0]
            d = _distances(pos, i)
            d[i] = np.inf
            v = vel[i].copy()
            dv = float(np.hypot(*(v - last_v[fid]))) if fid in last_v else 0.0
            last_v[fid] = v
            rows.append(((step + 1) * dt, pos[i, 0] * 1e3, pos[i, 1] * 1e3, float(speed[i]), dv,
                         float(sim.press[i]), float(d.min() / l0_m) if n > 1 else np.inf,
                         float(sim.ejected[fid])))
        speed_ring[step % hist, ids] = speed  # after the records: "before" excludes now
    return records


def summary(records):
    """Counts and medians of the ejection records, as text lines."""
    n = len(records)
    if n == 0:
        return ["ejections: 0"]
    sp = np.array([r["speed_m_s"] for r in records])
    bound = np.array([r["energy_bound_m_s"] for r in records])
    above = int(np.sum([r["above_energy_bound"] for r in records]))
    near_max = np.array([r["near_speed_max_m_s"] for r in records])
    own = np.array([r["own_speed_max_before_m_s"] for r in records])
    x = np.array([r["x_mm"] for r in records])
    h = np.array([r["height_mm"] for r in records])
    finite = np.isfinite(near_max)
    near_med = np.median(near_max[finite]) if finite.any() else np.nan
    lines = [
        f"ejections: {n}; above the energy bound (kicked): {above}",
        f"speed m/s: median {np.median(sp):.3f}, max {sp.max():.3f}; energy bound median "
        f"{np.median(bound):.3f}; speed / bound median {np.median(sp / bound):.3f}, "
        f"max {np.max(sp / bound):.3f}",
        f"x mm: {x.min():.0f}-{x.max():.0f}; height mm: median {np.median(h):.2f}, max {h.max():.2f}",
        f"fastest particle within {NEAR_L0:g} l0 (m/s): median {near_med:.3f}"
        f" ({int(finite.sum())} with one); ejected faster than all of them: "
        f"{int(np.sum(sp[finite] > near_max[finite]))}",
        f"own fastest speed in the history window, median {np.median(own):.3f} m/s: "
        f"{int(np.sum(sp > own * 1.0001))} now faster than ever before in it",
    ]
    return lines


RECORD_VARIABLES = ("time_s", "age_s", "x_mm", "height_mm", "speed_m_s", "vx_m_s", "vy_m_s",
                    "energy_bound_m_s", "above_energy_bound", "near_n", "near_speed_max_m_s",
                    "near_speed_mean_m_s", "own_speed_max_before_m_s")


def run_dataset(l0_mm, k, inflow_mm2_s, seed, t_end_s=P.T_END_S, line_mm=P.FLOW_LINE_MM,
                angle_deg=P.ALPHA_REFERENCE_DEG, history_ms=20.0, **numerics):
    """One traced flow as a Dataset (dataset_of)."""
    records, sim = trace(l0_mm, k, inflow_mm2_s, seed, t_end_s, line_mm, angle_deg, history_ms,
                         **numerics)
    return dataset_of(records, sim, seed, t_end_s, line_mm, history_ms)


def dataset_of(records, sim, seed, t_end_s, line_mm, history_ms):
    """The records of a traced flow as a Dataset (dim `ejection`, variables
    `ejection_<field>`), with the run's own count, its flags' thresholds and the tool's
    settings as attributes."""
    import xarray as xr

    from .variables import finish_dataset
    data = {f"ejection_{f}": ("ejection", np.array([r[f] for r in records],
                                                   dtype=np.int8 if f == "above_energy_bound" else float))
            for f in RECORD_VARIABLES}
    data["ejection_id"] = ("ejection", np.array([r["id"] for r in records], dtype=np.int64))
    ds = xr.Dataset(data)
    lay = sim.layout
    p = sim.params
    ds.attrs.update({"l0_mm": p.l0_m * 1e3, "k": float(p.physics.k),
                     "inflow_mm2_s": sim.inflow_m2_s * 1e6,
                     "seed": int(seed), "t_end_s": float(t_end_s), "line_mm": float(line_mm),
                     "angle_deg": float(p.physics.angle_deg), "history_ms": float(history_ms),
                     "kick_margin": KICK_MARGIN, "run_ejections": int(lay["ejected"]),
                     "untraced": int(sim.untraced),
                     "eject_speed_m_s": float(lay["eject_speed_m_s"]),
                     "eject_height_m": float(lay["eject_height_m"]),
                     "inlet_velocity_m_s": float(lay["inlet_velocity_m_s"]),
                     "status": sim.status()[0], "time_s": float(sim.time_s)})
    return finish_dataset(ds, "Flow: what each ejected particle is (mps.ejections)",
                          params=p, writer="mps.ejections")


def _median(a):
    return float(np.median(a)) if len(a) else np.nan


def case_table(datasets):
    """Per case (l0, k, inflow) over its seeds: flagged particles, why (above the band, fast
    while detached), how many were kicked (above the energy bound), and their speeds."""
    import xarray as xr

    from .variables import finish_dataset
    if not datasets:
        raise ValueError("no traced runs: flow_reference.ejections needs cases and inflow_mm2_s")
    cases = {}
    for ds in datasets:
        key = (round(ds.attrs["l0_mm"], 3), round(ds.attrs["k"], 3), round(ds.attrs["inflow_mm2_s"], 3))
        cases.setdefault(key, []).append(ds)
    rows = []
    for key in sorted(cases):
        dss = cases[key]
        cat = {f: np.concatenate([d[f"ejection_{f}"].values for d in dss]) for f in RECORD_VARIABLES}
        band_m = dss[0].attrs["eject_height_m"]
        v_ej = dss[0].attrs["eject_speed_m_s"]
        high = cat["height_mm"] * 1e-3 > band_m
        ratio = cat["speed_m_s"] / cat["energy_bound_m_s"]
        n = len(cat["speed_m_s"])
        rows.append({
            "l0_mm": key[0], "k": key[1], "inflow_mm2_s": key[2], "runs": len(dss),
            "ejections_total": int(sum(d.attrs["run_ejections"] for d in dss)),
            "traced_total": n,
            "untraced_total": int(sum(d.attrs["untraced"] for d in dss)),
            "above_band_total": int(high.sum()),
            "fast_detached_total": int(np.sum(~high & (cat["speed_m_s"] > v_ej))),
            "kicked_total": int(np.sum(cat["above_energy_bound"] > 0)),
            "with_water_near_fraction": float(np.mean(cat["near_n"] > 0)) if n else np.nan,
            "ejection_speed_median_m_s": _median(cat["speed_m_s"]),
            "speed_over_bound_median": _median(ratio),
            "speed_over_bound_max": float(ratio.max()) if n else np.nan,
            "ejection_height_median_mm": _median(cat["height_mm"]),
            "ejection_x_min_mm": float(cat["x_mm"].min()) if n else np.nan,
        })
    case = np.arange(len(rows))
    ds = xr.Dataset({name: ("case", np.array([r[name] for r in rows])) for name in rows[0]},
                    coords={"case": case}) if rows else xr.Dataset()
    return finish_dataset(ds, "Flow: the ejected particles, kicked or splashed (mps.ejections)",
                          sources=datasets, context="flow_reference", writer="mps.ejections")


def follow_report(fid, rows, largest=8):
    """Text lines: a followed particle's largest single-step speed changes up to its flag."""
    if not rows:
        return [f"id {fid}: never in the domain"]
    h = np.array(rows)
    flagged = np.flatnonzero(h[:, 7] > 0)
    end = flagged[0] if len(flagged) else len(h) - 1
    out = [f"id {fid}: " + (f"flagged at t = {h[end, 0]:.4f} s, speed {h[end, 3]:.3f} m/s"
                            if len(flagged) else "never flagged") + "; largest speed changes in one step:"]
    for j in sorted(np.argsort(h[:end + 1, 4])[-largest:]):
        out.append(f"  t = {h[j, 0]:.5f} s, x = {h[j, 1]:.1f} mm, height {h[j, 2]:.2f} mm, speed "
                   f"{h[j, 3]:.3f} m/s, change {h[j, 4]:.3f} m/s, pressure {h[j, 5]:.0f} Pa, "
                   f"nearest particle {h[j, 6]:.2f} l0")
    return out


def records_of(ds):
    """The records (dicts) of a run_dataset."""
    n = ds.sizes.get("ejection", 0)
    out = []
    for i in range(n):
        r = {"id": int(ds.ejection_id[i])}
        for f in RECORD_VARIABLES:
            v = ds[f"ejection_{f}"].values[i]
            r[f] = bool(v) if f == "above_energy_bound" else (int(v) if f == "near_n" else float(v))
        out.append(r)
    return out


def main(argv=None):
    a = parse_args(sys.argv[1:] if argv is None else argv)
    from .cli import _numerics
    numerics = {"dt_s": a.dt, "theta_deg": a.theta, **_numerics(a)}
    try:
        if a.seed < 0:
            raise P.ParameterError(f"seed = {a.seed} is outside its valid range [0, inf)")
        P.check_range("--history-ms", a.history_ms, lo=0.0, lo_open=True, unit=" ms")
        if a.out is not None:
            from .provenance import check_writable
            check_writable(a.out)          # before the run, not after it
        try:
            follow = [int(x) for x in a.follow.split(",") if x.strip()]
        except ValueError:
            raise P.ParameterError(f"--follow {a.follow!r} must be particle ids, e.g. 12,387") from None
        records, sim = trace(a.l0, a.k, a.inflow, a.seed, a.t_end, a.line_mm, a.angle,
                             a.history_ms, follow, **numerics)
    except ValueError as e:  # a ParameterError, or --follow not a list of integers
        print(f"python -m mps.tools.ejections: error: {e}", file=sys.stderr)
        return 2
    ds = dataset_of(records, sim, a.seed, a.t_end, a.line_mm, a.history_ms)
    print(f"flow l0={a.l0} mm k={a.k} Q={a.inflow} mm2/s seed={a.seed}, {ds.attrs['time_s']:.3f} s, "
          f"status {ds.attrs['status']}: the run's own count {ds.attrs['run_ejections']}")
    for line in summary(records):
        print("  " + line)
    for fid, rows in sim.follow_history.items():
        print("  " + "\n  ".join(follow_report(fid, rows)))
    if a.out is not None:
        from .provenance import write_netcdf
        write_netcdf(ds, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
