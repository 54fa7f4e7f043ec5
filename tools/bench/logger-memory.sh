#!/usr/bin/env bash
# The logger's (and the launcher's) resident memory over a long lockstep run with recording:
# VmRSS from /proc every 3 s, with the graph's step from `somnav status`.
# Usage (from the repository root, after `cargo build --release --workspace`):
#   tools/bench/logger-memory.sh [STEPS=1000000] [OUT=/tmp/somnav-logger-memory]
set -euo pipefail
steps=${1:-1000000}
out=${2:-/tmp/somnav-logger-memory}
bin=target/release
graph=mem$$
rm -rf "$out"; mkdir -p "$out"
"$bin/somnav" run config/sim.toml --steps "$steps" --graph "$graph" --record "$out/run.rrd" \
  --state-dir "$out/state" --out "$out" 2> "$out/stderr" &
pid=$!
while kill -0 "$pid" 2>/dev/null; do
  step=$("$bin/somnav" status --graph "$graph" 2>/dev/null | grep -o "  step [0-9]*" | grep -o "[0-9]*" || true)
  lp=$(pgrep -f "somnav-logger .*--graph $graph" | head -1 || true)
  lr=$(awk '/VmRSS/ {print $2}' "/proc/$lp/status" 2>/dev/null || true)
  ar=$(awk '/VmRSS/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
  echo "step=${step:-} logger_rss_kb=${lr:-} launcher_rss_kb=${ar:-}" | tee -a "$out/mem.log"
  sleep 3
done
wait "$pid"
tr '\r' '\n' < "$out/stderr" | grep "^somnav:" | tail -3
ls -l "$out/run.rrd"
