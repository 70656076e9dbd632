"""Run a list of cases in parallel (joblib) and build the tables the workflow writes."""

from pathlib import Path

import numpy as np

from .cases import DropletCase, FlowCase, SearchCase, param_l0
from .fits import mode_fits_table
from .runs import run_droplet_case, run_flow_case, warmup
from .search import run_search
from .tables import angle_k_table, flow_table, optimal_k_table, shapes_table


def run_case(case, cache_dir=None, log=None):
    """Run one case of any kind; returns its small Dataset."""
    if isinstance(case, SearchCase):
        sub = None if cache_dir is None else Path(cache_dir, param_l0(case.l0_mm))
        return run_search(case, cache_dir=sub, log=log)
    if isinstance(case, FlowCase):
        return run_flow_case(case)
    if isinstance(case, DropletCase):
        return run_droplet_case(case)
    raise TypeError(f"not a study case: {case!r}")


def _check_table_keys(cases):
    """Refuse, before any run, cases that would share a row of their table: the angle_k table
    is one l0 and dimension on (angle, k), the searches one row an l0, the flows one row a
    (case, seed). Two angle_k cases differing only in their seed had run to the end and then
    lost every result ("non-unique MultiIndex")."""
    from ..errors import ParameterError
    ak = [c for c in cases if isinstance(c, DropletCase) and c.label == "angle_k"]
    if len({(c.l0_mm, c.dim) for c in ak}) > 1:
        raise ParameterError("the angle_k cases must share l0_mm and dim (their table is one l0 on "
                             "angle x k): "
                             f"got {sorted({(c.l0_mm, c.dim) for c in ak})}")
    keys = {"angle_k (angle_deg, k)": [(c.angle_deg, c.k) for c in ak],
            "the shapes (l0_mm)": [c.l0_mm for c in cases if isinstance(c, DropletCase)
                                   and c.label != "angle_k" and c.snapshot_time_s is not None],
            "the searches (l0_mm)": [c.l0_mm for c in cases if isinstance(c, SearchCase)],
            "the flows (case, seed)": [(c.case, c.seed) for c in cases if isinstance(c, FlowCase)]}
    for what, values in keys.items():
        twice = sorted({v for v in values if values.count(v) > 1}, key=str)
        if twice:
            raise ParameterError(f"cases share a row of {what}: {twice}; give each its own values "
                                 "(or run them in separate run_cases calls)")


def run_cases(cases, n_jobs=2, cache_dir=None, mode_f_count=4, verbose=0, config=None):
    """Run cases in parallel (joblib) and return the aggregated tables.

    cases: DropletCase (label "angle_k" -> table angle_k, "shape"/"reference" ->
    shapes), SearchCase (-> optimal_k, optimal_k_runs and, with three or more
    l0, mode_fits) and FlowCase (-> flow_stats), in any mix. Returns a dict
    {table name: xarray.Dataset} plus "runs": the per-case Datasets in order.
    The solver is compiled (or loaded) once here before the workers start.
    """
    from joblib import Parallel, delayed
    cases = list(cases)
    if isinstance(n_jobs, np.integer):
        n_jobs = int(n_jobs)                   # a numpy integer, as the API's entries take it
    if not (isinstance(n_jobs, int) and not isinstance(n_jobs, bool) and (n_jobs >= 1 or n_jobs == -1)):
        from ..errors import ParameterError
        raise ParameterError(f"n_jobs = {n_jobs!r} is outside its valid range: >= 1, or -1 (every core)")
    if config is not None:
        mode_f_count = int((config.get("optimal_k") or {}).get("mode_f_count", mode_f_count))
    else:
        # no config: the tables keep the cases themselves (t_end, dt, numerics, search
        # settings, ...) as what made them, where a workflow table keeps its config
        import json

        from .cases import settings_key
        config = {"cases": json.loads(settings_key(*cases)), "mode_f_count": int(mode_f_count)}
    _check_table_keys(cases)
    warmup(flow=any(isinstance(c, FlowCase) for c in cases))
    results = Parallel(n_jobs=n_jobs, verbose=verbose)(delayed(run_case)(c, cache_dir) for c in cases)
    tables = {"runs": results}
    pairs = list(zip(cases, results, strict=True))
    ak = [r for c, r in pairs if isinstance(c, DropletCase) and c.label == "angle_k"]
    if ak:
        tables["angle_k"] = angle_k_table(ak, config)
    sh = [r for c, r in pairs if isinstance(c, DropletCase) and c.label != "angle_k"
          and c.snapshot_time_s is not None]
    if sh:
        tables["shapes"] = shapes_table(sh, config)
    se = [r for c, r in pairs if isinstance(c, SearchCase)]
    if se:
        tables["optimal_k"], tables["optimal_k_runs"] = optimal_k_table(se, mode_f_count, config)
        if len(se) >= 3:
            tables["mode_fits"] = mode_fits_table(tables["optimal_k"], mode_f_count,
                                                  float(se[0].target_velocity),
                                                  angle_deg=float(se[0].attrs["angle_deg"]), config=config)
    fl = [r for c, r in pairs if isinstance(c, FlowCase)]
    if fl:
        tables["flow_stats"] = flow_table(fl, config)
    return tables
