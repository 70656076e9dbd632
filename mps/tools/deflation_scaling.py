"""SSOR CG against the deflated SSOR CG (DEF1, mps/deflation.py) on real droplet PPE systems.

    python -m mps.tools.deflation_scaling [--l0 0.2 0.1 0.07 0.0425] [--agg-rows 8 12 16 24 36]
        [--systems 3] [--repeats 5] [--warmup 50] [--gap 10]

The systems are those of mps.tools.preconditioner_scaling.droplet_systems (the assembled matrix,
source and warm start of a droplet's step). Each is solved `repeats` times by mps.pressure.pcg
(SSOR, the run's omega, tol and max_iter) and, for each agg_rows, by deflation_setup +
pcg_deflated_solve (chunks of agg_rows consecutive rows as aggregates), back to back,
alternating, both from the warm start; the deflated time includes its setup. Times are medians;
"min/min" is the ratio of the fastest deflated solve (setup included) to the fastest SSOR solve
of the same system (median over the systems), robust to preemption. The true relative residual
||b - Ax|| / ||b|| of both answers is computed afterwards with scipy.
"""

import argparse
import time

import numpy as np

from .. import params as P
from ..deflation import deflation_setup, make_deflation_work, pcg_deflated_solve
from ._arguments import SYSTEM_COUNTS, add_system_arguments, check_counts, check_l0
from .preconditioner_scaling import alternate, droplet_systems, true_residual


def compare(sys_list, agg_rows, repeats=5):
    """Per-N measurements over the systems for chunks of agg_rows rows: dict of medians (times
    in s), and "ratio_min", the median over the systems of the fastest deflated / fastest SSOR."""
    rec = {k: [] for k in ("ssor_it", "def_it", "ssor_t", "setup_t", "solve_t", "def_t", "ratio",
                           "res_ssor", "res_def", "m")}
    mins = []
    for s in sys_list:
        n = len(s["d"])
        cfg = s["cfg"]
        wk = make_deflation_work(n, len(s["uv"]), agg_rows)
        args = (n, s["us"], s["uc"], s["uv"], s["d"])

        def deflated(y, args=args, b=s["b"], cfg=cfg, wk=wk):
            t0 = time.perf_counter()
            m = deflation_setup(*args, agg_rows, wk)
            t1 = time.perf_counter()
            it = pcg_deflated_solve(*args, b, y, cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter, m, wk)
            return it, t1 - t0, time.perf_counter() - t1, m

        rounds, x, y, m = alternate(s, deflated, repeats)
        for r in rounds:
            t_def = r["setup_t"] + r["solve_t"]
            rec["ssor_it"].append(r["ssor_it"])
            rec["def_it"].append(r["it"])
            rec["ssor_t"].append(r["ssor_t"])
            rec["setup_t"].append(r["setup_t"])
            rec["solve_t"].append(r["solve_t"])
            rec["def_t"].append(t_def)
            rec["ratio"].append(t_def / r["ssor_t"])
        mins.append(min(r["setup_t"] + r["solve_t"] for r in rounds) / min(r["ssor_t"] for r in rounds))
        # after the timing: numpy / scipy work next to a timed run perturbs it
        rec["res_ssor"].append(true_residual(s, x))
        rec["res_def"].append(true_residual(s, y))
        rec["m"].append(m)
    out = {k: float(np.median(v)) for k, v in rec.items()}
    out["def_it_max"] = max(rec["def_it"])
    out["res_def_max"] = max(rec["res_def"])
    out["ratio_min"] = float(np.median(mins))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_system_arguments(ap, l0=(0.2, 0.1, 0.07, 0.0425), systems=3, repeats=5, warmup=50, gap=10,
                         repeats_help="alternated SSOR / deflated solves per system and agg_rows")
    ap.add_argument("--agg-rows", type=int, nargs="+", default=[8, 12, 16, 24, 36],
                    help="rows per aggregate (chunks of consecutive rows) to measure (>= 1)")
    a = ap.parse_args(argv)
    check_counts(ap, a, SYSTEM_COUNTS)
    if not all(v >= 1 for v in a.agg_rows):
        ap.error(f"--agg-rows must be >= 1, got {a.agg_rows}")
    check_l0(ap, a)
    head = ("N", "rows", "agg rows", "m", "SSOR it", "DEF it", "SSOR ms", "setup ms", "solve ms", "DEF ms",
            "DEF/SSOR", "min/min", "res SSOR", "res DEF (max)")
    print(f"deflated SSOR-PCG (DEF1, chunks of consecutive rows); {a.systems} systems x {a.repeats} "
          "alternating pairs per N and agg_rows; medians")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for l0 in a.l0:
        try:
            n, systems = droplet_systems(l0, a.systems, a.warmup, a.gap)
        except P.ParameterError as e:
            ap.error(str(e))
        rows = float(np.median([len(s["d"]) for s in systems]))
        for ar in a.agg_rows:
            r = compare(systems, ar, a.repeats)
            print(f"| {n} | {rows:.0f} | {ar} | {r['m']:.0f} | {r['ssor_it']:.0f} | {r['def_it']:.0f} "
                  f"(<= {r['def_it_max']}) | {1e3 * r['ssor_t']:.3f} | {1e3 * r['setup_t']:.3f} | "
                  f"{1e3 * r['solve_t']:.3f} | {1e3 * r['def_t']:.3f} | {r['ratio']:.2f} | "
                  f"{r['ratio_min']:.2f} | {r['res_ssor']:.1e} | {r['res_def_max']:.1e} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
