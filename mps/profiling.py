"""Where the time goes in a step: phase timers inside the compiled loop.

With Config.profile set, `timestep.step` reads the CPU cycle counter
(mps/clock.py, about 10 ns a read) between its phases and adds the laps to
Work.timers; they are turned into seconds with a calibration against
perf_counter. The production runs leave it off, which costs one branch per
phase.
"""

import time

from .clock import cycles_per_second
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

    from . import inflow as F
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
        extra = (b.ids, b.sched_step, b.sched_port, b.port_start, b.sites, b.fpar, b.fstat,
                 b.x_old, b.crossed, b.ejected, b.fast, b.cross, b.cluster_top_scratch)
        head = (b.cfg, b.segments, b.z_tab, b.fwet_tab, b.pos, b.vel, b.press, b.n_arr, b.work)
        b.growable = F.advance_flow(*head, *b.growable, 10, *extra)
        t0 = time.perf_counter()
        b.growable = F.advance_flow(*head, *b.growable, n_steps, *extra)
        best_f = min(best_f, (time.perf_counter() - t0) / n_steps)
    return 1e6 * best_d, 1e6 * best_f
