#!/usr/bin/env bash
# Smoke test of the local SLURM cluster: start, one sbatch job, 3 jobs at once
# on the node's CPUs, stop, and check that no daemon of this cluster is left.
#   workflow/slurm/smoke_test.sh [STATE_DIR]     (default /tmp/mps-slurm-smoke)
# Exit 0 on success.  Starts and stops its own cluster in its own STATE_DIR,
# on ports MPS_SLURM_CTLD_PORT/MPS_SLURM_SLURMD_PORT (default 6827/6828 here, so
# it does not collide with a cluster on the default ports).
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
STATE_DIR="${1:-/tmp/mps-slurm-smoke}"
export MPS_SLURM_CTLD_PORT="${MPS_SLURM_CTLD_PORT:-6827}"
export MPS_SLURM_SLURMD_PORT="${MPS_SLURM_SLURMD_PORT:-6828}"
CLUSTER="$HERE/cluster.sh"
WORK="$(mktemp -d /tmp/mps-slurm-smoke-work.XXXXXX)"

fail() { echo "smoke_test: FAIL: $*" >&2; exit 1; }

pids_of_cluster() {
    local f
    for f in "$STATE_DIR"/run/*.pid; do [ -s "$f" ] && cat "$f"; done 2>/dev/null || true
}

cleanup() { "$CLUSTER" stop "$STATE_DIR" >/dev/null 2>&1 || true; }
trap cleanup EXIT

t0=$(date +%s)
eval "$(timeout -k 5 120 "$CLUSTER" start "$STATE_DIR")"
[ "$SLURM_CONF" = "$STATE_DIR/slurm.conf" ] || fail "start did not print SLURM_CONF"
started_pids="$(pids_of_cluster)"
echo "smoke_test: cluster up in $(( $(date +%s) - t0 ))s (pids: $(echo $started_pids))"

wait_empty() {
    local secs="$1" t
    t=$(date +%s)
    while [ -n "$(squeue -h -o %i)" ]; do
        [ $(( $(date +%s) - t )) -lt "$secs" ] || { squeue; fail "queue not empty after ${secs}s"; }
        sleep 0.5
    done
}

cd "$WORK"
jid="$(sbatch --parsable -o one-%j.out --wrap "hostname; sleep 1")"
wait_empty 60
[ -s "one-$jid.out" ] || fail "no output file one-$jid.out"
scontrol show job "$jid" | grep -q "JobState=COMPLETED" || fail "job $jid not COMPLETED"
echo "smoke_test: single job $jid completed on $(cat "one-$jid.out")"

t1=$(date +%s)
ids=""
for _ in 1 2 3; do
    ids="$ids $(sbatch --parsable -c 1 --mem=100 -o par-%j.out \
        --wrap 'echo start $(date +%s); sleep 3; echo end $(date +%s)')"
done
wait_empty 90
for j in $ids; do
    [ -s "par-$j.out" ] || fail "no output for job $j"
    scontrol show job "$j" | grep -q "JobState=COMPLETED" || fail "job $j not COMPLETED"
done
echo "smoke_test: 3 parallel jobs ($ids ) completed in $(( $(date +%s) - t1 ))s"

"$CLUSTER" stop "$STATE_DIR"
for p in $started_pids; do
    if [ -d "/proc/$p" ] && ! grep -q '^State:.*Z' "/proc/$p/status" 2>/dev/null; then
        fail "process $p ($(cat /proc/$p/comm 2>/dev/null)) still running after stop"
    fi
done
"$CLUSTER" stop "$STATE_DIR" >/dev/null 2>&1 || fail "second stop failed"
rm -rf "$WORK"
echo "smoke_test: OK in $(( $(date +%s) - t0 ))s"
