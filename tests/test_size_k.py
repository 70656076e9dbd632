"""The size-aware k: droplets of any diameter, the calibration map, the per-cluster
lookup in the solver (merge and split), bad map files."""

import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import mps
from mps.k_map import KMap
from mps.params import ParameterError
from mps.roughness import k_of_size, size_table
from mps.scenes.droplet import droplet_particle_count, droplet_positions
from mps.simulation import Simulation
from mps.wall import flat_wall

L0S = [0.5, 1.0, 2.127]
DS = [1.2, 2.4, 4.8, 9.6]


def toy_map():
    # k grows with l0 and with D; NaN where a droplet of D holds no particle at l0
    k = np.array([[10.0 * l0 ** 2 * (1 + 0.1 * j) + 5 for j, _ in enumerate(DS)] for l0 in L0S])
    for i, l0 in enumerate(L0S):
        for j, d in enumerate(DS):
            if droplet_particle_count(l0 * 1e-3, d * 1e-3) == 0:
                k[i, j] = np.nan
    return KMap(L0S, DS, k)


def write_map(path, l0, d, k):
    ds = xr.Dataset({"k_opt": (("l0_mm", "diameter_mm"), np.asarray(k, float))},
                    coords={"l0_mm": l0, "diameter_mm": d})
    ds.to_netcdf(path)
    return path


# ------------------------------------------------------------------ droplets of any size

@pytest.mark.parametrize("d_mm, l0_mm", [(9.6, 1.0), (2.4, 0.5), (3.4, 0.8), (1.2, 1.0)])
def test_droplet_of_any_diameter_has_its_count_and_is_symmetric(d_mm, l0_mm):
    pos = droplet_positions(l0_mm * 1e-3, d_mm * 1e-3)
    n = round(math.pi * d_mm ** 2 / (4 * l0_mm ** 2))
    assert len(pos) == n
    assert np.all(pos[:, 1] >= l0_mm * 1e-3 * (1 - 1e-12))   # never below the resting height
    keys = {(round(x / (l0_mm * 1e-3), 6), round(y / (l0_mm * 1e-3), 6)) for x, y in pos}
    mirror = {(round(-x / (l0_mm * 1e-3), 6), round(y / (l0_mm * 1e-3), 6)) for x, y in pos}
    if n in (1, 2, 4, 72):  # these counts allow a mirror-symmetric set
        assert keys == mirror


def test_default_diameter_keeps_table2():
    ds = mps.run_droplet(4.254, 246.7, t_end_s=0.01, sample_dt_s=0.005)
    assert int(ds.n_particles) == 1 and ds.attrs["diameter_mm"] == 4.8


def test_a_droplet_of_another_volume_than_asked_says_so(tmp_path, capsys):
    # Table 2's 4.8 mm droplet is its circle's volume at every l0 (1 particle at 4.254 mm);
    # 3.4 mm at 4.254 mm is that same one particle, 1.99 times a 3.4 mm circle
    from mps.scenes.droplet import VOLUME_NOTE_FRACTION, lattice_volume_ratio
    ok = mps.run_droplet(4.254, 246.7, t_end_s=0.005, sample_dt_s=0.005)
    assert abs(ok.attrs["lattice_volume_ratio"] - 1.0) < 0.01 and "lattice_volume_note" not in ok.attrs
    big = mps.run_droplet(4.254, 246.7, t_end_s=0.005, sample_dt_s=0.005, diameter_mm=3.4)
    assert big.attrs["lattice_volume_ratio"] == pytest.approx(4.254 ** 2 / (math.pi * 3.4 ** 2 / 4))
    assert "1.99 times the volume of a 3.4 mm circle" in big.attrs["lattice_volume_note"]
    assert "a droplet of 4.8 mm" in big.attrs["lattice_volume_note"]
    for l0 in (0.2, 0.5, 1.0, 2.127, 3.008):           # Table 2's sizes: no note
        n = int(round(math.pi * 4.8 ** 2 / (4 * l0 ** 2)))
        assert abs(lattice_volume_ratio(n, l0 * 1e-3, 4.8e-3) - 1.0) <= VOLUME_NOTE_FRACTION
    from mps.cli import main
    assert main(["droplet", "--l0", "4.254", "--k", "246.7", "--diameter-mm", "3.4", "--t-end", "0.01",
                 "--no-progress", "--out", str(tmp_path / "d.nc")]) == 0
    assert "note: the lattice droplet of 1 particle holds 1.99 times" in capsys.readouterr().err


def test_bad_diameter_is_a_clear_error():
    with pytest.raises(ParameterError, match="diameter"):
        mps.run_droplet(1.0, 15, diameter_mm=-1.0, t_end_s=0.01)
    with pytest.raises(ParameterError, match="holds no particle at l0 = 1 mm: .* the diameter >= 0.7979"):
        mps.run_droplet(1.0, 15, diameter_mm=0.5, t_end_s=0.01)


# ------------------------------------------------------------------ the map

def test_map_is_exact_at_nodes_and_monotone_between():
    km = toy_map()
    for i, l0 in enumerate(L0S):
        for j, d in enumerate(DS):
            if np.isfinite(km.k_opt[i, j]):
                assert km.k(l0, d) == km.k_opt[i, j]
    ds = np.geomspace(2.4, 9.6, 25)
    ks = [km.k(1.0, d) for d in ds]
    assert np.all(np.diff(ks) > 0)            # the nodes increase with D, so must the line
    ls = np.geomspace(0.5, 2.127, 25)
    kl = [km.k(l, 4.8) for l in ls]
    assert np.all(np.diff(kl) > 0)
    # log-log: the geometric midpoint of two nodes is their geometric mean
    assert math.isclose(km.k(1.0, math.sqrt(2.4 * 4.8)), math.sqrt(km.k(1.0, 2.4) * km.k(1.0, 4.8)),
                        rel_tol=1e-12)


def test_map_outside_its_range_is_an_error_unless_extrapolation_is_asked():
    km = toy_map()
    with pytest.raises(ParameterError, match="outside the k map's range"):
        km.k(0.2, 4.8)
    with pytest.raises(ParameterError, match="outside the k map's range"):
        km.k(1.0, 20.0)
    assert km.k(0.2, 4.8, extrapolate=True) == km.k(0.5, 4.8)
    assert km.k(1.0, 20.0, extrapolate=True) == km.k(1.0, 9.6)
    with pytest.raises(ParameterError, match="outside the k map's range"):
        km.size_table(4.254)


def test_size_table_lookup_exact_at_nodes_clamped_beyond():
    table = size_table([1, 5, 18], [12.0, 14.0, 16.0])
    assert k_of_size(table, 1) == 12.0 and k_of_size(table, 5) == 14.0 and k_of_size(table, 18) == 16.0
    assert k_of_size(table, 400) == 16.0        # larger than every node: the largest's k
    mid = k_of_size(table, 3)
    assert 12.0 < mid < 14.0
    assert math.isclose(mid, math.exp(np.interp(math.log(3), np.log([1, 5]), np.log([12, 14]))))


# a curve u_ref(D) that changes fast between the calibrated sizes, and a map on which the
# law u ~ 1/k holds exactly (C = k u_ref = 10 l0^2 at every size): along the curve the
# map must then be exact everywhere, not only at the nodes
CURVE_D = [0.6, 1.2, 1.7, 2.4, 3.0, 4.0, 4.8, 8.0, 9.6]
CURVE_U = [0.02, 0.03, 0.09, 0.20, 0.30, 0.42, 0.47, 0.50, 0.51]


def curve_map(with_single=True):
    u = dict(zip(CURVE_D, CURVE_U, strict=True))
    k = np.array([[10.0 * l0 ** 2 / u[d] for d in DS] for l0 in L0S])
    for i, l0 in enumerate(L0S):
        for j, d in enumerate(DS):
            if droplet_particle_count(l0 * 1e-3, d * 1e-3) == 0:
                k[i, j] = np.nan
    km = KMap(L0S, DS, k, curve=(CURVE_D, CURVE_U))
    if not with_single:
        return km
    single = [10.0 * l0 ** 2 / km.u_ref(math.sqrt(4 / math.pi) * l0) for l0 in L0S]
    return KMap(L0S, DS, k, curve=(CURVE_D, CURVE_U), k_single=single)


def test_map_along_the_u_ref_curve_is_exact_at_nodes_and_follows_the_curve():
    km = curve_map()
    for i, l0 in enumerate(L0S):
        for j, d in enumerate(DS):
            if np.isfinite(km.k_opt[i, j]):
                assert km.k(l0, d) == km.k_opt[i, j]
    # between calibrated sizes the map follows u_ref(D), not a straight line in k
    for d in (1.7, 3.0, 4.0, 3.4, 8.0):
        assert math.isclose(km.k(1.0, d), 10.0 / km.u_ref(d), rel_tol=1e-12)
    plain = KMap(L0S, DS, km.k_opt)
    assert abs(plain.k(1.0, 3.0) / km.k(1.0, 3.0) - 1) > 0.05   # the curve matters here
    # the solver's nodes (every node Mode C here): k = C / u_ref(D_eq(N)) at and between the
    # calibrated sizes' N, C = 10 l0^2 exactly, D_eq(N) the lattice droplet's own diameter
    for l0 in (1.0, 2.127):
        nodes = km.nodes_at(l0)
        ns = [n for n, _ in nodes]
        assert ns[0] == 1 and ns == sorted(set(ns))
        for n, k in nodes:
            d_eq = math.sqrt(4 * n / math.pi) * l0
            want = km.k_single[L0S.index(l0)] if n == 1 else 10.0 * l0 ** 2 / km.u_ref(d_eq)
            assert math.isclose(k, want, rel_tol=1e-9)
        table = km.size_table(l0)
        for n, k in nodes:
            assert math.isclose(k_of_size(table, n), k, rel_tol=1e-12)


def test_a_mode_c_node_is_the_lattice_droplet_of_its_own_volume():
    """A calibrated size whose lattice droplet holds another volume than its circle (D = 3 mm
    at l0 = 2.127 mm: N = 2, 1.28 times the volume, the N of a 3.4 mm droplet too) gives its
    node the calibrated mobility C over u_ref(D_eq(2)), not its own k; the map by diameter
    stays exact at the calibrated point."""
    ds = [1.2, 2.4, 3.0, 4.8, 9.6]
    u = dict(zip(CURVE_D, CURVE_U, strict=True))
    k = np.array([[10.0 * l0 ** 2 / u[d] if droplet_particle_count(l0 * 1e-3, d * 1e-3) else np.nan
                   for d in ds] for l0 in L0S])
    km = KMap(L0S, ds, k, curve=(CURVE_D, CURVE_U))
    n3 = droplet_particle_count(2.127e-3, 3.0e-3)
    assert n3 == 2 and n3 == droplet_particle_count(2.127e-3, 3.4e-3)
    k3 = dict(km.nodes_at(2.127))[n3]
    assert math.isclose(k3 * km.u_ref(math.sqrt(4 * n3 / math.pi) * 2.127), 10.0 * 2.127 ** 2, rel_tol=1e-9)
    assert abs(k3 / km.k(2.127, 3.0) - 1) > 0.1
    assert km.k(2.127, 3.0) == k[L0S.index(2.127), ds.index(3.0)]
    # a Mode F node keeps its calibrated k
    f = KMap(L0S, ds, k, curve=(CURVE_D, CURVE_U), mode_c=np.zeros(k.shape, bool))
    assert math.isclose(dict(f.nodes_at(2.127))[n3], k[L0S.index(2.127), ds.index(3.0)], rel_tol=1e-12)


def test_curve_is_a_monotone_cubic_through_its_points_and_mode_f_interpolates_k():
    km = curve_map()
    for d, u in zip(CURVE_D, CURVE_U, strict=True):
        assert math.isclose(km.u_ref(d), u, rel_tol=1e-12)
    us = [km.u_ref(d) for d in np.geomspace(0.6, 9.6, 200)]
    assert np.all(np.diff(us) >= 0)                       # monotone data, monotone curve
    assert km.u_ref(0.3) == CURVE_U[0] and km.u_ref(20.0) == CURVE_U[-1]
    # the same map with every calibrated droplet in Mode F: k itself is interpolated
    f = KMap(L0S, DS, km.k_opt, curve=(CURVE_D, CURVE_U), k_single=km.k_single,
             mode_c=np.zeros(km.k_opt.shape, bool))
    plain = KMap(L0S, DS, km.k_opt)
    assert math.isclose(f.k(1.0, 3.0), plain.k(1.0, 3.0), rel_tol=1e-12)
    nodes = dict(f.nodes_at(1.0))
    cal = {n: k for n, k, _, _ in f.calibrated_nodes(1.0)}
    n_a, n_b = sorted(cal)[1], sorted(cal)[2]
    mid = int(round(math.sqrt(n_a * n_b)))
    w = (math.log(mid) - math.log(n_a)) / (math.log(n_b) - math.log(n_a))
    assert math.isclose(nodes[mid], math.exp((1 - w) * math.log(cal[n_a]) + w * math.log(cal[n_b])),
                        rel_tol=1e-12)


def test_lone_particle_node_is_eq18_and_the_reference_l0_one_k():
    km = curve_map()
    for i, l0 in enumerate(L0S):
        n1, k1 = km.nodes_at(l0)[0]
        assert n1 == 1 and math.isclose(k1, km.k_single[i], rel_tol=1e-12)
    flat = KMap([0.2, 0.5], [2.4, 4.8], [[14.2, 14.2], [12.0, 17.0]], curve=([2.4, 4.8], [0.2, 0.47]),
                k_single=[np.nan, 3.0])
    assert flat.nodes_at(0.2) == [(1, 14.2)]          # every size has the one reference k
    without = KMap([0.2, 0.5], [2.4, 4.8], [[14.2, 14.2], [12.0, 17.0]], curve=([2.4, 4.8], [0.2, 0.47]))
    assert without.nodes_at(0.5)[0][0] == 1           # lone particle: C of the nearest node
    assert math.isclose(without.nodes_at(0.5)[0][1], 12.0, rel_tol=1e-12)


def test_bad_curves_give_clear_errors(tmp_path):
    k = [[10.0, 11.0], [12.0, 14.0]]
    with pytest.raises(ParameterError, match="lacks the calibrated diameters"):
        KMap([0.5, 1.0], [2.4, 4.8], k, curve=([2.4, 3.0], [0.2, 0.3]))
    with pytest.raises(ParameterError, match="finite and > 0"):
        KMap([0.5, 1.0], [2.4, 4.8], k, curve=([2.4, 4.8], [0.2, np.nan]))
    with pytest.raises(ParameterError, match="k_single"):
        KMap([0.5, 1.0], [2.4, 4.8], k, curve=([2.4, 4.8], [0.2, 0.4]), k_single=[1.0])
    path = tmp_path / "curve.nc"
    ds = xr.Dataset({"k_opt": (("l0_mm", "diameter_mm"), np.asarray(k, float)),
                     "u_ref_curve": ("curve_diameter_mm", [0.2, 0.3, 0.4]),
                     "k_single": ("l0_mm", [50.0, 200.0])},
                    coords={"l0_mm": [0.5, 1.0], "diameter_mm": [2.4, 4.8],
                            "curve_diameter_mm": [2.4, 3.0, 4.8]})
    ds.to_netcdf(path)
    km = KMap.from_file(path)
    assert km.u_ref(3.0) == 0.3 and km.k_single.tolist() == [50.0, 200.0]


def test_bad_map_files_give_clear_errors(tmp_path):
    with pytest.raises(ParameterError, match="missing"):
        KMap.from_file(tmp_path / "none.nc")
    bad = write_map(tmp_path / "nan.nc", [0.5, 1.0], [2.4, 4.8], [[10, np.nan], [12, 14]])
    with pytest.raises(ParameterError, match="must be finite"):
        KMap.from_file(bad)
    (tmp_path / "junk.nc").write_text("not netcdf")
    with pytest.raises(ParameterError, match="cannot be read"):
        KMap.from_file(tmp_path / "junk.nc")
    novar = tmp_path / "novar.nc"
    xr.Dataset({"k": ("l0_mm", [1.0])}, coords={"l0_mm": [1.0]}).to_netcdf(novar)
    with pytest.raises(ParameterError, match="no variable k_opt"):
        KMap.from_file(novar)
    order = write_map(tmp_path / "order.nc", [1.0, 0.5], [2.4, 4.8], [[10, 11], [12, 14]])
    with pytest.raises(ParameterError, match="increase strictly"):
        KMap.from_file(order)


def test_cli_bad_map_writes_nothing(tmp_path):
    bad = write_map(tmp_path / "range.nc", [0.5, 1.0], [2.4, 4.8], [[10, 11], [12, 14]])
    out = tmp_path / "out.nc"
    r = subprocess.run([sys.executable, "-m", "mps.cli", "droplet", "--l0", "2.127", "--k-model", "size",
                        "--k-map", str(bad), "--t-end", "0.01", "--out", str(out), "--no-progress"],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert "outside the k map's range" in r.stderr
    assert not out.exists()


# ------------------------------------------------------------------ the solver

def _blob(cx, l0, n_side):
    xs = (np.arange(n_side) - (n_side - 1) / 2) * l0 + cx
    ys = (np.arange(n_side) + 1) * l0
    return np.array([(x, y) for y in ys for x in xs])


def test_merge_and_split_change_the_k_of_exactly_the_particles_involved():
    l0 = 1.0e-3
    p = mps.api.make_params(1.0, 15.0)
    table = size_table([1, 4, 9, 13], [10.0, 20.0, 30.0, 40.0])
    a, b, c = _blob(0.0, l0, 2), _blob(10 * l0, l0, 3), _blob(40 * l0, l0, 2)   # 4, 9, 4 particles
    sim = Simulation(p, np.vstack([a, b, c]), flat_wall(-0.1, 0.2), k_table=table)
    sim.advance(1)
    k0 = sim.particle_k()
    assert np.allclose(k0[:4], 20.0) and np.allclose(k0[4:13], 30.0) and np.allclose(k0[13:], 20.0)
    # merge a and b: a is moved next to b; the list is stale, so the next step relabels
    sim.pos[:4, 0] += 6.5 * l0
    sim.work.ref_pos[0, 0] = np.inf
    sim.advance(1)
    k1 = sim.particle_k()
    assert np.allclose(k1[:13], 40.0)          # one cluster of 13
    assert np.array_equal(k1[13:], k0[13:])    # c is not involved
    # split: a moves far away again
    sim.pos[:4, 0] -= 30.0 * l0
    sim.work.ref_pos[0, 0] = np.inf
    sim.advance(1)
    k2 = sim.particle_k()
    assert np.allclose(k2[:4], 20.0) and np.allclose(k2[4:13], 30.0)
    assert np.array_equal(k2[13:], k0[13:])


def test_size_model_with_one_k_equals_the_constant_model_bit_for_bit():
    """The per-particle friction path is exact: a map that gives every size k = 19 runs
    the very numbers of --k 19 (the constant model itself is checked against the
    archive's digest in test_study)."""
    km = KMap([0.5, 1.0], [1.2, 4.8], [[19.0, 19.0], [19.0, 19.0]])
    a = mps.run_droplet(0.5, 19.0, t_end_s=0.05, sample_dt_s=0.01)
    b = mps.run_droplet(0.5, None, t_end_s=0.05, sample_dt_s=0.01, k_model="size", k_map=km)
    assert np.array_equal(a.vx.values, b.vx.values)
    assert np.array_equal(a.cx.values, b.cx.values)
    assert b.attrs["k_model"] == "size" and math.isclose(float(b.k_main_cluster), 19.0, rel_tol=1e-12)


def test_size_model_changes_a_droplet_by_its_own_size():
    km = toy_map()
    ds = mps.run_droplet(1.0, None, t_end_s=0.05, sample_dt_s=0.01, diameter_mm=2.4, k_model="size",
                         k_map=km)
    assert math.isclose(float(ds.k_main_cluster), km.k(1.0, 2.4), rel_tol=1e-12)  # 5 particles: a node
    ref = mps.run_droplet(1.0, km.k(1.0, 2.4), t_end_s=0.05, sample_dt_s=0.01, diameter_mm=2.4)
    assert np.array_equal(ds.vx.values, ref.vx.values)


def test_size_model_flow_records_each_crossing_k():
    km = toy_map()
    fl = mps.run_flow(1.0, None, 333, 0, t_end_s=0.2, line_mm=40, k_model="size", k_map=km)
    assert fl.attrs["status"] == "ok" and int(fl.line_count) > 0
    sizes = fl.crossing_cluster_size.values
    table = km.size_table(1.0)
    assert np.array_equal(fl.crossing_k.values, [k_of_size(table, int(m)) for m in sizes])
    with pytest.raises(ParameterError, match="k is taken from the k map"):
        mps.run_flow(1.0, 15.0, 333, 0, t_end_s=0.01, k_model="size", k_map=km)


# ------------------------------------------------------------------ the study's map entries

def test_map_methods_and_the_single_particle_k_of_eq18():
    import yaml

    from mps.study import size_k as SK
    cfg = yaml.safe_load(open("config/config.yaml"))
    assert SK.map_method(cfg, 0.2, 9.6) == "reference"
    assert SK.map_method(cfg, 4.254, 4.8) == "single_particle"      # N = 1
    assert SK.map_method(cfg, 4.254, 2.4) == "no_particle"          # N = 0
    assert SK.map_method(cfg, 1.0, 4.8) == "search"                 # N = 18
    # eq. 18 gives a lone particle's k exactly: with it the particle slides at the target
    target = 0.30
    k = SK.single_particle_k(4.254, target, 50.0)
    ds = mps.run_droplet(4.254, k, t_end_s=0.6, sample_dt_s=0.01, terminal_window_s=0.1)
    assert int(ds.n_particles) == 1
    assert abs(float(ds.terminal_velocity) / target - 1) < 0.005


# ------------------------------------------------------------------ the workflow, tiny

def test_size_k_workflow_tiny_end_to_end(tmp_path):
    """u_ref(D), the k map and the held-out runs of a tiny config through Snakemake: the
    reference row is the reference k, one-particle entries are eq. 18's, searched entries
    reach their own u_ref(D)."""
    import os
    import shutil

    import yaml
    from snakemake.utils import update_config

    from mps.study import size_k as SK
    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    exe = shutil.which("snakemake") or str(__import__("pathlib").Path(sys.executable).parent / "snakemake")
    config = yaml.safe_load((root / "config" / "config.yaml").read_text())
    update_config(config, yaml.safe_load((root / "config" / "quick.yaml").read_text()))
    update_config(config, {"results_dir": "results", "t_end_s": 0.3, "terminal_window_s": 0.1,
                           "reference": {"l0_mm": 1.0, "k": 15.0},
                           "size_k": {"l0_mm": [1.0, 2.127, 4.254], "diameters_mm": [4.8, 9.6],
                                      "held_out_diameters_mm": [6.8], "reference_seeds": 1,
                                      "held_out_reference_seeds": 2}})
    cfg_path = tmp_path / "tiny.yaml"
    cfg_path.write_text(yaml.safe_dump(config))
    targets = ["results/tables/k_map.nc", "results/runs/size_k/check/k_model=size/diameter_mm=6.8/"
               "l0_mm=2.127/seed=0.nc"]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    r = subprocess.run([exe, "-s", str(root / "Snakefile"), "--directory", str(tmp_path), "-c2",
                        "--configfile", str(cfg_path), "--", *targets], capture_output=True, text=True,
                       timeout=900, env=env)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    km = xr.open_dataset(tmp_path / "results" / "tables" / "k_map.nc")
    ref = xr.open_dataset(tmp_path / "results" / "tables" / "size_reference.nc")
    assert km.method.sel(l0_mm=1.0, diameter_mm=4.8).item() == "reference"
    # the held-out size's u_ref from its own count of starts, the calibrated sizes' from theirs
    starts = np.isfinite(ref.start_velocity)
    assert [int(starts.sel(diameter_mm=d).sum()) for d in (4.8, 6.8, 9.6)] == [1, 2, 1]
    assert float(ref.u_ref.sel(diameter_mm=6.8)) == float(ref.start_velocity.sel(diameter_mm=6.8).mean())
    assert float(km.k_opt.sel(l0_mm=1.0, diameter_mm=9.6)) == 15.0
    single = km.sel(l0_mm=4.254, diameter_mm=4.8)
    assert single.method.item() == "single_particle"
    u48 = float(ref.u_ref.sel(diameter_mm=4.8))
    assert math.isclose(float(single.k_opt), SK.single_particle_k(4.254, u48, 50.0), rel_tol=1e-12)
    searched = km.where(km.method == "search").k_opt.values
    assert np.isfinite(searched).sum() == 3          # (2.127, 4.8), (2.127, 9.6), (4.254, 9.6)
    ok = (km.method == "search") & (km.search_status == "ok")
    assert np.all(np.abs(km.residual_rel.values[ok.values]) <= config["optimal_k"]["rel_tol"] + 1e-12)
    # the map the solver reads back is the table's, and the held-out run used it
    kmap = KMap.from_file(tmp_path / "results" / "tables" / "k_map.nc")
    assert kmap.k(2.127, 9.6) == float(km.k_opt.sel(l0_mm=2.127, diameter_mm=9.6))
    chk = xr.open_dataset(tmp_path / "results" / "runs" / "size_k" / "check" / "k_model=size" /
                          "diameter_mm=6.8" / "l0_mm=2.127" / "seed=0.nc")
    assert chk.attrs["k_model"] == "size" and int(chk.n_particles) == 8
    assert math.isclose(float(chk.k_main_cluster), k_of_size(kmap.size_table(2.127), 8), rel_tol=1e-12)
    # the lone particle's node: eq. 18 with u_ref at its own equivalent diameter, on the
    # curve the solver reads back (the reference l0 has none: every size is the reference k)
    assert not np.isfinite(float(km.k_single.sel(l0_mm=1.0)))
    for l0 in (2.127, 4.254):
        d_eq = math.sqrt(4 / math.pi) * l0
        k1 = float(km.k_single.sel(l0_mm=l0))
        assert math.isclose(k1, SK.single_particle_k(l0, kmap.u_ref(d_eq), 50.0), rel_tol=1e-12)
        n1, k_node = kmap.nodes_at(l0)[0]
        assert n1 == 1 and math.isclose(k_node, k1, rel_tol=1e-12)


# ------------------------------------------------------------------ the held-out table

def _check_run(model, d, l0, seed, u, status="ok", k=15.0):
    ds = xr.Dataset({"terminal_velocity": u, "contact_fraction_terminal": 0.2, "n_particles": 9})
    ds.attrs.update({"k_model": model, "diameter_mm": d, "param_l0_mm": l0, "seed": seed,
                     "status": status, "param_k": k})
    return ds


def test_held_out_table_is_the_mean_of_its_starts_and_its_rule_uses_the_mean():
    """Each held-out (model, D, l0) is the mean and scatter of its ok starts (a diverged
    start is left out); within_scatter compares that mean with max(2 u_ref_std, rel_tol u_ref)."""
    from mps.study import size_k as SK
    ref = xr.Dataset({"u_ref": ("diameter_mm", [0.40]), "u_ref_std": ("diameter_mm", [0.004])},
                     coords={"diameter_mm": [3.4]})
    runs = [_check_run("size", 3.4, 0.5, 0, 0.40), _check_run("size", 3.4, 0.5, 1, 0.41),
            _check_run("size", 3.4, 0.5, 2, 0.42),
            _check_run("size", 3.4, 1.0, 0, 0.43), _check_run("size", 3.4, 1.0, 1, 9.9, status="diverged"),
            _check_run("size", 3.4, 1.0, 2, 0.45)]
    tab = SK.finish_check(SK.size_check_table(runs, ref), 0.01)
    c = tab.sel(k_model="size", diameter_mm=3.4)
    assert np.allclose(c.terminal_velocity.values, [0.41, 0.44])
    assert np.allclose(c.terminal_velocity_std.values, [np.std([0.40, 0.41, 0.42]), 0.01])
    assert list(c.n_starts.values) == [3, 2]
    assert np.allclose(c.error_rel.values, [0.025, 0.10])
    assert np.isnan(float(c.start_velocity.sel(l0_mm=1.0, seed=1)))
    assert np.isnan(float(c.start_k_used.sel(l0_mm=1.0, seed=1)))
    # tolerance max(2 x 0.004, 0.01 x 0.40) = 0.008: 0.41 is 0.010 off, not within
    assert not c.within_scatter.values.any()
    tab = SK.finish_check(SK.size_check_table(runs[:3], ref.assign(u_ref_std=("diameter_mm", [0.006]))), 0.01)
    assert bool(tab.within_scatter.sel(k_model="size", diameter_mm=3.4, l0_mm=0.5))   # 0.010 <= 0.012
    assert float(tab.within_scatter_tolerance.sel(diameter_mm=3.4)) == pytest.approx(0.012)


def test_held_out_starts_are_perturbed_as_the_reference_starts():
    from mps.study import size_k as SK
    config = {"size_k": {"perturb_l0": 0.02}}
    assert SK.start_perturbation(config, 0) == 0.0
    assert SK.start_perturbation(config, 1) == SK.start_perturbation(config, 2) == 0.02


def test_a_search_without_root_gives_the_map_the_k_whose_starts_come_closest_on_average():
    """Two states straddling u_ref at every k (the change of mode): the map takes the k whose
    starts' mean is closest to the target, not the luckiest start, and says no_root."""
    from mps.study import size_k as SK
    from mps.study.search import closest_mean_k
    k = np.array([10.0, 14.0, 14.0, 14.0, 20.0, 20.0, 20.0])
    u = np.array([0.47, 0.33, 0.24, 0.24, 0.17, 0.30, 0.17])
    s = xr.Dataset({"run_k": ("run", k), "run_terminal_velocity": ("run", u),
                    "run_contact_fraction": ("run", np.full(7, 0.5)), "k_opt": np.nan, "k_opt_std": 1.2,
                    "velocity_at_k_opt": np.nan, "residual_rel": np.nan, "contact_fraction": np.nan,
                    "n_runs": 7, "target_velocity": 0.29})
    s.attrs["search_status"] = "irregular"
    assert closest_mean_k(s) == (14.0, pytest.approx(0.27), 0.5)     # not 20 (one start at 0.30)
    config = {"reference": {"l0_mm": 0.2}, "optimal_k": {"angle_deg": 50.0}}
    row = SK.map_entry(config, 0.8, 3.0, 0.29, 14.2, s)
    assert row["method"] == "search" and row["search_status"] == "no_root"
    assert row["k_opt"] == 14.0 and row["residual_rel"] == pytest.approx(0.27 / 0.29 - 1)


def test_the_rebuild_cost_probe_times_the_solver_s_own_relabelling():
    """mps profile --size-k-overhead times one relabelling and lookup alone: the probe runs
    the solver's assign_size_friction on the run's own state and leaves its friction as is."""
    from mps.api import make_params
    from mps.profiling import size_k_rebuild_cost
    from mps.roughness import size_table
    from mps.scenes.droplet import droplet_positions
    from mps.simulation import Simulation
    from mps.wall import flat_wall
    p = make_params(1.0, 15.0)
    sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0),
                     k_table=size_table([1, 18], [200.0, 15.0]))
    sim.advance(5)
    fric = sim.work.fric[:sim.n].copy()
    t = size_k_rebuild_cost(sim, calls=3)
    assert 0.0 < t < 0.1
    assert np.array_equal(sim.work.fric[:sim.n], fric)
