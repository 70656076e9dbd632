"""One droplet run (angle x k sweep, reference or Fig. 4 shape) -> one small netCDF."""
import logging

import xarray as xr

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("droplet_run.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
config = sm.config
kind = sm.params.kind

with study.log_to(sm.log[0]):
    k_source = None                  # where k came from, when not from the run's own name
    if kind == "angle_k":
        case = study.angle_k_case(config, float(sm.wildcards.angle), float(sm.wildcards.k))
    else:
        if kind == "reference" and config["reference"]["k"] is not None:
            k = float(config["reference"]["k"])
            k_source = "reference.k of the config"
        else:
            src = sm.input.search
            with xr.open_dataset(src if isinstance(src, str) else src[0]) as s:
                search = s.load()
            k, k_source = study.best_k(search), study.k_source(search)
            if k_source != "k_opt":
                log.warning(f"{kind}: the optimal-k search found {k_source}")
        if kind == "reference":
            case = study.reference_case(config, k)
        else:
            case = study.shape_case(config, float(sm.wildcards.l0), k)
    log.info(f"{kind}: {case}")
    ds = study.run_droplet_case(case)
    ds.attrs["target_velocity_m_s"] = float(config["target_velocity_m_s"])
    if k_source is not None:
        ds.attrs["k_source"] = k_source
    write_netcdf(ds, sm.output[0])
    log.info(f"terminal velocity {float(ds.terminal_velocity):.4f} m/s, contact "
             f"{float(ds.contact_fraction_terminal):.2f}, advancing {float(ds.advancing_angle):.1f} deg, "
             f"receding {float(ds.receding_angle):.1f} deg, status {ds.attrs['status']}, "
             f"{float(ds.wall_time_s):.1f} s")
