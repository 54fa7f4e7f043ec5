//! A process's writer of the graph's event log: one per process, its events numbered across
//! all its writers, so the logger can mark any number that never came.

use super::Outbox;
use crate::payload::{Event, Level};
use std::cell::{Cell, RefCell};
use std::io::IsTerminal;
use std::rc::Rc;

/// One process's writer of the graph's event log (recorded by the logger). Sending is best
/// effort: an event that cannot be sent never stops the control loop.
pub struct Events {
    /// None for an offline log (a task under test), which keeps its events instead.
    pub(super) out: Option<Rc<EventWire>>,
    pub(super) source: String,
    pub(super) kept: RefCell<Vec<Event>>,
}

/// The publisher of a process's events and its count of them.
pub(super) struct EventWire {
    pub(super) out: Outbox<Event>,
    pub(super) host: String,
    /// Events sent so far: the next one's number.
    pub(super) sent: Cell<u32>,
}

impl Events {
    /// A log that is not connected to a graph: it keeps what it is told (see
    /// [`Events::kept`]), so a task's events can be checked in a unit test.
    pub fn offline(source: &str) -> Events {
        Events {
            out: None,
            source: source.to_string(),
            kept: RefCell::new(Vec::new()),
        }
    }

    /// The events an offline log was told, oldest first (none for a connected one).
    pub fn kept(&self) -> Vec<Event> {
        self.kept.borrow().clone()
    }

    /// Publishes an event at step `step`; warnings and errors also go to stderr, so a fault is
    /// seen on the terminal whether or not a logger runs.
    pub fn log(&self, level: Level, step: u64, text: &str) {
        let event = Event::new(step, level, &self.source, text);
        let Some(wire) = &self.out else {
            self.kept.borrow_mut().push(event);
            return;
        };
        if level != Level::INFO {
            self.print(text);
        }
        let number = wire.sent.get();
        wire.sent.set(number.wrapping_add(1));
        let _ = wire
            .out
            .send(event.from_origin(&wire.host, std::process::id(), number));
    }

    /// Writes `text` to stderr as this process's line.
    fn print(&self, text: &str) {
        // On a terminal, over the launcher's progress line rather than after it.
        let clear = if std::io::stderr().is_terminal() {
            "\r\x1b[2K"
        } else {
            ""
        };
        eprintln!("{clear}somnav-{}: {text}", self.source);
    }

    /// Something normal the user should see on the terminal too (a robot connected): an
    /// info event that also goes to stderr.
    pub fn announce(&self, step: u64, text: &str) {
        if self.out.is_some() {
            self.print(text);
        }
        self.log(Level::INFO, step, text);
    }

    /// Something normal happened (a start, a checkpoint).
    pub fn info(&self, step: u64, text: &str) {
        self.log(Level::INFO, step, text);
    }

    /// A fault that was handled.
    pub fn warn(&self, step: u64, text: &str) {
        self.log(Level::WARN, step, text);
    }

    /// A fault that was not.
    pub fn error(&self, step: u64, text: &str) {
        self.log(Level::ERROR, step, text);
    }

    /// How many readers the log has now (the logger, when it runs).
    pub fn readers(&self) -> usize {
        self.out.as_ref().map_or(0, |w| w.out.subscribers())
    }
}
