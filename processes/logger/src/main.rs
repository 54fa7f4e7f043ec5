//! `somnav-logger`: every topic of the graph to Rerun ([`somnav_logger::run`]).

fn main() -> std::process::ExitCode {
    somnav_logger::run::main()
}
