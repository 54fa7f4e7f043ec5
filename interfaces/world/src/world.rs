//! Worlds as data: the TOML world file, its validation, and the wall segments it builds.
//!
//! A world is an outer wall (a closed polygon), box obstacles, thin walls (polylines) and
//! dead-end pockets, all in cm, plus the robot's start pose. Every error names the file, the
//! line and what to change, because a world file is written by hand.

use crate::geometry::{P2, Segment, V2, cross};
use crate::mover::{Mover, MoverSpec};
use serde::{Deserialize, Serialize};
use somnav_interfaces::limits::{MAX_COORD_CM, MAX_WORLD_PIECES};
use somnav_interfaces::{FileError, line_of};
use std::path::{Path, PathBuf};
use toml::Spanned;

/// A world file that cannot be used, with the place and the fix.
pub type WorldError = FileError;

/// The robot's start pose, as written in the world file.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Centre x, cm.
    pub x: f64,
    /// Centre y, cm.
    pub y: f64,
    /// Heading, degrees counter-clockwise from +x.
    pub heading_deg: f64,
}

/// An axis-aligned box obstacle.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxSpec {
    min: [f64; 2],
    max: [f64; 2],
}

/// A thin wall: an open polyline.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct WallSpec {
    points: Vec<[f64; 2]>,
}

/// A U-shaped dead-end, optionally with a lip narrowing its mouth.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct PocketSpec {
    /// Centre of the mouth, cm.
    at: [f64; 2],
    /// Direction out of the pocket through its mouth, degrees.
    facing_deg: f64,
    /// Inner width, cm.
    width: f64,
    /// Depth from mouth to back wall, cm.
    depth: f64,
    /// How far each side of the mouth is closed, cm (0 = a plain U).
    #[serde(default)]
    lip: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldFile {
    name: String,
    outer: Spanned<Vec<[f64; 2]>>,
    start: Spanned<StartSpec>,
    #[serde(default, rename = "box")]
    boxes: Vec<Spanned<BoxSpec>>,
    #[serde(default, rename = "wall")]
    walls: Vec<Spanned<WallSpec>>,
    #[serde(default, rename = "pocket")]
    pockets: Vec<Spanned<PocketSpec>>,
    #[serde(default, rename = "mover")]
    movers: Vec<Spanned<MoverSpec>>,
}

/// A loaded, validated world: its wall segments and start pose.
#[derive(Debug, Clone)]
pub struct World {
    /// Display name from the file.
    pub name: String,
    /// Where it was loaded from (for error messages further on).
    pub source: PathBuf,
    /// Line of the `[start]` table, for errors about the start pose.
    pub start_line: usize,
    /// The start pose.
    pub start: StartSpec,
    /// The outer boundary polygon, closed (first point repeated last).
    pub outer: Vec<P2>,
    /// Every wall piece: outer boundary, boxes, thin walls, pockets.
    pub segments: Vec<Segment>,
    /// The obstacles that move, appear or vanish, in the file's order (none: a static world).
    pub movers: Vec<Mover>,
    /// Axis-aligned bounds of the outer boundary: (min, max).
    pub bounds: (P2, P2),
}

/// A world as a graph's plan carries it to each process that uses it: the text of its file
/// as it was when the plan was made, and that file's name (for messages). A process builds
/// its [`World`] from the text, so a world file deleted or edited during a run changes
/// nothing, not even for a process restarted later.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldText {
    /// The world file it was read from.
    pub file: PathBuf,
    /// Its text: the outer wall, boxes, walls, pockets and start pose.
    pub toml: String,
}

impl WorldText {
    /// Reads the world file `path`.
    pub fn read(path: &Path) -> Result<WorldText, WorldError> {
        let toml = somnav_interfaces::limits::read_text(
            path,
            "world file",
            "check the path (worlds live in config/worlds/)",
        )?;
        Ok(WorldText {
            file: path.to_path_buf(),
            toml,
        })
    }

    /// The world it holds, checked as its file would be.
    pub fn world(&self) -> Result<World, WorldError> {
        World::parse(&self.toml, &self.file)
    }
}

fn p(a: [f64; 2]) -> P2 {
    P2::new(a[0], a[1])
}

impl World {
    /// Loads and validates a world file.
    pub fn load(path: &Path) -> Result<World, WorldError> {
        WorldText::read(path)?.world()
    }

    /// Parses and validates world-file text; `path` labels the errors.
    pub fn parse(src: &str, path: &Path) -> Result<World, WorldError> {
        let err = |span: Option<std::ops::Range<usize>>, message: String| WorldError {
            path: path.to_path_buf(),
            line: span.map(|s| line_of(src, s.start)),
            message,
        };
        let file: WorldFile =
            toml::from_str(src).map_err(|e| err(e.span(), e.message().to_string()))?;

        // Every number of a world is a length (cm) or an angle (degrees) of an arena.
        let finite = |vals: &[f64], span: std::ops::Range<usize>, what: &str| {
            if vals
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_COORD_CM)
            {
                Ok(())
            } else {
                Err(err(
                    Some(span),
                    format!(
                        "{what} has a number that is not finite (nan or inf) or beyond \
                         ±{MAX_COORD_CM} cm (an arena's extent); use plain numbers in cm"
                    ),
                ))
            }
        };
        let counts = [
            ("outer corners", file.outer.get_ref().len()),
            ("boxes", file.boxes.len()),
            ("walls", file.walls.len()),
            ("pockets", file.pockets.len()),
            ("movers", file.movers.len()),
        ];
        if let Some((what, n)) = counts.iter().find(|(_, n)| *n > MAX_WORLD_PIECES) {
            return Err(err(
                None,
                format!("the world has {n} {what}: at most {MAX_WORLD_PIECES}"),
            ));
        }
        if let Some(w) = file
            .walls
            .iter()
            .find(|w| w.get_ref().points.len() > MAX_WORLD_PIECES)
        {
            return Err(err(
                Some(w.span()),
                format!(
                    "a wall of {} points: at most {MAX_WORLD_PIECES}",
                    w.get_ref().points.len()
                ),
            ));
        }

        // Outer boundary: a closed simple polygon.
        let outer_span = file.outer.span();
        let pts: Vec<[f64; 2]> = file.outer.into_inner();
        finite(&pts.concat(), outer_span.clone(), "outer")?;
        if pts.len() < 4 {
            return Err(err(
                Some(outer_span),
                format!(
                    "outer has {} points; a closed boundary needs at least 3 corners plus the first repeated at the end",
                    pts.len()
                ),
            ));
        }
        let (first, last) = (pts[0], pts[pts.len() - 1]);
        if first != last {
            return Err(err(
                Some(outer_span),
                format!(
                    "the outer boundary is not closed: it ends at {last:?} but starts at {first:?}; repeat the first point at the end"
                ),
            ));
        }
        let outer: Vec<P2> = pts.iter().map(|&a| p(a)).collect();
        let edges: Vec<Segment> = outer.windows(2).map(|w| Segment::new(w[0], w[1])).collect();
        let n = edges.len();
        for i in 0..n {
            for j in i + 1..n {
                let adjacent = j == i + 1 || (i == 0 && j == n - 1);
                if !adjacent && edges[i].intersects(&edges[j]) {
                    return Err(err(
                        Some(outer_span),
                        format!(
                            "the outer boundary crosses itself (edge {} and edge {}); list its corners in order around the arena",
                            i + 1,
                            j + 1
                        ),
                    ));
                }
            }
        }
        if polygon_area(&outer).abs() < 1.0 {
            return Err(err(
                Some(outer_span),
                "the outer boundary encloses no area; give the corners of the arena".into(),
            ));
        }

        let inside = |q: &P2| point_in_polygon(q, &outer);
        let mut segments = edges.clone();

        for b in &file.boxes {
            let (span, b) = (b.span(), b.get_ref());
            finite(&[b.min, b.max].concat(), span.clone(), "box")?;
            if !(b.min[0] < b.max[0] && b.min[1] < b.max[1]) {
                return Err(err(
                    Some(span),
                    format!(
                        "box min {:?} is not below-left of max {:?}; min is the lower-left corner",
                        b.min, b.max
                    ),
                ));
            }
            let c = [
                p(b.min),
                P2::new(b.max[0], b.min[1]),
                p(b.max),
                P2::new(b.min[0], b.max[1]),
            ];
            check_inside(&c, &inside).map_err(|q| {
                err(
                    Some(span.clone()),
                    format!("box corner {q} lies outside the outer wall; move the box inside"),
                )
            })?;
            for i in 0..4 {
                segments.push(Segment::new(c[i], c[(i + 1) % 4]));
            }
        }

        for w in &file.walls {
            let (span, w) = (w.span(), w.get_ref());
            finite(&w.points.concat(), span.clone(), "wall")?;
            if w.points.len() < 2 {
                return Err(err(Some(span), "a wall needs at least two points".into()));
            }
            let pts: Vec<P2> = w.points.iter().map(|&a| p(a)).collect();
            check_inside(&pts, &inside).map_err(|q| {
                err(
                    Some(span.clone()),
                    format!("wall point {q} lies outside the outer wall; move it inside"),
                )
            })?;
            // A piece of no length is no wall: two points in one place (a typo, most likely).
            if let Some(s) = pts.windows(2).find(|s| (s[1] - s[0]).norm() < 1e-9) {
                return Err(err(
                    Some(span),
                    format!(
                        "the wall goes from ({}, {}) to the same point: a wall's pieces need a \
                         length; remove the repeated point",
                        s[0].x, s[0].y
                    ),
                ));
            }
            segments.extend(pts.windows(2).map(|s| Segment::new(s[0], s[1])));
        }

        for k in &file.pockets {
            let (span, k) = (k.span(), *k.get_ref());
            finite(
                &[k.at[0], k.at[1], k.facing_deg, k.width, k.depth, k.lip],
                span.clone(),
                "pocket",
            )?;
            if k.width <= 0.0 || k.depth <= 0.0 {
                return Err(err(
                    Some(span),
                    "a pocket needs width > 0 and depth > 0 (cm)".into(),
                ));
            }
            if k.lip < 0.0 || k.lip >= k.width / 2.0 {
                return Err(err(
                    Some(span),
                    format!(
                        "pocket lip {} must be in [0, width/2 = {}) so the mouth stays open",
                        k.lip,
                        k.width / 2.0
                    ),
                ));
            }
            let pts = pocket_polyline(&k);
            check_inside(&pts, &inside).map_err(|q| {
                err(
                    Some(span.clone()),
                    format!("pocket point {q} lies outside the outer wall; move the pocket inside"),
                )
            })?;
            segments.extend(pts.windows(2).map(|s| Segment::new(s[0], s[1])));
        }

        let start_span = file.start.span();
        let start = *file.start.get_ref();
        finite(
            &[start.x, start.y, start.heading_deg],
            start_span.clone(),
            "start",
        )?;
        if !inside(&P2::new(start.x, start.y)) {
            return Err(err(
                Some(start_span),
                format!(
                    "the start ({}, {}) lies outside the outer wall; put it inside the arena",
                    start.x, start.y
                ),
            ));
        }
        // Inside a box the start is clear of every wall, yet the robot is walled in.
        if let Some(b) = file.boxes.iter().map(|b| b.get_ref()).find(|b| {
            (b.min[0]..=b.max[0]).contains(&start.x) && (b.min[1]..=b.max[1]).contains(&start.y)
        }) {
            return Err(err(
                Some(start_span),
                format!(
                    "the start ({}, {}) lies inside the box {:?}..{:?}; put it in the open arena",
                    start.x, start.y, b.min, b.max
                ),
            ));
        }

        let mut movers = Vec::with_capacity(file.movers.len());
        for m in &file.movers {
            let span = m.span();
            let line = line_of(src, span.start);
            let mover = Mover::build(m.get_ref(), line).map_err(|e| err(Some(span.clone()), e))?;
            let first = mover.first();
            if !inside(&first) {
                return Err(err(
                    Some(span),
                    format!(
                        "the mover starts at ({}, {}), outside the outer wall; move it inside",
                        first.x, first.y
                    ),
                ));
            }
            if let Some((q, at_start)) = mover.runs_into(&segments) {
                let message = if at_start {
                    format!(
                        "the mover starts inside a wall at ({}, {}): its outline overlaps a \
                         wall piece; move its first waypoint clear of every wall",
                        q.x, q.y
                    )
                } else {
                    format!(
                        "the mover's path runs into a wall after the waypoint ({}, {}): a \
                         mover passes walls, never through them; route it clear of every wall \
                         by its size",
                        q.x, q.y
                    )
                };
                return Err(err(Some(span), message));
            }
            // Its place at the first step (1): the robot cannot start under it.
            if let Some(shape) = mover.at(1)
                && shape.distance_to_point(&P2::new(start.x, start.y)) == 0.0
            {
                return Err(err(
                    Some(span),
                    format!(
                        "the mover covers the robot's start ({}, {}) at step 1; move it, or \
                         let it appear later (appears = …)",
                        start.x, start.y
                    ),
                ));
            }
            movers.push(mover);
        }

        let (mut lo, mut hi) = (outer[0], outer[0]);
        for q in &outer {
            lo = P2::new(lo.x.min(q.x), lo.y.min(q.y));
            hi = P2::new(hi.x.max(q.x), hi.y.max(q.y));
        }
        Ok(World {
            name: file.name,
            source: path.to_path_buf(),
            start_line: line_of(src, start_span.start),
            start,
            outer,
            segments,
            movers,
            bounds: (lo, hi),
        })
    }

    /// Distance from `q` to the nearest wall piece.
    pub fn clearance(&self, q: &P2) -> f64 {
        self.segments
            .iter()
            .map(|s| s.distance_to_point(q))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether `q` lies inside the outer boundary.
    pub fn contains(&self, q: &P2) -> bool {
        point_in_polygon(q, &self.outer)
    }
}

fn check_inside(pts: &[P2], inside: &dyn Fn(&P2) -> bool) -> Result<(), String> {
    match pts.iter().find(|q| !inside(q)) {
        Some(q) => Err(format!("({}, {})", q.x, q.y)),
        None => Ok(()),
    }
}

/// The pocket as a polyline: mouth lip, side, back, side, mouth lip.
fn pocket_polyline(k: &PocketSpec) -> Vec<P2> {
    let m = p(k.at);
    let u = crate::geometry::unit(k.facing_deg.to_radians());
    let v = V2::new(-u.y, u.x);
    let h = k.width / 2.0;
    let mut pts = Vec::with_capacity(6);
    if k.lip > 0.0 {
        pts.push(m + v * (h - k.lip));
    }
    pts.push(m + v * h);
    pts.push(m + v * h - u * k.depth);
    pts.push(m - v * h - u * k.depth);
    pts.push(m - v * h);
    if k.lip > 0.0 {
        pts.push(m - v * (h - k.lip));
    }
    pts
}

/// Signed area of a closed polygon (shoelace).
fn polygon_area(pts: &[P2]) -> f64 {
    pts.windows(2)
        .map(|w| cross(&w[0].coords, &w[1].coords))
        .sum::<f64>()
        / 2.0
}

/// Even-odd point-in-polygon test for a closed polygon; points on an edge count as inside.
fn point_in_polygon(q: &P2, pts: &[P2]) -> bool {
    let mut inside = false;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if Segment::new(a, b).distance_to_point(q) < 1e-9 {
            return true;
        }
        if (a.y > q.y) != (b.y > q.y) {
            let x = a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if q.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = r#"
name = "square"
outer = [[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]

[start]
x = 50.0
y = 50.0
heading_deg = 90.0
"#;

    fn parse(s: &str) -> Result<World, WorldError> {
        World::parse(s, Path::new("test.toml"))
    }

    #[test]
    fn square_world_has_four_walls_and_its_start() {
        let w = parse(SQUARE).unwrap();
        assert_eq!(w.segments.len(), 4);
        assert_eq!(w.start_line, 5);
        assert_eq!(w.start.heading_deg, 90.0);
        assert_eq!(w.bounds, (P2::new(0.0, 0.0), P2::new(100.0, 100.0)));
        assert_eq!(w.clearance(&P2::new(50.0, 50.0)), 50.0);
    }

    #[test]
    fn obstacles_add_their_segments() {
        let s = format!(
            "{SQUARE}\n[[box]]\nmin = [10, 10]\nmax = [20, 30]\n\n[[wall]]\npoints = [[60, 0], [60, 20], [70, 20]]\n\n[[pocket]]\nat = [30, 80]\nfacing_deg = 270\nwidth = 10\ndepth = 15\nlip = 2\n"
        );
        let w = parse(&s).unwrap();
        // 4 outer + 4 box + 2 wall + 5 pocket (lip, side, back, side, lip).
        assert_eq!(w.segments.len(), 15);
        // The pocket faces down (-y): mouth at y = 80, back wall at y = 95.
        let back = w.segments[12];
        assert!((back.a.y - 95.0).abs() < 1e-9 && (back.b.y - 95.0).abs() < 1e-9);
        // Mouth narrowed to 10 - 2*2 = 6 cm: lips end at x = 27 and 33.
        let xs: Vec<f64> = [w.segments[10].a.x, w.segments[14].b.x].to_vec();
        assert!((xs[0] - 33.0).abs() < 1e-9 || (xs[0] - 27.0).abs() < 1e-9);
        assert!(((xs[0] - xs[1]).abs() - 6.0).abs() < 1e-9);
    }

    #[test]
    fn unclosed_outer_is_reported_with_its_line() {
        let s = SQUARE.replace("[0, 100], [0, 0]]", "[0, 100]]");
        let e = parse(&s).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(e.message.contains("not closed"), "{e}");
        assert!(e.to_string().starts_with("test.toml:3: "));
    }

    #[test]
    fn self_crossing_outer_is_rejected() {
        let s = SQUARE.replace(
            "[[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]",
            "[[0, 0], [100, 100], [100, 0], [0, 100], [0, 0]]",
        );
        assert!(parse(&s).unwrap_err().message.contains("crosses itself"));
    }

    #[test]
    fn unknown_keys_and_bad_numbers_are_named() {
        let e = parse(&SQUARE.replace("heading_deg", "heading")).unwrap_err();
        assert!(e.message.contains("heading"), "{e}");
        assert!(e.line.is_some());
        let e = parse(&SQUARE.replace("x = 50.0", "x = nan")).unwrap_err();
        assert!(e.message.contains("not finite"), "{e}");
        assert_eq!(e.line, Some(5));
    }

    #[test]
    fn start_outside_and_obstacles_outside_are_rejected() {
        let e = parse(&SQUARE.replace("x = 50.0", "x = 150.0")).unwrap_err();
        assert!(e.message.contains("outside"), "{e}");
        let s = format!("{SQUARE}\n[[box]]\nmin = [90, 90]\nmax = [120, 95]\n");
        let e = parse(&s).unwrap_err();
        assert_eq!(e.line, Some(10));
        assert!(e.message.contains("outside"));
    }

    #[test]
    fn bad_boxes_and_pockets_are_rejected() {
        let s = format!("{SQUARE}\n[[box]]\nmin = [20, 20]\nmax = [10, 30]\n");
        assert!(parse(&s).unwrap_err().message.contains("min"));
        let s = format!(
            "{SQUARE}\n[[pocket]]\nat = [30, 80]\nfacing_deg = 0\nwidth = 10\ndepth = 5\nlip = 5\n"
        );
        assert!(parse(&s).unwrap_err().message.contains("lip"));
    }

    #[test]
    fn movers_are_checked_against_the_walls_and_the_start_at_their_line() {
        let with = |m: &str| {
            parse(&format!(
                "{SQUARE}\n[[box]]\nmin = [60, 10]\nmax = [70, 20]\n\n[[mover]]\n{m}\n"
            ))
        };
        let w = with("disc = 2.0\npath = [[20, 20], [40, 20]]\nspeed = 0.5").unwrap();
        assert_eq!((w.movers.len(), w.movers[0].line), (1, 14));
        assert_eq!(w.segments.len(), 8, "a mover is no wall piece");
        let e = with("disc = 2.0\npath = [[20, 15], [80, 15]]\nspeed = 0.5").unwrap_err();
        assert_eq!(e.line, Some(14));
        assert!(
            e.message
                .contains("runs into a wall after the waypoint (20, 15)"),
            "{e}"
        );
        let e = with("box = [4, 4]\nat = [59, 15]").unwrap_err();
        assert!(e.message.contains("starts inside a wall"), "{e}");
        let e = with("disc = 2.0\nat = [150, 15]").unwrap_err();
        assert!(e.message.contains("outside the outer wall"), "{e}");
        let e = with("disc = 2.0\nat = [51, 50]").unwrap_err();
        assert!(e.message.contains("covers the robot's start"), "{e}");
        // Later, it may appear there: the robot is then inside it, and moves out.
        assert!(with("disc = 2.0\nat = [51, 50]\nappears = 2").is_ok());
        let e = with("disc = 2.0\npath = [[20, 20]]\nspeed = 1").unwrap_err();
        assert_eq!(e.line, Some(14));
        assert!(e.message.contains("two waypoints"), "{e}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let e = World::load(Path::new("/nonexistent/w.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/w.toml"));
        assert!(e.message.contains("config/worlds"));
    }

    #[test]
    fn point_in_polygon_cases() {
        let sq: Vec<P2> = [[0., 0.], [10., 0.], [10., 10.], [0., 10.], [0., 0.]]
            .iter()
            .map(|&a| p(a))
            .collect();
        assert!(point_in_polygon(&P2::new(5.0, 5.0), &sq));
        assert!(point_in_polygon(&P2::new(10.0, 5.0), &sq));
        assert!(!point_in_polygon(&P2::new(11.0, 5.0), &sq));
        assert_eq!(polygon_area(&sq), 100.0);
    }
}
