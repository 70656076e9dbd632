"""Weight function, lattice constants, potential and wall tables against direct sums."""

import math

import numpy as np
import pytest

from mps import kernels
from mps.wall import build_wall_tables, table_lookup, wall_fwet_direct, wall_z_direct


def test_weight_function():
    re = 3.1
    assert kernels.weight(1.0, re) == pytest.approx(2.1)
    assert kernels.weight(3.1, re) == 0.0          # zero at and beyond re (eq. 4)
    assert kernels.weight(5.0, re) == 0.0
    assert kernels.weight(2.0, re) == pytest.approx(0.55)


def _direct_n0(re):
    total = 0.0
    for i in range(-5, 6):
        for j in range(-5, 6):
            r = math.hypot(i, j)
            if 0 < r < re:
                total += re / r - 1
    return total


def test_lattice_constants_match_spec_and_direct_sum():
    assert kernels.lattice_n0(3.1) == pytest.approx(18.976, abs=5e-4)
    assert kernels.lattice_n0(2.1) == pytest.approx(6.5397, abs=5e-5)
    assert kernels.lattice_lambda0(3.1) == pytest.approx(2.4485, abs=5e-5)
    assert kernels.lattice_n0(3.1) == pytest.approx(_direct_n0(3.1), rel=1e-12)
    assert kernels.surface_tension_lattice_sum(3.1) == pytest.approx(9.697, abs=5e-4)


def test_potential_force_signs():
    l0, re = 1.0, 3.1
    # attraction for l0 < r < re: the factor (r-l0)(r-re) is negative, so the force
    # c * factor * (r_i - r_j)/r points from i towards j
    for r in (1.2, 2.0, 3.0):
        assert kernels.potential_force_factor(r, l0, re) < 0
    for r in (0.3, 0.9):
        assert kernels.potential_force_factor(r, l0, re) > 0   # repulsion
    assert kernels.potential_force_factor(1.0, l0, re) == 0.0
    assert kernels.potential_force_factor(3.5, l0, re) == 0.0
    # phi has its derivative equal to the force factor (eq. 8 -> 9)
    r = np.linspace(0.2, 3.0, 50)
    h = 1e-6
    dphi = (kernels.potential_phi(r + h, l0, re) - kernels.potential_phi(r - h, l0, re)) / (2 * h)
    assert np.allclose(dphi, [(x - l0) * (x - re) for x in r], atol=1e-6)


def test_wall_table_against_direct_sum():
    r0, dr, z, f = build_wall_tables(3.1)
    for x in (0.37, 0.8, 1.0, 1.55, 2.2, 3.05):
        assert table_lookup(z, r0, dr, x) == pytest.approx(wall_z_direct(x, 3.1), rel=2e-3, abs=1e-4)
        assert table_lookup(f, r0, dr, x) == pytest.approx(wall_fwet_direct(x, 3.1), rel=2e-3, abs=1e-4)
    assert table_lookup(z, r0, dr, 3.2) == 0.0


def test_wall_half_lattice_completes_n0():
    # a particle in the first row of a lattice filling the half-plane above the wall:
    # fluid half-lattice (rows above, and its own row) + Z(l0) must give n0
    fluid = 0.0
    for i in range(-4, 5):
        for j in range(0, 5):
            r = math.hypot(i, j)
            if 0 < r < 3.1:
                fluid += 3.1 / r - 1
    assert fluid + wall_z_direct(1.0, 3.1) == pytest.approx(kernels.lattice_n0(3.1), rel=1e-12)


def test_mode_c_coefficient_eq19():
    from mps.api import constants
    c = constants()
    assert c["mode_c_coefficient"] == pytest.approx(13.63, rel=0.01)
