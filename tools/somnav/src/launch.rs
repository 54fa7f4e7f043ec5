//! Starting the graph's processes and stopping them: each one gets its node of the plan
//! ([`crate::plan`]) in its environment; a stop is a polite
//! SIGTERM, a deadline, then SIGKILL. Children die with the launcher (PR_SET_PDEATHSIG), so a
//! killed launcher leaves no orphans behind; each is in a process group of its own, so a
//! terminal's Ctrl-C stops them through the launcher, in order.

use crate::node_output;
use crate::plan::PlannedNode;
use somnav_node::Role;
use somnav_node::args::hand_over;
use somnav_node::{Events, Node};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub use crate::placement::{Group, allowed_cpus, as_child, bin_dir, run_on};
pub use crate::plan::LaunchArgs;

/// Starts the process of the plan's node `p`: a process of the graph's roles from its
/// checkpoint if `resume`, a body from step `first_step`; a `[[node]]` and the bridge as
/// the plan has them. The node is handed over whole ([`hand_over`]); the process gets no
/// other word of the graph.
pub fn start(p: &PlannedNode, resume: bool, first_step: u64) -> std::io::Result<Child> {
    let role = p.kind.role;
    let mut node = p.node.clone();
    if !matches!(role, Role::NODE | Role::BRIDGE) {
        node.resume = resume;
        node.first_step = first_step;
    }
    let name = node.name.clone();
    let exe = PathBuf::from(p.program.first().map_or("", String::as_str));
    let mut cmd = Command::new(&exe);
    cmd.args(p.program.iter().skip(1)).stdin(Stdio::null());
    match role {
        // Its output into its log, and onto our stderr within a rate (`node_output`).
        Role::NODE => {
            let dir = node.state_dir.clone().unwrap_or_else(|| PathBuf::from("."));
            let (out, err) = node_output::capture(&name, &dir)?;
            cmd.stdout(out).stderr(err);
        }
        Role::BRIDGE => {
            cmd.stdout(Stdio::null());
        }
        _ => {}
    }
    let plan = hand_over(&mut cmd, &node)?;
    // An observer as nice as its crate declares (the logger yields to the loop).
    let nice = crate::declared::topology()
        .watch(role)
        .map_or(0, |w| w.nice);
    // The bridge stays in the launcher's group: it is stopped with the launcher's own ports.
    let group = if role == Role::BRIDGE {
        Group::Launcher
    } else {
        Group::Own
    };
    as_child(&mut cmd, group, nice, p.cpus.clone());
    let child = cmd.spawn();
    drop(plan);
    child.map_err(|e| {
        let fix = match role {
            Role::NODE => "fix its command in the graph config".to_string(),
            Role::BRIDGE => "build it with `cargo build -p somnav-bridge` (or name its folder \
                             in $SOMNAV_BIN_DIR)"
                .to_string(),
            _ if p.kind.external => format!("fix [processes.{name}] command in the graph config"),
            _ => "build the workspace first (cargo build --workspace)".into(),
        };
        let what = if role == Role::NODE {
            format!("[[node]] {name}")
        } else {
            name.clone()
        };
        std::io::Error::new(
            e.kind(),
            format!("cannot start {} for {what} ({e}); {fix}", exe.display()),
        )
    })
}

/// Waits until the just-started observer (logger, recorder) reads the graph's event log —
/// `readers` of them do — so it records every start after it; `false` if it exited, or did
/// not subscribe within 30 s, or a stop came.
pub fn wait_for_observer(logger: &mut Child, events: &Events, node: &Node, readers: usize) -> bool {
    let deadline = Instant::now() + Duration::from_secs(30);
    while events.readers() < readers {
        let exited = !matches!(logger.try_wait(), Ok(None));
        if exited || node.stopping() || Instant::now() > deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    true
}

/// Stops `child`: SIGTERM, then SIGKILL at `deadline`. Its exit status, `None` if it had to
/// be killed.
pub fn stop(child: &mut Child, deadline: Instant) -> Option<ExitStatus> {
    if let Ok(None) = child.try_wait() {
        // SAFETY: kill(2) on our own child's pid; at worst it is already gone (ESRCH).
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
    }
    loop {
        match child.try_wait() {
            Ok(Some(s)) => return Some(s),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(2)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
        }
    }
}
