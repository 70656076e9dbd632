"""SSOR CG on the droplet's own Poisson systems with the rows in other orders.

    python -m mps.tools.cg_row_order [--l0 0.2] [--systems 6] [--repeats 5] [--warmup 2000]
        [--gap 37]

The step numbers its Poisson rows in the neighbour list's cell order (cells of
(re + skin) l0, by column down the slope, then up the column; within a cell by
particle index, which follows no direction). SSOR's sweeps follow the rows, so
their order is part of the preconditioner. This tool takes the systems the
step solves (mps.tools.preconditioner_scaling.droplet_systems: matrix, source
and warm start, `gap` steps apart after `warmup` steps), renumbers the rows
symmetrically (P A P^T, P b, P x0; the same matrix, so the same answer to the
CG tolerance) and solves each with mps.pressure.pcg (the run's omega, tol and
max_iter), from the step's warm start. Printed: CG iterations (median over the
systems) and the time of a solve (the fastest of `repeats`, median over the
systems, as a ratio to the list order's), and the true relative residual.
Orders: the list's; within each cell by x (the list's cells kept); by x alone
(downhill first, the rows' lexicographic order along the slope); the list's
layout of cells with cells of l0 instead of (re + skin) l0 (columns down the
slope, each from the wall up); reverse Cuthill-McKee (scipy). This is a
measurement for a future change of the step's order, which would change every
run's bits (README "Speed").
"""

import argparse
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..errors import ParameterError
from ..pressure import pcg
from ._arguments import add_system_arguments, check_system_arguments
from .preconditioner_scaling import droplet_systems, full_matrix, stable_params, true_residual

__all__ = ["ORDERS", "full_matrix", "measure", "permuted", "row_order"]

ORDERS = ("list", "cells, within by x", "by x", "cells of l0, by column", "RCM")


def row_order(name, s, a=None):
    """The new row order (old row of each new row) of system s (droplet_systems with
    keep_positions: x_m, the rows' positions down the slope, and cell_key, their list cells);
    a: its full_matrix, if already made."""
    n = len(s["d"])
    x = s["x_m"]
    if name == "list":
        return np.arange(n)
    if name == "by x":
        return np.argsort(-x, kind="stable")
    if name == "cells, within by x":
        # the list's order is by cell first: keep its cells, sort within each by x
        return np.lexsort((-x, s["cell_key"]))
    if name == "cells of l0, by column":
        # the list's key layout (columns down the slope, up each column) with cells of l0
        cx = np.floor(x / s["l0_m"])
        cy = np.floor(s["y_m"] / s["l0_m"])
        return np.lexsort((cy, -cx))
    if name == "RCM":
        a = full_matrix(s) if a is None else a
        return reverse_cuthill_mckee(a, symmetric_mode=True).astype(np.int64)
    raise ValueError(f"unknown order {name!r}; one of {ORDERS}")


def permuted(s, order, a=None):
    """(us, uc, uv, d, b, x0) of P A P^T, P b, P x0: rows renumbered so that new row m is
    old row order[m]; the upper triangle in CSR with sorted columns, as assemble writes it.
    a: the system's full_matrix, if already made."""
    a = (full_matrix(s) if a is None else a)[order][:, order]
    u = sp.triu(a, 1).tocsr()
    u.sort_indices()
    return (u.indptr.astype(np.int64), u.indices.astype(np.int64), u.data.copy(),
            a.diagonal().copy(), s["b"][order].copy(), s["x0"][order].copy())


def measure(l0_mm=0.2, systems=6, repeats=5, warmup=2000, gap=37):
    """(particles, systems, {order: {"it", "t", "res": one value per system}})."""
    n, sys_list = droplet_systems(l0_mm, systems=systems, warmup=warmup, gap=gap,
                                  keep_positions=True)
    rec = {name: {"it": [], "t": [], "res": []} for name in ORDERS}
    for s in sys_list:
        cfg = s["cfg"]
        a = full_matrix(s)
        for name in ORDERS:
            o = row_order(name, s, a)
            us, uc, uv, d, b, x0 = permuted(s, o, a)
            m = len(d)
            cg = np.zeros((8, m))
            best = np.inf
            for rep in range(repeats + 1):  # the first round compiles / warms the caches
                x = x0.copy()
                t0 = time.perf_counter()
                its = pcg(m, us, uc, uv, d, b, x, cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter, cg)
                dt = time.perf_counter() - t0
                if rep:
                    best = min(best, dt)
            back = np.empty(m)
            back[o] = x  # the answer by old row
            rec[name]["it"].append(its)
            rec[name]["t"].append(best)
            rec[name]["res"].append(true_residual(s, back, a))
    return n, len(sys_list), rec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    add_system_arguments(ap, l0=0.2, systems=6, repeats=5, warmup=2000, gap=37,
                         repeats_help="solves of each system in each order; the fastest counts")
    a = ap.parse_args(argv)
    check_system_arguments(ap, a)
    try:
        stable_params(a.l0)  # a clear error for an l0 with no stable time step
        n, k, rec = measure(a.l0, a.systems, a.repeats, a.warmup, a.gap)
    except ParameterError as e:
        ap.error(str(e))
    base_t = np.array(rec["list"]["t"])
    print(f"droplet l0 = {a.l0:g} mm, {n} particles; {k} systems, pcg from the step's warm start")
    print("| row order | CG it. (median; per system) | solve time / list order's (median) "
          "| true rel. residual (max) |")
    print("| --- | --- | --- | --- |")
    for name in ORDERS:
        r = rec[name]
        ratio = float(np.median(np.array(r["t"]) / base_t))
        print(f"| {name} | {np.median(r['it']):.1f}; {', '.join(str(i) for i in r['it'])} "
              f"| {ratio:.2f} | {max(r['res']):.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
