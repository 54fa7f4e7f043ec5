//! A file that lives in this process's memory only (a memfd): how the launcher hands a
//! process its node, and how a process gives iceoryx2 its domain's config (iceoryx2 reads a
//! config from a path only). No file on disk that could go, grow or be swapped meanwhile.

use std::ffi::CStr;
use std::io::Write;
use std::os::fd::{FromRawFd, OwnedFd};

/// A new memory file named `name` (as `/proc/PID/fd` shows it) holding `text`; closed on
/// exec, so no child started meanwhile inherits it.
pub fn holding(name: &CStr, text: &[u8]) -> std::io::Result<OwnedFd> {
    // SAFETY: memfd_create takes a NUL-terminated name and flags; it returns a new
    // descriptor or -1, which is checked.
    let raw = unsafe { libc::memfd_create(name.as_ptr(), libc::MFD_CLOEXEC) };
    if raw < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `raw` is a new descriptor of this process's that nothing else owns.
    let fd = unsafe { OwnedFd::from_raw_fd(raw) };
    std::fs::File::from(fd.try_clone()?).write_all(text)?;
    Ok(fd)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::fd::AsRawFd;

    #[test]
    fn a_memory_file_reads_back_through_its_proc_path() {
        let fd = holding(c"somnav-test", b"[global]\nprefix = 'x'\n").unwrap();
        let path = format!("/proc/self/fd/{}", fd.as_raw_fd());
        assert_eq!(
            std::fs::read_to_string(path).unwrap(),
            "[global]\nprefix = 'x'\n"
        );
    }
}
