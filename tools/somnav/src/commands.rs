//! The subcommands that look at a config or a recording and start nothing: `somnav check`,
//! `graph`, `layout` and `raw`. Each prints its answer and says by its exit code whether it
//! holds (0), or why not (2: the input is no config or no recording).

use crate::cli::{KeysCommand, RawCommand, RunOpts};
use crate::graph_config::GraphConfig;
use crate::{graph_view, hosts, raw_info};
use std::path::Path;
use std::process::ExitCode;

/// `somnav check CONFIG`: 0 and one line per node of the plan if it can run, 2 and the
/// reason (file:line, the fix) if not.
pub fn check(config: &Path) -> ExitCode {
    let cfg = match GraphConfig::load(config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if cfg.hosts.is_empty() {
        println!(
            "{}: ok; its plan (somnav graph {} --json: all of it):",
            config.display(),
            config.display()
        );
        match crate::start::prepare(config.to_path_buf(), RunOpts::default(), true) {
            Ok((args, cfg)) => {
                for n in args.plan(&cfg).nodes {
                    println!("  {}", n.line());
                }
            }
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        }
    } else {
        // Each host's keys are on its own machine: those here are checked, the others named.
        let mut elsewhere = Vec::new();
        for (host, h) in &cfg.hosts {
            match &h.keys {
                Some(k) if k.get_ref().join(host).exists() => {
                    if let Err(e) = cfg.host_keys(host, config) {
                        eprintln!("error: {e}");
                        return ExitCode::from(2);
                    }
                }
                Some(_) => elsewhere.push(host.as_str()),
                None => {}
            }
        }
        // Each user's Zenoh config read by Zenoh itself, and judged closed to strangers.
        if let Err(e) = cfg.check_zenoh_configs(config) {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
        let links = hosts::insecure_links(&cfg.hosts, None);
        for w in links
            .iter()
            .chain(&hosts::unheard_connects(&cfg.hosts, None))
        {
            eprintln!("{w}");
        }
        println!("{}: ok ({})", config.display(), host_parts(&cfg).join("; "));
        let files = cfg.hosts_with_files_elsewhere();
        if !files.is_empty() {
            println!(
                "  the zenoh_config / iceoryx2_config of {} are not on this machine: `somnav run \
                 --host` checks them where each runs",
                files.join(", ")
            );
        }
        if !elsewhere.is_empty() {
            println!(
                "  the keys of {} are not on this machine: `somnav run --host` checks them \
                 where each runs",
                elsewhere.join(", ")
            );
        }
    }
    ExitCode::SUCCESS
}

/// Where each process of a graph on several hosts runs; every host also runs its launcher
/// and a bridge.
fn host_parts(cfg: &GraphConfig) -> Vec<String> {
    cfg.hosts
        .iter()
        .map(|(name, h)| {
            let runs: Vec<&str> = h
                .runs
                .get_ref()
                .iter()
                .map(|r| match hosts::role_named(r.get_ref()) {
                    Some(role) => role.process_name(cfg.body),
                    None => r.get_ref().as_str(),
                })
                .collect();
            format!("{name}: {} + bridge", runs.join(", "))
        })
        .collect()
}

/// How `somnav graph` prints the plan.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum GraphFormat {
    /// Processes in start order, the readers each waits for, every topic's writers and readers.
    Text,
    /// Graphviz `dot`.
    Dot,
    /// The plan whole, every node as its process receives it.
    Json,
}

/// `somnav graph CONFIG [run options]`: the plan a run of it with the same options would
/// build — as JSON, the document the run writes as `plan.json`.
pub fn graph(config: &Path, format: GraphFormat, opts: RunOpts) -> ExitCode {
    let (args, cfg) = match crate::start::prepare(config.to_path_buf(), opts, true) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let plan = args.plan(&cfg);
    match format {
        GraphFormat::Json => println!("{}", plan.to_json()),
        GraphFormat::Dot => print!("{}", graph_view::dot(&plan)),
        GraphFormat::Text => print!("{}", graph_view::text(&plan)),
    }
    ExitCode::SUCCESS
}

/// `somnav layout --json`: the payloads' contract for programs in other languages.
pub fn layout() -> ExitCode {
    let c = somnav_node::layout::contract(crate::declared::topology());
    match serde_json::to_string_pretty(&c) {
        Ok(text) => {
            println!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: cannot write the contract as JSON: {e}");
            ExitCode::from(1)
        }
    }
}

/// 0 if no file of a raw recording failed, else 1.
fn every_file_read(bad: &[somnav_interfaces::FileError]) -> ExitCode {
    if bad.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// `somnav raw info` / `export`: 0 if every file was read, 1 if any was not, 2 if the folder
/// is no raw recording.
pub fn raw(command: RawCommand) -> ExitCode {
    match command {
        RawCommand::Info { dir } => match raw_info::summarize(&dir) {
            Ok(s) => {
                print!("{}", raw_info::text(&dir, &s));
                every_file_read(&s.bad)
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        RawCommand::Export { dir, csv: _, out } => {
            let out = out.unwrap_or_else(|| dir.join("csv"));
            match raw_info::export_csv(&dir, &out) {
                Ok(raw_info::Exported { tables, bad }) => {
                    for (path, rows) in &tables {
                        println!("{} ({rows} rows)", path.display());
                    }
                    for e in &bad {
                        eprintln!("error: {e}");
                    }
                    every_file_read(&bad)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}

/// `somnav keys init`: makes the lab's keys and says what goes where; exit 2 if refused.
pub fn keys(command: KeysCommand) -> ExitCode {
    let KeysCommand::Init {
        dir,
        hosts,
        addresses,
    } = command;
    match crate::keys::init(&dir, &hosts, &addresses) {
        Ok(made) => {
            println!(
                "{}: the lab's CA ({}, its key {} stays here)",
                made.dir.display(),
                crate::keys::CA_CERT,
                crate::keys::CA_KEY
            );
            for (host, names) in &made.hosts {
                println!(
                    "  {}: the keys of '{host}' (valid for {}); copy the folder to {host}'s \
                     machine at the same path",
                    made.dir.join(host).display(),
                    names.join(", ")
                );
            }
            println!(
                "name them in each host table: keys = {:?}, with tls/ endpoints",
                made.dir.display().to_string()
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}
