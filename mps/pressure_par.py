"""The threaded step's pressure: number density, Poisson solve and gradient (eq. 5, 6, 13).

The same operators as mps/pressure.py, in sweeps that threads can share
(timestep.step_par uses them when a run asks for threads and is large
enough). Pair sums are gathered per particle through the transposed list
(neighbours.transpose_list) in the serial order, so number density, free
surface, matrix and gradient are bit for bit those of the serial step.

The conjugate gradient's SSOR sweeps run down and up the rows in order,
which no two threads can share within one connected body. Different
bodies are independent blocks of the matrix, so each body's sweeps run on
one thread, in the serial order: same numbers. A body of split_min rows
or more is cut into N_PIECES pieces (consecutive rows in list order, that
is strips across the slope), and the preconditioner becomes SSOR within
each piece (block Jacobi between pieces): Eisenstat's form then adds the
product with the couplings between pieces, E t. The iteration, its
stopping test (the same relative tolerance on the preconditioned residual)
and the matrix are unchanged; only the preconditioner of such a body
differs, so its pressure agrees with the serial solve to the CG tolerance,
not to the bit. The pieces depend on the body alone, never on the number of
threads: the result is the same on 1, 2 or more threads.
"""

import numpy as np
from numba import njit, prange

from .clusters import _find
from .pressure import add_wall_push
from .wall import table_lookup

N_PIECES = 2  # pieces of a large body: one per core of this 2-core host (README "Threads")
SPLIT_MIN_ROWS = 3000  # a body of fewer rows is solved whole (serial numbers); see README


@njit(parallel=True, cache=True)
def number_density_par(cfg, pos, n, order, start, nbr, wall_d, wall_on, z_tab, nd, nd_fluid, wpair,
                       cstart, cnbr, pval, pinv, inside_re, own, row_count, tstart, tpart):
    """pressure.number_density in threaded sweeps, the same numbers and compact list.

    Sweep 1 (rows): each pair's w, 1/r and whether it interacts (inside_re,
    kept for the gradient's sweeps), by list position, and each row's sum.
    Sweep 2 (particles): the weights a particle receives as the later
    particle of a pair, recomputed from its slots' earlier particles (tpart)
    by the row's own expressions (the same bits), added in the serial order,
    then its own row's sum; and its row of the compact list."""
    l0 = cfg.l0
    re = cfg.re * l0
    re2 = re * re
    three = cfg.dim == 3
    for s in prange(n):
        i = order[s]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2] if three else 0.0
        w_sum = 0.0
        c = 0
        for a in range(start[s], start[s + 1]):
            j = np.uint64(nbr[a])
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if three:
                dz = pos[j, 2] - zi
                r2 += dz * dz
            inside = r2 < re2 and r2 > 0.0
            r = r2 ** 0.5 if inside else re
            inv_r = 1.0 / r
            w = re * inv_r - 1.0
            w_sum += w
            pval[a, 0] = w
            pinv[a] = inv_r
            inside_re[a] = inside
            c += inside
        own[i, 0] = w_sum
        row_count[s] = c
    m = 0
    for s in range(n):
        cstart[s] = m
        m += row_count[s]
    cstart[n] = m
    for t in prange(n):
        j = order[t]
        xj = pos[j, 0]
        yj = pos[j, 1]
        zj = pos[j, 2] if three else 0.0
        g = 0.0
        for b in range(tstart[t], tstart[t + 1]):
            i = np.uint64(tpart[b])
            dx = xj - pos[i, 0]
            dy = yj - pos[i, 1]
            r2 = dx * dx + dy * dy
            if three:
                dz = zj - pos[i, 2]
                r2 += dz * dz
            inside = r2 < re2 and r2 > 0.0
            r = r2 ** 0.5 if inside else re
            g += re * (1.0 / r) - 1.0
        v = g + own[j, 0]
        nd_fluid[j] = v
        if wall_on[j]:
            d = wall_d[j] / l0
            if d < cfg.re:
                v += table_lookup(z_tab, cfg.table_r0, cfg.table_dr, d)
        nd[j] = v
        c = cstart[t]
        for a in range(start[t], start[t + 1]):
            if inside_re[a]:
                cnbr[c] = nbr[a]
                wpair[c, 0] = pval[a, 0]
                wpair[c, 1] = pinv[a]
                c += 1


@njit(cache=True)
def build_pieces(n_rows, particle_of, parent, u_start, u_col, split_min, n_tasks_target, lab,
                 comp_of, comp_size, comp_seen, piece_of, prow, pstart, task_start, xa, xk, u_mid):
    """Bodies (connected blocks of the matrix) and their pieces, for pcg_par.

    parent is the union-find of the step's anchor check (pressure.classify*),
    whose roots are the bodies. Rows of piece p: prow[pstart[p]:pstart[p+1]],
    increasing. A body of split_min rows or more is cut into N_PIECES pieces
    of consecutive rows; (xk, xa) lists the matrix entries (row, position)
    that couple two pieces. Pieces are grouped into tasks of about equal
    rows (task_start), the threads' unit of work; tasks do not change the
    numbers. Returns (n_pieces, n_tasks, n_cross).

    A row's columns increase (the half list holds later ranks in increasing
    order, rows are numbered in rank order), and a piece holds all of its
    body's rows up to its last, so a row's entries within its piece are a
    prefix, u_start[k]:u_mid[k], and its couplings to later pieces the rest.
    """
    n_comp = 0
    for k in range(n_rows):
        lab[_find(parent, particle_of[k])] = -1
    for k in range(n_rows):
        root = _find(parent, particle_of[k])
        if lab[root] < 0:
            lab[root] = n_comp
            comp_size[n_comp] = 0
            n_comp += 1
        c = lab[root]
        comp_of[k] = c
        comp_size[c] += 1
    # pieces per body, numbered body by body: comp_seen[c] = first piece of body c
    n_pieces = 0
    for c in range(n_comp):
        comp_seen[c] = n_pieces
        n_pieces += N_PIECES if comp_size[c] >= split_min else 1
    for p in range(n_pieces + 1):
        pstart[p] = 0
    # piece of each row: its rank within the body, cut into equal parts
    for c in range(n_comp):
        lab[c] = 0  # reused: rows of body c seen so far
    for k in range(n_rows):
        c = comp_of[k]
        size = comp_size[c]
        local = 0
        if size >= split_min:
            local = lab[c] * N_PIECES // size
        lab[c] += 1
        p = comp_seen[c] + local
        piece_of[k] = p
        pstart[p + 1] += 1
    for p in range(n_pieces):
        pstart[p + 1] += pstart[p]
    for p in range(n_pieces):
        comp_seen[p] = pstart[p]  # reused: fill cursor
    for k in range(n_rows):
        p = piece_of[k]
        prow[comp_seen[p]] = k
        comp_seen[p] += 1
    n_cross = 0
    for k in range(n_rows):
        e = u_start[k + 1]
        mid = e
        if comp_size[comp_of[k]] >= split_min:
            p = piece_of[k]
            last = prow[pstart[p + 1] - 1]
            mid = u_start[k]
            while mid < e and u_col[mid] <= last:
                mid += 1
            for a in range(mid, e):
                xa[n_cross] = a
                xk[n_cross] = k
                n_cross += 1
        u_mid[k] = mid
    # tasks: consecutive pieces, about n_rows / n_tasks_target rows each
    target = max(1, (n_rows + n_tasks_target - 1) // n_tasks_target)
    n_tasks = 0
    task_start[0] = 0
    acc = 0
    for p in range(n_pieces):
        acc += pstart[p + 1] - pstart[p]
        if acc >= target or p == n_pieces - 1:
            n_tasks += 1
            task_start[n_tasks] = p + 1
            acc = 0
    return n_pieces, n_tasks, n_cross


@njit(cache=True)
def _piece_residual(p, prow, pstart, u_start, u_mid, u_col, u_val, dtl, x, r, xh):
    """r -= (U + U^T) x within piece p (scatter in row order), xhat = (Dt + U_in) x."""
    for q_ in range(pstart[p], pstart[p + 1]):
        k = prow[q_]
        ku = np.uint64(k)  # unsigned: no wraparound test per access
        s = 0.0
        xk = x[ku]
        for a in range(u_start[k], u_mid[k]):
            j = np.uint64(u_col[a])
            s += u_val[a] * x[j]
            r[j] -= u_val[a] * xk
        r[ku] -= s
        xh[ku] = dtl[ku] * xk + s


@njit(cache=True)
def _piece_forward_setup(p, prow, pstart, u_start, u_mid, u_col, u_val, inv_dt, dtl, r, t, pv, e1,
                         e2):
    """rhat = (Dt+L_in)^-1 r and bhat (in t) in piece p; terms of rz and |bhat|^2."""
    for q_ in range(pstart[p], pstart[p + 1]):
        k = prow[q_]
        ku = np.uint64(k)  # unsigned: no wraparound test per access
        rk = r[ku] * inv_dt[ku]
        bk = t[ku] * inv_dt[ku]
        for a in range(u_start[k], u_mid[k]):
            j = np.uint64(u_col[a])
            r[j] -= u_val[a] * rk
            t[j] -= u_val[a] * bk
        r[ku] = rk
        pk = dtl[ku] * rk
        pv[ku] = pk
        e1[ku] = rk * pk
        e2[ku] = bk * dtl[ku] * bk


@njit(cache=True)
def _piece_backward(p, it, beta, prow, pstart, u_start, u_mid, u_col, u_val, inv_dt, dtl, kk, r,
                    pv, t, q):
    """p = Dt rhat + beta p, t = (Dt+U_in)^-1 p, q = p + (D - 2 Dt) t, rows of piece p down."""
    for q_ in range(pstart[p + 1] - 1, pstart[p] - 1, -1):
        k = prow[q_]
        ku = np.uint64(k)  # unsigned: no wraparound test per access
        pk = pv[ku] if it == 1 else dtl[ku] * r[ku] + beta * pv[ku]
        pv[ku] = pk
        s0 = pk
        s1 = 0.0
        a = u_start[k]
        e = u_mid[k]
        # the serial sweep's two partial sums: the same numbers for a whole body
        while a + 1 < e:
            s0 -= u_val[a] * t[np.uint64(u_col[a])]
            s1 -= u_val[a + 1] * t[np.uint64(u_col[a + 1])]
            a += 2
        if a < e:
            s0 -= u_val[a] * t[np.uint64(u_col[a])]
        tk = (s0 + s1) * inv_dt[ku]
        t[ku] = tk
        q[ku] = pk + kk[ku] * tk


@njit(cache=True)
def _piece_forward(p, prow, pstart, u_start, u_mid, u_col, u_val, inv_dt, pv, t, q, e1):
    """q <- (Dt+L_in)^-1 q + t = Ahat p in piece p; terms of p.q."""
    for q_ in range(pstart[p], pstart[p + 1]):
        k = prow[q_]
        ku = np.uint64(k)  # unsigned: no wraparound test per access
        yk = q[ku] * inv_dt[ku]
        for a in range(u_start[k], u_mid[k]):
            j = np.uint64(u_col[a])
            q[j] -= u_val[a] * yk
        qk = yk + t[ku]
        q[ku] = qk
        e1[ku] = pv[ku] * qk


@njit(cache=True)
def _piece_upper_solve(p, prow, pstart, u_start, u_mid, u_col, u_val, inv_dt, v, out):
    for q_ in range(pstart[p + 1] - 1, pstart[p] - 1, -1):
        k = prow[q_]
        ku = np.uint64(k)  # unsigned: no wraparound test per access
        s = v[ku]
        for a in range(u_start[k], u_mid[k]):
            j = np.uint64(u_col[a])
            s -= u_val[a] * out[j]
        out[ku] = s * inv_dt[ku]


@njit(parallel=True, cache=True)
def pcg_par(n_rows, u_start, u_mid, u_col, u_val, a_diag, b, x, omega, tol, max_iter, cg, prow, pstart,
            task_start, n_tasks, xa, xk, n_cross, e1, e2):
    """pressure.pcg on the pieces (see the module text); the same numbers when no
    body is split. Dot products are summed in row order, as pcg sums them."""
    dtl = cg[0]
    inv_dt = cg[1]
    kk = cg[2]
    r = cg[3]
    xh = cg[4]
    pv = cg[5]
    q = cg[6]
    t = cg[7]
    for k in prange(n_rows):
        dtl[k] = a_diag[k] / omega
        inv_dt[k] = omega / a_diag[k]
        kk[k] = a_diag[k] - 2.0 * dtl[k]
        r[k] = b[k] - a_diag[k] * x[k]
        t[k] = b[k]
    for task in prange(n_tasks):
        for p in range(task_start[task], task_start[task + 1]):
            _piece_residual(p, prow, pstart, u_start, u_mid, u_col, u_val, dtl, x, r, xh)
    for c in range(n_cross):  # couplings between pieces: in r, not in xhat
        a = xa[c]
        k = xk[c]
        j = u_col[a]
        r[k] -= u_val[a] * x[j]
        r[j] -= u_val[a] * x[k]
    for task in prange(n_tasks):
        for p in range(task_start[task], task_start[task + 1]):
            _piece_forward_setup(p, prow, pstart, u_start, u_mid, u_col, u_val, inv_dt, dtl, r, t,
                                 pv, e1, e2)
    rz = 0.0
    bnorm2 = 0.0
    for k in range(n_rows):
        rz += e1[k]
        bnorm2 += e2[k]
    lim2 = tol * tol * bnorm2
    its = 0
    if rz > lim2 and bnorm2 > 0.0:
        its = -1
        beta = 0.0
        for it in range(1, max_iter + 1):
            for task in prange(n_tasks):
                for p in range(task_start[task], task_start[task + 1]):
                    _piece_backward(p, it, beta, prow, pstart, u_start, u_mid, u_col, u_val,
                                    inv_dt, dtl, kk, r, pv, t, q)
            for c in range(n_cross):  # q += E t, E the couplings between pieces
                a = xa[c]
                k = xk[c]
                j = u_col[a]
                q[k] += u_val[a] * t[j]
                q[j] += u_val[a] * t[k]
            for task in prange(n_tasks):
                for p in range(task_start[task], task_start[task + 1]):
                    _piece_forward(p, prow, pstart, u_start, u_mid, u_col, u_val, inv_dt, pv, t, q,
                                   e1)
            pq = 0.0
            for k in range(n_rows):
                pq += e1[k]
            alpha = rz / pq
            for k in prange(n_rows):
                xh[k] += alpha * pv[k]
                r0 = r[k] - alpha * q[k]
                r[k] = r0
                e2[k] = r0 * dtl[k] * r0
            rz0 = 0.0
            rz1 = 0.0
            for k in range(0, n_rows - 1, 2):
                rz0 += e2[k]
                rz1 += e2[k + 1]
            if n_rows % 2:
                rz0 += e2[n_rows - 1]
            rz_new = rz0 + rz1
            if not np.isfinite(rz_new):
                return -2
            if rz_new <= lim2:
                its = it
                break
            beta = rz_new / rz
            rz = rz_new
    for task in prange(n_tasks):
        for p in range(task_start[task], task_start[task + 1]):
            _piece_upper_solve(p, prow, pstart, u_start, u_mid, u_col, u_val, inv_dt, xh, x)
    return its


@njit(parallel=True, cache=True)
def correct_par(cfg, pos, vel, n, order, cstart, cnbr, wpair, press, wall_d, wall_nx, wall_ny,
                wall_nz, wall_on, dvel, own, tstart, tpart):
    """pressure.correct in threaded sweeps, the same numbers.

    Sweep 1 (rows of the step's compact list, as pressure.correct reads
    them): each row's sums of P_j c_ij and c_ij into own[i], with
    c_ij = (r_j - r_i) w / r^2 of each interacting pair. Sweep 2
    (particles): what the particle receives as the later particle of a pair
    (-P_i c_ij, -c_ij, the minimum with P_i), recomputed from its slots'
    earlier particles (tpart) by the row's expressions at the positions of
    number_density_par (1/r the same bits as the compact list's), then its
    own row, in the serial order, into dvel; sweep 3 moves every particle by
    dvel (sweep 2 reads the neighbours' positions). A slot interacts at r*
    (0 < r < re, recomputed) exactly when its pair is in the compact list. In
    3D (cfg.dim == 3) own's slots 4 and 5 hold the row's S_z and C_z.
    """
    l0 = cfg.l0
    re = cfg.re_grad * l0
    inv_re = 1.0 / re
    re_n = cfg.re * l0  # number density's cut-off: the pairs interacting at r*
    re_n2 = re_n * re_n
    three = cfg.dim == 3
    coef = -cfg.dt / cfg.rho * float(cfg.dim) / cfg.n0_grad
    h = cfg.h_wall * l0
    dt = cfg.dt
    for s in prange(n):
        i = order[s]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2] if three else 0.0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for a in range(cstart[s], cstart[s + 1]):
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
            if three:
                ez = f * (pos[j, 2] - zi)
                sz += pj * ez
                cz += ez
        own[i, 0] = sx
        own[i, 1] = sy
        own[i, 2] = cx
        own[i, 3] = cy
        if three:
            own[i, 4] = sz
            own[i, 5] = cz
    for t in prange(n):
        j = order[t]
        xj = pos[j, 0]
        yj = pos[j, 1]
        zj = pos[j, 2] if three else 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        g3 = 0.0
        g4 = 0.0
        g5 = 0.0
        pm = press[j]
        for b in range(tstart[t], tstart[t + 1]):
            i = np.uint64(tpart[b])
            dx = xj - pos[i, 0]
            dy = yj - pos[i, 1]
            r2 = dx * dx + dy * dy
            dz = 0.0
            if three:
                dz = zj - pos[i, 2]
                r2 += dz * dz
            if not (r2 < re_n2 and r2 > 0.0):
                continue
            inv_r = 1.0 / r2 ** 0.5
            inside = inv_r > inv_re
            inv_r = inv_r if inside else inv_re
            pi = press[i]
            f = (re * inv_r - 1.0) * inv_r * inv_r
            ex = f * dx
            ey = f * dy
            g0 -= pi * ex
            g1 -= pi * ey
            g2 -= ex
            g3 -= ey
            if three:
                ez = f * dz
                g4 -= pi * ez
                g5 -= ez
            pm = min(pm, pi if inside else np.inf)
        for a in range(cstart[t], cstart[t + 1]):
            pm = min(pm, press[cnbr[a]] if wpair[a, 1] > inv_re else np.inf)
        g0 = g0 + own[j, 0]
        g1 = g1 + own[j, 1]
        g2 = g2 + own[j, 2]
        g3 = g3 + own[j, 3]
        dvel[j, 0] = coef * (g0 - pm * g2)
        dvel[j, 1] = coef * (g1 - pm * g3)
        if three:
            g4 = g4 + own[j, 4]
            g5 = g5 + own[j, 5]
            dvel[j, 2] = coef * (g4 - pm * g5)
    add_wall_push(n, h, dt, wall_d, wall_nx, wall_ny, wall_nz, wall_on, dvel)
    for i in prange(n):
        vel[i, 0] += dvel[i, 0]
        vel[i, 1] += dvel[i, 1]
        pos[i, 0] += dt * dvel[i, 0]
        pos[i, 1] += dt * dvel[i, 1]
        if three:
            vel[i, 2] += dvel[i, 2]
            pos[i, 2] += dt * dvel[i, 2]


@njit(parallel=True, cache=True)
def solve_pressure_par(cfg, n, n_rows, system, press, press_raw, counters, parent, pw, xa, xk,
                       split_min, n_tasks_target):
    """pressure.solve_pressure with pcg_par; system is the step's pressure.PoissonSystem, pw
    the threaded step's work (timestep.ParWork)."""
    u_start, u_col, u_val = system.u_start, system.u_col, system.u_val
    particle_of = system.particle_of
    x = system.x
    if n_rows == 0:
        for i in prange(n):
            press[i] = 0.0
            press_raw[i] = 0.0
        return True
    for k in prange(n_rows):
        x[k] = press_raw[particle_of[k]]  # warm start from the previous step
    n_pieces, n_tasks, n_cross = build_pieces(n_rows, particle_of, parent, u_start, u_col, split_min,
                                              n_tasks_target, pw.lab, pw.comp_of, pw.comp_size,
                                              pw.comp_seen, pw.piece_of, pw.prow, pw.pstart,
                                              pw.task_start, xa, xk, pw.u_mid)
    its = pcg_par(n_rows, u_start, pw.u_mid, u_col, u_val, system.a_diag, system.rhs, x,
                  cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter, system.cg, pw.prow, pw.pstart,
                  pw.task_start, n_tasks, xa, xk, n_cross, pw.terms[0], pw.terms[1])
    if its == -2:
        return False
    if its < 0:
        counters[6] += 1
        its = cfg.cg_max_iter
    counters[1] += its
    counters[2] += 1
    for i in prange(n):
        press[i] = 0.0
        press_raw[i] = 0.0
    for k in prange(n_rows):
        v = x[k]
        press_raw[particle_of[k]] = v
        if cfg.clamp_negative_pressure and v < 0.0:
            v = 0.0
        press[particle_of[k]] = v
    return True
