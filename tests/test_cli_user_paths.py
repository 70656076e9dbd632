"""The mps command as a new user meets it: default names that tell runs apart, outputs that
cannot be written refused before the run, options that a command would ignore refused, and
notes where a run's number needs reading with care."""

import os
from pathlib import Path

import pytest
import xarray as xr

from mps import provenance
from mps.cli import _join_negative_numbers, main
from mps.errors import OutputError, ParameterError

LONE = ["--l0", "4.254", "--k", "250", "--t-end", "0.01", "--no-progress"]
FLOW = ["flow", "--l0", "4.254", "--k", "250", "--inflow", "333", "--t-end", "0.02",
        "--line-mm", "60", "--no-progress"]


def _names(path):
    return sorted(p.name for p in Path(path).iterdir())


def test_flows_at_two_angles_write_two_files(tmp_path, monkeypatch):
    # the flow's name had left the angle out (it is in the droplet's stem), so a 30 deg run
    # and a 50 deg run wrote one file, the second over the first
    monkeypatch.chdir(tmp_path)
    assert main(FLOW + ["--angle", "30"]) == 0
    assert main(FLOW) == 0
    names = _names(tmp_path)
    assert len(names) == 2
    assert any("_angle=30_" in n for n in names)
    with xr.open_dataset(next(tmp_path.glob("*angle=30*"))) as ds:
        assert ds.attrs["param_angle_deg"] == 30.0


def test_droplet_name_has_its_angle_once(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["droplet", *LONE, "--angle", "30.5"]) == 0
    (name,) = _names(tmp_path)
    assert name == "droplet_l0_mm=4.254_k=250_angle_deg=30.5_t_end=0.01.nc"


@pytest.mark.parametrize("l0,k,part", [
    ("4.254", "250", "l0_mm=4.254_k=250_"),          # the names the study's users know
    ("4.2541", "250", "l0_mm=4.2541_k=250_"),        # had been named 4.254 too
    ("4.254", "250.00001", "l0_mm=4.254_k=250.00001_"),  # had been named k=250
    ("4", "250", "l0_mm=4.000_k=250_"),
])
def test_default_names_keep_every_digit_that_differs(tmp_path, monkeypatch, l0, k, part):
    monkeypatch.chdir(tmp_path)
    assert main(["droplet", "--l0", l0, "--k", k, "--t-end", "0.01", "--no-progress"]) == 0
    (name,) = _names(tmp_path)
    assert name.startswith("droplet_" + part)


def test_two_maps_of_one_file_name_give_two_run_names(tmp_path):
    from mps.cli import _map_label
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "k_map.nc").write_bytes(b"one map")
    (b / "k_map.nc").write_bytes(b"another map")
    assert _map_label(a / "k_map.nc") != _map_label(b / "k_map.nc")
    assert _map_label(a / "k_map.nc").startswith("k_map-")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_an_output_where_no_file_can_be_made_is_refused_before_the_run(tmp_path, capsys):
    # os.access says yes to root on /proc; the run then failed at its write with a traceback
    for extra in (["--out", "/proc/mps-test.nc"],
                  ["--out", str(tmp_path / "d.nc"), "--vtk", "/proc/mps-vtk"]):
        assert main(["droplet", *LONE, *extra]) == 2
        err = capsys.readouterr().err
        assert "/proc is not writable" in err and "Traceback" not in err
    assert not (tmp_path / "d.nc").exists()


def test_check_writable_makes_and_removes_a_probe(tmp_path):
    provenance.check_writable(tmp_path / "new" / "x.nc")
    provenance.check_writable(tmp_path, "directory")
    assert _names(tmp_path) == []                 # neither the probe nor the missing directory


def test_a_write_that_fails_before_its_temporary_file_is_one_error(tmp_path, monkeypatch):
    def refuse(path):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(provenance, "atomic_path", refuse)
    with pytest.raises(OutputError, match="could not write"):
        provenance.write_netcdf(xr.Dataset({"x": ((), 1.0)}), tmp_path / "x.nc")
    with pytest.raises(OutputError, match="could not write"):
        provenance.write_text("x", tmp_path / "x.txt")
    assert _names(tmp_path) == []


@pytest.mark.parametrize("argv,words", [
    (["flow", "--l0", "1", "--k", "15", "--inflow", "100", "--inlet", "film", "--ports", "8"],
     ["--ports", "film"]),
    (["flow", "--l0", "1", "--k", "15", "--inflow", "100", "--inlet", "droplet", "--ports", "2"],
     ["--ports", "droplet"]),
    (["bench", "--steps", "5"], ["--steps", "--scaling"]),
    (["bench", "--repeats", "2", "--flow-warm", "0.5"], ["--repeats", "--flow-warm", "--scaling"]),
])
def test_an_option_the_command_would_ignore_is_refused(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err
    assert _names(tmp_path) == []


def test_a_negative_number_with_an_exponent_reaches_the_range_check(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert _join_negative_numbers(["droplet", "--dt", "-1e-5", "--angle", "-5"]) == \
        ["droplet", "--dt=-1e-5", "--angle=-5"]
    assert main(["droplet", *LONE, "--dt", "-1e-5"]) == 2
    assert "dt = -1e-05 s is outside its valid range" in capsys.readouterr().err
    assert _names(tmp_path) == []


@pytest.mark.parametrize("command", ["bench", "profile"])
def test_a_timing_command_past_the_dt_limit_is_told_what_it_can_do(capsys, command):
    argv = [command, "--dt", "1e-2"] + (["--scaling"] if command == "bench" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "stability limit" in err and "--dt" in err
    assert "--allow-unstable-dt" not in err and "check_dt" not in err   # they have no such switch


def test_a_run_command_past_the_dt_limit_names_its_switch(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["droplet", *LONE, "--dt", "1e-2"]) == 2
    err = capsys.readouterr().err
    assert "give a smaller dt" in err and "--allow-unstable-dt" in err and "check_dt" not in err


def test_the_workflow_still_reads_the_config_key():
    from mps.study.cases import _for_the_workflow
    with pytest.raises(ParameterError) as e:
        from mps import params as P
        P.validate(P.Params(l0_m=0.2e-3).replace(dt_s=1e-2))
    assert "numerics: {check_dt: false}" in _for_the_workflow(str(e.value))


def test_seed_without_perturb_and_too_many_threads_are_noted(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    threads = (os.cpu_count() or 1) + 1
    assert main(["droplet", *LONE, "--seed", "5", "--threads", str(threads)]) == 0
    err = capsys.readouterr().err
    assert "--seed 5 without --perturb" in err
    assert f"--threads {threads} on a machine of" in err


def test_a_droplet_swinging_between_shapes_is_noted(tmp_path, capsys):
    # l0 = 0.5 mm on a vertical wall: vx swings between about 0.3 and 0.65 m/s over the last
    # 0.5 s with no drift to speak of (spread 0.23 measured), where a sliding Table 2 droplet
    # spreads by 0.015-0.08
    out = tmp_path / "d.nc"
    assert main(["droplet", "--l0", "0.5", "--k", "19", "--angle", "90", "--no-progress",
                 "--out", str(out)]) == 0
    assert "note: unsteady: vx spreads by" in capsys.readouterr().err
    with xr.open_dataset(out) as ds:
        spread = ds.terminal_velocity.attrs["spread_over_window"]
        sel = ds.time > ds.terminal_velocity.attrs["window_start_s"] + 1e-12
        assert spread == pytest.approx(float(ds.vx[sel].std() / ds.terminal_velocity), rel=1e-9)
        assert spread > 0.10


def test_vtk_frames_at_the_interval_asked_for(tmp_path, capsys):
    out, vtk = tmp_path / "d.nc", tmp_path / "vtk"
    assert main(["droplet", *LONE, "--t-end", "0.05", "--out", str(out), "--vtk", str(vtk),
                 "--vtk-dt", "0.025"]) == 0
    assert len(list(vtk.glob("frame_*.vtu"))) == 3            # t = 0, 0.025, 0.05
    assert main(["droplet", *LONE, "--out", str(tmp_path / "e.nc"), "--vtk-dt", "0.02"]) == 2
    assert "--vtk-dt is the interval of the --vtk frames" in capsys.readouterr().err
    assert not (tmp_path / "e.nc").exists()


def test_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    for code in ("0 done", "1 an output could not be written", "2 bad input", "3 the run diverged",
                 "130 interrupted"):
        assert code in text


def test_a_window_without_two_samples_is_noted_with_the_options(tmp_path, capsys):
    out = tmp_path / "d.nc"
    assert main(["droplet", *LONE, "--sample-dt", "0.01", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "holds fewer than 2 samples" in err and "a longer --t-end or a shorter --sample-dt" in err
    with xr.open_dataset(out) as ds:
        assert "no_value_note" in ds.terminal_velocity.attrs


def test_a_droplet_that_breaks_apart_is_noted(tmp_path, capsys):
    # a 9.6 mm droplet at l0 = 0.5 mm, k = 17.611 sheds pieces from 0.45 s on and ends as a
    # main cluster of 86 of its 290 particles: its "terminal velocity" is that fragment's
    out = tmp_path / "d.nc"
    assert main(["droplet", "--l0", "0.5", "--k", "17.611", "--diameter-mm", "9.6", "--t-end", "1",
                 "--no-progress", "--out", str(out)]) == 0
    assert "note: the droplet came apart in the terminal window: its main cluster held as few as" \
        in capsys.readouterr().err
    with xr.open_dataset(out) as ds:
        sel = ds.time > ds.terminal_velocity.attrs["window_start_s"] + 1e-12
        held = float(ds.n_main[sel].min())
        assert ds.terminal_velocity.attrs["main_cluster_fraction_min"] == held / int(ds.n_particles) < 0.9
        split = float((ds.n_main[sel] < 0.9 * int(ds.n_particles)).mean())
        assert ds.terminal_velocity.attrs["split_sample_fraction"] == pytest.approx(split)
        assert split > 0.5
    # a Table 2 droplet that stays whole: the fraction 1, no note
    whole = tmp_path / "w.nc"
    assert main(["droplet", "--l0", "1.0", "--k", "15", "--t-end", "0.2", "--no-progress",
                 "--out", str(whole)]) == 0
    assert "came apart" not in capsys.readouterr().err
    with xr.open_dataset(whole) as ds:
        assert ds.terminal_velocity.attrs["main_cluster_fraction_min"] == 1.0
        assert ds.terminal_velocity.attrs["split_sample_fraction"] == 0.0
        assert "breakup_note" not in ds.terminal_velocity.attrs
