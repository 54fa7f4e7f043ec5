//! The house's layering, read from `cargo metadata`: dependencies point down only (tools →
//! processes → node / metrics / world → contract), the contract crate carries no runtime, and
//! only the logger compiles the Rerun SDK. And within each crate, read from its sources: no
//! knot of modules — modules that import each other (`crate::a` in `b`, `crate::b` in `a`,
//! through any chain, doc links too; a folder module counts as its module) are one concern
//! split in files,
//! or two tangled.

use serde_json::Value;
use somnav_tests::root;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace's packages: name → (manifest folder relative to the root, the names of
/// every package it depends on directly, of any kind), plus the whole resolved graph.
struct Metadata {
    folders: BTreeMap<String, String>,
    /// package id → its direct dependencies' ids (the resolved graph, normal deps and
    /// build deps; dev-deps are not built into a crate).
    graph: BTreeMap<String, Vec<String>>,
    /// package id → name.
    names: BTreeMap<String, String>,
}

fn metadata() -> Metadata {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(root())
        // Not --offline: metadata reads the manifest of every package of the lock file, those
        // of other platforms too, which a fresh machine's cargo has not downloaded (CI once
        // failed here on `android_system_properties`).
        .args(["metadata", "--format-version", "1", "--locked"])
        .output()
        .expect("run cargo metadata");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("metadata JSON");
    let root = root().canonicalize().unwrap();
    let mut folders = BTreeMap::new();
    let mut names = BTreeMap::new();
    for p in v["packages"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap().to_string();
        names.insert(p["id"].as_str().unwrap().to_string(), name.clone());
        let manifest = std::path::Path::new(p["manifest_path"].as_str().unwrap());
        if let Ok(rel) = manifest.parent().unwrap().strip_prefix(&root) {
            folders.insert(name, rel.display().to_string());
        }
    }
    let mut graph = BTreeMap::new();
    for n in v["resolve"]["nodes"].as_array().unwrap() {
        let deps = n["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].as_str() != Some("dev"))
            })
            .map(|d| d["pkg"].as_str().unwrap().to_string())
            .collect();
        graph.insert(n["id"].as_str().unwrap().to_string(), deps);
    }
    Metadata {
        folders,
        graph,
        names,
    }
}

impl Metadata {
    fn id(&self, name: &str) -> String {
        self.names
            .iter()
            .find(|(_, n)| *n == name)
            .map(|(id, _)| id.clone())
            .unwrap_or_else(|| panic!("no package {name}"))
    }

    /// Every package `name` builds on, transitively (not itself).
    fn tree(&self, name: &str) -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut todo = vec![self.id(name)];
        while let Some(id) = todo.pop() {
            for d in &self.graph[&id] {
                if seen.insert(d.clone()) {
                    todo.push(d.clone());
                }
            }
        }
        seen.iter().map(|id| self.names[id].clone()).collect()
    }

    fn direct(&self, name: &str) -> Vec<String> {
        self.graph[&self.id(name)]
            .iter()
            .map(|id| self.names[id].clone())
            .collect()
    }
}

#[test]
fn dependencies_point_down_only() {
    let m = metadata();
    let level = |folder: &str| match folder.split('/').next() {
        Some("tools") | Some("tests") => 3,
        Some("processes") => 2,
        _ if folder == "interfaces/contract" => 0,
        Some("interfaces") => 1,
        _ => panic!("a package outside the layout: {folder}"),
    };
    for (name, folder) in &m.folders {
        for dep in m.direct(name) {
            let Some(dep_folder) = m.folders.get(&dep) else {
                continue;
            };
            assert!(
                !dep_folder.starts_with("tools/")
                    || folder.starts_with("tools/")
                    || folder == "tests",
                "{name} ({folder}) depends on {dep} ({dep_folder}), a tool"
            );
            assert!(
                level(dep_folder) <= level(folder),
                "{name} ({folder}) depends on {dep} ({dep_folder}), which is above it"
            );
        }
    }
}

#[test]
fn the_contract_crate_carries_no_runtime() {
    let m = metadata();
    let tree = m.tree("somnav-interfaces");
    for runtime in ["iceoryx2", "clap", "ctrlc", "toml", "serde_json", "re_sdk"] {
        assert!(
            !tree.contains(runtime),
            "somnav-interfaces builds on {runtime}: {tree:?}"
        );
    }
    // The metrics and world crates need no IPC either.
    for lib in ["somnav-metrics", "somnav-world"] {
        assert!(
            !m.tree(lib).contains("iceoryx2"),
            "{lib} builds on iceoryx2"
        );
    }
}

#[test]
fn only_the_logger_compiles_the_rerun_sdk() {
    let m = metadata();
    for name in m.folders.keys() {
        // The SDK's own crates (`re_sdk`, `re_sdk_types`, ...): the logger depends on them, not
        // on the `rerun` crate (which would bring Rerun's data-platform client along).
        let tree = m.tree(name);
        assert!(!tree.contains("rerun"), "{name} depends on the rerun crate");
        let has = tree.contains("re_sdk");
        assert_eq!(
            has,
            name == "somnav-logger",
            "{name}: rerun in its tree = {has}"
        );
    }
}

#[test]
fn the_launcher_compiles_no_observer() {
    // The observers' declarations live in `somnav_node::observers`: the README's build of the
    // main job compiles neither the logger's Rerun SDK into the launcher nor the recorder
    // (its taps alone were ~90 s of that build).
    let tree = metadata().tree("somnav");
    for observer in ["somnav-logger", "somnav-recorder"] {
        assert!(
            !tree.contains(observer),
            "the launcher builds on {observer}"
        );
    }
}

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A file's code without its test module (its doc comments kept: a doc link to another
/// module is a reference to it too).
fn code_of(text: &str) -> String {
    text.split("#[cfg(test)]").next().unwrap_or("").to_string()
}

/// The crate's top-level modules under `src`, each with the others it names as
/// `crate::<name>`.
fn imports(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let module_of = |f: &Path| -> Option<String> {
        let rel = f.strip_prefix(src).ok()?;
        let first = rel.components().next()?.as_os_str().to_str()?;
        let m = first.trim_end_matches(".rs").to_string();
        (m != "lib" && m != "main").then_some(m)
    };
    let mods: BTreeSet<String> = files.iter().filter_map(|f| module_of(f)).collect();
    let mut edges: BTreeMap<String, BTreeSet<String>> =
        mods.iter().map(|m| (m.clone(), BTreeSet::new())).collect();
    for f in &files {
        let Some(m) = module_of(f) else { continue };
        if f.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let code = code_of(&std::fs::read_to_string(f).unwrap());
        for (at, _) in code.match_indices("crate::") {
            let name: String = code[at + 7..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if name != m && mods.contains(&name) {
                edges.get_mut(&m).unwrap().insert(name);
            }
        }
    }
    edges
}

/// The strongly connected sets of more than one module (Tarjan's algorithm).
fn knots(edges: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct Walk<'a> {
        edges: &'a BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'a str, usize>,
        low: BTreeMap<&'a str, usize>,
        stack: Vec<&'a str>,
        knots: Vec<Vec<String>>,
    }
    fn visit<'a>(w: &mut Walk<'a>, v: &'a str) {
        let i = w.index.len();
        w.index.insert(v, i);
        w.low.insert(v, i);
        w.stack.push(v);
        for to in &w.edges[v] {
            let to = to.as_str();
            if !w.index.contains_key(to) {
                visit(w, to);
                let l = w.low[v].min(w.low[to]);
                w.low.insert(v, l);
            } else if w.stack.contains(&to) {
                let l = w.low[v].min(w.index[to]);
                w.low.insert(v, l);
            }
        }
        if w.low[v] == w.index[v] {
            let mut set = Vec::new();
            while let Some(x) = w.stack.pop() {
                set.push(x.to_string());
                if x == v {
                    break;
                }
            }
            if set.len() > 1 {
                set.sort();
                w.knots.push(set);
            }
        }
    }
    let mut w = Walk {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        knots: Vec::new(),
    };
    for v in edges.keys() {
        if !w.index.contains_key(v.as_str()) {
            visit(&mut w, v);
        }
    }
    w.knots
}

#[test]
fn the_search_finds_a_knot_of_three_and_none_in_a_chain() {
    let graph = |pairs: &[(&str, &str)]| {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in pairs {
            g.entry(a.to_string()).or_default().insert(b.to_string());
            g.entry(b.to_string()).or_default();
        }
        g
    };
    let knot = graph(&[("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")]);
    assert_eq!(knots(&knot), [["a", "b", "c"]]);
    assert!(knots(&graph(&[("a", "b"), ("b", "c"), ("a", "c")])).is_empty());
    assert_eq!(
        code_of("use crate::a; // crate::b\n#[cfg(test)]\nuse crate::c;"),
        "use crate::a; // crate::b\n"
    );
}

#[test]
fn no_crate_of_the_workspace_has_modules_that_import_each_other() {
    let mut found = Vec::new();
    for group in ["interfaces", "processes", "tools"] {
        for e in std::fs::read_dir(root().join(group)).unwrap().flatten() {
            let src = e.path().join("src");
            if !src.is_dir() {
                continue;
            }
            for k in knots(&imports(&src)) {
                found.push(format!("{}: {}", src.display(), k.join(", ")));
            }
        }
    }
    assert!(
        found.is_empty(),
        "modules that import each other (move what both need into the lower one):\n{}",
        found.join("\n")
    );
}

#[test]
fn the_run_side_of_the_launcher_takes_the_plan_never_the_config() {
    // The spec (`graph_config`), the plan built from it, and the commands that build them
    // (`cli`, `start`, `commands`, the crate root that declares them) may name the config
    // types; launching, supervision, swaps, the live desk, the monitor and the shutdown work
    // on plan nodes.
    let src = root().join("tools/somnav/src");
    let allowed = ["graph_config", "plan", "cli", "start", "commands", "lib"];
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut named = Vec::new();
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_str()
            .unwrap();
        if allowed.contains(&first.trim_end_matches(".rs")) {
            continue;
        }
        let text = std::fs::read_to_string(&f).unwrap();
        if ["GraphConfig", "graph_config", "ProcessTable", "NodeSpec"]
            .iter()
            .any(|t| text.contains(t))
        {
            named.push(rel.display().to_string());
        }
    }
    assert!(
        named.is_empty(),
        "these modules of the run name the config (take what they need from the plan): {named:?}"
    );
}
