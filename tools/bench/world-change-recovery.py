"""How fast the collision rate recovers after a change of world, from an experiment's
metrics.csv and the runner's messages.

Usage:
  target/release/somnav-experiments run config/experiments/worlds.toml --out DIR 2> DIR/runner.log
  python3 tools/bench/world-change-recovery.py DIR/metrics.csv DIR/runner.log 5000 changed_3 changed_8 ...

For each named condition and seed: collisions per 100 steps over the 1000 steps before the
change (the 100-step windows tiling them) and over the 1000 after, and the recovery — the
first step after the change from which the next 1000 steps collide no more than the 1000
before (steps counted from the change, in hundreds). Seeds whose change the runner reports
refused ("the change of world at step S was refused") are listed, and left out of the means.
"""

import csv
import re
import sys
from collections import defaultdict


def windows(curve, first, last):
    """Mean of the 100-step windows ending at first+99, first+199, ..., last."""
    v = [curve[s] for s in range(first + 99, last + 1, 100)]
    return sum(v) / len(v)


def main():
    metrics, log, at, conditions = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
    curves = defaultdict(dict)
    with open(metrics, newline="") as f:
        for r in csv.DictReader(f):
            if r["step"].isdigit():
                curves[(r["condition"], int(r["seed"]))][int(r["step"])] = float(r["collisions_100"])
    refused = set()
    with open(log) as f:
        for line in f:
            m = re.match(r"(\S+), seed (\d+): the change of world at step (\d+) was refused", line)
            if m and int(m.group(3)) == at:
                refused.add((m.group(1), int(m.group(2))))
    last = max(s for c in curves.values() for s in c)
    for cond in conditions:
        seeds = sorted(s for (c, s) in curves if c == cond)
        rows = []
        for seed in seeds:
            c = curves[(cond, seed)]
            before = windows(c, at - 999, at)
            after = windows(c, at + 1, at + 1000)
            recovery = next(
                (s - at - 1 for s in range(at + 1, last - 998, 100) if windows(c, s, s + 999) <= before),
                None,
            )
            rows.append((seed, before, after, recovery, (cond, seed) in refused))
        applied = [r for r in rows if not r[4]]
        print(f"{cond}: the change applied in {len(applied)} of {len(rows)} seeds"
              + (f" (refused: seeds {', '.join(str(r[0]) for r in rows if r[4])})" if len(applied) < len(rows) else ""))
        for seed, before, after, recovery, no in rows:
            print(f"  seed {seed}: {before:.2f} before, {after:.2f} after, recovered after "
                  f"{'never' if recovery is None else recovery} steps{' (refused)' if no else ''}")
        if applied:
            rec = sorted(r[3] for r in applied if r[3] is not None)
            print(f"  mean {sum(r[1] for r in applied) / len(applied):.2f} before, "
                  f"{sum(r[2] for r in applied) / len(applied):.2f} after; recovery median "
                  f"{rec[len(rec) // 2] if rec else 'never'}, at most {rec[-1] if rec else 'never'} "
                  f"({len(rec)} of {len(applied)} recovered)")


if __name__ == "__main__":
    main()
