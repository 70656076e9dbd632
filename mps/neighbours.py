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

In 3D (positions (n, 3)) the cells are cubes, keyed (cx, cy, cz) in that order, and the
later ranks lie in the rest of the own cell, the one after it, and thirteen of the 26
neighbour cells in four runs of three consecutive keys (build_list says which): the
same half stencil, one dimension up.

Loops over the list read: for s in range(n): i = order[s];
for a in range(start[s], start[s + 1]): j = nbr[a].
"""

import numpy as np
from numba import njit, prange

from .buckets import counting_sort

# The cell sort is a counting sort while the cell grid has at most this many cells a
# particle (a droplet's box, a flow's slope), else a comparison sort: the same order.
COUNTING_SORT_CELLS_PER_PARTICLE = 8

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
    three = pos.shape[1] == 3
    cx = 0.0
    cy = 0.0
    cz = 0.0
    for i in range(n):
        cx += pos[i, 0] - ref_pos[i, 0]
        cy += pos[i, 1] - ref_pos[i, 1]
        if three:
            cz += pos[i, 2] - ref_pos[i, 2]
    cx /= n
    cy /= n
    cz /= n
    lim2 = 0.25 * skin * skin
    for i in range(n):
        dx = pos[i, 0] - ref_pos[i, 0] - cx
        dy = pos[i, 1] - ref_pos[i, 1] - cy
        d2 = dx * dx + dy * dy
        if three:
            dz = pos[i, 2] - ref_pos[i, 2] - cz
            d2 += dz * dz
        if not d2 <= lim2:  # also true for NaN: rebuild and let the guard see it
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
    offs, n_runs = _sort_by_cell(pos, n, cutoff, ref_pos, order, cell_keys, start)
    nbr, cursor = _fill_rows(pos, cell_keys[:n], order[:n], offs, n_runs, cutoff * cutoff, 0, n,
                             start, nbr, 0, True)
    start[n] = cursor
    return nbr


@njit(parallel=True, cache=True)
def build_list_par(pos, n, cutoff, ref_pos, order, cell_keys, start, nbr, scratch, n_strips):
    """build_list with its rows filled on n_strips threads, the same list bit for bit.

    The cell sort is serial; the rows are cut into strips of consecutive ranks
    (strip_bounds), the first filled into nbr, each later one into a row of
    scratch ((>= n_strips - 1, m) ints, or a new one when too small), then
    copied after the strips before it. When a strip may not fit its row,
    the whole list is built again by build_list (which grows it)."""
    if n == 0 or n_strips < 2:
        return build_list(pos, n, cutoff, ref_pos, order, cell_keys, start, nbr)
    offs, n_runs = _sort_by_cell(pos, n, cutoff, ref_pos, order, cell_keys, start)
    keys = cell_keys[:n]
    buf = order[:n]
    cut2 = cutoff * cutoff
    m = nbr.shape[0]
    if scratch.shape[0] < n_strips - 1 or scratch.shape[1] < m:
        scratch = np.empty((n_strips - 1, m), np.int64)
    ends = np.zeros(n_strips, np.int64)
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        if strip == 0:
            _, c = _fill_rows(pos, keys, buf, offs, n_runs, cut2, lo, hi, start, nbr, 0, False)
        else:
            _, c = _fill_rows(pos, keys, buf, offs, n_runs, cut2, lo, hi, start, scratch[strip - 1],
                              0, False)
        ends[strip] = c
    total = 0
    for strip in range(n_strips):
        if ends[strip] < 0:
            return build_list(pos, n, cutoff, ref_pos, order, cell_keys, start, nbr)
        total += ends[strip]
    if total > m:
        grown = np.empty(2 * m + total, dtype=nbr.dtype)
        grown[:ends[0]] = nbr[:ends[0]]
        nbr = grown
    for part in prange(n_strips):
        # each later strip's rows moved after the strips before it, every strip's copy shared
        # by all threads (a copy a strip would leave one thread the whole copy of two strips)
        off = ends[0]
        for strip in range(1, n_strips):
            lo, hi = strip_bounds(n, n_strips, strip)
            r_lo, r_hi = strip_bounds(hi - lo, n_strips, part)
            for s in range(lo + r_lo, lo + r_hi):
                start[s] += off
            a_lo, a_hi = strip_bounds(ends[strip], n_strips, part)
            row = scratch[strip - 1]
            for a in range(a_lo, a_hi):
                nbr[off + a] = row[a]
            off += ends[strip]
    start[n] = total
    return nbr


@njit(cache=True)
def _sort_by_cell(pos, n, cutoff, ref_pos, order, cell_keys, start):
    """build_list's first half: order[:n] the particles by cell, then by index, cell_keys[:n]
    their cells' keys, ref_pos the positions now. Returns (offs, n_runs): the runs of
    cells of the half stencil (below). n >= 1."""
    three = pos.shape[1] == 3
    inv = 1.0 / cutoff
    cxmin = np.int64(1) << 62
    cxmax = -(np.int64(1) << 62)
    cymin = np.int64(1) << 62
    cymax = -(np.int64(1) << 62)
    czmin = np.int64(1) << 62
    czmax = -(np.int64(1) << 62)
    for i in range(n):
        cx = np.int64(np.floor(pos[i, 0] * inv))
        cy = np.int64(np.floor(pos[i, 1] * inv))
        if cx < cxmin:
            cxmin = cx
        if cx > cxmax:
            cxmax = cx
        if cy < cymin:
            cymin = cy
        if cy > cymax:
            cymax = cy
        if three:
            cz = np.int64(np.floor(pos[i, 2] * inv))
            if cz < czmin:
                czmin = cz
            if cz > czmax:
                czmax = cz
    ny = cymax - cymin + 3  # one spare row on each side for the 3x3 stencil
    nz = czmax - czmin + 3 if three else np.int64(1)  # 3D: one spare layer each side too
    n_cells = (cxmax - cxmin + 3) * ny * nz
    for i in range(n):  # each particle's cell key; start: scratch here, the rows' starts later
        cx = np.int64(np.floor(pos[i, 0] * inv)) - cxmin + 1
        cy = np.int64(np.floor(pos[i, 1] * inv)) - cymin + 1
        if three:
            cz = np.int64(np.floor(pos[i, 2] * inv)) - czmin + 1
            start[i] = (cx * ny + cy) * nz + cz
        else:
            start[i] = cx * ny + cy
    if n_cells <= COUNTING_SORT_CELLS_PER_PARTICLE * n:
        # counting sort by cell, particles of a cell in index order: the order the comparison
        # sort below gives, in O(n + cells) (a flow's list: 0.43 ms sorting 8,300 particles)
        counting_sort(start, n, n_cells, np.empty(n_cells + 1, np.int64),
                      np.empty(n_cells, np.int64), order)
    else:
        buf = order[:n]
        for i in range(n):
            buf[i] = start[i] * n + i
        buf.sort()  # by cell, then by particle index: deterministic
        for s in range(n):
            buf[s] = buf[s] % n  # from here on order holds particle indices in cell order
    for s in range(n):
        cell_keys[s] = start[order[s]]
    for i in range(n):
        ref_pos[i, 0] = pos[i, 0]
        ref_pos[i, 1] = pos[i, 1]
        if three:
            ref_pos[i, 2] = pos[i, 2]
    # The later half of the stencil beyond the own range (own cell, then the next one in
    # key order), as runs of three consecutive keys starting at key + off[r]:
    # 2D: the right column (cx + 1, cy - 1..cy + 1);
    # 3D: (cx, cy + 1, cz - 1..cz + 1), then (cx + 1, cy + dy, cz - 1..cz + 1), dy = -1, 0, 1:
    # 1 + 3 + 9 of the 26 neighbour cells, half the 3 x 3 x 3 stencil.
    n_runs = 4 if three else 1
    offs = np.empty(4, np.int64)
    if three:
        offs[0] = nz - 1
        offs[1] = ny * nz - nz - 1
        offs[2] = ny * nz - 1
        offs[3] = ny * nz + nz - 1
    else:
        offs[0] = ny - 1
    return offs, n_runs


@njit(cache=True)
def _fill_rows(pos, keys, buf, offs, n_runs, cut2, s_lo, s_hi, start, nbr, cursor, grow):
    """build_list's second half for ranks s_lo:s_hi, written from nbr[cursor] on (start[s]:
    each row's first entry). Returns (nbr, cursor after the rows): nbr grown if it had to
    be, or, with grow False, (nbr, -1) when the rows may not fit."""
    three = pos.shape[1] == 3
    lo = np.zeros(4, np.int64)
    hi = np.zeros(4, np.int64)
    key = np.int64(-1)
    own_end = 0
    for s in range(s_lo, s_hi):
        start[s] = cursor
        i = buf[s]
        if keys[s] != key:
            # ranges shared by every particle of this cell
            key = keys[s]
            own_end = np.searchsorted(keys, key + 2)      # own cell, then the next one
            for r in range(n_runs):
                lo[r] = np.searchsorted(keys, key + offs[r])
                hi[r] = np.searchsorted(keys, key + offs[r] + 3)
        need = own_end - s - 1
        for r in range(n_runs):
            need += hi[r] - lo[r]
        if cursor + need > nbr.shape[0]:
            if not grow:
                return nbr, np.int64(-1)
            grown = np.empty(2 * nbr.shape[0] + need, dtype=nbr.dtype)
            grown[:cursor] = nbr[:cursor]
            nbr = grown
        xi = pos[i, 0]
        yi = pos[i, 1]
        if three:
            zi = pos[i, 2]
            for a in range(np.uint64(s + 1), np.uint64(own_end)):
                j = buf[a]
                dx = pos[np.uint64(j), 0] - xi
                dy = pos[np.uint64(j), 1] - yi
                dz = pos[np.uint64(j), 2] - zi
                nbr[cursor] = j
                cursor += dx * dx + dy * dy + dz * dz < cut2
            for r in range(n_runs):
                for a in range(np.uint64(lo[r]), np.uint64(hi[r])):
                    j = buf[a]
                    dx = pos[np.uint64(j), 0] - xi
                    dy = pos[np.uint64(j), 1] - yi
                    dz = pos[np.uint64(j), 2] - zi
                    nbr[cursor] = j
                    cursor += dx * dx + dy * dy + dz * dz < cut2
            continue
        for a in range(np.uint64(s + 1), np.uint64(own_end)):
            # branch-free append: write always, advance only for a pair (a unsigned: no
            # wraparound test on buf[a], as in the pair loops, pressure.py)
            j = buf[a]
            dx = pos[np.uint64(j), 0] - xi
            dy = pos[np.uint64(j), 1] - yi
            nbr[cursor] = j
            cursor += dx * dx + dy * dy < cut2
        for a in range(np.uint64(lo[0]), np.uint64(hi[0])):
            j = buf[a]
            dx = pos[np.uint64(j), 0] - xi
            dy = pos[np.uint64(j), 1] - yi
            nbr[cursor] = j
            cursor += dx * dx + dy * dy < cut2
    return nbr, cursor




@njit(cache=True)
def strip_bounds(n, n_strips, strip):
    """Ranks lo:hi of strip `strip` of n_strips (consecutive ranks in the list's cell order)."""
    return n * strip // n_strips, n * (strip + 1) // n_strips


@njit(parallel=True, cache=True)
def boundary_list(n, order, start, nbr, n_strips, rank, bstart, bsrc, row_cross):
    """The pairs across strip boundaries, seen from their later particle, for the
    threaded pair sweeps (forces.pair_forces_par).

    The ranks are cut into n_strips strips (strip_bounds). A pair whose later
    particle lies in a later strip than its row is a boundary pair; the
    boundary pairs of the particle of rank t are bsrc[bstart[t]:bstart[t+1]],
    their earlier particles in increasing row order (the order in which the
    serial sweep adds them). rank[i] is particle i's rank; row_cross (n) a
    work array. Built once per list build (and for another strip count):
    rows are scanned on threads, the few boundary pairs gathered on this one.
    """
    for s in prange(n):
        rank[order[s]] = s
    for s in prange(n + 1):
        bstart[s] = 0
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for s in range(lo, hi):
            # a row's entries are in increasing rank (build_list appends the candidates in
            # cell-key order; tests/test_neighbours.py), so its boundary pairs are the row's
            # last ones and most rows need one look: the whole boundary list of the reference
            # flow at 1 s (8,324 particles, 2 strips) 106 -> 50 us on 2 threads
            c = 0
            a = start[s + 1] - 1
            while a >= start[s] and rank[nbr[a]] >= hi:
                c += 1
                a -= 1
            row_cross[s] = c
    for strip in range(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for s in range(lo, hi):
            if row_cross[s] > 0:
                for a in range(start[s], start[s + 1]):
                    t = rank[nbr[a]]
                    if t >= hi:
                        bstart[t + 1] += 1
    for t in range(n):
        bstart[t + 1] += bstart[t]
    for strip in range(n_strips):  # rows in increasing order: each particle's sources in row order
        lo, hi = strip_bounds(n, n_strips, strip)
        for s in range(lo, hi):
            if row_cross[s] > 0:
                i = order[s]
                for a in range(start[s], start[s + 1]):
                    t = rank[nbr[a]]
                    if t >= hi:
                        b = bstart[t]
                        bsrc[b] = i
                        bstart[t] = b + 1
    for t in range(n, 0, -1):  # the fill advanced every start by its count: shift back
        bstart[t] = bstart[t - 1]
    bstart[0] = 0
