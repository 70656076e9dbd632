# Picked up automatically by `snakemake` (Snakemake >= 8 workflow profile).
# This machine: 2 cores, shared; every job is single-threaded.
cores: 2
keep-going: true
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true
latency-wait: 5
default-resources:
  mem_mb: 1000
  runtime: 30
