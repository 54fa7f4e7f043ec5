#!/usr/bin/env bash
# The raw replay's speed against the run it re-simulates: the emulated Khepera on the wall
# clock at 50 steps/s with faults and a live swap (tests/tests/raw.rs), then its lockstep
# replay. Prints both runs' steps/s and the ratio (docs/raw.md). A figure, not a check.
# Usage: tools/bench/replay-speed.sh   (after `tools/test` has installed what the tests need)
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo test -q -p somnav-tests --test raw -- --exact \
  a_run_on_the_emulated_khepera_with_faults_and_a_swap_is_re_simulated_exactly --nocapture 2>&1 \
  | grep -E "recorded run .* steps/s|test result"
