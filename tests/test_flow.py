"""Water-flow scene: schedule, exact line crossings, end-to-end runs, bad input."""

import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from mps import run_flow
from mps.scenes.flow import creation_schedule
from mps.scenes.flow_compiled import F_CROSSINGS, N_FPAR, N_FSTAT, P_X_LINE, record_crossings


@pytest.mark.parametrize("l0_mm,q", [(0.5, 83.3), (1.0, 333.0), (4.254, 167.0)])
def test_schedule_count_rate_and_seed(l0_mm, q):
    l0 = l0_mm * 1e-3
    t_end, dt = 2.0, 5e-5
    steps, ports, dt_in = creation_schedule(l0, q * 1e-6, t_end, dt, 4, seed=7)
    expected = q * 1e-6 * t_end / l0 ** 2
    # one creation per interval l0^2/Q: the count is floor(Q t / l0^2), within 1 of Q t/l0^2
    assert abs(len(steps) - expected) <= 1.0
    assert np.all(np.diff(steps) >= 0) and steps[-1] < t_end / dt
    assert dt_in == pytest.approx(l0 ** 2 / (q * 1e-6))
    again = creation_schedule(l0, q * 1e-6, t_end, dt, 4, seed=7)
    other = creation_schedule(l0, q * 1e-6, t_end, dt, 4, seed=8)
    assert np.array_equal(ports, again[1]) and np.array_equal(steps, again[0])
    assert not np.array_equal(ports, other[1])
    assert set(np.unique(ports)) <= {0, 1, 2, 3}


def test_crossing_detection_exact_for_prescribed_trajectories():
    # particles moving at speeds from 0.01 to 0.99 l0 per step (and one back and forth)
    l0, dt, x_line = 1e-3, 1e-4, 0.05
    speeds = np.linspace(0.01, 0.99, 25) * l0 / dt
    n = len(speeds) + 1
    start = x_line - 7.3 * l0 + np.linspace(0, l0, n)
    pos = np.column_stack([start, np.full(n, l0)])
    vel = np.zeros((n, 2))
    vel[:-1, 0] = speeds
    ids = np.arange(n)
    fpar = np.zeros(N_FPAR)
    fpar[P_X_LINE] = x_line
    fstat = np.zeros(N_FSTAT, dtype=np.int64)
    crossed = np.zeros(n, dtype=np.bool_)
    buf = [np.zeros(4 * n) for _ in range(4)]
    cid = np.zeros(4 * n, dtype=np.int64)
    x_old = np.zeros(n)
    expected_t = {}
    for s in range(2000):
        x_old[:] = pos[:, 0]
        t0 = s * dt
        # the last particle oscillates across the line with amplitude 0.4 l0
        pos[-1, 0] = x_line + 0.4 * l0 * math.sin(0.05 * (s + 1)) + 1e-9
        pos[:-1, 0] += vel[:-1, 0] * dt
        for i in range(n - 1):
            if x_old[i] < x_line <= pos[i, 0]:
                expected_t.setdefault(i, t0 + (x_line - x_old[i]) / (pos[i, 0] - x_old[i]) * dt)
        record_crossings(pos, vel, n, ids, x_old, t0, dt, fpar, crossed, buf[0], cid, buf[1],
                         buf[2], buf[3], fstat)
    c = int(fstat[F_CROSSINGS])
    got = cid[:c]
    assert len(set(got.tolist())) == c                  # no double counts
    assert set(got.tolist()) == set(range(n))           # none missed, the oscillator once
    for k, pid in enumerate(got):
        if pid in expected_t:
            assert buf[0][k] == pytest.approx(expected_t[pid], abs=1e-12)


def test_short_flow_run_end_to_end():
    ds = run_flow(1.0, 15.0, 333.0, seed=1, t_end_s=0.35, line_mm=100.0)
    assert ds.attrs["status"] == "ok"
    assert int(ds.line_count) > 0 and ds.crossing_vx.size == int(ds.line_count)
    assert np.all(ds.crossing_vx.values > 0)
    assert int(ds.created) == int(ds.alive) + int(ds.removed_end) + int(ds.removed_out)
    # delivered on schedule: the inlet never clogged
    assert int(ds.queue_end) == 0 and int(ds.created) == int(ds.scheduled)
    assert int(ds.ejections) == 0
    assert ds.line_vx_mean.attrs["units"] == "m s-1"
    # crossings are first crossings of distinct particles
    assert len(np.unique(ds.crossing_id.values)) == int(ds.line_count)


def test_flow_deterministic():
    a = run_flow(2.127, 60.0, 167.0, seed=3, t_end_s=0.3, line_mm=60.0)
    b = run_flow(2.127, 60.0, 167.0, seed=3, t_end_s=0.3, line_mm=60.0)
    assert np.array_equal(a.crossing_vx.values, b.crossing_vx.values)
    assert np.array_equal(a.n_alive.values, b.n_alive.values)


@pytest.mark.parametrize("args,word", [
    (["--inflow", "-5"], "inflow"),
    (["--inflow", "0"], "inflow"),
    (["--inflow", "83", "--line-mm", "2"], "line"),
    (["--inflow", "83", "--line-mm", "-100"], "line"),
    (["--inflow", "83", "--ports", "0"], "n_ports"),
    (["--inflow", "83", "--seed", "-1"], "seed"),
])
def test_flow_bad_input(tmp_path, args, word):
    out = tmp_path / "f.nc"
    base = ["--l0", "1", "--k", "15", "--seed", "0"]
    r = subprocess.run([sys.executable, "-m", "mps.cli", "flow", *base, *args, "--no-progress",
                        "--out", str(out)], capture_output=True, text=True)
    assert r.returncode != 0
    assert word in r.stderr and "range" in r.stderr, r.stderr
    assert not out.exists()


def test_neighbour_search_independent_of_area():
    # particles spread over 1 km: the sorted-key cell list holds no grid, so nothing
    # grows with the area; the list must equal a brute-force search
    from mps.neighbours import build_list
    rng = np.random.default_rng(0)
    l0 = 1e-3
    blobs = [rng.uniform(0, 6 * l0, size=(40, 2)) + off for off in ([0, 0], [1000.0, 3.0], [0.6, 0.0])]
    pos = np.vstack(blobs)
    n = len(pos)
    cut = 3.6 * l0
    start = np.zeros(n + 1, dtype=np.int64)
    order = np.zeros(n, np.int64)
    nbr = build_list(pos, n, cut, np.zeros((n, 2)), order, np.zeros(n, np.int64), start,
                     np.zeros(8, np.int64))
    assert sorted(order.tolist()) == list(range(n))
    # a half list: every pair once, in the row of its earlier rank
    got = [(int(order[s]), int(j)) for s in range(n) for j in nbr[start[s]:start[s + 1]]]
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    assert all(rank[j] > rank[i] for i, j in got)
    got_pairs = {frozenset(p) for p in got}
    assert len(got_pairs) == len(got)
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    want = {frozenset((i, j)) for i in range(n) for j in range(i + 1, n) if d[i, j] < cut}
    assert got_pairs == want


def test_flow_seed_defaults_to_zero(tmp_path):
    # `mps flow` without --seed runs seed 0, the same run as --seed 0 (as `mps droplet`)
    outs = []
    for extra in ([], ["--seed", "0"]):
        out = tmp_path / f"f{len(extra)}.nc"
        r = subprocess.run([sys.executable, "-m", "mps.cli", "flow", "--l0", "4.254", "--k", "250",
                            "--inflow", "333", "--t-end", "0.1", "--line-mm", "80", *extra,
                            "--no-progress", "--out", str(out)], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs.append(xr.open_dataset(out))
    assert int(outs[0].attrs["seed"]) == 0
    assert np.array_equal(outs[0].n_alive.values, outs[1].n_alive.values)
