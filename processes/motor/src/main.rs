//! `somnav-motor`: actions to wheel commands, with the stop-on-silence watchdog
//! ([`somnav_motor::task::Motor`]).

fn main() -> std::process::ExitCode {
    somnav_node::task::main::<somnav_motor::task::Motor>()
}
