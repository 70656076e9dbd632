"""A stable counting sort: items grouped by a small integer key, in index order within a key.

The cell list sorts particles by cell, the threaded CG rows by part and parts by
task, the multigrid rows by aggregate: the same three passes (count, prefix,
fill) each time, here once.
"""

from numba import njit


@njit(cache=True)
def counting_sort(keys, n, n_buckets, start, cursor, out):
    """Items 0..n-1 by keys[:n] (each in 0..n_buckets-1): out[start[b]:start[b + 1]] are
    the items of key b in increasing order. start (n_buckets + 1 entries) and cursor
    (n_buckets, scratch) are written."""
    for b in range(n_buckets + 1):
        start[b] = 0
    for i in range(n):
        start[keys[i] + 1] += 1
    for b in range(n_buckets):
        start[b + 1] += start[b]
        cursor[b] = start[b]
    for i in range(n):
        b = keys[i]
        out[cursor[b]] = i
        cursor[b] += 1
