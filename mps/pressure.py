"""Pressure: number density, free surface, Poisson equation, gradient (eq. 5, 6, 13).

The Poisson equation (eq. 6) is assembled once per step as a sparse matrix
over the non-surface particles (surface particles are Dirichlet P = 0): its
diagonal, and its strict upper triangle in CSR, which is exactly the half
neighbour list's pairs between two non-surface particles. It is solved by
a conjugate gradient with the symmetric SOR preconditioner in Eisenstat's
form (one sweep down and one up per iteration, no separate matrix product),
started from the previous step's pressure; a system whose largest body has
cfg.multilevel_min_rows rows or more takes the aggregation multigrid preconditioner of mps/multilevel.py
instead (same stopping test, in its own norm), whose iterations barely grow with
the size of the body. Two optional textbook
regularisations: a small compressibility on the diagonal and a relaxation
factor on the source.

A group of non-surface particles with no surface particle among its
neighbours, directly or through other non-surface particles, has no
Dirichlet anchor: its Laplacian is singular (constants are in its null
space). Such particles are detected each step and treated as surface
(P = 0), and counted.
"""

from collections import namedtuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from .blocks import block_buffer, block_capacity, block_end
from .bodies import body_block, body_rows, label_bodies
from .cg_update import split_start, update_and_norm
from .clusters import _find, _join
from .deflation import deflation_setup, pcg_deflated_solve
from .kernels import cutoff_distance, within_or_inf
from .multilevel import AGG_SIZE, CYCLE, MAX_COARSE, ml_fits, ml_setup, pcg_multilevel_split
from .wall import table_lookup

# The Poisson system of one step, A P = b with A = D + U + U^T over the rows (the
# non-surface particles, in list order), and its solver's work; one line each. The
# step makes it of views of its work arrays (timestep._poisson): u_col and u_val are
# as long as the neighbour list, the others particle-sized; the sizes below are the
# parts in use.
PoissonSystem = namedtuple(
    "PoissonSystem",
    [
        "u_start",      # (rows + 1) CSR row starts of U, the strict upper triangle
        "u_col",        # (nnz) U's column of each entry
        "u_val",        # (nnz) U's values, -w_ij
        "a_diag",       # (rows) the diagonal D
        "rhs",          # (rows) the right-hand side b
        "particle_of",  # (rows) the particle of each row
        "x",            # (rows) the solution, warm-started from the last step's pressure
        "cg",           # (8, rows) the conjugate gradient's vectors (pcg)
        "ml",           # the multigrid's work (multilevel.make_ml_work), used when it fits (ml_fits)
    ],
)


@njit(cache=True)
def _gather_r2(pos, order, start, nbr, s0, s1, three, b):
    """Block rows s0..s1-1 into b[0] (mps/blocks.py): entry a at a - start[s0] holds r_ij^2,
    from x_j - x_i, y_j - y_i (and z_j - z_i, added last)."""
    a0 = np.uint64(start[s0])
    for s in range(s0, s1):
        i = order[s]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2] if three else 0.0
        for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
            j = np.uint64(nbr[a])  # unsigned: no wraparound test per access
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if three:
                dz = pos[j, 2] - zi
                r2 += dz * dz
            b[0, a - a0] = r2


@njit(cache=True, error_model="numpy")
def _weights(cnt, re, b):
    """w (eq. 4) and 1/r of cnt entries from their r^2 in b[0], into b[1] and b[2],
    vectorised (mps/blocks.py); r = re outside (0, re), where w vanishes."""
    re2 = re * re
    for k in range(cnt):
        r = cutoff_distance(b[0, k], re2)  # r = re outside (0, re), branch-free
        inv_r = 1.0 / r
        b[1, k] = re * inv_r - 1.0
        b[2, k] = inv_r


@njit(cache=True)
def number_density(cfg, pos, n, order, start, nbr, wall_d, wall_on, z_tab, nd, nd_fluid, wpair,
                   cstart, cnbr, blk=None):
    """n*_i = sum_j w(r_ij) + Z(r_iw) (eq. 12); nd_fluid[i] = the fluid part alone.

    Also writes the step's compact pair list: the pairs of the half list
    that interact at r* (0 < r < re), in the same order, row s at
    cstart[s]:cstart[s+1], partner in cnbr, (w, 1/r) in wpair. Its readers take
    row s as cstart[s]:cend[s], since the threaded sweep leaves a gap after each
    strip's rows (pressure_par.number_density_par); here cend is cstart[1:]. The Poisson
    matrix, its anchor check and the gradient of the same step read it, so
    none of them tests the cut-off again (about a quarter of the list lies
    in the skin).
    """
    l0 = cfg.l0
    re = cfg.re * l0
    re2 = re * re
    three = pos.shape[1] == 3
    for i in range(n):
        nd_fluid[i] = 0.0
    m = np.uint64(0)  # unsigned: the compact list's stores need no wraparound test
    cap = block_capacity(0, n, start)
    b = block_buffer(blk, 3, cap)  # blk: an optional work array for the block
    s0 = 0
    while s0 < n:  # by blocks of rows (mps/blocks.py): gather r^2, w and 1/r vectorised, scatter
        s1 = block_end(start, s0, n, cap)
        a0 = np.uint64(start[s0])
        _gather_r2(pos, order, start, nbr, s0, s1, three, b)
        _weights(np.uint64(start[s1]) - a0, re, b)
        for s in range(s0, s1):
            i = order[s]
            w_sum = 0.0
            cstart[s] = m
            for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
                j = np.uint64(nbr[a])
                k = a - a0
                r2 = b[0, k]
                inside = (r2 < re2) & (r2 > 0.0)
                w = b[1, k]
                w_sum += w
                nd_fluid[j] += w  # symmetric weight: the pair counts for both
                # branch-free append to the compact list
                cnbr[m] = j
                wpair[m, 0] = w
                wpair[m, 1] = b[2, k]
                m += np.uint64(inside)
            nd_fluid[i] += w_sum
        s0 = s1
    cstart[n] = m
    for i in range(n):
        v = nd_fluid[i]
        if wall_on[i]:
            d = wall_d[i] / l0
            if d < cfg.re:
                v += table_lookup(z_tab, cfg.table_r0, cfg.table_dr, d)
        nd[i] = v


@njit(cache=True)
def classify(cfg, n, order, cstart, cend, cnbr, nd, wpair, row_of, parent, anchored):
    """Free surface (eq. 5) and anchor check. Returns (n_rows, n_unanchored).

    row_of[i] = PPE row of particle i (numbered in list order), or -1 for
    Dirichlet (surface) particles. Non-surface particles are joined by
    union-find over interacting pairs (w > 0); a group is anchored when one
    of its members interacts with a surface particle. parent and anchored
    are work arrays of length >= n.
    """
    thresh = cfg.beta * cfg.n0
    for i in range(n):
        parent[i] = i
        anchored[i] = 0
    for s in range(n):
        i = order[s]
        surf_i = nd[i] < thresh
        ri = _find(parent, i)  # i's root, kept current through the row's unions
        for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
            if wpair[a, 0] <= 0.0:
                continue
            j = cnbr[a]
            surf_j = nd[j] < thresh
            if surf_i:
                if not surf_j:
                    anchored[j] = 1
            elif surf_j:
                anchored[i] = 1
            else:
                ri = _join(parent, ri, j)
    for i in range(n):
        if anchored[i] and nd[i] >= thresh:
            anchored[_find(parent, i)] = 1
    n_rows = 0
    unanchored = 0
    for s in range(n):  # rows in list order: the list's pairs are then the upper triangle
        i = order[s]
        if nd[i] < thresh:
            row_of[i] = -1
        elif anchored[_find(parent, i)]:
            row_of[i] = n_rows
            n_rows += 1
        else:
            row_of[i] = -1
            unanchored += 1
    return n_rows, unanchored


@njit(cache=True)
def assemble(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, system):
    """Diagonal and strict upper triangle (CSR) of sum_j w_ij (P_i - P_j) + c P_i = b_i.

    Multiplying eq. 6 by -lambda0 n0 rho / (2d) (d = cfg.dim) gives a symmetric positive
    definite matrix: diagonal sum_j w_ij over all fluid neighbours
    (nd_fluid) plus the compressibility term, off-diagonal -w_ij for
    non-surface neighbours; and b_i = relaxation * lambda0 rho / (2 d dt^2)
    (n*_i - n0). Rows follow the list's order and the half list holds later
    particles only, so every entry of row_of[i]'s row lies right of the
    diagonal.
    Returns the number of upper entries.
    """
    u_start, u_col, u_val = system.u_start, system.u_col, system.u_val
    a_diag, rhs, particle_of = system.a_diag, system.rhs, system.particle_of
    _, diag_c, src = ppe_coefficients(cfg)
    nnz = 0
    for s in range(n):
        i = order[s]
        k = row_of[i]
        if k < 0:
            continue
        particle_of[k] = i
        u_start[k] = nnz
        for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
            kj = row_of[cnbr[a]]
            w = wpair[a, 0]
            # branch-free append of the pairs with w > 0 between two rows
            u_col[nnz] = kj
            u_val[nnz] = -w
            nnz += (kj >= 0) & (w > 0.0)
        a_diag[k] = diag_c + nd_fluid[i]
        rhs[k] = src * (nd[i] - cfg.n0)
    return nnz


# The CG's sweeps index the matrix entries by unsigned integers: a signed index from a
# run-time bound (u_start[k]) cannot be proved >= 0, so every access was tested for a
# negative (wraparound) index. Unsigned: 274 -> 229 us an iteration on a 9,698-row body,
# 11.4 -> 9.9 us on the 452-particle reference droplet's 393 rows, the same bits (README).
ONE = np.uint64(1)
TWO = np.uint64(2)


@njit(cache=True)
def _upper_solve(n_rows, u_start, u_col, u_val, inv_dt, v, t):
    """t = (Dt + U)^-1 v, a backward sweep (rows in descending order)."""
    for k in range(n_rows - 1, -1, -1):
        s = v[k]
        for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
            s -= u_val[a] * t[np.uint64(u_col[a])]
        t[k] = s * inv_dt[k]


@njit(cache=True)
def _lower_solve(n_rows, u_start, u_col, u_val, inv_dt, v, y):
    """y = (Dt + U^T)^-1 v, a forward sweep in column form over the upper
    storage; v is overwritten."""
    for k in range(n_rows):
        yk = v[k] * inv_dt[k]
        y[k] = yk
        for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
            v[np.uint64(u_col[a])] -= u_val[a] * yk


@njit(cache=True)
def pcg(n_rows, u_start, u_col, u_val, a_diag, b, x, omega, tol, max_iter, cg):
    """Conjugate gradient on A = D + U + U^T with the SSOR preconditioner
    M = (Dt + L) Dt^-1 (Dt + U), Dt = D/omega, L = U^T, in Eisenstat's form.

    CG runs on the split system Ahat xhat = bhat, Ahat = (Dt+L)^-1 A (Dt+U)^-1,
    xhat = (Dt+U) x, bhat = (Dt+L)^-1 b, with Dt as its (diagonal)
    preconditioner; Ahat v = t + (Dt+L)^-1 (v + (D - 2 Dt) t), t = (Dt+U)^-1 v,
    costs one sweep down and one up, about one product with A. This is the
    same CG iterate sequence as PCG with M on A, at about half the cost.

    x holds the start and receives the answer. Stops when the preconditioned
    residual ||rhat||_Dt <= tol ||bhat||_Dt (the true relative residual
    lands within a factor of about 2 of tol, measured). cg is a work array
    (8, >= n_rows). Returns the iteration count, -1 when not converged in
    max_iter, -2 on a non-finite residual.
    """
    dtl = cg[0]
    inv_dt = cg[1]
    kk = cg[2]
    r = cg[3]
    xh = cg[4]
    p = cg[5]
    q = cg[6]
    t = cg[7]
    split_start(n_rows, u_start, u_col, u_val, a_diag, b, x, omega, dtl, inv_dt, kk, r, xh)
    # rhat = (Dt+L)^-1 r in place, and bhat (in t) for the scale of the stopping
    # test: both in one forward sweep (column form)
    for k in range(n_rows):
        t[k] = b[k]
    bnorm2 = 0.0
    rz = 0.0
    for k in range(n_rows):
        rk = r[k] * inv_dt[k]
        bk = t[k] * inv_dt[k]
        for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
            j = np.uint64(u_col[a])
            r[j] -= u_val[a] * rk
            t[j] -= u_val[a] * bk
        r[k] = rk
        pk = dtl[k] * rk
        p[k] = pk
        rz += rk * pk
        bnorm2 += bk * dtl[k] * bk
    lim2 = tol * tol * bnorm2
    its = 0
    if rz > lim2 and bnorm2 > 0.0:
        its = -1
        beta = 0.0
        for it in range(1, max_iter + 1):
            # One backward sweep: p = Dt rhat + beta p (row k is final before
            # the sweep needs it), t = (Dt+U)^-1 p, q = p + (D - 2 Dt) t.
            for k in range(n_rows - 1, -1, -1):
                pk = p[k] if it == 1 else dtl[k] * r[k] + beta * p[k]
                p[k] = pk
                # two partial sums: half the dependent-add chain per row
                s0 = pk
                s1 = 0.0
                a = np.uint64(u_start[k])
                e = np.uint64(u_start[k + 1])
                while a + ONE < e:
                    s0 -= u_val[a] * t[np.uint64(u_col[a])]
                    s1 -= u_val[a + ONE] * t[np.uint64(u_col[a + ONE])]
                    a += TWO
                if a < e:
                    s0 -= u_val[a] * t[np.uint64(u_col[a])]
                tk = (s0 + s1) * inv_dt[k]
                t[k] = tk
                q[k] = pk + kk[k] * tk
            # One forward sweep (column form): q <- (Dt+L)^-1 q + t = Ahat p, and p.q
            pq = 0.0
            for k in range(n_rows):
                yk = q[k] * inv_dt[k]
                for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
                    q[np.uint64(u_col[a])] -= u_val[a] * yk
                qk = yk + t[k]
                q[k] = qk
                pq += p[k] * qk
            alpha = rz / pq
            rz_new = update_and_norm(n_rows, alpha, p, q, xh, r, dtl)
            if not np.isfinite(rz_new):
                return -2
            if rz_new <= lim2:
                its = it
                break
            beta = rz_new / rz
            rz = rz_new
    _upper_solve(n_rows, u_start, u_col, u_val, inv_dt, xh, x)  # x = (Dt + U)^-1 xhat
    return its


@njit(cache=True)
def pcg_by_body(cfg, n_rows, system, parent, counters):
    """One pcg a body (Numerics.cg_per_body): each connected block of the matrix is solved
    on its own, with the stopping test on its own residual and right-hand side (mps/bodies.py).
    A one-body system is pcg on the whole, bit for bit. Counts each body's solve and
    iterations in counters (1: iterations, 2: solves, 6: not converged); x (system.x) holds
    the start and receives the answer. Returns -2 on a non-finite residual, else -4 (counted)."""
    u_start, u_col, u_val = system.u_start, system.u_col, system.u_val
    a_diag, rhs, x, cg = system.a_diag, system.rhs, system.x, system.cg
    body_of = np.empty(n_rows, np.int64)
    n_bodies = label_bodies(n_rows, system.particle_of, parent, np.empty(parent.shape[0], np.int64),
                            body_of)
    if n_bodies < 2:
        its = pcg(n_rows, u_start, u_col, u_val, a_diag, rhs, x, cfg.ssor_omega, cfg.cg_tol,
                  cfg.cg_max_iter, cg)
        if its == -2:
            return -2
        _count_solve(cfg, its, counters)
        return -4
    nnz = u_start[n_rows]
    bstart = np.empty(n_bodies + 1, np.int64)
    perm = np.empty(n_rows, np.int64)
    new_of = np.empty(n_rows, np.int64)
    n_start = np.empty(n_rows + 1, np.int64)
    n_col = np.empty(nnz, np.int64)
    n_val = np.empty(nnz)
    body_rows(n_rows, n_bodies, body_of, u_start, bstart, np.empty(n_bodies, np.int64), perm, new_of,
              n_start)
    vec = np.empty((3, n_rows))
    for b in range(n_bodies):
        lo = bstart[b]
        hi = bstart[b + 1]
        body_block(lo, hi, perm, new_of, n_start, u_start, u_col, u_val, a_diag, rhs, x, n_col, n_val,
                   vec[0], vec[1], vec[2])
        its = pcg(hi - lo, n_start[lo:hi + 1], n_col, n_val, vec[0, lo:hi], vec[1, lo:hi],
                  vec[2, lo:hi], cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter, cg)
        if its == -2:
            return -2
        _count_solve(cfg, its, counters)
    for m in range(n_rows):
        x[perm[m]] = vec[2, m]
    return -4


@njit(cache=True)
def _count_solve(cfg, its, counters):
    """One CG solve of its iterations (-1: not converged in cg_max_iter) into counters."""
    if its < 0:
        counters[6] += 1
        its = cfg.cg_max_iter
    counters[1] += its
    counters[2] += 1


@njit(cache=True)
def classify_assemble(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, parent, anchored,
                      system):
    """classify + assemble in one sweep of the list, for the common case.

    Rows are numbered first as if every non-surface particle were anchored;
    the anchor check runs alongside the assembly. Returns (n_rows, nnz,
    n_unanchored); when n_unanchored > 0 the system is not valid and the
    caller redoes it with classify and assemble (which give the same
    matrix when everything is anchored).
    """
    u_start, u_col, u_val = system.u_start, system.u_col, system.u_val
    a_diag, rhs, particle_of = system.a_diag, system.rhs, system.particle_of
    thresh, diag_c, src = ppe_coefficients(cfg)
    n_rows = number_rows(0, n, order, nd, thresh, row_of, parent, anchored, 0)
    nnz = 0
    for s in range(n):
        i = order[s]
        k = row_of[i]
        if k < 0:
            # a surface particle anchors its interacting non-surface neighbours
            for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
                j = cnbr[a]
                if row_of[j] >= 0:
                    anchored[j] = 1
            continue
        particle_of[k] = i
        u_start[k] = nnz
        ri = _find(parent, i)  # i's root, kept current through the row's unions
        for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
            j = cnbr[a]
            kj = row_of[j]
            # branch-free append of the pairs between two rows (every compact pair has w > 0)
            u_col[nnz] = kj
            u_val[nnz] = -wpair[a, 0]
            nnz += kj >= 0
            if kj < 0:
                anchored[i] = 1
            else:
                ri = _join(parent, ri, j)
        a_diag[k] = diag_c + nd_fluid[i]
        rhs[k] = src * (nd[i] - cfg.n0)
    return n_rows, nnz, count_unanchored(n, row_of, parent, anchored)


@njit(cache=True)
def poisson_system(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, parent, anchored,
                   system, counters):
    """Classify and assemble into system (a PoissonSystem); returns the number of rows
    (0: nothing to solve)."""
    n_rows, nnz, unanchored = classify_assemble(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair,
                                                row_of, parent, anchored, system)
    return finish_system(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, parent,
                         anchored, system, counters, n_rows, nnz, unanchored)


@njit(cache=True)
def finish_system(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, parent, anchored,
                  system, counters, n_rows, nnz, unanchored):
    """The end of an assembly in one sweep (classify_assemble, or the threaded step's):
    when a body is unanchored, classify and assemble again with its particles made surface
    (rare); count them; close the CSR. Returns the number of rows."""
    if unanchored > 0:
        n_rows, unanchored = classify(cfg, n, order, cstart, cend, cnbr, nd, wpair, row_of, parent,
                                      anchored)
        nnz = 0
        if n_rows > 0:
            nnz = assemble(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, system)
    counters[4] += unanchored
    system.u_start[n_rows] = nnz
    return n_rows


@njit(cache=True)
def number_rows(lo, hi, order, nd, thresh, row_of, parent, anchored, first_row):
    """Rows of ranks lo:hi numbered in list order from first_row (surface: -1), each particle
    its own union-find root, none anchored yet. Returns the next row."""
    k = first_row
    for s in range(lo, hi):
        i = order[s]
        parent[i] = i
        anchored[i] = 0
        if nd[i] < thresh:
            row_of[i] = -1
        else:
            row_of[i] = k
            k += 1
    return k


@njit(cache=True)
def ppe_coefficients(cfg):
    """(free-surface threshold beta n0 (eq. 5), the diagonal's compressibility term, the
    source's factor) of the Poisson equation as assemble writes it."""
    dt2 = cfg.dt * cfg.dt
    diag_c = cfg.lambda0 * cfg.n0 * cfg.rho * cfg.compressibility / (2.0 * float(cfg.dim) * dt2)
    src = cfg.relaxation * cfg.lambda0 * cfg.rho / (2.0 * float(cfg.dim) * dt2)
    return cfg.beta * cfg.n0, diag_c, src


@njit(cache=True)
def count_unanchored(n, row_of, parent, anchored):
    """Mark every body with an anchored member anchored (at its root); return how many rows
    are in a body with none."""
    for i in range(n):
        if anchored[i] and row_of[i] >= 0:
            anchored[_find(parent, i)] = 1
    unanchored = 0
    for i in range(n):
        if row_of[i] >= 0 and not anchored[_find(parent, i)]:
            unanchored += 1
    return unanchored


@njit(cache=True)
def largest_body_rows(cfg, n_rows, particle_of, parent, count):
    """The rows that decide the multigrid switch: those of the largest body (rows linked
    through the matrix; poisson_system's union-find in parent). SSOR's iterations grow
    with one body's size, not with how many bodies there are, so a flow of many small
    droplets stays on SSOR. Counted only when the whole system reaches
    cfg.multilevel_min_rows (below it no body can); count is scratch of n ints (the
    step's anchored array, free once the system is assembled)."""
    lo = _switch_rows(cfg)
    if lo == 0 or n_rows < lo:
        return n_rows
    for k in range(n_rows):
        count[_find(parent, particle_of[k])] = 0
    big = 0
    for k in range(n_rows):
        r = _find(parent, particle_of[k])
        count[r] += 1
        big = max(big, count[r])
    return big


@njit(cache=True)
def _switch_rows(cfg):
    """The fewest rows at which a preconditioner other than SSOR takes a system (0: none does):
    below it no body can reach a switch, and largest_body_rows counts nothing."""
    a, b = cfg.multilevel_min_rows, cfg.deflation_min_rows
    if a == 0 or b == 0:
        return a + b
    return min(a, b)


@njit(cache=True)
def deflation_takes(cfg, n_body):
    """The deflation switch: in 2D, a largest body of cfg.deflation_min_rows rows or more (0:
    never) that the multigrid does not take (it takes from cfg.multilevel_min_rows on). Not in
    3D, where SSOR needs few iterations (9 at 7,238 particles against 5.6 deflated) and the
    deflated step measured slower (27.8 against 22.1 ms a step; README "Deflation")."""
    return cfg.dim == 2 and 0 < cfg.deflation_min_rows <= n_body and not multigrid_takes(cfg, n_body)


@njit(cache=True)
def _solve_deflated(cfg, n_rows, system):
    """CG deflated by chunks of cfg.deflation_agg_rows rows (mps/deflation.py: DEF1 with SSOR,
    pcg's stopping test) on system, x holding the start; pcg's returns, -3 when the setup fails
    (E not positive definite: the caller runs pcg). The work is made here, a few arrays of
    O(rows) (system.cg is reused; allocating them a solve measured no slower than reusing
    them). E's envelope is given 64 entries an aggregate first (24 at most on a 3,510-row
    droplet); a setup that needs more says how much (work[6][m]) and is made again with it."""
    nnz = max(int(system.u_start[n_rows]), 1)
    agg = cfg.deflation_agg_rows
    m = (n_rows + agg - 1) // agg
    cap = 64 * m
    for _ in range(2):
        work = (system.cg, np.empty(n_rows + 1, np.int64), np.empty(nnz, np.int32), np.empty(nnz),
                np.empty(m, np.int64), np.empty(m + 1, np.int64), np.empty(m + 1, np.int64),
                np.empty(cap), np.empty((2, m)))
        mm = deflation_setup(n_rows, system.u_start, system.u_col, system.u_val, system.a_diag, agg, work)
        if mm >= 0:
            return pcg_deflated_solve(n_rows, system.u_start, system.u_col, system.u_val, system.a_diag,
                                      system.rhs, system.x, cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter,
                                      mm, work)
        need = work[6][m]                 # the envelope's size, set before the room is checked
        if need <= cap:
            break                         # E not positive definite: no room makes it so
        cap = need
    return -3


@njit(cache=True)
def multigrid_takes(cfg, n_body):
    """The multigrid switch: a largest body of cfg.multilevel_min_rows rows or more
    (n_body from largest_body_rows; 0: never). The serial and the threaded step and the
    multigrid's work (timestep._ensure_ml) all ask here."""
    return 0 < cfg.multilevel_min_rows <= n_body


@njit(cache=True)
def _solve_multilevel(cfg, n_rows, system):
    """CG with the multigrid preconditioner on system (x holds the start); pcg's returns, and
    -3 when the hierarchy does not fit system.ml (the caller then runs pcg)."""
    n_lev = ml_setup(n_rows, system.u_start, system.u_col, system.u_val, system.a_diag, AGG_SIZE,
                     AGG_SIZE, MAX_COARSE, system.ml)
    if n_lev < 1:
        return -3
    return pcg_multilevel_split(n_rows, system.u_start, system.u_col, system.u_val, system.a_diag,
                                system.rhs, system.x, cfg.cg_tol, cfg.cg_max_iter, CYCLE, n_lev,
                                system.ml)


def multilevel_absent(ml_type):
    """The type of a run's multigrid work says it has none (timestep.NO_MULTILEVEL, the
    empty tuple): the run can never reach cfg.multilevel_min_rows rows, and the step it
    compiles holds no multigrid code (a cold compile of a droplet run 33 s instead of 75 s)."""
    return isinstance(ml_type, types.BaseTuple) and len(ml_type) == 0


def _large_body_solve(cfg, n_rows, n_body, system):
    """In compiled code: _solve_multilevel's returns when the system takes the multigrid
    (its largest body has cfg.multilevel_min_rows rows or more and system.ml fits it),
    _solve_deflated's when it takes the deflation (deflation_takes), else -3 (SSOR's pcg to
    run; x untouched). Chosen by the type of system.ml when the step compiles: a run that can
    never hold a body past either threshold (NO_MULTILEVEL) compiles neither (a cold compile
    of a small droplet run: 84 s with the deflation compiled in, 54 s with it compiled out,
    62 s before the deflation; one run each, README "Deflation for large bodies")."""
    raise NotImplementedError("compiled code only")


@overload(_large_body_solve)
def _large_body_solve_impl(cfg, n_rows, n_body, system):
    if multilevel_absent(system.types[system.fields.index("ml")]):
        return lambda cfg, n_rows, n_body, system: -3

    def impl(cfg, n_rows, n_body, system):
        if multigrid_takes(cfg, n_body) and ml_fits(system.ml, n_rows, system.u_start[n_rows]):
            return _solve_multilevel(cfg, n_rows, system)
        if deflation_takes(cfg, n_body):
            return _solve_deflated(cfg, n_rows, system)
        return -3
    return impl


@njit(cache=True)
def solve_pressure(cfg, n, n_rows, system, press, press_raw, counters, n_body, parent):
    """Solve the assembled system (a PoissonSystem); writes press[:n]. Returns False on a
    non-finite solve.

    n_rows == 0 (all surface: a lone particle, or a tiny cluster) does no
    solve. press_raw keeps the unclamped solution per particle: the warm
    start of the next step (the clamped field would be a worse start).
    When the largest body has cfg.multilevel_min_rows rows or more (n_body, from
    largest_body_rows; 0: never), and system.ml fits the
    system (the step allocates it, timestep._ensure_ml), CG takes the
    multigrid preconditioner (multilevel.pcg_multilevel_split: pcg's test
    ||r||_{M^-1} <= cg_tol ||b||_{M^-1} with M the multigrid cycle instead of
    SSOR); should it not converge in cg_max_iter iterations (counted) or
    break down, pcg solves again from the warm start. From cfg.deflation_min_rows
    rows of the largest body, up to the multigrid's, CG is deflated instead
    (_solve_deflated, mps/deflation.py), with the same test and fallback. Below, pcg alone, as
    before the multigrid was added; with cfg.cg_per_body, one pcg a body
    (pcg_by_body; parent: the anchor check's union-find, whose roots are the bodies).
    """
    particle_of = system.particle_of
    x = system.x
    if n_rows == 0:
        for i in range(n):
            press[i] = 0.0
            press_raw[i] = 0.0
        return True
    for k in range(n_rows):
        x[k] = press_raw[particle_of[k]]  # warm start from the previous step
    its = _large_body_solve(cfg, n_rows, n_body, system)  # -3: SSOR's pcg to run, x untouched
    if its == -1 or its == -2:  # the multigrid or the deflation did not converge (or broke down):
        # SSOR from the warm start
        if its == -1:
            counters[1] += cfg.cg_max_iter
        for k in range(n_rows):
            x[k] = press_raw[particle_of[k]]
        its = -3
    if its == -3 and cfg.cg_per_body:
        its = pcg_by_body(cfg, n_rows, system, parent, counters)  # counts its solves: -4
    elif its == -3:
        its = pcg(n_rows, system.u_start, system.u_col, system.u_val, system.a_diag, system.rhs, x,
                  cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter, system.cg)
    if its == -2:
        return False
    if its != -4:
        _count_solve(cfg, its, counters)
    for i in range(n):
        press[i] = 0.0
        press_raw[i] = 0.0
    for k in range(n_rows):
        v = x[k]
        press_raw[particle_of[k]] = v
        if cfg.clamp_negative_pressure and v < 0.0:
            v = 0.0
        press[particle_of[k]] = v
    return True


@njit(cache=True)
def add_wall_push(n, h, dt, wall_d, wall_nx, wall_ny, wall_nz, wall_on, dvel):
    """Eq. 13 added to the velocity corrections dvel: a particle closer than h to the
    wall is pushed back by (h - r_iw) / dt along the wall's normal (the serial and the
    threaded correction share it). A loop of its own with the dimension tested once:
    a helper called per particle with the arrays cost 20-40 ns a particle."""
    if dvel.shape[1] == 3:
        for i in range(n):
            if wall_on[i] and wall_d[i] < h:
                push = (h - wall_d[i]) / dt
                dvel[i, 0] += push * wall_nx[i]
                dvel[i, 1] += push * wall_ny[i]
                dvel[i, 2] += push * wall_nz[i]
    else:
        for i in range(n):
            if wall_on[i] and wall_d[i] < h:
                push = (h - wall_d[i]) / dt
                dvel[i, 0] += push * wall_nx[i]
                dvel[i, 1] += push * wall_ny[i]


@njit(cache=True)
def correct(cfg, pos, vel, n, order, cstart, cend, cnbr, wpair, press, wall_d, wall_nx, wall_ny, wall_nz,
            wall_on, dvel, grad, pmin):
    """Velocity and position correction from the pressure gradient.

    Fluid part: minimum-pressure gradient with re = 2.1 l0,
    (d/n0) sum_j (P_j - Pmin_i)(r_j - r_i)/r^2 w(r). With c_ij = (r_j - r_i)
    w/r^2, antisymmetric, it is S_i - Pmin_i C_i with S_i = sum_j P_j c_ij
    and C_i = sum_j c_ij, so one sweep of the half list gathers S, C and
    Pmin for both particles of a pair. Wall part (eq. 13): a particle closer
    than h to the wall is moved back to h within the step. grad (n, 4) and
    pmin (n) are work arrays; in 3D (cfg.dim == 3) grad is (n, 6), slots 4 and
    5 holding S_z and C_z, and eq. 13 pushes along (wall_nx, wall_ny, wall_nz).
    """
    l0 = cfg.l0
    re = cfg.re_grad * l0
    inv_re = 1.0 / re
    dim = cfg.dim
    three = dim == 3
    coef = -cfg.dt / cfg.rho * float(dim) / cfg.n0_grad
    h = cfg.h_wall * l0
    dt = cfg.dt
    for i in range(n):
        for c in range(grad.shape[1]):
            grad[i, c] = 0.0
        pmin[i] = press[i]
    for s in range(n):
        i = order[s]
        pi = press[i]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2] if three else 0.0
        pmin_i = pmin[i]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
            # branch-free: a pair at r >= re_grad counts with weight 0, and its
            # pressure as +inf in the minima (a select, not a branch)
            inv_r = wpair[a, 1]
            inside = inv_r > inv_re
            inv_r = inv_r if inside else inv_re
            j = np.uint64(cnbr[a])
            pj = press[j]
            f = (re * inv_r - 1.0) * inv_r * inv_r
            ex = f * (pos[j, 0] - xi)
            ey = f * (pos[j, 1] - yi)
            sx += pj * ex
            sy += pj * ey
            cx += ex
            cy += ey
            grad[j, 0] -= pi * ex
            grad[j, 1] -= pi * ey
            grad[j, 2] -= ex
            grad[j, 3] -= ey
            if three:
                ez = f * (pos[j, 2] - zi)
                sz += pj * ez
                cz += ez
                grad[j, 4] -= pi * ez
                grad[j, 5] -= ez
            pmin_i = min(pmin_i, within_or_inf(pj, inside))
            pmin[j] = min(pmin[j], within_or_inf(pi, inside))
        grad[i, 0] += sx
        grad[i, 1] += sy
        grad[i, 2] += cx
        grad[i, 3] += cy
        if three:
            grad[i, 4] += sz
            grad[i, 5] += cz
        pmin[i] = pmin_i
    for i in range(n):
        dvel[i, 0] = coef * (grad[i, 0] - pmin[i] * grad[i, 2])
        dvel[i, 1] = coef * (grad[i, 1] - pmin[i] * grad[i, 3])
    if three:
        for i in range(n):
            dvel[i, 2] = coef * (grad[i, 4] - pmin[i] * grad[i, 5])
    add_wall_push(n, h, dt, wall_d, wall_nx, wall_ny, wall_nz, wall_on, dvel)
    # applied after the sweep, so every gradient sees the same positions
    for i in range(n):
        for c in range(dim):
            vel[i, c] += dvel[i, c]
        for c in range(dim):
            pos[i, c] += dt * dvel[i, c]
