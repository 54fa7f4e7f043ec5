//! One robot's part of the recording: what its frames and decisions left waiting for the next
//! batch, its trail and collision marks, and its counts (its entities: [`Paths`]).

use crate::columns::{ActionRow, FrameRow, MetricRow, Rows};
pub use crate::paths::Paths;

/// Trail points drawn: the robot's last this many positions.
pub const TRAIL_MAX: usize = 3000;
/// Collision marks drawn: the last this many.
pub const COLLISIONS_MAX: usize = 2000;

/// The lone robot's colour, and a fleet's, robot by robot (then again from the first).
const LONE: [u8; 3] = [60, 140, 255];
const PALETTE: [[u8; 3]; 8] = [
    [60, 140, 255],
    [255, 150, 40],
    [90, 200, 90],
    [220, 80, 200],
    [240, 220, 60],
    [60, 210, 220],
    [240, 110, 110],
    [170, 130, 255],
];

/// The frames recorded of one robot, with the first and last of their steps.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Span {
    pub frames: u64,
    pub first: Option<u64>,
    pub last: Option<u64>,
}

impl Span {
    /// Adds the frame of step `s`.
    pub fn take(&mut self, s: u64) {
        self.frames += 1;
        self.first = Some(self.first.map_or(s, |f| f.min(s)));
        self.last = Some(self.last.map_or(s, |l| l.max(s)));
    }

    /// Adds what a later segment holds.
    pub fn join(&mut self, later: &Span) {
        self.frames += later.frames;
        self.first = self.first.or(later.first);
        self.last = later.last.or(self.last);
    }
}

/// One robot's state between messages: its rows waiting, its trail and collision marks,
/// and its counts of frames and decisions recorded and missed.
#[derive(Debug)]
pub struct Track {
    pub paths: Paths,
    pub color: [u8; 3],
    pub frames: Rows<FrameRow>,
    pub actions: Rows<ActionRow>,
    /// A fleet's robot's own metrics (a lone robot's are the graph's, [`crate::Logger`]'s).
    pub metrics: Rows<MetricRow>,
    pub trail: Vec<[f32; 2]>,
    pub collisions: Vec<[f32; 2]>,
    /// New collisions since the marks were last drawn.
    pub new_collisions: bool,
    /// The last step seen of frames and of actions (none before the first).
    pub last_frame: Option<u64>,
    pub last_action: Option<u64>,
    /// The first step whose frame this logger recorded.
    pub first_frame: Option<u64>,
    /// What the recording's earlier segments hold of this robot.
    pub prior: Span,
    /// Frames recorded, and the steps whose frame or decision was missed.
    pub frames_recorded: u64,
    pub frames_missed: u64,
    pub decisions_missed: u64,
}

impl Track {
    /// Robot `k` of a fleet (by its `name`), or the lone robot (`None`).
    pub fn new(k: usize, name: Option<&str>) -> Track {
        Track::at(k, name, false)
    }

    /// The track of robot `k` (`name`; none: the lone robot's), in a world of its own if
    /// `own_world`.
    pub fn at(k: usize, name: Option<&str>, own_world: bool) -> Track {
        let (paths, color) = match name {
            Some(n) if own_world => (Paths::of_own(n), PALETTE[k % PALETTE.len()]),
            Some(n) => (Paths::of(n), PALETTE[k % PALETTE.len()]),
            None => (Paths::lone(), LONE),
        };
        Track {
            paths,
            color,
            frames: Rows::default(),
            actions: Rows::default(),
            metrics: Rows::default(),
            trail: Vec::new(),
            collisions: Vec::new(),
            new_collisions: false,
            last_frame: None,
            last_action: None,
            first_frame: None,
            prior: Span::default(),
            frames_recorded: 0,
            frames_missed: 0,
            decisions_missed: 0,
        }
    }

    /// Goes on after earlier segments that hold `prior` of this robot (their last step:
    /// `last` if they hold none of it).
    pub fn continue_after(&mut self, prior: Span, last: Option<u64>) {
        self.prior = prior;
        self.last_frame = prior.last.or(last);
    }

    /// Frames recorded and missed over every segment, as the launcher counts them: they add
    /// up to the span from the first step recorded to the last.
    pub fn span(&self) -> (u64, u64) {
        let first = self.prior.first.or(self.first_frame);
        let last = self.last_frame.or(self.prior.last).unwrap_or(0);
        let steps = self.prior.frames + self.frames_recorded;
        let span = first.map_or(0, |f| last.saturating_sub(f) + 1);
        (steps, span.saturating_sub(steps))
    }

    /// Takes a frame at `position` (recorded, not a repeat), and its collision if any.
    pub fn mark(&mut self, position: [f32; 2], collided: bool) {
        self.trail.push(position);
        if self.trail.len() > 2 * TRAIL_MAX {
            self.trail.drain(..self.trail.len() - TRAIL_MAX);
        }
        if collided {
            self.collisions.push(position);
            if self.collisions.len() > 2 * COLLISIONS_MAX {
                self.collisions
                    .drain(..self.collisions.len() - COLLISIONS_MAX);
            }
            self.new_collisions = true;
        }
    }

    /// Whether rows wait.
    pub fn rows_waiting(&self) -> usize {
        self.frames.len().max(self.actions.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_robot_keeps_the_old_entities_and_a_fleets_go_below() {
        let lone = Paths::lone();
        assert_eq!(
            (
                lone.robot(),
                lone.heading(),
                lone.trail(),
                lone.collisions()
            ),
            (
                "world/robot".to_string(),
                "world/robot/heading".to_string(),
                "world/trail".to_string(),
                "world/collisions".to_string()
            )
        );
        assert_eq!(lone.series("q/values"), "q/values");
        let a = Paths::of("a");
        assert_eq!(a.robot(), "world/robots/a");
        assert_eq!(a.heading(), "world/robots/a/heading");
        assert_eq!(a.trail(), "world/robots/a/trail");
        assert_eq!(a.collisions(), "world/robots/a/collisions");
        assert_eq!(a.series("sensors/ir/left"), "sensors/ir/left/a");
    }

    #[test]
    fn a_span_counts_the_frames_of_every_segment() {
        let mut s = Span::default();
        for step in [3, 4, 9] {
            s.take(step);
        }
        assert_eq!(
            s,
            Span {
                frames: 3,
                first: Some(3),
                last: Some(9)
            }
        );
        s.join(&Span {
            frames: 2,
            first: Some(20),
            last: Some(21),
        });
        assert_eq!(
            s,
            Span {
                frames: 5,
                first: Some(3),
                last: Some(21)
            }
        );
        // A robot of 5 frames over 3..=21: 14 missed.
        let mut t = Track::new(0, Some("a"));
        t.continue_after(s, None);
        assert_eq!(t.span(), (5, 14));
    }
}
