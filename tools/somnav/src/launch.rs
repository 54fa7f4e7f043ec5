//! Starting the graph's processes and stopping them: each one gets its node of the plan
//! ([`crate::plan`]) in its environment; a stop is a polite
//! SIGTERM, a deadline, then SIGKILL. Children die with the launcher (PR_SET_PDEATHSIG), so a
//! killed launcher leaves no orphans behind; each is in a process group of its own, so a
//! terminal's Ctrl-C stops them through the launcher, in order.

use crate::graph_config::{BodyKind, process_name};
use crate::node_output;
use somnav_node::args::PLAN_ENV;
use somnav_node::topology::Role;
use somnav_node::{Events, Node};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The logger's nice value: it yields the CPU to the control loop when both want it.
pub const LOGGER_NICE: i32 = 10;

pub use crate::placement::{Group, allowed_cpus, as_child, bin_dir, run_on};
pub use crate::plan::LaunchArgs;

/// Starts the process of `role` (`somnav-<name>`, the body's kind for the body) with the
/// graph's arguments.
pub fn spawn(
    role: Role,
    body: BodyKind,
    args: &LaunchArgs,
    resume: bool,
    first_step: u64,
) -> std::io::Result<Child> {
    let name = process_name(role, body);
    let node = args.node(role, body, resume, first_step);
    let program = args.program(name)?;
    let exe = PathBuf::from(&program[0]);
    let mut cmd = Command::new(&exe);
    cmd.args(&program[1..]);
    cmd.env(PLAN_ENV, node.to_json());
    cmd.stdin(Stdio::null());
    // The logger is best effort: on a busy machine the control loop gets the CPU first. The
    // recorder is not niced: its work is a copy per message (no encoding), and a raw
    // recording is worth little with holes (niced on a loaded machine, it lost a third of
    // the percepts of a lockstep graph).
    let nice = if role == Role::Logger { LOGGER_NICE } else { 0 };
    as_child(
        &mut cmd,
        Group::Own,
        nice,
        args.affinity.cpus(role, &allowed_cpus()),
    );
    let external = args.externals.contains_key(name);
    cmd.spawn().map_err(|e| {
        let fix = if external {
            format!("fix [processes.{name}] command in the graph config")
        } else {
            "build the workspace first (cargo build --workspace)".into()
        };
        std::io::Error::new(
            e.kind(),
            format!("cannot start {} for {name} ({e}); {fix}", exe.display()),
        )
    })
}

/// Starts the `[[node]]` `name` of the config with the graph in its environment, in a
/// process group of its own that dies with the launcher, like the graph's processes.
pub fn spawn_node(name: &str, args: &LaunchArgs) -> std::io::Result<Child> {
    let Some(e) = args.externals.get(name).filter(|e| e.node) else {
        return Err(std::io::Error::other(format!("no [[node]] named {name}")));
    };
    let mut cmd = Command::new(&e.command[0]);
    // Its output into its log, and onto our stderr within a rate (`node_output`).
    let (out, err) = node_output::capture(name, &args.state_dir)?;
    cmd.args(&e.command[1..])
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err);
    cmd.env(PLAN_ENV, args.user_node(name, e).to_json());
    as_child(
        &mut cmd,
        Group::Own,
        0,
        args.affinity.cpus(Role::Node, &allowed_cpus()),
    );
    cmd.spawn().map_err(|err| {
        std::io::Error::new(
            err.kind(),
            format!(
                "cannot start {} for [[node]] {name} ({err}); fix its command in the graph config",
                e.command[0]
            ),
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
    use crate::graph_config::External;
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
