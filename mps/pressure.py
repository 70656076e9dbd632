"""Pressure: number density, free surface, Poisson equation, gradient (eq. 5, 6, 13).

The Poisson equation (eq. 6) is assembled once per step as a sparse matrix
over the non-surface particles (surface particles are Dirichlet P = 0) and
solved by a Jacobi-preconditioned conjugate gradient started from the
previous step's pressure. Two optional textbook regularisations: a small
compressibility on the diagonal and a relaxation factor on the source.

A group of non-surface particles with no surface particle among its
neighbours, directly or through other non-surface particles, has no
Dirichlet anchor: its Laplacian is singular (constants are in its null
space). Such particles are detected each step and treated as surface
(P = 0), and counted.
"""

import numpy as np
from numba import njit

from .wall import table_lookup


@njit(cache=True)
def number_density(cfg, pos, n, start, nbr, wall_d, wall_on, z_tab, nd, wpair):
    """n*_i = sum_j w(r_ij) + Z(r_iw) (eq. 12).

    wpair[a] keeps (w, r) of list entry a at r*, for the Poisson matrix and
    the gradient of the same step (r = re, w = 0 for pairs past re).
    """
    l0 = cfg.l0
    re = cfg.re * l0
    re2 = re * re
    for i in range(n):
        s = 0.0
        for a in range(start[i], start[i + 1]):
            j = np.uint64(nbr[a])  # unsigned: no wraparound test per access
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            inside = r2 < re2 and r2 > 0.0
            r = r2 ** 0.5 if inside else re  # outside: r = re, w = 0 exactly (see forces.py)
            w = re / r - 1.0
            wpair[a, 0] = w
            wpair[a, 1] = r
            s += w
        if wall_on[i]:
            d = wall_d[i] / l0
            if d < cfg.re:
                s += table_lookup(z_tab, cfg.table_r0, cfg.table_dr, d)
        nd[i] = s


@njit(cache=True)
def classify(cfg, n, start, nbr, nd, wpair, row_of, queue):
    """Free surface (eq. 5) and anchor check. Returns (n_rows, n_unanchored).

    row_of[i] = PPE row of particle i, or -1 for Dirichlet (surface) particles.
    """
    thresh = cfg.beta * cfg.n0
    for i in range(n):
        row_of[i] = -1 if nd[i] < thresh else -2  # -2: interior, not yet anchored
    # Breadth-first search from interior particles touching the surface.
    head = 0
    tail = 0
    for i in range(n):
        if row_of[i] == -2:
            for a in range(start[i], start[i + 1]):
                if wpair[a, 0] > 0.0 and row_of[nbr[a]] == -1:
                    row_of[i] = -3  # anchored, queued
                    queue[tail] = i
                    tail += 1
                    break
    while head < tail:
        i = queue[head]
        head += 1
        for a in range(start[i], start[i + 1]):
            j = np.uint64(nbr[a])  # unsigned: no wraparound test per access
            if wpair[a, 0] > 0.0 and row_of[j] == -2:
                row_of[j] = -3
                queue[tail] = j
                tail += 1
    n_rows = 0
    unanchored = 0
    for i in range(n):
        if row_of[i] == -3:
            row_of[i] = n_rows
            n_rows += 1
        elif row_of[i] == -2:
            row_of[i] = -1
            unanchored += 1
    return n_rows, unanchored


@njit(cache=True)
def assemble(cfg, n, start, nbr, nd, wpair, row_of, a_start, a_col, a_val, a_diag, rhs, particle_of):
    """CSR matrix of sum_j w_ij (P_i - P_j) + c P_i = b_i for the PPE rows.

    Multiplying eq. 6 by -lambda0 n0 rho / (2d) gives a symmetric positive
    (semi-)definite matrix: diagonal sum_j w_ij over all neighbours plus the
    compressibility term, off-diagonal -w_ij for non-surface neighbours; and
    b_i = relaxation * lambda0 rho / (2 d dt^2) (n*_i - n0).
    """
    dt2 = cfg.dt * cfg.dt
    diag_c = cfg.lambda0 * cfg.n0 * cfg.rho * cfg.compressibility / (2.0 * 2.0 * dt2)
    src = cfg.relaxation * cfg.lambda0 * cfg.rho / (2.0 * 2.0 * dt2)
    nnz = 0
    for i in range(n):
        k = row_of[i]
        if k < 0:
            continue
        particle_of[k] = i
        a_start[k] = nnz
        d = diag_c
        for a in range(start[i], start[i + 1]):
            w = wpair[a, 0]
            if w <= 0.0:
                continue
            d += w
            kj = row_of[nbr[a]]
            if kj >= 0:
                a_col[nnz] = kj
                a_val[nnz] = -w
                nnz += 1
        a_diag[k] = d
        rhs[k] = src * (nd[i] - cfg.n0)
    return nnz


@njit(cache=True)
def _matvec(n_rows, a_start_end, a_col, a_val, a_diag, x, out):
    """out = A x. Column indices are read as unsigned, which spares numba's
    negative-index wraparound test on every gather (about 25 % of the time)."""
    for k in range(n_rows):
        s = a_diag[k] * x[k]
        for a in range(a_start_end[k], a_start_end[k + 1]):
            s += a_val[a] * x[np.uint64(a_col[a])]
        out[k] = s


@njit(cache=True)
def pcg(n_rows, a_start, a_col, a_val, a_diag, b, x, r, z, p, q, inv_d, tol, max_iter):
    """Jacobi-preconditioned conjugate gradient; x holds the start and the answer.

    inv_d receives 1/diag (multiplications instead of divisions in the loop).
    Stops at ||r|| <= tol ||b||. Returns the iteration count, or -1 when it
    did not converge within max_iter (or -2 on a non-finite residual).
    """
    _matvec(n_rows, a_start, a_col, a_val, a_diag, x, q)
    bnorm2 = 0.0
    rz = 0.0
    for k in range(n_rows):  # the preconditioner, inverted once

        inv_d[k] = 1.0 / a_diag[k]
    for k in range(n_rows):
        r[k] = b[k] - q[k]
        z[k] = r[k] * inv_d[k]
        p[k] = z[k]
        rz += r[k] * z[k]
        bnorm2 += b[k] * b[k]
    lim2 = tol * tol * bnorm2
    rr = 0.0
    for k in range(n_rows):
        rr += r[k] * r[k]
    if rr <= lim2 or bnorm2 == 0.0:
        return 0
    for it in range(1, max_iter + 1):
        _matvec(n_rows, a_start, a_col, a_val, a_diag, p, q)
        pq = 0.0
        for k in range(n_rows):
            pq += p[k] * q[k]
        alpha = rz / pq
        rr = 0.0
        rz_new = 0.0
        for k in range(n_rows):
            x[k] += alpha * p[k]
            r[k] -= alpha * q[k]
            rr += r[k] * r[k]
            z[k] = r[k] * inv_d[k]
            rz_new += r[k] * z[k]
        if not np.isfinite(rr):
            return -2
        if rr <= lim2:
            return it
        beta = rz_new / rz
        rz = rz_new
        for k in range(n_rows):
            p[k] = z[k] + beta * p[k]
    return -1


@njit(cache=True)
def solve_pressure(cfg, n, start, nbr, nd, wpair, row_of, queue, a_start, a_col, a_val,
                   a_diag, rhs, particle_of, x, r, z, p, q, inv_d, press, press_raw, counters):
    """Classify, assemble, solve; writes press[:n]. Returns False on a non-finite solve.

    press_raw keeps the unclamped solution per particle: the warm start of
    the next step (the clamped field would be a worse start).
    """
    n_rows, unanchored = classify(cfg, n, start, nbr, nd, wpair, row_of, queue)
    counters[4] += unanchored
    if n_rows == 0:
        # all surface: nothing to solve (a lone particle, or a tiny cluster)
        for i in range(n):
            press[i] = 0.0
            press_raw[i] = 0.0
        return True
    nnz = assemble(cfg, n, start, nbr, nd, wpair, row_of, a_start, a_col, a_val, a_diag,
                   rhs, particle_of)
    a_start[n_rows] = nnz
    for k in range(n_rows):
        x[k] = press_raw[particle_of[k]]  # warm start from the previous step
    its = pcg(n_rows, a_start, a_col, a_val, a_diag, rhs, x, r, z, p, q, inv_d,
              cfg.cg_tol, cfg.cg_max_iter)
    if its == -2:
        return False
    if its < 0:
        counters[6] += 1
        its = cfg.cg_max_iter
    counters[1] += its
    counters[2] += 1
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
def correct(cfg, pos, vel, n, start, nbr, wpair, press, wall_d, wall_nx, wall_ny, wall_on, dvel):
    """Velocity and position correction from the pressure gradient.

    Fluid part: minimum-pressure gradient with re = 2.1 l0,
    (d/n0) sum_j (P_j - Pmin_i)(r_j - r_i)/r^2 w(r). Wall part (eq. 13): a
    particle closer than h to the wall is moved back to h within the step.
    """
    l0 = cfg.l0
    re = cfg.re_grad * l0
    coef = -cfg.dt / cfg.rho * 2.0 / cfg.n0_grad
    h = cfg.h_wall * l0
    dt = cfg.dt
    for i in range(n):
        # branch-free: pairs at r >= re_grad count with weight 0 (and not in the minimum)
        pmin = press[i]
        for a in range(start[i], start[i + 1]):
            pj = press[np.uint64(nbr[a])]
            if wpair[a, 1] < re and pj < pmin:
                pmin = pj
        gx = 0.0
        gy = 0.0
        for a in range(start[i], start[i + 1]):
            r = wpair[a, 1]
            r = r if r < re else re
            j = np.uint64(nbr[a])
            inv_r = 1.0 / r
            f = (press[j] - pmin) * (re * inv_r - 1.0) * inv_r * inv_r
            gx += f * (pos[j, 0] - pos[i, 0])
            gy += f * (pos[j, 1] - pos[i, 1])
        du = coef * gx
        dv = coef * gy
        if wall_on[i] and wall_d[i] < h:
            push = (h - wall_d[i]) / dt
            du += push * wall_nx[i]
            dv += push * wall_ny[i]
        dvel[i, 0] = du
        dvel[i, 1] = dv
    # applied after the sweep, so every gradient sees the same positions
    for i in range(n):
        vel[i, 0] += dvel[i, 0]
        vel[i, 1] += dvel[i, 1]
        pos[i, 0] += dt * dvel[i, 0]
        pos[i, 1] += dt * dvel[i, 1]
