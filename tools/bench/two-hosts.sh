#!/usr/bin/env bash
# The sim graph split over two hosts on this machine (two iceoryx2 domains, the bridges over
# loopback), as tests/tests/hosts.rs splits it, once over plain TCP and once over mutual TLS
# with the lab's keys (`somnav keys init`), side by side. For each it prints the learner's
# summary line, the bridges' CPU and memory near the end, and the two halves of a step from
# the recording.
# Usage: tools/bench/two-hosts.sh [STEPS=1000] [MODE=lockstep|realtime] [SCHEMES="tcp tls"]
#        (after cargo build --release --workspace; BIN=target/debug for a debug build)
set -euo pipefail
cd "$(dirname "$0")/../.."
steps=${1:-1000}; mode=${2:-lockstep}; schemes=${3:-tcp tls}; bin=${BIN:-target/release}

# One split run over `scheme` (tcp or tls) in a folder of its own.
run_split() {
  local scheme=$1 dir port keys=""
  dir=$(mktemp -d /tmp/somnav-two-hosts.XXXXXX)
  for h in robot learner; do
    printf '[global]\nroot-path = "%s/iox-%s/"\nprefix = "%s_"\n' "$dir" "$h" "$h" > "$dir/iceoryx2-$h.toml"
  done
  if [ "$scheme" = tls ]; then
    "$bin/somnav" keys init "$dir/lab-keys" --hosts robot,learner > /dev/null
    keys="keys = \"$dir/lab-keys\""
  fi
  port=$((20000 + RANDOM % 20000))
  {
    echo "name = \"two-hosts-$$-$scheme\""
    sed "s/^mode = .*/mode = \"$mode\"/" config/sim.toml
    printf '[hosts.robot]\nruns = ["body", "motor"]\nlisten = ["%s/127.0.0.1:%s"]\niceoryx2_config = "%s"\n%s\n' "$scheme" "$port" "$dir/iceoryx2-robot.toml" "$keys"
    printf '[hosts.learner]\nruns = ["sensory-map", "q-learner", "logger"]\nconnect = ["%s/127.0.0.1:%s"]\niceoryx2_config = "%s"\n%s\n' "$scheme" "$port" "$dir/iceoryx2-learner.toml" "$keys"
  } > "$dir/sim.toml"
  "$bin/somnav" run "$dir/sim.toml" --host robot --steps "$steps" --out "$dir/robot" --state-dir "$dir/robot/state" 2> "$dir/robot.err" &
  local robot=$!
  "$bin/somnav" run "$dir/sim.toml" --host learner --steps "$steps" --out "$dir/learner" --state-dir "$dir/learner/state" --record "$dir/run.rrd" 2> "$dir/learner.err" &
  local learner=$!
  # The bridges' CPU time and resident memory once most of the run is done.
  ( sleep "${PS_AFTER_S:-10}"; ps -o pid,rss,time,etime,args -C somnav-bridge | cut -c1-110 > "$dir/bridges.txt" ) &
  wait "$learner" "$robot"
  echo "== $scheme"
  tr '\r' '\n' < "$dir/learner.err" | grep "graph step" || { cat "$dir/learner.err"; exit 1; }
  cat "$dir/bridges.txt" 2>/dev/null || true
  target/rerun-venv/bin/python tools/bench/rrd_latency.py "$dir/run.rrd"
  echo "run folder: $dir"
}

for s in $schemes; do
  run_split "$s"
done
