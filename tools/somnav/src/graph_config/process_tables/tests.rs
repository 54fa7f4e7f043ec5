use super::*;
use crate::restart::Restart;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn process_tables_are_checked() {
    let dir = std::env::temp_dir().join(format!("somnav-gc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("g.toml");
    let w = root().join("config/worlds/world1.toml");
    std::fs::write(
        &f,
        format!(
            "world = {:?}\n[processes.q-learner]\nrestart = \"always\"\n",
            w
        ),
    )
    .unwrap();
    let c = GraphConfig::load(&f).unwrap();
    assert_eq!(c.process("q-learner").restart, Restart::Always);
    assert_eq!(c.process("sim"), RestartPolicy::default());
    std::fs::write(&f, format!("world = {:?}\n[processes.logr]\n", w)).unwrap();
    let e = GraphConfig::load(&f).unwrap_err();
    assert!(e.message.contains("no such process"), "{e}");
    std::fs::write(
        &f,
        format!(
            "world = {:?}\n[processes.sim]\nrestart = \"sometimes\"\n",
            w
        ),
    )
    .unwrap();
    let e = GraphConfig::load(&f).unwrap_err();
    assert_eq!(e.line, Some(3), "{e}");
}

#[test]
fn a_role_may_be_a_program_of_the_users_and_its_table_is_checked() {
    let c = GraphConfig::load(&root().join("config/braitenberg.toml")).unwrap();
    let e = c.externals();
    assert_eq!(
        e.get("q-learner"),
        Some(&External {
            command: vec![
                "python3".into(),
                "tools/python-examples/braitenberg.py".into()
            ],
            reads: vec!["sensor_frame"],
            writes: Vec::new(),
            node: false,
            keys: Default::default(),
        })
    );
    assert_eq!(e.len(), 1);
    assert_eq!(c.process("q-learner").restart, Restart::OnFailure);
    let w = root().join("config/worlds/world1.toml");
    let bad = |table: &str| {
        let text = format!("world = {w:?}\n{table}");
        GraphConfig::from_text(&text, Path::new("g.toml")).unwrap_err()
    };
    for (table, line, want) in [
        ("[processes.q-learner]\ncommand = []\n", 3, "command: empty"),
        (
            "[processes.logger]\ncommand = [\"true\"]\n",
            3,
            "only a role of the control loop (sim, sensory-map, q-learner, motor)",
        ),
        (
            "[processes.q-learner]\ncommand = [\"true\"]\nreads = [\"frames\"]\n",
            4,
            "'frames' is no topic of the graph; the topics are sensor_frame, percept",
        ),
        (
            "[processes.q-learner]\ncommand = [\"true\"]\nreads = [\"swap\"]\n",
            4,
            "'swap' is no topic",
        ),
        (
            "[processes.q-learner]\ncommand = [\"true\"]\nreads = [\"action\"]\n",
            4,
            "'action' is the q-learner's own output",
        ),
        (
            "[processes.sim]\ncommand = [\"true\"]\nreads = [\"event\"]\n",
            4,
            "a body reads its wheel commands only",
        ),
        (
            "[processes.motor]\nreads = [\"event\"]\n",
            3,
            "only for a program of yours",
        ),
    ] {
        let e = bad(table);
        assert!(e.message.contains(want), "{table}: {e}");
        assert_eq!(e.line, Some(line), "{table}: {e}");
    }
    // A body of the user's, with nothing else to read, is fine.
    let text = format!("world = {w:?}\n[processes.sim]\ncommand = [\"/bin/true\", \"my-robot\"]\n");
    let c = GraphConfig::from_text(&text, Path::new("g.toml")).unwrap();
    assert_eq!(c.externals()["sim"].command, ["/bin/true", "my-robot"]);
}

#[test]
fn a_node_beside_the_graph_is_declared_and_checked() {
    let w = root().join("config/worlds/world1.toml");
    let text = format!(
        "world = {w:?}\n[[node]]\nname = \"watch\"\ncommand = [\"python3\", \"w.py\"]\n\
         reads = [\"sensor_frame\", \"action\"]\nwrites = [\"my_marks\"]\n"
    );
    let c = GraphConfig::from_text(&text, Path::new("g.toml")).unwrap();
    let e = &c.externals()["watch"];
    assert!(e.node);
    assert_eq!(e.reads, ["sensor_frame", "action"]);
    assert_eq!(e.writes, ["my_marks"]);
    assert_eq!(c.node_spec("watch").restart, Restart::OnFailure);
    let bad = |node: &str| {
        let text = format!("world = {w:?}\n[[node]]\n{node}");
        GraphConfig::from_text(&text, Path::new("g.toml")).unwrap_err()
    };
    for (node, line, want) in [
        (
            "name = \"motor\"\ncommand = [\"true\"]\n",
            3,
            "taken (by a process",
        ),
        (
            "name = \"a b\"\ncommand = [\"true\"]\n",
            3,
            "'a b' is no graph name",
        ),
        ("name = \"n\"\ncommand = []\n", 4, "command is empty"),
        (
            "name = \"n\"\ncommand = [\"true\"]\nreads = [\"frames\"]\n",
            5,
            "'frames' is no topic of the graph",
        ),
        (
            "name = \"n\"\ncommand = [\"true\"]\nwrites = [\"action\"]\n",
            5,
            "'action' is a topic of the graph",
        ),
        ("name = \"n\"\n", 2, "missing field `command`"),
    ] {
        let e = bad(node);
        assert!(e.message.contains(want), "{node}: {e}");
        assert_eq!(e.line, Some(line), "{node}: {e}");
    }
    let twice = format!(
        "world = {w:?}\n[[node]]\nname = \"n\"\ncommand = [\"true\"]\n\
         [[node]]\nname = \"n\"\ncommand = [\"y\"]\n"
    );
    let e = GraphConfig::from_text(&twice, Path::new("g.toml")).unwrap_err();
    assert_eq!(e.line, Some(6), "{e}");
}

#[test]
fn more_readers_of_a_topic_than_its_service_holds_are_refused_at_the_node_past_the_limit() {
    let dir = std::env::temp_dir().join(format!("somnav-gc-subs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("g.toml");
    let w = root().join("config/worlds/world1.toml");
    let nodes = |n: usize| {
        (0..n)
            .map(|k| {
                format!("[[node]]\nname = \"w{k}\"\ncommand = [\"true\"]\nreads = [\"action\"]\n")
            })
            .collect::<String>()
    };
    // `action`: the motor, the logger, a client, the bridge and the recorder read it; 3
    // nodes fit.
    std::fs::write(&f, format!("world = {w:?}\n{}", nodes(3))).unwrap();
    if let Err(e) = GraphConfig::load(&f) {
        panic!("{e}");
    }
    std::fs::write(&f, format!("world = {w:?}\n{}", nodes(10))).unwrap();
    let e = GraphConfig::load(&f).unwrap_err();
    // The fourth node's `reads`: line 1 is the world, each node 4 lines.
    assert_eq!(e.line, Some(1 + 4 * 3 + 4), "{e}");
    assert!(
        e.message
            .contains("'action' would have more than 8 readers"),
        "{e}"
    );
    assert!(e.message.contains("4 programs of yours"), "{e}");
}

#[test]
fn a_raw_folder_that_cannot_be_one_is_refused_at_its_line() {
    let dir = std::env::temp_dir().join(format!("somnav-gc-raw-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("g.toml");
    let w = root().join("config/worlds/world1.toml");
    for (raw, said) in [
        ("", "an empty path"),
        ("/dev/null/x", "/dev/null is a file"),
        (f.to_str().unwrap(), "is a file, not a folder"),
    ] {
        std::fs::write(&f, format!("world = {w:?}\n[record]\nraw = {raw:?}\n")).unwrap();
        let e = GraphConfig::load(&f).unwrap_err();
        assert_eq!(e.line, Some(3), "{e}");
        assert!(
            e.message.contains("[record] raw: ") && e.message.contains(said),
            "{e}"
        );
    }
    let fine = dir.join("new/raw");
    std::fs::write(&f, format!("world = {w:?}\n[record]\nraw = {fine:?}\n")).unwrap();
    if let Err(e) = GraphConfig::load(&f) {
        panic!("{e}");
    }
}

#[test]
fn a_command_runs_only_a_program_that_can_be_started() {
    assert_eq!(program_fault("sh"), None);
    assert_eq!(program_fault("/bin/sh"), None);
    let not_exec = program_fault("/etc/passwd").unwrap();
    assert!(not_exec.contains("is no executable file"), "{not_exec}");
    assert!(program_fault("/no/such/prog").is_some());
    let missing = program_fault("no-such-program-zz").unwrap();
    assert!(missing.contains("in no folder of $PATH"), "{missing}");
}
