"""The solver in 3D (docs/design.md §5.1, issue 14 item 1): the same compiled step with positions (n, 3)
and the plane wall z = 0 (docs/design.md §5). Each test is a few seconds of real physics."""

import math

import numpy as np
import pytest

from mps import api
from mps import params as P
from mps.errors import ParameterError
from mps.neighbours import build_list
from mps.scenes.droplet import droplet_particle_count_3d, droplet_positions_3d
from mps.simulation import Simulation
from mps.wall import plane_wall, wall_z_direct

RE = 3.1


def _params(l0_mm, k, angle_deg, **numerics):
    return P.Params(l0_m=l0_mm * 1e-3, dim=3).replace(k=k, angle_deg=angle_deg, **numerics)


def test_neighbour_list_3d_is_every_pair_once():
    """The 3D cell list's half stencil finds every pair within the cut-off exactly once."""
    rng = np.random.default_rng(3)
    n = 400
    pos = rng.uniform(-2.0, 2.0, size=(n, 3)) * np.array([1.0, 1.0, 0.5])
    cut = 0.6
    order = np.zeros(n, np.int64)
    start = np.zeros(n + 1, np.int64)
    nbr = build_list(pos, n, cut, np.zeros((n, 3)), order, np.zeros(n, np.int64), start,
                     np.zeros(8, np.int64))
    got = set()
    for s in range(n):
        i = order[s]
        for a in range(start[s], start[s + 1]):
            pair = (min(i, nbr[a]), max(i, nbr[a]))
            assert pair not in got
            got.add(pair)
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    want = {(i, j) for i in range(n) for j in range(i + 1, n) if d2[i, j] < cut * cut}
    assert got == want and len(want) > 500


def test_lone_particle_reaches_the_3d_terminal_velocity():
    """Eq. 17-18 in 3D: u = g sin(alpha) n0 lambda0 / (4 d nu k Z(l0)) with d = 3, k chosen
    for 0.3 m/s from the 3D coefficient (mps constants --dim 3)."""
    l0_mm, u_target = 1.0, 0.3
    coef = api.constants(dim=3)["mode_c_coefficient"]          # k / l0^2 for 0.47 m/s
    k = coef * l0_mm ** 2 * P.U_F_REFERENCE_M_S / u_target
    p = _params(l0_mm, k, 50.0)
    d = P.derive(p)
    u18 = p.physics.g_m_s2 * math.sin(math.radians(50.0)) / (
        d.friction_per_z_1_s * wall_z_direct(1.0, RE, 3))
    assert u18 == pytest.approx(u_target, rel=1e-12)
    sim = Simulation(p, [[0.0, 0.0, p.l0_m]], plane_wall())
    _times, rows, _ = sim.run(0.4, 0.01)
    assert sim.status() == ("ok", None)
    vx = rows[-1, 0]
    assert vx == pytest.approx(u18, rel=5e-3)
    assert abs(rows[-1, 1]) < 1e-12                      # nothing across the slope
    assert sim.pos[0, 2] == pytest.approx(p.l0_m, rel=1e-6)  # resting at h = l0 (eq. 13)


def test_cube_rests_on_a_horizontal_plane():
    """A 2 x 2 x 2 block at alpha = 0: no divergence, nothing detaches, the particles only
    settle (Kondo's diagonal attraction against the collision model) and the block does
    not move: by symmetry its mean velocity stays zero."""
    pos = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (1, 2)], float) * 1e-3
    sim = Simulation(_params(1.0, 20.0, 0.0), pos, plane_wall())
    _times, rows, _ = sim.run(0.2, 0.01)
    assert sim.status() == ("ok", None)
    assert rows[:, 6].max() == 0                          # n_detached
    assert np.abs(rows[:, 0:2]).max() < 1e-9              # mean vx, vy
    assert rows[:, 7].max() < 0.1                         # max speed, m/s
    assert rows[-1, 4] == 1.0                             # every particle within 1.5 l0 of the wall


def test_sphere_droplet_rests_on_a_horizontal_plane():
    """The 3D droplet scene (4.8 mm sphere, l0 = 1 mm, 58 particles, Poisson solved) at
    alpha = 0 for 0.25 s: no divergence, nothing detaches, its centroid moves slower than
    0.03 m/s (a sliding droplet: ~0.47 m/s) and stays within 1.5 l0 of the start. The same
    agitation as the 2D droplet at l0 = 1 mm and alpha = 0 (18 particles, 0.25 s: centroid
    speed up to 0.032 m/s, 1.03 mm of drift): MPS noise of a coarse droplet, not sliding."""
    pos = droplet_positions_3d(1e-3)
    assert len(pos) == droplet_particle_count_3d(1e-3) == 58
    sim = Simulation(_params(1.0, 20.0, 0.0), pos, plane_wall())
    _times, rows, _ = sim.run(0.25, 0.01)
    assert sim.status() == ("ok", None)
    assert sim.stats()["cg_solves"] > 0
    assert rows[:, 6].max() == 0
    assert np.hypot(rows[:, 0], rows[:, 1]).max() < 0.03
    c0 = pos.mean(axis=0)
    assert np.hypot(rows[-1, 2] - c0[0], rows[-1, 3] - c0[1]) < 1.5e-3


def test_3d_droplet_layout():
    """N = round(pi D^3 / (6 l0^3)) lattice sites, first layer at z = l0, deterministic,
    mirror-symmetric where the last shell is whole."""
    for l0_mm, n in ((1.345, 24), (2.127, 6), (3.008, 2), (4.254, 1), (1.0, 58)):
        pos = droplet_positions_3d(l0_mm * 1e-3)
        assert len(pos) == n
        assert pos[:, 2].min() == pytest.approx(l0_mm * 1e-3)
        assert np.array_equal(pos, droplet_positions_3d(l0_mm * 1e-3))
    pos = droplet_positions_3d(1.345e-3)
    assert np.allclose(pos[:, :2].mean(axis=0), 0.0, atol=1e-12)
    with pytest.raises(ParameterError, match="l0"):
        droplet_positions_3d(6e-3)


def test_bad_dimension_is_a_clear_error_and_3d_takes_threads():
    with pytest.raises(ParameterError, match="dim"):
        P.validate(P.Params(l0_m=1e-3, dim=4))
    # threads in 3D (tests/test_par3d.py): one particle, far below the threshold: serial steps
    sim = Simulation(_params(1.0, 20.0, 50.0, threads=2), [[0.0, 0.0, 1e-3]], plane_wall())
    # stat threads: the request capped at numba's threads (tests/conftest.py starts it with 1)
    import numba
    assert sim.advance(5) and sim.stats()["threaded_steps"] == 0
    assert sim.stats()["threads"] == min(2, numba.config.NUMBA_NUM_THREADS)
    with pytest.raises(ParameterError, match="components"):
        Simulation(_params(1.0, 20.0, 50.0), [[0.0, 1e-3]], plane_wall())


def test_run_droplet_3d_writes_the_droplet_output(tmp_path):
    """run_droplet(dim=3) / mps droplet --dim 3: the sphere scene, the same netCDF output
    with the third components (vz, cz, snapshot_z, snapshot_vz, volume_mm3)."""
    from mps.cli import main
    ds = api.run_droplet(2.127, 60.0, t_end_s=0.05, sample_dt_s=0.01, dim=3,
                         snapshot_times_s=(0.05,))
    assert ds.attrs["status"] == "ok" and ds.attrs["param_dim"] == 3
    assert int(ds.n_particles) == 6 and float(ds.volume_mm3) == pytest.approx(6 * 2.127 ** 3)
    assert ds.snapshot_z.shape == (1, 6) and (ds.snapshot_z.values > 0).all()
    assert float(ds.vx[-1]) > 0.0 and "across" in ds.vy.attrs["long_name"]
    out = tmp_path / "d3.nc"
    assert main(["droplet", "--dim", "3", "--l0", "4.254", "--k", "240", "--t-end", "0.02",
                 "--threads", "2", "--no-progress", "--out", str(out)]) == 0
    import xarray as xr
    with xr.open_dataset(out) as back:  # 1 particle: below the threshold, the serial step ran
        assert back.attrs["param_threads"] == 2 and back.attrs["stat_threaded_steps"] == 0


def test_bad_dimension_on_the_command_line_writes_no_file(tmp_path, capsys):
    from mps.cli import main
    for argv in (["--dim", "4", "--l0", "1.0"], ["--dim", "3", "--l0", "5.0"],
                 ["--dim", "3", "--l0", "1.0", "--threads", "0"]):
        out = tmp_path / "bad.nc"
        assert main(["droplet", *argv, "--k", "20", "--t-end", "0.01", "--no-progress",
                     "--out", str(out)]) == 2
        assert not out.exists()
    # the size-aware k's map is calibrated on 2D droplets: refused in 3D, no file
    assert main(["droplet", "--dim", "3", "--l0", "1.0", "--k-model", "size", "--t-end", "0.01",
                 "--no-progress", "--out", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert "dim = 4" in err and "no particle in 3D" in err and "threads = 0" in err
    assert "k_model = 'size'" in err and "2D droplets" in err
