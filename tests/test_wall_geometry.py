"""The step's wall geometry and eq. 13's push (mps/forces.py wall_geometry,
mps/pressure.py add_wall_push): the loops over particles against the per-particle
functions of mps/wall.py, in 2D (segments) and 3D (planes)."""

import numpy as np

from mps.forces import wall_geometry
from mps.pressure import add_wall_push
from mps.wall import nearest_plane, nearest_wall

# A V-shaped wall of two segments (fluid above) and a point past both ends.
SEGMENTS = np.array([[-1.0, 1.0, 0.0, 0.0, 1.0 / 2 ** 0.5, 1.0 / 2 ** 0.5],
                     [0.0, 0.0, 2.0, 1.0, -1.0 / 5 ** 0.5, 2.0 / 5 ** 0.5]])
PLANES = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.3, 0.0, 0.6, -0.8]])


def _work(n):
    return np.zeros(n), np.zeros(n), np.zeros(n), np.full(n, 7.0), np.zeros(n, np.bool_)


def test_wall_geometry_2d_is_nearest_wall_per_particle():
    rng = np.random.default_rng(3)
    pos = np.vstack([rng.uniform([-1.5, -0.2], [2.5, 1.5], (40, 2)), [[5.0, 0.1]]])
    d, nx, ny, nz, on = _work(len(pos))
    wall_geometry(pos, len(pos) - 1, SEGMENTS, d, nx, ny, nz, on)  # the last one is not asked for
    for i in range(len(pos) - 1):
        assert (d[i], nx[i], ny[i], on[i]) == nearest_wall(pos[i, 0], pos[i, 1], SEGMENTS)
    assert d[-1] == 0.0 and not on[-1]
    assert np.all(nz == 7.0)  # 2D leaves the z normal alone
    assert on[:-1].sum() >= 30 and (~on[:-1]).sum() >= 1  # both kinds were met


def test_wall_geometry_3d_is_nearest_plane_per_particle():
    rng = np.random.default_rng(4)
    pos = rng.uniform(-0.5, 0.5, (30, 3))
    d, nx, ny, nz, on = _work(len(pos))
    wall_geometry(pos, len(pos), PLANES, d, nx, ny, nz, on)
    for i in range(len(pos)):
        assert (d[i], nx[i], ny[i], nz[i], on[i]) == nearest_plane(*pos[i], PLANES)


def test_wall_push_moves_only_particles_closer_than_h_back_to_h():
    h, dt = 1.0e-3, 5.0e-5
    d = np.array([0.2e-3, 1.0e-3, 1.5e-3, -0.1e-3, 0.5e-3])
    on = np.array([True, True, True, True, False])
    nx, ny, nz = np.array([0.0, 0.0, 0.0, 0.6, 0.0]), np.array([1.0, 1.0, 1.0, 0.8, 1.0]), np.zeros(5)
    dvel = np.tile([0.1, -0.2], (5, 1))
    add_wall_push(5, h, dt, d, nx, ny, nz, on, dvel)
    push = (h - d) / dt
    expect = np.tile([0.1, -0.2], (5, 1))
    for i in (0, 3):  # closer than h and seen by the wall; at h exactly, beyond it or unseen: no push
        expect[i] += push[i] * np.array([nx[i], ny[i]])
    assert np.array_equal(dvel, expect)
    # 3D: the push has a z component along the plane's normal
    dvel3 = np.zeros((1, 3))
    add_wall_push(1, h, dt, d[:1], np.array([0.0]), np.array([0.6]), np.array([0.8]), on[:1], dvel3)
    assert np.allclose(dvel3[0], push[0] * np.array([0.0, 0.6, 0.8]), rtol=0, atol=1e-12)
