"""Where the time goes in a step: phase timers inside the compiled loop.

With Config.profile set, `timestep.step` reads the CPU cycle counter
(mps/clock.py, about 10 ns a read) between its phases and adds the laps to
Work.timers; they are turned into seconds with a calibration against
perf_counter. The production runs leave it off, which costs one branch per
phase.
"""

import time

from numba import njit

from .clock import cycles_per_second
from .roughness import assign_size_friction
from .timestep import PHASES


def profile_run(sim, n_steps, warmup_steps=200):
    """Advance sim by warmup_steps untimed, then n_steps with phase timers.

    Returns (rows, total_s, loop_s): rows of (phase, seconds, us per step,
    percent of the timed sum), and the plain wall time of the profiled block.
    """
    sim.advance(warmup_steps)
    sim.cfg = sim.cfg._replace(profile=True)
    sim.work.timers[:] = 0.0
    t0 = time.perf_counter()
    sim.advance(n_steps)
    loop_s = time.perf_counter() - t0
    sim.cfg = sim.cfg._replace(profile=False)
    tm = sim.work.timers / cycles_per_second()
    total = float(tm.sum())
    rows = [(name, float(tm[k]), 1e6 * tm[k] / n_steps, 100 * tm[k] / total if total else 0.0)
            for k, name in enumerate(PHASES)]
    return rows, total, loop_s


def flow_machinery_overhead(l0_mm=0.5, k=19.0, n_steps=4000, repeats=3):
    """Per-step time of the same droplet advanced by the droplet loop and by the
    flow loop (inflow ports with an empty schedule, a line, removal checks).

    The difference is what the flow scene's machinery costs per step, the work
    a droplet run does not do. Returns (droplet_us, flow_us) per step, best of
    `repeats`.
    """

    from .api import make_params
    from .scenes.droplet import droplet_positions
    from .scenes.flow import FlowSimulation
    from .simulation import Simulation
    from .wall import flat_wall

    p = make_params(l0_mm, k)
    pos0 = droplet_positions(p.l0_m)
    best_d = best_f = float("inf")
    for _ in range(repeats):
        a = Simulation(p, pos0, flat_wall(-0.1, 25.0))
        a.advance(10)
        t0 = time.perf_counter()
        a.advance(n_steps)
        best_d = min(best_d, (time.perf_counter() - t0) / n_steps)
        # the flow scene itself with an empty schedule, holding the droplet
        b = FlowSimulation(p, p.l0_m, 1e-12, 0, 1e-3, 10.0, initial_positions=pos0)
        b.advance(10)
        t0 = time.perf_counter()
        b.advance(n_steps)
        best_f = min(best_f, (time.perf_counter() - t0) / n_steps)
    return 1e6 * best_d, 1e6 * best_f


def size_k_overhead(l0_mm=0.2, k=14.208, n_steps=2000, repeats=4):
    """Per-step time of the same droplet with the constant k and with the size model
    given a table whose every node is that k: the two runs take the very same steps
    (bit for bit), so the difference is what the size model's relabelling and lookup
    cost. The table has as many nodes as a map along its u_ref curve gives the solver
    (every N up to k_map.FINE_GRID_ALL_N, then FINE_GRID_LOG_N log-spaced N: the lookup
    scans them). Alternated `repeats` times; returns (constant_us, size_us, rebuilds per
    step, rebuild_us), the first two the best of each, rebuild_us one relabelling and
    lookup timed alone (size_k_rebuild_cost) on the size run's last state."""
    import numpy as np

    from .api import make_params
    from .k_map import FINE_GRID_ALL_N, fine_grid
    from .roughness import size_table
    from .scenes.droplet import droplet_positions
    from .simulation import Simulation
    from .wall import flat_wall

    p = make_params(l0_mm, k)
    pos0 = droplet_positions(p.l0_m)
    nodes = fine_grid(max(FINE_GRID_ALL_N, 4 * len(pos0)))
    table = size_table(nodes, np.full(nodes.size, float(k)))
    best = {"constant": float("inf"), "size": float("inf")}
    rebuilds = 0.0
    for _ in range(repeats):
        for model, tab in (("constant", None), ("size", table)):
            sim = Simulation(p, pos0, flat_wall(-0.1, 25.0), k_table=tab)
            sim.advance(10)
            t0 = time.perf_counter()
            sim.advance(n_steps)
            best[model] = min(best[model], (time.perf_counter() - t0) / n_steps)
            rebuilds = sim.stats()["neighbour_rebuilds"] / sim.stats()["steps"]
            if model == "size":
                last_size = sim
    return 1e6 * best["constant"], 1e6 * best["size"], rebuilds, 1e6 * size_k_rebuild_cost(last_size)


@njit(cache=True)
def assign_size_friction_repeated(calls, pos, n, order, start, nbr, link, parent, size, table, num, den,
                                  fric):
    """roughness.assign_size_friction `calls` times in one compiled loop (size_k_rebuild_cost)."""
    for _ in range(calls):
        assign_size_friction(pos, n, order, start, nbr, link, parent, size, table, num, den, fric)


def size_k_rebuild_cost(sim, calls=2000):
    """Best time (s) of one relabelling and lookup of the size model (what each neighbour
    rebuild adds, roughness.assign_size_friction) on a Simulation's current state and
    list, `calls` calls in one compiled loop, best of 5: a cost too small for whole-step
    timings on a noisy host to resolve."""
    w, c = sim.work, sim.cfg
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        assign_size_friction_repeated(calls, sim.pos, sim.n, w.order, w.start, sim.lists.nbr,
                                      c.re * c.l0, w.parent, w.size, w.k_table, c.friction_num,
                                      c.friction_den, w.fric)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def thread_scaling(l0_mm, k, dt_s, steps=20, repeats=4, threads=2, warmup_steps=20, dim=2,
                   inflow_mm2_s=None, flow_warm_s=1.0, cg_per_body=False):
    """Per-step time of one droplet state advanced by the serial step, the threaded
    step on 1 thread and on `threads` threads, in turn, `repeats` times.

    Every run starts from a copy of the same state (the droplet after
    warmup_steps serial steps) and is timed after 2 untimed steps (cache
    load, work arrays). The threaded step is used whatever the size (the
    PAR_MIN_PARTICLES switch is bypassed). Returns (n, {mode: [s per step]},
    {mode: CG iterations per solve}, {mode: [s per step of each phase (timestep.PHASES)]});
    modes "serial", "threaded_1", f"threaded_{threads}". dim = 3: the 3D droplet (a sphere
    on the plane z = 0).
    inflow_mm2_s: instead of a droplet, the water flow of the study's layout (default
    inlet, seed 0, line at 500 mm) at that inflow, after flow_warm_s seconds run serially
    (the reference flow at 333 mm^2/s holds about 8,300 particles after 1 s; the timed steps
    create particles too). cg_per_body: one CG a body (Numerics.cg_per_body) in every mode.
    """
    import copy

    from . import simulation as S
    from .api import make_params
    from .scenes.droplet import droplet_positions, droplet_positions_3d
    from .wall import flat_wall, plane_wall

    p = make_params(l0_mm, k, dt_s=dt_s, dim=dim, cg_per_body=bool(cg_per_body))
    if inflow_mm2_s is not None:
        from .scenes.flow import FlowSimulation
        base = FlowSimulation(p, p.l0_m, inflow_mm2_s * 1e-6, 0, max(2.0, flow_warm_s + 0.2), 0.5)
        base.advance(int(round(flow_warm_s / dt_s)))
    elif p.dim == 3:
        base = S.Simulation(p, droplet_positions_3d(p.l0_m), plane_wall())
        base.advance(warmup_steps)
    else:
        base = S.Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
        base.advance(warmup_steps)
    modes = [("serial", 1), ("threaded_1", 1), (f"threaded_{threads}", threads)]
    times = {m: [] for m, _ in modes}
    phases = {m: [] for m, _ in modes}
    iters = {}
    cps = cycles_per_second()
    par_min = S.PAR_MIN_PARTICLES
    S.PAR_MIN_PARTICLES = 0
    try:
        for _ in range(repeats):
            for mode, k_threads in modes:
                sim = copy.deepcopy(base)
                sim.threads = 1 if mode == "serial" else max(2, k_threads)
                # the threaded step on k_threads numba threads
                sim.set_threads_to = k_threads
                sim.advance(2)
                c0 = sim.stats()
                sim.cfg = sim.cfg._replace(profile=True)  # the phase timers, ~0.1 us a step
                sim.work.timers[:] = 0.0
                t0 = time.perf_counter()
                sim.advance(steps)
                times[mode].append((time.perf_counter() - t0) / steps)
                phases[mode].append(sim.work.timers / cps / steps)
                c1 = sim.stats()
                iters[mode] = ((c1["cg_iterations_mean"] * c1["cg_solves"]
                                - c0["cg_iterations_mean"] * c0["cg_solves"])
                               / max(c1["cg_solves"] - c0["cg_solves"], 1))
    finally:
        S.PAR_MIN_PARTICLES = par_min
    return base.n, times, iters, phases
