"""The speed-vs-error table (netCDF + one plain CSV per group of rows) from the per-run files."""
import logging
from pathlib import Path

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("speed_error_table.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
load = study.load_all

with study.log_to(sm.log[0]):
    src = sm.input.flow_stats
    fs = load([src] if isinstance(src, str) else list(src))
    fs = fs[0] if fs else None
    ds = study.speed_error_table(load(sm.input.droplets), load(sm.input.dt), fs, load(sm.input.flow_runs),
                                 sm.config["speed_error"]["finest_l0_mm"], sm.config)
    written = study.write_table(ds, sm.output.nc)
    written = {str(Path(p)) for p in written} | {str(Path(p)) + ".json" for p in written}
    declared = {str(Path(v)) for k, v in sm.output.items() if k != "nc"}
    if written != declared:
        raise RuntimeError(f"speed_error: CSV copies {sorted(written)} != declared {sorted(declared)}")
    log.info(ds)
