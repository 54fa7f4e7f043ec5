//! The launcher of the somnav process graph: its command line ([`cli`]), the subcommands that
//! only look ([`commands`]: check, graph, layout, raw) and the run resolved before it starts
//! ([`start`]); what one launcher owns ([`claim`]), its config schema ([`graph_config`]), the
//! plan each process gets its node of ([`plan`]), starting and stopping processes
//! ([`launch`]) and what a `[[node]]` prints ([`node_output`]), one slot per process and its restart policy ([`supervise`]), which process
//! holds a stalled step ([`progress`]), the run loop ([`run`]), a graph split over hosts
//! ([`hosts`]) and the bridge between them ([`bridge`]), the clients of a running graph
//! ([`client`]: status, swap) and a swap asked on a host without the body ([`swap_relay`]),
//! the graph printed from the topology table ([`graph_view`]), what a raw recording holds
//! ([`raw_info`]) and the config that replays it ([`replay_config`]).

pub mod bridge;
pub mod change_log;
pub mod claim;
pub mod cli;
pub mod client;
pub mod commands;
pub mod declared;
pub mod graph_config;
pub mod graph_view;
pub mod hosts;
pub mod keys;
pub mod launch;
pub mod live_client;
pub mod monitor;
pub mod node_output;
pub mod placement;
pub mod plan;
pub mod progress;
pub mod raw_info;
pub mod remote;
pub mod replay_config;
pub mod restart;
pub mod run;
pub mod start;
pub mod step_log;
pub mod supervise;
pub mod swap_relay;

pub use graph_config::GraphConfig;
