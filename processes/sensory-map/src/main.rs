//! `somnav-sensory-map`: the Sensory Map as a process ([`somnav_sensory_map::task::MapTask`]).

fn main() -> std::process::ExitCode {
    somnav_node::task::main::<somnav_sensory_map::task::MapTask>()
}
