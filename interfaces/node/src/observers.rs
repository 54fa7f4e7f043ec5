//! The observers' declarations (the logger's, the recorder's), kept beside the topology
//! rather than in their crates: the launcher registers them without compiling the Rerun SDK
//! or the recorder's taps (the costliest crates of a build). Each observer's own test holds
//! its declaration to its `Keys` type.

use crate::declare::{Declaration, Place, Watch, run_keys};
use crate::payload::{
    ActionMsg, Event, LiveChange, LoggerStats, MapSnapshot, Payload, SensorFrame,
};
use crate::role::Role;

/// The logger's declaration, kept here because the launcher does not link the logger (only
/// the logger compiles the Rerun SDK); the logger's own test holds it to its `Keys` type.
pub const LOGGER: Declaration = Declaration {
    role: Role::LOGGER,
    body: None,
    keys: || {
        vec![
            "world",
            "logger",
            "learning",
            "motor",
            run_keys::RRD,
            run_keys::VIEWER,
            crate::declare::WORLD_TEXTS,
            "fleet",
        ]
    },
    live: &[],
    reads: || {
        vec![
            SensorFrame::TOPIC,
            ActionMsg::TOPIC,
            MapSnapshot::TOPIC,
            Event::TOPIC,
            LiveChange::TOPIC,
        ]
    },
    writes: || vec![LoggerStats::TOPIC],
    // Best effort: on a busy machine the control loop gets the CPU first.
    place: Place::Observer(Watch {
        rank: 1,
        on: &[run_keys::RRD, run_keys::VIEWER],
        beside: None,
        nice: 10,
    }),
};

/// The recorder's declaration, kept here because the launcher need not compile the recorder
/// (its taps are the costliest crate of the README's build); the recorder's own test holds
/// it to its `Keys` type.
pub const RECORDER: Declaration = Declaration {
    role: Role::RECORDER,
    body: None,
    keys: || vec!["seed", run_keys::RAW_DIR, run_keys::CONFIG_TEXT],
    live: &[],
    // Every message of the graph, raw.
    reads: crate::topology::pubsub,
    writes: Vec::new,
    // Started first and stopped last: it records every other process's start and last words,
    // on the host of the logger (the observers' host). Not niced: its work is a copy per
    // message (no encoding), and a raw recording is worth little with holes (niced on a
    // loaded machine, it lost a third of the percepts of a lockstep graph).
    place: Place::Observer(Watch {
        rank: 0,
        on: &[run_keys::RAW_DIR],
        beside: Some(Role::LOGGER),
        nice: 0,
    }),
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::BodyKind;

    #[test]
    fn an_observer_plays_its_role_whatever_the_body() {
        assert!(LOGGER.plays(Role::LOGGER, BodyKind::KHEPERA));
        assert!(!LOGGER.plays(Role::MOTOR, BodyKind::SIM));
        assert!(RECORDER.plays(Role::RECORDER, BodyKind::SIM));
        // The recorder reads every publish-subscribe topic of the table, and writes none.
        assert_eq!((RECORDER.reads)(), crate::topology::pubsub());
        assert!((RECORDER.writes)().is_empty());
    }
}
