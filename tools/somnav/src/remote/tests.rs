use super::*;

/// The host tables of `text` (`[robot]`, `[learner]`, … as under `[hosts]`).
fn hosts(text: &str) -> BTreeMap<String, HostSpec> {
    toml::from_str(text).expect("host tables")
}

#[test]
fn fnv1a_is_the_published_function() {
    // The FNV reference values: the offset basis for no bytes, and "a".
    assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
    assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
}

#[test]
fn words_reach_the_remote_shell_as_they_are() {
    assert_eq!(quote("plain"), "'plain'");
    assert_eq!(quote("it's; rm -rf ~"), r"'it'\''s; rm -rf ~'");
    let h = &hosts("[l]\nruns = [\"logger\"]\nssh = \"pi@robot\"\ndir = \"/srv/lab's\"\n")["l"];
    assert_eq!(
        remote_command(h, &["run".into(), "config/a b.toml".into()]),
        r"cd '/srv/lab'\''s' && exec somnav 'run' 'config/a b.toml'"
    );
    let h = &hosts("[l]\nruns = [\"logger\"]\nssh = \"pi@robot\"\n")["l"];
    assert_eq!(
        remote_command(h, &["version".into()]),
        "exec somnav 'version'"
    );
}

#[test]
fn this_machine_is_the_only_host_without_ssh() {
    let two = |a: &str, b: &str| {
        hosts(&format!(
            "[robot]\nruns = [\"body\"]\n{a}\n[learner]\nruns = [\"logger\"]\n{b}\n"
        ))
    };
    assert_eq!(local_host(&two("", "ssh = \"me@l\"")), Some("robot"));
    assert_eq!(local_host(&two("ssh = \"me@r\"", "")), Some("learner"));
    assert_eq!(local_host(&two("", "")), None);
    assert_eq!(local_host(&two("ssh = \"me@r\"", "ssh = \"me@l\"")), None);
}

#[test]
fn the_version_line_names_the_build_the_layout_and_the_configs_bytes() {
    let dir = std::env::temp_dir().join(format!("somnav-version-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.toml"), dir.join("b.toml"));
    std::fs::write(&a, "seed = 1\n").unwrap();
    std::fs::write(&b, "seed = 2\n").unwrap();
    let bare = version_line(None).unwrap();
    assert_eq!(
        bare,
        format!(
            "somnav {}, payload layout {}",
            env!("CARGO_PKG_VERSION"),
            somnav_node::payload::LAYOUT_VERSION
        )
    );
    let la = version_line(Some(&a)).unwrap();
    assert_eq!(la, format!("{bare}, config {:016x}", fnv1a(b"seed = 1\n")));
    assert_ne!(la, version_line(Some(&b)).unwrap());
    assert!(version_line(Some(&dir.join("none.toml"))).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}
