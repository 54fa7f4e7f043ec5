//! A uniform grid over the world that lists, per cell, the wall pieces a robot there can touch
//! or see: the sensors and the collision test look at a handful of segments, not all of them.

use somnav_world::geometry::{P2, Segment};

/// Cell side, cm: about the sensing reach, so a query cell lists few segments.
const CELL: f64 = 4.0;

/// Per-cell lists of segment indices within `reach` of any point of the cell.
#[derive(Debug, Clone)]
pub struct SegmentGrid {
    origin: P2,
    cols: usize,
    rows: usize,
    /// For each cell, the segments near it (copied, for locality).
    cells: Vec<Vec<Segment>>,
}

impl SegmentGrid {
    /// Builds the grid over `bounds` for queries that need every segment within `reach`. Each
    /// segment is tested only against the cells its box, grown by `reach`, overlaps: the
    /// build takes time linear in the segments (a world of 99 904 short walls took hours when
    /// every cell tested every segment), and each cell lists its segments in their order.
    pub fn build(segments: &[Segment], bounds: (P2, P2), reach: f64) -> SegmentGrid {
        let (lo, hi) = bounds;
        let cols = (((hi.x - lo.x) / CELL).ceil() as usize).max(1);
        let rows = (((hi.y - lo.y) / CELL).ceil() as usize).max(1);
        let mut cells: Vec<Vec<Segment>> = vec![Vec::new(); cols * rows];
        // The cells a coordinate range covers, clamped to the grid.
        let span = |from: f64, to: f64, origin: f64, n: usize| {
            let first = ((from - origin) / CELL).floor().max(0.0) as usize;
            let last = (((to - origin) / CELL).floor().max(0.0) as usize).min(n - 1);
            first..=last
        };
        for s in segments {
            let (x0, x1) = (s.a.x.min(s.b.x) - reach, s.a.x.max(s.b.x) + reach);
            let (y0, y1) = (s.a.y.min(s.b.y) - reach, s.a.y.max(s.b.y) + reach);
            for r in span(y0, y1, lo.y, rows) {
                for c in span(x0, x1, lo.x, cols) {
                    let min = P2::new(lo.x + c as f64 * CELL, lo.y + r as f64 * CELL);
                    let max = P2::new(min.x + CELL, min.y + CELL);
                    if segment_rect_distance(s, &min, &max) <= reach {
                        cells[r * cols + c].push(*s);
                    }
                }
            }
        }
        SegmentGrid {
            origin: lo,
            cols,
            rows,
            cells,
        }
    }

    /// The segments within reach of `p`; all of them if `p` lies outside the grid.
    pub fn near<'a>(&'a self, p: &P2, all: &'a [Segment]) -> &'a [Segment] {
        let c = ((p.x - self.origin.x) / CELL).floor();
        let r = ((p.y - self.origin.y) / CELL).floor();
        if c < 0.0 || r < 0.0 || c as usize >= self.cols || r as usize >= self.rows {
            return all;
        }
        &self.cells[r as usize * self.cols + c as usize]
    }
}

/// Distance from a segment to an axis-aligned rectangle (0 if it touches or enters it).
fn segment_rect_distance(s: &Segment, min: &P2, max: &P2) -> f64 {
    let inside = |p: &P2| p.x >= min.x && p.x <= max.x && p.y >= min.y && p.y <= max.y;
    if inside(&s.a) || inside(&s.b) {
        return 0.0;
    }
    let corners = [*min, P2::new(max.x, min.y), *max, P2::new(min.x, max.y)];
    (0..4)
        .map(|i| s.distance_to_segment(&Segment::new(corners[i], corners[(i + 1) % 4])))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_distance_cases() {
        let (min, max) = (P2::new(0.0, 0.0), P2::new(4.0, 4.0));
        let far = Segment::new(P2::new(10.0, 0.0), P2::new(10.0, 4.0));
        assert_eq!(segment_rect_distance(&far, &min, &max), 6.0);
        let through = Segment::new(P2::new(-1.0, 2.0), P2::new(5.0, 2.0));
        assert_eq!(segment_rect_distance(&through, &min, &max), 0.0);
    }

    #[test]
    fn grid_lists_exactly_the_reachable_segments() {
        let segs = vec![
            Segment::new(P2::new(0.0, 0.0), P2::new(100.0, 0.0)),
            Segment::new(P2::new(0.0, 50.0), P2::new(100.0, 50.0)),
        ];
        let g = SegmentGrid::build(&segs, (P2::new(0.0, 0.0), P2::new(100.0, 100.0)), 8.0);
        // Cell containing (10, 2): within 8 of y = 0 but not of y = 50.
        assert_eq!(g.near(&P2::new(10.0, 2.0), &segs), &segs[..1]);
        // Cell (row 11: y 44..48) is within 8 of y = 50 only.
        assert_eq!(g.near(&P2::new(10.0, 45.0), &segs), &segs[1..]);
        assert!(g.near(&P2::new(10.0, 25.0), &segs).is_empty());
        // Outside the grid: everything.
        assert_eq!(g.near(&P2::new(-5.0, 2.0), &segs).len(), 2);
    }

    #[test]
    fn each_cell_lists_what_testing_every_segment_against_it_lists() {
        // Walls of every length and slant, some beyond the bounds, against the plain build.
        let mut x = 7u64;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) as f64 / (1u64 << 31) as f64
        };
        let segs: Vec<Segment> = (0..300)
            .map(|_| {
                let a = P2::new(next() * 140.0 - 20.0, next() * 140.0 - 20.0);
                let len = if next() < 0.8 {
                    next() * 6.0
                } else {
                    next() * 120.0
                };
                Segment::new(a, a + somnav_world::geometry::unit(next() * 6.3) * len)
            })
            .collect();
        let (lo, hi, reach) = (P2::new(0.0, 0.0), P2::new(100.0, 100.0), 8.75);
        let g = SegmentGrid::build(&segs, (lo, hi), reach);
        for r in 0..g.rows {
            for c in 0..g.cols {
                let min = P2::new(c as f64 * CELL, r as f64 * CELL);
                let max = P2::new(min.x + CELL, min.y + CELL);
                let want: Vec<Segment> = segs
                    .iter()
                    .filter(|s| segment_rect_distance(s, &min, &max) <= reach)
                    .copied()
                    .collect();
                assert_eq!(g.cells[r * g.cols + c], want, "cell ({c}, {r})");
            }
        }
    }

    #[test]
    fn every_segment_within_reach_of_a_point_is_listed() {
        // Brute-force check over a lattice of points against a fan of segments.
        let segs: Vec<Segment> = (0..20)
            .map(|i| {
                let a = i as f64 * 0.31;
                let c = P2::new(50.0, 50.0);
                Segment::new(c, c + somnav_world::geometry::unit(a) * 40.0)
            })
            .collect();
        let reach = 8.75;
        let g = SegmentGrid::build(&segs, (P2::new(0.0, 0.0), P2::new(100.0, 100.0)), reach);
        for xi in 0..50 {
            for yi in 0..50 {
                let p = P2::new(xi as f64 * 2.0 + 0.3, yi as f64 * 2.0 + 0.7);
                let near = g.near(&p, &segs);
                for s in &segs {
                    if s.distance_to_point(&p) <= reach {
                        assert!(near.contains(s), "missing segment at {p:?}");
                    }
                }
            }
        }
    }
}
