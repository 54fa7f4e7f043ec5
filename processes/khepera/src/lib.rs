//! The real Khepera on a serial port: the ASCII protocol both ways ([`protocol`]), bytes into
//! lines with garbage kept apart ([`framing`]), and the calibration from its eight proximity
//! readings to the paper's three inputs ([`calibration`]). The emulator (`tools/khepera-emu`)
//! speaks the same protocol from this crate.

pub mod calibration;
pub mod framing;
pub mod link;
pub mod motion;
pub mod protocol;
pub mod robot;
pub mod task;

pub use calibration::Calibration;
pub use framing::{Framed, Lines};
pub use link::{Link, LinkError};
pub use protocol::{Command, ProtocolError, Reply};
pub use robot::{KheperaSpec, Moved, Robot};
