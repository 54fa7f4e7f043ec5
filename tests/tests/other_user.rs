//! Another user of the machine (a second local user made for the test with `useradd`, its
//! commands run through `setpriv`): they can neither redirect a launcher's lock nor pass off
//! one of theirs, nor own the iceoryx2 folder a graph uses, nor write or make first a domain's
//! node counter, nor swap the lab's keys. Each test checks nothing, and says so, where no
//! second user can be made (not root, no `useradd` or `setpriv`).

use somnav_tests::{graph_name, scratch, somnav};
use std::path::Path;
use std::time::Duration;

/// A second user of this machine, made for the test (`useradd`), as `setpriv`'s arguments
/// that run a command as them; `None`, with the reason printed, where none can be made (not
/// root, no `useradd` or `setpriv`): the test then checks nothing and says so.
fn second_user() -> Option<Vec<String>> {
    const NAME: &str = "somnav-probe";
    let id = || {
        let out = std::process::Command::new("id")
            .args(["-u", NAME])
            .output()
            .ok()?;
        String::from_utf8_lossy(&out.stdout)
            .trim()
            .parse::<u32>()
            .ok()
    };
    if id().is_none() {
        let made = std::process::Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                NAME,
            ])
            .status();
        if !made.is_ok_and(|s| s.success()) {
            eprintln!("skipped: cannot make a second user ({NAME}) here (needs root and useradd)");
            return None;
        }
    }
    let uid = id()?;
    let ok = std::process::Command::new("setpriv")
        .args([
            "--reuid",
            &uid.to_string(),
            "--regid",
            &uid.to_string(),
            "--clear-groups",
        ])
        .arg("true")
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("skipped: setpriv cannot run a command as {NAME} here");
        return None;
    }
    Some(
        [
            "setpriv",
            "--reuid",
            &uid.to_string(),
            "--regid",
            &uid.to_string(),
            "--clear-groups",
        ]
        .map(String::from)
        .to_vec(),
    )
}

/// Runs `sh -c script` as the second user `who`.
fn as_user(who: &[String], script: &str) -> std::process::Command {
    let mut c = std::process::Command::new(&who[0]);
    c.args(&who[1..]).args(["sh", "-c", script]);
    c
}

#[test]
fn another_user_can_neither_redirect_a_launchers_lock_nor_pass_off_a_planted_one() {
    let Some(probe) = second_user() else { return };
    let dir = scratch("second-user");
    let locks = std::env::temp_dir().join("somnav-graphs");
    if !locks.exists() {
        std::fs::create_dir_all(&locks).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&locks, std::fs::Permissions::from_mode(0o1777)).unwrap();
    }
    let run = |graph: &str| {
        let out = somnav()
            .args([
                "run",
                "config/sim.toml",
                "--graph",
                graph,
                "--steps",
                "10",
                "--no-record",
            ])
            .arg("--state-dir")
            .arg(dir.join(graph))
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // A symlink planted where this user's graph lock goes, to a file only this user may write.
    let victim = dir.join("root-only");
    std::fs::write(&victim, "precious\n").unwrap();
    let graph = graph_name("planted-link");
    let link = locks.join(format!("{graph}.lock"));
    let planted = as_user(&probe, &format!("ln -s {:?} {:?}", victim, link))
        .status()
        .unwrap();
    assert!(planted.success());
    let (code, err) = run(&graph);
    let _ = std::fs::remove_file(&link);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("symlink") && err.contains(&format!("{graph}.lock")),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
    // A lock the other user holds, naming pid 1 as its launcher: refused, but not as a
    // launcher to stop (`kill -INT 1`).
    let graph = graph_name("planted-pid");
    let lock = locks.join(format!("{graph}.lock"));
    let mut holder = as_user(
        &probe,
        &format!("echo 'pid 1: somnav run' > {lock:?} && exec flock {lock:?} sleep 60"),
    )
    .spawn()
    .unwrap();
    somnav_tests::wait_until(
        "the planted lock",
        Duration::from_secs(10),
        Duration::from_millis(20),
        || std::fs::read_to_string(&lock).is_ok_and(|t| t.starts_with("pid 1")),
    );
    std::thread::sleep(Duration::from_millis(200));
    let (code, err) = run(&graph);
    let _ = holder.kill();
    let _ = holder.wait();
    let _ = std::fs::remove_file(&lock);
    assert_eq!(code, Some(2), "{err}");
    assert!(!err.contains("kill -INT 1"), "{err}");
    assert!(
        err.contains("user ") && err.contains(&format!("{graph}.lock")),
        "{err}"
    );
}

#[test]
fn an_iceoryx2_folder_another_user_controls_is_refused_before_anything_starts() {
    let Some(probe) = second_user() else { return };
    let dir = scratch("iox-root");
    let run = |root: &Path| {
        let cfg = dir.join("iceoryx2.toml");
        std::fs::write(
            &cfg,
            format!("[global]\nroot-path = \"{}/\"\n", root.display()),
        )
        .unwrap();
        let out = somnav()
            .env(somnav_node::port::ICEORYX2_CONFIG_ENV, &cfg)
            .args(["run", "config/sim.toml", "--steps", "10", "--no-record"])
            .arg("--state-dir")
            .arg(dir.join("state"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(&root.display().to_string()), "{err}");
        assert!(!err.contains("started"), "{err}");
        err
    };
    // Made first by the other user, open to all: they could delete this user's services.
    let theirs = std::env::temp_dir().join(format!("somnav-iox-probe-{}", std::process::id()));
    let made = as_user(&probe, &format!("mkdir -m 777 {theirs:?}"))
        .status()
        .unwrap();
    assert!(made.success());
    let err = run(&theirs);
    let _ = as_user(&probe, &format!("rmdir {theirs:?}")).status();
    assert!(
        err.contains("belongs to user") && err.contains("root-path"),
        "{err}"
    );
    // This user's own, but writable by all without the sticky bit.
    let open = dir.join("open");
    std::fs::create_dir_all(&open).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
    assert!(run(&open).contains("not sticky"));
}

#[test]
fn the_labs_keys_are_made_and_taken_only_where_no_other_user_can_swap_them() {
    use std::os::unix::fs::PermissionsExt;
    let Some(probe) = second_user() else { return };
    let uid: u32 = probe[2].parse().unwrap();
    let dir = scratch("keys-second-user");
    let init = |at: &Path| {
        let out = somnav()
            .args(["keys", "init"])
            .arg(at)
            .args(["--hosts", "robot,learner"])
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // A folder the other user made, open to all: they would replace `robot/ca.pem` by a CA
    // of their own, whose certificates then join the robot's link.
    let theirs = std::env::temp_dir().join(format!("somnav-keys-probe-{}", std::process::id()));
    let made = as_user(&probe, &format!("mkdir -m 777 {theirs:?}"))
        .status()
        .unwrap();
    assert!(made.success());
    let (code, err) = init(&theirs.join("lab"));
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no place for the lab's keys") && err.contains("belongs to user"),
        "{err}"
    );
    assert!(!theirs.join("lab").exists());
    // A link the other user planted in a sticky folder (as /tmp is) where the keys go.
    let shared = dir.join("shared");
    std::fs::create_dir_all(&shared).unwrap();
    std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o1777)).unwrap();
    let planted = as_user(
        &probe,
        &format!(
            "mkdir -m 777 {:?} && ln -s {:?} {:?}",
            theirs.join("planted"),
            theirs.join("planted"),
            shared.join("lab")
        ),
    )
    .status()
    .unwrap();
    assert!(planted.success());
    let (code, err) = init(&shared.join("lab"));
    let written = std::fs::read_dir(theirs.join("planted")).unwrap().count();
    let _ = as_user(
        &probe,
        &format!("rm -rf {theirs:?} {:?}", shared.join("lab")),
    )
    .status();
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("not a directory"), "{err}");
    assert_eq!(written, 0, "keys written through the planted link");
    // Keys of this user's own check; a file of them the other user owns, one others may
    // write, or a host folder open to all is refused where the run starts, with the fix.
    let lab = dir.join("lab");
    assert_eq!(init(&lab).0, Some(0));
    let cfg = dir.join("two-hosts.toml");
    std::fs::write(
        &cfg,
        somnav_tests::config_text("two-hosts.toml")
            .replace("keys = \"lab-keys\"", &format!("keys = {lab:?}")),
    )
    .unwrap();
    let check = || {
        let out = somnav().arg("check").arg(&cfg).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    assert_eq!(check().0, Some(0), "{}", check().1);
    let ca = lab.join("robot").join("ca.pem");
    std::os::unix::fs::chown(&ca, Some(uid), None).unwrap();
    let (code, err) = check();
    std::os::unix::fs::chown(&ca, Some(0), None).unwrap();
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("robot/ca.pem belongs to user") && err.contains("hosts.robot.keys"),
        "{err}"
    );
    let cert = lab.join("learner").join("cert.pem");
    std::fs::set_permissions(&cert, std::fs::Permissions::from_mode(0o666)).unwrap();
    let (code, err) = check();
    std::fs::set_permissions(&cert, std::fs::Permissions::from_mode(0o644)).unwrap();
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("may be written by others") && err.contains("chmod go-w"),
        "{err}"
    );
    std::fs::set_permissions(lab.join("robot"), std::fs::Permissions::from_mode(0o777)).unwrap();
    let (code, err) = check();
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("not sticky"), "{err}");
}

#[test]
fn another_user_can_neither_write_a_domains_node_counter_nor_make_it_first() {
    let Some(probe) = second_user() else { return };
    let dir = scratch("node-counter");
    // A domain of this test's own: its prefix names its shared memory.
    let prefix = format!("cnt{:x}_", std::process::id());
    let cfg = dir.join("iceoryx2.toml");
    std::fs::write(
        &cfg,
        format!(
            "[global]\nprefix = \"{prefix}\"\nroot-path = \"{}/\"\n",
            dir.join("iox").display()
        ),
    )
    .unwrap();
    let run = |state: &str| {
        let out = somnav()
            .env(somnav_node::port::ICEORYX2_CONFIG_ENV, &cfg)
            .args(["run", "config/sim.toml", "--steps", "10", "--no-record"])
            .arg("--state-dir")
            .arg(dir.join(state))
            .output()
            .unwrap();
        (
            out.status,
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (status, err) = run("first");
    assert!(status.success(), "{err}");
    let counter = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with(&prefix) && n.ends_with(".global_mgmt") && n.contains("_node.")
            })
        })
        .expect("the domain's node counter in /dev/shm");
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&counter).unwrap().permissions().mode() & 0o777;
    assert_eq!(
        mode, 0o600,
        "iceoryx2 makes it 0666; the launcher closes it"
    );
    // The other user cannot write into it (16 bytes of 0xff stopped every later run).
    let wrote = as_user(
        &probe,
        &format!("printf '\\377\\377\\377\\377\\377\\377\\377\\377' > {counter:?}"),
    )
    .status()
    .unwrap();
    assert!(!wrote.success());
    let (status, err) = run("second");
    assert!(status.success(), "{err}");
    // Made first by the other user, open to all as iceoryx2 makes it: refused, named, fixed.
    std::fs::remove_file(&counter).unwrap();
    let made = as_user(
        &probe,
        &format!("head -c 16 /dev/zero > {counter:?} && chmod 666 {counter:?}"),
    )
    .status()
    .unwrap();
    assert!(made.success());
    let (status, err) = run("third");
    let _ = std::fs::remove_file(&counter);
    assert!(!status.success(), "{err}");
    assert!(
        err.contains(&counter.display().to_string())
            && err.contains("belongs to user")
            && err.contains("prefix"),
        "{err}"
    );
    assert!(!err.contains("started"), "{err}");
}
