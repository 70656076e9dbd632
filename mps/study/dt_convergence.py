"""The terminal velocity against the time step, from several starts, with the Poisson
source's relaxation per step (the paper's scheme) and scaled below a reference step
(params.effective_relaxation; README "Time step").

One run per (l0, dt, relaxation, start): start 0 the exact Table 2 layout, starts 1..
displaced by up to perturb_l0 l0 (seeds 1..), as the study repeats a bistable point. At
dt >= the reference step the two relaxations are the same run, made once and labelled
"either". The table `dt_convergence` has one row per run; `summarise` gives per (l0, dt,
relaxation) the starts' mean and spread (the README's tables, `python -m
mps.tools.dt_convergence --table results/tables/dt_convergence.nc`).
"""

import numpy as np

from .. import params as P

PER_STEP, SCALED, EITHER = "per-step", "scaled", "either"
MODES = (PER_STEP, SCALED)


def relaxation_reference(mode, reference_dt_s):
    """relaxation_reference_dt_s of a run: 0 per step (and 'either'), the reference scaled."""
    return reference_dt_s if mode == SCALED else 0.0


def plan(dts, modes, starts, reference_dt_s=P.TABLE1_DT_S):
    """(dt, relaxation, start) of every distinct run; at dt >= the reference step one run
    per start, labelled 'either'."""
    out = []
    for dt in dts:
        if dt >= reference_dt_s:
            out += [(dt, EITHER, s) for s in range(starts)]
            continue
        out += [(dt, mode, s) for mode in modes for s in range(starts)]
    return out


def stable_dts(l0_mm, dts):
    """The time steps of dts within the capillary limit at l0, the one that binds for a
    droplet with implicit friction (the viscous limit is 12 ms at 0.2 mm); the others are
    the stability suite's business, not a convergence study's. Plain arithmetic: the
    Snakefile asks it."""
    cap = P.capillary_limit_s(l0_mm * 1e-3)
    return [dt for dt in dts if dt <= cap]


def run(l0_mm, k, dt_s, mode, start, perturb_l0=0.02, t_end_s=P.T_END_S,
        reference_dt_s=P.TABLE1_DT_S, sample_dt_s=P.SAMPLE_DT_S,
        terminal_window_s=P.TERMINAL_WINDOW_S, numerics=None, dim=2):
    """One droplet of the study: the run_droplet Dataset, with its relaxation and start."""
    from ..api import run_droplet
    num = dict(numerics or {}, relaxation_reference_dt_s=relaxation_reference(mode, reference_dt_s))
    ds = run_droplet(l0_mm, k, t_end_s=t_end_s, dt_s=dt_s, sample_dt_s=sample_dt_s,
                     terminal_window_s=terminal_window_s,
                     perturb_l0=perturb_l0 if start else 0.0, seed=int(start), dim=dim, **num)
    ds.attrs.update({"relaxation_mode": mode, "start": int(start),
                     "reference_dt_s": float(reference_dt_s)})
    return ds


def row(ds):
    """One run's row of the table."""
    return {"l0_mm": float(ds.attrs["param_l0_mm"]), "k": float(ds.attrs["param_k"]),
            "dt_s": float(ds.attrs["param_dt_s"]), "relaxation": str(ds.attrs["relaxation_mode"]),
            "start": int(ds.attrs["start"]),
            "relaxation_effective": float(ds.attrs["param_relaxation_effective"]),
            "terminal_velocity": float(ds["terminal_velocity"]),
            "n_detached_max": int(ds["n_detached_max"]),
            "contact_fraction_terminal": float(ds["contact_fraction_terminal"]),
            "status": str(ds.attrs["status"]), "wall_time_s": float(ds["wall_time_s"])}


COLUMNS = ("l0_mm", "k", "dt_s", "relaxation", "start", "relaxation_effective", "terminal_velocity",
           "n_detached_max", "contact_fraction_terminal", "status", "wall_time_s")


def dt_convergence_table(runs, config=None):
    """The table: one row (dim run) per run Dataset, sorted by l0, then dt from large to
    small, relaxation, start."""
    import xarray as xr

    from ..variables import finish_dataset
    rows = sorted((row(ds) for ds in runs),
                  key=lambda r: (r["l0_mm"], -r["dt_s"], r["relaxation"], r["start"]))
    ds = xr.Dataset({c: ("run", [r[c] for r in rows]) for c in COLUMNS})
    if config is not None:
        sec = config.get("dt_convergence") or {}
        ds.attrs.update({"reference_dt_s": float(sec.get("reference_dt_s", P.TABLE1_DT_S)),
                         "perturb_l0": float(sec.get("perturb_l0", 0.0))})
    return finish_dataset(ds, "terminal velocity against the time step", config,
                          context="dt_convergence", sources=runs)


def summarise(rows):
    """Per (l0, dt, relaxation), in that order (dt from large to small): the starts'
    velocities, mean, std (ddof 1), most detached, mean contact, statuses."""
    groups = {}
    for r in rows:
        groups.setdefault((r["l0_mm"], r["dt_s"], r["relaxation"]), []).append(r)
    out = []
    for (l0, dt, mode), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], -kv[0][1], kv[0][2])):
        rs = sorted(rs, key=lambda r: r["start"])
        u = np.array([r["terminal_velocity"] for r in rs])
        out.append({"l0_mm": l0, "k": rs[0]["k"], "dt_s": dt, "relaxation": mode,
                    "relaxation_effective": rs[0]["relaxation_effective"],
                    "velocities_m_s": [round(float(v), 4) for v in u],
                    "mean_m_s": float(u.mean()), "std_m_s": float(u.std(ddof=1)) if len(u) > 1 else 0.0,
                    "detached_max": max(r["n_detached_max"] for r in rs),
                    "contact_fraction": float(np.mean([r["contact_fraction_terminal"] for r in rs])),
                    "statuses": sorted({r["status"] for r in rs})})
    return out


def table_rows(ds):
    """The rows of a dt_convergence table (for summarise)."""
    return [{c: (ds[c].values[i].item() if hasattr(ds[c].values[i], "item") else ds[c].values[i])
             for c in COLUMNS} for i in range(ds.sizes["run"])]


def markdown(summary):
    """The summary as the README's tables, one per l0."""
    lines = []
    for l0 in sorted({s["l0_mm"] for s in summary}):
        sub = [s for s in summary if s["l0_mm"] == l0]
        lines += [f"l0 = {l0:g} mm, k = {sub[0]['k']:g}:", "",
                  "| dt (s) | relaxation | factor | u per start (m/s) | mean ± std (m/s) "
                  "| detached (max) | contact |", "| --- | --- | --- | --- | --- | --- | --- |"]
        lines += [f"| {s['dt_s']:g} | {s['relaxation']} | {s['relaxation_effective']:.4g} | "
                  f"{' / '.join(f'{v:.4f}' for v in s['velocities_m_s'])} | "
                  f"{s['mean_m_s']:.4f} ± {s['std_m_s']:.4f} | {s['detached_max']} | "
                  f"{s['contact_fraction']:.2f} |" for s in sub]
        lines.append("")
    return "\n".join(lines)
