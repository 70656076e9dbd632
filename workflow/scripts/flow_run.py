"""One seed of one flow case (mps.api.run_flow) -> one small netCDF."""
import logging

import xarray as xr

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("flow_run.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821

with study.log_to(sm.log[0]):
    k, k_source = None, "the flow case's k in the config"
    if sm.config["flow"]["use_optimal_k"]:
        with xr.open_dataset(sm.input.search[0]) as s:
            search = s.load()
        k, k_source = study.best_k(search), study.k_source(search)
        if k_source != "k_opt":
            log.warning(f"flow: the optimal-k search found {k_source}")
    case = study.flow_case(sm.config, float(sm.wildcards.l0), float(sm.wildcards.q),
                           int(sm.wildcards.seed), k=k)
    log.info(case)
    ds = study.run_flow_case(case, progress=True)  # lines in the log
    ds.attrs["k_source"] = k_source
    write_netcdf(ds, sm.output[0])
    log.info(f"line: {int(ds.line_count)} crossings, mean vx {float(ds.line_vx_mean):.4f} m/s, "
             f"status {ds.attrs['status']}, {float(ds.wall_time_s):.1f} s")
