//! What a run measures, computed one way for every runner: the in-process experiments, the
//! launcher's `metrics.csv` and the logger's curves all turn the same [`StepRecord`]s into the
//! same 100-step sliding means with the same [`SlidingWindow`], so their numbers agree to the
//! last bit. Memory is bounded: nothing here keeps a run's history.

pub mod assembler;
pub mod curves;
pub mod file;
pub mod fleet;
pub mod record;
pub mod table;
pub mod window;

pub use assembler::{Closed, Decision, StepAssembler};
pub use curves::{Curves, RunFigures, first_step_below, first_step_rewarded, write_fleet_csv};
pub use file::{AtomicFile, atomic_write};
pub use fleet::{FleetWindows, RobotStep};
pub use record::StepRecord;
pub use table::{CSV_HEADER, FLEET_HEADER, Label, MetricsCsv, resume_point};
pub use window::{Means, SlidingWindow, WINDOW};
