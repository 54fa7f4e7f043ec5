//! Checkpoints asked now (`somnav top`'s `c`): the launcher signals each process of its host
//! that catches SIGUSR1 (the learners, the motor: those that checkpoint), which saves its
//! state at its next turn and says so in the event log.

use crate::supervise::Slot;

/// Whether the `/proc/<pid>/status` text `status` says the process catches signal `signo`
/// (its `SigCgt` mask, hexadecimal, bit `signo - 1`).
pub(super) fn catches(status: &str, signo: i32) -> bool {
    status
        .lines()
        .find_map(|l| l.strip_prefix("SigCgt:"))
        .and_then(|mask| u64::from_str_radix(mask.trim(), 16).ok())
        .is_some_and(|mask| signo >= 1 && mask & (1 << (signo - 1)) != 0)
}

/// Asks each running process of `slots` that takes the ask for its checkpoint now: the
/// names of those asked.
pub(super) fn ask(slots: &[Slot]) -> Vec<&str> {
    let mut asked = Vec::new();
    for s in slots.iter().filter(|s| s.pid() != 0) {
        let pid = s.pid();
        let listens = std::fs::read_to_string(format!("/proc/{pid}/status"))
            .is_ok_and(|st| catches(&st, libc::SIGUSR1));
        // SAFETY: kill only sends a signal, to a child of this launcher that catches it.
        if listens && unsafe { libc::kill(pid as libc::pid_t, libc::SIGUSR1) } == 0 {
            asked.push(s.name());
        }
    }
    asked
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_caught_signals_are_read_off_the_sigcgt_mask() {
        // 0x200 is bit 9: signal 10, SIGUSR1 on Linux; 0x4002 is SIGINT (2) and SIGTERM (15).
        let status =
            "Name:\tsomnav-q-learner\nSigBlk:\t0000000000000000\nSigCgt:\t0000000000004202\n";
        assert!(catches(status, 10));
        assert!(catches(status, 2) && catches(status, 15));
        assert!(!catches(status, 12));
        assert!(!catches("Name: x\n", 10));
        assert!(!catches("SigCgt:\tzz\n", 10));
        // This test process does not catch SIGUSR1.
        let me = std::fs::read_to_string("/proc/self/status").unwrap();
        assert!(!catches(&me, libc::SIGUSR1));
    }
}
