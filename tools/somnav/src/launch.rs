//! Starting the graph's processes and stopping them: each one gets its node of the plan
//! ([`crate::plan`]) in its environment; a stop is a polite
//! SIGTERM, a deadline, then SIGKILL. Children die with the launcher (PR_SET_PDEATHSIG), so a
//! killed launcher leaves no orphans behind; each is in a process group of its own, so a
//! terminal's Ctrl-C stops them through the launcher, in order.

use crate::node_output;
use crate::plan::PlannedNode;
use somnav_node::args::hand_over;
use somnav_node::topology::Role;
use somnav_node::{Events, Node};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The logger's nice value: it yields the CPU to the control loop when both want it.
pub const LOGGER_NICE: i32 = 10;

pub use crate::placement::{Group, allowed_cpus, as_child, bin_dir, run_on};
pub use crate::plan::LaunchArgs;

/// Starts the process of the plan's node `p`: a process of the graph's roles from its
/// checkpoint if `resume`, a body from step `first_step`; a `[[node]]` and the bridge as
/// the plan has them. The node is handed over whole ([`hand_over`]); the process gets no
/// other word of the graph.
pub fn start(p: &PlannedNode, resume: bool, first_step: u64) -> std::io::Result<Child> {
    let role = p.kind.role;
    let mut node = p.node.clone();
    if !matches!(role, Role::Node | Role::Bridge) {
        node.resume = resume;
        node.first_step = first_step;
    }
    let name = node.name.clone();
    let exe = PathBuf::from(p.program.first().map_or("", String::as_str));
    let mut cmd = Command::new(&exe);
    cmd.args(p.program.iter().skip(1)).stdin(Stdio::null());
    match role {
        // Its output into its log, and onto our stderr within a rate (`node_output`).
        Role::Node => {
            let dir = node.state_dir.clone().unwrap_or_else(|| PathBuf::from("."));
            let (out, err) = node_output::capture(&name, &dir)?;
            cmd.stdout(out).stderr(err);
        }
        Role::Bridge => {
            cmd.stdout(Stdio::null());
        }
        _ => {}
    }
    let plan = hand_over(&mut cmd, &node)?;
    // The logger is best effort: on a busy machine the control loop gets the CPU first. The
    // recorder is not niced: its work is a copy per message (no encoding), and a raw
    // recording is worth little with holes (niced on a loaded machine, it lost a third of
    // the percepts of a lockstep graph).
    let nice = if role == Role::Logger { LOGGER_NICE } else { 0 };
    // The bridge stays in the launcher's group: it is stopped with the launcher's own ports.
    let group = if role == Role::Bridge {
        Group::Launcher
    } else {
        Group::Own
    };
    as_child(&mut cmd, group, nice, p.cpus.clone());
    let child = cmd.spawn();
    drop(plan);
    child.map_err(|e| {
        let fix = match role {
            Role::Node => "fix its command in the graph config".to_string(),
            Role::Bridge => "build it with `cargo build -p somnav-bridge` (or name its folder \
                             in $SOMNAV_BIN_DIR)"
                .to_string(),
            _ if p.kind.external => format!("fix [processes.{name}] command in the graph config"),
            _ => "build the workspace first (cargo build --workspace)".into(),
        };
        let what = if role == Role::Node {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph_config::{BodyKind, External};
    use crate::hosts::HostPart;
    use somnav_node::topology;
    use somnav_node::wait::Affinity;
    use std::collections::BTreeMap;
    use std::path::Path;

    fn args(logger: bool) -> LaunchArgs {
        LaunchArgs {
            config: "config/sim.toml".into(),
            graph: "g".into(),
            seed: 3,
            state_dir: "runs/g/state".into(),
            logger,
            record: None,
            viewer: None,
            raw: None,
            last_step: None,
            pause: Vec::new(),
            part: None,
            externals: BTreeMap::new(),
            affinity: Affinity::Any,
            progress: false,
            tables: serde_json::Map::new(),
            source: String::new(),
            iceoryx2_config: None,
            close_grace_s: None,
            resume: false,
            out: None,
        }
    }

    #[test]
    fn each_process_is_started_with_the_reader_count_of_the_table() {
        for (logger, raw) in [(false, false), (true, false), (true, true), (false, true)] {
            let a = LaunchArgs {
                raw: raw.then(|| "runs/g/raw".into()),
                ..args(logger)
            };
            let running = a.running();
            assert_eq!(running.contains(&Role::Recorder), raw);
            for role in topology::start_order(&a.observers()) {
                let p = a.node(role, BodyKind::Sim, false, 1);
                assert_eq!(
                    p.readers,
                    topology::readers(role, &running).max(1),
                    "{role:?}"
                );
            }
        }
        // By hand: frames to the map (+ logger), actions to motor, launcher (+ logger).
        assert_eq!(
            args(true).node(Role::Body, BodyKind::Sim, false, 1).readers,
            2
        );
        assert_eq!(
            args(false)
                .node(Role::QLearner, BodyKind::Sim, false, 1)
                .readers,
            2
        );
        assert_eq!(
            args(true)
                .node(Role::QLearner, BodyKind::Sim, false, 1)
                .readers,
            3
        );
        let swapped = args(true).node(Role::Body, BodyKind::Sim, false, 6400);
        assert_eq!((swapped.first_step, swapped.seed), (6400, Some(3)));
    }

    #[test]
    fn a_program_of_the_users_is_counted_as_a_reader_of_what_it_reads_and_told_the_graph() {
        let e = External {
            command: vec!["python3".into(), "policy.py".into()],
            reads: vec!["sensor_frame"],
            writes: Vec::new(),
            node: false,
            keys: Default::default(),
        };
        let a = LaunchArgs {
            externals: BTreeMap::from([("q-learner".to_string(), e.clone())]),
            ..args(true)
        };
        // Frames: the map, the logger, and the policy that reads them too.
        assert_eq!(a.readers(Role::Body), 3);
        assert_eq!(args(true).readers(Role::Body), 2);
        // Its own output's readers are those of the table.
        assert_eq!(a.readers(Role::QLearner), 3);
        // Its node of the plan: who it is, what it reads (its role's input first) and writes.
        let p = a.node(Role::QLearner, BodyKind::Sim, false, 1);
        assert_eq!(
            (p.name.as_str(), p.role.as_str(), p.graph.as_str()),
            ("q-learner", "q-learner", "g")
        );
        assert_eq!((p.readers, p.seed, p.resume), (3, Some(3), false));
        assert_eq!(p.inputs, ["percept", "sensor_frame"]);
        assert_eq!(p.outputs, ["action"]);
        assert_eq!(p.state_dir.as_deref(), Some(Path::new("runs/g/state")));
        // A [[node]] that reads the frames and the actions is one more reader of each.
        let mut with_node = a.clone();
        with_node.externals.insert(
            "watch".into(),
            External {
                command: vec!["w".into()],
                reads: vec!["sensor_frame", "action"],
                writes: vec!["marks".into()],
                node: true,
                keys: Default::default(),
            },
        );
        assert_eq!(with_node.readers(Role::Body), 4);
        assert_eq!(with_node.readers(Role::QLearner), 4);
        assert_eq!(with_node.readers(Role::Motor), 1);
        let p = with_node.user_node("watch", &with_node.externals["watch"]);
        assert_eq!((p.role.as_str(), p.readers), ("node", 1));
        assert_eq!(p.inputs, ["sensor_frame", "action"]);
        assert_eq!(p.outputs, ["marks"]);
        // The launcher's progress watch reads each per-step topic: one more reader each.
        let watched = LaunchArgs {
            progress: true,
            ..args(true)
        };
        assert_eq!(watched.readers(Role::Body), 3);
        assert_eq!(watched.readers(Role::Motor), 2);
        assert_eq!(watched.readers(Role::Logger), 0);
    }

    #[test]
    fn a_host_starts_its_own_processes_and_counts_the_bridge_for_readers_elsewhere() {
        let hosts = crate::hosts::two_hosts();
        let on = |host: &str| LaunchArgs {
            part: Some(HostPart::of(&hosts, host).unwrap()),
            ..args(true)
        };
        let (robot, learner) = (on("robot"), on("learner"));
        // Start order kept, the other host's processes left out.
        assert_eq!(robot.processes(), [Role::Motor, Role::Body]);
        assert_eq!(
            learner.processes(),
            [Role::Logger, Role::QLearner, Role::SensoryMap]
        );
        // By hand. Robot: frames go to the map and the logger, both on the learner: the
        // bridge alone; wheel commands to the body here, and through the bridge to the
        // recorder of a raw recording, which runs beside the logger. Learner: actions to its
        // launcher and logger here, and to the motor and the robot's launcher through the
        // bridge; percepts to the Q-learner here.
        assert_eq!(robot.readers(Role::Body), 1);
        assert_eq!(robot.readers(Role::Motor), 2);
        assert_eq!(learner.readers(Role::QLearner), 3);
        assert_eq!(learner.readers(Role::SensoryMap), 1);
        assert!(
            HostPart::of(&hosts, "lab")
                .unwrap_err()
                .contains("learner, robot")
        );
    }
}
