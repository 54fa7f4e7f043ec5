//! How much room is left on the disk a recording goes to: a recording stops itself before
//! its disk is full, so what it holds stays whole and readable (a write that fails half-way
//! leaves a file the stock tools cannot finish, and Rerun's file writer gives up at it).

use std::os::unix::ffi::OsStrExt;
use std::path::Path;

/// What a recording leaves free on its disk: room for what is in flight when it stops (a
/// lockstep graph records ~0.45 MB per 1 000 steps and its sinks buffer a few MB) and for
/// the file's footer.
pub const RESERVE: u64 = 16 << 20;

/// The bytes this user may still write on the file system that holds `file` (whose folder
/// must exist), or `None` if it cannot be asked.
pub fn free_bytes(file: &Path) -> Option<u64> {
    let dir = file
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: statvfs fills the struct it is given from a NUL-terminated path; an all-zero
    // statvfs is a valid value of it.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: as above.
    let ok = unsafe { libc::statvfs(c.as_ptr(), &mut st) } == 0;
    ok.then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_free_space_of_a_real_disk_is_known_and_that_of_no_folder_is_not() {
        let here = std::env::temp_dir().join("any.rrd");
        assert!(free_bytes(&here).is_some_and(|b| b > 0));
        assert_eq!(free_bytes(Path::new("/no/such/folder/run.rrd")), None);
    }
}
