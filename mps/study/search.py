"""The optimal k of one l0: the k whose terminal velocity equals the target.

`run_search` runs four steps over one `SearchState` (every run it made, and
what it has found so far):

1. `bracket`: `bracket_points` k, log-spaced by `bracket_ratio` around the first
   guess (Mode C theory k = coef l0^2 of eq. 18 where that exceeds the Mode F
   value `mode_f_k`), extended past whichever end has not reached the target
   (up to `max_expansions` more k) until the target is bracketed.
2. `classify`: the velocities are sorted by k and every sign change of
   u - target is a crossing. One falling crossing, no rise of u with k beyond
   `nonmonotonic_tol` * target and the same state (wall contact above or below
   `contact_mode_c`) at both ends of the bracket: a regular point.
3. `refine` (regular): log-log interpolation between the bracketing pair gives
   k*, a run at k* measures its residual; while |residual| > rel_tol * target
   the bracket is narrowed to k* and its neighbour (at most `max_refine`
   rounds). If u(k*) falls outside its bracket's velocities, or the rounds end
   farther than rel_tol from the target (a jump inside the bracket), the point
   is irregular after all: "ok" always means within rel_tol.
4. `ensemble` (irregular: several crossings, a rise, a state switch, or an
   inconsistent refinement): every k of the region spanning the crossings (and
   the log-midpoints between them) is repeated from `perturb_seeds` perturbed
   starts (perturb_l0 * l0, seeds 1..n; seed 0 is the exact start). k_opt is
   the crossing of the ensemble-mean curve, k_opt_std the scatter of the seeds'
   own crossings, and all seeds are run at k_opt for the velocity, its scatter
   and the residual. Nothing is interpolated across a jump without saying so:
   `search_status` is "irregular" and n_crossings, k_cross_min/max and the
   contact fractions are in the result.

Every run is kept (dim `run`): k, seed, perturbation, stage, velocity, drift,
contact fraction, status.
"""

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import xarray as xr

from ..variables import finish_dataset
from .analysis import terminal_scalars
from .cases import DropletCase, SearchCase, l0_str, round_k
from .fits import theory_coefficient
from .runs import run_droplet_cached, say


def volume_key(dim):
    """The droplet's volume variable: volume_mm2 (2D, per unit depth) or volume_mm3 (3D)."""
    return "volume_mm2" if dim == 2 else "volume_mm3"


def first_guess_k(l0_mm, target_velocity_m_s, angle_deg, mode_f_k, dim=2):
    """Mode C theory (eq. 18) where it exceeds the Mode F value, else the Mode F value."""
    return max(theory_coefficient(target_velocity_m_s, angle_deg, dim) * l0_mm ** 2, float(mode_f_k))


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


def curve_root(k, u, target):
    """(k at the crossing(s) of a sampled curve, number of crossings, every root): the
    log-log root for one crossing, the geometric mean of the first and last otherwise."""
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


@dataclass
class SearchState:
    """One search: its case, every run so far (records, by (k, seed, perturbation)),
    and what it has found."""
    case: SearchCase
    cache_dir: object = None
    log: object = None
    records: list = field(default_factory=list)
    by_key: dict = field(default_factory=dict)
    reasons: list = field(default_factory=list)
    roots: list = field(default_factory=list)      # every crossing of every curve
    status: str = "ok"
    n_crossings: int = 0
    n_particles: int = -1
    volume: float = math.nan      # mm^2 in 2D, mm^3 in 3D (volume_key)
    k0: float = math.nan
    t_start: float = field(default_factory=time.perf_counter)
    result: dict = field(default_factory=lambda: {
        "k_opt": math.nan, "k_opt_std": 0.0, "velocity": math.nan, "velocity_std": 0.0,
        "contact_fraction": math.nan, "n_seeds": 1})

    @property
    def s(self):
        return self.case.settings

    @property
    def target(self):
        return float(self.case.target_velocity_m_s)


def run_one(st, k, seed=0, perturb=0.0, stage="bracket"):
    """One droplet of the search at k (rounded and clamped); a repeat returns the first record."""
    c = st.case
    k = min(max(round_k(k), st.s.k_min), st.s.k_max)
    key = (k, int(seed), float(perturb))
    if key in st.by_key:
        return st.by_key[key]
    dc = DropletCase(c.l0_mm, k, c.angle_deg, c.t_end_s, c.dt_s, c.sample_dt_s, c.terminal_window_s,
                     None, float(perturb), int(seed), dict(c.numerics), label="search",
                     diameter_mm=c.diameter_mm, dim=c.dim)
    ds = run_droplet_cached(dc, st.cache_dir, st.log)
    rec = {"k": k, "seed": int(seed), "perturb_l0": float(perturb), "stage": stage, **terminal_scalars(ds)}
    if not st.records:
        st.n_particles = int(ds.n_particles)
        st.volume = float(ds[volume_key(c.dim)])
    st.records.append(rec)
    st.by_key[key] = rec
    say(st.log, f"  l0={l0_str(c.l0_mm)} {stage:9s} k={k:10.4f} seed={seed} "
                f"u={rec['terminal_velocity']:.4f} m/s contact={rec['contact_fraction']:.2f} {rec['status']}")
    return rec


def base_curve(st):
    """(k, u, contact) of the exact-start runs, sorted by k."""
    recs = sorted((r for r in st.records if r["seed"] == 0 and r["perturb_l0"] == 0.0), key=lambda r: r["k"])
    return (np.array([r["k"] for r in recs]), np.array([r["terminal_velocity"] for r in recs]),
            np.array([r["contact_fraction"] for r in recs]))


def bracket(st):
    """Step 1: the log-spaced sweep around the first guess, extended until it brackets the target."""
    s, target = st.s, st.target
    st.k0 = first_guess_k(st.case.l0_mm, target, st.case.angle_deg, s.mode_f_k, st.case.dim)
    say(st.log, f"search l0={l0_str(st.case.l0_mm)} mm: target {target:.4f} m/s, first guess k={st.k0:.3f}")
    n = max(2, int(s.bracket_points))
    for i in range(n):
        run_one(st, st.k0 * s.bracket_ratio ** (i - (n - 1) / 2.0))
    for _ in range(int(s.max_expansions)):
        k, u, _c = base_curve(st)
        fin = np.isfinite(u)
        if not fin.any():
            break
        if np.all(u[fin] > target):        # still too fast everywhere: more friction
            if k.max() >= s.k_max:
                break
            run_one(st, k.max() * s.bracket_ratio, stage="expand")
        elif np.all(u[fin] < target):      # too slow everywhere: less friction
            if k.min() <= s.k_min:
                break
            run_one(st, k.min() / s.bracket_ratio, stage="expand")
        else:
            break


def classify(st):
    """Step 2: the crossings of the exact-start curve and the reasons it is not regular.

    Returns (k, u, contact) of its finite points, the crossings and where u rises with k."""
    s, target = st.s, st.target
    k, u, c = base_curve(st)
    fin = np.isfinite(u)
    kf, uf, cf = k[fin], u[fin], c[fin]
    cr = crossings(kf, uf, target)
    rises = np.diff(uf) > s.nonmonotonic_tol * target
    if len(cr) > 1:
        st.reasons.append(f"{len(cr)} crossings")
    if any(d > 0 for _i, d in cr):
        st.reasons.append("rising crossing")
    if rises.any():
        st.reasons.append("velocity rises with k")
    if not cr:
        st.status = "not_bracketed"
        st.reasons.append(f"u in [{np.nanmin(u):.4f}, {np.nanmax(u):.4f}] m/s for k in "
                          f"[{k.min():.4g}, {k.max():.4g}]")
    else:
        i0 = cr[0][0]
        state = cf >= s.contact_mode_c
        if len(cr) == 1 and state[i0] != state[i0 + 1]:
            st.reasons.append(f"state switch across the bracket (contact {cf[i0]:.2f} -> {cf[i0 + 1]:.2f})")
    st.n_crossings = len(cr)
    return kf, uf, cr, rises


def refine(st, kf, uf, cr):
    """Step 3: log-log interpolation inside the bracketing pair until within rel_tol."""
    s, target, result = st.s, st.target, st.result
    i0 = cr[0][0]
    lo = (kf[i0], uf[i0])
    hi = (kf[i0 + 1], uf[i0 + 1])
    for _ in range(max(1, int(s.max_refine))):
        ks = min(max(loglog_root(lo[0], lo[1], hi[0], hi[1], target), lo[0]), hi[0])
        rec = run_one(st, ks, stage="refine")
        us = rec["terminal_velocity"]
        result.update(k_opt=rec["k"], velocity=us, contact_fraction=rec["contact_fraction"])
        tol = 0.5 * s.nonmonotonic_tol * target
        if not np.isfinite(us) or us > lo[1] + tol or us < hi[1] - tol:
            st.reasons.append(f"refinement at k={rec['k']:.4g} gave u={us:.4f} outside its bracket "
                              f"[{hi[1]:.4f}, {lo[1]:.4f}]")
            return
        if abs(us - target) <= s.rel_tol * target:
            break
        if us > target:
            lo = (rec["k"], us)
        else:
            hi = (rec["k"], us)
        if hi[0] / lo[0] < 1.0 + 1e-4:
            break
    us = result["velocity"]
    if not abs(us - target) <= s.rel_tol * target:
        # a jump inside the bracket (or too few rounds): not a regular point
        st.reasons.append(f"refinement ended at u={us:.4f} m/s, {abs(us / target - 1):.1%} from "
                          f"the target (rel_tol {s.rel_tol:.1%}) within bracket [{lo[0]:.4g}, {hi[0]:.4g}]")


def ensemble_grid(kf, cr, rises):
    """The k of the region spanning every crossing (and every rise), with log-midpoints."""
    idx = [i for i, _ in cr]
    if rises.any():
        idx += list(np.flatnonzero(rises))
    a, b = min(idx), max(idx) + 1
    grid = list(kf[a:b + 1])
    mids = [math.sqrt(grid[j] * grid[j + 1]) for j in range(len(grid) - 1)]
    return sorted({round_k(g) for g in grid + mids})


def ensemble_table(st, grid):
    """The perturbed and verification runs, and the exact starts on the grid: one row per (k, seed)."""
    ens = [r for r in st.records if r["stage"] in ("perturbed", "verify")
           or (r["seed"] == 0 and round_k(r["k"]) in grid)]
    return pd.DataFrame(ens).drop_duplicates(subset=["k", "seed"])


def mean_curve_root(st, grid):
    mean_curve = ensemble_table(st, grid).groupby("k")["terminal_velocity"].mean()
    return curve_root(mean_curve.index.values, mean_curve.values, st.target)


def ensemble(st, kf, cr, rises):
    """Step 4: repeat the irregular region from perturbed starts; k_opt from the mean curve."""
    s, target, result = st.s, st.target, st.result
    st.status = "irregular"
    grid = ensemble_grid(kf, cr, rises)
    seeds = list(range(0, int(s.perturb_seeds) + 1))
    perturb = [0.0 if sd == 0 else s.perturb_l0 for sd in seeds]
    for g in grid:
        for sd, pt in zip(seeds, perturb, strict=True):
            run_one(st, g, sd, pt, stage="perturbed")
    k_mean, n_mean, roots = mean_curve_root(st, grid)
    st.roots.extend(roots)
    seed_roots = []
    for _sd, grp in ensemble_table(st, grid).groupby("seed"):
        r, _nr, every = curve_root(grp["k"].values, grp["terminal_velocity"].values, target)
        st.roots.extend(every)
        if np.isfinite(r):
            seed_roots.append(r)
    # every start at the mean curve's crossing; the runs there join the curve and
    # the crossing is taken again, until the ensemble mean is within rel_tol of
    # the target or within two standard errors of it (max_refine rounds)
    for _ in range(max(1, int(s.max_refine))):
        if not np.isfinite(k_mean):
            break
        vers = [run_one(st, k_mean, sd, pt, stage="verify") for sd, pt in zip(seeds, perturb, strict=True)]
        uv = np.array([r["terminal_velocity"] for r in vers])
        cv = np.array([r["contact_fraction"] for r in vers])
        result.update(k_opt=vers[0]["k"], velocity=float(np.nanmean(uv)), velocity_std=float(np.nanstd(uv)),
                      contact_fraction=float(np.nanmean(cv)), n_seeds=len(seeds))
        sem = result["velocity_std"] / math.sqrt(max(1, int(np.isfinite(uv).sum()) - 1))
        if abs(result["velocity"] - target) <= max(s.rel_tol * target, 2.0 * sem):
            break
        k_new, n_mean, _roots = mean_curve_root(st, grid)
        if not np.isfinite(k_new) or round_k(k_new) == result["k_opt"]:
            break
        k_mean = k_new
    result["k_opt_std"] = float(np.std(seed_roots)) if len(seed_roots) > 1 else math.nan
    st.reasons.append(f"mean curve: {n_mean} crossing(s); seeds with a crossing: {len(seed_roots)}")


def _near_k_opt(st):
    """(velocity spread, contact min, contact max) of the runs within one sweep step of k_opt."""
    k_opt = st.result["k_opt"]
    all_k = np.array([r["k"] for r in st.records])
    all_u = np.array([r["terminal_velocity"] for r in st.records])
    all_c = np.array([r["contact_fraction"] for r in st.records])
    near = np.zeros(len(st.records), bool)
    if np.isfinite(k_opt):
        near = np.abs(np.log(all_k / k_opt)) <= math.log(st.s.bracket_ratio) * 1.0001
    spread = float(np.nanmax(all_u[near]) - np.nanmin(all_u[near])) if near.sum() > 1 else math.nan
    if not near.any():
        return spread, math.nan, math.nan
    return spread, float(np.nanmin(all_c[near])), float(np.nanmax(all_c[near]))


def summary_values(st):
    """The search's scalars, by variable name (metadata: mps.variables)."""
    res, target, roots = st.result, st.target, st.roots
    residual = res["velocity"] - target
    spread, c_min, c_max = _near_k_opt(st)
    return {
        "k_opt": res["k_opt"], "k_opt_std": res["k_opt_std"], "velocity_at_k_opt": res["velocity"],
        "velocity_std": res["velocity_std"], "residual": residual, "residual_rel": residual / target,
        "contact_fraction": res["contact_fraction"], "n_crossings": st.n_crossings,
        "k_cross_min": min(roots) if roots else math.nan, "k_cross_max": max(roots) if roots else math.nan,
        "spread_k": (max(roots) - min(roots)) if roots else math.nan, "velocity_spread": spread,
        "contact_fraction_min": c_min, "contact_fraction_max": c_max, "k_first_guess": st.k0,
        "k_theory": theory_coefficient(target, st.case.angle_deg, st.case.dim) * st.case.l0_mm ** 2,
        "n_runs": len(st.records), "n_seeds": res["n_seeds"], "n_particles": st.n_particles,
        volume_key(st.case.dim): st.volume, "target_velocity": target,
        "search_wall_time_s": time.perf_counter() - st.t_start,
    }


RUN_COLUMNS = ("k", "seed", "perturb_l0", "stage", "terminal_velocity", "terminal_drift",
               "contact_fraction", "n_detached_max", "wall_time_s", "status")


def search_dataset(st):
    """The search's Dataset: its scalars, every run (dim run) and what it noticed."""
    case, res = st.case, st.result
    ds = xr.Dataset({name: ((), v) for name, v in summary_values(st).items()})
    df = pd.DataFrame(st.records)
    ds = ds.assign_coords(run=("run", np.arange(len(df))))
    for col in RUN_COLUMNS:
        vals = df[col].values.astype(str) if col in ("stage", "status") else df[col].values
        ds[f"run_{col}"] = ("run", vals)
    cfrac = res["contact_fraction"]
    mode = ("C" if cfrac >= st.s.contact_mode_c else "F") if np.isfinite(cfrac) else "?"
    ds.attrs.update({
        "l0_mm": float(case.l0_mm), "diameter_mm": float(case.diameter_mm),
        "angle_deg": float(case.angle_deg), "t_end_s": float(case.t_end_s),
        "dt_s": float(case.dt_s), "search_status": st.status, "mode_by_contact": mode,
        "notes": "; ".join(st.reasons) if st.reasons else "single crossing, monotonic",
        "settings": json.dumps(dataclasses.asdict(st.s), sort_keys=True),
        "numerics": json.dumps(case.numerics, sort_keys=True),
        **({} if case.dim == 2 else {"dim": int(case.dim)}),
    })
    return finish_dataset(ds, f"optimal-k search at l0 = {l0_str(case.l0_mm)} mm", context="search",
                          history=False)


def check_search_case(case: SearchCase):
    """What a search needs of its case beyond what each run checks: a target it can reach
    (finite, > 0: 0 divided by zero, a negative one ran a whole search to not_bracketed),
    bounds k_min < k_max, and runs long enough to have a terminal velocity (at least two
    samples in the window, which is at most half the run)."""
    from ..errors import ParameterError
    from ..params import check_range
    check_range("target_velocity_m_s", case.target_velocity_m_s, lo=0.0, lo_open=True, unit=" m/s")
    s = case.settings
    check_range("settings.k_min", s.k_min, lo=0.0, lo_open=True)
    if not s.k_min < s.k_max:
        raise ParameterError(f"settings.k_min = {s.k_min!r} must be below settings.k_max = {s.k_max!r}")
    check_range("sample_dt_s", case.sample_dt_s, lo=0.0, lo_open=True, unit=" s")
    if not case.t_end_s >= 4.0 * case.sample_dt_s:
        raise ParameterError(f"t_end_s = {case.t_end_s!r} s is outside its valid range for a search: at "
                             f"least 4 samples ({4.0 * case.sample_dt_s:g} s), so that the window (at "
                             "most half the run) holds two and each run has a terminal velocity")


def run_search(case: SearchCase, cache_dir=None, log="logging"):
    """The optimal k of one l0 (the module docstring gives the steps); returns its Dataset.

    log: "logging" (the mps.study logger), a callable taking one message, or None."""
    check_search_case(case)
    st = SearchState(case, cache_dir, log)
    bracket(st)
    kf, uf, cr, rises = classify(st)
    if cr and not st.reasons:
        refine(st, kf, uf, cr)
    st.roots = [loglog_root(kf[i], uf[i], kf[i + 1], uf[i + 1], st.target) for i, _ in cr]
    if st.reasons and cr:
        ensemble(st, kf, cr, rises)
    ds = search_dataset(st)
    res = st.result
    say(log, f"search l0={l0_str(case.l0_mm)}: {st.status}, k_opt={res['k_opt']:.4f} "
             f"u={res['velocity']:.4f} residual={res['velocity'] - st.target:+.4f} m/s ({ds.attrs['notes']})")
    return ds


def best_k(search_ds):
    """k_opt of a search, or (when it found none) the k of the run closest to the target."""
    k = float(search_ds.k_opt)
    if np.isfinite(k):
        return k
    u = search_ds.run_terminal_velocity.values
    d = np.abs(np.where(np.isfinite(u), u, np.inf) - float(search_ds.target_velocity))
    return float(search_ds.run_k.values[int(np.argmin(d))])


def k_source(search_ds):
    """What `best_k` took, for the attributes of a run that uses it: "k_opt" when the search
    found one, else a sentence saying that it found none and which run's k stands in (a
    reference, shape or flow run on such a k is not at the target velocity)."""
    if np.isfinite(float(search_ds.k_opt)):
        return "k_opt"
    k = best_k(search_ds)
    u = search_ds.run_terminal_velocity.values[search_ds.run_k.values == k]
    u = u[np.isfinite(u)]
    u_txt = f"{float(u[0]):.4f} m/s" if u.size else "no terminal velocity"
    return (f"no k_opt (search status {search_ds.attrs.get('search_status', '?')}): the k of its run "
            f"closest to the target {float(search_ds.target_velocity):.4f} m/s ({u_txt})")


def closest_mean_k(search_ds):
    """(k, mean velocity, mean contact fraction) at the k of a search whose starts' mean
    terminal velocity is closest to the target: for a search that found no k_opt, as a
    bistable droplet whose two states straddle the target at every k tried (the mean over
    starts, not the luckiest single start that best_k takes)."""
    k = search_ds.run_k.values
    u = search_ds.run_terminal_velocity.values
    c = search_ds.run_contact_fraction.values
    target = float(search_ds.target_velocity)
    ok = np.isfinite(u)
    best = None
    for kv in np.unique(k[ok]):
        sel = ok & (k == kv)
        m = float(u[sel].mean())
        if best is None or abs(m - target) < abs(best[1] - target):
            best = (float(kv), m, float(c[sel].mean()))
    if best is None:
        return math.nan, math.nan, math.nan
    return best
