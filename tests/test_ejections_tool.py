"""The ejection tracer (mps/ejections.py): the energy bound, and what it records."""

import numpy as np
import pytest

from mps.api import make_params
from mps.ejections import (
    RECORD_VARIABLES,
    case_table,
    energy_bound_m_s,
    follow_report,
    summary,
    trace_simulation,
)
from mps.scenes.flow import FlowSimulation


def test_energy_bound_is_a_frictionless_slide():
    # from rest, 1 m down a 30 degree slope: v^2 = 2 g sin(30) = g
    assert energy_bound_m_s(0.0, 9.8, 30.0, 1.0, 0.0) == pytest.approx(9.8 ** 0.5)
    # rising 0.1 m off a horizontal wall costs 2 g 0.1 of v^2
    assert energy_bound_m_s(2.0, 9.8, 0.0, 0.0, 0.1) == pytest.approx((4.0 - 1.96) ** 0.5)
    assert energy_bound_m_s(0.0, 9.8, 50.0, 0.0, 1.0) == 0.0  # out of reach: no speed


def _lone_particles(speeds_m_s):
    """A flow scene with no inflow worth the name and lone particles 5 mm above the wall,
    20 mm apart, each moving down the slope at its speed."""
    p = make_params(1.0, 15.0)
    pos = [[0.05 + 0.02 * i, 5e-3] for i in range(len(speeds_m_s))]
    vel = [[v, 0.0] for v in speeds_m_s]
    return FlowSimulation(p, p.l0_m, 1e-12, 0, 0.02, 0.4, initial_positions=pos,
                          initial_velocities=vel)


def test_each_flagged_particle_is_recorded_once_with_its_bound():
    # lone particles (no water near): one at 3 m/s is flagged on the first step; one at
    # 1.0 m/s is never flagged in 20 steps; one at 1.405 m/s is flagged once gravity along
    # the slope (7.5 m/s^2) takes it past 1.41 m/s. Both flagged ones are faster than a
    # slide from where they were first seen at the inlet's 0.47 m/s could make them:
    # energy the inlet did not give them, here the test's own start
    sim = _lone_particles([3.0, 1.0, 1.405])
    records = trace_simulation(sim, 20, follow=(2, 99))
    by_id = {r["id"]: r for r in records}
    assert set(by_id) == {0, 2}
    assert by_id[0]["time_s"] == pytest.approx(5e-5)
    late = by_id[2]
    assert late["speed_m_s"] > 1.41 and late["time_s"] > 5e-5
    assert late["own_speed_max_before_m_s"] < late["speed_m_s"]  # it sped up while detached
    for r in records:
        assert r["near_n"] == 0 and np.isnan(r["near_speed_max_m_s"])
        assert r["energy_bound_m_s"] < 0.5 and r["above_energy_bound"]
    assert int(sim.inlet_state()["ejected"]) == len(records) == 2 and sim.untraced == 0
    assert summary(records)[0] == "ejections: 2; above the energy bound (kicked): 2"
    # a followed particle: every step, its speed changing by gravity alone (g dt = 4.9e-4 m/s)
    rows = sim.follow_history[2]
    assert len(rows) == 20 and sim.follow_history[99] == []
    assert max(r[4] for r in rows) < 1e-3 and rows[-1][7] == 1.0
    assert follow_report(99, [])[0] == "id 99: never in the domain"
    assert follow_report(2, rows)[0].startswith(f"id 2: flagged at t = {late['time_s']:.4f} s")


def test_stepping_one_at_a_time_changes_nothing():
    p = make_params(1.0, 15.0)
    a = FlowSimulation(p, p.l0_m, 333e-6, 3, 0.05, 0.03)
    b = FlowSimulation(p, p.l0_m, 333e-6, 3, 0.05, 0.03)
    a.advance(1000)
    assert trace_simulation(b, 1000) == []
    assert a.n == b.n > 10
    assert np.array_equal(a.pos[:a.n], b.pos[:b.n]) and np.array_equal(a.vel[:a.n], b.vel[:b.n])


def _traced(records, l0_mm=0.5, seed=0, band_m=0.012):
    import xarray as xr
    data = {f"ejection_{f}": ("ejection", np.array([r[f] for r in records], dtype=float))
            for f in RECORD_VARIABLES}
    ds = xr.Dataset(data)
    ds.attrs.update({"l0_mm": l0_mm, "k": 19.0, "inflow_mm2_s": 1000.0, "seed": seed,
                     "eject_height_m": band_m, "eject_speed_m_s": 1.41, "run_ejections": len(records),
                     "untraced": 0})
    return ds


def _record(height_mm, speed, bound, near_n=0):
    r = dict.fromkeys(RECORD_VARIABLES, 0.0)
    r.update(height_mm=height_mm, speed_m_s=speed, energy_bound_m_s=bound, near_n=near_n,
             above_energy_bound=float(speed > 1.01 * bound), x_mm=300.0)
    return r


def test_case_table_sorts_the_flags_by_cause():
    # two seeds of one case and one of another: above the band (12 mm) with water near,
    # fast while detached, and one kicked past its energy bound
    a = _traced([_record(13.0, 1.0, 2.5, near_n=4), _record(5.0, 1.5, 2.0)], seed=0)
    b = _traced([_record(6.0, 3.0, 2.0)], seed=1)
    c = _traced([], l0_mm=1.0)
    t = case_table([a, b, c])
    assert list(t.l0_mm.values) == [0.5, 1.0]
    row = t.isel(case=0)
    assert int(row.runs) == 2 and int(row.ejections_total) == 3 == int(row.traced_total)
    assert (int(row.above_band_total), int(row.fast_detached_total), int(row.kicked_total)) == (1, 2, 1)
    assert float(row.with_water_near_fraction) == pytest.approx(1 / 3)
    assert float(row.speed_over_bound_max) == pytest.approx(1.5)
    empty = t.isel(case=1)
    assert int(empty.traced_total) == 0 and np.isnan(float(empty.speed_over_bound_median))
    assert t.traced_total.attrs["units"] == "1" and "kick" in t.kicked_total.attrs["long_name"]


def test_run_dataset_takes_the_numerics_and_records_provenance():
    from mps.ejections import run_dataset
    ds = run_dataset(1.0, 15.0, 333.0, 0, t_end_s=0.01, line_mm=30.0, dt_s=2.5e-5)
    assert ds.sizes.get("ejection", 0) == 0 and ds.attrs["run_ejections"] == 0
    assert ds.attrs["param_dt_s"] == 2.5e-5 and ds.attrs["status"] == "ok"
    assert "git_commit" in ds.attrs and ds.attrs["untraced"] == 0


def test_bad_input_is_refused_before_anything_runs(tmp_path, capsys):
    from mps.ejections import main
    out = tmp_path / "e.nc"
    for argv in (["--l0", "-1", "--k", "15", "--inflow", "100"],
                 ["--l0", "1", "--k", "15", "--inflow", "0"],
                 ["--l0", "1", "--k", "15", "--inflow", "100", "--seed", "-2"]):
        assert main(argv + ["--out", str(out)]) == 2
        assert "outside its valid range" in capsys.readouterr().err
    assert not out.exists()


def test_a_run_says_where_its_particles_were_ejected():
    # lone particles 50 and 70 mm down the slope, the first thrown at 3 m/s (flagged on the
    # first step, about 0.15 mm further on), the second at 1 m/s (never flagged): the run
    # places its one ejection at the first's x, min and median alike
    sim = _lone_particles([3.0, 1.0])
    sim.advance(5)
    state = sim.inlet_state()
    assert state["ejected"] == 1 and state["state"] == "ejects"
    assert state["ejection_x_min_mm"] == pytest.approx(50.15, abs=0.01)
    assert state["ejection_x_median_mm"] == state["ejection_x_min_mm"]
    quiet = _lone_particles([1.0])
    quiet.advance(5)
    s2 = quiet.inlet_state()
    assert s2["ejected"] == 0 and np.isnan(s2["ejection_x_min_mm"]) and np.isnan(s2["ejection_x_median_mm"])
