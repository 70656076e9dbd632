"""The threaded step in 3D (timestep.step_par with Config.dim = 3): the serial step's numbers
to the bit, on 1 or 2 threads, the thread count in the run file; 2D as before."""

import subprocess
import sys

import numpy as np
from threaded_child import CHILD_PRELUDE, child_env

from mps.timestep import make_par_work

# Run in a child with two numba threads (conftest keeps this session on one).
# PAR_MIN_PARTICLES = 1 makes these small runs take the threaded step, as in test_threads.py.
_CHILD = CHILD_PRELUDE + r"""
import xarray as xr
from mps.api import run_droplet
from mps.provenance import write_netcdf
out_dir = sys.argv[1]

# the 3D sphere at l0 = 0.8 mm: 113 particles, 1000 steps, collisions and wall pushes on
f = lambda th: run_droplet(0.8, 20.0, t_end_s=0.05, sample_dt_s=0.005, threads=th, dim=3,
                           snapshot_times_s=(0.05,))
serial, par, one = f(1), threaded(lambda: f(2)), threaded(lambda: f(2), one_thread=True)
for ds in (par, one):
    assert ds.attrs["param_threads"] == 2 and ds.attrs["param_dim"] == 3
    assert ds.attrs["stat_threaded_steps"] == ds.attrs["stat_steps"] == 1000
    assert ds.attrs["stat_collision_pairs"] > 0
    same(serial, ds)
assert serial.attrs["param_threads"] == 1 and serial.attrs["stat_threaded_steps"] == 0
assert (par.snapshot_z.values > 0).all() and float(par.vx[-1]) > 0.1
write_netcdf(par, out_dir + "/par3d.nc")
with xr.open_dataset(out_dir + "/par3d.nc") as back:
    assert back.attrs["param_threads"] == 2 and back.attrs["stat_threads"] == 2
    assert back.attrs["stat_threaded_steps"] == 1000
    same(par, back)
# the sphere's body cut into CG pieces: other numbers than serial, the same on 1 and 2 threads
PP.SPLIT_MIN_ROWS = 20
two, one = threaded(lambda: f(2)), threaded(lambda: f(2), one_thread=True)
same(two, one)
assert not np.array_equal(two.vx.values, serial.vx.values)  # the pieces' CG ran
PP.SPLIT_MIN_ROWS = 3000
# 2D after the change: threaded = serial to the bit
g = lambda th: run_droplet(1.0, 14.7, t_end_s=0.05, sample_dt_s=0.005, threads=th)
s2, p2 = g(1), threaded(lambda: g(2))
assert p2.attrs["stat_threaded_steps"] == p2.attrs["stat_steps"] > 0 and "param_dim" not in p2.attrs
same(s2, p2)
print("PAR3D-OK")
"""


def test_threaded_3d_step_equals_serial(tmp_path):
    env = child_env(2)
    out = subprocess.run([sys.executable, "-c", _CHILD, str(tmp_path)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "PAR3D-OK" in out.stdout


def _sphere(dim):
    from mps.api import make_params
    from mps.scenes.droplet import droplet_positions, droplet_positions_3d
    from mps.simulation import Simulation
    from mps.wall import flat_wall, plane_wall
    if dim == 3:
        p = make_params(0.8, 20.0, dim=3)
        return Simulation(p, droplet_positions_3d(p.l0_m), plane_wall())
    p = make_params(0.3, 15.0)
    return Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))


def _poisson_work(c, m):
    from mps.pressure import PoissonSystem
    system = PoissonSystem(np.zeros(c + 1, np.int64), np.zeros(m, np.int64), np.zeros(m),
                           np.zeros(c), np.zeros(c), np.zeros(c, np.int64), np.zeros(c),
                           np.zeros((8, c)), ())
    return (system, np.zeros(c, np.int64), np.zeros(c, np.int64), np.zeros(c, np.int64),
            np.zeros(12, np.int64))


def test_strip_sweeps_equal_the_serial_sweeps_for_any_strip_count():
    """The threaded pair sweeps cut the ranks into strips (one a thread in the step); any
    count of strips gives the serial sweep's numbers to the bit, in 2D and 3D. Run here on
    one thread: the strips then run one after the other, which changes nothing."""
    from mps import clusters, collision, forces, pressure, pressure_par
    from mps.neighbours import boundary_list
    for dim in (2, 3):
        sim = _sphere(dim)
        sim.advance(30)  # a droplet in motion: collisions, a compact list, pressures
        ws, cfg, n = sim.work, sim.cfg, sim.n
        nbr = sim.lists.nbr
        order, start = ws.order, ws.start
        pos, vel = sim.pos, sim.vel
        press = np.abs(np.random.default_rng(1).normal(size=pos.shape[0])) * 10.0
        pw, pairs = make_par_work(pos.shape[0], nbr.shape[0], dim)
        assert pw.acc.shape[1] == ws.pair_sums.shape[1] == 2 * dim
        bsrc = pairs.pint[0]
        w = ws.pair_sums.shape[1]
        ref = np.zeros((pos.shape[0], w))
        forces.pair_forces(cfg, pos, vel, n, order, start, nbr, ref)
        # collisions at 0.5 l0 are rare in a calm droplet: test the sweep at 0.95 l0
        cc = cfg._replace(collision_distance=0.95)
        pv0, vv0 = pos.copy(), vel.copy()
        hits_ref = collision.collide(cc, pv0, vv0, n, order, start, nbr, np.zeros_like(vel))
        assert hits_ref > 10
        nd_r, ndf_r = np.zeros(pos.shape[0]), np.zeros(pos.shape[0])
        m_list = nbr.shape[0]
        wp_r, cs_r, cn_r = np.zeros((m_list, 2)), np.zeros(n + 1, np.int64), np.zeros(m_list, np.int64)
        pressure.number_density(cfg, pos, n, order, start, nbr, ws.wall_d, ws.wall_on, sim.z_tab, nd_r,
                                ndf_r, wp_r, cs_r, cn_r)
        ce_r = cs_r[1:]  # the serial compact list has no gaps
        sys_r, row_r, par_r, anc_r, cnt_r = _poisson_work(pos.shape[0], m_list)
        n_rows_r = pressure.poisson_system(cfg, n, order, cs_r, ce_r, cn_r, nd_r, ndf_r, wp_r, row_r,
                                           par_r, anc_r, sys_r, cnt_r)
        roots_r = [clusters._find(par_r, i) for i in range(n)]
        pc_r, vc_r = pos.copy(), vel.copy()
        dvc = np.zeros_like(vel)
        pressure.correct(cfg, pc_r, vc_r, n, order, cs_r, ce_r, cn_r, wp_r, press, ws.wall_d, ws.wall_nx,
                         ws.wall_ny, ws.wall_nz, ws.wall_on, dvc, np.zeros((pos.shape[0], w)),
                         np.zeros(pos.shape[0]))
        for n_strips in (1, 2, 3, 7):
            boundary_list(n, order, start, nbr, n_strips, pw.rank, pw.bstart, bsrc, pw.row_cross)
            # exactly the pairs whose later particle lies in a later strip than the row
            strip_of = np.searchsorted([n * k // n_strips for k in range(1, n_strips)],
                                       np.arange(n), side="right")
            rows = np.repeat(np.arange(n), np.diff(start[:n + 1]))
            later = strip_of[pw.rank[nbr[:start[n]]]] > strip_of[rows]
            assert pw.bstart[n] == later.sum() and (n_strips == 1) == (later.sum() == 0)
            got = np.zeros((pos.shape[0], w))
            forces.pair_forces_par(cfg, pos, vel, n, order, start, nbr, got, pw.acc, pw.rank, pw.bstart,
                                   bsrc, n_strips)
            assert np.array_equal(got[:n], ref[:n])
            pv1, vv1 = pos.copy(), vel.copy()
            hits = collision.collide_par(cc, pv1, vv1, n, order, start, nbr, pw.row_count, pw.acc,
                                         pw.rank, pw.bstart, bsrc, n_strips)
            assert hits == hits_ref and np.array_equal(pv1, pv0) and np.array_equal(vv1, vv0)
            nd, ndf = np.zeros(pos.shape[0]), np.zeros(pos.shape[0])
            wp, cs, cn = np.zeros((m_list, 2)), np.zeros(n + 1, np.int64), np.zeros(m_list, np.int64)
            ce = np.zeros(n, np.int64)
            pressure_par.number_density_par(cfg, pos, n, order, start, nbr, ws.wall_d, ws.wall_on,
                                            sim.z_tab, nd, ndf, wp, cs, ce, cn, pw.acc1, pw.rank,
                                            pw.bstart, bsrc, n_strips)
            assert np.array_equal(nd[:n], nd_r[:n]) and np.array_equal(ndf[:n], ndf_r[:n])
            # row by row the serial compact list; each strip's rows from its list position on
            for q in range(n):
                a, b = slice(cs[q], ce[q]), slice(cs_r[q], ce_r[q])
                assert np.array_equal(cn[a], cn_r[b]) and np.array_equal(wp[a], wp_r[b])
            for k in range(n_strips):
                assert cs[n * k // n_strips] == start[n * k // n_strips]
            # the Poisson system assembled on the strips: rows, matrix, bodies (roots), anchors
            sys_p, row_p, par_p, anc_p, cnt_p = _poisson_work(pos.shape[0], m_list)
            nr = pressure_par.poisson_system_par(cfg, n, order, cs, ce, cn, nd, ndf, wp, row_p, par_p,
                                                 anc_p, sys_p, cnt_p, pw.rank,
                                                 np.empty(m_list, np.int64),
                                                 np.empty(m_list, np.int64),
                                                 np.full(m_list, -7, np.int64),
                                                 np.full(m_list, np.nan), n_strips)
            assert nr == n_rows_r > 0 and np.array_equal(row_p[:n], row_r[:n])
            nnz = sys_r.u_start[nr]
            assert np.array_equal(sys_p.u_start[:nr + 1], sys_r.u_start[:nr + 1])
            for name in ("u_col", "u_val"):
                assert np.array_equal(getattr(sys_p, name)[:nnz], getattr(sys_r, name)[:nnz])
            for name in ("a_diag", "rhs", "particle_of"):
                assert np.array_equal(getattr(sys_p, name)[:nr], getattr(sys_r, name)[:nr])
            roots = [clusters._find(par_p, i) for i in range(n)]
            assert roots == roots_r and np.array_equal(anc_p[roots], anc_r[roots_r])
            pc, vc = pos.copy(), vel.copy()
            pressure_par.correct_par(cfg, pc, vc, n, order, cs, ce, cn, wp, press, ws.wall_d, ws.wall_nx,
                                     ws.wall_ny, ws.wall_nz, ws.wall_on, np.zeros_like(vel),
                                     np.zeros((pos.shape[0], w)), np.zeros(pos.shape[0]), pw.rank,
                                     pw.bstart, bsrc, n_strips)
            assert np.array_equal(pc, pc_r) and np.array_equal(vc, vc_r)


def test_threaded_guard_wall_and_backup_equal_the_serial_ones():
    """The threaded step's guard gives the serial guard's status (that of the first offending
    particle by index: a NaN before a too-fast particle or after it, in any strip), and its
    wall distances and retry backup are the serial ones, for any strip count."""
    from mps import forces, timestep
    sim = _sphere(2)
    sim.advance(30)
    ws, cfg, n = sim.work, sim.cfg, sim.n
    fast = 2.0 * cfg.max_step_l0 * cfg.l0 / cfg.dt
    for n_strips in (1, 2, 3, 7):
        pos, vel, press = sim.pos.copy(), sim.vel.copy(), sim.press.copy()
        assert timestep._guard_par(cfg, pos, vel, press, n, ws, n_strips) == timestep.STATUS_OK
        interacting = [i for i in range(n) if ws.nd_fluid[i] > 0.0]
        cases = [(interacting[-1], None), (None, n - 1), (interacting[3], n // 2),
                 (interacting[n // 2], 2), (interacting[-2], interacting[-2])]
        for i_fast, i_nan in cases:
            v, p = vel.copy(), press.copy()
            if i_fast is not None:
                v[i_fast, 0] = fast
            if i_nan is not None:
                p[i_nan] = np.nan
            want = timestep._guard(cfg, pos, v, p, n, ws)
            assert want != timestep.STATUS_OK
            assert timestep._guard_par(cfg, pos, v, p, n, ws, n_strips) == want
        v = vel.copy()
        v[interacting[0], 1] = fast
        v[n - 1, 0] = np.nan  # the serial scan meets the fast particle first
        assert (timestep._guard_par(cfg, pos, v, press, n, ws, n_strips)
                == timestep._guard(cfg, pos, v, press, n, ws) == timestep.STATUS_TOO_FAST)
    backup = ws.backup.copy()
    timestep.save_state(sim.pos, sim.vel, sim.press, ws, n)
    serial_backup = ws.backup.copy()
    ws.backup[:] = backup
    timestep.save_state_par(sim.pos, sim.vel, sim.press, ws, n)
    assert np.array_equal(ws.backup[:n], serial_backup[:n])
    for dim in (2, 3):  # wall_nz is written in 3D only
        sim = _sphere(dim)
        sim.advance(5)
        c = sim.pos.shape[0]
        w_s = [np.zeros(c) for _ in range(4)] + [np.zeros(c, np.bool_)]
        w_p = [a + 9.0 for a in w_s[:3]] + [w_s[3].copy(), np.ones(c, np.bool_)]
        forces.wall_geometry(sim.pos, sim.n, sim.segments, *w_s)
        forces.wall_geometry_par(sim.pos, sim.n, sim.segments, *w_p)
        assert w_s[4][:sim.n].any()
        for a, b in zip(w_s, w_p, strict=True):
            assert np.array_equal(a[:sim.n], b[:sim.n])


def test_bench_scaling_3d_runs(capsys):
    from mps.cli import main
    assert main(["bench", "--scaling", "--dim", "3", "--l0", "2.127", "--k", "60", "--steps", "2",
                 "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "N=6" in out and "threaded_1" in out and "threaded_2" in out
    assert main(["bench", "--dim", "3", "--l0", "2.127", "--k", "60"]) == 2  # --dim: --scaling only
    assert "--scaling" in capsys.readouterr().err


def test_bench_scaling_of_a_flow_runs(capsys):
    # a short flow's state, the three modes alternated, and the phase table they print
    from mps.cli import main
    assert main(["bench", "--scaling", "--l0", "1.0", "--k", "15", "--flow-inflow", "333",
                 "--flow-warm", "0.02", "--steps", "3", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "serial" in out and "threaded_2" in out and "conjugate_gradient" in out
    rows = [line.split() for line in out.splitlines() if line.startswith("neighbour_list")]
    assert len(rows) == 1 and len(rows[0]) == 4 and all(float(v) >= 0 for v in rows[0][1:])
