"""The Poisson solve: CG against a direct sparse solve of the same system."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mps.api import make_params
from mps.pressure import PoissonSystem, assemble, classify, number_density, pcg
from mps.scenes.droplet import droplet_positions
from mps.simulation import Simulation
from mps.wall import flat_wall


def _assembled_system(l0_mm, steps):
    p = make_params(l0_mm, 15.0)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 5.0))
    sim.advance(steps)
    ws, (nbr, wpair, pair_idx, a_val, _ml), cfg = sim.work, sim.lists, sim.cfg
    a_col, cnbr = pair_idx[0], pair_idx[1]
    number_density(cfg, sim.pos, sim.n, ws.order, ws.start, nbr, ws.wall_d, ws.wall_on, sim.z_tab,
                   ws.nd, ws.nd_fluid, wpair, ws.cstart, cnbr)
    n_rows, _ = classify(cfg, sim.n, ws.order, ws.cstart, ws.cstart[1:], cnbr, ws.nd, wpair, ws.row_of,
                         ws.parent, ws.anchored)
    system = PoissonSystem(ws.a_start, a_col, a_val, ws.a_diag, ws.rhs, ws.particle_of, ws.x, ws.cg,
                           sim.lists.ml)
    nnz = assemble(cfg, sim.n, ws.order, ws.cstart, ws.cstart[1:], cnbr, ws.nd, ws.nd_fluid, wpair, ws.row_of,
                   system)
    ws.a_start[n_rows] = nnz
    rows = np.repeat(np.arange(n_rows), np.diff(ws.a_start[:n_rows + 1]))
    assert (a_col[:nnz] > rows).all(), "the list must give the strict upper triangle"
    upper = sp.csr_matrix((a_val[:nnz], (rows, a_col[:nnz])), shape=(n_rows, n_rows))
    a = upper + upper.T + sp.diags(ws.a_diag[:n_rows])
    return sim, n_rows, a, ws


@pytest.mark.parametrize("l0_mm", [0.5, 0.8])
def test_cg_equals_direct_solve(l0_mm):
    sim, n_rows, a, ws = _assembled_system(l0_mm, 300)
    assert n_rows > 5, "the case must have interior particles"
    assert abs(a - a.T).max() < 1e-12 * abs(a).max()      # symmetric
    b = ws.rhs[:n_rows].copy()
    direct = spla.spsolve(a.tocsc(), b)
    for omega in (1.0, sim.cfg.ssor_omega, 1.8):
        x = np.zeros(sim.n)
        its = pcg(n_rows, ws.a_start, sim.lists[2][0], sim.lists[3], ws.a_diag, b, x,
                  omega, 1e-12, 2000, ws.cg)
        assert its > 0
        assert np.allclose(x[:n_rows], direct, rtol=1e-8, atol=1e-8 * np.abs(direct).max())


def test_unanchored_cluster_becomes_dirichlet():
    # A fabricated number density: every particle "interior" -> no Dirichlet anchor,
    # a singular Laplacian. classify must turn them into surface particles.
    sim, n_rows, a, ws = _assembled_system(0.5, 10)
    cfg = sim.cfg
    wpair, cnbr = sim.lists[1], sim.lists[2][1]
    ws.nd[:sim.n] = 2 * cfg.n0
    n_rows2, unanchored = classify(cfg, sim.n, ws.order, ws.cstart, ws.cstart[1:],
                                   cnbr, ws.nd, wpair, ws.row_of,
                                   ws.parent, ws.anchored)
    assert n_rows2 == 0 and unanchored == sim.n


def _assemble_both_ways(sim):
    """The one-sweep classify_assemble and the reference classify + assemble."""
    from mps.pressure import classify_assemble
    ws, (_nbr, wpair, pair_idx, a_val, _ml), cfg = sim.work, sim.lists, sim.cfg
    n = sim.n
    cnbr = pair_idx[1]
    out = []
    for fast in (True, False):
        u_start = np.zeros(n + 1, np.int64)
        u_col = np.zeros(len(a_val), np.int64)
        u_val = np.zeros(len(a_val))
        diag, rhs, po, row_of = np.zeros(n), np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.int64)
        system = PoissonSystem(u_start, u_col, u_val, diag, rhs, po, np.zeros(n), np.zeros((8, n)),
                               sim.lists.ml)
        if fast:
            n_rows, nnz, unanchored = classify_assemble(
                cfg, n, ws.order, ws.cstart, ws.cstart[1:], cnbr, ws.nd, ws.nd_fluid, wpair, row_of,
                ws.parent, ws.anchored, system)
        else:
            n_rows, unanchored = classify(cfg, n, ws.order, ws.cstart, ws.cstart[1:],
                                          cnbr, ws.nd, wpair, row_of,
                                          ws.parent, ws.anchored)
            nnz = assemble(cfg, n, ws.order, ws.cstart, ws.cstart[1:],
                           cnbr, ws.nd, ws.nd_fluid, wpair, row_of,
                           system)
        out.append((n_rows, nnz, unanchored, row_of, u_start[:n_rows], u_col[:nnz], u_val[:nnz],
                    diag[:n_rows], rhs[:n_rows], po[:n_rows]))
    return out


def test_one_sweep_assembly_equals_reference():
    sim, n_rows, a, ws = _assembled_system(0.5, 300)
    fast, ref = _assemble_both_ways(sim)
    assert fast[2] == 0 and ref[2] == 0
    assert fast[0] == ref[0] == n_rows and fast[1] == ref[1]
    for x, y in zip(fast[3:], ref[3:], strict=True):
        assert np.array_equal(x, y)


def test_unanchored_part_is_found_beside_an_anchored_droplet():
    # two droplets far apart; the second one's number density is fabricated "interior"
    # everywhere, so it has no Dirichlet anchor while the first one is normal. The
    # one-sweep assembly must report it, and the step's fallback (classify) must make
    # exactly those particles surface and keep every row of the first droplet.
    from mps.pressure import poisson_system
    p = make_params(0.8, 15.0)
    one = droplet_positions(p.l0_m)
    two = one + np.array([0.05, 0.0])
    sim = Simulation(p, np.vstack([one, two]), flat_wall(-0.1, 5.0))
    sim.advance(50)
    ws, (nbr, wpair, pair_idx, a_val, _ml), cfg = sim.work, sim.lists, sim.cfg
    number_density(cfg, sim.pos, sim.n, ws.order, ws.start, nbr, ws.wall_d, ws.wall_on, sim.z_tab,
                   ws.nd, ws.nd_fluid, wpair, ws.cstart, pair_idx[1])
    m = len(one)
    rows_alone = int((ws.nd[:m] >= cfg.beta * cfg.n0).sum())
    ws.nd[m:sim.n] = 2 * cfg.n0
    fast, ref = _assemble_both_ways(sim)
    assert fast[2] == m and ref[2] == m          # every particle of the second droplet
    counters = np.zeros_like(ws.counters)
    system = PoissonSystem(ws.a_start, pair_idx[0], a_val, ws.a_diag, ws.rhs, ws.particle_of, ws.x,
                           ws.cg, sim.lists.ml)
    n_rows = poisson_system(cfg, sim.n, ws.order, ws.cstart, ws.cstart[1:],
                            pair_idx[1], ws.nd, ws.nd_fluid, wpair,
                            ws.row_of, ws.parent, ws.anchored, system, counters)
    assert n_rows == ref[0] == rows_alone
    assert counters[4] == m
    assert (ws.row_of[m:sim.n] == -1).all()
    assert np.array_equal(ws.particle_of[:n_rows], ref[9])


def test_lists_that_must_grow_give_the_same_steps():
    """timestep.Lists are reallocated when a rebuild needs more room (and returned, a
    tuple being immutable): a run started with lists too short takes the same steps."""
    from mps.timestep import Lists
    p = make_params(0.5, 17.6)
    runs = []
    for short in (False, True):
        sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 5.0))
        if short:
            sim.lists = Lists(np.zeros(64, np.int64), np.zeros((64, 2)), np.zeros((2, 64), np.int64),
                              np.zeros(64), sim.lists.ml)
        rows = [sim.sample()]
        for _ in range(3):
            sim.advance(100)
            rows.append(sim.sample())
        runs.append((np.array(rows), sim.pos[:sim.n].copy(), sim.lists.nbr.shape[0]))
    assert runs[1][2] > 64
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
