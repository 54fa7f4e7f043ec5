//! `changes.csv` beside `metrics.csv`: each live change of the run, a row at the first step
//! that ran with it — `step,key,value,due,source` — written as the launcher sees the steps
//! complete, so the table of the steps and the table of the changes agree. The owners apply
//! a change before the first step they process at or after its `due` step, and the launcher
//! sees every step they complete, so the row's step is the step the change took effect.

use somnav_node::live::Change;
use std::collections::VecDeque;
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};

/// The keys whose scheduled changes get their row when their owner says it applied them:
/// the world, which the simulator refuses where its walls stand on the robot.
const ANSWERED: [&str; 1] = ["world"];

/// The file's header.
const HEADER: [&str; 5] = ["step", "key", "value", "due", "source"];

/// The changes of a run still to come, and the table the ones that came are written into.
pub struct ChangeLog {
    pending: VecDeque<Change>,
    /// Scheduled changes due whose owner answers whether it applied them (`world`: refused
    /// where its walls stand on the robot): their row waits for the answer.
    awaiting: Vec<Change>,
    /// Those refused, described: no row, said at the end.
    pub refused: Vec<String>,
    table: Option<csv::Writer<File>>,
    /// Where the table goes (`None`: no `metrics.csv`, so no table either).
    path: Option<PathBuf>,
    /// Rows written by this launcher.
    pub written: u64,
}

impl ChangeLog {
    /// The log of `schedule` (in step order), written into `dir/changes.csv` if `dir` is
    /// given and the run has changes (scheduled, or asked live: the table then starts with
    /// the first); `resume` goes on with the table a killed launcher left, keeping its rows
    /// up to `last` (the last step `metrics.csv` holds) and not writing them again.
    pub fn new(
        dir: Option<&Path>,
        schedule: Vec<Change>,
        resume: bool,
        last: Option<u64>,
    ) -> io::Result<ChangeLog> {
        let mut pending: VecDeque<Change> = schedule.into();
        let path = dir.map(|d| d.join("changes.csv"));
        let kept = match (&path, resume, last) {
            (Some(p), true, Some(last)) => kept_rows(p, last),
            _ => Vec::new(),
        };
        let mut log = ChangeLog {
            pending: VecDeque::new(),
            awaiting: Vec::new(),
            refused: Vec::new(),
            table: None,
            path,
            written: 0,
        };
        pending.retain(|c| {
            !kept
                .iter()
                .any(|r| r.get(1) == Some(c.key.as_str()) && r.get(3) == Some(&c.at.to_string()))
        });
        if !pending.is_empty() || !kept.is_empty() {
            log.open()?;
        }
        if let Some(t) = &mut log.table {
            for r in &kept {
                t.write_record(r)?;
            }
        }
        log.pending = pending;
        Ok(log)
    }

    /// Creates the table with its header, if there is a place for it and it is not there.
    fn open(&mut self) -> io::Result<()> {
        if let (None, Some(p)) = (&self.table, &self.path) {
            // Never through a link or into a FIFO planted at its name.
            let mut t = csv::Writer::from_writer(somnav_node::new_file::create(p)?);
            t.write_record(HEADER)?;
            self.table = Some(t);
        }
        Ok(())
    }

    fn row(&mut self, step: u64, c: &Change, source: &str) -> io::Result<()> {
        self.open()?;
        if let Some(t) = &mut self.table {
            let row = [
                step.to_string(),
                c.key.clone(),
                c.value.to_string(),
                c.at.to_string(),
                source.to_string(),
            ];
            t.write_record(&row)?;
            self.written += 1;
        }
        Ok(())
    }

    /// Step `step` completed: a row for each change due at it or before, not yet written.
    pub fn reached(&mut self, step: u64) -> io::Result<()> {
        while self.pending.front().is_some_and(|c| c.at <= step) {
            let Some(c) = self.pending.pop_front() else {
                break;
            };
            if ANSWERED.contains(&c.key.as_str()) {
                self.awaiting.push(c);
                continue;
            }
            self.row(step, &c, "[[change]]")?;
        }
        Ok(())
    }

    /// The owner of a scheduled change of `key` due at `at` answered: applied from `step`
    /// (its row), or refused for `why` (no row; said at the end). The answer may come before
    /// the launcher sees its step complete.
    pub fn answered(
        &mut self,
        key: &str,
        at: u64,
        step: u64,
        refused: Option<&str>,
    ) -> io::Result<()> {
        let same = |c: &Change| c.key == key && c.at == at;
        let c = match self.awaiting.iter().position(same) {
            Some(i) => self.awaiting.remove(i),
            None => match self.pending.iter().position(same) {
                Some(i) => match self.pending.remove(i) {
                    Some(c) => c,
                    None => return Ok(()),
                },
                // Answered twice (the owner restarted): the first answer stands.
                None => return Ok(()),
            },
        };
        match refused {
            None => self.row(step, &c, "[[change]]"),
            Some(why) => {
                self.refused
                    .push(format!("{} = {} at step {at}: {why}", c.key, c.value));
                Ok(())
            }
        }
    }

    /// A change asked of the running graph (`source`: who asked) was applied from `step`,
    /// as its owner answered: its row, now (the launcher hears of it after the step).
    pub fn asked(&mut self, step: u64, change: &Change, source: &str) -> io::Result<()> {
        self.row(step, change, source)
    }

    /// Pushes the rows written so far to the file (at every drain, as `metrics.csv`).
    pub fn flush(&mut self) -> io::Result<()> {
        self.table.as_mut().map_or(Ok(()), csv::Writer::flush)
    }

    /// Writes the table out; its path, and the changes the run never reached (described).
    pub fn finish(self) -> io::Result<(Option<PathBuf>, Vec<String>)> {
        if let Some(t) = self.table {
            let f = t.into_inner().map_err(|e| e.into_error())?;
            f.sync_all()?;
            return Ok((
                self.path,
                never_of(self.awaiting.iter().chain(&self.pending)),
            ));
        }
        Ok((None, never_of(self.awaiting.iter().chain(&self.pending))))
    }
}

/// The changes the run never reached, described.
fn never_of<'a>(pending: impl Iterator<Item = &'a Change>) -> Vec<String> {
    pending
        .map(|c| format!("{} = {} at step {}", c.key, c.value, c.at))
        .collect()
}

/// The whole rows of the table at `path` whose step is `last` or before (a killed launcher's
/// table: a cut last line is dropped, and rows past the metrics it kept).
fn kept_rows(path: &Path, last: u64) -> Vec<csv::StringRecord> {
    let Ok(text) = std::fs::read(path) else {
        return Vec::new();
    };
    // Only the lines the newline ends: a line cut by the kill is not a row.
    let whole = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    csv::Reader::from_reader(&text[..whole])
        .records()
        .map_while(Result::ok)
        .filter(|r| r.len() == HEADER.len())
        .filter(|r| {
            r.get(0)
                .and_then(|s| s.parse::<u64>().ok())
                .is_some_and(|s| s <= last)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn change(at: u64, key: &str, value: serde_json::Value) -> Change {
        Change {
            at,
            key: key.into(),
            value,
            id: None,
        }
    }

    fn schedule() -> Vec<Change> {
        vec![
            change(3, "learning.frozen", json!(true)),
            change(3, "q_learner.temperature", json!(0.05)),
            change(
                6,
                "q_learner.temperature",
                json!({"initial": 0.3, "rate": 0.99, "floor": 0.01}),
            ),
            change(50, "learning.frozen", json!(false)),
        ]
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-changes-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_row_at_the_first_step_that_ran_with_each_change() {
        let d = dir("rows");
        let mut log = ChangeLog::new(Some(&d), schedule(), false, None).unwrap();
        for s in [1, 2, 3, 4] {
            log.reached(s).unwrap();
        }
        // Steps 5-6 lost (a gap): the change due at 6 took effect at 7.
        log.reached(7).unwrap();
        let (path, never) = log.finish().unwrap();
        assert_eq!(never, ["learning.frozen = false at step 50"]);
        let text = std::fs::read_to_string(path.unwrap()).unwrap();
        assert_eq!(
            text,
            "step,key,value,due,source\n\
             3,learning.frozen,true,3,[[change]]\n\
             3,q_learner.temperature,0.05,3,[[change]]\n\
             7,q_learner.temperature,\"{\"\"floor\"\":0.01,\"\"initial\"\":0.3,\"\"rate\"\":0.99}\",6,[[change]]\n"
        );
    }

    #[test]
    fn a_resumed_launcher_keeps_the_rows_of_the_steps_it_kept_and_writes_no_row_twice() {
        let d = dir("resume");
        let mut log = ChangeLog::new(Some(&d), schedule(), false, None).unwrap();
        log.reached(3).unwrap();
        log.reached(6).unwrap();
        log.flush().unwrap();
        // Killed: metrics.csv kept steps up to 4, and the last line was cut.
        let p = d.join("changes.csv");
        let mut text = std::fs::read_to_string(&p).unwrap();
        text.push_str("9,learning.fr");
        std::fs::write(&p, text).unwrap();
        let mut log = ChangeLog::new(Some(&d), schedule(), true, Some(4)).unwrap();
        log.reached(5).unwrap();
        log.reached(6).unwrap();
        let (_, never) = log.finish().unwrap();
        assert_eq!(never.len(), 1);
        let rows: Vec<String> = std::fs::read_to_string(&p)
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(2).collect::<Vec<_>>().join(","))
            .collect();
        assert_eq!(
            rows,
            [
                "step,key",
                "3,learning.frozen",
                "3,q_learner.temperature",
                "6,q_learner.temperature"
            ]
        );
    }

    #[test]
    fn a_run_without_changes_writes_no_table() {
        let d = dir("none");
        let log = ChangeLog::new(Some(&d), Vec::new(), false, None).unwrap();
        assert_eq!(log.finish().unwrap(), (None, Vec::new()));
        assert!(!d.join("changes.csv").exists());
    }

    #[test]
    fn a_scheduled_world_change_has_its_row_when_the_body_says_it_applied_it() {
        let d = dir("world");
        let w = |at| change(at, "world", json!("/w/world2.toml"));
        let mut log = ChangeLog::new(Some(&d), vec![w(10), w(20), w(30)], false, None).unwrap();
        // Due, but no row until the body answers; one answered before its step is seen.
        log.reached(12).unwrap();
        log.answered("world", 10, 10, None).unwrap();
        log.answered(
            "world",
            20,
            20,
            Some("the robot's place (1.00, 2.00) is not free"),
        )
        .unwrap();
        log.answered("world", 10, 11, None).unwrap();
        log.reached(40).unwrap();
        assert_eq!(log.refused.len(), 1);
        assert!(log.refused[0].starts_with("world = \"/w/world2.toml\" at step 20: the robot's"));
        let (path, never) = log.finish().unwrap();
        // The change of step 30 was due but never answered: never applied.
        assert_eq!(never, ["world = \"/w/world2.toml\" at step 30"]);
        assert_eq!(
            std::fs::read_to_string(path.unwrap()).unwrap(),
            "step,key,value,due,source\n10,world,\"\"\"/w/world2.toml\"\"\",10,[[change]]\n"
        );
    }
}
