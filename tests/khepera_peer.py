#!/usr/bin/env python3
"""A Khepera II written apart from the project: a peer for the driver's tests.

It shares no code with somnav (not the Rust protocol crate, not the emulator, not the world
files): its own room, its own ray-cast sensors with the K-Team white-sheet calibration table,
and a position controller like a real robot's — proportional, with an acceleration limit, a
speed limit and a deadband, so it settles a pulse or more short of the target `C` asked for,
as a PID with integer rounding does. It answers `K` (the motion controller's status) unless
`--no-status`, as a robot whose firmware lacks it would.

Usage: khepera_peer.py [--link PATH] [--deadband N] [--no-status] [--speedup K] [--seed S]
Prints `khepera-peer: device /dev/pts/N`, then serves until SIGTERM/SIGINT (the link removed).
"""

import argparse
import math
import os
import random
import select
import signal
import sys
import time
import tty

PULSE_MM = 0.08  # wheel travel per position pulse
WHEEL_BASE_MM = 53.0
RADIUS_MM = 28.0
TICK_S = 0.01  # the controller's period: speeds are pulses per 10 ms
# Sensors 0-7 clockwise from the left: bearing from the heading, degrees (counter-clockwise).
BEARINGS_DEG = [90.0, 45.0, 12.0, -12.0, -45.0, -90.0, -165.0, 165.0]
# (distance mm, reading) — the K-Team manual's white-sheet table; silence past 100 mm.
CURVE = [(0, 1023), (10, 1000), (20, 450), (30, 275), (40, 190), (50, 150), (60, 125),
         (70, 110), (80, 100), (90, 90), (100, 80), (130, 40), (200, 15)]
# A room this project's tests never drive in: 700 x 500 mm, two boxes and a post.
BOXES = [((0, 0), (700, 500)), ((220, 160), (320, 260)), ((460, 300), (540, 380)),
         ((500, 80), (530, 110))]
START = (110.0, 110.0, math.radians(25.0))


def segments():
    out = []
    for (x0, y0), (x1, y1) in BOXES:
        c = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        out += [(c[i], c[(i + 1) % 4]) for i in range(4)]
    return out


SEGMENTS = segments()


def point_segment(px, py, a, b):
    (ax, ay), (bx, by) = a, b
    dx, dy = bx - ax, by - ay
    t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def clearance(x, y):
    return min(point_segment(x, y, a, b) for a, b in SEGMENTS)


def ray(x, y, angle):
    """Distance along a ray to the nearest wall (inf if none)."""
    ux, uy = math.cos(angle), math.sin(angle)
    best = math.inf
    for (ax, ay), (bx, by) in SEGMENTS:
        ex, ey = bx - ax, by - ay
        den = ux * ey - uy * ex
        if abs(den) < 1e-12:
            continue
        t = ((ax - x) * ey - (ay - y) * ex) / den
        s = ((ax - x) * uy - (ay - y) * ux) / den
        if t >= 0 and 0 <= s <= 1:
            best = min(best, t)
    return best


def reading(mm):
    if mm >= CURVE[-1][0]:
        return 5
    for (d0, r0), (d1, r1) in zip(CURVE, CURVE[1:]):
        if mm <= d1:
            return r0 + (r1 - r0) * (mm - d0) / (d1 - d0)
    return 5


class Wheel:
    """One wheel: its counter, its speed now, and what its controller is told."""

    def __init__(self):
        self.counter = 0
        self.speed = 0  # pulses per 10 ms, now
        self.mode = 1  # 0 position, 1 speed
        self.commanded = 0  # speed mode: the speed asked
        self.target = 0  # position mode: the counter to reach

    def error(self):
        return self.target - self.counter if self.mode == 0 else self.commanded - self.speed

    def on_target(self, deadband):
        return self.mode == 0 and abs(self.target - self.counter) <= deadband and self.speed == 0

    def wanted(self, a):
        if self.mode == 1:
            return self.commanded
        err = self.target - self.counter
        if abs(err) <= a.deadband:
            return 0
        # Proportional, truncated to whole pulses, at least one outside the deadband.
        v = int(err * a.kp)
        if v == 0:
            v = 1 if err > 0 else -1
        return max(-a.max_speed, min(a.max_speed, v))


class Robot:
    def __init__(self, a):
        self.a = a
        self.x, self.y, self.h = START
        self.wheels = [Wheel(), Wheel()]
        self.rng = random.Random(a.seed)

    def tick(self):
        """One period of the motion controller."""
        a = self.a
        for w in self.wheels:
            want = w.wanted(a)
            w.speed += max(-a.accel, min(a.accel, want - w.speed))
        dl, dr = (w.speed * PULSE_MM for w in self.wheels)
        turn = (dr - dl) / WHEEL_BASE_MM
        ds = (dl + dr) / 2.0
        mid = self.h + turn / 2.0
        nx, ny = self.x + ds * math.cos(mid), self.y + ds * math.sin(mid)
        if ds != 0 and clearance(nx, ny) < RADIUS_MM:
            # Blocked: the wheels do not turn, the counters stand, the controller keeps pushing.
            return
        self.x, self.y, self.h = nx, ny, self.h + turn
        for w in self.wheels:
            w.counter += w.speed

    def proximity(self):
        out = []
        for b in BEARINGS_DEG:
            d = ray(self.x, self.y, self.h + math.radians(b)) - RADIUS_MM
            r = reading(max(0.0, d)) + self.rng.uniform(-4, 4)
            out.append(int(max(0, min(1023, round(r)))))
        return out

    def answer(self, line):
        parts = line.strip().split(",")
        cmd, args = parts[0].upper(), parts[1:]
        try:
            nums = [int(x) for x in args]
        except ValueError:
            return "z,Protocol error"
        l, r = self.wheels
        if cmd == "B" and not nums:
            return "b,5.02,peer"
        if cmd == "D" and len(nums) == 2:
            for w, v in zip(self.wheels, nums):
                w.mode, w.commanded = 1, max(-127, min(127, v))
            return "d"
        if cmd == "C" and len(nums) == 2:
            for w, v in zip(self.wheels, nums):
                w.mode, w.target = 0, v
            return "c"
        if cmd == "G" and len(nums) == 2:
            for w, v in zip(self.wheels, nums):
                w.counter, w.target = v, v
            return "g"
        if cmd == "H" and not nums:
            return f"h,{l.counter},{r.counter}"
        if cmd == "E" and not nums:
            return f"e,{l.speed},{r.speed}"
        if cmd == "N" and not nums:
            return "n," + ",".join(str(v) for v in self.proximity())
        if cmd == "L" and len(nums) == 2:
            return "l"
        if cmd == "K" and not nums and not self.a.no_status:
            d = self.a.deadband
            return "k," + ",".join(
                f"{int(w.on_target(d))},{w.mode},{w.error()}" for w in self.wheels)
        return "z,Protocol error"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--link")
    p.add_argument("--deadband", type=int, default=1, help="pulses the controller stops short")
    p.add_argument("--kp", type=float, default=0.25, help="proportional gain, per pulse")
    p.add_argument("--accel", type=int, default=4, help="speed change per 10 ms, pulses/10 ms")
    p.add_argument("--max-speed", type=int, default=20, help="position moves, pulses/10 ms")
    p.add_argument("--no-status", action="store_true", help="refuse K")
    p.add_argument("--speedup", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()

    master, slave = os.openpty()
    tty.setraw(slave)
    device = os.ttyname(slave)
    if a.link:
        if os.path.lexists(a.link):
            os.remove(a.link)
        os.symlink(device, a.link)

    def stop(*_):
        if a.link and os.path.lexists(a.link):
            os.remove(a.link)
        sys.exit(0)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(f"khepera-peer: device {device}", flush=True)
    os.write(master, b"\r\nKhepera II peer\r\nBIOS 5.02\r\n")

    robot = Robot(a)
    buf = b""
    clock = time.monotonic()
    owed = 0.0
    while True:
        ready, _, _ = select.select([master], [], [], 0.002)
        now = time.monotonic()
        owed += (now - clock) * a.speedup / TICK_S
        clock = now
        while owed >= 1.0:
            robot.tick()
            owed -= 1.0
        if not ready:
            continue
        try:
            buf += os.read(master, 256)
        except OSError:
            continue
        while True:
            ends = [i for i in (buf.find(b"\n"), buf.find(b"\r")) if i >= 0]
            if not ends:
                break
            i = min(ends)
            line, buf = buf[:i], buf[i + 1:]
            if not line.strip():
                continue
            reply = robot.answer(line.decode("ascii", "replace"))
            os.write(master, (reply + "\r\n").encode())


if __name__ == "__main__":
    main()
