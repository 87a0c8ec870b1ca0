#!/usr/bin/env bash
# A real local Ray cluster, from the ray package in nge's venv (installed by scripts/setup.sh): a
# head node and one extra worker node process, one CPU each, for the tests and for trying
# `nge evolve --executor ray` without a cluster.
#
#   scripts/cluster/ray-local.sh start [DIR]   start both (pids and logs in DIR, default
#                                              $NGE_RAY_DIR or /tmp/nge-ray); prints RAY_ADDRESS=...
#   scripts/cluster/ray-local.sh stop [DIR]    stop what start started (by the pids it wrote)
#   scripts/cluster/ray-local.sh kill-worker [DIR]   stop the extra worker node only
#
# Each node runs `ray start --block` in the background, so stopping that pid stops the node.
set -euo pipefail
cmd="${1:-}"
dir="$(realpath -m "${2:-${NGE_RAY_DIR:-/tmp/nge-ray}}")"
home="${NGE_HOME:-/opt/nge}"
ray="$home/venv/bin/ray"
port="${NGE_RAY_PORT:-6390}"
die() { echo "ray-local.sh: $*" >&2; exit 1; }
[ -x "$ray" ] || die "$ray not found: run scripts/setup.sh (it installs ray into the venv)"

stop_pid() {
  local f="$dir/$1.pid"
  [ -f "$f" ] || return 0
  local pid; pid="$(cat "$f")"
  kill "$pid" 2>/dev/null || true
  for _ in $(seq 1 80); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
  kill -9 "$pid" 2>/dev/null || true
  rm -f "$f"
}

# started NAME: waits until the node NAME (head or worker) reports that Ray runs, or dies.
started() {
  for _ in $(seq 1 120); do
    grep -q "Ray runtime started" "$dir/$1.log" 2>/dev/null && return 0
    kill -0 "$(cat "$dir/$1.pid")" 2>/dev/null || die "the $1 did not start: $(tail -3 "$dir/$1.log")"
    sleep 0.5
  done
  die "the $1 did not start within a minute: $(tail -3 "$dir/$1.log")"
}

start() {
  mkdir -p "$dir"
  local tmp="$dir/tmp"
  mkdir -p "$tmp"
  RAY_USAGE_STATS_ENABLED=0 "$ray" start --head --block --port="$port" --num-cpus=1 --include-dashboard=false \
    --temp-dir="$tmp" --disable-usage-stats > "$dir/head.log" 2>&1 &
  echo $! > "$dir/head.pid"
  started head
  RAY_USAGE_STATS_ENABLED=0 "$ray" start --block --address="127.0.0.1:$port" --num-cpus=1 \
    --disable-usage-stats > "$dir/worker.log" 2>&1 &
  echo $! > "$dir/worker.pid"
  started worker
  echo "RAY_ADDRESS=127.0.0.1:$port"
}

case "$cmd" in
  start) start ;;
  stop) stop_pid worker; stop_pid head ;;
  kill-worker) stop_pid worker ;;
  *) die "usage: ray-local.sh start|stop|kill-worker [DIR]" ;;
esac
