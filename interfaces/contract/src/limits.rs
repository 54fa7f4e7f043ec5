//! The ranges the numbers of a config, world or experiment file must lie in, checked in one
//! place with their name and unit, and the one way such a file is read. A number that would
//! overflow a size, panic a `Duration` or hang a geometry pass is refused where it is written,
//! so `somnav check` (which runs exactly this) catches what `somnav run` would trip on.

use crate::FileError;
use std::fmt::Display;
use std::io::Read;
use std::path::Path;

/// The largest config, world or experiment file read (bytes): a hand-written file is a few KB.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// Every world coordinate lies within ±this (cm): a robot arena, not a city. It bounds the
/// simulator's spatial grid, and so its memory and start-up time.
pub const MAX_COORD_CM: f64 = 2000.0;

/// Most corners of a world's outer boundary, and most boxes, walls or pockets: the geometry
/// checks compare pieces pairwise.
pub const MAX_WORLD_PIECES: usize = 1000;

/// Reads the text file `path` (a `what`: "graph config", "world file", …), refused unless it
/// is a regular file of at most [`MAX_FILE_BYTES`] in UTF-8: a FIFO, a device or a directory
/// would block or mislead the reader. `fix` is the hint for a missing file.
pub fn read_text(path: &Path, what: &str, fix: &str) -> Result<String, FileError> {
    let err = |message: String| FileError {
        path: path.to_path_buf(),
        line: None,
        message,
    };
    let meta =
        std::fs::metadata(path).map_err(|e| err(format!("cannot read the {what} ({e}); {fix}")))?;
    if !meta.is_file() {
        let kind = if meta.is_dir() {
            "a folder"
        } else {
            "not a regular file (a FIFO, socket or device)"
        };
        return Err(err(format!(
            "the {what} is {kind}; give the path of a {what} file"
        )));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(err(format!(
            "the {what} is {} bytes, more than the {MAX_FILE_BYTES} a {what} may have; is it the \
             right file?",
            meta.len()
        )));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes))
        .map_err(|e| err(format!("cannot read the {what} ({e}); {fix}")))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(err(format!(
            "the {what} grew past {MAX_FILE_BYTES} bytes while read"
        )));
    }
    String::from_utf8(bytes).map_err(|e| {
        err(format!(
            "the {what} is not UTF-8 text (byte {}); is it the right file?",
            e.utf8_error().valid_up_to()
        ))
    })
}

/// A number as a person writes it: `1e-300`, not three hundred zeros.
fn shown(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e9).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Checks that the value `v` of key `name` lies in `[lo, hi]` (in `unit`): finite, and in range.
pub fn real(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<f64, String> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{name} = {} is out of range: it must be between {} and {} {unit}",
            shown(v),
            shown(lo),
            shown(hi)
        ))
    }
}

/// A realtime graph's pace, `rate_hz`: 0.01 to 1000 steps per second, wherever it is given
/// (the config, a live change, a process's node).
pub fn rate_hz(v: f64) -> Result<f64, String> {
    real("rate_hz", v, 0.01, 1000.0, "steps per second")
}

/// Checks that the integer `v` of key `name` lies in `[lo, hi]` (in `unit`).
pub fn whole<T: PartialOrd + Display + Copy>(
    name: &str,
    v: T,
    lo: T,
    hi: T,
    unit: &str,
) -> Result<T, String> {
    if lo <= v && v <= hi {
        Ok(v)
    } else {
        Err(format!(
            "{name} = {v} is out of range: it must be between {lo} and {hi} {unit}"
        ))
    }
}

/// The product of sizes `a × b`, refused (not wrapped) when it overflows or exceeds `max`.
pub fn product(name: &str, a: usize, b: usize, max: usize, unit: &str) -> Result<usize, String> {
    match a.checked_mul(b) {
        Some(n) if n <= max => Ok(n),
        _ => Err(format!(
            "{name} = {a} × {b} is out of range: at most {max} {unit}"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-limits-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn ranges_name_the_key_the_bounds_and_the_unit() {
        assert_eq!(
            real("rate_hz", 20.0, 0.01, 1000.0, "steps per second"),
            Ok(20.0)
        );
        let e = real("rate_hz", 1e-300, 0.01, 1000.0, "steps per second").unwrap_err();
        assert_eq!(
            e,
            "rate_hz = 1e-300 is out of range: it must be between 0.01 and 1000 steps per second"
        );
        assert!(real("x", f64::NAN, 0.0, 1.0, "cm").is_err());
        assert!(real("x", f64::INFINITY, 0.0, f64::MAX, "cm").is_err());
        assert_eq!(whole("seeds", 3u64, 1, 10, "seeds"), Ok(3));
        assert!(whole("seeds", 11u64, 1, 10, "seeds").is_err());
    }

    #[test]
    fn a_product_that_overflows_is_refused_not_wrapped() {
        assert_eq!(product("kohonen", 10, 10, 512, "neurons"), Ok(100));
        // 2^32 × 2^32 wraps to 0 in u64: refused, not an empty map.
        let e = product("kohonen", 1 << 32, 1 << 32, 512, "neurons").unwrap_err();
        assert!(e.contains("at most 512 neurons"), "{e}");
        assert!(product("kohonen", 23, 23, 512, "neurons").is_err());
    }

    #[test]
    fn only_a_regular_text_file_of_a_sane_size_is_read() {
        let d = scratch("read");
        let ok = d.join("a.toml");
        std::fs::write(&ok, "x = 1\n").unwrap();
        assert_eq!(read_text(&ok, "graph config", "").unwrap(), "x = 1\n");
        let e = read_text(&d, "graph config", "").unwrap_err();
        assert!(e.message.contains("is a folder"), "{}", e.message);
        let missing = read_text(&d.join("no.toml"), "world file", "check the path").unwrap_err();
        assert!(
            missing.message.contains("check the path"),
            "{}",
            missing.message
        );
        let big = d.join("big.toml");
        std::fs::write(&big, vec![b'#'; MAX_FILE_BYTES as usize + 1]).unwrap();
        let e = read_text(&big, "world file", "").unwrap_err();
        assert!(e.message.contains("more than the"), "{}", e.message);
        let bin = d.join("bin.toml");
        std::fs::write(&bin, [0x61, 0xff, 0xfe]).unwrap();
        let e = read_text(&bin, "world file", "").unwrap_err();
        assert!(e.message.contains("not UTF-8"), "{}", e.message);
        // A FIFO is refused without opening it (opening would wait for a writer).
        let fifo = d.join("fifo.toml");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            let e = read_text(&fifo, "world file", "").unwrap_err();
            assert!(e.message.contains("not a regular file"), "{}", e.message);
        }
    }
}
