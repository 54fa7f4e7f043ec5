use super::*;

#[test]
fn endpoints_are_protocol_address_and_port() {
    for ok in [
        "tcp/127.0.0.1:7447",
        "tls/robot.local:7447",
        "udp/[::1]:7447",
        "tcp/0.0.0.0:17447#iface=eth0",
    ] {
        assert_eq!(endpoint(ok), Ok(()), "{ok}");
    }
    for (bad, says) in [
        ("127.0.0.1:7447", "no endpoint"),
        ("http/1.2.3.4:80", "unknown protocol 'http'"),
        ("tcp/1.2.3.4", "no port"),
        ("tcp/:7447", "no address"),
        ("tcp/1.2.3.4:0", "not 1-65535"),
        ("tcp/1.2.3.4:70000", "not 1-65535"),
        ("tcp/[::1:27447", "'[::1' is no address"),
        ("tcp/::1:27447", "is no address"),
        ("tcp/1.2.3.999:7447", "'1.2.3.999' is no address"),
        ("tcp/robot..lab:7447", "is no address"),
        ("tcp/robot lab:7447", "is no address"),
    ] {
        let e = endpoint(bad).unwrap_err();
        assert!(e.contains(says), "{bad}: {e}");
    }
}

/// Two hosts: the robot's table `robot` (after its `runs`), the learner's `learner`.
#[test]
fn an_address_is_a_dns_name_a_certificate_can_hold() {
    assert!(address("robot.lab") && address("10.0.0.7") && address("[::1]"));
    assert!(address(&"a".repeat(63)));
    // Was written into the certificate (300 characters).
    assert!(!address(&"a".repeat(300)));
    assert!(!address(&"a".repeat(64)));
    assert!(
        !address(&["a".repeat(60).as_str(); 5].join(".")),
        "254 characters"
    );
    assert!(!address("robot-.lab") && !address("-robot") && !address("robot..lab"));
    assert!(!address("robot.lab.") && !address(""));
}

fn split(robot: &str, learner: &str) -> Result<(), SplitError> {
    let text = format!(
        "[robot]\nruns = [\"body\", \"motor\"]\n{robot}\n[learner]\n\
         runs = [\"sensory-map\", \"q-learner\", \"logger\"]\n{learner}\n"
    );
    let hosts: BTreeMap<String, HostSpec> = toml::from_str(&text).expect("two hosts");
    check(&hosts, &ZenohSpec::default())
}

#[test]
fn an_endpoint_off_loopback_without_keys_is_refused_unless_said_insecure() {
    let (listen, connect) = (
        "listen = [\"tcp/0.0.0.0:17447\"]",
        "connect = [\"tcp/10.0.0.2:17447\"]",
    );
    let e = split(listen, connect).unwrap_err().0;
    assert!(
        e.starts_with("hosts.learner.connect: 'tcp/10.0.0.2:17447' is open to anyone")
            && e.contains("somnav keys init lab-keys")
            && e.contains("insecure = true"),
        "{e}"
    );
    let e = split(listen, &format!("{connect}\ninsecure = true"))
        .unwrap_err()
        .0;
    assert!(
        e.starts_with("hosts.robot.listen: 'tcp/0.0.0.0:17447' is open"),
        "{e}"
    );
    // Said in so many words: accepted, and a warning for each such endpoint.
    let insecure = |e: &str| format!("{e}\ninsecure = true");
    assert_eq!(split(&insecure(listen), &insecure(connect)), Ok(()));
    let text = format!(
        "[robot]\nruns = [\"body\", \"motor\"]\n{}\n[learner]\n\
         runs = [\"sensory-map\", \"q-learner\", \"logger\"]\n{}\n",
        insecure(listen),
        insecure(connect)
    );
    let hosts: BTreeMap<String, HostSpec> = toml::from_str(&text).unwrap();
    let w = insecure_links(&hosts, None);
    assert_eq!(w.len(), 2, "{w:?}");
    assert!(w[1].starts_with("warning: hosts.robot.listen: 'tcp/0.0.0.0:17447' is insecure"));
    assert_eq!(insecure_links(&hosts, Some("learner")).len(), 1);
    // Loopback (v4, v6, localhost) stays open to this machine only: accepted.
    for lo in [
        "tcp/127.0.0.1:1",
        "tcp/127.3.2.1:1",
        "tcp/[::1]:1",
        "tcp/localhost:1",
    ] {
        let l = format!("listen = [\"{lo}\"]");
        assert_eq!(split(&l, &format!("connect = [\"{lo}\"]")), Ok(()), "{lo}");
    }
}

#[test]
fn a_users_zenoh_config_off_loopback_needs_mutual_tls_or_a_password() {
    use super::ZenohSummary;
    let z = |listen: &[&str], connect: &[&str], mtls, usrpwd| ZenohSummary {
        listen: listen.iter().map(|s| s.to_string()).collect(),
        connect: connect.iter().map(|s| s.to_string()).collect(),
        mtls,
        usrpwd,
        multicast: false,
    };
    // Scouting by multicast (Zenoh's default), whatever guards the links (it passed).
    let scouting = ZenohSummary {
        multicast: true,
        ..z(&["tls/0.0.0.0:7447"], &[], true, true)
    };
    let e = zenoh_config_open("robot", &scouting, false).unwrap_err();
    assert!(e.contains("multicast scouting is on"), "{e}");
    assert_eq!(zenoh_config_open("robot", &scouting, true), Ok(()));
    let open = z(&["tcp/0.0.0.0:7447"], &[], false, false);
    let e = zenoh_config_open("robot", &open, false).unwrap_err();
    assert!(
        e.starts_with("hosts.robot.zenoh_config: its listen endpoint 'tcp/0.0.0.0:7447' is open"),
        "{e}"
    );
    assert_eq!(zenoh_config_open("robot", &open, true), Ok(()));
    // TLS that does not check the peer's certificate lets any client in.
    let tls = z(&["tls/0.0.0.0:7447"], &[], false, false);
    assert!(
        zenoh_config_open("robot", &tls, false)
            .unwrap_err()
            .contains("mutual TLS")
    );
    for closed in [
        z(&["tls/0.0.0.0:7447"], &[], true, false),
        z(&["tcp/0.0.0.0:7447"], &[], false, true),
        z(&[], &["tls/10.0.0.2:7447"], false, false),
        z(&["tcp/127.0.0.1:7447"], &["tcp/[::1]:7447"], false, false),
    ] {
        assert_eq!(
            zenoh_config_open("robot", &closed, false),
            Ok(()),
            "{closed:?}"
        );
    }
    let plain = z(&[], &["tcp/10.0.0.2:7447"], false, false);
    assert!(
        zenoh_config_open("learner", &plain, false)
            .unwrap_err()
            .contains("connect endpoint")
    );
}

#[test]
fn with_keys_every_endpoint_is_tls_and_every_host_has_keys() {
    let keys = "keys = \"lab-keys\"";
    let tls = |k: &str, e: &str| format!("{k} = [\"tls/{e}:17447\"]\n{keys}");
    assert_eq!(
        split(&tls("listen", "0.0.0.0"), &tls("connect", "robot.lab")),
        Ok(())
    );
    for (robot, learner, says) in [
        (
            format!("listen = [\"tcp/0.0.0.0:17447\"]\n{keys}"),
            tls("connect", "robot.lab"),
            "hosts.robot.listen: 'tcp/0.0.0.0:17447' is neither encrypted nor authenticated, \
             and the host has keys for that: write tls/0.0.0.0:17447",
        ),
        (
            tls("listen", "0.0.0.0"),
            "connect = [\"tls/robot.lab:17447\"]".to_string(),
            "hosts.learner.connect: 'tls/robot.lab:17447' needs certificates",
        ),
        (
            tls("listen", "0.0.0.0"),
            "connect = [\"tcp/127.0.0.1:17447\"]".to_string(),
            "hosts.learner has no keys but hosts.robot has",
        ),
        (
            format!("{}\ninsecure = true", tls("listen", "0.0.0.0")),
            tls("connect", "robot.lab"),
            "hosts.robot: keys and insecure = true say opposite things",
        ),
        (
            "listen = [\"tls/0.0.0.0:17447\"]\nkeys = \"\"".to_string(),
            tls("connect", "robot.lab"),
            "hosts.robot.keys: an empty path; name the folder `somnav keys init DIR",
        ),
        (
            format!("zenoh_config = \"z.json5\"\n{keys}"),
            tls("connect", "robot.lab"),
            "hosts.robot: zenoh_config is used as it is, so its TLS goes in that file",
        ),
    ] {
        let e = split(&robot, &learner).unwrap_err().0;
        assert!(e.starts_with(says), "{e}");
    }
}

#[test]
fn a_loopback_connector_where_no_host_listens_is_warned_of() {
    let text = |listen: &str, connect: &str| {
        format!(
            "[robot]\nruns = [\"body\", \"motor\"]\nlisten = [\"{listen}\"]\n[learner]\n\
             runs = [\"sensory-map\", \"q-learner\"]\nconnect = [\"{connect}\"]\n"
        )
    };
    let warned = |listen: &str, connect: &str| {
        let hosts: BTreeMap<String, HostSpec> = toml::from_str(&text(listen, connect)).unwrap();
        unheard_connects(&hosts, None)
    };
    // The port, or the protocol, differs: nobody of the graph answers on this machine.
    for (listen, connect) in [
        ("tcp/127.0.0.1:17447", "tcp/127.0.0.1:17448"),
        ("tcp/127.0.0.1:17447", "udp/127.0.0.1:17447"),
    ] {
        let w = warned(listen, connect);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with(&format!(
                "warning: hosts.learner.connect: '{connect}' is on loopback"
            )),
            "{}",
            w[0]
        );
    }
    // Heard (any listen address, the same protocol and port), or off loopback: nothing said.
    for (listen, connect) in [
        ("tcp/127.0.0.1:17447", "tcp/127.0.0.1:17447"),
        ("tcp/0.0.0.0:17447", "tcp/localhost:17447"),
        ("tcp/0.0.0.0:17447", "tcp/10.0.0.2:9000"),
    ] {
        assert_eq!(warned(listen, connect), Vec::<String>::new());
    }
}

#[test]
fn an_ssh_target_is_a_host_never_an_option_and_dir_needs_ssh() {
    let table = |t: &str| -> HostSpec {
        let h: BTreeMap<String, HostSpec> = toml::from_str(t).expect("a host table");
        h["r"].clone()
    };
    for ok in [
        "pi@robot.lab",
        "robot",
        "me@10.0.0.2",
        "me@[::1]",
        "lab_robot-2",
    ] {
        let h = table(&format!("[r]\nruns = [\"body\"]\nssh = \"{ok}\"\n"));
        assert_eq!(ssh_target::check_target("r", &h), Ok(()), "{ok}");
    }
    for bad in [
        "",
        "-oProxyCommand=sh",
        "pi@robot;reboot",
        "pi robot",
        "pi@$(id)",
    ] {
        let h = table(&format!("[r]\nruns = [\"body\"]\nssh = {bad:?}\n"));
        let (e, at) = ssh_target::check_target("r", &h).unwrap_err();
        assert!(e.starts_with("hosts.r.ssh = "), "{e}");
        assert_eq!(at, Some(26), "{bad}");
    }
    let h = table("[r]\nruns = [\"body\"]\ndir = \"/srv\"\n");
    let (e, _) = ssh_target::check_target("r", &h).unwrap_err();
    assert!(e.contains("the host has no ssh"), "{e}");
    let h = table("[r]\nruns = [\"body\"]\nssh = \"r\"\ndir = \"-x\"\n");
    let (e, _) = ssh_target::check_target("r", &h).unwrap_err();
    assert!(
        e.starts_with("hosts.r.dir = \"-x\": not a folder path"),
        "{e}"
    );
}
