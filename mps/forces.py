"""Explicit part of the step: viscosity, gravity, surface tension, wall terms.

Fluid-fluid terms use re = 3.1 l0: the MPS Laplacian for viscosity and
Kondo's potential force (eq. 7-9, 11). Wall terms come from the polygon wall
tables (eq. 12): wettability (Kondo with C_fs, eq. 10) and Hattori's
friction -gamma u_i with gamma = 4 d nu k Z(r_iw) / (lambda0 n0) (eq. 16).
"""

import numpy as np
from numba import njit, prange

from .blocks import block_buffer, block_capacity, block_end
from .neighbours import strip_bounds
from .wall import nearest_plane, nearest_wall, table_lookup


@njit(cache=True)
def wall_geometry(pos, n, segments, wall_d, wall_nx, wall_ny, wall_nz, wall_on):
    """Signed wall distance and normal of every particle: the nearest segment in 2D
    (positions (n, 2)), the nearest plane in 3D (positions (n, 3), segments then the
    planes of mps.wall.nearest_plane; wall_nz is written only in 3D).

    The dimension is tested once, outside the loops, and the loops call the wall
    functions directly: a test per particle, or a helper taking the arrays, made the
    2D loop 3-5 times slower (12-18 against 3.6 us for 452 particles). The threaded
    step calls wall_geometry_par."""
    if pos.shape[1] == 3:
        for i in range(n):
            d, nx, ny, nz, found = nearest_plane(pos[i, 0], pos[i, 1], pos[i, 2], segments)
            wall_d[i] = d
            wall_nx[i] = nx
            wall_ny[i] = ny
            wall_nz[i] = nz
            wall_on[i] = found
    else:
        for i in range(n):
            d, nx, ny, found = nearest_wall(pos[i, 0], pos[i, 1], segments)
            wall_d[i] = d
            wall_nx[i] = nx
            wall_ny[i] = ny
            wall_on[i] = found


@njit(parallel=True, cache=True)
def wall_geometry_par(pos, n, segments, wall_d, wall_nx, wall_ny, wall_nz, wall_on):
    """wall_geometry on threads (a particle's wall is its own: the same numbers). Serial, the
    two calls of a step cost 80 us at 10^4 particles, 85-145 us in the threaded step, whose
    other phases leave half the positions in the other core's cache."""
    if pos.shape[1] == 3:
        for i in prange(n):
            d, nx, ny, nz, found = nearest_plane(pos[i, 0], pos[i, 1], pos[i, 2], segments)
            wall_d[i] = d
            wall_nx[i] = nx
            wall_ny[i] = ny
            wall_nz[i] = nz
            wall_on[i] = found
    else:
        for i in prange(n):
            d, nx, ny, found = nearest_wall(pos[i, 0], pos[i, 1], segments)
            wall_d[i] = d
            wall_nx[i] = nx
            wall_ny[i] = ny
            wall_on[i] = found


@njit(cache=True)
def _gather_differences(pos, vel, order, start, nbr, s0, s1, three, b):
    """Block rows s0..s1-1 into b (mps/blocks.py): entry a at a - start[s0] holds
    x_i - x_j, y_i - y_j, u_j - u_i, v_j - v_i (and z_i - z_j, w_j - w_i in rows 4, 5)."""
    a0 = np.uint64(start[s0])
    for s in range(s0, s1):
        i = order[s]
        xi = pos[i, 0]
        yi = pos[i, 1]
        uxi = vel[i, 0]
        uyi = vel[i, 1]
        zi = pos[i, 2] if three else 0.0
        uzi = vel[i, 2] if three else 0.0
        for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
            j = np.uint64(nbr[a])  # unsigned: no wraparound test per access
            k = a - a0
            b[0, k] = xi - pos[j, 0]
            b[1, k] = yi - pos[j, 1]
            b[2, k] = vel[j, 0] - uxi
            b[3, k] = vel[j, 1] - uyi
            if three:
                b[4, k] = zi - pos[j, 2]
                b[5, k] = vel[j, 2] - uzi


@njit(cache=True, error_model="numpy")
def _pair_terms(cnt, re, l0, c_ff, three, b):
    """The pair terms of cnt entries, vectorised (mps/blocks.py): b holds per entry dx, dy,
    du, dv (and dz, dw in rows 4, 5 in 3D), with dx = x_i - x_j and du = u_j - u_i; they are
    replaced by f dx, f dy, w du, w dv (f dz, w dw): Kondo's force (eq. 9) and the viscous
    Laplacian's term (eq. 7). The expressions of the one-loop form, so the same bits."""
    re2 = re * re
    if three:
        for k in range(cnt):
            dx = b[0, k]
            dy = b[1, k]
            dz = b[4, k]
            r2 = dx * dx + dy * dy
            r2 += dz * dz
            # Branch-free cut-off: a pair outside (0, re) is evaluated at r = re,
            # where the weight and the potential force both vanish.
            inside = (r2 < re2) & (r2 > 0.0)
            r = r2 ** 0.5 if inside else re   # a select, not a branch
            inv_r = 1.0 / r
            w = re * inv_r - 1.0
            f = c_ff * (r - l0) * (r - re) * inv_r
            b[0, k] = f * dx
            b[1, k] = f * dy
            b[4, k] = f * dz
            b[2, k] = w * b[2, k]
            b[3, k] = w * b[3, k]
            b[5, k] = w * b[5, k]
    else:
        for k in range(cnt):
            dx = b[0, k]
            dy = b[1, k]
            r2 = dx * dx + dy * dy
            inside = (r2 < re2) & (r2 > 0.0)
            r = r2 ** 0.5 if inside else re
            inv_r = 1.0 / r
            w = re * inv_r - 1.0
            f = c_ff * (r - l0) * (r - re) * inv_r
            b[0, k] = f * dx
            b[1, k] = f * dy
            b[2, k] = w * b[2, k]
            b[3, k] = w * b[3, k]


@njit(cache=True)
def pair_forces(cfg, pos, vel, n, order, start, nbr, pair_sums, blk=None):
    """Fluid pair terms: the viscous Laplacian sums and Kondo's potential force.

    Both pair terms are antisymmetric, so each pair
    of the half list is evaluated once and added to i and subtracted from j;
    pair_sums is a work array (n, 4) for the viscous and the potential sums (one
    cache line per particle for the scatter). In 3D (cfg.dim == 3) pair_sums is
    (n, 6): slots 4 and 5 hold the z components (viscous, potential), each sum
    the 2D expression with its z term added last. By blocks of rows (mps/blocks.py):
    gather the differences, compute the terms vectorised, scatter in the list's order;
    blk (optional) a (6, PAIR_BLOCK) work array for the block (else one is allocated).
    """
    l0 = cfg.l0
    re = cfg.re * l0
    c_ff = cfg.c_ff
    three = cfg.dim == 3
    for i in range(n):
        for c in range(pair_sums.shape[1]):
            pair_sums[i, c] = 0.0
    cap = block_capacity(0, n, start)
    b = block_buffer(blk, 6 if three else 4, cap)
    s0 = 0
    while s0 < n:
        s1 = block_end(start, s0, n, cap)
        a0 = np.uint64(start[s0])
        _gather_differences(pos, vel, order, start, nbr, s0, s1, three, b)
        _pair_terms(np.uint64(start[s1]) - a0, re, l0, c_ff, three, b)
        # the sums, in the list's order
        for s in range(s0, s1):
            i = order[s]
            lap_x = 0.0
            lap_y = 0.0
            lap_z = 0.0
            fx = 0.0
            fy = 0.0
            fz = 0.0
            for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
                j = np.uint64(nbr[a])
                k = a - a0
                vx = b[2, k]
                vy = b[3, k]
                lap_x += vx
                lap_y += vy
                pair_sums[j, 0] -= vx
                pair_sums[j, 1] -= vy
                gx = b[0, k]
                gy = b[1, k]
                fx += gx
                fy += gy
                pair_sums[j, 2] -= gx
                pair_sums[j, 3] -= gy
                if three:
                    vz = b[5, k]
                    lap_z += vz
                    pair_sums[j, 4] -= vz
                    gz = b[4, k]
                    fz += gz
                    pair_sums[j, 5] -= gz
            pair_sums[i, 0] += lap_x
            pair_sums[i, 1] += lap_y
            pair_sums[i, 2] += fx
            pair_sums[i, 3] += fy
            if three:
                pair_sums[i, 4] += lap_z
                pair_sums[i, 5] += fz
        s0 = s1


@njit(cache=True)
def wall_forces(cfg, n, wall_d, wall_nx, wall_ny, wall_nz, wall_on, z_tab, fwet_tab, pair_sums, fric,
                acc, gamma):
    """Acceleration of every particle from the pair sums, gravity and the wall tables.

    Wall terms (eq. 12) come from the tables: wettability along the normal and
    gamma[i] = fric[i] Z(r_iw), the wall friction rate (1/s; fric[i] from mps/roughness.py),
    which the caller applies explicitly or implicitly. The viscous coefficient is
    2 d nu / (lambda0 n0); in 3D the z components come from pair_sums' slots 4, 5,
    gravity's gz and the wall normal's wall_nz.
    """
    l0 = cfg.l0
    three = cfg.dim == 3
    visc_coef = cfg.nu * 2.0 * float(cfg.dim) / (cfg.lambda0 * cfg.n0)
    inv_m = 1.0 / cfg.mass
    for i in range(n):
        ax = visc_coef * pair_sums[i, 0] + cfg.gx + pair_sums[i, 2] * inv_m
        ay = visc_coef * pair_sums[i, 1] + cfg.gy + pair_sums[i, 3] * inv_m
        az = 0.0
        if three:
            az = visc_coef * pair_sums[i, 4] + cfg.gz + pair_sums[i, 5] * inv_m
        g_i = 0.0
        if wall_on[i]:
            d = wall_d[i] / l0
            if d < cfg.re:
                z = table_lookup(z_tab, cfg.table_r0, cfg.table_dr, d)
                fw = cfg.c_fs * l0 * l0 * table_lookup(fwet_tab, cfg.table_r0, cfg.table_dr, d)
                ax += fw * wall_nx[i] * inv_m
                ay += fw * wall_ny[i] * inv_m
                if three:
                    az += fw * wall_nz[i] * inv_m
                g_i = fric[i] * z
        acc[i, 0] = ax
        acc[i, 1] = ay
        if three:
            acc[i, 2] = az
        gamma[i] = g_i


@njit(cache=True)
def provisional_update(cfg, pos, vel, n, acc, gamma):
    """u* and r* (semi-implicit Euler); friction explicit or implicit.

    Implicit: u* = (u + dt a) / (1 + dt gamma), unconditionally stable and
    monotone for any k dt; explicit: u* = u + dt (a - gamma u), stable only
    for dt gamma < 2 (and without sign flips for dt gamma < 1).
    """
    dt = cfg.dt
    dim = cfg.dim
    if dim == 2:
        # 2D written out (the same expressions as the loop over c below, so the same
        # bits): a loop over two components cost about 2 us a step on the reference droplet
        implicit = cfg.implicit_friction
        for i in range(n):
            if implicit:
                s = 1.0 / (1.0 + dt * gamma[i])
                vel[i, 0] = (vel[i, 0] + dt * acc[i, 0]) * s
                vel[i, 1] = (vel[i, 1] + dt * acc[i, 1]) * s
            else:
                vel[i, 0] += dt * (acc[i, 0] - gamma[i] * vel[i, 0])
                vel[i, 1] += dt * (acc[i, 1] - gamma[i] * vel[i, 1])
            pos[i, 0] += dt * vel[i, 0]
            pos[i, 1] += dt * vel[i, 1]
        return
    for i in range(n):
        if cfg.implicit_friction:
            s = 1.0 / (1.0 + dt * gamma[i])
            for c in range(dim):
                vel[i, c] = (vel[i, c] + dt * acc[i, c]) * s
        else:
            for c in range(dim):
                vel[i, c] += dt * (acc[i, c] - gamma[i] * vel[i, c])
        for c in range(dim):
            pos[i, c] += dt * vel[i, c]


# ---- The threaded step's versions (timestep.step_par). Each gives bit for bit what
# the serial function above gives: a particle's sums are added in the serial order. In 3D
# (cfg.dim == 3, or pos.shape[1] == 3 where no Config is passed) the z terms come beside the
# 2D ones, as in the serial functions; the pair arrays are then 6 wide (timestep.make_par_work).


@njit(parallel=True, cache=True)
def pair_forces_par(cfg, pos, vel, n, order, start, nbr, pair_sums, acc, rank, bstart, bsrc,
                    n_strips):
    """pair_forces on threads, the same numbers: the ranks (the list's cell order) cut
    into strips, one a thread.

    A particle receives its pairs' terms from earlier rows only (the half list
    holds each pair in its earlier particle's row), and the serial sweep adds
    them in row order, then the particle's own row: (0 - t_1 - t_2 ...) + own.
    Within a strip that is the serial sweep itself, except that a term for a
    particle of a later strip is left to that strip. Before its sweep, a strip
    starts each of its particles with the terms from earlier strips' rows, its
    boundary pairs (neighbours.boundary_list, built for these n_strips: in row
    order), recomputed from the pair's earlier particle by the row's own
    expressions (the same bits). Only pairs across a strip boundary are
    computed twice; the numbers do not depend on the strips. In 3D slots 4 and
    5 of pair_sums hold the z terms (viscous, potential). The sums are made in
    acc (c, 6) by rank, so that each strip writes its own block of memory (by
    particle, strips interleave within cache lines), then copied to pair_sums.
    """
    l0 = cfg.l0
    re = cfg.re * l0
    re2 = re * re
    c_ff = cfg.c_ff
    three = cfg.dim == 3
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for t in range(lo, hi):  # terms from earlier strips' rows, in row order
            j = order[t]
            g0 = 0.0
            g1 = 0.0
            g2 = 0.0
            g3 = 0.0
            g4 = 0.0
            g5 = 0.0
            for b in range(np.uint64(bstart[t]), np.uint64(bstart[t + 1])):
                i = np.uint64(bsrc[b])
                dx = pos[i, 0] - pos[j, 0]
                dy = pos[i, 1] - pos[j, 1]
                r2 = dx * dx + dy * dy
                dz = 0.0
                if three:
                    dz = pos[i, 2] - pos[j, 2]
                    r2 += dz * dz
                inside = r2 < re2 and r2 > 0.0
                r = r2 ** 0.5 if inside else re
                inv_r = 1.0 / r
                w = re * inv_r - 1.0
                g0 -= w * (vel[j, 0] - vel[i, 0])
                g1 -= w * (vel[j, 1] - vel[i, 1])
                f = c_ff * (r - l0) * (r - re) * inv_r
                g2 -= f * dx
                g3 -= f * dy
                if three:
                    g4 -= w * (vel[j, 2] - vel[i, 2])
                    g5 -= f * dz
            acc[t, 0] = g0
            acc[t, 1] = g1
            acc[t, 2] = g2
            acc[t, 3] = g3
            if three:
                acc[t, 4] = g4
                acc[t, 5] = g5
        cap = block_capacity(lo, hi, start)  # the serial sweep's blocks, within the strip
        blk = np.empty((6 if three else 4, cap))
        s0 = lo
        while s0 < hi:
            s1 = block_end(start, s0, hi, cap)
            a0 = np.uint64(start[s0])
            _gather_differences(pos, vel, order, start, nbr, s0, s1, three, blk)
            _pair_terms(np.uint64(start[s1]) - a0, re, l0, c_ff, three, blk)
            for s in range(s0, s1):
                lap_x = 0.0
                lap_y = 0.0
                lap_z = 0.0
                fx = 0.0
                fy = 0.0
                fz = 0.0
                for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
                    j = np.uint64(nbr[a])
                    k = a - a0
                    vx = blk[2, k]
                    vy = blk[3, k]
                    lap_x += vx
                    lap_y += vy
                    fdx = blk[0, k]
                    fdy = blk[1, k]
                    fx += fdx
                    fy += fdy
                    vz = 0.0
                    fdz = 0.0
                    if three:
                        vz = blk[5, k]
                        fdz = blk[4, k]
                        lap_z += vz
                        fz += fdz
                    tj = rank[j]
                    if tj < hi:
                        acc[tj, 0] -= vx
                        acc[tj, 1] -= vy
                        acc[tj, 2] -= fdx
                        acc[tj, 3] -= fdy
                        if three:
                            acc[tj, 4] -= vz
                            acc[tj, 5] -= fdz
                acc[s, 0] += lap_x
                acc[s, 1] += lap_y
                acc[s, 2] += fx
                acc[s, 3] += fy
                if three:
                    acc[s, 4] += lap_z
                    acc[s, 5] += fz
            s0 = s1
    w = pair_sums.shape[1]
    for i in prange(n):  # by particle: each thread writes its own block of pair_sums
        t = rank[i]
        for c in range(w):
            pair_sums[i, c] = acc[t, c]


@njit(parallel=True, cache=True)
def wall_forces_update_par(cfg, pos, vel, n, wall_d, wall_nx, wall_ny, wall_nz, wall_on, z_tab,
                           fwet_tab, pair_sums, fric, acc, gamma):
    """wall_forces then provisional_update, one threaded sweep (each particle alone)."""
    l0 = cfg.l0
    three = cfg.dim == 3
    visc_coef = cfg.nu * 2.0 * float(cfg.dim) / (cfg.lambda0 * cfg.n0)
    inv_m = 1.0 / cfg.mass
    dt = cfg.dt
    for i in prange(n):
        ax = visc_coef * pair_sums[i, 0] + cfg.gx + pair_sums[i, 2] * inv_m
        ay = visc_coef * pair_sums[i, 1] + cfg.gy + pair_sums[i, 3] * inv_m
        az = 0.0
        if three:
            az = visc_coef * pair_sums[i, 4] + cfg.gz + pair_sums[i, 5] * inv_m
        g_i = 0.0
        if wall_on[i]:
            d = wall_d[i] / l0
            if d < cfg.re:
                z = table_lookup(z_tab, cfg.table_r0, cfg.table_dr, d)
                fw = cfg.c_fs * l0 * l0 * table_lookup(fwet_tab, cfg.table_r0, cfg.table_dr, d)
                ax += fw * wall_nx[i] * inv_m
                ay += fw * wall_ny[i] * inv_m
                if three:
                    az += fw * wall_nz[i] * inv_m
                g_i = fric[i] * z
        acc[i, 0] = ax
        acc[i, 1] = ay
        if three:
            acc[i, 2] = az
        gamma[i] = g_i
        if cfg.implicit_friction:
            sc = 1.0 / (1.0 + dt * g_i)
            vel[i, 0] = (vel[i, 0] + dt * ax) * sc
            vel[i, 1] = (vel[i, 1] + dt * ay) * sc
            if three:
                vel[i, 2] = (vel[i, 2] + dt * az) * sc
        else:
            vel[i, 0] += dt * (ax - g_i * vel[i, 0])
            vel[i, 1] += dt * (ay - g_i * vel[i, 1])
            if three:
                vel[i, 2] += dt * (az - g_i * vel[i, 2])
        pos[i, 0] += dt * vel[i, 0]
        pos[i, 1] += dt * vel[i, 1]
        if three:
            pos[i, 2] += dt * vel[i, 2]
