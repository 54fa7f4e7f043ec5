"""The learner's throughput with a fleet (issue 44): the lockstep graph of config/sim-fleet.toml
with N = 1, 2, 4, 8 simulated robots sharing one sensory map and one Q-learner, each run for
STEPS graph steps without a logger, in turn, ROUNDS times. Prints per N the graph's steps/s,
the robots' steps/s (N x the graph's: every robot moves once a step), and the CPU of the whole
graph (the launcher and every process it started, user + system) per robot step and as cores
busy. A figure, not a check (docs/benchmarks.md).

Usage: python3 tools/bench/fleet-throughput.py [STEPS] [ROUNDS]
after: cargo build --release -p somnav -p somnav-sim -p somnav-sensory-map -p somnav-q-learner -p somnav-motor
"""

import os
import re
import resource
import subprocess
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
STEPS = int(sys.argv[1]) if len(sys.argv) > 1 else 5000
ROUNDS = int(sys.argv[2]) if len(sys.argv) > 2 else 2
WORK = os.path.join(ROOT, "target", "bench-fleet")

# config/experiments/fleet.toml's eight starts in world 1; the first four are sim-fleet.toml's.
STARTS = [
    ("a", 10, 10, 30),
    ("b", 70, 8, 135),
    ("c", 40, 52, 270),
    ("d", 8, 32, 0),
    ("e", 30, 40, 300),
    ("f", 50, 25, 90),
    ("g", 70, 52, 225),
    ("h", 30, 6, 0),
]


def config(n):
    """sim-fleet.toml with its first n robots of STARTS."""
    with open(os.path.join(ROOT, "config", "sim-fleet.toml")) as f:
        head = f.read().split("[[fleet]]")[0]
    # The world's path from the config folder's parent, as in sim-fleet.toml.
    head = head.replace('"config/', '"' + os.path.join(ROOT, "config") + "/")
    robots = "".join(
        f'[[fleet]]\nname = "{name}"\nstart = {{ x = {x}.0, y = {y}.0, heading_deg = {h}.0 }}\n\n'
        for name, x, y, h in STARTS[:n]
    )
    path = os.path.join(WORK, f"fleet-{n}.toml")
    with open(path, "w") as f:
        f.write(head + robots)
    return path


def run(n):
    """One run of n robots: (graph steps/s, graph steps, CPU s of the whole graph, wall s)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    out = subprocess.run(
        [
            os.path.join(ROOT, "target", "release", "somnav"),
            "run",
            config(n),
            "--steps",
            str(STEPS),
            "--graph",
            f"bench-fleet-{n}-{os.getpid()}",
            "--state-dir",
            os.path.join(WORK, f"state-{n}"),
            "--no-record",
        ],
        capture_output=True,
        text=True,
    )
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        sys.exit(f"fleet of {n}: somnav run failed:\n{out.stderr[-2000:]}")
    # The launcher's rate: its steps over its time from the first step, to the last.
    m = re.search(r"graph step (\d+) after [\d.]+ s \((\d+) steps/s\)", out.stderr)
    steps, rate = int(m.group(1)), float(m.group(2))
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return rate, steps, cpu, wall


os.makedirs(WORK, exist_ok=True)
print(f"{STEPS} graph steps per run, {ROUNDS} rounds, N in turn; {os.cpu_count()} cores")
print("N  round  graph steps/s  robot steps/s  CPU µs/robot step  cores busy")
for r in range(ROUNDS):
    for n in (1, 2, 4, 8):
        rate, steps, cpu, wall = run(n)
        robot_steps = n * steps
        print(
            f"{n}  {r + 1:>5}  {rate:>13.0f}  {n * rate:>13.0f}"
            f"  {1e6 * cpu / robot_steps:>17.1f}  {cpu / wall:>10.2f}"
        )
