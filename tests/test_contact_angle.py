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


def test_coarse_sessile_drops_order_by_their_contact_angle():
    """Real physics, coarse and short (issue 14's "a sessile drop's angle (coarse, short)", a
    few seconds): the 4.8 mm sphere at l0 = 0.8 mm (113 particles) on the horizontal plane
    for 0.1 s, the cap fitted every 10 ms from 60 ms. At this l0 a 60 deg cap would be 3.5 l0
    high, within the wall's range re = 3.1 l0: the drop spreads into one layer (every
    particle at z = l0 from 50 ms on; no cap, theta_fit NaN), the smallest angle there is;
    90 deg fits 92 +- 6 deg, 120 deg 122 +- 8 (the 0.5 s runs: 91.7 and 119.6; README
    "Three dimensions: sessile drops"). Checked: the 60 deg drop is a film, 90 deg within 70
    to 115 deg, 120 deg above 100 deg and above 90 deg's fit."""
    from mps.tools.sessile3d import sessile_run
    fit = {th: sessile_run(0.8, th, t_end_s=0.1, sample_dt_s=0.01, window_s=0.045)
           for th in (60.0, 90.0, 120.0)}
    for r in fit.values():
        assert r["status"] == "ok" and r["detached"] == 0
    assert math.isnan(fit[60.0]["theta_fit_deg"])
    assert fit[60.0]["cz_mm"] == pytest.approx(0.8, abs=0.01)
    assert 70.0 < fit[90.0]["theta_fit_deg"] < 115.0
    assert fit[120.0]["theta_fit_deg"] > max(100.0, fit[90.0]["theta_fit_deg"])
    assert fit[60.0]["cz_mm"] < fit[90.0]["cz_mm"] < fit[120.0]["cz_mm"]


@pytest.mark.slow
def test_sessile_drops_order_by_their_contact_angle():
    """Real physics, short (about 30 s): the 4.8 mm sphere at l0 = 0.5 mm (463 particles),
    where a 60 deg cap (4.5 l0 high) forms, on the horizontal plane for 0.1 s at theta = 60,
    90 and 120 deg, the cap fitted every 10 ms from 60 ms. The 0.5 s runs settle by 0.3 s to
    57.6 / 95.3 / 111.4 deg; at 0.1 s they are 57 / 100 / 111 deg. Checked: 60 deg fits at
    least 30 deg below 120 deg, and 90 deg within 75 to 115 deg."""
    from mps.tools.sessile3d import sessile_run
    fit = {th: sessile_run(0.5, th, t_end_s=0.1, sample_dt_s=0.01, window_s=0.045)
           for th in (60.0, 90.0, 120.0)}
    for r in fit.values():
        assert r["status"] == "ok" and r["detached"] == 0
    assert fit[60.0]["theta_fit_deg"] < fit[120.0]["theta_fit_deg"] - 30.0
    assert 75.0 < fit[90.0]["theta_fit_deg"] < 115.0
    assert fit[60.0]["cz_mm"] < fit[90.0]["cz_mm"] < fit[120.0]["cz_mm"]


def test_sessile_tool_prints_the_table(tmp_path, capsys):
    """python -m mps.tools.sessile3d: a Markdown row per run and the CSV; bad input exits 2."""
    from mps.tools.sessile3d import main
    out = tmp_path / "s.csv"
    assert main(["--l0", "1.0", "--theta", "90", "--t-end", "0.03", "--window", "0.02",
                 "--csv", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| 1 | 58 | 90 |" in text and out.exists()
    assert main(["--l0", "6.0", "--theta", "90", "--t-end", "0.03"]) == 2
    assert "no particle" in capsys.readouterr().err
