//! `somnav-khepera`: the real robot on a serial port as the graph's body
//! ([`somnav_khepera::task::Driver`]).

fn main() -> std::process::ExitCode {
    somnav_node::task::main::<somnav_khepera::task::Driver>()
}
