# snakemake --workflow-profile workflow/profiles/slurm
# SLURM through snakemake-executor-plugin-slurm. Set the partition and account
# (or override: --default-resources slurm_partition=... slurm_account=...).
executor: slurm
jobs: 20                      # submissions in flight at once
latency-wait: 60
retries: 1                    # runtime doubles on the retry (rules use `attempt`)
keep-going: true
rerun-incomplete: true
show-failed-logs: true
default-resources:
  slurm_partition: "CHANGE_ME_PARTITION"
  slurm_account: "CHANGE_ME_ACCOUNT"
  mem_mb: 1000
  runtime: 15                 # minutes; simulation rules compute theirs from l0 and t_end
  cpus_per_task: 1
set-resources:
  optimal_k_search:
    mem_mb: 1500
  flow_run:
    mem_mb: 1500
# Short jobs travel together so one DAG level is a few submissions, not hundreds:
# angle x k runs / shapes / reference (group droplet_runs) 10 per job, flow seeds
# 10 per job (group flow_runs), the tables and figures each as one job per
# connected component (group summary).
group-components:
  - droplet_runs=10
  - flow_runs=10
  - summary=20
