"""The serial step with the multigrid CG (multilevel_min_rows = 1: always) against SSOR
(multilevel_min_rows = 0: never), on one droplet per l0, in blocks of steps alternated back
to back: per-step time, CG iterations per solve, the pair ratios.

    python -m mps.tools.multilevel_step --l0 0.0425 0.03 --pairs 6 --block 20
"""

import argparse
import time

import numpy as np

from .. import params as P
from .. import timestep as T
from ..api import make_params
from ..scenes.droplet import droplet_positions
from ..simulation import Simulation
from ..wall import flat_wall
from ._arguments import check_counts, check_l0

MODES = {"ssor": 0, "ml": 1}


def droplet(l0_mm, min_rows, k=14.208):
    """The droplet at l0_mm with the largest of 5, 2, 1 us that validates."""
    for dt in (5e-6, 2e-6, 1e-6):
        p = make_params(l0_mm, k, dt_s=dt, multilevel_min_rows=min_rows)
        try:
            P.validate(p)
            break
        except P.ParameterError:
            continue
    else:
        raise P.ParameterError(f"no time step of 5, 2 or 1 us is stable at l0 = {l0_mm:g} mm")
    return Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))


def compare(l0_mm, pairs=6, block=20, warmup=20):
    """{mode: array of (ms per step, CG iterations per solve)} and (particles, rows)."""
    sims = {m: droplet(l0_mm, r) for m, r in MODES.items()}
    for s in sims.values():
        s.advance(warmup)
    res = {m: [] for m in MODES}
    for k in range(pairs):
        for m in (list(MODES) if k % 2 == 0 else list(MODES)[::-1]):
            s = sims[m]
            c = s.work.counters
            i0, n0 = int(c[T.C_CG_ITERS]), int(c[T.C_CG_SOLVES])
            t0 = time.perf_counter()
            s.advance(block)
            ms = (time.perf_counter() - t0) / block * 1e3
            res[m].append((ms, (c[T.C_CG_ITERS] - i0) / max(int(c[T.C_CG_SOLVES]) - n0, 1)))
    s = sims["ssor"]
    return {m: np.array(v) for m, v in res.items()}, (s.n, int((s.work.row_of[:s.n] >= 0).sum()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--l0", type=float, nargs="+", default=[0.0425, 0.03],
                    help="particle spacings of the droplets, mm (0.0425: about 10^4 particles)")
    ap.add_argument("--pairs", type=int, default=6, help="alternated SSOR / multigrid blocks (>= 1)")
    ap.add_argument("--block", type=int, default=20, help="steps in a timed block (>= 1)")
    a = ap.parse_args(argv)
    check_counts(ap, a, ("pairs", "block"))
    check_l0(ap, a)
    for l0 in a.l0:
        try:
            res, (n, rows) = compare(l0, a.pairs, a.block)
        except P.ParameterError as e:
            ap.error(str(e))
        for m, v in res.items():
            print(f"l0 = {l0} mm  N = {n}  rows = {rows}  {m:4s}: ms/step median {np.median(v[:, 0]):.2f} "
                  f"[{v[:, 0].min():.2f}, {v[:, 0].max():.2f}], CG its {np.median(v[:, 1]):.1f}, "
                  f"us/particle-step {np.median(v[:, 0]) * 1e3 / n:.2f}")
        r = res["ml"][:, 0] / res["ssor"][:, 0]
        print(f"  ml/ssor pair ratios: median {np.median(r):.3f} [{r.min():.3f}, {r.max():.3f}]")


if __name__ == "__main__":
    main()
