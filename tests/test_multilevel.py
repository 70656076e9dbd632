"""The aggregation multigrid CG (mps/multilevel.py): direct-solve answers, a symmetric
positive definite preconditioner, deterministic."""

import numpy as np
import pytest
import scipy.sparse as sp

from mps import multilevel as ML

# With `-n 2` (pytest-xdist, pyproject.toml's addopts) the tests of this group share one
# worker: they compile the same large-body solvers (solve_pressure's multigrid and
# deflation), which two workers would compile at once.
pytestmark = pytest.mark.xdist_group("large_body")

W = np.full(ML.MAX_LEVELS, 2, np.int64)
V = np.ones(ML.MAX_LEVELS, np.int64)


def _particle_system(n_side=40, seed=3, re=3.1):
    """A Poisson-like PPE of a jittered lattice disc: w = re/r - 1 within re (the MPS
    kernel), particles near the rim Dirichlet (their couplings stay on the diagonal),
    rows in a cell order; plus a small compressibility on the diagonal."""
    rng = np.random.default_rng(seed)
    g = np.arange(n_side) - (n_side - 1) / 2
    pts = np.array([(x, y) for x in g for y in g], float)
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) < n_side / 2]
    pts += rng.uniform(-0.2, 0.2, pts.shape)
    cell = np.floor(pts / 3.5).astype(int)
    order = np.lexsort((np.arange(len(pts)), cell[:, 1], cell[:, 0]))
    pts = pts[order]
    inner = np.hypot(pts[:, 0], pts[:, 1]) < n_side / 2 - 2.0
    row_of = np.full(len(pts), -1)
    row_of[inner] = np.arange(inner.sum())
    n = int(inner.sum())
    diag = np.full(n, 1e-3)
    us = [0]
    uc, uv = [], []
    for i in range(len(pts)):
        d = np.hypot(*(pts[i + 1:] - pts[i]).T)
        for jj in np.nonzero(d < re)[0]:
            j = i + 1 + jj
            w = re / d[jj] - 1.0
            if row_of[i] >= 0:
                diag[row_of[i]] += w
            if row_of[j] >= 0:
                diag[row_of[j]] += w
            if row_of[i] >= 0 and row_of[j] >= 0:
                uc.append(row_of[j])
                uv.append(-w)
        if row_of[i] >= 0:
            us.append(len(uc))
    us = np.array(us, np.int64)
    uc = np.array(uc, np.int64)
    uv = np.array(uv, float)
    rows = np.repeat(np.arange(n), np.diff(us))
    u = sp.csr_matrix((uv, (rows, uc)), shape=(n, n))
    a = (u + u.T + sp.diags(diag)).toarray()
    return n, us, uc, uv, diag, a


@pytest.fixture(scope="module")
def system():
    return _particle_system()


def _setup(n, us, uc, uv, d, max_coarse=ML.MAX_COARSE):
    wk = ML.make_ml_work(n, len(uv))
    nl = ML.ml_setup(n, us, uc, uv, d, ML.AGG_SIZE, ML.AGG_SIZE, max_coarse, wk)
    return nl, wk


def _apply(nl, cyc, n, us, uc, uv, d, wk, r):
    wk[7][1, :n] = r
    ML.ml_apply(nl, cyc, us, uc, uv, d, wk)
    return wk[7][0, :n].copy()


@pytest.mark.parametrize("cyc", [ML.CYCLE, W, V])
@pytest.mark.parametrize("rule", [0, 1])
def test_solution_equals_direct_solve(system, cyc, rule):
    n, us, uc, uv, d, a = system
    nl, wk = _setup(n, us, uc, uv, d)
    assert nl >= 3, "the test system must have a real hierarchy"
    b = np.random.default_rng(1).standard_normal(n)
    x = np.zeros(n)
    its = ML.pcg_multilevel(n, us, uc, uv, d, b, x, 1e-10, 200, rule, cyc, nl, wk)
    assert 0 < its < 40
    ref = np.linalg.solve(a, b)
    assert np.linalg.norm(x - ref) <= 1e-6 * np.linalg.norm(ref)


@pytest.mark.parametrize("cyc", [ML.CYCLE, V])
def test_split_form_equals_direct_solve_and_plain_form(system, cyc):
    """pcg_multilevel_split (Eisenstat's form) is pcg_multilevel's rule 0 with cycle[0] = 1: the
    same iterates to rounding, and the direct solve's answer."""
    n, us, uc, uv, d, a = system
    nl, wk = _setup(n, us, uc, uv, d)
    b = np.random.default_rng(8).standard_normal(n)
    x0 = np.random.default_rng(10).standard_normal(n)
    x1, x2 = x0.copy(), x0.copy()
    i1 = ML.pcg_multilevel(n, us, uc, uv, d, b, x1, 1e-10, 200, 0, cyc, nl, wk)
    i2 = ML.pcg_multilevel_split(n, us, uc, uv, d, b, x2, 1e-10, 200, cyc, nl, wk)
    assert i1 == i2 > 0
    assert np.linalg.norm(x1 - x2) <= 1e-12 * np.linalg.norm(x1)
    ref = np.linalg.solve(a, b)
    assert np.linalg.norm(x2 - ref) <= 1e-6 * np.linalg.norm(ref)
    x3 = x0.copy()
    i3 = ML.pcg_multilevel_split(n, us, uc, uv, d, b, x3, 1e-6, 200, cyc, nl, wk)
    x4 = x0.copy()
    assert i3 == ML.pcg_multilevel(n, us, uc, uv, d, b, x4, 1e-6, 200, 0, cyc, nl, wk)


def test_rule1_stops_on_the_true_residual(system):
    n, us, uc, uv, d, a = system
    nl, wk = _setup(n, us, uc, uv, d)
    b = np.random.default_rng(2).standard_normal(n)
    x = np.random.default_rng(5).standard_normal(n)     # a warm start
    its = ML.pcg_multilevel(n, us, uc, uv, d, b, x, 1e-6, 200, 1, W, nl, wk)
    assert its > 0
    assert np.linalg.norm(b - a @ x) <= 1.0001e-6 * np.linalg.norm(b)


@pytest.mark.parametrize("cyc", [ML.CYCLE, W, V])
def test_preconditioner_is_symmetric_positive_definite(cyc):
    n, us, uc, uv, d, a = _particle_system(n_side=22, seed=7)
    nl, wk = _setup(n, us, uc, uv, d, max_coarse=20)
    assert nl >= 3
    minv = np.column_stack([_apply(nl, cyc, n, us, uc, uv, d, wk, e) for e in np.eye(n)])
    scale = np.abs(minv).max()
    assert np.abs(minv - minv.T).max() <= 1e-12 * scale
    assert np.linalg.eigvalsh(0.5 * (minv + minv.T)).min() > 0.0
    rng = np.random.default_rng(4)
    u, v = rng.standard_normal(n), rng.standard_normal(n)
    mu = _apply(nl, cyc, n, us, uc, uv, d, wk, u)
    mv = _apply(nl, cyc, n, us, uc, uv, d, wk, v)
    assert abs(mu @ v - u @ mv) <= 1e-12 * np.linalg.norm(mu) * np.linalg.norm(v)
    assert mu @ u > 0.0


def test_deterministic(system):
    n, us, uc, uv, d, a = system
    b = np.random.default_rng(9).standard_normal(n)
    out = []
    for _ in range(2):
        nl, wk = _setup(n, us, uc, uv, d)
        x = np.zeros(n)
        its = ML.pcg_multilevel(n, us, uc, uv, d, b, x, 1e-8, 200, 0, W, nl, wk)
        out.append((nl, its, x, wk[5].copy()))
    assert out[0][0] == out[1][0] and out[0][1] == out[1][1]
    assert np.array_equal(out[0][2], out[1][2]) and np.array_equal(out[0][3], out[1][3])


def test_small_work_arrays_report_it(system):
    n, us, uc, uv, d, a = system
    wk = list(ML.make_ml_work(n, len(uv)))
    wk[2] = wk[2][:10]     # c_col, c_val too short for the coarse levels
    wk[3] = wk[3][:10]
    assert ML.ml_setup(n, us, uc, uv, d, ML.AGG_SIZE, ML.AGG_SIZE, ML.MAX_COARSE, tuple(wk)) == -1


def test_real_droplet_system():
    from mps.tools.preconditioner_scaling import droplet_systems, true_residual
    n, systems = droplet_systems(0.5, systems=1, warmup=30)
    s = systems[0]
    rows = len(s["d"])
    nl, wk = _setup(rows, s["us"], s["uc"], s["uv"], s["d"], max_coarse=10)
    x = s["x0"].copy()
    its = ML.pcg_multilevel_split(rows, s["us"], s["uc"], s["uv"], s["d"], s["b"], x, 1e-10, 200,
                                  ML.CYCLE, nl, wk)
    assert its > 0
    r = np.repeat(np.arange(rows), np.diff(s["us"]))
    u = sp.csr_matrix((s["uv"], (r, s["uc"])), shape=(rows, rows))
    ref = np.linalg.solve((u + u.T + sp.diags(s["d"])).toarray(), s["b"])
    assert np.linalg.norm(x - ref) <= 1e-6 * np.linalg.norm(ref)
    assert true_residual(s, x) <= 1e-10


def _block_diag(*systems):
    """Separate bodies in one system: the matrices side by side."""
    us, uc, uv, d = [np.zeros(1, np.int64)], [], [], []
    off = 0
    for n, s_us, s_uc, s_uv, s_d, _ in systems:
        us.append(s_us[1:] + us[-1][-1] - s_us[0])
        uc.append(s_uc + off)
        uv.append(s_uv)
        d.append(s_d)
        off += n
    us, uc, uv, d = (np.concatenate(v) for v in (us, uc, uv, d))
    rows = np.repeat(np.arange(off), np.diff(us))
    u = sp.csr_matrix((uv, (rows, uc)), shape=(off, off))
    return off, us, uc.astype(np.int64), uv, d, (u + u.T + sp.diags(d)).toarray()


@pytest.mark.parametrize("bodies", [[(30, 1), (8, 2)], [(6, 3)], [(8, k) for k in range(40)]])
def test_separate_bodies_and_tiny_systems(bodies):
    """Two bodies of different sizes; one body below max_coarse (a single level, solved by its
    Cholesky factor); many small bodies (coarsening stops with one row per body)."""
    n, us, uc, uv, d, a = _block_diag(*[_particle_system(n_side=s, seed=k) for s, k in bodies])
    nl, wk = _setup(n, us, uc, uv, d)
    assert nl >= 1
    b = np.random.default_rng(6).standard_normal(n)
    x = np.zeros(n)
    its = ML.pcg_multilevel(n, us, uc, uv, d, b, x, 1e-10, 300, 1, W, nl, wk)
    assert its > 0
    ref = np.linalg.solve(a, b)
    assert np.linalg.norm(x - ref) <= 1e-6 * np.linalg.norm(ref)
    y = np.zeros(n)
    assert ML.pcg_multilevel_split(n, us, uc, uv, d, b, y, 1e-10, 300, ML.CYCLE, nl, wk) >= 0
    assert np.linalg.norm(y - ref) <= 1e-6 * np.linalg.norm(ref)


def test_crossover_is_where_the_ratio_stays_below_one():
    from mps.tools.preconditioner_scaling import crossover
    ns = [452, 1810, 3693, 10018]
    assert crossover(ns, [1.9, 0.75, 1.2, 0.9]) == pytest.approx(np.exp(np.log(3693) + np.log(1.2) / (
        np.log(1.2) - np.log(0.9)) * (np.log(10018) - np.log(3693))))
    assert crossover(ns, [1.9, 1.5, 1.2, 1.1]) is None
    assert crossover(ns, [0.9, 0.8, 0.7, 0.6]) == 452


# ---- the multigrid in the step (pressure.solve_pressure, timestep._ensure_ml)


def _droplet(min_rows, l0_mm=0.2, steps=30):
    from mps.api import make_params
    from mps.scenes.droplet import droplet_positions
    from mps.simulation import Simulation
    from mps.wall import flat_wall
    p = make_params(l0_mm, 14.208, multilevel_min_rows=min_rows)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 5.0))
    sim.advance(steps)
    return sim


def test_default_threshold_is_off_and_in_the_attributes():
    """Off by default since the deflation (mps/deflation.py) measured faster at every size;
    ML_MIN_ROWS stays its measured crossover against SSOR, for a user who switches it on."""
    from mps import params as P
    assert P.Numerics().multilevel_min_rows == 0 and ML.ML_MIN_ROWS == 10000
    assert P.Params(2e-4).as_attrs()["multilevel_min_rows"] == 0
    with pytest.raises(P.ParameterError):
        P.validate(P.Params(2e-4).replace(multilevel_min_rows=-1))


def _assemble(sim, cfg):
    """The number density and Poisson system of sim's state, as the step builds them:
    (rows, fresh counters)."""
    from mps import timestep as T
    from mps.pressure import number_density, poisson_system
    ws, lists = sim.work, sim.lists
    number_density(cfg, sim.pos, sim.n, ws.order, ws.start, lists.nbr, ws.wall_d, ws.wall_on,
                   sim.z_tab, ws.nd, ws.nd_fluid, lists.wpair, ws.cstart, lists.pair_idx[1])
    counters = np.zeros_like(ws.counters)
    n_rows = poisson_system(cfg, sim.n, ws.order, ws.cstart, ws.cstart[1:],
                            lists.pair_idx[1], ws.nd, ws.nd_fluid,
                            lists.wpair, ws.row_of, ws.parent, ws.anchored, T._poisson(ws, lists),
                            counters)
    return n_rows, counters


def test_solve_pressure_above_the_threshold_equals_a_direct_solve():
    """A droplet's Poisson system of a step, solved through solve_pressure with the threshold
    below its rows (the multigrid's hierarchy is built: lev[0, 0] = rows), equals a dense solve."""
    from mps import timestep as T
    from mps.pressure import largest_body_rows, solve_pressure
    sim = _droplet(100)
    ws, lists, cfg = sim.work, sim.lists, sim.cfg._replace(cg_tol=1e-9)
    n_rows, counters = _assemble(sim, cfg)
    assert n_rows > 200
    n_body = largest_body_rows(cfg, n_rows, ws.particle_of, ws.parent, ws.anchored)
    assert n_body == n_rows                                  # one droplet: one body
    lists = T._ensure_ml(cfg, n_rows, n_body, ws, lists)
    assert ML.ml_fits(lists.ml, n_rows, ws.a_start[n_rows])
    lists.ml[0][0, 0] = -1
    press, raw = np.zeros(sim.n), np.zeros(sim.n)
    assert solve_pressure(cfg, sim.n, n_rows, T._poisson(ws, lists), press, raw, counters, n_body, ws.parent)
    assert lists.ml[0][0, 0] == n_rows and counters[T.C_CG_SOLVES] == 1 and counters[T.C_CG_FAILED] == 0
    us = ws.a_start[:n_rows + 1]
    nnz = us[-1]
    r = np.repeat(np.arange(n_rows), np.diff(us))
    u = sp.csr_matrix((lists.a_val[:nnz], (r, lists.pair_idx[0][:nnz])), shape=(n_rows, n_rows))
    ref = np.linalg.solve((u + u.T + sp.diags(ws.a_diag[:n_rows])).toarray(), ws.rhs[:n_rows])
    x = raw[ws.particle_of[:n_rows]]
    assert np.linalg.norm(x - ref) <= 1e-6 * np.linalg.norm(ref)


def _two_droplets(min_rows, steps=10):
    """Two Table 2 droplets (l0 = 0.2 mm) 20 mm apart on one wall: two bodies of about the
    same rows, their sum past min_rows and each below it (or not)."""
    from mps.api import make_params
    from mps.scenes.droplet import droplet_positions
    from mps.simulation import Simulation
    from mps.wall import flat_wall
    p = make_params(0.2, 14.208, multilevel_min_rows=min_rows)
    one = droplet_positions(p.l0_m)
    sim = Simulation(p, np.vstack([one, one + [0.02, 0.0]]), flat_wall(-0.1, 5.0))
    sim.advance(steps)
    return sim


def test_the_switch_counts_the_largest_body_not_every_row():
    """Two droplets of ~300 rows each: with the threshold at 450 rows the system (~600 rows)
    is past it but neither body is, so CG stays on SSOR, to the bit; at 250 rows both bodies
    are past it and the multigrid is used (fewer iterations)."""
    from mps import timestep as T
    ssor, below, above = _two_droplets(0), _two_droplets(450), _two_droplets(250)
    rows = ssor.work.row_of[:ssor.n]
    assert (rows >= 0).sum() > 450
    assert below.lists.ml[2].shape[0] == 64 and above.lists.ml[2].shape[0] > 64   # allocated when used
    assert np.array_equal(below.pos[:below.n], ssor.pos[:ssor.n])
    assert np.array_equal(below.work.counters, ssor.work.counters)
    its = [s.work.counters[T.C_CG_ITERS] / s.work.counters[T.C_CG_SOLVES] for s in (ssor, above)]
    assert its[1] < 0.8 * its[0]


def test_droplet_with_the_multigrid_steps_as_with_ssor():
    """The same droplet with the multigrid (threshold 100 rows) and with SSOR: fewer CG
    iterations, the same flow to the tolerance's level after a few steps."""
    from mps import timestep as T
    ssor, mg = _droplet(0, steps=20), _droplet(100, steps=20)
    assert mg.lists.ml[2].shape[0] > 64 and ssor.lists.ml == T.NO_MULTILEVEL   # allocated when used
    its = [s.work.counters[T.C_CG_ITERS] / s.work.counters[T.C_CG_SOLVES] for s in (ssor, mg)]
    assert its[1] < 0.8 * its[0]
    assert ssor.n == mg.n
    v0, v1 = ssor.vel[:ssor.n], mg.vel[:mg.n]
    assert np.abs(v1 - v0).max() <= 1e-5 * np.abs(v0).max()
    assert np.abs(mg.pos[:mg.n] - ssor.pos[:ssor.n]).max() <= 1e-9


def test_multigrid_not_converged_falls_back_to_ssor_and_is_counted():
    from mps import timestep as T
    from mps.pressure import solve_pressure
    sim = _droplet(100, steps=10)
    ws, lists, cfg = sim.work, sim.lists, sim.cfg._replace(cg_tol=1e-12, cg_max_iter=3)
    n_rows, counters = _assemble(sim, cfg)
    lists = T._ensure_ml(cfg, n_rows, n_rows, ws, lists)
    press, raw = np.zeros(sim.n), np.zeros(sim.n)
    assert solve_pressure(cfg, sim.n, n_rows, T._poisson(ws, lists), press, raw, counters, n_rows, ws.parent)
    # 3 multigrid iterations, then SSOR's 3 (not converged either: counted as failed once)
    assert counters[T.C_CG_ITERS] == 6 and counters[T.C_CG_SOLVES] == 1 and counters[T.C_CG_FAILED] == 1


def test_a_run_below_the_threshold_has_no_multigrid_work_and_the_same_steps():
    """Fewer particles than multilevel_min_rows (or the switch off): the run's Lists.ml is
    NO_MULTILEVEL, so its step is compiled without the multigrid; it steps bit for bit as a
    run that has the work (a threshold within its particles) but never reaches it."""
    from mps import timestep as T
    unused, absent, off = _droplet(450, steps=20), _droplet(ML.ML_MIN_ROWS, steps=20), _droplet(0, steps=20)
    assert unused.lists.ml != T.NO_MULTILEVEL and unused.lists.ml[2].shape[0] == 64  # made, never grown
    assert absent.lists.ml == T.NO_MULTILEVEL and off.lists.ml == T.NO_MULTILEVEL
    for other in (absent, off):
        assert np.array_equal(other.pos[:other.n], unused.pos[:unused.n])
        assert np.array_equal(other.vel[:other.n], unused.vel[:unused.n])
        assert np.array_equal(other.work.counters, unused.work.counters)
