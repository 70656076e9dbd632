"""One run of a case: a droplet (with its contact angles), cached for the search;
one flow seed; the one compile before any fan-out; logs and loading."""

import contextlib
import json
import logging
import math
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from .. import api
from .. import params as P
from ..provenance import provenance_attrs, write_netcdf, write_text
from ..variables import describe
from .analysis import contact_angles, drop_snapshots, main_cluster, side_view
from .cases import DropletCase, FlowCase

logger = logging.getLogger("mps.study")

_CASE_ATTRS = ("t_end_s", "sample_dt_s", "terminal_window_s", "perturb_l0", "seed", "diameter_mm")


@contextlib.contextmanager
def log_to(path):
    """Send stdout, stderr and the mps loggers' messages to `path` while the block runs."""
    if path is None:
        yield
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", buffering=1) as fh:
        old = sys.stdout, sys.stderr
        handler = logging.StreamHandler(fh)
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
        root = logging.getLogger("mps")
        old_level = root.level
        root.addHandler(handler)
        root.setLevel(logging.INFO)
        sys.stdout = sys.stderr = fh
        try:
            yield
        except BaseException as e:
            # the job's log says why it failed (Snakemake prints the traceback on its own
            # console only, where a cluster job's is easily lost)
            import traceback
            fh.write("".join(traceback.format_exception(type(e), e, e.__traceback__)))
            raise
        finally:
            sys.stdout, sys.stderr = old
            root.removeHandler(handler)
            root.setLevel(old_level)


def say(log, msg):
    """A progress message: to `log` (a callable), or to the mps.study logger when log is
    "logging"; nothing when log is None."""
    if log is None:
        return
    if log == "logging":
        logger.info(msg)
    else:
        log(msg)


def warmup(out=None, flow=True):
    """Load or compile the solver once on tiny cases (droplet, and flow if present)."""
    lines = []
    t0 = time.perf_counter()
    ds = api.run_droplet(2.127, 1.0, t_end_s=2.0e-3, sample_dt_s=1.0e-3)
    lines.append(f"droplet: {time.perf_counter() - t0:.1f} s, status {ds.attrs['status']}")
    # a snapshot's contact angles call the cell list from Python (analysis.main_cluster):
    # compiled here too, so that two jobs on a cold cache do not compile it at once (once,
    # after such a start, its cache entry would not load: "'descr' is NULL", a Numba cache race
    # by the look of it; a clean cache mended it)
    main_cluster(np.array([0.0, 1.0e-3, 5.0e-3]), np.zeros(3), 2.0e-3)
    if flow:
        t1 = time.perf_counter()
        try:
            fl = api.run_flow(4.254, 250.0, 333.0, 0, t_end_s=0.02, line_mm=100.0)
            lines.append(f"flow: {time.perf_counter() - t1:.1f} s, status {fl.attrs['status']}")
        except Exception as exc:  # a flow scene still being written must not stop the droplets
            lines.append(f"flow: skipped ({type(exc).__name__}: {exc})")
    prov = provenance_attrs()
    lines += [f"{k}: {v}" for k, v in prov.items()]
    text = "\n".join(lines) + "\n"
    if out is not None:
        write_text(text, out)
    return text


def run_droplet_case(case: DropletCase, progress=False):
    """One droplet; the run_droplet Dataset plus contact angles and the case's label."""
    snaps = () if case.snapshot_time_s is None else (float(case.snapshot_time_s),)
    ds = api.run_droplet(case.l0_mm, case.k, case.angle_deg, t_end_s=case.t_end_s, dt_s=case.dt_s,
                         sample_dt_s=case.sample_dt_s, terminal_window_s=case.terminal_window_s,
                         progress=progress, snapshot_times_s=snaps, perturb_l0=case.perturb_l0,
                         seed=case.seed, diameter_mm=case.diameter_mm, dim=case.dim, **case.numerics)
    adv = rec = math.nan
    rows = 0
    if snaps and "snapshot_x" in ds:
        direction = 1.0 if not np.isfinite(float(ds.vx[-1])) or float(ds.vx[-1]) >= 0 else -1.0
        adv, rec, rows = contact_angles(*side_view(ds, case.l0_mm * 1e-3), case.l0_mm * 1e-3, direction)
    ds["advancing_angle"] = ((), adv, {"method": "line through the front-most particle of the lowest rows"})
    ds["receding_angle"] = ((), rec, {"method": "line through the rear-most particle of the lowest rows"})
    ds["contact_angle_rows"] = ((), rows)
    describe(ds)
    ds.attrs.update({"case_label": case.label, "case_numerics": json.dumps(case.numerics, sort_keys=True),
                     "snapshot_time_s": -1.0 if case.snapshot_time_s is None else
                     float(case.snapshot_time_s)})
    return ds


def _cached_matches(ds, case):
    if int(ds.attrs.get("param_dim", 2)) != int(case.dim):
        return False
    want = api.make_params(case.l0_mm, case.k, case.angle_deg, case.dt_s, dim=case.dim,
                           **case.numerics).as_attrs()
    for key, v in want.items():
        got = ds.attrs.get(f"param_{key}")
        if got is None or not np.isclose(float(got), float(v), rtol=1e-9, atol=0.0):
            return False
    for key in _CASE_ATTRS:
        got = ds.attrs.get(key)
        want_v = getattr(case, key)
        if key == "terminal_window_s":
            want_v = P.terminal_window(want_v, case.t_end_s)
        if got is None or not np.isclose(float(got), float(want_v), rtol=1e-9, atol=0.0):
            return False
    return True


def run_droplet_cached(case: DropletCase, cache_dir=None, log=None):
    """run_droplet_case, reusing `cache_dir/<params>.nc` when it holds the same run."""
    path = None
    if cache_dir is not None:
        path = Path(cache_dir, "_".join(case.path_parts()) + ".nc")
        if path.exists():
            try:
                with xr.open_dataset(path) as ds:
                    ds = ds.load()
                if _cached_matches(ds, case):
                    say(log, f"  reuse {path.name}")
                    return ds
            except (OSError, ValueError):
                pass
    ds = run_droplet_case(case)
    if path is not None:
        write_netcdf(drop_snapshots(ds), path)
    return ds


def run_flow_case(case: FlowCase, progress=False):
    # the seed as it is: int() had run seed 1.7 as seed 1 (run_flow refuses a non-integer)
    ds = api.run_flow(case.l0_mm, case.k, case.inflow_mm2_s, case.seed, angle_deg=case.angle_deg,
                      t_end_s=case.t_end_s, line_mm=case.line_mm, dt_s=case.dt_s, progress=progress,
                      **case.numerics)
    ds.attrs.update({"case": int(case.case), "hard_case": int(bool(case.hard)),
                     "case_numerics": json.dumps(case.numerics, sort_keys=True)})
    return ds


def load_all(paths):
    """Open and load a list of netCDF files (closing each)."""
    out = []
    for p in paths:
        with xr.open_dataset(p) as ds:
            out.append(ds.load())
    return out
