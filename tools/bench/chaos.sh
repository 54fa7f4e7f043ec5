#!/usr/bin/env bash
# The long chaos run: the chaos test (tests/tests/chaos.rs) in release over 200 000 lockstep
# steps, printing its figures (kills survived, steps missing, segments, recovery times, step times).
# Usage (from the repository root): tools/bench/chaos.sh [STEPS=200000]
set -euo pipefail
export SOMNAV_CHAOS_STEPS=${1:-200000}
cargo test --release --locked -p somnav-tests --test chaos -- --nocapture 2>&1 | grep -E "^chaos|test result"
