//! A graph on two hosts started from one terminal (issue 30): `[hosts.learner] ssh = "…"`
//! makes the robot host's launcher start the learner's part over the system's OpenSSH
//! client. Tested against a real `sshd` (Debian's openssh-server) the test starts on a
//! loopback port with a host key and a client key it makes; an `ssh` first on the
//! launcher's PATH adds the test's client config. The two parts are two iceoryx2 domains.

use somnav_tests::two_hosts::{files_under, free_port, graph_of, split, status_on, step_in};
use somnav_tests::{
    Launched, Pause, RUN_LIMIT, Table, assert_same_csv, bin_dir, config_text, in_process_csv,
    pids_of, scratch, signal, somnav, wait_until,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A real sshd on a loopback port, this user's only, for one test; stopped when dropped.
struct Sshd {
    child: std::process::Child,
    /// The folder holding the `ssh` that logs in to it (first on a launcher's PATH).
    bin: PathBuf,
    /// `user@127.0.0.1`, the `ssh` target.
    target: String,
}

impl Sshd {
    /// Starts it in `dir` with `path` as the PATH of its sessions; `None` (said why) where
    /// there is no sshd (`tools/test` installs Debian's openssh-server).
    fn start(dir: &Path, path: &str) -> Option<Sshd> {
        let sshd = Path::new("/usr/sbin/sshd");
        if !sshd.exists() {
            eprintln!("skipped: no /usr/sbin/sshd (apt install openssh-server; tools/test does)");
            return None;
        }
        std::fs::create_dir_all(dir).unwrap();
        for key in ["host", "client"] {
            let _ = std::fs::remove_file(dir.join(key));
            let _ = std::fs::remove_file(dir.join(format!("{key}.pub")));
            let ok = Command::new("ssh-keygen")
                .args(["-q", "-t", "ed25519", "-N", "", "-f"])
                .arg(dir.join(key))
                .status()
                .is_ok_and(|s| s.success());
            assert!(ok, "ssh-keygen");
        }
        std::fs::copy(dir.join("client.pub"), dir.join("authorized")).unwrap();
        // Where sshd as root keeps its privilege separation (a fresh machine has none).
        let _ = std::fs::create_dir_all("/run/sshd");
        let port = free_port();
        let d = dir.display();
        std::fs::write(
            dir.join("sshd_config"),
            format!(
                "Port {port}\nListenAddress 127.0.0.1\nHostKey {d}/host\n\
                 AuthorizedKeysFile {d}/authorized\nPasswordAuthentication no\n\
                 KbdInteractiveAuthentication no\nPermitRootLogin prohibit-password\n\
                 StrictModes no\nUsePAM no\nPidFile {d}/sshd.pid\nSetEnv PATH={path}\n"
            ),
        )
        .unwrap();
        std::fs::write(
            dir.join("ssh_config"),
            format!(
                "Host *\n  Port {port}\n  IdentityFile {d}/client\n  IdentitiesOnly yes\n  \
                 StrictHostKeyChecking no\n  UserKnownHostsFile /dev/null\n  LogLevel ERROR\n"
            ),
        )
        .unwrap();
        let bin = dir.join("bin");
        std::fs::create_dir_all(&bin).unwrap();
        let ssh = bin.join("ssh");
        std::fs::write(
            &ssh,
            format!("#!/bin/sh\nexec /usr/bin/ssh -F {d}/ssh_config \"$@\"\n"),
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&ssh, std::fs::Permissions::from_mode(0o755)).unwrap();
        // -D: in the foreground, a child of the test; -e: its log on stderr.
        let child = Command::new(sshd)
            .args(["-D", "-e", "-f"])
            .arg(dir.join("sshd_config"))
            .stderr(std::fs::File::create(dir.join("sshd.log")).unwrap())
            .spawn()
            .expect("start sshd");
        wait_until(
            "sshd never listened",
            Duration::from_secs(10),
            Duration::from_millis(20),
            || std::net::TcpStream::connect(("127.0.0.1", port)).is_ok(),
        );
        let user = String::from_utf8(Command::new("id").arg("-un").output().unwrap().stdout)
            .unwrap()
            .trim()
            .to_string();
        Some(Sshd {
            child,
            bin,
            target: format!("{user}@127.0.0.1"),
        })
    }

    /// The PATH of a launcher that reaches this sshd with plain `ssh`.
    fn path(&self) -> String {
        format!(
            "{}:{}",
            self.bin.display(),
            std::env::var("PATH").unwrap_or_default()
        )
    }
}

impl Drop for Sshd {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The PATH of the sshd's sessions: this build's binaries first.
fn session_path() -> String {
    format!("{}:/usr/local/bin:/usr/bin:/bin", bin_dir().display())
}

/// The split sim graph of [`split`] in `dir/<file>`, its learner started over `sshd` in
/// `remote` (its `dir`).
fn split_over_ssh(dir: &Path, file: &str, sshd: &Sshd, remote: &Path) -> PathBuf {
    let cfg = split(dir, free_port(), file, &config_text("sim.toml"));
    let mut text = std::fs::read_to_string(&cfg).unwrap();
    text.push_str(&format!(
        "ssh = \"{}\"\ndir = \"{}\"\n",
        sshd.target,
        remote.display()
    ));
    std::fs::write(&cfg, text).unwrap();
    std::fs::create_dir_all(remote).unwrap();
    cfg
}

/// `somnav run CFG` on the robot (the host without ssh), from `cwd`, with `args`.
fn run_from_one_terminal<S: AsRef<std::ffi::OsStr>>(
    cfg: &Path,
    cwd: &Path,
    sshd: &Sshd,
    args: &[S],
) -> Launched {
    Launched::start(
        somnav()
            .current_dir(cwd)
            .env("PATH", sshd.path())
            .arg("run")
            .arg(cfg)
            .args(["--seed", "7", "--out"])
            .arg(cwd.join("out"))
            .arg("--state-dir")
            .arg(cwd.join("state"))
            .args(args),
    )
}

/// The learner part's processes (its launcher, its bridge, its learners), on this machine.
fn learner_part(graph: &str) -> Vec<i32> {
    let mut pids = pids_of(graph, Some("q-learner"));
    pids.extend(pids_of(graph, Some("sensory-map")));
    pids.extend(remote_launchers(graph));
    pids
}

/// The launchers started with `--remote` for `graph`.
fn remote_launchers(graph: &str) -> Vec<i32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        let args = somnav_tests::cmdline(pid);
        if args.iter().any(|a| a == "--remote") && args.windows(2).any(|w| w == ["--graph", graph])
        {
            out.push(pid);
        }
    }
    out
}

#[test]
fn a_graph_on_two_hosts_starts_from_one_terminal_over_ssh_and_computes_the_one_machine_run() {
    let dir = scratch("ssh-whole");
    let Some(sshd) = Sshd::start(&dir.join("sshd"), &session_path()) else {
        return;
    };
    let remote = dir.join("learner-home");
    let cfg = split_over_ssh(&dir, "sim.toml", &sshd, &remote);
    let graph = graph_of(&cfg);
    let steps = 1000;
    let (status, err) = run_from_one_terminal(&cfg, &dir, &sshd, &["--steps", &steps.to_string()])
        .wait_within(RUN_LIMIT);
    assert!(status.success(), "{err}");
    // Started from here: the learner's part said so, and its output came here, prefixed.
    assert!(err.contains("started host 'learner' over ssh"), "{err}");
    assert!(
        err.contains("[learner] somnav-launcher: started bridge (pid")
            && err.contains("[learner] somnav: graph step 1000 after"),
        "{err}"
    );
    // The same run as on one machine: the robot's metrics are the in-process run's.
    let csv = std::fs::read_to_string(dir.join("out/metrics.csv")).unwrap();
    Table::parse(&csv).assert_covers(1, steps);
    assert_same_csv(&csv, &in_process_csv("config/sim.toml", 7, steps));
    // The learner's part kept its log and its recording in its own folder.
    let part = remote.join("runs").join(&graph);
    let log = std::fs::read_to_string(part.join("learner.log")).unwrap();
    assert!(log.contains("somnav: graph step 1000 after"), "{log}");
    assert!(part.join("run.rrd").is_file());
    assert!(learner_part(&graph).is_empty());
    for host in ["robot", "learner"] {
        let left = files_under(&dir.join(format!("iox-{host}")));
        assert!(left.is_empty(), "host {host} left {left:?}");
    }
}

#[test]
fn another_build_or_another_config_on_the_other_host_is_refused_before_anything_starts() {
    let dir = scratch("ssh-refused");
    // The other machine's somnav: another build, of another payload layout.
    let fake = dir.join("old-somnav");
    std::fs::create_dir_all(&fake).unwrap();
    let old = "somnav 0.0.9, payload layout 1, config 0000000000000000";
    std::fs::write(
        fake.join("somnav"),
        format!("#!/bin/sh\n[ \"$1\" = version ] && echo '{old}' && exit 0\nexit 99\n"),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(fake.join("somnav"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let Some(sshd) = Sshd::start(
        &dir.join("sshd-old"),
        &format!("{}:{}", fake.display(), session_path()),
    ) else {
        return;
    };
    let cfg = split_over_ssh(&dir, "sim.toml", &sshd, &dir.join("learner-home"));
    let graph = graph_of(&cfg);
    let (status, err) =
        run_from_one_terminal(&cfg, &dir, &sshd, &["--steps", "500"]).wait_within(RUN_LIMIT);
    assert_eq!(status.code(), Some(2), "{err}");
    let here = String::from_utf8(
        somnav()
            .args(["version", "--config"])
            .arg(&cfg)
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    assert!(
        err.contains(&format!("runs `{old}`, this machine `{}`", here.trim())),
        "{err}"
    );
    assert!(
        pids_of(&graph, None).is_empty() && !dir.join("out").exists(),
        "{err}"
    );
    drop(sshd);

    // The same build, but the config by that path on the other machine is another file.
    let Some(sshd) = Sshd::start(&dir.join("sshd"), &session_path()) else {
        return;
    };
    let remote = dir.join("learner-home2");
    let cfg = split_over_ssh(&dir, "split.toml", &sshd, &remote);
    let mut theirs = std::fs::read_to_string(&cfg).unwrap();
    theirs.push_str("# edited there\n");
    std::fs::write(remote.join("split.toml"), theirs).unwrap();
    let (status, err) =
        run_from_one_terminal(Path::new("split.toml"), &dir, &sshd, &["--steps", "500"])
            .wait_within(RUN_LIMIT);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("host 'learner' (") && err.contains("holds another split.toml"),
        "{err}"
    );
    assert!(pids_of(&graph_of(&cfg), None).is_empty(), "{err}");
    drop(sshd);

    // A machine whose name does not resolve: refused before anything starts (it hung).
    let nowhere = split(&dir, free_port(), "nowhere.toml", &config_text("sim.toml"));
    let mut text = std::fs::read_to_string(&nowhere).unwrap();
    text.push_str("ssh = \"me@probe3.invalid\"\n");
    std::fs::write(&nowhere, text).unwrap();
    let (status, err) = Launched::start(
        somnav()
            .current_dir(&dir)
            .arg("run")
            .arg(&nowhere)
            .args(["--steps", "500", "--state-dir"])
            .arg(dir.join("state-nowhere")),
    )
    .wait_within(RUN_LIMIT);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("host 'learner'") && err.contains("probe3.invalid"),
        "{err}"
    );
    assert!(pids_of(&graph_of(&nowhere), None).is_empty(), "{err}");

    // The other machine's part ends well before it joins: the run stops, says so, exit 1
    // (the robot had waited at step 0 for good).
    let quits = dir.join("quits");
    std::fs::create_dir_all(&quits).unwrap();
    let Some(sshd) = Sshd::start(
        &dir.join("sshd-quits"),
        &format!("{}:{}", quits.display(), session_path()),
    ) else {
        return;
    };
    let cfg = split_over_ssh(&dir, "quits.toml", &sshd, &dir.join("learner-home3"));
    let here = String::from_utf8(
        somnav()
            .args(["version", "--config"])
            .arg(&cfg)
            .output()
            .unwrap()
            .stdout,
    )
    .unwrap();
    std::fs::write(
        quits.join("somnav"),
        format!(
            "#!/bin/sh\n[ \"$1\" = version ] && echo '{}' && exit 0\nexit 0\n",
            here.trim()
        ),
    )
    .unwrap();
    std::fs::set_permissions(quits.join("somnav"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let (status, err) =
        run_from_one_terminal(&cfg, &dir, &sshd, &["--steps", "500"]).wait_within(RUN_LIMIT);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("host 'learner''s part ended (exit status 0)")
            && err.contains("cannot go on without it"),
        "{err}"
    );
}

/// Starts the ssh-split graph held at step 300 by the robot (here); waits for the learner's
/// part to run. The launcher, and the graph's name.
fn held_over_ssh(dir: &Path, sshd: &Sshd) -> (Launched, String) {
    std::fs::create_dir_all(dir).unwrap();
    let cfg = split_over_ssh(dir, "sim.toml", sshd, &dir.join("learner-home"));
    let graph = graph_of(&cfg);
    let pause = Pause::new(dir, 300);
    let mut args: Vec<std::ffi::OsString> = vec!["--steps".into(), "5000".into()];
    args.extend(pause.args());
    let run = run_from_one_terminal(&cfg, dir, sshd, &args);
    // Step 300 done on the robot: the learner's part learnt it, over the link.
    wait_until(
        "the graph over ssh never reached its pause",
        Duration::from_secs(120),
        Duration::from_millis(50),
        || step_in(&status_on(dir, "robot", &graph), "robot") >= 300,
    );
    assert!(!learner_part(&graph).is_empty(), "{}", run.stderr_so_far());
    (run, graph)
}

/// Waits until the learner's part is gone; how long that took.
fn learner_gone(graph: &str, what: &str) -> Duration {
    let t0 = Instant::now();
    wait_until(
        &format!(
            "the learner's part outlived {what}: {:?}",
            learner_part(graph)
        ),
        Duration::from_secs(20),
        Duration::from_millis(20),
        || learner_part(graph).is_empty(),
    );
    t0.elapsed()
}

#[test]
fn ctrl_c_a_killed_launcher_or_a_dropped_session_stops_the_other_hosts_part() {
    let dir = scratch("ssh-stops");
    let Some(sshd) = Sshd::start(&dir.join("sshd"), &session_path()) else {
        return;
    };
    // Ctrl-C on the terminal (to the launcher; its ssh is in a group of its own): both parts
    // stop, the run ends well.
    let (run, graph) = held_over_ssh(&dir.join("int"), &sshd);
    signal(run.id() as i32, libc::SIGINT);
    let took = learner_gone(&graph, "a Ctrl-C");
    let (status, err) = run.wait_within(RUN_LIMIT);
    eprintln!("Ctrl-C: the learner's part gone {took:?} after it");
    assert!(status.success(), "{err}");
    assert!(err.contains("[learner] somnav: graph step"), "{err}");

    // The launcher killed: its ssh dies with it, and the session's end stops the part.
    let (run, graph) = held_over_ssh(&dir.join("kill"), &sshd);
    signal(run.id() as i32, libc::SIGKILL);
    let took = learner_gone(&graph, "its starter's SIGKILL");
    eprintln!("SIGKILL of the launcher: the learner's part gone {took:?} after it");
    drop(run);

    // The session dropped (its ssh killed): the part stops, and the launcher stops its own
    // part, saying why, and fails the run.
    let (run, graph) = held_over_ssh(&dir.join("drop"), &sshd);
    let ssh: Vec<i32> =
        std::fs::read_to_string(format!("/proc/{}/task/{}/children", run.id(), run.id()))
            .unwrap()
            .split_whitespace()
            .filter_map(|p| p.parse().ok())
            .filter(|&p| {
                somnav_tests::cmdline(p)
                    .first()
                    .is_some_and(|a| a.ends_with("ssh"))
            })
            .collect();
    assert_eq!(ssh.len(), 1, "{ssh:?}");
    signal(ssh[0], libc::SIGKILL);
    let took = learner_gone(&graph, "its session");
    eprintln!("a dropped session: the learner's part gone {took:?} after it");
    let (status, err) = run.wait_within(RUN_LIMIT);
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("host 'learner''s part ended (ssh killed by signal 9): the graph cannot go on without it; stopping"),
        "{err}"
    );
    for sub in ["int", "kill", "drop"] {
        let left = files_under(&dir.join(sub).join("iox-learner"));
        assert!(left.is_empty(), "{sub}: the learner left {left:?}");
    }
}
