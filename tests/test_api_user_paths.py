"""The Python API as a notebook user meets it: a setting the run makes itself refused, ranges
closed where the physics has no answer, refusals as ParameterError rather than an OSError, an
OverflowError or a quietly rounded seed."""

import numpy as np
import pytest

from mps import api, study
from mps.errors import ParameterError


def test_l0_m_beside_l0_mm_is_refused():
    # l0_m had replaced l0_mm in Params while the scene and the k map kept l0_mm: a flow at
    # 2 mm fed as at 1 mm (20 instead of about 80 mm^2/s delivered)
    with pytest.raises(ParameterError, match="l0_m is the run's own spacing, set from l0_mm"):
        api.run_flow(1.0, 15, 83.3, 0, t_end_s=0.02, l0_m=0.002)
    with pytest.raises(ParameterError, match="give l0_mm"):
        api.run_droplet(1.0, 15, t_end_s=0.02, l0_m=0.002)


def test_a_mistyped_name_gets_each_close_name_once():
    with pytest.raises(ParameterError) as e:
        api.run_droplet(1.0, 15, t_end_s=0.02, angle=30)
    hint = str(e.value).split("did you mean ", 1)[1].rstrip("?").split(" or ")
    assert hint[0] == "angle_deg" and len(hint) == len(set(hint))


def test_a_wall_height_at_the_cutoff_is_refused():
    # h = re: the wall out of every neighbour's reach, Z = 0 (constants had divided by it)
    with pytest.raises(ParameterError, match="h_wall"):
        api.constants(h_wall=3.1)
    with pytest.raises(ParameterError, match="h_wall"):
        api.run_droplet(1.0, 15, t_end_s=0.02, h_wall=3.1)
    assert api.constants(h_wall=1.0)["resting_distance_l0"] == 1.0


def test_counts_and_huge_numbers_are_parameter_errors():
    with pytest.raises(ParameterError, match="cg_max_iter"):
        api.run_droplet(1.0, 15, t_end_s=0.02, cg_max_iter=1.5)
    for kw in ({"t_end_s": 10 ** 400}, {"angle_deg": 10 ** 400}, {"diameter_mm": 10 ** 400}):
        with pytest.raises(ParameterError, match="must be a number"):
            api.run_droplet(1.0, 15, **kw)
    with pytest.raises(ParameterError, match="must be a number"):
        api.run_droplet(10 ** 400, 15)


@pytest.mark.parametrize("where", ["/dev/null", "file"])
def test_a_vtk_dir_that_is_a_file_is_a_parameter_error(tmp_path, where):
    path = "/dev/null" if where == "/dev/null" else tmp_path / "a_file"
    if where == "file":
        path.write_text("x")
    with pytest.raises(ParameterError, match="existing file|not a regular"):
        api.run_droplet(4.254, 250, t_end_s=0.01, vtk_dir=path)
    with pytest.raises(ParameterError, match="existing file|not a regular"):
        api.run_flow(4.254, 250, 83.3, 0, t_end_s=0.02, line_mm=60, vtk_dir=path)


def test_a_flow_case_with_a_fractional_seed_is_refused():
    # int(case.seed) had run seed 1.7 as seed 1; run_droplet_case refused 1.5 already
    case = study.FlowCase(4.254, 250.0, 83.3, seed=1.7, t_end_s=0.02, line_mm=60.0)
    with pytest.raises(ParameterError, match="seed"):
        study.run_flow_case(case)


@pytest.mark.parametrize("inlet", ["film", "droplet"])
def test_ports_with_an_inlet_that_has_none_are_refused(inlet):
    with pytest.raises(ParameterError, match=f"n_ports is the column and rest inlets': the {inlet}"):
        api.run_flow(4.254, 250, 83.3, 0, t_end_s=0.02, line_mm=60, inlet=inlet, n_ports=8)


def test_a_frame_interval_without_frames_is_refused():
    with pytest.raises(ParameterError, match="vtk_dt_s = 0.05 s is the interval of the vtk_dir frames"):
        api.run_droplet(4.254, 250, t_end_s=0.01, vtk_dt_s=0.05)
    with pytest.raises(ParameterError, match="give vtk_dir with it"):
        api.run_flow(4.254, 250, 83.3, 0, t_end_s=0.02, line_mm=60, vtk_dt_s=0.05)


def test_exact_and_zero_dimensional_numbers_run_as_their_floats():
    # a notebook's Fraction, Decimal or np.array(x) had been refused as "not a number"
    from decimal import Decimal
    from fractions import Fraction

    plain = api.run_droplet(4.254, 250, t_end_s=0.01)
    exact = api.run_droplet(np.array(4.254), Fraction(250), t_end_s=Decimal("0.01"))
    assert exact.attrs["param_k"] == 250.0 and exact.attrs["t_end_s"] == 0.01
    assert np.array_equal(plain.vx.values, exact.vx.values)
    with pytest.raises(ParameterError, match="t_end"):
        api.run_droplet(4.254, 250, t_end_s=Decimal("-1"))
    with pytest.raises(ParameterError, match="must be a number"):
        api.run_droplet(4.254, np.array([250.0, 251.0]), t_end_s=0.01)


def test_frames_past_the_run_s_end_are_refused():
    # only the t = 0 frame would have been kept, with no word
    with pytest.raises(ParameterError, match=r"frame_dt = 0.05 s is outside its valid range \[.*, 0.02\] s"):
        api.run_flow(4.254, 250, 83.3, 0, t_end_s=0.02, line_mm=60, frame_dt_s=0.05)


def test_the_run_file_says_what_a_python_caller_would_not_see():
    lone = api.run_droplet(4.254, 250, t_end_s=0.01, seed=3)
    assert "seed 3 without perturb_l0" in lone.attrs["seed_note"]
    assert "seed_note" not in api.run_droplet(4.254, 250, t_end_s=0.01, seed=3, perturb_l0=0.02).attrs
    assert "seed_note" not in api.run_droplet(4.254, 250, t_end_s=0.01).attrs
    # a window of one sample: NaN, and the file says why (only `mps droplet` had)
    one = api.run_droplet(4.254, 250, t_end_s=0.01, sample_dt_s=0.01)
    assert one.attrs["status"] == "ok" and np.isnan(float(one.terminal_velocity))
    assert "holds fewer than 2 samples" in one.terminal_velocity.attrs["no_value_note"]
    longer = api.run_droplet(4.254, 250, t_end_s=0.05)
    assert np.isfinite(float(longer.terminal_velocity))
    assert "no_value_note" not in longer.terminal_velocity.attrs


def test_the_threads_a_run_used_are_capped_as_the_step_caps_them():
    import numba
    ds = api.run_droplet(4.254, 250, t_end_s=0.01, threads=64)
    assert ds.attrs["param_threads"] == 64
    assert ds.attrs["stat_threads"] == min(64, numba.config.NUMBA_NUM_THREADS)
