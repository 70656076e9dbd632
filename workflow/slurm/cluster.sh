#!/usr/bin/env bash
# Single-node SLURM "cluster" on loopback, for tests and local tries of the
# SLURM profile.  No systemd, no slurmdbd, no cgroups.
#
#   workflow/slurm/cluster.sh start  [STATE_DIR]   # default /tmp/mps-slurm
#   workflow/slurm/cluster.sh stop   [STATE_DIR]
#   workflow/slurm/cluster.sh status [STATE_DIR]
#   workflow/slurm/cluster.sh env    [STATE_DIR]   # prints: export SLURM_CONF=...
#
# Everything (slurm.conf, munge key/socket, pid files, logs, spool, state) lives
# in STATE_DIR.  Clients find the cluster through SLURM_CONF=STATE_DIR/slurm.conf.
# Nothing is written to /etc; the only file outside STATE_DIR is the symlink
# /run/slurm/conf -> STATE_DIR (for srun inside snakemake jobs, see RUN_LINK;
# MPS_SLURM_RUN_LINK=0 turns it off), removed again by stop.
# Needs root.  See README.md beside this file.
#
# Tunables (environment): MPS_SLURM_CTLD_PORT (6817), MPS_SLURM_SLURMD_PORT
# (6818), MPS_SLURM_START_TIMEOUT (60 s), MPS_SLURM_CPUS (nproc),
# MPS_SLURM_MEM_MB (80% of MemAvailable), MPS_SLURM_UTS_NS=1 (always run the
# daemons in a UTS namespace named localhost, see run_on_loopback).
set -euo pipefail

CMD="${1:-}"
STATE_DIR="${2:-/tmp/mps-slurm}"
CTLD_PORT="${MPS_SLURM_CTLD_PORT:-6817}"
SLURMD_PORT="${MPS_SLURM_SLURMD_PORT:-6818}"
START_TIMEOUT="${MPS_SLURM_START_TIMEOUT:-60}"
NODE=localhost
PARTITION=debug

usage() {
    echo "usage: $0 start|stop|status|env [STATE_DIR]   (default STATE_DIR=/tmp/mps-slurm)" >&2
    exit 2
}
log() { echo "cluster.sh: $*" >&2; }
die() { log "ERROR: $*"; exit 1; }

[ -n "$CMD" ] || usage
case "$STATE_DIR" in /*) ;; *) STATE_DIR="$(pwd)/$STATE_DIR" ;; esac
STATE_DIR="${STATE_DIR%/}"

CONF="$STATE_DIR/slurm.conf"
MUNGE_SOCK="$STATE_DIR/munge/munge.socket"
MUNGE_KEY="$STATE_DIR/munge/munge.key"
# Order matters for stop: slurmd first, munged last.
DAEMONS="slurmd slurmctld munged"

# Clients inside jobs: snakemake-executor-plugin-slurm-jobstep strips every
# SLURM_* variable (SLURM_CONF too) before its nested `srun`, so srun falls back
# to /etc/slurm/slurm.conf, then /run/slurm/conf/slurm.conf (22.05
# read_config.c:_establish_config_source).  We point /run/slurm/conf at
# STATE_DIR: /run is the configless-cache location, is never consulted while a
# real /etc/slurm/slurm.conf exists, and is cleared on reboot.
RUN_LINK=/run/slurm/conf
ETC_CONF=/etc/slurm/slurm.conf

pidfile() { echo "$STATE_DIR/run/$1.pid"; }

# Print the pid recorded for daemon $1 if that process is alive and really is
# that daemon (guards against a recycled pid); print nothing otherwise.
live_pid() {
    local f pid comm
    f="$(pidfile "$1")"
    [ -s "$f" ] || return 0
    pid="$(tr -dc '0-9' <"$f")"
    [ -n "$pid" ] || return 0
    is_alive "$pid" || return 0
    comm="$(cat "/proc/$pid/comm" 2>/dev/null || true)"
    [ "$comm" = "$1" ] || return 0
    echo "$pid"
}

# slurmstepd processes of *this* cluster (they outlive slurmd if it dies with
# jobs running).  slurmstepd starts with an empty environment, so it is
# recognised by name plus its cwd or an open fd in $STATE_DIR/log (it inherits
# slurmd's log file).
stepd_pids() {
    local d p comm fd hit
    for d in /proc/[0-9]*; do
        p="${d#/proc/}"
        comm="$(cat "$d/comm" 2>/dev/null || true)"
        [ "$comm" = slurmstepd ] || continue
        hit=0
        [ "$(readlink "$d/cwd" 2>/dev/null)" = "$STATE_DIR/log" ] && hit=1
        for fd in "$d"/fd/*; do
            [ "$hit" = 1 ] && break
            [ "$(readlink "$fd" 2>/dev/null)" = "$STATE_DIR/log/slurmd.log" ] && hit=1
        done
        [ "$hit" = 1 ] && echo "$p"
    done
    return 0
}

# All descendants of the given pids (job processes under a slurmstepd).
descendants() {
    local d p pp
    local -A parent=()
    for d in /proc/[0-9]*; do
        p="${d#/proc/}"
        pp="$(awk '/^PPid:/ {print $2}' "$d/status" 2>/dev/null || true)"
        [ -n "$pp" ] && parent[$p]=$pp
    done
    local -A seen=()
    local frontier="$*" changed=1
    for p in $frontier; do seen[$p]=1; done
    while [ "$changed" = 1 ]; do
        changed=0
        for p in "${!parent[@]}"; do
            [ -n "${seen[$p]:-}" ] && continue
            if [ -n "${seen[${parent[$p]}]:-}" ]; then
                seen[$p]=1; changed=1; echo "$p"
            fi
        done
    done
}

client_env() { env SLURM_CONF="$CONF" "$@"; }

running_any() {
    local d
    for d in $DAEMONS; do [ -n "$(live_pid "$d")" ] && return 0; done
    return 1
}

node_state() {
    client_env sinfo -h -n "$NODE" -o '%t' 2>/dev/null | head -n1 | tr -d ' *' || true
}

print_logs() {
    local f
    for f in munged.log slurmctld.log slurmd.log; do
        if [ -f "$STATE_DIR/log/$f" ]; then
            echo "----- $STATE_DIR/log/$f (last 40 lines) -----" >&2
            tail -n 40 "$STATE_DIR/log/$f" >&2
        fi
    done
}

write_conf() {
    local cpus mem_mb avail_kb user
    cpus="${MPS_SLURM_CPUS:-$(nproc)}"
    if [ -n "${MPS_SLURM_MEM_MB:-}" ]; then
        mem_mb="$MPS_SLURM_MEM_MB"
    else
        avail_kb="$(awk '/^MemAvailable:/ {print $2}' /proc/meminfo)"
        [ -n "$avail_kb" ] || avail_kb="$(awk '/^MemFree:/ {print $2}' /proc/meminfo)"
        mem_mb=$(( avail_kb * 8 / 10 / 1024 ))
        [ "$mem_mb" -ge 256 ] || mem_mb=256
    fi
    user="$(id -un)"
    cat >"$CONF" <<EOF
# Generated by workflow/slurm/cluster.sh -- single node on loopback.
ClusterName=mps-local
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
# Bind slurmd (NoInAddrAny) and slurmctld (NoCtldInAddrAny) to the address that
# gethostname() resolves to instead of INADDR_ANY; cluster.sh makes that
# 127.0.0.1 (see run_on_loopback).
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
SlurmUser=$user
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE_SOCK
StateSaveLocation=$STATE_DIR/state
SlurmdSpoolDir=$STATE_DIR/spool/slurmd-%n
SlurmctldPidFile=$(pidfile slurmctld)
SlurmdPidFile=$(pidfile slurmd)
SlurmctldLogFile=$STATE_DIR/log/slurmctld.log
SlurmdLogFile=$STATE_DIR/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
PlugStackConfig=$STATE_DIR/plugstack.conf
MailProg=/bin/true
# No cgroups needed.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobContainerType=job_container/none
SwitchType=switch/none
MpiDefault=none
# No slurmdbd: no accounting, so no sacct.
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
DefMemPerCPU=256
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=60
InactiveLimit=0
MinJobAge=300
KillWait=5
Waittime=0
NodeName=$NODE NodeAddr=127.0.0.1 NodeHostname=$NODE CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
    # Not used (no cgroup plugins), written so that nothing falls back to /etc/slurm.
    cat >"$STATE_DIR/cgroup.conf" <<EOF
# Generated by workflow/slurm/cluster.sh -- no cgroup plugins are configured
# (proctrack/linuxproc, task/none); this file only stops lookups in /etc/slurm.
CgroupPlugin=autodetect
IgnoreSystemd=yes
ConstrainCores=no
ConstrainRAMSpace=no
ConstrainDevices=no
EOF
    : >"$STATE_DIR/plugstack.conf"
}

# Run "$@" so that gethostname() resolves to exactly 127.0.0.1: with
# No(Ctld)InAddrAny SLURM 22.05 binds its listening sockets to the address of
# gethostname() (slurm_setup_addr), never to SlurmctldHost/NodeAddr.  If the real
# hostname does not resolve to 127.0.0.1 (e.g. Debian's 127.0.1.1 or a LAN
# address), run the daemon in a private UTS namespace named "localhost".
run_on_loopback() {
    local h
    h="$(hostname 2>/dev/null || true)"
    if [ "${MPS_SLURM_UTS_NS:-0}" != 1 ] && [ -n "$h" ] && [ "$(getent ahostsv4 "$h" 2>/dev/null | awk 'NR==1 {print $1}')" = "127.0.0.1" ]; then
        "$@"
    else
        [ "$(getent ahostsv4 localhost 2>/dev/null | awk 'NR==1 {print $1}')" = "127.0.0.1" ] \
            || die "'localhost' does not resolve to 127.0.0.1 (check /etc/hosts)"
        command -v unshare >/dev/null 2>&1 \
            || die "hostname '$h' does not resolve to 127.0.0.1 and unshare(1) is missing"
        unshare --uts sh -c 'hostname localhost && exec "$@"' sh "$@"
    fi
}

start_munged() {
    if [ ! -s "$MUNGE_KEY" ]; then
        log "creating munge key $MUNGE_KEY"
        (umask 077; dd if=/dev/urandom of="$MUNGE_KEY" bs=1024 count=1 status=none)
    fi
    chmod 0400 "$MUNGE_KEY"
    rm -f "$MUNGE_SOCK" "$MUNGE_SOCK.lock"
    munged \
        --socket="$MUNGE_SOCK" \
        --key-file="$MUNGE_KEY" \
        --pid-file="$(pidfile munged)" \
        --log-file="$STATE_DIR/log/munged.log" \
        --seed-file="$STATE_DIR/munge/munged.seed" \
        </dev/null >>"$STATE_DIR/log/munged.out" 2>&1 \
        || { print_logs; die "munged failed to start"; }
    local _
    for _ in $(seq 1 50); do
        [ -S "$MUNGE_SOCK" ] && [ -n "$(live_pid munged)" ] && return 0
        sleep 0.1
    done
    print_logs
    die "munged did not come up"
}

link_run_conf() {
    [ "${MPS_SLURM_RUN_LINK:-1}" = 1 ] || return 0
    if [ -e "$ETC_CONF" ]; then
        log "WARNING: $ETC_CONF exists; clients without SLURM_CONF (srun inside snakemake jobs) will use it, not $CONF"
        return 0
    fi
    if [ -L "$RUN_LINK" ] || [ -e "$RUN_LINK" ]; then
        if [ "$(readlink "$RUN_LINK")" = "$STATE_DIR" ]; then return 0; fi
        if [ -L "$RUN_LINK" ] && [ ! -e "$RUN_LINK/slurm.conf" ]; then
            rm -f "$RUN_LINK"   # dangling link of an older cluster.sh run
        else
            log "WARNING: $RUN_LINK is in use ($(readlink "$RUN_LINK" || echo not a link)); srun inside snakemake jobs may not find $CONF"
            return 0
        fi
    fi
    mkdir -p "$(dirname "$RUN_LINK")" && ln -s "$STATE_DIR" "$RUN_LINK" \
        || log "WARNING: could not create $RUN_LINK; srun inside snakemake jobs will not find $CONF"
}

unlink_run_conf() {
    if [ -L "$RUN_LINK" ] && [ "$(readlink "$RUN_LINK")" = "$STATE_DIR" ]; then
        rm -f "$RUN_LINK"
        rmdir "$(dirname "$RUN_LINK")" 2>/dev/null || true
    fi
}

do_start() {
    local d missing=""
    for d in munged slurmctld slurmd sinfo; do
        command -v "$d" >/dev/null 2>&1 || missing="$missing $d"
    done
    [ -z "$missing" ] || die "not on PATH:$missing (run workflow/slurm/install.sh)"
    [ "$(id -u)" -eq 0 ] || die "must run as root (slurmd has to start jobs as their users)"
    # Unix socket paths are limited to ~107 bytes.
    [ "${#MUNGE_SOCK}" -lt 100 ] || die "STATE_DIR too long for a unix socket path: $STATE_DIR"

    if running_any; then
        if [ -n "$(live_pid munged)" ] && [ -n "$(live_pid slurmctld)" ] \
                && [ -n "$(live_pid slurmd)" ]; then
            log "already running in $STATE_DIR"
            echo "export SLURM_CONF=$CONF"
            return 0
        fi
        log "partially running in $STATE_DIR; stopping it first"
        do_stop
    fi

    mkdir -p "$STATE_DIR"/{run,log,state,munge} "$STATE_DIR/spool/slurmd-$NODE"
    chmod 0755 "$STATE_DIR"
    # munged wants the socket directory world-searchable; the key itself is 0400.
    chmod 0755 "$STATE_DIR/munge"
    chmod 0700 "$STATE_DIR/state"
    # Keep the previous run's logs as *.1 so that print_logs shows this run only.
    local f
    for f in "$STATE_DIR"/log/*.log "$STATE_DIR"/log/*.out; do
        [ -f "$f" ] && mv -f "$f" "$f.1"
    done
    write_conf
    start_munged

    # -c: fresh controller state each start (throw-away test cluster).
    run_on_loopback env SLURM_CONF="$CONF" \
        slurmctld -c -f "$CONF" </dev/null >>"$STATE_DIR/log/slurmctld.out" 2>&1 \
        || { print_logs; die "slurmctld failed to start"; }
    run_on_loopback env SLURM_CONF="$CONF" \
        slurmd -N "$NODE" -f "$CONF" </dev/null >>"$STATE_DIR/log/slurmd.out" 2>&1 \
        || { print_logs; die "slurmd failed to start"; }

    local t0 st=""
    t0=$(date +%s)
    while :; do
        st="$(node_state)"
        case "$st" in
            idle|mix|alloc) break ;;
        esac
        if [ $(( $(date +%s) - t0 )) -ge "$START_TIMEOUT" ]; then
            log "node $NODE not idle after ${START_TIMEOUT}s (state: '${st:-none}')"
            for d in $DAEMONS; do
                [ -n "$(live_pid "$d")" ] || log "$d is not running"
            done
            print_logs
            do_stop
            die "start failed"
        fi
        sleep 1
    done
    link_run_conf
    log "up in $(( $(date +%s) - t0 ))s: node $NODE $st, partition $PARTITION, state in $STATE_DIR"
    echo "export SLURM_CONF=$CONF"
}

# True if pid $1 exists and is not a zombie (pid 1 here may reap late).
is_alive() {
    local st
    [ -r "/proc/$1/stat" ] || return 1
    st="$(sed 's/.*) //' "/proc/$1/stat" 2>/dev/null | cut -d' ' -f1)"
    [ -n "$st" ] && [ "$st" != Z ] && [ "$st" != X ]
}

# Send SIGTERM to $2.. (pids), wait up to $1 seconds, then SIGKILL survivors.
kill_wait() {
    local secs="$1" p alive
    shift
    [ $# -gt 0 ] || return 0
    kill -TERM "$@" 2>/dev/null || true
    for _ in $(seq 1 $(( secs * 10 ))); do
        alive=""
        for p in "$@"; do is_alive "$p" && alive="$alive $p"; done
        [ -n "$alive" ] || return 0
        sleep 0.1
    done
    log "killing (SIGKILL):$alive"
    # shellcheck disable=SC2086
    kill -KILL $alive 2>/dev/null || true
    sleep 0.5
}

do_stop() {
    local d pid pids
    if [ -n "$(live_pid slurmctld)" ] && [ -n "$(live_pid slurmd)" ] && [ -f "$CONF" ]; then
        # Cancel whatever is still queued so that slurmd ends its job steps.
        pids="$(client_env squeue -h -o '%i' 2>/dev/null || true)"
        if [ -n "$pids" ]; then
            log "cancelling jobs: $(echo $pids)"
            # shellcheck disable=SC2086
            client_env scancel $pids 2>/dev/null || true
            for _ in $(seq 1 30); do
                [ -z "$(client_env squeue -h -t R,CG -o '%i' 2>/dev/null || true)" ] && break
                sleep 0.5
            done
        fi
    fi
    for d in $DAEMONS; do
        pid="$(live_pid "$d")"
        if [ -n "$pid" ]; then
            log "stopping $d (pid $pid)"
            kill_wait 20 "$pid"
        fi
        rm -f "$(pidfile "$d")"
    done
    # slurmstepd left behind (slurmd died with jobs running) and their jobs.
    pids="$(stepd_pids)"
    if [ -n "$pids" ]; then
        local kids
        kids="$(descendants $pids)"
        log "stopping leftover job processes of this cluster: slurmstepd $(echo $pids)${kids:+, jobs $(echo $kids)}"
        # shellcheck disable=SC2086
        [ -z "$kids" ] || kill_wait 5 $kids
        # slurmstepd ignores SIGTERM; kill_wait falls back to SIGKILL.
        # shellcheck disable=SC2086
        kill_wait 2 $pids
    fi
    rm -f "$MUNGE_SOCK" "$MUNGE_SOCK.lock"
    unlink_run_conf
    log "stopped ($STATE_DIR)"
}

do_status() {
    local d pid up=0
    for d in munged slurmctld slurmd; do
        pid="$(live_pid "$d")"
        if [ -n "$pid" ]; then echo "$d: running (pid $pid)"; up=$((up + 1));
        else echo "$d: not running"; fi
    done
    if [ "$up" -eq 0 ]; then
        echo "slurm cluster in $STATE_DIR is not running"
        return 3
    fi
    echo "SLURM_CONF=$CONF"
    client_env sinfo || true
    client_env squeue || true
    [ "$up" -eq 3 ] || return 1
}

case "$CMD" in
    start) do_start ;;
    stop) do_stop ;;
    status) do_status ;;
    env) echo "export SLURM_CONF=$CONF" ;;
    *) usage ;;
esac
