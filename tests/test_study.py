"""The layers above the solver: one home per thing (no import cycles, one variable
registry, defaults from their home), the CSV archive, the ParaView writer and the
main cluster of a snapshot."""

import ast
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from mps import params as P
from mps import study, variables

ROOT = Path(__file__).resolve().parents[1]
MPS = ROOT / "mps"
TABLES = ROOT / "results" / "tables"


def _module_name(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph():
    """{module: {mps modules it imports}} from the source (every import statement, also
    those inside functions: any of them could close a cycle)."""
    modules = {_module_name(p): p for p in MPS.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.split(".")[0] == "mps"}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")
                    up = up[:len(up) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                if base.split(".")[0] != "mps":
                    continue
                for a in node.names:   # from pkg import submodule: the submodule
                    sub = f"{base}.{a.name}"
                    deps.add(sub if sub in modules else base)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def find_cycle(graph):
    state, stack = {}, []

    def visit(n):
        state[n] = "open"
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == "open":
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        state[n] = "done"
        stack.pop()
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_no_import_cycle_in_mps():
    graph = import_graph()
    assert "mps.study.search" in graph and "mps.variables" in graph["mps.study.search"]
    assert find_cycle(graph) is None, " -> ".join(find_cycle(graph))


def test_the_cycle_check_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_long_name_written_outside_the_registry():
    offenders = []
    for path in list(MPS.rglob("*.py")) + list((ROOT / "workflow" / "scripts").glob("*.py")):
        if path.name == "variables.py":
            continue
        text = path.read_text()
        if '"long_name":' in text or "long_name=" in text:
            offenders.append(str(path.relative_to(ROOT)))
    assert offenders == [], offenders


def test_registry_fails_on_an_unknown_variable():
    ds = xr.Dataset({"surely_not_registered": ((), 1.0)})
    with pytest.raises(KeyError, match="surely_not_registered"):
        variables.finish_dataset(ds, "x")
    ds = variables.finish_dataset(xr.Dataset({"k_opt": ((), 14.0), "run_k": ("run", [1.0])}), "x")
    assert ds.k_opt.attrs["units"] == "1" and ds.run_k.attrs["long_name"] == variables.lookup("k")[1]
    assert {"git_commit", "created_utc", "Conventions", "history"} <= set(ds.attrs)


def test_schema_run_defaults_are_the_params_defaults():
    d = study.defaults.default
    assert d("t_end_s") == P.T_END_S and d("dt_s") == P.Numerics.dt_s
    assert d("sample_dt_s") == P.SAMPLE_DT_S and d("terminal_window_s") == P.TERMINAL_WINDOW_S
    assert d("target_velocity_m_s") == P.U_F_REFERENCE_M_S
    assert d("flow", "line_mm") == P.FLOW_LINE_MM and d("flow", "t_end_s") == P.T_END_S
    s = study.SearchSettings()
    assert s.rel_tol == d("optimal_k", "rel_tol") and s.bracket_points == d("optimal_k", "bracket_points")


def test_run_file_names_come_from_one_place():
    assert study.run_file("R", "search", l0=study.l0_str(0.2)) == "R/optimal_k/l0_mm=0.200/search.nc"
    assert study.run_file("R", "speed_error", l0="1.000", kind="opt", dt=study.dt_str(5e-5)) == \
        "R/speed_error/l0_mm=1.000/k_kind=opt/dt_s=5.00e-05.nc"
    case = study.DropletCase(0.2, 14.0, perturb_l0=0.02, seed=3)
    assert "_".join(case.path_parts()) == "l0_mm=0.200_angle_deg=50_k=14.000_perturb_l0=0.020_seed=3"
    smk = "".join(p.read_text() for p in (ROOT / "workflow" / "rules").glob("*.smk"))
    for key in ("l0_mm=", "inflow_mm2_s=", "k_kind=", "dt_s="):
        code = [ln for ln in smk.splitlines() if key in ln and not ln.lstrip().startswith("#")]
        assert code == [], (key, code)


def test_main_cluster_is_the_solvers_and_matches_a_graph_search():
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    def reference(x, y, link):
        pts = np.column_stack([x, y])
        idx = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
        if len(idx) <= 1:
            return idx
        tree = cKDTree(pts[idx])
        _n, labels = connected_components(tree.sparse_distance_matrix(tree, link, output_type="coo_matrix"),
                                          directed=False)
        return idx[labels == int(np.argmax(np.bincount(labels)))]

    rng = np.random.default_rng(7)
    for trial in range(200):
        m = int(rng.integers(1, 60))
        x, y = rng.uniform(0, 8, m), rng.uniform(0, 3, m)
        if trial % 5 == 0:
            x[: min(2, m)] = np.nan
        assert np.array_equal(study.main_cluster(x, y, 1.0), reference(x, y, 1.0)), trial


def _table_csvs():
    return sorted(TABLES.glob("*.csv"))


@pytest.mark.skipif(not _table_csvs(), reason="no archive in results/tables")
def test_every_archive_csv_reads_plainly_and_holds_the_netcdf_variables():
    csvs = _table_csvs()
    columns = {}
    for path in csvs:
        df = pd.read_csv(path)                       # no options: line 1 is the header
        assert len(df) >= 1 and not any(str(c).startswith("#") for c in df.columns), path.name
        columns[path.stem] = set(df.columns)
    for nc in sorted(TABLES.glob("*.nc")):
        with xr.open_dataset(nc) as ds:
            want = {n for n, v in ds.variables.items() if v.ndim or n in ds.data_vars}
        have = set().union(*(c for stem, c in columns.items()
                             if stem == nc.stem or stem.startswith(nc.stem + "_")))
        assert want <= have, (nc.name, sorted(want - have))
        if nc.stem != "stability":
            meta = json.loads(nc.with_suffix(".csv.json").read_text())
            assert meta["source"] == nc.name and meta["git_commit"]


def test_csv_writer_splits_by_dims(tmp_path):
    ds = xr.Dataset({"a": ("droplet", [1.0, 2.0]), "b": ("dt_case", [3.0]), "c": ("droplet", ["x", "y"])})
    ds = variables.finish_dataset(ds.rename({"a": "droplet_k", "b": "dt_k", "c": "droplet_status"}), "t")
    paths = study.write_table(ds, tmp_path / "speed_error.nc")
    assert sorted(p.name for p in paths) == ["speed_error.csv", "speed_error_dt_case.csv"]
    main = pd.read_csv(tmp_path / "speed_error.csv")
    assert list(main.columns) == ["droplet", "droplet_k", "droplet_status"] and len(main) == 2
    meta = json.loads((tmp_path / "speed_error.csv.json").read_text())
    assert meta["columns"]["droplet_k"]["units"] == "1"


def test_csv_leaves_out_the_netcdfs_padding(tmp_path):
    # a (case, seed) grid pads a case of fewer seeds with NaN: those rows are no runs, and a
    # CSV reader had counted them (flow_stats_seed.csv with hard_seeds < seeds); a case's own
    # value, repeated on every row, does not make a padded row a row, and a real row with one
    # NaN stays
    ds = xr.Dataset({"mean": (("case", "seed"), [[1.0, np.nan, 3.0], [4.0, np.nan, np.nan]]),
                     "status": (("case", "seed"), [["ok", "diverged", "ok"], ["ok", "", ""]]),
                     "k": ("case", [15.0, 19.0])},
                    coords={"case": [1, 2], "seed": [0, 1, 2]})
    study.write_csvs(ds, tmp_path / "t.nc")
    df = pd.read_csv(tmp_path / "t.csv")
    assert list(zip(df.case, df.seed, strict=True)) == [(1, 0), (1, 1), (1, 2), (2, 0)]
    assert df.status.tolist() == ["ok", "diverged", "ok", "ok"] and df.k.tolist() == [15, 15, 15, 19]


def test_vtu_series_opens_with_meshio(tmp_path):
    meshio = pytest.importorskip("meshio")
    from mps.vtk import VTKSeries

    class Sim:
        n = 7
        pos = np.random.default_rng(0).random((9, 2))
        vel = np.ones((9, 2))
        press = np.arange(9.0)

    dropped = VTKSeries(tmp_path)       # a run that does not end leaves nothing
    dropped.frame(Sim, 0.0)
    dropped.discard()
    assert list(tmp_path.iterdir()) == []
    made = VTKSeries(tmp_path / "new" / "vtk")     # directories it made go too, if left empty
    made.frame(Sim, 0.0)
    made.discard()
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "new").mkdir()
    kept = VTKSeries(tmp_path / "new" / "vtk")
    (tmp_path / "new" / "mine.txt").write_text("x")   # another's file: its directory stays
    kept.discard()
    assert [p.name for p in (tmp_path / "new").iterdir()] == ["mine.txt"]
    shutil.rmtree(tmp_path / "new")
    series = VTKSeries(tmp_path)
    for t in (0.0, 0.01, 0.02):
        series.frame(Sim, t)
    assert not list(tmp_path.glob("*.vtu"))     # staged until the run ends
    series.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "frame_00000.vtu", "frame_00001.vtu", "frame_00002.vtu", "series.pvd"]
    files = [e.attrib["file"] for e in __import__("xml.etree.ElementTree").etree.ElementTree.parse(
        tmp_path / "series.pvd").getroot().iter("DataSet")]
    assert files == ["frame_00000.vtu", "frame_00001.vtu", "frame_00002.vtu"]
    for f in files:
        m = meshio.read(tmp_path / f)
        assert len(m.points) == 7 and np.allclose(m.point_data["pressure_pa"], np.arange(7.0))
        head = (tmp_path / f).read_bytes()[:2000]
        assert b'format="binary"' in head or b"appended" in head


def test_reference_k_comes_from_the_archive(tmp_path):
    from mps.cli import reference_k
    from mps.params import ParameterError
    if (TABLES / "optimal_k.nc").exists():
        with xr.open_dataset(TABLES / "optimal_k.nc") as ds:
            assert reference_k() == float(ds.k_opt.sel(l0_mm=0.2))
    table = tmp_path / "optimal_k.nc"
    xr.Dataset({"k_opt": ("l0_mm", [14.5, 60.0])}, coords={"l0_mm": [0.2, 2.127]}).to_netcdf(table)
    assert reference_k(table) == 14.5 and reference_k(table, l0_mm=2.127) == 60.0
    with pytest.raises(ParameterError, match="pass --k"):
        reference_k(table, l0_mm=0.5)
    with pytest.raises(ParameterError, match="missing"):
        reference_k(tmp_path / "absent.nc")


def test_a_numerics_value_that_is_not_a_number_is_named():
    # a config value YAML read as a string (snakemake --config 'numerics={a: 0.7}' gives '0.7')
    import pytest

    from mps import params as P
    from mps.api import make_params
    for key, value in (("collision_distance", "0.7"), ("relaxation", True), ("cg_tol", None)):
        with pytest.raises(P.ParameterError, match=f"{key} = .* must be a number"):
            P.validate(make_params(0.5, 19.0, **{key: value}))
    P.validate(make_params(0.5, 19.0, collision_distance=0.7))  # a number passes


def test_every_flow_run_takes_the_configs_numerics():
    # Table 3's flows and the reference family judged against them (flow_reference,
    # ejections, frames, size-aware k) get one set of numerics: dt_s, numerics, flow.numerics
    from mps import study
    config = {"dt_s": 2.5e-5, "numerics": {"collision_distance": 0.7, "restitution": 0.3},
              "flow": {"numerics": {"restitution": 0.1},
                       "cases": [{"case": 1, "l0_mm": 1.0, "k": 15, "inflow_mm2_s": 83.3}]}}
    num = study.flow_numerics(config)
    assert num == {"dt_s": 2.5e-5, "collision_distance": 0.7, "restitution": 0.1}
    case = study.flow_case(config, 1.0, 83.3, 0)
    assert case.dt_s == num["dt_s"] and case.numerics == {k: v for k, v in num.items() if k != "dt_s"}
    # and the run really uses them
    from mps import flow_reference as FR
    ds = FR.run_case("column", 4.254, 250.0, 333.0, 0, 0.01, 100.0, 50.0, **num)
    assert float(ds.attrs["param_collision_distance"]) == 0.7
    assert float(ds.attrs["param_restitution"]) == 0.1
    assert float(ds.attrs["param_dt_s"]) == 2.5e-5
    # the defaults: the config's dt_s, nothing else
    assert study.flow_numerics({"dt_s": 5e-5}) == {"dt_s": 5e-5}


def test_drift_figure_names_the_runs_angle(tmp_path):
    # the drift table carries the runs' slope angle, and fig_drift's title says it
    # (a study at another angle must not read "alpha = 50 deg")
    from mps import api, figures
    from mps.study.tables import drift_table
    runs = [api.run_droplet(l0, k, 35.0, t_end_s=0.05, sample_dt_s=0.01, terminal_window_s=0.02)
            for l0, k in ((3.008, 123.35), (4.254, 246.7))]
    table = drift_table(runs)
    assert table.attrs["angle_deg"] == 35.0
    path = tmp_path / "drift.nc"
    table.to_netcdf(path)
    assert figures.drift_title(table) == "Droplet velocity at the optimal k of each l0 (alpha = 35 deg)"
    figures.fig_drift({"drift": str(path)}, str(tmp_path / "fig_drift"))
    assert (tmp_path / "fig_drift.png").exists()


def test_fig8_draws_every_l0_with_several_inflows():
    # the paper's l0 = 1.0 and 4.254 mm first, then any other l0 a config gives several inflows
    from mps import figures
    l0 = [0.5, 1.0, 1.0, 2.0, 2.0, 3.0, 4.254, 4.254, 0.5]
    q = [83.3, 83.3, 167, 83.3, 250, 83.3, 83.3, 167, 167]
    fl = xr.Dataset({"l0_mm": ("case", l0), "inflow_mm2_s": ("case", q)})
    assert figures.fig8_l0s(fl) == [1.0, 4.254, 0.5, 2.0]
    assert figures.fig8_l0s(fl.isel(case=[0, 3, 4])) == [2.0]


def test_flow_threads_go_to_the_large_runs_only():
    from mps import study
    cfg = {"large_flow_threads": 2}
    assert study.flow_threads(cfg, 0.2, 333.0, 2.0) == 2      # ~10,800 particles
    assert study.flow_threads(cfg, 0.2, 83.3, 2.0) == 1       # ~2,700: the serial step
    assert study.flow_threads(cfg, 1.0, 1000.0, 2.0) == 1
    assert study.flow_threads(cfg, 0.2, 333.0, 0.1) == 1      # a short run never grows
    assert study.flow_threads({}, 0.2, 333.0, 2.0) == 1       # the schema's default


def test_fig8_without_an_l0_of_two_inflows(tmp_path):
    from mps import figures
    fs = xr.Dataset({"l0_mm": ("case", [0.5, 1.0]), "inflow_mm2_s": ("case", [83.3, 333.0]),
                     "vx_mean": ("case", [0.5, 0.45]), "vx_std": ("case", [0.1, 0.1]),
                     "n_m": ("case", [10, 12]), "hard_case": ("case", [0, 0])})
    assert figures.fig8_l0s(fs) == []
    nc = tmp_path / "flow_stats.nc"
    fs.to_netcdf(nc)
    figures.make("fig8", {"flow_stats": str(nc)}, tmp_path / "fig8")
    assert (tmp_path / "fig8.png").stat().st_size > 0
