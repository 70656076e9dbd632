"""Aggregation multigrid preconditioner for the pressure Poisson equation (issue 13 item 3).

The PPE matrix of a step (mps/pressure.py: A = D + U + U^T, its diagonal
a_diag and strict upper triangle in CSR u_start, u_col, u_val, one row per
non-surface particle) is solved by CG with the SSOR preconditioner; its
iterations grow with the size of the connected body (13.9 / 24.5 / 33.1 / 44
at 452 / 1,810 / 3,693 / 10^4 particles). This module is a preconditioner
whose iterations barely grow with N, for large bodies.

Measured (python -m mps.tools.preconditioner_scaling --l0 0.2 0.1 0.07 0.0425
0.03 0.02: droplet PPE systems, 3 systems x 3 alternating pairs, one core of
the shared 2-core host; commit of this text):

    particles              452    1,810  3,693  10,018  20,106  45,239
    SSOR CG iterations     13     22     29     46      55      91
    multilevel iterations  7      10     11     13      12      16
    (setup + solve) / SSOR 1.9    1.5    1.3    0.97    0.85    0.57
    multilevel ns per row  2,143  2,937  3,132  3,299   3,149   4,065
    SSOR ns per row        1,127  1,978  2,300  3,564   3,859   7,039

It pays from about 9,000 particles (9,300 and 8,900 in two runs, log-log
between the measured points; the host's scatter moves it by a few thousand);
setup is about 10 % of its time.

Design
------
* Unsmoothed (piecewise-constant) aggregation, built from the matrix alone
  and from its upper storage alone (no transpose): rows are taken in order
  (the neighbour list's cell order, so spatially coherent); every row before
  the first free row i is already aggregated, hence i's free neighbours are
  all in its upper row, and i seeds an aggregate with its agg_size - 1 most
  strongly coupled (largest -a_ij) free neighbours. A seed left with no free
  neighbour joins the aggregate of its most strongly coupled upper neighbour.
  agg_size = 4 (about a 2 x 2 patch of particles): the stencil of re = 3.1 l0
  is wide (27 neighbours), so aggregating a row with all its neighbours, as
  classical aggregation does, would coarsen ~25-fold and ruin the
  convergence of an unsmoothed hierarchy. Ties go to the first entry in
  storage order, nothing is random: the hierarchy, hence the solution, is
  deterministic (bit for bit, tests/test_multilevel.py).
* Galerkin coarse matrix Ac = P^T A P (sums of the fine entries between two
  aggregates), again from the upper storage alone: each aggregate's members'
  upper entries, summed per coarse column, then bucketed by the smaller
  coarse index. Stored in the same upper-CSR + diagonal form, so one set of
  kernels serves every level. Piecewise-constant P keeps Ac an M-matrix
  (negative off-diagonal, non-negative row sums), SPD like A. Aggregates
  follow couplings, so they never join two bodies; an isolated body ends as
  one coarse row.
* Recursion until a level has at most max_coarse = 80 rows (about 4-fold
  per level: 5 levels at 10^4 rows; it also stops when a level shrinks by
  less than 1/5); the coarsest level (<= DENSE_MAX rows) is solved by a
  dense Cholesky factor, a larger one (a matrix that will not coarsen, e.g.
  hundreds of separate small bodies) by two symmetric Gauss-Seidel sweeps.
* Smoother: one backward Gauss-Seidel sweep before the coarse correction
  and its adjoint, one forward sweep, after: every cycle is a symmetric
  positive definite M^-1, a valid CG preconditioner. Each is ONE pass over
  the upper entries: the backward sweep from zero reads the final x_j
  (j > k) of its row and scatters the row's share of the residual
  b - A x = -L x as soon as x_k is known; the forward sweep reads the old
  x_j (j > k) and a scattered sum of the new x_j (j < k). A visit of a level
  costs 2 passes (3 with the W-cycle's second correction and its residual).
* Cycle: cycle[l] coarse corrections at level l. The default CYCLE is a
  V-cycle step at the finest level over W-cycles below (1, 2, 2, ...): with
  unsmoothed aggregation the V-cycle's convergence decays with the number of
  levels (17 iterations at 10^4 rows), the W-cycle's does not (9-10), but a
  full W-cycle pays a second fine-level correction and residual per cycle.
  V on top / W below takes 11-13 iterations and measured 5-10 % faster than
  the W-cycle at 3.5 x 10^3 - 2 x 10^4 rows (minima of 9 alternating rounds).
* Hot loops index with np.uint64 as mps.pressure.pcg does. (A gather with two
  partial sums, in a while loop or an inlined helper, measured 2-3x slower
  here than the plain for loop.)

Solvers and their stopping rules
--------------------------------
pcg_multilevel_split (the one to use): pcg's semantics exactly. PCG with
M = the cycle, stopped when ||r||_{M^-1} = sqrt(r^T M^-1 r) <= tol ||b||_{M^-1}.
pcg's test ||rhat||_Dt <= tol ||bhat||_Dt is this very test with M = M_SSOR
(rhat^T Dt rhat = r^T (Dt+U)^-1 Dt (Dt+L)^-1 r = r^T M_SSOR^-1 r); here M ~ A,
so it is a relative energy-norm error test. It runs in Eisenstat's form like
pcg (see its docstring): 3 passes over the fine level's upper entries per
iteration, plus the coarse cycle; ||b||_{M^-1} costs one coarse cycle per solve.
On the droplet systems with tol = 1e-6 it leaves true relative residuals
||b - Ax|| / ||b|| of 3-9e-7, as pcg does (both printed by the scaling tool).
pcg_multilevel: the plain PCG form (any cycle, reference implementation):
rule = 0 the same test (one extra full cycle for ||b||_{M^-1}); rule = 1 the
true relative residual ||b - A x||_2 <= tol ||b||_2 (the recursively updated
r). Rule 1 takes the same iteration counts on the droplet systems.
All return the iteration count, -1 when not converged in max_iter, -2 on a
non-finite residual, as pcg does.

In the step
-----------
pressure.solve_pressure uses it for a system of cfg.multilevel_min_rows
(Numerics.multilevel_min_rows; 0: never, the default since the deflation of
mps/deflation.py measured faster at every size; ML_MIN_ROWS, its crossover
against SSOR alone, was the default before) rows or more:
ml_setup, then pcg_multilevel_split from the warm start; not converged in
cg_max_iter (counted) or broken down, pcg (SSOR) solves again from the warm
start; below the threshold pcg alone, bit for bit as before. The work tuple
is timestep.Lists.ml: make_ml_work(0, 0) until a system first reaches the
threshold, then timestep._ensure_ml makes it for the capacity's rows and the
neighbour list's length (which bounds nnz), and again when the list has
outgrown it (ml_fits). The threaded step (pressure_par) keeps its block SSOR.

The switch is on the largest connected body's rows (pressure.largest_body_rows,
from the union-find roots classify_assemble already has; counted only when the
whole system reaches the threshold): SSOR's iterations follow the largest body,
not the sum of many small ones, so a flow of many droplets stays on SSOR.
ML_MIN_ROWS is the crossover measured by
python -m mps.tools.preconditioner_scaling (below).

The whole serial step, multigrid against SSOR (python -m mps.tools.multilevel_step:
droplets, blocks of steps alternated back to back, medians of 4-8 pairs on the
shared, loaded 2-core host; ratios of pairs):

    particles (rows)          999 (910)   10,018 (9,700)   20,106 (19,650)
    SSOR CG iterations        15.9        45.6             55.7-57.3
    multilevel iterations     7.8         12.9             12.0-12.1
    step time ml / SSOR       1.62-1.71   0.94-0.97        0.79-0.83
    (pair spread)             1.48-2.08   0.77-1.48        0.69-0.99

so the switch pays from about 10^4 rows; the default threshold keeps the
10^4-particle droplet (9,700 rows) on SSOR, the difference being in the noise there.

Work arrays of make_ml_work(n_cap, nnz_cap), a tuple ml in this order:

    lev     int64 (MAX_LEVELS, 4)           per level: rows, row offset, start offset, counter
    c_start int64 (2 n_cap + 64 + MAX_LEVELS) coarse levels' CSR starts (absolute into c_col)
    c_col   int64 (nnz_cap + 64)            coarse levels' upper columns (level-local)
    c_val   float (nnz_cap + 64)
    c_diag  float (2 n_cap + 64)            coarse diagonals (at each level's row offset)
    agg     int64 (2 n_cap + 64)            aggregate of each row of every level but the last
    chol    float (DENSE_MAX^2)             the coarsest level's Cholesky factor
    vec     float (3, 2 n_cap + 64)         x, b, r of every level (level 0 included)
    iscr    int64 (6 n_cap + 2 nnz_cap + 8) setup scratch
    fscr    float (2 nnz_cap + 8)           setup scratch
    cgw     float (8, n_cap)                the outer CG's vectors

That is about 3 nnz + 10 n ints and 3 nnz + 12 n floats (+ DENSE_MAX^2):
8 MB at 10^4 rows, a few times the matrix. The coarse levels hold about
0.16 nnz entries in all (measured), so nnz_cap-long c_col / c_val never
overflow in practice; ml_setup returns -1 if they would (the caller then
solves with pcg and regrows them). The matrix changes every step, so
ml_setup runs every solve; its cost is part of the measured total. The
threaded step (pressure_par) would keep its block SSOR below the switch;
the multigrid here is serial.
"""

import numpy as np
from numba import njit

from .buckets import counting_sort

MAX_LEVELS = 16
DENSE_MAX = 256      # largest coarsest level solved by a dense Cholesky factor
AGG_SIZE = 4         # rows per aggregate, every level (2D; 8 would be the 3D analogue)
MAX_COARSE = 80      # stop coarsening at this many rows
# coarse corrections per level: a V-cycle step at the finest level, W-cycles below
CYCLE = np.array([1] + [2] * (MAX_LEVELS - 1), np.int64)
ML_MIN_ROWS = 10000  # size switch (rows of the largest body): just above the measured crossover


@njit(cache=True)
def make_ml_work(n_cap, nnz_cap):
    """The work tuple ml of ml_setup / ml_apply / pcg_multilevel: (lev, c_start, c_col, c_val,
    c_diag, agg, chol, vec, iscr, fscr, cgw), sized for n_cap rows and nnz_cap upper entries
    (compiled: the step allocates it, timestep._ensure_ml)."""
    n = max(n_cap, 0)
    m = max(nnz_cap, 0)
    rows = 2 * n + 64
    return (np.zeros((MAX_LEVELS, 4), np.int64), np.zeros(rows + MAX_LEVELS, np.int64),
            np.zeros(m + 64, np.int64), np.zeros(m + 64), np.zeros(rows), np.zeros(rows, np.int64),
            np.zeros(DENSE_MAX * DENSE_MAX), np.zeros((3, rows)), np.zeros(6 * n + 2 * m + 8, np.int64),
            np.zeros(2 * m + 8), np.zeros((8, max(n, 1))))


@njit(cache=True)
def ml_fits(ml, n_rows, nnz):
    """ml (make_ml_work(n_cap, nnz_cap)) is large enough for n_rows rows and nnz upper entries."""
    return ml[10].shape[1] >= max(n_rows, 1) and ml[2].shape[0] - 64 >= nnz and \
        ml[8].shape[0] >= 6 * n_rows + 2 * nnz + 8


# ---------------------------------------------------------------- setup


@njit(cache=True)
def _aggregate(n, us, uc, uv, size_cap, agg):
    """Greedy aggregates of at most size_cap rows from the upper storage alone; returns their count.

    Rows are taken in order; every row before a free row i is already in an
    aggregate, so i's free neighbours are all in its upper row: i seeds an
    aggregate with its size_cap - 1 most strongly coupled (largest -a_ij)
    free neighbours. A seed with no free neighbour joins the aggregate of
    its most strongly coupled upper neighbour (if it has one). Ties go to the
    first in storage order: deterministic. agg[i] receives i's aggregate.
    """
    for i in range(n):
        agg[i] = -1
    nc = 0
    for i in range(n):
        if agg[i] >= 0:
            continue
        agg[i] = nc
        n_m = 1
        while n_m < size_cap:
            best = -1
            best_s = 0.0
            for a in range(us[i], us[i + 1]):
                j = uc[a]
                if agg[j] < 0 and -uv[a] > best_s:
                    best_s = -uv[a]
                    best = j
            if best < 0:
                break
            agg[best] = nc
            n_m += 1
        if n_m == 1:
            best = -1
            best_s = 0.0
            for a in range(us[i], us[i + 1]):
                if -uv[a] > best_s:
                    best_s = -uv[a]
                    best = uc[a]
            if best >= 0:
                agg[i] = agg[best]
                continue
        nc += 1
    return nc


@njit(cache=True)
def _galerkin(n, us, uc, uv, d, agg, nc, iw, fw, cs, cc, cv, cd, nnz0, cap):
    """Ac = P^T A P for piecewise-constant P, from the upper storage alone.

    Upper CSR (cs, cc, cv; absolute indices from nnz0) and diagonal cd.
    The fine upper entries of each aggregate's members, summed per coarse
    column (a marker array), give a list T of (row, column) pairs in either
    orientation; T is then bucketed by the smaller index and summed again.
    iw (int, >= 5 nc + n + 3 + 2 nnz) and fw (float, >= 2 nnz) are scratch.
    Returns the end of the entries, or -1 past cap.
    """
    nnz = us[n] - us[0]
    mstart = iw[0:nc + 1]
    mlist = iw[nc + 1:nc + 1 + n]
    o = nc + 1 + n
    mark = iw[o:o + nc]
    slot = iw[o + nc:o + 2 * nc]
    tstart = iw[o + 2 * nc:o + 3 * nc + 1]
    bstart = iw[o + 3 * nc + 1:o + 4 * nc + 2]
    o2 = o + 4 * nc + 2
    tcol = iw[o2:o2 + nnz]
    bcol = iw[o2 + nnz:o2 + 2 * nnz]
    tval = fw[0:nnz]
    bval = fw[nnz:2 * nnz]
    counting_sort(agg, n, nc, mstart, slot, mlist)  # members of each aggregate
    for c in range(nc):
        mark[c] = -1
        bstart[c] = 0
    bstart[nc] = 0
    # T: per aggregate, its members' upper entries summed by coarse column
    m = 0
    for c in range(nc):
        tstart[c] = m
        dc = 0.0
        for t in range(mstart[c], mstart[c + 1]):
            i = mlist[t]
            dc += d[i]
            for a in range(us[i], us[i + 1]):
                cj = agg[uc[a]]
                v = uv[a]
                if cj == c:
                    dc += 2.0 * v
                elif mark[cj] != c:
                    mark[cj] = c
                    slot[cj] = m
                    tcol[m] = cj
                    tval[m] = v
                    m += 1
                    bstart[min(c, cj) + 1] += 1
                else:
                    tval[slot[cj]] += v
        cd[c] = dc
    tstart[nc] = m
    # bucket T by the smaller index (the coarse upper row)
    for c in range(nc):
        bstart[c + 1] += bstart[c]
    for c in range(nc):
        slot[c] = bstart[c]
    for c in range(nc):
        for t in range(tstart[c], tstart[c + 1]):
            cj = tcol[t]
            r = min(c, cj)
            bcol[slot[r]] = max(c, cj)
            bval[slot[r]] = tval[t]
            slot[r] += 1
    # sum duplicates row by row into the coarse upper CSR
    for c in range(nc):
        mark[c] = -1
    e = nnz0
    for r in range(nc):
        cs[r] = e
        for t in range(bstart[r], bstart[r + 1]):
            cj = bcol[t]
            if mark[cj] != r:
                if e >= cap:
                    return -1
                mark[cj] = r
                slot[cj] = e
                cc[e] = cj
                cv[e] = bval[t]
                e += 1
            else:
                cv[slot[cj]] += bval[t]
    cs[nc] = e
    return e


@njit(cache=True)
def _cholesky(n, us, uc, uv, d, chol):
    """Dense lower Cholesky factor of the level's matrix into chol (n x n, row major)."""
    for k in range(n * n):
        chol[k] = 0.0
    for k in range(n):
        chol[k * n + k] = d[k]
        for a in range(us[k], us[k + 1]):
            j = uc[a]
            chol[j * n + k] = uv[a]    # lower triangle: row j > k, column k
    for j in range(n):
        s = chol[j * n + j]
        for k in range(j):
            s -= chol[j * n + k] * chol[j * n + k]
        ljj = np.sqrt(s)
        chol[j * n + j] = ljj
        for i in range(j + 1, n):
            s = chol[i * n + j]
            for k in range(j):
                s -= chol[i * n + k] * chol[j * n + k]
            chol[i * n + j] = s / ljj


@njit(cache=True)
def ml_setup(n_rows, u_start, u_col, u_val, a_diag, agg_size, agg_coarse, max_coarse, ml):
    """Build the aggregation hierarchy of A = D + U + U^T. Returns the number of levels (>= 1),
    or -1 when c_col / c_val are too short.

    Level 0 is the given matrix (not copied); levels >= 1 go into c_* (and
    -1 is returned when they are too short) with
    lev[l] = (rows, row offset into c_diag / agg / vec, offset into c_start, 0).
    The coarsest level's Cholesky factor goes into chol when it has at most
    DENSE_MAX rows.
    """
    lev, c_start, c_col, c_val, c_diag, agg, chol, vec, iscr, fscr, cgw = ml
    cap = c_col.shape[0]
    lev[0, 0] = n_rows
    lev[0, 1] = 0
    lev[0, 2] = 0
    n_lev = 1
    ro = n_rows          # row offset of the next level
    so = 0               # offset of the next level's starts in c_start
    m = 0                # coarse entries used
    n = n_rows
    while n > max_coarse and n_lev < MAX_LEVELS:
        l = n_lev - 1
        if l == 0:
            us = u_start
            uc = u_col
            uv = u_val
            d = a_diag
        else:
            us = c_start[lev[l, 2]:lev[l, 2] + n + 1]
            uc = c_col
            uv = c_val
            d = c_diag[lev[l, 1]:lev[l, 1] + n]
        ag = agg[lev[l, 1]:lev[l, 1] + n]
        nc = _aggregate(n, us, uc, uv, agg_size if l == 0 else agg_coarse, ag)
        if nc >= n or nc < 1:
            break
        if ro + nc > c_diag.shape[0] or so + nc + 1 > c_start.shape[0]:
            return -1
        lev[n_lev, 0] = nc
        lev[n_lev, 1] = ro
        lev[n_lev, 2] = so
        m = _galerkin(n, us, uc, uv, d, ag, nc, iscr, fscr, c_start[so:so + nc + 1], c_col, c_val,
                      c_diag[ro:ro + nc], m, cap)
        if m < 0:
            return -1
        ro += nc
        so += nc + 1
        n_lev += 1
        n = nc
        if 5 * nc > 4 * lev[n_lev - 2, 0]:   # coarsening stalls: stop here
            break
    if n <= DENSE_MAX:
        n, us, uc, uv, d = _level(n_lev - 1, u_start, u_col, u_val, a_diag, lev, c_start, c_col, c_val,
                                  c_diag)
        _cholesky(n, us, uc, uv, d, chol)
    return n_lev



# ---------------------------------------------------------------- cycle


# Hot loops index with np.uint64 (no negative-index wraparound test per access), as
# mps.pressure.pcg does. (A gather with two partial sums in a while loop, as in pcg's
# main loop, measured 3x slower here than the plain for loop.)


@njit(cache=True)
def _pre_restrict(n, us, uc, uv, d, b, x, r, ag, bc, nc):
    """Pre-smoothing and restriction in one pass over the upper entries.

    x = (D + U)^-1 b, a backward Gauss-Seidel sweep from x = 0 (row k reads
    the final x_j, j > k); its residual b - A x = -L x is scattered from
    each row as soon as x_k is known. Then bc = P^T r.
    """
    for k in range(n):
        r[k] = 0.0
    for k in range(n - 1, -1, -1):
        s = b[k]
        for a in range(us[k], us[k + 1]):
            s -= uv[a] * x[np.uint64(uc[a])]
        xk = s / d[k]
        x[k] = xk
        for a in range(us[k], us[k + 1]):
            r[np.uint64(uc[a])] -= uv[a] * xk
    for c in range(nc):
        bc[c] = 0.0
    for k in range(n):
        bc[np.uint64(ag[k])] += r[k]


@njit(cache=True)
def _resid_restrict(n, us, uc, uv, d, b, x, r, ag, bc, nc):
    """bc = P^T (b - A x); r is scratch."""
    _resid(n, us, uc, uv, d, b, x, r)
    for c in range(nc):
        bc[c] = 0.0
    for k in range(n):
        bc[np.uint64(ag[k])] += r[k]


@njit(cache=True)
def _prolong_post(n, us, uc, uv, d, b, x, t, ag, xc):
    """x += P xc, then one forward Gauss-Seidel sweep (the adjoint of the pre-smoother)
    in one pass: (D + L) x_new = b - U x, row k reading the old x_j (j > k) and
    the scattered sum t_k = sum_{j<k} a_kj x_new_j."""
    for k in range(n):
        x[k] += xc[np.uint64(ag[k])]
        t[k] = 0.0
    for k in range(n):
        s = b[k] - t[k]
        for a in range(us[k], us[k + 1]):
            s -= uv[a] * x[np.uint64(uc[a])]
        xk = s / d[k]
        x[k] = xk
        for a in range(us[k], us[k + 1]):
            t[np.uint64(uc[a])] += uv[a] * xk


@njit(cache=True)
def _resid(n, us, uc, uv, d, b, x, r):
    """r = b - A x, the symmetric product from the upper storage."""
    for k in range(n):
        r[k] = b[k] - d[k] * x[k]
    for k in range(n):
        s = 0.0
        xk = x[k]
        for a in range(us[k], us[k + 1]):
            j = np.uint64(uc[a])
            s += uv[a] * x[j]
            r[j] -= uv[a] * xk
        r[k] -= s


@njit(cache=True)
def _prolong(n, x, ag, xc):
    for k in range(n):
        x[k] += xc[np.uint64(ag[k])]


@njit(cache=True)
def _sym_gs(n, us, uc, uv, d, b, x, t, sweeps):
    """sweeps symmetric Gauss-Seidel sweeps (forward then backward) from x = 0."""
    for k in range(n):
        x[k] = 0.0
    for _ in range(sweeps):
        for k in range(n):
            s = b[k]
            for a in range(us[k], us[k + 1]):
                s -= uv[a] * x[np.uint64(uc[a])]
            t[k] = s
        for k in range(n):
            xk = t[k] / d[k]
            x[k] = xk
            for a in range(us[k], us[k + 1]):
                t[np.uint64(uc[a])] -= uv[a] * xk
        for k in range(n):
            t[k] = b[k]
        for k in range(n):
            xk = x[k]
            for a in range(us[k], us[k + 1]):
                t[np.uint64(uc[a])] -= uv[a] * xk
        for k in range(n - 1, -1, -1):
            s = t[k]
            for a in range(us[k], us[k + 1]):
                s -= uv[a] * x[np.uint64(uc[a])]
            x[k] = s / d[k]


@njit(cache=True)
def _chol_solve(n, chol, b, x):
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= chol[i * n + k] * x[k]
        x[i] = s / chol[i * n + i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= chol[k * n + i] * x[k]
        x[i] = s / chol[i * n + i]


@njit(cache=True)
def _level(l, u_start, u_col, u_val, a_diag, lev, c_start, c_col, c_val, c_diag):
    n = lev[l, 0]
    if l == 0:
        return n, u_start, u_col, u_val, a_diag
    so = lev[l, 2]
    ro = lev[l, 1]
    return n, c_start[so:so + n + 1], c_col, c_val, c_diag[ro:ro + n]


@njit(cache=True)
def _coarsest(l, u_start, u_col, u_val, a_diag, lev, c_start, c_col, c_val, c_diag, chol, vec):
    n, us, uc, uv, d = _level(l, u_start, u_col, u_val, a_diag, lev, c_start, c_col, c_val, c_diag)
    ro = lev[l, 1]
    x = vec[0, ro:ro + n]
    b = vec[1, ro:ro + n]
    t = vec[2, ro:ro + n]
    if n <= DENSE_MAX:
        _chol_solve(n, chol, b, x)
    else:
        _sym_gs(n, us, uc, uv, d, b, x, t, 2)


@njit(cache=True)
def ml_apply(n_lev, cycle, u_start, u_col, u_val, a_diag, ml):
    """One multigrid cycle from zero: vec[0, :n_rows] = M^-1 vec[1, :n_rows].

    cycle[l] coarse corrections at level l (all 1: V-cycle, all 2: W-cycle),
    backward Gauss-Seidel before, forward after: M^-1 is symmetric positive
    definite. lev[:, 3] counts the corrections. vec[1] of level 0 is kept.
    """
    _cycle_from(0, n_lev, cycle, u_start, u_col, u_val, a_diag, ml)


@njit(cache=True)
def _cycle_from(top, n_lev, cycle, u_start, u_col, u_val, a_diag, ml):
    """The cycle of ml_apply from level top (vec[0] = B vec[1] at level top's row offset)."""
    lev, c_start, c_col, c_val, c_diag, agg, chol, vec, iscr, fscr, cgw = ml
    last = n_lev - 1
    l = top
    while True:
        while l < last:   # down: pre-smooth from zero, restrict the residual
            n, us, uc, uv, d = _level(l, u_start, u_col, u_val, a_diag, lev, c_start, c_col, c_val,
                                      c_diag)
            ro = lev[l, 1]
            rc = lev[l + 1, 1]
            nc = lev[l + 1, 0]
            _pre_restrict(n, us, uc, uv, d, vec[1, ro:ro + n], vec[0, ro:ro + n], vec[2, ro:ro + n],
                          agg[ro:ro + n], vec[1, rc:rc + nc], nc)
            lev[l, 3] = 1
            l += 1
        _coarsest(l, u_start, u_col, u_val, a_diag, lev, c_start, c_col, c_val, c_diag, chol, vec)
        down = False
        while l > top:    # up: prolong, then another coarse correction or post-smooth
            l -= 1
            n, us, uc, uv, d = _level(l, u_start, u_col, u_val, a_diag, lev, c_start, c_col, c_val,
                                      c_diag)
            ro = lev[l, 1]
            rc = lev[l + 1, 1]
            nc = lev[l + 1, 0]
            x = vec[0, ro:ro + n]
            b = vec[1, ro:ro + n]
            r = vec[2, ro:ro + n]
            ag = agg[ro:ro + n]
            if lev[l, 3] < cycle[l]:
                _prolong(n, x, ag, vec[0, rc:rc + nc])
                _resid_restrict(n, us, uc, uv, d, b, x, r, ag, vec[1, rc:rc + nc], nc)
                lev[l, 3] += 1
                l += 1
                down = True
                break
            _prolong_post(n, us, uc, uv, d, b, x, r, ag, vec[0, rc:rc + nc])
        if not down:
            return


@njit(cache=True)
def pcg_multilevel(n_rows, u_start, u_col, u_val, a_diag, b, x, tol, max_iter, rule, cycle, n_lev, ml):
    """CG on A = D + U + U^T preconditioned by the multigrid cycle of ml_setup (n_lev levels).

    x holds the start and receives the answer. rule 0: stop when
    r^T M^-1 r <= tol^2 b^T M^-1 b (pcg's semantics with M the cycle; one
    extra cycle for b); rule 1: when r^T r <= tol^2 b^T b. cgw is a work
    array (4, >= n_rows) (rows 0, 2, 3: r, p, q). Returns the iteration
    count, -1 when not converged in max_iter, -2 on a non-finite residual.
    """
    vec = ml[7]
    cgw = ml[10]
    r = cgw[0]
    p = cgw[2]
    q = cgw[3]
    _resid(n_rows, u_start, u_col, u_val, a_diag, b, x, r)
    if rule == 0:
        for k in range(n_rows):
            vec[1, k] = b[k]
        ml_apply(n_lev, cycle, u_start, u_col, u_val, a_diag, ml)
        bnorm2 = 0.0
        for k in range(n_rows):
            bnorm2 += b[k] * vec[0, k]
    else:
        bnorm2 = 0.0
        for k in range(n_rows):
            bnorm2 += b[k] * b[k]
    lim2 = tol * tol * bnorm2
    for k in range(n_rows):
        vec[1, k] = r[k]
    ml_apply(n_lev, cycle, u_start, u_col, u_val, a_diag, ml)
    rz = 0.0
    rr = 0.0
    for k in range(n_rows):
        zk = vec[0, k]
        p[k] = zk
        rz += r[k] * zk
        rr += r[k] * r[k]
    crit = rz if rule == 0 else rr
    if not (crit > lim2 and bnorm2 > 0.0):
        return 0
    for it in range(1, max_iter + 1):
        # q = A p
        for k in range(n_rows):
            q[k] = a_diag[k] * p[k]
        for k in range(n_rows):
            s = 0.0
            pk = p[k]
            for a in range(u_start[k], u_start[k + 1]):
                j = u_col[a]
                s += u_val[a] * p[j]
                q[j] += u_val[a] * pk
            q[k] += s
        pq = 0.0
        for k in range(n_rows):
            pq += p[k] * q[k]
        alpha = rz / pq
        rr = 0.0
        for k in range(n_rows):
            x[k] += alpha * p[k]
            rk = r[k] - alpha * q[k]
            r[k] = rk
            vec[1, k] = rk
            rr += rk * rk
        if rule == 1 and rr <= lim2:
            return it
        ml_apply(n_lev, cycle, u_start, u_col, u_val, a_diag, ml)
        rz_new = 0.0
        for k in range(n_rows):
            rz_new += r[k] * vec[0, k]
        if not np.isfinite(rz_new):
            return -2
        if rule == 0 and rz_new <= lim2:
            return it
        beta = rz_new / rz
        rz = rz_new
        for k in range(n_rows):
            p[k] = vec[0, k] + beta * p[k]
    return -1


# ---------------------------------------------------------------- Eisenstat form


@njit(cache=True)
def _fwd_fused(n, us, uc, uv, d, rh, e, p, t, q, beta, first):
    for k in range(n):
        q[k] = 0.0
    for k in range(n):
        ue = 0.0
        for a in range(us[k], us[k + 1]):
            ue += uv[a] * e[np.uint64(uc[a])]
        zk = d[k] * rh[k] + ue
        pk = zk if first else zk + beta * p[k]
        p[k] = pk
        tk = (pk - q[k]) / d[k]
        t[k] = tk
        for a in range(us[k], us[k + 1]):
            q[np.uint64(uc[a])] += uv[a] * tk


@njit(cache=True)
def _bwd_q(n, us, uc, uv, d, p, t, w, q):
    """w = (D + U)^-1 (p - D t), q = Ahat p = w + t: one backward pass; returns p . q."""
    pq = 0.0
    for k in range(n - 1, -1, -1):
        s = p[k] - d[k] * t[k]
        for a in range(us[k], us[k + 1]):
            s -= uv[a] * w[np.uint64(uc[a])]
        wk = s / d[k]
        w[k] = wk
        qk = wk + t[k]
        q[k] = qk
        pq += p[k] * qk
    return pq


@njit(cache=True)
def _update_lr(n, us, uc, uv, d, xh, p, rh, q, alpha, lr, ag, bc, nc):
    """xhat += alpha p, rhat -= alpha q, lr = L rhat, bc = P^T lr (each lr_k is final when row k
    is reached), in one forward pass; returns sum d rhat^2. (p = q = 0, alpha = 0: L of rhat.)"""
    for k in range(n):
        lr[k] = 0.0
    for c in range(nc):
        bc[c] = 0.0
    dsum = 0.0
    for k in range(n):
        xh[k] += alpha * p[k]
        rk = rh[k] - alpha * q[k]
        rh[k] = rk
        dsum += d[k] * rk * rk
        bc[np.uint64(ag[k])] += lr[k]
        for a in range(us[k], us[k + 1]):
            lr[np.uint64(uc[a])] += uv[a] * rk
    return dsum


@njit(cache=True)
def _prolong_dot(n, ec, ag, e, lr):
    """e = P ec; returns e . lr."""
    es = 0.0
    for k in range(n):
        ek = ec[np.uint64(ag[k])]
        e[k] = ek
        es += ek * lr[k]
    return es


@njit(cache=True)
def pcg_multilevel_split(n_rows, u_start, u_col, u_val, a_diag, b, x, tol, max_iter, cycle, n_lev, ml):
    """pcg_multilevel with rule 0 (pcg's stopping semantics) and cycle[0] = 1 (a V-cycle step at
    the finest level, as CYCLE), in Eisenstat's form: the same iterates (to rounding) with
    3 passes over the fine level's upper entries per iteration instead of 4.

    With S = (D + U)^-1 (the backward pre-smoother) and C = P Bc P^T (Bc the
    cycle of the levels below, cycle[1:]), the preconditioner of
    pcg_multilevel is M^-1 = S^T G S, G = D + U C L (L = U^T): the
    smoothers' cross terms cancel, S^-1 + S^-T - A = D and
    (I - S^T A) = -S^T U. CG runs on Ahat = S A S^T with G as its
    preconditioner (a multiplication), xhat = (D + L) x, rhat = S r, as
    mps.pressure.pcg does for SSOR:
      Ahat p = t + (D + U)^-1 (p - D t), t = (D + L)^-1 p: a forward pass, which
        also forms p = z + beta p with z = G rhat = D rhat + U e, and a backward one;
      G rhat: L rhat in a forward pass that also updates xhat, rhat and restricts
        L rhat (each entry is final when its row is reached), the coarse cycle,
        e = P ec; rhat . G rhat = sum d rhat^2 + e . L rhat needs no U e.
    Stops when rhat . G rhat = r^T M^-1 r <= tol^2 b^T M^-1 b, exactly pcg's
    test with M the multigrid preconditioner (b^T M^-1 b costs one coarse cycle
    and two passes per solve). ml's cgw is a work array (8, >= n_rows). A
    one-level hierarchy (n_rows <= MAX_COARSE: its Cholesky factor is exact)
    goes to pcg_multilevel. Returns the iteration count, -1 when not
    converged in max_iter, -2 on a non-finite residual.
    """
    if n_lev < 2:
        return pcg_multilevel(n_rows, u_start, u_col, u_val, a_diag, b, x, tol, max_iter, 0, cycle,
                              n_lev, ml)
    lev, c_start, c_col, c_val, c_diag, agg, chol, vec, iscr, fscr, cgw = ml
    us = u_start
    uc = u_col
    uv = u_val
    d = a_diag
    n = n_rows
    rh = cgw[0]
    xh = cgw[1]
    p = cgw[2]
    q = cgw[3]
    t = cgw[4]
    w = cgw[5]
    lr = cgw[6]
    e = cgw[7]
    rc = lev[1, 1]
    nc = lev[1, 0]
    bc = vec[1, rc:rc + nc]
    ec = vec[0, rc:rc + nc]
    ag = agg[0:n]
    _resid(n, us, uc, uv, d, b, x, q)    # r = b - A x, in q
    for k in range(n):                   # xhat = (D + L) x
        xh[k] = d[k] * x[k]
    for k in range(n):
        xk = x[k]
        for a in range(us[k], us[k + 1]):
            xh[np.uint64(uc[a])] += uv[a] * xk
    for k in range(n - 1, -1, -1):
        s = q[k]
        sb = b[k]
        for a in range(us[k], us[k + 1]):
            j = np.uint64(uc[a])
            s -= uv[a] * rh[j]
            sb -= uv[a] * t[j]
        rh[k] = s / d[k]
        t[k] = sb / d[k]
    for k in range(n):
        w[k] = 0.0
    # b^T M^-1 b = bhat . G bhat, then rhat . G rhat (leaving e, lr of rhat)
    dsum = _update_lr(n, us, uc, uv, d, xh, w, t, w, 0.0, lr, ag, bc, nc)
    _cycle_from(1, n_lev, cycle, u_start, u_col, u_val, a_diag, ml)
    bnorm2 = dsum + _prolong_dot(n, ec, ag, e, lr)
    dsum = _update_lr(n, us, uc, uv, d, xh, w, rh, w, 0.0, lr, ag, bc, nc)
    _cycle_from(1, n_lev, cycle, u_start, u_col, u_val, a_diag, ml)
    rz = dsum + _prolong_dot(n, ec, ag, e, lr)
    lim2 = tol * tol * bnorm2
    its = 0
    if rz > lim2 and bnorm2 > 0.0:
        its = -1
        beta = 0.0
        for it in range(1, max_iter + 1):
            _fwd_fused(n, us, uc, uv, d, rh, e, p, t, q, beta, it == 1)
            pq = _bwd_q(n, us, uc, uv, d, p, t, w, q)
            alpha = rz / pq
            dsum = _update_lr(n, us, uc, uv, d, xh, p, rh, q, alpha, lr, ag, bc, nc)
            _cycle_from(1, n_lev, cycle, u_start, u_col, u_val, a_diag, ml)
            rz_new = dsum + _prolong_dot(n, ec, ag, e, lr)
            if not np.isfinite(rz_new):
                return -2
            if rz_new <= lim2:
                its = it
                break
            beta = rz_new / rz
            rz = rz_new
    for k in range(n):
        q[k] = xh[k]
    for k in range(n):
        xk = q[k] / d[k]
        x[k] = xk
        for a in range(us[k], us[k + 1]):
            q[np.uint64(uc[a])] -= uv[a] * xk
    return its
