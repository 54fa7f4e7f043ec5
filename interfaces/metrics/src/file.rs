//! Files a run leaves behind (checkpoints, `metrics.csv`, summaries, figures) are written
//! atomically: to a temporary file beside the target, synced, then renamed into place, so a
//! crash leaves the old file or the new one, never half of either.

use somnav_interfaces::FileError;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// A file being written under a temporary name; [`AtomicFile::commit`] puts it in place, a
/// drop without a commit removes it.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
}

fn io_err(path: &Path, what: &str, e: io::Error) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: None,
        message: format!("cannot {what} ({e}); check that the folder exists and is writable"),
    }
}

impl AtomicFile {
    /// Starts writing `path` (the folder must exist); the data goes to `.<name>.tmp` beside it.
    pub fn create(path: &Path) -> Result<AtomicFile, FileError> {
        let name = path
            .file_name()
            .map_or("out".into(), |n| n.to_string_lossy().into_owned());
        let tmp = path.with_file_name(format!(".{name}.tmp"));
        // Made new (O_EXCL, which follows no link): a file or a link left or planted at the
        // name is removed first, and if it cannot be, the write fails rather than follow it.
        let _ = std::fs::remove_file(&tmp);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| io_err(&tmp, "create", e))?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            out: Some(BufWriter::new(file)),
        })
    }

    /// The file it will become.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes, syncs and renames the file into place, then syncs the folder. Whatever fails
    /// (a full disk fails the flush or the sync), the temporary is removed: the old file stays
    /// as it was and nothing half-written is left beside it.
    pub fn commit(mut self) -> Result<(), FileError> {
        let Some(out) = self.out.take() else {
            return Ok(());
        };
        let placed = out
            .into_inner()
            .map_err(|e| io_err(&self.tmp, "write", e.into_error()))
            .and_then(|file| file.sync_all().map_err(|e| io_err(&self.tmp, "sync", e)))
            .and_then(|()| {
                std::fs::rename(&self.tmp, &self.path)
                    .map_err(|e| io_err(&self.path, "rename into place", e))
            });
        if placed.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        placed?;
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = File::open(dir)
        {
            let _ = d.sync_all();
        }
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        match &mut self.out {
            Some(o) => o.write(buf),
            None => Err(io::Error::other("the file was committed already")),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        match &mut self.out {
            Some(o) => o.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `path` in one go through an [`AtomicFile`].
pub fn atomic_write(
    path: &Path,
    body: impl FnOnce(&mut AtomicFile) -> io::Result<()>,
) -> Result<(), FileError> {
    let mut f = AtomicFile::create(path)?;
    body(&mut f).map_err(|e| io_err(&f.tmp, "write", e))?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-atomic-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_file_appears_whole_only_at_commit() {
        let d = dir("commit");
        let p = d.join("m.csv");
        std::fs::write(&p, "old\n").unwrap();
        let mut f = AtomicFile::create(&p).unwrap();
        writeln!(f, "new").unwrap();
        f.flush().unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "old\n",
            "not in place yet"
        );
        assert!(d.join(".m.csv.tmp").exists());
        f.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new\n");
        assert!(!d.join(".m.csv.tmp").exists());
    }

    #[test]
    fn a_commit_that_fails_leaves_the_old_one_and_no_temporary() {
        let d = dir("commit-fails");
        // Where the file goes is a folder with something in it: the rename fails.
        let p = d.join("q.json");
        std::fs::create_dir_all(p.join("inside")).unwrap();
        let mut f = AtomicFile::create(&p).unwrap();
        writeln!(f, "new").unwrap();
        let e = f.commit().unwrap_err();
        assert!(e.message.contains("rename into place"), "{e}");
        assert!(p.join("inside").is_dir(), "what was there stays");
        assert!(!d.join(".q.json.tmp").exists(), "the temporary is removed");
    }

    #[test]
    fn a_dropped_file_leaves_the_old_one_and_no_temporary() {
        let d = dir("drop");
        let p = d.join("s.md");
        std::fs::write(&p, "old").unwrap();
        let e = atomic_write(&p, |f| {
            f.write_all(b"half")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(e.message.contains("disk full"), "{e}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        assert!(!d.join(".s.md.tmp").exists());
        let e = atomic_write(&d.join("no/such/dir/x"), |_| Ok(())).unwrap_err();
        assert!(e.message.contains("writable"), "{e}");
    }
}
