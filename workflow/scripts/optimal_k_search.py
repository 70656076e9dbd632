"""The optimal-k search of one l0 (mps.study.run_search) -> search.nc."""
import logging

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("optimal_k_search.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821

with study.log_to(sm.log[0]):
    case = study.search_case(sm.config, float(sm.wildcards.l0))
    log.info(case)
    ds = study.run_search(case, cache_dir=sm.params.cache_dir, log="logging")
    write_netcdf(ds, sm.output[0])
