//! One serial connection to a Khepera: opened with the robot's framing (8 data bits, no
//! parity, 2 stop bits, no flow control), the start-up banner drained, then one command and
//! its reply at a time. Every fault comes back as a [`LinkError`] saying what happened; what
//! to do about it (retry, reconnect, stop the wheels) is the driver's business.

use crate::framing::{Framed, Lines};
use crate::protocol::{Command, ProtocolError, Reply};
use serialport::{DataBits, FlowControl, Parity, SerialPort, StopBits};
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

/// How long one read waits for a byte; a request loops over it until its deadline.
const READ_SLICE: Duration = Duration::from_millis(5);

/// What went wrong on the link.
#[derive(Debug)]
pub enum LinkError {
    /// The port cannot be opened (not there, no permission, busy).
    Open {
        /// The port's path.
        path: String,
        /// Why.
        why: String,
    },
    /// The port failed under us: unplugged, or the other end closed.
    Lost(String),
    /// No reply within the deadline.
    Timeout {
        /// The command asked.
        command: char,
        /// The deadline.
        after: Duration,
    },
    /// A reply came but is not the one asked for (garbage, another command's, a refusal).
    Protocol(ProtocolError),
}

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkError::Open { path, why } => write!(
                f,
                "cannot open the serial port {path}: {why}; check the cable, the port in \
                 [khepera] port and that no other program holds it"
            ),
            LinkError::Lost(why) => write!(f, "the serial link was lost: {why}"),
            LinkError::Timeout { command, after } => {
                write!(f, "no reply to '{command}' within {} ms", after.as_millis())
            }
            LinkError::Protocol(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LinkError {}

impl LinkError {
    /// Whether the link itself is gone (reconnect) rather than one exchange failed (retry).
    pub fn is_lost(&self) -> bool {
        matches!(self, LinkError::Lost(_) | LinkError::Open { .. })
    }
}

/// Whether `path` can be the robot's serial port, as far as can be told without the robot: a
/// path that is not there is fine (a robot not plugged in yet, an emulator not started: the
/// driver waits for it), but a regular file, a directory, a FIFO or a device that is no
/// terminal (`/dev/null`) is never a serial port, and a port the user may not open needs a
/// fix before any robot helps. The error says which, and what to do.
pub fn check_port(path: &str) -> Result<(), String> {
    use std::io::IsTerminal;
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let meta = match std::fs::metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(format!("cannot look at it ({e})")),
    };
    let t = meta.file_type();
    let what = if t.is_dir() {
        "a directory"
    } else if t.is_file() {
        "a regular file"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_block_device() {
        "a block device"
    } else {
        ""
    };
    let fix = "name the robot's serial device, e.g. \"/dev/ttyUSB0\" (`dmesg` names it when \
               the cable is plugged in)";
    if !what.is_empty() {
        return Err(format!("it is {what}, not a serial port; {fix}"));
    }
    // A character device: a serial port is a terminal. Opened without becoming its
    // controlling terminal and without waiting for a carrier.
    match std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)
    {
        Ok(f) if f.is_terminal() => Ok(()),
        Ok(_) => Err(format!(
            "it is a character device but not a terminal, so not a serial port; {fix}"
        )),
        Err(e) if e.kind() == ErrorKind::PermissionDenied => Err(format!(
            "no permission to open it ({e}); add the user to the port's group \
             (`sudo usermod -aG dialout $USER`, then log in again)"
        )),
        // Busy or failing now: the driver reports it and tries again when it runs.
        Err(_) => Ok(()),
    }
}

/// An open connection to the robot.
pub struct Link {
    port: Box<dyn SerialPort>,
    lines: Lines,
    path: String,
}

impl Link {
    /// Opens `path` at `baud` with the Khepera's framing (8N2, no flow control).
    pub fn open(path: &str, baud: u32) -> Result<Link, LinkError> {
        let port = serialport::new(path, baud)
            .data_bits(DataBits::Eight)
            .parity(Parity::None)
            .stop_bits(StopBits::Two)
            .flow_control(FlowControl::None)
            .timeout(READ_SLICE)
            .open()
            .map_err(|e| LinkError::Open {
                path: path.to_string(),
                why: e.to_string(),
            })?;
        Ok(Link {
            port,
            lines: Lines::default(),
            path: path.to_string(),
        })
    }

    /// The port's path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// Reads bytes for up to one read slice into the line buffer; `Ok(false)` if none came.
    fn fill(&mut self) -> Result<bool, LinkError> {
        let mut buf = [0u8; 256];
        match self.port.read(&mut buf) {
            Ok(0) => Err(LinkError::Lost("end of file on the port".into())),
            Ok(n) => {
                self.lines.push(&buf[..n]);
                Ok(true)
            }
            Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::Interrupted => {
                Ok(false)
            }
            Err(e) => Err(LinkError::Lost(e.to_string())),
        }
    }

    /// Reads and drops everything until the line has been quiet for `quiet` (the banner a
    /// robot prints when it resets), at most `max`; returns what was dropped, lossily.
    pub fn drain(&mut self, quiet: Duration, max: Duration) -> Result<String, LinkError> {
        let start = Instant::now();
        let mut last = Instant::now();
        let mut dropped = String::new();
        while last.elapsed() < quiet && start.elapsed() < max {
            if self.fill()? {
                last = Instant::now();
            }
            while let Some(f) = self.lines.next_framed() {
                let (Framed::Line(l) | Framed::Garbage(l)) = f;
                dropped.push_str(&l);
                dropped.push('\n');
            }
        }
        self.lines.clear();
        Ok(dropped)
    }

    /// Sends `cmd` and waits up to `timeout` for its reply. Garbage, a reply to another
    /// command or a refusal ends the exchange with that error; the caller decides whether
    /// to ask again.
    pub fn request(&mut self, cmd: &Command, timeout: Duration) -> Result<Reply, LinkError> {
        self.port
            .write_all(cmd.encode().as_bytes())
            .and_then(|()| self.port.flush())
            .map_err(|e| LinkError::Lost(e.to_string()))?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(f) = self.lines.next_framed() {
                return match f {
                    Framed::Line(l) => cmd.parse_reply(&l).map_err(LinkError::Protocol),
                    Framed::Garbage(g) => Err(LinkError::Protocol(ProtocolError::Garbled(g))),
                };
            }
            if Instant::now() >= deadline {
                // A late reply must not be taken for the next command's.
                self.lines.clear();
                return Err(LinkError::Timeout {
                    command: cmd.letter(),
                    after: timeout,
                });
            }
            self.fill()?;
        }
    }

    /// Drops what waits in the line buffer and in the port (after a fault, so the next
    /// exchange starts clean).
    pub fn resync(&mut self) {
        self.lines.clear();
        let _ = self.port.clear(serialport::ClearBuffer::Input);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serialport::TTYPort;

    /// A robot on the master side of a pty pair, answering with `answer(line)` per command
    /// line; the link opens the slave by its path.
    fn robot(
        banner: &'static str,
        answer: impl Fn(&str) -> Option<String> + Send + 'static,
    ) -> (Link, std::thread::JoinHandle<()>) {
        let (mut master, slave) = TTYPort::pair().unwrap();
        let path = slave.name().unwrap();
        let link = Link::open(&path, 38_400).unwrap();
        master.write_all(banner.as_bytes()).unwrap();
        let h = std::thread::spawn(move || {
            let _slave = slave;
            master.set_timeout(Duration::from_millis(20)).unwrap();
            let mut lines = Lines::default();
            let mut buf = [0u8; 256];
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5) {
                match master.read(&mut buf) {
                    Ok(n) => lines.push(&buf[..n]),
                    Err(_) => continue,
                }
                while let Some(Framed::Line(l)) = lines.next_framed() {
                    if l == "QUIT" {
                        return;
                    }
                    if let Some(r) = answer(&l) {
                        master.write_all(r.as_bytes()).unwrap();
                    }
                }
            }
        });
        (link, h)
    }

    fn quit(mut link: Link, h: std::thread::JoinHandle<()>) {
        link.port.write_all(b"QUIT\n").unwrap();
        h.join().unwrap();
    }

    #[test]
    fn the_banner_is_drained_and_each_command_gets_its_reply_over_a_real_pty() {
        let (mut link, h) = robot("K-Team Khepera II\r\nBIOS 5.02\r\n", |l| {
            Some(match Command::parse(l).ok()? {
                Command::Version => Reply::Version("5.02,5.08".into()).encode(),
                Command::ReadProximity => Reply::Proximity([1, 2, 3, 4, 5, 6, 7, 1023]).encode(),
                Command::ReadPosition => Reply::Position([125, -125]).encode(),
                Command::SetSpeed { .. } => Reply::SpeedSet.encode(),
                _ => crate::protocol::refusal().to_string(),
            })
        });
        let banner = link
            .drain(Duration::from_millis(50), Duration::from_secs(2))
            .unwrap();
        assert!(banner.contains("Khepera II"), "{banner:?}");
        let t = Duration::from_secs(1);
        assert_eq!(
            link.request(&Command::Version, t).unwrap(),
            Reply::Version("5.02,5.08".into())
        );
        assert_eq!(
            link.request(&Command::ReadProximity, t).unwrap(),
            Reply::Proximity([1, 2, 3, 4, 5, 6, 7, 1023])
        );
        assert_eq!(
            link.request(&Command::ReadPosition, t).unwrap(),
            Reply::Position([125, -125])
        );
        assert_eq!(
            link.request(&Command::SetSpeed { left: 5, right: 5 }, t)
                .unwrap(),
            Reply::SpeedSet
        );
        assert!(matches!(
            link.request(&Command::ReadSpeed, t),
            Err(LinkError::Protocol(ProtocolError::Refused(_)))
        ));
        quit(link, h);
    }

    #[test]
    fn silence_garbage_and_a_stale_reply_are_told_apart() {
        let (mut link, h) = robot("", |l| match l {
            "N" => None,                           // never answers
            "H" => Some("\u{1}\u{2}x\r\n".into()), // garbage
            "E" => Some("h,1,2\r\n".into()),       // another command's reply
            _ => Some("b,1\r\n".into()),
        });
        let t = Duration::from_millis(100);
        let e = link.request(&Command::ReadProximity, t).unwrap_err();
        assert!(matches!(e, LinkError::Timeout { command: 'N', .. }), "{e}");
        assert!(!e.is_lost());
        let e = link.request(&Command::ReadPosition, t).unwrap_err();
        assert!(
            matches!(e, LinkError::Protocol(ProtocolError::Garbled(_))),
            "{e}"
        );
        let e = link.request(&Command::ReadSpeed, t).unwrap_err();
        assert!(
            matches!(
                e,
                LinkError::Protocol(ProtocolError::OtherCommand { expected: 'e', .. })
            ),
            "{e}"
        );
        assert!(link.request(&Command::Version, t).is_ok());
        quit(link, h);
    }

    #[test]
    fn a_port_that_is_not_there_names_the_path_and_the_fix() {
        let e = match Link::open("/dev/nonexistent-khepera", 9600) {
            Err(e) => e,
            Ok(_) => panic!("opened a port that does not exist"),
        };
        assert!(e.is_lost());
        let text = e.to_string();
        assert!(
            text.contains("/dev/nonexistent-khepera") && text.contains("[khepera] port"),
            "{text}"
        );
    }

    #[test]
    fn a_path_that_cannot_be_a_serial_port_is_refused_and_one_not_there_yet_is_not() {
        let d = std::env::temp_dir().join(format!("somnav-port-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let file = d.join("file");
        std::fs::write(&file, "").unwrap();
        let fifo = d.join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        for (path, says) in [
            (d.to_str().unwrap(), "a directory"),
            (file.to_str().unwrap(), "a regular file"),
            (fifo.to_str().unwrap(), "a FIFO"),
            ("/dev/null", "not a terminal"),
        ] {
            let e = check_port(path).unwrap_err();
            assert!(
                e.contains(says) && e.contains("/dev/ttyUSB0"),
                "{path}: {e}"
            );
        }
        // Not there (yet): the driver waits for it. A dangling symlink is the same.
        check_port("/dev/nonexistent-khepera").unwrap();
        std::os::unix::fs::symlink(d.join("gone"), d.join("link")).unwrap();
        check_port(d.join("link").to_str().unwrap()).unwrap();
        // A pseudo-terminal is a serial port as far as the driver can tell.
        let (_master, slave) = TTYPort::pair().unwrap();
        check_port(&slave.name().unwrap()).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn an_unplugged_robot_is_a_lost_link() {
        let (master, slave) = TTYPort::pair().unwrap();
        let mut link = Link::open(&slave.name().unwrap(), 9600).unwrap();
        drop(master);
        drop(slave);
        let e = link
            .request(&Command::ReadProximity, Duration::from_millis(200))
            .unwrap_err();
        assert!(e.is_lost(), "{e}");
    }
}
