"""The threaded CG against the serial one on one droplet's Poisson system, in one process.

    NUMBA_NUM_THREADS=2 python -m mps.tools.threaded_cg --l0 0.2 --dim 3 [--dt 5e-5]
        [--repeats 9] [--baseline OTHER/mps/pressure_par.py]

A droplet (the 2D circle on the flat wall of `mps bench`, or with --dim 3 the sphere on
the plane) is advanced 20 steps on the threaded step; the next step's system (matrix,
source, warm start and the anchor check's bodies) is then solved, in turn and `repeats`
times each, by the serial pcg (mps.pressure.pcg) and by the threaded CG of the step
(pressure_par.build_pieces, which renumbers the system part by part and cuts a body of
SPLIT_MIN_ROWS rows or more, then pressure_par.pcg_par) on 1 and on 2 threads. With
--baseline, the same two functions of another checkout's pressure_par.py (loaded beside
this one; the rest of the package is this one's) are timed in the same rounds: a speed
change measured back to back, as this host's speed drifts by up to 3x within the hour.
Times are medians; ratios are taken round by round and given as median (range).
Used for README "Threads" ("A cut body's CG, balanced").
"""

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numba
import numpy as np

from .. import params as P


def droplet_state(l0_mm, dim, dt_s, k=15.0, warmup_steps=20):
    """(sim, system) after warmup_steps + 1 threaded steps: the system the next solve gets."""
    from .. import simulation as S
    from ..api import make_params
    from ..scenes.droplet import droplet_positions, droplet_positions_3d
    from ..wall import flat_wall, plane_wall

    p = make_params(l0_mm, k, dt_s=dt_s, dim=dim)
    if dim == 3:
        sim = S.Simulation(p, droplet_positions_3d(p.l0_m), plane_wall())
    else:
        sim = S.Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
    par_min = S.PAR_MIN_PARTICLES
    S.PAR_MIN_PARTICLES = 0  # the threaded step whatever the size: its work arrays exist
    try:
        sim.threads = 2
        sim.advance(warmup_steps)
        w = sim.work
        prev = w.press_raw.copy()
        sim.advance(1)
    finally:
        S.PAR_MIN_PARTICLES = par_min
    n_rows = int((w.row_of[:sim.n] >= 0).sum())
    nnz = int(w.a_start[n_rows])
    system = dict(
        n_rows=n_rows, us=w.a_start[:n_rows + 1].copy(), uc=sim.lists.pair_idx[0][:nnz].copy(),
        uv=sim.lists.a_val[:nnz].copy(), d=w.a_diag[:n_rows].copy(), b=w.rhs[:n_rows].copy(),
        x0=prev[w.particle_of[:n_rows]].copy(), particle_of=w.particle_of[:n_rows].copy(),
        parent=w.parent.copy())
    return sim, system


def load_baseline(path):
    """Another checkout's pressure_par.py as module mps._pressure_par_baseline (its relative
    imports resolve to this package)."""
    spec = importlib.util.spec_from_file_location("mps._pressure_par_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def measure(l0_mm=0.2, dim=3, dt_s=5e-5, repeats=9, baseline=None):
    """{name: [seconds per solve]}, CG iterations per name, rows, and the parts' rows
    (A, B \\ S, S) of this code's cut; names: serial, new_1, new_2 (and base_1, base_2)."""
    from .. import pressure_par as NEW
    from ..pressure import pcg

    sim, s = droplet_state(l0_mm, dim, dt_s)
    cfg, pw, pairs = sim.cfg, sim.par_work, sim.par_pairs
    n_col, g_src = pairs.pint[1], pairs.pint[2]
    n_val, g_val = pairs.pfl[0], pairs.pfl[1]
    n_rows = s["n_rows"]
    cg = np.empty((8, n_rows))

    def serial():
        x = s["x0"].copy()
        t = time.perf_counter()
        its = pcg(n_rows, s["us"], s["uc"], s["uv"], s["d"], s["b"], x, cfg.ssor_omega,
                  cfg.cg_tol, cfg.cg_max_iter, cg)
        return time.perf_counter() - t, its

    def threaded(mod, threads):
        numba.set_num_threads(threads)
        x = s["x0"].copy()
        t = time.perf_counter()
        n_main, n_parts, n_tasks = mod.build_pieces(
            n_rows, s["particle_of"], s["parent"], s["us"], s["uc"], s["uv"], mod.SPLIT_MIN_ROWS,
            threads, pw.lab, pw.comp_of, pw.comp_size, pw.comp_seen, pw.piece_of, pw.perm,
            pw.new_of, pw.pstart, pw.task_start, pw.task_part, pw.cnt, pw.n_start, pw.n_mid,
            n_col, n_val, pw.g_start, g_src, g_val)
        its = mod.pcg_par(n_rows, s["d"], s["b"], x, cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter,
                          cg, pw.vec, pw.perm, pw.new_of, pw.pstart, pw.lab, n_main, n_parts,
                          pw.task_start, pw.task_part, n_tasks, pw.n_start, pw.n_mid, n_col,
                          n_val, pw.g_start, g_src, g_val, pw.terms[0], pw.terms[1])
        return time.perf_counter() - t, its

    modes = [("serial", serial), ("new_1", lambda: threaded(NEW, 1)),
             ("new_2", lambda: threaded(NEW, 2))]
    if baseline is not None:
        base = load_baseline(baseline)
        modes[1:1] = [("base_1", lambda: threaded(base, 1)), ("base_2", lambda: threaded(base, 2))]
    times = {name: [] for name, _ in modes}
    iters = {}
    for rnd in range(repeats + 1):  # round 0: compile or cache load, not counted
        for name, fn in modes:
            t, its = fn()
            if rnd:
                times[name].append(t)
                iters[name] = its
    threaded(NEW, 2)
    parts = np.diff(pw.pstart[:4]) if pw.pstart[1] < n_rows else np.array([n_rows])
    return sim.n, n_rows, times, iters, parts


def _ratio(times, num, den):
    r = np.array(times[num]) / np.array(times[den])
    return f"{np.median(r):.3f} ({r.min():.3f}-{r.max():.3f})"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--l0", type=float, default=0.2, help="particle spacing, mm (default 0.2)")
    ap.add_argument("--dim", type=int, choices=(2, 3), default=3, help="2 or 3 (default 3)")
    ap.add_argument("--dt", type=float, default=5e-5, help="time step, s (default 5e-5)")
    ap.add_argument("--repeats", type=int, default=9, help="rounds timed (default 9)")
    ap.add_argument("--baseline", metavar="FILE",
                    help="another checkout's mps/pressure_par.py, timed in the same rounds")
    a = ap.parse_args(argv)
    if numba.config.NUMBA_NUM_THREADS < 2:
        ap.error("needs 2 numba threads: run with NUMBA_NUM_THREADS=2")
    if a.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {a.repeats}")
    if not (a.l0 > 0 and a.dt > 0):
        ap.error(f"--l0 and --dt must be > 0, got {a.l0} mm and {a.dt} s")
    if a.baseline is not None and not (Path(a.baseline).is_file() and a.baseline.endswith(".py")):
        ap.error(f"--baseline {a.baseline}: not a Python file (another checkout's mps/pressure_par.py)")
    try:
        n, n_rows, times, iters, parts = measure(a.l0, a.dim, a.dt, a.repeats, a.baseline)
    except P.ParameterError as e:
        ap.error(str(e))
    if n_rows == 0:
        ap.error(f"l0 = {a.l0:g} mm: the droplet ({n} particles) has no Poisson row (every particle is "
                 "free surface), so there is no CG to time: give a finer --l0")
    print(f"{a.dim}D droplet, l0 = {a.l0} mm: {n} particles, {n_rows} Poisson rows; "
          f"parts of the cut (A, B\\S, S): {', '.join(str(int(v)) for v in parts)}")
    for name, ts in times.items():
        print(f"  {name:7s} {1e3 * np.median(ts):8.3f} ms a solve (median of {len(ts)}), "
              f"{iters[name]} CG iterations")
    print(f"  serial / new_2: {_ratio(times, 'serial', 'new_2')}")
    if a.baseline:
        print(f"  serial / base_2: {_ratio(times, 'serial', 'base_2')}")
        print(f"  new_2 / base_2: {_ratio(times, 'new_2', 'base_2')}; "
              f"new_1 / base_1: {_ratio(times, 'new_1', 'base_1')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
