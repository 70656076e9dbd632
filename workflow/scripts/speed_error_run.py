"""One droplet of the speed-vs-error study -> one small netCDF."""
import logging

import xarray as xr

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf
from mps.study.speed_error import droplet_k

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("speed_error_run.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
config = sm.config
l0 = float(sm.wildcards.l0)
kind = sm.wildcards.kind
dt = float(sm.wildcards.dt)

with study.log_to(sm.log[0]):
    k_search = None
    if sm.input.search:
        with xr.open_dataset(sm.input.search[0]) as s:
            search = s.load()
        k_search = study.best_k(search)
        if study.k_source(search) != "k_opt":
            log.warning(f"speed_error {kind}: the optimal-k search found {study.k_source(search)}")
    coef = study.theory_coefficient(config["target_velocity_m_s"], config["optimal_k"]["angle_deg"],
                                   config["dim"])
    k_ref = float(config["reference"]["k"]) if config["reference"]["k"] is not None else k_search
    k = droplet_k(kind, l0, k_search, k_ref, coef)
    kw = study.run_kwargs(config)
    kw["dt_s"] = dt
    # the time-step study deliberately goes past the limits: the run reports divergence
    kw["numerics"] = dict(kw["numerics"], check_dt=False)
    case = study.DropletCase(l0, study.round_k(k), float(config["optimal_k"]["angle_deg"]),
                             label="speed_error", **kw)
    log.info(f"speed_error {kind}: {case}")
    ds = study.drop_snapshots(study.run_droplet_case(case))
    ds.attrs["k_kind"] = kind
    write_netcdf(ds, sm.output[0])
    log.info(f"u = {float(ds.terminal_velocity):.4f} m/s, status {ds.attrs['status']}, "
             f"{float(ds.wall_time_s):.1f} s")
