"""Droplet physics: layout, rest, analytic single-particle terminal velocity, trends."""

import math

import numpy as np
import pytest

from mps import run_droplet
from mps.api import constants, make_params
from mps.params import derive
from mps.scenes.droplet import _is_mirror_symmetric, droplet_particle_count, droplet_positions

TABLE2 = [(0.200, 452, 18.08), (0.300, 201, 18.09), (0.500, 72, 18.00), (0.800, 28, 17.92),
          (0.900, 22, 17.82), (1.000, 18, 18.00), (1.345, 10, 18.09), (2.127, 4, 18.10),
          (3.008, 2, 18.10), (4.254, 1, 18.10)]


@pytest.mark.parametrize("l0_mm,n,vol", TABLE2)
def test_table2_particle_counts(l0_mm, n, vol):
    pos = droplet_positions(l0_mm * 1e-3)
    assert droplet_particle_count(l0_mm * 1e-3) == n
    assert len(pos) == n
    assert round(n * l0_mm ** 2, 2) == pytest.approx(vol, abs=0.011)
    # on the lattice, first row at the resting distance h = l0, no duplicates
    assert np.allclose(pos[:, 1].min(), l0_mm * 1e-3)
    assert len({(round(x / 1e-9), round(y / 1e-9)) for x, y in pos}) == n


def test_layout_symmetric_where_possible():
    for l0_mm, _n, _ in TABLE2:
        pos = droplet_positions(l0_mm * 1e-3)
        if l0_mm != 0.300:  # N = 201 cuts a tie group: one site of a mirror pair is left out
            assert _is_mirror_symmetric(pos[:, 0], pos[:, 1], l0_mm * 1e-3), l0_mm


def _single_particle_uf(l0_mm, k, angle_deg):
    p = make_params(l0_mm, k, angle_deg)
    c = constants(l0_mm)
    d = derive(p)
    # eq. 17-18 solved for u_f: g sin(alpha) lambda0 n0 / (4 d nu k Z(r_w))
    return d.gx * d.lambda0_m2 * d.n0 / (4 * 2 * p.physics.nu_m2_s * k * c["wall_z_rest"])


@pytest.mark.parametrize("l0_mm,k,angle,friction", [
    (4.254, 250.0, 50.0, "implicit"), (2.0, 40.0, 30.0, "implicit"), (3.0, 300.0, 75.0, "explicit")])
def test_single_particle_reaches_eq18_terminal_velocity(l0_mm, k, angle, friction):
    uf = _single_particle_uf(l0_mm, k, angle)
    gamma = 4 * 2 * 1e-6 * k * constants(l0_mm)["wall_z_rest"] / (
        constants(l0_mm)["lambda0_l0sq"] * (l0_mm * 1e-3) ** 2 * constants(l0_mm)["n0"])
    t_end = max(12.0 / gamma, 0.05)   # 12 relaxation times: e^-12 of the start is left
    ds = run_droplet(l0_mm, k, angle, t_end_s=t_end, sample_dt_s=t_end / 40,
                     positions=[[0.0, l0_mm * 1e-3]], implicit_friction=(friction == "implicit"))
    assert ds.attrs["status"] == "ok"
    # The particle sits at the resting distance h = l0, where the table holds Z(l0)
    # exactly; what is left is the e^-12 transient and the window mean of it.
    assert float(ds.vx[-1]) == pytest.approx(uf, rel=1e-4)
    assert float(ds.cy[-1]) == pytest.approx(l0_mm * 1e-3, rel=1e-9)
    assert int(ds.cg_iterations_mean) == 0 and ds.attrs["stat_cg_solves"] == 0  # lone particle: no PPE


@pytest.mark.parametrize("l0_mm,k", [(0.5, 19.0), (1.0, 15.0), (2.127, 68.0)])
def test_droplet_at_rest_on_horizontal_wall(l0_mm, k):
    # alpha = 0: no force along the wall. What moves is the method's own particle-scale
    # noise: surface particles jitter under the potential force (internal speeds of
    # 0.1-0.3 m/s at these l0, barely damped by water's viscosity at the particle
    # scale), and the minimum-pressure gradient does not conserve momentum exactly.
    # The bound: the centroid's mean velocity over the run stays below 3 % of the
    # sliding speed (0.47 m/s), the resolution at which this noise could bias a
    # terminal velocity, and the instantaneous mean x-velocity below 10 % of it.
    u_slide = 0.47
    t_end = 0.3
    ds = run_droplet(l0_mm, k, 0.0, t_end_s=t_end, sample_dt_s=0.01)
    assert ds.attrs["status"] == "ok"
    assert abs(float(ds.cx[-1] - ds.cx[0])) / t_end < 0.03 * u_slide
    assert np.abs(ds.vx.values).max() < 0.10 * u_slide
    assert int(ds.n_detached.max()) == 0
    # it does not slide off, and it settles onto the wall rather than floating up
    assert float(ds.cy[-1]) <= float(ds.cy[0])


def test_terminal_velocity_trends_with_angle_and_k():
    # coarse l0 (N = 4) to stay fast; 1 s is ~ 15 relaxation times at these k
    v = {}
    for angle, k in [(30.0, 60.0), (60.0, 60.0), (60.0, 120.0)]:
        ds = run_droplet(2.127, k, angle, t_end_s=1.0, terminal_window_s=0.3)
        assert ds.attrs["status"] == "ok"
        v[angle, k] = float(ds.terminal_velocity)
    assert v[60.0, 60.0] > v[30.0, 60.0] > 0
    assert v[60.0, 120.0] < v[60.0, 60.0]


@pytest.mark.parametrize("l0_mm,n,_", TABLE2)
def test_every_table2_droplet_runs_stably(l0_mm, n, _):
    t_end = 0.05 if l0_mm < 0.45 else 0.4
    k = 20.0 if l0_mm < 0.85 else 13.63 * l0_mm ** 2
    ds = run_droplet(l0_mm, k, 50.0, t_end_s=t_end, sample_dt_s=t_end / 20)
    assert ds.attrs["status"] == "ok"
    for name in ("vx", "vy", "cx", "cy", "max_speed"):
        assert np.isfinite(ds[name].values).all()
    # every particle is either in the main cluster or counted as detached
    assert np.all(ds.n_main.values + ds.n_detached.values == n)
    assert int(ds.n_particles) == n
    assert float(ds.volume_mm2) == pytest.approx(n * l0_mm ** 2)
    assert float(ds.max_speed.max()) < 2.0        # no blow-up: terminal speeds are ~0.5 m/s
    assert float(ds.vx[-1]) > 0                   # it slides down the slope


def test_same_inputs_identical_output():
    a = run_droplet(0.8, 12.0, 50.0, t_end_s=0.1, sample_dt_s=0.01)
    b = run_droplet(0.8, 12.0, 50.0, t_end_s=0.1, sample_dt_s=0.01)
    for name in ("vx", "vy", "cx", "cy", "contact_fraction", "n_main"):
        assert np.array_equal(a[name].values, b[name].values)
    assert float(a.terminal_velocity) == float(b.terminal_velocity)


def test_main_cluster_velocity_excludes_detached_particle():
    # a droplet plus one far-away particle at rest: the droplet velocity must be that
    # of the droplet alone, and the stray particle is reported as detached
    l0 = 2.127e-3
    pos = np.vstack([droplet_positions(l0), [[-0.05, l0]]])
    ds = run_droplet(2.127, 60.0, 50.0, t_end_s=0.2, sample_dt_s=0.01, positions=pos)
    ref = run_droplet(2.127, 60.0, 50.0, t_end_s=0.2, sample_dt_s=0.01)
    assert int(ds.n_detached[-1]) == 1
    assert np.allclose(ds.vx.values, ref.vx.values, rtol=0, atol=1e-12)


def test_terminal_velocity_window_attrs():
    ds = run_droplet(4.254, 250.0, t_end_s=0.4, sample_dt_s=0.01, terminal_window_s=0.1)
    attrs = ds.terminal_velocity.attrs
    assert attrs["units"] == "m s-1"
    assert attrs["window_start_s"] == pytest.approx(0.3)
    sel = ds.time.values > 0.3 + 1e-12
    assert float(ds.terminal_velocity) == pytest.approx(float(ds.vx.values[sel].mean()))
    assert math.isfinite(float(ds.terminal_drift))


def test_large_k_dt_implicit_friction_stable_explicit_diverges():
    # lone particle, l0 = 2 mm: gamma = 4 d nu k Z(l0) / (lambda0 n0) = 0.2928 k 1/s.
    # k = 2e5 gives dt * gamma = 2.93 with dt = 5e-5: explicit Euler amplifies the
    # velocity by |1 - dt gamma| = 1.93 per step and blows up; the implicit treatment
    # damps by 1/(1 + dt gamma) and lands on eq. 18's u_f.
    l0_mm, k, angle = 2.0, 2.0e5, 50.0
    uf = _single_particle_uf(l0_mm, k, angle)
    start = [[0.0, l0_mm * 1e-3]]
    imp = run_droplet(l0_mm, k, angle, t_end_s=0.01, sample_dt_s=0.001, positions=start)
    assert imp.attrs["status"] == "ok"
    assert float(imp.vx[-1]) == pytest.approx(uf, rel=1e-9)
    # the explicit one is refused at input ...
    from mps.params import ParameterError
    with pytest.raises(ParameterError, match="friction_explicit"):
        run_droplet(l0_mm, k, angle, t_end_s=0.01, positions=start, implicit_friction=False)
    # ... and, forced, the solver itself detects the blow-up and says where
    exp = run_droplet(l0_mm, k, angle, t_end_s=0.01, sample_dt_s=0.001, positions=start,
                      implicit_friction=False, check_dt=False)
    assert exp.attrs["status"].startswith("diverged")
    assert 0 < exp.attrs["diverged_step"] < 200
    assert math.isnan(float(exp.terminal_velocity))
