"""One droplet of the time-step study (mps.study.dt_convergence) -> one small netCDF."""
import logging

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf
from mps.study import dt_convergence as D

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("dt_convergence_run.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
config = sm.config
sec = config["dt_convergence"]
w = sm.wildcards

with study.log_to(sm.log[0]):
    kw = study.run_kwargs(config)
    ds = D.run(float(w.l0), float(w.k), float(w.dt), w.relax, int(w.seed), perturb_l0=sec["perturb_l0"],
               t_end_s=kw["t_end_s"], reference_dt_s=sec["reference_dt_s"], sample_dt_s=kw["sample_dt_s"],
               terminal_window_s=kw["terminal_window_s"], numerics=kw["numerics"], dim=kw["dim"])
    write_netcdf(ds, sm.output[0])
    log.info(f"u = {float(ds.terminal_velocity):.4f} m/s, detached max {int(ds.n_detached_max)}, "
             f"factor {ds.attrs['param_relaxation_effective']:g}, status {ds.attrs['status']}, "
             f"{float(ds.wall_time_s):.1f} s")
