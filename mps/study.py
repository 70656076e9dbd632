"""The study's runs as small functions, shared by the Snakemake rules and notebooks.

One case in, one small xarray Dataset out:

- `DropletCase` -> `run_droplet_case`: one droplet (terminal velocity, wall
  contact, and, with a snapshot, the shape and the advancing / receding contact
  angles);
- `SearchCase` -> `run_search`: the optimal k of one l0 (the k whose terminal
  velocity equals the target), found by a log-spaced bracketing sweep and a
  log-log refinement, with a perturbed-start ensemble where the velocity is
  not monotonic in k (see `run_search`);
- `FlowCase` -> `run_flow_case`: one seed of one Table 3 flow case.

`run_cases(cases, n_jobs=2)` runs a list of them in parallel with joblib and
returns the same tables the workflow writes (`angle_k`, `optimal_k`,
`optimal_k_runs`, `mode_fits`, `flow_stats`, `shapes`). Parameters are put into
paths by `param_*` (`l0_mm=0.200`, `k=14.000`, `angle_deg=50`), never by a
float's repr.

Units at this edge are the paper's: l0 in mm, angles in degrees, inflow in
mm^2/s, velocities in m/s.
"""

import contextlib
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from . import api
from .provenance import provenance_attrs, write_netcdf, write_text

TARGET_VELOCITY_M_S = api.U_F_REFERENCE_M_S   # the paper's reference terminal velocity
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


def param_l0(x):
    return f"l0_mm={l0_str(x)}"


def param_k(x):
    return f"k={k_str(x)}"


def param_angle(x):
    return f"angle_deg={angle_str(x)}"


def param_inflow(x):
    return f"inflow_mm2_s={inflow_str(x)}"


def param_seed(s):
    return f"seed={int(s)}"


def param_perturb(x):
    return f"perturb_l0={fmt_fixed(x, 3)}"


def round_k(k):
    """k as the search runs it: 5 significant digits, so that its path name (3 decimals)
    is unique for every k >= 0.01 it can pick."""
    return float(f"{float(k):.5g}")


# --------------------------------------------------------------------------- cases

@dataclass
class DropletCase:
    l0_mm: float
    k: float
    angle_deg: float = 50.0
    t_end_s: float = 2.0
    dt_s: float = 5.0e-5
    sample_dt_s: float = 0.005
    terminal_window_s: float = 0.5
    snapshot_time_s: float | None = None
    perturb_l0: float = 0.0
    seed: int = 0
    numerics: dict = field(default_factory=dict)
    label: str = "angle_k"            # which table it belongs to: angle_k, shape, reference

    def path_parts(self):
        parts = [param_l0(self.l0_mm), param_angle(self.angle_deg), param_k(self.k)]
        if self.perturb_l0 > 0:
            parts += [param_perturb(self.perturb_l0), param_seed(self.seed)]
        return parts


@dataclass
class SearchSettings:
    """How `run_search` looks for the optimal k (defaults: config/config.yaml)."""
    mode_f_k: float = 14.0            # first guess where the Mode C theory is below it
    bracket_points: int = 5           # log-spaced k of the first sweep, centred on the guess
    bracket_ratio: float = 2 ** 0.5   # ratio of neighbouring k in the sweep
    max_expansions: int = 6           # extra k beyond the sweep's ends until bracketed
    rel_tol: float = 0.01             # |u(k_opt) - target| / target accepted
    max_refine: int = 4               # log-log interpolation rounds
    nonmonotonic_tol: float = 0.02    # a rise of u with k larger than this * target is real
    contact_mode_c: float = 0.5       # wall-contact fraction above which the state is Mode C
    perturb_l0: float = 0.02          # start displacement of the repeats (in l0)
    perturb_seeds: int = 5            # perturbed starts per k where non-monotonic
    k_min: float = 0.01
    k_max: float = 1.0e5


@dataclass
class SearchCase:
    l0_mm: float
    target_velocity_m_s: float = TARGET_VELOCITY_M_S
    angle_deg: float = 50.0
    t_end_s: float = 2.0
    dt_s: float = 5.0e-5
    sample_dt_s: float = 0.005
    terminal_window_s: float = 0.5
    numerics: dict = field(default_factory=dict)
    settings: SearchSettings = field(default_factory=SearchSettings)


@dataclass
class FlowCase:
    l0_mm: float
    k: float
    inflow_mm2_s: float
    seed: int = 0
    case: int = 0                     # Table 3 case number (10+ for the l0 = 0.5 mm hard cases)
    hard: bool = False
    angle_deg: float = 50.0
    t_end_s: float = 2.0
    line_mm: float = 500.0
    dt_s: float = 5.0e-5
    numerics: dict = field(default_factory=dict)

    def path_parts(self):
        return [param_l0(self.l0_mm), param_inflow(self.inflow_mm2_s), param_seed(self.seed)]


# --------------------------------------------------------------------------- config -> cases

def _run_kw(config, section=None):
    sec = (config.get(section) or {}) if section else {}
    numerics = dict(config.get("numerics") or {})
    numerics.update(sec.get("numerics") or {})
    return {
        "t_end_s": float(sec.get("t_end_s", config.get("t_end_s", 2.0))),
        "dt_s": float(config.get("dt_s", 5.0e-5)),
        "sample_dt_s": float(config.get("sample_dt_s", 0.005)),
        "terminal_window_s": float(config.get("terminal_window_s", 0.5)),
        "numerics": numerics,
    }


def search_settings(config):
    sec = dict(config.get("optimal_k") or {})
    names = {f.name for f in dataclasses.fields(SearchSettings)}
    return SearchSettings(**{k: v for k, v in sec.items() if k in names})


def angle_k_case(config, angle_deg, k):
    sec = config["angle_k"]
    kw = _run_kw(config)
    snap = sec.get("snapshot_time_s")
    return DropletCase(float(sec["l0_mm"]), float(k), float(angle_deg),
                       snapshot_time_s=None if snap is None else min(float(snap), kw["t_end_s"]),
                       label="angle_k", **kw)


def angle_k_cases(config):
    sec = config["angle_k"]
    return [angle_k_case(config, a, k) for a in sec["angles_deg"] for k in sec["k"]]


def search_case(config, l0_mm):
    kw = _run_kw(config)
    return SearchCase(float(l0_mm), float(config.get("target_velocity_m_s", TARGET_VELOCITY_M_S)),
                      float(config.get("optimal_k", {}).get("angle_deg", 50.0)),
                      settings=search_settings(config), **kw)


def search_cases(config):
    return [search_case(config, l0) for l0 in config["optimal_k"]["l0_mm"]]


def shape_case(config, l0_mm, k, label="shape"):
    sec = config.get("shapes") or {}
    kw = _run_kw(config)
    t_snap = float(sec.get("time_s", 1.0))
    kw["t_end_s"] = max(t_snap, float(sec.get("t_end_s", t_snap)))
    kw["terminal_window_s"] = min(kw["terminal_window_s"], 0.5 * kw["t_end_s"])
    angle = float(config.get("optimal_k", {}).get("angle_deg", 50.0))
    return DropletCase(float(l0_mm), float(k), angle, snapshot_time_s=t_snap, label=label, **kw)


def reference_case(config, k):
    ref = config["reference"]
    case = shape_case(config, ref["l0_mm"], k, label="reference")
    kw = _run_kw(config)
    case.t_end_s = max(kw["t_end_s"], case.snapshot_time_s)
    case.terminal_window_s = kw["terminal_window_s"]
    case.angle_deg = float(ref.get("angle_deg", 50.0))
    return case


def flow_case_specs(config):
    """[(case number, l0_mm, k, inflow_mm2_s, hard)] of the configured flow cases."""
    sec = config.get("flow") or {}
    out = []
    for c in sec.get("cases") or []:
        out.append((int(c["case"]), float(c["l0_mm"]), c.get("k"), float(c["inflow_mm2_s"]), False))
    for c in sec.get("hard_cases") or []:
        out.append((int(c["case"]), float(c["l0_mm"]), c.get("k"), float(c["inflow_mm2_s"]), True))
    return out


def flow_seeds(config, hard=False):
    sec = config.get("flow") or {}
    n = int(sec.get("hard_seeds", sec.get("seeds", 10)) if hard else sec.get("seeds", 10))
    first = int(sec.get("first_seed", 0))
    return list(range(first, first + n))


def flow_case(config, l0_mm, inflow_mm2_s, seed, k=None):
    sec = config.get("flow") or {}
    for num, l0, kk, q, hard in flow_case_specs(config):
        if l0_str(l0) == l0_str(l0_mm) and inflow_str(q) == inflow_str(inflow_mm2_s):
            k_use = float(kk) if k is None else float(k)
            numerics = dict(config.get("numerics") or {})
            numerics.update(sec.get("numerics") or {})
            return FlowCase(l0, k_use, q, int(seed), num, hard,
                            float(sec.get("angle_deg", 50.0)), float(sec.get("t_end_s", 2.0)),
                            float(sec.get("line_mm", 500.0)), float(config.get("dt_s", 5.0e-5)),
                            numerics)
    raise KeyError(f"no flow case with l0 = {l0_mm} mm and inflow {inflow_mm2_s} mm2/s in the config")


def flow_cases(config):
    return [flow_case(config, l0, q, s) for _n, l0, _k, q, hard in flow_case_specs(config)
            for s in flow_seeds(config, hard)]


# --------------------------------------------------------------------------- helpers

@contextlib.contextmanager
def log_to(path):
    """Send stdout and stderr (and Python warnings) to `path` while the block runs."""
    if path is None:
        yield
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", buffering=1) as fh:
        old = sys.stdout, sys.stderr
        sys.stdout = sys.stderr = fh
        try:
            yield
        finally:
            sys.stdout, sys.stderr = old


def _say(log, msg):
    if log is not None:
        log(msg)


def warmup(out=None, flow=True):
    """Load or compile the solver once on tiny cases (droplet, and flow if present)."""
    lines = []
    t0 = time.perf_counter()
    ds = api.run_droplet(2.127, 1.0, t_end_s=2.0e-3, sample_dt_s=1.0e-3)
    lines.append(f"droplet: {time.perf_counter() - t0:.1f} s, status {ds.attrs['status']}")
    run_flow = getattr(api, "run_flow", None)
    if flow and run_flow is not None:
        t1 = time.perf_counter()
        try:
            fl = run_flow(4.254, 250.0, 333.0, 0, t_end_s=0.02, line_mm=20.0)
            lines.append(f"flow: {time.perf_counter() - t1:.1f} s, status {fl.attrs['status']}")
        except Exception as exc:  # a flow scene still being written must not stop the droplets
            lines.append(f"flow: skipped ({type(exc).__name__}: {exc})")
    elif flow:
        lines.append("flow: mps.api has no run_flow yet")
    prov = provenance_attrs()
    lines += [f"{k}: {v}" for k, v in prov.items()]
    text = "\n".join(lines) + "\n"
    if out is not None:
        write_text(text, out)
    return text


def _main_cluster(x, y, link):
    """Indices of the largest connected group (links shorter than `link`)."""
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    pts = np.column_stack([x, y])
    ok = np.all(np.isfinite(pts), axis=1)
    idx = np.flatnonzero(ok)
    if len(idx) <= 1:
        return idx
    graph = cKDTree(pts[idx]).sparse_distance_matrix(cKDTree(pts[idx]), link, output_type="coo_matrix")
    _n, labels = connected_components(graph, directed=False)
    counts = np.bincount(labels)
    return idx[labels == int(np.argmax(counts))]


def contact_angles(x, y, l0_m, direction=1.0, link_l0=3.1, fit_fraction=0.3, min_rows=2):
    """Advancing and receding contact angles (degrees, inside the liquid) from a shape.

    x, y: particle positions (m), the wall at y = 0, x down the slope. Of the main
    cluster, the particles are binned into rows of height l0; in each of the
    lowest rows (those within `fit_fraction` of the droplet's height, at least
    `min_rows`) the front-most and rear-most particle mark the outline. A line
    x = a + b y through each edge gives the angle between the wall and the
    interface: theta = acos(-b / sqrt(1 + b^2)) at the front (the liquid lies
    behind it), acos(b / sqrt(1 + b^2)) at the rear. `direction` is the sign of
    the motion (the front is the downslope edge when it is positive).
    Returns (advancing, receding, rows used); NaN where fewer than `min_rows`
    rows exist (a film one particle high has no angle to measure).
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    keep = _main_cluster(x, y, link_l0 * l0_m)
    if len(keep) < 3:
        return math.nan, math.nan, 0
    x, y = x[keep], y[keep]
    rows = np.rint(y / l0_m).astype(int)
    r0 = rows.min()
    height_rows = rows.max() - r0 + 1
    n_fit = max(min_rows, int(math.ceil(fit_fraction * height_rows)))
    use = [r for r in range(r0, r0 + n_fit) if np.any(rows == r)]
    if len(use) < min_rows:
        return math.nan, math.nan, len(use)
    yy = np.array([np.mean(y[rows == r]) for r in use])
    front = np.array([np.max(x[rows == r]) for r in use])
    rear = np.array([np.min(x[rows == r]) for r in use])
    if direction < 0:
        front, rear = -rear, -front
    b_front = np.polyfit(yy, front, 1)[0]
    b_rear = np.polyfit(yy, rear, 1)[0]
    adv = math.degrees(math.acos(-b_front / math.sqrt(1.0 + b_front ** 2)))
    rec = math.degrees(math.acos(b_rear / math.sqrt(1.0 + b_rear ** 2)))
    return adv, rec, len(use)


# --------------------------------------------------------------------------- droplet runs

_CASE_ATTRS = ("t_end_s", "sample_dt_s", "terminal_window_s", "perturb_l0", "seed")


def run_droplet_case(case: DropletCase, progress=False):
    """One droplet; the run_droplet Dataset plus contact angles and the case's label."""
    snaps = () if case.snapshot_time_s is None else (float(case.snapshot_time_s),)
    ds = api.run_droplet(case.l0_mm, case.k, case.angle_deg, t_end_s=case.t_end_s, dt_s=case.dt_s,
                         sample_dt_s=case.sample_dt_s, terminal_window_s=case.terminal_window_s,
                         progress=progress, snapshot_times_s=snaps, perturb_l0=case.perturb_l0,
                         seed=case.seed, **case.numerics)
    adv = rec = math.nan
    rows = 0
    if snaps and "snapshot_x" in ds:
        direction = 1.0 if not np.isfinite(float(ds.vx[-1])) or float(ds.vx[-1]) >= 0 else -1.0
        adv, rec, rows = contact_angles(ds.snapshot_x.values[-1], ds.snapshot_y.values[-1],
                                        case.l0_mm * 1e-3, direction)
    ds["advancing_angle"] = ((), adv, {
        "units": "degree", "long_name": "advancing (downslope) contact angle at the snapshot",
        "method": "line through the front-most particle of the lowest rows"})
    ds["receding_angle"] = ((), rec, {
        "units": "degree", "long_name": "receding (upslope) contact angle at the snapshot",
        "method": "line through the rear-most particle of the lowest rows"})
    ds["contact_angle_rows"] = ((), rows, {"units": "1", "long_name": "particle rows the angles use"})
    ds.attrs.update({"case_label": case.label, "case_numerics": json.dumps(case.numerics, sort_keys=True),
                     "snapshot_time_s": -1.0 if case.snapshot_time_s is None else
                     float(case.snapshot_time_s)})
    return ds


def _cached_matches(ds, case):
    want = api.make_params(case.l0_mm, case.k, case.angle_deg, case.dt_s, **case.numerics).as_attrs()
    for key, v in want.items():
        got = ds.attrs.get(f"param_{key}")
        if got is None or not np.isclose(float(got), float(v), rtol=1e-9, atol=0.0):
            return False
    for key in _CASE_ATTRS:
        got = ds.attrs.get(key)
        want_v = getattr(case, key)
        if key == "terminal_window_s":
            want_v = min(want_v, 0.5 * case.t_end_s)
        if got is None or not np.isclose(float(got), float(want_v), rtol=1e-9, atol=0.0):
            return False
    return True


def run_droplet_cached(case: DropletCase, cache_dir=None, log=None):
    """run_droplet_case, reusing `cache_dir/<params>.nc` when it holds the same run."""
    path = None
    if cache_dir is not None:
        path = Path(cache_dir, "_".join(case.path_parts()) + ".nc")
        if path.exists():
            try:
                with xr.open_dataset(path) as ds:
                    ds = ds.load()
                if _cached_matches(ds, case):
                    _say(log, f"  reuse {path.name}")
                    return ds
            except (OSError, ValueError):
                pass
    ds = run_droplet_case(case)
    if path is not None:
        write_netcdf(drop_snapshots(ds), path)
    return ds


def drop_snapshots(ds):
    names = [v for v in ds.data_vars if v.startswith("snapshot_")]
    return ds.drop_vars(names + [c for c in ("snapshot_time",) if c in ds.coords])


def terminal_scalars(ds):
    """The few numbers of a droplet run the tables keep."""
    return {
        "terminal_velocity": float(ds.terminal_velocity),
        "terminal_drift": float(ds.terminal_drift),
        "contact_fraction": float(ds.contact_fraction_terminal),
        "n_detached_max": int(ds.n_detached_max),
        "wall_time_s": float(ds.wall_time_s),
        "status": str(ds.attrs.get("status", "unknown")),
    }


# --------------------------------------------------------------------------- optimal-k search

def theory_coefficient(target_velocity_m_s=TARGET_VELOCITY_M_S, angle_deg=50.0):
    """eq. 18 k / l0^2 (l0 in mm) from the solver's own constants."""
    return float(api.constants(1.0, u_f_m_s=target_velocity_m_s, angle_deg=angle_deg)["mode_c_coefficient"])


def first_guess_k(l0_mm, target_velocity_m_s=TARGET_VELOCITY_M_S, angle_deg=50.0, mode_f_k=14.0):
    """Mode C theory (eq. 18) where it exceeds the Mode F value, else the Mode F value."""
    return max(theory_coefficient(target_velocity_m_s, angle_deg) * l0_mm ** 2, float(mode_f_k))


def crossings(k, u, target):
    """Indices i where u - target changes sign between k[i] and k[i+1] (k sorted).

    Returns a list of (i, direction), direction -1 for a fall through the target
    (the expected one: u falls with k) and +1 for a rise."""
    d = np.asarray(u, float) - target
    out = []
    for i in range(len(d) - 1):
        a, b = d[i], d[i + 1]
        if a > 0 >= b or (a == 0 and i == 0 and b < 0):
            out.append((i, -1))
        elif a < 0 <= b:
            out.append((i, +1))
    return out


def loglog_root(k1, u1, k2, u2, target):
    """k where the line through (log k, log u) of two points meets log(target)."""
    if not (u1 > 0 and u2 > 0) or k1 == k2 or u1 == u2:
        # fall back to linear in k when a velocity is not positive
        if u1 == u2:
            return math.sqrt(k1 * k2)
        return k1 + (target - u1) * (k2 - k1) / (u2 - u1)
    a1, a2 = math.log(k1), math.log(k2)
    b1, b2 = math.log(u1), math.log(u2)
    return math.exp(a1 + (math.log(target) - b1) * (a2 - a1) / (b2 - b1))


def _curve_root(k, u, target):
    """(k at the crossing(s) of a sampled curve, number of crossings): the log-log
    root for one crossing, the geometric mean of the first and last otherwise."""
    order = np.argsort(k)
    k = np.asarray(k, float)[order]
    u = np.asarray(u, float)[order]
    ok = np.isfinite(u)
    k, u = k[ok], u[ok]
    cr = crossings(k, u, target)
    if not cr:
        return math.nan, 0, []
    roots = [loglog_root(k[i], u[i], k[i + 1], u[i + 1], target) for i, _ in cr]
    if len(roots) == 1:
        return roots[0], 1, roots
    return math.sqrt(min(roots) * max(roots)), len(roots), roots


def run_search(case: SearchCase, cache_dir=None, log=print):
    """The optimal k of one l0: the k whose terminal velocity equals the target.

    1. Bracket: `bracket_points` k, log-spaced by `bracket_ratio` around the first
       guess (Mode C theory k = coef l0^2 of eq. 18 where that exceeds the Mode F
       value `mode_f_k`), extended past whichever end has not reached the target
       (up to `max_expansions` more k) until the target is bracketed.
    2. Check: the velocities are sorted by k and every sign change of u - target
       is a crossing. One falling crossing, no rise of u with k beyond
       `nonmonotonic_tol` * target and the same state (wall contact above or
       below `contact_mode_c`) at both ends of the bracket: a regular point.
    3. Regular: log-log interpolation between the bracketing pair gives k*, a run
       at k* measures its residual; while |residual| > rel_tol * target the bracket
       is narrowed to k* and its neighbour (at most `max_refine` rounds). If u(k*)
       falls outside its bracket's velocities, or the rounds end farther than
       rel_tol from the target (a jump inside the bracket), the point is
       irregular after all: "ok" always means within rel_tol.
    4. Irregular (several crossings, a rise, a state switch, or an inconsistent
       refinement): every k of the region spanning the crossings (and the
       log-midpoints between them) is repeated from `perturb_seeds` perturbed
       starts (perturb_l0 * l0, seeds 1..n; seed 0 is the exact start). k_opt is
       the crossing of the ensemble-mean curve, k_opt_std the scatter of the
       seeds' own crossings, and all seeds are run at k_opt for the velocity,
       its scatter and the residual. Nothing is interpolated across a jump
       without saying so: `search_status` is "irregular" and n_crossings,
       k_cross_min/max and the contact fractions are in the result.
    Every run is kept (dim `run`): k, seed, perturbation, stage, velocity,
    drift, contact fraction, status.
    """
    s = case.settings
    target = float(case.target_velocity_m_s)
    t_start = time.perf_counter()
    records = []
    runs_by_key = {}

    def run(k, seed=0, perturb=0.0, stage="bracket"):
        k = min(max(round_k(k), s.k_min), s.k_max)
        key = (k, int(seed), float(perturb))
        if key in runs_by_key:
            return runs_by_key[key]
        dc = DropletCase(case.l0_mm, k, case.angle_deg, case.t_end_s, case.dt_s, case.sample_dt_s,
                         case.terminal_window_s, None, float(perturb), int(seed), dict(case.numerics),
                         label="search")
        ds = run_droplet_cached(dc, cache_dir, log)
        rec = {"k": k, "seed": int(seed), "perturb_l0": float(perturb), "stage": stage,
               **terminal_scalars(ds)}
        if not records:
            run.n_particles = int(ds.n_particles)
            run.volume_mm2 = float(ds.volume_mm2)
        records.append(rec)
        runs_by_key[key] = rec
        _say(log, f"  l0={l0_str(case.l0_mm)} {stage:9s} k={k:10.4f} seed={seed} "
                  f"u={rec['terminal_velocity']:.4f} m/s contact={rec['contact_fraction']:.2f} "
                  f"{rec['status']}")
        return rec

    def base_curve():
        recs = sorted((r for r in records if r["seed"] == 0 and r["perturb_l0"] == 0.0),
                      key=lambda r: r["k"])
        return (np.array([r["k"] for r in recs]), np.array([r["terminal_velocity"] for r in recs]),
                np.array([r["contact_fraction"] for r in recs]))

    k0 = first_guess_k(case.l0_mm, target, case.angle_deg, s.mode_f_k)
    _say(log, f"search l0={l0_str(case.l0_mm)} mm: target {target:.4f} m/s, first guess k={k0:.3f}")
    n = max(2, int(s.bracket_points))
    for i in range(n):
        run(k0 * s.bracket_ratio ** (i - (n - 1) / 2.0))
    for _ in range(int(s.max_expansions)):
        k, u, _c = base_curve()
        fin = np.isfinite(u)
        if not fin.any():
            break
        if np.all(u[fin] > target):        # still too fast everywhere: more friction
            if k.max() >= s.k_max:
                break
            run(k.max() * s.bracket_ratio, stage="expand")
        elif np.all(u[fin] < target):      # too slow everywhere: less friction
            if k.min() <= s.k_min:
                break
            run(k.min() / s.bracket_ratio, stage="expand")
        else:
            break

    k, u, c = base_curve()
    fin = np.isfinite(u)
    kf, uf, cf = k[fin], u[fin], c[fin]
    cr = crossings(kf, uf, target)
    rises = np.diff(uf) > s.nonmonotonic_tol * target
    reasons = []
    if len(cr) > 1:
        reasons.append(f"{len(cr)} crossings")
    if any(d > 0 for _i, d in cr):
        reasons.append("rising crossing")
    if rises.any():
        reasons.append("velocity rises with k")
    result = {"k_opt": math.nan, "k_opt_std": 0.0, "velocity": math.nan, "velocity_std": 0.0,
              "contact_fraction": math.nan, "n_seeds": 1}
    status = "ok"
    if not cr:
        status = "not_bracketed"
        reasons.append(f"u in [{np.nanmin(u):.4f}, {np.nanmax(u):.4f}] m/s for k in "
                       f"[{k.min():.4g}, {k.max():.4g}]")
    else:
        i0 = cr[0][0]
        state = cf >= s.contact_mode_c
        if len(cr) == 1 and state[i0] != state[i0 + 1]:
            reasons.append("state switch across the bracket "
                           f"(contact {cf[i0]:.2f} -> {cf[i0 + 1]:.2f})")
    if cr and not reasons:
        i0 = cr[0][0]
        lo = (kf[i0], uf[i0])
        hi = (kf[i0 + 1], uf[i0 + 1])
        for _ in range(max(1, int(s.max_refine))):
            ks = loglog_root(lo[0], lo[1], hi[0], hi[1], target)
            ks = min(max(ks, lo[0]), hi[0])
            rec = run(ks, stage="refine")
            us = rec["terminal_velocity"]
            result.update(k_opt=rec["k"], velocity=us, contact_fraction=rec["contact_fraction"])
            tol = 0.5 * s.nonmonotonic_tol * target
            if not np.isfinite(us) or us > lo[1] + tol or us < hi[1] - tol:
                reasons.append(f"refinement at k={rec['k']:.4g} gave u={us:.4f} outside its bracket "
                               f"[{hi[1]:.4f}, {lo[1]:.4f}]")
                break
            if abs(us - target) <= s.rel_tol * target:
                break
            if us > target:
                lo = (rec["k"], us)
            else:
                hi = (rec["k"], us)
            if hi[0] / lo[0] < 1.0 + 1e-4:
                break
        us = result["velocity"]
        if not reasons and not abs(us - target) <= s.rel_tol * target:
            # a jump inside the bracket (or too few rounds): not a regular point
            reasons.append(f"refinement ended at u={us:.4f} m/s, {abs(us / target - 1):.1%} from "
                           f"the target (rel_tol {s.rel_tol:.1%}) within bracket "
                           f"[{lo[0]:.4g}, {hi[0]:.4g}]")
    all_roots = [loglog_root(kf[i], uf[i], kf[i + 1], uf[i + 1], target) for i, _ in cr]
    if reasons and cr:
        status = "irregular"
        # the region spanning every crossing (and every rise), with log-midpoints
        idx = [i for i, _ in cr]
        if rises.any():
            idx += list(np.flatnonzero(rises))
        a, b = min(idx), max(idx) + 1
        grid = list(kf[a:b + 1])
        mids = [math.sqrt(grid[j] * grid[j + 1]) for j in range(len(grid) - 1)]
        grid = sorted({round_k(g) for g in grid + mids})
        seeds = list(range(0, int(s.perturb_seeds) + 1))
        for g in grid:
            for sd in seeds:
                run(g, sd, 0.0 if sd == 0 else s.perturb_l0, stage="perturbed")
        def ensemble():
            ens = [r for r in records if r["stage"] in ("perturbed", "verify") or
                   (r["seed"] == 0 and round_k(r["k"]) in grid)]
            return pd.DataFrame(ens).drop_duplicates(subset=["k", "seed"])

        table = ensemble()
        mean_curve = table.groupby("k")["terminal_velocity"].mean()
        k_mean, n_mean, _roots = _curve_root(mean_curve.index.values, mean_curve.values, target)
        all_roots.extend(_roots)
        seed_roots = []
        for _sd, grp in table.groupby("seed"):
            r, _nr, every = _curve_root(grp["k"].values, grp["terminal_velocity"].values, target)
            all_roots.extend(every)
            if np.isfinite(r):
                seed_roots.append(r)
        # every start at the mean curve's crossing; the runs there join the curve and
        # the crossing is taken again, until the ensemble mean is within rel_tol of
        # the target or within two standard errors of it (max_refine rounds)
        for _ in range(max(1, int(s.max_refine))):
            if not np.isfinite(k_mean):
                break
            vers = [run(k_mean, sd, 0.0 if sd == 0 else s.perturb_l0, stage="verify") for sd in seeds]
            uv = np.array([r["terminal_velocity"] for r in vers])
            cv = np.array([r["contact_fraction"] for r in vers])
            result.update(k_opt=vers[0]["k"], velocity=float(np.nanmean(uv)),
                          velocity_std=float(np.nanstd(uv)), contact_fraction=float(np.nanmean(cv)),
                          n_seeds=len(seeds))
            sem = result["velocity_std"] / math.sqrt(max(1, int(np.isfinite(uv).sum()) - 1))
            if abs(result["velocity"] - target) <= max(s.rel_tol * target, 2.0 * sem):
                break
            table = ensemble()
            mean_curve = table.groupby("k")["terminal_velocity"].mean()
            k_new, n_mean, _roots = _curve_root(mean_curve.index.values, mean_curve.values, target)
            if not np.isfinite(k_new) or round_k(k_new) == result["k_opt"]:
                break
            k_mean = k_new
        result["k_opt_std"] = float(np.std(seed_roots)) if len(seed_roots) > 1 else math.nan
        result["n_seed_roots"] = len(seed_roots)
        reasons.append(f"mean curve: {n_mean} crossing(s); seeds with a crossing: {len(seed_roots)}")
    all_k = np.array([r["k"] for r in records])
    all_u = np.array([r["terminal_velocity"] for r in records])
    all_c = np.array([r["contact_fraction"] for r in records])
    roots = all_roots
    near = np.zeros(len(records), bool)
    if np.isfinite(result["k_opt"]):
        near = np.abs(np.log(all_k / result["k_opt"])) <= math.log(s.bracket_ratio) * 1.0001
    residual = result["velocity"] - target
    cfrac = result["contact_fraction"]
    out = {
        "k_opt": (result["k_opt"], "1", "optimal roughness parameter k (terminal velocity = target)"),
        "k_opt_std": (result["k_opt_std"], "1",
                      "scatter (std) of k_opt over perturbed starts (0: regular point, one run)"),
        "velocity_at_k_opt": (result["velocity"], "m s-1",
                              "terminal velocity at k_opt (mean over seeds where repeated)"),
        "velocity_std": (result["velocity_std"], "m s-1", "std of the terminal velocity over seeds at k_opt"),
        "residual": (residual, "m s-1", "terminal velocity at k_opt minus the target"),
        "residual_rel": (residual / target, "1", "residual / target"),
        "contact_fraction": (cfrac, "1", "wall-contact fraction at k_opt (terminal window)"),
        "n_crossings": (len(cr), "1", "crossings of the target by the exact-start velocity curve"),
        "k_cross_min": (min(roots) if roots else math.nan, "1",
                        "smallest k where a velocity curve (exact start, each seed, their mean) "
                        "crosses the target"),
        "k_cross_max": (max(roots) if roots else math.nan, "1",
                        "largest k where a velocity curve crosses the target"),
        "spread_k": ((max(roots) - min(roots)) if roots else math.nan, "1",
                     "k_cross_max - k_cross_min (0 for a single crossing of a single curve)"),
        "velocity_spread": (float(np.nanmax(all_u[near]) - np.nanmin(all_u[near])) if near.sum() > 1
                            else math.nan, "m s-1",
                            "range of the velocities of all runs within one sweep step of k_opt"),
        "contact_fraction_min": (float(np.nanmin(all_c[near])) if near.any() else math.nan, "1",
                                 "smallest wall-contact fraction near k_opt"),
        "contact_fraction_max": (float(np.nanmax(all_c[near])) if near.any() else math.nan, "1",
                                 "largest wall-contact fraction near k_opt"),
        "k_first_guess": (k0, "1", "first guess of the bracketing sweep"),
        "k_theory": (theory_coefficient(target, case.angle_deg) * case.l0_mm ** 2, "1",
                     "Mode C theory k = coef l0^2 (eq. 18)"),
        "n_runs": (len(records), "1", "droplet runs of the search"),
        "n_seeds": (result["n_seeds"], "1", "starts run at k_opt"),
        "n_particles": (getattr(run, "n_particles", -1), "1", "particles in the droplet"),
        "volume_mm2": (getattr(run, "volume_mm2", math.nan), "mm2", "droplet volume N l0^2"),
        "target_velocity": (target, "m s-1", "target terminal velocity (the reference's)"),
        "search_wall_time_s": (time.perf_counter() - t_start, "s", "wall time of the search"),
    }
    if np.isfinite(cfrac):
        mode = "C" if cfrac >= s.contact_mode_c else "F"
    else:
        mode = "?"
    ds = xr.Dataset({name: ((), v, {"units": u, "long_name": ln}) for name, (v, u, ln) in out.items()})
    df = pd.DataFrame(records)
    ds = ds.assign_coords(run=("run", np.arange(len(df)), {"long_name": "run of the search"}))
    meta = {"k": ("1", "roughness parameter k"), "seed": ("1", "seed of the perturbed start"),
            "perturb_l0": ("1", "start perturbation in l0"), "stage": ("", "search stage"),
            "terminal_velocity": ("m s-1", "terminal velocity"),
            "terminal_drift": ("m s-2", "slope of vx over the terminal window"),
            "contact_fraction": ("1", "wall-contact fraction (terminal window)"),
            "n_detached_max": ("1", "largest number of detached particles"),
            "wall_time_s": ("s", "wall time of the run"), "status": ("", "run status")}
    for col, (u, ln) in meta.items():
        vals = df[col].values.astype(str) if u == "" else df[col].values
        attrs = {"long_name": ln} if u == "" else {"units": u, "long_name": ln}
        ds[f"run_{col}"] = ("run", vals, attrs)
    ds.attrs.update({
        "title": f"optimal-k search at l0 = {l0_str(case.l0_mm)} mm",
        "l0_mm": float(case.l0_mm), "angle_deg": float(case.angle_deg), "t_end_s": float(case.t_end_s),
        "dt_s": float(case.dt_s), "search_status": status, "mode_by_contact": mode,
        "notes": "; ".join(reasons) if reasons else "single crossing, monotonic",
        "settings": json.dumps(dataclasses.asdict(s), sort_keys=True),
        "numerics": json.dumps(case.numerics, sort_keys=True), "Conventions": "CF-1.8",
    })
    ds.attrs.update(provenance_attrs())
    _say(log, f"search l0={l0_str(case.l0_mm)}: {status}, k_opt={result['k_opt']:.4f} "
              f"u={result['velocity']:.4f} residual={residual:+.4f} m/s ({ds.attrs['notes']})")
    return ds


def best_k(search_ds):
    """k_opt of a search, or (when it found none) the k of the run closest to the target."""
    k = float(search_ds.k_opt)
    if np.isfinite(k):
        return k
    u = search_ds.run_terminal_velocity.values
    d = np.abs(np.where(np.isfinite(u), u, np.inf) - float(search_ds.target_velocity))
    return float(search_ds.run_k.values[int(np.argmin(d))])


# --------------------------------------------------------------------------- flow runs

def has_run_flow():
    return getattr(api, "run_flow", None) is not None


def run_flow_case(case: FlowCase, progress=False):
    run_flow = getattr(api, "run_flow", None)
    if run_flow is None:
        raise NotImplementedError("mps.api has no run_flow yet (the flow scene is being written)")
    ds = run_flow(case.l0_mm, case.k, case.inflow_mm2_s, int(case.seed), angle_deg=case.angle_deg,
                  t_end_s=case.t_end_s, line_mm=case.line_mm, dt_s=case.dt_s, progress=progress,
                  **case.numerics)
    ds.attrs.update({"case": int(case.case), "hard_case": int(bool(case.hard)),
                     "case_numerics": json.dumps(case.numerics, sort_keys=True)})
    return ds


# --------------------------------------------------------------------------- tables

def load_all(paths):
    """Open and load a list of netCDF files (closing each)."""
    out = []
    for p in paths:
        with xr.open_dataset(p) as ds:
            out.append(ds.load())
    return out


def _var(values, units, long_name, dims):
    attrs = {"long_name": long_name}
    if units is not None:
        attrs["units"] = units
    return (dims, values, attrs)


def finalize_table(ds, title, config=None, sources=None):
    """CF-style global attributes and provenance (and the config, as JSON)."""
    ds.attrs.update({"title": title, "Conventions": "CF-1.8",
                     "institution": "mps-wallflow study", "source": "mps (Numba MPS solver)"})
    ds.attrs.update(provenance_attrs())
    if config is not None:
        ds.attrs["config"] = json.dumps(config, sort_keys=True, default=str)
    if sources is not None:
        ds.attrs["n_source_files"] = len(sources)
    ds.attrs["history"] = f"{ds.attrs['created_utc']} written by mps.study"
    return ds


def csv_paths(nc_path, ds, main_dims=None):
    """The CSV copies `write_table` writes for `ds`: `<stem>.csv` holds every variable
    whose dims lie within the main dims (`main_dims`, or the dims of the most
    variables, ties to the fewest dims), broadcast; any other group of dims gets
    `<stem>_<its dims not in main>.csv`."""
    nc_path = Path(nc_path)
    groups = {}
    for name, var in ds.data_vars.items():
        groups.setdefault(tuple(var.dims), []).append(name)
    if main_dims is not None:
        main = tuple(main_dims)
    else:
        main = max(groups, key=lambda d: (len(groups[d]), -len(d))) if groups else ()
    out = {nc_path.with_suffix(".csv"): []}
    for dims, names in groups.items():
        if set(dims) <= set(main):
            out[nc_path.with_suffix(".csv")] += names
        else:
            extra = "_".join(d for d in dims if d not in main)
            out.setdefault(nc_path.with_name(f"{nc_path.stem}_{extra}.csv"), []).extend(names)
    return out


def write_table(ds, nc_path, main_dims=None):
    """netCDF (atomic) and its CSV copies (see csv_paths); each CSV starts with a
    '#' line giving the units of its columns. Returns the CSV paths."""
    nc_path = Path(nc_path)
    write_netcdf(ds, nc_path)
    written = []
    for path, names in csv_paths(nc_path, ds, main_dims).items():
        sub = ds[names]
        if any(sub[n].ndim for n in names):
            df = sub.to_dataframe()
            df = df[[c for c in df.columns if c in names or c in sub.coords]]
        else:
            df = pd.DataFrame([{n: sub[n].values.item() for n in names}])
        cols = list(df.columns) + list(df.index.names or [])
        units = {c: (ds[c].attrs.get("units", "") if c in ds.variables else "") for c in cols if c}
        header = "# " + json.dumps({"source": nc_path.name, "units": units}) + "\n"
        write_text(header + df.to_csv(index=any(sub[n].ndim for n in names)), path)
        written.append(path)
    return written


def angle_k_table(datasets, config=None):
    """dims (angle_deg, k): terminal velocity, contact angles, contact fraction, status."""
    rows = []
    for ds in datasets:
        rows.append({"angle_deg": float(ds.attrs["param_angle_deg"]), "k": float(ds.attrs["param_k"]),
                     "l0_mm": float(ds.attrs["param_l0_mm"]),
                     "advancing_angle": float(ds.advancing_angle),
                     "receding_angle": float(ds.receding_angle),
                     "n_particles": int(ds.n_particles), **terminal_scalars(ds)})
    df = pd.DataFrame(rows)
    l0s = sorted(df["l0_mm"].unique())
    df = df.sort_values(["angle_deg", "k"]).set_index(["angle_deg", "k"])
    meta = {
        "terminal_velocity": ("m s-1", "terminal velocity of the droplet"),
        "terminal_drift": ("m s-2", "slope of vx over the terminal window"),
        "contact_fraction": ("1", "wall-contact fraction (terminal window)"),
        "advancing_angle": ("degree", "advancing contact angle at the snapshot"),
        "receding_angle": ("degree", "receding contact angle at the snapshot"),
        "n_detached_max": ("1", "largest number of detached particles"),
        "n_particles": ("1", "particles in the droplet"),
        "wall_time_s": ("s", "wall time of the run"),
        "status": (None, "run status"),
    }
    out = xr.Dataset()
    for col, (u, ln) in meta.items():
        da = df[col].to_xarray()
        if col == "status":
            da = da.astype(str)
        out[col] = _var(da.values, u, ln, ("angle_deg", "k"))
    out = out.assign_coords(angle_deg=("angle_deg", sorted(df.index.levels[0]),
                                       {"units": "degree", "long_name": "slope angle alpha"}),
                            k=("k", sorted(df.index.levels[1]), {"units": "1", "long_name": "roughness k"}))
    out["contact_angle_hysteresis"] = _var((out.advancing_angle - out.receding_angle).values, "degree",
                                           "advancing minus receding contact angle", ("angle_deg", "k"))
    out = out.assign_coords(l0_mm=((), l0s[0] if len(l0s) == 1 else math.nan,
                                   {"units": "mm", "long_name": "initial particle distance l0"}))
    return finalize_table(out, "terminal velocity against slope angle and roughness k", config, datasets)


_OPT_VARS = ["k_opt", "k_opt_std", "velocity_at_k_opt", "velocity_std", "residual", "residual_rel",
             "contact_fraction", "contact_fraction_min", "contact_fraction_max", "n_crossings",
             "k_cross_min", "k_cross_max", "spread_k", "velocity_spread", "k_first_guess", "k_theory",
             "n_runs", "n_seeds", "n_particles", "volume_mm2", "search_wall_time_s"]


def optimal_k_table(searches, mode_f_count=4, config=None):
    """(optimal_k, optimal_k_runs): one row per l0, and every run of every search."""
    searches = sorted(searches, key=lambda d: float(d.attrs["l0_mm"]))
    l0 = np.array([float(d.attrs["l0_mm"]) for d in searches])
    out = xr.Dataset(coords={"l0_mm": ("l0_mm", l0, {"units": "mm",
                                                     "long_name": "initial particle distance l0"})})
    for name in _OPT_VARS:
        attrs = dict(searches[0][name].attrs)
        out[name] = ("l0_mm", np.array([d[name].values.item() for d in searches]), attrs)
    out["n_particles"] = out["n_particles"].astype(int)
    mode = np.array(["F" if i < mode_f_count else "C" for i in range(len(l0))])
    out["mode"] = ("l0_mm", mode, {"long_name": f"mode of the paper's split (the {mode_f_count} "
                                                "smallest l0: F, the others: C)"})
    out["mode_by_contact"] = ("l0_mm", np.array([d.attrs["mode_by_contact"] for d in searches]),
                              {"long_name": "mode from the wall-contact fraction at k_opt"})
    out["search_status"] = ("l0_mm", np.array([d.attrs["search_status"] for d in searches]),
                            {"long_name": "ok, irregular (non-monotonic / several crossings) or "
                                          "not_bracketed"})
    out["search_notes"] = ("l0_mm", np.array([d.attrs["notes"] for d in searches]),
                           {"long_name": "what the search noticed"})
    target = float(searches[0].target_velocity)
    out.attrs["target_velocity_m_s"] = target
    out.attrs["mode_f_count"] = int(mode_f_count)
    finalize_table(out, "optimal roughness k per initial particle distance", config, searches)
    runs = []
    for d in searches:
        df = pd.DataFrame({c[4:]: d[c].values for c in d.data_vars if c.startswith("run_")})
        df.insert(0, "l0_mm", float(d.attrs["l0_mm"]))
        runs.append(df)
    df = pd.concat(runs, ignore_index=True)
    rt = xr.Dataset(coords={"run": ("run", np.arange(len(df)), {"long_name": "run index"})})
    for col in df.columns:
        src = searches[0].get(f"run_{col}")
        attrs = dict(src.attrs) if src is not None else {"units": "mm",
                                                          "long_name": "initial particle distance l0"}
        vals = df[col].values.astype(str) if df[col].dtype == object else df[col].values
        rt[col] = ("run", vals, attrs)
    rt.attrs["target_velocity_m_s"] = target
    finalize_table(rt, "every droplet run of the optimal-k searches", config, searches)
    return out, rt


def shapes_table(datasets, config=None):
    """dims (l0_mm, particle): positions at the snapshot (x relative to the centroid)."""
    datasets = sorted(datasets, key=lambda d: float(d.attrs["param_l0_mm"]))
    nmax = max(int(d.sizes["particle"]) for d in datasets)
    l0 = [float(d.attrs["param_l0_mm"]) for d in datasets]
    x = np.full((len(datasets), nmax), np.nan)
    y = np.full_like(x, np.nan)
    vx = np.full_like(x, np.nan)
    for i, d in enumerate(datasets):
        xs, ys = d.snapshot_x.values[-1], d.snapshot_y.values[-1]
        main = _main_cluster(xs, ys, 3.1 * l0[i] * 1e-3)
        cx = np.mean(xs[main]) if len(main) else 0.0
        n = len(xs)
        x[i, :n] = (xs - cx) * 1e3
        y[i, :n] = ys * 1e3
        vx[i, :n] = d.snapshot_vx.values[-1]
    out = xr.Dataset(coords={
        "l0_mm": ("l0_mm", l0, {"units": "mm", "long_name": "initial particle distance l0"}),
        "particle": ("particle", np.arange(nmax), {"long_name": "particle index (NaN: none)"})})
    out["x"] = (("l0_mm", "particle"), x, {"units": "mm", "long_name": "x along the slope, "
                                           "relative to the main cluster's centroid"})
    out["y"] = (("l0_mm", "particle"), y, {"units": "mm", "long_name": "height above the wall"})
    out["vx"] = (("l0_mm", "particle"), vx, {"units": "m s-1", "long_name": "particle x-velocity"})
    for name, units, ln in [("k", "1", "roughness k of the run (k_opt)"),
                            ("n_particles", "1", "particles in the droplet"),
                            ("advancing_angle", "degree", "advancing contact angle"),
                            ("receding_angle", "degree", "receding contact angle"),
                            ("contact_fraction", "1", "wall-contact fraction (terminal window)"),
                            ("velocity", "m s-1", "mean x-velocity at the end of the run")]:
        vals = []
        for d in datasets:
            if name == "k":
                vals.append(float(d.attrs["param_k"]))
            elif name == "contact_fraction":
                vals.append(float(d.contact_fraction_terminal))
            elif name == "velocity":
                vals.append(float(d.vx[-1]))
            else:
                vals.append(d[name].values.item())
        out[name] = ("l0_mm", np.array(vals), {"units": units, "long_name": ln})
    out.attrs["snapshot_time_s"] = float(datasets[0].snapshot_time.values[-1])
    return finalize_table(out, f"droplet shapes at t = {out.attrs['snapshot_time_s']:g} s", config,
                          datasets)


def reference_table(ds, target=TARGET_VELOCITY_M_S, config=None):
    out = xr.Dataset()
    vals = [("l0_mm", float(ds.attrs["param_l0_mm"]), "mm", "initial particle distance l0"),
            ("angle_deg", float(ds.attrs["param_angle_deg"]), "degree", "slope angle"),
            ("k", float(ds.attrs["param_k"]), "1", "roughness k of the reference"),
            ("terminal_velocity", float(ds.terminal_velocity), "m s-1", "terminal velocity"),
            ("target_velocity", float(target), "m s-1", "the paper's reference velocity"),
            ("residual", float(ds.terminal_velocity) - float(target), "m s-1", "velocity - target"),
            ("terminal_drift", float(ds.terminal_drift), "m s-2", "slope of vx over the window"),
            ("contact_fraction", float(ds.contact_fraction_terminal), "1", "wall-contact fraction"),
            ("advancing_angle", float(ds.advancing_angle), "degree", "advancing contact angle"),
            ("receding_angle", float(ds.receding_angle), "degree", "receding contact angle"),
            ("n_particles", int(ds.n_particles), "1", "particles"),
            ("wall_time_s", float(ds.wall_time_s), "s", "wall time of the run")]
    for name, v, u, ln in vals:
        out[name] = ((), v, {"units": u, "long_name": ln})
    out.attrs["status"] = ds.attrs.get("status", "unknown")
    return finalize_table(out, "reference droplet (l0 = 0.2 mm, alpha = 50 deg)", config, [ds])


def flow_table(datasets, config=None):
    """Per case and seed (dims case, seed), and per case pooled over every seed's crossings."""
    rows = []
    pooled = {}
    for d in datasets:
        key = int(d.attrs["case"])
        rows.append({"case": key, "seed": int(d.attrs["seed"]),
                     "l0_mm": float(d.attrs["param_l0_mm"]), "k": float(d.attrs["param_k"]),
                     "inflow_mm2_s": float(d.attrs["inflow_mm2_s"]),
                     "hard_case": int(d.attrs.get("hard_case", 0)),
                     "mean": float(d.line_vx_mean), "std": float(d.line_vx_std),
                     "count": int(d.line_count), "created": int(d.created),
                     "ejections": int(d.ejections) if "ejections" in d else -1,
                     "delivered_inflow": float(d.delivered_inflow_mm2_s),
                     "wall_time_s": float(d.wall_time_s),
                     "ok": int(d.attrs.get("status", "") == "ok")})
        if d.attrs.get("status", "") == "ok":
            pooled.setdefault(key, []).append(np.asarray(d.crossing_vx.values, float))
    df = pd.DataFrame(rows).sort_values(["case", "seed"])
    cases = sorted(df["case"].unique())
    seeds = sorted(df["seed"].unique())
    idx = df.set_index(["case", "seed"])
    out = xr.Dataset(coords={"case": ("case", np.array(cases), {"long_name": "Table 3 case "
                                                                 "(10+: l0 = 0.5 mm hard cases)"}),
                             "seed": ("seed", np.array(seeds), {"long_name": "inflow seed"})})
    per_seed = {"mean": ("m s-1", "mean crossing x-velocity of one seed"),
                "std": ("m s-1", "std (population) of the crossing x-velocities of one seed"),
                "count": ("1", "crossings of the line in one seed"),
                "created": ("1", "particles created"),
                "ejections": ("1", "ejected particles"),
                "delivered_inflow": ("mm2 s-1", "delivered inflow created l0^2 / t"),
                "wall_time_s": ("s", "wall time of the run"),
                "ok": ("1", "1 if the run finished without divergence")}
    for col, (u, ln) in per_seed.items():
        da = idx[col].to_xarray().reindex(case=cases, seed=seeds)
        out[f"seed_{col}"] = (("case", "seed"), da.values, {"units": u, "long_name": ln})
    first = df.groupby("case").first()
    for col, u, ln in [("l0_mm", "mm", "initial particle distance l0"), ("k", "1", "roughness k"),
                       ("inflow_mm2_s", "mm2 s-1", "inflow"),
                       ("hard_case", "1", "1 for the l0 = 0.5 mm hard cases (not in Table 3)")]:
        out = out.assign_coords({col: ("case", first.loc[cases, col].values, {"units": u, "long_name": ln})})
    agg = {"vx_mean": [], "vx_std": [], "n_m": [], "seed_mean_mean": [], "seed_mean_std": [],
           "n_seeds_ok": [], "ejections_total": [], "delivered_inflow_mean": []}
    for c in cases:
        v = np.concatenate(pooled.get(c, [np.array([])]))
        grp = df[df["case"] == c]
        okm = grp[grp["ok"] == 1]["mean"].values
        agg["vx_mean"].append(float(np.mean(v)) if len(v) else math.nan)
        agg["vx_std"].append(float(np.std(v)) if len(v) else math.nan)
        agg["n_m"].append(int(len(v)))
        agg["seed_mean_mean"].append(float(np.nanmean(okm)) if np.isfinite(okm).any() else math.nan)
        agg["seed_mean_std"].append(float(np.nanstd(okm)) if np.isfinite(okm).sum() > 1 else math.nan)
        agg["n_seeds_ok"].append(int(grp["ok"].sum()))
        agg["ejections_total"].append(int(grp["ejections"].clip(lower=0).sum()))
        agg["delivered_inflow_mean"].append(float(grp["delivered_inflow"].mean()))
    meta = {"vx_mean": ("m s-1", "mean x-velocity of every crossing of every seed (Fig. 7-8 point)"),
            "vx_std": ("m s-1", "std (population) of every crossing of every seed (Fig. 7-8 bar)"),
            "n_m": ("1", "N_m: crossings of the line over all seeds"),
            "seed_mean_mean": ("m s-1", "mean of the seeds' means"),
            "seed_mean_std": ("m s-1", "std of the seeds' means (seed-to-seed scatter)"),
            "n_seeds_ok": ("1", "seeds that finished without divergence"),
            "ejections_total": ("1", "ejected particles over all seeds"),
            "delivered_inflow_mean": ("mm2 s-1", "delivered inflow, mean over seeds")}
    for name, vals in agg.items():
        u, ln = meta[name]
        out[name] = ("case", np.array(vals), {"units": u, "long_name": ln})
    return finalize_table(out, "flow velocity at the measurement line (Table 3, Figs. 7-8)", config,
                          datasets)


# --------------------------------------------------------------------------- notebook API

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
    if config is not None:
        mode_f_count = int((config.get("optimal_k") or {}).get("mode_f_count", mode_f_count))
    warmup(flow=any(isinstance(c, FlowCase) for c in cases))
    results = Parallel(n_jobs=n_jobs, verbose=verbose)(
        delayed(run_case)(c, cache_dir) for c in cases)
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
            from .fits import mode_fits_table
            target = float(se[0].target_velocity)
            tables["mode_fits"] = mode_fits_table(tables["optimal_k"], mode_f_count, target,
                                                  angle_deg=float(se[0].attrs["angle_deg"]), config=config)
    fl = [r for c, r in pairs if isinstance(c, FlowCase)]
    if fl:
        tables["flow_stats"] = flow_table(fl, config)
    return tables


def study_cases(config):
    """The workflow's cases for a config dict (what `snakemake` runs, minus the reference
    and shapes, which need k_opt first): {"angle_k": [...], "optimal_k": [...], "flow": [...]}"""
    out = {"angle_k": angle_k_cases(config), "optimal_k": search_cases(config)}
    if (config.get("flow") or {}).get("cases"):
        out["flow"] = flow_cases(config)
    return out


def drift_table(runs, config=None):
    """vx(t) of one droplet per l0 (at its optimal k): the terminal-velocity drift figure.

    dims (l0_mm, time); per l0 the k, the terminal velocity, its window and the
    drift (least-squares slope of vx over the window) and the relative change
    of vx across the window, drift * window / u.
    """
    runs = sorted(runs, key=lambda d: float(d.attrs["param_l0_mm"]))
    times = runs[0].time.values
    for d in runs:
        if d.time.size != times.size or not np.allclose(d.time.values, times):
            raise ValueError("drift table: runs with different sampling times")
    l0 = [float(d.attrs["param_l0_mm"]) for d in runs]
    ds = xr.Dataset(coords={"l0_mm": ("l0_mm", l0, {"units": "mm", "long_name": "initial particle spacing"}),
                            "time": ("time", times, {"units": "s", "long_name": "time"})})
    ds["vx"] = (("l0_mm", "time"), np.array([d.vx.values for d in runs]),
                {"units": "m s-1", "long_name": "mean x-velocity of the main cluster"})
    ds["contact_fraction"] = (("l0_mm", "time"), np.array([d.contact_fraction.values for d in runs]),
                              {"units": "1", "long_name": "wall-contact fraction of the main cluster"})
    ds["n_detached"] = (("l0_mm", "time"), np.array([d.n_detached.values for d in runs]),
                        {"units": "1", "long_name": "particles outside the main cluster"})
    u = np.array([float(d.terminal_velocity) for d in runs])
    drift = np.array([float(d.terminal_drift) for d in runs])
    w0 = np.array([float(d.terminal_velocity.attrs["window_start_s"]) for d in runs])
    w1 = np.array([float(d.terminal_velocity.attrs["window_end_s"]) for d in runs])
    for name, vals, units, ln in [
            ("k", [float(d.attrs["param_k"]) for d in runs], "1", "roughness parameter (optimal k)"),
            ("terminal_velocity", u, "m s-1", "mean vx over the terminal window"),
            ("terminal_drift", drift, "m s-2", "least-squares slope of vx over the window"),
            ("relative_change", drift * (w1 - w0) / u, "1",
             "drift times window length over the terminal velocity"),
            ("window_start_s", w0, "s", "start of the terminal window"),
            ("window_end_s", w1, "s", "end of the terminal window")]:
        ds[name] = ("l0_mm", np.asarray(vals), {"units": units, "long_name": ln})
    return finalize_table(ds, "terminal-velocity drift: vx(t) per l0 at its optimal k", config)
