//! Whether a folder other users can reach is safe to keep this user's files in: the
//! launchers' lock folder, and iceoryx2's root, where every service and node of a graph is
//! registered. A user who owns such a folder, or may write in it without its sticky bit, can
//! remove or replace what is in it: with iceoryx2's root, root's graph stalled for good after
//! its next restart and left its shared memory behind.

use std::os::unix::fs::MetadataExt;
use std::path::Path;

/// The fix for an iceoryx2 root another user controls, or one of this user's own.
pub const ICEORYX2_FIX: &str = "remove it (no graph may be running), or give this user a \
    domain of their own: an iceoryx2 config with `[global] root-path = \"/tmp/iceoryx2-<you>/\"` \
    in $SOMNAV_ICEORYX2_CONFIG";

/// Why the folder `dir` is not safe to keep files in, if it is not: `None` if it is safe or
/// does not exist yet (whoever makes it then owns it). An I/O error other than a missing
/// folder is returned as it is.
pub fn refusal(dir: &Path) -> std::io::Result<Option<String>> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) => Ok(why_unsafe(m.is_dir(), m.uid(), m.mode(), my_uid())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e),
    }
}

/// Why a file or folder kept at `path` is not safe from other users, if it is not: `path`
/// itself (if it exists: a real folder, never a link, by [`refusal`]) and every folder above
/// it, links resolved (each as [`refusal`] judges it), so nobody but this user and root can
/// swap what is kept there — as ssh trusts `~/.ssh`. The folder named and why; an I/O error
/// other than a missing folder as it is.
pub fn path_refusal(path: &Path) -> std::io::Result<Option<(std::path::PathBuf, String)>> {
    if let Some(why) = refusal(path)? {
        return Ok(Some((path.to_path_buf(), why)));
    }
    // The nearest folder above that exists, with links resolved: what the path really is.
    let absolute = std::path::absolute(path)?;
    let Some(mut above) = absolute.parent().map(Path::to_path_buf) else {
        return Ok(None);
    };
    let real = loop {
        match std::fs::canonicalize(&above) {
            Ok(r) => break r,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => match above.parent() {
                Some(p) => above = p.to_path_buf(),
                None => return Ok(None),
            },
            Err(e) => return Err(e),
        }
    };
    for dir in real.ancestors() {
        if let Some(why) = refusal(dir)? {
            return Ok(Some((dir.to_path_buf(), why)));
        }
    }
    Ok(None)
}

/// Why a file whose content decides who may join (a CA, a certificate, a private key) is not
/// to be trusted, if it is not: its folder as [`path_refusal`] judges it; the file itself a
/// regular file (not a link), this user's or root's, that no other user may write — and, if
/// `private`, nobody else may read. Each reason with its fix.
pub fn file_refusal(path: &Path, private: bool) -> std::io::Result<Option<String>> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Some((at, why)) = path_refusal(dir)?
    {
        return Ok(Some(format!("{} is not safe, {why}", at.display())));
    }
    let meta = std::fs::symlink_metadata(path)?;
    let me = my_uid();
    let shown = path.display();
    Ok(if !meta.is_file() {
        Some(format!(
            "{shown} is not a regular file (a link is not taken either): keep the file itself there"
        ))
    } else if meta.uid() != me && meta.uid() != 0 {
        Some(format!(
            "{shown} belongs to user {}, not to you ({me}): whoever may replace it decides who \
             joins the graph; copy it as this user",
            meta.uid()
        ))
    } else if meta.mode() & 0o022 != 0 {
        Some(format!(
            "{shown} may be written by others (mode {:o}): whoever replaces it decides who joins \
             the graph; `chmod go-w {shown}`",
            meta.mode() & 0o777
        ))
    } else if private && meta.uid() != me {
        Some(format!(
            "{shown} belongs to user {}, not to you ({me}): a host's key is its user's alone; \
             copy it as this user",
            meta.uid()
        ))
    } else if private && meta.mode() & 0o077 != 0 {
        Some(format!(
            "{shown} can be read by others (mode {:o}): whoever reads it joins the graph in its \
             host's name; `chmod 600 {shown}`, and make new keys if others may have copied it",
            meta.mode() & 0o777
        ))
    } else {
        None
    })
}

/// The rule itself, on what `stat` says of the folder and who asks: a real directory (not a
/// symlink), owned by root or by `me`, and sticky wherever others may write.
fn why_unsafe(is_dir: bool, owner: u32, mode: u32, me: u32) -> Option<String> {
    if !is_dir {
        return Some(
            "it is not a directory (a symlink or a file someone put there: remove it)".into(),
        );
    }
    if owner != 0 && owner != me {
        return Some(format!(
            "it belongs to user {owner}, who could remove or replace your files in it"
        ));
    }
    if mode & 0o022 != 0 && mode & 0o1000 == 0 {
        return Some(format!(
            "others may write in it (mode {:o}) but it is not sticky, so they could remove or \
             replace your files in it (`chmod +t` or `chmod go-w` it)",
            mode & 0o7777
        ));
    }
    None
}

/// The real user id of this process.
pub fn my_uid() -> u32 {
    // SAFETY: getuid has no preconditions and cannot fail.
    unsafe { libc::getuid() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_is_safe_only_if_no_other_user_can_swap_files_in_it() {
        // Ours or root's, private or sticky: safe.
        assert_eq!(why_unsafe(true, 1000, 0o40750, 1000), None);
        assert_eq!(why_unsafe(true, 0, 0o41777, 1000), None);
        assert_eq!(why_unsafe(true, 0, 0o40755, 0), None);
        // Another user's, whatever its mode.
        let other = why_unsafe(true, 1001, 0o40700, 1000).unwrap();
        assert!(other.contains("belongs to user 1001"), "{other}");
        // Writable by the group or others without the sticky bit: 0777 and 0770.
        let open = why_unsafe(true, 1000, 0o40777, 1000).unwrap();
        assert!(
            open.contains("mode 777") && open.contains("not sticky"),
            "{open}"
        );
        assert!(why_unsafe(true, 0, 0o40770, 0).is_some());
        // A symlink or a file in the folder's place.
        assert!(
            why_unsafe(false, 1000, 0o120777, 1000)
                .unwrap()
                .contains("not a directory")
        );
    }

    #[test]
    fn a_path_is_safe_only_if_every_folder_above_it_is() {
        use std::os::unix::fs::PermissionsExt;
        let top = std::env::temp_dir().join(format!("somnav-path-refusal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&top);
        let inner = top.join("a").join("b");
        std::fs::create_dir_all(&inner).unwrap();
        // Folders that do not exist yet below safe ones: safe (whoever makes them owns them).
        assert_eq!(path_refusal(&inner.join("c/d")).unwrap(), None);
        // A folder above open to all without the sticky bit: named.
        std::fs::set_permissions(top.join("a"), std::fs::Permissions::from_mode(0o777)).unwrap();
        let (at, why) = path_refusal(&inner.join("c")).unwrap().unwrap();
        assert_eq!(at, top.join("a"));
        assert!(why.contains("not sticky"), "{why}");
        std::fs::set_permissions(top.join("a"), std::fs::Permissions::from_mode(0o755)).unwrap();
        // The path itself a link: refused, though where it leads is safe.
        let link = top.join("link");
        std::os::unix::fs::symlink(&inner, &link).unwrap();
        let (at, why) = path_refusal(&link).unwrap().unwrap();
        assert_eq!(at, link);
        assert!(why.contains("not a directory"), "{why}");
        // A link above is followed: judged by the folders it leads through.
        assert_eq!(path_refusal(&link.join("c")).unwrap(), None);
        std::fs::set_permissions(&inner, std::fs::Permissions::from_mode(0o777)).unwrap();
        let (at, _) = path_refusal(&link.join("c")).unwrap().unwrap();
        assert_eq!(at, inner);
        std::fs::remove_dir_all(&top).unwrap();
    }

    #[test]
    fn a_file_that_decides_who_joins_is_trusted_only_if_no_other_user_can_change_or_read_it() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("somnav-file-refusal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let key = dir.join("key.pem");
        std::fs::write(&key, "k").unwrap();
        let mode = |m: u32| std::fs::set_permissions(&key, std::fs::Permissions::from_mode(m));
        mode(0o600).unwrap();
        assert_eq!(file_refusal(&key, true).unwrap(), None);
        // A certificate others may read, not write.
        mode(0o644).unwrap();
        assert_eq!(file_refusal(&key, false).unwrap(), None);
        let why = file_refusal(&key, true).unwrap().unwrap();
        assert!(why.contains("can be read by others (mode 644)") && why.contains("chmod 600"));
        mode(0o666).unwrap();
        let why = file_refusal(&key, false).unwrap().unwrap();
        assert!(why.contains("may be written by others (mode 666)"), "{why}");
        mode(0o600).unwrap();
        // A link in the file's place, though where it leads is fine.
        let link = dir.join("link.pem");
        std::os::unix::fs::symlink(&key, &link).unwrap();
        assert!(
            file_refusal(&link, true)
                .unwrap()
                .unwrap()
                .contains("not a regular file")
        );
        // Its folder open to all.
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        assert!(
            file_refusal(&key, true)
                .unwrap()
                .unwrap()
                .contains("not sticky")
        );
        std::fs::remove_dir_all(&dir).unwrap();
        // A file that is not there: the I/O error, as it is.
        assert!(file_refusal(&dir.join("gone.pem"), true).is_err());
    }

    #[test]
    fn a_real_folder_is_judged_by_its_stat_and_a_missing_one_is_no_refusal() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("somnav-shared-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        assert!(refusal(&dir).unwrap().unwrap().contains("not sticky"));
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o1777)).unwrap();
        assert_eq!(refusal(&dir).unwrap(), None);
        let link = dir.with_extension("link");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(&dir, &link).unwrap();
        assert!(refusal(&link).unwrap().unwrap().contains("not a directory"));
        std::fs::remove_file(&link).unwrap();
        std::fs::remove_dir(&dir).unwrap();
        assert_eq!(refusal(&dir).unwrap(), None);
    }
}
