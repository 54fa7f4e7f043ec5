//! Which process holds the graph's step when no step completes: the launcher keeps the last
//! step number each per-step topic carried (polling readers of one sample each, as a client
//! the ring never waits for) and finds, round the ring, the role that has its input of a step
//! and has not answered it. A stall is then reported by the name of that process, and one
//! with `[processes.<name>] hang_s` is killed and restarted by its policy.
//!
//! Its readers are subscribers like any: a writer waiting for its readers counts them, so the
//! launcher opens them before any process starts and counts them in every per-step writer's
//! readers (`LaunchArgs::progress`).

use somnav_node::payload::{ActionMsg, Percept, SensorFrame, WheelCommand};
use somnav_node::{Inbox, IpcError, Node, Role};

/// The last step of each per-step topic, as the launcher last saw it.
pub struct Progress {
    _node: Node,
    frames: Inbox<SensorFrame>,
    percepts: Inbox<Percept>,
    actions: Inbox<ActionMsg>,
    wheels: Inbox<WheelCommand>,
    /// Frame, percept, action and wheel command: the last step seen of each.
    last: Seen,
}

/// The last step seen on each per-step topic (`None`: nothing yet).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Seen {
    /// The body's frames.
    pub frame: Option<u64>,
    /// The sensory map's percepts.
    pub percept: Option<u64>,
    /// The actions.
    pub action: Option<u64>,
    /// The motor's wheel commands.
    pub wheel: Option<u64>,
}

/// The role that holds a step: it has the input of step `step` and has not answered it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Held {
    /// The role.
    pub role: Role,
    /// The step of the input it holds.
    pub step: u64,
    /// What that input is (`the frame`, `the percept` …), for the message.
    pub input: &'static str,
}

impl Seen {
    /// The first role round the ring whose input is ahead of its output. In lockstep exactly
    /// one role holds the step when the ring stands; in realtime the body goes on sending
    /// frames and the first role that lags is named.
    pub fn held(&self) -> Option<Held> {
        let ahead = |input: Option<u64>, output: Option<u64>| match (input, output) {
            (Some(i), Some(o)) => i > o,
            (Some(_), None) => true,
            _ => false,
        };
        let at = |role, step: Option<u64>, input| step.map(|step| Held { role, step, input });
        if ahead(self.frame, self.percept) {
            return at(Role::SENSORY_MAP, self.frame, "frame");
        }
        if ahead(self.percept, self.action) {
            return at(Role::Q_LEARNER, self.percept, "percept");
        }
        if ahead(self.action, self.wheel) {
            return at(Role::MOTOR, self.action, "action");
        }
        // The body has the command of its last frame's step and sent no next frame.
        match (self.wheel, self.frame) {
            (Some(w), Some(f)) if w >= f => at(Role::BODY, Some(w), "wheel command"),
            _ => None,
        }
    }
}

impl Progress {
    /// Opens the readers, on a client node of its own (`launcher-progress`).
    pub fn open(graph: &str) -> Result<Progress, IpcError> {
        let node = Node::open(graph, "launcher-progress", Role::CLIENT)?;
        Ok(Progress {
            frames: node.reader(1)?,
            percepts: node.reader(1)?,
            actions: node.reader(1)?,
            wheels: node.reader(1)?,
            _node: node,
            last: Seen::default(),
        })
    }

    /// Takes what came since the last look (one sample each: the latest).
    pub fn poll(&mut self) -> Result<Seen, IpcError> {
        fn latest<T: somnav_node::payload::Payload>(
            inbox: &Inbox<T>,
            keep: &mut Option<u64>,
        ) -> Result<(), IpcError> {
            while let Some(m) = inbox.try_recv()? {
                if let Some(s) = m.step() {
                    *keep = Some(s);
                }
            }
            Ok(())
        }
        latest(&self.frames, &mut self.last.frame)?;
        latest(&self.percepts, &mut self.last.percept)?;
        latest(&self.actions, &mut self.last.action)?;
        latest(&self.wheels, &mut self.last.wheel)?;
        Ok(self.last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(f: u64, p: u64, a: u64, w: u64) -> Seen {
        Seen {
            frame: Some(f),
            percept: Some(p),
            action: Some(a),
            wheel: Some(w),
        }
    }

    #[test]
    fn the_role_holding_a_lockstep_step_is_the_one_whose_input_is_ahead() {
        let held = |s: Seen| s.held().map(|h| (h.role, h.step, h.input));
        // Frame 812 sent, the map answered it, the Q-learner did not.
        assert_eq!(
            held(seen(812, 812, 811, 811)),
            Some((Role::Q_LEARNER, 812, "percept"))
        );
        assert_eq!(
            held(seen(812, 811, 811, 811)),
            Some((Role::SENSORY_MAP, 812, "frame"))
        );
        assert_eq!(
            held(seen(812, 812, 812, 811)),
            Some((Role::MOTOR, 812, "action"))
        );
        // The body has the command of step 812 and sent no frame 813.
        assert_eq!(
            held(seen(812, 812, 812, 812)),
            Some((Role::BODY, 812, "wheel command"))
        );
        // The motor has the action of step 813 and sent no command for it.
        assert_eq!(
            held(seen(813, 813, 813, 812)).map(|h| h.0),
            Some(Role::MOTOR)
        );
        assert_eq!(held(Seen::default()), None);
        // A first frame nobody answered: the map holds it.
        let first = Seen {
            frame: Some(1),
            ..Seen::default()
        };
        assert_eq!(held(first), Some((Role::SENSORY_MAP, 1, "frame")));
    }
}
