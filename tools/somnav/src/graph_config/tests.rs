use super::*;
use crate::restart::Restart;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn the_two_hosts_config_splits_the_khepera_graph_on_loopback() {
    let c = GraphConfig::load(&root().join("config/two-hosts.toml")).unwrap();
    assert_eq!(c.name.as_ref().map(|n| n.get_ref().as_str()), Some("lab"));
    let robot = crate::hosts::HostPart::of(&c.hosts, "robot").unwrap();
    assert_eq!(robot.local, [Role::BODY, Role::MOTOR]);
    assert_eq!(
        robot.remote,
        [Role::SENSORY_MAP, Role::Q_LEARNER, Role::LOGGER]
    );
    // Loopback only, as every shipped config, and closed even there: mutual TLS with the
    // lab's keys (`somnav keys init lab-keys`), so another user of the machine cannot join.
    for h in c.hosts.values() {
        for e in h.listen.iter().chain(&h.connect) {
            assert!(e.get_ref().starts_with("tls/127.0.0.1:"), "{}", e.get_ref());
        }
        assert!(h.keys.as_ref().unwrap().get_ref().ends_with("lab-keys"));
        assert!(h.insecure.is_none());
    }
    assert_eq!((c.zenoh.discover_ms, c.zenoh.probe_ms), (200, 500));
}

#[test]
fn another_hosts_files_are_checked_on_its_machine_and_this_ones_here() {
    let world = root().join("config/worlds/world1.toml");
    let src = format!(
        "world = {:?}\nname = \"lab\"\n[hosts.robot]\nruns = [\"body\", \"motor\"]\n\
         listen = [\"tcp/127.0.0.1:17447\"]\n[hosts.learner]\n\
         runs = [\"sensory-map\", \"q-learner\"]\nconnect = [\"tcp/127.0.0.1:17447\"]\n\
         iceoryx2_config = \"/nonexistent/learner-iceoryx2.toml\"\n",
        world.display().to_string()
    );
    let path = Path::new("lab.toml");
    // On the robot's machine the learner's file is not there: the config is fine here.
    let c = GraphConfig::from_text(&src, path).unwrap();
    assert_eq!(c.hosts_with_files_elsewhere(), ["learner"]);
    assert_eq!(c.host_files_here("robot", path), Ok(()));
    // The learner's launcher (`--host learner`) needs it on its machine, at its table's line.
    let e = c.host_files_here("learner", path).unwrap_err();
    assert_eq!(e.line, Some(7), "{e}");
    assert!(
        e.message.starts_with("hosts.learner.iceoryx2_config: ")
            && e.message.contains("learner-iceoryx2.toml"),
        "{e}"
    );
}

#[test]
fn the_khepera_graph_config_loads_and_its_table_is_checked() {
    let c = GraphConfig::load(&root().join("config/khepera.toml")).unwrap();
    assert_eq!(c.body, BodyKind::KHEPERA);
    assert_eq!(c.khepera.baud, 38_400);
    assert_eq!(c.mode, Mode::Realtime);
    let dir = std::env::temp_dir().join(format!("somnav-gck-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("k.toml");
    let w = root().join("config/worlds/world1.toml");
    std::fs::write(
        &f,
        format!("body = \"khepera\"\nworld = {w:?}\n[khepera]\nbaud = 4800\n"),
    )
    .unwrap();
    let e = GraphConfig::load(&f).unwrap_err();
    assert!(e.message.contains("khepera.baud = 4800"), "{e}");
    // The body's process may be supervised by its name; the other body's may not.
    std::fs::write(
        &f,
        format!("body = \"khepera\"\nworld = {w:?}\n[processes.khepera]\nrestart = \"always\"\n"),
    )
    .unwrap();
    assert_eq!(
        GraphConfig::load(&f).unwrap().process("khepera").restart,
        Restart::Always
    );
    std::fs::write(&f, format!("world = {w:?}\n[processes.khepera]\n")).unwrap();
    assert!(
        GraphConfig::load(&f)
            .unwrap_err()
            .message
            .contains("no such process")
    );
}

#[test]
fn the_simulator_graph_config_loads() {
    let c = GraphConfig::load(&root().join("config/sim.toml")).unwrap();
    assert_eq!(c.mode, Mode::Lockstep);
    assert!(c.world.exists());
    assert_eq!(c.run_config().q_learner, c.q_learner);
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// Every shipped config: the graphs and the experiment files, with their text.
    fn shipped() -> Vec<(PathBuf, String)> {
        let mut out = Vec::new();
        for dir in ["config", "config/experiments"] {
            let mut files: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
                .unwrap()
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "toml"))
                .collect();
            files.sort();
            for f in files {
                let text = std::fs::read_to_string(&f).unwrap();
                out.push((f, text));
            }
        }
        out
    }

    /// One edit of a text: flip a byte, insert one, delete a run, or repeat a line.
    fn mutate(text: &str, (op, at, byte, len): (u8, usize, u8, usize)) -> String {
        let mut b = text.as_bytes().to_vec();
        let at = at % (b.len() + 1);
        match op % 4 {
            0 if at < b.len() => b[at] ^= byte | 1,
            1 => b.insert(at, byte),
            2 => {
                let end = (at + len).min(b.len());
                b.drain(at..end);
            }
            _ => {
                let line: Vec<u8> = b[at..]
                    .split(|&c| c == b'\n')
                    .next()
                    .unwrap_or(&[])
                    .to_vec();
                b.splice(at..at, line.into_iter().chain([b'\n']));
            }
        }
        String::from_utf8_lossy(&b).into_owned()
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 400,
            rng_seed: proptest::test_runner::RngSeed::Fixed(5),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// Any few edits of any shipped config: the loader answers (a config or an error
        /// naming the file), it never panics.
        #[test]
        fn mutated_shipped_configs_never_panic_the_loaders(
            which in any::<usize>(),
            edits in proptest::collection::vec((any::<u8>(), any::<usize>(), any::<u8>(), 1usize..40), 1..6),
        ) {
            let all = shipped();
            let (path, text) = &all[which % all.len()];
            let mut t = text.clone();
            for e in edits {
                t = mutate(&t, e);
            }
            if path.parent().is_some_and(|d| d.ends_with("experiments")) {
                if let Err(e) = somnav_experiments::Experiment::parse(&t, path) {
                    prop_assert_eq!(&e.path, path);
                }
            } else if let Err(e) = GraphConfig::from_text(&t, path) {
                prop_assert_eq!(&e.path, path);
            }
        }
    }
}

#[test]
fn the_fleet_graph_config_loads_and_plans_a_body_and_a_motor_per_robot() {
    let c = GraphConfig::load(&root().join("config/sim-fleet.toml")).unwrap();
    let names: Vec<&str> = c.fleet.iter().map(|r| r.get_ref().name.as_str()).collect();
    assert_eq!(names, ["a", "b", "c", "d"]);
    assert_eq!(c.run_config().fleet.len(), 4);
}

#[test]
fn a_fleets_faults_are_refused_at_their_table_with_the_fix() {
    let world = root().join("config/worlds/world1.toml");
    let with = |tables: &str| {
        let src = format!("world = {:?}\n{tables}", world.display().to_string());
        GraphConfig::from_text(&src, Path::new("fleet.toml"))
            .err()
            .unwrap_or_else(|| panic!("accepted: {tables}"))
    };
    let robot = |name: &str, x: f64, extra: &str| {
        format!(
            "[[fleet]]\nname = \"{name}\"\nstart = {{ x = {x}, y = 10.0, heading_deg = 0.0 }}\n{extra}"
        )
    };
    // Two robots of one name: the second's table, line 5.
    let e = with(&(robot("a", 10.0, "") + &robot("a", 30.0, "")));
    assert_eq!(e.line, Some(5), "{e}");
    assert!(
        e.message
            .contains("[[fleet]] 2: name = \"a\" is robot 1's too"),
        "{e}"
    );
    // Starting on each other (3 cm apart), in a wall, on a host.
    let e = with(&(robot("a", 10.0, "") + &robot("b", 13.0, "")));
    assert!(
        e.message
            .contains("[[fleet]] 2: it starts at (13, 10), 3.00 cm from robot 1"),
        "{e}"
    );
    let e = with(&robot("a", 1.0, ""));
    assert!(
        e.message.contains("[[fleet]] 1:") && e.message.contains("not free"),
        "{e}"
    );
    let e = with(&robot("a", 10.0, "host = \"robot\"\n"));
    assert!(
        e.message.contains("host: a fleet runs on one host for now"),
        "{e}"
    );
    // One port for two Kheperas; a world of its own missing.
    let e = with(
        &(robot("a", 10.0, "body = \"khepera\"\nport = \"/dev/ttyUSB0\"\n")
            + &robot("b", 30.0, "body = \"khepera\"\nport = \"/dev/ttyUSB0\"\n")),
    );
    assert!(
        e.message
            .contains("port = \"/dev/ttyUSB0\" is robot \"a\"'s too"),
        "{e}"
    );
    // A Khepera with no port; one whose link settings are bad on its port.
    let e = with(&(robot("a", 10.0, "") + &robot("b", 30.0, "body = \"khepera\"\n")));
    assert_eq!(e.line, Some(5), "{e}");
    assert!(
        e.message
            .contains("[[fleet]] 2: robot \"b\" is a Khepera with no serial port"),
        "{e}"
    );
    let e = with(&(robot("a", 10.0, "port = \"/dev/ttyUSB0\"\n") + "[khepera]\nbaud = 1234\n"));
    assert!(
        e.message.contains("[[fleet]] 1: khepera.baud = 1234"),
        "{e}"
    );
    let e = with(&robot("a", 10.0, "world = \"no-such-world.toml\"\n"));
    assert!(e.message.contains("[[fleet]] 1: world:"), "{e}");
    // An operator's commands: whose robot?
    let e = with(&(robot("a", 10.0, "") + "[teleop]\nenabled = true\n"));
    assert!(e.message.contains("[teleop] enabled"), "{e}");
}
