//! The launcher of the somnav process graph: its config schema, starting and stopping the
//! processes, and the per-step records it rebuilds from the graph's messages.

pub mod graph_config;
pub mod launch;
pub mod recorder;

pub use graph_config::GraphConfig;
pub use recorder::Recorder;
