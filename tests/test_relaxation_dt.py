"""The Poisson source's relaxation held at a fixed stiffness below the reference step
(params.effective_relaxation, README "Time step"): the factor itself, its validation, the
run files' record of it, and what it does to a droplet at a small dt."""

import numpy as np
import pytest

from mps import params as P
from mps import run_droplet
from mps.api import make_params


def test_default_is_the_papers_factor_at_every_dt():
    num = P.Numerics()
    assert num.relaxation_reference_dt_s == 0.0 and num.dt_s == P.TABLE1_DT_S
    for dt in (1e-5, 5e-5, 2.6e-4):
        assert P.effective_relaxation(P.Numerics(dt_s=dt)) == num.relaxation


def test_scaled_factor_is_the_textbook_one_at_and_above_the_reference_step():
    ref = dict(relaxation_reference_dt_s=P.TABLE1_DT_S)
    # bit for bit the factor every run at Table 1's step has always used
    assert P.effective_relaxation(P.Numerics(**ref)) == 0.2
    for dt in (1e-4, 2.6e-4):
        assert P.effective_relaxation(P.Numerics(dt_s=dt, **ref)) == 0.2


@pytest.mark.parametrize("dt", [4e-5, 2.5e-5, 1e-5])
def test_scaled_factor_goes_as_dt_squared_below_it(dt):
    eff = P.effective_relaxation(P.Numerics(dt_s=dt, relaxation_reference_dt_s=5e-5))
    assert eff == pytest.approx(0.2 * (dt / 5e-5) ** 2, rel=1e-15)
    # the stiffness relaxation / dt^2 (the source's factor) is the reference step's
    assert eff / dt ** 2 == pytest.approx(0.2 / 5e-5 ** 2, rel=1e-12)


def test_reference_step_validated_and_recorded():
    with pytest.raises(P.ParameterError, match="relaxation_reference_dt"):
        P.validate(make_params(0.5, 17.6, relaxation_reference_dt_s=-1e-5))
    with pytest.raises(P.ParameterError, match="relaxation_reference_dt"):
        P.validate(make_params(0.5, 17.6, relaxation_reference_dt_s="5e-5"))
    attrs = make_params(0.5, 17.6, dt_s=2.5e-5, relaxation_reference_dt_s=5e-5).as_attrs()
    assert attrs["relaxation_reference_dt_s"] == 5e-5
    assert attrs["relaxation_effective"] == pytest.approx(0.05)
    assert make_params(0.5, 17.6, dt_s=2.5e-5).as_attrs()["relaxation_effective"] == 0.2


def test_small_step_droplet_stays_whole_and_matches_the_table1_step():
    """l0 = 0.5 mm (72 particles) at dt = 1e-5 s, 0.6 s: with the per-step factor the
    droplet sheds particles (the pressure of its disorder grows as 1/dt^2); at the reference
    step's stiffness it stays whole and slides with the dt = 5e-5 run (measured over
    0.4-0.6 s: 0.447 against 0.481 m/s, the droplet still speeding up; the per-step factor
    0.297; over 2 s from four starts 0.461 +- 0.011 against 0.467 +- 0.008, README)."""
    kw = dict(l0_mm=0.5, k=17.611, t_end_s=0.6, sample_dt_s=0.01, terminal_window_s=0.2)
    scaled = run_droplet(dt_s=1e-5, relaxation_reference_dt_s=5e-5, **kw)
    per_step = run_droplet(dt_s=1e-5, **kw)
    table1 = run_droplet(**kw)
    assert scaled.attrs["param_relaxation_effective"] == pytest.approx(0.008)
    assert per_step.attrs["param_relaxation_effective"] == 0.2
    assert int(scaled["n_detached_max"]) == 0
    assert int(per_step["n_detached_max"]) > 0
    u_scaled, u_table1 = float(scaled["terminal_velocity"]), float(table1["terminal_velocity"])
    assert np.isfinite(u_scaled) and abs(u_scaled - u_table1) < 0.1 * u_table1
    u_per_step = float(per_step["terminal_velocity"])
    assert abs(u_per_step - u_table1) > 2 * abs(u_scaled - u_table1)


def test_dt_convergence_plans_summarises_and_refuses(capsys):
    from mps.study import dt_convergence as D
    from mps.tools import dt_convergence as T
    runs = D.plan([1e-4, 5e-5, 2.5e-5], ["per-step", "scaled"], 2)
    # at and above the reference step the two relaxations are one run: made once
    assert [(dt, m) for dt, m, s in runs if s == 0] == [(1e-4, "either"), (5e-5, "either"),
                                                        (2.5e-5, "per-step"), (2.5e-5, "scaled")]
    assert D.relaxation_reference("either", 5e-5) == 0.0 == D.relaxation_reference("per-step", 5e-5)
    assert D.stable_dts(2.127, [1e-2, 1e-4, 5e-5]) == [1e-4, 5e-5]   # 2.3e-3 s capillary limit
    assert D.stable_dts(0.2, [1e-4, 5e-5]) == [5e-5]   # 6.6e-5 s
    rows = [dict(l0_mm=0.5, k=17.6, dt_s=2.5e-5, relaxation="scaled", start=s, relaxation_effective=0.05,
                 terminal_velocity=u, n_detached_max=d, contact_fraction_terminal=0.5, status="ok")
            for s, u, d in ((1, 0.48, 3), (0, 0.46, 0))]
    (s,) = D.summarise(rows)
    assert s["mean_m_s"] == pytest.approx(0.47) and s["std_m_s"] == pytest.approx(0.02 / 2 ** 0.5)
    assert s["detached_max"] == 3 and s["velocities_m_s"] == [0.46, 0.48]   # by start
    assert "| 2.5e-05 | scaled | 0.05 | 0.4600 / 0.4800 | 0.4700 ± 0.0141 | 3 | 0.50 |" in D.markdown([s])
    for bad in (["--dt", "0,5e-5"], ["--modes", "fixed"], ["--starts", "0"], ["--perturb", "0.5"],
                ["--dim", "4"], ["--dt", "1e-2"]):   # the last past the 2.3e-3 s capillary limit at 2.127 mm
        with pytest.raises(SystemExit):
            T.main(["--l0", "2.127", "--k", "60"] + bad)
        assert "error" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        T.main(["--dt", "5e-5"])   # no --l0 / --k and no --table
    assert "--l0 and --k are required" in capsys.readouterr().err


def test_dt_convergence_runs_table_and_tool(capsys, tmp_path):
    """Two particles (l0 = 3.008 mm): all free surface, no Poisson system, so the relaxation
    changes nothing and both ways give the same velocity at the small step; the table of the
    runs summarised by the tool is the tool's own summary."""
    import json

    import xarray as xr

    from mps.study import dt_convergence as D
    from mps.tools import dt_convergence as T
    assert T.main(["--l0", "3.008", "--k", "122", "--dt", "5e-5,2.5e-5", "--starts", "1",
                   "--t-end", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = {(r["dt_s"], r["relaxation"]): r for r in out["runs"]}
    assert set(rows) == {(5e-5, "either"), (2.5e-5, "scaled"), (2.5e-5, "per-step")}
    assert rows[(2.5e-5, "scaled")]["relaxation_effective"] == pytest.approx(0.05)
    assert rows[(2.5e-5, "per-step")]["relaxation_effective"] == 0.2
    assert rows[(2.5e-5, "scaled")]["terminal_velocity"] == rows[(2.5e-5, "per-step")]["terminal_velocity"]
    runs = [D.run(3.008, 122, dt, m, s, 0.02, 0.1) for dt, m, s in D.plan([5e-5, 2.5e-5], D.MODES, 1)]
    table = D.dt_convergence_table(runs, {"dt_convergence": {"reference_dt_s": 5e-5}})
    assert table.sizes["run"] == 3 and table.terminal_velocity.attrs["units"] == "m s-1"
    assert list(table.relaxation.values) == ["either", "per-step", "scaled"]   # dt large to small
    nc = tmp_path / "dt_convergence.nc"
    table.to_netcdf(nc)
    with xr.open_dataset(nc) as back:
        assert D.summarise(D.table_rows(back.load())) == out["summary"]
    assert T.main(["--table", str(nc)]) == 0
    assert "| 2.5e-05 | scaled | 0.05 |" in capsys.readouterr().out
    from mps import figures
    figures.make("fig_dt_convergence", {"dt_convergence": str(nc)}, tmp_path / "fig")
    assert (tmp_path / "fig.png").stat().st_size > 0 and (tmp_path / "fig.pdf").exists()


def test_reference_step_past_the_capillary_limit_refused():
    """At l0 = 0.07 mm Table 1's step is past the capillary limit (1.37e-5 s): as a reference
    its stiffness is too soft (measured: dt = 1e-5 s diverged within 0.02 s), so refused,
    naming the range; the l0's own stable step is taken."""
    with pytest.raises(P.ParameterError, match=r"relaxation_reference_dt = 5e-05 s is outside"):
        P.validate(make_params(0.07, 14.2, dt_s=1e-5, relaxation_reference_dt_s=5e-5))
    P.validate(make_params(0.07, 14.2, dt_s=1e-5, relaxation_reference_dt_s=1.2e-5))
    P.validate(make_params(0.07, 14.2, dt_s=1e-5, relaxation_reference_dt_s=5e-5, check_dt=False))
