"""The threaded step in 3D (timestep.step_par with Config.dim = 3): the serial step's numbers
to the bit, on 1 or 2 threads, the thread count in the run file; 2D as before."""

import os
import subprocess
import sys

import numpy as np
from threaded_child import CHILD_PRELUDE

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
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-c", _CHILD, str(tmp_path)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "PAR3D-OK" in out.stdout


def test_par_work_widths_follow_the_dimension():
    """The threaded step's pair arrays: 4 wide in 2D (as before), 6 in 3D (the z slots)."""
    for dim, w in ((2, 4), (3, 6)):
        pw, pairs = make_par_work(10, 50, dim)
        assert pw.own.shape == (10, w) and pairs.pval.shape == pairs.pvt.shape == (50, w)
    pw, pairs = make_par_work(10, 50)
    assert pw.own.shape[1] == 4 and pairs.pvt.shape[1] == 4 and np.all(pw.list_version == -1)


def test_bench_scaling_3d_runs(capsys):
    from mps.cli import main
    assert main(["bench", "--scaling", "--dim", "3", "--l0", "2.127", "--k", "60", "--steps", "2",
                 "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "N=6" in out and "threaded_1" in out and "threaded_2" in out
    assert main(["bench", "--dim", "3", "--l0", "2.127", "--k", "60"]) == 2  # --dim: --scaling only
    assert "--scaling" in capsys.readouterr().err
