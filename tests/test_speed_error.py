"""Speed against error: the target's dry-run job counts and the table logic."""

import numpy as np
import pytest
import xarray as xr
from test_workflow import FULL, QUICK, ROOT, SNAKEMAKE, job_counts, snakemake

from mps.study.speed_error import droplet_k, speed_error_table

pytestmark = pytest.mark.skipif(SNAKEMAKE is None, reason="snakemake is not installed")


@pytest.mark.parametrize("config,expected", [
    # droplets: every optimal_k l0 + the eq. 18 l0 + the finest; dt: l0 x dt, less the
    # runs both share (each dt l0 at the study's own dt is also an optimal-k droplet)
    (FULL, {"speed_error_run": 10 + 7 + 1 + 2 * 4 - 2, "table_speed_error": 1, "figure": 1}),
    (QUICK, {"speed_error_run": 7 + 2 + 1 + 1 * 3 - 1, "table_speed_error": 1, "figure": 1}),
])
def test_speed_error_dry_run(tmp_path, config, expected):
    rc, out = snakemake(ROOT, "speed_error", "-n", "--configfile", str(config),
                        "--config", f"results_dir={tmp_path}")
    assert rc == 0, out[-2000:]
    counts = job_counts(out)
    for rule, n in expected.items():
        assert counts[rule] == n, (rule, counts)


def _fake_run(l0, k, dt, u, status="ok", kind="opt", n=10, wall=1.0):
    ds = xr.Dataset({"n_particles": n, "steps": 100, "wall_time_s": wall, "terminal_velocity": u})
    ds.attrs.update({"param_l0_mm": l0, "param_k": k, "param_dt_s": dt, "status": status,
                     "k_kind": kind})
    return ds


def test_speed_error_table_logic():
    drops = [_fake_run(0.15, 14.0, 4e-5, 0.50, kind="refk"), _fake_run(0.2, 14.0, 5e-5, 0.47),
             _fake_run(1.0, 13.63, 5e-5, 0.40, kind="theory")]
    dts = [_fake_run(0.5, 17.0, 2.5e-5, 0.40), _fake_run(0.5, 17.0, 5e-5, 0.42),
           _fake_run(0.5, 17.0, 2e-4, np.nan, status="diverged: x")]
    fs = xr.Dataset({"l0_mm": ("case", [0.5, 1.0, 1.0]), "inflow_mm2_s": ("case", [83.3, 83.3, 333.0]),
                     "vx_mean": ("case", [0.5, 0.45, 0.43])})
    ds = speed_error_table(drops, dts, fs, [], 0.15)
    assert ds.droplet_rel_error.values == pytest.approx([0.0, -0.06, -0.2])
    assert list(ds.dt_stable.values) == [1, 1, 0]
    assert ds.dt_rel_error.values[1] == pytest.approx(0.05)
    assert np.isnan(ds.dt_rel_error.values[2])
    # flow: 1.0 at 83.3 against 0.5 at 83.3; 1.0 at 333 is the finest at its inflow
    assert ds.flow_rel_deviation.values == pytest.approx([0.0, -0.1, 0.0])
    assert ds.droplet_wall_time_s.attrs["units"] == "s" and "git_commit" in ds.attrs
    assert droplet_k("theory", 2.0, None, None, 13.63) == pytest.approx(54.52)


def test_speed_error_figure_with_nothing_to_compare(tmp_path):
    """A config whose flow cases share no inflow, and one time step: the figure is still made,
    the empty panels saying what they need (their log axes would fail to draw)."""
    from mps import figures
    drops = [_fake_run(0.15, 14.0, 4e-5, 0.50, kind="refk"), _fake_run(0.2, 14.0, 5e-5, 0.47)]
    dts = [_fake_run(0.5, 17.0, 5e-5, 0.42)]
    fs = xr.Dataset({"l0_mm": ("case", [0.5, 1.0]), "inflow_mm2_s": ("case", [83.3, 333.0]),
                     "vx_mean": ("case", [0.5, 0.45])})
    ds = speed_error_table(drops, dts, fs, [], 0.15)
    nc = tmp_path / "speed_error.nc"
    ds.to_netcdf(nc)
    figures.make("fig_speed_error", {"speed_error": str(nc)}, tmp_path / "fig")
    assert (tmp_path / "fig.png").stat().st_size > 0 and (tmp_path / "fig.pdf").exists()
