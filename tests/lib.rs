//! Support for the end-to-end tests: the real binaries, built once, and scratch folders.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The folder of the workspace's binaries, after building them (once per test binary): an
/// end-to-end test must run the processes of the current source, never stale ones.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .current_dir(root())
            .args(["build", "--workspace", "--bins", "--quiet"])
            .status()
            .expect("run cargo build");
        assert!(status.success(), "cargo build --workspace --bins failed");
        // This test binary lives in target/<profile>/deps/.
        let exe = std::env::current_exe().expect("test binary path");
        exe.parent()
            .and_then(Path::parent)
            .expect("target/<profile>")
            .to_path_buf()
    })
}

/// A fresh, empty folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("somnav-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

/// A graph name no other test (or run) uses.
pub fn graph_name(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

/// The `somnav` launcher, run from the repository root.
pub fn somnav() -> Command {
    let mut c = Command::new(bin_dir().join("somnav"));
    c.current_dir(root());
    c
}

/// Whether any node or service of `graph` is left in shared memory.
pub fn residue(graph: &str) -> (Vec<(String, bool)>, Vec<String>) {
    (
        somnav_interfaces::ipc::graph_nodes(graph).expect("list nodes"),
        somnav_interfaces::ipc::graph_services(graph).expect("list services"),
    )
}
