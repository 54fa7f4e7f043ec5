//! The part of Rerun's API the logger uses, gathered from the SDK's own crates under the name
//! the `rerun` crate gives it. The `rerun` crate itself is not a dependency: even with only its
//! `sdk` feature it builds Rerun's data-platform client (OAuth, an HTTP client, aws-lc), ~160
//! crates a logger never calls — a third of the main job's first build (docs/development.md).

pub use re_chunk::TimeColumn;
pub use re_sdk::{
    RecordingStream, RecordingStreamBuilder, RecordingStreamResult, SpawnOptions, TimelineName,
    blueprint, sink, spawn,
};
pub use re_sdk_types::archetypes::{
    Arrows2D, BarChart, Boxes2D, LineStrips2D, LineStrips3D, Points2D, Points3D, Scalars,
    SeriesLines, TextLog,
};
