"""The cell list (mps/neighbours.py): its order, its two sorts and its threaded build."""

import numpy as np

from mps.neighbours import COUNTING_SORT_CELLS_PER_PARTICLE, build_list, build_list_par


def _build(builder, pos, cut, m, *extra):
    n = len(pos)
    order, keys, start = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n + 1, np.int64)
    nbr = builder(pos, n, cut, np.zeros_like(pos), order, keys, start, np.zeros(m, np.int64), *extra)
    return order, keys, start, nbr[:start[n]].copy()


def _blob(rng, n, l0, dim=2):
    side = int(np.ceil(n ** (1 / dim)))
    g = np.stack(np.meshgrid(*[np.arange(side)] * dim, indexing="ij"), -1).reshape(-1, dim)[:n]
    return (g + rng.uniform(-0.3, 0.3, size=g.shape)) * l0


def test_cells_in_key_order_then_particles_in_index_order_by_either_sort():
    # a blob's box has few cells a particle (counting sort); a far particle makes the grid
    # sparse (comparison sort). Both give ranks by (cell, index), and the blob's list unchanged
    rng = np.random.default_rng(2)
    l0, cut = 1e-3, 3.6e-3
    blob = _blob(rng, 300, l0)
    far = np.vstack([blob, [[5.0, 0.001]]])   # 5 m away along x: the blob's cells keep their keys' order
    n_cells_blob = (np.ptp(blob[:, 0]) / cut + 3) * (np.ptp(blob[:, 1]) / cut + 3)
    assert n_cells_blob <= COUNTING_SORT_CELLS_PER_PARTICLE * len(blob)
    assert (5.0 / cut) * (np.ptp(far[:, 1]) / cut) > COUNTING_SORT_CELLS_PER_PARTICLE * len(far)
    lists = []
    for pos in (blob, far):
        order, keys, start, nbr = _build(build_list, pos, cut, 64)
        assert np.all(np.diff(keys) >= 0)
        same = np.diff(keys) == 0
        assert np.all(np.diff(order)[same] > 0)
        lists.append((order, start, nbr))
    (o1, s1, b1), (o2, s2, b2) = lists
    assert np.array_equal(o2[:-1], o1) and o2[-1] == 300      # the far particle ranks last
    assert np.array_equal(s2[:301], s1) and np.array_equal(b2, b1)


def test_threaded_build_is_the_serial_list_for_any_strip_count():
    # the rows filled on strips (2D and 3D), with scratch too small (a new one made) and a
    # list array too small (the serial build redone, grown): always the serial list bit for bit
    rng = np.random.default_rng(5)
    for dim in (2, 3):
        pos = _blob(rng, 700, 1e-3, dim)
        cut = 3.6e-3 if dim == 2 else 2.6e-3
        ref = _build(build_list, pos, cut, 64)
        m = len(ref[3]) + 10
        for n_strips in (1, 2, 3, 7):
            for scratch, m_given in ((np.zeros((3, m), np.int64), m), (np.zeros((1, 8), np.int64), m),
                                     (np.zeros((3, m), np.int64), 100)):
                got = _build(build_list_par, pos, cut, m_given, scratch, n_strips)
                for a, b in zip(got, ref, strict=True):
                    assert np.array_equal(a, b), (dim, n_strips, m_given)


def test_each_row_holds_its_neighbours_in_increasing_rank():
    # neighbours.boundary_list counts a row's pairs into later strips from the row's end:
    # it needs every row in increasing rank (2D and 3D, a box and a far, sparse particle)
    rng = np.random.default_rng(7)
    for dim in (2, 3):
        pos = _blob(rng, 500, 1e-3, dim)
        far = np.vstack([pos, np.full((1, dim), 0.001)])
        far[-1, 0] = 5.0
        for p in (pos, far):
            cut = 3.6e-3 if dim == 2 else 2.6e-3
            order, _, start, nbr = _build(build_list, p, cut, 64)
            n = len(p)
            rank = np.empty(n, np.int64)
            rank[order] = np.arange(n)
            assert start[n] > 5 * n
            for s in range(n):
                r = rank[nbr[start[s]:start[s + 1]]]
                assert np.all(r > s) and np.all(np.diff(r) > 0), (dim, s)
