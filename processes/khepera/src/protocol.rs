//! The Khepera (I / II) ASCII serial protocol: a command is an upper-case letter with
//! comma-separated integer arguments and a newline; its reply starts with the same letter in
//! lower case and ends in CR LF. Both directions live here, so the driver and the emulator
//! speak exactly the same thing.

use std::fmt;

/// Proximity sensors on a Khepera: 0 left 90°, 1 left 45°, 2-3 front, 4 right 45°, 5 right
/// 90°, 6-7 back.
pub const N_PROXIMITY: usize = 8;
/// Largest proximity reading (10-bit ADC).
pub const PROXIMITY_MAX: u16 = 1023;
/// Longest line either side sends; anything longer is garbage.
pub const MAX_LINE: usize = 128;
/// Largest wheel speed the firmware accepts, pulses per 10 ms.
pub const SPEED_MAX: i32 = 127;

/// A command to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// `B`: the firmware version (asked on connect).
    Version,
    /// `D,l,r`: wheel speeds, pulses per 10 ms.
    SetSpeed {
        /// Left wheel.
        left: i32,
        /// Right wheel.
        right: i32,
    },
    /// `E`: the wheel speeds now.
    ReadSpeed,
    /// `C,l,r`: position control: drive each wheel to this counter value and stop there (the
    /// robot's own controller; a move so sent ends even if the link is cut).
    SetTarget {
        /// Left counter to reach.
        left: i32,
        /// Right counter to reach.
        right: i32,
    },
    /// `G,l,r`: set the position counters.
    SetPosition {
        /// Left counter.
        left: i32,
        /// Right counter.
        right: i32,
    },
    /// `H`: read the position counters (pulses; ≈ 0.08 mm each).
    ReadPosition,
    /// `L,n,s`: LED `n` off (0), on (1) or toggled (2).
    Led {
        /// LED number (0 or 1).
        led: u8,
        /// 0 off, 1 on, 2 toggle.
        state: u8,
    },
    /// `N`: the eight proximity readings.
    ReadProximity,
    /// `K`: the status of the motion controller, per wheel: on target, mode, error (a
    /// Khepera II answers it; a robot without it refuses, and the driver does without).
    ReadStatus,
}

/// One wheel in a `k` reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WheelStatus {
    /// The position controller has reached its target (within its own deadband) and stopped.
    pub on_target: bool,
    /// The controller's mode: position (`C`) or speed (`D`).
    pub position_mode: bool,
    /// The controller's error: pulses from the target (position mode) or from the speed.
    pub error: i32,
}

/// A reply from the robot, parsed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// `b,…`: the version text.
    Version(String),
    /// `d`: speeds set.
    SpeedSet,
    /// `e,l,r`.
    Speed([i32; 2]),
    /// `c`: target set.
    TargetSet,
    /// `g`: counters set.
    PositionSet,
    /// `h,l,r`.
    Position([i32; 2]),
    /// `l`: LED set.
    LedSet,
    /// `n,v0,…,v7`.
    Proximity([u16; N_PROXIMITY]),
    /// `k,T,M,E,T,M,E`: left wheel then right, each on-target flag (1 = reached), mode
    /// (0 = position, 1 = speed) and error.
    Status([WheelStatus; 2]),
}

/// What can be wrong with a line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ProtocolError {
    /// Not a line of this protocol (no letter, bad numbers, wrong count, out of range).
    Garbled(String),
    /// A well-formed reply, but to another command than the one asked.
    OtherCommand {
        /// The reply letter expected.
        expected: char,
        /// The line that came.
        got: String,
    },
    /// The robot refused the command (`z,…`: protocol error on its side).
    Refused(String),
    /// A command the protocol has no letter for (emulator side).
    Unknown(String),
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProtocolError::Garbled(l) => write!(f, "garbled line {l:?}"),
            ProtocolError::OtherCommand { expected, got } => {
                write!(f, "expected a '{expected}' reply, got {got:?}")
            }
            ProtocolError::Refused(l) => write!(f, "the robot refused the command: {l:?}"),
            ProtocolError::Unknown(l) => write!(f, "unknown command {l:?}"),
        }
    }
}

impl std::error::Error for ProtocolError {}

impl Command {
    /// One command of each kind (for tests and fuzzing that read a line as every reply).
    pub const EACH: [Command; 9] = [
        Command::Version,
        Command::SetSpeed { left: 1, right: -1 },
        Command::ReadSpeed,
        Command::SetTarget {
            left: 10,
            right: 10,
        },
        Command::SetPosition { left: 0, right: 0 },
        Command::ReadPosition,
        Command::Led { led: 0, state: 1 },
        Command::ReadProximity,
        Command::ReadStatus,
    ];

    /// The command's letter.
    pub fn letter(&self) -> char {
        match self {
            Command::Version => 'B',
            Command::SetSpeed { .. } => 'D',
            Command::ReadSpeed => 'E',
            Command::SetTarget { .. } => 'C',
            Command::SetPosition { .. } => 'G',
            Command::ReadPosition => 'H',
            Command::Led { .. } => 'L',
            Command::ReadProximity => 'N',
            Command::ReadStatus => 'K',
        }
    }

    /// The letter its reply starts with.
    pub fn reply_letter(&self) -> char {
        self.letter().to_ascii_lowercase()
    }

    /// The command as sent: `D,10,-10\n`.
    pub fn encode(&self) -> String {
        let l = self.letter();
        match *self {
            Command::SetSpeed { left, right }
            | Command::SetPosition { left, right }
            | Command::SetTarget { left, right } => {
                format!("{l},{left},{right}\n")
            }
            Command::Led { led, state } => format!("{l},{led},{state}\n"),
            _ => format!("{l}\n"),
        }
    }

    /// Parses a command line (without its line ending): the emulator's side.
    pub fn parse(line: &str) -> Result<Command, ProtocolError> {
        let mut parts = line.trim_end_matches(['\r', '\n']).split(',');
        let head = parts.next().unwrap_or("");
        let args: Vec<&str> = parts.collect();
        let garbled = || ProtocolError::Garbled(line.to_string());
        let ints = |n: usize| -> Result<Vec<i32>, ProtocolError> {
            if args.len() != n {
                return Err(garbled());
            }
            args.iter()
                .map(|a| a.trim().parse::<i32>().map_err(|_| garbled()))
                .collect()
        };
        let cmd = match head {
            "B" => ints(0).map(|_| Command::Version)?,
            "E" => ints(0).map(|_| Command::ReadSpeed)?,
            "H" => ints(0).map(|_| Command::ReadPosition)?,
            "N" => ints(0).map(|_| Command::ReadProximity)?,
            "K" => ints(0).map(|_| Command::ReadStatus)?,
            "D" => {
                let v = ints(2)?;
                if v.iter().any(|s| s.abs() > SPEED_MAX) {
                    return Err(garbled());
                }
                Command::SetSpeed {
                    left: v[0],
                    right: v[1],
                }
            }
            "G" => {
                let v = ints(2)?;
                Command::SetPosition {
                    left: v[0],
                    right: v[1],
                }
            }
            "C" => {
                let v = ints(2)?;
                Command::SetTarget {
                    left: v[0],
                    right: v[1],
                }
            }
            "L" => {
                let v = ints(2)?;
                if !(0..=1).contains(&v[0]) || !(0..=2).contains(&v[1]) {
                    return Err(garbled());
                }
                Command::Led {
                    led: v[0] as u8,
                    state: v[1] as u8,
                }
            }
            h if h.len() == 1 && h.as_bytes()[0].is_ascii_uppercase() => {
                return Err(ProtocolError::Unknown(line.to_string()));
            }
            _ => return Err(garbled()),
        };
        Ok(cmd)
    }

    /// Parses the reply `line` (without its line ending) to this command: a line of another
    /// command, a refusal or garbage is an error naming it.
    pub fn parse_reply(&self, line: &str) -> Result<Reply, ProtocolError> {
        let line = line.trim_end_matches(['\r', '\n']);
        let mut parts = line.split(',');
        let head = parts.next().unwrap_or("");
        let args: Vec<&str> = parts.collect();
        let garbled = || ProtocolError::Garbled(line.to_string());
        let mut chars = head.chars();
        let (Some(letter), None) = (chars.next(), chars.next()) else {
            return Err(garbled());
        };
        if letter == 'z' {
            return Err(ProtocolError::Refused(line.to_string()));
        }
        if !letter.is_ascii_lowercase() {
            return Err(garbled());
        }
        if letter != self.reply_letter() {
            return Err(ProtocolError::OtherCommand {
                expected: self.reply_letter(),
                got: line.to_string(),
            });
        }
        let ints = |n: usize| -> Result<Vec<i64>, ProtocolError> {
            if args.len() != n {
                return Err(garbled());
            }
            args.iter()
                .map(|a| a.trim().parse::<i64>().map_err(|_| garbled()))
                .collect()
        };
        let pair = |v: Vec<i64>| -> Result<[i32; 2], ProtocolError> {
            let l = i32::try_from(v[0]).map_err(|_| garbled())?;
            let r = i32::try_from(v[1]).map_err(|_| garbled())?;
            Ok([l, r])
        };
        Ok(match self {
            Command::Version => {
                if args.is_empty() || line.len() < 3 {
                    return Err(garbled());
                }
                Reply::Version(line[2..].to_string())
            }
            Command::SetSpeed { .. } => ints(0).map(|_| Reply::SpeedSet)?,
            Command::SetPosition { .. } => ints(0).map(|_| Reply::PositionSet)?,
            Command::SetTarget { .. } => ints(0).map(|_| Reply::TargetSet)?,
            Command::Led { .. } => ints(0).map(|_| Reply::LedSet)?,
            Command::ReadSpeed => Reply::Speed(pair(ints(2)?)?),
            Command::ReadPosition => Reply::Position(pair(ints(2)?)?),
            Command::ReadProximity => {
                let v = ints(N_PROXIMITY)?;
                let mut out = [0u16; N_PROXIMITY];
                for (o, x) in out.iter_mut().zip(v) {
                    if !(0..=PROXIMITY_MAX as i64).contains(&x) {
                        return Err(garbled());
                    }
                    *o = x as u16;
                }
                Reply::Proximity(out)
            }
            Command::ReadStatus => {
                let v = ints(6)?;
                let flag = |x: i64| match x {
                    0 => Ok(false),
                    1 => Ok(true),
                    _ => Err(garbled()),
                };
                let wheel = |w: &[i64]| -> Result<WheelStatus, ProtocolError> {
                    Ok(WheelStatus {
                        on_target: flag(w[0])?,
                        // Mode 0 is position control, 1 speed control.
                        position_mode: !flag(w[1])?,
                        error: i32::try_from(w[2]).map_err(|_| garbled())?,
                    })
                };
                Reply::Status([wheel(&v[..3])?, wheel(&v[3..])?])
            }
        })
    }
}

impl Reply {
    /// The reply as sent: `n,12,0,…\r\n`.
    pub fn encode(&self) -> String {
        match self {
            Reply::Version(v) => format!("b,{v}\r\n"),
            Reply::SpeedSet => "d\r\n".into(),
            Reply::Speed([l, r]) => format!("e,{l},{r}\r\n"),
            Reply::TargetSet => "c\r\n".into(),
            Reply::PositionSet => "g\r\n".into(),
            Reply::Position([l, r]) => format!("h,{l},{r}\r\n"),
            Reply::LedSet => "l\r\n".into(),
            Reply::Proximity(v) => {
                let vals: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                format!("n,{}\r\n", vals.join(","))
            }
            Reply::Status(w) => {
                let one = |s: &WheelStatus| {
                    format!(
                        "{},{},{}",
                        u8::from(s.on_target),
                        u8::from(!s.position_mode),
                        s.error
                    )
                };
                format!("k,{},{}\r\n", one(&w[0]), one(&w[1]))
            }
        }
    }
}

/// The refusal the robot sends for a line it cannot take.
pub fn refusal() -> &'static str {
    "z,Protocol error\r\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_encodes_as_the_manual_writes_it_and_parses_back() {
        let cases = [
            (Command::Version, "B\n"),
            (
                Command::SetSpeed {
                    left: 10,
                    right: -10,
                },
                "D,10,-10\n",
            ),
            (Command::ReadSpeed, "E\n"),
            (Command::SetPosition { left: 0, right: 0 }, "G,0,0\n"),
            (
                Command::SetTarget {
                    left: 125,
                    right: -116,
                },
                "C,125,-116\n",
            ),
            (Command::ReadPosition, "H\n"),
            (Command::Led { led: 1, state: 2 }, "L,1,2\n"),
            (Command::ReadProximity, "N\n"),
            (Command::ReadStatus, "K\n"),
        ];
        for (cmd, text) in cases {
            assert_eq!(cmd.encode(), text);
            assert_eq!(Command::parse(text.trim_end()), Ok(cmd), "{text:?}");
            assert_eq!(
                cmd.reply_letter(),
                text.chars().next().unwrap().to_ascii_lowercase()
            );
        }
    }

    #[test]
    fn every_reply_encodes_with_cr_lf_and_parses_back() {
        let cases = [
            (
                Command::Version,
                Reply::Version("5.02,5.08".into()),
                "b,5.02,5.08\r\n",
            ),
            (
                Command::SetSpeed { left: 1, right: 1 },
                Reply::SpeedSet,
                "d\r\n",
            ),
            (Command::ReadSpeed, Reply::Speed([5, -5]), "e,5,-5\r\n"),
            (
                Command::SetTarget { left: 1, right: 2 },
                Reply::TargetSet,
                "c\r\n",
            ),
            (
                Command::SetPosition { left: 0, right: 0 },
                Reply::PositionSet,
                "g\r\n",
            ),
            (
                Command::ReadPosition,
                Reply::Position([125, -250]),
                "h,125,-250\r\n",
            ),
            (Command::Led { led: 0, state: 1 }, Reply::LedSet, "l\r\n"),
            (
                Command::ReadProximity,
                Reply::Proximity([0, 12, 1023, 450, 80, 7, 0, 3]),
                "n,0,12,1023,450,80,7,0,3\r\n",
            ),
            (
                Command::ReadStatus,
                // Left on target in position mode, 1 pulse short; right still in speed mode.
                Reply::Status([
                    WheelStatus {
                        on_target: true,
                        position_mode: true,
                        error: 1,
                    },
                    WheelStatus {
                        on_target: false,
                        position_mode: false,
                        error: -3,
                    },
                ]),
                "k,1,0,1,0,1,-3\r\n",
            ),
        ];
        for (cmd, reply, text) in cases {
            assert_eq!(reply.encode(), text);
            assert_eq!(cmd.parse_reply(text), Ok(reply), "{text:?}");
        }
    }

    #[test]
    fn a_status_reply_needs_six_values_with_flags_of_zero_or_one() {
        let k = Command::ReadStatus;
        for bad in [
            "k",
            "k,1,0,1,1,0",
            "k,2,0,0,1,0,0",
            "k,1,5,0,1,0,0",
            "k,1,0,x,1,0,0",
        ] {
            assert!(
                matches!(k.parse_reply(bad), Err(ProtocolError::Garbled(_))),
                "{bad:?}: {:?}",
                k.parse_reply(bad)
            );
        }
        // A robot without `K` refuses it: the driver takes that as "no status".
        assert!(matches!(
            k.parse_reply("z,Protocol error"),
            Err(ProtocolError::Refused(_))
        ));
    }

    #[test]
    fn a_reply_to_another_command_is_named_as_such() {
        let e = Command::ReadProximity.parse_reply("h,1,2").unwrap_err();
        assert_eq!(
            e,
            ProtocolError::OtherCommand {
                expected: 'n',
                got: "h,1,2".into()
            }
        );
        assert!(e.to_string().contains("expected a 'n' reply"), "{e}");
    }

    #[test]
    fn malformed_replies_are_garbled_not_panics() {
        let n = Command::ReadProximity;
        for bad in [
            "",
            ",",
            "n",
            "n,1,2,3",              // too few values
            "n,1,2,3,4,5,6,7,8,9",  // too many
            "n,1,2,3,4,5,6,7,1024", // out of the 10-bit range
            "n,1,2,3,4,5,6,7,-1",   // negative
            "n,1,2,3,4,x,6,7,8",    // not a number
            "nn,1,2,3,4,5,6,7,8",   // two letters
            "N,1,2,3,4,5,6,7,8",    // a command, not a reply
            "\u{fffd},1",           // not ASCII
        ] {
            assert!(
                matches!(n.parse_reply(bad), Err(ProtocolError::Garbled(_))),
                "{bad:?}: {:?}",
                n.parse_reply(bad)
            );
        }
        assert!(matches!(
            Command::ReadPosition.parse_reply("h,99999999999,0"),
            Err(ProtocolError::Garbled(_))
        ));
        assert!(matches!(
            Command::Version.parse_reply("b"),
            Err(ProtocolError::Garbled(_))
        ));
        assert!(matches!(
            Command::SetSpeed { left: 0, right: 0 }.parse_reply("d,1"),
            Err(ProtocolError::Garbled(_))
        ));
        assert_eq!(
            n.parse_reply("z,Protocol error"),
            Err(ProtocolError::Refused("z,Protocol error".into()))
        );
    }

    #[test]
    fn malformed_commands_are_refused_by_kind() {
        assert!(matches!(
            Command::parse("X"),
            Err(ProtocolError::Unknown(_))
        ));
        for bad in [
            "", "D", "D,1", "D,1,2,3", "D,200,0", "D,a,b", "L,2,1", "L,0,3", "NN", "n",
        ] {
            assert!(
                matches!(Command::parse(bad), Err(ProtocolError::Garbled(_))),
                "{bad:?}: {:?}",
                Command::parse(bad)
            );
        }
        assert_eq!(refusal(), "z,Protocol error\r\n");
    }
}
