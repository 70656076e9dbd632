"""Droplet scene (paper 3, Table 2): a circle of d = 4.8 mm (or any d) at rest on the wall.

Layout. N = round(pi d^2 / (4 l0^2)) particles: the N sites of a square
lattice of spacing l0 nearest the circle's centre. The lattice rows sit at
y = l0, 2 l0, ... (the first row at the resting distance h = l0 from the
wall, y = 0). The centre is at height l0/2 + d/2, so the circle's lowest
point is where the first row's cells begin; horizontally it is at x = 0 and
the lattice columns are either at x = i l0 or at x = (i + 1/2) l0.
Ties at equal distance are broken by (|x|, y, x), and of the two column
offsets we keep the one whose chosen set is mirror-symmetric about x = 0,
then the one with the smaller sum of squared distances; this reproduces
Table 2's N for all ten l0 and keeps every droplet symmetric where N allows.
"""

import math

import numpy as np

from ..params import DROPLET_DIAMETER_MM, ParameterError

DIAMETER_M = DROPLET_DIAMETER_MM * 1e-3


def droplet_particle_count(l0_m, diameter_m=DIAMETER_M):
    return int(round(math.pi * diameter_m ** 2 / (4.0 * l0_m ** 2)))


def _nearest_sites(l0, n, x_off, cy):
    reach = int(math.ceil(math.sqrt(n))) + 3
    i = np.arange(-reach, reach + 1)
    j = np.arange(0, 2 * reach + 1)
    ii, jj = np.meshgrid(i, j, indexing="ij")
    x = (ii.ravel() + x_off) * l0
    y = (jj.ravel() + 1.0) * l0
    d2 = (x ** 2 + (y - cy) ** 2) / l0 ** 2
    # round so that exact ties compare equal whatever the float noise
    key_d2 = np.round(d2, 9)
    order = np.lexsort((x, y, np.round(np.abs(x) / l0, 9), key_d2))
    pick = order[:n]
    return x[pick], y[pick], float(np.sum(d2[pick]))


def _is_mirror_symmetric(x, y, l0):
    a = {(round(xi / l0, 6), round(yi / l0, 6)) for xi, yi in zip(x, y, strict=True)}
    b = {(round(-xi / l0, 6), round(yi / l0, 6)) for xi, yi in zip(x, y, strict=True)}
    return a == b


# the largest droplet a scene builds: 10^7 particles take about 6 GB in the step's work
MAX_DROPLET_PARTICLES = 10_000_000


def _check_size(n, l0_m, diameter_m):
    if n > MAX_DROPLET_PARTICLES:
        raise ParameterError(f"diameter = {diameter_m * 1e3:g} mm at l0 = {l0_m * 1e3:g} mm holds {n:.3g} "
                             f"particles, more than the {MAX_DROPLET_PARTICLES:.0e} a droplet scene builds")


def droplet_positions(l0_m, diameter_m=DIAMETER_M):
    """Initial particle positions (N, 2) in metres, sorted by (y, x)."""
    if not (isinstance(diameter_m, (int, float)) and math.isfinite(diameter_m) and diameter_m > 0):
        raise ParameterError(f"diameter = {diameter_m!r} m is outside its valid range (0, inf)")
    n = droplet_particle_count(l0_m, diameter_m)
    if n < 1:
        l0_max = diameter_m * math.sqrt(math.pi / 2.0)  # where round(N) drops to 0
        d_min = l0_m * math.sqrt(2.0 / math.pi)
        raise ParameterError(
            f"diameter = {diameter_m * 1e3:g} mm holds no particle at l0 = {l0_m * 1e3:g} mm: l0 must be "
            f"in (0, {l0_max * 1e3:.4g}) mm for it, or the diameter >= {d_min * 1e3:.4g} mm")
    _check_size(n, l0_m, diameter_m)
    cy = 0.5 * l0_m + 0.5 * diameter_m
    best = None
    for x_off in (0.0, 0.5):
        x, y, cost = _nearest_sites(l0_m, n, x_off, cy)
        sym = _is_mirror_symmetric(x, y, l0_m)
        key = (not sym, round(cost, 9), x_off)
        if best is None or key < best[0]:
            best = (key, x, y)
    _, x, y = best
    order = np.lexsort((x, y))
    return np.column_stack([x[order], y[order]])


# ---- The 3D droplet (docs/design.md §5.1, issue 14): a sphere of diameter d at rest on the plane z = 0.
#
# N = round(pi d^3 / (6 l0^3)) particles: the N sites of a simple cubic lattice of spacing l0
# nearest the sphere's centre. The lattice layers sit at z = l0, 2 l0, ... (the first at the
# resting distance h = l0), the centre at height l0/2 + d/2 (the sphere's lowest point where
# the first layer's cells begin), horizontally at x = y = 0, with the lattice columns at
# x = (i + ox) l0, y = (j + oy) l0 for an offset (ox, oy) of 0 or 1/2 each. Ties at equal
# distance are broken by (x^2 + y^2, z, |x|, |y|, x, y): nearest the vertical axis, then
# lowest, then the x - y order. Of the column offsets we keep the one whose chosen set is
# symmetric under x -> -x and y -> -y, then under x <-> y, then the smallest sum of squared
# distances, then the smaller offset.


def droplet_particle_count_3d(l0_m, diameter_m=DIAMETER_M):
    return int(round(math.pi * diameter_m ** 3 / (6.0 * l0_m ** 3)))


# A lattice droplet whose volume differs from its circle's (sphere's) by more than this
# fraction is said to be another size: N = round(...) leaves a droplet of few particles far
# from the diameter asked for (3.4 mm at l0 = 4.254 mm is one particle, 1.99 times the volume).
VOLUME_NOTE_FRACTION = 0.1


def lattice_volume_ratio(n, l0_m, diameter_m, dim=2):
    """N l0^dim over the circle's area pi d^2 / 4 (dim 2) or the sphere's volume pi d^3 / 6
    (any one length unit; numbers or numpy arrays)."""
    exact = math.pi * diameter_m ** 2 / 4.0 if dim == 2 else math.pi * diameter_m ** 3 / 6.0
    return n * l0_m ** dim / exact


def lattice_volume_note(ratio, n, l0_m, diameter_m, dim=2):
    """A sentence when the lattice droplet, of lattice_volume_ratio `ratio`, is another size
    than asked for (VOLUME_NOTE_FRACTION), else None."""
    if abs(ratio - 1.0) <= VOLUME_NOTE_FRACTION:
        return None
    shape = "circle" if dim == 2 else "sphere"
    return (f"the lattice droplet of {n} particle{'s' if n > 1 else ''} holds {ratio:.2f} times the "
            f"volume of a {diameter_m * 1e3:g} mm {shape}: at l0 = {l0_m * 1e3:g} mm it is a droplet "
            f"of {diameter_m * 1e3 * ratio ** (1.0 / dim):.3g} mm")


def _nearest_sites_3d(l0, n, ox, oy, cz):
    reach = int(math.ceil(n ** (1.0 / 3.0))) + 3
    i = np.arange(-reach, reach + 1)
    k = np.arange(0, 2 * reach + 1)
    ii, jj, kk = np.meshgrid(i, i, k, indexing="ij")
    x = (ii.ravel() + ox) * l0
    y = (jj.ravel() + oy) * l0
    z = (kk.ravel() + 1.0) * l0
    d2 = (x ** 2 + y ** 2 + (z - cz) ** 2) / l0 ** 2
    rnd = lambda v: np.round(v, 9)  # noqa: E731  exact ties compare equal whatever the float noise
    order = np.lexsort((y, x, rnd(np.abs(y) / l0), rnd(np.abs(x) / l0), z,
                        rnd((x ** 2 + y ** 2) / l0 ** 2), rnd(d2)))
    pick = order[:n]
    return x[pick], y[pick], z[pick], float(np.sum(d2[pick]))


def _symmetries_3d(x, y, z, l0):
    """(mirror-symmetric in x and in y, symmetric under x <-> y) of a set of sites."""
    key = lambda a, b, c: {(round(p / l0, 6), round(q / l0, 6), round(r / l0, 6))  # noqa: E731
                           for p, q, r in zip(a, b, c, strict=True)}
    s = key(x, y, z)
    mirror = s == key(-x, y, z) and s == key(x, -y, z)
    return mirror, s == key(y, x, z)


def droplet_positions_3d(l0_m, diameter_m=DIAMETER_M):
    """Initial particle positions (N, 3) in metres of the 3D droplet, sorted by (z, y, x)."""
    if not (isinstance(diameter_m, (int, float)) and math.isfinite(diameter_m) and diameter_m > 0):
        raise ParameterError(f"diameter = {diameter_m!r} m is outside its valid range (0, inf)")
    n = droplet_particle_count_3d(l0_m, diameter_m)
    if n < 1:
        l0_max = diameter_m * (math.pi / 3.0) ** (1.0 / 3.0)  # where round(N) drops to 0
        d_min = l0_m * (3.0 / math.pi) ** (1.0 / 3.0)
        raise ParameterError(
            f"diameter = {diameter_m * 1e3:g} mm holds no particle in 3D at l0 = {l0_m * 1e3:g} mm: l0 "
            f"must be in (0, {l0_max * 1e3:.4g}) mm for it, or the diameter >= {d_min * 1e3:.4g} mm")
    _check_size(n, l0_m, diameter_m)
    cz = 0.5 * l0_m + 0.5 * diameter_m
    best = None
    for ox, oy in ((0.0, 0.0), (0.5, 0.5), (0.0, 0.5), (0.5, 0.0)):
        x, y, z, cost = _nearest_sites_3d(l0_m, n, ox, oy, cz)
        mirror, swap = _symmetries_3d(x, y, z, l0_m)
        key = (not mirror, not swap, round(cost, 9), ox + oy, ox)
        if best is None or key < best[0]:
            best = (key, x, y, z)
    _, x, y, z = best
    order = np.lexsort((x, y, z))
    return np.column_stack([x[order], y[order], z[order]])
