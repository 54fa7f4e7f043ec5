#!/usr/bin/env bash
# Fuzzing (cargo-fuzz, libFuzzer) of the parsers that read bytes from outside: the Khepera serial
# line (framing + every command and reply), world files, graph configs. Needs the nightly
# toolchain and cargo-fuzz (`cargo install cargo-fuzz`); CI has neither, so this is a tool, not a
# test — the proptests (khepera framing.rs, sim body.rs, somnav graph_config.rs) and the corpus
# test (tests/tests/corpus.rs) are what CI runs.
# Usage (from the repository root): tools/bench/fuzz.sh [SECONDS_PER_TARGET=60]
set -euo pipefail
secs=${1:-60}
cd "$(dirname "$0")/../../fuzz"
# Seeds: the shipped files and the broken-file corpus.
mkdir -p corpus/world_file corpus/graph_config corpus/khepera_line
cp ../config/worlds/* ../tests/corpus/world/* corpus/world_file/ 2>/dev/null || true
cp ../config/*.toml ../tests/corpus/graph/* corpus/graph_config/ 2>/dev/null || true
printf 'b,5.02,5.08\r\nn,1,2,3,4,5,6,7,1023\r\nh,125,-125\r\n' > corpus/khepera_line/replies
printf 'D,5,5\nC,100,-100\nN\nH\nG,0,0\n' > corpus/khepera_line/commands
for t in khepera_line world_file graph_config; do
    cargo +nightly fuzz run "$t" -- -max_total_time="$secs" -rss_limit_mb=2048 2>&1 |
        grep -E "^(Done|#[0-9]+ *DONE)|SUMMARY|panicked|ERROR" || true
    echo "fuzz: $t: ran ${secs} s, $(ls corpus/$t | wc -l) inputs in its corpus, $(ls artifacts/$t 2>/dev/null | wc -l) crashes"
done
