"""The study on a real SLURM: a private single-node cluster on loopback
(workflow/slurm/cluster.sh), the quick config through workflow/profiles/slurm,
and the same config run locally (snakemake -j2, workflow/profiles/default):
the tables must hold the same numbers.

    python -m pytest -q -m slurm          # 5-7 min on 2 (busy) cores

Needs root and slurm-wlm + munge (workflow/slurm/install.sh installs them when
the test runs as root with apt-get). Skipped with the reason otherwise, unless
MPS_SLURM_REQUIRED=1 (set by .ci/run), which turns the skip into a failure.

test_profile_gives_every_job_resources is not marked: it runs in the normal
suite (a dry run, no SLURM needed) and catches a rule added without resources.
"""

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CLUSTER = ROOT / "workflow" / "slurm" / "cluster.sh"
INSTALL = ROOT / "workflow" / "slurm" / "install.sh"
SLURM_PROFILE = ROOT / "workflow" / "profiles" / "slurm"
LOCAL_PROFILE = ROOT / "workflow" / "profiles" / "default"
QUICK = ROOT / "config" / "quick.yaml"
FULL = ROOT / "config" / "config.yaml"
RUN_LINK = Path("/run/slurm/conf")

# hard limits (s) of each snakemake run; both take ~1.5-4 min on 2 cores
RUN_TIMEOUT = int(os.environ.get("MPS_SLURM_RUN_TIMEOUT", "900"))
SLURM_BINARIES = ("slurmctld", "slurmd", "munged", "sbatch", "squeue", "sinfo", "scontrol")
# Table attributes that say when/where a table was written, not what it holds.
PROVENANCE_ATTRS = {"created_utc", "host", "history"}
# Data variables that are clocks: they differ between any two runs.
CLOCK = re.compile(r"wall_time|cpu_time|elapsed")
SUBMITTED = re.compile(r"Job (\S+) has been submitted with SLURM jobid (\d+) \(log: ([^)]*)\)")


def _snakemake_exe():
    exe = Path(sys.executable).parent / "snakemake"
    return str(exe) if exe.exists() else shutil.which("snakemake")


SNAKEMAKE = _snakemake_exe()


def _skip_or_fail(reason):
    if os.environ.get("MPS_SLURM_REQUIRED") == "1":
        pytest.fail(f"MPS_SLURM_REQUIRED=1 but: {reason}")
    pytest.skip(reason)


def _missing_binaries():
    return [b for b in SLURM_BINARIES if shutil.which(b) is None]


def _can_sudo():
    if shutil.which("sudo") is None:
        return False
    return subprocess.run(["sudo", "-n", "true"], capture_output=True).returncode == 0


def _require_slurm():
    """SLURM installed (or installable here), root, and the executor plugin."""
    if SNAKEMAKE is None:
        _skip_or_fail("snakemake is not installed (pip install -e '.[workflow]')")
    try:
        import snakemake_executor_plugin_slurm  # noqa: F401
    except ImportError:
        _skip_or_fail("snakemake-executor-plugin-slurm is not installed (pip install -e '.[workflow]')")
    missing = _missing_binaries()
    if missing:
        root = os.geteuid() == 0
        if not (root or _can_sudo()):
            _skip_or_fail(f"SLURM is not installed ({', '.join(missing)} not on PATH) and cannot be "
                          "installed here: not root and no passwordless sudo "
                          "(run workflow/slurm/install.sh as root)")
        if shutil.which("apt-get") is None:
            _skip_or_fail(f"SLURM is not installed ({', '.join(missing)} not on PATH) and cannot be "
                          "installed here: no apt-get (install slurm-wlm and munge by hand)")
        out = subprocess.run([str(INSTALL)], capture_output=True, text=True, timeout=900)
        if out.returncode != 0 or _missing_binaries():
            _skip_or_fail("workflow/slurm/install.sh failed: " + (out.stdout + out.stderr)[-1500:])
    if os.geteuid() != 0:
        _skip_or_fail("the local SLURM cluster (workflow/slurm/cluster.sh) needs root: slurmd "
                      "starts jobs as their users")


def _free_ports(n):
    """n distinct TCP ports free on 127.0.0.1 right now."""
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _tail(path, n=40):
    try:
        return "\n".join(Path(path).read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return f"({path} not readable)"


def _alive(pid):
    """pid (a string) is a live process, not a zombie waiting to be reaped."""
    try:
        return pid.isdigit() and Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.fixture(scope="module")
def slurm_cluster():
    """A private cluster in its own short STATE_DIR on two free ports; always stopped."""
    _require_slurm()
    state = Path(tempfile.mkdtemp(prefix="mps-slurm-test.", dir="/tmp"))   # munge socket path < 108 bytes
    ctld, slurmd = _free_ports(2)
    env = dict(os.environ, MPS_SLURM_CTLD_PORT=str(ctld), MPS_SLURM_SLURMD_PORT=str(slurmd))
    env.pop("SLURM_CONF", None)
    cluster_env = None
    try:
        t0 = time.perf_counter()
        out = subprocess.run([str(CLUSTER), "start", str(state)], capture_output=True, text=True,
                             env=env, timeout=180)
        assert out.returncode == 0, f"cluster.sh start failed:\n{out.stderr[-4000:]}"
        m = re.search(r"^export SLURM_CONF=(\S+)$", out.stdout, re.M)
        assert m and m.group(1) == str(state / "slurm.conf"), out.stdout
        # srun inside the jobs finds the cluster only through /run/slurm/conf (the jobstep
        # plugin drops SLURM_CONF); another local cluster holding that link would get our jobs.
        if Path("/etc/slurm/slurm.conf").exists():
            pytest.fail("/etc/slurm/slurm.conf exists: srun inside the snakemake jobs would use it, "
                        "not the test cluster (see workflow/slurm/README.md)")
        if not (RUN_LINK.is_symlink() and os.path.realpath(RUN_LINK) == os.path.realpath(state)):
            pytest.fail(f"{RUN_LINK} points to {os.path.realpath(RUN_LINK)}, not to the test cluster "
                        f"{state}: another local cluster is running (workflow/slurm/cluster.sh stop "
                        f"its STATE_DIR). cluster.sh said:\n{out.stderr[-2000:]}")
        cluster_env = dict(os.environ, SLURM_CONF=m.group(1))
        info = subprocess.run(["sinfo", "-h", "-o", "%P %c %m %t"], capture_output=True, text=True,
                              env=cluster_env, timeout=30)
        up = time.perf_counter() - t0
        print(f"cluster up in {up:.1f} s on ports {ctld}/{slurmd}: {info.stdout.strip()}")
        yield {"state": state, "env": cluster_env, "ports": (ctld, slurmd)}
    finally:
        stop = subprocess.run([str(CLUSTER), "stop", str(state)], capture_output=True, text=True,
                              env=env, timeout=300)
        alive = [p for p in (f.read_text().strip() for f in (state / "run").glob("*.pid")) if _alive(p)]
        if stop.returncode == 0 and not alive and os.environ.get("MPS_SLURM_KEEP") != "1":
            shutil.rmtree(state, ignore_errors=True)
        assert stop.returncode == 0, f"cluster.sh stop failed:\n{stop.stderr[-3000:]}"
        assert not alive, f"cluster daemons still alive after stop: {alive} (state in {state})"


def _run(cmd, cwd, env, log):
    t0 = time.perf_counter()
    out = subprocess.run(["timeout", "-k", "20", str(RUN_TIMEOUT), *cmd], cwd=cwd, env=env,
                         capture_output=True, text=True)
    wall = time.perf_counter() - t0
    text = out.stdout + out.stderr
    log.write_text(text)
    return out.returncode, text, wall


def _job_total(text):
    m = re.search(r"Job stats:.*?\ntotal\s+(\d+)", text, re.S)
    return int(m.group(1)) if m else None


def _attrs(attrs):
    return {k: str(v) for k, v in attrs.items()}


def _config_attr(value):
    c = json.loads(value)
    c.pop("results_dir", None)
    return c


def compare_tables(a_dir, b_dir):
    """Every data variable, coordinate and non-provenance attribute of every table,
    exactly; clock variables (wall times) only by presence. Returns what was skipped."""
    import xarray as xr

    names = sorted(p.name for p in a_dir.glob("*.nc"))
    assert names, f"no tables in {a_dir}"
    assert names == sorted(p.name for p in b_dir.glob("*.nc"))
    skipped = {}
    for name in names:
        with xr.open_dataset(a_dir / name) as a, xr.open_dataset(b_dir / name) as b:
            a, b = a.load(), b.load()
        assert set(a.variables) == set(b.variables), name
        assert dict(a.sizes) == dict(b.sizes), name
        for var in sorted(a.variables):
            if CLOCK.search(var):
                skipped.setdefault(name, []).append(var)
                continue
            va, vb = a[var], b[var]
            assert va.dims == vb.dims, (name, var)
            assert _attrs(va.attrs) == _attrs(vb.attrs), (name, var)
            try:
                np.testing.assert_array_equal(va.values, vb.values, err_msg=f"{name}: {var}")
            except AssertionError:
                if va.dtype.kind == "f":
                    diff = np.nanmax(np.abs(va.values - vb.values))
                    raise AssertionError(f"{name}: {var} differs (max |diff| {diff:.3g})") from None
                raise
        keys = (set(a.attrs) | set(b.attrs)) - PROVENANCE_ATTRS
        for key in sorted(keys):
            if key == "config":
                assert _config_attr(a.attrs[key]) == _config_attr(b.attrs[key]), (name, key)
            else:
                assert str(a.attrs.get(key)) == str(b.attrs.get(key)), (name, key)
    return names, skipped


@pytest.mark.slurm
def test_quick_config_on_slurm_equals_local(slurm_cluster, tmp_path_factory, capsys):
    base = tmp_path_factory.mktemp("slurm_vs_local")
    submit = base / "submit"            # where snakemake is started: neither run directory
    submit.mkdir()
    slurm_work, local_work = base / "slurm", base / "local"
    env = dict(slurm_cluster["env"], NUMBA_NUM_THREADS="1")

    # Through SLURM. results_dir is relative: it resolves in --directory, which the
    # plugin hands to sbatch (-D), whatever the submitting directory.
    rc, out, t_slurm = _run(
        [SNAKEMAKE, "-s", str(ROOT / "Snakefile"), "--directory", str(slurm_work),
         "--workflow-profile", str(SLURM_PROFILE), "--configfile", str(QUICK),
         "--config", "results_dir=results",
         "--default-resources", "slurm_partition=debug", "slurm_account=none"],
        submit, env, base / "slurm.out")
    state = slurm_cluster["state"]
    assert rc == 0, (f"SLURM run failed (rc {rc}; 124/137: timeout {RUN_TIMEOUT} s):\n{out[-6000:]}\n"
                     f"--- slurmctld.log\n{_tail(state / 'log' / 'slurmctld.log')}")
    subs = SUBMITTED.findall(out)
    ctld_log = (state / "log" / "slurmctld.log").read_text(errors="replace")
    ctld_ids = re.findall(r"_slurm_rpc_submit_batch_job: JobId=(\d+)", ctld_log)
    n_jobs = _job_total(out)

    # Local, same config, 2 cores.
    local_env = {k: v for k, v in env.items() if k != "SLURM_CONF"}
    rc, lout, t_local = _run(
        [SNAKEMAKE, "-j2", "-s", str(ROOT / "Snakefile"), "--directory", str(local_work),
         "--profile", str(LOCAL_PROFILE), "--configfile", str(QUICK),
         "--config", f"results_dir={local_work / 'results'}"],
        submit, local_env, base / "local.out")
    assert rc == 0, f"local run failed (rc {rc}):\n{lout[-6000:]}"

    names, skipped = compare_tables(slurm_work / "results" / "tables", local_work / "results" / "tables")

    with capsys.disabled():
        print(f"\n[slurm] quick config: SLURM {t_slurm:.0f} s, {len(subs)} SLURM submissions for "
              f"{n_jobs} jobs; local snakemake -j2 {t_local:.0f} s; {len(names)} tables identical "
              f"(clock variables not compared: {sorted({v for vs in skipped.values() for v in vs})}); "
              f"logs in {base}")

    # the runs went where they should: outputs in the run directory, nothing in the submit one
    assert not (submit / "results").exists() and not (submit / ".snakemake").exists()
    assert (slurm_work / ".snakemake").is_dir()
    # every submission is one sbatch the controller saw; grouping keeps them few
    assert len(subs) >= 2, out[-3000:]
    assert sorted(int(j) for _, j, _ in subs) == sorted(int(j) for j in ctld_ids)
    assert n_jobs and len(subs) <= n_jobs // 2, (len(subs), n_jobs)
    groups = [log for _, _, log in subs if "/group_" in log]
    assert groups, "no group jobs were submitted"
    # warmup alone first; nothing else is submitted before it finished (the Numba cache)
    assert "/rule_warmup/" in subs[0][2], subs[0]
    first_other = out.index(subs[1][0] + " has been submitted")
    assert re.search(r"Finished jobid: \d+ \(Rule: warmup\)", out[:first_other]), out[:first_other][-2000:]
    # every sbatch had a runtime and memory
    assert "No wall time information given" not in out
    assert "No job memory information" not in out


def _dry_run_resources(config_file, *targets):
    cmd = [SNAKEMAKE, *targets, "-n", "-s", str(ROOT / "Snakefile"), "--workflow-profile", str(SLURM_PROFILE),
           "--configfile", str(config_file), "--config", "results_dir=results",
           # what a user types: this replaces the profile's default-resources entirely
           "--default-resources", "slurm_partition=p", "slurm_account=a"]
    with tempfile.TemporaryDirectory() as work:
        out = subprocess.run([*cmd, "--directory", work], capture_output=True, text=True, timeout=300,
                             env={k: v for k, v in os.environ.items() if k != "SLURM_CONF"})
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-3000:]
    jobs = re.findall(r"^\s*(localrule|rule) (\w+):\n(.*?)^\s*resources: ([^\n]*)$", text, re.S | re.M)
    assert jobs, text[-3000:]
    return text, jobs


@pytest.mark.skipif(SNAKEMAKE is None, reason="snakemake is not installed (pip install .[workflow])")
@pytest.mark.parametrize("config_file,targets", [(QUICK, ()), (FULL, ()), (QUICK, ("speed_error",))])
def test_profile_gives_every_job_resources(config_file, targets):
    """Each job submitted to SLURM gets runtime and mem_mb even when the user's
    --default-resources replaces the profile's, and the short jobs are grouped."""
    try:
        import snakemake_executor_plugin_slurm  # noqa: F401
    except ImportError:
        pytest.skip("snakemake-executor-plugin-slurm is not installed")
    text, jobs = _dry_run_resources(config_file, *targets)
    lacking = sorted({rule for kind, rule, _body, res in jobs
                      if kind == "rule" and rule not in ("all", "speed_error")
                      and not (re.search(r"\bruntime=\d+", res) and re.search(r"\bmem_mb=\d+", res))})
    assert not lacking, f"rules without runtime/mem_mb under the SLURM profile: {lacking}"
    assert "Group job" in text
