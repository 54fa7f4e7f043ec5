//! `somnav raw info DIR` and `somnav raw export DIR --csv`: what a raw recording holds —
//! services, records, step range, span, gaps, torn ends — and each service as a CSV table.
//!
//! A step missing from one per-step service but present in another was missed by the
//! recorder; a step missing from all of them is not recorded: the recorder was down then
//! (killed, restarting), or the step was never taken (a failed swap leaves one).

use somnav_interfaces::FileError;
use somnav_node::payload::{Event, Payload};
use somnav_node::raw::{self, Columns, ForTopic, Meta, RawReader, for_topic};
use somnav_node::topology;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// What one file holds.
pub struct FileSummary {
    /// The topic (or the service name, for a file of another graph's or program's).
    pub topic: String,
    /// Whole records.
    pub records: usize,
    /// Milliseconds from the recording's start of the first and last record.
    pub span_ms: Option<(u64, u64)>,
    /// The steps its records are of (per-step services and map snapshots).
    pub steps: BTreeSet<u64>,
    /// Records of a step already seen (a frame sent again).
    pub repeats: usize,
    /// Bytes of a torn last record.
    pub torn: usize,
    /// Where its steps go back (a per-step topic's file changed after it was recorded).
    pub back: Option<String>,
    /// Events: senders and the numbers missing between their first and last.
    pub senders: usize,
    /// Events that never came (numbers skipped by a sender).
    pub events_missing: u64,
}

/// Everything `raw info` found.
pub struct Summary {
    /// The recording's description.
    pub meta: Meta,
    /// Each readable file, by topic.
    pub files: Vec<FileSummary>,
    /// Files that could not be read, with why.
    pub bad: Vec<FileError>,
}

struct Summarize<'a>(&'a RawReader);

impl ForTopic for Summarize<'_> {
    type Out = Result<FileSummary, FileError>;
    fn run<T: Columns>(self) -> Self::Out {
        let r = self.0;
        raw::check_payload::<T>(r)?;
        let mut f = empty(T::TOPIC, r);
        let mut by_sender: BTreeMap<(String, u32), BTreeSet<u32>> = BTreeMap::new();
        for rec in &r.records {
            let Some(msg) = raw::decode::<T>(&rec.payload) else {
                continue;
            };
            if let Some(s) = msg.step()
                && !f.steps.insert(s)
            {
                f.repeats += 1;
            }
            if T::TOPIC == Event::TOPIC
                && let Some(e) = raw::decode::<Event>(&rec.payload)
            {
                by_sender
                    .entry((e.host().to_string(), e.pid))
                    .or_default()
                    .insert(e.number);
            }
        }
        if topology::topic(T::TOPIC).is_some_and(|t| t.per_step) {
            f.back = raw::steps_back(
                r.records
                    .iter()
                    .filter_map(|rec| raw::decode::<T>(&rec.payload))
                    .filter_map(|m| m.step()),
            );
        }
        f.senders = by_sender.len();
        f.events_missing = by_sender
            .values()
            .map(|n| match (n.first(), n.last()) {
                (Some(a), Some(b)) => u64::from(b - a + 1) - n.len() as u64,
                _ => 0,
            })
            .sum();
        Ok(f)
    }
}

fn empty(topic: &str, r: &RawReader) -> FileSummary {
    FileSummary {
        topic: topic.to_string(),
        records: r.records.len(),
        span_ms: r.records.first().zip(r.records.last()).map(|(a, b)| {
            (
                a.timestamp.as_millis() as u64,
                b.timestamp.as_millis() as u64,
            )
        }),
        steps: BTreeSet::new(),
        repeats: 0,
        torn: r.torn,
        back: None,
        senders: 0,
        events_missing: 0,
    }
}

/// The record files of a recording folder, sorted.
fn files(dir: &Path) -> Result<Vec<PathBuf>, FileError> {
    let rd = std::fs::read_dir(dir).map_err(|e| FileError {
        path: dir.to_path_buf(),
        line: None,
        message: format!("cannot list the raw recording ({e}); give the folder of --raw"),
    })?;
    let mut v: Vec<PathBuf> = rd
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "iox2"))
        .collect();
    v.sort();
    Ok(v)
}

/// The description of the recording in `dir`, or an error saying it is none.
pub fn meta(dir: &Path) -> Result<Meta, FileError> {
    Meta::read(dir)?.ok_or_else(|| FileError {
        path: dir.join(raw::META),
        line: None,
        message: "is missing: this is no raw recording of `somnav run --raw` (or it was cut \
                  before its recorder started)"
            .into(),
    })
}

/// Reads every file of the recording in `dir`.
pub fn summarize(dir: &Path) -> Result<Summary, FileError> {
    let meta = meta(dir)?;
    let mut out = Summary {
        meta,
        files: Vec::new(),
        bad: Vec::new(),
    };
    for path in files(dir)? {
        let r = match read(dir, &path, &out.meta.graph) {
            Ok(r) => r,
            Err(e) => {
                out.bad.push(e);
                continue;
            }
        };
        let service = r.service();
        let topic = raw::topic_of(&service, &out.meta.graph).map(str::to_string);
        if let Some(d) = &r.damage {
            out.bad.push(FileError {
                path: path.clone(),
                line: None,
                message: d.clone(),
            });
        }
        let summary = match topic.as_deref().and_then(|t| for_topic(t, Summarize(&r))) {
            Some(s) => s,
            None => Err(FileError {
                path: path.clone(),
                line: None,
                message: format!(
                    "holds service '{service}', which is no topic of graph '{}': a file of \
                     another graph or program was put here",
                    out.meta.graph
                ),
            }),
        };
        match summary {
            Ok(s) => {
                if let Some(why) = &s.back {
                    out.bad.push(FileError {
                        path: path.clone(),
                        line: None,
                        message: why.clone(),
                    });
                }
                out.files.push(s);
            }
            Err(e) => out.bad.push(e),
        }
    }
    out.bad.extend(missing(dir));
    Ok(out)
}

/// Reads the record file `path` of the recording in `dir` of graph `graph`, if it is the
/// file of the topic it holds: a copy under another name (which `raw info` would list and
/// `raw export` write twice) is refused by name.
fn read(dir: &Path, path: &Path, graph: &str) -> Result<RawReader, FileError> {
    let r = RawReader::open(path)?;
    if let Some(topic) = raw::topic_of(&r.service(), graph)
        && raw::path(dir, topic) != path
    {
        return Err(FileError {
            path: path.to_path_buf(),
            line: None,
            message: format!(
                "holds topic '{topic}', whose file is {}: a copy put here under another name \
                 (not read; remove it)",
                raw::path(dir, topic).display()
            ),
        });
    }
    Ok(r)
}

/// The topics whose file the recording lacks: the recorder writes one for each from its
/// start, so a missing one was removed (a replay needs `sensor_frame`).
fn missing(dir: &Path) -> Vec<FileError> {
    topology::pubsub()
        .into_iter()
        .map(|t| raw::path(dir, t))
        .filter(|p| !p.exists())
        .map(|p| FileError {
            message: "is missing: the recorder writes a file for every topic from its start, so \
                      this one was removed"
                .into(),
            path: p,
            line: None,
        })
        .collect()
}

/// Runs of consecutive numbers in `set`'s complement within `lo..=hi`, as text (`5, 9..=12`),
/// the first `most` of them.
fn ranges(missing: impl Iterator<Item = u64>, most: usize) -> (u64, String) {
    let mut runs: Vec<(u64, u64)> = Vec::new();
    let mut n = 0;
    for s in missing {
        n += 1;
        match runs.last_mut() {
            Some((_, b)) if *b + 1 == s => *b = s,
            _ => runs.push((s, s)),
        }
    }
    let shown: Vec<String> = runs
        .iter()
        .take(most)
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}..={b}")
            }
        })
        .collect();
    let more = if runs.len() > most { ", ..." } else { "" };
    (n, format!("{}{more}", shown.join(", ")))
}

/// A UNIX time in ns as `YYYY-MM-DD hh:mm:ss UTC`.
fn utc(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// The text `somnav raw info` prints.
pub fn text(dir: &Path, s: &Summary) -> String {
    let m = &s.meta;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{}: raw recording of graph '{}' (payload layout {}, seed {}, config {}), its clock \
         from {}",
        dir.display(),
        m.graph,
        m.layout_version,
        m.seed,
        m.config.display(),
        utc(m.started_ns)
    );
    let per_step = |t: &str| topology::topic(t).is_some_and(|l| l.per_step);
    let all_steps: BTreeSet<u64> = s
        .files
        .iter()
        .filter(|f| per_step(&f.topic))
        .flat_map(|f| f.steps.iter().copied())
        .collect();
    for f in &s.files {
        let mut line = format!("  {:<14} {:>8} records", f.topic, f.records);
        if let Some((a, b)) = f.span_ms {
            let _ = write!(line, "  {:>8.2} s", (b - a) as f64 / 1000.0);
        }
        if let (Some(a), Some(b)) = (f.steps.first(), f.steps.last()) {
            let _ = write!(line, "  steps {a}..={b}");
            if per_step(&f.topic) {
                let (n, text) = ranges(
                    all_steps
                        .range(a..=b)
                        .copied()
                        .filter(|x| !f.steps.contains(x)),
                    3,
                );
                if n > 0 {
                    let _ = write!(line, ", {n} missed by the recorder ({text})");
                }
                if f.repeats > 0 {
                    let _ = write!(line, ", {} sent again", f.repeats);
                }
            }
        }
        if f.topic == Event::TOPIC && f.records > 0 {
            let _ = write!(
                line,
                "  from {} processes, {} never came",
                f.senders, f.events_missing
            );
        }
        if f.torn > 0 {
            let _ = write!(
                line,
                "  + a torn last record ({} bytes: the recorder was killed; a resumed run cuts it)",
                f.torn
            );
        }
        let _ = writeln!(o, "{line}");
    }
    if let (Some(a), Some(b)) = (all_steps.first(), all_steps.last()) {
        let (n, text) = ranges((*a..=*b).filter(|x| !all_steps.contains(x)), 5);
        let _ = write!(o, "steps {a}..={b}: {} steps", all_steps.len());
        if n > 0 {
            let _ = write!(
                o,
                "; {n} steps in no file ({text}): not recorded (the recorder was down), or never \
                 taken (a failed swap)"
            );
        }
        let _ = writeln!(o);
    } else {
        let _ = writeln!(o, "no step recorded");
    }
    for e in &s.bad {
        let _ = writeln!(o, "error: {e}");
    }
    o
}

struct Export<'a> {
    reader: &'a RawReader,
    out: &'a Path,
}

impl ForTopic for Export<'_> {
    type Out = Result<(PathBuf, usize), FileError>;
    fn run<T: Columns>(self) -> Self::Out {
        raw::check_payload::<T>(self.reader)?;
        let path = self.out.join(format!("{}.csv", T::TOPIC));
        let fail = |e: &dyn std::fmt::Display| FileError {
            path: path.clone(),
            line: None,
            message: format!("cannot write ({e}); is the folder writable?"),
        };
        // Never through a link or into a FIFO planted at its name.
        let file = somnav_node::new_file::create(&path).map_err(|e| fail(&e))?;
        let mut w = csv::Writer::from_writer(file);
        let mut header = vec!["time_ms"];
        header.extend(T::header());
        w.write_record(&header).map_err(|e| fail(&e))?;
        let mut n = 0;
        for rec in &self.reader.records {
            let Some(msg) = raw::decode::<T>(&rec.payload) else {
                continue;
            };
            let mut row = vec![(rec.timestamp.as_millis() as u64).to_string()];
            row.extend(msg.row());
            w.write_record(&row).map_err(|e| fail(&e))?;
            n += 1;
        }
        w.flush().map_err(|e| fail(&e))?;
        Ok((path, n))
    }
}

/// What `raw export` wrote.
pub struct Exported {
    /// Each table written, with its rows.
    pub tables: Vec<(PathBuf, usize)>,
    /// The files that could not be exported, with why.
    pub bad: Vec<FileError>,
}

/// Writes each service of the recording in `dir` as `<out>/<topic>.csv` (a `time_ms` column,
/// then the payload's).
pub fn export_csv(dir: &Path, out: &Path) -> Result<Exported, FileError> {
    let meta = meta(dir)?;
    std::fs::create_dir_all(out).map_err(|e| FileError {
        path: out.to_path_buf(),
        line: None,
        message: format!("cannot create ({e})"),
    })?;
    let (mut done, mut bad) = (Vec::new(), Vec::new());
    for path in files(dir)? {
        let r = match read(dir, &path, &meta.graph) {
            Ok(r) => r,
            Err(e) => {
                bad.push(e);
                continue;
            }
        };
        if let Some(d) = &r.damage {
            bad.push(FileError {
                path: path.clone(),
                line: None,
                message: format!("{d} (its table holds those)"),
            });
        }
        let service = r.service();
        match raw::topic_of(&service, &meta.graph)
            .and_then(|t| for_topic(t, Export { reader: &r, out }))
        {
            Some(Ok(d)) => done.push(d),
            Some(Err(e)) => bad.push(e),
            None => bad.push(FileError {
                path,
                line: None,
                message: format!(
                    "holds service '{service}', no topic of graph '{}'",
                    meta.graph
                ),
            }),
        }
    }
    bad.extend(missing(dir));
    Ok(Exported { tables: done, bad })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_ranges_by_hand() {
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        // 2026-12-17 06:55:01 UTC = 1_797_490_501 s.
        assert_eq!(utc(1_797_490_501_000_000_000), "2026-12-17 06:55:01 UTC");
        assert_eq!(utc(951_782_400_000_000_000), "2000-02-29 00:00:00 UTC");
        let (n, t) = ranges([3, 5, 6, 7, 10].into_iter(), 2);
        assert_eq!((n, t.as_str()), (5, "3, 5..=7, ..."));
        assert_eq!(ranges(std::iter::empty(), 3), (0, String::new()));
    }
}
