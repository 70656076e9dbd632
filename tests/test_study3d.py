"""The droplet study in 3D (issue 14 item 4; config/config3d.yaml, docs/design.md §5.3):
the dimension carried from the config to every run, the search and the fits, the
side view for contact angles, and the 2D-beside-3D table. Seconds of real physics."""

import math

import numpy as np
import pytest
import xarray as xr

from mps import api, study
from mps.study.analysis import side_view


def _config3d(**over):
    cfg = {"dim": 3, "t_end_s": 1.0, "terminal_window_s": 0.2,
           "optimal_k": {"l0_mm": [4.254], "angle_deg": 50.0, "rel_tol": 0.01}}
    cfg.update(over)
    return cfg


def test_the_config_dim_reaches_every_droplet_case():
    cfg = _config3d(angle_k={"l0_mm": 4.254, "angles_deg": [50], "k": [100]})
    assert study.run_kwargs(cfg)["dim"] == 3
    assert study.search_case(cfg, 4.254).dim == 3
    assert study.angle_k_cases(cfg)[0].dim == 3
    assert study.run_kwargs({})["dim"] == 2          # the schema's default: the paper's 2D


def test_theory_coefficient_by_dimension():
    assert study.theory_coefficient() == pytest.approx(api.constants()["mode_c_coefficient"])
    c3 = study.theory_coefficient(dim=3)
    assert c3 == pytest.approx(api.constants(dim=3)["mode_c_coefficient"])
    assert c3 == pytest.approx(13.270, abs=5e-3) and abs(c3 - study.theory_coefficient()) > 0.3


def test_3d_search_of_a_lone_particle_finds_eq18():
    """At l0 = 4.254 mm the 3D droplet is one particle (N = round(pi D^3 / 6 l0^3) = 1):
    the search must land on eq. 18's 3D k (d = 3), not the 2D one."""
    ds = study.run_search(study.search_case(_config3d(), 4.254), log=None)
    assert ds.attrs["dim"] == 3 and int(ds.n_particles) == 1 and "volume_mm3" in ds
    k18 = study.theory_coefficient(dim=3) * 4.254 ** 2
    assert float(ds.k_opt) == pytest.approx(k18, rel=0.02)
    assert float(ds.k_theory) == pytest.approx(k18, rel=1e-12)
    assert abs(float(ds.k_opt) / (study.theory_coefficient() * 4.254 ** 2) - 1) > 0.02


def test_cached_run_of_the_other_dimension_is_not_reused(tmp_path):
    case2 = study.DropletCase(4.254, 240.0, t_end_s=0.02, sample_dt_s=0.01, terminal_window_s=0.01)
    case3 = study.DropletCase(4.254, 240.0, t_end_s=0.02, sample_dt_s=0.01, terminal_window_s=0.01, dim=3)
    d2 = study.run_droplet_cached(case2, tmp_path)
    d3 = study.run_droplet_cached(case3, tmp_path)   # same path name: must not return the 2D file
    assert "volume_mm2" in d2 and "volume_mm3" in d3


def test_side_view_is_the_mid_slice_in_3d():
    l0 = 1e-3
    x, y, z = np.meshgrid(np.arange(3.0), np.arange(5.0), np.arange(2.0), indexing="ij")
    ds = xr.Dataset({"snapshot_x": (("snapshot", "particle"), x.ravel()[None] * l0),
                     "snapshot_y": (("snapshot", "particle"), y.ravel()[None] * l0),
                     "snapshot_z": (("snapshot", "particle"), (z.ravel()[None] + 0.5) * l0)})
    sx, sz = side_view(ds, l0)
    assert len(sx) == 3 * 2 and np.allclose(sz.min(), 0.5 * l0)      # the y = 2 l0 row only
    ds2 = ds.drop_vars("snapshot_z")
    sx2, sy2 = side_view(ds2, l0)
    assert len(sx2) == 30                                              # 2D: every particle


def _opt(dim, l0, k):
    ds = xr.Dataset({"k_opt": ("l0_mm", np.asarray(k, float)), "k_opt_std": ("l0_mm", np.zeros(len(l0))),
                     "velocity_at_k_opt": ("l0_mm", np.full(len(l0), 0.47)),
                     "contact_fraction": ("l0_mm", np.linspace(0.1, 1, len(l0))),
                     "n_particles": ("l0_mm", np.arange(len(l0), 0, -1)),
                     "k_theory": ("l0_mm", np.asarray(l0) ** 2),
                     "mode_by_contact": ("l0_mm", np.array(["F"] * 2 + ["C"] * (len(l0) - 2))),
                     "search_status": ("l0_mm", np.array(["ok"] * len(l0)))},
                    coords={"l0_mm": np.asarray(l0, float)},
                    attrs={"target_velocity_m_s": 0.47, **({} if dim == 2 else {"dim": 3})})
    fits = study.mode_fits_table(ds, 2, 0.47)
    return ds, fits


def test_dims_compare_table_on_constructed_tables():
    c2, c3 = study.theory_coefficient(), study.theory_coefficient(dim=3)
    l2 = [0.2, 0.5, 1.0, 2.0]
    l3 = [0.4, 0.5, 1.0, 2.0, 4.0]
    o2, f2 = _opt(2, l2, [14.0, 14.0, c2 * 1.0, c2 * 4.0])
    o3, f3 = _opt(3, l3, [30.0, 30.0, c3 * 2.0, c3 * 8.0, c3 * 32.0])   # Mode C at twice eq. 18
    assert f3.attrs["dim"] == 3 and float(f3.theory_coefficient) == pytest.approx(c3)
    ds = study.dims_compare_table(o2, f2, o3, f3)
    assert list(ds.l0_mm.values) == [0.2, 0.4, 0.5, 1.0, 2.0, 4.0]
    r = ds.theory_ratio
    assert float(r.sel(dim=2, l0_mm=2.0)) == pytest.approx(1.0)
    assert float(r.sel(dim=3, l0_mm=4.0)) == pytest.approx(2.0)
    assert math.isnan(float(ds.k_opt.sel(dim=2, l0_mm=4.0)))        # not searched in 2D
    assert float(ds.fit_slope.sel(dim=3, mode="C")) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="dim"):
        study.dims_compare_table(o3, f3, o3, f3)
