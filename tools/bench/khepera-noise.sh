#!/usr/bin/env bash
# The Khepera graph over a noisy serial link: steps/s and faults reported at 0 / 5 / 20 %
# garbled and 0 / 5 / 20 % dropped replies (the emulator's --garbage / --drop, replies 5 ms
# late), on the emulator's wall clock (--speedup 1, realtime at 20 steps/s: a real robot's pace).
# Usage (from the repository root): tools/bench/khepera-noise.sh [STEPS=200]
set -euo pipefail
steps=${1:-200}
cargo build --release --locked --quiet --bins
bin=target/release
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
sed "s#port = \"/tmp/somnav-khepera\"#port = \"$work/tty\"#; s#config/worlds/#$PWD/config/worlds/#" \
    config/khepera.toml > "$work/khepera.toml"
printf "%-8s %10s %12s %10s %12s\n" noise steps "steps/s" faults reconnects
for p in 0 0.05 0.2; do
    "$bin/somnav-khepera-emu" --link "$work/tty" --garbage "$p" --drop "$p" --delay-ms 5 \
        --seed 3 > "$work/emu.out" &
    emu=$!
    sleep 0.5
    "$bin/somnav" run "$work/khepera.toml" --steps "$steps" --no-record --out "$work" \
        --state-dir "$work/state-$p" --graph "noise-$$" 2> "$work/err" || true
    kill "$emu"; wait "$emu" 2>/dev/null || true
    tr '\r' '\n' < "$work/err" > "$work/err.txt"
    line=$(grep -E "^somnav: graph step" "$work/err.txt" | tail -1)
    done_steps=$(sed -E 's/.*graph step ([0-9]+).*/\1/' <<< "$line")
    rate=$(sed -E 's/.*\(([0-9.]+) steps\/s\).*/\1/' <<< "$line")
    faults=$(grep -c "^somnav-khepera: " "$work/err.txt" || true)
    reconnects=$(grep -c "reconnecting" "$work/err.txt" || true)
    printf "%-8s %10s %12s %10s %12s\n" "$p" "$done_steps" "$rate" "$faults" "$reconnects"
done
