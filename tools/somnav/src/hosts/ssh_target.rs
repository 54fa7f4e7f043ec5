//! The `ssh` and `dir` of a host table (the `remote` module starts the part with them): checked
//! at their line, so no value reaches the ssh command line as an option or as shell code.

use super::{HostSpec, SplitError};

/// The longest ssh target: a user name of 32 characters, `@`, a host name of 253.
const SSH_TARGET_MAX: usize = 32 + 1 + 253;

/// Checks a host table's `ssh` and `dir`: a target ssh takes as a host, not as an option,
/// and a folder without what a shell would read as code (both are quoted, and checked).
pub fn check_target(host: &str, h: &HostSpec) -> Result<(), SplitError> {
    if let Some(t) = &h.ssh {
        let v = t.get_ref();
        let fine = |c: char| c.is_ascii_alphanumeric() || "@._-:[]".contains(c);
        // A user name (32) and a host name (253) at most, as ssh itself takes them.
        if v.len() > SSH_TARGET_MAX {
            return Err((
                format!(
                    "hosts.{host}.ssh: a target of {} characters; an ssh target is user@machine, \
                     at most {SSH_TARGET_MAX} characters",
                    v.len()
                ),
                Some(t.span().start),
            ));
        }
        if v.is_empty() || v.starts_with('-') || !v.chars().all(fine) {
            return Err((
                format!(
                    "hosts.{host}.ssh = {v:?}: not an ssh target; write user@machine (letters, \
                     digits and . _ - : [ ] @, not starting with '-'), or an alias of \
                     ~/.ssh/config"
                ),
                Some(t.span().start),
            ));
        }
    }
    if let Some(d) = &h.dir {
        let v = d.get_ref();
        if h.ssh.is_none() {
            return Err((
                format!(
                    "hosts.{host}.dir: the folder the part runs in over ssh, and the host has no \
                     ssh; add ssh = \"user@machine\" or remove dir"
                ),
                Some(d.span().start),
            ));
        }
        if v.is_empty() || v.starts_with('-') || v.chars().any(|c| c.is_control()) {
            return Err((
                format!(
                    "hosts.{host}.dir = {v:?}: not a folder path (empty, starting with '-', or \
                     with control characters)"
                ),
                Some(d.span().start),
            ));
        }
    }
    Ok(())
}
