"""mps.study.fits against synthetic data with known slopes, intercepts and R^2."""

import math

import numpy as np
import pytest
import xarray as xr

from mps.api import constants
from mps.study import fits

TABLE2_L0 = np.array([0.200, 0.300, 0.500, 0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254])


def test_exact_power_law():
    l0 = np.array([1.0, 2.0, 3.0, 4.0])
    f = fits.fit_loglog(l0, 13.63 * l0 ** 2)
    assert f["slope"] == pytest.approx(2.0, abs=1e-12)
    assert f["prefactor"] == pytest.approx(13.63, rel=1e-12)
    assert f["intercept"] == pytest.approx(math.log10(13.63), abs=1e-12)
    assert f["r_squared"] == pytest.approx(1.0, abs=1e-12)
    assert f["residual_std"] == pytest.approx(0.0, abs=1e-12)
    assert f["n"] == 4


def test_r_squared_matches_its_definition():
    rng = np.random.default_rng(1)
    l0 = np.geomspace(0.5, 5, 12)
    k = 3.0 * l0 ** 1.5 * 10 ** rng.normal(0, 0.05, l0.size)
    f = fits.fit_loglog(l0, k)
    x, y = np.log10(l0), np.log10(k)
    b, a = np.polyfit(x, y, 1)
    res = y - (a + b * x)
    r2 = 1 - np.sum(res ** 2) / np.sum((y - y.mean()) ** 2)
    assert f["slope"] == pytest.approx(b)
    assert f["r_squared"] == pytest.approx(r2)
    assert f["residual_std"] == pytest.approx(np.sqrt(np.mean(res ** 2)))
    assert 1.3 < f["slope"] < 1.7 and 0.9 < f["r_squared"] < 1.0


def test_flat_line_has_small_r2_but_small_scatter():
    """Mode F is nearly flat: R^2 says little, the residual scatter says it is tight."""
    l0 = np.array([0.2, 0.3, 0.5, 0.8])
    k = np.array([14.0, 14.2, 13.9, 14.1])
    f = fits.fit_loglog(l0, k)
    assert abs(f["slope"]) < 0.02
    assert f["r_squared"] < 0.5
    assert f["residual_std"] < 0.005
    assert math.isnan(fits.fit_loglog(l0, np.full(4, 14.0))["r_squared"])  # nothing to explain


def synthetic_two_modes(noise=0.0, seed=0):
    """Mode F: k = 14 l0^-0.1 (4 smallest), Mode C: k = 13.63 l0^2 (6 largest)."""
    rng = np.random.default_rng(seed)
    k = np.where(np.arange(10) < 4, 14.0 * TABLE2_L0 ** -0.1, 13.63 * TABLE2_L0 ** 2)
    return k * 10 ** rng.normal(0, noise, 10)


def test_mode_fits_recover_both_laws_and_the_paper_split():
    k = synthetic_two_modes()
    out, split = fits.mode_fits(TABLE2_L0, k, n_f=4)
    assert out["F"]["slope"] == pytest.approx(-0.1, abs=1e-10)
    assert out["F"]["prefactor"] == pytest.approx(14.0, rel=1e-10)
    assert out["C"]["slope"] == pytest.approx(2.0, abs=1e-10)
    assert out["C"]["prefactor"] == pytest.approx(13.63, rel=1e-10)
    assert out["F"]["members"] == pytest.approx(list(TABLE2_L0[:4]))
    assert out["C"]["members"] == pytest.approx(list(TABLE2_L0[4:]))
    assert split["n_small"] == 4 and split["agrees_with_paper"]
    assert 0.8 < split["l0_boundary"] < 0.9


def test_breakpoint_with_noise_and_a_shifted_split():
    k = synthetic_two_modes(noise=0.01, seed=3)
    _fits, split = fits.mode_fits(TABLE2_L0, k, n_f=4)
    assert split["n_small"] == 4
    # the same data judged against a split of 5: the data-driven split disagrees
    _fits5, split5 = fits.mode_fits(TABLE2_L0, k, n_f=5)
    assert split5["n_small"] == 4 and not split5["agrees_with_paper"]
    assert split5["paper_sse"] > split5["sse"]
    m, sse, tried = fits.best_breakpoint(TABLE2_L0, k, min_size=2)
    assert [t[0] for t in tried] == list(range(2, 9))
    assert sse == min(t[1] for t in tried)


def test_missing_points_are_left_out_and_listed():
    k = synthetic_two_modes()
    k[1] = np.nan
    out, split = fits.mode_fits(TABLE2_L0, k, n_f=4)
    assert out["F"]["n"] == 3 and out["F"]["excluded"] == [pytest.approx(0.3)]
    assert split["paper_n_small"] == 3 and split["n_small"] == 3


def test_theory_coefficient_is_the_solvers():
    c = constants(1.0)
    assert fits.theory_coefficient() == pytest.approx(c["mode_c_coefficient"])
    assert fits.theory_coefficient() == pytest.approx(13.63, rel=0.01)
    # k u_f is fixed by eq. 18: half the velocity, twice the k
    assert fits.theory_coefficient(0.235) == pytest.approx(2 * fits.theory_coefficient(0.47))


def test_mode_fits_table_units_and_values():
    k = synthetic_two_modes()
    opt = xr.Dataset({"k_opt": ("l0_mm", k, {"units": "1"}),
                      "mode_by_contact": ("l0_mm", np.array(["F"] * 4 + ["C"] * 6))},
                     coords={"l0_mm": TABLE2_L0})
    ds = fits.mode_fits_table(opt, 4, 0.47)
    assert list(ds["mode"].values) == ["F", "C"]
    assert float(ds.slope.sel(mode="C")) == pytest.approx(2.0)
    assert float(ds.r_squared.sel(mode="C")) == pytest.approx(1.0)
    assert int(ds.split_agrees_with_paper) == 1 and int(ds.contact_split_agrees_with_paper) == 1
    assert float(ds.theory_ratio_mean) == pytest.approx(13.63 / fits.theory_coefficient(), rel=1e-9)
    for name in ("slope", "intercept", "r_squared", "residual_std", "theory_coefficient"):
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs
    assert ds.attrs["Conventions"] == "CF-1.8" and "git_commit" in ds.attrs


def test_a_fit_of_two_points_says_its_r_squared_means_nothing():
    """Three l0 with mode_f_count 2: Mode F is a line through two points (R^2 = 1 whatever
    k does) and the table says so; ten l0 with 4 / 6 say nothing."""
    l0 = np.array([0.8, 1.0, 2.127])
    opt = xr.Dataset({"k_opt": ("l0_mm", np.array([15.0, 31.0, 61.7]), {"units": "1"})},
                     coords={"l0_mm": l0})
    ds = fits.mode_fits_table(opt, 2, 0.47)
    assert float(ds.r_squared.sel(mode="F")) == pytest.approx(1.0)
    note = ds.r_squared.attrs["note"]
    assert "Mode F: 2 points" in note and "Mode C: 1 point:" in note
    full = fits.mode_fits_table(xr.Dataset({"k_opt": ("l0_mm", synthetic_two_modes())},
                                           coords={"l0_mm": TABLE2_L0}), 4, 0.47)
    assert "note" not in full.r_squared.attrs
