//! `somnav-replay`: a raw recording's frames into the graph again ([`somnav_replay::Replay`]).

fn main() -> std::process::ExitCode {
    somnav_node::task::main::<somnav_replay::Replay>()
}
