"""Flow inlets, what crosses the line, and the distance between two flows."""

import numpy as np
import pytest

from mps import line_statistics as L
from mps import run_flow
from mps.api import make_params
from mps.params import INLETS, ParameterError
from mps.scenes.flow import FlowSimulation, creation_schedule, inlet_ports, nusselt_film
from mps.scenes.flow_compiled import F_GROUPS


def test_wasserstein1_known_answers():
    rng = np.random.default_rng(0)
    a = rng.normal(0.4, 0.05, 5000)
    assert L.wasserstein1(a, a) == 0.0
    # a shifted copy: the distance is the shift
    assert L.wasserstein1(a, a + 0.123) == pytest.approx(0.123, rel=1e-9)
    # two point masses: |x - y|; a two-point against one point: the mean distance
    assert L.wasserstein1([0.3], [0.5]) == pytest.approx(0.2)
    assert L.wasserstein1([0.0, 1.0], [0.5]) == pytest.approx(0.5)
    # uniform(0,1) against uniform(0,2): integral of |F1 - F2| = 1/2
    u = np.linspace(0, 1, 20001)
    assert L.wasserstein1(u, 2 * u) == pytest.approx(0.5, rel=1e-3)
    assert np.isnan(L.wasserstein1([], [1.0]))


def test_size_classes_layers_and_power_law():
    counts = L.size_class_counts([1, 1, 2, 9, 10, 99, 100, 5000])
    assert counts.tolist() == [2, 2, 2, 1, 1]
    l0 = 1e-3
    assert L.layers([1.0e-3, 1.4e-3, 2.0e-3, 3.6e-3], l0).tolist() == [1, 1, 2, 4]
    q = np.array([100.0, 200, 400, 800])
    assert L.power_law_exponent(q, 0.1 * q ** (2.0 / 3.0)) == pytest.approx(2.0 / 3.0)
    s = L.summary([0.4, 0.6], [1, 3], [1e-3, 2e-3], [1e-3, 2e-3], l0)
    assert s["vx_mean"] == pytest.approx(0.5) and s["vx_std"] == pytest.approx(0.1)
    assert s["single_fraction"] == 0.5 and s["one_layer_fraction"] == 0.5
    assert s["wall_contact_fraction"] == 0.5


def test_nusselt_film():
    # 83.3 mm^2/s on a 50 deg wall: 0.32 mm thick, 0.26 m/s (Nusselt)
    h, u = nusselt_film(83.3e-6, 1e-6, 9.8, 50.0)
    assert h == pytest.approx(0.32e-3, rel=0.01) and u == pytest.approx(0.26, rel=0.01)


@pytest.mark.parametrize("inlet", INLETS)
def test_inlet_sites_above_resting_height(inlet):
    p = make_params(0.5, 19.0)
    port_start, sites, group, u, text = inlet_ports(inlet, p.l0_m, 4, 333e-6, p, 4.8e-3)
    assert sites[:, 1].min() >= p.l0_m * (1 - 1e-12)          # never below h = l0 (eq. 13)
    assert port_start[-1] == len(sites) and np.all(np.diff(port_start) == group)
    d = np.hypot(*(sites[:, None, :] - sites[None, :, :]).transpose(2, 0, 1))
    if len(sites) > 1:
        assert d[~np.eye(len(sites), dtype=bool)].min() >= p.l0_m * (1 - 1e-9)  # no overlap
    assert u >= 0.0 and text


@pytest.mark.parametrize("inlet", INLETS)
def test_inlet_family_on_schedule_clear_and_deterministic(inlet):
    # l0 = 1 mm, 333 mm^2/s, 0.3 s: every family delivers close to its schedule,
    # no creation lands within the clearance of a particle, same seed -> same run
    kw = dict(l0_mm=1.0, k=15.0, inflow_mm2_s=333.0, t_end_s=0.3, line_mm=60.0, inlet=inlet,
              **({"inlet_droplet_diameter_mm": 2.4} if inlet == "droplet" else {}))
    a = run_flow(seed=3, **kw)
    b = run_flow(seed=3, **kw)
    assert a.attrs["status"] == "ok" and a.attrs["inlet_inlet"] == inlet
    for name in ("crossing_vx", "created", "deferred"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    created, scheduled = int(a.created), int(a.scheduled)
    group = int(a.attrs["inlet_particles_per_creation"])
    # nothing lost: what was due is created or still waits, and says so
    assert created % group == 0 and created + int(a.queue_end) * group == scheduled
    assert float(a.delivered_inflow_mm2_s) == pytest.approx(created * 1.0 / 0.3)
    assert int(a.ejections) == 0
    if inlet == "rest":
        # created at rest, a column cannot clear its ports at 333 mm^2/s: it clogs, reported
        assert int(a.queue_end) > 0 and int(a.deferred) > 0
    else:
        assert int(a.queue_end) <= 1


def test_blocked_port_is_skipped_and_waits():
    # a particle sitting on the only site of a one-port inlet blocks every creation
    p = make_params(1.0, 15.0)
    sim = FlowSimulation(p, p.l0_m, 333e-6, 0, 0.05, 0.05, n_ports=1,
                         initial_positions=[[0.0, p.l0_m * 1.5]], initial_velocities=[[0.0, 0.0]])
    sim.pos[0] = [0.0, 1.5 * p.l0_m]
    sim.advance(20)   # gravity moves it by ~1e-5 m only: still within 1 l0 of the port
    assert int(sim.fstat[F_GROUPS]) == 0 and sim.n == 1


def test_what_crosses_a_constructed_line():
    # all moving at 10 m/s (0.5 l0 a step): a lone particle in free flight above the
    # wall, a chain of 3 on the wall just before the line and, more than re upstream,
    # a 2 x 2 block; each crosses within 15 steps, too soon to change its shape
    p = make_params(1.0, 15.0)
    l0 = p.l0_m
    xl = 10e-3
    lone = [[xl - 0.1 * l0, 10 * l0]]
    chain = [[xl - (0.1 + i) * l0, l0] for i in range(3)]
    block = [[xl - (6.0 + i) * l0, (1 + j) * l0] for i in range(2) for j in range(2)]
    pos = np.array(lone + chain + block)
    vel = np.zeros_like(pos)
    vel[:, 0] = 10.0
    sim = FlowSimulation(p, l0, 1e-12, 0, 0.1, xl, initial_positions=pos,
                         initial_velocities=vel, margin_m=0.5)
    sim.advance(15)
    cr = sim.crossings()
    assert sim.counters[7] == 0 and len(cr.pid) == len(pos)
    size = dict(zip(cr.pid.tolist(), cr.cluster_size.tolist(), strict=True))
    top = dict(zip(cr.pid.tolist(), (cr.cluster_top / l0).tolist(), strict=True))
    assert size[0] == 1 and round(top[0]) == 10
    assert [size[i] for i in (1, 2, 3)] == [3, 3, 3] and round(top[1]) == 1
    assert [size[i] for i in (4, 5, 6, 7)] == [4, 4, 4, 4] and round(top[4]) == 2
    s = L.summary(cr.vx, cr.cluster_size, cr.h, cr.cluster_top, l0)
    assert s["single_fraction"] == pytest.approx(1 / 8)
    assert s["wall_contact_fraction"] == pytest.approx(5 / 8)   # the chain and the block's row


def test_bad_inlet_input_is_refused():
    with pytest.raises(ParameterError, match="inlet"):
        run_flow(1.0, 15.0, 83.3, 0, inlet="hose", t_end_s=0.01)
    with pytest.raises(ParameterError, match="droplet diameter"):
        run_flow(1.0, 15.0, 83.3, 0, inlet="droplet", inlet_droplet_diameter_mm=0.5, t_end_s=0.01)
    with pytest.raises(ParameterError, match="inlet velocity"):
        run_flow(1.0, 15.0, 83.3, 0, inlet_velocity_m_s=-1.0, t_end_s=0.01)


def test_schedule_random_intervals_keep_the_rate():
    l0, q, t = 1e-3, 333e-6, 20.0
    steps, ports, dt_in = creation_schedule(l0, q, t, 5e-5, 1, seed=1, group_size=18,
                                            random_intervals=True)
    gaps = np.diff(steps) * 5e-5
    assert dt_in == pytest.approx(18 * l0 ** 2 / q)
    assert gaps.min() >= 0.5 * dt_in - 5e-5 and gaps.max() <= 1.5 * dt_in + 5e-5
    assert len(steps) * 18 * l0 ** 2 / t == pytest.approx(q, rel=0.05)


def test_reference_resolution_flow_end_to_end():
    # the reference resolution (l0 = 0.2 mm, its k), short: the inlet's particles
    # gather into droplets that cross a line 8 mm down the slope
    ds = run_flow(0.2, 14.208, 83.3, 0, t_end_s=0.12, line_mm=8.0)
    assert ds.attrs["status"] == "ok"
    assert int(ds.line_count) > 0 and int(ds.ejections) == 0
    assert int(ds.crossing_cluster_size.min()) >= 1
    assert float(ds.delivered_inflow_mm2_s) == pytest.approx(83.3, rel=0.05)


def test_reference_tables_from_short_runs(tmp_path):
    import pandas as pd

    from mps import flow_reference as FR
    runs = [run_flow(1.0, 15.0, q, s, t_end_s=0.3, line_mm=60.0) for q in (167.0, 333.0)
            for s in (0, 1)]
    ref = [run_flow(0.5, 19.0, q, 0, t_end_s=0.3, line_mm=60.0) for q in (167.0, 333.0)]
    table, pool = FR.line_table(runs, "coarse")
    rtable, rpool = FR.line_table(ref, "reference")
    assert table.sizes["case"] == 2 and list(table.inflow_mm2_s.values) == [167.0, 333.0]
    # pooled over seeds: N_m is the sum of the runs' counts, the histogram holds them all
    n = [int(r.line_count) for r in runs]
    assert table.n_m.values.tolist() == [n[0] + n[1], n[2] + n[3]]
    assert table.velocity_histogram.sum("velocity_bin").values.tolist() == table.n_m.values.tolist()
    assert table.size_class_count.sum("size_class").values.tolist() == table.n_m.values.tolist()
    vs = FR.versus_reference(pool, rpool)
    assert vs.sizes["case"] == 2
    both = np.concatenate([runs[0].crossing_vx.values, runs[1].crossing_vx.values])
    assert float(vs.wasserstein1_m_s[0]) == pytest.approx(L.wasserstein1(both, ref[0].crossing_vx.values))
    assert float(vs.mean_error[0]) == pytest.approx(both.mean() / ref[0].crossing_vx.values.mean() - 1)
    # seed scatter: the two coarse seeds' own means; one reference seed gives no standard error
    m = [float(r.crossing_vx.values.mean()) for r in runs[:2]]
    assert float(table.seed_mean_std[0]) == pytest.approx(np.std(m))
    assert np.isnan(rtable.seed_mean_std.values).all() and np.isnan(vs.mean_error_se.values).all()
    ex = FR.regime_exponents(xr_concat(table, rtable))
    assert ex.sizes["l0_mm"] == 2
    # eq. 18: a lone wall particle at l0 = 1 mm, k = 15 slides at 0.4272 m/s
    assert float(ex.single_speed_m_s.sel(l0_mm=1.0)) == pytest.approx(0.4272, rel=2e-3)
    from mps.study.archive import write_table
    written = write_table(table, tmp_path / "reference_flow.nc", ("case",))
    df = pd.read_csv(tmp_path / "reference_flow.csv")
    assert {"vx_mean", "n_m", "inflow_mm2_s"} <= set(df.columns) and len(df) == 2
    assert {p.name for p in written} == {"reference_flow.csv", "reference_flow_velocity_bin.csv",
                                         "reference_flow_size_class.csv"}


def test_seed_scatter_and_standard_error_of_the_difference():
    from mps import flow_reference as FR
    # population std of the runs' means (NaN runs left out), NaN with one run
    assert FR.seed_scatter([0.4, 0.5, np.nan]) == pytest.approx(0.05)
    assert np.isnan(FR.seed_scatter([0.4]))
    # sqrt(s_a^2/n_a + s_b^2/n_b), s the sample std: a = (1, 3): s^2 = 2; b = (0, 0, 3): s^2 = 3
    assert FR.mean_difference_se([1.0, 3.0], [0.0, 0.0, 3.0]) == pytest.approx(np.sqrt(2 / 2 + 3 / 3))
    assert np.isnan(FR.mean_difference_se([1.0, 3.0], [0.5]))


def xr_concat(a, b):
    import xarray as xr
    b = b.assign_coords(case=b.case + a.sizes["case"])
    return xr.concat([a, b], dim="case")
