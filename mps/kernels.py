"""MPS weight function, lattice constants and Kondo's inter-particle potential.

Everything here is dimension-free where it can be: distances in units of l0,
so the same numbers serve every resolution. Compiled pieces are used by the
operators in the time loop; the Python helpers build the constants once.
"""

import itertools
import math

import numpy as np
from numba import njit

from .errors import ParameterError

DIM = 2  # the paper's dimension: the default of Params.dim (the time loop takes its d from Params)
DIMS = (2, 3)  # the dimensions the constants below are built for (docs/design.md §5, issue 14)


def check_dim(dim):
    """Raise ParameterError unless dim is one of DIMS (2: the paper, 3: docs/design.md §5)."""
    if isinstance(dim, bool) or dim not in DIMS:
        raise ParameterError(f"dim = {dim!r} is outside its valid range: one of "
                             f"{', '.join(str(d) for d in DIMS)}")
    return int(dim)


def lateral_offsets(m, dim):
    """Integer offsets in the dim - 1 directions along a cut line or plane, |each| <= m.

    In 2D the integers -m..m in order; in 3D their pairs, row-major. The sums
    over a cut (surface_tension_lattice_sum) and over the virtual wall
    half-lattice (mps.wall) run over these, so one loop serves both dimensions.
    """
    return itertools.product(range(-m, m + 1), repeat=check_dim(dim) - 1)


@njit(cache=True)
def weight(r, re):
    """MPS weight w(r) = re/r - 1 for r < re, else 0 (paper eq. 4)."""
    if r >= re or r <= 0.0:
        return 0.0
    return re / r - 1.0


@njit(cache=True)
def cutoff_distance(r2, re2):
    """r = sqrt(r2) for 0 < r2 < re2, else re: a pair outside (0, re) is evaluated at r = re,
    where w (eq. 4) vanishes. By arithmetic, not a branch, which would be mispredicted on
    the quarter of a half list's pairs that lie in its skin; sqrt(re*re) == re exactly in
    binary floating point, so the bits are those of the branch."""
    return np.sqrt(min(r2, re2) + (r2 == 0.0) * re2)


@njit(cache=True)
def within_or_inf(p, inside):
    """p if inside, else +inf (a pressure that does not count in a minimum), by arithmetic:
    max(p, -inf) = p, max(p, +inf) = +inf; about half of the compact list's pairs lie
    beyond re_grad, so a branch here is a coin toss."""
    return max(p, (1.0 - 2.0 * inside) * np.inf)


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


def _lattice_distances(reach, dim=2):
    """|offset| of the integer lattice offsets != 0 with |offset| < reach, in dim dimensions.

    The square (dim = 2) or simple cubic (dim = 3) lattice, in units of l0, in
    row-major order of the offsets. The squared length of an integer offset is
    an exact integer, so its square root is the correctly rounded distance (in
    2D the same bits as the hypot this replaced).
    """
    m = int(math.ceil(reach)) + 1
    axis = np.arange(-m, m + 1)
    grids = np.meshgrid(*([axis] * check_dim(dim)), indexing="ij")
    r = np.sqrt(sum(g.ravel() * g.ravel() for g in grids).astype(float))
    return r[(r > 0) & (r < reach)]


def lattice_n0(re_over_l0, dim=2):
    """Reference number density n0 of a perfect lattice (dimensionless).

    dim = 2: the square lattice (the paper's n0); dim = 3: the simple cubic
    lattice (n0(3.1) = 54.321, n0(2.1) = 14.419).
    """
    r = _lattice_distances(re_over_l0, dim)
    return float(np.sum(re_over_l0 / r - 1.0))


def lattice_lambda0(re_over_l0, dim=2):
    """Laplacian coefficient lambda0 / l0^2 = sum r^2 w / sum w over the lattice.

    dim = 2: the square lattice; dim = 3: the simple cubic one (3.2434 at re = 3.1).
    """
    r = _lattice_distances(re_over_l0, dim)
    w = re_over_l0 / r - 1.0
    return float(np.sum(r * r * w) / np.sum(w))


def surface_tension_lattice_sum(re_over_l0, dim=2):
    """S / l0^3: the potential phi summed across a cut through the lattice.

    Kondo et al. (2007, the paper's ref. [4]): the surface energy per unit
    area is half the potential energy of the pairs across a cut, per unit
    area. Cut the lattice between two rows (2D) or two planes (3D) of
    particles. S sums phi(r_ij) over every particle i of one column above
    the cut and every particle j below it: one column is the share of one
    lattice cell of the cut, l0 of cut length in 2D, l0^2 of cut area in 3D.
    Separating the halves creates two free surfaces over that cell, so

        2D: 2 sigma l0   = C * S   ->  C_ff = 2 sigma l0 / S    (N/m^3, per unit depth)
        3D: 2 sigma l0^2 = C * S   ->  C_ff = 2 sigma l0^2 / S  (N/m^2 = J/m^3)

    (phi, eq. 8, is cubic in length, so S / l0^3 is the same number at every
    l0; the paper's C is negative, C here is its magnitude, as in
    potential_force_factor.) The sum runs over the rows (planes) above the cut
    at height yi + 1/2, those below at -(yj + 1/2) and the lateral offsets of
    lateral_offsets(); in units of l0 (so the result is S / l0^3).
    """
    re = re_over_l0
    m = int(math.ceil(re)) + 1
    total = 0.0
    for yi in range(0, m + 1):           # rows above the cut: y = yi + 1/2
        for yj in range(0, m + 1):       # rows below: y = -(yj + 1/2)
            dy = yi + yj + 1.0
            for lateral in lateral_offsets(m, dim):
                r = math.hypot(*lateral, dy)
                if r < re:
                    total += float(potential_phi(r, 1.0, re))
    return total
