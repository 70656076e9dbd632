# SLURM through snakemake-executor-plugin-slurm (>= 2.x; tested with 2.8.0 on SLURM 22.05):
#
#   snakemake -s /path/to/Snakefile --directory /scratch/mystudy \
#       --workflow-profile /path/to/workflow/profiles/slurm \
#       --default-resources slurm_partition=MY_PARTITION slurm_account=MY_ACCOUNT \
#       --config results_dir=/scratch/mystudy/results
#
# Partition and account are placeholders: override them on the command line as
# above (a command-line --default-resources replaces this whole block, which is
# why every rule's mem_mb/runtime lives in set-resources below, not here).
# Submit from anywhere: jobs run in the workflow directory (--directory, or the
# submitting directory without it; the plugin passes it to sbatch as -D), so the
# workflow directory must be on a file system the compute nodes share, and so
# must this project tree and its venv (jobs run the submitting python).
executor: slurm
jobs: 20                      # SLURM jobs in flight at once
# Width of one group job (below): its allocation is `cores` CPUs and `cores` x
# mem_mb. The plugin's jobstep runs a group's members one at a time (it starts
# them with --jobs 1, each in its own `srun snakemake`), so a width above 1 only
# holds CPUs idle: with 2 the local test node (2 CPUs) ran one group job at a
# time, the searches queued behind it. With 1, group jobs and searches share the
# node two at a time. It also caps a rule's threads: to give the large flow jobs 2
# threads (config large_flow_threads: 2, README "Threads"), raise it to 2.
cores: 1
latency-wait: 60              # shared file systems can be slow to show outputs
retries: 1                    # runtime doubles on the retry (rules use `attempt`)
keep-going: true
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true

# Status through squeue. Without it the plugin uses sacct whenever the binary is
# on PATH; without slurmdbd (as on the local test cluster) sacct fails and the
# run waits forever. squeue needs the cluster's MinJobAge >= 3 x the initial
# interval (the plugin checks; 300 s is SLURM's default). On a cluster with
# working accounting, `--slurm-status-command sacct` also works.
slurm-status-command: squeue
# First status check 2 s after a submission (default 40 s: +30 s per DAG level
# on short jobs); the plugin then backs off by 10 s per idle poll up to 180 s.
slurm-init-seconds-before-status-checks: 2

default-resources:
  slurm_partition: "CHANGE_ME_PARTITION"   # --default-resources slurm_partition=...
  slurm_account: "CHANGE_ME_ACCOUNT"       #                     slurm_account=...  (local test cluster: none)
  mem_mb: 1000
  runtime: 15

# Every job is single-threaded (threads: 1) unless config large_flow_threads > 1 gives
# the large flow jobs more; --cpus-per-task comes from threads or, for a group job, its width.
# Measured peak RSS: ~210 MB per droplet run, ~220 MB per flow run (quick and
# full configs); the rules' 1000/1500 MB keep a margin for the finest l0.
# Runtime (minutes) of the simulation rules comes from the rules themselves
# (computed from l0, t_end and the attempt); the others are set here.
set-resources:
  warmup:                     # the Numba compile (or cache load); ~1 s warm, ~1-2 min cold
    mem_mb: 1000
    runtime: 15
  angle_k_run:
    mem_mb: 1000
  reference:
    mem_mb: 1000
  shape:
    mem_mb: 1000
  speed_error_run:
    mem_mb: 1000
  optimal_k_search:
    mem_mb: 1500
  flow_run:
    mem_mb: 1500
  # tables and figures run as local rules (Snakefile): these matter if they become jobs again
  table_angle_k: {mem_mb: 1000, runtime: 5}
  table_optimal_k: {mem_mb: 1000, runtime: 5}
  table_mode_fits: {mem_mb: 1000, runtime: 5}
  table_reference: {mem_mb: 1000, runtime: 5}
  table_shapes: {mem_mb: 1000, runtime: 5}
  table_flow: {mem_mb: 1000, runtime: 5}
  table_drift: {mem_mb: 1000, runtime: 5}
  figure: {mem_mb: 1000, runtime: 5}
  table_speed_error: {mem_mb: 1000, runtime: 5}

# Grouping: short jobs travel together so one DAG level is a few submissions.
# Counts are connected components per group job. The rules put angle_k_run in droplet_runs with
# reference, shape and speed_error_run, but those wait for the optimal-k
# searches while angle_k_run waits only for warmup; group-components chunks
# components regardless of DAG level, so a mixed chunk would hold the angle x k
# runs back until the last search ends. Hence angle_k_run gets a group of its
# own here. The searches stay one job per l0 (long, sequential).
#
# Numba cache: every simulation rule takes warmup's output as an input, so the
# single warmup job compiles into mps/__pycache__ (inside the project tree,
# shared by all jobs) before any other job starts; later jobs only load it. If
# the tree is read-only on the nodes, export NUMBA_CACHE_DIR=<shared dir>
# before submitting (sbatch passes the environment on: --export=ALL).
groups:
  - angle_k_run=angle_k_runs
group-components:
  - angle_k_runs=10           # angle x k sweep (quick: 6 runs -> 1 job; full: 20 -> 2)
  - droplet_runs=6            # reference, shapes, speed_error runs (quick: 11 -> 2 of 6 and 5; full default target: 15 -> 3)
  - flow_runs=10              # flow seeds (quick: 11 -> 2 jobs; full: 120 -> 12)
# Tables and figures are local rules (Snakefile): they run in this Snakemake
# process, not through SLURM.
