#!/usr/bin/env bash
# Install a local SLURM (slurmctld + slurmd) and munge from Debian packages.
# Idempotent: does nothing if slurmctld is already on PATH.
# Usage: workflow/slurm/install.sh        (needs root, or sudo without a password)
set -euo pipefail

if command -v slurmctld >/dev/null 2>&1 && command -v slurmd >/dev/null 2>&1 \
   && command -v munged >/dev/null 2>&1; then
    echo "install.sh: slurm already installed: $(slurmctld -V 2>/dev/null || echo slurmctld)"
    exit 0
fi

if ! command -v apt-get >/dev/null 2>&1; then
    echo "install.sh: ERROR: apt-get not found; install slurm-wlm and munge by hand" >&2
    exit 1
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        SUDO="sudo -n"
    else
        echo "install.sh: ERROR: need root (or passwordless sudo) to apt-get install slurm-wlm munge" >&2
        exit 1
    fi
fi

export DEBIAN_FRONTEND=noninteractive
echo "install.sh: installing slurm-wlm and munge via apt-get ..."
if ! $SUDO apt-get update -qq; then
    echo "install.sh: ERROR: apt-get update failed" >&2
    exit 1
fi
# Do not let package postinst scripts try to start services (there is no systemd here).
if ! $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold \
        --no-install-recommends slurm-wlm munge >/dev/null; then
    echo "install.sh: ERROR: apt-get install slurm-wlm munge failed" >&2
    exit 1
fi

for b in slurmctld slurmd munged sbatch squeue sinfo; do
    if ! command -v "$b" >/dev/null 2>&1; then
        echo "install.sh: ERROR: $b not on PATH after install" >&2
        exit 1
    fi
done
echo "install.sh: installed $(slurmctld -V)"
