"""The cheap cases of the stability suite: each ends as a sound solver must."""

import pytest

from mps.stability import CASES, run_case


@pytest.mark.parametrize("case", [c for c in CASES if c.quick], ids=lambda c: c.name)
def test_hard_case(case):
    r = run_case(case)
    assert r["as_expected"], (case.name, r["status"])
    assert r["particles_accounted"]        # nothing lost, diverged or not
    if r["status"] == "ok":
        assert r["finite_samples"]
    else:
        assert r["diverged_time_s"] > 0    # it says when
        assr = r["status"]
        assert assr.startswith("diverged: ") and len(assr) > 20   # and why


def test_cli_writes_table(tmp_path):
    import xarray as xr

    from mps.cli import main
    out = tmp_path / "stability.nc"
    # the full quick suite is the parametrized test above; here only the table writer
    import mps.stability as S
    keep = S.CASES
    S.CASES = [c for c in keep if c.name.startswith(("lone", "pair"))]
    try:
        assert main(["stability", "--out", str(out)]) == 0
    finally:
        S.CASES = keep
    ds = xr.open_dataset(out)
    assert ds.sizes["case"] == 2 and "status" in ds and ds.attrs["git_commit"]
    assert (tmp_path / "stability.csv").exists()
