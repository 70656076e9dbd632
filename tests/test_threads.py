"""The threaded step (Numerics.threads > 1): the same numbers as the serial step,
on any number of threads, and the thread count in the run file."""

import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl
from threaded_child import CHILD_PRELUDE, child_env

from mps import pressure, pressure_par
from mps.api import make_params
from mps.scenes.droplet import droplet_positions
from mps.simulation import Simulation
from mps.timestep import make_par_work
from mps.wall import flat_wall

# With `-n 2` (pytest-xdist, pyproject.toml's addopts) the tests of this group share one
# worker: they compile the same threaded step, which two workers would compile at once.
pytestmark = pytest.mark.xdist_group("threaded_step")

# Run in a child with two numba threads (conftest keeps this session on one).
# PAR_MIN_PARTICLES = 1 makes these small runs take the threaded step.
_CHILD = CHILD_PRELUDE + r"""
from mps.api import run_droplet, run_flow

for l0 in (1.0, 0.5):
    f = lambda th: run_droplet(l0, 14.7, t_end_s=0.05, sample_dt_s=0.005, threads=th)
    serial, par = f(1), threaded(lambda: f(2))
    assert par.attrs["param_threads"] == 2 and serial.attrs["param_threads"] == 1
    assert par.attrs["stat_threaded_steps"] == par.attrs["stat_steps"] > 0
    assert serial.attrs["stat_threaded_steps"] == 0
    same(serial, par)
g = lambda th: run_flow(1.0, 14.7, 333.0, 3, t_end_s=0.15, line_mm=20.0, threads=th)
serial, par = g(1), threaded(lambda: g(2))
assert par.attrs["stat_threaded_steps"] > 0 and int(par.line_count) > 0
same(serial, par)
# one CG a body: a task's bodies on one thread, each the serial per-body pcg, bit for bit
b = lambda th: run_flow(0.5, 19.0, 333.0, 1, t_end_s=0.3, line_mm=60.0, threads=th,
                        cg_per_body=True)
serial, par = b(1), threaded(lambda: b(2))
assert par.attrs["stat_threaded_steps"] > 0 and par.attrs["param_cg_per_body"] == 1
assert par.attrs["stat_cg_solves"] > par.attrs["stat_steps"]  # several bodies a step, a solve each
same(serial, par)
# a body the multigrid or the deflation takes: the threaded step solves it by that solver too
# (serial code), so the serial numbers; fewer CG iterations than SSOR's show that it ran
for switch in ("multilevel_min_rows", "deflation_min_rows"):
    m = lambda th, rows: run_droplet(0.5, 17.6, t_end_s=0.05, sample_dt_s=0.005, threads=th,
                                     **{switch: rows})
    ms, mp, ssor = m(1, 30), threaded(lambda: m(2, 30)), m(1, 0)
    assert mp.attrs["stat_threaded_steps"] > 0, switch
    assert ms.attrs["stat_cg_iterations_mean"] < ssor.attrs["stat_cg_iterations_mean"], switch
    same(ms, mp)
# a body cut into CG pieces: other numbers than serial, but the same on 1 and 2 threads
PP.SPLIT_MIN_ROWS = 20
h = lambda: run_droplet(0.5, 17.6, t_end_s=0.05, sample_dt_s=0.005, threads=2)
two, one = threaded(h), threaded(h, one_thread=True)
assert two.attrs["stat_threaded_steps"] > 0
same(two, one)
# one body with a CG a body: cut as above (the same on 1 and 2 threads), not solved whole
hb = lambda: run_droplet(0.5, 17.6, t_end_s=0.05, sample_dt_s=0.005, threads=2, cg_per_body=True)
two_b, one_b = threaded(hb), threaded(hb, one_thread=True)
same(two_b, one_b)
same(two, two_b)
# and a flow: many bodies, the larger ones cut, in tasks; the same on 1 and 2 threads
PP.SPLIT_MIN_ROWS = 100
q = lambda: run_flow(0.5, 19.0, 333.0, 1, t_end_s=0.3, line_mm=60.0, threads=2)
two, one = threaded(q), threaded(q, one_thread=True)
assert two.attrs["stat_threaded_steps"] > 0 and int(two.line_count) > 0
same(two, one)
print("THREADS-OK")
"""


def test_threaded_step_equals_serial_on_droplets_and_flow():
    env = child_env(2)
    out = subprocess.run([sys.executable, "-c", _CHILD], env=env, capture_output=True, text=True,
                         timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "THREADS-OK" in out.stdout


def _system_of_a_droplet():
    p = make_params(0.5, 17.6)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
    sim.advance(300)
    ws = sim.work
    n_rows = int(np.sum(ws.row_of[:sim.n] >= 0))
    return sim, n_rows


def test_pieces_cg_solves_the_system():
    sim, n_rows = _system_of_a_droplet()
    ws = sim.work
    nbr, _, pidx, a_val, _ml = sim.lists
    us, uc, d, b = ws.a_start, pidx[0], ws.a_diag, ws.rhs
    nnz = us[n_rows]
    rows = np.repeat(np.arange(n_rows), np.diff(us[:n_rows + 1]))
    upper = sp.csr_matrix((a_val[:nnz], (rows, uc[:nnz])), shape=(n_rows, n_rows))
    direct = spl.spsolve((upper + upper.T + sp.diags(d[:n_rows])).tocsc(), b[:n_rows])
    cap = sim.pos.shape[0]
    x_serial = np.zeros(cap)
    its = pressure.pcg(n_rows, us, uc, a_val, d, b, x_serial, 1.2, 1e-8, 500, np.zeros((8, cap)))
    assert its > 0
    pw, pairs = make_par_work(cap, nbr.shape[0])
    (n_col, g_src), (n_val, g_val) = pairs.pint[1:3], pairs.pfl
    for split_min, identical in ((10 ** 9, True), (10, False)):
        x = np.zeros(cap)
        n_main, n_parts, n_tasks = pressure_par.build_pieces(
            n_rows, ws.particle_of, ws.parent, us, uc, a_val, split_min, 4, pw.lab, pw.comp_of,
            pw.comp_size, pw.comp_seen, pw.piece_of, pw.perm, pw.new_of, pw.pstart, pw.task_start,
            pw.task_part, pw.cnt, pw.n_start, pw.n_mid, n_col, n_val, pw.g_start, g_src, g_val)
        # one body: whole, or A, B without its separator, and the separator
        assert (n_main, n_parts) == ((1, 1) if identical else (2, 3))
        assert np.array_equal(np.sort(pw.perm[:n_rows]), np.arange(n_rows))
        assert pw.n_start[n_rows] == nnz  # every entry kept, none twice
        if not identical:
            n_sep = pw.pstart[3] - pw.pstart[2]
            assert 0 < n_sep < n_rows // 2
            assert pw.g_start[n_rows] == pw.n_start[n_rows] - np.sum(
                pw.n_mid[:n_rows] - pw.n_start[:n_rows])  # the cross entries, by separator row
        its_p = pressure_par.pcg_par(n_rows, d, b, x, 1.2, 1e-8, 500, np.zeros((8, cap)), pw.vec,
                                     pw.perm, pw.new_of, pw.pstart, pw.lab, n_main, n_parts,
                                     pw.task_start, pw.task_part, n_tasks,
                                     pw.n_start, pw.n_mid, n_col, n_val, pw.g_start, g_src, g_val,
                                     pw.terms[0], pw.terms[1])
        assert its_p > 0
        err = np.linalg.norm(x[:n_rows] - direct) / np.linalg.norm(direct)
        assert err < 1e-6
        assert np.array_equal(x[:n_rows], x_serial[:n_rows]) == identical
        print(split_min, its, its_p)


def test_threads_validated_and_recorded(tmp_path):
    import pytest

    from mps import params as P
    from mps.api import run_droplet
    from mps.provenance import write_netcdf
    for bad in (0, -1, 1.5, True):
        with pytest.raises(P.ParameterError, match="threads"):
            P.validate(make_params(1.0, 14.7, threads=bad))
    ds = run_droplet(4.254, 250.0, t_end_s=0.002, sample_dt_s=0.001, threads=2)
    write_netcdf(ds, tmp_path / "d.nc")
    import xarray as xr
    with xr.open_dataset(tmp_path / "d.nc") as back:
        # 1 particle: far below PAR_MIN_PARTICLES, so the serial step ran
        assert back.attrs["param_threads"] == 2 and back.attrs["stat_threaded_steps"] == 0


def test_bench_scaling_runs(capsys):
    from mps.cli import main
    assert main(["bench", "--scaling", "--l0", "2.127", "--k", "1", "--steps", "2",
                 "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "serial" in out and "threaded_1" in out and "threaded_2" in out and "median" in out


def _pieces(sim, n_rows, split_min, n_tasks):
    """build_pieces on the droplet's system; returns (n_main, n_parts, n_tasks) and copies of
    every array it writes that the CG reads (task lists aside: they follow n_tasks)."""
    ws = sim.work
    nbr, _, pidx, a_val, _ml = sim.lists
    pw, pairs = make_par_work(sim.pos.shape[0], nbr.shape[0])
    (n_col, g_src), (n_val, g_val) = pairs.pint[1:3], pairs.pfl
    r = pressure_par.build_pieces(
        n_rows, ws.particle_of, ws.parent, ws.a_start, pidx[0], a_val, split_min, n_tasks, pw.lab,
        pw.comp_of, pw.comp_size, pw.comp_seen, pw.piece_of, pw.perm, pw.new_of, pw.pstart,
        pw.task_start, pw.task_part, pw.cnt, pw.n_start, pw.n_mid, n_col, n_val, pw.g_start, g_src,
        g_val)
    nnz, ng = pw.n_start[n_rows], pw.g_start[n_rows]
    arrays = [pw.perm[:n_rows], pw.pstart[:r[1] + 1], pw.n_start[:n_rows + 1],
              pw.n_mid[:n_rows + 1], n_col[:nnz], n_val[:nnz], pw.g_start[:n_rows + 1],
              g_src[:ng], g_val[:ng], pw.lab[:r[1]]]
    return r, [a.copy() for a in arrays]


def test_pieces_cut_balanced_and_the_same_in_any_chunks():
    """A split body's A has as many rows as B \\ S (the two swept side by side; S, swept
    after them by one thread, is every row of B coupled to A and no other), the renumbered
    matrix is P A P^T, and the arrays do not depend on how many chunks the passes run in."""
    p = make_params(0.2, 14.208)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
    sim.advance(100)
    ws = sim.work
    n_rows = int(np.sum(ws.row_of[:sim.n] >= 0))
    us, uc, a_val = ws.a_start, sim.lists[2][0], sim.lists[3]
    nnz = us[n_rows]
    rows = np.repeat(np.arange(n_rows), np.diff(us[:n_rows + 1]))
    upper = sp.csr_matrix((a_val[:nnz], (rows, uc[:nnz])), shape=(n_rows, n_rows))
    r1, a1 = _pieces(sim, n_rows, 50, 1)
    for n_tasks in (2, 3, 7):
        r, a = _pieces(sim, n_rows, 50, n_tasks)
        assert r[:2] == r1[:2]
        assert all(np.array_equal(x, y) for x, y in zip(a, a1, strict=True))
    assert r1[:2] == (2, 3)  # one body: A, B \ S, S
    perm, pstart, n_start, _, n_col, n_val = a1[:6]
    n_a, n_b, n_s = np.diff(pstart)
    assert 0 < n_s < n_rows // 4
    assert abs(int(n_a) - int(n_b)) <= max(2, n_rows // 50)  # balanced, not cut at the middle
    new_rows = np.repeat(np.arange(n_rows), np.diff(n_start))
    renumbered = sp.csr_matrix((n_val, (new_rows, n_col)), shape=(n_rows, n_rows))
    assert np.all(n_col > new_rows)  # still an upper triangle
    perm_m = sp.csr_matrix((np.ones(n_rows), (np.arange(n_rows), perm)), shape=(n_rows, n_rows))
    full, full_new = upper + upper.T, renumbered + renumbered.T
    assert abs(perm_m @ full @ perm_m.T - full_new).max() == 0
    a_part, b_part, s_part = (slice(pstart[q], pstart[q + 1]) for q in range(3))
    assert full_new[a_part, b_part].nnz == 0                     # A and B \ S do not touch
    assert np.all(np.diff(full_new[s_part, a_part].indptr) > 0)   # every row of S touches A
    assert np.all(np.sort(perm[a_part]) == np.arange(n_a))        # A: the body's first rows


def test_threaded_cg_tool_runs():
    """python -m mps.tools.threaded_cg (README "Threads"): runs, and refuses one thread."""
    env = child_env(2)
    out = subprocess.run([sys.executable, "-m", "mps.tools.threaded_cg", "--l0", "0.5", "--dim", "2",
                          "--repeats", "1"], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "serial / new_2" in out.stdout and "CG iterations" in out.stdout
    one = subprocess.run([sys.executable, "-m", "mps.tools.threaded_cg", "--l0", "0.5", "--dim", "2"],
                         env=dict(os.environ, NUMBA_NUM_THREADS="1"), capture_output=True,
                         text=True, timeout=600)
    assert one.returncode == 2 and "NUMBA_NUM_THREADS=2" in one.stderr


def test_threaded_step_threshold_by_dimension():
    """A run that may use threads takes the threaded step from PAR_MIN_PARTICLES particles in
    2D and from PAR_MIN_PARTICLES_3D (fewer) in 3D (mps.params: where each was measured to pay)."""
    from mps import params as P
    from mps import simulation as S
    from mps.scenes.droplet import droplet_positions_3d
    from mps.wall import plane_wall
    assert P.PAR_MIN_PARTICLES_3D < P.PAR_MIN_PARTICLES
    assert S.par_min_particles(2) == P.PAR_MIN_PARTICLES
    assert S.par_min_particles(3) == P.PAR_MIN_PARTICLES_3D

    def sim(l0_mm, dim):
        p = make_params(l0_mm, 15.0, dt_s=1.5e-5, dim=dim, threads=2)
        if dim == 3:
            return Simulation(p, droplet_positions_3d(p.l0_m), plane_wall())
        return Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))

    s3 = sim(0.4, 3)      # 905 particles
    assert P.PAR_MIN_PARTICLES_3D <= s3.n < P.PAR_MIN_PARTICLES and s3.use_threads()
    assert not sim(0.5, 3).use_threads()   # 463 particles
    s2 = sim(0.13, 2)     # 1,071 particles
    assert s2.n >= P.PAR_MIN_PARTICLES_3D and not s2.use_threads()
    s3.threads = 1
    assert not s3.use_threads()
