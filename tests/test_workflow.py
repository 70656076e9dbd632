"""The Snakemake study: lint, dry runs (job counts per rule) for both configs, and
the quick config end to end into a temporary directory."""

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from mps import api, figures, study
from mps.study import fits

yaml = pytest.importorskip("yaml")

ROOT = Path(__file__).resolve().parents[1]
FULL = ROOT / "config" / "config.yaml"
QUICK = ROOT / "config" / "quick.yaml"
PROFILE = ROOT / "workflow" / "profiles" / "default"
HAS_FLOW = hasattr(api, "run_flow")
NO_FLOW = "mps.api has no run_flow yet (the flow scene is another issue)"


def load_config(path):
    """A config as the Snakefile sees it: config/config.yaml with `path` merged over it."""
    from snakemake.utils import update_config
    config = yaml.safe_load(FULL.read_text())
    update_config(config, yaml.safe_load(Path(path).read_text()))
    return config


def _snakemake_exe():
    exe = Path(sys.executable).parent / "snakemake"
    return str(exe) if exe.exists() else shutil.which("snakemake")


SNAKEMAKE = _snakemake_exe()
pytestmark = pytest.mark.skipif(SNAKEMAKE is None,
                                reason="snakemake is not installed (pip install .[workflow])")


def snakemake(workdir, *args, timeout=600):
    cmd = [SNAKEMAKE, "-s", str(ROOT / "Snakefile"), "--directory", str(workdir), *args]
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    return out.returncode, out.stdout + out.stderr


def job_counts(text):
    """{rule: count} from the 'Job stats' table of a Snakemake run or dry run."""
    m = re.search(r"Job stats:\n.*?\n-+\s+-+\n(.*?)\ntotal\s+(\d+)", text, re.S)
    assert m, text[-3000:]
    counts = {}
    for line in m.group(1).splitlines():
        name, n = line.split()
        counts[name] = int(n)
    counts["total"] = int(m.group(2))
    return counts


def rule_inputs(text):
    """{rule: [input paths]} from a dry run's job listing."""
    out = {}
    current = None
    for line in text.splitlines():
        m = re.match(r"\s*(?:local)?rule (\w+):\s*$", line)
        if m:
            current = m.group(1)
            out.setdefault(current, [])
            continue
        m = re.match(r"\s*input: (.*)$", line)
        if m and current is not None:
            out[current].extend(p.strip() for p in m.group(1).split(","))
    return out


def expected_counts(config):
    """Job counts per rule, derived from a config file independently of common.smk."""
    flow = config.get("flow", {})
    n_flow = (len(flow.get("cases", [])) * flow.get("seeds", 10)
              + len(flow.get("hard_cases", [])) * flow.get("hard_seeds", 10))
    shapes = len(config.get("shapes", {}).get("l0_mm", []))
    c = {"warmup": 1,
         "angle_k_run": len(config["angle_k"]["angles_deg"]) * len(config["angle_k"]["k"]),
         "optimal_k_search": len(config["optimal_k"]["l0_mm"]),
         "reference": 1, "shape": shapes, "flow_run": n_flow,
         "table_angle_k": 1, "table_optimal_k": 1, "table_mode_fits": 1, "table_reference": 1,
         "table_shapes": 1, "table_flow": 1,
         # one figure rule: fig3, fig4, fig5, fig7, fig8, fig_angle_k, fig_search and fig_drift
         "figure": 8,
         # the drift figure: one droplet per l0 at its optimal k (shared with speed_error)
         "speed_error_run": len(config["optimal_k"]["l0_mm"]), "table_drift": 1,
         "all": 1}
    c["total"] = sum(c.values())
    return c


def test_lint_clean(tmp_path):
    rc, out = snakemake(tmp_path, "--lint", "--configfile", str(QUICK))
    assert rc == 0, out
    assert "Lints for" not in out, out


@pytest.mark.parametrize("config_file,total", [(FULL, 182), (QUICK, 52)])
def test_dry_run_job_counts(tmp_path, config_file, total):
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(config_file), "--config", "results_dir=results")
    assert rc == 0, out[-3000:]
    counts = job_counts(out)
    config = load_config(config_file)
    assert counts == expected_counts(config)
    assert counts["total"] == total
    # fits and figures read the tables only
    inputs = rule_inputs(out)
    for rule in ("table_mode_fits", "figure"):
        assert inputs.get(rule), (rule, sorted(inputs))
        assert all(p.startswith("results/tables/") for p in inputs[rule]), (rule, inputs[rule])
    # every simulation waits for the one compile
    for rule in ("angle_k_run", "optimal_k_search", "reference", "shape", "flow_run"):
        assert any(p.endswith("runs/warmup.txt") for p in inputs[rule]), (rule, inputs[rule][:3])


def test_dry_run_of_the_ejection_trace(tmp_path):
    # flow_ejections: one traced run per case x inflow x seed of flow_reference.ejections,
    # each waiting for the compile, then one table
    rc, out = snakemake(tmp_path, "-n", "flow_ejections", "--configfile", str(FULL),
                        "--config", "results_dir=results")
    assert rc == 0, out[-3000:]
    ej = load_config(FULL)["flow_reference"]["ejections"]
    counts = job_counts(out)
    n = len(ej["cases"]) * len(ej["inflow_mm2_s"]) * ej["seeds"]
    assert counts == {"warmup": 1, "flow_ejection_trace": n, "table_flow_ejections": 1,
                      "flow_ejections": 1, "total": n + 3}
    inputs = rule_inputs(out)
    assert all(p.startswith("results/runs/flow_ejections/") for p in inputs["table_flow_ejections"])


def _job_threads(text, rule):
    """[(wildcards, threads)] of a rule's jobs in a dry run's listing (threads 1 unless shown)."""
    jobs = []
    for block in re.split(r"\n(?=\[[^\]]+\]\s*\n\s*(?:local)?rule )", text):
        if re.search(rf"^\s*(?:local)?rule {rule}:", block, re.M):
            w = re.search(r"^\s*wildcards: (.*)$", block, re.M).group(1)
            t = re.search(r"^\s*threads: (\d+)$", block, re.M)
            jobs.append((dict(kv.split("=") for kv in w.split(", ")), int(t.group(1)) if t else 1))
    return jobs


@pytest.mark.parametrize("threads", [1, 2])
def test_large_flow_jobs_get_the_configs_threads(tmp_path, threads):
    # large_flow_threads goes to the flow runs that will hold 3000 particles or more (the
    # reference from 167 mm^2/s, the regime's high inflows), never to a small one
    rc, out = snakemake(tmp_path, "-n", "reference_flow", "flow_regime", "--cores", "2",
                        "--configfile", str(FULL), "--config", "results_dir=results",
                        f"large_flow_threads={threads}")
    assert rc == 0, out[-3000:]
    jobs = _job_threads(out, "flow_study_run")
    assert len(jobs) == job_counts(out)["flow_study_run"] > 0
    from mps import params as P
    for w, t in jobs:
        alive = float(w["q"]) / float(w["l0"]) ** 2 * P.FLOW_ALIVE_S
        assert t == (threads if alive >= P.PAR_MIN_PARTICLES else 1), (w, t)
    big = [w for w, t in jobs if float(w["l0"]) == 0.2 and float(w["q"]) >= 167]
    small = [w for w, t in jobs if float(w["l0"]) >= 1.0 or float(w["q"]) < 100]
    assert big and small and all(t == threads for w, t in jobs if w in big)
    assert all(t == 1 for w, t in jobs if w in small)


CONFIG3D = ROOT / "config" / "config3d.yaml"


def test_dry_run_of_the_3d_study(tmp_path):
    """config/config3d.yaml: the droplet rules only, every run in 3D, the 2D archive's tables
    (compare_2d_dir) read by dims_compare and nothing of the 2D study re-run."""
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(CONFIG3D), "--config", "results_dir=r3",
                        f"compare_2d_dir={ROOT / 'results'}")
    assert rc == 0, out[-3000:]
    config = load_config(CONFIG3D)
    assert config["dim"] == 3
    counts = job_counts(out)
    n_l0 = len(config["optimal_k"]["l0_mm"])
    assert counts == {"warmup": 1, "angle_k_run": 6, "optimal_k_search": n_l0, "reference": 1,
                      "speed_error_run": n_l0, "table_angle_k": 1, "table_optimal_k": 1,
                      "table_mode_fits": 1, "table_reference": 1, "table_drift": 1,
                      "table_dims_compare": 1, "figure": 6, "all": 1, "total": 21 + 2 * n_l0}
    inputs = rule_inputs(out)
    assert str(ROOT / "results" / "tables" / "optimal_k.nc") in inputs["table_dims_compare"]


def test_3d_config_with_a_flow_is_refused(tmp_path):
    bad = load_config(CONFIG3D)
    bad["flow"]["cases"] = [{"case": 1, "l0_mm": 1.0, "k": 15, "inflow_mm2_s": 83.3}]
    path = tmp_path / "bad3d.yaml"
    path.write_text(yaml.safe_dump(bad))
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))
    assert rc != 0 and "the flow scene is 2D only" in out


def test_full_config_is_the_paper_study():
    c = yaml.safe_load(FULL.read_text())
    assert c["t_end_s"] == 2.0 and c["flow"]["seeds"] == 10
    assert c["optimal_k"]["l0_mm"] == list(study.TABLE2_L0_MM)
    cases = {(x["l0_mm"], x["k"], x["inflow_mm2_s"]) for x in c["flow"]["cases"]}
    assert cases == {(0.5, 19, 83.3), (1.0, 15, 83.3), (1.0, 15, 167), (1.0, 15, 250), (1.0, 15, 333),
                     (4.254, 250, 83.3), (4.254, 250, 167), (4.254, 250, 250), (4.254, 250, 333)}
    assert {x["inflow_mm2_s"] for x in c["flow"]["hard_cases"]} == {167, 250, 333}


def test_bad_config_is_refused(tmp_path):
    bad = load_config(QUICK)
    bad["optimal_k"]["bracket_points"] = 1
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))
    assert rc != 0 and "bracket_points" in out


def test_every_schema_problem_is_named_in_one_line(tmp_path):
    """Three mistakes at once: each named where it is, and the schema itself not printed."""
    bad = load_config(QUICK)
    bad["optimal_k"]["bracket_pointz"] = 3
    bad["flow"]["t_end_s"] = -1
    bad["flow"]["cases"][0].pop("inflow_mm2_s")
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))
    assert rc != 0
    for line in ("flow.cases.0: 'inflow_mm2_s' is a required property",
                 "flow.t_end_s: -1 is less than or equal to the minimum of 0",
                 "optimal_k: Additional properties are not allowed ('bracket_pointz' was unexpected)"):
        assert line in out, out[-3000:]
    assert "'properties'" not in out and "$ref" not in out, out[-3000:]
    assert study.defaults.schema_problems(load_config(QUICK)) == []


def test_a_quoted_number_is_told_where_it_came_from():
    # `snakemake --config 'flow={angle_deg: 30}'` gives flow.angle_deg the string '30'
    config = load_config(QUICK)
    config["flow"]["angle_deg"] = "30"
    problems = study.defaults.schema_problems(config)
    assert problems[0] == "flow.angle_deg: '30' is not of type 'number'"
    assert "reads values nested in a section as strings" in problems[1]
    config["flow"]["angle_deg"] = "thirty"     # not a number in quotes: no such hint
    assert not any("--configfile" in p for p in study.defaults.schema_problems(config))


def test_a_nan_k_and_a_seed_count_past_its_bound_are_refused_at_the_start(tmp_path):
    bad = load_config(QUICK)
    bad["angle_k"]["k"] = [float("nan"), 10.0]
    bad["flow"]["seeds"] = 100000          # a dry run had grown to 8.7 GB before it was stopped
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))
    assert rc != 0
    assert "angle_k.k.0: nan is not a finite number" in out, out[-3000:]
    assert "flow.seeds: 100000 is greater than the maximum of 1000" in out, out[-3000:]
    assert "MissingInputException" not in out and "Traceback" not in out


def test_fig7_inflow_without_a_case_is_refused(tmp_path):
    # Fig. 7 is drawn at one inflow: flow cases all at other inflows would leave it empty at
    # the end of the study, so the config is refused before any job, naming the inflows
    bad = load_config(QUICK)
    for c in bad["flow"]["cases"] + bad["flow"]["hard_cases"]:
        c["inflow_mm2_s"] = 120 if c["inflow_mm2_s"] < 100 else c["inflow_mm2_s"]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))
    assert rc != 0 and "flow.fig7_inflow_mm2_s = 83.3 is not the inflow of any flow case (120, 167)" in out


@pytest.mark.parametrize("numerics,flow_numerics,word", [
    ({"collision_distance": -0.5}, {}, "numerics: collision_distance = -0.5 is outside"),
    ({"no_such_key": 1}, {}, "unknown parameter 'no_such_key'"),
    ({}, {"restitution": 2}, "flow.numerics: restitution = 2 is outside"),
])
def test_bad_numerics_stop_the_study_before_its_first_job(tmp_path, numerics, flow_numerics, word):
    # a typo or an out-of-range value in numerics is named at the start, not in every job
    bad = load_config(QUICK)
    bad["numerics"] = numerics
    bad["flow"]["numerics"] = flow_numerics
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))
    assert rc != 0 and word in out, out[-2000:]


def test_numerics_problems_accepts_what_the_runs_accept():
    assert study.numerics_problems({"dt_s": 5e-5, "numerics": {"collision_distance": 0.7, "theta_deg": 70.0},
                                    "flow": {"numerics": {"restitution": 0.3}}}) == []
    assert study.numerics_problems({"dt_s": 5e-5}) == []
    assert study.numerics_problems({"dt_s": 5e-5, "numerics": {"cg_tol": "1e-6"}})  # a string


def test_parameter_strings():
    assert study.param_l0(0.2) == "l0_mm=0.200"
    assert study.param_l0(0.1 + 0.2 - 0.1) == "l0_mm=0.200"
    assert study.param_k(14) == "k=14.000"
    assert study.param_angle(50.0) == "angle_deg=50"
    assert study.param_angle(52.5) == "angle_deg=52.5"
    assert study.param_inflow(83.3) == "inflow_mm2_s=83.3"
    assert study.param_inflow(167.0) == "inflow_mm2_s=167"
    assert study.round_k(14.3271849) == 14.327


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """The quick config end to end (about 1.5 min on 2 cores with a warm Numba cache)."""
    work = tmp_path_factory.mktemp("quick")
    config = load_config(QUICK)
    config["results_dir"] = "results"
    if not HAS_FLOW:
        config["flow"]["cases"] = []
        config["flow"]["hard_cases"] = []
    path = work / "quick.yaml"
    path.write_text(yaml.safe_dump(config))
    t0 = time.perf_counter()
    rc, out = snakemake(work, "--workflow-profile", str(PROFILE), "--configfile", str(path), timeout=900)
    wall = time.perf_counter() - t0
    (work / "snakemake.out").write_text(out)
    assert rc == 0, out[-5000:]
    print(f"quick config end to end: {wall:.0f} s")
    return work / "results", config, out, wall


def _units_everywhere(ds):
    for name, var in ds.variables.items():
        if var.dtype.kind in "fiu" and name not in ("run", "particle", "case", "seed", "split"):
            assert "units" in var.attrs, name
        assert "long_name" in var.attrs or name in ds.dims, name
    for key in ("Conventions", "mps_version", "git_commit", "created_utc", "config"):
        assert key in ds.attrs, key


def test_quick_end_to_end_tables(quick_run):
    res, config, out, wall = quick_run
    tables = res / "tables"
    opt = xr.open_dataset(tables / "optimal_k.nc")
    n_l0 = len(config["optimal_k"]["l0_mm"])
    assert opt.sizes["l0_mm"] == n_l0
    assert np.allclose(opt.l0_mm, sorted(config["optimal_k"]["l0_mm"]))
    for name in ("k_opt", "n_particles", "volume_mm2", "velocity_at_k_opt", "residual", "mode",
                 "contact_fraction", "spread_k", "search_status", "mode_by_contact"):
        assert name in opt, name
    assert opt.k_opt.attrs["units"] == "1" and opt.velocity_at_k_opt.attrs["units"] == "m s-1"
    assert opt.volume_mm2.attrs["units"] == "mm2" and opt.l0_mm.attrs["units"] == "mm"
    assert json.loads(opt.attrs["config"])["results_dir"] == "results"
    _units_everywhere(opt)
    ok = opt.search_status.values == "ok"
    assert ok.sum() >= 3
    assert np.all(np.abs(opt.residual_rel.values[ok]) <= config["optimal_k"]["rel_tol"] + 1e-12)
    # Mode C: the single particle and the other coarse droplets follow eq. 18 (k ~ 13.63 l0^2)
    coef = fits.theory_coefficient(config["target_velocity_m_s"])
    k44 = float(opt.k_opt.sel(l0_mm=4.254))
    assert k44 == pytest.approx(coef * 4.254 ** 2, rel=0.02)
    assert list(opt["mode"].values).count("F") == config["optimal_k"]["mode_f_count"]

    ak = xr.open_dataset(tables / "angle_k.nc")
    assert dict(ak.sizes) == {"angle_deg": len(config["angle_k"]["angles_deg"]),
                              "k": len(config["angle_k"]["k"])}
    assert ak.advancing_angle.attrs["units"] == "degree"
    _units_everywhere(ak)
    u = ak.terminal_velocity.values
    assert np.all(u[:, 0] > u[:, -1])          # falls with k at every angle
    assert np.all(u[-1, :] > u[0, :])          # grows with the angle

    sh = xr.open_dataset(tables / "shapes.nc")
    assert sh.sizes["l0_mm"] == len(config["shapes"]["l0_mm"])
    assert sh.sizes["particle"] == int(opt.n_particles.sel(l0_mm=min(config["shapes"]["l0_mm"])))
    assert sh.x.attrs["units"] == "mm"

    ref = xr.open_dataset(tables / "reference.nc")
    assert float(ref.k) == pytest.approx(float(opt.k_opt.sel(l0_mm=config["reference"]["l0_mm"])))
    assert ref.attrs["k_source"] == "k_opt"          # a search that found none would say so

    runs = xr.open_dataset(tables / "optimal_k_runs.nc")
    assert runs.sizes["run"] == int(opt.n_runs.sum())
    for name in ("angle_k", "optimal_k", "optimal_k_runs", "mode_fits", "reference", "shapes"):
        meta = json.loads((tables / f"{name}.csv.json").read_text())
        assert meta["source"] == f"{name}.nc" and meta["git_commit"]
        assert all("long_name" in c for c in meta["columns"].values()), name


def test_quick_fits_come_from_the_table(quick_run):
    res, config, _out, _wall = quick_run
    opt = xr.open_dataset(res / "tables" / "optimal_k.nc")
    mf = xr.open_dataset(res / "tables" / "mode_fits.nc")
    _units_everywhere(mf)
    again, split = fits.mode_fits(opt.l0_mm.values, opt.k_opt.values, config["optimal_k"]["mode_f_count"])
    for m in ("F", "C"):
        assert float(mf.slope.sel(mode=m)) == pytest.approx(again[m]["slope"], nan_ok=True)
        assert float(mf.r_squared.sel(mode=m)) == pytest.approx(again[m]["r_squared"], nan_ok=True)
    assert int(mf.split_n_small) == split["n_small"]
    assert float(mf.theory_coefficient) == pytest.approx(api.constants(1.0)["mode_c_coefficient"])
    assert float(mf.slope.sel(mode="C")) == pytest.approx(2.0, abs=0.05)


def test_quick_figures_from_tables_alone(quick_run, tmp_path):
    res, _config, _out, _wall = quick_run
    names = ["fig3", "fig4", "fig5", "fig_angle_k", "fig_search"] + (["fig7", "fig8"] if HAS_FLOW else [])
    for n in names:
        for ext in ("png", "pdf"):
            assert (res / "figures" / f"{n}.{ext}").stat().st_size > 1000, (n, ext)
    # the same figures again from a copy of the tables and nothing else
    tables = tmp_path / "tables"
    shutil.copytree(res / "tables", tables)
    for n in names:
        need = {t: str(tables / f"{t}.nc") for t in figures.FIGURES[n].tables}
        figures.make(n, need, tmp_path / "figs" / n)
        assert (tmp_path / "figs" / f"{n}.png").exists() and (tmp_path / "figs" / f"{n}.pdf").exists()
    # each file says what drew it and from which table (as its footer does)
    from PIL import Image

    from mps._version import __version__
    from mps.provenance import git_commit
    with xr.open_dataset(tables / f"{figures.FIGURES['fig3'].tables[0]}.nc") as ds:
        table_commit = ds.attrs["git_commit"]
    text = Image.open(res / "figures" / "fig3.png").text
    assert text["Software"] == f"mps {__version__} (commit {git_commit()})"
    assert text["Source"].startswith("table made by mps ") and f"(commit {table_commit})" in text["Source"]
    assert text["Creation Time"].endswith("+00:00")
    assert b"/Creator (mps " in (res / "figures" / "fig3.pdf").read_bytes()


@pytest.mark.skipif(not HAS_FLOW, reason=NO_FLOW)
def test_quick_tables_are_bit_identical_to_the_stored_ones(quick_run):
    """Every variable of every quick table (data, dtype, dims; wall times aside) has the
    sha256 stored in tests/data/quick_tables.json, made from the quick study (python -m
    mps.tools.compare_tables --digest DIR/tables); last made when the fits became
    independent of the machine (mps/linefit.py), the solver's variables unchanged since
    the issue-10 refactor. A change of the numbers must be deliberate: regenerate the
    file and say why in the commit."""
    from mps.tools.compare_tables import digests
    res, _config, _out, _wall = quick_run
    stored = json.loads((ROOT / "tests" / "data" / "quick_tables.json").read_text())
    got = digests(res / "tables")
    assert set(got) <= set(stored) and len(got) >= 8, sorted(got)
    for table, vars_ in got.items():
        changed = sorted(n for n in set(vars_) | set(stored[table]) if vars_.get(n) != stored[table].get(n))
        assert changed == [], (table, changed)


@pytest.mark.skipif(not HAS_FLOW, reason=NO_FLOW)
def test_quick_flow_table(quick_run):
    res, config, _out, _wall = quick_run
    fl = xr.open_dataset(res / "tables" / "flow_stats.nc")
    n_cases = len(config["flow"]["cases"]) + len(config["flow"]["hard_cases"])
    assert fl.sizes["case"] == n_cases
    assert fl.sizes["seed"] == max(config["flow"]["seeds"], config["flow"]["hard_seeds"])
    for name in ("vx_mean", "vx_std", "n_m", "seed_mean", "seed_std", "seed_count"):
        assert name in fl, name
    assert fl.vx_mean.attrs["units"] == "m s-1" and fl.inflow_mm2_s.attrs["units"] == "mm2 s-1"
    _units_everywhere(fl)
    # N_m is the sum of the seeds' crossings (where every seed finished)
    all_ok = fl.n_seeds_ok.values == fl.seed_ok.notnull().sum("seed").values
    seed_sum = np.nansum(fl.seed_count.values, axis=1).astype(int)
    assert np.array_equal(fl.n_m.values[all_ok], seed_sum[all_ok])
    assert (res / "tables" / "flow_stats_seed.csv").exists()


def test_quick_rerun_is_a_no_op(quick_run):
    res, _config, _out, _wall = quick_run
    rc, out = snakemake(res.parent, "-n", "--configfile", str(res.parent / "quick.yaml"))
    assert rc == 0 and "Nothing to be done" in out, out[-2000:]


def test_settings_key_is_canonical():
    a = study.FlowCase(1.0, 15.0, 83.3, numerics={"collision_distance": 0.5, "relaxation": 0.2})
    b = study.FlowCase(1.0, 15.0, 83.3, numerics={"relaxation": 0.2, "collision_distance": 0.5})
    assert study.settings_key(a) == study.settings_key(b)           # dict order is not a setting
    assert study.settings_key(a) != study.settings_key(study.FlowCase(1.0, 15.0, 83.3, t_end_s=1.0))
    assert study.settings_key(a, drop=("k",)) == study.settings_key(study.FlowCase(
        1.0, 16.0, 83.3, numerics={"collision_distance": 0.5, "relaxation": 0.2}), drop=("k",))
    assert study.settings_key(a) != study.settings_key(study.FlowCase(
        1.0, 15.0 + 1e-12, 83.3, numerics={"collision_distance": 0.5, "relaxation": 0.2}))


def test_settings_digest_is_a_short_trigger_of_the_same_settings():
    # the tables' and figures' param: one line in a job's reason, not the config twice
    cfg = load_config(QUICK)
    d = study.settings_digest(cfg)
    assert d.startswith("sha256:") and len(d) == len("sha256:") + 16
    same = yaml.safe_load(yaml.safe_dump(cfg))
    assert study.settings_digest(same) == d
    same["flow"]["seeds"] += 1
    assert study.settings_digest(same) != d


def _changed_config_jobs(res, config, change):
    """Job counts of a dry run of the finished quick study with `change` applied to its config."""
    changed = yaml.safe_load(yaml.safe_dump(config))
    change(changed)
    path = res.parent / "changed.yaml"
    path.write_text(yaml.safe_dump(changed))
    rc, out = snakemake(res.parent, "-n", "--configfile", str(path))
    assert rc == 0, out[-3000:]
    return job_counts(out), out


def test_quick_changed_settings_rerun_exactly_their_runs(quick_run):
    """The run files' names carry l0, k, angle, inflow and seed only: a changed setting they
    do not name (flow.t_end_s, numerics, one flow case's k, the angle x k snapshot) re-runs
    the runs that read it, and only those (the params trigger, common.smk)."""
    res, config, _out, _wall = quick_run
    n_flow = sum(len(study.flow_seeds(config, hard)) for *_x, hard in study.flow_case_specs(config))
    droplet_rules = ("angle_k_run", "optimal_k_search", "reference", "shape", "speed_error_run")

    if n_flow:
        counts, _ = _changed_config_jobs(res, config, lambda c: c["flow"].update(t_end_s=0.3))
        assert counts.get("flow_run") == n_flow, counts
        assert not any(counts.get(r) for r in droplet_rules), counts

        def new_k(c):
            c["flow"]["cases"][1]["k"] = float(c["flow"]["cases"][1]["k"]) + 1.0
        counts, out = _changed_config_jobs(res, config, new_k)
        assert counts.get("flow_run") == config["flow"]["seeds"], counts
        assert not any(counts.get(r) for r in droplet_rules), counts
        case = config["flow"]["cases"][1]
        run = f"l0_mm={study.l0_str(case['l0_mm'])}/inflow_mm2_s={study.inflow_str(case['inflow_mm2_s'])}"
        assert run in out

    counts, _ = _changed_config_jobs(res, config, lambda c: c["angle_k"].update(snapshot_time_s=0.4))
    assert counts.get("angle_k_run") == len(config["angle_k"]["angles_deg"]) * len(config["angle_k"]["k"])
    assert not any(counts.get(r) for r in ("optimal_k_search", "reference", "shape", "flow_run")), counts

    # what only tables and figures read (optimal_k.mode_f_count: the fits' split) re-makes
    # them, no run
    counts, _ = _changed_config_jobs(res, config, lambda c: c["optimal_k"].update(mode_f_count=2))
    assert counts.get("table_mode_fits") == 1 and counts.get("figure"), counts
    assert not any(counts.get(r) for r in droplet_rules + ("flow_run",)), counts

    counts, _ = _changed_config_jobs(res, config, lambda c: c.update(numerics={"collision_distance": 0.55}))
    assert counts.get("optimal_k_search") == len(config["optimal_k"]["l0_mm"]), counts
    assert counts.get("flow_run", 0) == n_flow, counts


def test_a_null_reference_k_that_no_table_holds_names_its_key(quick_run):
    """The quick study's optimal_k table has no l0 = 0.2 mm: the flow reference's k (null:
    the optimal k there) cannot be found, and the error says which key to give."""
    res, _config, _out, _wall = quick_run
    rc, out = snakemake(res.parent, "-n", "reference_flow", "--configfile", str(res.parent / "quick.yaml"))
    assert rc != 0
    assert "config: flow_reference.k is null, so it is the optimal k at l0 = 0.2 mm" in out, out[-3000:]
    assert "pass --k" not in out


@pytest.mark.parametrize("target,change,word", [
    ("flow_inlets", {"flow_reference.line_mm": 10.0},
     "flow_reference.inlets (film inlet) (l0 = 1 mm, 83.3 mm2/s): line_mm (--line-mm) = 10.0 mm"),
    ("flow_animation", {"flow_animation.t_end_s": 0.005},
     "flow_animation (flow_animation.t_end_s): t_end = 0.005 s is outside its valid range"),
    # frames past the run's end: only the t = 0 frame, a GIF of the empty slope
    ("flow_animation", {"flow_animation.frame_dt_s": 3.0},
     "flow_animation.frame_dt_s: frame_dt = 3.0 s is outside its valid range"),
    ("reference_flow", {"dt_s": 2.0e-4, "flow_reference.k": 14.2},
     "flow_reference (l0 = 0.2 mm, 83.3 mm2/s): dt = 0.0002 s is outside its valid range"),
    # targets whose tables would be empty (they ended rc 0 with empty tables)
    ("reference_flow", {"flow_reference.inflow_mm2_s": []}, "flow_reference.inflow_mm2_s is empty"),
    ("dt_convergence", {"dt_convergence.dt_s": [1.0e-3]}, "dt_convergence has no run"),
])
def test_flow_targets_beyond_the_paper_check_their_runs_when_asked_for(tmp_path, target, change, word):
    """Not at the start (the default target never runs these sections) but when the target's
    jobs enter the DAG: before, each of these failed inside its jobs. (The quick config: its
    droplets and Table 3 flows, all at l0 >= 0.5 mm, run at dt = 2e-4 s.)"""
    config = load_config(QUICK)
    for dotted, value in change.items():
        _set(config, dotted, value)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(config))
    rc, out = snakemake(tmp_path, "-n", target, "--configfile", str(path))
    assert rc != 0 and word in out, out[-3000:]
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))     # the default target runs
    assert rc == 0, out[-3000:]


def test_speed_error_droplets_at_the_finest_spacing(tmp_path):
    """The finest spacing's own dt is for its reference-k droplet only: an optimal-k droplet
    at that l0 runs at the study's dt (it ran at the finest's), and a given reference.k is
    used, not the search's at the reference l0."""
    config = load_config(QUICK)
    _set(config, "speed_error.finest_l0_mm", 0.8)           # also an optimal_k l0 of quick
    _set(config, "speed_error.finest_dt_s", 2.5e-5)
    _set(config, "reference.k", 15.0)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(config))
    rc, out = snakemake(tmp_path, "-n", "speed_error", "--configfile", str(path))
    assert rc == 0, out[-3000:]
    assert "speed_error/l0_mm=0.800/k_kind=opt/dt_s=5.00e-05.nc" in out
    assert "speed_error/l0_mm=0.800/k_kind=refk/dt_s=2.50e-05.nc" in out
    assert "speed_error/l0_mm=0.800/k_kind=opt/dt_s=2.50e-05.nc" not in out


def test_reference_comparisons_reuse_table3_runs_only_when_they_ran_alike(tmp_path):
    """The full config's Table 3 flows run as the reference does (2 s, 500 mm): its
    comparison reuses them. The quick config's (0.5 s, 100 mm) do not: its coarse cases are
    run again with the reference's settings, not set beside it as they are."""
    def coarse_inputs(config_file):
        rc, out = snakemake(tmp_path, "-n", "reference_flow", "--configfile", str(config_file),
                            "--config", f"results_dir={tmp_path / 'r'}")
        assert rc == 0, out[-3000:]
        return rule_inputs(out)["table_reference_flow"]
    full = coarse_inputs(FULL)
    assert any("/runs/flow/l0_mm=1.000/" in p for p in full)
    quick = coarse_inputs(QUICK)
    assert not any("/runs/flow/" in p for p in quick)
    assert any("/runs/flow_study/inlet=column/l0_mm=1.000/" in p for p in quick)


def test_a_3d_study_into_the_2d_studys_directory_is_refused(tmp_path):
    """config/config3d.yaml compares with the 2D study in compare_2d_dir (results): a
    results_dir that is that directory would write the 3D tables over the 2D ones."""
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(CONFIG3D), "--config", "results_dir=results")
    assert rc != 0 and "results_dir = results is compare_2d_dir" in out, out[-3000:]


@pytest.mark.parametrize("target", ["reference_flow", "flow_regime", "flow_inlets", "size_k",
                                    "flow_animation"])
def test_2d_only_targets_refuse_a_3d_config(tmp_path, target):
    rc, out = snakemake(tmp_path, "-n", target, "--configfile", str(CONFIG3D), "--config", "results_dir=r3")
    assert rc != 0 and f"dim = 3, but the {target} target is 2D only" in out, out[-3000:]


def test_quick_report(quick_run):
    res, _config, _out, _wall = quick_run
    report = res.parent / "report.html"
    rc, out = snakemake(res.parent, "--configfile", str(res.parent / "quick.yaml"), "--report", str(report))
    if rc != 0 and "No module named" in out:
        pytest.skip("the report plugin needs a package that is not installed: " + out[-300:])
    assert rc == 0, out[-3000:]
    assert report.stat().st_size > 10000


def test_notebook_api_gives_the_workflow_tables(quick_run):
    """run_cases (joblib) on cases built from the same config: same tables, same numbers."""
    res, config, _out, _wall = quick_run
    l0s = [2.127, 3.008, 4.254]
    cases = [study.search_case(config, l0) for l0 in l0s]
    cases += [study.angle_k_case(config, a, k) for a in config["angle_k"]["angles_deg"][:2]
              for k in config["angle_k"]["k"]]
    if HAS_FLOW:
        cases += [study.flow_case(config, 4.254, 83.3, s) for s in study.flow_seeds(config)]
    tables = study.run_cases(cases, n_jobs=2, config=config)
    opt = xr.open_dataset(res / "tables" / "optimal_k.nc")
    nb = tables["optimal_k"]
    assert set(nb.data_vars) == set(opt.data_vars)
    assert np.allclose(nb.k_opt.values, opt.k_opt.sel(l0_mm=l0s).values, rtol=1e-12)
    mf = xr.open_dataset(res / "tables" / "mode_fits.nc")
    assert set(tables["mode_fits"].data_vars) == set(mf.data_vars)
    ak = xr.open_dataset(res / "tables" / "angle_k.nc")
    nak = tables["angle_k"]
    assert set(nak.data_vars) == set(ak.data_vars)
    sel = ak.terminal_velocity.sel(angle_deg=nak.angle_deg, k=nak.k)
    assert np.allclose(nak.terminal_velocity.values, sel.values, rtol=1e-12)
    if HAS_FLOW:
        fl = xr.open_dataset(res / "tables" / "flow_stats.nc")
        assert set(tables["flow_stats"].data_vars) == set(fl.data_vars)
        case = int(tables["flow_stats"].case.values[0])
        assert float(tables["flow_stats"].vx_mean.sel(case=case)) == pytest.approx(
            float(fl.vx_mean.sel(case=case)), rel=1e-12, nan_ok=True)


def _fake_runner(u_of_k, contact_of_k=lambda k, seed: 0.2):
    def run(case, cache_dir=None, log=None):
        u = u_of_k(case.k, case.seed)
        return xr.Dataset({"terminal_velocity": u, "terminal_drift": 0.0,
                           "contact_fraction_terminal": contact_of_k(case.k, case.seed),
                           "n_detached_max": 0, "wall_time_s": 0.0, "n_particles": 28, "volume_mm2": 17.92},
                          attrs={"status": "ok"})
    return run


def test_search_regular_point_refines_to_tolerance(monkeypatch):
    monkeypatch.setattr(study.search, "run_droplet_cached", _fake_runner(lambda k, s: 6.58 / k ** 0.9))
    ds = study.run_search(study.SearchCase(0.8), log=None)
    k_true = (6.58 / 0.47) ** (1 / 0.9)
    assert ds.attrs["search_status"] == "ok" and int(ds.n_crossings) == 1
    assert float(ds.k_opt) == pytest.approx(k_true, rel=1e-3)      # a power law: log-log is exact
    assert abs(float(ds.residual_rel)) <= 0.01
    stages = list(ds.run_stage.values)
    assert stages.count("bracket") == 5 and stages.count("refine") >= 1


def test_search_expands_until_bracketed(monkeypatch):
    monkeypatch.setattr(study.search, "run_droplet_cached", _fake_runner(lambda k, s: 60.0 / k))
    ds = study.run_search(study.SearchCase(0.8), log=None)   # k_opt = 127.7, far above the guess 14
    assert ds.attrs["search_status"] == "ok"
    assert "expand" in list(ds.run_stage.values)
    assert float(ds.k_opt) == pytest.approx(60.0 / 0.47, rel=1e-3)


def test_search_flags_a_bistable_point_and_repeats_it(monkeypatch):
    """Velocity jumps back up between k = 14 and 20 (a collapsed droplet slides faster):
    several crossings, so the search must not interpolate quietly."""
    def u(k, seed):
        base = 8.0 / k
        jump = 0.25 if 15.5 + 0.5 * seed < k < 21.0 else 0.0
        return base + jump

    def contact(k, seed):
        return 0.9 if 15.5 + 0.5 * seed < k < 21.0 else 0.3

    monkeypatch.setattr(study.search, "run_droplet_cached", _fake_runner(u, contact))
    ds = study.run_search(study.SearchCase(0.8), log=None)
    assert ds.attrs["search_status"] == "irregular"
    assert int(ds.n_crossings) > 1 or "rises" in ds.attrs["notes"]
    assert float(ds.spread_k) > 0
    assert "perturbed" in list(ds.run_stage.values) and "verify" in list(ds.run_stage.values)
    assert set(ds.run_seed.values) >= {0, 1, 2, 3, 4, 5}
    assert float(ds.contact_fraction_max) > float(ds.contact_fraction_min)
    assert np.isfinite(float(ds.k_opt)) and np.isfinite(float(ds.k_opt_std))
    assert int(ds.n_seeds) == 6


def test_search_reports_not_bracketed(monkeypatch):
    monkeypatch.setattr(study.search, "run_droplet_cached", _fake_runner(lambda k, s: 0.1))
    ds = study.run_search(study.SearchCase(0.8), log=None)
    assert ds.attrs["search_status"] == "not_bracketed" and np.isnan(float(ds.k_opt))
    assert study.best_k(ds) > 0
    # a run that takes this k says so (its attribute k_source; the reference table copies it)
    note = study.k_source(ds)
    assert note.startswith("no k_opt (search status not_bracketed)") and "0.1000 m/s" in note


def test_k_source_of_a_search_that_found_its_k(monkeypatch):
    monkeypatch.setattr(study.search, "run_droplet_cached", _fake_runner(lambda k, s: 60.0 / k / 10.0))
    ds = study.run_search(study.SearchCase(1.345), log=None)
    assert np.isfinite(float(ds.k_opt)) and study.k_source(ds) == "k_opt"


def test_dt_convergence_target_leaves_out_unstable_steps(tmp_path):
    """snakemake dt_convergence: a run per (l0, dt, relaxation, start), one per start at and
    above the reference step, none past an l0's capillary limit (0.2 mm: 6.6e-5 s)."""
    cfg = load_config(QUICK)
    cfg["results_dir"] = str(tmp_path / "res")
    cfg["dt_convergence"] = {"cases": [{"l0_mm": 2.127, "k": 60.0}, {"l0_mm": 0.2, "k": 14.2}],
                             "dt_s": [1e-4, 5e-5, 2.5e-5], "starts": 2}
    path = tmp_path / "dtc.yaml"
    path.write_text(yaml.safe_dump(cfg))
    rc, out = snakemake(tmp_path, "-n", "dt_convergence", "--configfile", str(path))
    assert rc == 0, out[-2000:]
    counts = job_counts(out)
    # 2.127 mm: 1e-4 and 5e-5 one run a start (2 + 2), 2.5e-5 both ways (4); 0.2 mm: 5e-5 (2), 2.5e-5 (4)
    assert counts["dt_convergence_run"] == 14
    assert counts["table_dt_convergence"] == 1 and counts["figure"] == 1
    assert "relaxation=scaled/start=1.nc" in out and "l0_mm=0.200/k=14.200/dt_s=1.00e-04" not in out


def _set(config, dotted, value):
    *path, last = dotted.split(".")
    node = config
    for key in path:
        node = node[key]
    node[last] = value


@pytest.mark.parametrize("changes,word", [
    ({"numerics": {"l0_m": 0.002}}, "numerics: l0_m is the study's own setting"),
    ({"numerics": {"k": 500}}, "numerics: k is the study's own setting"),
    ({"flow.numerics": {"dt_s": 1e-4}}, "flow.numerics: dt_s is the study's own setting"),
    ({"optimal_k.angle_deg": 30.0}, "differs from optimal_k.angle_deg = 30"),
    ({"optimal_k.l0_mm": [2.127, 2.1271, 4.254]}, "share the run name 2.127"),
    ({"angle_k.angles_deg": [50, 50.0001]}, "angle_k.angles_deg: 50, 50.0001 share"),
    ({"optimal_k.l0_mm": [0.0004, 1.0, 2.127, 4.254]}, "0.0004 is less than the minimum of 0.001"),
    ({"t_end_s": float("inf")}, "inf is greater than the maximum"),
    ({"optimal_k.k_min": 100.0, "optimal_k.k_max": 10.0}, "k_min = 100 must be below"),
    # what each job checked before its run, now checked at the start for every l0 and case
    ({"dt_s": 1.0e-3}, "droplets at l0 = 0.8 mm (dt_s 0.001 s): dt = 0.001 s is outside its valid range"),
    ({"flow.line_mm": 20.0}, "flow case 6 (l0 = 4.254 mm, 83.3 mm2/s): line_mm (--line-mm) = 20.0 mm"),
    ({"flow.t_end_s": 1.0e-5}, "flow (flow.t_end_s): t_end = 1e-05 s is outside its valid range"),
    # values sharing a run name in the sections beyond the paper (a 4-row table from 2 runs)
    ({"dt_convergence.cases": [{"l0_mm": 4.254, "k": 250}, {"l0_mm": 4.2541, "k": 250}]},
     "dt_convergence.cases (their l0_mm and k): (4.254, 250), (4.2541, 250) share the run name"),
    ({"flow_reference.inflow_mm2_s": [83.3, 83.3004]}, "flow_reference.inflow_mm2_s: 83.3, 83.3004 share"),
    ({"size_k.held_out_diameters_mm": [4.8]}, "size_k.diameters_mm, held_out_diameters_mm and curve"),
    ({"flow_animation.cases": [{"l0_mm": 1.0, "k": 15}, {"l0_mm": 1.0, "k": 20}]},
     "flow_animation.cases (their l0_mm: one GIF an l0)"),
    ({"flow.t_end_s": 0.005}, "t_end = 0.005 s is outside its valid range: at least the flow's sample"),
    # a third sweep (2026-12-25): every droplet ran to a NaN, then every search failed
    ({"sample_dt_s": 0.3}, "sample_dt_s = 0.3 s leaves fewer than 2 samples in the droplets' terminal"),
    ({"angle_k.angles_deg": [30.0001, 30.0002]}, "(values are named to 3 significant digits)"),
])
def test_config_the_study_would_misread_is_refused(tmp_path, changes, word):
    # a sweep of user configs (2026-12-24): each of these ran, wrote wrong tables or failed
    # deep in a job; now the start refuses them, naming the key
    bad = load_config(QUICK)
    for dotted, value in changes.items():
        _set(bad, dotted, value)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    rc, out = snakemake(tmp_path, "-n", "--configfile", str(path))
    assert rc != 0 and word in out, out[-3000:]
    assert "Traceback" not in out or "ValueError: config:" in out or "ValidationError" in out


def test_name_problems_on_a_good_config():
    assert study.name_problems(load_config(QUICK)) == []
    assert study.name_problems(load_config(FULL)) == []


def test_run_problems_on_good_configs():
    for path in (QUICK, FULL, CONFIG3D):
        assert study.run_problems(load_config(path)) == [], path


@pytest.mark.skipif(not HAS_FLOW, reason=NO_FLOW)
def test_figures_of_empty_tables_say_so(quick_run, tmp_path):
    # every search failed, no run had a terminal velocity, nothing reached the line (a config
    # sweep, 2026-12-24: fig3, fig5, fig_search and fig7 raised "Data cannot be log-scaled")
    res, _config, _out, _wall = quick_run
    tables = tmp_path / "tables"
    shutil.copytree(res / "tables", tables)
    for name, variables in (("optimal_k", ("k_opt", "velocity_at_k_opt")),
                            ("optimal_k_runs", ("terminal_velocity",)),
                            ("flow_stats", ("vx_mean", "vx_std"))):
        with xr.open_dataset(tables / f"{name}.nc") as ds:
            ds = ds.load()
        for v in variables:
            ds[v] = ds[v] * np.nan
        ds.to_netcdf(tables / f"{name}.nc")
    for n in ("fig3", "fig5", "fig_search", "fig7"):
        need = {t: str(tables / f"{t}.nc") for t in figures.FIGURES[n].tables}
        figures.make(n, need, tmp_path / "figs" / n)
        assert (tmp_path / "figs" / f"{n}.png").stat().st_size > 1000


def test_results_dir_is_one_directory_however_spelled(tmp_path):
    """Snakemake keys its records on the path as spelled: a study made as /abs/q1 and changed
    as ../q1 had no records there, and a changed config re-ran nothing. Every spelling is now
    one: below the working directory relative to it, else absolute. A file is refused."""
    outside = tmp_path.parent / f"{tmp_path.name}_out"          # the workflow runs in tmp_path
    for spelled, shown in ((str(tmp_path / "x" / ".." / "q1"), " q1/tables/"),
                           (f"../{outside.name}", f" {outside.resolve()}/tables/")):
        rc, out = snakemake(tmp_path, "-n", "--configfile", QUICK, "--config", f"results_dir={spelled}")
        assert rc == 0 and shown in out, out[-2000:]
    afile = tmp_path / "afile"
    afile.write_text("")
    rc, out = snakemake(tmp_path, "-n", "--configfile", QUICK, "--config", f"results_dir={afile}")
    assert rc != 0 and f"results_dir = {afile} is a file, not a directory" in out
    assert "Traceback" not in out
