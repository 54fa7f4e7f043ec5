"""A Python node's report of itself counts as the Rust one does (interfaces/node/src/stats.rs)."""

import unittest

from somnav_ipc.report import PortCount, Report, Spread


class TestReport(unittest.TestCase):
    def test_a_reader_counts_what_it_took_the_steps_it_missed_and_its_deepest_backlog(self):
        c = PortCount("percept", False, 16)
        # Steps 1, 2 in a row (two waiting), then empty, then 5 (3 and 4 never came), 6.
        for s in (1, 2):
            c.took(s)
        c.empty()
        c.took(5)
        c.empty()
        c.took(6)
        self.assertEqual((c.count, c.missed, c.deepest), (4, 2, 2))
        # A step going back (a restart) is no miss.
        c.took(3)
        self.assertEqual(c.missed, 2)

    def test_a_spread_gives_the_median_and_p99_to_one_percent(self):
        h = Spread(0.0)
        for us in range(1, 101):
            h.record(us * 1000)
        h.record(11_000_000_000)  # too long to be a hop
        p50, p99, n = h.second()
        self.assertEqual(n, 100)
        self.assertAlmostEqual(p50, 50.0, delta=0.5)
        self.assertAlmostEqual(p99, 99.0, delta=1.0)
        # A second later, ten of 200 µs: the last second is theirs; the run's 55th of 110 is 55.
        h.roll(1.0)
        for _ in range(10):
            h.record(200_000)
        h.roll(2.0)
        self.assertAlmostEqual(h.second()[0], 200.0, delta=2.0)
        self.assertEqual(h.second()[2], 10)
        self.assertAlmostEqual(h.whole()[0], 55.0, delta=0.6)

    def test_a_report_carries_the_ports_and_the_hops(self):
        r = Report()
        out = r.port("action", True, readers=lambda: 3)
        inp = r.port("percept", False, 16)
        inp.took(7)
        out.sent()
        r.output(40_000, 7)
        s = r.build("", "policy")
        self.assertEqual((s.n_ports, s.step, s.hops), (2, 7, 1))
        self.assertEqual((s.ports[0].count, s.ports[0].readers, s.ports[0].writes), (1, 3, 1))
        self.assertEqual((s.ports[1].count, s.ports[1].buffer), (1, 16))
        self.assertAlmostEqual(s.hop_p50_us, 40.0, delta=0.4)
        self.assertGreater(s.rss_kib, 0)


if __name__ == "__main__":
    unittest.main()
