"""Inputs a new user tried (a sweep of odd but plausible ones, 2026-12-24): each is refused
before any work with a message naming the parameter, or run with the numbers it asks for."""
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from mps.errors import ParameterError


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "mps.cli", *args], capture_output=True, text=True)


D = ["droplet", "--l0", "1.0", "--k", "15", "--no-progress"]
F = ["flow", "--l0", "1.0", "--k", "15", "--inflow", "333", "--line-mm", "100", "--no-progress"]


@pytest.mark.parametrize("argv,words", [
    (D + ["--seed=-1"], ["seed", "2**63"]),
    (D + ["--seed", "99999999999999999999"], ["seed", "2**63"]),
    (F + ["--seed", "99999999999999999999"], ["seed", "2**63"]),
    (D + ["--t-end", "0.05", "--dt", "0.1", "--allow-unstable-dt"], ["t_end", "one step"]),
    (F + ["--t-end", "0.1", "--dt", "0.2", "--allow-unstable-dt"], ["t_end", "one step"]),
    (D + ["--t-end", "0.05", "--sample-dt", "1e-7"], ["sample_dt", "one step"]),
    (D + ["--t-end", "0.05", "--window=-1"], ["terminal_window", "(0, inf)"]),
    (D + ["--t-end", "0.05", "--window", "0"], ["terminal_window", "(0, inf)"]),
    (F + ["--angle", "0", "--inlet", "film", "--t-end", "0.05"], ["angle", "film"]),
    (F + ["--inlet-diameter-mm", "2.4", "--t-end", "0.05"], ["--inlet-diameter-mm", "--inlet droplet"]),
    (D + ["--k-map", "/nonexistent/k_map.nc", "--t-end", "0.05"], ["--k-map", "--k-model size"]),
    (["constants", "--l0", "0"], ["l0", "[1e-06, 100]"]),
    (["constants", "--l0", "-1"], ["l0", "[1e-06, 100]"]),
    (["constants", "--l0", "nan"], ["l0", "[1e-06, 100]"]),
    (["bench", "--k", "14", "--dt", "1e-5"], ["--dt", "--scaling"]),
])
def test_refused_before_any_work(tmp_path, argv, words):
    out = tmp_path / "x.nc"
    argv = argv + (["--out", str(out)] if argv[0] in ("droplet", "flow") else [])
    r = run_cli(*argv)
    assert r.returncode == 2, r.stderr[-1500:]
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_output_paths_checked_before_the_run(tmp_path):
    a_file = tmp_path / "afile"
    a_file.write_text("not a directory")
    for args in (["--out", str(tmp_path)],                       # a directory
                 ["--out", str(a_file / "x.nc")],                # under a file
                 ["--out", str(tmp_path / "ok.nc"), "--vtk", str(a_file)]):
        r = run_cli(*D, "--t-end", "30", *args)                 # 30 s: it must not run
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-1500:]
        assert "output" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_output_onto_a_fifo_is_refused_and_the_fifo_kept(tmp_path):
    """The write renames a finished temporary file over --out: over a FIFO or a device
    (--out /dev/null) it replaced the node with a regular file. Refused before the run."""
    import os
    import stat

    import xarray as xr

    from mps.provenance import write_netcdf
    fifo = tmp_path / "pipe.nc"
    os.mkfifo(fifo)
    r = run_cli(*D, "--t-end", "30", "--out", str(fifo))
    assert r.returncode == 2 and "not a regular file" in r.stderr, r.stderr[-1500:]
    with pytest.raises(OSError, match="not a regular file"):
        write_netcdf(xr.Dataset({"a": ((), 1.0)}), fifo)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.nc"]     # no temporary left


def test_api_refuses_the_same(tmp_path):
    from mps.api import constants, run_droplet, run_flow
    with pytest.raises(ParameterError, match="seed"):
        run_droplet(1.0, 15.0, t_end_s=0.01, seed=-1)
    with pytest.raises(ParameterError, match="sample_dt"):
        run_flow(1.0, 15.0, 333.0, 0, t_end_s=0.05, line_mm=100.0, sample_dt_s=0.0)
    with pytest.raises(ParameterError, match="l0"):
        constants(l0_mm=0.0)


def test_first_block_times_steps_not_the_compile(tmp_path):
    # the step loop is loaded (or compiled) by a call of 0 steps before the timing starts:
    # the same numbers as before, and wall_time_s of a run of a few steps stays small even
    # in a fresh process (where the load alone takes ~0.3 s, a compile ~1 min)
    script = ("import sys; from mps.api import run_droplet; "
              "ds = run_droplet(2.127, 60.0, t_end_s=0.001, sample_dt_s=0.001); "
              "print(float(ds.wall_time_s), int(ds.steps))")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    wall, steps = out.stdout.split()
    assert int(steps) == 20 and float(wall) < 0.1


def test_zero_step_calls_leave_the_numbers():
    from mps.api import make_params
    from mps.scenes.droplet import droplet_positions
    from mps.simulation import Simulation
    from mps.wall import flat_wall
    p = make_params(1.0, 15.0)

    def final(zero_calls):
        sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
        for _ in range(10):
            for _ in range(zero_calls):
                sim.advance(0)             # no step, no change
            sim.advance(50)
        return sim.pos[:sim.n].copy(), sim.vel[:sim.n].copy(), int(sim.counters[0])

    pos_a, vel_a, steps_a = final(0)
    pos_b, vel_b, steps_b = final(3)
    assert steps_a == steps_b == 500
    assert np.array_equal(pos_a, pos_b) and np.array_equal(vel_a, vel_b)


def test_size_model_says_when_the_droplet_is_past_the_map():
    # the archive's map reaches 9.6 mm: a 30 mm droplet slides at the largest size's k, and
    # its file says so (mps droplet prints it); a calibrated size has no such note
    from mps.api import run_droplet
    big = run_droplet(4.254, None, t_end_s=0.005, sample_dt_s=0.005, diameter_mm=30.0,
                      k_model="size")
    assert "outside the map's sizes" in big.attrs["k_map_note"]
    ok = run_droplet(4.254, None, t_end_s=0.005, sample_dt_s=0.005, diameter_mm=4.8,
                     k_model="size")
    assert "k_map_note" not in ok.attrs


def test_api_droplet_positions_checked():
    from mps.api import run_droplet
    for bad in (np.zeros((0, 2)), np.array([[0.0, np.nan]]), np.zeros((3, 3))):
        with pytest.raises(ParameterError, match="positions"):
            run_droplet(1.0, 15.0, t_end_s=0.01, positions=bad)


def test_output_file_records_the_command(tmp_path):
    from mps.cli import main
    out = tmp_path / "d.nc"
    assert main(D + ["--t-end", "0.01", "--out", str(out)]) == 0
    import xarray as xr
    with xr.open_dataset(out) as ds:
        assert ds.attrs["command"].startswith("mps droplet --l0 1.0 --k 15")
        assert str(out) in ds.attrs["command"]


def test_vtk_series_replaces_an_earlier_one(tmp_path):
    from mps.cli import main
    vtk = tmp_path / "vtk"
    vtk.mkdir()
    (vtk / "notes.txt").write_text("mine")               # not ours: kept
    assert main(D + ["--t-end", "0.05", "--out", str(tmp_path / "a.nc"), "--vtk", str(vtk)]) == 0
    long_run = len(list(vtk.glob("frame_*.vtu")))
    assert main(D + ["--t-end", "0.02", "--out", str(tmp_path / "b.nc"), "--vtk", str(vtk)]) == 0
    short_run = len(list(vtk.glob("frame_*.vtu")))
    assert short_run < long_run
    assert short_run == (vtk / "series.pvd").read_text().count("<DataSet")
    assert (vtk / "notes.txt").read_text() == "mine"


def test_numpy_scalars_are_the_numbers_they_hold(tmp_path):
    """Parameters read from a numpy or pandas table arrive as numpy scalars: an np.int64 k
    was refused as "not a number", an np.False_ switch ran and then could not be saved."""
    import mps
    from mps.provenance import write_netcdf
    ds = mps.run_droplet(2.127, np.int64(60), t_end_s=np.float32(0.05), collision=np.False_,
                         diameter_mm=np.int64(5))
    ref = mps.run_droplet(2.127, 60.0, t_end_s=float(np.float32(0.05)), collision=False, diameter_mm=5.0)
    assert float(ds.terminal_velocity) == float(ref.terminal_velocity)
    assert ds.attrs["param_collision"] == ref.attrs["param_collision"]
    write_netcdf(ds, tmp_path / "x.nc")
    fl = mps.run_flow(1.0, 15, np.int64(333), np.int64(0), t_end_s=0.05, line_mm=50.0,
                      n_ports=np.int64(4))
    assert int(fl.created) > 0
    assert mps.constants(np.float64(1.0))["n0"] == mps.constants(1.0)["n0"]


def test_size_model_inputs_with_the_constant_model_are_refused_and_extrapolation_is_asked_for():
    import mps
    for kw in (dict(k_map="k_map.nc"), dict(k_map_extrapolate=True)):
        with pytest.raises(ParameterError, match="the size model's"):
            mps.run_droplet(2.127, 60.0, t_end_s=0.05, **kw)
    with pytest.raises(ParameterError, match="outside the k map's range .* k_map_extrapolate=True"):
        mps.run_droplet(5.0, None, t_end_s=0.05, k_model="size")
    ds = mps.run_droplet(5.0, None, t_end_s=0.05, k_model="size", k_map_extrapolate=True)
    assert ds.attrs["k_map_extrapolate"] == 1 and ds.attrs["status"] == "ok"
    r = run_cli(*D, "--t-end", "0.05", "--k-map-extrapolate")
    assert r.returncode == 2 and "--k-map-extrapolate is the size model's" in r.stderr


@pytest.mark.parametrize("kw,words", [
    (dict(target_velocity_m_s=0.0), "target_velocity_m_s = 0.0 m/s is outside"),
    (dict(target_velocity_m_s=-1.0), "target_velocity_m_s = -1.0 m/s is outside"),
    (dict(t_end_s=0.01), "at least 4 samples"),
])
def test_a_search_refuses_what_it_cannot_search_before_its_first_run(kw, words):
    from mps import study
    with pytest.raises(ParameterError, match=words):
        study.run_search(study.SearchCase(2.127, **kw), log=None)
    with pytest.raises(ParameterError, match="k_min = 100 must be below"):
        bounds = study.SearchSettings(k_min=100, k_max=10)
        study.run_search(study.SearchCase(2.127, settings=bounds), log=None)


def test_notebook_configs_are_checked_as_the_workflows():
    """study.flow_cases(config): a typo (t_end for t_end_s) ran with the default 2 s."""
    from mps import study
    case = {"case": 1, "l0_mm": 1.0, "k": 15, "inflow_mm2_s": 83.3}
    with pytest.raises(ParameterError, match="'t_end' was unexpected"):
        study.flow_cases({"flow": {"cases": [case], "seeds": 2, "t_end": 0.3}})
    cases = study.flow_cases({"flow": {"cases": [case], "seeds": 2, "t_end_s": 0.3}})
    assert [c.t_end_s for c in cases] == [0.3, 0.3] and [c.seed for c in cases] == [0, 1]


def test_an_output_that_cannot_be_written_is_one_line_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    """A full disk: netCDF4 raises RuntimeError("NetCDF: HDF error") mid-write (seen on a
    tmpfs that filled up). The run's file is not left half-written, and `mps` says so."""
    import xarray as xr

    from mps.cli import main

    def full_disk(self, path, *args, **kwargs):
        open(path, "wb").write(b"half")          # what a write cut short leaves
        raise RuntimeError("NetCDF: HDF error")
    monkeypatch.setattr(xr.Dataset, "to_netcdf", full_disk)
    assert main(D + ["--t-end", "0.05", "--out", str(tmp_path / "x.nc")]) == 1
    err = capsys.readouterr().err
    assert "could not write" in err and "NetCDF: HDF error" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_notebook_tables_keep_the_cases_that_made_them():
    """run_cases without a config: a 0.3 s k_opt looked like a 2 s study's. The tables now
    keep the cases (t_end_s, dt_s, numerics, ...) where a workflow table keeps its config."""
    import json

    from mps import study
    case = study.DropletCase(4.254, 250.0, t_end_s=0.05, numerics={"collision": False})
    tables = study.run_cases([case], n_jobs=1)
    kept = json.loads(tables["angle_k"].attrs["config"])["cases"][0]
    assert kept["t_end_s"] == 0.05 and kept["numerics"] == {"collision": False} and kept["k"] == 250.0
    with pytest.raises(ParameterError, match="n_jobs = 0"):
        study.run_cases([case], n_jobs=0)


def test_api_inputs_that_were_ignored_or_ran_wrong():
    """A sweep of the Python API (2026-12-24): each of these was accepted and ignored, or
    ran into a traceback or a run that said 'diverged' at its first step."""
    import mps
    below = np.array([[0.0, 2.127e-3], [2.127e-3, -1e-4]])
    with pytest.raises(ParameterError, match="below the wall"):
        mps.run_droplet(2.127, 60.0, t_end_s=0.01, positions=below)
    twice = np.array([[0.0, 2.127e-3], [0.0, 2.127e-3]])
    with pytest.raises(ParameterError, match="at the same spot"):
        mps.run_droplet(2.127, 60.0, t_end_s=0.01, positions=twice)
    ds = mps.run_droplet(2.127, 60.0, t_end_s=0.02, snapshot_times_s=0.01)    # one time, a number
    assert ds.sizes["snapshot"] == 1 and "caller" not in ds.attrs["start_layout"]
    ds = mps.run_droplet(2.127, 60.0, t_end_s=0.02, snapshot_times_s=(0.01, 0.01))
    assert ds.sizes["snapshot"] == 1
    ds = mps.run_droplet(2.127, 60.0, t_end_s=0.01, positions=np.array([[0.0, 2.127e-3]]))
    assert ds.attrs["start_layout"].startswith("the caller's positions")
    flow = dict(l0_mm=4.254, k=250.0, inflow_mm2_s=83.3, seed=0, t_end_s=0.02, line_mm=100.0)
    with pytest.raises(ParameterError, match="give frame_dt_s with it"):
        mps.run_flow(**flow, frame_x_range_mm=(0, 30))
    with pytest.raises(ParameterError, match="lo < hi"):
        mps.run_flow(**flow, frame_dt_s=0.01, frame_x_range_mm=(30, 0))


def test_times_that_are_not_whole_steps_say_what_was_run():
    """The run steps whole steps: sample_dt_s = 0.00507 s sampled every 0.00505 s, and
    dt = 3e-5 s ran 1667 steps to 0.05001 s, while the attributes gave what was asked."""
    import mps
    ds = mps.run_droplet(2.127, 60.0, t_end_s=0.05, sample_dt_s=0.00507)
    assert ds.attrs["sample_dt_s"] == 0.00507
    assert ds.attrs["sample_dt_s_stepped"] == pytest.approx(101 * 5e-5, rel=1e-12)
    assert float(np.diff(ds.time.values)[0]) == pytest.approx(ds.attrs["sample_dt_s_stepped"], rel=1e-9)
    ds = mps.run_droplet(2.127, 60.0, t_end_s=0.05, dt_s=3e-5)
    assert ds.attrs["t_end_s_stepped"] == pytest.approx(1667 * 3e-5, rel=1e-12)
    assert "t_end_s_stepped" not in mps.run_droplet(2.127, 60.0, t_end_s=0.05).attrs


def test_the_droplet_inlets_size_with_another_inlet_is_refused():
    import mps
    flow = dict(l0_mm=4.254, k=250.0, inflow_mm2_s=83.3, seed=0, t_end_s=0.5, line_mm=100.0)
    with pytest.raises(ParameterError, match="inlet_droplet_diameter_mm is the droplet inlet's"):
        mps.run_flow(**flow, inlet_droplet_diameter_mm=9.6)
    a = mps.run_flow(**flow)                                   # the column, as before
    b = mps.run_flow(**flow, inlet="column")
    assert int(a.created) == int(b.created) > 0
    assert a.attrs["inlet_inlet"] == b.attrs["inlet_inlet"] == "column"
    d = mps.run_flow(**flow, inlet="droplet", inlet_droplet_diameter_mm=9.6)
    assert d.attrs["status"] == "ok"


# ---------------------------------------------------------------- the third sweep's leftovers

def test_api_runs_keep_their_call_and_suggest_a_mistyped_keyword():
    """An API run's Dataset says how it was made (attribute command, as the CLI's files do),
    and a keyword that is no argument names the closest ones."""
    import mps
    ds = mps.run_droplet(4.254, 250.0, t_end_s=0.01, cg_tol=1e-6)
    assert ds.attrs["command"] == "mps.run_droplet(l0_mm=4.254, k=250.0, t_end_s=0.01, cg_tol=1e-06)"
    ds = mps.run_droplet(4.254, 250.0, t_end_s=0.01, positions=np.array([[0.0, 4.254e-3]]))
    assert "positions=<array (1, 2)>" in ds.attrs["command"]
    flow = dict(l0_mm=4.254, k=250.0, inflow_mm2_s=83.3, seed=0, t_end_s=0.02, line_mm=100.0)
    assert mps.run_flow(**flow).attrs["command"].startswith("mps.run_flow(l0_mm=4.254, k=250.0, inflow")
    with pytest.raises(ParameterError, match="run_flow: unknown parameter 'inflow'; did you mean inflow_mm2"):
        mps.run_flow(**flow, inflow=333)
    with pytest.raises(ParameterError, match="unknown parameter 't_end'; did you mean t_end_s"):
        mps.run_droplet(4.254, 250.0, t_end=0.01)


def test_a_run_that_stops_early_prints_where_not_a_window(tmp_path):
    """A diverged run printed its terminal window as t_end - w to the stop ("1.5-0.0005 s")."""
    out = tmp_path / "d.nc"
    r = run_cli("droplet", "--l0", "2.0", "--k", "2e5", "--explicit-friction", "--allow-unstable-dt",
                "--t-end", "0.01", "--no-progress", "--out", str(out))
    assert r.returncode == 3, r.stderr
    assert "the run stopped at t = " in r.stdout and "mean over" not in r.stdout
    assert "status diverged" in r.stdout and out.exists()


def test_every_tool_option_has_a_help_text(capsys, monkeypatch):
    # in this process (a child a tool took a second to start): argparse's --help at 80 columns
    import importlib
    import pkgutil
    import re

    import mps.tools
    monkeypatch.setenv("COLUMNS", "80")
    # every public module of mps.tools is a tool (`python -m mps.tools.NAME`); _arguments is
    # their shared options
    for mod in [m.name for m in pkgutil.iter_modules(mps.tools.__path__) if not m.name.startswith("_")]:
        with pytest.raises(SystemExit) as stop:
            importlib.import_module(f"mps.tools.{mod}").main(["--help"])
        assert stop.value.code == 0, mod
        text = capsys.readouterr().out
        assert text.startswith("usage:"), mod
        lines = text.splitlines()
        for i, line in enumerate(lines):
            opt = re.match(r"^  (--[-\w]+)", line)
            if not opt or len(re.split(r"\s{2,}", line.strip(), maxsplit=1)) == 2:
                continue
            after = lines[i + 1] if i + 1 < len(lines) else ""     # help on the next line
            assert after.startswith(" " * 10) and not after.strip().startswith("-"), (mod, opt.group(1))


def test_tools_refuse_counts_below_one():
    for mod, argv in (("multilevel_step", ["--pairs", "0"]), ("preconditioner_scaling", ["--gap", "0"]),
                      ("multilevel_step", ["--l0", "-1"])):
        r = subprocess.run([sys.executable, "-m", f"mps.tools.{mod}", *argv], capture_output=True, text=True)
        assert r.returncode == 2 and "must be" in r.stderr and "Traceback" not in r.stderr, (mod, r.stderr)


def test_a_snapshot_past_the_runs_end_is_said():
    from mps import study
    cfg = {"t_end_s": 0.5, "terminal_window_s": 0.25, "shapes": {"time_s": 0.5},
           "angle_k": {"angles_deg": [50], "k": [15], "snapshot_time_s": 1.0}}
    assert study.run_notes(cfg) == ["angle_k.snapshot_time_s = 1 s is past t_end_s = 0.5 s: the angle x k "
                                    "shapes are taken at 0.5 s"]
    cfg["angle_k"]["snapshot_time_s"] = 0.5
    assert study.run_notes(cfg) == []


def test_what_runs_otherwise_than_the_config_reads_is_said():
    # each of these had run quietly otherwise than the config read (a user's overlay)
    from mps import study
    base = {"t_end_s": 0.5, "terminal_window_s": 0.25, "shapes": {"time_s": 0.5},
            "angle_k": {"snapshot_time_s": 0.5}}
    assert study.run_notes(base) == []
    notes = study.run_notes({**base, "terminal_window_s": 5.0})
    assert notes == ["terminal_window_s = 5 s is more than half of t_end_s = 0.5 s: the terminal "
                     "velocity is the mean over the last 0.25 s"]
    notes = study.run_notes({**base, "shapes": {"time_s": 1.0}})
    assert notes == ["shapes.time_s = 1 s is past t_end_s = 0.5 s: the shape runs and the reference "
                     "run go on to 1 s"]
    three = {"l0_mm": [1.0, 2.127, 4.254]}
    for n_f, words in ((0, ["Mode F holds 0 l0", "no line to fit"]),
                       (1, ["Mode F holds 1 l0", "Mode C holds 2 l0: a line through two points"]),
                       (2, ["Mode F holds 2 l0", "Mode C holds 1 l0"]),
                       (3, ["Mode C holds 0 l0"])):
        text = " | ".join(study.run_notes({**base, "optimal_k": {**three, "mode_f_count": n_f}}))
        for w in words:
            assert w in text, (n_f, text)
    notes = study.run_notes({**base, "optimal_k": {"l0_mm": [0.6, 0.8, 0.9, 1.0, 2.0, 3.0],
                                                   "mode_f_count": 3},
                             "speed_error": {"finest_l0_mm": 0.7}})
    assert notes == ["speed_error.finest_l0_mm = 0.7 mm is not the finest spacing (optimal_k.l0_mm holds "
                     "0.6): the speed-against-error table measures those against a coarser run"]


def test_a_nan_anywhere_in_a_config_is_refused_by_where_it_is():
    # NaN fails no comparison, so the schema's ranges had let angle_k.k: [.nan, 10] through, and
    # the workflow stopped later at a missing file named k=nan
    from mps.study.defaults import non_finite_problems
    cfg = {"angle_k": {"k": [float("nan"), 10.0], "angles_deg": [50.0, float("inf")]},
           "flow": {"cases": [{"l0_mm": 1.0, "inflow_mm2_s": float("-inf")}]}, "t_end_s": 2.0}
    assert non_finite_problems(cfg) == ["angle_k.k.0: nan is not a finite number",
                                        "angle_k.angles_deg.1: inf is not a finite number",
                                        "flow.cases.0.inflow_mm2_s: -inf is not a finite number"]
    assert non_finite_problems({"t_end_s": 2.0, "k": None, "name": "x"}) == []


def test_sessile_drop_too_short_to_settle_says_so():
    """A 0.02 s sessile drop reported its starting sphere's fit (171 deg) as 'ok'."""
    r = subprocess.run([sys.executable, "-m", "mps.tools.sessile3d", "--l0", "1.0", "--theta", "90",
                        "--t-end", "0.02", "--sample", "0.01"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "(not settled: no equilibrium angle)" in r.stderr
    assert "settled by –: no equilibrium angle" in r.stdout


def test_a_failed_jobs_log_says_why(tmp_path):
    """A job's log held only its case line; the traceback went to Snakemake's console only."""
    from mps import study
    log = tmp_path / "job.log"
    with pytest.raises(ParameterError, match="at least 4 samples"):
        with study.log_to(log):
            print("case line")
            raise ParameterError("t_end_s = 0.5 s is outside its valid range: at least 4 samples")
    text = log.read_text()
    assert text.startswith("case line") and "Traceback" in text and "at least 4 samples" in text


def test_default_output_names_keep_what_changes_the_numbers(tmp_path):
    """Two runs differing in --perturb and --seed wrote one default file, the second over the
    first: every option that changes the numbers is now in the default name."""
    base = [sys.executable, "-m", "mps.cli", "droplet", "--l0", "4.254", "--k", "250", "--t-end", "0.01",
            "--no-progress"]
    for extra in ([], ["--perturb", "0.1", "--seed", "4"], ["--theta", "60"]):
        r = subprocess.run(base + extra, capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in tmp_path.glob("*.nc"))
    assert names == ["droplet_l0_mm=4.254_k=250_angle_deg=50_perturb=0.1_seed=4_t_end=0.01.nc",
                     "droplet_l0_mm=4.254_k=250_angle_deg=50_t_end=0.01.nc",
                     "droplet_l0_mm=4.254_k=250_angle_deg=50_t_end=0.01_theta=60.nc"], names
    r = subprocess.run(base + ["--out", ""], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "the output file's name is empty" in r.stderr


def test_outputs_checked_before_the_suite_and_the_trace(tmp_path):
    for argv in (["-m", "mps.cli", "stability", "--out", str(tmp_path)],
                 ["-m", "mps.tools.ejections", "--l0", "4.254", "--k", "246.7", "--inflow", "333",
                  "--t-end", "0.1", "--out", str(tmp_path)]):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, *argv], capture_output=True, text=True)
        assert r.returncode == 2 and "is a directory: give a file name" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and time.perf_counter() - t0 < 60


def test_api_arguments_of_the_wrong_kind_are_refused_by_name():
    """A third sweep (2026-12-25): strings, lists and 'no' as switches raised TypeErrors deep
    inside or ran as True; a 3D flow diverged; constants took any theta."""
    import mps
    base = dict(l0_mm=4.254, k=250.0, t_end_s=0.01)
    for kw, words in ((dict(perturb_l0="0.1"), "perturb_l0 = '0.1' must be a number"),
                      (dict(snapshot_times_s="0.01"), "snapshot_times_s = '0.01' must be a number or"),
                      (dict(vtk_dir=5), "vtk_dir = 5 must be a directory path"),
                      (dict(positions="abc"), "positions = 'abc' must be an (N, dim) array"),
                      (dict(progress="no"), "progress = 'no' must be True, False or 'auto'"),
                      (dict(collision="no"), "collision = 'no' must be True or False"),
                      (dict(k_map_extrapolate="no"), "k_map_extrapolate = 'no' must be True or False")):
        with pytest.raises(ParameterError, match=re.escape(words)):
            mps.run_droplet(**base, **kw)
    with pytest.raises(ParameterError, match=re.escape("l0_mm = [1.0] must be a number")):
        mps.run_droplet([1.0], None, k_model="size")
    flow = dict(l0_mm=4.254, k=250.0, inflow_mm2_s=83.3, seed=0, t_end_s=0.02, line_mm=100.0)
    with pytest.raises(ParameterError, match="the flow scene is 2D only"):
        mps.run_flow(**flow, dim=3)
    with pytest.raises(ParameterError, match="vtk_dt"):
        mps.run_flow(**flow, vtk_dir="unused", vtk_dt_s=0)
    for kw, words in ((dict(theta_deg=200), "theta = 200 deg"), (dict(re=0), "re = 0"),
                      (dict(nu_m2_s=0), "nu = 0"), (dict(u_f_m_s=0), "u_f = 0"),
                      (dict(l0_mm=1e-300), "l0 = 1e-300 mm"), (dict(angle_deg=400), "angle = 400")):
        with pytest.raises(ParameterError, match=re.escape(words)):
            mps.constants(**kw)
    with pytest.raises(ParameterError, match="unknown parameter 'l0'; did you mean l0_mm"):
        mps.constants(l0=1)
    with pytest.raises(ParameterError, match="more than the 1e\\+07 a droplet scene builds"):
        mps.run_droplet(1.0, 15.0, diameter_mm=1e6, t_end_s=0.01)
    with pytest.raises(ParameterError, match="diameter = 0.1 mm holds no particle at l0 = 1 mm"):
        mps.run_droplet(1.0, 15.0, diameter_mm=0.1, t_end_s=0.01)


def test_run_cases_refuses_cases_sharing_a_table_row_before_running():
    from mps import study
    from mps.study import DropletCase
    twins = [DropletCase(1.0, 15, t_end_s=0.02, perturb_l0=0.05, seed=s) for s in (1, 2)]
    with pytest.raises(ParameterError, match=re.escape("cases share a row of angle_k (angle_deg, k)")):
        study.run_cases(twins, n_jobs=1)
    with pytest.raises(ParameterError, match="must share l0_mm and dim"):
        study.run_cases([DropletCase(1.0, 15, t_end_s=0.02), DropletCase(2.0, 15, t_end_s=0.02)], n_jobs=1)
    with pytest.raises(ParameterError, match="section angle_k with angles_deg, k is needed"):
        study.study_cases({})
    out = study.run_cases([DropletCase(4.254, 250, t_end_s=0.02)], n_jobs=np.int64(1))
    assert "angle_k" in out


def test_k_map_variables_on_the_wrong_dims_are_named(tmp_path):
    import xarray as xr

    from mps.k_map import ARCHIVE_K_MAP, KMap
    with xr.open_dataset(ARCHIVE_K_MAP) as ds:
        good = ds.load()
    bad = good.copy()
    bad["k_single"] = ("curve_diameter_mm", np.ones(good.sizes["curve_diameter_mm"]))
    path = tmp_path / "bad.nc"
    bad.to_netcdf(path)
    with pytest.raises(ParameterError, match="k_single must be on l0_mm, not on curve_diameter_mm"):
        KMap.from_file(path)
    bad = good.copy()
    bad["mode_c"] = ("l0_mm", np.ones(good.sizes["l0_mm"], bool))
    bad.to_netcdf(path)
    with pytest.raises(ParameterError, match="mode_c must be on diameter_mm x l0_mm, not on l0_mm"):
        KMap.from_file(path)


def test_no_extrapolation_note_at_the_maps_reference_l0():
    """At the reference l0 every size has the reference k: a 2.4 mm droplet there was told it
    lay outside the map's sizes (1 .. 1 particles)."""
    import mps
    ds = mps.run_droplet(0.2, None, k_model="size", diameter_mm=2.4, t_end_s=0.002, sample_dt_s=0.001)
    assert "k_map_note" not in ds.attrs


def test_tools_refuse_odd_arguments_in_one_line(tmp_path):
    (tmp_path / "benchmarks" / "warmup").mkdir(parents=True)
    (tmp_path / "benchmarks" / "warmup" / "empty.tsv").write_text("")
    for mod, argv, words in (
            ("readme_measured", ["--only", "bogus"], "not a section"),
            ("readme_measured", ["--jobs", "0"], "--jobs must be >= 1"),
            ("cpu_by_rule", [str(tmp_path), "--out", str(tmp_path)], "is a directory"),
            ("sessile3d", ["--t-end", "0"], "--t-end = 0.0 s is outside"),
            ("sessile3d", ["--csv", str(tmp_path)], "is a directory")):
        r = subprocess.run([sys.executable, "-m", f"mps.tools.{mod}", *argv], capture_output=True, text=True)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, (mod, r.stderr)
    r = subprocess.run([sys.executable, "-m", "mps.tools.cpu_by_rule", str(tmp_path)], capture_output=True,
                       text=True)
    assert r.returncode == 0 and "empty.tsv: not a Snakemake benchmark file" in r.stderr, r.stderr


@pytest.mark.parametrize("argv,words", [
    (["--size-k-overhead", "--lone"], "--lone would have no effect there (drop it"),
    (["--flow-overhead", "--angle", "30", "--threads", "2"], "--angle, --threads would have no effect"),
    (["--flow-overhead", "--size-k-overhead"], "two measurements: give one at a time"),
])
def test_profile_overheads_refuse_the_options_they_ignore(argv, words, capsys):
    """--size-k-overhead timed a droplet when --lone was given (and ignored --angle, --dt, ...)."""
    from mps.cli import main
    assert main(["profile", "--k", "15", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mps profile: error: ") and words in err and "Traceback" not in err
