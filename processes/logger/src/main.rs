//! `somnav-logger`: every topic of the graph to Rerun ([`somnav_logger::run::LoggerProcess`]), on the observers' loop.

fn main() -> std::process::ExitCode {
    somnav_node::observe::main::<somnav_logger::run::LoggerProcess>()
}
