use super::*;
use std::os::unix::fs::PermissionsExt;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("somnav-keys-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn hosts() -> Vec<String> {
    vec!["robot".into(), "learner".into()]
}

fn mode(p: &Path) -> u32 {
    std::fs::metadata(p).unwrap().permissions().mode() & 0o777
}

#[test]
fn init_makes_a_ca_and_a_private_folder_per_host_whose_keys_only_the_user_reads() {
    let dir = scratch("init").join("lab-keys");
    let made = init(&dir, &hosts(), &[("robot".into(), "robot.lab".into())]).unwrap();
    assert_eq!(mode(&dir), 0o700);
    assert_eq!(mode(&dir.join(CA_KEY)), 0o600);
    let ca = std::fs::read_to_string(dir.join(CA_CERT)).unwrap();
    assert!(ca.starts_with("-----BEGIN CERTIFICATE-----"), "{ca}");
    for host in ["robot", "learner"] {
        let k = HostKeys::of(&dir, host);
        assert_eq!(mode(&dir.join(host)), 0o700);
        assert_eq!(mode(&k.key), 0o600);
        assert_eq!(mode(&k.cert), 0o644);
        // Each host's folder carries the CA's certificate, never its key.
        assert_eq!(std::fs::read_to_string(&k.ca).unwrap(), ca);
        assert!(!dir.join(host).join(CA_KEY).exists());
        assert_eq!(check_host(&dir, host).unwrap(), k);
    }
    // Two hosts, two keys.
    let key = |h| std::fs::read_to_string(HostKeys::of(&dir, h).key).unwrap();
    assert_ne!(key("robot"), key("learner"));
    assert_eq!(
        made.hosts,
        vec![
            (
                "robot".to_string(),
                vec!["robot", "localhost", "127.0.0.1", "::1", "robot.lab"]
                    .into_iter()
                    .map(String::from)
                    .collect::<Vec<_>>()
            ),
            (
                "learner".to_string(),
                vec!["learner", "localhost", "127.0.0.1", "::1"]
                    .into_iter()
                    .map(String::from)
                    .collect()
            ),
        ]
    );
}

#[test]
fn a_lab_ca_is_never_overwritten() {
    let dir = scratch("twice");
    init(&dir, &hosts(), &[]).unwrap();
    let before = std::fs::read(dir.join(CA_KEY)).unwrap();
    let e = init(&dir, &["robot".into()], &[]).unwrap_err();
    assert!(
        e.contains("holds a lab CA already") && e.contains("never overwritten"),
        "{e}"
    );
    assert_eq!(std::fs::read(dir.join(CA_KEY)).unwrap(), before);
}

#[test]
fn bad_host_names_and_addresses_are_refused_before_anything_is_written() {
    let dir = scratch("bad");
    for (hosts, addresses, want) in [
        (vec![], vec![], "name the hosts"),
        (vec!["lab/../x"], vec![], "'lab/../x' is no host name"),
        (vec!["robot", "robot"], vec![], "'robot' is named twice"),
        (
            vec!["robot"],
            vec![("learner", "10.0.0.2")],
            "'learner' is not one of --hosts",
        ),
        (vec!["robot"], vec![("robot", "a b")], "'a b' is no address"),
    ] {
        let hosts: Vec<String> = hosts.into_iter().map(String::from).collect();
        let addresses: Vec<(String, String)> = addresses
            .into_iter()
            .map(|(h, a)| (h.to_string(), a.to_string()))
            .collect();
        let e = init(&dir, &hosts, &addresses).unwrap_err();
        assert!(e.contains(want), "{e}");
        assert!(!dir.exists(), "{e}: wrote {}", dir.display());
    }
    // An IPv6 address is written without its brackets.
    let made = init(
        &dir,
        &["robot".into()],
        &[("robot".into(), "[fd00::2]".into())],
    )
    .unwrap();
    assert_eq!(made.hosts[0].1.last().map(String::as_str), Some("fd00::2"));
}

#[test]
fn a_key_others_can_read_or_a_missing_or_foreign_file_is_refused_with_the_fix() {
    let dir = scratch("check");
    init(&dir, &hosts(), &[]).unwrap();
    let k = HostKeys::of(&dir, "robot");
    std::fs::set_permissions(&k.key, std::fs::Permissions::from_mode(0o640)).unwrap();
    let e = check_host(&dir, "robot").unwrap_err();
    assert!(
        e.contains("can be read by others (mode 640)") && e.contains("chmod 600"),
        "{e}"
    );
    std::fs::set_permissions(&k.key, std::fs::Permissions::from_mode(0o600)).unwrap();
    // Another host's folder not copied here: named, with the command that makes it.
    let e = check_host(&dir, "board").unwrap_err();
    assert!(
        e.contains("board/ca.pem") && e.contains("somnav keys init"),
        "{e}"
    );
    // A certificate that is not one.
    std::fs::write(&k.cert, "hello").unwrap();
    let e = check_host(&dir, "robot").unwrap_err();
    assert!(e.contains("holds no certificate in PEM"), "{e}");
    // A folder where the key should be.
    let l = HostKeys::of(&dir, "learner");
    std::fs::remove_file(&l.key).unwrap();
    std::fs::create_dir(&l.key).unwrap();
    let e = check_host(&dir, "learner").unwrap_err();
    assert!(e.contains("learner/key.pem is no PEM file"), "{e}");
}
