"""Config -> case objects, and the run files' path names.

The only place the path keys (l0_mm=0.200, k=14.000, angle_deg=50,
inflow_mm2_s=83.3, seed=0, k_kind=opt, dt_s=5.00e-05) are spelled: the
workflow's rules build their patterns with `run_file`, the search cache its
file names with `DropletCase.path_parts`. Parameters go into paths by these
formatters, never by a float's repr. Units are the paper's: l0 in mm, angles in
degrees, inflow in mm^2/s, velocities in m/s.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from functools import partial

from .. import params as P
from .defaults import default, section_defaults

TARGET_VELOCITY_M_S = P.U_F_REFERENCE_M_S   # the paper's reference terminal velocity
TABLE2_L0_MM = (0.200, 0.300, 0.500, 0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254)


# --------------------------------------------------------------------------- formatting

def fmt_fixed(x, decimals=3):
    """'0.200', '14.000': a fixed number of decimals, never a float's repr."""
    s = f"{float(x):.{decimals}f}"
    return "0." + "0" * decimals if s.startswith("-") and float(s) == 0 else s


def fmt_short(x, decimals=3):
    """'50', '83.3', '52.5': rounded to `decimals`, trailing zeros dropped."""
    s = fmt_fixed(x, decimals)
    return s.rstrip("0").rstrip(".") if "." in s else s


def l0_str(x):
    return fmt_fixed(x, 3)


def k_str(x):
    return fmt_fixed(x, 3)


def angle_str(x):
    return fmt_short(x, 3)


def inflow_str(x):
    return fmt_short(x, 3)


def dt_str(x):
    return f"{float(x):.2e}"


def diameter_str(x):
    return fmt_short(x, 3)


def perturb_str(x):
    return fmt_fixed(x, 3)


def seed_str(s):
    return str(int(s))


# each path key with its formatter: `key=value` in every run file's path
PATH_KEYS = {"l0_mm": l0_str, "k": k_str, "angle_deg": angle_str, "inflow_mm2_s": inflow_str,
             "seed": seed_str, "diameter_mm": diameter_str, "perturb_l0": perturb_str}


def param(key, x):
    """'l0_mm=0.200': one path component, by the key's formatter."""
    return f"{key}={PATH_KEYS[key](x)}"


# the path components the rules and scenes name most ('l0_mm=0.200', 'seed=3', ...)
param_l0 = partial(param, "l0_mm")
param_k = partial(param, "k")
param_angle = partial(param, "angle_deg")
param_inflow = partial(param, "inflow_mm2_s")
param_seed = partial(param, "seed")
param_diameter = partial(param, "diameter_mm")
param_perturb = partial(param, "perturb_l0")


def round_k(k):
    """k as the search runs it: 5 significant digits, so that its path name (3 decimals)
    is unique for every k >= 0.01 it can pick."""
    return float(f"{float(k):.5g}")


# --------------------------------------------------------------------------- run files

# Relative to the runs directory. Values are formatted strings (l0_str, ...) or
# Snakemake wildcards ("{l0}"); `wildcard_constraints` gives their forms.
RUN_FILES = {
    "search": "optimal_k/l0_mm={l0}/search.nc",
    "search_cache": "optimal_k/l0_mm={l0}/runs",
    "angle_k": "angle_k/l0_mm={l0}/angle_deg={angle}/k={k}.nc",
    "reference": "reference/reference.nc",
    "shape": "shapes/l0_mm={l0}.nc",
    "flow": "flow/l0_mm={l0}/inflow_mm2_s={q}/seed={seed}.nc",
    "speed_error": "speed_error/l0_mm={l0}/k_kind={kind}/dt_s={dt}.nc",
    "flow_study": "flow_study/inlet={inlet}/l0_mm={l0}/k={k}/inflow_mm2_s={q}/seed={seed}.nc",
    "flow_frames": "flow_frames/l0_mm={l0}/k={k}/inflow_mm2_s={q}/seed={seed}.nc",
    "flow_ejections": "flow_ejections/l0_mm={l0}/k={k}/inflow_mm2_s={q}/seed={seed}.nc",
    # the size-aware k (mps.study.size_k)
    "size_reference": "size_k/reference/diameter_mm={d}/seed={seed}.nc",
    "size_search": "size_k/search/diameter_mm={d}/l0_mm={l0}/search.nc",
    "size_search_cache": "size_k/search/diameter_mm={d}/l0_mm={l0}/runs",
    "size_check": "size_k/check/k_model={model}/diameter_mm={d}/l0_mm={l0}/seed={seed}.nc",
    "size_flow": "size_k/flow/l0_mm={l0}/inflow_mm2_s={q}/seed={seed}.nc",
    # the terminal velocity against dt (mps.study.dt_convergence)
    "dt_convergence": "dt_convergence/l0_mm={l0}/k={k}/dt_s={dt}/relaxation={relax}/start={seed}.nc",
}
WILDCARD_PATTERNS = {
    "l0": r"\d+\.\d{3}",
    "k": r"\d+\.\d{3}",
    "angle": r"\d+(\.\d{1,3})?",
    "q": r"\d+(\.\d{1,3})?",
    "seed": r"\d+",
    "kind": "opt|theory|refk",
    "dt": r"\d\.\d{2}e-\d{2}",
    "d": r"\d+(\.\d{1,3})?",
    "model": "constant|size",
    "relax": "per-step|scaled|either",
}


def run_file(runs_dir, which, /, **parts):
    """runs_dir/<the run file `which`>, e.g. run_file("results/runs", "search", l0="0.200")."""
    return f"{runs_dir}/{RUN_FILES[which].format(**parts)}"


def run_stem(which, /, **parts):
    """The run file's relative name without .nc (for its log and benchmark files)."""
    return RUN_FILES[which].format(**parts).removesuffix(".nc")


# --------------------------------------------------------------------------- cases

@dataclass
class DropletCase:
    l0_mm: float
    k: float
    angle_deg: float = P.ALPHA_REFERENCE_DEG
    t_end_s: float = P.T_END_S
    dt_s: float = P.DT_S
    sample_dt_s: float = P.SAMPLE_DT_S
    terminal_window_s: float = P.TERMINAL_WINDOW_S
    snapshot_time_s: float | None = None
    perturb_l0: float = 0.0
    seed: int = 0
    numerics: dict = field(default_factory=dict)
    label: str = "angle_k"            # which table it belongs to: angle_k, shape, reference
    diameter_mm: float = P.DROPLET_DIAMETER_MM
    dim: int = 2                      # 2: the paper; 3: a sphere on a plane (docs/design.md §5)

    def path_parts(self):
        parts = [param_l0(self.l0_mm), param_angle(self.angle_deg), param_k(self.k)]
        if diameter_str(self.diameter_mm) != diameter_str(P.DROPLET_DIAMETER_MM):
            parts.insert(0, param_diameter(self.diameter_mm))
        if self.perturb_l0 > 0:
            parts += [param_perturb(self.perturb_l0), param_seed(self.seed)]
        return parts


_SEARCH = section_defaults("optimal_k")


@dataclass
class SearchSettings:
    """How `run_search` looks for the optimal k (defaults: the config schema's optimal_k)."""
    mode_f_k: float = _SEARCH["mode_f_k"]                  # first guess where the Mode C theory is below it
    bracket_points: int = _SEARCH["bracket_points"]        # log-spaced k of the first sweep
    bracket_ratio: float = _SEARCH["bracket_ratio"]        # ratio of neighbouring k in the sweep
    max_expansions: int = _SEARCH["max_expansions"]        # extra k beyond the ends until bracketed
    rel_tol: float = _SEARCH["rel_tol"]                    # |u(k_opt) - target| / target accepted
    max_refine: int = _SEARCH["max_refine"]                # log-log interpolation rounds
    nonmonotonic_tol: float = _SEARCH["nonmonotonic_tol"]  # a rise of u with k beyond this * target: real
    contact_mode_c: float = _SEARCH["contact_mode_c"]      # wall-contact fraction above which: Mode C
    perturb_l0: float = _SEARCH["perturb_l0"]              # start displacement of the repeats (in l0)
    perturb_seeds: int = _SEARCH["perturb_seeds"]          # perturbed starts per k where non-monotonic
    k_min: float = _SEARCH["k_min"]
    k_max: float = _SEARCH["k_max"]


@dataclass
class SearchCase:
    l0_mm: float
    target_velocity_m_s: float = TARGET_VELOCITY_M_S
    angle_deg: float = P.ALPHA_REFERENCE_DEG
    t_end_s: float = P.T_END_S
    dt_s: float = P.DT_S
    sample_dt_s: float = P.SAMPLE_DT_S
    terminal_window_s: float = P.TERMINAL_WINDOW_S
    numerics: dict = field(default_factory=dict)
    settings: SearchSettings = field(default_factory=SearchSettings)
    diameter_mm: float = P.DROPLET_DIAMETER_MM
    dim: int = 2


@dataclass
class FlowCase:
    l0_mm: float
    k: float
    inflow_mm2_s: float
    seed: int = 0
    case: int = 0                     # Table 3 case number (10+ for the l0 = 0.5 mm hard cases)
    hard: bool = False
    angle_deg: float = default("flow", "angle_deg")
    t_end_s: float = default("flow", "t_end_s")
    line_mm: float = default("flow", "line_mm")
    dt_s: float = P.DT_S
    numerics: dict = field(default_factory=dict)

    def path_parts(self):
        return [param_l0(self.l0_mm), param_inflow(self.inflow_mm2_s), param_seed(self.seed)]


# --------------------------------------------------------------------------- what a run reads

def _plain(x):
    """Cases, settings and dicts as plain JSON values (floats by repr: exact)."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def settings_key(*parts, drop=()):
    """One canonical string of what a run reads beyond its file name: its case (or the
    config values it reads), fields named in `drop` left out (a k read from an input
    file: the input's own change re-runs it). The workflow gives it to each run rule as
    a param, so that Snakemake's params trigger re-runs a run whose settings changed
    (t_end_s, dt_s, numerics, a flow case's k) instead of keeping the file it finds."""
    import json
    plain = []
    for part in parts:
        p = _plain(part)
        if isinstance(p, dict):
            p = {k: v for k, v in p.items() if k not in drop}
        plain.append(p)
    return json.dumps(plain, sort_keys=True, separators=(",", ":"))


def settings_digest(*parts, drop=()):
    """settings_key's sha256 (the first 16 hex digits): the same trigger in a line, for a job
    that reads the whole config (a table, a figure), whose reason Snakemake prints."""
    import hashlib
    return "sha256:" + hashlib.sha256(settings_key(*parts, drop=drop).encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- config -> cases

def _get(config, *keys):
    """config[keys...], or the schema's default where the config leaves it out."""
    node = config
    for key in keys:
        if not isinstance(node, dict) or key not in node or node[key] is None and key != keys[-1]:
            return default(*keys)
        node = node[key]
    return node


def section_numerics(config, section=None):
    """The config's numerics keywords for the runs of one section: the study-wide
    `numerics`, updated by the section's own `numerics` (if it has one)."""
    numerics = dict(config.get("numerics") or {})
    if section:
        numerics.update((config.get(section) or {}).get("numerics") or {})
    return numerics


def flow_numerics(config):
    """The numerics of every flow run of the study, Table 3's and those compared with it
    (reference, regime, inlets, ejections, frames, size-aware k): the config's dt_s and
    `numerics`, updated by `flow.numerics`, so that a coarse flow and the reference it is
    judged against always run with the same method."""
    return {"dt_s": float(_get(config, "dt_s")), **section_numerics(config, "flow")}


def flow_threads(config, l0_mm, inflow_mm2_s, t_end_s):
    """Threads of a flow job: the config's large_flow_threads for a run that will hold
    P.PAR_MIN_PARTICLES particles or more (Q / l0^2 over min(t_end, P.FLOW_ALIVE_S) of
    inflow), where the threaded step pays; 1 for the others, which would not use them."""
    alive = inflow_mm2_s / l0_mm ** 2 * min(t_end_s, P.FLOW_ALIVE_S)
    return int(_get(config, "large_flow_threads")) if alive >= P.PAR_MIN_PARTICLES else 1


# study-level settings a `numerics` block must not override: the study's own keys set them
_NOT_NUMERICS = {"dt_s": "the top-level dt_s", "l0_m": "the sections' l0_mm",
                 "dim": "the top-level dim", "k": "the sections' k (or the optimal k)",
                 "angle_deg": "the sections' angle_deg"}


def name_problems(config):
    """Values that would share a run file's name (l0 and k are named to 3 decimals, angles to
    3 significant digits): two of them would write one file, and the tables would fail at
    the end. Also flow cases sharing a case number. A list of messages."""
    problems = []
    lists = (("optimal_k.l0_mm", ("optimal_k", "l0_mm"), l0_str),
             ("shapes.l0_mm", ("shapes", "l0_mm"), l0_str),
             ("angle_k.angles_deg", ("angle_k", "angles_deg"), angle_str),
             ("angle_k.k", ("angle_k", "k"), k_str))
    for label, (sec, key), name in lists:
        values = (config.get(sec) or {}).get(key) or []
        seen = {}
        for v in values:
            seen.setdefault(name(v), []).append(v)
        for n, vs in seen.items():
            if len(vs) > 1:
                rule = "3 significant digits" if name is angle_str else "3 decimals"
                problems.append(f"{label}: {', '.join(f'{v!r}' for v in vs)} share the run name {n} "
                                f"(values are named to {rule}): give distinct values")
    # the sections beyond the paper: lists whose values name run files or table rows
    fref = config.get("flow_reference") or {}
    sub = {name: fref.get(name) or {} for name in ("regime", "inlets", "ejections")}
    more = (("flow_reference.inflow_mm2_s", fref.get("inflow_mm2_s"), inflow_str),
            ("flow_reference.regime.inflow_mm2_s", sub["regime"].get("inflow_mm2_s"), inflow_str),
            ("flow_reference.regime.reference_inflow_mm2_s", sub["regime"].get("reference_inflow_mm2_s"),
             inflow_str),
            ("flow_reference.inlets.inflow_mm2_s", sub["inlets"].get("inflow_mm2_s"), inflow_str),
            ("flow_reference.ejections.inflow_mm2_s", sub["ejections"].get("inflow_mm2_s"), inflow_str),
            ("size_k.l0_mm", (config.get("size_k") or {}).get("l0_mm"), l0_str),
            ("size_k.flow_inflow_mm2_s", (config.get("size_k") or {}).get("flow_inflow_mm2_s"), inflow_str),
            ("flow_animation.cases (their l0_mm: one GIF an l0)",
             [c.get("l0_mm") for c in (config.get("flow_animation") or {}).get("cases") or []], l0_str),
            ("dt_convergence.cases (their l0_mm and k)",
             [(c.get("l0_mm"), c.get("k")) for c in (config.get("dt_convergence") or {}).get("cases") or []],
             lambda lk: f"{l0_str(lk[0])}, k {k_str(lk[1])}"))
    sizes = config.get("size_k") or {}
    diameters = [d for key in ("diameters_mm", "held_out_diameters_mm", "curve_diameters_mm")
                 for d in sizes.get(key) or []]
    more += (("size_k.diameters_mm, held_out_diameters_mm and curve_diameters_mm", diameters, diameter_str),)
    for label, values, name in more:
        seen = {}
        for v in values or []:
            seen.setdefault(name(v), []).append(v)
        for n, vs in seen.items():
            if len(vs) > 1:
                problems.append(f"{label}: {', '.join(f'{v!r}' for v in vs)} share the run name {n}: "
                                "give distinct values")
    numbers = [num for num, _l0, _k, _q, _h in flow_case_specs(config)]
    for num in sorted({n for n in numbers if numbers.count(n) > 1}):
        problems.append(f"flow: case number {num} is given to more than one case")
    return problems


def numerics_problems(config):
    """What is wrong with the config's numerics, checked at the workflow's start (so that a
    typo or a value out of range stops the study before its first job, not in every job):
    each of `numerics` and `numerics` + `flow.numerics` must name Params fields and lie in
    their ranges (params.validate; the time-step limit, which depends on l0, is left to
    the runs). A list of messages, empty when all is well."""
    from .. import params as P
    problems = []
    own = {"numerics": config.get("numerics") or {},
           "flow.numerics": (config.get("flow") or {}).get("numerics") or {}}
    for label, numerics in (("numerics", section_numerics(config)),
                            ("flow.numerics", section_numerics(config, "flow"))):
        # a setting the study makes itself would be overridden behind its back (a run file
        # named l0_mm=0.800 holding l0 = 2 mm): refused, naming the key that sets it
        wrong = [k for k in own[label] if k in _NOT_NUMERICS]
        for k in wrong:
            problems.append(f"{label}: {k} is the study's own setting: set it with {_NOT_NUMERICS[k]}")
        if wrong or any(k in _NOT_NUMERICS for k in numerics):
            continue
        try:
            p = P.Params(l0_m=1.0e-3).replace(dt_s=float(_get(config, "dt_s")),
                                              **dict(numerics, check_dt=False))
            P.validate(p)
        except (P.ParameterError, TypeError) as e:
            # the study-wide numerics' own error once, not again under flow.numerics
            if label == "numerics" or not any(str(e) in m for m in problems):
                problems.append(f"{label}: {e}")
    return problems


def _step_limits(l0_mm, dt_s, dim, numerics):
    """What a run at l0 checks of its parameters (params.validate: the time step's stability
    limits at that l0 among them), for the config's dt_s and numerics."""
    P.validate(P.Params(l0_m=float(l0_mm) * 1e-3, dim=dim).replace(dt_s=dt_s, **numerics))


def _for_the_workflow(message):
    """A run's error as the workflow's user reads it: the switch is a config key there."""
    return message.replace(P.UNSTABLE_DT_SWITCH, "numerics: {check_dt: false}")


def run_problems(config):
    """The checks every run makes before it starts, made once at the workflow's start for
    every l0 the study runs: the time step's stability limits at that l0 (the capillary one
    bites first at the finest spacing), t_end and sample_dt against dt, and each flow
    case's scene (ranges, the measurement line past the inlet ports). Without them a dt too
    large for l0 = 0.2 mm failed in every job of that l0, after the others had started. A
    list of messages; the numerics' own problems are numerics_problems'."""
    if numerics_problems(config):
        return []
    problems = []
    dt, dim = float(_get(config, "dt_s")), int(_get(config, "dim"))

    def check(label, f, *args, **kwargs):
        try:
            f(*args, **kwargs)
        except (P.ParameterError, TypeError, ValueError) as e:
            problems.append(_for_the_workflow(f"{label}: {e}"))

    kw = run_kwargs(config)
    droplet_l0 = {float(_get(config, "angle_k", "l0_mm")), float(_get(config, "reference", "l0_mm"))}
    for sec in ("optimal_k", "shapes"):
        droplet_l0 |= {float(v) for v in (config.get(sec) or {}).get("l0_mm") or []}
    for l0 in sorted(droplet_l0):
        check(f"droplets at l0 = {l0:g} mm (dt_s {dt:g} s)", _step_limits, l0, dt, dim, kw["numerics"])
    check("droplets (t_end_s, sample_dt_s)", P.check_run_times, kw["t_end_s"], dt, kw["sample_dt_s"])
    problems += _window_problems(kw)
    specs = flow_case_specs(config)
    if specs:
        problems += flow_problems(
            config, "flow", [(f"flow case {num}", l0, q) for num, l0, _k, q, _hard in specs],
            float(_get(config, "flow", "t_end_s")), float(_get(config, "flow", "line_mm")),
            float(_get(config, "flow", "angle_deg")))
    return problems


def _window_problems(kw):
    """A terminal velocity is the mean over the window (the last terminal_window_s, at most half
    the run: mps.datasets) and needs two samples there; the optimal-k search refuses a run
    without (check_search_case). A sample_dt_s of 0.3 s had run every droplet to a NaN and then
    failed every search."""
    window = P.terminal_window(kw["terminal_window_s"], kw["t_end_s"])
    if math.floor(window / kw["sample_dt_s"] + 1e-9) >= 2:
        return []
    return [f"sample_dt_s = {kw['sample_dt_s']:g} s leaves fewer than 2 samples in the droplets' terminal "
            f"window ({window:g} s: terminal_window_s, at most half of t_end_s), so no droplet would have a "
            f"terminal velocity: give sample_dt_s <= {window / 2:g} s"]


def run_notes(config):
    """What the study will run otherwise than the config reads, said at the start (a list of
    lines): an angle_k.snapshot_time_s past t_end_s is taken at t_end_s (the schema's 1 s
    default under a shorter overlay t_end_s, which is why it is not refused); the shapes
    table's attribute snapshot_time_s holds the time taken."""
    notes = []
    snap = _get(config, "angle_k", "snapshot_time_s")
    t_end = float(_get(config, "t_end_s"))
    if snap is not None and float(snap) > t_end:
        notes.append(f"angle_k.snapshot_time_s = {float(snap):g} s is past t_end_s = {t_end:g} s: the "
                     f"angle x k shapes are taken at {t_end:g} s")
    window = float(_get(config, "terminal_window_s"))
    if P.terminal_window(window, t_end) < window:
        notes.append(f"terminal_window_s = {window:g} s is more than half of t_end_s = {t_end:g} s: "
                     f"the terminal velocity is the mean over the last "
                     f"{P.terminal_window(window, t_end):g} s")
    t_shape = float(_get(config, "shapes", "time_s"))
    if t_shape > t_end:
        # shape_case, reference_case: the shape is taken at time_s, so those runs go on to it
        notes.append(f"shapes.time_s = {t_shape:g} s is past t_end_s = {t_end:g} s: the shape runs "
                     f"and the reference run go on to {t_shape:g} s")
    # a notebook's config may leave optimal_k out (it has no default l0): no fit to speak of
    l0s = list((config.get("optimal_k") or {}).get("l0_mm") or [])
    n_f_asked = int(_get(config, "optimal_k", "mode_f_count"))
    n_f = min(n_f_asked, len(l0s))
    for mode, n in (("F", n_f), ("C", len(l0s) - n_f)) if l0s else ():
        if n < 2:
            notes.append(f"optimal_k: Mode {mode} holds {n} l0 (mode_f_count = {n_f_asked} "
                         f"of {len(l0s)}): no line to fit, its fit is NaN")
        elif n == 2:
            notes.append(f"optimal_k: Mode {mode} holds 2 l0: a line through two points, its R^2 (1) "
                         f"says nothing of the fit")
    finest = float(_get(config, "speed_error", "finest_l0_mm"))
    coarser_than = [float(v) for v in l0s if float(v) < finest]
    if coarser_than:
        # speed_error.speed_error_table: every error is against the run at finest_l0_mm
        notes.append(f"speed_error.finest_l0_mm = {finest:g} mm is not the finest spacing (optimal_k.l0_mm "
                     f"holds {', '.join(f'{v:g}' for v in coarser_than)}): the speed-against-error "
                     f"table measures those against a coarser run")
    return notes


def flow_problems(config, section, cases, t_end_s, line_mm, angle_deg, inlet=P.DEFAULT_INLET):
    """The checks a flow run makes before it starts (mps.api.run_flow), for cases
    [(label, l0_mm, inflow_mm2_s)] of a config section run with these settings: the time
    step's limits at l0 (the config's dt_s and the flow numerics), t_end against dt and the
    sample interval, the scene (the line past the inlet, the inlet's own ranges). Called at
    the start for Table 3's flows and, for the targets beyond the paper, when their jobs
    enter the DAG. A list of messages."""
    from ..scenes.flow_inputs import validate_flow
    problems = []
    dt, dim = float(_get(config, "dt_s")), int(_get(config, "dim"))
    numerics = section_numerics(config, "flow")
    try:
        P.check_run_times(t_end_s, dt, t_end_s)
        if t_end_s < P.FLOW_SAMPLE_DT_S:
            # a flow run samples every FLOW_SAMPLE_DT_S (mps.api.run_flow), and refuses a shorter run
            raise P.ParameterError(f"t_end = {t_end_s!r} s is outside its valid range: at least the "
                                   f"flow's sample interval, {P.FLOW_SAMPLE_DT_S:g} s")
    except P.ParameterError as e:
        problems.append(f"{section} ({section}.t_end_s): {e}")
    for label, l0, q in cases:
        where = f"{label} (l0 = {float(l0):g} mm, {float(q):g} mm2/s)"
        try:
            _step_limits(l0, dt, dim, numerics)
            validate_flow(float(l0), float(q), float(line_mm), P.FLOW_PORTS, P.FLOW_CLEARANCE_L0,
                          t_end_s, inlet=inlet, angle_deg=float(angle_deg))
        except (P.ParameterError, TypeError, ValueError) as e:
            problems.append(_for_the_workflow(f"{where}: {e}"))
    return problems


def run_kwargs(config, section=None):
    """The run settings every droplet of the study shares (t_end, dt, sampling, window, numerics)."""
    sec = (config.get(section) or {}) if section else {}
    numerics = section_numerics(config, section)
    return {
        "t_end_s": float(sec.get("t_end_s", _get(config, "t_end_s"))),
        "dt_s": float(_get(config, "dt_s")),
        "sample_dt_s": float(_get(config, "sample_dt_s")),
        "terminal_window_s": float(_get(config, "terminal_window_s")),
        "numerics": numerics,
        "dim": int(_get(config, "dim")),
    }


def search_settings(config):
    sec = dict(config.get("optimal_k") or {})
    names = {f.name for f in dataclasses.fields(SearchSettings)}
    return SearchSettings(**{k: v for k, v in sec.items() if k in names})


def angle_k_case(config, angle_deg, k):
    kw = run_kwargs(config)
    snap = _get(config, "angle_k", "snapshot_time_s")
    return DropletCase(float(_get(config, "angle_k", "l0_mm")), float(k), float(angle_deg),
                       snapshot_time_s=None if snap is None else min(float(snap), kw["t_end_s"]),
                       label="angle_k", **kw)


def check_config(config):
    """A config dict handed to the notebook API (study_cases, flow_cases, ...) checked as the
    workflow checks its config: a typo (t_end for t_end_s) was ignored, its default used.
    ParameterError naming every problem."""
    from ..errors import ParameterError
    from .defaults import schema_problems
    # a notebook's config may hold only the sections it uses (the workflow's always has them all)
    problems = [p for p in schema_problems(config)
                if not (p.startswith("(top level): ") and p.endswith("is a required property"))]
    if problems:
        raise ParameterError("config: " + "; ".join(problems))


def _section(config, name, needs):
    """config[name], or a ParameterError naming what the section needs (a notebook config may
    leave sections out: study_cases({}) had raised KeyError 'angle_k')."""
    from ..errors import ParameterError
    sec = config.get(name)
    if not isinstance(sec, dict) or any(key not in sec for key in needs):
        raise ParameterError(f"config: section {name} with {', '.join(needs)} is needed for its cases")
    return sec


def angle_k_cases(config):
    check_config(config)
    sec = _section(config, "angle_k", ("angles_deg", "k"))
    return [angle_k_case(config, a, k) for a in sec["angles_deg"] for k in sec["k"]]


def search_case(config, l0_mm):
    return SearchCase(float(l0_mm), float(_get(config, "target_velocity_m_s")),
                      float(_get(config, "optimal_k", "angle_deg")),
                      settings=search_settings(config), **run_kwargs(config))


def search_cases(config):
    check_config(config)
    return [search_case(config, l0) for l0 in _section(config, "optimal_k", ("l0_mm",))["l0_mm"]]


def shape_case(config, l0_mm, k, label="shape"):
    kw = run_kwargs(config)
    t_snap = float(_get(config, "shapes", "time_s"))
    kw["t_end_s"] = max(t_snap, float((config.get("shapes") or {}).get("t_end_s", t_snap)))
    kw["terminal_window_s"] = P.terminal_window(kw["terminal_window_s"], kw["t_end_s"])
    angle = float(_get(config, "optimal_k", "angle_deg"))
    return DropletCase(float(l0_mm), float(k), angle, snapshot_time_s=t_snap, label=label, **kw)


def reference_case(config, k):
    case = shape_case(config, _get(config, "reference", "l0_mm"), k, label="reference")
    kw = run_kwargs(config)
    case.t_end_s = max(kw["t_end_s"], case.snapshot_time_s)
    case.terminal_window_s = kw["terminal_window_s"]
    case.angle_deg = float(_get(config, "reference", "angle_deg"))
    return case


def flow_case_specs(config):
    """[(case number, l0_mm, k, inflow_mm2_s, hard)] of the configured flow cases."""
    sec = config.get("flow") or {}
    out = []
    for key, hard in (("cases", False), ("hard_cases", True)):
        for c in sec.get(key) or []:
            out.append((int(c["case"]), float(c["l0_mm"]), c.get("k"), float(c["inflow_mm2_s"]), hard))
    return out


def flow_seeds(config, hard=False):
    sec = config.get("flow") or {}
    seeds = int(sec.get("seeds", default("flow", "seeds")))
    n = int(sec.get("hard_seeds", seeds)) if hard else seeds
    first = int(_get(config, "flow", "first_seed"))
    return list(range(first, first + n))


def flow_case(config, l0_mm, inflow_mm2_s, seed, k=None):
    for num, l0, kk, q, hard in flow_case_specs(config):
        if l0_str(l0) == l0_str(l0_mm) and inflow_str(q) == inflow_str(inflow_mm2_s):
            if k is None and kk is None:
                from ..errors import ParameterError
                raise ParameterError(f"flow case {num} (l0 = {l0:g} mm, {q:g} mm2/s) has no k: give "
                                     "its k, or flow.use_optimal_k with the optimal-k table's")
            k_use = float(kk) if k is None else float(k)
            return FlowCase(l0, k_use, q, int(seed), num, hard,
                            float(_get(config, "flow", "angle_deg")), float(_get(config, "flow", "t_end_s")),
                            float(_get(config, "flow", "line_mm")), float(_get(config, "dt_s")),
                            section_numerics(config, "flow"))
    raise KeyError(f"no flow case with l0 = {l0_mm} mm and inflow {inflow_mm2_s} mm2/s in the config")


def flow_cases(config):
    check_config(config)
    return [flow_case(config, l0, q, s) for _n, l0, _k, q, hard in flow_case_specs(config)
            for s in flow_seeds(config, hard)]


def study_cases(config):
    """The workflow's cases for a config dict (what `snakemake` runs, minus the reference
    and shapes, which need k_opt first): {"angle_k": [...], "optimal_k": [...], "flow": [...]}"""
    out = {"angle_k": angle_k_cases(config), "optimal_k": search_cases(config)}
    if (config.get("flow") or {}).get("cases"):
        out["flow"] = flow_cases(config)
    return out
