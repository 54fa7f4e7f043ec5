//! `somnav-recorder`: every message of the graph to raw record files ([`somnav_recorder::main`]).

fn main() -> std::process::ExitCode {
    somnav_recorder::main()
}
