//! Starting the graph's processes and stopping them: each one gets its node of the plan
//! ([`crate::plan`]) in its environment; a stop is a polite
//! SIGTERM, a deadline, then SIGKILL. Children die with the launcher (PR_SET_PDEATHSIG), so a
//! killed launcher leaves no orphans behind; each is in a process group of its own, so a
//! terminal's Ctrl-C stops them through the launcher, in order.

use crate::graph_config::{BodyKind, External, process_name};
use somnav_node::args::{NodePlan, PLAN_ENV};
use somnav_node::topology::{self, Role};
use somnav_node::{Events, Node};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The logger's nice value: it yields the CPU to the control loop when both want it.
pub const LOGGER_NICE: i32 = 10;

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

pub use crate::plan::LaunchArgs;

/// Starts the process of `role` (`somnav-<name>`, the body's kind for the body) with the
/// graph's arguments.
pub fn spawn(
    role: Role,
    body: BodyKind,
    args: &LaunchArgs,
    resume: bool,
    start_seq: u64,
) -> std::io::Result<Child> {
    let name = process_name(role, body);
    let node = args.node(role, body, resume, start_seq);
    let (exe, mut cmd) = match args.externals.get(name) {
        Some(e) => {
            let exe = PathBuf::from(&e.command[0]);
            let mut cmd = Command::new(&exe);
            cmd.args(&e.command[1..]);
            for (k, v) in external_env(role, &node, e) {
                cmd.env(k, v);
            }
            (exe, cmd)
        }
        None => {
            let exe = bin_dir()?.join(format!("somnav-{name}"));
            (exe.clone(), Command::new(&exe))
        }
    };
    cmd.env(PLAN_ENV, node.to_json());
    cmd.stdin(Stdio::null());
    if role == Role::Logger {
        cmd.args(&args.logger_sinks);
    }
    if let (Role::Recorder, Some(raw)) = (role, &args.raw) {
        cmd.arg("--raw").arg(raw);
    }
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

/// Starts the `[[node]]` `name` of the config with the graph in its environment, in a
/// process group of its own that dies with the launcher, like the graph's processes.
pub fn spawn_node(name: &str, args: &LaunchArgs) -> std::io::Result<Child> {
    let Some(e) = args.externals.get(name).filter(|e| e.node) else {
        return Err(std::io::Error::other(format!("no [[node]] named {name}")));
    };
    let mut cmd = Command::new(&e.command[0]);
    cmd.args(&e.command[1..]).stdin(Stdio::null());
    let node = args.user_node(name, e);
    for (k, v) in external_env(Role::Node, &node, e) {
        cmd.env(k, v);
    }
    cmd.env(PLAN_ENV, node.to_json());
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

/// What a program of the user's is told about the graph, in its environment (docs/nodes.md):
/// which graph and node it is, the role it plays, the services of its
/// input and output and of what else it reads, how many readers to wait for, the run's
/// config, seed, state folder and step range.
pub fn external_env(role: Role, p: &NodePlan, e: &External) -> Vec<(String, String)> {
    let service = |t: &str| somnav_node::port::service_name(&p.graph, t);
    let mut v = vec![
        ("SOMNAV_GRAPH".to_string(), p.graph.clone()),
        ("SOMNAV_NODE".into(), p.name.clone()),
        ("SOMNAV_ROLE".into(), role.name().to_string()),
        ("SOMNAV_CONFIG".into(), p.config.display().to_string()),
        ("SOMNAV_READERS".into(), p.readers.to_string()),
        ("SOMNAV_START_SEQ".into(), p.start_seq.to_string()),
    ];
    if let Some(s) = p.seed {
        v.push(("SOMNAV_SEED".into(), s.to_string()));
    }
    if let Some(d) = &p.state_dir {
        v.push(("SOMNAV_STATE_DIR".into(), d.display().to_string()));
    }
    if p.resume {
        v.push(("SOMNAV_RESUME".into(), "1".into()));
    }
    if let Some(l) = p.last_step {
        v.push(("SOMNAV_LAST_STEP".into(), l.to_string()));
    }
    let input = topology::TOPOLOGY
        .iter()
        .find(|l| l.per_step && l.readers.contains(&role) && role.is_process());
    if let Some(l) = input {
        v.push(("SOMNAV_INPUT".into(), l.topic.to_string()));
    }
    if let Some(l) = topology::output(role) {
        v.push(("SOMNAV_OUTPUT".into(), l.topic.to_string()));
    }
    v.push(("SOMNAV_READS".into(), e.reads.join(",")));
    v.push(("SOMNAV_WRITES".into(), e.writes.join(",")));
    for t in input
        .map(|l| l.topic)
        .into_iter()
        .chain(topology::output(role).map(|l| l.topic))
        .chain(e.reads.iter().copied())
        .chain(e.writes.iter().map(String::as_str))
    {
        v.push((
            format!("SOMNAV_SERVICE_{}", t.to_ascii_uppercase()),
            service(t),
        ));
    }
    v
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
    use crate::hosts::HostPart;
    use somnav_node::wait::Affinity;
    use std::collections::BTreeMap;

    fn args(logger: bool) -> LaunchArgs {
        LaunchArgs {
            config: "config/sim.toml".into(),
            graph: "g".into(),
            seed: 3,
            state_dir: "runs/g/state".into(),
            logger,
            logger_sinks: Vec::new(),
            raw: None,
            last_step: None,
            pause: None,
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
        assert_eq!((swapped.start_seq, swapped.seed), (6400, Some(3)));
    }

    #[test]
    fn a_program_of_the_users_is_counted_as_a_reader_of_what_it_reads_and_told_the_graph() {
        let e = External {
            command: vec!["python3".into(), "policy.py".into()],
            reads: vec!["sensor_frame"],
            writes: Vec::new(),
            node: false,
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
        let p = a.node(Role::QLearner, BodyKind::Sim, false, 1);
        let env: BTreeMap<String, String> =
            external_env(Role::QLearner, &p, &e).into_iter().collect();
        for (k, v) in [
            ("SOMNAV_GRAPH", "g"),
            ("SOMNAV_NODE", "q-learner"),
            ("SOMNAV_ROLE", "q-learner"),
            ("SOMNAV_READERS", "3"),
            ("SOMNAV_SEED", "3"),
            ("SOMNAV_INPUT", "percept"),
            ("SOMNAV_OUTPUT", "action"),
            ("SOMNAV_READS", "sensor_frame"),
            ("SOMNAV_SERVICE_PERCEPT", "somnav/g/percept"),
            ("SOMNAV_SERVICE_ACTION", "somnav/g/action"),
            ("SOMNAV_SERVICE_SENSOR_FRAME", "somnav/g/sensor_frame"),
            ("SOMNAV_CONFIG", "config/sim.toml"),
            ("SOMNAV_STATE_DIR", "runs/g/state"),
        ] {
            assert_eq!(env.get(k).map(String::as_str), Some(v), "{k}");
        }
        assert!(!env.contains_key("SOMNAV_RESUME"));
        // A [[node]] that reads the frames and the actions is one more reader of each.
        let mut with_node = a.clone();
        with_node.externals.insert(
            "watch".into(),
            External {
                command: vec!["w".into()],
                reads: vec!["sensor_frame", "action"],
                writes: vec!["marks".into()],
                node: true,
            },
        );
        assert_eq!(with_node.readers(Role::Body), 4);
        assert_eq!(with_node.readers(Role::QLearner), 4);
        assert_eq!(with_node.readers(Role::Motor), 1);
        let p = with_node.user_node("watch", &with_node.externals["watch"]);
        let env: BTreeMap<String, String> =
            external_env(Role::Node, &p, &with_node.externals["watch"])
                .into_iter()
                .collect();
        assert_eq!(env["SOMNAV_ROLE"], "node");
        assert_eq!(env["SOMNAV_WRITES"], "marks");
        assert_eq!(env["SOMNAV_SERVICE_MARKS"], "somnav/g/marks");
        assert!(!env.contains_key("SOMNAV_INPUT") && !env.contains_key("SOMNAV_OUTPUT"));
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
        // bridge alone; wheel commands to the body here. Learner: actions to its launcher
        // and logger here, and to the motor and the robot's launcher through the bridge;
        // percepts to the Q-learner here.
        assert_eq!(robot.readers(Role::Body), 1);
        assert_eq!(robot.readers(Role::Motor), 1);
        assert_eq!(learner.readers(Role::QLearner), 3);
        assert_eq!(learner.readers(Role::SensoryMap), 1);
        assert!(
            HostPart::of(&hosts, "lab")
                .unwrap_err()
                .contains("learner, robot")
        );
    }
}
