//! `somnav-q-learner`: the Motor Map as a process ([`somnav_q_learner::task::QTask`]).

fn main() -> std::process::ExitCode {
    somnav_node::task::main::<somnav_q_learner::task::QTask>()
}
