"""A Python node's report of itself (`ProcStats`, topic `proc_stats`), as the Rust serve loop
sends it (`interfaces/node/src/stats.rs`): a few counters per port, the hop of the step into
the node, its CPU and memory, four times a second, for `somnav top`.
"""

import math
import os
import time

from .payloads import MAX_PORTS, Flag, ProcStats, _put_text

REPORT_EVERY_S = 0.25
LONGEST_HOP_NS = 10_000_000_000
# Log buckets 1 % apart: a percentile to 1 %, as the Rust side's histogram.
_STEP = math.log(1.01)


class PortCount:
    """What went through one port: messages, steps missed between two, the deepest backlog."""

    def __init__(self, topic, writes, buffer=0):
        self.topic, self.writes, self.buffer = topic, writes, buffer
        self.count = self.missed = self.deepest = self.run = 0
        self.last_step = None

    def sent(self):
        self.count += 1

    def took(self, step):
        self.count += 1
        self.run += 1
        self.deepest = max(self.deepest, self.run)
        if step is not None:
            if self.last_step is not None and step > self.last_step + 1:
                self.missed += step - self.last_step - 1
            self.last_step = step

    def empty(self):
        self.run = 0


class Spread:
    """How a duration spreads over the run and over the last whole second (nanoseconds)."""

    def __init__(self, now):
        self.run, self.current, self.last = {}, {}, None
        self.began = now

    def record(self, ns):
        if ns <= 0 or ns > LONGEST_HOP_NS:
            return
        b = int(math.log(ns) / _STEP)
        self.run[b] = self.run.get(b, 0) + 1
        self.current[b] = self.current.get(b, 0) + 1

    def roll(self, now):
        if now - self.began >= 1.0:
            self.last, self.current, self.began = self.current, {}, now

    @staticmethod
    def quantiles(h):
        """(p50 µs, p99 µs, count) of a bucket histogram."""
        n = sum(h.values())
        if n == 0:
            return 0.0, 0.0, 0
        out = []
        for q in (0.5, 0.99):
            rank, seen = max(1, math.ceil(q * n)), 0
            for b in sorted(h):
                seen += h[b]
                if seen >= rank:
                    out.append(math.exp(b * _STEP) / 1000.0)
                    break
        return out[0], out[1], n

    def second(self):
        return Spread.quantiles(self.last if self.last is not None else self.current)

    def whole(self):
        return Spread.quantiles(self.run)


def _rss_kib():
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
    except (OSError, ValueError, IndexError):
        return 0


class Report:
    """A node's counts and the publisher of its reports (opened at the first)."""

    def __init__(self):
        now = time.monotonic()
        self.started = self.next = now
        self.number = self.step = 0
        self.ports = []
        self.hops, self.periods = Spread(now), Spread(now)
        self.last_output = None
        self.wait = "block"
        self.cpu = []  # (monotonic, cpu ns) of the reports of about the last second
        self.out = None

    def port(self, topic, writes, buffer=0, readers=None):
        c = PortCount(topic, writes, buffer)
        self.ports.append((c, readers))
        return c

    def output(self, hop_ns, step):
        now = time.monotonic()
        if hop_ns is not None:
            self.hops.record(hop_ns)
        if self.last_output is not None:
            self.periods.record(int((now - self.last_output) * 1e9))
        self.last_output = now
        if step is not None:
            self.step = max(self.step, step)

    def build(self, host, name):
        now = time.monotonic()
        self.hops.roll(now)
        self.periods.roll(now)
        cpu_ns = time.process_time_ns()
        self.cpu.append((now, cpu_ns))
        while len(self.cpu) > 2 and now - self.cpu[1][0] >= 1.0:
            self.cpu.pop(0)
        t0, c0 = self.cpu[0]
        r = ProcStats(
            number=self.number,
            step=self.step,
            uptime_ms=int((now - self.started) * 1000),
            cpu_ns=cpu_ns,
            rss_kib=_rss_kib(),
            pid=os.getpid(),
            cpu_pct=(cpu_ns - c0) / ((now - t0) * 1e9) * 100.0 if now > t0 else 0.0,
        )
        r.hop_p50_us, r.hop_p99_us, hops_1s = self.hops.second()
        r.hops_1s = hops_1s
        r.run_p50_us, r.run_p99_us, r.hops = self.hops.whole()
        r.period_p50_us, r.period_p99_us, _ = self.periods.second()
        _put_text(r.host, host)
        _put_text(r.name, name)
        _put_text(r.wait, self.wait)
        for slot, (c, readers) in zip(r.ports, self.ports[:MAX_PORTS]):
            _put_text(slot.topic, c.topic)
            slot.writes = Flag.YES if c.writes else Flag.NO
            slot.buffer = 0 if c.writes else c.buffer
            slot.count, slot.missed, slot.deepest = c.count, c.missed, c.deepest
            slot.readers = readers() if readers else 0
        r.n_ports = min(len(self.ports), MAX_PORTS)
        return r

    def due(self):
        return time.monotonic() >= self.next
