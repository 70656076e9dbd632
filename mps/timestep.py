"""The compiled time loop: one semi-implicit MPS step, and runs of many steps.

Order of one step (docs/design.md §1):
  1. explicit viscosity + gravity + surface tension + wall terms -> u*, r*
  2. collision model on approaching pairs (optional)
  3. number density n* (fluid + wall table), free surface n* < beta n0
  4. Poisson equation (eq. 6) by preconditioned CG; negative P -> 0 (optional)
  5. minimum-pressure gradient (re = 2.1 l0) + wall term (eq. 13) -> u, r
The Python side calls `advance` for a block of steps (one output interval),
so the loop over steps runs in compiled code.
"""

import os
from collections import namedtuple

import numpy as np
from numba import njit

from .clock import cycles
from .clusters import label_clusters
from .collision import collide, collide_par
from .forces import (
    pair_forces,
    pair_forces_par,
    provisional_update,
    wall_forces,
    wall_forces_update_par,
    wall_geometry,
    wall_geometry_par,
)
from .neighbours import build_list, needs_rebuild, transpose_list
from .pressure import correct, number_density, poisson_system, solve_pressure
from .pressure_par import correct_par, number_density_par, solve_pressure_par
from .roughness import assign_size_friction, constant_table

# The threaded step meets its threads at a barrier some 150 times a step (3 per CG
# iteration). OpenMP's default lets a waiting thread spin for about 300,000 turns:
# on a host whose other core is busy with another job that spinning holds the core
# the late thread needs, and a barrier took 7 ms instead of 20 us (measured here,
# load 4.7 on 2 cores). A short spin, then sleep: 17-26 us there, ~10 us when idle.
# Set before numba starts its OpenMP pool (at the first threaded call).
os.environ.setdefault("GOMP_SPINCOUNT", "10000")

# Scalars the compiled code needs, SI units (lengths relative to l0 are marked).
Config = namedtuple(
    "Config",
    [
        "l0", "dt", "rho", "nu", "mass", "gx", "gy",
        "n0", "n0_grad", "lambda0", "beta",
        "re", "re_grad", "h_wall", "skin",            # in units of l0
        "c_ff", "c_fs", "friction_per_z",
        "k_by_size", "friction_num", "friction_den",  # size-aware k: fric = num k / den
        "table_r0", "table_dr",                       # wall tables, units of l0
        "collision", "collision_distance", "restitution",
        "clamp_negative_pressure", "compressibility", "relaxation",
        "implicit_friction", "cg_tol", "cg_max_iter", "ssor_omega", "max_step_l0",
        "contact_distance",                           # units of l0
        "profile",                                    # time the phases (mps profile)
    ],
)

# Work arrays of fixed size (capacity = most particles a run can hold).
Work = namedtuple(
    "Work",
    [
        "ref_pos", "order", "cell_keys", "start", "cstart", "acc", "gamma", "dvel", "pair_sums",
        "wall_d", "wall_nx", "wall_ny", "wall_on", "nd", "nd_fluid", "row_of", "anchored",
        "a_start", "a_diag", "rhs", "particle_of", "x", "cg", "grad", "pmin",
        "parent", "size", "counters", "press_raw", "timers",
        "fric", "k_table",
    ],
)

# counters[] slots
C_STEPS, C_CG_ITERS, C_CG_SOLVES, C_REBUILDS, C_UNANCHORED, C_COLLISIONS, \
    C_CG_FAILED, C_STATUS, C_DIVERGED_STEP, C_PAR_STEPS = range(10)
N_COUNTERS = 10
STATUS_OK, STATUS_NONFINITE, STATUS_TOO_FAST = 0, 1, 2
PHASES = ["neighbour_list", "viscosity_surface_tension", "wall_tables", "collision",
          "wall_geometry", "number_density", "poisson_assembly", "conjugate_gradient",
          "correction", "guard"]
(T_LIST, T_PAIRS, T_WALL_TABLES, T_COLLISION, T_WALL, T_DENSITY, T_ASSEMBLY, T_CG, T_CORRECT,
 T_GUARD) = range(10)
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "diverged: non-finite position, velocity or pressure",
    STATUS_TOO_FAST: "diverged: an interacting particle moved more than max_step_l0 * l0 in one step",
}


def make_work(capacity, nbr_per_particle=24, friction_per_z=0.0, k_table=None):
    c = int(capacity)
    f = np.zeros
    work = Work(
        ref_pos=f((c, 2)) + np.inf, order=f(c, np.int64), cell_keys=f(c, np.int64),
        start=f(c + 1, np.int64), cstart=f(c + 1, np.int64), acc=f((c, 2)), gamma=f(c),
        dvel=f((c, 2)), pair_sums=f((c, 4)),
        wall_d=f(c), wall_nx=f(c), wall_ny=f(c), wall_on=f(c, np.bool_), nd=f(c),
        nd_fluid=f(c), row_of=f(c, np.int64), anchored=f(c, np.int64),
        a_start=f(c + 1, np.int64), a_diag=f(c), rhs=f(c), particle_of=f(c, np.int64),
        x=f(c), cg=f((8, c)), grad=f((c, 4)), pmin=f(c), parent=f(c, np.int64),
        size=f(c, np.int64),
        counters=f(N_COUNTERS, np.int64), press_raw=f(c), timers=f(len(PHASES)),
        # fric: each particle's friction rate per unit Z (1/s), 4 d nu k_i / (lambda0 n0)
        # (eq. 16); k_table: the size model's (log N, log k, k) nodes (mps/roughness.py)
        fric=np.full(c, float(friction_per_z)),
        k_table=constant_table() if k_table is None else np.ascontiguousarray(k_table, float),
    )
    m = max(c * nbr_per_particle, 64)
    # nbr (the half Verlet list); wpair, (w, 1/r) of the step's compact pairs (those within
    # re); pair_idx[0] the Poisson matrix's columns, pair_idx[1] the compact pairs'
    # partners; a_val the matrix's upper-triangle values
    growable = (f(m, np.int64), f((m, 2)), f((2, m), np.int64), f(m))
    return work, growable


@njit(cache=True)
def _now(profile):
    if not profile:
        return 0.0
    return cycles()


@njit(cache=True)
def _tick(profile, timers, k, t_prev):
    """Add the cycles since t_prev to timers[k] when profiling; returns now."""
    if not profile:
        return 0.0
    t = cycles()
    timers[k] += t - t_prev
    return t


@njit(cache=True)
def _ensure_list(cfg, pos, n, ws, nbr, wpair, pair_idx, a_val):
    """Rebuild the Verlet list if needed; keep pair arrays as long as it."""
    skin = cfg.skin * cfg.l0
    if needs_rebuild(pos, n, ws.ref_pos, skin):
        nbr = build_list(pos, n, (cfg.re + cfg.skin) * cfg.l0, ws.ref_pos,
                         ws.order, ws.cell_keys, ws.start, nbr)
        ws.counters[C_REBUILDS] += 1
        if cfg.k_by_size:
            assign_size_friction(pos, n, ws.order, ws.start, nbr, cfg.re * cfg.l0, ws.parent,
                                 ws.size, ws.k_table, cfg.friction_num, cfg.friction_den, ws.fric)
        if wpair.shape[0] < nbr.shape[0]:
            wpair = np.empty((nbr.shape[0], 2))
            pair_idx = np.empty((2, nbr.shape[0]), dtype=np.int64)
            a_val = np.empty(nbr.shape[0])
    return nbr, wpair, pair_idx, a_val


@njit(cache=True)
def step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, nbr, wpair, pair_idx, a_val):
    """One MPS step in place. Returns (status, nbr, wpair, pair_idx, a_val)."""
    pf = cfg.profile
    tm = ws.timers
    t = _now(pf)
    nbr, wpair, pair_idx, a_val = _ensure_list(cfg, pos, n, ws, nbr, wpair, pair_idx, a_val)
    start = ws.start
    t = _tick(pf, tm, T_LIST, t)
    # 1. explicit terms at r^n
    wall_geometry(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    pair_forces(cfg, pos, vel, n, ws.order, start, nbr, ws.pair_sums)
    t = _tick(pf, tm, T_PAIRS, t)
    wall_forces(cfg, n, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_on, z_tab, fwet_tab, ws.pair_sums,
                ws.fric, ws.acc, ws.gamma)
    provisional_update(cfg, pos, vel, n, ws.acc, ws.gamma)
    t = _tick(pf, tm, T_WALL_TABLES, t)
    nbr, wpair, pair_idx, a_val = _ensure_list(cfg, pos, n, ws, nbr, wpair, pair_idx, a_val)
    start = ws.start
    t = _tick(pf, tm, T_LIST, t)
    # 2. collisions at r*
    if cfg.collision:
        ws.counters[C_COLLISIONS] += collide(cfg, pos, vel, n, ws.order, start, nbr, ws.dvel)
    t = _tick(pf, tm, T_COLLISION, t)
    # 3.-4. number density, surface, pressure at r*
    wall_geometry(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    cnbr = pair_idx[1]
    number_density(cfg, pos, n, ws.order, start, nbr, ws.wall_d, ws.wall_on, z_tab, ws.nd,
                   ws.nd_fluid, wpair, ws.cstart, cnbr)
    t = _tick(pf, tm, T_DENSITY, t)
    n_rows = poisson_system(cfg, n, ws.order, ws.cstart, cnbr, ws.nd, ws.nd_fluid, wpair,
                            ws.row_of, ws.parent, ws.anchored, ws.a_start, pair_idx[0], a_val,
                            ws.a_diag, ws.rhs, ws.particle_of, ws.counters)
    t = _tick(pf, tm, T_ASSEMBLY, t)
    ok = solve_pressure(cfg, n, n_rows, ws.a_start, pair_idx[0], a_val, ws.a_diag, ws.rhs,
                        ws.particle_of, ws.x, ws.cg, press, ws.press_raw, ws.counters)
    t = _tick(pf, tm, T_CG, t)
    if not ok:
        return STATUS_NONFINITE, nbr, wpair, pair_idx, a_val
    # 5. correction
    correct(cfg, pos, vel, n, ws.order, ws.cstart, cnbr, wpair, press, ws.wall_d, ws.wall_nx, ws.wall_ny,
            ws.wall_on, ws.dvel, ws.grad, ws.pmin)
    t = _tick(pf, tm, T_CORRECT, t)
    # Divergence guard: NaN anywhere, or an *interacting* particle (one with a
    # fluid neighbour within re at r*, or within re of the wall) moving more than
    # max_step_l0 * l0 in a step. A detached particle in free flight moves
    # ballistically, which the step integrates exactly, so speed alone is no
    # sign of trouble there.
    vmax2 = (cfg.max_step_l0 * cfg.l0 / cfg.dt) ** 2
    wall_reach = cfg.re * cfg.l0
    for i in range(n):
        v2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
        if not (np.isfinite(v2) and np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])
                and np.isfinite(press[i])):
            return STATUS_NONFINITE, nbr, wpair, pair_idx, a_val
        if v2 > vmax2:
            near_wall = ws.wall_on[i] and ws.wall_d[i] < wall_reach
            if near_wall or ws.nd_fluid[i] > 0.0:
                return STATUS_TOO_FAST, nbr, wpair, pair_idx, a_val
    t = _tick(pf, tm, T_GUARD, t)
    return STATUS_OK, nbr, wpair, pair_idx, a_val


@njit(cache=True)
def counted_step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, nbr, wpair, pair_idx,
                 a_val):
    """step, counted in ws.counters, the status and step of a divergence kept there.

    Returns (ok, nbr, wpair, pair_idx, a_val)."""
    status, nbr, wpair, pair_idx, a_val = step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n,
                                            ws, nbr, wpair, pair_idx, a_val)
    ws.counters[C_STEPS] += 1
    if status != STATUS_OK:
        ws.counters[C_STATUS] = status
        ws.counters[C_DIVERGED_STEP] = ws.counters[C_STEPS]
    return status == STATUS_OK, nbr, wpair, pair_idx, a_val


@njit(cache=True)
def advance(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, nbr, wpair, pair_idx, a_val,
            n_steps):
    """Run n_steps steps; stops early on divergence (status in ws.counters)."""
    for _ in range(n_steps):
        ok, nbr, wpair, pair_idx, a_val = counted_step(cfg, segments, z_tab, fwet_tab, pos, vel,
                                                    press, n, ws, nbr, wpair, pair_idx, a_val)
        if not ok:
            break
    return nbr, wpair, pair_idx, a_val


@njit(cache=True)
def sample(cfg, segments, pos, vel, n, ws, nbr, wpair, pair_idx, a_val, out):
    """Droplet observables of the main cluster into out[:]:

    0 mean vx, 1 mean vy, 2 centroid x, 3 centroid y, 4 wall-contact fraction,
    5 particles in the main cluster, 6 detached particles, 7 max speed (all).
    """
    nbr, wpair, pair_idx, a_val = _ensure_list(cfg, pos, n, ws, nbr, wpair, pair_idx, a_val)
    main = label_clusters(pos, n, ws.order, ws.start, nbr, cfg.re * cfg.l0, ws.parent, ws.size)
    wall_geometry(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_on)
    su = 0.0
    sv = 0.0
    sx = 0.0
    sy = 0.0
    contact = 0
    m = 0
    vmax = 0.0
    cdist = cfg.contact_distance * cfg.l0
    for i in range(n):
        sp = (vel[i, 0] ** 2 + vel[i, 1] ** 2) ** 0.5
        if sp > vmax:
            vmax = sp
        if ws.parent[i] != main:
            continue
        m += 1
        su += vel[i, 0]
        sv += vel[i, 1]
        sx += pos[i, 0]
        sy += pos[i, 1]
        if ws.wall_on[i] and ws.wall_d[i] < cdist:
            contact += 1
    if m > 0:
        out[0] = su / m
        out[1] = sv / m
        out[2] = sx / m
        out[3] = sy / m
        out[4] = contact / m
    out[5] = m
    out[6] = n - m
    out[7] = vmax
    return nbr, wpair, pair_idx, a_val


# ---- The threaded step (used when a run asks for threads and is large enough; see
# simulation.PAR_MIN_PARTICLES). Same order of operations as `step`, each phase in
# threaded sweeps that give the serial numbers (mps/pressure_par.py says where the
# conjugate gradient of a large body differs). Compiled only when first used.

# Work of the threaded step, particle-sized (capacity c). pairs: the list-sized part
# (grown with the list): pval (m, 4) pair terms by list position, pvt (m, 4) by
# transposed slot, pinv (m) 1/r, flags (4, m) bool (interacting at r*, collision; by
# position, then by slot), pint (3, m) int: slot of each pair (neighbours.transpose_list),
# couplings between CG pieces (position, row).
ParWork = namedtuple(
    "ParWork",
    ["rank", "tstart", "own", "row_count", "lab", "comp_of", "comp_size", "comp_seen",
     "piece_of", "prow", "pstart", "task_start", "terms", "u_mid", "list_version"],
)


def make_par_work(capacity, m):
    c = int(capacity)
    f = np.zeros
    pw = ParWork(
        rank=f(c, np.int64), tstart=f(c + 1, np.int64), own=f((c, 4)), row_count=f(c + 1, np.int64),
        lab=f(c, np.int64), comp_of=f(c, np.int64), comp_size=f(c, np.int64),
        comp_seen=f(c + 1, np.int64), piece_of=f(c, np.int64), prow=f(c, np.int64),
        pstart=f(c + 1, np.int64), task_start=f(c + 1, np.int64), terms=f((2, c)),
        u_mid=f(c + 1, np.int64),
        list_version=f(1, np.int64) - 1,
    )
    return pw, _par_pairs(m)


def _par_pairs(m):
    return (np.zeros((m, 4)), np.zeros((m, 4)), np.zeros(m), np.zeros((4, m), np.bool_),
            np.zeros((3, m), np.int64))


@njit(cache=True)
def _ensure_list_par(cfg, pos, n, ws, pw, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint):
    """_ensure_list, and the transposed list whenever the list is new (also after a
    build elsewhere, e.g. in `sample`)."""
    nbr, wpair, pair_idx, a_val = _ensure_list(cfg, pos, n, ws, nbr, wpair, pair_idx, a_val)
    if pw.list_version[0] != ws.counters[C_REBUILDS]:
        m = nbr.shape[0]
        if pval.shape[0] < m:
            pval = np.empty((m, 4))
            pvt = np.empty((m, 4))
            pinv = np.empty(m)
            flags = np.empty((4, m), dtype=np.bool_)
            pint = np.empty((3, m), dtype=np.int64)
        transpose_list(n, ws.order, ws.start, nbr, pw.rank, pw.tstart, pint[0])
        pw.list_version[0] = ws.counters[C_REBUILDS]
    return nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint


@njit(cache=True)
def _guard(cfg, pos, vel, press, n, ws):
    """The divergence guard of `step` (see there)."""
    vmax2 = (cfg.max_step_l0 * cfg.l0 / cfg.dt) ** 2
    wall_reach = cfg.re * cfg.l0
    for i in range(n):
        v2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
        if not (np.isfinite(v2) and np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])
                and np.isfinite(press[i])):
            return STATUS_NONFINITE
        if v2 > vmax2:
            near_wall = ws.wall_on[i] and ws.wall_d[i] < wall_reach
            if near_wall or ws.nd_fluid[i] > 0.0:
                return STATUS_TOO_FAST
    return STATUS_OK


@njit(cache=True)
def step_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, n_tasks, nbr,
             wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint):
    """`step` on threads. Returns (status, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags,
    pint)."""
    pf = cfg.profile
    tm = ws.timers
    t = _now(pf)
    nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint = _ensure_list_par(
        cfg, pos, n, ws, pw, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint)
    t = _tick(pf, tm, T_LIST, t)
    wall_geometry_par(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    pair_forces_par(cfg, pos, vel, n, ws.order, ws.start, nbr, ws.pair_sums, pvt, pw.own, pw.tstart,
                    pint[0])
    t = _tick(pf, tm, T_PAIRS, t)
    wall_forces_update_par(cfg, pos, vel, n, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_on, z_tab,
                           fwet_tab, ws.pair_sums, ws.fric, ws.acc, ws.gamma)
    t = _tick(pf, tm, T_WALL_TABLES, t)
    nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint = _ensure_list_par(
        cfg, pos, n, ws, pw, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint)
    t = _tick(pf, tm, T_LIST, t)
    if cfg.collision:
        ws.counters[C_COLLISIONS] += collide_par(cfg, pos, vel, n, ws.order, ws.start, nbr, ws.dvel,
                                                 pval, pvt, flags[1], flags[3], pw.row_count,
                                                 pw.tstart, pint[0])
    t = _tick(pf, tm, T_COLLISION, t)
    wall_geometry_par(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    cnbr = pair_idx[1]
    number_density_par(cfg, pos, n, ws.order, ws.start, nbr, ws.wall_d, ws.wall_on, z_tab, ws.nd,
                       ws.nd_fluid, wpair, ws.cstart, cnbr, pval, pvt, pinv, flags[0], flags[2],
                       pw.own, pw.row_count, pw.tstart, pint[0])
    t = _tick(pf, tm, T_DENSITY, t)
    n_rows = poisson_system(cfg, n, ws.order, ws.cstart, cnbr, ws.nd, ws.nd_fluid, wpair,
                            ws.row_of, ws.parent, ws.anchored, ws.a_start, pair_idx[0], a_val,
                            ws.a_diag, ws.rhs, ws.particle_of, ws.counters)
    t = _tick(pf, tm, T_ASSEMBLY, t)
    ok = solve_pressure_par(cfg, n, n_rows, ws.a_start, pair_idx[0], a_val, ws.a_diag, ws.rhs,
                            ws.particle_of, ws.x, ws.cg, press, ws.press_raw, ws.counters,
                            ws.parent, pw, pint[1], pint[2], split_min, n_tasks)
    t = _tick(pf, tm, T_CG, t)
    if not ok:
        return STATUS_NONFINITE, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint
    correct_par(cfg, pos, vel, n, ws.order, ws.start, nbr, pinv, flags[0], flags[2], press, ws.wall_d,
                ws.wall_nx, ws.wall_ny, ws.wall_on, pvt, pw.own, pw.tstart, pint[0])
    t = _tick(pf, tm, T_CORRECT, t)
    status = _guard(cfg, pos, vel, press, n, ws)
    t = _tick(pf, tm, T_GUARD, t)
    return status, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint


@njit(cache=True)
def counted_step_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, n_tasks,
                     nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint):
    """counted_step with step_par. Returns (ok, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint)."""
    status, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint = step_par(
        cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, n_tasks, nbr, wpair,
        pair_idx, a_val, pval, pvt, pinv, flags, pint)
    ws.counters[C_STEPS] += 1
    ws.counters[C_PAR_STEPS] += 1
    if status != STATUS_OK:
        ws.counters[C_STATUS] = status
        ws.counters[C_DIVERGED_STEP] = ws.counters[C_STEPS]
    return status == STATUS_OK, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint


@njit(cache=True)
def advance_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, n_tasks, nbr,
                wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint, n_steps):
    """advance with step_par."""
    for _ in range(n_steps):
        ok, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint = counted_step_par(
            cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, n_tasks, nbr,
            wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint)
        if not ok:
            break
    return nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint
