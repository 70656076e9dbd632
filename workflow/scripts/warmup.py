"""Compile (or load) the Numba solver once; the marker file lists what ran."""
from mps import study

with study.log_to(snakemake.log[0]):  # noqa: F821
    text = study.warmup(snakemake.output[0])  # noqa: F821
    print(text)
