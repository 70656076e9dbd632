"""Why a step costs more per particle in a larger body: a small droplet, copies of it, a large one.

    python -m mps.tools.body_size_cost [--l0-small 0.2] [--l0-large 0.07] [--copies 8]
        [--k 14.208] [--dt 1e-5] [--steps 600] [--warmup 200] [--repeats 2]

Three runs of the same time step and k, alternated in one process (`repeats` rounds), each
timed by the step's phase timers (mps/profiling.py, `mps profile`) after `warmup` steps:

* **small**: the droplet at --l0-small (0.2 mm: 452 particles);
* **copies**: --copies of that droplet side by side on the wall, 12 mm apart (each slides
  alone: the same work per particle as the small one, the bodies as small; only the memory the
  step walks through is --copies times larger);
* **large**: one droplet at --l0-large (0.07 mm: 3,693 particles, about 8 x 452): one body,
  its CG as the solver chooses (SSOR below 5,000 rows);
* **large, deflated**: the same with the deflated CG at every size (deflation_min_rows = 1).

So copies / small is what the memory alone costs per particle-step (the step's arrays leave
the core's nearest caches), and large / copies what the larger body itself adds: more pairs
per particle (fewer of its particles lie near the free surface), more CG iterations a solve
(SSOR's grow with the body; the deflation's hardly, mps/deflation.py), and the list rebuilds
of a fixed dt (a step of dt moves a particle further in units of a smaller l0). Printed per
run: ns per particle-step (whole loop, outside the CG, the CG), pairs per particle, ns per
pair of the pair phases, CG iterations a solve, rebuilds a step; then each ratio taken
within a round (the runs of one round follow each other within seconds: this host's speed
changes by the hour), its median and range over the rounds. README "Deflation for large
bodies" quotes it.
"""

import argparse
import statistics

import numpy as np

from .. import params as P
from ..api import make_params
from ..profiling import profile_run
from ..scenes.droplet import droplet_positions
from ..simulation import Simulation
from ..wall import flat_wall

COPY_GAP_M = 0.012           # 2.5 droplet diameters (4.8 mm) between the copies' centres
PAIR_PHASES = ("viscosity_surface_tension", "collision", "number_density", "poisson_assembly",
               "correction")


def cases(l0_small_mm, l0_large_mm, copies, k, dt_s):
    """[(name, params, positions)] of the four runs (module docstring)."""
    small = make_params(l0_small_mm, k, 50.0, dt_s=dt_s)
    large = make_params(l0_large_mm, k, 50.0, dt_s=dt_s)
    deflated = make_params(l0_large_mm, k, 50.0, dt_s=dt_s, deflation_min_rows=1)
    for p in (small, large, deflated):
        P.validate(p)
    one = np.asarray(droplet_positions(small.l0_m))
    side_by_side = np.concatenate([one + [COPY_GAP_M * c, 0.0] for c in range(copies)])
    big = np.asarray(droplet_positions(large.l0_m))
    return [("small", small, one), (f"copies x{copies}", small, side_by_side), ("large", large, big),
            ("large, deflated", deflated, big)]


def measure(params, positions, steps, warmup):
    """One timed run: dict of per-particle-step costs (ns) and counts."""
    sim = Simulation(params, positions, flat_wall(-0.1, 25.0))
    sim.advance(1)                       # the list of the start: pairs per particle below
    rows, _total, loop_s = profile_run(sim, steps, warmup_steps=warmup)
    n = sim.n
    phase_us = {name: us for name, _s, us, _pct in rows}
    st = sim.stats()
    pairs = int(sim.work.start[n] - sim.work.start[0])   # the half list: each pair once
    pair_us = sum(phase_us[p] for p in PAIR_PHASES)
    return {"n": n, "loop_ns": 1e9 * loop_s / steps / n,
            "outside_cg_ns": 1e3 * (sum(phase_us.values()) - phase_us["conjugate_gradient"]) / n,
            "cg_ns": 1e3 * phase_us["conjugate_gradient"] / n,
            "pairs_per_particle": pairs / n, "pair_phases_ns_per_pair": 1e3 * pair_us / pairs,
            "cg_iterations": st["cg_iterations_mean"],
            "rebuilds_per_step": st["neighbour_rebuilds"] / st["steps"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--l0-small", type=float, default=0.2, help="particle spacing of the small droplet, mm")
    ap.add_argument("--l0-large", type=float, default=0.07,
                    help="particle spacing of the large droplet, mm (0.07: 8 times the particles of 0.2)")
    ap.add_argument("--copies", type=int, default=8, help="copies of the small droplet side by side (>= 1)")
    ap.add_argument("--k", type=float, default=14.208,
                    help="roughness k of every run (default: the reference's)")
    ap.add_argument("--dt", type=float, default=1e-5,
                    help="time step of every run, s (1e-5: stable at both default spacings)")
    ap.add_argument("--steps", type=int, default=600, help="timed steps a run (>= 1)")
    ap.add_argument("--warmup", type=int, default=200, help="steps before the timing (>= 0)")
    ap.add_argument("--repeats", type=int, default=2, help="alternated rounds of the three runs (>= 1)")
    a = ap.parse_args(argv)
    for name, lo in (("copies", 1), ("steps", 1), ("warmup", 0), ("repeats", 1)):
        if getattr(a, name) < lo:
            ap.error(f"--{name} must be >= {lo}, got {getattr(a, name)}")
    try:
        runs = cases(a.l0_small, a.l0_large, a.copies, a.k, a.dt)
    except P.ParameterError as e:
        ap.error(str(e))
    head = ("run", "N", "ns/particle-step", "outside CG", "CG", "pairs/particle", "pair phases ns/pair",
            "CG it/solve", "rebuilds/step")
    print(f"k = {a.k:g}, dt = {a.dt:g} s, {a.steps} timed steps after {a.warmup}; "
          f"{a.repeats} alternated rounds")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    got = {name: [] for name, _p, _x in runs}
    for _ in range(a.repeats):
        for name, p, x in runs:
            r = measure(p, x, a.steps, a.warmup)
            got[name].append(r)
            print(f"| {name} | {r['n']} | {r['loop_ns']:.0f} | {r['outside_cg_ns']:.0f} | {r['cg_ns']:.0f} | "
                  f"{r['pairs_per_particle']:.2f} | {r['pair_phases_ns_per_pair']:.2f} | "
                  f"{r['cg_iterations']:.1f} | {r['rebuilds_per_step']:.3f} |", flush=True)
    names = [name for name, _p, _x in runs]
    for num, den in ((names[1], names[0]), (names[2], names[1]), (names[2], names[0]), (names[3], names[0])):
        parts = []
        for key, label in (("loop_ns", "per particle-step"), ("outside_cg_ns", "outside the CG"),
                           ("cg_ns", "CG"), ("pair_phases_ns_per_pair", "pair phases per pair")):
            q = [a_[key] / b_[key] for a_, b_ in zip(got[num], got[den], strict=True)]
            parts.append(f"{label} {statistics.median(q):.2f} ({min(q):.2f}-{max(q):.2f})")
        pairs = got[num][0]["pairs_per_particle"] / got[den][0]["pairs_per_particle"]
        print(f"{num} / {den}, within each round (median, range): " + ", ".join(parts)
              + f"; pairs per particle {pairs:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
