//! Where a child of the launcher runs: it dies with the launcher (PR_SET_PDEATHSIG), in a
//! process group of its own or the launcher's, at a nice value, on the CPUs `[ipc] affinity`
//! gives its role — all set between the fork and the exec, so every thread it starts
//! inherits them.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Where the process binaries are: `$SOMNAV_BIN_DIR`, else beside the launcher.
pub fn bin_dir() -> std::io::Result<PathBuf> {
    if let Some(d) = std::env::var_os("SOMNAV_BIN_DIR") {
        return Ok(PathBuf::from(d));
    }
    let exe = std::env::current_exe()?;
    Ok(exe
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".")))
}

/// Which process group a child joins.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// A group of its own: a Ctrl-C on the terminal reaches the launcher alone, which stops
    /// the graph in order (upstream first, so every frame sent is learnt).
    Own,
    /// The launcher's.
    Launcher,
}

/// Sets up the child `cmd` starts, between its fork and its exec: it gets SIGTERM when the
/// launcher dies, joins `group`, runs at `nice` and on `cpus` (`[ipc] affinity`), which
/// every thread it starts later inherits.
pub fn as_child(cmd: &mut Command, group: Group, nice: i32, cpus: Option<Vec<usize>>) {
    // Built before the fork: the child only makes system calls.
    let set = cpus.map(|c| cpu_set(&c));
    // SAFETY: prctl, setpgid, setpriority and sched_setaffinity are async-signal-safe and
    // touch only the calling (child) process.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if group == Group::Own && libc::setpgid(0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if nice != 0 {
                libc::setpriority(libc::PRIO_PROCESS, 0, nice);
            }
            if let Some(set) = &set
                && libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// `cpus` as the kernel's CPU set.
fn cpu_set(cpus: &[usize]) -> libc::cpu_set_t {
    // SAFETY: an all-zero cpu_set_t is the empty set; CPU_SET only writes into it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    set
}

/// Moves the calling thread onto `cpus` (a reader that stands in for a process of the
/// graph, as the bench's, goes where that process would).
pub fn run_on(cpus: &[usize]) -> std::io::Result<()> {
    let set = cpu_set(cpus);
    // SAFETY: the set lives on this frame; the call changes only this thread.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// The CPUs the launcher may run on, in order (what its children would inherit).
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: an all-zero cpu_set_t is valid; sched_getaffinity fills it for this thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}
