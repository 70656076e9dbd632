"""Python driver: builds the compiled configuration and runs blocks of steps.

A Simulation holds particle arrays, the wall and its tables; `run` calls the
compiled `advance` for one output interval at a time (the step loop itself is
compiled) and samples the droplet observables (mps/scenes/droplet_observables.py)
between blocks.
"""

import time

import numpy as np

from . import kernels
from . import params as P
from .errors import ParameterError
from .interrupts import CALL_PARTICLE_STEPS, deferred_interrupts
from .scenes.droplet_observables import CONTACT_DISTANCE_L0, SAMPLE_FIELDS, SAMPLE_FIELDS_3D, sample
from .timestep import (
    C_CG_FAILED,
    C_CG_ITERS,
    C_CG_SOLVES,
    C_COLLISIONS,
    C_DIVERGED_STEP,
    C_PAR_STEPS,
    C_REBUILDS,
    C_RETRIED,
    C_RETRY_DEPTH,
    C_STATUS,
    C_STEPS,
    C_UNANCHORED,
    STATUS_OK,
    STATUS_TEXT,
    Config,
    advance,
    advance_par,
    make_par_work,
    make_work,
)
from .wall import build_wall_tables

_TABLE_CACHE = {}

# Threads (Numerics.threads > 1) are used from this many particles on; below it a
# run takes the serial step even when it may use threads. Why 3000 (README
# "Threads"): the threaded step meets its threads about 3 times per CG iteration,
# 10-25 us each (measured), and its CG runs one body on one thread unless the body
# has pressure_par.SPLIT_MIN_ROWS (= 3000) rows; a 1000-particle droplet's step
# (about 1 ms on a quiet core) would gain nothing. Not larger than SPLIT_MIN_ROWS,
# so the threaded step's numbers are the serial ones whenever no body is split.
# In 3D from PAR_MIN_PARTICLES_3D (= 900) on (README "Three dimensions: threads"): a 3D
# particle has about four times the pairs, and since a cut body's CG was balanced
# (2026-12-24) the threaded step on one thread costs about the serial step's time; 2
# threads gave 1.33x at 905 particles, 1.04x at 463. A 3D body below 3000 rows is not
# cut, so there too the threaded numbers are the serial ones.
PAR_MIN_PARTICLES = P.PAR_MIN_PARTICLES  # its home: mps.params (the study's rules ask it too)
PAR_MIN_PARTICLES_3D = P.PAR_MIN_PARTICLES_3D


def par_min_particles(dim):
    """Particles from which a run that may use threads takes the threaded step; 3D's own
    threshold, never above the general one (tools that lower PAR_MIN_PARTICLES to force the
    threaded step force it in 3D too)."""
    if dim == 3:
        return min(PAR_MIN_PARTICLES, PAR_MIN_PARTICLES_3D)
    return PAR_MIN_PARTICLES


def capped_threads(threads):
    """The threads a request runs on: at least 1, at most what numba started with
    (NUMBA_NUM_THREADS; by default the machine's cores)."""
    import numba
    return max(1, min(int(threads), int(numba.config.NUMBA_NUM_THREADS)))


def set_threads(threads):
    """numba's thread count for the threaded step, capped (capped_threads)."""
    import numba
    k = capped_threads(threads)
    numba.set_num_threads(k)
    return k


def wall_tables(re_over_l0, dim=2):
    """The wall tables (mps.wall.build_wall_tables) of re and the dimension, built once."""
    key = (float(re_over_l0), int(dim))
    if key not in _TABLE_CACHE:
        _TABLE_CACHE[key] = build_wall_tables(key[0], key[1])
    return _TABLE_CACHE[key]


def make_config(p: P.Params, table_r0, table_dr, k_by_size=False) -> Config:
    d = P.derive(p)
    num = p.numerics
    return Config(
        dim=kernels.check_dim(p.dim),
        l0=p.l0_m, dt=num.dt_s, rho=p.physics.rho_kg_m3, nu=p.physics.nu_m2_s,
        mass=d.mass_kg_m, gx=d.gx, gy=d.gy, gz=d.gz, n0=d.n0, n0_grad=d.n0_grad,
        lambda0=d.lambda0_m2, beta=num.beta, re=num.re, re_grad=num.re_grad,
        h_wall=num.h_wall, skin=num.skin, c_ff=d.c_ff, c_fs=d.c_fs,
        friction_per_z=d.friction_per_z_1_s, k_by_size=bool(k_by_size),
        # fric = num k / den in the order of params.derive's friction_per_z_1_s, so that a
        # size table giving every cluster the same k runs the constant model's numbers
        friction_num=4.0 * kernels.check_dim(p.dim) * p.physics.nu_m2_s,
        friction_den=d.lambda0_m2 * d.n0,
        table_r0=table_r0, table_dr=table_dr,
        collision=bool(num.collision), collision_distance=num.collision_distance,
        restitution=num.restitution, clamp_negative_pressure=bool(num.clamp_negative_pressure),
        compressibility=num.compressibility_1_pa, relaxation=P.effective_relaxation(num),
        implicit_friction=bool(num.implicit_friction), cg_tol=num.cg_tol,
        cg_max_iter=int(num.cg_max_iter), ssor_omega=num.ssor_omega,
        cg_per_body=bool(num.cg_per_body),
        multilevel_min_rows=int(num.multilevel_min_rows),
        deflation_min_rows=int(num.deflation_min_rows), deflation_agg_rows=int(num.deflation_agg_rows),
        max_step_l0=num.max_step_l0,
        contact_distance=CONTACT_DISTANCE_L0, profile=False,
        step_retries=int(num.step_retries),
    )


class Simulation:
    """k_table: None for the paper's one k (params.physics.k), or a size table
    (mps.roughness.size_table: k by the size of each particle's cluster).

    params.dim = 3: positions (n, 3), segments the wall's planes (mps.wall.plane_wall:
    rows of a point and the fluid-side normal); the serial or the threaded step, as in 2D."""

    def __init__(self, params: P.Params, positions, segments, velocities=None, capacity=None,
                 k_table=None):
        P.validate(params)
        self.params = params
        dim = kernels.check_dim(params.dim)
        r0, dr, self.z_tab, self.fwet_tab = wall_tables(params.numerics.re, dim)
        self.cfg = make_config(params, r0, dr, k_by_size=k_table is not None)
        self.segments = np.ascontiguousarray(segments, dtype=np.float64)
        n = len(positions)
        if n and np.shape(positions)[1] != dim:
            raise ParameterError(f"positions have {np.shape(positions)[1]} components; "
                                 f"dim = {dim} needs {dim}")
        cap = max(n, 1) if capacity is None else max(int(capacity), n, 1)
        self.pos = np.zeros((cap, dim))
        self.vel = np.zeros((cap, dim))
        self.press = np.zeros(cap)
        if n:
            self.pos[:n] = np.asarray(positions, dtype=np.float64)
            if velocities is not None:
                self.vel[:n] = np.asarray(velocities, dtype=np.float64)
        self.n_arr = np.array([n], dtype=np.int64)   # live particles (scenes may change it)
        # work: particle-sized (timestep.Work); lists: list-sized, grown (timestep.Lists)
        # rows <= particles <= cap: below the multigrid's and the deflation's thresholds the
        # step is compiled and run without them (the same numbers; a cold compile shorter)
        multilevel = (0 < self.cfg.multilevel_min_rows <= cap
                      or (self.cfg.dim == 2 and 0 < self.cfg.deflation_min_rows <= cap))
        self.work, self.lists = make_work(cap, friction_per_z=self.cfg.friction_per_z,
                                          k_table=k_table, dim=dim, multilevel=multilevel)
        self.threads = int(params.numerics.threads)
        self.par_work = None   # the threaded step's work (timestep.ParWork), made when first used
        self._loops_ready = set()  # step loops (serial False, threaded True) compiled or loaded
        self.par_pairs = None  # and its list-sized arrays (timestep.ParPairs)
        self.time_s = 0.0

    @property
    def n(self):
        return int(self.n_arr[0])

    @property
    def counters(self):
        return self.work.counters

    def use_threads(self):
        """The threaded step for the next block: threads asked for, and enough particles."""
        return self.threads > 1 and self.n >= par_min_particles(self.cfg.dim)

    def call_step_loop(self, serial_loop, par_loop, head, tail):
        """Run a compiled step loop, serial_loop(*head, lists, *tail) or its threaded
        twin par_loop(*head, par_work, split_min, threads, lists, par_pairs, *tail)
        when use_threads(); keeps the grown arrays they return."""
        with deferred_interrupts():  # Ctrl-C waits for the call's return (mps/interrupts.py)
            if not self.use_threads():
                self.lists = serial_loop(*head, self.lists, *tail)
                return
            from .pressure_par import SPLIT_MIN_ROWS
            k = set_threads(getattr(self, "set_threads_to", self.threads))
            if self.par_work is None:
                self.par_work, self.par_pairs = make_par_work(self.pos.shape[0],
                                                              self.lists.nbr.shape[0], self.cfg.dim)
            split_min = getattr(self, "split_min_rows", SPLIT_MIN_ROWS)
            self.lists, self.par_pairs = par_loop(*head, self.par_work, int(split_min), k,
                                                  self.lists, self.par_pairs, *tail)

    def ready_step_loop(self):
        """Compile (or load from the cache) the step loop the next block takes, by a call of
        0 steps: the state does not change, and the first block's timing (wall_time_s) holds
        steps only, not the threaded step's 1-2 min compile (the serial one's, cold: ~1 min)."""
        threaded = self.use_threads()
        if threaded not in self._loops_ready:
            self._loops_ready.add(threaded)
            self.advance(0)

    def advance(self, n_steps):
        self.call_step_loop(advance, advance_par,
                            (self.cfg, self.segments, self.z_tab, self.fwet_tab, self.pos,
                             self.vel, self.press, self.n, self.work), (int(n_steps),))
        self.time_s = self.counters[C_STEPS] * self.cfg.dt
        return self.counters[C_STATUS] == STATUS_OK

    def sample(self):
        out = np.zeros(len(SAMPLE_FIELDS if self.cfg.dim == 2 else SAMPLE_FIELDS_3D))
        self.lists = sample(self.cfg, self.segments, self.pos, self.vel, self.n, self.work,
                            self.lists, out)
        return out

    def status(self):
        code = int(self.counters[C_STATUS])
        if code == STATUS_OK:
            return "ok", None
        step = int(self.counters[C_DIVERGED_STEP])
        return STATUS_TEXT[code], step

    def stats(self):
        c = self.counters
        solves = int(c[C_CG_SOLVES])
        return {
            "steps": int(c[C_STEPS]),
            "cg_solves": solves,
            "cg_iterations_mean": float(c[C_CG_ITERS]) / solves if solves else 0.0,
            "cg_not_converged": int(c[C_CG_FAILED]),
            "neighbour_rebuilds": int(c[C_REBUILDS]),
            "unanchored_particle_steps": int(c[C_UNANCHORED]),
            "collision_pairs": int(c[C_COLLISIONS]),
            # the threads the threaded step runs on: the count asked for, capped at numba's
            # (param_threads keeps what was asked; 4 asked on 2 cores runs on 2)
            "threads": capped_threads(self.threads),
            "threaded_steps": int(c[C_PAR_STEPS]),
            "retried_steps": int(c[C_RETRIED]),
            "retry_depth_max": int(c[C_RETRY_DEPTH]),
        }

    def particle_k(self):
        """Each live particle's k now (the constant, or its cluster's by size)."""
        return self.work.fric[:self.n] * self.cfg.friction_den / self.cfg.friction_num

    def snapshot(self):
        return np.column_stack([self.pos[:self.n], self.vel[:self.n]]).copy()

    def run(self, t_end_s, sample_dt_s, progress=None, on_frame=None, frame_dt_s=None,
            snapshot_times_s=()):
        """Run to t_end; returns (times, samples, snapshots).

        samples[k] holds SAMPLE_FIELDS (3D: SAMPLE_FIELDS_3D) at times[k]; snapshots is a list
        of (time, (n, 4) array of x, y, vx, vy) (3D: (n, 6), x, y, z, vx, vy, vz) at the steps
        nearest snapshot_times_s.
        """
        dt = self.cfg.dt
        n_total = int(round(t_end_s / dt))
        n_block = max(1, int(round(sample_dt_s / dt)))
        frame_every = None if frame_dt_s is None else max(1, int(round(frame_dt_s / dt)))
        snap_steps = [int(round(t / dt)) for t in snapshot_times_s]
        snapshots = [(0.0, self.snapshot()) for s in snap_steps if s == 0]
        snap_steps = [s for s in snap_steps if s > 0]
        times = [0.0]
        rows = [self.sample()]
        if on_frame is not None:
            on_frame(self, 0.0)
        self.wall_time_s = 0.0
        with deferred_interrupts() as interrupts:
            done = 0
            next_frame = frame_every
            while done < n_total:
                # a block ends at a sample, a frame or a snapshot, and after CALL_PARTICLE_STEPS at
                # most, where a Ctrl-C is delivered (the state between two steps: nothing changes)
                todo = min(n_block, n_total - done, max(1, CALL_PARTICLE_STEPS // max(self.n, 1)))
                if frame_every is not None:
                    todo = min(todo, next_frame - done)
                if snap_steps:
                    todo = min(todo, snap_steps[0] - done)
                self.ready_step_loop()
                t0 = time.perf_counter()
                ok = self.advance(todo)
                done = int(self.counters[C_STEPS])
                if not ok:
                    self.wall_time_s += time.perf_counter() - t0
                    break
                if done % n_block == 0 or done == n_total:
                    times.append(done * dt)
                    rows.append(self.sample())
                self.wall_time_s += time.perf_counter() - t0  # frames and progress excluded
                if frame_every is not None and done >= next_frame:
                    on_frame(self, done * dt)
                    next_frame += frame_every
                while snap_steps and done >= snap_steps[0]:
                    snapshots.append((done * dt, self.snapshot()))
                    snap_steps.pop(0)
                if progress is not None:
                    progress.update(done, f"t={done * dt:.3f}s")
                interrupts.deliver()
        return np.array(times), np.array(rows), snapshots
