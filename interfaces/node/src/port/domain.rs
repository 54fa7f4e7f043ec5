//! The iceoryx2 domain a process's nodes live in: the config it is set up from, and its
//! folders checked before any node opens in them.

use super::{ICEORYX2_CONFIG_ENV, IpcError, quiet};
use crate::shared_dir;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::os::fd::AsRawFd;
use std::os::unix::ffi::OsStrExt;
use std::time::Duration;

/// What a process takes from its node before it opens anything: its host (every event it
/// sends names it, [`crate::payload::Event::host`]), its iceoryx2 domain and its close grace. Set once, by
/// the process's `main` from its node or by the launcher from its own options, so nothing
/// of the graph depends on what the environment happens to hold.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// This process's host in a graph on several machines; empty on one machine.
    pub host: String,
    /// The iceoryx2 config of its domain (`[hosts.<name>] iceoryx2_config`), its text; none:
    /// iceoryx2's own.
    pub iceoryx2: Option<Domain>,
    /// How long it has to finish after its launcher died ([`super::close_grace`]).
    pub close_grace: Duration,
}

/// An iceoryx2 domain as a node carries it: the config file it was read from (a name for
/// messages) and its text, so a process restarted after the file went still opens the same
/// domain.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Domain {
    /// The file the text was read from.
    pub file: std::path::PathBuf,
    /// The config's TOML text.
    pub toml: String,
}

impl Domain {
    /// The domain whose iceoryx2 config is the file `file`, read now.
    pub fn read(file: &std::path::Path) -> Result<Domain, String> {
        let toml = std::fs::read_to_string(file).map_err(|e| {
            format!(
                "cannot read the iceoryx2 config {} ({e}); fix [hosts.*] iceoryx2_config",
                file.display()
            )
        })?;
        Ok(Domain {
            file: file.to_path_buf(),
            toml,
        })
    }

    /// Makes it the process's iceoryx2 config: iceoryx2 reads its config from a file only,
    /// so the text goes through an anonymous memory file of this process's own.
    fn set_up(&self) -> Result<(), String> {
        let fail = |e: &dyn Debug| {
            format!(
                "the iceoryx2 config {} (its node of the plan, from [hosts.*] iceoryx2_config) \
                 cannot be used: {e:?}; fix the file or the config",
                self.file.display()
            )
        };
        let memory = crate::memory_file::holding(c"somnav-iceoryx2", self.toml.as_bytes())
            .map_err(|e| fail(&e))?;
        let path = format!("/proc/self/fd/{}", memory.as_raw_fd());
        let file = FilePath::new(path.as_bytes()).map_err(|e| fail(&e))?;
        Config::setup_global_config_from_file(&file).map_err(|e| fail(&e))?;
        Ok(())
    }
}

static SITE: std::sync::OnceLock<Site> = std::sync::OnceLock::new();

/// Sets this process's [`Site`], before its first node or port; a second call is
/// refused (the first one holds), so a process never changes domain under its ports.
pub fn set_site(c: Site) -> Result<(), IpcError> {
    if let Some(had) = SITE.get() {
        return if *had == c {
            Ok(())
        } else {
            Err(IpcError(format!(
                "this process's site is set already ({had:?}); it cannot become {c:?}"
            )))
        };
    }
    SITE.get_or_init(|| c);
    Ok(())
}

/// This process's [`Site`], if its node or its launcher set one.
pub fn site() -> Option<&'static Site> {
    SITE.get()
}

/// Makes the domain this process's [`super::Site`] holds (else the file
/// `$SOMNAV_ICEORYX2_CONFIG` names, for a client started by hand) its iceoryx2 config, before any node or listing uses one
/// (else iceoryx2's own lookup: `config/iceoryx2.toml` in the working folder, the user's,
/// the system's). A file that cannot be used is an error naming it, every time it is asked.
pub fn domain() -> Result<(), IpcError> {
    quiet();
    static SET: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    SET.get_or_init(|| {
        if let Some(site) = site() {
            if let Some(d) = &site.iceoryx2 {
                d.set_up()?;
            }
            return root_is_ours();
        }
        if let Some(path) = std::env::var_os(ICEORYX2_CONFIG_ENV) {
            let from = "$SOMNAV_ICEORYX2_CONFIG";
            let path: std::ffi::OsString = path;
            let shown = path.to_string_lossy().into_owned();
            let fail = |e: &dyn Debug| {
                format!(
                    "the iceoryx2 config {shown} ({from}, from [hosts.*] iceoryx2_config) \
                     cannot be used: {e:?}; fix the file or the config"
                )
            };
            let file = FilePath::new(std::os::unix::ffi::OsStrExt::as_bytes(path.as_os_str()))
                .map_err(|e| fail(&e))?;
            Config::setup_global_config_from_file(&file).map_err(|e| fail(&e))?;
        }
        root_is_ours()
    })
    .clone()
    .map_err(IpcError)
}

/// Why the iceoryx2 config file at `path` cannot be used (`[hosts.*] iceoryx2_config`), if it
/// cannot: checked by `somnav check`, before any process would fail on it.
pub fn iceoryx2_config_fault(path: &std::path::Path) -> Option<String> {
    let file = match FilePath::new(path.as_os_str().as_bytes()) {
        Ok(f) => f,
        Err(e) => return Some(format!("{e:?}")),
    };
    Config::from_file(&file).err().map(|e| format!("{e:?}"))
}

/// Refuses an iceoryx2 root (or its `services` and `nodes` folders) another user could
/// remove or replace this user's services and nodes in: iceoryx2 uses whatever folder is at
/// its root path, whoever made it.
fn root_is_ours() -> Result<(), String> {
    let global = &Config::global_config().global;
    for dir in [*global.root_path(), global.service_dir(), global.node_dir()] {
        let dir = std::path::PathBuf::from(std::ffi::OsStr::from_bytes(dir.as_bytes()));
        let why = shared_dir::refusal(&dir)
            .map_err(|e| format!("cannot look at the iceoryx2 folder {}: {e}", dir.display()))?;
        if let Some(why) = why {
            return Err(format!(
                "the iceoryx2 folder {} is not safe to use: {why}; {}",
                dir.display(),
                shared_dir::ICEORYX2_FIX
            ));
        }
    }
    Ok(())
}

/// Where the shared memory of a domain lives: iceoryx2 names its POSIX shared memory by the
/// domain's prefix, and Linux keeps it here.
const SHM: &str = "/dev/shm";

/// The domain's node counter: the one shared-memory file iceoryx2 makes open to every user
/// (mode 0666, `…_node.<version>.global_mgmt`). Another user who writes into it stops every
/// later node of the domain (*"UnableToGenerateUniqueNodeId"*). Its name is the domain's
/// prefix, a hash of 40 hex digits and the node counter's suffix.
fn node_counter() -> Option<std::path::PathBuf> {
    let global = &Config::global_config().global;
    let prefix = String::from_utf8_lossy(global.prefix.as_bytes()).into_owned();
    let suffix = String::from_utf8_lossy(global.node.global_mgmt_suffix.as_bytes()).into_owned();
    std::fs::read_dir(SHM).ok()?.flatten().find_map(|e| {
        let name = e.file_name().into_string().ok()?;
        let rest = name.strip_prefix(&prefix)?.strip_suffix(&suffix)?;
        let (hash, version) = rest.split_once("_node.")?;
        let ok = hash.len() == 40
            && hash.bytes().all(|b| b.is_ascii_hexdigit())
            && !version.is_empty()
            && version.bytes().all(|b| b.is_ascii_digit() || b == b'_');
        ok.then(|| e.path())
    })
}

/// Refuses a domain whose node counter another user made (or a link in its place): they
/// could stop every graph of the domain at will. Called before a node opens.
pub(super) fn node_counter_is_ours() -> Result<(), IpcError> {
    use std::os::unix::fs::MetadataExt;
    let Some(file) = node_counter() else {
        return Ok(());
    };
    let Ok(meta) = std::fs::symlink_metadata(&file) else {
        return Ok(());
    };
    let me = shared_dir::my_uid();
    if !meta.is_file() || (meta.uid() != me && meta.uid() != 0) {
        return Err(IpcError(format!(
            "the iceoryx2 domain's node counter {} is not this user's (it belongs to user {}, \
             or is no file): they could stop every graph of this domain; {}",
            file.display(),
            meta.uid(),
            COUNTER_FIX
        )));
    }
    Ok(())
}

/// The fix for a node counter that is not this user's, or that was damaged.
const COUNTER_FIX: &str = "with no graph of this domain running, remove it (as root if need \
    be), or give this user a domain of their own: an iceoryx2 config with `[global] prefix = \
    \"<you>_\"` in $SOMNAV_ICEORYX2_CONFIG";

/// Closes the domain's node counter to other users (0600; iceoryx2 makes it 0666) once a
/// node has opened, so nobody else can write into it; only this user's processes open the
/// domain (its folders are refused to others, [`root_is_ours`]).
pub(super) fn seal_node_counter() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    static SEALED: std::sync::OnceLock<()> = std::sync::OnceLock::new();
    SEALED.get_or_init(|| {
        let Some(file) = node_counter() else { return };
        let Ok(meta) = std::fs::symlink_metadata(&file) else {
            return;
        };
        if meta.is_file() && meta.uid() == shared_dir::my_uid() && meta.mode() & 0o077 != 0 {
            // Best effort: a counter this user cannot close is still checked at every open.
            let _ = std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600));
        }
    });
}

/// What a failed node creation adds when the domain's node counter is there: it may be the
/// cause (written by someone else), and its fix.
pub(super) fn counter_hint() -> String {
    node_counter().map_or_else(String::new, |f| {
        format!(
            " (if this persists, the domain's node counter {} may be damaged: {COUNTER_FIX})",
            f.display()
        )
    })
}
