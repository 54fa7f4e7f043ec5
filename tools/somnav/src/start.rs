//! What `somnav run` and `somnav replay` do before the graph starts: the command line and the
//! config resolved into the run's [`LaunchArgs`], every mistake refused (exit 2) before a
//! process starts, and what the run will own claimed until it ends.

use crate::claim::Claim;
use crate::cli::{FollowArg, PaceArg, RunOpts};
use crate::graph_config::{self, GraphConfig};
use crate::hosts::HostPart;
use crate::launch::LaunchArgs;
use crate::{plan, remote, replay_config, run};
use somnav_node::Role;
use somnav_node::args::Viewer;
use somnav_node::payload::BodyKind;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// `somnav run CONFIG`: the graph from its config, supervised until --steps or a stop; 2 if
/// it cannot start, 1 if the run failed.
pub fn run_graph(config: PathBuf, opts: RunOpts) -> ExitCode {
    let (out, resume, remote, no_record) =
        (opts.out.clone(), opts.resume, opts.remote, opts.no_record);
    let runs_dir = opts.runs_dir.clone();
    let (args, cfg) = match prepare(config, opts, false) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // Another host's launcher started this one over ssh: its output goes through a log.
    let as_part = match args.part.as_ref().filter(|_| remote) {
        Some(p) => {
            match remote::AsPart::begin(&runs_dir.join(&args.graph).join(format!("{}.log", p.name)))
            {
                Ok(a) => {
                    run::without_status_line();
                    Some(a)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            }
        }
        None => None,
    };
    // The plan, built once: what runs from here on, and what `somnav graph --json` prints.
    let plan = args.plan(&cfg);
    let code = claim_and_run(
        &plan,
        &args,
        &cfg,
        out.as_deref(),
        (resume, remote, no_record),
    );
    if let Some(a) = as_part {
        a.end();
    }
    code
}

/// Claims what the run owns, starts the other hosts' parts that this launcher starts (over
/// ssh: with the graph, seed, steps, and --resume and --no-record if given here), and runs
/// this one.
fn claim_and_run(
    plan: &plan::Plan,
    args: &LaunchArgs,
    cfg: &GraphConfig,
    out: Option<&Path>,
    (resume, remote, no_record): (bool, bool, bool),
) -> ExitCode {
    // The other hosts this one starts answer with this build and config, before anything
    // of the run is made.
    if let Some(p) = args.part.as_ref().filter(|_| !remote)
        && let Err(e) = remote::Remotes::check(&cfg.hosts, &p.name, &args.config)
    {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    // Held until the run ends: a second launcher with any of them is refused.
    let _claims = match claim_all(args, out) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut parts = match args.part.as_ref().filter(|_| !remote) {
        Some(p) => {
            let mut theirs = vec![
                "--graph".to_string(),
                args.graph.clone(),
                "--seed".into(),
                args.seed.to_string(),
            ];
            if let Some(n) = args.last_step {
                theirs.extend(["--steps".into(), n.to_string()]);
            }
            if resume {
                theirs.push("--resume".into());
            }
            if no_record {
                theirs.push("--no-record".into());
            }
            match remote::Remotes::start(&cfg.hosts, &p.name, &args.config, &theirs) {
                Ok(r) => Some(r),
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            }
        }
        None => None,
    };
    let written = plan_file(&args.state_dir);
    let json = plan.to_json();
    if let Err(e) = somnav_metrics::atomic_write(&written, |f| {
        use std::io::Write;
        f.write_all(json.as_bytes())
    }) {
        eprintln!("error: cannot write the plan: {e}");
        return ExitCode::from(2);
    }
    if let Some(r) = &args.record {
        eprintln!("somnav: recording to {}", r.display());
    }
    let ran = run::run(plan, args, out);
    let parts_ok = parts
        .as_mut()
        .is_none_or(|p| p.stop(!somnav_node::port::stop_requested()));
    match ran {
        Ok(()) if parts_ok => ExitCode::SUCCESS,
        Ok(()) => {
            eprintln!("error: a part of the graph on another host failed (its reason is above)");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// `somnav replay DIR`: writes the replay's config (`<runs-dir>/<graph>/replay.toml`) and
/// runs it.
pub fn replay(
    dir: &Path,
    (pace, follow): (PaceArg, FollowArg),
    learners: Option<&Path>,
    what_if: &[String],
    mut opts: RunOpts,
) -> ExitCode {
    use somnav_node::config::{Follow, Pace};
    let pace = match pace {
        PaceArg::Lockstep => Pace::Lockstep,
        PaceArg::Recorded => Pace::Recorded,
    };
    let follow = match follow {
        FollowArg::Graph => Follow::Graph,
        FollowArg::Log => Follow::Log,
    };
    if learners.is_some() && follow == Follow::Graph {
        eprintln!(
            "error: --learners needs --follow log: other learners than the recorded run's \
             cannot decide as it did, so they can only be trained from the log"
        );
        return ExitCode::from(2);
    }
    let what_if = match what_if
        .iter()
        .map(|a| replay_config::what_if(a))
        .collect::<Result<Vec<_>, String>>()
    {
        Ok(w) => w,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let how = replay_config::How {
        pace,
        follow,
        learners,
        what_if: &what_if,
    };
    let (text, meta) = match replay_config::config_for(dir, &how) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let graph = opts.graph.clone().unwrap_or_else(|| unguessable("replay"));
    let folder = opts.runs_dir.join(&graph);
    let config = folder.join("replay.toml");
    if !what_if.is_empty()
        && let Err(e) = GraphConfig::from_text(&text, &config)
    {
        // The what-if's changes are checked with the recorded schedule, as a config's are.
        eprintln!("error: --set: {}", e.message);
        return ExitCode::from(2);
    }
    if let Err(e) = std::fs::create_dir_all(&folder)
        .and_then(|_| somnav_node::new_file::write_whole(&config, text.as_bytes()))
    {
        eprintln!("error: cannot write {} ({e})", config.display());
        return ExitCode::from(2);
    }
    eprintln!(
        "somnav: replaying {} (graph '{}', seed {}) with {}",
        dir.display(),
        meta.graph,
        meta.seed,
        config.display()
    );
    opts.graph = Some(graph);
    opts.seed = opts.seed.or(Some(meta.seed));
    run_graph(config, opts)
}

/// A graph name of its own for a launch that names none: the pid, and 24 random bits, so no
/// other user can take it first (its lock, or its services in a shared iceoryx2 root).
fn unguessable(prefix: &str) -> String {
    use std::hash::{BuildHasher, Hasher};
    // Each RandomState is keyed from the OS's randomness.
    let bits = std::collections::hash_map::RandomState::new()
        .build_hasher()
        .finish();
    format!("{prefix}{}-{:06x}", std::process::id(), bits & 0xff_ffff)
}

/// Where a run writes its plan: `plan.json` in its state folder.
pub fn plan_file(state_dir: &Path) -> PathBuf {
    state_dir.join(somnav_node::checkpoint::PLAN_FILE)
}

/// The run's launch arguments and its checked config, or why it cannot start: what
/// `somnav run` builds its plan from, and `somnav graph` too, with the same options (a graph
/// named by none is `<graph>` there if `placeholder`, else a name of its own). Starts
/// nothing and writes nothing.
pub fn prepare(
    config: PathBuf,
    opts: RunOpts,
    placeholder: bool,
) -> Result<(LaunchArgs, GraphConfig), String> {
    let cfg = GraphConfig::load(&config).map_err(|e| e.to_string())?;
    // Every process is told it in its node: refused here, before anything starts.
    let close_grace = somnav_node::port::close_grace()?;
    warn_if_not_as_recorded(&cfg, &config);
    cfg.check_zenoh_configs(&config)
        .map_err(|e| e.to_string())?;
    let part = host_part(&cfg, opts.host.as_deref(), &config)?;
    let named = opts
        .graph
        .clone()
        .or_else(|| cfg.name.as_ref().map(|n| n.get_ref().clone()));
    let graph = match named {
        Some(g) => {
            graph_config::graph_name(&g).map_err(|e| format!("--graph: {e}"))?;
            g
        }
        None if placeholder => "<graph>".into(),
        None => unguessable("g"),
    };
    let (record, viewer) = recording(&opts, part.as_ref(), &graph)?;
    // The launcher's own place, as its processes' nodes will say it: its host (every event
    // names it) and the host's iceoryx2 domain, else the one the environment names.
    let iceoryx2_config = part
        .as_ref()
        .and_then(|p| p.spec.iceoryx2_config.clone())
        .or_else(|| std::env::var_os(somnav_node::port::ICEORYX2_CONFIG_ENV).map(PathBuf::from))
        .map(|c| std::path::absolute(&c).unwrap_or(c));
    // Read once, here: the nodes carry its text, so the run does not depend on the file.
    let iceoryx2 = iceoryx2_config
        .as_deref()
        .map(somnav_node::port::Domain::read)
        .transpose()?;
    somnav_node::port::set_site(somnav_node::port::Site {
        host: part.as_ref().map(|p| p.name.clone()).unwrap_or_default(),
        iceoryx2: iceoryx2.clone(),
        close_grace,
    })
    .map_err(|e| e.to_string())?;
    // The iceoryx2 domain this graph's processes will use, its folders checked: refused here,
    // before anything starts (every process checks it again as it opens its node).
    somnav_node::port::domain().map_err(|e| e.to_string())?;
    let tables = plan::tables(&cfg.source, &config).map_err(|e| e.to_string())?;
    let raw = raw_here(&opts, &cfg, part.as_ref())?;
    let pause = pauses(opts.pause_at, opts.pause_until)?;
    for (at, _) in &pause {
        pausable(&cfg, part.as_ref(), *at, opts.steps)
            .map_err(|e| format!("--pause-at {at}: {e}"))?;
    }
    let args = LaunchArgs {
        raw,
        state_dir: opts
            .state_dir
            .unwrap_or_else(|| opts.runs_dir.join(&graph).join("state")),
        config,
        graph,
        seed: opts.seed.unwrap_or(cfg.seed),
        record: record.map(|r| std::path::absolute(&r).unwrap_or(r)),
        viewer,
        last_step: opts.steps,
        pause,
        part,
        externals: cfg.externals(),
        progress: true,
        affinity: cfg.ipc.affinity,
        tables,
        source: cfg.source.clone(),
        resume: opts.resume,
        out: opts.out.clone(),
        iceoryx2,
        close_grace_s: (close_grace != somnav_node::port::DEFAULT_CLOSE_GRACE)
            .then_some(close_grace.as_secs()),
    };
    Ok((args, cfg))
}

/// The raw recording this launcher makes (`--raw`, else `[record] raw`): on a graph on
/// several hosts, the host that runs the logger records every topic of every host (the
/// bridges carry them); `--raw` on another host is refused, naming that host.
fn raw_here(
    opts: &RunOpts,
    cfg: &GraphConfig,
    part: Option<&HostPart>,
) -> Result<Option<PathBuf>, String> {
    let raw = opts
        .raw
        .clone()
        .or_else(|| cfg.record.raw.as_ref().map(|r| r.get_ref().clone()));
    match part {
        Some(p) if !p.runs(Role::LOGGER) => {
            if opts.raw.is_some() {
                let at = cfg
                    .hosts
                    .iter()
                    .find(|(_, h)| h.runs.get_ref().iter().any(|r| r.get_ref() == "logger"))
                    .map_or("(none: no host runs the logger)".to_string(), |(n, _)| {
                        format!("'{n}'")
                    });
                return Err(format!(
                    "host '{}' does not run the logger, so it cannot record raw; the raw \
                     recording of every host is made on host {at}: pass --raw there",
                    p.name
                ));
            }
            Ok(None)
        }
        _ => Ok(raw),
    }
}

/// Where the run records and the viewer it streams to; an error if this
/// host is asked to record but does not run the logger.
fn recording(
    opts: &RunOpts,
    part: Option<&HostPart>,
    graph: &str,
) -> Result<(Option<PathBuf>, Option<Viewer>), String> {
    // A host without the logger records nothing; asking it to is a mistake.
    let records_here = part.is_none_or(|p| p.runs(Role::LOGGER));
    if !records_here && (opts.record.is_some() || opts.connect.is_some() || opts.spawn) {
        return Err(format!(
            "host '{}' does not run the logger, so it cannot record or stream; pass --record \
             / --connect / --spawn on the host whose runs has \"logger\"",
            opts.host.as_deref().unwrap_or_default()
        ));
    }
    let record = (!opts.no_record && records_here).then(|| {
        opts.record
            .clone()
            .unwrap_or_else(|| opts.runs_dir.join(graph).join("run.rrd"))
    });
    // A FIFO, a device or a folder in the recording's place would block or break the logger.
    if let Some(r) = &record
        && let Ok(m) = std::fs::metadata(r)
        && !m.is_file()
    {
        return Err(format!(
            "--record {}: it is not a regular file (a folder, a FIFO or a device); name a \
             .rrd file to write",
            r.display()
        ));
    }
    let viewer = match (&opts.connect, opts.spawn) {
        (Some(url), _) => Some(Viewer::Connect(url.clone())),
        (None, true) => Some(Viewer::Spawn),
        (None, false) => None,
    };
    Ok((record, viewer))
}

/// A replay's config edited by hand decides otherwise than the recorded run: said before the
/// run, with the command that re-simulates exactly.
fn warn_if_not_as_recorded(cfg: &GraphConfig, config: &Path) {
    let Some(r) = cfg.replay.as_ref().filter(|_| cfg.body == BodyKind::REPLAY) else {
        return;
    };
    if r.get_ref().follows_log() {
        return;
    }
    let differ = replay_config::differs(&cfg.source, config, &r.get_ref().raw);
    if !differ.is_empty() {
        eprintln!(
            "somnav: warning: {} differs from the recorded run's config ({}) in [{}]: the graph \
             will not decide as it did (to re-simulate exactly, `somnav replay {}`)",
            config.display(),
            r.get_ref()
                .raw
                .join(somnav_node::raw::CONFIG_COPY)
                .display(),
            differ.join("], ["),
            r.get_ref().raw.display()
        );
    }
}

/// The run's pauses, each `--pause-at` with the `--pause-until` given in the same place, in
/// step order; refused when the two counts differ or two pauses share a step.
fn pauses(at: Vec<u64>, until: Vec<PathBuf>) -> Result<Vec<(u64, PathBuf)>, String> {
    if at.len() != until.len() {
        return Err(format!(
            "{} --pause-at but {} --pause-until: give each pause its step and its file",
            at.len(),
            until.len()
        ));
    }
    let mut p: Vec<_> = at.into_iter().zip(until).collect();
    p.sort_by_key(|(s, _)| *s);
    if let Some(w) = p.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(format!(
            "--pause-at {} is given twice; one pause per step",
            w[0].0
        ));
    }
    Ok(p)
}

/// Why this graph cannot pause at step `at`: the pause holds our simulator, run here.
fn pausable(
    cfg: &GraphConfig,
    part: Option<&HostPart>,
    at: u64,
    steps: Option<u64>,
) -> Result<(), String> {
    if cfg.body != BodyKind::SIM || cfg.externals().contains_key(BodyKind::SIM.name()) {
        return Err(format!(
            "the pause holds the simulator, and this graph's body is {}",
            cfg.body.name()
        ));
    }
    if part.is_some_and(|p| !p.runs(Role::BODY)) {
        return Err(
            "this host does not run the body; pause the graph on the host that does".into(),
        );
    }
    match steps {
        Some(last) if at > last => {
            Err(format!("step {at} is past the run's last (--steps {last})"))
        }
        _ if at == 0 => Err("steps count from 1".into()),
        _ => Ok(()),
    }
}

/// This machine's part of the graph: `None` for a graph on one machine; for one on several,
/// the `[hosts.<host>]` table `--host` names (an error without it, or with it on one machine).
fn host_part(
    cfg: &GraphConfig,
    host: Option<&str>,
    config: &Path,
) -> Result<Option<HostPart>, String> {
    match (host, cfg.hosts.is_empty()) {
        (None, true) => Ok(None),
        (Some(h), true) => Err(format!(
            "--host {h}: {} names no [hosts]; it runs on one machine, without --host",
            config.display()
        )),
        (None, false) if remote::local_host(&cfg.hosts).is_none() => Err(format!(
            "{} runs on the hosts {}: say which this machine is with --host NAME (or give \
             the others `ssh = \"user@machine\"`: this machine is then the one without)",
            config.display(),
            cfg.hosts.keys().cloned().collect::<Vec<_>>().join(", ")
        )),
        (h, false) => {
            let h = h.or(remote::local_host(&cfg.hosts)).unwrap_or_default();
            let part = HostPart::of(&cfg.hosts, h)?;
            cfg.host_files_here(h, config).map_err(|e| e.to_string())?;
            cfg.host_keys(h, config).map_err(|e| e.to_string())?;
            let links = crate::hosts::insecure_links(&cfg.hosts, Some(h));
            for w in links
                .iter()
                .chain(&crate::hosts::unheard_connects(&cfg.hosts, Some(h)))
            {
                eprintln!("{w}");
            }
            Ok(Some(part))
        }
    }
}

/// Claims what the run will own: its graph name, state folder, recording, raw recording and
/// `--out` folder.
fn claim_all(args: &LaunchArgs, out: Option<&Path>) -> Result<Vec<Claim>, String> {
    // Two hosts of one graph may share a machine (two iceoryx2 domains): each claims its part.
    let name = match &args.part {
        Some(p) => format!("{}@{}", args.graph, p.name),
        None => args.graph.clone(),
    };
    let mut claims = vec![Claim::graph(&name).map_err(|e| e.to_string())?];
    let mut claim = |path: &Path, what: &str| -> Result<(), String> {
        std::fs::create_dir_all(path)
            .map_err(|e| format!("cannot create {what} {}: {e}", path.display()))?;
        claims.push(Claim::path(path, what).map_err(|e| e.to_string())?);
        Ok(())
    };
    claim(&args.state_dir, "the state folder")?;
    if let Some(r) = &args.raw {
        graph_config::raw_folder(r).map_err(|m| format!("the raw folder: {m}"))?;
        claim(r, "the raw recording")?;
    }
    if let Some(o) = out {
        claim(o, "the --out folder")?;
    }
    if let Some(r) = &args.record {
        if let Some(dir) = r.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create {} for the recording: {e}", dir.display()))?;
        }
        claims.push(Claim::path(r, "the recording").map_err(|e| e.to_string())?);
    }
    Ok(claims)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_default_graph_name_is_a_name_and_not_the_same_twice() {
        let (a, b) = (unguessable("g"), unguessable("g"));
        assert_ne!(a, b);
        let pid = std::process::id().to_string();
        let suffix = a.strip_prefix(&format!("g{pid}-")).unwrap();
        assert!(
            suffix.len() == 6 && suffix.chars().all(|c| c.is_ascii_hexdigit()),
            "{a}"
        );
        assert_eq!(graph_config::graph_name(&a), Ok(()));
    }

    #[test]
    fn pauses_pair_each_step_with_its_file_in_step_order() {
        let p = pauses(vec![2500, 1000], vec!["b".into(), "a".into()]).unwrap();
        assert_eq!(p, [(1000, "a".into()), (2500, "b".into())]);
        assert_eq!(pauses(vec![], vec![]), Ok(vec![]));
        let e = pauses(vec![1000, 2500], vec!["a".into()]).unwrap_err();
        assert!(e.contains("2 --pause-at but 1 --pause-until"), "{e}");
        let e = pauses(vec![1000, 1000], vec!["a".into(), "b".into()]).unwrap_err();
        assert!(e.contains("--pause-at 1000 is given twice"), "{e}");
    }
}
