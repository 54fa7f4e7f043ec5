//! The domain contract between somnav's components, and nothing of the runtime: no IPC, no
//! command line, no config parser.
//!
//! Every component (body, sensory map, motor map) is a library that agrees on these few types, so
//! the in-process experiment runner and the multi-process graph pass exactly the same values.

pub mod config;
pub mod input;
pub mod key_line;
pub mod limits;

pub use input::{
    Input, KHEPERA_BEARINGS_DEG, KHEPERA_PLACES_DEG, MAX_SENSORS, PAPER_GROUPS, SENSOR_COUNTS,
    in_paper_space,
};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;

/// Number of elementary movements m of the Motor Map (section 2).
pub const N_ACTIONS: usize = 4;

/// The paper's four elementary movements, each a fixed quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Action {
    /// Turn left in place by the configured angle.
    TurnLeft = 0,
    /// Turn right in place by the configured angle.
    TurnRight = 1,
    /// Drive straight ahead by the configured distance.
    Forward = 2,
    /// Drive backward by the configured distance.
    Backward = 3,
}

impl Action {
    /// All actions in index order, the column order of a Q-value row.
    pub const ALL: [Action; N_ACTIONS] = [
        Action::TurnLeft,
        Action::TurnRight,
        Action::Forward,
        Action::Backward,
    ];

    /// The column of this action in a Q-value row.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The action of a Q-value column; `None` past the last action.
    pub fn from_index(i: usize) -> Option<Action> {
        Self::ALL.get(i).copied()
    }

    /// The turn in the other direction (for turns), `None` for translations.
    pub fn reverse_turn(self) -> Option<Action> {
        match self {
            Action::TurnLeft => Some(Action::TurnRight),
            Action::TurnRight => Some(Action::TurnLeft),
            _ => None,
        }
    }

    /// Whether this move translates the body (and so can collide).
    pub fn translates(self) -> bool {
        matches!(self, Action::Forward | Action::Backward)
    }
}

/// A structural change of a growing sensory map, for whoever keys state by neuron (the Motor
/// Map's Q-rows). Neuron ids are stable: a unit keeps its id while it lives, and a growing map
/// never gives a removed unit's id to another.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MapChange {
    /// Neuron `id` was inserted between `parents`: its Q-values start from theirs.
    Inserted {
        /// The new neuron.
        id: u32,
        /// The neurons it was inserted between.
        parents: [u32; 2],
    },
    /// Neuron `id` was removed: its Q-values go with it.
    Removed {
        /// The removed neuron.
        id: u32,
    },
}

/// A file a user wrote (a world, a config) that cannot be used: where, and what to change.
///
/// Displayed as `path:line: message`, the form editors and terminals turn into a link.
#[derive(Debug, Clone, PartialEq)]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line of the offending item, when known.
    pub line: Option<usize>,
    /// What is wrong and how to fix it.
    pub message: String,
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.path.display(), l, self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

impl std::error::Error for FileError {}

/// The 1-based line of byte offset `byte` in `src` (for turning a parser's span into a line).
pub fn line_of(src: &str, byte: usize) -> usize {
    src.as_bytes()[..byte.min(src.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The independent random streams of one run.
///
/// Each component draws from its own stream, seeded from the run's seed alone, so a component
/// computes the same values whether it lives in this process or in another one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Sensor and motion noise of the simulated world.
    World,
    /// Initial reference vectors of the sensory map.
    MapInit,
    /// Action selection (Boltzmann draws, tie breaks, random policy).
    ActionSelection,
}

impl Stream {
    /// The seed of this stream for a run seeded with `run_seed`.
    pub fn seed(self, run_seed: u64) -> u64 {
        let salt: u64 = match self {
            Stream::World => 0x5eed_0001_7701_d000,
            Stream::MapInit => 0x5eed_0002_3a90_0000,
            Stream::ActionSelection => 0x5eed_0003_ac71_0000,
        };
        splitmix64(splitmix64(run_seed) ^ salt)
    }

    /// The seed of this stream for robot `robot` of a fleet (0 is the first, or the only
    /// one): robot 0's is [`Stream::seed`]'s, so a fleet of one is the run of one robot; each
    /// other robot's noise is a stream of its own.
    pub fn seed_of(self, run_seed: u64, robot: usize) -> u64 {
        match robot {
            0 => self.seed(run_seed),
            k => splitmix64(self.seed(run_seed) ^ (k as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)),
        }
    }
}

/// SplitMix64 finaliser: spreads nearby run seeds into unrelated stream seeds.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_indices_round_trip() {
        for (i, a) in Action::ALL.iter().enumerate() {
            assert_eq!(a.index(), i);
            assert_eq!(Action::from_index(i), Some(*a));
        }
        assert_eq!(Action::from_index(N_ACTIONS), None);
    }

    #[test]
    fn only_translations_translate_and_turns_reverse() {
        assert!(Action::Forward.translates() && Action::Backward.translates());
        assert!(!Action::TurnLeft.translates() && !Action::TurnRight.translates());
        assert_eq!(Action::TurnLeft.reverse_turn(), Some(Action::TurnRight));
        assert_eq!(Action::TurnRight.reverse_turn(), Some(Action::TurnLeft));
        assert_eq!(Action::Forward.reverse_turn(), None);
    }

    #[test]
    fn file_errors_read_as_path_line_message() {
        let e = FileError {
            path: PathBuf::from("a/b.toml"),
            line: Some(3),
            message: "bad".into(),
        };
        assert_eq!(e.to_string(), "a/b.toml:3: bad");
        let e = FileError { line: None, ..e };
        assert_eq!(e.to_string(), "a/b.toml: bad");
        assert_eq!(line_of("a\nb\nc", 0), 1);
        assert_eq!(line_of("a\nb\nc", 2), 2);
        assert_eq!(line_of("a\nb\nc", 99), 3);
    }

    #[test]
    fn splitmix_matches_reference_value() {
        // Reference: the first output of SplitMix64 seeded with 0 is 0xe220a8397b1dcdaf.
        assert_eq!(splitmix64(0), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn streams_are_distinct_and_stable() {
        let s = [
            Stream::World.seed(7),
            Stream::MapInit.seed(7),
            Stream::ActionSelection.seed(7),
        ];
        assert_ne!(s[0], s[1]);
        assert_ne!(s[1], s[2]);
        assert_ne!(s[0], s[2]);
        assert_eq!(Stream::World.seed(7), s[0]);
        assert_ne!(Stream::World.seed(8), s[0]);
    }

    #[test]
    fn robot_zero_has_the_runs_stream_and_each_other_robot_its_own() {
        assert_eq!(Stream::World.seed_of(7, 0), Stream::World.seed(7));
        let seeds: Vec<u64> = (0..8).map(|k| Stream::World.seed_of(7, k)).collect();
        for (i, a) in seeds.iter().enumerate() {
            assert!(seeds[i + 1..].iter().all(|b| b != a), "{seeds:?}");
        }
        assert_eq!(Stream::World.seed_of(7, 3), Stream::World.seed_of(7, 3));
    }
}
