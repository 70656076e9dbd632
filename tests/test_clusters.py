"""Union-find of mps/clusters.py: the joins the Poisson assembly and the cluster labels use."""

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from mps.clusters import _find, _join, _link


def test_join_of_a_particle_right_under_the_root_touches_nothing():
    parent = np.array([0, 0, 1, 3], np.int64)
    assert _join(parent, 0, 1) == 0
    assert parent.tolist() == [0, 0, 1, 3]        # no find, no store
    assert _join(parent, 0, 2) == 0               # two levels down: found, path halved
    assert parent.tolist() == [0, 0, 0, 3]
    assert _join(parent, 0, 3) == 0               # another tree: joined under the smaller root
    assert parent.tolist() == [0, 0, 0, 0]


def _components_by_rows(n, rows, join):
    """Roots after the assembly's pattern: each row's particle joined with its pairs' particles,
    rows in the given order, i's root kept current through its row."""
    parent = np.arange(n, dtype=np.int64)
    for i, js in rows:
        ri = _find(parent, i)
        for j in js:
            ri = join(parent, ri, j)
    return np.array([_find(parent, i) for i in range(n)])


def test_joins_give_each_body_its_smallest_particle_as_root_whatever_the_order():
    rng = np.random.default_rng(7)
    n = 300
    # a half list: each pair once, in the row of a particle chosen by a random order
    a = rng.integers(0, n, 420)
    b = rng.integers(0, n, 420)
    keep = a != b
    a, b = a[keep], b[keep]
    graph = coo_matrix((np.ones(a.size), (a, b)), shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    smallest = np.array([np.flatnonzero(label == label[i]).min() for i in range(n)])
    rows = {}
    for i, j in zip(a, b, strict=True):
        rows.setdefault(int(i), []).append(int(j))
    for order_seed in range(4):
        order = np.random.default_rng(order_seed).permutation(sorted(rows))
        items = [(int(i), rows[int(i)]) for i in order]
        with_join = _components_by_rows(n, items, _join)
        plain = _components_by_rows(n, items, lambda p, ri, j: _link(p, ri, _find(p, j)))
        assert np.array_equal(with_join, smallest)
        assert np.array_equal(plain, smallest)
    assert 1 < n_comp < n  # the graph has bodies of several sizes, so the test can fail
