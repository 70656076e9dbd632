"""Where the time goes in a step: phase timers inside the compiled loop.

With Config.profile set, `timestep.step` reads a clock (perf_counter via
numba's objmode, about a microsecond a read) between its phases and adds the
laps to Work.timers. The production runs leave it off, which costs one
branch per phase.
"""

import time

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
    tm = sim.work.timers
    total = float(tm.sum())
    rows = [(name, float(tm[k]), 1e6 * tm[k] / n_steps, 100 * tm[k] / total if total else 0.0)
            for k, name in enumerate(PHASES)]
    return rows, total, loop_s
