"""The droplet's terminal velocity against the time step, from several starts, with the
Poisson source's relaxation per step or scaled below a reference step.

    python -m mps.tools.dt_convergence --l0 0.5 --k 17.611 [--dt 5e-5,2.5e-5,1e-5]
        [--starts 4] [--perturb 0.02] [--t-end 2] [--modes per-step,scaled]
        [--reference-dt 5e-5] [--dim 2] [--jobs 2] [--json]
    python -m mps.tools.dt_convergence --table results/tables/dt_convergence.nc

The runs are mps.study.dt_convergence's (the Snakemake target `dt_convergence` makes the
same runs for the archive's table): start 0 the exact Table 2 layout, starts 1..
displaced by up to `perturb` l0. Modes: `per-step`, the solver's default, the textbook's
factor at every dt (relaxation_reference_dt_s = 0); `scaled`, relaxation_reference_dt_s =
--reference-dt (params.effective_relaxation: below it the factor is scaled by
(dt / it)^2, so a density error makes the same pressure at every smaller dt). At dt >=
the reference step the two are one run ("either"). Printed per (dt, mode): each start's
terminal velocity, their mean and standard deviation, the most particles detached from
the main cluster, the main cluster's wall-contact fraction (README "Time step"). With
--table: the same summary of an archived table, no run.
"""

import argparse
import json

from .. import params as P
from ..study import dt_convergence as D


def _one(l0, k, dt, mode, start, perturb, t_end, reference_dt, dim):
    return D.row(D.run(l0, k, dt, mode, start, perturb, t_end, reference_dt, dim=dim))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--l0", type=float, help="particle spacing in mm")
    ap.add_argument("--k", type=float, help="roughness parameter k")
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
    ap.add_argument("--dim", type=int, default=2, help="2 (default) or 3 (a sphere on the plane)")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (default 1)")
    ap.add_argument("--table", default=None, metavar="FILE",
                    help="summarise this dt_convergence table instead of running")
    ap.add_argument("--json", action="store_true", help="print JSON (every run and the summary)")
    a = ap.parse_args(argv)
    if a.table is not None:
        import xarray as xr
        try:
            with xr.open_dataset(a.table) as ds:
                rows = D.table_rows(ds.load())
        except (OSError, ValueError, KeyError) as e:
            ap.error(f"--table {a.table}: not a dt_convergence table ({e})")
        _print(a, rows)
        return 0
    if a.l0 is None or a.k is None:
        ap.error("--l0 and --k are required (or --table FILE)")
    try:
        dts = [float(x) for x in a.dt.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--dt must be comma-separated numbers in s, got {a.dt!r}")
    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in D.MODES]
    if bad or not modes:
        ap.error(f"--modes must name one or more of {', '.join(D.MODES)}, got {a.modes!r}")
    if not dts or min(dts) <= 0:
        ap.error(f"--dt must be positive time steps in s, got {a.dt!r}")
    if a.starts < 1 or a.jobs < 1:
        ap.error(f"--starts and --jobs must be >= 1, got {a.starts} and {a.jobs}")
    runs = D.plan(dts, modes, a.starts, a.reference_dt)
    try:   # every parameter checked before any run
        from ..api import make_params
        for dt, mode in {(dt, mode) for dt, mode, _s in runs}:   # once per (dt, mode), not per start
            P.validate(make_params(a.l0, a.k, dt_s=dt, dim=a.dim,
                                   relaxation_reference_dt_s=D.relaxation_reference(mode, a.reference_dt)))
        if not 0.0 <= a.perturb <= 0.3:
            raise P.ParameterError(f"perturb = {a.perturb!r} l0 is outside its valid range [0, 0.3] l0")
        if not a.t_end > 0:
            raise P.ParameterError(f"t_end = {a.t_end!r} s is outside its valid range (0, inf) s")
    except P.ParameterError as e:
        ap.error(str(e))
    args = (a.perturb, a.t_end, a.reference_dt, a.dim)
    if a.jobs > 1:
        from joblib import Parallel, delayed
        rows = Parallel(n_jobs=a.jobs)(delayed(_one)(a.l0, a.k, dt, m, s, *args) for dt, m, s in runs)
    else:
        rows = [_one(a.l0, a.k, dt, m, s, *args) for dt, m, s in runs]
    _print(a, rows)
    return 0


def _print(a, rows):
    summary = D.summarise(rows)
    if a.json:
        print(json.dumps({"runs": rows, "summary": summary}, indent=1))
    else:
        print(D.markdown(summary))


if __name__ == "__main__":
    raise SystemExit(main())
