#!/usr/bin/env bash
# How the stock viewer opens a recording in segments: the segments together, and the one
# `run.whole.rrd` the logger writes at a clean stop (or `rerun rrd merge`). Headless, 20 s after
# the start: the viewer's resident memory and a settled screenshot of each (look at them: the
# whole file has the run's layout and `step` timeline, the segments together do not).
# Needs the rerun-sdk venv of .ci/run (target/rerun-venv) and mesa-vulkan-drivers.
# Usage: tools/bench/viewer-open.sh RUN.rrd   (its run.1.rrd ... beside it)
set -euo pipefail
base=$1
dir=$(dirname "$base"); stem=$(basename "$base" .rrd)
venv=${RERUN_VENV:-target/rerun-venv}
viewer=$(ls "$venv"/lib/python3*/site-packages/rerun_sdk/rerun_cli/rerun)
segs=("$base"); n=1
while [ -f "$dir/$stem.$n.rrd" ]; do segs+=("$dir/$stem.$n.rrd"); n=$((n + 1)); done
whole="$dir/$stem.whole.rrd"
[ -f "$whole" ] || "$viewer" rrd merge "${segs[@]}" -o "$whole"
echo "${#segs[@]} segments, $(du -cb "${segs[@]}" | tail -1 | cut -f1) bytes; whole: $(stat -c %s "$whole") bytes"
for what in segments whole; do
    if [ "$what" = segments ]; then files=("${segs[@]}"); else files=("$whole"); fi
    "$viewer" "${files[@]}" --headless --bind 127.0.0.1 --port 9897 --window-size 1600x1000 \
        > /dev/null 2>&1 &
    pid=$!
    sleep 20
    rss=$(awk '/VmRSS/ {print $2 / 1024 " MB"}' "/proc/$pid/status")
    "$venv/bin/python" -c "
from rerun.experimental import ViewerClient
ViewerClient.connect('rerun+http://127.0.0.1:9897/proxy').save_screenshot('$dir/viewer-$what.png')"
    kill "$pid"; wait "$pid" 2>/dev/null || true
    echo "$what: resident $rss, screenshot $dir/viewer-$what.png"
    sleep 1
done
