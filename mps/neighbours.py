"""Cell-list neighbour search into a Verlet list (CSR) with a skin.

One list serves every operator of a step: it holds all pairs closer than
re + skin, built from a cell grid of that size, and is rebuilt only when some
particle has moved more than skin/2 since the last build. Rows are filled in
a fixed order, so the same positions give the same list.

It is a half list in cell order. At a build the particles are sorted by cell
(`order[s]` is the particle of rank s); row s holds the neighbours of
order[s] that come later in that order. Every pair term of MPS is symmetric
(number density, the Poisson matrix) or antisymmetric (viscosity, surface
tension, collision, the gradient sums), so one evaluation per pair serves
both particles; with the Poisson rows numbered in the same order, the list's
pairs are exactly the matrix's upper triangle. Later ranks lie in the rest
of the own cell and in the four cells after it in key order (the one above,
and the column to the right), half the 3 x 3 stencil, so a build tests half
the candidates a full list would.

Loops over the list read: for s in range(n): i = order[s];
for a in range(start[s], start[s + 1]): j = nbr[a].
"""

import numpy as np
from numba import njit


@njit(cache=True)
def needs_rebuild(pos, n, ref_pos, skin):
    """True when the list built at ref_pos may miss a pair now within the cutoff.

    A pair distance changes by at most |D_i - c| + |D_j - c| for the
    displacements D since the build and any common vector c; with c the
    mean displacement the list stays valid while every |D_i - c| <= skin/2.
    So a droplet sliding as a whole never forces a rebuild, only its
    internal motion does.
    """
    if n == 0:
        return False
    cx = 0.0
    cy = 0.0
    for i in range(n):
        cx += pos[i, 0] - ref_pos[i, 0]
        cy += pos[i, 1] - ref_pos[i, 1]
    cx /= n
    cy /= n
    lim2 = 0.25 * skin * skin
    for i in range(n):
        dx = pos[i, 0] - ref_pos[i, 0] - cx
        dy = pos[i, 1] - ref_pos[i, 1] - cy
        if not dx * dx + dy * dy <= lim2:  # also true for NaN: rebuild and let the guard see it
            return True
    return False


@njit(cache=True)
def build_list(pos, n, cutoff, ref_pos, order, cell_keys, start, nbr):
    """Rebuild the neighbour list; returns the list array (grown if it had to be).

    order and cell_keys are work arrays of length >= n: order receives the
    particles in cell order, and start[s]:start[s+1] indexes in nbr the
    neighbours of order[s] of later rank (the half list).
    """
    if n == 0:
        start[0] = 0
        return nbr
    inv = 1.0 / cutoff
    cxmin = np.int64(1) << 62
    cymin = np.int64(1) << 62
    cymax = -(np.int64(1) << 62)
    for i in range(n):
        cx = np.int64(np.floor(pos[i, 0] * inv))
        cy = np.int64(np.floor(pos[i, 1] * inv))
        if cx < cxmin:
            cxmin = cx
        if cy < cymin:
            cymin = cy
        if cy > cymax:
            cymax = cy
    ny = cymax - cymin + 3  # one spare row on each side for the 3x3 stencil
    cap = np.int64(n)
    for i in range(n):
        cx = np.int64(np.floor(pos[i, 0] * inv)) - cxmin + 1
        cy = np.int64(np.floor(pos[i, 1] * inv)) - cymin + 1
        order[i] = (cx * ny + cy) * cap + i
    buf = order[:n]
    buf.sort()  # by cell, then by particle index: deterministic
    for s in range(n):
        cell_keys[s] = buf[s] // cap
        buf[s] = buf[s] % cap  # from here on order holds particle indices in cell order
    keys = cell_keys[:n]
    cut2 = cutoff * cutoff
    for i in range(n):
        ref_pos[i, 0] = pos[i, 0]
        ref_pos[i, 1] = pos[i, 1]
    cursor = 0
    key = np.int64(-1)
    own_end = 0
    right_lo = 0
    right_hi = 0
    for s in range(n):
        start[s] = cursor
        i = buf[s]
        if keys[s] != key:
            # ranges shared by every particle of this cell
            key = keys[s]
            own_end = np.searchsorted(keys, key + 2)      # own cell, then the one above
            right_lo = np.searchsorted(keys, key + ny - 1)  # right column, three cells
            right_hi = np.searchsorted(keys, key + ny + 2)
        need = (own_end - s - 1) + (right_hi - right_lo)
        if cursor + need > nbr.shape[0]:
            grown = np.empty(2 * nbr.shape[0] + need, dtype=nbr.dtype)
            grown[:cursor] = nbr[:cursor]
            nbr = grown
        xi = pos[i, 0]
        yi = pos[i, 1]
        for a in range(s + 1, own_end):
            # branch-free append: write always, advance only for a pair
            j = buf[a]
            dx = pos[np.uint64(j), 0] - xi
            dy = pos[np.uint64(j), 1] - yi
            nbr[cursor] = j
            cursor += dx * dx + dy * dy < cut2
        for a in range(right_lo, right_hi):
            j = buf[a]
            dx = pos[np.uint64(j), 0] - xi
            dy = pos[np.uint64(j), 1] - yi
            nbr[cursor] = j
            cursor += dx * dx + dy * dy < cut2
    start[n] = cursor
    return nbr


@njit(cache=True)
def transpose_list(n, order, start, nbr, rank, tstart, tpos):
    """The half list seen from its second particle, for the threaded step.

    The pairs whose later particle is order[t] get the slots
    tstart[t]:tstart[t+1] of a second, transposed list, in increasing list
    position a (the order in which the serial sweep adds them to that
    particle); tpos[a] is pair a's slot there. A threaded sweep writes each
    pair's terms for the later particle into its slot, then every particle
    reads its slots in order: the serial sums, with no two threads writing
    the same particle and no scattered reads. Built once per list build.
    """
    for s in range(n):
        rank[order[s]] = s
    for t in range(n + 1):
        tstart[t] = 0
    for a in range(start[n]):
        tstart[rank[nbr[a]] + 1] += 1
    for t in range(n):
        tstart[t + 1] += tstart[t]
    for a in range(start[n]):  # in increasing a: each particle's slots fill in serial order
        t = rank[nbr[a]]
        tpos[a] = tstart[t]
        tstart[t] += 1
    for t in range(n, 0, -1):  # the fill advanced every start by its count: shift back
        tstart[t] = tstart[t - 1]
    tstart[0] = 0
