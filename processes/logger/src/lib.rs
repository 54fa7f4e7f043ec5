//! The logger: turns the graph's messages into Rerun entities, so a run can be watched live or
//! opened later in the stock viewer. The library half of the `logger` process; `main.rs`
//! only subscribes and feeds it.
//!
//! Entities: `world/walls` (static), `world/robot`, `world/robot/heading`, `world/trail`,
//! `world/collisions` (the paper's Fig. 2), `sensors/ir/{left,front,right}`,
//! `sensory_map/winner`, `sensory_map/reference_vectors` (3-D) and `sensory_map/projection`
//! (left × front, Fig. 3) with the map's edges, `q/values`, `q/action`, `q/temperature`,
//! `q/reward`, `metrics/{collisions,reward,clustering_error,forward_share}` (the 100-step
//! sliding means of `metrics.csv`, Fig. 4-5), `logger/gaps` and `events`. Timelines: `step`
//! and the wall clock `time`.

use rerun::{RecordingStream, RecordingStreamResult};
use somnav_experiments::Recorder;
use somnav_interfaces::payload::{ActionMsg, MapSnapshot, SensorFrame};
use somnav_sim::World;

/// Most trail points drawn (the last ones).
const TRAIL_MAX: usize = 20_000;
/// Draw the trail every this many steps.
const TRAIL_EVERY: u64 = 20;
/// Most collision marks kept.
const COLLISIONS_MAX: usize = 5_000;

/// Names of the three IR sensors, in input order.
const SENSORS: [&str; 3] = ["left", "front", "right"];

/// The state the logger keeps between messages.
pub struct Logger {
    rec: RecordingStream,
    recorder: Recorder,
    trail: Vec<[f32; 2]>,
    collisions: Vec<[f32; 2]>,
    last_frame: Option<u64>,
    gaps: u64,
}

impl Logger {
    /// A logger writing to `rec`; logs the world's walls once, as static data.
    pub fn new(rec: RecordingStream, world: &World) -> RecordingStreamResult<Logger> {
        let strips: Vec<Vec<[f32; 2]>> = world
            .segments
            .iter()
            .map(|s| vec![[s.a.x as f32, s.a.y as f32], [s.b.x as f32, s.b.y as f32]])
            .collect();
        rec.log_static(
            "world/walls",
            &rerun::LineStrips2D::new(strips).with_colors([[200, 200, 200]]),
        )?;
        Ok(Logger {
            rec,
            recorder: Recorder::default(),
            trail: Vec::new(),
            collisions: Vec::new(),
            last_frame: None,
            gaps: 0,
        })
    }

    /// Frames missed so far (breaks in the frame sequence).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// The steps completed so far, as the metrics CSV has them.
    pub fn steps(&self) -> usize {
        self.recorder.records().len()
    }

    fn at(&self, seq: u64) {
        self.rec.set_time_sequence("step", seq as i64);
        self.rec.set_time("time", std::time::SystemTime::now());
    }

    /// A sensor frame: the robot, its trail, its collisions, the IR readings.
    pub fn frame(&mut self, f: &SensorFrame) -> RecordingStreamResult<()> {
        if let Some(last) = self.last_frame
            && f.seq > last + 1
        {
            self.gaps += f.seq - last - 1;
        }
        self.last_frame = Some(f.seq);
        self.at(f.seq);
        let [x, y, heading] = f.pose;
        self.rec.log(
            "world/robot",
            &rerun::Points2D::new([[x, y]])
                .with_radii([2.75])
                .with_colors([[60, 140, 255]]),
        )?;
        self.rec.log(
            "world/robot/heading",
            &rerun::Arrows2D::from_vectors([[4.0 * heading.cos(), 4.0 * heading.sin()]])
                .with_origins([[x, y]])
                .with_colors([[255, 255, 255]]),
        )?;
        self.trail.push([x, y]);
        if self.trail.len() > TRAIL_MAX {
            self.trail.drain(..self.trail.len() - TRAIL_MAX);
        }
        if f.seq.is_multiple_of(TRAIL_EVERY) {
            self.rec.log(
                "world/trail",
                &rerun::LineStrips2D::new([self.trail.clone()])
                    .with_colors([[60, 140, 255]])
                    .with_radii([0.15]),
            )?;
        }
        if f.collided != 0 {
            self.collisions.push([x, y]);
            if self.collisions.len() > COLLISIONS_MAX {
                self.collisions.remove(0);
            }
            self.rec.log(
                "world/collisions",
                &rerun::Points2D::new(self.collisions.clone())
                    .with_radii([0.6])
                    .with_colors([[255, 60, 60]]),
            )?;
        }
        for (name, v) in SENSORS.iter().zip(f.ranges) {
            self.rec.log(
                format!("sensors/ir/{name}"),
                &rerun::Scalars::single(v as f64),
            )?;
        }
        Ok(())
    }

    /// An action: the choice, its Q-values and temperature, the reward of the step it closed,
    /// and the sliding metrics of that step.
    pub fn action(&mut self, a: &ActionMsg) -> RecordingStreamResult<()> {
        self.at(a.seq);
        self.rec.log(
            "q/values",
            &rerun::BarChart::new(a.q_values.map(|q| q as f64).to_vec()),
        )?;
        self.rec
            .log("q/action", &rerun::Scalars::single(a.action as f64))?;
        self.rec.log(
            "sensory_map/winner",
            &rerun::Scalars::single(a.winner as f64),
        )?;
        self.rec.log(
            "q/temperature",
            &rerun::Scalars::single(a.temperature as f64),
        )?;
        if self.recorder.push(*a).is_some() {
            // The step that just completed is a.seq − 1: its metrics go there.
            let step = a.seq - 1;
            self.at(step);
            let w = self.recorder.window();
            self.rec
                .log("q/reward", &rerun::Scalars::single(a.closed_reward as f64))?;
            self.rec.log(
                "metrics/collisions",
                &rerun::Scalars::single(w.collisions_100),
            )?;
            self.rec
                .log("metrics/reward", &rerun::Scalars::single(w.reward_mean_100))?;
            self.rec.log(
                "metrics/clustering_error",
                &rerun::Scalars::single(w.clustering_error_100),
            )?;
            self.rec.log(
                "metrics/forward_share",
                &rerun::Scalars::single(w.forward_frac_100),
            )?;
            if step.is_multiple_of(100) {
                self.rec
                    .log("logger/gaps", &rerun::Scalars::single(self.gaps as f64))?;
            }
        }
        Ok(())
    }

    /// A map snapshot: reference vectors in input space and projected on left × front, with
    /// the map's topology.
    pub fn snapshot(&mut self, s: &MapSnapshot) -> RecordingStreamResult<()> {
        self.at(s.seq);
        let refs = s.neurons();
        self.rec.log(
            "sensory_map/reference_vectors",
            &rerun::Points3D::new(refs.iter().copied()).with_radii([0.01]),
        )?;
        self.rec.log(
            "sensory_map/projection",
            &rerun::Points2D::new(refs.iter().map(|r| [r[0], r[1]])).with_radii([0.01]),
        )?;
        let get = |i: u32| refs.get(i as usize).copied();
        let edges3: Vec<Vec<[f32; 3]>> = s
            .topology()
            .iter()
            .filter_map(|e| Some(vec![get(e[0])?, get(e[1])?]))
            .collect();
        let edges2: Vec<Vec<[f32; 2]>> = edges3
            .iter()
            .map(|e| e.iter().map(|r| [r[0], r[1]]).collect())
            .collect();
        self.rec.log(
            "sensory_map/reference_vectors/edges",
            &rerun::LineStrips3D::new(edges3),
        )?;
        self.rec.log(
            "sensory_map/projection/edges",
            &rerun::LineStrips2D::new(edges2),
        )
    }

    /// An event (start, restart, fault) as a text log line.
    pub fn event(&mut self, level: &str, text: &str) -> RecordingStreamResult<()> {
        self.rec.set_time("time", std::time::SystemTime::now());
        self.rec
            .log("events", &rerun::TextLog::new(text).with_level(level))
    }

    /// Flushes what is buffered to the sinks.
    pub fn flush(&self) {
        let _ = self.rec.flush_blocking();
    }
}
