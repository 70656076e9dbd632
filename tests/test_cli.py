"""The mps command: outputs, summaries and clear errors for bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from threaded_child import child_env

from mps.cli import main

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "mps.cli", *args], capture_output=True, text=True)


def test_constants_json_keys():
    r = run_cli("constants", "--json", "--l0", "0.5")
    assert r.returncode == 0
    c = json.loads(r.stdout)
    for key in ("n0", "n0_grad", "lambda0_l0sq", "lattice_sum_S_l0cube", "c_ff_n_m3", "c_fs_n_m3",
                "wall_z_rest", "mode_c_coefficient", "resting_distance_l0"):
        assert key in c
    assert abs(c["mode_c_coefficient"] - 13.63) / 13.63 < 0.01
    assert abs(c["c_fs_n_m3"] - c["c_ff_n_m3"] / 2) < 1e-9 * c["c_ff_n_m3"]  # theta = 90 deg


def test_droplet_writes_netcdf_with_provenance(tmp_path, capsys):
    out = tmp_path / "d.nc"
    rc = main(["droplet", "--l0", "2.127", "--k", "60", "--t-end", "0.1", "--no-progress",
               "--out", str(out), "--vtk", str(tmp_path / "vtk")])
    assert rc == 0
    line = capsys.readouterr().out
    assert "terminal velocity" in line and "status ok" in line
    ds = xr.open_dataset(out)
    for name in ("terminal_velocity", "n_particles", "volume_mm2", "steps", "wall_time_s"):
        assert name in ds
    assert ds.terminal_velocity.attrs["units"] == "m s-1"
    assert ds.vx.attrs["units"] == "m s-1" and "long_name" in ds.vx.attrs
    for attr in ("mps_version", "git_commit", "created_utc", "status", "param_k", "param_l0_mm",
                 "param_dt_s", "terminal_window_s"):
        assert attr in ds.attrs
    assert ds.attrs["status"] == "ok" and int(ds.steps) == 2000
    assert (tmp_path / "vtk" / "series.pvd").exists()
    assert len(list((tmp_path / "vtk").glob("frame_*.vtu"))) >= 10
    ds.close()
    assert not list(tmp_path.glob(".*.tmp"))   # no temp file left behind


@pytest.mark.parametrize("args,word,rng", [
    (["--l0", "0", "--k", "1"], "l0", "(0, 100]"),
    (["--l0", "-0.5", "--k", "1"], "l0", "(0, 100]"),
    (["--l0", "9", "--k", "1"], "l0", "(0, 6.016)"),
    (["--l0", "1", "--k", "-1"], "k", "[0, inf)"),
    (["--l0", "1", "--k", "1", "--angle", "91"], "angle", "[0, 90]"),
    (["--l0", "1", "--k", "1", "--angle", "-5"], "angle", "[0, 90]"),
    (["--l0", "1", "--k", "1", "--dt", "0"], "dt", "(0, inf)"),
    (["--l0", "0.2", "--k", "1", "--dt", "2e-4"], "dt", "capillary"),
    (["--l0", "1", "--k", "1", "--t-end", "-1"], "t_end", "(0, inf)"),
    (["--l0", "1", "--k", "1", "--theta", "200"], "theta", "[0, 180]"),
    (["--l0", "1", "--k", "1", "--perturb", "0.5"], "perturb", "[0, 0.3]"),
    (["--l0", "1", "--k", "1", "--cg-tol", "2"], "cg_tol", "(0, 1)"),
    (["--l0", "1", "--k", "1", "--collision-distance", "1.5"], "collision_distance", "[0, 1]"),
    (["--l0", "1", "--k", "1", "--restitution", "-0.1"], "restitution", "[0, 1]"),
])
def test_bad_input_names_parameter_and_range(tmp_path, args, word, rng):
    out = tmp_path / "bad.nc"
    r = run_cli("droplet", *args, "--no-progress", "--out", str(out))
    assert r.returncode != 0
    assert word in r.stderr and rng in r.stderr, r.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_perturbed_start_is_seeded(tmp_path, capsys):
    # --perturb/--seed: the same seed repeats the run exactly, another seed differs
    outs = []
    for seed in (1, 1, 2):
        out = tmp_path / f"p{len(outs)}.nc"
        assert main(["droplet", "--l0", "1.345", "--k", "25", "--t-end", "0.02", "--no-progress",
                     "--perturb", "0.05", "--seed", str(seed), "--out", str(out)]) == 0
        with xr.open_dataset(out) as ds:
            outs.append(ds.cx.values.copy())
    assert np.array_equal(outs[0], outs[1])
    assert not np.array_equal(outs[0], outs[2])


def test_unknown_option_fails(tmp_path):
    r = run_cli("droplet", "--l0", "1", "--k", "1", "--bogus", "--out", str(tmp_path / "x.nc"))
    assert r.returncode != 0 and "--bogus" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_explicit_friction_past_its_limit_is_refused():
    # l0 = 0.2 mm: gamma = 4 d nu k Z / (lambda0 n0) = 29.3 k 1/s, so k = 1000 gives
    # dt gamma = 1.46 > 1 with dt = 5e-5: explicit friction refused, implicit accepted
    r = run_cli("droplet", "--l0", "0.2", "--k", "1000", "--explicit-friction", "--t-end", "0.001")
    assert r.returncode != 0 and "friction_explicit" in r.stderr


def test_help_explains():
    r = run_cli("droplet", "--help")
    assert r.returncode == 0
    for word in ("--l0", "--k", "--angle", "--t-end", "--out", "--vtk", "--no-progress", "mm"):
        assert word in r.stdout


def test_collision_model_settings_reach_the_run(tmp_path):
    out = tmp_path / "c.nc"
    assert main(["droplet", "--l0", "2.127", "--k", "60", "--t-end", "0.02", "--no-progress",
                 "--collision-distance", "0.7", "--restitution", "0.3", "--out", str(out)]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.attrs["param_collision_distance"] == 0.7 and ds.attrs["param_restitution"] == 0.3


def test_cg_per_body_reaches_the_run(tmp_path):
    out = tmp_path / "f.nc"
    assert main(["flow", "--l0", "1.0", "--k", "15", "--inflow", "333", "--t-end", "0.2",
                 "--line-mm", "100", "--no-progress", "--cg-per-body", "--out", str(out)]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.attrs["param_cg_per_body"] == 1 and ds.attrs["stat_cg_solves"] > 0
    assert "--cg-per-body" in run_cli("flow", "--help").stdout


@pytest.mark.parametrize("argv,word", [
    (["profile", "--steps", "-5", "--k", "14"], "steps"),
    (["profile", "--warmup", "-3", "--k", "14"], "warmup"),
    (["profile", "--l0", "0", "--k", "14"], "l0"),
    (["profile", "--angle", "100", "--k", "14"], "angle"),
    (["bench", "--scaling", "--repeats", "0", "--k", "14"], "repeats"),
    (["bench", "--scaling", "--steps", "0", "--k", "14"], "steps"),
    (["bench", "--l0", "-1", "--k", "3"], "l0"),
    (["bench", "--scaling", "--k", "14", "--flow-inflow", "-3"], "inflow"),
    (["bench", "--scaling", "--k", "14", "--flow-inflow", "333", "--flow-warm", "0"], "flow-warm"),
    (["bench", "--scaling", "--k", "14", "--threads", "1"], "threads"),
    (["stability", "--jobs", "0"], "jobs"),
])
def test_timing_commands_refuse_bad_counts(argv, word, capsys):
    # exit 2 naming the parameter and its range, before anything is compiled or written
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert word in err and "range" in err, err


@pytest.mark.parametrize("tool,args", [
    ("compare_tables", ["{d}"]),                      # one directory without --digest
    ("compare_tables", ["{d}", "{d}/none"]),
    ("compare_tables", ["--digest", "{d}"]),          # a directory with no table
    ("cpu_by_rule", ["{d}"]),
    ("flow_reference_report", ["{d}/none"]),
    ("size_k_report", ["{d}"]),
    ("rewrite_csvs", ["{d}"]),
])
def test_tools_refuse_a_directory_without_tables(tmp_path, tool, args):
    # exit 2 saying which directory was expected, not a traceback or an empty report
    r = subprocess.run([sys.executable, "-m", f"mps.tools.{tool}", *(a.format(d=tmp_path) for a in args)],
                       capture_output=True, text=True)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert "error:" in r.stderr and ("directory" in r.stderr or "give two" in r.stderr), r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("tool,args,word", [
    ("size_k_report", ["{d}"], "holds none of size_reference.nc"),        # tables, but not its own
    ("flow_reference_report", ["{d}"], "holds none of the flow reference's tables"),
    ("ejections", ["--l0", "1", "--k", "15", "--inflow", "83.3", "--seed", "0", "--history-ms", "-5"],
     "--history-ms = -5.0 ms is outside"),
    ("ejections", ["--l0", "1", "--k", "15", "--inflow", "83.3", "--seed", "0", "--follow", "abc"],
     "--follow 'abc' must be particle ids"),
    ("sessile3d", ["--l0", "1.0", "--theta", "90", "--t-end", "0.1", "--sample", "0"], "--sample = 0.0 s"),
    ("cg_row_order", ["--l0", "2.127", "--systems", "1", "--repeats", "1", "--warmup", "10"],
     "has no Poisson row"),
])
def test_tools_say_what_is_wrong_in_one_line(tmp_path, tool, args, word):
    import shutil
    shutil.copy(ROOT / "results" / "tables" / "angle_k.nc", tmp_path / "angle_k.nc")
    r = subprocess.run([sys.executable, "-m", f"mps.tools.{tool}", *(a.format(d=tmp_path) for a in args)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and word in r.stderr and "Traceback" not in r.stderr, (r.stdout, r.stderr)


def test_short_droplet_samples_at_t_end(tmp_path):
    # a run shorter than the default sampling interval samples at t_end instead of refusing
    out = tmp_path / "d.nc"
    assert main(["droplet", "--l0", "2.127", "--k", "61.7", "--t-end", "0.002", "--no-progress",
                 "--out", str(out)]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.time.size >= 1 and float(ds.time[-1]) == pytest.approx(0.002)
    assert main(["droplet", "--l0", "2.127", "--k", "61.7", "--t-end", "0.002", "--sample-dt", "0.01",
                 "--out", str(tmp_path / "e.nc")]) == 2   # an explicit one still has to fit


@pytest.mark.xdist_group("threaded_step")    # tests/test_threads.py compiles the same step
def test_bench_scaling_json_gives_every_mode_and_the_pairs():
    # a child with two numba threads (the test session keeps one): the droplet of a few
    # particles at l0 = 2.127 mm, 2 steps a run, 2 alternated repeats
    import json
    import subprocess
    import sys
    env = child_env(2)
    out = subprocess.run([sys.executable, "-c", "import sys; from mps.cli import main; "
                          "sys.exit(main(sys.argv[1:]))", "bench", "--scaling", "--l0", "2.127",
                          "--k", "60", "--steps", "2", "--repeats", "2", "--json"],
                         env=env, capture_output=True, text=True, timeout=900, check=True).stdout
    res = json.loads(out)
    assert res["n_particles"] > 0 and res["threads"] == 2 and res["steps_per_run"] == 2
    assert set(res["modes"]) == {"serial", "threaded_1", "threaded_2"}
    for m in res["modes"].values():
        assert len(m["ms_per_step_runs"]) == 2 and all(t > 0 for t in m["ms_per_step_runs"])
        assert "conjugate_gradient" in m["phase_us_per_step_median"]
    for r in res["ratios"].values():
        assert len(r["pairs"]) == 2 and all(x > 0 for x in r["pairs"])


def test_a_droplet_not_yet_terminal_says_so(tmp_path):
    """0.3 s at l0 = 2.127 mm: the 0.5 s window is cut to 0.15 s and vx still grows across
    it; the file says by how much (change_over_window = drift x window / u) and the command
    prints a note. The same droplet over 2 s is terminal (archive: drift table, 0.0 %)."""
    out = tmp_path / "short.nc"
    r = run_cli("droplet", "--l0", "2.127", "--k", "60", "--t-end", "0.3", "--out", str(out))
    assert r.returncode == 0, r.stderr
    with xr.open_dataset(out) as ds:
        tv = ds.terminal_velocity
        span = tv.attrs["window_end_s"] - tv.attrs["window_start_s"]
        expect = float(ds.terminal_drift) * span / float(tv)
        assert tv.attrs["change_over_window"] == pytest.approx(expect, rel=1e-12)
        assert tv.attrs["change_over_window"] > 0.02
        assert "cut to half the run" in tv.attrs["window_note"]
    assert "note: not yet terminal: vx changes by +" in r.stderr
    assert "(mean over t in (0.15, 0.3] s, drift" in r.stdout    # the samples it averages


def test_the_flow_line_says_where_particles_were_ejected():
    from mps.cli import _where_ejected
    ds = xr.Dataset({"ejections": ((), 6)}, attrs={"inlet_ejection_x_min_mm": 337.6,
                                                  "inlet_ejection_x_median_mm": 437.9})
    assert _where_ejected(ds) == " (from 338 mm down the slope, median 438 mm)"
    none = xr.Dataset({"ejections": ((), 0)}, attrs={"inlet_ejection_x_min_mm": float("nan"),
                                                    "inlet_ejection_x_median_mm": float("nan")})
    assert _where_ejected(none) == ""
