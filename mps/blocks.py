"""Row blocks of the half neighbour list, for pair loops that vectorise their arithmetic.

A pair loop that gathers its partner's position, takes a square root and a division
and scatters to the partner cannot be vectorised as one loop: the gathers and the
scatter are indirect, and the compiler keeps the whole loop scalar (about 5 ns a pair
on the reference droplet, most of it the square root and the division). Split in
three over a block of consecutive rows, the middle part is a plain loop over
contiguous arrays that the compiler turns into vector instructions:

1. gather: the pair's differences (x_j - x_i, v_j - v_i, ...) into a block buffer;
2. compute: r, 1/r, w(r) and the pair terms, entry by entry (compiled with
   `error_model="numpy"`: Numba's default tests every division for a zero divisor
   and raises, a branch that keeps the loop scalar; here r >= a positive bound by
   construction, see `kernels.cutoff_distance`);
3. scatter: the sums, in the list's order.

Every entry's arithmetic is the same expression in the same order as the one-loop
form and every sum takes its terms in the same order, so the results are the same
to the bit (README "Speed", "Pair loops in blocks"). A block holds whole rows and at
most `PAIR_BLOCK` entries (or one row, if a row is longer), so its buffers stay in
the first-level cache whatever the size of the run.
"""

import numpy as np
from numba import njit

# Entries a block holds: six buffers of 512 doubles (24 KiB) fit a 32-48 KiB L1 cache.
PAIR_BLOCK = 512


@njit(cache=True)
def block_capacity(lo, hi, start):
    """Buffer length for blocks of rows lo..hi-1 of a list with row starts `start`:
    PAIR_BLOCK, or the longest row if that is longer (a block holds whole rows)."""
    cap = PAIR_BLOCK
    for s in range(lo, hi):
        cap = max(cap, start[s + 1] - start[s])
    return cap


@njit(cache=True)
def block_end(start, s0, hi, cap):
    """The first row after the block that begins at row s0: rows s0.. (below hi) are
    taken while their entries fit in cap (at least row s0 itself)."""
    s1 = s0 + 1
    limit = start[s0] + cap
    while s1 < hi and start[s1 + 1] <= limit:
        s1 += 1
    return s1


@njit(cache=True)
def block_buffer(buf, rows, cap):
    """A (rows, >= cap) block buffer: buf (the step's work array, no allocation a call) when
    it is large enough, else a new one (a row longer than PAIR_BLOCK, or no buf given)."""
    if buf is None:
        return np.empty((rows, cap))
    if buf.shape[0] >= rows and buf.shape[1] >= cap:
        return buf
    return np.empty((rows, cap))
