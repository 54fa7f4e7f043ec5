//! What a `[[node]]` of the user's prints (stdout and stderr): all of it into its log file in
//! the state folder, rotated at [`LOG_MAX`] with one old file kept, and onto the launcher's
//! stderr at most [`SHOWN_PER_S`] lines a second, each prefixed with the node's name; what
//! is not shown is counted and said. A node printing 10 MB per start, restarted without
//! backoff, had grown the launcher's log to 6.5 GB in 30 s.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{PipeReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A node's log file is rotated at this size: at most twice this is kept.
pub const LOG_MAX: u64 = 1 << 20;
/// Lines of a node shown on the launcher's stderr per second, at most.
pub const SHOWN_PER_S: u64 = 20;
/// A longer line is cut here (in the log and on stderr), marked as cut.
pub const LINE_MAX: usize = 4096;

/// What a node printed over all its starts.
#[derive(Debug, Default)]
pub struct Counts {
    /// Lines read.
    pub lines: AtomicU64,
    /// Lines not shown on the launcher's stderr (past the rate).
    pub hidden: AtomicU64,
}

/// The counts of every node whose output was captured in this launcher, by name.
fn registry() -> &'static Mutex<BTreeMap<String, Arc<Counts>>> {
    static ALL: std::sync::OnceLock<Mutex<BTreeMap<String, Arc<Counts>>>> =
        std::sync::OnceLock::new();
    ALL.get_or_init(Mutex::default)
}

/// Where node `name`'s output goes in the state folder `state`.
pub fn log_path(state: &Path, name: &str) -> PathBuf {
    state.join(format!("{name}.log"))
}

/// The stdout and stderr to start node `name` with: one pipe, read by a thread of its own
/// that writes the node's log and shows its lines (see the module).
pub fn capture(name: &str, state: &Path) -> std::io::Result<(Stdio, Stdio)> {
    let (reader, writer) = std::io::pipe()?;
    let stderr = writer.try_clone()?;
    let log = log_path(state, name);
    let counts = registry()
        .lock()
        .map_err(|_| std::io::Error::other("the node output registry is poisoned"))?
        .entry(name.to_string())
        .or_default()
        .clone();
    let name = name.to_string();
    std::thread::Builder::new()
        .name(format!("out-{name}"))
        .spawn(move || pump(&name, reader, &log, &counts))?;
    Ok((Stdio::from(writer), Stdio::from(stderr)))
}

/// One line per node that printed anything: how much, how much was not shown, and where all
/// of it is (the launcher's last words).
pub fn summary(state: &Path) -> Vec<String> {
    let Ok(all) = registry().lock() else {
        return Vec::new();
    };
    all.iter()
        .filter_map(|(name, c)| {
            let lines = c.lines.load(Ordering::Relaxed);
            let hidden = c.hidden.load(Ordering::Relaxed);
            (hidden > 0).then(|| {
                format!(
                    "[[node]] {name} printed {lines} lines, {hidden} of them not shown here: its \
                     output is in {} (the last {} MiB)",
                    log_path(state, name).display(),
                    (2 * LOG_MAX) >> 20
                )
            })
        })
        .collect()
}

/// Reads the node's pipe to its end: each line into the log and, within the rate, onto
/// stderr.
fn pump(name: &str, mut pipe: PipeReader, log: &Path, counts: &Counts) {
    let mut file = LogFile::open(log);
    let mut shown = Rate::new(SHOWN_PER_S);
    let mut lines = Lines::default();
    let mut buf = [0u8; 8192];
    loop {
        let n = match pipe.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        for line in lines.push(&buf[..n]) {
            counts.lines.fetch_add(1, Ordering::Relaxed);
            if let Some(f) = &mut file {
                f.write_line(&line);
            }
            if shown.take(Instant::now()) {
                eprintln!("\r[{name}] {line}");
            } else {
                counts.hidden.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
    if let Some(rest) = lines.rest() {
        counts.lines.fetch_add(1, Ordering::Relaxed);
        if let Some(f) = &mut file {
            f.write_line(&rest);
        }
    }
}

/// Splits a byte stream into lines, each cut at [`LINE_MAX`].
#[derive(Default)]
struct Lines {
    partial: Vec<u8>,
    /// The line being read is past [`LINE_MAX`]: its rest is dropped.
    cut: bool,
}

impl Lines {
    /// The lines `bytes` completes.
    fn push(&mut self, bytes: &[u8]) -> Vec<String> {
        let mut out = Vec::new();
        for &b in bytes {
            if b == b'\n' {
                out.push(self.take());
            } else if self.partial.len() < LINE_MAX {
                self.partial.push(b);
            } else {
                self.cut = true;
            }
        }
        out
    }

    /// The line read so far, as text.
    fn take(&mut self) -> String {
        let mut s = String::from_utf8_lossy(&self.partial).into_owned();
        if std::mem::take(&mut self.cut) {
            s.push_str(" […cut]");
        }
        self.partial.clear();
        s
    }

    /// A last line without its newline, if any.
    fn rest(&mut self) -> Option<String> {
        (!self.partial.is_empty() || self.cut).then(|| self.take())
    }
}

/// At most `per_s` lines in each second.
struct Rate {
    per_s: u64,
    window: Instant,
    used: u64,
}

impl Rate {
    fn new(per_s: u64) -> Rate {
        Rate {
            per_s,
            window: Instant::now(),
            used: 0,
        }
    }

    /// Whether one more line may be shown at `now`.
    fn take(&mut self, now: Instant) -> bool {
        if now.duration_since(self.window) >= Duration::from_secs(1) {
            self.window = now;
            self.used = 0;
        }
        self.used += 1;
        self.used <= self.per_s
    }
}

/// The node's log: appended to, and moved to `<name>.log.1` once it holds [`LOG_MAX`].
struct LogFile {
    path: PathBuf,
    file: File,
    size: u64,
}

impl LogFile {
    /// The log at `path`, opened to append (`None` if it cannot be: the lines are still
    /// counted and shown within the rate).
    fn open(path: &Path) -> Option<LogFile> {
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .ok()?;
        let size = file.metadata().map_or(0, |m| m.len());
        Some(LogFile {
            path: path.to_path_buf(),
            file,
            size,
        })
    }

    fn write_line(&mut self, line: &str) {
        if self.size >= LOG_MAX {
            let old = self.path.with_extension("log.1");
            if std::fs::rename(&self.path, &old).is_ok()
                && let Some(fresh) = LogFile::open(&self.path)
            {
                *self = fresh;
            }
        }
        if writeln!(self.file, "{line}").is_ok() {
            self.size += line.len() as u64 + 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_split_across_reads_and_cut_at_the_limit() {
        let mut l = Lines::default();
        assert_eq!(l.push(b"ab"), Vec::<String>::new());
        assert_eq!(l.push(b"c\nd\n\ne"), ["abc", "d", ""]);
        assert_eq!(l.rest().as_deref(), Some("e"));
        assert_eq!(l.rest(), None);
        let long = vec![b'x'; LINE_MAX + 10];
        let got = l.push(&[&long[..], b"\n"].concat());
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].len(), LINE_MAX + " […cut]".len());
        assert!(got[0].ends_with(" […cut]"));
    }

    #[test]
    fn at_most_the_rate_is_shown_in_a_second_and_the_next_second_starts_afresh() {
        let t0 = Instant::now();
        let mut r = Rate::new(3);
        r.window = t0;
        let first: Vec<bool> = (0..5).map(|_| r.take(t0)).collect();
        assert_eq!(first, [true, true, true, false, false]);
        assert!(!r.take(t0 + Duration::from_millis(999)));
        assert!(r.take(t0 + Duration::from_secs(1)));
    }

    #[test]
    fn a_log_past_its_size_moves_aside_and_starts_again() {
        let dir = std::env::temp_dir().join(format!("somnav-node-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("n.log");
        let mut log = LogFile::open(&path).unwrap();
        let line = "y".repeat(1023);
        for _ in 0..(LOG_MAX / 1024 + 5) {
            log.write_line(&line);
        }
        let old = std::fs::metadata(path.with_extension("log.1"))
            .unwrap()
            .len();
        let now = std::fs::metadata(&path).unwrap().len();
        assert_eq!(old, LOG_MAX);
        assert_eq!(now, 5 * 1024);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
