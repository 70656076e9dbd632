"""Deflated SSOR-PCG (DEF1, mps/deflation.py) against a direct solve, and its stopping test."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mps.deflation import make_deflation_work, pcg_deflated
from mps.pressure import pcg
from mps.tools.preconditioner_scaling import droplet_systems, full_matrix

# With `-n 2` (pytest-xdist, pyproject.toml's addopts) the tests of this group share one
# worker: they compile the same large-body solvers (solve_pressure's multigrid and
# deflation), which two workers would compile at once.
pytestmark = pytest.mark.xdist_group("large_body")


def _grid(nx, ny, seed=0, offset=0):
    """A 2D 8-neighbour grid Laplacian with random weights, anchored on one edge: (U upper CSR
    entries as (rows, cols, vals), diagonal)."""
    rng = np.random.default_rng(seed)
    rows, cols, vals = [], [], []
    for i in range(nx):
        for j in range(ny):
            for di, dj in ((0, 1), (1, -1), (1, 0), (1, 1)):
                if 0 <= i + di < nx and 0 <= j + dj < ny:
                    rows.append(offset + i * ny + j)
                    cols.append(offset + (i + di) * ny + j + dj)
                    vals.append(-rng.uniform(0.5, 1.5))
    return np.array(rows), np.array(cols), np.array(vals)


def _system(parts):
    """(n, u_start, u_col, u_val, d, A) of the block-diagonal sum of grids parts = [(nx, ny)]."""
    r, c, v, off = [], [], [], 0
    for s, (nx, ny) in enumerate(parts):
        a, b, w = _grid(nx, ny, seed=s, offset=off)
        r.append(a), c.append(b), v.append(w)
        off += nx * ny
    n = off
    u = sp.csr_matrix((np.concatenate(v), (np.concatenate(r).astype(np.int64), np.concatenate(c))),
                      shape=(n, n))
    u.sort_indices()
    d = -np.asarray(u.sum(1)).ravel() - np.asarray(u.sum(0)).ravel() + 0.01
    d[np.arange(n) % 7 == 0] += 1.0   # Dirichlet-like anchors
    a = (u + u.T + sp.diags(d)).tocsr()
    return n, u.indptr.astype(np.int64), u.indices.astype(np.int64), u.data.copy(), d, a


def _ssor_norm2(a, d, omega, v):
    """v^T M^-1 v, M = (Dt + L) Dt^-1 (Dt + U), Dt = D / omega."""
    dt = d / omega
    low = (sp.tril(a, -1) + sp.diags(dt)).tocsr()
    z = spla.spsolve_triangular(low, v, lower=True)
    return float(z @ (dt * z))


def _solve(n, us, uc, uv, d, b, x0, omega, tol, agg_rows, max_iter=500):
    x = x0.copy()
    w = make_deflation_work(n, int(us[n]), agg_rows)
    its = pcg_deflated(n, us, uc, uv, d, b, x, omega, tol, max_iter, agg_rows, w)
    return its, x


@pytest.mark.parametrize("agg_rows", [1, 5, 12, 10 ** 6])
def test_synthetic_equals_direct_and_meets_the_test(agg_rows):
    n, us, uc, uv, d, a = _system([(30, 20)])
    b = np.random.default_rng(3).standard_normal(n)
    direct = spla.spsolve(a.tocsc(), b)
    its, x = _solve(n, us, uc, uv, d, b, np.zeros(n), 1.4, 1e-10, agg_rows)
    assert its >= 0
    assert np.abs(x - direct).max() <= 1e-6 * np.abs(direct).max()
    tol = 1e-6
    its, x = _solve(n, us, uc, uv, d, b, np.zeros(n), 1.4, tol, agg_rows)
    assert its >= 0
    r = b - a @ x
    assert _ssor_norm2(a, d, 1.4, r) <= tol ** 2 * _ssor_norm2(a, d, 1.4, b) * (1 + 1e-6)


def test_two_bodies_and_tiny_systems():
    n, us, uc, uv, d, a = _system([(12, 9), (7, 11)])
    b = np.random.default_rng(4).standard_normal(n)
    direct = spla.spsolve(a.tocsc(), b)
    for agg_rows in (4, 12, 1000):   # chunks across both bodies, and one aggregate
        its, x = _solve(n, us, uc, uv, d, b, np.ones(n), 1.3, 1e-10, agg_rows)
        assert its >= 0
        assert np.abs(x - direct).max() <= 1e-6 * np.abs(direct).max()
    one = np.zeros(2, np.int64)
    its, x = _solve(1, one, np.zeros(0, np.int64), np.zeros(0), np.array([2.0]), np.array([3.0]),
                    np.array([7.0]), 1.4, 1e-6, 8)
    assert its >= 0 and x[0] == pytest.approx(1.5, rel=1e-14)


@pytest.fixture(scope="module")
def droplet():
    _, systems = droplet_systems(0.2, systems=1, warmup=5, gap=1)
    return systems[0]


@pytest.mark.parametrize("agg_rows", [8, 12, 36])
def test_droplet_system(droplet, agg_rows):
    s = droplet
    cfg = s["cfg"]
    n = len(s["d"])
    a = full_matrix(s)
    args = (n, s["us"], s["uc"], s["uv"], s["d"], s["b"], s["x0"], cfg.ssor_omega)
    direct = spla.spsolve(a.tocsc(), s["b"])
    its, x = _solve(*args, 1e-12, agg_rows, cfg.cg_max_iter)
    assert its >= 0
    assert np.abs(x - direct).max() <= 1e-6 * np.abs(direct).max()
    # the run's tolerance: pcg's stopping test, met on the true residual, in fewer iterations
    its, x = _solve(*args, cfg.cg_tol, agg_rows, cfg.cg_max_iter)
    its2, x2 = _solve(*args, cfg.cg_tol, agg_rows, cfg.cg_max_iter)
    assert its == its2 and np.array_equal(x, x2)   # deterministic, bit for bit
    r = s["b"] - a @ x
    assert _ssor_norm2(a, s["d"], cfg.ssor_omega, r) <= \
        cfg.cg_tol ** 2 * _ssor_norm2(a, s["d"], cfg.ssor_omega, s["b"]) * (1 + 1e-6)
    y = s["x0"].copy()
    its_ssor = pcg(n, s["us"], s["uc"], s["uv"], s["d"], s["b"], y, cfg.ssor_omega, cfg.cg_tol,
                   cfg.cg_max_iter, np.zeros((8, n)))
    assert 0 < its < its_ssor


# ---- the deflation in the step (pressure.solve_pressure, Numerics.deflation_min_rows)

def _droplet(min_rows, steps=30, **numerics):
    from mps.api import make_params
    from mps.scenes.droplet import droplet_positions
    from mps.simulation import Simulation
    from mps.wall import flat_wall
    p = make_params(0.2, 14.208, deflation_min_rows=min_rows, **numerics)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 5.0))
    sim.advance(steps)
    return sim


def test_solve_pressure_deflated_above_its_threshold_equals_a_direct_solve():
    """The reference droplet's system of a step through solve_pressure with the deflation's
    threshold below its rows: fewer CG iterations than SSOR, the answer a dense solve's."""
    import scipy.sparse as sp
    from test_multilevel import _assemble

    from mps import timestep as T
    from mps.pressure import deflation_takes, largest_body_rows, solve_pressure
    res = {}
    for rows in (0, 100):
        sim = _droplet(rows)
        ws, lists, cfg = sim.work, sim.lists, sim.cfg._replace(cg_tol=1e-9)
        n_rows, counters = _assemble(sim, cfg)
        n_body = largest_body_rows(cfg, n_rows, ws.particle_of, ws.parent, ws.anchored)
        assert n_rows > 200 and n_body == n_rows and deflation_takes(cfg, n_body) == (rows == 100)
        press, raw = np.zeros(sim.n), np.zeros(sim.n)
        assert solve_pressure(cfg, sim.n, n_rows, T._poisson(ws, lists), press, raw, counters, n_body,
                              ws.parent)
        assert counters[T.C_CG_SOLVES] == 1 and counters[T.C_CG_FAILED] == 0
        us = ws.a_start[:n_rows + 1]
        r = np.repeat(np.arange(n_rows), np.diff(us))
        u = sp.csr_matrix((lists.a_val[:us[-1]], (r, lists.pair_idx[0][:us[-1]])), shape=(n_rows, n_rows))
        ref = np.linalg.solve((u + u.T + sp.diags(ws.a_diag[:n_rows])).toarray(), ws.rhs[:n_rows])
        x = raw[ws.particle_of[:n_rows]]
        assert np.linalg.norm(x - ref) <= 1e-6 * np.linalg.norm(ref)
        res[rows] = int(counters[T.C_CG_ITERS])
    assert res[100] < res[0] * 0.8, res


def test_below_its_threshold_the_step_is_ssors_to_the_bit_and_above_it_agrees():
    """The default threshold (5,000 rows) is past the reference droplet's 391 rows: the run is
    the SSOR run bit for bit. Deflated from 100 rows on, 30 steps later its velocities agree
    with SSOR's to the CG tolerance's scale."""
    from mps import params as P
    ssor, default, deflated = _droplet(0), _droplet(P.Numerics().deflation_min_rows), _droplet(100)
    assert np.array_equal(ssor.vel[:ssor.n], default.vel[:default.n])
    assert np.array_equal(ssor.pos[:ssor.n], default.pos[:default.n])
    dv = np.abs(deflated.vel[:deflated.n] - ssor.vel[:ssor.n]).max()
    assert 0 < dv < 1e-4 * np.abs(ssor.vel[:ssor.n]).max(), dv


def test_deflation_settings_are_checked():
    from mps import params as P
    for key, value in (("deflation_min_rows", -1), ("deflation_agg_rows", 0), ("deflation_min_rows", 1.5)):
        with pytest.raises(P.ParameterError, match=key):
            P.validate(P.Params(2e-4).replace(**{key: value}))
    assert P.Params(2e-4).as_attrs()["deflation_min_rows"] == 5000


def test_body_size_cost_tool_separates_memory_from_the_body(capsys):
    """mps.tools.body_size_cost on tiny droplets: the copies hold copies x the small droplet's
    particles and, 12 mm apart, exactly its pairs per particle (they do not meet); the large one
    more particles; every ratio line is printed."""
    from mps.tools import body_size_cost
    assert body_size_cost.main(["--l0-small", "2.127", "--l0-large", "1.0", "--k", "60", "--copies", "3",
                                "--steps", "3", "--warmup", "1", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ")[1:] for line in out.splitlines()
            if line.startswith("| ") and not line.startswith("| run")}
    assert set(rows) == {"small", "copies x3", "large", "large, deflated"}
    n = {k: int(v[0]) for k, v in rows.items()}
    assert n["copies x3"] == 3 * n["small"] and n["large"] == n["large, deflated"] > n["small"]
    assert rows["copies x3"][4] == rows["small"][4]          # pairs per particle
    assert out.count("within each round (median, range)") == 4


def test_solver_comparisons_alternate_the_same_ssor_solve_and_answer_alike():
    """mps.tools.preconditioner_scaling.alternate, which the multigrid's and the deflation's
    comparisons share: the other solver runs once a round, the first round untimed; both
    comparisons time the same SSOR solve and every answer meets the CG's tolerance."""
    from mps.tools import deflation_scaling, preconditioner_scaling
    _, systems = droplet_systems(0.5, systems=1, warmup=5, gap=1)
    calls = []

    def other(y):
        calls.append(y.copy())
        y[:] = 1.0
        return 7, 0.5, 0.25, "info"

    rounds, x, y, info = preconditioner_scaling.alternate(systems[0], other, 3)
    assert len(calls) == 4 and len(rounds) == 3 and info == "info"
    assert all(np.array_equal(c, systems[0]["x0"]) for c in calls)      # each from the warm start
    assert all(r["it"] == 7 and r["setup_t"] == 0.5 and r["solve_t"] == 0.25 for r in rounds)
    assert np.all(y == 1.0) and preconditioner_scaling.true_residual(systems[0], x) < 1e-4
    d = deflation_scaling.compare(systems, 8, repeats=2)
    m = preconditioner_scaling.compare(systems, repeats=2)
    assert d["ssor_it"] == m["ssor_it"] > 0 and d["def_it"] > 0 and m["ml_it"] > 0
    assert max(d["res_ssor"], d["res_def_max"], m["res_ml"]) < 1e-4
    assert d["m"] >= 1 and m["levels"] >= 1
