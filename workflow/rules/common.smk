# Helpers shared by the rules: config validation, paths, parameter strings,
# resources. Parameter strings come from mps.study (l0_mm=0.200, k=14.000,
# angle_deg=50), the same functions the notebook API uses.
import math
import sys
from pathlib import Path

from snakemake.utils import validate

from mps import study
from mps.figures import FIGURES as FIGURE_REGISTRY
from mps.scenes.droplet import droplet_particle_count, droplet_particle_count_3d


def refuse(message):
    """Stop the workflow with a message and no traceback (exit 1): a config it cannot run is
    the user's to mend, not a crash. (Snakemake prints an exception with its Snakefile
    frames, which read as one.) Used at the start and in input functions alike."""
    print(f"snakemake: {message}", file=sys.stderr)
    sys.exit(1)


# the schema's complaints first, each as where + what (Snakemake's own error prints the schema)
_schema_problems = study.defaults.schema_problems(config)
if _schema_problems:
    refuse("config refused by workflow/schemas/config.schema.yaml:\n  " + "\n  ".join(_schema_problems))
validate(config, "../schemas/config.schema.yaml", set_default=True)



def results_dir(path):
    """results_dir, one spelling a directory: below the working directory relative to it,
    else absolute (symbolic links resolved). Snakemake keys its records (the params trigger's)
    on the path as spelled: with ../out/q1 a study made as /tmp/out/q1 had no records, and a
    changed config re-ran nothing there."""
    here, there = Path.cwd().resolve(), Path(path).resolve()
    if there.exists() and not there.is_dir():
        refuse(f"config: results_dir = {path} is a file, not a directory")
    return str(there.relative_to(here)) if there.is_relative_to(here) else str(there)


R = results_dir(config["results_dir"])
RUNS = f"{R}/runs"
TABLES = f"{R}/tables"
FIGURES = f"{R}/figures"
LOGS = f"{R}/logs"
BENCH = f"{R}/benchmarks"
WARMUP = f"{RUNS}/warmup.txt"

OPT = config["optimal_k"]
OPT_L0 = [study.l0_str(v) for v in OPT["l0_mm"]]
ANGLE_K_L0 = study.l0_str(config["angle_k"]["l0_mm"])
ANGLES = [study.angle_str(v) for v in config["angle_k"]["angles_deg"]]
ANGLE_KS = [study.k_str(v) for v in config["angle_k"]["k"]]
SHAPE_L0 = [study.l0_str(v) for v in config["shapes"]["l0_mm"]]
REF = config["reference"]
FLOW = config["flow"]
FLOW_SPECS = study.flow_case_specs(config)
FLOW_RUNS = [
    (study.l0_str(l0), study.inflow_str(q), str(seed))
    for _n, l0, _k, q, hard in FLOW_SPECS
    for seed in study.flow_seeds(config, hard)
]
HAS_FLOW = bool(FLOW_RUNS)
DIM = int(config["dim"])
# the 3D study (config/config3d.yaml) sets beside it the 2D study of compare_2d_dir
COMPARE_2D = None
if DIM == 3 and config["compare_2d_dir"]:
    COMPARE_2D = str(Path(config["compare_2d_dir"]))


def _check_config():
    problems = []
    if REF["k"] is None and study.l0_str(REF["l0_mm"]) not in OPT_L0:
        problems.append(f"reference.k is null but reference.l0_mm = {REF['l0_mm']} is not in optimal_k.l0_mm")
    for l0 in SHAPE_L0:
        if l0 not in OPT_L0:
            problems.append(f"shapes.l0_mm {l0} is not in optimal_k.l0_mm (its k is the optimal k)")
    if FLOW["use_optimal_k"]:
        missing = {}
        for num, l0, _k, _q, _h in FLOW_SPECS:
            if study.l0_str(l0) not in OPT_L0:
                missing.setdefault(study.l0_str(l0), []).append(str(num))
        for l0, nums in missing.items():
            problems.append(f"flow.use_optimal_k: the l0 {l0} mm of flow case{'s' if len(nums) > 1 else ''} "
                            f"{', '.join(nums)} is not in optimal_k.l0_mm (its k is the optimal k there)")
    if OPT["mode_f_count"] > len(OPT_L0):
        problems.append("optimal_k.mode_f_count exceeds the number of l0")
    keys = [(study.l0_str(l0), study.inflow_str(q)) for _n, l0, _k, q, _h in FLOW_SPECS]
    if len(set(keys)) != len(keys):
        problems.append("two flow cases share l0 and inflow")
    inflows = sorted({float(q) for _n, _l0, _k, q, _h in FLOW_SPECS})
    fig7_q = float(FLOW["fig7_inflow_mm2_s"])
    if inflows and not any(abs(q - fig7_q) <= 1e-3 * fig7_q for q in inflows):
        # Fig. 7 is the velocity against l0 at this inflow: with no case there it is empty
        problems.append(f"flow.fig7_inflow_mm2_s = {fig7_q:g} is not the inflow of any flow case "
                        f"({', '.join(f'{q:g}' for q in inflows)}): set it to one of them")
    if DIM == 3 and FLOW_SPECS:
        problems.append("dim = 3: the flow scene is 2D only (set flow.cases and flow.hard_cases to [])")
    if DIM == 3 and SHAPE_L0:
        problems.append("dim = 3: the Fig. 4 shapes table is 2D only (set shapes.l0_mm to [])")
    if config["compare_2d_dir"] and DIM != 3:
        problems.append("compare_2d_dir is for a 3D study (dim = 3)")
    if COMPARE_2D and Path(COMPARE_2D).resolve() == Path(R).resolve():
        # the 3D study would write over the 2D study's tables and compare itself with itself
        problems.append(f"results_dir = {R} is compare_2d_dir, the 2D study's directory: give the 3D "
                        "study a results_dir of its own")
    if REF["k"] is None and float(REF["angle_deg"]) != float(OPT["angle_deg"]):
        # the optimal k is the k of optimal_k.angle_deg: at another angle it is not the reference's
        problems.append(f"reference.k is null (the optimal k) but reference.angle_deg = "
                        f"{REF['angle_deg']:g} differs from optimal_k.angle_deg = "
                        f"{OPT['angle_deg']:g}, where that k was found: set them equal or give reference.k")
    if not float(OPT["k_min"]) < float(OPT["k_max"]):
        problems.append(f"optimal_k.k_min = {OPT['k_min']:g} must be below optimal_k.k_max = "
                        f"{OPT['k_max']:g} (the search's bounds on k)")
    problems += study.name_problems(config)
    problems += study.numerics_problems(config)
    problems += study.run_problems(config)
    if problems:
        refuse("config:\n  " + "\n  ".join(problems))
    for note in study.run_notes(config):
        print(f"snakemake: note: {note}", file=sys.stderr)


_check_config()


wildcard_constraints:
    **study.WILDCARD_PATTERNS,


# ------------------------------------------------------------------ paths
# Every run file's name comes from mps.study.cases (run_file / run_stem): the
# one place its keys (l0_mm=, k=, ...) are spelled.


def run_file(which, /, **parts):
    return study.run_file(RUNS, which, **parts)


def log_file(rule, which, /, **parts):
    return f"{LOGS}/{rule}/{study.run_stem(which, **parts)}.log"


def bench_file(rule, which, /, **parts):
    """benchmarks/<the job's rule>/<run file>.tsv (mps/tools/cpu_by_rule.py sums by the first folder)."""
    return f"{BENCH}/{rule}/{study.run_stem(which, **parts)}.tsv"


def search_file(l0):
    return run_file("search", l0=l0)


def angle_k_file(angle, k):
    return run_file("angle_k", l0=ANGLE_K_L0, angle=angle, k=k)


def flow_file(l0, q, seed):
    return run_file("flow", l0=l0, q=q, seed=seed)


def table(name, ext="nc"):
    return f"{TABLES}/{name}.{ext}"


def figure(name, ext="png"):
    return f"{FIGURES}/{name}.{ext}"


TABLE_CSVS = {
    "mode_fits": ["split"],
    "dims_compare": ["mode"],
    "flow_stats": ["seed"],
    "speed_error": ["dt_case"] + (["flow_case"] if HAS_FLOW else []),
}


def table_outputs(name):
    """What a table job writes: nc, csv (+ json sidecar) and the extra CSVs of other dims."""
    out = {"nc": table(name), "csv": table(name, "csv"), "csv_json": table(name, "csv.json")}
    for extra in TABLE_CSVS.get(name, []):
        out[f"csv_{extra}"] = table(f"{name}_{extra}", "csv")
        out[f"csv_{extra}_json"] = table(f"{name}_{extra}", "csv.json")
    return out


def with_sidecars(**outputs):
    """A table job's named outputs and, for each CSV among them, its JSON sidecar (units,
    long names, provenance: mps.study.archive.write_csvs writes one beside every CSV), so
    that Snakemake tracks and cleans them too."""
    out = dict(outputs)
    for key, path in outputs.items():
        if str(path).endswith(".csv"):
            out[f"{key}_json"] = f"{path}.json"
    return out


def table_targets():
    names = ["angle_k", "optimal_k", "optimal_k_runs", "mode_fits", "reference"]
    if SHAPE_L0:
        names.append("shapes")
    if HAS_FLOW:
        names.append("flow_stats")
    names.append("drift")
    if COMPARE_2D:
        names.append("dims_compare")
    return [f for n in names for f in table_outputs(n).values()]


HAVE = {None: True, "shapes": bool(SHAPE_L0), "flow": HAS_FLOW, "dims": bool(COMPARE_2D)}
FIGURE_NAMES = [n for n, f in FIGURE_REGISTRY.items() if f.target == "all" and HAVE[f.needs]]


def registry_figures(target):
    """PNG and PDF of every registry figure of a target (mps.figures.FIGURES[...].target)."""
    return [figure(n, e) for n, f in FIGURE_REGISTRY.items() if f.target == target and HAVE[f.needs]
            for e in ("png", "pdf")]


def figure_inputs(wildcards):
    return {t: table(t) for t in FIGURE_REGISTRY[wildcards.name].tables}


def figure_caption(wildcards):
    return Path(workflow.basedir, "workflow", "report", f"{wildcards.name}.rst").read_text()


def all_targets():
    return table_targets() + [figure(n, e) for n in FIGURE_NAMES for e in ("png", "pdf")]


def archived_k(l0_mm, key="reference.k"):
    """The optimal k at l0_mm from this run's optimal_k table, else from the project's
    archive (mps.cli.reference_k), read when the DAG is built: for the studies beyond
    the paper, which start from the paper study's finished table. `key`: the config key
    whose null asked for it, named in the error when neither table has that k."""
    from mps.cli import reference_k
    from mps.errors import ParameterError
    if DIM == 3:
        refuse(f"config: {key} is null (the optimal k of the 2D study) but dim = 3: this "
               "target is 2D only (the flow scene and the size-aware k are 2D)")
    path = Path(table("optimal_k"))
    try:
        return reference_k(path if path.exists() else None, float(l0_mm))
    except ParameterError as e:
        why = str(e).replace(" (pass --k)", "")        # the CLI's advice, not the workflow's
        refuse(f"config: {key} is null, so it is the optimal k at l0 = {float(l0_mm):g} mm, "
               f"but none is found ({why}): give {key}, or run the default target "
               f"with {float(l0_mm):g} in optimal_k.l0_mm first")


def require_2d(target):
    """The flow scene and the size-aware k are 2D: their targets refuse a 3D config (its
    runs would be 2D runs in the 3D study's results)."""
    if DIM == 3:
        refuse(f"config: dim = 3, but the {target} target is 2D only (the flow scene and "
               "the size-aware k are 2D): run it with a 2D config")


def dims_compare_inputs(wildcards):
    """The 2D study's tables (compare_2d_dir) and this 3D study's."""
    if not COMPARE_2D:
        refuse("config: dims_compare needs dim = 3 and compare_2d_dir (a finished 2D study)")
    return {"optimal_k_2d": f"{COMPARE_2D}/tables/optimal_k.nc",
            "mode_fits_2d": f"{COMPARE_2D}/tables/mode_fits.nc",
            "optimal_k_3d": table("optimal_k"), "mode_fits_3d": table("mode_fits")}


def reference_inputs(wildcards):
    return [search_file(study.l0_str(REF["l0_mm"]))] if REF["k"] is None else []


def flow_inputs(wildcards):
    return [search_file(wildcards.l0)] if FLOW["use_optimal_k"] else []



# ------------------------------------------------------------------ what a run reads
# Every simulation job has `params: settings=...`, the run's case (or the config values its
# script reads) as one string (mps.study.settings_key): the file names carry l0, k,
# angle, inflow and seed only, so without it a changed t_end_s, dt_s, numerics or a
# flow case's k would keep the runs already made. With it Snakemake's params trigger
# (on by default) re-runs exactly the runs whose settings changed.
DROPLET_SETTINGS = study.settings_key(study.run_kwargs(config))
# tables and figures (seconds each) read config values of every section and keep the whole
# config in their attributes: any change of the config re-makes them. The param is the
# settings' sha256, not the settings: Snakemake prints a changed param in every job's reason,
# and the whole config twice a job had made a 38 KB log of one changed value.
CONFIG_SETTINGS = study.settings_digest({key: v for key, v in config.items() if key != "results_dir"})
FLOW_SETTINGS = study.settings_key(study.flow_numerics(config))


def angle_k_run_settings(wildcards):
    return study.settings_key(study.angle_k_case(config, float(wildcards.angle), float(wildcards.k)))


def search_run_settings(wildcards):
    return study.settings_key(study.search_case(config, float(wildcards.l0)))


def reference_run_settings(wildcards):
    # k: reference.k, or the search table's (an input: its change re-runs this)
    return study.settings_key(study.reference_case(config, 0.0), REF["k"], drop=("k",))


def shape_run_settings(wildcards):
    return study.settings_key(study.shape_case(config, float(wildcards.l0), 0.0), drop=("k",))


def flow_run_settings(wildcards):
    case = study.flow_case(config, float(wildcards.l0), float(wildcards.q), int(wildcards.seed),
                           k=0.0 if FLOW["use_optimal_k"] else None)
    return study.settings_key(case, FLOW["use_optimal_k"], drop=("k",) if FLOW["use_optimal_k"] else ())


# the speed-error droplets: the study's run settings, and what their eq. 18 k reads
SPEED_ERROR_SETTINGS = study.settings_key(study.run_kwargs(config), config["target_velocity_m_s"],
                                          OPT["angle_deg"], REF["k"])

# ------------------------------------------------------------------ resources
# Measured: a 2 s droplet costs about 0.07 s per particle in 2D (31 s at 452
# particles) and 0.21 s in 3D (188 s at 905, l0 = 0.4 mm); runtime is in
# minutes, doubled on each retry.

def droplet_seconds(l0_mm, t_end_s):
    if DIM == 3:
        return (0.21 * droplet_particle_count_3d(float(l0_mm) * 1e-3) + 1.0) * float(t_end_s) / 2.0
    return (0.07 * droplet_particle_count(float(l0_mm) * 1e-3) + 1.0) * float(t_end_s) / 2.0


def runtime_droplet(wildcards, attempt):
    l0 = getattr(wildcards, "l0", None) or ANGLE_K_L0
    return attempt * max(5, math.ceil(4 * droplet_seconds(l0, config["t_end_s"]) / 60))


def runtime_search(wildcards, attempt):
    # a regular search takes 6-10 runs; an irregular one up to ~40 (perturbed repeats)
    n_runs = 10 + 4 * (OPT["perturb_seeds"] + 1)
    return attempt * max(10, math.ceil(2 * n_runs * droplet_seconds(wildcards.l0, config["t_end_s"]) / 60))


def runtime_flow(wildcards, attempt):
    # particles created over the run ~ inflow t / l0^2, half of them alive on average
    l0, q, t = float(wildcards.l0), float(wildcards.q), FLOW["t_end_s"]
    seconds = 0.07 * 0.5 * q * t / l0 ** 2 * t / 2.0
    return attempt * max(15, math.ceil(4 * seconds / 60))


# ------------------------------------------------------------------ speed against error

SE = config["speed_error"]
SE_FINEST = study.l0_str(SE["finest_l0_mm"])
SE_DROPLETS = [(l0, "opt") for l0 in OPT_L0] + [
    (study.l0_str(v), "theory") for v in SE["theory_l0_mm"]] + [(SE_FINEST, "refk")]
SE_DT = [(study.l0_str(l0), study.dt_str(dt)) for l0 in SE["dt_l0_mm"] for dt in SE["dt_s"]]
REF_L0 = study.l0_str(REF["l0_mm"])


def se_file(l0, kind, dt):
    return run_file("speed_error", l0=l0, kind=kind, dt=dt)


def se_search_input(wildcards):
    if wildcards.kind == "opt":
        return [search_file(wildcards.l0)]
    if wildcards.kind == "refk" and REF["k"] is None:     # reference.k, else the search's k
        return [search_file(REF_L0)]
    return []


def se_dt(l0, kind):
    """Time step of a speed-error droplet: the study's dt; the finest spacing's own for the
    droplet at the finest spacing (kind refk), not for an l0's optimal-k droplet there."""
    return study.dt_str(SE["finest_dt_s"] if l0 == SE_FINEST and kind == "refk" else config["dt_s"])
