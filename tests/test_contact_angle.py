"""The contact angle of a 3D drop from a spherical cap (mps.contact_angle; issue 14 item 2):
the fit on synthetic caps of known angle, and a short sessile-drop run of the solver."""

import math

import numpy as np
import pytest

from mps import contact_angle as CA

L0 = 1e-3


@pytest.mark.parametrize("theta", [60.0, 90.0, 120.0])
def test_points_on_a_sphere_give_its_angle_exactly(theta):
    """Points on the sphere through the outer centres (radius R - l0/2, the surface sphere's
    concentric twin) above the first layer: the fit recovers the surface sphere and theta."""
    rng = np.random.default_rng(1)
    radius = 6 * L0
    zc = CA.CONTACT_PLANE_L0 * L0 - radius * math.cos(math.radians(theta))
    v = rng.normal(size=(4000, 3))
    pts = v / np.linalg.norm(v, axis=1)[:, None] * (radius - 0.5 * L0) + [1e-3, -2e-3, zc]
    pts = pts[pts[:, 2] >= 1.5 * L0]
    fit = CA.cap_contact_angle(pts, L0)
    assert fit["theta_deg"] == pytest.approx(theta, abs=1e-6)
    assert fit["radius_m"] == pytest.approx(radius, rel=1e-9)
    assert fit["contact_plane_m"] == 0.5 * L0


@pytest.mark.parametrize("theta", [60.0, 90.0, 120.0])
def test_lattice_cap_angle_within_a_few_degrees(theta):
    """The simple-cubic sites inside a cap of radius 10 l0 meeting z = l0/2 at theta (650 to
    3500 particles): theta within 5 deg (the staircase biases the fit up by 2 to 4 deg), the
    same on a lattice shifted along the wall, and the cap's volume within 12 % of N l0^3."""
    pts = CA.lattice_cap(L0, 10 * L0, theta)
    assert pts[:, 2].min() == pytest.approx(L0)
    fit = CA.cap_contact_angle(pts, L0)
    assert fit["theta_deg"] == pytest.approx(theta, abs=5.0)
    shifted = CA.cap_contact_angle(pts + [0.3 * L0, 0.1 * L0, 0.0], L0)
    assert shifted["theta_deg"] == pytest.approx(fit["theta_deg"], abs=0.5)
    assert fit["volume_m3"] / (len(pts) * L0 ** 3) == pytest.approx(1.0, abs=0.12)


def test_too_few_particles_above_the_first_layer_is_nan():
    film = np.array([[i, j, 1.0] for i in range(5) for j in range(5)]) * L0
    fit = CA.cap_contact_angle(film, L0)
    assert math.isnan(fit["theta_deg"])
    with pytest.raises(ValueError):
        CA.fit_sphere(film[:3])
