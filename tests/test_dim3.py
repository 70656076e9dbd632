"""The 3D constants (docs/design.md §5, issue 14): lattice, Kondo's S, the plane wall, eq. 18.

Every 3D number is checked against a numpy brute-force sum written here, apart
from the code under test; the 2D numbers are checked to the last bit.
"""

import hashlib
import json
import math

import numpy as np
import pytest

from mps import kernels
from mps.api import constants
from mps.cli import main
from mps.params import ParameterError
from mps.wall import build_wall_tables, table_lookup, wall_fwet_direct, wall_z_direct

RE, RE_GRAD = 3.1, 2.1


def _offsets(dim, m=5):
    """All integer offsets in [-m, m]^dim, as float rows (0 included)."""
    axes = np.meshgrid(*([np.arange(-m, m + 1)] * dim), indexing="ij")
    return np.stack([a.ravel() for a in axes], axis=1).astype(float)


def _brute_n0_lambda0(re, dim):
    r = np.linalg.norm(_offsets(dim), axis=1)
    r = r[(r > 0) & (r < re)]
    w = re / r - 1.0
    return w.sum(), (r ** 2 * w).sum() / w.sum()


def _phi(r, re):
    return np.where(r <= re, (r - 1.5 + 0.5 * re) * (r - re) ** 2 / 3.0, 0.0)


def _brute_cut_sum(re, dim):
    """S by counting: an offset d with d_normal > 0 crosses a cut plane d_normal
    times per column (lattice cell of the cut), so S = sum d_normal phi(|d|)."""
    d = _offsets(dim)
    up = d[:, -1]
    r = np.linalg.norm(d, axis=1)
    keep = (up > 0) & (r < re)
    return float(np.sum(up[keep] * _phi(r[keep], re)))


def _brute_wall(r_wall, re, dim):
    """Z and fwet of a particle at height r_wall over the virtual half-lattice below."""
    d = _offsets(dim)
    d = d[d[:, -1] >= 0]
    depth = r_wall + d[:, -1]                       # planes at r_wall + m below it
    rho = np.sqrt(np.sum(d[:, :-1] ** 2, axis=1) + depth ** 2)
    keep = (rho > 0) & (rho < re)
    rho, depth = rho[keep], depth[keep]
    return float(np.sum(re / rho - 1.0)), float(np.sum((rho - 1.0) * (rho - re) * depth / rho))


def test_3d_lattice_constants_against_brute_force_and_spec():
    for re in (RE, RE_GRAD, 2.5, 4.0):
        n0, lam = _brute_n0_lambda0(re, 3)
        assert kernels.lattice_n0(re, dim=3) == pytest.approx(n0, rel=1e-12)
        assert kernels.lattice_lambda0(re, dim=3) == pytest.approx(lam, rel=1e-12)
    # the direct lattice sums (docs/design.md §5), to the printed digits
    assert round(kernels.lattice_n0(RE, dim=3), 3) == 54.321
    assert round(kernels.lattice_lambda0(RE, dim=3), 4) == 3.2434
    assert round(kernels.lattice_n0(RE_GRAD, dim=3), 3) == 14.419


def test_kondo_cut_sum_against_counting_in_2d_and_3d():
    for dim in (2, 3):
        for re in (RE, 2.5, 4.0):
            s = kernels.surface_tension_lattice_sum(re, dim=dim)
            assert s == pytest.approx(_brute_cut_sum(re, dim), rel=1e-12)
    c = constants(1.0, dim=3)
    # C_ff = 2 sigma l0^2 / S in 3D (N/m^2), 2 sigma l0 / S in 2D (N/m^3)
    assert c["c_ff_n_m2"] == pytest.approx(2 * 0.07275 * 1e-6 / (c["lattice_sum_S_l0cube"] * 1e-9))
    assert c["c_fs_n_m2"] == pytest.approx(c["c_ff_n_m2"] / 2)        # theta = 90 deg
    # per unit area: C_ff scales as 1/l0 in 3D (as 1/l0^2 in 2D)
    assert constants(0.5, dim=3)["c_ff_n_m2"] == pytest.approx(2 * c["c_ff_n_m2"])


def test_3d_wall_tables_against_brute_force():
    r0, dr, z, f = build_wall_tables(RE, dim=3)
    for x in (0.37, 0.8, 1.0, 1.55, 2.2, 3.05):
        zb, fb = _brute_wall(x, RE, 3)
        assert wall_z_direct(x, RE, dim=3) == pytest.approx(zb, rel=1e-12)
        assert wall_fwet_direct(x, RE, dim=3) == pytest.approx(fb, rel=1e-12, abs=1e-12)
        assert table_lookup(z, r0, dr, x) == pytest.approx(zb, rel=2e-3, abs=1e-4)
        assert table_lookup(f, r0, dr, x) == pytest.approx(fb, rel=2e-3, abs=1e-4)
    assert table_lookup(z, r0, dr, 3.2) == 0.0


def test_wall_at_rest_completes_the_lattice():
    """At the resting distance h = l0, Z plus the fluid half-lattice (same plane
    and above) is n0: the wall stands in for the missing lattice, in 2D and 3D."""
    for dim in (2, 3):
        d = _offsets(dim)
        r = np.linalg.norm(d, axis=1)
        fluid = (d[:, -1] >= 0) & (r > 0) & (r < RE)
        zf = np.sum(RE / r[fluid] - 1.0)
        assert wall_z_direct(1.0, RE, dim=dim) + zf == pytest.approx(kernels.lattice_n0(RE, dim=dim),
                                                                        rel=1e-12)
    c = constants(1.0, dim=3)
    assert c["resting_distance_l0"] == 1.0
    assert c["wall_z_rest"] == pytest.approx(_brute_wall(1.0, RE, 3)[0], rel=1e-12)
    assert c["wall_fwet_rest"] < 0          # at h the wall pulls (theta = 90 deg), eq. 13 holds it


def test_eq18_3d_coefficient_is_the_lone_particle_balance():
    c = constants(1.0, dim=3)
    assert c["mode_c_coefficient"] == pytest.approx(13.270, abs=5e-4)
    # the lone particle at u_f: eq. 16's wall term with d = 3 cancels g sin(alpha)
    l0 = 1e-3
    k = c["mode_c_coefficient"] * 1.0 ** 2
    rate = 4 * 3 * 1e-6 * k / (c["lambda0_l0sq"] * l0 ** 2 * c["n0"]) * c["wall_z_rest"]
    assert rate * 0.47 == pytest.approx(9.8 * math.sin(math.radians(50)), rel=1e-12)
    # k / l0^2 is the same at every l0
    assert constants(0.4, dim=3)["mode_c_coefficient"] == pytest.approx(c["mode_c_coefficient"],
                                                                          rel=1e-12)


def test_2d_constants_unchanged_to_the_bit():
    c = constants(1.0)
    assert "dim" not in c and constants(1.0, dim=2) == c
    expected = {"n0": 18.976416631802078, "n0_grad": 6.539696961967,
                "lambda0_l0sq": 2.4484722939950334, "lambda0_grad_l0sq": 1.3883508634631159,
                "lattice_sum_S_l0cube": 9.697338670516755, "c_ff_n_m3": 15004.116587406606,
                "c_fs_n_m3": 7502.058293703303, "wall_z_rest": 6.8048749825677035,
                "wall_fwet_rest": -5.8551595482579035, "mode_c_coefficient": 13.632686488904596}
    for key, value in expected.items():
        assert c[key] == value, key
    r0, dr, z, f = build_wall_tables(RE)
    assert (r0, dr, len(z)) == (0.05, 0.005, 611)
    assert hashlib.sha256(z.tobytes() + f.tobytes()).hexdigest() == (
        "fe89eddbedf75d9b55c75063c8e9b32315ad846af9aded11b1410d60870e64bc")


def test_cli_dim3_and_bad_dim(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["constants", "--dim", "3", "--json"]) == 0
    c = json.loads(capsys.readouterr().out)
    assert c["dim"] == 3 and c["n0"] == constants(1.0, dim=3)["n0"]
    for key in ("n0", "lambda0_l0sq", "lattice_sum_S_l0cube", "wall_z_rest", "resting_distance_l0",
                "mode_c_coefficient", "c_ff_n_m2"):
        assert key in c
    assert main(["constants", "--dim", "3"]) == 0
    text = capsys.readouterr().out
    assert "3D" in text and "54.3212" in text and "13.270" in text
    assert main(["constants"]) == 0
    default = capsys.readouterr().out
    assert main(["constants", "--dim", "2"]) == 0
    assert capsys.readouterr().out == default
    for bad in ("4", "1"):
        assert main(["constants", "--dim", bad, "--json"]) == 2
        out, err = capsys.readouterr()
        assert out == "" and f"dim = {bad}" in err and "2, 3" in err
    assert list(tmp_path.iterdir()) == []            # no output file
    for call in (lambda: constants(dim=4), lambda: kernels.lattice_n0(RE, dim=1),
                 lambda: wall_z_direct(1.0, RE, dim=4)):
        with pytest.raises(ParameterError, match="dim"):
            call()
