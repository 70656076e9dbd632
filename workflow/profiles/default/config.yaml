# Give it by name: `snakemake --workflow-profile workflow/profiles/default` (or --profile).
# Snakemake picks a default workflow profile up by itself only from profiles/ beside the
# Snakefile, and this one lives in workflow/profiles/.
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
