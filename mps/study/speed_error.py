"""Speed against error: wall time against the error of the terminal velocity
(droplets, one row per l0 and choice of k), of the flow velocity, and the
effect of the time step. Rows come from the per-run files; this module only
tabulates them (the runs are `run_droplet` calls made by the workflow).

Errors are relative to the finest reference: the droplet at the finest l0
(finer than the paper's 0.2 mm) with the reference k; the flow at the finest
l0 of Table 3 at the same inflow; for the time step, the smallest dt at the
same l0.
"""

import numpy as np
import xarray as xr

from ..variables import finish_dataset

KINDS = ("opt", "theory", "refk")   # optimal k of that l0 / eq. 18 k / the reference's k


def droplet_k(kind, l0_mm, k_opt_of_l0, k_ref, theory_coef):
    if kind == "opt":
        return float(k_opt_of_l0)
    if kind == "theory":
        return float(theory_coef) * float(l0_mm) ** 2
    if kind == "refk":
        return float(k_ref)
    raise ValueError(f"unknown k kind {kind!r}")


def _row(ds):
    n = int(ds.n_particles)
    steps = int(ds.steps)
    return {
        "l0_mm": float(ds.attrs["param_l0_mm"]), "k": float(ds.attrs["param_k"]),
        "dt_s": float(ds.attrs["param_dt_s"]), "n_particles": n, "steps": steps,
        "particle_steps": n * steps, "wall_time_s": float(ds.wall_time_s),
        "terminal_velocity": float(ds.terminal_velocity),
        "status": str(ds.attrs["status"]), "k_kind": str(ds.attrs.get("k_kind", "")),
    }


def _flow_rows(flow_stats, flow_runs):
    """Per flow case: l0, inflow, mean line velocity, mean wall time of a seed, and the
    deviation from the finest l0 at the same inflow."""
    l0 = flow_stats.l0_mm.values
    q = flow_stats.inflow_mm2_s.values
    mean = flow_stats.vx_mean.values
    wall = []
    for l0_i, q_i in zip(l0, q, strict=True):
        w = [float(f.wall_time_s) for f in flow_runs
             if np.isclose(float(f.attrs["param_l0_mm"]), l0_i)
             and np.isclose(float(f.attrs["inflow_mm2_s"]), q_i)]
        wall.append(float(np.mean(w)) if w else np.nan)
    dev = []
    for l0_i, q_i, m_i in zip(l0, q, mean, strict=True):
        same_q = [(l, m) for l, qq, m in zip(l0, q, mean, strict=True) if np.isclose(qq, q_i)]
        l_f, m_f = min(same_q)
        dev.append((m_i - m_f) / m_f if l_f < l0_i else (0.0 if l_f == l0_i else np.nan))
    return {"l0_mm": l0, "inflow_mm2_s": q, "vx_mean": mean, "wall_time_s": wall, "rel_deviation": dev}


def _dt_errors(trows):
    """Terminal-velocity error of each dt run relative to the smallest stable dt at its l0."""
    err = []
    for r in trows:
        same = [q for q in trows if np.isclose(q["l0_mm"], r["l0_mm"]) and q["status"] == "ok"]
        base = min(same, key=lambda q: q["dt_s"]) if same else None
        err.append((r["terminal_velocity"] - base["terminal_velocity"]) / base["terminal_velocity"]
                   if base is not None and r["status"] == "ok" else np.nan)
    return err


DROPLET_COLUMNS = ("l0_mm", "k", "dt_s", "n_particles", "particle_steps", "wall_time_s", "terminal_velocity",
                   "k_kind", "status")
DT_COLUMNS = ("l0_mm", "dt_s", "k", "wall_time_s", "terminal_velocity", "steps", "status")


def speed_error_table(droplet_runs, dt_runs, flow_stats, flow_runs, finest_l0_mm, config=None):
    """Three groups of rows (dims droplet, dt_case, flow_case) in one Dataset."""
    drows = [_row(d) for d in droplet_runs]
    finest = [r for r in drows if np.isclose(r["l0_mm"], finest_l0_mm) and r["k_kind"] == "refk"]
    u_fine = finest[0]["terminal_velocity"] if finest else np.nan
    ds = xr.Dataset()
    for name in DROPLET_COLUMNS:
        ds[f"droplet_{name}"] = ("droplet", [r[name] for r in drows])
    ds["droplet_rel_error"] = ("droplet", [(r["terminal_velocity"] - u_fine) / u_fine for r in drows])
    ds.attrs["finest_l0_mm"] = float(finest_l0_mm)
    ds.attrs["finest_terminal_velocity_m_s"] = float(u_fine)
    trows = [_row(d) for d in dt_runs]
    for name in DT_COLUMNS:
        ds[f"dt_{name}"] = ("dt_case", [r[name] for r in trows])
    ds["dt_stable"] = ("dt_case", np.array([r["status"] == "ok" for r in trows], dtype="int8"),
                       {"flag_values": "0 1", "flag_meanings": "diverged stable"})
    ds["dt_rel_error"] = ("dt_case", _dt_errors(trows))
    if flow_stats is not None:
        for name, vals in _flow_rows(flow_stats, flow_runs).items():
            ds[f"flow_{name}"] = ("flow_case", vals)
    return finish_dataset(ds, "speed against error", config, context="speed_error")
