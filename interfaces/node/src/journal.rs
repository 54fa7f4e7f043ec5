//! A body's state after every step, so a body that dies (even by `kill -9`) comes back where
//! the graph is: at its step, its pose, its random streams. A checkpoint every N steps would
//! put the robot back N steps and number steps twice; this rewrites one small record per
//! step instead (a `pwrite`, no fsync: a killed process loses nothing the kernel holds).
//!
//! Two slots alternate by step, each with a checksum, so a record torn by a crash of the
//! machine leaves the other slot, one step older.

use serde::Serialize;
use serde::de::DeserializeOwned;
use somnav_interfaces::FileError;
use std::fs::{File, OpenOptions};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// Bytes of one slot: a header and the JSON state (a body's state is a few hundred bytes).
const SLOT: usize = 1024;
/// Header: magic, state length, step, checksum.
const HEADER: usize = 4 + 4 + 8 + 8;
const MAGIC: &[u8; 4] = b"SNJ1";

/// The journal file of body `name` in the state folder `dir`.
pub fn path(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.journal"))
}

/// FNV-1a over the step and the state: enough to tell a torn slot from a whole one.
fn checksum(step: u64, state: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in step.to_le_bytes().iter().chain(state) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn err(path: &Path, message: String) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: None,
        message,
    }
}

/// The writer of a body's journal.
pub struct Journal {
    file: File,
    path: PathBuf,
    buf: Vec<u8>,
}

impl Journal {
    /// Opens (creating) the journal of body `name` in `dir`.
    pub fn create(dir: &Path, name: &str) -> Result<Journal, FileError> {
        std::fs::create_dir_all(dir).map_err(|e| {
            err(
                dir,
                format!("cannot create the state folder ({e}); check it is writable"),
            )
        })?;
        let path = path(dir, name);
        let mut options = OpenOptions::new();
        options.read(true).write(true).create(true);
        // Never through a link or a FIFO planted at its name.
        let file = crate::new_file::open(options, &path)
            .map_err(|e| err(&path, format!("cannot open the body's journal ({e})")))?;
        Ok(Journal {
            file,
            path,
            buf: Vec::with_capacity(SLOT),
        })
    }

    /// Records `state` as the body's state at `step` (in the slot of the step's parity).
    pub fn write<S: Serialize>(&mut self, step: u64, state: &S) -> Result<(), FileError> {
        self.buf.clear();
        self.buf.resize(HEADER, 0);
        serde_json::to_writer(&mut self.buf, state)
            .map_err(|e| err(&self.path, format!("cannot encode the body's state: {e}")))?;
        let len = self.buf.len() - HEADER;
        if self.buf.len() > SLOT {
            return Err(err(
                &self.path,
                format!("the body's state takes {len} bytes, more than a journal slot"),
            ));
        }
        let sum = checksum(step, &self.buf[HEADER..]);
        self.buf[0..4].copy_from_slice(MAGIC);
        self.buf[4..8].copy_from_slice(&(len as u32).to_le_bytes());
        self.buf[8..16].copy_from_slice(&step.to_le_bytes());
        self.buf[16..24].copy_from_slice(&sum.to_le_bytes());
        let offset = (step % 2) * SLOT as u64;
        self.file
            .write_all_at(&self.buf, offset)
            .map_err(|e| err(&self.path, format!("cannot write the body's journal ({e})")))
    }
}

/// Records `state` of `step` in `journal`, if there is one. A journal that cannot be written
/// is reported to `events` and dropped: it costs a restart its place, not the run.
pub fn keep<S: Serialize>(
    journal: &mut Option<Journal>,
    step: u64,
    state: &S,
    events: &crate::Events,
) {
    if let Some(j) = journal
        && let Err(e) = j.write(step, state)
    {
        events.warn(step, &e.to_string());
        *journal = None;
    }
}

/// The newest whole record of body `name`'s journal in `dir`: `Ok(None)` if there is none;
/// an error naming the file if it holds records but none can be read.
pub fn read<S: DeserializeOwned>(dir: &Path, name: &str) -> Result<Option<(u64, S)>, FileError> {
    let path = path(dir, name);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(err(&path, format!("cannot read the body's journal ({e})"))),
    };
    let mut best: Option<(u64, &[u8])> = None;
    for slot in bytes.chunks(SLOT) {
        if slot.len() < HEADER || &slot[0..4] != MAGIC {
            continue;
        }
        let len = u32::from_le_bytes([slot[4], slot[5], slot[6], slot[7]]) as usize;
        let step = u64::from_le_bytes(slot[8..16].try_into().unwrap_or_default());
        let sum = u64::from_le_bytes(slot[16..24].try_into().unwrap_or_default());
        let Some(state) = slot.get(HEADER..HEADER + len) else {
            continue;
        };
        if checksum(step, state) == sum && best.is_none_or(|(s, _)| step > s) {
            best = Some((step, state));
        }
    }
    match best {
        Some((step, state)) => serde_json::from_slice(state)
            .map(|s| Some((step, s)))
            .map_err(|e| {
                err(
                    &path,
                    format!(
                        "the body's journal holds a state of another shape ({e}); delete it to \
                         start the body afresh"
                    ),
                )
            }),
        None if bytes.is_empty() => Ok(None),
        None => Err(err(
            &path,
            "the body's journal holds no whole record; delete it to start the body afresh".into(),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-journal-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn the_newest_step_is_read_back_and_none_before_any() {
        let d = dir("newest");
        assert_eq!(read::<Vec<f64>>(&d, "sim").unwrap(), None);
        let mut j = Journal::create(&d, "sim").unwrap();
        for step in 1..=5u64 {
            j.write(step, &vec![step as f64, 0.5]).unwrap();
        }
        assert_eq!(
            read::<Vec<f64>>(&d, "sim").unwrap(),
            Some((5, vec![5.0, 0.5]))
        );
        // Two slots, whatever the number of steps.
        assert!(std::fs::metadata(path(&d, "sim")).unwrap().len() <= 2 * SLOT as u64);
    }

    #[test]
    fn a_torn_slot_leaves_the_step_before() {
        let d = dir("torn");
        let mut j = Journal::create(&d, "sim").unwrap();
        j.write(6, &(6u64, "six")).unwrap();
        j.write(7, &(7u64, "seven")).unwrap();
        // Step 7's slot torn (its last bytes lost): step 6 is what remains.
        let mut bytes = std::fs::read(path(&d, "sim")).unwrap();
        let at = SLOT + HEADER + 3;
        bytes[at] ^= 0xff;
        std::fs::write(path(&d, "sim"), &bytes).unwrap();
        assert_eq!(
            read::<(u64, String)>(&d, "sim").unwrap(),
            Some((6, (6, "six".to_string())))
        );
        // Both torn: an error naming the file and the fix.
        bytes[HEADER + 1] ^= 0xff;
        std::fs::write(path(&d, "sim"), &bytes).unwrap();
        let e = read::<(u64, String)>(&d, "sim").unwrap_err();
        assert_eq!(e.path, path(&d, "sim"));
        assert!(e.message.contains("delete it"), "{}", e.message);
    }

    #[test]
    fn a_state_too_big_for_a_slot_is_refused() {
        let d = dir("big");
        let mut j = Journal::create(&d, "sim").unwrap();
        let e = j.write(1, &vec![0u8; 2000]).unwrap_err();
        assert!(
            e.message.contains("more than a journal slot"),
            "{}",
            e.message
        );
    }
}
