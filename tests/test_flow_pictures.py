"""Pictures of the flow: frames kept by run_flow (mps.frames), the GIF made from them
(mps.animation), Figs. 7 and 8 with the reference flow (mps.figures), and the
flow_animation / reference_flow targets in a dry run."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from mps import figures, run_flow
from mps.api import _frame_callback
from mps.frames import frame_arrays
from mps.params import ParameterError

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "results" / "tables"
TINY = dict(l0_mm=1.0, k=15.0, inflow_mm2_s=333.0, seed=0, t_end_s=0.06, line_mm=20.0)


@pytest.fixture(scope="module")
def tiny_frames():
    return run_flow(**TINY, frame_dt_s=0.01)


def test_frames_hold_every_live_particle_and_change_nothing(tiny_frames):
    ds = tiny_frames
    assert ds.sizes["frame"] == 7
    assert np.allclose(ds.frame_time.values, np.arange(7) * 0.01)
    # the frame's count is the run's own particle count at that time
    alive = ds.n_alive.sel(time=ds.frame_time.values, method="nearest").values
    assert np.array_equal(ds.frame_count.values, alive.astype(int))
    assert int(ds.frame_count.values[-1]) == int(ds.alive)
    assert np.array_equal(ds.frame_start.values[1:], np.cumsum(ds.frame_count.values)[:-1])
    x, y, vx, _vy = frame_arrays(ds, 6)
    assert len(x) == int(ds.alive) and np.all(y > 0) and np.all(np.isfinite(vx))
    # ids are creation order, unique within a frame
    ids = ds.frame_id.values[int(ds.frame_start[6]):]
    assert len(set(ids.tolist())) == len(ids)
    for name in ("frame_x", "frame_vx", "frame_time"):
        assert ds[name].attrs["units"] and ds[name].attrs["long_name"]
    assert ds.attrs["frame_dt_s"] == 0.01 and ds.attrs["frame_x_range_mm"] == "all"
    # keeping frames does not touch the physics
    plain = run_flow(**TINY)
    for name in ("crossing_time", "crossing_vx", "n_alive", "mean_vx"):
        assert np.array_equal(plain[name].values, ds[name].values), name
    assert "frame_x" not in plain


def test_frames_in_an_x_window():
    ds = run_flow(**TINY, frame_dt_s=0.02, frame_x_range_mm=(2.0, 10.0))
    x = ds.frame_x.values
    assert len(x) > 0 and x.min() >= 2e-3 and x.max() <= 10e-3
    assert list(ds.attrs["frame_x_range_mm"]) == [2.0, 10.0]
    with pytest.raises(ParameterError):
        run_flow(**TINY, frame_dt_s=1e-6)


def test_frame_callback_serves_outputs_at_their_own_intervals():
    class Sim:
        class cfg:
            dt = 5e-5
    calls = {"a": [], "b": []}
    on_frame, every = _frame_callback(Sim, [(lambda s, t: calls["a"].append(t), 0.01),
                                            (lambda s, t: calls["b"].append(t), 0.02)])
    assert every == pytest.approx(0.01)
    for i in range(5):
        on_frame(Sim, i * every)
    assert len(calls["a"]) == 5 and calls["b"] == pytest.approx([0.0, 0.02, 0.04])
    with pytest.raises(ParameterError, match="multiple of the smallest"):
        _frame_callback(Sim, [(print, 0.01), (print, 0.015)])


def test_frame_intervals_refused_before_an_earlier_series_is_touched(tmp_path):
    vtk = tmp_path / "vtk"
    vtk.mkdir()
    (vtk / "frame_00000.vtu").write_text("an earlier run's frame")
    with pytest.raises(ParameterError, match="vtk_dt_s = 0.02 s, frame_dt_s = 0.03 s"):
        run_flow(**TINY, vtk_dir=str(vtk), vtk_dt_s=0.02, frame_dt_s=0.03)
    assert [p.name for p in vtk.iterdir()] == ["frame_00000.vtu"]


def test_gif_from_the_run_file(tiny_frames, tmp_path):
    from PIL import Image

    from mps.animation import render_gif
    from mps.provenance import write_netcdf
    src = write_netcdf(tiny_frames, tmp_path / "run.nc")
    with xr.open_dataset(src) as ds:
        meta = render_gif(ds.load(), tmp_path / "a.gif", source=src, windows_mm=[(0, 8), (15, 22)], dpi=40)
    with Image.open(tmp_path / "a.gif") as im:
        assert im.format == "GIF" and im.n_frames == tiny_frames.sizes["frame"]
        comment = json.loads(im.info["comment"])
    side = json.loads((tmp_path / "a.gif.json").read_text())
    assert comment["run"] == side["run"] == meta["run"]
    assert side["run"]["l0_mm"] == 1.0 and side["run"]["k"] == 15.0 and side["run"]["frames"] == 7
    assert side["colour"]["units"] == "m s-1" and side["provenance"]["git_commit"]
    assert not list(tmp_path.glob(".*tmp"))   # atomic: no temporary file left


@pytest.mark.skipif(not (TABLES / "reference_flow.nc").exists(), reason="no archived reference_flow table")
@pytest.mark.parametrize("name", ["fig7_reference", "fig8_reference"])
def test_figures_with_the_reference_from_the_tables(name, tmp_path):
    fig = figures.FIGURES[name]
    assert fig.tables == ("flow_stats", "reference_flow") and fig.target == "reference_flow"
    # the default target's Figs. 7 and 8 do not need the reference
    assert figures.FIGURES[name.removesuffix("_reference")].tables == ("flow_stats",)
    figures.make(name, {t: str(TABLES / f"{t}.nc") for t in fig.tables}, tmp_path / name)
    assert (tmp_path / f"{name}.png").stat().st_size > 1000 and (tmp_path / f"{name}.pdf").exists()


def _snakemake_exe():
    exe = Path(sys.executable).parent / "snakemake"
    return str(exe) if exe.exists() else shutil.which("snakemake")


@pytest.mark.skipif(_snakemake_exe() is None, reason="snakemake is not installed")
def test_dry_run_of_the_picture_targets(tmp_path):
    cmd = [_snakemake_exe(), "-s", str(ROOT / "Snakefile"), "--directory", str(tmp_path), "-n",
           "flow_animation", "reference_flow"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-3000:]
    counts = dict(re.findall(r"^(\w+)\s+(\d+)$", text.split("Job stats:")[1].split("Reasons")[0], re.M))
    assert counts["flow_frames_run"] == "2" and counts["flow_animation_gif"] == "2"
    for name in ("fig7_reference", "fig8_reference", "flow_animation_l0_0.200mm.gif",
                 "flow_animation_l0_1.000mm.gif"):
        assert name in text, name
    # the GIFs are made from the frames runs alone
    assert "flow_frames/l0_mm=0.200/k=14.208/inflow_mm2_s=83.3/seed=0.nc" in text
