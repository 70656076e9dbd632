"""Collision model for pairs that come too close (MPS textbook, ref. [5]).

A pair closer than collision_distance * l0 and still approaching exchanges
an inelastic impulse along its line of centres (restitution e, equal masses):
each velocity changes by (1 + e)/2 of the normal approach speed. Velocities
of the previous sweep are used for every pair (order-independent), and each
position moves by dt times its velocity change, as in the textbook code.
"""

import numpy as np
from numba import njit, prange

from .neighbours import strip_bounds


@njit(cache=True)
def collide(cfg, pos, vel, n, order, start, nbr, dvel):
    """Apply the collision impulses in place; returns the number of pairs hit.

    start/nbr is the half list (each pair once). In 3D (cfg.dim == 3) the line of
    centres has a z component, added last to r^2 and to the approach speed.
    """
    dist = cfg.collision_distance * cfg.l0
    d2lim = dist * dist
    coef = 0.5 * (1.0 + cfg.restitution)
    hits = 0
    dim = cfg.dim
    three = dim == 3
    for i in range(n):
        for c in range(dim):
            dvel[i, c] = 0.0
    for s in range(n):
        i = order[s]
        for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
            j = np.uint64(nbr[a])  # unsigned: no wraparound test per access
            dx = pos[j, 0] - pos[i, 0]
            dy = pos[j, 1] - pos[i, 1]
            r2 = dx * dx + dy * dy
            dz = 0.0
            if three:
                dz = pos[j, 2] - pos[i, 2]
                r2 += dz * dz
            if r2 >= d2lim or r2 == 0.0:
                continue
            r = r2 ** 0.5
            ex = dx / r
            ey = dy / r
            approach = (vel[i, 0] - vel[j, 0]) * ex + (vel[i, 1] - vel[j, 1]) * ey
            ez = 0.0
            if three:
                ez = dz / r
                approach += (vel[i, 2] - vel[j, 2]) * ez
            if approach > 0.0:
                # equal and opposite: the half list holds each pair once
                jx = coef * approach * ex
                jy = coef * approach * ey
                dvel[i, 0] -= jx
                dvel[i, 1] -= jy
                dvel[j, 0] += jx
                dvel[j, 1] += jy
                if three:
                    jz = coef * approach * ez
                    dvel[i, 2] -= jz
                    dvel[j, 2] += jz
                hits += 1
    dt = cfg.dt
    for i in range(n):
        for c in range(dim):
            vel[i, c] += dvel[i, c]
        for c in range(dim):
            pos[i, c] += dt * dvel[i, c]
    return hits


@njit(parallel=True, cache=True)
def collide_par(cfg, pos, vel, n, order, start, nbr, row_hits, acc, rank, bstart, bsrc, n_strips):
    """collide on threads, the same numbers: a strip of ranks a thread
    (forces.pair_forces_par says how). Within its strip a thread runs the
    serial sweep, each particle started with the impulses it receives from
    earlier strips' rows (its boundary pairs, recomputed by the row's
    expressions), an impulse for a later strip's particle left to that strip;
    the velocities and positions change after every strip is done, as in
    collide. The changes are summed in acc by rank (each strip its own block of
    memory), then applied. In 3D (cfg.dim == 3) the impulse has its z
    component."""
    dist = cfg.collision_distance * cfg.l0
    d2lim = dist * dist
    coef = 0.5 * (1.0 + cfg.restitution)
    three = cfg.dim == 3
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for t in range(lo, hi):
            j = order[t]
            gx = 0.0
            gy = 0.0
            gz = 0.0
            for b in range(np.uint64(bstart[t]), np.uint64(bstart[t + 1])):
                i = np.uint64(bsrc[b])
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                r2 = dx * dx + dy * dy
                dz = 0.0
                if three:
                    dz = pos[j, 2] - pos[i, 2]
                    r2 += dz * dz
                if r2 >= d2lim or r2 == 0.0:
                    continue
                r = r2 ** 0.5
                ex = dx / r
                ey = dy / r
                approach = (vel[i, 0] - vel[j, 0]) * ex + (vel[i, 1] - vel[j, 1]) * ey
                ez = 0.0
                if three:
                    ez = dz / r
                    approach += (vel[i, 2] - vel[j, 2]) * ez
                if approach > 0.0:
                    gx += coef * approach * ex
                    gy += coef * approach * ey
                    if three:
                        gz += coef * approach * ez
            acc[t, 0] = gx
            acc[t, 1] = gy
            if three:
                acc[t, 2] = gz
        for s in range(lo, hi):
            i = order[s]
            h = 0
            for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
                j = np.uint64(nbr[a])
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                r2 = dx * dx + dy * dy
                dz = 0.0
                if three:
                    dz = pos[j, 2] - pos[i, 2]
                    r2 += dz * dz
                if r2 >= d2lim or r2 == 0.0:
                    continue
                r = r2 ** 0.5
                ex = dx / r
                ey = dy / r
                approach = (vel[i, 0] - vel[j, 0]) * ex + (vel[i, 1] - vel[j, 1]) * ey
                ez = 0.0
                if three:
                    ez = dz / r
                    approach += (vel[i, 2] - vel[j, 2]) * ez
                if approach > 0.0:
                    jx = coef * approach * ex
                    jy = coef * approach * ey
                    acc[s, 0] -= jx
                    acc[s, 1] -= jy
                    tj = rank[j]
                    in_strip = tj < hi
                    if in_strip:
                        acc[tj, 0] += jx
                        acc[tj, 1] += jy
                    if three:
                        jz = coef * approach * ez
                        acc[s, 2] -= jz
                        if in_strip:
                            acc[tj, 2] += jz
                    h += 1
            row_hits[s] = h
    hits = 0
    for s in range(n):
        hits += row_hits[s]
    dt = cfg.dt
    for i in prange(n):  # by particle: each thread writes its own block of vel and pos
        t = rank[i]
        vel[i, 0] += acc[t, 0]
        vel[i, 1] += acc[t, 1]
        if three:
            vel[i, 2] += acc[t, 2]
        pos[i, 0] += dt * acc[t, 0]
        pos[i, 1] += dt * acc[t, 1]
        if three:
            pos[i, 2] += dt * acc[t, 2]
    return hits
