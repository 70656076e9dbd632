"""Cell-list neighbour search into a Verlet list (CSR) with a skin.

One list serves every operator of a step: it holds all pairs closer than
re + skin, built from a cell grid of that size, and is rebuilt only when some
particle has moved more than skin/2 since the last build. Rows are filled in
a fixed order, so the same positions give the same list.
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
def build_list(pos, n, cutoff, ref_pos, sort_buf, cell_keys, start, nbr):
    """Rebuild the neighbour list; returns the list array (grown if it had to be).

    sort_buf and cell_keys are work arrays of length >= n. start[i]:start[i+1]
    indexes the neighbours of i in nbr (i itself excluded).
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
        sort_buf[i] = (cx * ny + cy) * cap + i
    buf = sort_buf[:n]
    buf.sort()
    for a in range(n):
        cell_keys[a] = buf[a] // cap
        buf[a] = buf[a] % cap  # from here on buf holds particle indices in cell order
    keys = cell_keys[:n]
    cut2 = cutoff * cutoff
    cursor = 0
    for i in range(n):
        ref_pos[i, 0] = pos[i, 0]
        ref_pos[i, 1] = pos[i, 1]
    for i in range(n):
        start[i] = cursor
        cx = np.int64(np.floor(pos[i, 0] * inv)) - cxmin + 1
        cy = np.int64(np.floor(pos[i, 1] * inv)) - cymin + 1
        xi = pos[i, 0]
        yi = pos[i, 1]
        for ox in range(-1, 2):
            # the three cells of one column are contiguous in key order
            k_lo = (cx + ox) * ny + cy - 1
            a0 = np.searchsorted(keys, k_lo)
            a1 = np.searchsorted(keys, k_lo + 3)
            if cursor + (a1 - a0) > nbr.shape[0]:
                grown = np.empty(2 * nbr.shape[0] + (a1 - a0), dtype=nbr.dtype)
                grown[:cursor] = nbr[:cursor]
                nbr = grown
            for a in range(a0, a1):
                # branch-free append: write always, advance only for a pair
                j = buf[a]
                dx = pos[np.uint64(j), 0] - xi
                dy = pos[np.uint64(j), 1] - yi
                nbr[cursor] = j
                cursor += (dx * dx + dy * dy < cut2) & (j != i)
    start[n] = cursor
    return nbr
