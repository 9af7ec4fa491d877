#!/usr/bin/env bash
# A single-node SLURM on this machine, for testing the scale-out path (make test-slurm).
#
#   tools/slurm.sh install   Debian's slurmctld, slurmd, slurm-client and munge (apt, root)
#   tools/slurm.sh start     write /etc/slurm/slurm.conf for localhost, start munged,
#                            slurmctld and slurmd by hand, wait until the node takes jobs
#   tools/slurm.sh stop      stop the three daemons by their process ids
#
# The configuration goes where every SLURM client looks (/etc/slurm/slurm.conf): Snakemake's
# executor clears SLURM_* variables, SLURM_CONF among them, inside its jobs. A slurm.conf
# this script did not write is never overwritten. State, logs and pid files: .slurm/.
#
# No accounting database: completed jobs are recorded by jobcomp/filetxt in
# .slurm/jobcomp.log, which is what a test checks instead of sacct. Process tracking is
# proctrack/linuxproc and tasks are not confined (no cgroups in a container).
#
# Two stand-in GPUs: generic "gpu" resources whose device files are /dev/null and
# /dev/zero (SLURM drops a GPU without a file). Jobs that ask for GPUs, as the profile's
# training rules do, are scheduled, given CUDA_VISIBLE_DEVICES and shown with their request
# (`scontrol show job`: TresPerJob=gres:gpu:1) as on a GPU cluster; there is no CUDA
# device behind them, so train.device: auto trains on the CPU.
set -euo pipefail
cd "$(dirname "$0")/.."
STATE="$PWD/.slurm"
CONF=/etc/slurm/slurm.conf
GRES_CONF=/etc/slurm/gres.conf
MARK="# Written by tools/slurm.sh: one node, this machine."
MUNGE_SOCKET="$STATE/munge/munge.socket"

log() { echo "slurm: $*" >&2; }

install() {
  if command -v slurmctld >/dev/null && command -v slurmd >/dev/null \
    && command -v sbatch >/dev/null && command -v munged >/dev/null; then
    log "already installed ($(slurmctld -V))"
    return
  fi
  [ "$(id -u)" = 0 ] || { log "installing needs root (apt-get)"; exit 1; }
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q slurmctld slurmd slurm-client munge \
    >"${TMPDIR:-/tmp}/exoadapt-slurm-apt.log" 2>&1 \
    || { log "apt-get failed: see ${TMPDIR:-/tmp}/exoadapt-slurm-apt.log"; exit 1; }
  log "installed $(slurmctld -V)"
}

write_conf() {
  local node cpus memory
  node=$(hostname -s)
  cpus=$(nproc)
  # What slurmd may hand out: the machine's memory less 1 GiB for the system.
  memory=$(( $(awk '/MemTotal/ {print int($2 / 1024)}' /proc/meminfo) - 1024 ))
  mkdir -p "$STATE/ctld" "$STATE/d" "$STATE/munge" "$(dirname "$CONF")"
  for file in "$CONF" "$GRES_CONF"; do
    if [ -f "$file" ] && ! grep -qxF "$MARK" "$file"; then
      log "$file exists and is not this script's: not overwriting it"
      exit 1
    fi
  done
  cat >"$CONF" <<EOF
$MARK
ClusterName=exoadapt
SlurmctldHost=$node
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/slurmctld.log
SlurmdLogFile=$STATE/slurmd.log
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$STATE/jobcomp.log
MinJobAge=3600
GresTypes=gpu
NodeName=$node CPUs=$cpus RealMemory=$memory Gres=gpu:2 State=UNKNOWN
PartitionName=main Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
  cat >"$GRES_CONF" <<EOF
$MARK
Name=gpu File=/dev/null
Name=gpu File=/dev/zero
EOF
}

start() {
  install
  if [ -f "$STATE/slurmctld.pid" ] && kill -0 "$(cat "$STATE/slurmctld.pid")" 2>/dev/null; then
    log "already running ($CONF)"
    return
  fi
  write_conf
  munged --force --socket="$MUNGE_SOCKET" --pid-file="$STATE/munged.pid" \
    --log-file="$STATE/munged.log" --seed-file="$STATE/munge/munge.seed"
  slurmctld -f "$CONF"
  slurmd -f "$CONF"
  for _ in $(seq 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
      log "up: $(sinfo -h -o '%N %c CPUs %m MB %T')"
      return
    fi
    sleep 1
  done
  log "the node did not come up; logs in $STATE"
  tail -n 5 "$STATE/slurmctld.log" "$STATE/slurmd.log" >&2 || true
  exit 1
}

stop() {
  local name pid
  for name in slurmd slurmctld munged; do
    if [ -f "$STATE/$name.pid" ]; then
      pid=$(cat "$STATE/$name.pid")
      if kill -0 "$pid" 2>/dev/null; then
        kill "$pid"
        for _ in $(seq 20); do kill -0 "$pid" 2>/dev/null || break; sleep 0.5; done
        log "stopped $name ($pid)"
      fi
      rm -f "$STATE/$name.pid"
    fi
  done
}

case "${1:-}" in
  install) install ;;
  start) start ;;
  stop) stop ;;
  *) echo "usage: tools/slurm.sh install|start|stop" >&2; exit 2 ;;
esac
