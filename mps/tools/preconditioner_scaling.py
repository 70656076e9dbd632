"""SSOR CG against the multilevel CG (mps/multilevel.py) on real droplet PPE systems.

    python -m mps.tools.preconditioner_scaling [--l0 0.2 0.1 0.07 0.0425] [--systems 3]
        [--repeats 3] [--warmup 50] [--gap 10] [--cycle VW]

For each l0 a droplet (mps.scenes.droplet, on the flat wall of mps bench) is
advanced `warmup` steps at the largest time step of 5e-5, 2e-5, 1e-5, 5e-6,
2e-6, 1e-6 s that the stability check accepts, then `systems` Poisson
systems are taken `gap` steps apart: the assembled matrix, source and the
warm start of that step (the previous step's unclamped pressure), exactly
what mps.pressure.solve_pressure hands pcg. Each system is solved
`repeats` times by mps.pressure.pcg (SSOR, the run's omega, tol and
max_iter) and by ml_setup + pcg_multilevel, back to back, alternating, both
from the warm start; times are medians, the ratio is the median of the
pair-by-pair ratios (the host's speed drifts); "min/min" is the ratio of
the fastest of the repeats of each (median over the systems), robust to
preemption, and gives the crossover. The true relative residual
||b - Ax|| / ||b|| of both answers is computed afterwards with scipy.

The multilevel CG timed is pcg_multilevel_split (pcg's own stopping test,
with M the multigrid cycle, in Eisenstat's form); the iteration count of
pcg_multilevel with rule 1 (stop on the true relative residual <= tol) is
printed beside it (column "ML it r1").
"""

import argparse
import time

import numpy as np
import scipy.sparse as sp

from .. import multilevel as ML
from .. import params as P
from ..api import make_params
from ..pressure import pcg
from ..scenes.droplet import droplet_positions
from ..simulation import Simulation
from ..wall import flat_wall
from ._arguments import add_system_arguments, check_system_arguments

DT_CHOICES_S = (5e-5, 2e-5, 1e-5, 5e-6, 2e-6, 1e-6)
K_DEFAULT = 14.208   # the reference droplet's k; the matrix does not depend on it


def stable_params(l0_mm, k=K_DEFAULT):
    """Params at l0_mm with the largest time step of DT_CHOICES_S that validates; the step's CG
    with SSOR at every size (multilevel_min_rows = 0), so the systems are those of SSOR runs."""
    for dt in DT_CHOICES_S:
        p = make_params(l0_mm, k, dt_s=dt, multilevel_min_rows=0)
        try:
            P.validate(p)
            return p
        except P.ParameterError:
            continue
    raise P.ParameterError(f"no time step of {DT_CHOICES_S} is stable at l0 = {l0_mm} mm")


def droplet_systems(l0_mm, systems=3, warmup=50, gap=10, keep_positions=False):
    """(n_particles, [system]) with system = dict(us, uc, uv, d, b, x0, cfg) copied out
    of the droplet's work arrays after the step that assembled it; keep_positions: also
    each row's position after that step (x_m down the slope, y_m off the wall), its
    neighbour-list cell (cell_key) and l0_m, for mps.tools.cg_row_order."""
    p = stable_params(l0_mm)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
    sim.advance(warmup - 1)
    out = []
    for s in range(systems):
        if s:
            sim.advance(gap - 1)
        w = sim.work
        prev = w.press_raw.copy()     # the warm start solve_pressure uses
        sim.advance(1)
        n = sim.n
        n_rows = int((w.row_of[:n] >= 0).sum())
        if n_rows == 0:
            # every particle free surface (P = 0): the step solved nothing, there is no system
            raise P.ParameterError(f"l0 = {l0_mm:g} mm: the droplet ({n} particles) has no Poisson "
                                   f"row after step {warmup + s * gap} (every particle is free "
                                   "surface): give a finer --l0")
        nnz = int(w.a_start[n_rows])
        out.append(dict(us=w.a_start[:n_rows + 1].copy(), uc=sim.lists.pair_idx[0][:nnz].copy(),
                        uv=sim.lists.a_val[:nnz].copy(), d=w.a_diag[:n_rows].copy(),
                        b=w.rhs[:n_rows].copy(), x0=prev[w.particle_of[:n_rows]].copy(),
                        cfg=sim.cfg))
        if keep_positions:
            rank_of = np.empty(n, np.int64)
            rank_of[w.order[:n]] = np.arange(n)
            rows = w.particle_of[:n_rows]
            out[-1].update(x_m=sim.pos[rows, 0].copy(), y_m=sim.pos[rows, 1].copy(),
                           cell_key=w.cell_keys[rank_of[rows]].copy(), l0_m=sim.cfg.l0)
    return sim.n, out


def full_matrix(s):
    """A = D + U + U^T of a system from droplet_systems (its upper CSR and diagonal), as a
    scipy CSR matrix."""
    n = len(s["d"])
    rows = np.repeat(np.arange(n), np.diff(s["us"]))
    u = sp.csr_matrix((s["uv"], (rows, s["uc"])), shape=(n, n))
    return (u + u.T + sp.diags(s["d"])).tocsr()


def true_residual(s, x, a=None):
    """||b - A x|| / ||b|| of system s (a: its full_matrix, if already made)."""
    a = full_matrix(s) if a is None else a
    return float(np.linalg.norm(s["b"] - a @ x) / np.linalg.norm(s["b"]))


def alternate(s, other, repeats):
    """System s solved by SSOR (mps.pressure.pcg, the run's omega, tol and max_iter) and by
    `other`, one after the other, `repeats` timed rounds after an untimed first one (it loads
    the caches and compiles); both from the step's warm start. other(y) solves into y and
    returns (iterations, setup s, solve s, info). Returns (rounds, x, y, info): per timed
    round a dict ssor_it, ssor_t, it, setup_t, solve_t (times in s), the last answers of
    SSOR and of other, and other's last info."""
    n = len(s["d"])
    cfg = s["cfg"]
    cg = np.zeros((8, n))
    rounds = []
    for rep in range(repeats + 1):
        x = s["x0"].copy()
        t0 = time.perf_counter()
        its = pcg(n, s["us"], s["uc"], s["uv"], s["d"], s["b"], x, cfg.ssor_omega, cfg.cg_tol,
                  cfg.cg_max_iter, cg)
        t_ssor = time.perf_counter() - t0
        y = s["x0"].copy()
        it, t_setup, t_solve, info = other(y)
        if rep:
            rounds.append({"ssor_it": its, "ssor_t": t_ssor, "it": it, "setup_t": t_setup,
                           "solve_t": t_solve})
    return rounds, x, y, info


def cycle_array(name):
    """"VW" (mps.multilevel.CYCLE: V at the finest level, W below), "V" or "W"."""
    if name == "VW":
        return ML.CYCLE.copy()
    return np.full(ML.MAX_LEVELS, {"V": 1, "W": 2}[name], np.int64)


def compare(sys_list, repeats=3, cycle="VW"):
    # pcg_multilevel_split takes cycle[0] as 1 (V at the finest level): "W" means W below it
    """Per-N measurements over the systems: dict of medians (times in s)."""
    cyc = cycle_array(cycle)
    rec = {k: [] for k in ("ssor_it", "ssor_t", "ml_it", "ml_it_rule1", "setup_t", "solve_t", "ratio",
                           "res_ssor", "res_ml", "levels", "coarse_rows", "ml_t")}
    for s in sys_list:
        n = len(s["d"])
        cfg = s["cfg"]
        wk = ML.make_ml_work(n, len(s["uv"]))
        args = (n, s["us"], s["uc"], s["uv"], s["d"])

        def multigrid(y, args=args, b=s["b"], cfg=cfg, wk=wk):
            t0 = time.perf_counter()
            nl = ML.ml_setup(*args, ML.AGG_SIZE, ML.AGG_SIZE, ML.MAX_COARSE, wk)
            t1 = time.perf_counter()
            it = ML.pcg_multilevel_split(*args, b, y, cfg.cg_tol, cfg.cg_max_iter, cyc, nl, wk)
            return it, t1 - t0, time.perf_counter() - t1, nl

        rounds, x, y, nl = alternate(s, multigrid, repeats)
        for r in rounds:
            rec["ssor_it"].append(r["ssor_it"])
            rec["ml_it"].append(r["it"])
            rec["ssor_t"].append(r["ssor_t"])
            rec["setup_t"].append(r["setup_t"])
            rec["solve_t"].append(r["solve_t"])
            rec["ratio"].append((r["setup_t"] + r["solve_t"]) / r["ssor_t"])
            rec["ml_t"].append(r["setup_t"] + r["solve_t"])
        # after the timing: numpy / scipy work (BLAS threads) next to a timed run perturbs it
        z = s["x0"].copy()
        rec["ml_it_rule1"].append(ML.pcg_multilevel(*args, s["b"], z, cfg.cg_tol, cfg.cg_max_iter, 1, cyc,
                                                    nl, wk))
        rec["res_ssor"].append(true_residual(s, x))
        rec["res_ml"].append(true_residual(s, y))
        rec["levels"].append(nl)
        rec["coarse_rows"].append(int(wk[0][nl - 1, 0]))
    out = {k: float(np.median(v)) for k, v in rec.items()}
    # preemption only ever adds time: the ratio of the fastest runs is the robust one
    per = np.array(rec["ml_t"]).reshape(len(sys_list), repeats).min(axis=1)
    base = np.array(rec["ssor_t"]).reshape(len(sys_list), repeats).min(axis=1)
    out["ratio_min"] = float(np.median(per / base))
    return out


def crossover(ns, ratios):
    """The N where the ratio ML/SSOR last crosses 1 (it stays below 1 from there on), log-log
    between measured points (None if it does not within them)."""
    for k in range(len(ns) - 2, -1, -1):
        if any(r >= 1.0 for r in ratios[k + 1:]):
            break
        r0, r1 = ratios[k], ratios[k + 1]
        if r0 >= 1.0 > r1:
            f = np.log(r0) / (np.log(r0) - np.log(r1))
            return float(np.exp(np.log(ns[k]) + f * (np.log(ns[k + 1]) - np.log(ns[k]))))
    if ratios and all(r < 1.0 for r in ratios):
        return float(ns[0])
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_system_arguments(ap, l0=(0.2, 0.1, 0.07, 0.0425), systems=3, repeats=3, warmup=50, gap=10,
                         repeats_help="alternated SSOR / multigrid solves per system")
    ap.add_argument("--cycle", choices=["VW", "V", "W"], default="VW",
                    help="multigrid cycle: VW (V at the finest level, W below; the solver's), V or W")
    a = ap.parse_args(argv)
    check_system_arguments(ap, a)
    head = ("N", "rows", "nnz/row", "levels", "SSOR it", "ML it", "ML it r1", "SSOR ms", "setup ms",
            "solve ms", "ML ms", "ML/SSOR", "min/min", "SSOR ns/row", "ML ns/row", "res SSOR", "res ML")
    print(f"multilevel: agg {ML.AGG_SIZE}, coarsest <= {ML.MAX_COARSE} rows, {a.cycle}-cycle; "
          f"{a.systems} systems x {a.repeats} alternating pairs per N")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    ns, ratios = [], []
    for l0 in a.l0:
        try:
            n, systems = droplet_systems(l0, a.systems, a.warmup, a.gap)
        except P.ParameterError as e:
            ap.error(str(e))
        m = compare(systems, a.repeats, a.cycle)
        rows = float(np.median([len(s["d"]) for s in systems]))
        nnz = float(np.median([len(s["uv"]) for s in systems]))
        ml_t = m["setup_t"] + m["solve_t"]
        ns.append(n)
        ratios.append(m["ratio_min"])
        print(f"| {n} | {rows:.0f} | {2 * nnz / rows:.1f} | {m['levels']:.0f} ({m['coarse_rows']:.0f}) | "
              f"{m['ssor_it']:.0f} | {m['ml_it']:.0f} | {m['ml_it_rule1']:.0f} | {1e3 * m['ssor_t']:.2f} | "
              f"{1e3 * m['setup_t']:.2f} | {1e3 * m['solve_t']:.2f} | {1e3 * ml_t:.2f} | {m['ratio']:.2f} | "
              f"{m['ratio_min']:.2f} | "
              f"{1e9 * m['ssor_t'] / rows:.0f} | {1e9 * ml_t / rows:.0f} | {m['res_ssor']:.1e} | "
              f"{m['res_ml']:.1e} |", flush=True)
    x = crossover(ns, ratios)
    print("crossover (min/min ratio = 1 for good, log-log between points): "
          + (f"N ~ {x:.0f}" if x is not None else "not within the measured N"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
