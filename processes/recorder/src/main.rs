//! `somnav-recorder`: every message of the graph to raw record files ([`somnav_recorder::Recorder`]), on the observers' loop.

fn main() -> std::process::ExitCode {
    somnav_node::observe::main::<somnav_recorder::Recorder>()
}
