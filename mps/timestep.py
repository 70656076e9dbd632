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
from numba import njit, prange
from numba.extending import overload

from .blocks import PAIR_BLOCK
from .clock import cycles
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
from .multilevel import make_ml_work, ml_fits
from .neighbours import boundary_list, build_list, build_list_par, needs_rebuild, strip_bounds
from .pressure import (
    PoissonSystem,
    correct,
    deflation_takes,
    largest_body_rows,
    multigrid_takes,
    multilevel_absent,
    number_density,
    poisson_system,
    solve_pressure,
)
from .pressure_par import correct_par, number_density_par, poisson_system_par, solve_pressure_par
from .roughness import assign_size_friction, constant_table

# The threaded step meets its threads at a barrier some 100 times a step (2 per CG
# iteration). OpenMP's default lets a waiting thread spin for about 300,000 turns:
# on a host whose other core is busy with another job that spinning holds the core
# the late thread needs, and a barrier took 7 ms instead of 20 us (measured here,
# load 4.7 on 2 cores). Too short a spin and an idle host pays instead: with 10,000
# turns the worker fell asleep in the CG's serial stretches (15-25 us) and each
# wake-up cost about 80 us (the x, r update: 83 us against 5 us with 30,000, one
# 10^4-row CG, README "Threads"). 30,000: awake through those stretches, and a
# tenth of the default's spin on a busy host. Set before numba starts its OpenMP
# pool (at the first threaded call).
os.environ.setdefault("GOMP_SPINCOUNT", "30000")

# Scalars the compiled code needs, SI units (lengths relative to l0 are marked).
Config = namedtuple(
    "Config",
    [
        "dim",                                        # 2 or 3: positions are (n, dim)
        "l0", "dt", "rho", "nu", "mass", "gx", "gy", "gz",
        "n0", "n0_grad", "lambda0", "beta",
        "re", "re_grad", "h_wall", "skin",            # in units of l0
        "c_ff", "c_fs", "friction_per_z",
        "k_by_size", "friction_num", "friction_den",  # size-aware k: fric = num k / den
        "table_r0", "table_dr",                       # wall tables, units of l0
        "collision", "collision_distance", "restitution",
        "clamp_negative_pressure", "compressibility", "relaxation",
        "implicit_friction", "cg_tol", "cg_max_iter", "ssor_omega", "cg_per_body", "max_step_l0",
        "multilevel_min_rows",                        # rows from which CG uses mps/multilevel.py
        "deflation_min_rows", "deflation_agg_rows",   # rows from which CG is deflated (mps/deflation.py)
        "contact_distance",                           # units of l0
        "profile",                                    # time the phases (mps profile)
        "step_retries",                               # a rejected step is retaken as 2, 4, ... sub-steps
    ],
)

# Work arrays of fixed size (capacity c = most particles a run can hold); one line each.
Work = namedtuple(
    "Work",
    [
        "ref_pos",      # (c, d) positions at the last list build (+inf: rebuild now); d = dim
        "order",        # (c) particles in cell order: order[s] is the particle of rank s
        "cell_keys",    # (c) cell key of each particle, the list build's sort keys
        "start",        # (c + 1) row s of the half list is nbr[start[s]:start[s + 1]]
        "cstart",       # (c + 1) row s of the compact list (pairs within re) in wpair, pair_idx[1]
        "cend",         # (c) ... is cstart[s]:cend[s]: the threaded step's, with a gap after each
                        # strip (pressure_par.number_density_par); the serial step's is cstart[1:]
        "acc",          # (c, d) explicit acceleration of step 1 (viscosity, gravity, tension, wall)
        "gamma",        # (c) wall friction rate fric Z(r_iw) of step 1, 1/s
        "dvel",         # (c, d) velocity change of the collision model / the correction (scratch)
        "pair_sums",    # (c, 4) step 1's pair sums: viscous Laplacian (x, y), surface force (x, y);
                        # (c, 6) in 3D, then viscous z, surface z
        "wall_d",       # (c) signed distance to the wall (nearest segment)
        "wall_nx",      # (c) wall normal at the nearest point, x
        "wall_ny",      # (c) wall normal at the nearest point, y
        "wall_nz",      # (c) wall normal, z (3D only: the plane's normal)
        "wall_on",      # (c) a nearest wall segment was found (wall_d, wall_n* are defined)
        "nd",           # (c) number density n* (fluid + wall, eq. 12)
        "nd_fluid",     # (c) the fluid part of n*
        "row_of",       # (c) each particle's Poisson row, -1 on the free surface
        "anchored",     # (c) anchor check: a body reaches a surface (Dirichlet) particle
        "a_start",      # (c + 1) CSR row starts of the Poisson matrix's strict upper triangle
        "a_diag",       # (c) the Poisson matrix's diagonal
        "rhs",          # (c) the Poisson right-hand side
        "particle_of",  # (c) the particle of each Poisson row
        "x",            # (c) the CG solution by row (warm-started from press_raw)
        "cg",           # (8, c) CG's vectors (pressure.pcg)
        "grad",         # (c, 4) correction's sums S (x, y) and C (x, y) (pressure.correct); 3D (c, 6)
        "pmin",         # (c) each particle's minimum neighbour pressure (pressure.correct)
        "parent",       # (c) union-find parents: bodies in the anchor check, clusters in labels
        "size",         # (c) cluster size at each cluster's root (clusters.label_clusters)
        "counters",     # (N_COUNTERS) int64 run counters, slots C_* below
        "press_raw",    # (c) the unclamped pressure, the next CG's warm start
        "timers",       # (len(PHASES)) CPU cycles per phase when profiling (T_* below)
        "fric",         # (c) friction rate per unit Z, 4 d nu k_i / (lambda0 n0) (eq. 16), 1/s
        "k_table",      # the size model's (log N, log k, k) nodes (mps/roughness.py)
        "backup",       # (c, 2 d + 2) the state before a step (pos, vel, press, press_raw): retries
        "pair_block",   # (6, PAIR_BLOCK) the serial pair loops' block buffer (mps/blocks.py)
    ],
)

# Work arrays as long as the neighbour list (m entries): reallocated when a rebuild makes the
# list longer, so the functions that may rebuild it return a new Lists (a tuple is immutable).
Lists = namedtuple(
    "Lists",
    [
        "nbr",       # (m) the half Verlet list in cell order (mps/neighbours.py), rows by `start`
        "wpair",     # (m, 2) (w, 1/r) of the step's compact pairs, those within re
        "pair_idx",  # (2, m) [0] the Poisson matrix's columns, [1] the compact pairs' partners
        "a_val",     # (m) the Poisson matrix's strict upper-triangle values
        "ml",        # the multigrid preconditioner's work (multilevel.make_ml_work), allocated when
                     # a Poisson system first reaches cfg.multilevel_min_rows rows (_ensure_ml)
    ],
)

# counters[] slots
C_STEPS, C_CG_ITERS, C_CG_SOLVES, C_REBUILDS, C_UNANCHORED, C_COLLISIONS, \
    C_CG_FAILED, C_STATUS, C_DIVERGED_STEP, C_PAR_STEPS, C_RETRIED, C_RETRY_DEPTH = range(12)
N_COUNTERS = 12
STATUS_OK, STATUS_NONFINITE, STATUS_TOO_FAST, STATUS_RETRIES_SPENT = 0, 1, 2, 3
# Retries are for the rare step (a fast collision), not for a dt too large for the run: a
# run may retake at most max(RETRY_MIN, RETRY_FRACTION * steps) steps, then it stops.
RETRY_MIN, RETRY_FRACTION = 10, 1.0e-3
PHASES = ["neighbour_list", "viscosity_surface_tension", "wall_tables", "collision",
          "wall_geometry", "number_density", "poisson_assembly", "conjugate_gradient",
          "correction", "guard"]
(T_LIST, T_PAIRS, T_WALL_TABLES, T_COLLISION, T_WALL, T_DENSITY, T_ASSEMBLY, T_CG, T_CORRECT,
 T_GUARD) = range(10)
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "diverged: non-finite position, velocity or pressure",
    STATUS_TOO_FAST: "diverged: an interacting particle moved more than max_step_l0 * l0 in one step",
    STATUS_RETRIES_SPENT: "diverged: steps rejected by the guard too often (more than 10 and 0.1 % of "
                          "the steps were retaken in sub-steps): dt is too large for this run",
}


# The multigrid work of a run that can never use it (fewer particles than
# cfg.multilevel_min_rows, or the switch off): its step is compiled without the multigrid.
NO_MULTILEVEL = ()


def make_work(capacity, nbr_per_particle=24, friction_per_z=0.0, k_table=None, dim=2, multilevel=True):
    """Work and Lists for capacity particles; multilevel=False: Lists.ml = NO_MULTILEVEL."""
    c = int(capacity)
    d = int(dim)
    f = np.zeros
    work = Work(
        ref_pos=f((c, d)) + np.inf, order=f(c, np.int64), cell_keys=f(c, np.int64),
        start=f(c + 1, np.int64), cstart=f(c + 1, np.int64), cend=f(c, np.int64),
        acc=f((c, d)), gamma=f(c),
        dvel=f((c, d)), pair_sums=f((c, 2 * d)),
        wall_d=f(c), wall_nx=f(c), wall_ny=f(c), wall_nz=f(c), wall_on=f(c, np.bool_), nd=f(c),
        nd_fluid=f(c), row_of=f(c, np.int64), anchored=f(c, np.int64),
        a_start=f(c + 1, np.int64), a_diag=f(c), rhs=f(c), particle_of=f(c, np.int64),
        x=f(c), cg=f((8, c)), grad=f((c, 2 * d)), pmin=f(c), parent=f(c, np.int64),
        size=f(c, np.int64),
        counters=f(N_COUNTERS, np.int64), press_raw=f(c), timers=f(len(PHASES)),
        fric=np.full(c, float(friction_per_z)),
        k_table=constant_table() if k_table is None else np.ascontiguousarray(k_table, float),
        backup=f((c, 2 * d + 2)), pair_block=f((6, PAIR_BLOCK)),
    )
    m = max(c * nbr_per_particle, 64)
    return work, Lists(nbr=f(m, np.int64), wpair=f((m, 2)), pair_idx=f((2, m), np.int64), a_val=f(m),
                       ml=make_ml_work(0, 0) if multilevel else NO_MULTILEVEL)


@njit(cache=True, inline="always")
def _now(profile):
    if not profile:
        return 0.0
    return cycles()


@njit(cache=True, inline="always")
def _tick(profile, timers, k, t_prev):
    """Add the cycles since t_prev to timers[k] when profiling; returns now."""
    if not profile:
        return 0.0
    t = cycles()
    timers[k] += t - t_prev
    return t


@njit(cache=True, inline="always")
def _ensure_list(cfg, pos, n, ws, lists):
    """Rebuild the Verlet list if needed; keep the pair arrays as long as it. Returns the Lists."""
    if needs_rebuild(pos, n, ws.ref_pos, cfg.skin * cfg.l0):
        nbr = build_list(pos, n, (cfg.re + cfg.skin) * cfg.l0, ws.ref_pos,
                         ws.order, ws.cell_keys, ws.start, lists.nbr)
        return _rebuilt(cfg, pos, n, ws, lists, nbr)
    return lists


@njit(cache=True)
def _rebuilt(cfg, pos, n, ws, lists, nbr):
    """The Lists of a list just built (nbr): counted, the size-aware k relabelled, the pair
    arrays grown to it."""
    ws.counters[C_REBUILDS] += 1
    if cfg.k_by_size:
        assign_size_friction(pos, n, ws.order, ws.start, nbr, cfg.re * cfg.l0, ws.parent,
                             ws.size, ws.k_table, cfg.friction_num, cfg.friction_den, ws.fric)
    if lists.wpair.shape[0] < nbr.shape[0]:
        return Lists(nbr, np.empty((nbr.shape[0], 2)),
                     np.empty((2, nbr.shape[0]), dtype=np.int64), np.empty(nbr.shape[0]), lists.ml)
    return Lists(nbr, lists.wpair, lists.pair_idx, lists.a_val, lists.ml)


@njit(cache=True, inline="always")
def _poisson(ws, lists):
    """The step's Poisson system (pressure.PoissonSystem): views of ws and lists."""
    return PoissonSystem(ws.a_start, lists.pair_idx[0], lists.a_val, ws.a_diag, ws.rhs,
                         ws.particle_of, ws.x, ws.cg, lists.ml)


def _ensure_ml_of_run(cfg, n_rows, n_body, ws, lists):
    """In compiled code: _ensure_ml, or the lists as they are when the run has no
    multigrid work (NO_MULTILEVEL; chosen by its type when the step compiles)."""
    raise NotImplementedError("compiled code only")


@overload(_ensure_ml_of_run)
def _ensure_ml_of_run_impl(cfg, n_rows, n_body, ws, lists):
    if multilevel_absent(lists.types[lists.fields.index("ml")]):
        return lambda cfg, n_rows, n_body, ws, lists: lists
    return lambda cfg, n_rows, n_body, ws, lists: _ensure_ml(cfg, n_rows, n_body, ws, lists)


@njit(cache=True)
def _ensure_ml(cfg, n_rows, n_body, ws, lists):
    """Lists whose multigrid work fits the step's assembled Poisson system of n_rows rows
    when pressure.solve_pressure will use it (its largest body's n_body rows >=
    cfg.multilevel_min_rows > 0): made
    for the capacity's rows and the list's length (which bounds the matrix's entries) when a
    system first needs it and again when the list has outgrown it. Returns the Lists."""
    if not multigrid_takes(cfg, n_body):
        return lists
    if ml_fits(lists.ml, n_rows, ws.a_start[n_rows]):
        return lists
    return Lists(lists.nbr, lists.wpair, lists.pair_idx, lists.a_val,
                 make_ml_work(ws.x.shape[0], lists.nbr.shape[0]))


@njit(cache=True)
def step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, lists):
    """One MPS step in place. Returns (status, lists)."""
    pf = cfg.profile
    tm = ws.timers
    t = _now(pf)
    lists = _ensure_list(cfg, pos, n, ws, lists)
    nbr = lists.nbr
    start = ws.start
    t = _tick(pf, tm, T_LIST, t)
    # 1. explicit terms at r^n
    wall_geometry(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_nz, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    pair_forces(cfg, pos, vel, n, ws.order, start, nbr, ws.pair_sums, ws.pair_block)
    t = _tick(pf, tm, T_PAIRS, t)
    wall_forces(cfg, n, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_nz, ws.wall_on, z_tab, fwet_tab,
                ws.pair_sums, ws.fric, ws.acc, ws.gamma)
    provisional_update(cfg, pos, vel, n, ws.acc, ws.gamma)
    t = _tick(pf, tm, T_WALL_TABLES, t)
    lists = _ensure_list(cfg, pos, n, ws, lists)
    nbr = lists.nbr
    wpair = lists.wpair
    start = ws.start
    t = _tick(pf, tm, T_LIST, t)
    # 2. collisions at r*
    if cfg.collision:
        ws.counters[C_COLLISIONS] += collide(cfg, pos, vel, n, ws.order, start, nbr, ws.dvel)
    t = _tick(pf, tm, T_COLLISION, t)
    # 3.-4. number density, surface, pressure at r*
    wall_geometry(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_nz, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    cnbr = lists.pair_idx[1]
    cend = ws.cstart[1:]  # the serial compact list has no gaps: row s ends where s + 1 starts
    number_density(cfg, pos, n, ws.order, start, nbr, ws.wall_d, ws.wall_on, z_tab, ws.nd,
                   ws.nd_fluid, wpair, ws.cstart, cnbr, ws.pair_block)
    t = _tick(pf, tm, T_DENSITY, t)
    system = _poisson(ws, lists)
    n_rows = poisson_system(cfg, n, ws.order, ws.cstart, cend, cnbr, ws.nd, ws.nd_fluid, wpair,
                            ws.row_of, ws.parent, ws.anchored, system, ws.counters)
    t = _tick(pf, tm, T_ASSEMBLY, t)
    n_body = largest_body_rows(cfg, n_rows, ws.particle_of, ws.parent, ws.anchored)
    lists = _ensure_ml_of_run(cfg, n_rows, n_body, ws, lists)
    system = _poisson(ws, lists)
    ok = solve_pressure(cfg, n, n_rows, system, press, ws.press_raw, ws.counters, n_body,
                            ws.parent)
    t = _tick(pf, tm, T_CG, t)
    if not ok:
        return STATUS_NONFINITE, lists
    # 5. correction
    correct(cfg, pos, vel, n, ws.order, ws.cstart, cend, cnbr, wpair, press, ws.wall_d, ws.wall_nx,
            ws.wall_ny, ws.wall_nz, ws.wall_on, ws.dvel, ws.grad, ws.pmin)
    t = _tick(pf, tm, T_CORRECT, t)
    status = _guard(cfg, pos, vel, press, n, ws)
    t = _tick(pf, tm, T_GUARD, t)
    return status, lists


@njit(cache=True)
def with_dt(cfg, dt):
    """cfg with the time step dt (numba has no namedtuple._replace): every field in order."""
    return Config(cfg.dim, cfg.l0, dt, cfg.rho, cfg.nu, cfg.mass, cfg.gx, cfg.gy, cfg.gz, cfg.n0,
                  cfg.n0_grad, cfg.lambda0, cfg.beta, cfg.re, cfg.re_grad, cfg.h_wall, cfg.skin,
                  cfg.c_ff, cfg.c_fs, cfg.friction_per_z, cfg.k_by_size, cfg.friction_num,
                  cfg.friction_den, cfg.table_r0, cfg.table_dr, cfg.collision,
                  cfg.collision_distance, cfg.restitution, cfg.clamp_negative_pressure,
                  cfg.compressibility, cfg.relaxation, cfg.implicit_friction, cfg.cg_tol,
                  cfg.cg_max_iter, cfg.ssor_omega, cfg.cg_per_body, cfg.max_step_l0, cfg.multilevel_min_rows,
                  cfg.deflation_min_rows, cfg.deflation_agg_rows, cfg.contact_distance, cfg.profile,
                  cfg.step_retries)


@njit(cache=True)
def save_state(pos, vel, press, ws, n):
    """ws.backup = the state a step starts from (positions, velocities, pressure, warm start)."""
    d = pos.shape[1]
    b = ws.backup
    for i in range(n):
        for c in range(d):
            b[i, c] = pos[i, c]
            b[i, d + c] = vel[i, c]
        b[i, 2 * d] = press[i]
        b[i, 2 * d + 1] = ws.press_raw[i]


@njit(cache=True)
def restore_state(pos, vel, press, ws, n):
    """The state save_state kept, back in place (the neighbour list checks itself against it)."""
    d = pos.shape[1]
    b = ws.backup
    for i in range(n):
        for c in range(d):
            pos[i, c] = b[i, c]
            vel[i, c] = b[i, d + c]
        press[i] = b[i, 2 * d]
        ws.press_raw[i] = b[i, 2 * d + 1]


@njit(cache=True)
def retry_allowed(counters):
    """Another retry fits the run's budget: max(RETRY_MIN, RETRY_FRACTION * steps so far)."""
    return counters[C_RETRIED] < max(RETRY_MIN, int(RETRY_FRACTION * counters[C_STEPS]))


@njit(cache=True)
def begin_retry(cfg, status, counters):
    """After a step: (retake it?, status). A rejected step is retaken (counted in
    C_RETRIED) while the run's budget lasts (retry_allowed); past it the status becomes
    STATUS_RETRIES_SPENT. The serial and the threaded step share this policy."""
    if status == STATUS_OK or cfg.step_retries == 0:
        return False, status
    if not retry_allowed(counters):
        return False, STATUS_RETRIES_SPENT
    counters[C_RETRIED] += 1
    return True, status


@njit(cache=True)
def retake_config(cfg, h, pos, vel, press, ws, n):
    """Attempt h of a retake: the state back as the step found it (save_state), and the
    config of its 2^h sub-steps of dt / 2^h (the guard's limit is max_step_l0 * l0 per
    sub-step); the deepest h is kept in C_RETRY_DEPTH."""
    restore_state(pos, vel, press, ws, n)
    ws.counters[C_RETRY_DEPTH] = max(ws.counters[C_RETRY_DEPTH], h)
    return with_dt(cfg, cfg.dt / 2.0 ** h)


@njit(cache=True)
def counted_step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, lists):
    """step, counted in ws.counters, the status and step of a divergence kept there.
    With cfg.step_retries > 0 a step the guard rejects is retaken in sub-steps
    (begin_retry, retake_config); a run no step of which is rejected is the same bit for bit.

    Returns (ok, lists)."""
    if cfg.step_retries > 0:
        save_state(pos, vel, press, ws, n)
    status, lists = step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, lists)
    retake, status = begin_retry(cfg, status, ws.counters)
    if retake:  # h = 1, 2, ...: 2^h sub-steps, until all of one attempt pass the guard
        for h in range(1, cfg.step_retries + 1):
            sub = retake_config(cfg, h, pos, vel, press, ws, n)
            for _ in range(2 ** h):
                status, lists = step(sub, segments, z_tab, fwet_tab, pos, vel, press, n, ws, lists)
                if status != STATUS_OK:
                    break
            if status == STATUS_OK:
                break
    ws.counters[C_STEPS] += 1
    if status != STATUS_OK:
        ws.counters[C_STATUS] = status
        ws.counters[C_DIVERGED_STEP] = ws.counters[C_STEPS]
    return status == STATUS_OK, lists


@njit(cache=True)
def advance(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, lists, n_steps):
    """Run n_steps steps; stops early on divergence (status in ws.counters). Returns the lists."""
    for _ in range(n_steps):
        ok, lists = counted_step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, lists)
        if not ok:
            break
    return lists


# ---- The threaded step (used when a run asks for threads and is large enough; see
# simulation.PAR_MIN_PARTICLES), in 2D and 3D: the same kernels, the z terms beside the 2D
# ones under cfg.dim == 3 as in `step`. Same order of operations as `step`, each phase in
# threaded sweeps that give the serial numbers (mps/pressure_par.py says where the
# conjugate gradient of a large body differs). Compiled only when first used.

# Work of the threaded step, particle-sized (capacity c); one line each.
ParWork = namedtuple(
    "ParWork",
    [
        "rank",          # (c) each particle's rank in the list's cell order (inverse of order)
        "bstart",        # (c + 1) boundary pairs per rank (neighbours.boundary_list)
        "row_cross",     # (c + 1) boundary pairs per row (neighbours.boundary_list)
        "row_count",     # (c + 1) per row: collisions (collision.collide_par)
        "acc",           # (c, 2 d) the pair sweeps' sums by rank (forces.pair_forces_par)
        "acc1",          # (c) the number density's sums by rank
        "lab",           # (c) body number at each union-find root, then rows seen per body
        "comp_of",       # (c) the body of each Poisson row
        "comp_size",     # (c) rows per body
        "comp_seen",     # (c + 1) each body's first part, then each part's fill cursor
        "piece_of",      # (c) the CG part of each row (pressure_par.build_pieces)
        "perm",          # (c) the old row of each row of the renumbered system
        "new_of",        # (c) the new row of each old row
        "pstart",        # (c + 1) first new row of each part
        "task_start",    # (c + 1) each task's first entry in task_part (a task a thread)
        "task_part",     # (c) the main parts of each task (pressure_par.build_pieces)
        "cnt",           # (c + 1) counts and fill cursors of build_pieces
        "n_start",       # (c + 1) the renumbered upper triangle's row starts
        "n_mid",         # (c + 1) end of each new row's entries within its own part
        "g_start",       # (c + 1) per separator row: its entries from main rows
        "vec",           # (2, c) the CG's start/answer and (Dt + L)^-1 q, by new row
        "terms",         # (2, c) terms of the CG's dot products by new row, summed in old row order
        "list_version",  # (2) the rebuild count and the strip count the boundary pairs are for
    ],
)

# The threaded step's arrays as long as the list (m), grown with it (as Lists).
ParPairs = namedtuple(
    "ParPairs",
    [
        "pint",   # (4, m) int: the boundary pairs' earlier particles (neighbours.boundary_list);
                  # the renumbered upper triangle's columns and the separators' sources
                  # (pressure_par.build_pieces); the list build's scratch rows before those
                  # (neighbours.build_list_par); the threaded assembly's crossing pairs (1, 2)
                  # and its later strips' columns (3)
        "pfl",    # (2, m) the renumbered upper triangle's values and the separators' (build_pieces);
                  # the threaded assembly's later strips' values (0)
    ],
)


def make_par_work(capacity, m, dim=2):
    c = int(capacity)
    w = 2 * int(dim)  # the pair sums' width, as Work.pair_sums: the z slots 4, 5 in 3D
    f = np.zeros
    pw = ParWork(
        rank=f(c, np.int64), bstart=f(c + 1, np.int64), row_cross=f(c + 1, np.int64),
        row_count=f(c + 1, np.int64),
        acc=f((c, w)), acc1=f(c),
        lab=f(c, np.int64), comp_of=f(c, np.int64), comp_size=f(c, np.int64),
        comp_seen=f(c + 1, np.int64), piece_of=f(c, np.int64), perm=f(c, np.int64),
        new_of=f(c, np.int64), pstart=f(c + 1, np.int64), task_start=f(c + 1, np.int64),
        task_part=f(c, np.int64),
        cnt=f(c + 1, np.int64), n_start=f(c + 1, np.int64), n_mid=f(c + 1, np.int64),
        g_start=f(c + 1, np.int64), vec=f((2, c)), terms=f((2, c)),
        list_version=f(2, np.int64) - 1,
    )
    return pw, ParPairs(pint=f((4, m), np.int64),
                        pfl=f((2, m)))


@njit(cache=True)
def _ensure_list_par(cfg, pos, n, ws, pw, lists, pairs, n_strips):
    """_ensure_list, and the boundary pairs of n_strips strips whenever the list is new
    (also after a build elsewhere, e.g. in the droplet's observables) or the strips
    change. Returns (lists, pairs)."""
    if needs_rebuild(pos, n, ws.ref_pos, cfg.skin * cfg.l0):
        # the rows filled on the strips' threads (pairs.pint their scratch: its rows are
        # made again after every build), the serial list bit for bit
        nbr = build_list_par(pos, n, (cfg.re + cfg.skin) * cfg.l0, ws.ref_pos, ws.order,
                             ws.cell_keys, ws.start, lists.nbr, pairs.pint, n_strips)
        lists = _rebuilt(cfg, pos, n, ws, lists, nbr)
    if pw.list_version[0] != ws.counters[C_REBUILDS] or pw.list_version[1] != n_strips:
        nbr = lists.nbr
        m = nbr.shape[0]
        if pairs.pint.shape[1] < m:
            pairs = ParPairs(np.empty((4, m), dtype=np.int64), np.empty((2, m)))
        boundary_list(n, ws.order, ws.start, nbr, n_strips, pw.rank, pw.bstart, pairs.pint[0],
                      pw.row_cross)
        pw.list_version[0] = ws.counters[C_REBUILDS]
        pw.list_version[1] = n_strips
    return lists, pairs


@njit(cache=True)
def _guard(cfg, pos, vel, press, n, ws):
    """The divergence guard of a step: NaN anywhere, or an *interacting* particle (one
    with a fluid neighbour within re at r*, or within re of the wall) moving more than
    max_step_l0 * l0 in a step. A detached particle in free flight moves ballistically,
    which the step integrates exactly, so speed alone is no sign of trouble there."""
    vmax2 = (cfg.max_step_l0 * cfg.l0 / cfg.dt) ** 2
    wall_reach = cfg.re * cfg.l0
    three = cfg.dim == 3
    for i in range(n):
        v2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
        fin = np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])
        if three:
            v2 += vel[i, 2] * vel[i, 2]
            fin = fin and np.isfinite(pos[i, 2])
        if not (np.isfinite(v2) and fin and np.isfinite(press[i])):
            return STATUS_NONFINITE
        if v2 > vmax2:
            near_wall = ws.wall_on[i] and ws.wall_d[i] < wall_reach
            if near_wall or ws.nd_fluid[i] > 0.0:
                return STATUS_TOO_FAST
    return STATUS_OK


@njit(parallel=True, cache=True)
def _guard_par(cfg, pos, vel, press, n, ws, n_strips):
    """_guard on threads, the same status: each strip's first offending particle (by
    index), and of those the first strip's, which is the one the serial scan stops at."""
    first = np.full(n_strips, n, np.int64)
    status = np.zeros(n_strips, np.int64)
    vmax2 = (cfg.max_step_l0 * cfg.l0 / cfg.dt) ** 2
    wall_reach = cfg.re * cfg.l0
    three = cfg.dim == 3
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for i in range(lo, hi):
            v2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
            fin = np.isfinite(pos[i, 0]) and np.isfinite(pos[i, 1])
            if three:
                v2 += vel[i, 2] * vel[i, 2]
                fin = fin and np.isfinite(pos[i, 2])
            if not (np.isfinite(v2) and fin and np.isfinite(press[i])):
                first[strip] = i
                status[strip] = STATUS_NONFINITE
                break
            if v2 > vmax2:
                near_wall = ws.wall_on[i] and ws.wall_d[i] < wall_reach
                if near_wall or ws.nd_fluid[i] > 0.0:
                    first[strip] = i
                    status[strip] = STATUS_TOO_FAST
                    break
    for strip in range(n_strips):
        if first[strip] < n:
            return status[strip]
    return STATUS_OK


@njit(parallel=True, cache=True)
def save_state_par(pos, vel, press, ws, n):
    """save_state on threads (a copy: the same backup)."""
    d = pos.shape[1]
    b = ws.backup
    for i in prange(n):
        for c in range(d):
            b[i, c] = pos[i, c]
            b[i, d + c] = vel[i, c]
        b[i, 2 * d] = press[i]
        b[i, 2 * d + 1] = ws.press_raw[i]


@njit(cache=True)
def step_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, threads, lists,
             pairs):
    """`step` on threads (threads: numba's thread count, set by the caller). Returns
    (status, lists, pairs). The pair sweeps take a strip of particles a thread, the CG
    a task of bodies a thread (balanced by rows); neither changes the numbers."""
    n_strips = threads
    pf = cfg.profile
    tm = ws.timers
    t = _now(pf)
    lists, pairs = _ensure_list_par(cfg, pos, n, ws, pw, lists, pairs, n_strips)
    t = _tick(pf, tm, T_LIST, t)
    wall_geometry_par(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_nz, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    pint = pairs.pint
    pair_forces_par(cfg, pos, vel, n, ws.order, ws.start, lists.nbr, ws.pair_sums, pw.acc, pw.rank,
                    pw.bstart, pint[0], n_strips)
    t = _tick(pf, tm, T_PAIRS, t)
    wall_forces_update_par(cfg, pos, vel, n, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_nz,
                           ws.wall_on, z_tab, fwet_tab, ws.pair_sums, ws.fric, ws.acc, ws.gamma)
    t = _tick(pf, tm, T_WALL_TABLES, t)
    lists, pairs = _ensure_list_par(cfg, pos, n, ws, pw, lists, pairs, n_strips)
    nbr = lists.nbr
    wpair = lists.wpair
    pint = pairs.pint
    t = _tick(pf, tm, T_LIST, t)
    if cfg.collision:
        ws.counters[C_COLLISIONS] += collide_par(cfg, pos, vel, n, ws.order, ws.start, nbr,
                                                 pw.row_count, pw.acc, pw.rank, pw.bstart, pint[0],
                                                 n_strips)
    t = _tick(pf, tm, T_COLLISION, t)
    wall_geometry_par(pos, n, segments, ws.wall_d, ws.wall_nx, ws.wall_ny, ws.wall_nz, ws.wall_on)
    t = _tick(pf, tm, T_WALL, t)
    cnbr = lists.pair_idx[1]
    number_density_par(cfg, pos, n, ws.order, ws.start, nbr, ws.wall_d, ws.wall_on, z_tab, ws.nd,
                       ws.nd_fluid, wpair, ws.cstart, ws.cend, cnbr, pw.acc1, pw.rank, pw.bstart, pint[0],
                       n_strips)
    t = _tick(pf, tm, T_DENSITY, t)
    system = _poisson(ws, lists)
    n_rows = poisson_system_par(cfg, n, ws.order, ws.cstart, ws.cend, cnbr, ws.nd, ws.nd_fluid, wpair,
                                ws.row_of, ws.parent, ws.anchored, system, ws.counters, pw.rank,
                                pint[1], pint[2], pint[3], pairs.pfl[0], n_strips)
    t = _tick(pf, tm, T_ASSEMBLY, t)
    # A body the multigrid takes (pressure.solve_pressure, serial) is solved by it, as in
    # `step`: 15 iterations against threaded SSOR's 121 at 10^5 particles, faster on one
    # core than SSOR on two (README "Threads"). Otherwise the threaded CG.
    # A body the deflation takes likewise: at 10^4 particles 10 iterations a solve against
    # SSOR's 48, so that one core beats the threaded SSOR on two (README "Deflation").
    n_body = largest_body_rows(cfg, n_rows, ws.particle_of, ws.parent, ws.anchored)
    if multigrid_takes(cfg, n_body) or deflation_takes(cfg, n_body):
        lists = _ensure_ml_of_run(cfg, n_rows, n_body, ws, lists)
        system = _poisson(ws, lists)
        ok = solve_pressure(cfg, n, n_rows, system, press, ws.press_raw, ws.counters, n_body,
                            ws.parent)
    else:
        ok = solve_pressure_par(cfg, n, n_rows, system, press, ws.press_raw, ws.counters, ws.parent,
                                pw, pairs, split_min, threads)
    t = _tick(pf, tm, T_CG, t)
    if not ok:
        return STATUS_NONFINITE, lists, pairs
    correct_par(cfg, pos, vel, n, ws.order, ws.cstart, ws.cend, cnbr, wpair, press, ws.wall_d, ws.wall_nx,
                ws.wall_ny, ws.wall_nz, ws.wall_on, ws.dvel, ws.grad, ws.pmin, pw.rank, pw.bstart,
                pint[0], n_strips)
    t = _tick(pf, tm, T_CORRECT, t)
    status = _guard_par(cfg, pos, vel, press, n, ws, n_strips)
    t = _tick(pf, tm, T_GUARD, t)
    return status, lists, pairs


@njit(cache=True)
def counted_step_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, threads,
                     lists, pairs):
    """counted_step with step_par (and its retry in sub-steps). Returns (ok, lists, pairs)."""
    if cfg.step_retries > 0:
        save_state_par(pos, vel, press, ws, n)
    status, lists, pairs = step_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw,
                                    split_min, threads, lists, pairs)
    retake, status = begin_retry(cfg, status, ws.counters)
    if retake:  # as counted_step's, by the threaded step
        for h in range(1, cfg.step_retries + 1):
            sub = retake_config(cfg, h, pos, vel, press, ws, n)
            for _ in range(2 ** h):
                status, lists, pairs = step_par(sub, segments, z_tab, fwet_tab, pos, vel, press, n, ws,
                                                pw, split_min, threads, lists, pairs)
                if status != STATUS_OK:
                    break
            if status == STATUS_OK:
                break
    ws.counters[C_STEPS] += 1
    ws.counters[C_PAR_STEPS] += 1
    if status != STATUS_OK:
        ws.counters[C_STATUS] = status
        ws.counters[C_DIVERGED_STEP] = ws.counters[C_STEPS]
    return status == STATUS_OK, lists, pairs


@njit(cache=True)
def advance_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, threads, lists,
                pairs, n_steps):
    """advance with step_par. Returns (lists, pairs)."""
    for _ in range(n_steps):
        ok, lists, pairs = counted_step_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw,
                                            split_min, threads, lists, pairs)
        if not ok:
            break
    return lists, pairs
