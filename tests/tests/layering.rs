//! The house's layering, read from `cargo metadata`: dependencies point down only (tools →
//! processes → node / metrics / world → contract), the contract crate carries no runtime, and
//! only the logger compiles the Rerun SDK.

use serde_json::Value;
use somnav_tests::root;
use std::collections::{BTreeMap, BTreeSet};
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

/// The modules of `crate` a source file names (`crate::<module>`), comments left out.
fn modules_named(src: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in src.lines() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + "crate::".len()..];
            let m: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            if !m.is_empty() {
                out.insert(m);
            }
        }
    }
    out
}

#[test]
fn the_launchers_modules_form_no_import_circle() {
    let dir = root().join("tools/somnav/src");
    let mut uses: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        let p = e.path();
        let (Some(stem), Some("rs")) = (
            p.file_stem().and_then(|s| s.to_str()),
            p.extension().and_then(|s| s.to_str()),
        ) else {
            continue;
        };
        let mut named = modules_named(&std::fs::read_to_string(&p).unwrap());
        named.remove(stem);
        uses.insert(stem.to_string(), named);
    }
    assert!(
        uses.contains_key("run") && uses.contains_key("launch"),
        "{uses:?}"
    );
    // Depth-first from every module: a module met again on the current path is a circle.
    fn visit(
        m: &str,
        uses: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) {
        if let Some(i) = path.iter().position(|p| p == m) {
            panic!("an import circle: {} -> {m}", path[i..].join(" -> "));
        }
        if !done.insert(m.to_string()) {
            return;
        }
        path.push(m.to_string());
        for n in uses.get(m).into_iter().flatten() {
            visit(n, uses, path, done);
        }
        path.pop();
    }
    // A module already gone through from another start was checked there.
    let mut done = BTreeSet::new();
    for m in uses.keys() {
        visit(m, &uses, &mut Vec::new(), &mut done);
    }
}
