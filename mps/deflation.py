"""Deflated SSOR-PCG (DEF1) on the pressure Poisson system A = D + U + U^T.

DEF1 of Tang, Nabben, Vuik and Erlangga, "Comparison of two-level preconditioners derived
from deflation, domain decomposition and multigrid methods", J. Sci. Comput. 39 (2009):
CG with the SSOR preconditioner M on the projected system P A x = P b, P = I - A Z E^-1 Z^T,
E = Z^T A Z, and the answer x = Z E^-1 Z^T b + P^T xbar. Why: SSOR's iterations grow with the
size of a body (its smooth error modes converge slowly); Z holds those modes, piecewise constant
on aggregates, and removes them, so the iterations barely grow.

The aggregates are chunks of agg_rows consecutive rows: the rows are in the neighbour list's
cell order (column by column of cells, up each column), so a chunk is a patch of about one
cell; no positions are needed. A chunk couples in E to the chunks of the neighbouring cells
only, within about two columns of cells of it in that order: E is held in its envelope
(skyline) and factorised by Cholesky there, O(m bw^2) for m chunks of bandwidth bw (m = 293,
bw <= 24 on the 3,515-row droplet with agg_rows = 12).

Only UZ, the upper triangle's entries summed by the chunks of their columns (n x m, CSR), is
stored: A Z = D Z + U Z + U^T Z, and U^T Z's part of a product rides on the sweeps' own
scatters over U (see pcg_deflated_solve), as does Z^T U^T of a vector.
"""

import numpy as np
from numba import njit

from .cg_update import split_start, update_and_norm

ONE = np.uint64(1)
TWO = np.uint64(2)

# The work tuple (make_deflation_work):
#   cg (8, n): the CG's vectors (as mps.pressure.pcg's)
#   uz_start (n + 1) int64, uz_col (nnz) int32, uz_val (nnz): UZ in CSR
#   first (m) int64: the first column of E's envelope in each row
#   chunk_start (m + 1) int64: the first row of each chunk
#   env_start (m + 1) int64, env (capacity): E's lower envelope row by row, then its Cholesky
#       factor in place
#   mvec (2, m): g (then E^-1 g), 1 / L_II


def n_aggregates(n, agg_rows):
    """The number of aggregates (chunks of agg_rows consecutive rows) of n rows."""
    return max(1, -(-n // agg_rows))


def make_deflation_work(n, nnz, agg_rows, env_cap=None):
    """The work arrays (a tuple) of pcg_deflated for n rows, nnz upper entries and chunks of
    agg_rows rows. env_cap: the room for E's envelope (its Cholesky factor); by default all of
    E's lower triangle up to 2048 aggregates, 512 entries an aggregate above (the setup returns
    -3 when the envelope does not fit)."""
    m = n_aggregates(n, agg_rows)
    if env_cap is None:
        env_cap = m * (m + 1) // 2 if m <= 2048 else 512 * m
    return (np.zeros((8, max(n, 1))), np.zeros(n + 1, np.int64), np.zeros(max(nnz, 1), np.int32),
            np.zeros(max(nnz, 1)), np.zeros(m, np.int64), np.zeros(m + 1, np.int64),
            np.zeros(m + 1, np.int64), np.zeros(env_cap), np.zeros((2, m)))


@njit(cache=True)
def deflation_setup(n, u_start, u_col, u_val, a_diag, agg_rows, work):
    """Build UZ and factorise E = Z^T A Z = Z^T D Z + C + C^T, C = Z^T U Z, by Cholesky in its
    envelope, for Z the indicator vectors of chunks of agg_rows consecutive rows. Returns m (the
    number of chunks), or -3 when E's envelope does not fit work or E is not positive definite."""
    cg, uz_start, uz_col, uz_val, first, chunk_start, env_start, env, mvec = work
    if n < 1:
        return 0
    m = (n + agg_rows - 1) // agg_rows
    agg_of = cg[0]  # scratch: the chunk of each row (as a float, exact)
    for i in range(m):
        chunk_start[i] = i * agg_rows
        first[i] = i
        for k in range(i * agg_rows, min((i + 1) * agg_rows, n)):
            agg_of[k] = i
    chunk_start[m] = n
    # UZ: row k's upper entries summed by the chunks of their columns, a run of entries of one
    # chunk at a time, branch-free (the list's columns ascend in a row: one run a chunk; were
    # they not, a chunk would take two entries of the row, which every use below sums alike)
    cnt = -1
    for i in range(m):
        for k in range(chunk_start[i], chunk_start[i + 1]):
            uz_start[k] = cnt + 1
            prev = -1
            acc = 0.0
            for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
                c = int(agg_of[np.uint64(u_col[a])])
                same = c == prev
                cnt += not same
                acc = u_val[a] + (acc if same else 0.0)
                uz_col[cnt] = c
                uz_val[cnt] = acc
                first[c] = min(first[c], i)  # E[c, i] != 0 (c >= i)
                prev = c
    cnt += 1
    uz_start[n] = cnt
    # E's lower envelope: row J holds columns first[J]..J
    env_start[0] = 0
    for i in range(m):
        env_start[i + 1] = env_start[i] + i - first[i] + 1
    if env_start[m] > env.shape[0]:
        return -3  # env_start[m]: the room the envelope needs (the caller may make it and retry)
    for e in range(env_start[m]):
        env[e] = 0.0
    for i in range(m):
        oi = env_start[i] - first[i]
        for k in range(chunk_start[i], chunk_start[i + 1]):
            env[oi + i] += a_diag[k]
            for a in range(np.uint64(uz_start[k]), np.uint64(uz_start[k + 1])):
                c = uz_col[a]
                v = uz_val[a]
                if c == i:
                    env[oi + i] += 2.0 * v  # C[i, i] + C^T[i, i]
                else:
                    env[env_start[c] - first[c] + i] += v  # E[c, i] = C[i, c], c > i
    # Cholesky E = L L^T in the envelope (row by row: L's envelope is E's)
    inv_diag = mvec[1]
    for i in range(m):
        fi = first[i]
        oi = env_start[i] - fi
        for j in range(fi, i):
            fj = first[j]
            oj = env_start[j] - fj
            s = env[oi + j]
            for c in range(max(fi, fj), j):
                s -= env[oi + c] * env[oj + c]
            env[oi + j] = s * inv_diag[j]
        s = env[oi + i]
        for c in range(fi, i):
            s -= env[oi + c] * env[oi + c]
        if not s > 0.0:
            return -3
        d = np.sqrt(s)
        env[oi + i] = d
        inv_diag[i] = 1.0 / d
    return m


@njit(cache=True)
def _coarse_solve(m, first, env_start, env, inv_diag, g):
    """g <- E^-1 g with E = L L^T from deflation_setup: a forward sweep by rows (two partial
    sums), a backward one by columns, both over the envelope."""
    for i in range(m):
        oi = env_start[i] - first[i]
        s0 = g[i]
        s1 = 0.0
        c = first[i]
        while c + 1 < i:
            s0 -= env[oi + c] * g[c]
            s1 -= env[oi + c + 1] * g[c + 1]
            c += 2
        if c < i:
            s0 -= env[oi + c] * g[c]
        g[i] = (s0 + s1) * inv_diag[i]
    for i in range(m - 1, -1, -1):
        oi = env_start[i] - first[i]
        gi = g[i] * inv_diag[i]
        g[i] = gi
        for c in range(first[i], i):
            g[c] -= env[oi + c] * gi


@njit(cache=True)
def _deflated_forward(n, m, u_start, u_col, u_val, a_diag, inv_dt, chunk_start, uz_start, uz_col, uz_val,
                      mu, v, y):
    """y = (Dt + L)^-1 (v - A Z mu), a forward sweep in column form over the upper storage (v is
    overwritten). (A Z mu)_k = d_k mu_k' + (UZ mu)_k + sum_{j<k} u_jk mu_j' (k' the chunk of k):
    the last sum rides on the sweep's scatter, u_jk (y_j + mu_j')."""
    for i in range(m):
        mi_ = mu[i]
        for k in range(chunk_start[i], chunk_start[i + 1]):
            s = v[k] - a_diag[k] * mi_
            for a in range(np.uint64(uz_start[k]), np.uint64(uz_start[k + 1])):
                s -= uz_val[a] * mu[np.uint64(uz_col[a])]
            yk = s * inv_dt[k]
            y[k] = yk
            ym = yk + mi_
            for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
                v[np.uint64(u_col[a])] -= u_val[a] * ym


@njit(cache=True)
def pcg_deflated_solve(n, u_start, u_col, u_val, a_diag, b, x, omega, tol, max_iter, m, work):
    """DEF1 (Tang et al. 2009) with SSOR, M = (Dt + L) Dt^-1 (Dt + U), Dt = D/omega, L = U^T, after
    deflation_setup (m: its return). x holds the warm start and receives the answer. Stops when
    r^T M^-1 r <= tol^2 b^T M^-1 b, r the deflated residual P (b - A xbar) (the true residual of the
    answer), as mps.pressure.pcg. Returns the iterations, -1 when not converged in max_iter,
    -2 on a non-finite residual.

    In Eisenstat's form, as pcg: CG on (Dt+L)^-1 P A (Dt+U)^-1 with Dt as preconditioner, the same
    iterates as PCG with M on P A at about two sweeps an iteration. Its product is
    t + (Dt+L)^-1 (p + K t - A Z mu), t = (Dt+U)^-1 p, K = D - 2 Dt, mu = E^-1 Z^T A t; Z^T A t
    is summed in the backward sweep ((D + U) t from the sweep's own sum, Z^T U^T t by UZ), and
    A Z mu enters the forward sweep (_deflated_forward).
    """
    cg, uz_start, uz_col, uz_val, first, chunk_start, env_start, env, mvec = work
    if n < 1:
        return 0
    dtl = cg[0]
    inv_dt = cg[1]
    kk = cg[2]
    r = cg[3]
    xh = cg[4]
    p = cg[5]
    q = cg[6]
    t = cg[7]
    g = mvec[0]
    inv_diag = mvec[1]
    split_start(n, u_start, u_col, u_val, a_diag, b, x, omega, dtl, inv_dt, kk, r, xh)
    for k in range(n):
        t[k] = b[k]
    # rhat = (Dt+L)^-1 P r (P r = r - A Z E^-1 Z^T r), bhat = (Dt+L)^-1 b (in q) for the test's scale
    for i in range(m):
        s = 0.0
        for k in range(chunk_start[i], chunk_start[i + 1]):
            s += r[k]
        g[i] = s
    _coarse_solve(m, first, env_start, env, inv_diag, g)
    _deflated_forward(n, m, u_start, u_col, u_val, a_diag, inv_dt, chunk_start, uz_start, uz_col, uz_val,
                      g, r, q)
    bnorm2 = 0.0
    rz = 0.0
    for k in range(n):
        bk = t[k] * inv_dt[k]
        for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
            t[np.uint64(u_col[a])] -= u_val[a] * bk
        bnorm2 += bk * dtl[k] * bk
        rk = q[k]
        r[k] = rk
        pk = dtl[k] * rk
        p[k] = pk
        rz += rk * pk
    lim2 = tol * tol * bnorm2
    its = 0
    if rz > lim2 and bnorm2 > 0.0:
        its = -1
        beta = 0.0
        for it in range(1, max_iter + 1):
            # Backward sweep: p = Dt rhat + beta p, t = (Dt+U)^-1 p, q = p + K t, and
            # g = Z^T A t: (D + U) t = p + (D - Dt) t by rows, U^T t by UZ's columns
            for i in range(m):
                g[i] = 0.0
            for i in range(m - 1, -1, -1):
                gi = 0.0
                for k in range(chunk_start[i + 1] - 1, chunk_start[i] - 1, -1):
                    pk = p[k] if it == 1 else dtl[k] * r[k] + beta * p[k]
                    p[k] = pk
                    s0 = pk  # two partial sums: half the dependent-add chain per row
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
                    gi += pk + (a_diag[k] - dtl[k]) * tk
                    for a in range(np.uint64(uz_start[k]), np.uint64(uz_start[k + 1])):
                        g[np.uint64(uz_col[a])] += uz_val[a] * tk
                g[i] += gi
            _coarse_solve(m, first, env_start, env, inv_diag, g)
            # Forward sweep: q <- (Dt+L)^-1 (q - A Z mu) + t, the deflated product, and p.q
            pq = 0.0
            for i in range(m):
                mu_i = g[i]
                for k in range(chunk_start[i], chunk_start[i + 1]):
                    s = q[k] - a_diag[k] * mu_i
                    for a in range(np.uint64(uz_start[k]), np.uint64(uz_start[k + 1])):
                        s -= uz_val[a] * g[np.uint64(uz_col[a])]
                    yk = s * inv_dt[k]
                    ym = yk + mu_i
                    for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
                        q[np.uint64(u_col[a])] -= u_val[a] * ym
                    qk = yk + t[k]
                    q[k] = qk
                    pq += p[k] * qk
            alpha = rz / pq
            rz_new = update_and_norm(n, alpha, p, q, xh, r, dtl)
            if not np.isfinite(rz_new):
                return -2
            if rz_new <= lim2:
                its = it
                break
            beta = rz_new / rz
            rz = rz_new
    # x = (Dt + U)^-1 xhat (backward sweep, with g = Z^T A x as above), then the answer
    # x + Z E^-1 Z^T (b - A x) = Z E^-1 Z^T b + P^T x
    for i in range(m):
        g[i] = 0.0
    for i in range(m - 1, -1, -1):
        gi = 0.0
        for k in range(chunk_start[i + 1] - 1, chunk_start[i] - 1, -1):
            s = xh[k]
            for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
                s -= u_val[a] * x[np.uint64(u_col[a])]
            xk = s * inv_dt[k]
            x[k] = xk
            gi += b[k] - xh[k] - (a_diag[k] - dtl[k]) * xk
            for a in range(np.uint64(uz_start[k]), np.uint64(uz_start[k + 1])):
                g[np.uint64(uz_col[a])] -= uz_val[a] * xk
        g[i] += gi
    _coarse_solve(m, first, env_start, env, inv_diag, g)
    for i in range(m):
        for k in range(chunk_start[i], chunk_start[i + 1]):
            x[k] += g[i]
    return its


@njit(cache=True)
def pcg_deflated(n, u_start, u_col, u_val, a_diag, b, x, omega, tol, max_iter, agg_rows, work):
    """deflation_setup then pcg_deflated_solve: DEF1 (Tang et al. 2009) SSOR-PCG with chunks of
    agg_rows consecutive rows as aggregates, pcg's arguments and stopping test; work from
    make_deflation_work(n, nnz, agg_rows). Returns the iterations, -1 when not converged,
    -2 on a non-finite residual, -3 when the setup failed (x untouched)."""
    m = deflation_setup(n, u_start, u_col, u_val, a_diag, agg_rows, work)
    if m < 0:
        return m
    return pcg_deflated_solve(n, u_start, u_col, u_val, a_diag, b, x, omega, tol, max_iter, m, work)
