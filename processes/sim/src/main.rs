//! `somnav-sim`: the simulated body as a process ([`somnav_sim::task::Sim`]).

fn main() -> std::process::ExitCode {
    somnav_node::task::main::<somnav_sim::task::Sim>()
}
