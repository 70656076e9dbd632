"""The column inlet's overflow ports: used only when every drawn port is blocked, never
closer than the clearance to a particle, and the inlet's state reported."""

import numpy as np
import pytest

from mps import run_flow
from mps.api import make_params
from mps.scenes import flow_compiled as F
from mps.scenes.flow import FlowSimulation, overflow_ports


@pytest.mark.parametrize("l0_mm,q", [(0.5, 83.3), (1.0, 83.3), (1.0, 333.0), (4.254, 333.0),
                                     (4.254, 1000.0), (0.5, 333.0)])
def test_no_overflow_ports_where_four_carry_the_inflow(l0_mm, q):
    # Table 3's cases (and more): four ports carry twice Q at 0.47 m/s: the plain column
    assert overflow_ports("column", l0_mm * 1e-3, 4, q * 1e-6, 0.47) == 0


def test_overflow_ports_fit_the_inflow():
    # l0 = 0.5 mm, 1000 mm^2/s: 4 ports carry 4 * 0.5 mm * 470 mm/s = 940 mm^2/s < Q
    n = overflow_ports("column", 0.5e-3, 4, 1000e-6, 0.47)
    assert n == 5 and (4 + n) * 0.5e-3 * 0.47 >= 2 * 1000e-6
    for inlet in ("rest", "film", "droplet"):
        assert overflow_ports(inlet, 0.5e-3, 4, 1000e-6, 0.47) == 0
    assert overflow_ports("column", 0.5e-3, 4, 1000e-6, 0.0) == 0


def _inlet(n_ports=1, q=1000e-6):
    p = make_params(1.0, 15.0)
    return FlowSimulation(p, p.l0_m, q, 0, 0.05, 0.05, n_ports=n_ports), p.l0_m


def _create(sim, pos, step):
    """One call of the compiled creation with the given particles present; returns the new ones."""
    n0 = len(pos)
    sim.pos[:n0] = pos
    sim.n_arr[0] = n0
    F.create_particles(sim.pos, sim.vel, sim.press, sim.work.press_raw, sim.ids, sim.n_arr, step,
                       sim.sched_step, sim.sched_port, sim.port_start, sim.sites, sim.fpar,
                       sim.fstat, sim.work.ref_pos)
    return sim.pos[n0:sim.n_arr[0]].copy()


def test_blocked_column_overflows_upward_and_keeps_clear():
    sim, l0 = _inlet()
    n_over = int(sim.layout["overflow_ports"])
    assert n_over == 4 and len(sim.sites) == 5            # 1 drawn + 4 overflow (2 Q / (l0 u))
    # a pile covering the drawn port (height l0) and the first overflow port (2 l0)
    pile = np.array([[0.3 * l0, 1.2 * l0], [0.2 * l0, 2.0 * l0]])
    due = 3
    new = _create(sim, pile, int(sim.sched_step[due - 1]))
    # the drawn port is blocked: the first creation goes to the lowest clear overflow
    # port (3 l0), the others higher up (a new particle blocks its own port), none
    # closer than the clearance to any particle
    assert 1 <= len(new) <= due and new[0, 1] / l0 == pytest.approx(3.0)
    assert np.all(new[:, 0] == 0.0) and np.all(new[:, 1] >= 3.0 * l0 * (1 - 1e-12))
    allp = np.vstack([pile, new])
    d = np.hypot(*(new[:, None, :] - allp[None, :, :]).transpose(2, 0, 1))
    d[:, len(pile):][np.eye(len(new), dtype=bool)] = np.inf   # a particle and itself
    assert d.min() >= l0 * (1 - 1e-9)
    assert int(sim.fstat[F.F_OVERFLOW]) == len(new)
    assert int(sim.fstat[F.F_QUEUE]) == due - len(new)     # what is not made waits
    assert sim.inlet_state()["overflow_creations"] == len(new)
    # every port blocked: the creation waits, counted, and the inlet says it is clogged
    sim2, _ = _inlet()
    wall = np.array([[0.1 * l0, (1.0 + i) * l0] for i in range(len(sim2.sites))])
    assert len(_create(sim2, wall, int(sim2.sched_step[due - 1]))) == 0
    assert int(sim2.fstat[F.F_DEFERRED]) == 1 and int(sim2.fstat[F.F_QUEUE]) == due
    state = sim2.inlet_state()
    assert state["state"] == "clogged" and state["delivered_fraction"] == 0.0


def test_clear_drawn_port_is_used_first():
    # while a drawn port is clear, overflow ports stay unused (the plain column's choice)
    sim, l0 = _inlet(n_ports=2)
    new = _create(sim, np.zeros((0, 2)), int(sim.sched_step[0]))
    assert len(new) == 1 and new[0, 1] / l0 in (1.0, 2.0)
    assert int(sim.fstat[F.F_OVERFLOW]) == 0 and sim.inlet_state()["state"] == "ok"


def test_one_port_column_delivers_the_rate_through_overflow():
    # one drawn port at l0 = 1 mm carries 470 mm^2/s at most: 1000 mm^2/s needs the
    # overflow ports, and with them every due creation is made; same seed, same run
    kw = dict(t_end_s=0.2, line_mm=60.0, n_ports=1)
    a = run_flow(1.0, 15.0, 1000.0, 2, **kw)
    b = run_flow(1.0, 15.0, 1000.0, 2, **kw)
    assert a.attrs["status"] == "ok" and a.attrs["inlet_overflow_ports"] == 4
    assert a.attrs["inlet_overflow_creations"] > 0
    assert int(a.created) == int(a.scheduled) and int(a.queue_end) == 0
    assert float(a.delivered_inflow_mm2_s) == pytest.approx(1000.0, rel=0.01)
    assert a.attrs["inlet_state"] == "ok" and a.attrs["inlet_delivered_fraction"] == 1.0
    for name in ("crossing_vx", "created", "deferred", "n_alive"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    assert a.attrs["inlet_overflow_creations"] == b.attrs["inlet_overflow_creations"]


def test_a_clogged_inlet_says_so():
    # created at rest, a column cannot clear its ports at 333 mm^2/s (l0 = 1 mm): the run
    # says it is clogged and how much was delivered; the rest inlet has no overflow ports
    ds = run_flow(1.0, 15.0, 333.0, 3, t_end_s=0.3, line_mm=60.0, inlet="rest")
    assert ds.attrs["status"] == "ok" and ds.attrs["inlet_overflow_ports"] == 0
    assert "clogged" in ds.attrs["inlet_state"].split(", ")
    frac = float(ds.attrs["inlet_delivered_fraction"])
    assert frac < 0.99 and frac == pytest.approx(int(ds.created) / int(ds.scheduled))
