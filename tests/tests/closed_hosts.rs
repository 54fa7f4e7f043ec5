//! Two hosts closed to strangers: the lab's keys (`somnav keys init`, mutual TLS between the
//! bridges), Zenoh's user-password authentication, a Zenoh peer nobody configured
//! (`tests/zenoh_stranger.py` on PyPI's eclipse-zenoh) and a host of another graph — real
//! launchers and bridges in iceoryx2 domains of their own, over loopback.

use somnav_tests::two_hosts::{
    domain, files_under, finish_both, free_port, graph_of, launch, launch_paused, split, status_on,
    step_in,
};
use somnav_tests::{
    Launched, Table, config_text, in_process_csv, pids_of, root, scratch, signal, somnav,
    wait_until,
};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A Zenoh config (json5) of `host` in `dir`: peer mode, `endpoints` (`listen: {…}` or
/// `connect: {…}`), no scouting, and `transport` (Zenoh's `transport` table, the security).
fn zenoh_file(dir: &Path, host: &str, endpoints: &str, transport: &str) -> PathBuf {
    let f = dir.join(format!("{host}.json5"));
    std::fs::write(
        &f,
        format!(
            "{{\n  mode: \"peer\",\n  {endpoints},\n  scouting: {{ multicast: {{ enabled: false }}, \
             gossip: {{ enabled: false }} }},\n  transport: {transport},\n}}\n"
        ),
    )
    .unwrap();
    f
}

/// Zenoh's user-password authentication of `host` (its `user` and `password`), admitting the
/// peers in `users` (lines `user:password`).
fn usrpwd(dir: &Path, host: &str, user: &str, password: &str, users: &str) -> String {
    let dict = dir.join(format!("{host}-users.txt"));
    std::fs::write(&dict, users).unwrap();
    format!(
        "{{ auth: {{ usrpwd: {{ user: {user:?}, password: {password:?}, dictionary_file: {:?} }} }} }}",
        dict.display().to_string()
    )
}

/// [`split`] over `scheme` (`tcp`, `tls`) with each host's own Zenoh config: the robot's
/// `transport` table and the learner's.
fn split_with_zenoh(dir: &Path, port: u16, scheme: &str, robot: &str, learner: &str) -> PathBuf {
    let robot = zenoh_file(
        dir,
        "robot",
        &format!("listen: {{ endpoints: [\"{scheme}/127.0.0.1:{port}\"] }}"),
        robot,
    );
    let learner = zenoh_file(
        dir,
        "learner",
        &format!("connect: {{ endpoints: [\"{scheme}/127.0.0.1:{port}\"] }}"),
        learner,
    );
    let cfg = split(dir, port, "sim.toml", &config_text("sim.toml"));
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(
            &format!("listen = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!("zenoh_config = {:?}\n", robot.display().to_string()),
        )
        .replace(
            &format!("connect = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!("zenoh_config = {:?}\n", learner.display().to_string()),
        );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

/// [`split_with_zenoh`] with user-password authentication; the learner logs in with
/// `password`.
fn split_with_auth(dir: &Path, port: u16, password: &str) -> PathBuf {
    let robot = usrpwd(dir, "robot", "robot", "r0bot-pw", "learner:s3cret-pw\n");
    let learner = usrpwd(dir, "learner", "learner", password, "robot:r0bot-pw\n");
    split_with_zenoh(dir, port, "tcp", &robot, &learner)
}

/// Runs a split for 200 steps: the learner's stderr, after asserting every step is in its
/// metrics and the link came up.
fn run_200(cfg: &Path, dir: &Path) -> String {
    let robot = launch(cfg, "robot", dir, &["--steps", "200"]);
    let learner = launch(cfg, "learner", dir, &["--steps", "200", "--no-record"]);
    let (_, learner_err) = finish_both(robot, learner);
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    Table::parse(&csv).assert_covers(1, 200);
    assert!(
        learner_err.contains("link from 'learner' to 'robot' up"),
        "{learner_err}"
    );
    learner_err
}

/// Starts both launchers of a split whose hosts cannot join, and asserts that for 2 s after
/// the learner's bridge reported its link down no step was made and nothing of the robot's
/// crossed; stops both.
fn refused(cfg: &Path, dir: &Path) {
    let graph = graph_of(cfg);
    let robot = launch(cfg, "robot", dir, &["--steps", "200"]);
    let learner = launch(cfg, "learner", dir, &["--steps", "200", "--no-record"]);
    let mut st = String::new();
    wait_until(
        "the learner's bridge never reported its link",
        Duration::from_secs(60),
        Duration::from_millis(100),
        || {
            st = status_on(dir, "learner", &graph);
            st.contains("link learner -> (no peer yet): DOWN")
        },
    );
    std::thread::sleep(Duration::from_secs(2));
    let st = status_on(dir, "learner", &graph);
    assert!(st.contains("link learner -> (no peer yet): DOWN"), "{st}");
    assert_eq!(step_in(&st, "learner"), 0, "{st}");
    assert!(!st.contains("host robot"), "the robot's part crossed: {st}");
    for (child, host) in [(learner, "learner"), (robot, "robot")] {
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let (status, err) = child.wait_within(Duration::from_secs(30));
        assert!(!err.contains("panicked"), "{host}: {status}\n{err}");
        assert!(!err.contains(" up (round trip"), "{host}: {err}");
    }
}

#[test]
fn with_user_password_authentication_only_a_host_that_knows_the_password_joins_the_graph() {
    // The right password: the graph runs across the link.
    let dir = scratch("hosts-auth");
    run_200(&split_with_auth(&dir, free_port(), "s3cret-pw"), &dir);
    // A wrong one: Zenoh refuses the session, the link never comes up, no step is made.
    let dir = scratch("hosts-auth-wrong");
    refused(&split_with_auth(&dir, free_port(), "guessed"), &dir);
}

#[test]
fn bridges_killed_once_their_zenoh_configs_are_deleted_come_back_and_the_run_completes() {
    // Each bridge's node of the plan holds its Zenoh config's text, and every node its
    // host's iceoryx2 domain: the files may go.
    let dir = scratch("hosts-files-gone");
    let cfg = split_with_auth(&dir, free_port(), "s3cret-pw");
    let graph = graph_of(&cfg);
    let pause = somnav_tests::Pause::new(&dir, 100);
    let (robot, learner) = launch_held(&cfg, &dir, &pause);
    for host in ["robot", "learner"] {
        std::fs::remove_file(dir.join(format!("{host}.json5"))).unwrap();
        std::fs::remove_file(dir.join(format!("iceoryx2-{host}.toml"))).unwrap();
    }
    let bridges = pids_of(&graph, Some("bridge"));
    assert_eq!(bridges.len(), 2, "{bridges:?}");
    for pid in bridges {
        signal(pid, libc::SIGKILL);
    }
    // A process of each domain too: each comes back in its own domain, from its node.
    for name in ["motor", "q-learner"] {
        let pid = pids_of(&graph, Some(name));
        assert_eq!(pid.len(), 1, "{name}: {pid:?}");
        signal(pid[0], libc::SIGKILL);
    }
    pause.release();
    let (robot_err, learner_err) = finish_both(robot, learner);
    for err in [&robot_err, &learner_err] {
        assert!(err.contains("bridge exited"), "{err}");
    }
    assert!(robot_err.contains("motor exited"), "{robot_err}");
    assert!(learner_err.contains("q-learner exited"), "{learner_err}");
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    Table::parse(&csv).assert_covers(1, 200);
}

/// `somnav keys init DIR --hosts robot,learner`: the lab's keys in `dir/<name>`.
fn lab_keys(dir: &Path, name: &str) -> PathBuf {
    let keys = dir.join(name);
    let out = somnav()
        .args(["keys", "init"])
        .arg(&keys)
        .args(["--hosts", "robot,learner"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    keys
}

/// [`split`] over TLS with the lab's keys: the robot's in `robot`, the learner's in `learner`
/// (`[hosts.<name>] keys`, the bridges' mutual TLS made from them).
fn split_with_keys(dir: &Path, port: u16, robot: &Path, learner: &Path) -> PathBuf {
    let cfg = split(dir, port, "sim.toml", &config_text("sim.toml"));
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(
            &format!("listen = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!(
                "listen = [\"tls/127.0.0.1:{port}\"]\nkeys = {:?}\n",
                robot.display().to_string()
            ),
        )
        .replace(
            &format!("connect = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!(
                "connect = [\"tls/127.0.0.1:{port}\"]\nkeys = {:?}\n",
                learner.display().to_string()
            ),
        );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

#[test]
fn with_the_labs_keys_only_a_host_of_the_labs_ca_joins_the_graph() {
    // Both hosts' keys from one `somnav keys init`: the graph runs over mutual TLS.
    let dir = scratch("hosts-keys");
    let lab = lab_keys(&dir, "lab-keys");
    let err = run_200(&split_with_keys(&dir, free_port(), &lab, &lab), &dir);
    assert!(!err.contains("insecure"), "{err}");
    // The learner's keys are another lab's: the robot refuses its certificate (and it the
    // robot's), the link never comes up, no step.
    let dir = scratch("hosts-keys-other-lab");
    let lab = lab_keys(&dir, "lab-keys");
    let other = lab_keys(&dir, "other-keys");
    refused(&split_with_keys(&dir, free_port(), &lab, &other), &dir);
}

/// The stranger (`tests/zenoh_stranger.py`, PyPI's eclipse-zenoh) dialling `endpoint` for
/// `secs`, with `extra` arguments (a keys file, `--tls …`).
fn stranger(endpoint: &str, secs: u32, extra: &[&std::ffi::OsStr]) -> std::process::Child {
    std::process::Command::new(somnav_tests::zenoh_venv().join("bin/python"))
        .arg(root().join("tests/zenoh_stranger.py"))
        .args([endpoint, &secs.to_string()])
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

/// What a stranger saw: (peers, samples received, channel keys).
fn seen(child: std::process::Child) -> (u32, u32, Vec<String>) {
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "the stranger failed: {text}");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(' ').collect();
    assert_eq!(head.len(), 8, "{text}");
    let n = |i: usize| head[i].parse::<u32>().unwrap();
    (n(1), n(3), lines.map(String::from).collect())
}

/// Starts both launchers of the split `cfg` for 200 lockstep steps, the robot's held at
/// `pause`, and waits until the graph stands there.
fn launch_held(cfg: &Path, dir: &Path, pause: &somnav_tests::Pause) -> (Launched, Launched) {
    let graph = graph_of(cfg);
    let robot = launch_paused(cfg, dir, 200, pause);
    let learner = launch(cfg, "learner", dir, &["--steps", "200", "--no-record"]);
    wait_until(
        "the graph never reached its pause",
        Duration::from_secs(120),
        Duration::from_millis(100),
        || step_in(&status_on(dir, "robot", &graph), "robot") >= pause.at,
    );
    (robot, learner)
}

/// Runs the split `cfg` for 200 lockstep steps held at step 100 while `strangers` (started
/// then) try the robot's endpoint for 4 s; what each saw, after asserting the run is the
/// one-machine run's byte for byte.
fn with_strangers(
    cfg: &Path,
    dir: &Path,
    strangers: impl FnOnce() -> Vec<std::process::Child>,
) -> Vec<(u32, u32, Vec<String>)> {
    let pause = somnav_tests::Pause::new(dir, 100);
    let (robot, learner) = launch_held(cfg, dir, &pause);
    let children = strangers();
    // They try while the graph stands, the link's reports crossing; then it runs to its end.
    std::thread::sleep(Duration::from_secs(3));
    pause.release();
    let (_, learner_err) = finish_both(robot, learner);
    let saw = children.into_iter().map(seen).collect();
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    assert_eq!(
        csv,
        in_process_csv("config/sim.toml", 7, 200),
        "{learner_err}"
    );
    saw
}

#[test]
fn a_zenoh_peer_nobody_configured_reads_a_plain_link_and_gets_nothing_of_one_with_the_labs_keys() {
    // Plain TCP (loopback, where it is accepted): the stranger reads the graph's traffic,
    // which shows it would, and learns the keys its channels cross on.
    let dir = scratch("hosts-stranger");
    let port = free_port();
    let cfg = split(&dir, port, "sim.toml", &config_text("sim.toml"));
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let open = with_strangers(&cfg, &dir, || vec![stranger(&endpoint, 5, &[])]);
    let (peers, received, channels) = &open[0];
    assert!(
        *peers >= 1 && *received > 0 && !channels.is_empty(),
        "{open:?}"
    );
    let keys_file = dir.join("channels.txt");
    std::fs::write(&keys_file, channels.join("\n")).unwrap();
    // The same graph with the lab's keys: without a certificate (plain TCP, or TLS trusting
    // the lab's CA) and with another CA's, the stranger joins nobody, receives nothing and
    // writes on those channel keys in vain: the run is the one-machine run byte for byte.
    let dir = scratch("hosts-stranger-keys");
    std::fs::create_dir_all(&dir).unwrap();
    let lab = lab_keys(&dir, "lab-keys");
    let other = lab_keys(&dir, "other-keys");
    let port = free_port();
    let cfg = split_with_keys(&dir, port, &lab, &lab);
    let (tcp, tls) = (
        format!("tcp/127.0.0.1:{port}"),
        format!("tls/127.0.0.1:{port}"),
    );
    let ca = lab.join("robot/ca.pem");
    let (cert, key) = (
        other.join("learner/cert.pem"),
        other.join("learner/key.pem"),
    );
    let k = keys_file.as_os_str();
    let closed = with_strangers(&cfg, &dir, || {
        vec![
            stranger(&tcp, 4, &[k]),
            stranger(
                &tls,
                4,
                &[
                    k,
                    "--tls".as_ref(),
                    ca.as_os_str(),
                    "-".as_ref(),
                    "-".as_ref(),
                ],
            ),
            stranger(
                &tls,
                4,
                &[
                    k,
                    "--tls".as_ref(),
                    ca.as_os_str(),
                    cert.as_os_str(),
                    key.as_os_str(),
                ],
            ),
        ]
    });
    for (i, (peers, received, _)) in closed.iter().enumerate() {
        assert_eq!((*peers, *received), (0, 0), "stranger {i}: {closed:?}");
    }
}

#[test]
fn a_host_of_another_graph_with_the_labs_keys_gets_none_of_this_graphs_topics() {
    let dir = scratch("hosts-other-graph");
    let lab = lab_keys(&dir, "lab-keys");
    let port = free_port();
    let cfg = split_with_keys(&dir, port, &lab, &lab);
    let graph = graph_of(&cfg);
    // Another graph's learner, in an iceoryx2 domain of its own, with a certificate of the
    // lab's CA, dialling this graph's robot.
    let (other_domain, other_root) = domain(&dir, "other");
    let other_graph = format!("{graph}-other");
    let other_cfg = dir.join("other.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    let learner_domain = dir.join("iceoryx2-learner.toml");
    let other_text = text
        .replacen(
            &format!("name = \"{graph}\""),
            &format!("name = \"{other_graph}\""),
            1,
        )
        .replace(
            &format!("{:?}", learner_domain.display().to_string()),
            &format!("{:?}", other_domain.display().to_string()),
        );
    assert_ne!(other_text, text);
    std::fs::write(&other_cfg, other_text).unwrap();
    let pause = somnav_tests::Pause::new(&dir, 100);
    let (robot, learner) = launch_held(&cfg, &dir, &pause);
    let other = Launched::start(
        somnav()
            .arg("run")
            .arg(&other_cfg)
            .args([
                "--host",
                "learner",
                "--steps",
                "200",
                "--no-record",
                "--out",
            ])
            .arg(dir.join("other"))
            .arg("--state-dir")
            .arg(dir.join("other/state")),
    );
    // Its bridge joins the robot's (the lab's certificate), for long enough to discover.
    let other_status = || {
        somnav()
            .env(somnav_node::port::ICEORYX2_CONFIG_ENV, &other_domain)
            .args(["status", "--graph", &other_graph])
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
            .unwrap()
    };
    wait_until(
        "the other graph's bridge never reported its link",
        Duration::from_secs(60),
        Duration::from_millis(100),
        || other_status().contains("link learner"),
    );
    std::thread::sleep(Duration::from_secs(3));
    let st = other_status();
    assert_eq!(step_in(&st, "learner"), 0, "{st}");
    assert!(
        !st.contains("host robot"),
        "this graph's robot reached the other: {st}"
    );
    // Nothing of this graph's services was made in the other domain.
    let ours = format!("somnav/{graph}/");
    let leaked: Vec<_> = files_under(&other_root)
        .into_iter()
        .filter(|f| std::fs::read_to_string(f).is_ok_and(|s| s.contains(&ours)))
        .collect();
    assert!(leaked.is_empty(), "{leaked:?}");
    pause.release();
    let (_, learner_err) = finish_both(robot, learner);
    unsafe { libc::kill(other.id() as i32, libc::SIGTERM) };
    let (_, other_err) = other.wait_within(Duration::from_secs(30));
    assert!(!other_err.contains("panicked"), "{other_err}");
    // This graph ran as on one machine.
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    assert_eq!(
        csv,
        in_process_csv("config/sim.toml", 7, 200),
        "{learner_err}"
    );
}
