//! The launcher's record of the steps: `metrics.csv` (the experiment runner's format) and the
//! sliding means of the status line, from the decisions the launcher reads.

use crate::change_log::ChangeLog;
use somnav_metrics::{
    FleetWindows, Label, Means, MetricsCsv, RobotStep, SlidingWindow, StepAssembler, resume_point,
};
use somnav_node::Inbox;
use somnav_node::live::Change;
use somnav_node::payload::{ActionMsg, BodyKind, LearningCurves, RobotStatus};
use std::path::Path;
use std::time::Duration;

/// The launcher's record of the steps: decisions assembled into steps, the sliding means of
/// the status line, and `metrics.csv` streamed into its temporary file as steps complete
/// (put in place at the end). Nothing of the run's history is kept in memory but its curves,
/// thinned to a fixed number of points.
///
/// The launcher reads the decisions as a supervisor that must never slow the loop: its
/// subscriber can overflow when it falls behind (stopped, starved of CPU). Every row carries
/// the graph's own step number, and a step it did not see is no row but part of a gap row,
/// so the table never renumbers; `--steps` counts graph steps.
pub struct StepLog {
    steps: StepAssembler,
    pub(crate) window: SlidingWindow,
    csv: Option<MetricsCsv<std::fs::File>>,
    condition: String,
    seed: u64,
    /// The last graph step written (`--steps`), and whether a step past it completed.
    limit: Option<u64>,
    past_limit: bool,
    /// The highest step any decision was for: a swapped-in body goes on from the next.
    pub(crate) newest: u64,
    /// The last step completed, and the steps completed (rows).
    pub(crate) last_step: Option<u64>,
    pub(crate) rows: u64,
    /// Steps absent between rows, and the gap rows that say so.
    pub(crate) missing: u64,
    pub(crate) gap_rows: u64,
    pub(crate) map_size: u32,
    /// Actions that were garbage ([`ActionMsg::fault`]) or of a step from the past, not
    /// taken.
    pub(crate) refused: u64,
    /// The temperature of the newest decision (`somnav get`).
    pub(crate) temperature: f32,
    /// `changes.csv`: the run's live changes at the steps they took effect.
    changes: ChangeLog,
    /// The run's learning so far, in a fixed number of points (the monitor's curves).
    pub(crate) curves: LearningCurves,
    /// A fleet's robots' own records (none for one robot).
    fleet: Option<FleetLog>,
}

/// A fleet's record: each robot's rows of `metrics.csv` from its own decisions, then once
/// every robot has a step, the pooled row of all: the rows of step t robot by robot in the
/// fleet's order, then `all` — the in-process runner's table, byte for byte.
struct FleetLog {
    names: Vec<String>,
    windows: FleetWindows,
    /// Each robot's steps missing from its rows, and the body its last decision was for.
    missing: Vec<u64>,
    bodies: Vec<BodyKind>,
    /// Each robot's highest step a decision came for.
    newest: Vec<u64>,
    /// The robots that left the fleet (given up for good).
    gone: Vec<bool>,
    /// The pooled means of the last step every robot has.
    pooled: Means,
}

/// What the record of a run left: the tables written and the changes never reached.
pub struct Written {
    /// `metrics.csv`, if written.
    pub metrics: Option<std::path::PathBuf>,
    /// `changes.csv`, if the run had changes.
    pub changes: Option<std::path::PathBuf>,
    /// The scheduled changes the run ended before.
    pub never: Vec<String>,
    /// The scheduled changes their owner refused when they came, described.
    pub refused: Vec<String>,
}

impl StepLog {
    /// A log that writes `metrics.csv` into `out` (if given) for condition `condition`, and
    /// `changes.csv` for the live changes of `schedule`; for a fleet's `robots` (by name, in
    /// the fleet's order; none: one robot) a `robot` column, each robot's rows and the pooled. The tables are written as steps
    /// complete and flushed at every drain, so a launcher killed mid-run leaves every row but
    /// the last drain's; `resume` goes on after the table's last whole row (a gap row then
    /// says which steps the restart lost).
    pub fn new(
        out: Option<&Path>,
        (condition, seed): (&str, u64),
        (limit, resume): (Option<u64>, bool),
        schedule: Vec<Change>,
        robots: Vec<String>,
    ) -> anyhow::Result<StepLog> {
        let mut last_step = None;
        let fleet = !robots.is_empty();
        let csv = match out {
            Some(dir) => {
                std::fs::create_dir_all(dir)?;
                let (table, last) = open_table(&dir.join("metrics.csv"), resume, fleet)?;
                last_step = last;
                Some(table)
            }
            None => None,
        };
        let changes = ChangeLog::new(out, schedule, resume, last_step)?;
        Ok(StepLog {
            steps: StepAssembler::default(),
            window: SlidingWindow::default(),
            csv,
            condition: condition.to_string(),
            seed,
            limit,
            past_limit: false,
            newest: 0,
            last_step,
            rows: 0,
            missing: 0,
            gap_rows: 0,
            map_size: 0,
            refused: 0,
            temperature: 0.0,
            changes,
            curves: LearningCurves::default(),
            fleet: fleet.then(|| FleetLog {
                windows: FleetWindows::new(robots.len()),
                missing: vec![0; robots.len()],
                bodies: vec![BodyKind::default(); robots.len()],
                newest: vec![0; robots.len()],
                gone: vec![false; robots.len()],
                pooled: Means::default(),
                names: robots,
            }),
        })
    }

    /// Takes one decision of a fleet's robot: its step's row when it completes one, then the
    /// pooled row when the step is complete for all; the status line and the curves follow
    /// the pooled means.
    fn push_robot(&mut self, a: &ActionMsg) -> std::io::Result<()> {
        let Some(fleet) = &mut self.fleet else {
            return Ok(());
        };
        let k = a.robot as usize;
        if a.fault().is_some() || k >= fleet.names.len() {
            self.refused += 1;
            return Ok(());
        }
        if a.step >= self.newest {
            self.temperature = a.temperature;
        }
        self.newest = self.newest.max(a.step);
        fleet.newest[k] = fleet.newest[k].max(a.step);
        fleet.bodies[k] = a.body;
        let Some((step, record)) = fleet.windows.assemble(k, a.decision()) else {
            return Ok(());
        };
        if self.limit.is_some_and(|n| step > n) {
            self.past_limit = true;
            return Ok(());
        }
        let Some(RobotStep {
            means: m,
            gap,
            pooled,
        }) = fleet.windows.complete(k, step, &record)
        else {
            return Ok(());
        };
        if let Some((first, last)) = gap {
            self.missing += last - first + 1;
            fleet.missing[k] += last - first + 1;
            self.gap_rows += 1;
        }
        let name = fleet.names[k].clone();
        if let Some(f) = &mut self.csv {
            let of = Label {
                condition: &self.condition,
                seed: self.seed,
                robot: Some(&name),
            };
            if let Some((first, last)) = gap {
                f.gap(first, last, &of)?;
            }
            f.row(step, &m, &of)?;
        }
        let Some(all) = pooled else {
            return Ok(());
        };
        self.pooled_row(step, all, record.map_size)
    }

    /// The step is complete for every robot of the fleet: the graph's step, its pooled row.
    fn pooled_row(&mut self, step: u64, all: Means, map_size: u32) -> std::io::Result<()> {
        if let Some(fleet) = &mut self.fleet {
            fleet.pooled = all;
        }
        self.last_step = Some(step);
        self.rows += 1;
        self.map_size = map_size;
        self.curves.push(
            step,
            [
                all.collisions_100 as f32,
                all.reward_mean_100 as f32,
                map_size as f32,
                self.temperature,
                all.forward_frac_100 as f32,
            ],
        );
        self.changes.reached(step)?;
        if let Some(f) = &mut self.csv {
            let of = Label {
                condition: &self.condition,
                seed: self.seed,
                robot: Some(somnav_node::fleet::POOLED),
            };
            f.row(step, &all, &of)?;
        }
        Ok(())
    }

    /// The fleet's robot `name` left (its body given up for good): the others' steps are
    /// pooled without it from now on — those that waited only for it at once — and its rows
    /// end; its steps from there to the run's end are a gap row of its own at the finish.
    pub fn gone(&mut self, name: &str) -> std::io::Result<()> {
        let Some(fleet) = &mut self.fleet else {
            return Ok(());
        };
        let Some(k) = fleet.names.iter().position(|n| n == name) else {
            return Ok(());
        };
        fleet.gone[k] = true;
        for (step, all) in fleet.windows.leave(k) {
            self.pooled_row(step, all, all.map_size as u32)?;
        }
        Ok(())
    }

    /// Takes one decision; writes the step it completed, after a gap row if steps since the
    /// last row are missing.
    pub fn push(&mut self, a: &ActionMsg) -> std::io::Result<()> {
        if self.fleet.is_some() {
            return self.push_robot(a);
        }
        if a.fault().is_some() || a.step + 1 < self.newest {
            // Garbage, or a step older than the one before the last (the motor drops both
            // and says why): no step of the record. A body that resumes from its journal
            // goes back one step at most.
            self.refused += 1;
            return Ok(());
        }
        if a.step >= self.newest {
            self.temperature = a.temperature;
        }
        self.newest = self.newest.max(a.step);
        let Some((step, record)) = self.steps.push(a.decision()) else {
            return Ok(());
        };
        if self.limit.is_some_and(|n| step > n) {
            // A resumed graph may already be past the limit: nothing more to write.
            self.past_limit = true;
            return Ok(());
        }
        if self.last_step.is_some_and(|l| step <= l) {
            return Ok(());
        }
        let gap = self
            .last_step
            .filter(|&l| step > l + 1)
            .map(|l| (l + 1, step - 1));
        self.last_step = Some(step);
        self.rows += 1;
        if gap.is_some() {
            // The means never span a gap: after one they start again, like a run's first.
            self.window = SlidingWindow::default();
        }
        let m = self.window.push(&record);
        self.map_size = record.map_size;
        self.curves.push(
            step,
            [
                m.collisions_100 as f32,
                m.reward_mean_100 as f32,
                record.map_size as f32,
                self.temperature,
                m.forward_frac_100 as f32,
            ],
        );
        if let Some((first, last)) = gap {
            self.missing += last - first + 1;
            self.gap_rows += 1;
        }
        self.changes.reached(step)?;
        let Some(f) = &mut self.csv else {
            return Ok(());
        };
        let of = Label {
            condition: &self.condition,
            seed: self.seed,
            robot: None,
        };
        if let Some((first, last)) = gap {
            f.gap(first, last, &of)?;
        }
        f.row(step, &m, &of)
    }

    /// Takes every decision waiting (up to `wait` for the first); whether any came.
    pub fn drain(&mut self, actions: &Inbox<ActionMsg>, wait: Duration) -> anyhow::Result<bool> {
        let Some(first) = actions.recv_timeout(wait)? else {
            return Ok(false);
        };
        self.push(&first)?;
        while let Some(a) = actions.try_recv()? {
            self.push(&a)?;
        }
        if let Some(t) = &mut self.csv {
            t.flush()?;
        }
        self.changes.flush()?;
        Ok(true)
    }

    /// A change asked of the running graph by `source` took effect at `step`: its row of
    /// `changes.csv`.
    pub fn asked(&mut self, step: u64, change: &Change, source: &str) -> std::io::Result<()> {
        self.changes.asked(step, change, source)?;
        self.changes.flush()
    }

    /// The owner of the scheduled change of `key` due at `at` answered: applied from `step`,
    /// or refused for `why`.
    pub fn answered(
        &mut self,
        key: &str,
        at: u64,
        step: u64,
        refused: Option<&str>,
    ) -> std::io::Result<()> {
        self.changes.answered(key, at, step, refused)?;
        self.changes.flush()
    }

    /// The sliding means of the status line: the lone robot's, or a fleet's pooled.
    pub fn means(&self) -> Means {
        self.fleet
            .as_ref()
            .map_or_else(|| self.window.means(), |f| f.pooled)
    }

    /// A fleet's robots as the status shows them (none for one robot).
    pub fn robot_statuses(&self) -> Vec<RobotStatus> {
        let Some(f) = &self.fleet else {
            return Vec::new();
        };
        (0..f.names.len())
            .map(|k| {
                let (m, last) = f.windows.robot(k);
                // A robot gone misses every step since its last.
                let since = if f.gone[k] {
                    self.step().saturating_sub(last.unwrap_or(0))
                } else {
                    0
                };
                let mut r = RobotStatus {
                    step: last.unwrap_or(0),
                    missing: f.missing[k] + since,
                    gone: f.gone[k].into(),
                    collisions_100: m.collisions_100 as f32,
                    reward_100: m.reward_mean_100 as f32,
                    forward_100: m.forward_frac_100 as f32,
                    body: f.bodies[k],
                    ..RobotStatus::default()
                };
                r.set_name(&f.names[k]);
                r
            })
            .collect()
    }

    /// A fleet's robots (0: one robot).
    pub fn robots(&self) -> usize {
        self.fleet.as_ref().map_or(0, |f| f.names.len())
    }

    /// The highest step a decision came for (the graph may be a step or two further).
    pub fn newest(&self) -> u64 {
        self.newest
    }

    /// The highest step a decision came for of the fleet's robot `robot` (none: of the
    /// graph): a robot's body swapped goes on from its own next step.
    pub fn newest_of(&self, robot: Option<&str>) -> u64 {
        let Some((f, name)) = self.fleet.as_ref().zip(robot) else {
            return self.newest;
        };
        f.names
            .iter()
            .position(|n| n == name)
            .map_or(0, |k| f.newest[k])
    }

    /// The graph's last completed step (0 before the first).
    pub fn step(&self) -> u64 {
        self.last_step.unwrap_or(0)
    }

    /// Whether the `--steps` limit is reached.
    pub fn reached_limit(&self) -> bool {
        self.past_limit || self.limit.is_some_and(|n| self.step() >= n)
    }

    /// Writes out the last rows of `metrics.csv` and `changes.csv`: what was written.
    pub fn finish(mut self, out: Option<&Path>) -> anyhow::Result<Written> {
        self.gone_to_the_end()?;
        let refused = std::mem::take(&mut self.changes.refused);
        let (changes, never) = self.changes.finish()?;
        let metrics = match self.csv {
            Some(table) => {
                table.into_inner()?.sync_all()?;
                out.map(|d| d.join("metrics.csv"))
            }
            None => None,
        };
        Ok(Written {
            metrics,
            changes,
            never,
            refused,
        })
    }
}

impl StepLog {
    /// Each robot gone: a gap row of its steps from its last to the run's last.
    fn gone_to_the_end(&mut self) -> std::io::Result<()> {
        let end = self.step();
        let (Some(fleet), Some(f)) = (&mut self.fleet, &mut self.csv) else {
            return Ok(());
        };
        for k in (0..fleet.names.len()).filter(|&k| fleet.gone[k]) {
            let last = fleet.windows.robot(k).1.unwrap_or(0);
            if end > last {
                let of = Label {
                    condition: &self.condition,
                    seed: self.seed,
                    robot: Some(&fleet.names[k]),
                };
                f.gap(last + 1, end, &of)?;
                fleet.missing[k] += end - last;
                self.missing += end - last;
                self.gap_rows += 1;
            }
        }
        Ok(())
    }
}

/// Opens `metrics.csv` at `path`: afresh with its header, or — resuming a table a killed
/// launcher left — after its last whole row (a cut last line is dropped); the last step the
/// table accounts for. A file that is not such a table is kept aside, never overwritten.
fn open_table(
    path: &Path,
    resume: bool,
    fleet: bool,
) -> anyhow::Result<(MetricsCsv<std::fs::File>, Option<u64>)> {
    use anyhow::Context;
    let ctx = || format!("cannot write {}", path.display());
    if resume && path.exists() {
        let text = std::fs::read(path).with_context(ctx)?;
        if let Some((whole, last)) = resume_point(&text) {
            // Never through a link or into a FIFO planted at its name.
            let f = somnav_node::new_file::append(path).with_context(ctx)?;
            f.set_len(whole as u64).with_context(ctx)?;
            eprintln!("somnav: {} goes on after step {last}", path.display());
            return Ok((MetricsCsv::after(f, fleet), (last > 0).then_some(last)));
        }
        let aside = path.with_extension("csv.unreadable");
        std::fs::rename(path, &aside).with_context(ctx)?;
        eprintln!(
            "somnav: {} is not a metrics table this run can go on; kept as {}",
            path.display(),
            aside.display()
        );
    }
    let f = somnav_node::new_file::create(path).with_context(ctx)?;
    Ok((MetricsCsv::new(f, fleet).with_context(ctx)?, None))
}
