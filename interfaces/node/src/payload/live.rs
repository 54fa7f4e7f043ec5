//! A live change of a parameter on its way: asked by `somnav set` / `somnav get` (a client),
//! ordered by the launcher of the asker's host, acknowledged by each process that owns the
//! key. One publish-subscribe topic carries all of it, so it crosses hosts as any topic does,
//! and a raw recording keeps every change with the step each owner applied it from.

use super::{Flag, Payload, put_text, text_of};
use iceoryx2::prelude::ZeroCopySend;

/// Bytes of a key (`sensory_map.neural_gas.eta`).
pub const LIVE_KEY: usize = 64;
/// Bytes of a value, as JSON text (a schedule table fits).
pub const LIVE_VALUE: usize = 192;
/// Bytes of a refusal, an answer or a value's origin.
pub const LIVE_TEXT: usize = 256;

/// What a [`LiveChange`] message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
#[repr(C)]
pub struct LiveKind(pub u32);

impl LiveKind {
    /// `somnav set`: `key` is to be `value` from step `at` (0: as soon as may be).
    pub const SET: LiveKind = LiveKind(1);
    /// `somnav get`: the live keys' values (those under `key`; every one when it is empty).
    pub const GET: LiveKind = LiveKind(2);
    /// The launcher's order to the owners: from step `at`, `key` is `value`.
    pub const ORDER: LiveKind = LiveKind(3);
    /// An owner took an order for a later step (`step`: the one it applies it from).
    pub const QUEUED: LiveKind = LiveKind(4);
    /// An owner applied an order from step `step` (its learning step `from`).
    pub const APPLIED: LiveKind = LiveKind(5);
    /// An owner refused an order (`text`: why).
    pub const REFUSED: LiveKind = LiveKind(6);
    /// One key's value in answer to a GET (`text`: where the value came from).
    pub const VALUE: LiveKind = LiveKind(7);
    /// The launcher's answer to a SET or a GET (`done`, `step`, `text`); a GET's comes after
    /// its `count` VALUEs.
    pub const ANSWER: LiveKind = LiveKind(8);
    /// A client asks its launcher for the checkpoints now (`somnav top`'s `c`); that launcher
    /// passes it on to the others (`to_pid` 0), and each asks its own processes.
    pub const CHECKPOINT: LiveKind = LiveKind(9);

    /// Its name, for the raw recording's columns and messages.
    pub fn name(self) -> &'static str {
        match self {
            LiveKind::SET => "set",
            LiveKind::GET => "get",
            LiveKind::ORDER => "order",
            LiveKind::QUEUED => "queued",
            LiveKind::APPLIED => "applied",
            LiveKind::REFUSED => "refused",
            LiveKind::VALUE => "value",
            LiveKind::ANSWER => "answer",
            LiveKind::CHECKPOINT => "checkpoint",
            _ => "unknown",
        }
    }
}

/// One message of a live change (see [`LiveKind`] for what each field means in each).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::LiveChange@13")]
#[repr(C)]
pub struct LiveChange {
    /// The ask's id (the asking pid << 32 | its count); every message about it carries it.
    pub id: u64,
    /// The first step that runs with the value (SET: 0 asks for the next step that may).
    pub at: u64,
    /// QUEUED / APPLIED: the step the owner applies it from; ANSWER: the graph's step.
    pub step: u64,
    /// APPLIED: the owner's learning step then (where a schedule set live starts).
    pub from: u64,
    /// What the message is.
    pub kind: LiveKind,
    /// ANSWER: whether the change was taken (or the GET answered).
    pub done: Flag,
    /// The asking process (every message about the ask keeps it).
    pub from_pid: u32,
    /// SET, GET: the launcher asked (of this host: a launcher answers only its own pid's).
    pub to_pid: u32,
    /// ORDER: how many processes own the key; ANSWER to a GET: the VALUEs sent before it;
    /// ANSWER to a SET: how many owners did not answer in time (not a refusal: the change
    /// may still apply).
    pub count: u32,
    /// The asker's host (SET, GET; empty on one host); the writer's host otherwise.
    pub host: [u8; 16],
    /// The writer: a role (`q-learner`), `launcher`, or `somnav set`.
    pub who: [u8; 16],
    /// The config's dotted key, NUL-padded UTF-8.
    pub key: [u8; LIVE_KEY],
    /// The value as JSON text, NUL-padded UTF-8.
    pub value: [u8; LIVE_VALUE],
    /// Why (REFUSED), what happened (ANSWER), or where the value came from (VALUE).
    pub text: [u8; LIVE_TEXT],
}

impl LiveChange {
    /// A message of `kind` about ask `id`, written by `who` on `host`.
    pub fn new(kind: LiveKind, id: u64, who: &str, host: &str) -> LiveChange {
        let mut m = LiveChange {
            id,
            at: 0,
            step: 0,
            from: 0,
            kind,
            done: Flag::NO,
            from_pid: std::process::id(),
            to_pid: 0,
            count: 0,
            host: [0; 16],
            who: [0; 16],
            key: [0; LIVE_KEY],
            value: [0; LIVE_VALUE],
            text: [0; LIVE_TEXT],
        };
        put_text(&mut m.who, who);
        put_text(&mut m.host, host);
        m
    }

    /// A reply of `kind` by `who` on `host` to `self`, keeping its id, asker, step, key and
    /// value.
    pub fn reply(&self, kind: LiveKind, who: &str, host: &str) -> LiveChange {
        let mut m = LiveChange {
            kind,
            done: Flag::NO,
            count: 0,
            text: [0; LIVE_TEXT],
            ..*self
        };
        put_text(&mut m.who, who);
        put_text(&mut m.host, host);
        m
    }

    /// Sets the key and the value (JSON text); false if either does not fit.
    pub fn set_change(&mut self, key: &str, value: &str) -> bool {
        put_text(&mut self.key, key);
        put_text(&mut self.value, value);
        key.len() <= LIVE_KEY && value.len() <= LIVE_VALUE
    }

    /// Sets the text (cut to [`LIVE_TEXT`] bytes).
    pub fn set_text(&mut self, t: &str) {
        put_text(&mut self.text, t);
    }

    /// The key.
    pub fn key(&self) -> &str {
        text_of(&self.key)
    }

    /// The value, as JSON text.
    pub fn value(&self) -> &str {
        text_of(&self.value)
    }

    /// The text.
    pub fn text(&self) -> &str {
        text_of(&self.text)
    }

    /// The writer.
    pub fn who(&self) -> &str {
        text_of(&self.who)
    }

    /// The host.
    pub fn host(&self) -> &str {
        text_of(&self.host)
    }
}

impl Payload for LiveChange {
    const TOPIC: &'static str = "change";
    // Rare messages, but a GET's answer is a message per key, and changes asked for
    // consecutive steps are answered one a step: the recorder keeps 256 steps of them.
    const MAX_BUFFER: usize = 256;
    // The launchers, the owners, and the clients asking.
    const MAX_PUBLISHERS: usize = 16;
    // Every process of the graph reads it, and the clients asking, and a bridge's link.
    const MAX_SUBSCRIBERS: usize = 16;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reply_keeps_the_change_and_names_its_writer() {
        let mut ask = LiveChange::new(LiveKind::SET, 7 << 32 | 1, "somnav set", "lab");
        assert!(ask.set_change("q_learner.alpha", "0.2"));
        ask.at = 300;
        let mut r = ask.reply(LiveKind::APPLIED, "q-learner", "robot");
        r.step = 301;
        assert_eq!(
            (r.id, r.at, r.key(), r.value()),
            (ask.id, 300, "q_learner.alpha", "0.2")
        );
        assert_eq!(
            (r.who(), r.host(), r.kind.name()),
            ("q-learner", "robot", "applied")
        );
        // A value that does not fit is said so, not cut silently.
        assert!(!ask.set_change("q_learner.temperature", &"9".repeat(LIVE_VALUE + 1)));
        // 4 u64, 5 u32, the texts, and 4 bytes to the u64 alignment.
        assert_eq!(
            std::mem::size_of::<LiveChange>(),
            32 + 20 + 32 + LIVE_KEY + LIVE_VALUE + LIVE_TEXT + 4
        );
    }
}
