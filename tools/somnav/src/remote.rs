//! Other hosts' parts started from one terminal: for each `[hosts.<name>] ssh = "user@machine"`
//! the launcher checks over the system's OpenSSH client that the machine's `somnav` is this
//! build (version, payload layout) with this config, starts `somnav run CONFIG --host NAME
//! --remote` there, prints its output line by line prefixed `[name]`, and stops it by closing
//! its stdin — at Ctrl-C, at the run's end, or because this launcher died (ssh dies with it,
//! and the session's end closes the remote stdin just the same).

use crate::hosts::HostSpec;
use std::collections::BTreeMap;
use std::io::{BufRead, Read};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long the parts get to end by themselves after this launcher's run ended (they run to
/// the same `--steps`), before they are asked to stop.
const OWN_END: Duration = Duration::from_secs(10);

/// How long a part asked to stop gets before its ssh is killed (it takes ~1 s: its processes
/// finish their step, its logger closes the recording; a loaded machine takes longer).
const STOP: Duration = Duration::from_secs(10);

/// The host this machine is when `--host` is not given: the only one without `ssh` (the
/// others are started from it), if there is exactly one.
pub fn local_host(hosts: &BTreeMap<String, HostSpec>) -> Option<&str> {
    let mut here = hosts.iter().filter(|(_, h)| h.ssh.is_none());
    match (here.next(), here.next()) {
        (Some((name, _)), None) => Some(name),
        _ => None,
    }
}

/// What `somnav version --config CONFIG` prints, and what another host's must print for its
/// part to be started: the build, its payload layout, and a digest of the config's bytes.
pub fn version_line(config: Option<&Path>) -> Result<String, String> {
    let mut line = format!(
        "somnav {}, payload layout {}",
        env!("CARGO_PKG_VERSION"),
        somnav_node::payload::LAYOUT_VERSION
    );
    if let Some(c) = config {
        let text = somnav_interfaces::limits::read_text(c, "graph config", "name the config")
            .map_err(|e| e.to_string())?;
        line.push_str(&format!(", config {:016x}", fnv1a(text.as_bytes())));
    }
    Ok(line)
}

/// FNV-1a, 64 bits: enough to tell two copies of a config apart (not a defence: the keys
/// are).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// `s` quoted for the remote's POSIX shell.
pub fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The shell command that runs `somnav ARGS` in the host's `dir` on its machine.
fn remote_command(spec: &HostSpec, args: &[String]) -> String {
    let words: Vec<String> = args.iter().map(|a| quote(a)).collect();
    let cd = spec
        .dir
        .as_ref()
        .map(|d| format!("cd {} && ", quote(d.get_ref())))
        .unwrap_or_default();
    format!("{cd}exec somnav {}", words.join(" "))
}

/// ssh to the host's target, without a terminal, never asking for a password (it would
/// wait on a terminal nobody watches), noticing a dead network within ~6 s.
fn ssh(spec: &HostSpec, command: &str) -> Command {
    let target = spec
        .ssh
        .as_ref()
        .map(|t| t.get_ref().as_str())
        .unwrap_or("");
    let mut c = Command::new("ssh");
    c.args(["-T", "-o", "BatchMode=yes", "-o", "ServerAliveInterval=2"])
        .args(["-o", "ServerAliveCountMax=3", "--", target, command]);
    c
}

/// Checks that host `name`'s machine answers over ssh with this very build and config:
/// refused, with both named, if not.
pub fn preflight(name: &str, spec: &HostSpec, config: &Path) -> Result<(), String> {
    let target = spec
        .ssh
        .as_ref()
        .map(|t| t.get_ref().as_str())
        .unwrap_or("");
    let here = version_line(Some(config))?;
    let conf = config.to_string_lossy().into_owned();
    let mut cmd = ssh(
        spec,
        &remote_command(spec, &["version".into(), "--config".into(), conf.clone()]),
    );
    let child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            format!(
                "cannot run ssh for host '{name}' ({e}): install the OpenSSH client \
                 (openssh-client)"
            )
        })?;
    let out = within(child, PREFLIGHT).ok_or_else(|| {
        format!(
            "host '{name}' ({target}) did not answer over ssh within {} s (a name that does not \
             resolve, a machine that is off or unreachable): `ssh {target} true` must log in \
             without a password",
            PREFLIGHT.as_secs()
        )
    })?;
    let said = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let err = String::from_utf8_lossy(&out.stderr).trim().to_string();
    match out.status.code() {
        Some(0) if said == here => Ok(()),
        Some(0)
            if said.rsplit_once(", config ").map(|(b, _)| b)
                == here.rsplit_once(", config ").map(|(b, _)| b) =>
        {
            Err(format!(
                "host '{name}' ({target}) holds another {conf}: copy this machine's there (both \
             must be the same file; `{said}` there, `{here}` here)"
            ))
        }
        Some(0) => Err(format!(
            "host '{name}' ({target}) runs `{said}`, this machine `{here}`: install the same \
             somnav on both (`cargo install --path tools/somnav` from one commit)"
        )),
        Some(255) => Err(format!(
            "cannot reach host '{name}' over ssh ({target}): {err}; `ssh {target} true` must \
             log in without a password (a key in ssh-agent or ~/.ssh/config)"
        )),
        Some(127) => Err(format!(
            "host '{name}' ({target}) has no somnav on the PATH of an ssh session: install it \
             there (`cargo install --path tools/somnav`, then ~/.cargo/bin on that PATH) ({err})"
        )),
        _ => Err(format!(
            "host '{name}' ({target}) cannot check its part ({}): {err}{said}",
            out.status
        )),
    }
}

/// How long the check of another host's part may take over ssh (a log-in and `somnav
/// version`), a name lookup that never answers included.
const PREFLIGHT: Duration = Duration::from_secs(30);

/// The output of `child` if it ends within `limit`; killed and `None` if not.
fn within(mut child: Child, limit: Duration) -> Option<std::process::Output> {
    let until = Instant::now() + limit;
    loop {
        match child.try_wait() {
            Ok(Some(_)) => return child.wait_with_output().ok(),
            Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
        }
    }
}

/// The hosts other than `here` whose parts this launcher starts.
fn theirs<'a>(
    hosts: &'a BTreeMap<String, HostSpec>,
    here: &str,
) -> Vec<(&'a String, &'a HostSpec)> {
    hosts
        .iter()
        .filter(|(n, h)| n.as_str() != here && h.ssh.is_some())
        .collect()
}

/// Another host's part, running over ssh.
pub struct Remote {
    name: String,
    child: Child,
    /// Closed to stop the part.
    stdin: Arc<Mutex<Option<ChildStdin>>>,
    forwarders: Vec<JoinHandle<()>>,
}

/// Every part this launcher started, and the watch that stops them at a stop of this one.
pub struct Remotes {
    parts: Vec<Remote>,
    watch: Option<JoinHandle<()>>,
    done: Arc<std::sync::atomic::AtomicBool>,
    /// A part ended while this launcher's run went on (even with exit 0): the run failed.
    early: Arc<std::sync::atomic::AtomicBool>,
}

/// How long a part that ended well may precede this launcher's own end (both end at the
/// run's last step, a moment apart) before its end stops the run: a part that ended before
/// it joined had left the robot waiting at step 0 for good.
const ENDED_BEFORE: Duration = Duration::from_secs(5);

/// Starts host `name`'s part: `somnav run CONFIG --host NAME --remote` plus `args` (graph,
/// seed, steps), its stdout and stderr printed here line by line as `[name] …`.
fn start(name: &str, spec: &HostSpec, config: &Path, args: &[String]) -> Result<Remote, String> {
    let mut words = vec![
        "run".to_string(),
        config.to_string_lossy().into_owned(),
        "--host".into(),
        name.into(),
        "--remote".into(),
    ];
    words.extend_from_slice(args);
    let mut cmd = ssh(spec, &remote_command(spec, &words));
    cmd.stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // Its own group: a Ctrl-C on the terminal reaches this launcher, which stops the part
    // through its stdin, in order; and ssh dies with this launcher.
    crate::placement::as_child(&mut cmd, crate::placement::Group::Own, 0, None);
    let mut child = cmd
        .spawn()
        .map_err(|e| format!("cannot start ssh for host '{name}': {e}"))?;
    let mut forwarders = Vec::new();
    let out = child
        .stdout
        .take()
        .map(|o| Box::new(o) as Box<dyn Read + Send>);
    let err = child
        .stderr
        .take()
        .map(|e| Box::new(e) as Box<dyn Read + Send>);
    for stream in [out, err].into_iter().flatten() {
        let prefix = format!("[{name}] ");
        forwarders.push(std::thread::spawn(move || forward(stream, &prefix)));
    }
    Ok(Remote {
        name: name.to_string(),
        stdin: Arc::new(Mutex::new(child.stdin.take())),
        child,
        forwarders,
    })
}

/// Prints each line of `stream` (a `\r` ends one too: a progress line) on stderr after
/// `prefix`, until it ends.
fn forward(stream: Box<dyn Read + Send>, prefix: &str) {
    let mut r = std::io::BufReader::new(stream);
    let mut line = Vec::new();
    loop {
        line.clear();
        match r.read_until(b'\n', &mut line) {
            Ok(0) | Err(_) => return,
            Ok(_) => {
                let text = String::from_utf8_lossy(&line);
                for l in text.split(['\n', '\r']).filter(|l| !l.trim().is_empty()) {
                    eprintln!("{prefix}{l}");
                }
            }
        }
    }
}

impl Remotes {
    /// Checks every other host's part that has `ssh` ([`preflight`]), before anything of
    /// the run is made.
    pub fn check(
        hosts: &BTreeMap<String, HostSpec>,
        here: &str,
        config: &Path,
    ) -> Result<(), String> {
        for (name, spec) in theirs(hosts, here) {
            preflight(name, spec, config)?;
        }
        Ok(())
    }

    /// Starts every other host's part that has `ssh` (checked by [`Remotes::check`]).
    pub fn start(
        hosts: &BTreeMap<String, HostSpec>,
        here: &str,
        config: &Path,
        args: &[String],
    ) -> Result<Remotes, String> {
        let theirs = theirs(hosts, here);
        let mut parts = Vec::new();
        for (name, spec) in theirs {
            match start(name, spec, config, args) {
                Ok(p) => {
                    eprintln!(
                        "somnav: started host '{name}' over ssh ({})",
                        spec.ssh
                            .as_ref()
                            .map(|t| t.get_ref().as_str())
                            .unwrap_or("")
                    );
                    parts.push(p);
                }
                Err(e) => {
                    let mut started = Remotes::of(parts);
                    started.stop(false);
                    return Err(e);
                }
            }
        }
        Ok(Remotes::of(parts))
    }

    /// The parts, watched: at a stop of this launcher (Ctrl-C) their stdins are closed at
    /// once; a part that fails while this one runs stops this one.
    fn of(parts: Vec<Remote>) -> Remotes {
        let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stdins: Vec<_> = parts
            .iter()
            .map(|p| (p.name.clone(), p.stdin.clone()))
            .collect();
        let pids: Vec<u32> = parts.iter().map(|p| p.child.id()).collect();
        let d = done.clone();
        let early = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let e = early.clone();
        let watch = (!parts.is_empty()).then(|| {
            std::thread::spawn(move || {
                use std::sync::atomic::Ordering;
                let mut ended_well: Vec<Option<Instant>> = vec![None; pids.len()];
                while !d.load(Ordering::SeqCst) {
                    if somnav_node::port::stop_requested() {
                        for (_, s) in &stdins {
                            s.lock().map(|mut s| s.take()).ok();
                        }
                        return;
                    }
                    for (i, ((name, _), &pid)) in stdins.iter().zip(&pids).enumerate() {
                        let why = match exited(pid) {
                            Some(Ok(())) => {
                                let since = *ended_well[i].get_or_insert_with(Instant::now);
                                (since.elapsed() >= ENDED_BEFORE).then(|| {
                                    format!(
                                        "ended (exit status 0) {} s before this run did",
                                        ENDED_BEFORE.as_secs()
                                    )
                                })
                            }
                            Some(Err(status)) => Some(format!("ended ({status})")),
                            None => None,
                        };
                        if let Some(why) = why
                            && !e.swap(true, Ordering::SeqCst)
                        {
                            eprintln!(
                                "somnav: host '{name}''s part {why}: the graph cannot go on \
                                 without it; stopping"
                            );
                            somnav_node::port::request_stop();
                        }
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
            })
        });
        Remotes {
            parts,
            watch,
            done,
            early,
        }
    }

    /// Ends every part: after this launcher's run ended by itself, `own_end` lets them end
    /// by themselves first; then their stdins are closed, and ssh killed past [`STOP`].
    /// Whether every part ended well (the reason of each that did not is said).
    pub fn stop(&mut self, own_end: bool) -> bool {
        self.done.store(true, std::sync::atomic::Ordering::SeqCst);
        if let Some(w) = self.watch.take() {
            let _ = w.join();
        }
        let mut ok = true;
        for p in &mut self.parts {
            let status = end(p, own_end);
            for f in p.forwarders.drain(..) {
                let _ = f.join();
            }
            match status {
                Some(s) if s.success() => {}
                Some(s) => {
                    eprintln!("somnav: host '{}''s part ended with {s}", p.name);
                    ok = false;
                }
                None => {
                    eprintln!(
                        "somnav: host '{}''s part did not stop within {} s of its stop; its \
                         ssh was killed (the part stops as its session ends)",
                        p.name,
                        STOP.as_secs()
                    );
                    ok = false;
                }
            }
        }
        self.parts.clear();
        ok && !self.early.load(std::sync::atomic::Ordering::SeqCst)
    }
}

impl Drop for Remotes {
    fn drop(&mut self) {
        if !self.parts.is_empty() {
            self.stop(false);
        }
    }
}

/// Waits for part `p` to end (first by itself for [`OWN_END`] if `own_end`), closing its
/// stdin and then killing its ssh; its status, `None` if it had to be killed.
fn end(p: &mut Remote, own_end: bool) -> Option<ExitStatus> {
    let wait = |child: &mut Child, limit: Duration| {
        let until = Instant::now() + limit;
        loop {
            match child.try_wait() {
                Ok(Some(s)) => return Some(s),
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(20)),
                _ => return None,
            }
        }
    };
    if own_end && let Some(s) = wait(&mut p.child, OWN_END) {
        return Some(s);
    }
    p.stdin.lock().map(|mut s| s.take()).ok();
    if let Some(s) = wait(&mut p.child, STOP) {
        return Some(s);
    }
    let _ = p.child.kill();
    let _ = p.child.wait();
    None
}

/// Whether child `pid` has exited: `Ok` if well, else its status (read without reaping it).
fn exited(pid: u32) -> Option<Result<(), String>> {
    let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
    // SAFETY: waitid with WNOWAIT only reads the child's state into `info`.
    let r = unsafe {
        libc::waitid(
            libc::P_PID,
            pid,
            &mut info,
            libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
        )
    };
    // SAFETY: si_pid and si_status are set by waitid for an exited child.
    let (who, code) = unsafe { (info.si_pid(), info.si_status()) };
    if r != 0 || who == 0 {
        return None;
    }
    match info.si_code {
        libc::CLD_EXITED if code == 0 => Some(Ok(())),
        libc::CLD_EXITED => Some(Err(format!("exit status {code}"))),
        _ => Some(Err(format!("ssh killed by signal {code}"))),
    }
}

/// This launcher as another host's part (`--remote`): its output (and its processes') goes
/// to `log` and is copied from there to the ssh session while the session takes it, so a
/// dropped session breaks no process's stderr; the session's end (stdin closed) stops the
/// part as Ctrl-C would.
pub struct AsPart {
    follower: Option<JoinHandle<()>>,
    finished: Arc<std::sync::atomic::AtomicBool>,
}

impl AsPart {
    /// Moves stdout and stderr onto `log` (made new), follows it onto the session's stderr,
    /// and watches stdin.
    pub fn begin(log: &Path) -> Result<AsPart, String> {
        use std::os::fd::AsRawFd;
        use std::os::unix::fs::OpenOptionsExt;
        if let Some(d) = log.parent() {
            std::fs::create_dir_all(d)
                .map_err(|e| format!("cannot make {} for the part's log: {e}", d.display()))?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(true)
            .write(true)
            .custom_flags(libc::O_NOFOLLOW)
            .open(log)
            .map_err(|e| format!("cannot write the part's log {} ({e})", log.display()))?;
        let reader = std::fs::File::open(log)
            .map_err(|e| format!("cannot read the part's log {} ({e})", log.display()))?;
        // SAFETY: dup and dup2 on descriptors this process owns; the session's stderr is kept
        // as `session` for the follower.
        let session = unsafe { libc::dup(2) };
        if session < 0 {
            return Err(format!(
                "cannot keep the session's stderr: {}",
                std::io::Error::last_os_error()
            ));
        }
        unsafe {
            libc::dup2(file.as_raw_fd(), 1);
            libc::dup2(file.as_raw_fd(), 2);
        }
        // SAFETY: `session` is ours alone from here.
        let session: std::fs::File = unsafe { std::os::fd::FromRawFd::from_raw_fd(session) };
        let finished = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let f = finished.clone();
        let follower = std::thread::spawn(move || follow(reader, session, &f));
        std::thread::spawn(|| {
            let mut buf = [0u8; 256];
            let mut stdin = std::io::stdin();
            while matches!(stdin.read(&mut buf), Ok(n) if n > 0) {}
            somnav_node::port::request_stop();
        });
        Ok(AsPart {
            follower: Some(follower),
            finished,
        })
    }

    /// Copies what is left of the log to the session (1 s at most: it may be gone).
    pub fn end(mut self) {
        self.finished
            .store(true, std::sync::atomic::Ordering::SeqCst);
        let until = Instant::now() + Duration::from_secs(1);
        if let Some(f) = self.follower.take() {
            while !f.is_finished() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
}

/// Copies `log` onto `session` as it grows, until `finished` and all of it is copied, or the
/// session is gone.
fn follow(
    mut log: std::fs::File,
    mut session: std::fs::File,
    finished: &std::sync::atomic::AtomicBool,
) {
    use std::io::Write;
    let mut buf = vec![0u8; 64 << 10];
    loop {
        let last = finished.load(std::sync::atomic::Ordering::SeqCst);
        match log.read(&mut buf) {
            Ok(0) if last => return,
            Ok(0) => std::thread::sleep(Duration::from_millis(20)),
            Ok(n) => {
                if session.write_all(&buf[..n]).is_err() {
                    return;
                }
            }
            Err(_) => return,
        }
    }
}

#[cfg(test)]
mod tests;
