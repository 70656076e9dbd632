"""Harada's polygon wall: walls are line segments, not particles (eq. 12-13).

A fluid particle at distance r_iw from a segment sees the virtual wall
particles of a half-lattice in front of it: rows at depths r_iw + m l0
(m = 0, 1, ...) below it, columns at n l0 (n integer) along the wall. Its
number density and viscous-Laplacian share the weight sum Z(r_iw) (eq. 12);
wettability is the Kondo force of the same virtual particles. Both are
tabulated once over r_iw / l0 in [0, re] and interpolated linearly.

The resting distance of a fluid particle on the wall is h = l0: eq. 13 puts a
particle closer than h back to h within one step, and at h the wettability
force (theta = 90 deg) points into the wall, so a particle there stays there.
That is also the first row of a lattice that fills the half-plane: Z(l0)
plus the fluid half-lattice gives n0 exactly.

In 3D (docs/design.md §5, issue 14; `dim=3` below) the wall is a plane and the virtual
particles a simple cubic half-lattice: planes at depths r_iw + m l0, sites at
(n1, n2) l0 along the wall. The resting distance is the same h = l0 (eq. 13 is
the same in 3D), and Z(l0) plus the fluid half-lattice again gives the 3D n0.
"""

import math

import numpy as np
from numba import njit

from .kernels import lateral_offsets

# The weight diverges at r -> 0; the table starts here (in units of l0).
# Eq. 13 never lets a particle get this close to the wall for long.
TABLE_R_MIN = 0.05
TABLE_BINS_PER_L0 = 200


def _half_lattice_sums(r_over_l0, re_over_l0, dim=2):
    """Z(r) and the normal wettability force factor at distance r (units of l0).

    The virtual wall particles sit in rows (2D) or planes (3D) at depth
    r + m below the fluid particle, at the lateral offsets of
    mps.kernels.lateral_offsets (n in 2D, (n1, n2) in 3D).
    """
    re = re_over_l0
    m_max = int(math.ceil(re)) + 1
    z = 0.0
    f_normal = 0.0
    for m in range(0, m_max + 1):
        dy = r_over_l0 + m
        if dy >= re:
            break
        for lateral in lateral_offsets(m_max, dim):
            rho = math.hypot(*lateral, dy)
            if rho < re and rho > 0.0:
                z += re / rho - 1.0
                # Kondo pair force factor (rho-1)(rho-re) along (r_i - r_v)/rho;
                # its normal component carries dy/rho.
                f_normal += (rho - 1.0) * (rho - re) * dy / rho
    return z, f_normal


def build_wall_tables(re_over_l0, dim=2):
    """Tables over r_iw / l0 from TABLE_R_MIN to re: Z and the wettability factor.

    Returns (r0, dr, z_table, fwet_table), all dimensionless. Physical values:
    Z as is; wettability normal force = C_fs * l0^2 * fwet (positive: away
    from the wall), in N per unit depth in 2D and in N in 3D (C_fs in N/m^3
    or N/m^2, mps.kernels.surface_tension_lattice_sum). dim = 3: a plane
    wall and the simple cubic half-lattice.
    """
    n = int(math.ceil((re_over_l0 - TABLE_R_MIN) * TABLE_BINS_PER_L0)) + 1
    r = TABLE_R_MIN + np.arange(n) / TABLE_BINS_PER_L0
    z = np.empty(n)
    f = np.empty(n)
    for i, ri in enumerate(r):
        z[i], f[i] = _half_lattice_sums(ri, re_over_l0, dim)
    return TABLE_R_MIN, 1.0 / TABLE_BINS_PER_L0, z, f


def wall_z_direct(r_over_l0, re_over_l0, dim=2):
    """Z(r) by direct summation (for tests and the constants report)."""
    return _half_lattice_sums(r_over_l0, re_over_l0, dim)[0]


def wall_fwet_direct(r_over_l0, re_over_l0, dim=2):
    """The wettability factor fwet(r) by direct summation (see build_wall_tables)."""
    return _half_lattice_sums(r_over_l0, re_over_l0, dim)[1]


@njit(cache=True)
def table_lookup(table, r0, dr, x):
    """Linear interpolation in a table starting at r0 with step dr; 0 past its end."""
    if x < r0:
        x = r0
    s = (x - r0) / dr
    i = int(s)
    if i >= table.shape[0] - 1:
        return 0.0
    t = s - i
    return table[i] * (1.0 - t) + table[i + 1] * t


def flat_wall(x_start, x_end):
    """One segment along y = 0 from x_start to x_end, fluid on the +y side.

    Returns segments as an (S, 6) array: ax, ay, bx, by, nx, ny, with n the
    unit normal pointing into the fluid.
    """
    if not x_end > x_start:
        raise ValueError("wall segment needs x_end > x_start")
    return np.array([[x_start, 0.0, x_end, 0.0, 0.0, 1.0]])


@njit(cache=True)
def nearest_wall(px, py, segments):
    """Signed distance to the nearest segment and the fluid-side unit normal.

    A particle is seen by a segment only where its foot point lies on it; the
    distance is signed (negative behind the wall) so eq. 13 can push a
    penetrated particle back. Returns (distance, nx, ny, found).
    """
    best = 1e300
    bnx = 0.0
    bny = 1.0
    found = False
    for s in range(segments.shape[0]):
        ax = segments[s, 0]
        ay = segments[s, 1]
        bx = segments[s, 2]
        by = segments[s, 3]
        nx = segments[s, 4]
        ny = segments[s, 5]
        tx = bx - ax
        ty = by - ay
        length2 = tx * tx + ty * ty
        t = ((px - ax) * tx + (py - ay) * ty) / length2
        if t < 0.0 or t > 1.0:
            continue
        d = (px - ax) * nx + (py - ay) * ny
        if abs(d) < abs(best):
            best = d
            bnx = nx
            bny = ny
            found = True
    return best, bnx, bny, found


# ---- The 3D wall (docs/design.md §5): planes, the analogue of a flat segment. A plane is a row
# (px, py, pz, nx, ny, nz) of an (S, 6) array: a point on it and the unit normal into the
# fluid. A plane has no edges, so every particle sees it (found is always True when S > 0).


def plane_wall():
    """The plane z = 0, fluid on the +z side: the slope of a 3D run (x down the slope,
    y across it, the tilt in gravity). The (1, 6) planes array of nearest_plane."""
    return np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])


@njit(cache=True)
def nearest_plane(px, py, pz, planes):
    """Signed distance to the nearest plane and its fluid-side unit normal (3D).

    Returns (distance, nx, ny, nz, found). For the plane z = 0 the distance is
    (x * 0 + y * 0) + z * 1 = z exactly: the last coordinate.
    """
    best = 1e300
    bnx = 0.0
    bny = 0.0
    bnz = 1.0
    found = False
    for s in range(planes.shape[0]):
        nx = planes[s, 3]
        ny = planes[s, 4]
        nz = planes[s, 5]
        d = (px - planes[s, 0]) * nx + (py - planes[s, 1]) * ny + (pz - planes[s, 2]) * nz
        if abs(d) < abs(best):
            best = d
            bnx = nx
            bny = ny
            bnz = nz
            found = True
    return best, bnx, bny, bnz, found
