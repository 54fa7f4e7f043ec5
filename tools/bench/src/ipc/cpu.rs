//! CPU time a process has used, from `/proc`: the scheduler's run time of each of its threads
//! (`/proc/<pid>/task/<tid>/schedstat`, nanoseconds), so a process that wakes for a few
//! microseconds twenty times a second reads as the fraction of a percent it is, not as
//! 0 or 10 ms ticks. A thread that has ended is no longer counted: the graph's processes keep
//! theirs for the whole run.

/// Seconds of CPU process `pid`'s threads have run so far; `None` once it is gone.
pub fn seconds(pid: u32) -> Option<f64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut ns = 0u64;
    for t in tasks.flatten() {
        if let Ok(text) = std::fs::read_to_string(t.path().join("schedstat")) {
            ns += run_ns(&text)?;
        }
    }
    Some(ns as f64 / 1e9)
}

/// The first field of a `schedstat` line: time spent running, ns (then time spent waiting on
/// a run queue and the number of time slices).
fn run_ns(schedstat: &str) -> Option<u64> {
    schedstat.split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_run_time_is_the_first_field_of_schedstat() {
        assert_eq!(run_ns("123456789 2000 17\n"), Some(123_456_789));
        assert_eq!(run_ns("garbage"), None);
    }

    #[test]
    fn this_process_has_used_some_cpu() {
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        assert!(seconds(std::process::id()).is_some_and(|s| s > 0.0));
    }
}
