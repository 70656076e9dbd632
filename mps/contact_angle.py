"""The contact angle of a 3D drop on the plane z = 0, from a spherical cap fitted to its
particles (issue 14 item 2: the 3D check of the wettability model; docs/design.md §5.2).

Where the fluid ends. A particle stands for a cell of l0^3 around its centre; the layers sit
at z = l0, 2 l0, ... (the first at eq. 13's resting distance h = l0), so the fluid's lower
boundary is the bottom of the first layer's cells, z = l0/2 (the 3D droplet scene starts its
sphere there too, mps/scenes/droplet.py), and its free surface lies about l0/2 outside the
outermost particle centres. The fit therefore takes

- the **contact plane z = l0/2** (not the wall surface z = 0, which no fluid reaches, nor the
  first layer's centres z = l0), and
- the **surface sphere** concentric with the sphere through the outer centres, its radius
  R = R_c + l0/2 (a sphere offset by l0/2 along its normal is a concentric sphere).

Then cos(theta) = -(z_c - l0/2) / R, z_c the centre's height: theta > 90 deg when the centre
lies above the contact plane, as Young's angle inside the liquid. The cap's volume with this
R and plane is returned with the angle: it should be near N l0^3, a check of the two l0/2
offsets taken together (a plane at z = l0 or a sphere through the centres lose a layer).

The outer particles: from a first sphere fit to all particles above the first layer, the
directions from its centre are binned on equal-area cells spanning about BIN_L0 = 1.5 l0 of the
cap each, and in each bin the particle farthest from the centre is taken, of the bins whose
direction meets the sphere above the cut z = 1.5 l0 (below it the farthest particle is the cut,
not the cap) (the 3D analogue of the 2D analysis' front-
and rear-most particle of each row, mps/study/analysis.py `contact_angles`); the sphere is
fitted to those by linear least squares (x^2 + y^2 + z^2 = 2 a.x + c), then the outer set is
taken again from the new centre, a few times over. Particles in the first layer (z < 1.5 l0)
are left out of the fit: the wall's forces shape them, and the contact line is where the cap
meets the plane, not a point of the cap.
"""

import math

import numpy as np

FIRST_LAYER_TOP_L0 = 1.5      # particles below this height (in l0) are the first layer
CONTACT_PLANE_L0 = 0.5        # the fluid's lower boundary, z = l0/2
SURFACE_OFFSET_L0 = 0.5       # the free surface lies this far outside the outer centres
ITERATIONS = 4
BIN_L0 = 1.5                  # a direction cell spans about this many l0 of the cap


def fit_sphere(points):
    """Least-squares sphere through points (m, 3): (centre (3,), radius).

    The linear (algebraic) fit |p|^2 = 2 a.p + c, R^2 = c + |a|^2."""
    pts = np.asarray(points, float)
    if len(pts) < 4:
        raise ValueError(f"a sphere needs at least 4 points, got {len(pts)}")
    a = np.column_stack([2.0 * pts, np.ones(len(pts))])
    b = (pts ** 2).sum(axis=1)
    sol = np.linalg.lstsq(a, b, rcond=None)[0]
    centre = sol[:3]
    r2 = sol[3] + centre @ centre
    return centre, math.sqrt(max(r2, 0.0))


def outer_particles(points, centre, radius, bin_angle, z_min):
    """Indices of the particle farthest from `centre` in each cell of an equal-area grid of
    directions (polar rings of `bin_angle`, each ring cut into about 2 pi sin / bin_angle
    sectors), of the cells whose direction meets the sphere (centre, radius) at z >= z_min:
    below that the farthest particle of a direction is on the cut (the first layer, the
    plane), not on the cap."""
    d = np.asarray(points, float) - centre
    r = np.sqrt((d ** 2).sum(axis=1))
    cos_pol = np.clip(d[:, 2] / np.maximum(r, 1e-300), -1.0, 1.0)
    n_ring = max(1, int(round(math.pi / bin_angle)))
    # rings equal in cos(polar): equal area
    ring = np.minimum(((1.0 - cos_pol) / 2.0 * n_ring).astype(int), n_ring - 1)
    az = np.arctan2(d[:, 1], d[:, 0]) + math.pi
    keys = np.empty(len(d), np.int64)
    for k in range(n_ring):
        mid = math.acos(1.0 - 2.0 * (k + 0.5) / n_ring)
        n_sec = max(1, int(round(2.0 * math.pi * math.sin(mid) / bin_angle)))
        sel = ring == k
        keys[sel] = k * 100000 + np.minimum((az[sel] / (2 * math.pi) * n_sec).astype(int), n_sec - 1)
    best = {}
    hits = centre[2] + radius * cos_pol >= z_min
    for i in range(len(d)):
        if not hits[i]:
            continue
        key = keys[i]
        if key not in best or r[i] > r[best[key]]:
            best[key] = i
    return np.array(sorted(best.values()), np.int64)


def cap_contact_angle(points, l0_m):
    """Contact angle (degrees, inside the liquid) of a drop on the plane z = 0.

    points: (n, 3) particle positions (m) of the drop (e.g. its main cluster), z the wall
    normal. Returns a dict: theta_deg, the surface sphere's centre (m) and radius_m
    (= R_c + l0/2), the fitted sphere through the outer centres' radius_centres_m, the cap's
    volume_m3 above the contact plane z = l0/2, n_outer (particles the fit used), and
    contact_plane_m. theta is NaN (with n_outer) when fewer than 4 particles lie above the
    first layer.
    """
    pts = np.asarray(points, float)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    z_cut = FIRST_LAYER_TOP_L0 * l0_m
    upper = pts[pts[:, 2] >= z_cut]
    z_plane = CONTACT_PLANE_L0 * l0_m
    nan = {"theta_deg": math.nan, "centre_m": np.full(3, math.nan), "radius_m": math.nan,
           "radius_centres_m": math.nan, "volume_m3": math.nan, "n_outer": int(len(upper)),
           "contact_plane_m": z_plane}
    if len(upper) < 4:
        return nan
    centre, rc = fit_sphere(upper)
    use = np.arange(len(upper))
    for _ in range(ITERATIONS):
        if not (math.isfinite(rc) and rc > 0):
            return nan
        use = outer_particles(upper, centre, rc, BIN_L0 * max(l0_m / rc, 0.05), z_cut)
        if len(use) < 4:
            return nan
        centre, rc = fit_sphere(upper[use])
    radius = rc + SURFACE_OFFSET_L0 * l0_m
    cos_t = -(centre[2] - z_plane) / radius
    theta = math.degrees(math.acos(min(1.0, max(-1.0, cos_t))))
    # cap above the plane: height H = R (1 - cos(theta)) ... measured from the plane
    hgt = radius + (centre[2] - z_plane)
    hgt = min(max(hgt, 0.0), 2.0 * radius)
    volume = math.pi * hgt * hgt * (3.0 * radius - hgt) / 3.0
    return {"theta_deg": theta, "centre_m": centre, "radius_m": radius, "radius_centres_m": rc,
            "volume_m3": volume, "n_outer": int(len(use)), "contact_plane_m": z_plane}


def lattice_cap(l0_m, radius_m, theta_deg):
    """Synthetic drop: the simple-cubic sites (i, j, k) l0, k >= 1, inside the sphere of
    radius_m whose surface meets the contact plane z = l0/2 at theta_deg (centre on the z
    axis at height l0/2 - R cos(theta)). The cells of these sites fill the cap."""
    zc = CONTACT_PLANE_L0 * l0_m - radius_m * math.cos(math.radians(theta_deg))
    m = int(math.ceil(radius_m / l0_m)) + 1
    kmax = int(math.ceil((zc + radius_m) / l0_m)) + 1
    i = np.arange(-m, m + 1)
    k = np.arange(1, kmax + 1)
    g = np.array(np.meshgrid(i, i, k, indexing="ij")).reshape(3, -1).T * l0_m
    inside = ((g[:, 0] ** 2 + g[:, 1] ** 2 + (g[:, 2] - zc) ** 2) <= radius_m ** 2)
    return g[inside]
