//! The small 2-D geometry the simulator needs: segments, distances, the sensor wedge.
//!
//! Written on nalgebra rather than a collision crate: the world is only line segments and the
//! robot a disc, so a point-to-segment distance and a clip against a cone are all there is.

use nalgebra::{Point2, Vector2};

/// A point of the world plane, in cm.
pub type P2 = Point2<f64>;
/// A direction or displacement in the world plane, in cm.
pub type V2 = Vector2<f64>;

/// 2-D cross product (z of the 3-D one): > 0 when `b` is counter-clockwise of `a`.
pub fn cross(a: &V2, b: &V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// A wall piece: every obstacle in a world is made of these.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// One end.
    pub a: P2,
    /// The other end.
    pub b: P2,
}

impl Segment {
    /// A segment from `a` to `b`.
    pub fn new(a: P2, b: P2) -> Self {
        Segment { a, b }
    }

    /// The point of the segment nearest to `p`.
    pub fn closest_point(&self, p: &P2) -> P2 {
        let d = self.b - self.a;
        let len2 = d.norm_squared();
        if len2 == 0.0 {
            return self.a;
        }
        let t = ((p - self.a).dot(&d) / len2).clamp(0.0, 1.0);
        self.a + d * t
    }

    /// Euclidean distance from `p` to the segment.
    pub fn distance_to_point(&self, p: &P2) -> f64 {
        (p - self.closest_point(p)).norm()
    }

    /// Whether the two segments cross or touch.
    pub fn intersects(&self, o: &Segment) -> bool {
        let d1 = self.b - self.a;
        let d2 = o.b - o.a;
        let o1 = cross(&d1, &(o.a - self.a));
        let o2 = cross(&d1, &(o.b - self.a));
        let o3 = cross(&d2, &(self.a - o.a));
        let o4 = cross(&d2, &(self.b - o.a));
        if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
            && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
        {
            return true;
        }
        // Touching or collinear cases: an end lies on the other segment.
        const EPS: f64 = 1e-12;
        self.distance_to_point(&o.a) <= EPS
            || self.distance_to_point(&o.b) <= EPS
            || o.distance_to_point(&self.a) <= EPS
            || o.distance_to_point(&self.b) <= EPS
    }

    /// Euclidean distance between two segments (0 when they intersect).
    pub fn distance_to_segment(&self, o: &Segment) -> f64 {
        if self.intersects(o) {
            return 0.0;
        }
        self.distance_to_point(&o.a)
            .min(self.distance_to_point(&o.b))
            .min(o.distance_to_point(&self.a))
            .min(o.distance_to_point(&self.b))
    }

    /// The part of this segment inside the cone with apex `c` between the rays along `right`
    /// and `left` (counter-clockwise from `right`, opening < 180°), if any.
    ///
    /// Cyrus–Beck clipping against the two half-planes whose intersection is the cone.
    pub fn clip_to_cone(&self, c: &P2, right: &V2, left: &V2) -> Option<Segment> {
        let d = self.b - self.a;
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        // Inside means cross(right, p - c) >= 0 and cross(p - c, left) >= 0; each is linear in t.
        for (f0, df) in [
            (cross(right, &(self.a - c)), cross(right, &d)),
            (cross(&(self.a - c), left), cross(&d, left)),
        ] {
            // f(t) = f0 + t * df must stay >= 0.
            if df == 0.0 {
                if f0 < 0.0 {
                    return None;
                }
            } else {
                let t = -f0 / df;
                if df > 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        (t0 <= t1).then(|| Segment::new(self.a + d * t0, self.a + d * t1))
    }
}

/// The convex hull of `pts`, counter-clockwise, not closed (Andrew's monotone chain): what a
/// convex outline sweeps as it moves along a straight line is the hull of its two ends.
pub fn convex_hull(pts: &[P2]) -> Vec<P2> {
    let mut p: Vec<P2> = pts.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let turn = |o: &P2, a: &P2, b: &P2| cross(&(a - o), &(b - o));
    let mut hull: Vec<P2> = Vec::with_capacity(2 * p.len());
    for pass in [p.clone(), p.iter().rev().copied().collect()] {
        let floor = hull.len();
        for q in pass {
            while hull.len() >= floor + 2
                && turn(&hull[hull.len() - 2], &hull[hull.len() - 1], &q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Whether segment `s` touches or enters the convex polygon `poly` (counter-clockwise, not
/// closed, as [`convex_hull`] gives it).
pub fn meets_convex(s: &Segment, poly: &[P2]) -> bool {
    let n = poly.len();
    let inside =
        |q: &P2| (0..n).all(|i| cross(&(poly[(i + 1) % n] - poly[i]), &(q - poly[i])) >= 0.0);
    inside(&s.a)
        || inside(&s.b)
        || (0..n).any(|i| s.intersects(&Segment::new(poly[i], poly[(i + 1) % n])))
}

/// Unit vector at `angle` radians from the x axis.
pub fn unit(angle: f64) -> V2 {
    V2::new(angle.cos(), angle.sin())
}

/// A sensor's field of view: the cone with apex `apex` within `half_width` radians of
/// `bearing`. Its two edge directions are computed once, then tested against many segments.
#[derive(Debug, Clone, Copy)]
pub struct Wedge {
    apex: P2,
    right: V2,
    left: V2,
}

impl Wedge {
    /// The wedge at `apex` looking along `bearing` (radians), opening ±`half_width` (< 90°).
    pub fn new(apex: P2, bearing: f64, half_width: f64) -> Wedge {
        Wedge {
            apex,
            right: unit(bearing - half_width),
            left: unit(bearing + half_width),
        }
    }

    /// Distance from the apex to the nearest point of `seg` inside the wedge, if any.
    pub fn distance_to(&self, seg: &Segment) -> Option<f64> {
        seg.clip_to_cone(&self.apex, &self.right, &self.left)
            .map(|part| part.distance_to_point(&self.apex))
    }

    /// Whether the apex lies inside the closed axis-aligned box `min..max`.
    pub fn apex_in_box(&self, min: &P2, max: &P2) -> bool {
        (min.x..=max.x).contains(&self.apex.x) && (min.y..=max.y).contains(&self.apex.y)
    }

    /// Distance from the apex to the nearest point of the disc at `c` of radius `r` inside
    /// the wedge, if any (0 with the apex in the disc). The part of the disc in the cone is
    /// convex: its nearest point is the disc's own nearest (towards the centre) when that
    /// direction is in the cone, else where an edge ray first enters the disc.
    pub fn distance_to_disc(&self, c: &P2, r: f64) -> Option<f64> {
        let to = c - self.apex;
        let d = to.norm();
        if d <= r {
            return Some(0.0);
        }
        if cross(&self.right, &to) >= 0.0 && cross(&to, &self.left) >= 0.0 {
            return Some(d - r);
        }
        [self.right, self.left]
            .iter()
            .filter_map(|u| {
                // |t·u − to|² = r², the smaller root: where the ray enters the disc.
                let b = u.dot(&to);
                let disc = b * b - (d * d - r * r);
                let t = b - disc.max(0.0).sqrt();
                (disc >= 0.0 && t >= 0.0).then_some(t)
            })
            .reduce(f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_6;

    fn p(x: f64, y: f64) -> P2 {
        P2::new(x, y)
    }

    #[test]
    fn point_distance_inside_and_past_the_ends() {
        let s = Segment::new(p(0.0, 0.0), p(10.0, 0.0));
        assert_eq!(s.distance_to_point(&p(5.0, 3.0)), 3.0);
        // Past the b end: distance to the end point, 3-4-5 triangle.
        assert_eq!(s.distance_to_point(&p(13.0, 4.0)), 5.0);
        assert_eq!(s.distance_to_point(&p(-3.0, -4.0)), 5.0);
    }

    #[test]
    fn degenerate_segment_is_a_point() {
        let s = Segment::new(p(1.0, 1.0), p(1.0, 1.0));
        assert_eq!(s.distance_to_point(&p(4.0, 5.0)), 5.0);
    }

    #[test]
    fn segment_distances() {
        let s = Segment::new(p(0.0, 0.0), p(10.0, 0.0));
        assert_eq!(
            s.distance_to_segment(&Segment::new(p(5.0, -1.0), p(5.0, 1.0))),
            0.0
        );
        assert_eq!(
            s.distance_to_segment(&Segment::new(p(2.0, 2.0), p(8.0, 2.0))),
            2.0
        );
        // T-junction touching counts as intersecting.
        assert!(s.intersects(&Segment::new(p(5.0, 0.0), p(5.0, 3.0))));
        // Collinear but apart.
        assert_eq!(
            s.distance_to_segment(&Segment::new(p(12.0, 0.0), p(15.0, 0.0))),
            2.0
        );
    }

    #[test]
    fn wedge_sees_a_wall_straight_ahead_at_its_perpendicular_distance() {
        // Wall x = 4 from y=-10..10, robot at origin facing +x, wedge ±30°.
        let wall = Segment::new(p(4.0, -10.0), p(4.0, 10.0));
        let d = Wedge::new(p(0.0, 0.0), 0.0, FRAC_PI_6)
            .distance_to(&wall)
            .unwrap();
        assert!((d - 4.0).abs() < 1e-12);
    }

    #[test]
    fn wedge_sees_only_its_own_sector() {
        let wall = Segment::new(p(4.0, -10.0), p(4.0, 10.0));
        // Facing +60°: the wedge spans 30..90°, the nearest visible point is at 30°:
        // distance 4 / cos 30° = 4.6188.
        let d = Wedge::new(p(0.0, 0.0), 2.0 * FRAC_PI_6, FRAC_PI_6)
            .distance_to(&wall)
            .unwrap();
        assert!((d - 4.0 / FRAC_PI_6.cos()).abs() < 1e-9, "{d}");
        // Facing backwards: nothing.
        assert!(
            Wedge::new(p(0.0, 0.0), std::f64::consts::PI, FRAC_PI_6)
                .distance_to(&wall)
                .is_none()
        );
    }

    #[test]
    fn wedge_catches_a_thin_wall_tip_that_a_centre_ray_misses() {
        // A thin wall ending 1 cm left of the front ray, 3 cm ahead.
        let tip = Segment::new(p(3.0, 1.0), p(3.0, 10.0));
        let d = Wedge::new(p(0.0, 0.0), 0.0, FRAC_PI_6)
            .distance_to(&tip)
            .unwrap();
        assert!((d - 10.0f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn a_wedge_sees_a_disc_at_its_surface_or_where_an_edge_enters_it() {
        let w = Wedge::new(p(0.0, 0.0), 0.0, FRAC_PI_6);
        // Straight ahead, centre 5 cm, radius 1: its surface at 4.
        assert_eq!(w.distance_to_disc(&p(5.0, 0.0), 1.0), Some(4.0));
        // Centre at 45° (outside the ±30° cone), 4√2 away, radius 2.5: the upper edge ray
        // (30°) enters it first. u·to = 4√2 cos 15° = 5.4641, d² − r² = 32 − 6.25 = 25.75,
        // t = 5.4641 − √(29.8564 − 25.75) = 5.4641 − 2.0264 = 3.4377.
        let t = w.distance_to_disc(&p(4.0, 4.0), 2.5).unwrap();
        let b = 32f64.sqrt() * (FRAC_PI_6 / 2.0).cos();
        assert!((t - (b - (b * b - 25.75).sqrt())).abs() < 1e-12, "{t}");
        assert!((t - 3.4377).abs() < 1e-4, "{t}");
        // Radius 1 there: no edge ray reaches it (its nearest direction is 45°, 15° off).
        assert_eq!(w.distance_to_disc(&p(4.0, 4.0), 1.0), None);
        // Behind, or with the apex inside.
        assert_eq!(w.distance_to_disc(&p(-5.0, 0.0), 1.0), None);
        assert_eq!(w.distance_to_disc(&p(0.5, 0.0), 1.0), Some(0.0));
        assert!(w.apex_in_box(&p(-1.0, -1.0), &p(1.0, 1.0)));
        assert!(!w.apex_in_box(&p(1.0, -1.0), &p(2.0, 1.0)));
    }

    #[test]
    fn the_hull_of_a_swept_box_and_what_meets_it() {
        // A 2 × 2 box from (0, 0) moved by (4, 2): a hexagon.
        let corners = [
            (0., 0.),
            (2., 0.),
            (2., 2.),
            (0., 2.),
            (4., 2.),
            (6., 2.),
            (6., 4.),
            (4., 4.),
        ];
        let hull = convex_hull(&corners.map(|(x, y)| p(x, y)));
        assert_eq!(
            hull,
            [(0., 0.), (2., 0.), (6., 2.), (6., 4.), (4., 4.), (0., 2.)].map(|(x, y)| p(x, y))
        );
        // Inside, crossing an edge, clear of it (the corner cut off, (4, 0)-(6, 0)).
        assert!(meets_convex(&Segment::new(p(3.0, 2.0), p(3.5, 2.5)), &hull));
        assert!(meets_convex(
            &Segment::new(p(3.0, -1.0), p(3.0, 5.0)),
            &hull
        ));
        assert!(!meets_convex(
            &Segment::new(p(4.0, 0.0), p(6.0, 0.0)),
            &hull
        ));
        assert!(!meets_convex(
            &Segment::new(p(4.5, 0.5), p(6.0, 1.0)),
            &hull
        ));
    }

    #[test]
    fn wedge_clips_a_segment_crossing_its_edge() {
        // Segment y = 2 from x = -5..5 seen from the origin facing +y (90°): wedge 60..120°.
        // Its visible part is x in [-2/tan60, 2/tan60]; the nearest point is (0, 2).
        let s = Segment::new(p(-5.0, 2.0), p(5.0, 2.0));
        let part = s
            .clip_to_cone(&p(0.0, 0.0), &unit(FRAC_PI_6 * 2.0), &unit(FRAC_PI_6 * 4.0))
            .unwrap();
        let half = 2.0 / (FRAC_PI_6 * 2.0).tan();
        let (lo, hi) = (part.a.x.min(part.b.x), part.a.x.max(part.b.x));
        assert!((lo + half).abs() < 1e-9 && (hi - half).abs() < 1e-9);
        assert!((part.distance_to_point(&p(0.0, 0.0)) - 2.0).abs() < 1e-12);
    }
}
