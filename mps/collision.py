"""Collision model for pairs that come too close (MPS textbook, ref. [5]).

A pair closer than collision_distance * l0 and still approaching exchanges
an inelastic impulse along its line of centres (restitution e, equal masses):
each velocity changes by (1 + e)/2 of the normal approach speed. Velocities
of the previous sweep are used for every pair (order-independent), and each
position moves by dt times its velocity change, as in the textbook code.
"""

from numba import njit, prange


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
        for a in range(start[s], start[s + 1]):
            j = nbr[a]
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
def collide_par(cfg, pos, vel, n, order, start, nbr, dvel, pval, pvt, hit, hit_t, row_hits, tstart,
                tpos):
    """collide in two threaded sweeps, the same numbers.

    Sweep 1 (rows): each pair's impulse into pval[a] and hit[a], and into its
    transposed slot (pvt, hit_t at tpos[a]); sweep 2
    (particles): a particle's velocity change gathers, in the serial order,
    the impulses it receives as the later particle of a pair (+), then those
    of its own row (-). Pairs without an impulse are skipped, as in collide.
    In 3D (cfg.dim == 3) slot 2 of pval and pvt holds the impulse's z component.
    """
    dist = cfg.collision_distance * cfg.l0
    d2lim = dist * dist
    coef = 0.5 * (1.0 + cfg.restitution)
    three = cfg.dim == 3
    for s in prange(n):
        i = order[s]
        h = 0
        for a in range(start[s], start[s + 1]):
            j = nbr[a]
            hit[a] = False
            hit_t[tpos[a]] = False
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
                b = tpos[a]
                pval[a, 0] = jx
                pval[a, 1] = jy
                pvt[b, 0] = jx
                pvt[b, 1] = jy
                if three:
                    jz = coef * approach * ez
                    pval[a, 2] = jz
                    pvt[b, 2] = jz
                hit[a] = True
                hit_t[b] = True
                h += 1
        row_hits[s] = h
    for t in prange(n):
        i = order[t]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        for b in range(tstart[t], tstart[t + 1]):
            if hit_t[b]:
                gx += pvt[b, 0]
                gy += pvt[b, 1]
                if three:
                    gz += pvt[b, 2]
        for a in range(start[t], start[t + 1]):
            if hit[a]:
                gx -= pval[a, 0]
                gy -= pval[a, 1]
                if three:
                    gz -= pval[a, 2]
        dvel[i, 0] = gx
        dvel[i, 1] = gy
        if three:
            dvel[i, 2] = gz
    hits = 0
    for s in range(n):
        hits += row_hits[s]
    dt = cfg.dt
    for i in prange(n):
        vel[i, 0] += dvel[i, 0]
        vel[i, 1] += dvel[i, 1]
        if three:
            vel[i, 2] += dvel[i, 2]
        pos[i, 0] += dt * dvel[i, 0]
        pos[i, 1] += dt * dvel[i, 1]
        if three:
            pos[i, 2] += dt * dvel[i, 2]
    return hits
