"""The droplet's terminal velocity against the time step, from several starts, with the
Poisson source's relaxation scaled below the reference step or the same at every dt.

    python -m mps.tools.dt_convergence --l0 0.5 --k 17.611 [--dt 5e-5,2.5e-5,1e-5]
        [--starts 4] [--perturb 0.02] [--t-end 2] [--modes per-step,scaled] [--reference-dt 5e-5]
        [--json]

Every (dt, mode, start) is one `run_droplet` of t_end seconds: start 0 is the exact
Table 2 layout, starts 1.. are displaced by up to `perturb` l0 (seeds 1..), as the study
repeats a bistable point. Modes: `per-step` is the default, the textbook's factor at
every dt (relaxation_reference_dt_s = 0); `scaled` takes relaxation_reference_dt_s =
--reference-dt (Table 1's step by default; params.effective_relaxation: below it the factor
is scaled by (dt / it)^2, so a density error makes the same pressure at every smaller
dt). At dt >= the reference step the two are the same run, made once. Printed per (dt,
mode): the terminal velocity of each start, their mean and standard deviation, the most
particles detached from the main cluster, the main cluster's wall-contact fraction
(README "Time step").
"""

import argparse
import json

import numpy as np

from .. import params as P

MODES = ("per-step", "scaled")


def reference_dt(mode, reference_dt_s):
    """relaxation_reference_dt_s of a mode: 0 per step, the reference step scaled."""
    return 0.0 if mode == "per-step" else reference_dt_s


def one_run(l0_mm, k, dt_s, mode, start, perturb_l0, t_end_s, reference_dt_s=P.TABLE1_DT_S):
    from ..api import run_droplet
    ds = run_droplet(l0_mm=l0_mm, k=k, t_end_s=t_end_s, dt_s=dt_s,
                     relaxation_reference_dt_s=reference_dt(mode, reference_dt_s),
                     perturb_l0=perturb_l0 if start else 0.0, seed=start)
    return {"dt_s": dt_s, "mode": mode, "start": start,
            "relaxation_effective": float(ds.attrs["param_relaxation_effective"]),
            "terminal_velocity_m_s": float(ds["terminal_velocity"]),
            "detached_max": int(ds["n_detached_max"]),
            "contact_fraction": float(ds["contact_fraction_terminal"]),
            "status": str(ds.attrs["status"]), "wall_time_s": float(ds["wall_time_s"])}


def plan(dts, modes, starts, reference_dt_s=P.TABLE1_DT_S):
    """(dt, mode, start) of every distinct run: at dt >= the reference step the modes
    coincide, so only the first mode asked for is run there."""
    out = []
    for dt in dts:
        for m, mode in enumerate(modes):
            if m > 0 and dt >= reference_dt_s:
                continue
            out += [(dt, mode, s) for s in range(starts)]
    return out


def summarise(rows, reference_dt_s=P.TABLE1_DT_S):
    """Per (dt, mode): the starts' velocities, mean, std (ddof 1), max detached, contact."""
    groups = {}
    for r in rows:
        groups.setdefault((r["dt_s"], r["mode"]), []).append(r)
    out = []
    for (dt, mode), rs in sorted(groups.items(), key=lambda kv: (-kv[0][0], kv[0][1])):
        u = np.array([r["terminal_velocity_m_s"] for r in sorted(rs, key=lambda r: r["start"])])
        out.append({"dt_s": dt, "mode": mode if dt < reference_dt_s else "either",
                    "relaxation_effective": rs[0]["relaxation_effective"],
                    "velocities_m_s": [round(float(v), 4) for v in u],
                    "mean_m_s": float(u.mean()), "std_m_s": float(u.std(ddof=1)) if len(u) > 1 else 0.0,
                    "detached_max": max(r["detached_max"] for r in rs),
                    "contact_fraction": float(np.mean([r["contact_fraction"] for r in rs])),
                    "statuses": sorted({r["status"] for r in rs})})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--l0", type=float, required=True, help="particle spacing in mm")
    ap.add_argument("--k", type=float, required=True, help="roughness parameter k")
    ap.add_argument("--dt", default="5e-5,2.5e-5,1e-5", help="time steps in s, comma-separated")
    ap.add_argument("--starts", type=int, default=4, help="starts per (dt, mode): the exact one "
                    "and starts-1 perturbed (default 4)")
    ap.add_argument("--perturb", type=float, default=0.02, help="perturbed starts' displacement, "
                    "in l0 (default 0.02)")
    ap.add_argument("--t-end", type=float, default=2.0, help="simulated time in s (default 2)")
    ap.add_argument("--modes", default="per-step,scaled", help="relaxation modes: per-step "
                    "(the solver's default) and/or scaled (default both)")
    ap.add_argument("--reference-dt", type=float, default=P.TABLE1_DT_S, help="the scaled "
                    "mode's reference step in s (default Table 1's 5e-5; at most the l0's "
                    "capillary limit, so below l0 = 0.166 mm give a smaller one)")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (default 1)")
    ap.add_argument("--json", action="store_true", help="print JSON (every run and the summary)")
    a = ap.parse_args(argv)
    try:
        dts = [float(x) for x in a.dt.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--dt must be comma-separated numbers in s, got {a.dt!r}")
    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        ap.error(f"--modes must name one or more of {', '.join(MODES)}, got {a.modes!r}")
    if not dts or min(dts) <= 0:
        ap.error(f"--dt must be positive time steps in s, got {a.dt!r}")
    if a.starts < 1 or a.jobs < 1:
        ap.error(f"--starts and --jobs must be >= 1, got {a.starts} and {a.jobs}")
    try:   # every parameter checked before any run
        from ..api import make_params
        for dt in dts:
            for mode in modes:
                P.validate(make_params(a.l0, a.k, dt_s=dt,
                                       relaxation_reference_dt_s=reference_dt(mode, a.reference_dt)))
        if not 0.0 <= a.perturb <= 0.3:
            raise P.ParameterError(f"perturb = {a.perturb!r} l0 is outside its valid range [0, 0.3] l0")
        if not a.t_end > 0:
            raise P.ParameterError(f"t_end = {a.t_end!r} s is outside its valid range (0, inf) s")
    except P.ParameterError as e:
        ap.error(str(e))
    runs = plan(dts, modes, a.starts, a.reference_dt)
    args = (a.perturb, a.t_end, a.reference_dt)
    if a.jobs > 1:
        from joblib import Parallel, delayed
        rows = Parallel(n_jobs=a.jobs)(delayed(one_run)(a.l0, a.k, dt, m, s, *args)
                                       for dt, m, s in runs)
    else:
        rows = [one_run(a.l0, a.k, dt, m, s, *args) for dt, m, s in runs]
    summary = summarise(rows, a.reference_dt)
    if a.json:
        print(json.dumps({"l0_mm": a.l0, "k": a.k, "t_end_s": a.t_end, "perturb_l0": a.perturb,
                          "reference_dt_s": a.reference_dt,
                          "runs": rows, "summary": summary}, indent=1))
        return 0
    print(f"l0 = {a.l0:g} mm, k = {a.k:g}, {a.t_end:g} s, {a.starts} starts "
          f"(perturbed by up to {a.perturb:g} l0)")
    print("| dt (s) | relaxation | factor | u per start (m/s) | mean ± std (m/s) | detached (max) "
          "| contact |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for s in summary:
        print(f"| {s['dt_s']:g} | {s['mode']} | {s['relaxation_effective']:.4g} | "
              f"{' / '.join(f'{v:.4f}' for v in s['velocities_m_s'])} | "
              f"{s['mean_m_s']:.4f} ± {s['std_m_s']:.4f} | {s['detached_max']} | "
              f"{s['contact_fraction']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
