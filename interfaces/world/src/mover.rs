//! Obstacles that move, appear or vanish: a world file's `[[mover]]` tables.
//!
//! A mover is a disc or an axis-aligned box that travels along waypoints at a speed in cm per
//! step, back and forth or round, present from the step it appears until the step it
//! vanishes. Where it is at step t is a function of t alone (the step clock), so a lockstep
//! graph, the in-process run and a replay see it in the same place at the same step, and a
//! body restarted at step t finds it where it was.

use crate::geometry::{P2, Segment, V2, Wedge, convex_hull, meets_convex};
use serde::Deserialize;
use somnav_interfaces::limits::{MAX_COORD_CM, MAX_WORLD_PIECES};

/// A `[[mover]]` table as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MoverSpec {
    /// A disc of this radius, cm.
    disc: Option<f64>,
    /// Or a box of this width and height, cm (its sides along the axes).
    #[serde(rename = "box")]
    size: Option<[f64; 2]>,
    /// The waypoints its centre travels through, cm.
    path: Option<Vec<[f64; 2]>>,
    /// Or the one place it stands (an obstacle that only appears or vanishes).
    at: Option<[f64; 2]>,
    /// cm per step along the path.
    speed: Option<f64>,
    /// Round: from the last waypoint back to the first and on; else back and forth.
    #[serde(default)]
    round: bool,
    /// The first step it is there.
    #[serde(default)]
    appears: u64,
    /// The first step it is gone (never, if not given).
    vanishes: Option<u64>,
}

/// A mover's outline, without its place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprint {
    /// A disc of this radius, cm.
    Disc(f64),
    /// A box of these half sizes, cm.
    Box(V2),
}

/// A mover where it is at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A disc.
    Disc {
        /// Centre, cm.
        centre: P2,
        /// Radius, cm.
        radius: f64,
    },
    /// An axis-aligned box.
    Box {
        /// Lower-left corner, cm.
        min: P2,
        /// Upper-right corner, cm.
        max: P2,
    },
}

impl Footprint {
    /// The outline with its centre at `c`.
    pub fn at(&self, c: P2) -> Shape {
        match *self {
            Footprint::Disc(radius) => Shape::Disc { centre: c, radius },
            Footprint::Box(h) => Shape::Box {
                min: c - h,
                max: c + h,
            },
        }
    }
}

impl Shape {
    /// The four sides of a box (none for a disc).
    fn sides(min: &P2, max: &P2) -> [Segment; 4] {
        let c = [*min, P2::new(max.x, min.y), *max, P2::new(min.x, max.y)];
        [0, 1, 2, 3].map(|i| Segment::new(c[i], c[(i + 1) % 4]))
    }

    /// Distance from `q` to the shape (0 inside it).
    pub fn distance_to_point(&self, q: &P2) -> f64 {
        match self {
            Shape::Disc { centre, radius } => ((q - centre).norm() - radius).max(0.0),
            Shape::Box { min, max } => {
                let dx = (min.x - q.x).max(q.x - max.x).max(0.0);
                let dy = (min.y - q.y).max(q.y - max.y).max(0.0);
                dx.hypot(dy)
            }
        }
    }

    /// Distance from segment `s` to the shape (0 if it touches or enters it).
    pub fn distance_to_segment(&self, s: &Segment) -> f64 {
        match self {
            Shape::Disc { centre, radius } => (s.distance_to_point(centre) - radius).max(0.0),
            Shape::Box { min, max } => {
                if self.distance_to_point(&s.a) == 0.0 {
                    return 0.0;
                }
                Shape::sides(min, max)
                    .iter()
                    .map(|e| e.distance_to_segment(s))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }

    /// Distance from the wedge's apex to the nearest point of the shape inside it, if any
    /// (0 with the apex inside the shape: the sensor is covered).
    pub fn seen_by(&self, w: &Wedge) -> Option<f64> {
        match self {
            Shape::Disc { centre, radius } => w.distance_to_disc(centre, *radius),
            Shape::Box { min, max } => {
                if w.apex_in_box(min, max) {
                    return Some(0.0);
                }
                Shape::sides(min, max)
                    .iter()
                    .filter_map(|e| w.distance_to(e))
                    .reduce(f64::min)
            }
        }
    }
}

/// A checked mover: its outline, its route and its time.
#[derive(Debug, Clone, PartialEq)]
pub struct Mover {
    /// The line of its `[[mover]]` table (for errors found later, as the robot's start).
    pub line: usize,
    /// Its outline.
    pub footprint: Footprint,
    /// The route, from the first waypoint; a round one ends where it began.
    route: Vec<P2>,
    /// The distance along the route to each waypoint, from 0.
    marks: Vec<f64>,
    speed: f64,
    round: bool,
    appears: u64,
    vanishes: Option<u64>,
}

impl Mover {
    /// Whether it is there at `step`.
    pub fn present(&self, step: u64) -> bool {
        step >= self.appears && self.vanishes.is_none_or(|v| step < v)
    }

    /// Where its centre is at `step` (present or not): `speed` cm per step along the route
    /// from its first waypoint at the step it appears, turning back at the ends or going
    /// round.
    pub fn centre(&self, step: u64) -> P2 {
        let total = self.marks[self.marks.len() - 1];
        if total == 0.0 {
            return self.route[0];
        }
        let s = self.speed * step.saturating_sub(self.appears) as f64;
        let u = if self.round {
            s % total
        } else {
            // Out and back is one period of twice the route.
            let u = s % (2.0 * total);
            if u > total { 2.0 * total - u } else { u }
        };
        // The leg u falls on: the last waypoint at or before it.
        let i = (self.marks.partition_point(|&m| m <= u).max(1) - 1).min(self.route.len() - 2);
        let leg = self.marks[i + 1] - self.marks[i];
        let f = if leg > 0.0 {
            (u - self.marks[i]) / leg
        } else {
            0.0
        };
        self.route[i] + (self.route[i + 1] - self.route[i]) * f
    }

    /// Its outline at `step`, if it is there.
    pub fn at(&self, step: u64) -> Option<Shape> {
        self.present(step)
            .then(|| self.footprint.at(self.centre(step)))
    }

    /// Checks a `[[mover]]` table: the message says what to change.
    pub(crate) fn build(spec: &MoverSpec, line: usize) -> Result<Mover, String> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite() && x.abs() <= MAX_COORD_CM);
        let footprint = match (spec.disc, spec.size) {
            (Some(r), None) if finite(&[r]) && r > 0.0 => Footprint::Disc(r),
            (None, Some(s)) if finite(&s) && s[0] > 0.0 && s[1] > 0.0 => {
                Footprint::Box(V2::new(s[0] / 2.0, s[1] / 2.0))
            }
            (Some(_), Some(_)) | (None, None) => {
                return Err(
                    "a mover is a disc or a box: give disc = radius or box = [width, height] \
                     (cm), one of them"
                        .into(),
                );
            }
            _ => {
                return Err(
                    "a mover's size must be a number > 0 (cm), finite, within an arena".into(),
                );
            }
        };
        let points: Vec<[f64; 2]> = match (&spec.path, spec.at) {
            (Some(p), None) => p.clone(),
            (None, Some(a)) => vec![a],
            _ => {
                return Err(
                    "a mover needs path = [[x, y], …] (waypoints it travels through) \
                     or at = [x, y] (where it stands), one of them"
                        .into(),
                );
            }
        };
        if points.len() > MAX_WORLD_PIECES {
            return Err(format!(
                "a path of {} waypoints: at most {MAX_WORLD_PIECES}",
                points.len()
            ));
        }
        if !finite(&points.concat()) {
            return Err(
                "a waypoint has a number that is not finite (nan or inf) or beyond \
                 an arena's extent; use plain numbers in cm"
                    .into(),
            );
        }
        if spec.path.is_some() && points.len() < 2 {
            return Err(
                "a path needs two waypoints or more; for an obstacle that stands \
                 still, write at = [x, y]"
                    .into(),
            );
        }
        let speed = match (spec.speed, spec.path.is_some()) {
            (Some(v), true) if v.is_finite() && v > 0.0 && v <= MAX_COORD_CM => v,
            (Some(v), true) => {
                return Err(format!(
                    "speed = {v}: give the cm it travels per step, a number > 0"
                ));
            }
            (None, true) => {
                return Err(
                    "a mover on a path needs speed = cm per step (0.5: half the \
                     robot's step)"
                        .into(),
                );
            }
            (Some(_), false) => {
                return Err(
                    "a mover that stands (at = …) has no speed; give it a path to \
                     move"
                        .into(),
                );
            }
            (None, false) => 0.0,
        };
        if spec.round && spec.path.is_none() {
            return Err("round is for a mover on a path".into());
        }
        if let Some(v) = spec.vanishes
            && v <= spec.appears
        {
            return Err(format!(
                "it vanishes at step {v}, not after it appears (step {}); vanishes must be \
                 later than appears",
                spec.appears
            ));
        }
        let mut route: Vec<P2> = points.iter().map(|a| P2::new(a[0], a[1])).collect();
        if let Some(w) = route.windows(2).find(|w| w[0] == w[1]) {
            return Err(format!(
                "the waypoint ({}, {}) follows itself: remove the repeated one",
                w[0].x, w[0].y
            ));
        }
        if spec.round && route.first() != route.last() {
            route.push(route[0]);
        }
        if route.len() == 1 {
            route.push(route[0]);
        }
        let mut marks = vec![0.0];
        for w in route.windows(2) {
            marks.push(marks[marks.len() - 1] + (w[1] - w[0]).norm());
        }
        Ok(Mover {
            line,
            footprint,
            route,
            marks,
            speed,
            round: spec.round,
            appears: spec.appears,
            vanishes: spec.vanishes,
        })
    }

    /// The first wall piece of `walls` the mover meets anywhere on its route, with where: at
    /// a waypoint, or on the leg after it. A mover moves through the walls' gaps, never
    /// through a wall.
    pub(crate) fn runs_into(&self, walls: &[Segment]) -> Option<(P2, bool)> {
        for (i, w) in self.route.windows(2).enumerate() {
            let start = self.footprint.at(w[0]);
            if walls.iter().any(|s| start.distance_to_segment(s) == 0.0) {
                return Some((w[0], i == 0));
            }
            let leg = Segment::new(w[0], w[1]);
            let hits = match self.footprint {
                Footprint::Disc(r) => walls.iter().any(|s| s.distance_to_segment(&leg) <= r),
                Footprint::Box(h) => {
                    let corners =
                        |c: P2| [c - h, c + V2::new(h.x, -h.y), c + h, c + V2::new(-h.x, h.y)];
                    let hull = convex_hull(&[corners(w[0]), corners(w[1])].concat());
                    walls.iter().any(|s| meets_convex(s, &hull))
                }
            };
            if hits {
                return Some((w[0], false));
            }
        }
        None
    }

    /// Its first waypoint.
    pub fn first(&self) -> P2 {
        self.route[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mover(toml: &str) -> Result<Mover, String> {
        let spec: MoverSpec = toml::from_str(toml).map_err(|e| e.to_string())?;
        Mover::build(&spec, 1)
    }

    fn close(a: P2, x: f64, y: f64) -> bool {
        (a.x - x).abs() < 1e-9 && (a.y - y).abs() < 1e-9
    }

    #[test]
    fn back_and_forth_it_turns_at_the_ends_on_the_step_clock() {
        // An L of 10 + 5 cm at 2 cm per step: the period is 30 cm, 15 steps.
        let m = mover("disc = 1.0\npath = [[0, 0], [10, 0], [10, 5]]\nspeed = 2.0").unwrap();
        assert!(close(m.centre(0), 0.0, 0.0));
        assert!(close(m.centre(3), 6.0, 0.0));
        assert!(close(m.centre(5), 10.0, 0.0));
        assert!(close(m.centre(6), 10.0, 2.0));
        // 16 cm out: 1 cm back from the end (10, 5).
        assert!(close(m.centre(8), 10.0, 4.0));
        // 22 cm: 7 back, on the first leg at x = 8.
        assert!(close(m.centre(11), 8.0, 0.0));
        assert!(close(m.centre(15), 0.0, 0.0));
        assert!(close(m.centre(18), 6.0, 0.0), "the next period, alike");
    }

    #[test]
    fn round_it_goes_back_to_the_first_waypoint_and_on() {
        // A 4 × 3 right triangle, round: 4 + 3 + 5 = 12 cm, at 1.5 cm per step.
        let m = mover("box = [2, 2]\npath = [[0, 0], [4, 0], [4, 3]]\nspeed = 1.5\nround = true")
            .unwrap();
        assert!(close(m.centre(2), 3.0, 0.0));
        assert!(close(m.centre(4), 4.0, 2.0));
        // 9 cm: 2 cm down the hypotenuse from (4, 3), towards (0, 0): (4 − 1.6, 3 − 1.2).
        assert!(close(m.centre(6), 2.4, 1.8));
        assert!(close(m.centre(8), 0.0, 0.0));
        assert_eq!(
            m.at(2),
            Some(Shape::Box {
                min: P2::new(2.0, -1.0),
                max: P2::new(4.0, 1.0)
            })
        );
    }

    #[test]
    fn it_starts_at_its_first_waypoint_when_it_appears_and_is_gone_when_it_vanishes() {
        let m = mover(
            "disc = 1.0\npath = [[0, 0], [10, 0]]\nspeed = 1.0\nappears = 100\nvanishes = 200",
        )
        .unwrap();
        assert_eq!(m.at(99), None);
        assert!(close(m.centre(100), 0.0, 0.0));
        assert!(close(m.centre(104), 4.0, 0.0));
        assert!(m.at(199).is_some());
        assert_eq!(m.at(200), None);
        let still = mover("box = [3, 1]\nat = [5, 5]\nvanishes = 10").unwrap();
        assert!(close(still.centre(7), 5.0, 5.0));
        assert_eq!(still.at(10), None);
    }

    #[test]
    fn a_bad_mover_says_what_to_change() {
        let e = |t: &str| mover(t).unwrap_err();
        assert!(e("disc = 1.0\npath = [[1, 1]]\nspeed = 1.0").contains("two waypoints"));
        assert!(e("disc = 1.0\npath = [[1, 1], [2, 2]]\nspeed = nan").contains("speed = NaN"));
        assert!(e("disc = 1.0\npath = [[1, 1], [2, 2]]").contains("needs speed"));
        assert!(e("disc = 1.0\nat = [1, 1]\nspeed = 1.0").contains("has no speed"));
        assert!(e("disc = 1.0\nbox = [1, 1]\nat = [1, 1]").contains("one of them"));
        assert!(e("disc = -1.0\nat = [1, 1]").contains("> 0"));
        assert!(e("disc = 1.0\nat = [1, 1]\npath = [[1, 1], [2, 2]]").contains("one of them"));
        assert!(e("disc = 1.0\nat = [1, 1]\nappears = 5\nvanishes = 5").contains("later"));
        assert!(e("disc = 1.0\npath = [[1, 1], [1, 1]]\nspeed = 1.0").contains("follows itself"));
        assert!(e("disc = 1.0\nat = [1, nan]").contains("not finite"));
        assert!(e("disc = 1.0\nat = [1, 1]\nround = true").contains("round"));
        assert!(e("disc = 1.0\nat = [1, 1]\nspeed_cm = 1").contains("unknown field"));
    }

    #[test]
    fn shapes_measure_distances_to_points_segments_and_wedges() {
        let b = Shape::Box {
            min: P2::new(0.0, 0.0),
            max: P2::new(4.0, 2.0),
        };
        assert_eq!(b.distance_to_point(&P2::new(2.0, 1.0)), 0.0);
        assert_eq!(b.distance_to_point(&P2::new(7.0, 6.0)), 5.0);
        let s = Segment::new(P2::new(6.0, -5.0), P2::new(6.0, 5.0));
        assert_eq!(b.distance_to_segment(&s), 2.0);
        let inside = Segment::new(P2::new(1.0, 1.0), P2::new(1.5, 1.0));
        assert_eq!(b.distance_to_segment(&inside), 0.0);
        // Seen from (10, 1) looking at −x: its right side, 6 cm away.
        let w = Wedge::new(P2::new(10.0, 1.0), std::f64::consts::PI, 0.3);
        assert!((b.seen_by(&w).unwrap() - 6.0).abs() < 1e-12);
        let d = Shape::Disc {
            centre: P2::new(0.0, 0.0),
            radius: 2.0,
        };
        assert_eq!(d.distance_to_point(&P2::new(3.0, 4.0)), 3.0);
        assert_eq!(d.distance_to_segment(&s), 4.0);
    }

    #[test]
    fn a_route_through_a_wall_is_found_where_it_meets_it() {
        let wall = [Segment::new(P2::new(5.0, -10.0), P2::new(5.0, 10.0))];
        let m = mover("disc = 1.0\npath = [[0, 0], [3, 0], [8, 0]]\nspeed = 1.0").unwrap();
        assert_eq!(m.runs_into(&wall), Some((P2::new(3.0, 0.0), false)));
        // A disc of radius 1 stopping 1.5 cm short passes; a box 4 wide does not.
        let m = mover("disc = 1.0\npath = [[0, 0], [3.5, 0]]\nspeed = 1.0").unwrap();
        assert_eq!(m.runs_into(&wall), None);
        let m = mover("box = [4, 1]\npath = [[0, 0], [3.5, 0]]\nspeed = 1.0").unwrap();
        assert_eq!(m.runs_into(&wall), Some((P2::new(0.0, 0.0), false)));
        let m = mover("box = [4, 1]\nat = [4, 0]").unwrap();
        assert_eq!(m.runs_into(&wall), Some((P2::new(4.0, 0.0), true)));
    }
}
