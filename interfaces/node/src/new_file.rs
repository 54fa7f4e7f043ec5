//! Opening a file a run writes without following what another user may have planted: in a
//! folder others may write (`/tmp`, a shared lab folder), a symlink at the file's name would
//! send the run's bytes wherever it points, and a FIFO would block the run for good. A file
//! is opened without following a link at its name, without waiting on a FIFO, and only if
//! it is a regular file; a whole file is written beside and renamed into place.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// `path` opened for writing from its start (made if missing, emptied if there): an error
/// if its name is a symlink, a FIFO, a device or a folder.
pub fn create(path: &Path) -> std::io::Result<File> {
    let mut o = OpenOptions::new();
    o.write(true).create(true);
    // Emptied only once it is known to be a regular file: a FIFO or a device is not touched.
    let file = open(o, path)?;
    file.set_len(0)?;
    Ok(file)
}

/// `path` opened for appending (made if missing), under the same rules as [`create`].
pub fn append(path: &Path) -> std::io::Result<File> {
    let mut o = OpenOptions::new();
    o.append(true).create(true);
    open(o, path)
}

/// `path` opened as `options` say (never truncating), under the rules of [`create`]: for a
/// file read and written in place, as the body's journal.
pub fn open(mut options: OpenOptions, path: &Path) -> std::io::Result<File> {
    let refuse = |what: &str| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{} is {what}, not a file: a run writes only regular files of its own \
                 (remove it, or name another path)",
                path.display()
            ),
        )
    };
    // Without following a link at the name (ELOOP), and without waiting for a FIFO's
    // reader (ENXIO): both are refusals.
    options
        .truncate(false)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK | libc::O_CLOEXEC);
    let file = match options.open(path) {
        Ok(f) => f,
        Err(e) if e.raw_os_error() == Some(libc::ELOOP) => return Err(refuse("a symlink")),
        Err(e) if e.raw_os_error() == Some(libc::ENXIO) => return Err(refuse("a FIFO")),
        Err(e) => return Err(e),
    };
    let kind = file.metadata()?.file_type();
    if kind.is_fifo() {
        return Err(refuse("a FIFO"));
    }
    if !kind.is_file() {
        return Err(refuse("no regular file (a device or a socket)"));
    }
    // Blocking again, as every file of ours is written.
    // SAFETY: fcntl on a descriptor we own, with the flags read from it.
    unsafe {
        use std::os::fd::AsRawFd;
        let fd = file.as_raw_fd();
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags >= 0 {
            libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK);
        }
    }
    Ok(file)
}

/// Writes `bytes` as the whole of `path`: into a new file beside it (made new, never
/// opened through a link), synced, then renamed over `path` — a link or a FIFO planted at
/// `path` is replaced, not followed, and a reader never sees half a file.
pub fn write_whole(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path.file_name().map_or_else(
        || std::ffi::OsString::from("file"),
        std::ffi::OsStr::to_os_string,
    );
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(&name);
    tmp_name.push(format!(".{}.tmp", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    let _ = std::fs::remove_file(&tmp);
    let mut f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(&tmp)?;
    let written = f.write_all(bytes).and_then(|()| f.sync_all());
    if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-new-file-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_planted_link_is_refused_and_its_target_untouched() {
        let d = dir("link");
        let target = d.join("precious");
        std::fs::write(&target, "precious\n").unwrap();
        std::os::unix::fs::symlink(&target, d.join("metrics.csv")).unwrap();
        let e = create(&d.join("metrics.csv")).unwrap_err();
        assert!(e.to_string().contains("is a symlink"), "{e}");
        assert!(append(&d.join("metrics.csv")).is_err());
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "precious\n");
        // Written whole, the link is replaced by the file; its target is untouched.
        write_whole(&d.join("metrics.csv"), b"step\n").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "precious\n");
        assert_eq!(
            std::fs::read_to_string(d.join("metrics.csv")).unwrap(),
            "step\n"
        );
        assert!(
            !std::fs::symlink_metadata(d.join("metrics.csv"))
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }

    #[test]
    fn a_fifo_is_refused_at_once_and_a_file_is_emptied_or_appended() {
        let d = dir("fifo");
        let fifo = d.join("percept.csv");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo with a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = create(&fifo).unwrap_err();
        assert!(e.to_string().contains("is a FIFO"), "{e}");
        let f = d.join("a.csv");
        std::fs::write(&f, "old\n").unwrap();
        append(&f).unwrap().write_all(b"more\n").unwrap();
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "old\nmore\n");
        create(&f).unwrap().write_all(b"new\n").unwrap();
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "new\n");
        assert!(create(&d).is_err(), "a folder");
    }
}
