#!/usr/bin/env bash
# Try the SLURM profile on this machine: start a private single-node cluster
# (cluster.sh), run the quick config through workflow/profiles/slurm, print the
# wall time and the number of SLURM submissions, and stop the cluster again
# (also on failure or Ctrl-C).
#
#   workflow/slurm/run_quick_on_slurm.sh [WORKDIR] [-- extra snakemake args]
#
# WORKDIR (default /tmp/mps-quick-slurm) is the run directory (--directory):
# outputs go to WORKDIR/results, snakemake's state and the SLURM logs to
# WORKDIR/.snakemake. The cluster lives in WORKDIR/../mps-quick-slurm-state
# unless MPS_SLURM_STATE_DIR is set; ports: MPS_SLURM_CTLD_PORT /
# MPS_SLURM_SLURMD_PORT (default 6837/6838 here). Needs root (see README.md).
# Hard limit: MPS_SLURM_RUN_TIMEOUT seconds (default 1200).
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
WORKDIR="${1:-/tmp/mps-quick-slurm}"
[ $# -gt 0 ] && shift
[ "${1:-}" = "--" ] && shift
case "$WORKDIR" in /*) ;; *) WORKDIR="$(pwd)/$WORKDIR" ;; esac
STATE_DIR="${MPS_SLURM_STATE_DIR:-$(dirname "$WORKDIR")/mps-quick-slurm-state}"
export MPS_SLURM_CTLD_PORT="${MPS_SLURM_CTLD_PORT:-6837}"
export MPS_SLURM_SLURMD_PORT="${MPS_SLURM_SLURMD_PORT:-6838}"
TIMEOUT="${MPS_SLURM_RUN_TIMEOUT:-1200}"

SNAKEMAKE="$(command -v snakemake || true)"
[ -n "$SNAKEMAKE" ] || { echo "run_quick_on_slurm: snakemake not on PATH (. .venv/bin/activate)" >&2; exit 1; }

stop_cluster() { "$HERE/cluster.sh" stop "$STATE_DIR" >/dev/null 2>&1 || true; }
trap stop_cluster EXIT
eval "$("$HERE/cluster.sh" start "$STATE_DIR")"
export SLURM_CONF NUMBA_NUM_THREADS="${NUMBA_NUM_THREADS:-1}"

mkdir -p "$WORKDIR"
LOG="$WORKDIR/snakemake-slurm.log"
t0=$(date +%s)
set +e
timeout -k 20 "$TIMEOUT" "$SNAKEMAKE" -s "$ROOT/Snakefile" --directory "$WORKDIR" \
    --workflow-profile "$ROOT/workflow/profiles/slurm" \
    --configfile "$ROOT/config/quick.yaml" --config results_dir=results \
    --default-resources slurm_partition=debug slurm_account=none \
    "$@" 2>&1 | tee "$LOG"
rc=${PIPESTATUS[0]}
set -e
wall=$(( $(date +%s) - t0 ))
n=$(grep -c "has been submitted with SLURM jobid" "$LOG" || true)
echo "run_quick_on_slurm: rc=$rc, ${wall} s, $n SLURM submissions; tables in $WORKDIR/results/tables, log $LOG"
exit "$rc"
