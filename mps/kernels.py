"""MPS weight function, lattice constants and Kondo's inter-particle potential.

Everything here is dimension-free where it can be: distances in units of l0,
so the same numbers serve every resolution. Compiled pieces are used by the
operators in the time loop; the Python helpers build the constants once.
"""

import math

import numpy as np
from numba import njit

DIM = 2  # the paper's simulations are two-dimensional


@njit(cache=True)
def weight(r, re):
    """MPS weight w(r) = re/r - 1 for r < re, else 0 (paper eq. 4)."""
    if r >= re or r <= 0.0:
        return 0.0
    return re / r - 1.0


@njit(cache=True)
def potential_force_factor(r, l0, re):
    """dP/dr divided by the potential constant: (r - l0)(r - re) (eq. 9).

    With a positive constant c the pair force on i from j is
    c (r - l0)(r - re) (r_i - r_j)/r: attraction for l0 < r < re, repulsion
    for r < l0. (The paper writes C < 0 and a sign that cancels it.)
    """
    if r >= re:
        return 0.0
    return (r - l0) * (r - re)


def potential_phi(r, l0, re):
    """Kondo's potential shape phi(r) (eq. 8); its derivative is (r-l0)(r-re)."""
    r = np.asarray(r, dtype=float)
    phi = (r - 1.5 * l0 + 0.5 * re) * (r - re) ** 2 / 3.0
    return np.where(r <= re, phi, 0.0)


def _lattice_offsets(reach):
    """Integer lattice offsets (i, j) != (0, 0) with |(i, j)| < reach."""
    m = int(math.ceil(reach)) + 1
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    i = i.ravel()
    j = j.ravel()
    r = np.hypot(i, j)
    keep = (r > 0) & (r < reach)
    return i[keep], j[keep], r[keep]


def lattice_n0(re_over_l0):
    """Reference number density n0 of a perfect square lattice (dimensionless)."""
    _, _, r = _lattice_offsets(re_over_l0)
    return float(np.sum(re_over_l0 / r - 1.0))


def lattice_lambda0(re_over_l0):
    """Laplacian coefficient lambda0 / l0^2 = sum r^2 w / sum w over the lattice."""
    _, _, r = _lattice_offsets(re_over_l0)
    w = re_over_l0 / r - 1.0
    return float(np.sum(r * r * w) / np.sum(w))


def surface_tension_lattice_sum(re_over_l0):
    """S / l0^3: the potential phi summed across a cut through the lattice.

    Cut the lattice between two rows; the energy to separate the halves per
    unit cut length l0 is 2 sigma l0 = C * S (Kondo et al. 2007). S sums
    phi(r_ij) over every particle i of one column above the cut and every
    particle j below it. In units of l0 (so the result is S / l0^3).
    """
    re = re_over_l0
    m = int(math.ceil(re)) + 1
    total = 0.0
    for yi in range(0, m + 1):           # rows above the cut: y = yi + 1/2
        for yj in range(0, m + 1):       # rows below: y = -(yj + 1/2)
            dy = yi + yj + 1.0
            for dx in range(-m, m + 1):
                r = math.hypot(dx, dy)
                if r < re:
                    total += float(potential_phi(r, 1.0, re))
    return total
