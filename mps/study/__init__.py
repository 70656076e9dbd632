"""The study's runs as small functions, shared by the Snakemake rules and notebooks.

One case in, one small xarray Dataset out:

- `DropletCase` -> `run_droplet_case`: one droplet (terminal velocity, wall
  contact, and, with a snapshot, the shape and the advancing / receding contact
  angles);
- `SearchCase` -> `run_search`: the optimal k of one l0 (the k whose terminal
  velocity equals the target), see mps.study.search;
- `FlowCase` -> `run_flow_case`: one seed of one Table 3 flow case.

`run_cases(cases, n_jobs=2)` runs a list of them in parallel with joblib and
returns the same tables the workflow writes (`angle_k`, `optimal_k`,
`optimal_k_runs`, `mode_fits`, `flow_stats`, `shapes`).

One job per module:
  cases        config -> cases, the run files' path names (the only place their keys are spelled)
  defaults     the study's defaults, read from workflow/schemas/config.schema.yaml
  analysis     terminal velocity, contact angles, the main cluster of a snapshot
  runs         one droplet / flow run, the search's run cache, the compile warm-up, logs
  search       the optimal-k search: bracket, classify, refine, ensemble
  tables       the study's tables from the per-run Datasets
  dims         the 2D and the 3D study side by side
  fits         Mode F / Mode C log-log fits (paper Figs. 3, 5) and the eq. 18 coefficient
  speed_error  wall time against error
  parallel     joblib over a list of cases
  archive      netCDF and plain-CSV writers
"""

import importlib

# name -> its module, imported at first use (PEP 562): `from mps import study` then
# `study.l0_str(...)` imports only mps.study.cases (no numba, xarray, pandas), which
# is all the Snakefile needs in every Snakemake process; study.run_droplet_case
# imports mps.study.runs and the solver when a job calls it.
_MODULES = {
    "analysis": (
        "contact_angles", "drop_snapshots", "main_cluster", "terminal_scalars",
        "terminal_velocity",
    ),
    "archive": (
        "TABLE_DIMS", "csv_paths", "rewrite_csvs", "write_csvs", "write_table",
    ),
    "cases": (
        "RUN_FILES", "TABLE2_L0_MM", "TARGET_VELOCITY_M_S", "WILDCARD_PATTERNS", "DropletCase",
        "FlowCase", "SearchCase", "SearchSettings", "angle_k_case", "angle_k_cases", "angle_str",
        "diameter_str", "dt_str", "flow_case", "flow_case_specs", "flow_cases", "flow_numerics", "flow_seeds",
        "flow_problems", "flow_threads", "numerics_problems", "name_problems", "run_notes", "run_problems",
        "fmt_fixed", "fmt_short", "inflow_str", "k_str", "l0_str", "param_angle", "param_inflow",
        "param_k", "param_l0", "param_perturb", "param_seed", "reference_case", "round_k",
        "run_file", "run_kwargs", "run_stem", "search_case", "search_cases", "search_settings",
        "settings_digest", "settings_key", "shape_case", "study_cases",
    ),
    "dims": (
        "dims_compare_table",
    ),
    "fits": (
        "mode_fits", "mode_fits_table", "theory_coefficient",
    ),
    "parallel": (
        "run_case", "run_cases",
    ),
    "runs": (
        "load_all", "log_to", "run_droplet_cached", "run_droplet_case", "run_flow_case", "warmup",
    ),
    "search": (
        "SearchState", "best_k", "crossings", "first_guess_k", "k_source", "loglog_root", "run_search",
    ),
    "speed_error": (
        "speed_error_table",
    ),
    "tables": (
        "angle_k_table", "drift_table", "flow_table", "optimal_k_table", "reference_table",
        "shapes_table",
    ),
}
_WHERE = {name: module for module, names in _MODULES.items() for name in names}

__all__ = sorted(_WHERE)


_SUBMODULES = set(_MODULES) | {"defaults", "size_k"}


def __getattr__(name):
    if name in _SUBMODULES:                     # study.search, study.defaults, ...
        return importlib.import_module(f".{name}", __name__)
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE) | _SUBMODULES)
