//! One service's record file, in the stock iceoryx2 format that `iox2 service record` writes
//! and `iox2 service replay -i FILE` plays (crate `iceoryx2-userland-record-and-replay`,
//! "human readable": a TOML header, the line `### Recorded Data Start ###`, then per message
//! four lines — `time:`, `sys head:`, `usr head:`, `payload:` with hex bytes — and a blank one).
//!
//! The header is written and read by the crate itself. The records are written here, because
//! the crate's `Recorder` makes seven unbuffered `write` calls per message (a lockstep graph
//! sends ~30 000 a second) and its reader one `read` call per byte; [`RawWriter`] appends
//! whole records in one `write` per drain, and [`RawReader`] parses a file read at once. A
//! test reads what [`RawWriter`] wrote back with the crate's own reader.
//!
//! A recorder killed mid-write leaves at most one torn record at the end: [`RawReader`] keeps
//! the records before it and reports the tail, and [`RawWriter::resume`] cuts it off before
//! appending, so the file is whole again for the stock tools.

use iceoryx2::prelude::{MessagingPattern, SemanticString as _, ServiceName};
use iceoryx2_userland_record_and_replay::prelude::{
    DataRepresentation, FilePath, RecorderBuilder, ReplayerOpener, ServiceTypes,
};
pub use iceoryx2_userland_record_and_replay::record::Record;
use iceoryx2_userland_record_and_replay::record_header::RecordHeader;
use somnav_interfaces::FileError;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The line that ends the header.
const START: &[u8] = b"### Recorded Data Start ###\n";
/// The four line prefixes of a record, each 10 bytes as the stock reader expects.
const PREFIXES: [&[u8]; 4] = [b"time:     ", b"sys head: ", b"usr head: ", b"payload:  "];

fn fail(path: &Path, message: String) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: None,
        message,
    }
}

fn file_path(path: &Path) -> Result<FilePath, FileError> {
    FilePath::new(path.as_os_str().as_encoded_bytes()).map_err(|e| {
        fail(
            path,
            format!("is no path iceoryx2 takes ({e:?}); use a shorter, plain one"),
        )
    })
}

/// Refuses what no reader should open: a FIFO would block it for good, a device (a symlink
/// to `/dev/zero`) feed it without end, a folder mislead it. A record file is a regular file,
/// whatever a link to it is.
fn regular(path: &Path) -> Result<(), FileError> {
    let meta = std::fs::metadata(path).map_err(|e| fail(path, format!("cannot read ({e})")))?;
    if meta.is_file() {
        return Ok(());
    }
    let kind = if meta.is_dir() {
        "a folder"
    } else {
        "not a regular file (a FIFO, socket or device)"
    };
    Err(fail(
        path,
        format!(
            "is {kind}: a raw recording's files are regular files, written by `somnav run --raw`"
        ),
    ))
}

/// The header of the record file at `path`, read by the stock reader.
pub fn header(path: &Path) -> Result<RecordHeader, FileError> {
    regular(path)?;
    let replayer = ReplayerOpener::new(&file_path(path)?)
        .data_representation(DataRepresentation::HumanReadable)
        .open()
        .map_err(|e| {
            fail(
                path,
                format!(
                    "is no iceoryx2 record file ({e:?}); a raw recording's files are written \
                     by `somnav run --raw` or `iox2 service record`"
                ),
            )
        })?;
    Ok(replayer.header().clone())
}

/// The whole file at `path` as the stock reader reads it (one `read` per byte: slow, but the
/// crate's own code, against which our reader and writer are checked).
pub fn read_stock(path: &Path) -> Result<(RecordHeader, Vec<Record>), FileError> {
    regular(path)?;
    let replayer = ReplayerOpener::new(&file_path(path)?)
        .data_representation(DataRepresentation::HumanReadable)
        .open()
        .map_err(|e| fail(path, format!("the stock reader cannot open it ({e:?})")))?;
    let header = replayer.header().clone();
    let records = replayer.read_into_buffer().map_err(|e| {
        fail(
            path,
            format!("the stock reader cannot read it whole ({e:?})"),
        )
    })?;
    Ok((header, records))
}

/// Appends records to one service's file.
pub struct RawWriter {
    file: File,
    path: PathBuf,
    buf: Vec<u8>,
    /// The last record's time: the format allows none earlier.
    last_ms: u64,
    /// Records written (or waiting in the buffer) by this writer.
    written: u64,
}

/// Appends `bytes` as the stock hex: two lower-case digits and a space each (a percept is
/// 4 KB: this is most of the recorder's work, so one table lookup per byte).
fn hex(out: &mut Vec<u8>, bytes: &[u8]) {
    const TABLE: [[u8; 3]; 256] = {
        const DIGITS: &[u8; 16] = b"0123456789abcdef";
        let mut t = [[0u8; 3]; 256];
        let mut i = 0;
        while i < 256 {
            t[i] = [DIGITS[i >> 4], DIGITS[i & 15], b' '];
            i += 1;
        }
        t
    };
    let start = out.len();
    out.resize(start + bytes.len() * 3, 0);
    for (slot, &b) in out[start..].chunks_exact_mut(3).zip(bytes) {
        slot.copy_from_slice(&TABLE[usize::from(b)]);
    }
}

impl RawWriter {
    /// Creates the file of service `service` with types `types` (it must not exist).
    pub fn create(
        path: &Path,
        service: &str,
        types: &ServiceTypes,
    ) -> Result<RawWriter, FileError> {
        let name = ServiceName::new(service)
            .map_err(|e| fail(path, format!("service name '{service}': {e:?}")))?;
        RecorderBuilder::new(types)
            .data_representation(DataRepresentation::HumanReadable)
            .messaging_pattern(MessagingPattern::PublishSubscribe)
            .create(&file_path(path)?, &name)
            .map_err(|e| {
                fail(
                    path,
                    format!("cannot create the record file ({e:?}); is the folder writable?"),
                )
            })?;
        RawWriter::append_to(path, 0)
    }

    /// Goes on writing the file at `path`, which must hold service `service` with `types`:
    /// a torn last record (the recorder was killed) is cut off first. Returns the writer and
    /// what the file held.
    pub fn resume(
        path: &Path,
        service: &str,
        types: &ServiceTypes,
    ) -> Result<(RawWriter, RawReader), FileError> {
        let held = RawReader::open(path)?;
        held.expect(service, types)?;
        if let Some(d) = &held.damage {
            // Appending after the damage would hide it; cutting it would lose what follows.
            return Err(fail(
                path,
                format!("{d}: not resumed (move the file aside to record anew)"),
            ));
        }
        if held.torn > 0 {
            let f = OpenOptions::new()
                .write(true)
                .open(path)
                .map_err(|e| fail(path, format!("cannot open to cut its torn end ({e})")))?;
            f.set_len(held.whole_len as u64)
                .map_err(|e| fail(path, format!("cannot cut its torn end ({e})")))?;
        }
        let last = held
            .records
            .last()
            .map_or(0, |r| r.timestamp.as_millis() as u64);
        Ok((RawWriter::append_to(path, last)?, held))
    }

    fn append_to(path: &Path, last_ms: u64) -> Result<RawWriter, FileError> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| fail(path, format!("cannot open to append ({e})")))?;
        Ok(RawWriter {
            file,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(1 << 16),
            last_ms,
            written: 0,
        })
    }

    /// Adds one record at `time` since the recording began (kept in order: a time before
    /// the last is written as the last's, the format allows no step back).
    pub fn push(&mut self, time: Duration, system_header: &[u8], payload: &[u8]) {
        let ms = (time.as_millis() as u64).max(self.last_ms);
        self.last_ms = ms;
        let b = &mut self.buf;
        b.extend_from_slice(PREFIXES[0]);
        b.extend_from_slice(ms.to_string().as_bytes());
        b.push(b'\n');
        b.extend_from_slice(PREFIXES[1]);
        hex(b, system_header);
        b.push(b'\n');
        b.extend_from_slice(PREFIXES[2]);
        b.push(b'\n');
        b.extend_from_slice(PREFIXES[3]);
        hex(b, payload);
        b.extend_from_slice(b"\n\n");
        self.written += 1;
    }

    /// Writes the records waiting, whole, in one call.
    pub fn flush(&mut self) -> Result<(), FileError> {
        if self.buf.is_empty() {
            return Ok(());
        }
        self.file
            .write_all(&self.buf)
            .map_err(|e| fail(&self.path, format!("cannot write ({e}); is the disk full?")))?;
        self.buf.clear();
        Ok(())
    }

    /// Records pushed by this writer.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Bytes waiting to be written.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }
}

/// Everything one record file holds.
pub struct RawReader {
    /// The file.
    pub path: PathBuf,
    /// Its header: service name, types, iceoryx2 version.
    pub header: RecordHeader,
    /// Its whole records, in order.
    pub records: Vec<Record>,
    /// Bytes of a torn last record after them (a recorder killed mid-write), 0 if none.
    pub torn: usize,
    /// The file's length up to the end of its last whole record.
    pub whole_len: usize,
    /// Where the file is damaged, if it is (a record that is not one, before the end): the
    /// records before it are read, nothing after it.
    pub damage: Option<String>,
}

/// The value of one hex digit.
fn nibble(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// The bytes of a line of whitespace-separated hex pairs.
fn unhex(line: &[u8]) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(line.len() / 3 + 1);
    for word in line
        .split(|c| c.is_ascii_whitespace())
        .filter(|w| !w.is_empty())
    {
        match word {
            [h, l] => out.push(nibble(*h)? << 4 | nibble(*l)?),
            [l] => out.push(nibble(*l)?),
            _ => return None,
        }
    }
    Some(out)
}

/// One record from its four lines (time, system header, user header, payload), checked
/// against the sizes the file's header gives and the time of the record before.
fn record_of(
    lines: [&[u8]; 4],
    (sys_len, usr_len, payload_len): (usize, usize, usize),
    last_ms: u64,
) -> Result<Record, String> {
    let ms: u64 = std::str::from_utf8(lines[0])
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .ok_or("its time is no number of milliseconds")?;
    if ms < last_ms {
        return Err("its time is before the previous record's".into());
    }
    let [sys, usr, payload] = [lines[1], lines[2], lines[3]].map(unhex);
    let (Some(sys), Some(usr), Some(payload)) = (sys, usr, payload) else {
        return Err("a line holds something that is not hex bytes".into());
    };
    if sys.len() != sys_len || usr.len() != usr_len || payload.len() != payload_len {
        return Err(format!(
            "it holds {}/{}/{} bytes of header/user header/payload, the header says \
             {sys_len}/{usr_len}/{payload_len}",
            sys.len(),
            usr.len(),
            payload.len()
        ));
    }
    Ok(Record {
        timestamp: Duration::from_millis(ms),
        system_header: sys,
        user_header: usr,
        payload,
    })
}

impl RawReader {
    /// Reads the record file at `path`: its header by the stock reader, its records here. A
    /// torn last record is no error (see [`RawReader::torn`]); at a bad one before it the
    /// reading stops, the records before it kept (see [`RawReader::damage`]).
    pub fn open(path: &Path) -> Result<RawReader, FileError> {
        let header = header(path)?;
        let bytes = std::fs::read(path).map_err(|e| fail(path, format!("cannot read ({e})")))?;
        let start = bytes
            .windows(START.len())
            .position(|w| w == START)
            .map(|i| i + START.len())
            .ok_or_else(|| fail(path, "has no '### Recorded Data Start ###' line".into()))?;
        let size =
            |t: &iceoryx2::service::static_config::message_type_details::TypeDetail| t.size();
        let (sys_len, usr_len, payload_len) = (
            size(&header.details.types.system_header),
            size(&header.details.types.user_header),
            size(&header.details.types.payload),
        );
        let mut records = Vec::new();
        let mut at = start;
        let mut whole_len;
        let mut last_ms = 0;
        let mut damage = None;
        loop {
            while bytes.get(at) == Some(&b'\n') {
                at += 1;
            }
            whole_len = at;
            if at >= bytes.len() {
                break;
            }
            let record_at = at;
            let mut lines: [&[u8]; 4] = [&[]; 4];
            let mut complete = true;
            for (i, prefix) in PREFIXES.iter().enumerate() {
                let Some(end) = bytes[at..].iter().position(|&c| c == b'\n') else {
                    complete = false;
                    break;
                };
                let line = &bytes[at..at + end];
                at += end + 1;
                if !line.starts_with(prefix) {
                    lines = [&[]; 4];
                    damage = Some(format!(
                        "a line that should start with '{}' does not",
                        String::from_utf8_lossy(prefix).trim_end()
                    ));
                    break;
                }
                lines[i] = &line[prefix.len()..];
            }
            if !complete && damage.is_none() {
                break;
            }
            let record = damage.take().map_or_else(
                || record_of(lines, (sys_len, usr_len, payload_len), last_ms),
                Err,
            );
            let record = match record {
                Ok(r) => r,
                Err(what) => {
                    // The reading stops here: the records before are whole, and kept.
                    whole_len = record_at;
                    let before = match records.len() {
                        1 => "the record before it is read".to_string(),
                        n => format!("the {n} records before it are read"),
                    };
                    damage = Some(format!(
                        "record {} (byte {record_at}) is damaged: {what}; {before}, nothing \
                         after it",
                        records.len() + 1
                    ));
                    break;
                }
            };
            last_ms = record.timestamp.as_millis() as u64;
            records.push(record);
        }
        // What follows the last whole record and its blank line is a torn one (unless the
        // file is damaged there).
        let torn = if damage.is_some() {
            0
        } else {
            bytes.len() - whole_len
        };
        Ok(RawReader {
            path: path.to_path_buf(),
            header,
            records,
            torn,
            whole_len,
            damage,
        })
    }

    /// The service the file holds.
    pub fn service(&self) -> String {
        self.header.service_name.as_str().to_string()
    }

    /// Checks the file holds service `service` with `types`, else says what it holds and
    /// what to do.
    pub fn expect(&self, service: &str, types: &ServiceTypes) -> Result<(), FileError> {
        let got = self.service();
        if got != service {
            return Err(fail(
                &self.path,
                format!(
                    "holds service '{got}', not '{service}'; a file of another service or \
                     graph was put here: move it away"
                ),
            ));
        }
        if &self.header.details.types != types {
            return Err(fail(
                &self.path,
                format!(
                    "holds '{}' of {} bytes, this build's '{service}' is '{}' of {} bytes: it \
                     was recorded with another payload layout; read it with the somnav build \
                     that recorded it",
                    self.header.details.types.payload.type_name(),
                    self.header.details.types.payload.size(),
                    types.payload.type_name(),
                    types.payload.size()
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::static_config::message_type_details::{TypeDetail, TypeVariant};

    #[test]
    fn a_fifo_a_device_and_a_folder_are_refused_without_reading_them() {
        let dir = std::env::temp_dir().join(format!("somnav-raw-kinds-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("folder.iox2")).unwrap();
        let fifo = dir.join("fifo.iox2");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a NUL-terminated path of this frame.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let zero = dir.join("zero.iox2");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        for (f, kind) in [
            (fifo, "not a regular file"),
            (zero, "not a regular file"),
            (dir.join("folder.iox2"), "a folder"),
        ] {
            // Returns (a FIFO opened for reading would block, /dev/zero never end).
            let Err(e) = RawReader::open(&f) else {
                panic!("{} was read", f.display())
            };
            let e = e.to_string();
            assert!(
                e.contains(kind) && e.contains(&f.display().to_string()),
                "{e}"
            );
            let Err(e) = header(&f) else {
                panic!("{} was read", f.display())
            };
            let e = e.to_string();
            assert!(e.contains(kind), "{e}");
        }
    }

    fn types() -> ServiceTypes {
        ServiceTypes {
            payload: TypeDetail::new::<u64>(TypeVariant::FixedSize),
            user_header: TypeDetail::new::<()>(TypeVariant::FixedSize),
            system_header: TypeDetail::new::<[u8; 4]>(TypeVariant::FixedSize),
        }
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-raw-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn hex_is_the_stock_spelling() {
        let mut out = Vec::new();
        hex(&mut out, &[0x00, 0x0f, 0xa5, 0xff]);
        assert_eq!(out, b"00 0f a5 ff ");
        assert_eq!(unhex(b"00 0f a5 ff "), Some(vec![0, 15, 0xa5, 0xff]));
        assert_eq!(unhex(b""), Some(vec![]));
        assert_eq!(unhex(b"0g"), None);
        assert_eq!(unhex(b"123"), None);
    }

    #[test]
    fn what_the_writer_writes_the_stock_reader_reads() {
        let d = dir("stock");
        let f = d.join("s.iox2");
        let mut w = RawWriter::create(&f, "somnav/g/s", &types()).unwrap();
        w.push(Duration::from_millis(3), &[1, 2, 3, 4], &7u64.to_le_bytes());
        // A time before the last is kept at the last.
        w.push(
            Duration::from_millis(1),
            &[5, 6, 7, 8],
            &u64::MAX.to_le_bytes(),
        );
        w.flush().unwrap();
        assert_eq!(w.written(), 2);
        let stock = ReplayerOpener::new(&file_path(&f).unwrap())
            .data_representation(DataRepresentation::HumanReadable)
            .open()
            .unwrap();
        assert_eq!(stock.header().service_name.as_str(), "somnav/g/s");
        assert_eq!(stock.header().details.types, types());
        let got = stock.read_into_buffer().unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(
            (
                got[0].timestamp,
                &got[0].system_header[..],
                &got[0].payload[..]
            ),
            (
                Duration::from_millis(3),
                &[1u8, 2, 3, 4][..],
                &7u64.to_le_bytes()[..]
            )
        );
        assert_eq!(got[1].timestamp, Duration::from_millis(3));
        assert!(got[0].user_header.is_empty());
        // And ours reads the same.
        let ours = RawReader::open(&f).unwrap();
        assert_eq!((ours.records.len(), ours.torn), (2, 0));
        assert_eq!(ours.records[1].payload, u64::MAX.to_le_bytes());
        assert_eq!(ours.whole_len as u64, std::fs::metadata(&f).unwrap().len());
    }

    #[test]
    fn a_torn_last_record_is_kept_out_and_cut_off_on_resume() {
        let d = dir("torn");
        let f = d.join("s.iox2");
        let mut w = RawWriter::create(&f, "somnav/g/s", &types()).unwrap();
        for i in 0..3u64 {
            w.push(Duration::from_millis(i), &[0; 4], &i.to_le_bytes());
        }
        w.flush().unwrap();
        drop(w);
        let whole = std::fs::metadata(&f).unwrap().len();
        // A kill -9 in the middle of the next write.
        let mut raw = OpenOptions::new().append(true).open(&f).unwrap();
        raw.write_all(b"time:     9\nsys head: 00 00 ").unwrap();
        let r = RawReader::open(&f).unwrap();
        assert_eq!(r.records.len(), 3);
        assert_eq!((r.torn, r.whole_len as u64), (28, whole));
        // Resumed: cut, then appended; the stock reader reads all of it again.
        let (mut w, held) = RawWriter::resume(&f, "somnav/g/s", &types()).unwrap();
        assert_eq!(held.records.len(), 3);
        w.push(Duration::from_millis(1), &[0; 4], &3u64.to_le_bytes());
        w.flush().unwrap();
        let stock = ReplayerOpener::new(&file_path(&f).unwrap())
            .open()
            .unwrap()
            .read_into_buffer()
            .unwrap();
        assert_eq!(stock.len(), 4);
        assert_eq!(
            stock[3].timestamp,
            Duration::from_millis(2),
            "never back in time"
        );
    }

    #[test]
    fn another_service_or_layout_or_a_damaged_record_is_named() {
        let d = dir("bad");
        let f = d.join("s.iox2");
        let mut w = RawWriter::create(&f, "somnav/g/s", &types()).unwrap();
        for (ms, v) in [(3, 1u64), (5, 2), (9, 3)] {
            w.push(Duration::from_millis(ms), &[0; 4], &v.to_le_bytes());
        }
        w.flush().unwrap();
        let e = RawWriter::resume(&f, "somnav/g/other", &types())
            .err()
            .unwrap();
        assert!(e.message.contains("holds service 'somnav/g/s'"), "{e}");
        let other = ServiceTypes {
            payload: TypeDetail::new::<u32>(TypeVariant::FixedSize),
            ..types()
        };
        let e = RawWriter::resume(&f, "somnav/g/s", &other).err().unwrap();
        assert!(e.message.contains("another payload layout"), "{e}");
        // A record damaged in the middle (a non-hex byte, a time going back, a wrong size):
        // the records before it are read and the damage named; nothing after it is read, and
        // a resume refuses the file rather than hide or cut the damage.
        let text = std::fs::read_to_string(&f).unwrap();
        for (damaged, what) in [
            (text.replace("payload:  02", "payload:  zz"), "not hex"),
            (
                text.replace("time:     5", "time:     1"),
                "before the previous",
            ),
            (
                text.replace("payload:  02", "payload:  02 07"),
                "the header says",
            ),
        ] {
            std::fs::write(&f, format!("{damaged}time:     12\n")).unwrap();
            let r = RawReader::open(&f).unwrap();
            assert_eq!(r.records.len(), 1, "{what}");
            assert_eq!(r.records[0].payload, 1u64.to_le_bytes());
            let d = r.damage.unwrap();
            assert!(
                d.starts_with("record 2 (byte ")
                    && d.contains(what)
                    && d.ends_with("the record before it is read, nothing after it"),
                "{d}"
            );
            assert_eq!(r.torn, 0);
            let e = RawWriter::resume(&f, "somnav/g/s", &types()).err().unwrap();
            assert!(e.message.contains("not resumed"), "{e}");
        }
        // Not a record file at all.
        std::fs::write(&f, "hello\n").unwrap();
        let e = RawReader::open(&f).err().unwrap();
        assert!(e.message.contains("is no iceoryx2 record file"), "{e}");
        assert!(RawReader::open(&d.join("missing.iox2")).is_err());
    }
}
