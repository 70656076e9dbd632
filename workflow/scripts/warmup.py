"""Compile (or load) the Numba solver once; the marker file lists what ran."""
import logging

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("warmup.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")

with study.log_to(snakemake.log[0]):  # noqa: F821
    text = study.warmup(snakemake.output[0])  # noqa: F821
    log.info(text)
