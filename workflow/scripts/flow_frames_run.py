"""One flow run with frames kept (positions and velocities every frame_dt_s) -> one netCDF."""
import logging

from mps import flow_reference as FR
from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("flow_frames_run.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
w = sm.wildcards

with study.log_to(sm.log[0]):
    ds = FR.run_case(sm.params.inlet, float(w.l0), float(w.k), float(w.q), int(w.seed),
                     sm.params.t_end_s, sm.params.line_mm, sm.params.angle_deg,
                     frame_dt_s=float(sm.params.frame_interval_s), progress=True,
                     **study.flow_numerics(sm.config))
    write_netcdf(ds, sm.output[0])
    log.info(f"{w}: {ds.sizes['frame']} frames, {ds.sizes['frame_particle']} particle samples, "
             f"{int(ds.line_count)} crossings, mean vx {float(ds.line_vx_mean):.4f} m/s, "
             f"status {ds.attrs['status']}, {float(ds.wall_time_s):.1f} s")
