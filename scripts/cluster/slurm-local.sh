#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, from Debian's packages (slurm-wlm, munge), for
# the tests and for trying `nge evolve --executor slurm` without a cluster.
#
#   scripts/cluster/slurm-local.sh start [DIR]   start munged, slurmctld and slurmd (state in DIR,
#                                                default $NGE_SLURM_DIR or /tmp/nge-slurm); prints
#                                                the environment to use (SLURM_CONF=...)
#   scripts/cluster/slurm-local.sh stop [DIR]    stop what start started (by the pids it wrote)
#   scripts/cluster/slurm-local.sh status [DIR]  sinfo
#
# Settings that work as root in a container: SlurmUser=root, proctrack/linuxproc, task/none,
# no accounting, select/cons_tres with CR_CPU, one node named after the host.
set -euo pipefail
cmd="${1:-}"
dir="$(realpath -m "${2:-${NGE_SLURM_DIR:-/tmp/nge-slurm}}")"
conf="$dir/slurm.conf"
die() { echo "slurm-local.sh: $*" >&2; exit 1; }
for t in munged slurmctld slurmd sbatch sinfo; do
  command -v "$t" >/dev/null || [ -x "/usr/sbin/$t" ] || die "$t not found: run scripts/setup.sh (it installs slurm-wlm and munge)"
done
export PATH="$PATH:/usr/sbin"

start() {
  mkdir -p "$dir"/{state,spool,log,munge}
  chmod 700 "$dir/munge"
  local host cpus mem
  host="$(hostname -s)"
  cpus="$(nproc)"
  mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
  cat > "$conf" <<CONF
ClusterName=nge
SlurmctldHost=$host
SlurmUser=root
SlurmctldPort=${NGE_SLURMCTLD_PORT:-6917}
SlurmdPort=${NGE_SLURMD_PORT:-6918}
AuthType=auth/munge
CryptoType=crypto/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
MinJobAge=300
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=nge Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  if ! pgrep -x munged >/dev/null; then
    mkdir -p /run/munge
    [ -f /etc/munge/munge.key ] || die "no /etc/munge/munge.key: reinstall munge"
    munged --force --pid-file="$dir/munged.pid" --log-file="$dir/munge/munged.log" \
      --seed-file="$dir/munge/munged.seed" || die "munged did not start: see $dir/munge/munged.log"
  fi
  export SLURM_CONF="$conf"
  slurmctld -f "$conf" || die "slurmctld did not start: see $dir/log/slurmctld.log"
  slurmd -f "$conf" || die "slurmd did not start: see $dir/log/slurmd.log"
  for _ in $(seq 1 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
      echo "SLURM_CONF=$conf"
      return 0
    fi
    sleep 0.5
  done
  die "the node did not come up: $(sinfo 2>&1 | tail -2)"
}

stop() {
  for d in slurmd slurmctld munged; do
    local pidfile="$dir/$d.pid"
    [ -f "$pidfile" ] || continue
    local pid; pid="$(cat "$pidfile")"
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
    rm -f "$pidfile"
  done
}

case "$cmd" in
  start) start ;;
  stop) stop ;;
  status) SLURM_CONF="$conf" sinfo ;;
  *) die "usage: slurm-local.sh start|stop|status [DIR]" ;;
esac
