//! The launcher of the somnav process graph: its config schema, starting and stopping the
//! processes, and their supervision.

pub mod graph_config;
pub mod launch;

pub use graph_config::GraphConfig;
