"""The provisional update (forces.provisional_update, semi-implicit Euler with the wall
friction explicit or implicit): the 2D path written out and the loop over components of
3D give u* and r* as the formulas say, to the bit."""

import numpy as np
import pytest

from mps.api import make_params
from mps.forces import provisional_update
from mps.simulation import make_config, wall_tables


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("implicit", [True, False])
def test_provisional_update_is_semi_implicit_euler(dim, implicit):
    p = make_params(1.0, 15.0, dim=dim, implicit_friction=implicit)
    cfg = make_config(p, *wall_tables(p.numerics.re, dim)[:2])
    rng = np.random.default_rng(dim + 2 * implicit)
    n = 37
    pos = rng.normal(size=(n, dim))
    vel = rng.normal(size=(n, dim))
    acc = rng.normal(size=(n, dim)) * 10.0
    gamma = np.abs(rng.normal(size=n)) * 1e3
    gamma[::5] = 0.0  # particles off the wall: no friction
    dt = cfg.dt
    if implicit:
        u = (vel + dt * acc) * (1.0 / (1.0 + dt * gamma))[:, None]
    else:
        u = vel + dt * (acc - gamma[:, None] * vel)
    r = pos + dt * u
    provisional_update(cfg, pos, vel, n, acc, gamma)
    assert np.array_equal(vel, u)
    assert np.array_equal(pos, r)


def test_implicit_friction_brakes_without_reversing_at_any_k_dt():
    p = make_params(1.0, 15.0)
    cfg = make_config(p, *wall_tables(p.numerics.re)[:2])
    n = 4
    vel = np.array([[0.5, -0.2], [-1.0, 0.3], [2.0, 0.0], [1e-3, 1e-3]])
    v0 = vel.copy()
    pos = np.zeros((n, 2))
    gamma = np.array([0.0, 1.0, 1e6, 1e12]) / cfg.dt  # dt * gamma from 0 to 1e12
    provisional_update(cfg, pos, vel, n, np.zeros((n, 2)), gamma)
    assert np.array_equal(vel[0], v0[0])                  # no friction: unchanged
    assert np.all(np.sign(vel) * np.sign(v0) >= 0)        # never reversed
    assert np.all(np.abs(vel[1:]) < np.abs(v0[1:]) + (v0[1:] == 0))  # braked
