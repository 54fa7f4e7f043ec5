//! The emulated Khepera II: a differential-drive disc in a world file ([`robot`]) answering the
//! serial protocol of `somnav-khepera` ([`answer`]).

pub mod robot;

use robot::EmuRobot;
use somnav_khepera::protocol::{Command, Reply, WheelStatus, refusal};

/// The firmware version the emulator reports to `B`.
pub const VERSION: &str = "5.02,somnav-emu";

/// The banner a Khepera prints when it resets.
pub const BANNER: &str = "K-Team Khepera II (somnav emulator)\r\nBIOS 5.02\r\n";

/// The reply to one command line, as the robot would send it.
pub fn answer(robot: &mut EmuRobot, line: &str) -> String {
    match Command::parse(line) {
        Ok(Command::Version) => Reply::Version(VERSION.into()).encode(),
        Ok(Command::SetSpeed { left, right }) => {
            robot.set_speeds([left, right]);
            Reply::SpeedSet.encode()
        }
        Ok(Command::SetTarget { left, right }) => {
            robot.set_target([left, right]);
            Reply::TargetSet.encode()
        }
        Ok(Command::ReadSpeed) => Reply::Speed(robot.current_speeds()).encode(),
        Ok(Command::SetPosition { left, right }) => {
            robot.set_counters([left, right]);
            Reply::PositionSet.encode()
        }
        Ok(Command::ReadPosition) => Reply::Position(robot.counters()).encode(),
        Ok(Command::Led { .. }) => Reply::LedSet.encode(),
        Ok(Command::ReadProximity) => Reply::Proximity(robot.proximity()).encode(),
        Ok(Command::ReadStatus) if robot.controller().status => Reply::Status(robot.status().map(
            |(on_target, position_mode, error)| WheelStatus {
                on_target,
                position_mode,
                error,
            },
        ))
        .encode(),
        // A firmware without `K` refuses it, as any command it does not know.
        Ok(Command::ReadStatus) => refusal().to_string(),
        Err(_) => refusal().to_string(),
    }
}
