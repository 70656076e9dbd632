"""The Poisson solve: CG against a direct sparse solve of the same system."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mps.api import make_params
from mps.pressure import assemble, classify, number_density, pcg
from mps.scenes.droplet import droplet_positions
from mps.simulation import Simulation
from mps.wall import flat_wall


def _assembled_system(l0_mm, steps):
    p = make_params(l0_mm, 15.0)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 5.0))
    sim.advance(steps)
    ws, (nbr, wpair, pair_idx, a_val), cfg = sim.work, sim.growable, sim.cfg
    a_col, cnbr = pair_idx[0], pair_idx[1]
    number_density(cfg, sim.pos, sim.n, ws.order, ws.start, nbr, ws.wall_d, ws.wall_on, sim.z_tab,
                   ws.nd, ws.nd_fluid, wpair, ws.cstart, cnbr)
    n_rows, _ = classify(cfg, sim.n, ws.order, ws.cstart, cnbr, ws.nd, wpair, ws.row_of,
                         ws.parent, ws.anchored)
    nnz = assemble(cfg, sim.n, ws.order, ws.cstart, cnbr, ws.nd, ws.nd_fluid, wpair, ws.row_of,
                   ws.a_start, a_col, a_val, ws.a_diag, ws.rhs, ws.particle_of)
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
        its = pcg(n_rows, ws.a_start, sim.growable[2][0], sim.growable[3], ws.a_diag, b, x,
                  omega, 1e-12, 2000, ws.cg)
        assert its > 0
        assert np.allclose(x[:n_rows], direct, rtol=1e-8, atol=1e-8 * np.abs(direct).max())


def test_unanchored_cluster_becomes_dirichlet():
    # A fabricated number density: every particle "interior" -> no Dirichlet anchor,
    # a singular Laplacian. classify must turn them into surface particles.
    sim, n_rows, a, ws = _assembled_system(0.5, 10)
    cfg = sim.cfg
    wpair, cnbr = sim.growable[1], sim.growable[2][1]
    ws.nd[:sim.n] = 2 * cfg.n0
    n_rows2, unanchored = classify(cfg, sim.n, ws.order, ws.cstart, cnbr, ws.nd, wpair, ws.row_of,
                                   ws.parent, ws.anchored)
    assert n_rows2 == 0 and unanchored == sim.n
