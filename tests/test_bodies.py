"""One CG a body (Numerics.cg_per_body, mps/bodies.py, pressure.pcg_by_body): the rows
grouped body by body, each block solved on its own to its own tolerance, a one-body
droplet bit for bit the global solve."""

import numpy as np

from mps.api import make_params, run_droplet
from mps.bodies import body_block, body_rows, label_bodies
from mps.pressure import PoissonSystem, pcg_by_body
from mps.simulation import make_config, wall_tables

# two bodies whose rows interleave: {0, 2, 5} and {1, 3, 4} (union-find roots 0 and 1)
PARENT = np.array([0, 1, 0, 1, 1, 0], np.int64)
UPPER = [(0, 2, -1.0), (0, 5, -0.5), (1, 3, -1.5), (2, 5, -2.0), (3, 4, -0.25)]


def _csr(n_rows, upper):
    upper = sorted(upper, key=lambda e: e[0])  # CSR: by row, each row's entries in their order
    u_start = np.zeros(n_rows + 1, np.int64)
    for i, _, _ in upper:
        u_start[i + 1] += 1
    u_start = np.cumsum(u_start)
    return u_start, np.array([j for _, j, _ in upper], np.int64), np.array([v for _, _, v in upper])


def _dense(n_rows, a_diag, upper):
    a = np.diag(a_diag)
    for i, j, v in upper:
        a[i, j] = a[j, i] = v
    return a


def _cfg(cg_tol=1e-6):
    p = make_params(1.0, 15.0).replace(cg_tol=cg_tol, cg_per_body=True)
    return make_config(p, *wall_tables(p.numerics.re)[:2])


def test_rows_grouped_body_by_body_in_their_order():
    n = 6
    body_of = np.empty(n, np.int64)
    assert label_bodies(n, np.arange(n), PARENT.copy(), np.empty(n, np.int64), body_of) == 2
    assert body_of.tolist() == [0, 1, 0, 1, 1, 0]
    u_start, u_col, u_val = _csr(n, UPPER)
    bstart, perm, new_of = np.empty(3, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    n_start, n_col, n_val = np.empty(n + 1, np.int64), np.empty(5, np.int64), np.empty(5)
    body_rows(n, 2, body_of, u_start, bstart, np.empty(2, np.int64), perm, new_of, n_start)
    assert bstart.tolist() == [0, 3, 6] and perm.tolist() == [0, 2, 5, 1, 3, 4]
    assert new_of.tolist() == [0, 3, 1, 4, 5, 2]
    diag, rhs, x0 = np.arange(n) + 10.0, np.arange(n) + 20.0, np.arange(n) + 30.0
    dn, bn, xn = np.zeros(n), np.zeros(n), np.zeros(n)
    for b in (1, 0):  # each body on its own, in any order (the threaded tasks)
        body_block(bstart[b], bstart[b + 1], perm, new_of, n_start, u_start, u_col, u_val, diag, rhs,
                   x0, n_col, n_val, dn, bn, xn)
    assert np.array_equal(dn, diag[perm]) and np.array_equal(bn, rhs[perm]) and np.array_equal(xn, x0[perm])
    # each row's entries in their order, columns counted from the body's first row
    assert n_start.tolist() == [0, 2, 3, 3, 4, 5, 5]
    assert n_col.tolist() == [1, 2, 2, 1, 2]
    assert n_val.tolist() == [-1.0, -0.5, -2.0, -1.5, -0.25]  # old rows 0, 0, 2, 1, 3


def _solve(a_diag, rhs, cfg):
    n = a_diag.size
    u_start, u_col, u_val = _csr(n, UPPER)
    system = PoissonSystem(u_start, u_col, u_val, a_diag.copy(), rhs.copy(), np.arange(n),
                           np.zeros(n), np.zeros((8, n)), ())
    counters = np.zeros(12, np.int64)
    assert pcg_by_body(cfg, n, system, PARENT.copy(), counters) == -4
    return system.x, counters


def test_each_body_solved_to_its_own_tolerance():
    a_diag = np.array([4.0, 3.0, 5.0, 4.0, 1.0, 3.0])
    rhs = np.array([1.0, -2.0, 0.5, 3.0, 1.0, -1.0])
    cfg = _cfg(1e-10)
    x, counters = _solve(a_diag, rhs, cfg)
    np.testing.assert_allclose(x, np.linalg.solve(_dense(6, a_diag, UPPER), rhs), rtol=1e-8)
    assert counters[2] == 2 and counters[1] >= 2 and counters[6] == 0  # two solves, counted
    # a body's answer does not depend on the other body: scale one body's right-hand side
    # by 1e6 and the other's solution keeps its bits (one CG over both would stop on the
    # large body's residual, leaving the small one to it)
    big = rhs.copy()
    big[[1, 3, 4]] *= 1e6
    x_big, _ = _solve(a_diag, big, cfg)
    assert np.array_equal(x_big[[0, 2, 5]], x[[0, 2, 5]])
    np.testing.assert_allclose(x_big[[1, 3, 4]], 1e6 * x[[1, 3, 4]], rtol=1e-8)


def test_one_body_droplet_is_the_global_solve_bit_for_bit():
    def f(per):
        return run_droplet(1.0, 15.0, t_end_s=0.05, sample_dt_s=0.005, cg_per_body=per)
    a, b = f(False), f(True)
    assert a.attrs["param_cg_per_body"] == 0 and b.attrs["param_cg_per_body"] == 1
    assert b.attrs["stat_cg_solves"] > 0
    for name in a.data_vars:
        if name not in ("wall_time_s", "particle_steps_per_s"):
            assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name
