"""A step the divergence guard rejects is retaken in sub-steps (Numerics.step_retries).

The hard case is a real one: the reference flow (l0 = 0.2 mm, k = 14.208, 167 mm^2/s,
seed 2) where, 0.31 s in, a particle just created at the inlet is pulled onto the pile
at about 1 m/s and closes to 0.28 l0 of another in one step; the pressure gradient
then throws it 45 mm (README "Stabilisers").
"""

import numpy as np
import pytest

from mps import run_droplet, run_flow
from mps.errors import ParameterError
from mps.timestep import RETRY_MIN, with_dt

WALL_TIME = ("wall_time_s", "particle_steps_per_s")


def test_with_dt_changes_dt_only():
    from mps.api import make_params
    from mps.scenes.droplet import droplet_positions
    from mps.simulation import Simulation
    from mps.wall import flat_wall
    p = make_params(1.0, 15.0)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
    assert with_dt(sim.cfg, 1.25e-5) == sim.cfg._replace(dt=1.25e-5)


def test_a_run_no_step_of_which_is_rejected_is_unchanged():
    a = run_droplet(1.0, 15.0, t_end_s=0.2, step_retries=0)
    b = run_droplet(1.0, 15.0, t_end_s=0.2)          # default: 2
    assert b.attrs["stat_retried_steps"] == 0 and b.attrs["param_step_retries"] == 2
    for name in a.data_vars:
        if name not in WALL_TIME:
            assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name


def test_the_reference_flows_rejected_step_is_retaken():
    args = (0.2, 14.208, 167.0, 2)
    kw = dict(t_end_s=0.315, line_mm=500.0, sample_dt_s=0.005)
    old = run_flow(*args, step_retries=0, **kw)
    assert old.attrs["status"].startswith("diverged") and old.attrs["diverged_step"] == 6217
    new = run_flow(*args, **kw)
    assert new.attrs["status"] == "ok"
    assert new.attrs["stat_retried_steps"] == 1 and new.attrs["stat_retry_depth_max"] == 1
    # identical up to the step the guard rejected (the samples before 6217 * dt = 0.31085 s)
    m = int(np.sum(old.time.values < 0.3105))
    assert m > 50 and np.array_equal(old.mean_vx.values[:m], new.mean_vx.values[:m])
    assert int(new.n_created[-1]) == int(new.n_alive[-1]) + int(new.removed_end + new.removed_out)


def test_a_dt_too_large_still_stops_with_the_reason():
    # dt 3x past the capillary limit (the stability suite's case): every step would need
    # sub-steps; the run spends its budget of RETRY_MIN retakes and stops, diverged
    ds = run_droplet(0.2, 14.3, t_end_s=0.1, dt_s=2.0e-4, check_dt=False)
    assert ds.attrs["status"].startswith("diverged")
    assert ds.attrs["stat_retried_steps"] <= RETRY_MIN


@pytest.mark.parametrize("bad", [-1, 7, 1.5, True])
def test_bad_step_retries_is_refused(bad):
    with pytest.raises(ParameterError, match="step_retries"):
        run_droplet(1.0, 15.0, t_end_s=0.01, step_retries=bad)
