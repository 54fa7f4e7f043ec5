//! Per-step rows waiting in columns, and how each kind goes out: one `send_columns` per
//! entity for a whole batch instead of one `log` per entity and step.

use crate::paths::Paths;
use crate::rerun;
use crate::rerun::{RecordingStream, RecordingStreamResult, TimeColumn};
use somnav_metrics::Means;
use somnav_world::{Mover, Shape};

/// Names of the paper's three IR sensors, in input order (the Khepera's eight go by K-Team's
/// numbers, 0-7).
const PAPER_SENSORS: [&str; 3] = ["left", "front", "right"];

/// The entity of input k's readings when the robot has n sensors: `sensors/ir/front` of the
/// paper's three, `sensors/ir/2` of the Khepera's eight.
pub fn sensor_entity(n: usize, k: usize) -> String {
    match PAPER_SENSORS.get(k) {
        Some(name) if n == PAPER_SENSORS.len() => format!("sensors/ir/{name}"),
        _ => format!("sensors/ir/{k}"),
    }
}

/// Rows of one kind, each at a step and a wall-clock time, waiting for the next batch.
#[derive(Debug)]
pub struct Rows<T> {
    steps: Vec<i64>,
    times: Vec<i64>,
    rows: Vec<T>,
}

impl<T> Default for Rows<T> {
    fn default() -> Self {
        Rows {
            steps: Vec::new(),
            times: Vec::new(),
            rows: Vec::new(),
        }
    }
}

impl<T> Rows<T> {
    /// Adds the row of step `step`, taken at `time_ns` (since the epoch).
    pub fn push(&mut self, step: u64, time_ns: i64, row: T) {
        self.steps.push(step as i64);
        self.times.push(time_ns);
        self.rows.push(row);
    }

    /// Rows waiting.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether none waits.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The step and time of the last row waiting.
    pub fn last(&self) -> Option<(i64, i64)> {
        Some((*self.steps.last()?, *self.times.last()?))
    }

    /// Takes the rows, leaving none.
    pub fn take(&mut self) -> Rows<T> {
        std::mem::take(self)
    }

    /// The two timelines of these rows.
    fn timelines(&self) -> [TimeColumn; 2] {
        [
            TimeColumn::new_sequence("step", self.steps.iter().copied()),
            TimeColumn::new_timestamp_nanos_since_epoch("time", self.times.iter().copied()),
        ]
    }

    /// Sends one scalar series `path` of these rows.
    fn scalars(
        &self,
        rec: &RecordingStream,
        path: &str,
        value: impl Fn(&T) -> f64,
    ) -> RecordingStreamResult<()> {
        let values: Vec<f64> = self.rows.iter().map(value).collect();
        rec.send_columns(
            path,
            self.timelines(),
            rerun::Scalars::new(values).columns_of_unit_batches()?,
        )
    }
}

/// What a sensor frame adds: the robot and its readings.
#[derive(Debug, Clone, Copy)]
pub struct FrameRow {
    /// Position, cm.
    pub position: [f32; 2],
    /// The heading as an arrow, cm.
    pub heading: [f32; 2],
    /// n, the readings in use.
    pub sensors: usize,
    /// x(t), zero past n.
    pub ranges: [f32; somnav_interfaces::MAX_SENSORS],
}

/// What an action adds: the choice and what it was made from.
#[derive(Debug, Clone, Copy)]
pub struct ActionRow {
    /// Q-values of the four actions for the winner.
    pub q_values: [f32; 4],
    /// The action chosen.
    pub action: u32,
    /// The winner neuron.
    pub winner: u32,
    /// The Boltzmann temperature.
    pub temperature: f32,
}

/// What a completed step adds: its reward and the sliding metrics.
#[derive(Debug, Clone, Copy)]
pub struct MetricRow {
    /// The reward r of the step.
    pub reward: f32,
    /// The 100-step sliding means after it.
    pub window: Means,
    /// Messages the logger had missed by then.
    pub gaps: u64,
}

/// The looks of a robot's batched entities, logged once: only the data changes per row.
pub fn log_static_styles(
    rec: &RecordingStream,
    paths: &Paths,
    color: [u8; 3],
) -> RecordingStreamResult<()> {
    rec.log_static(
        paths.robot(),
        &rerun::Points2D::update_fields()
            .with_radii([2.75])
            .with_colors([color]),
    )?;
    rec.log_static(
        paths.heading(),
        &rerun::Arrows2D::update_fields().with_colors([[255, 255, 255]]),
    )?;
    if paths.in_fleet() {
        // A fleet's robot's curves in its colour, as its disc and trail.
        for series in FLEET_SERIES {
            rec.log_static(
                paths.series(series),
                &rerun::SeriesLines::new().with_colors([color]),
            )?;
        }
    }
    Ok(())
}

/// A fleet's robot's series drawn in its colour.
const FLEET_SERIES: [&str; 5] = [
    "metrics/collisions",
    "metrics/reward",
    "metrics/clustering_error",
    "metrics/forward_share",
    "q/reward",
];

/// The movers' looks, logged once in a world that has them.
pub fn log_mover_styles(rec: &RecordingStream) -> RecordingStreamResult<()> {
    rec.log_static(
        "world/movers/discs",
        &rerun::Points2D::update_fields().with_colors([[230, 160, 40]]),
    )?;
    rec.log_static(
        "world/movers/boxes",
        &rerun::Boxes2D::update_fields().with_colors([[230, 160, 40]]),
    )
}

/// The robot's pose and heading, and the IR readings, of a batch of frames.
pub fn send_frames(
    rec: &RecordingStream,
    rows: Rows<FrameRow>,
    paths: &Paths,
) -> RecordingStreamResult<()> {
    if rows.is_empty() {
        return Ok(());
    }
    rec.send_columns(
        paths.robot(),
        rows.timelines(),
        rerun::Points2D::update_fields()
            .with_positions(rows.rows.iter().map(|r| r.position))
            .columns_of_unit_batches()?,
    )?;
    rec.send_columns(
        paths.heading(),
        rows.timelines(),
        rerun::Arrows2D::update_fields()
            .with_vectors(rows.rows.iter().map(|r| r.heading))
            .with_origins(rows.rows.iter().map(|r| r.position))
            .columns_of_unit_batches()?,
    )?;
    // The run's n: every body of a graph reads `[robot] sensors`.
    let n = rows.rows[0].sensors;
    for i in 0..n {
        rows.scalars(rec, &paths.series(&sensor_entity(n, i)), |r| {
            r.ranges[i] as f64
        })?;
    }
    Ok(())
}

/// The movers of the world in effect at each step of a batch of frames, where they are then
/// (a function of the step alone, so the logger draws them from the world file as the body
/// senses them): discs as `world/movers/discs`, boxes as `world/movers/boxes`, none while
/// gone. `worlds`: each world's movers from the step it took effect.
pub fn send_movers(
    rec: &RecordingStream,
    rows: &Rows<FrameRow>,
    worlds: &[(u64, Vec<Mover>)],
) -> RecordingStreamResult<()> {
    if rows.is_empty() || worlds.iter().all(|(_, m)| m.is_empty()) {
        return Ok(());
    }
    let (mut discs, mut radii, mut disc_counts) = (Vec::new(), Vec::new(), Vec::new());
    let (mut centres, mut halves, mut box_counts) = (Vec::new(), Vec::new(), Vec::new());
    for &step in &rows.steps {
        let (d, b) = (discs.len(), centres.len());
        // The world in effect at the step: the last one from it or before.
        let movers = worlds
            .iter()
            .rev()
            .find(|(from, _)| *from as i64 <= step)
            .map_or(&[][..], |(_, m)| m.as_slice());
        for shape in movers.iter().filter_map(|m| m.at(step as u64)) {
            match shape {
                Shape::Disc { centre, radius } => {
                    discs.push([centre.x as f32, centre.y as f32]);
                    radii.push(radius as f32);
                }
                Shape::Box { min, max } => {
                    let half = (max - min) / 2.0;
                    centres.push([(min.x + half.x) as f32, (min.y + half.y) as f32]);
                    halves.push([half.x as f32, half.y as f32]);
                }
            }
        }
        disc_counts.push(discs.len() - d);
        box_counts.push(centres.len() - b);
    }
    if !discs.is_empty() {
        rec.send_columns(
            "world/movers/discs",
            rows.timelines(),
            rerun::Points2D::update_fields()
                .with_positions(discs)
                .with_radii(radii)
                .columns(disc_counts)?,
        )?;
    }
    if !centres.is_empty() {
        rec.send_columns(
            "world/movers/boxes",
            rows.timelines(),
            rerun::Boxes2D::update_fields()
                .with_centers(centres)
                .with_half_sizes(halves)
                .columns(box_counts)?,
        )?;
    }
    Ok(())
}

/// The choices of a batch of actions: Q-values, action, winner, temperature.
pub fn send_actions(
    rec: &RecordingStream,
    rows: Rows<ActionRow>,
    paths: &Paths,
) -> RecordingStreamResult<()> {
    if rows.is_empty() {
        return Ok(());
    }
    rec.send_columns(
        paths.series("q/values"),
        rows.timelines(),
        rerun::BarChart::update_fields()
            .with_many_values(rows.rows.iter().map(|r| r.q_values.to_vec()))
            .columns_of_unit_batches()?,
    )?;
    rows.scalars(rec, &paths.series("q/action"), |r| r.action as f64)?;
    rows.scalars(rec, &paths.series("sensory_map/winner"), |r| {
        r.winner as f64
    })?;
    rows.scalars(rec, &paths.series("q/temperature"), |r| {
        r.temperature as f64
    })
}

/// Which of a batch of completed steps' series go out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricsOf {
    /// A lone robot's: every series at the lone paths.
    Lone,
    /// A fleet's robot's: its rewards and sliding means, below the lone paths.
    Robot,
    /// A fleet's pooled means, the map's size and the logger's gaps, at the lone paths.
    Pooled,
}

/// The rewards and sliding metrics of a batch of completed steps (Fig. 4-5).
pub fn send_metrics(
    rec: &RecordingStream,
    rows: Rows<MetricRow>,
    paths: &Paths,
    of: MetricsOf,
) -> RecordingStreamResult<()> {
    if rows.is_empty() {
        return Ok(());
    }
    let at = |p: &str| paths.series(p);
    if of != MetricsOf::Pooled {
        rows.scalars(rec, &at("q/reward"), |r| r.reward as f64)?;
    }
    rows.scalars(rec, &at("metrics/collisions"), |r| r.window.collisions_100)?;
    rows.scalars(rec, &at("metrics/reward"), |r| r.window.reward_mean_100)?;
    rows.scalars(rec, &at("metrics/clustering_error"), |r| {
        r.window.clustering_error_100
    })?;
    rows.scalars(rec, &at("metrics/forward_share"), |r| {
        r.window.forward_frac_100
    })?;
    if of != MetricsOf::Robot {
        rows.scalars(rec, "sensory_map/size", |r| r.window.map_size)?;
        rows.scalars(rec, "logger/gaps", |r| r.gaps as f64)?;
    }
    Ok(())
}
