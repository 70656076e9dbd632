"""One flow case and seed traced step by step: every ejected particle (mps.ejections) -> netCDF."""
import logging

from mps import ejections as EJ
from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("flow_ejection_trace.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
w = sm.wildcards

with study.log_to(sm.log[0]):
    ds = EJ.run_dataset(float(w.l0), float(w.k), float(w.q), int(w.seed), sm.params.t_end_s,
                        sm.params.line_mm, sm.params.angle_deg, **study.flow_numerics(sm.config))
    write_netcdf(ds, sm.output[0])
    log.info("%s: %s", dict(w), "; ".join(EJ.summary(EJ.records_of(ds))))
