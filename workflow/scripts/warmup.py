"""Compile (or load) the Numba solver once; the marker file lists what ran."""
import logging

from mps import study

log = logging.getLogger("mps.workflow")

with study.log_to(snakemake.log[0]):  # noqa: F821
    text = study.warmup(snakemake.output[0])  # noqa: F821
    log.info(text)
