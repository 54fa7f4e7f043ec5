//! The checks of a parsed graph config, one table or concern each, in the order
//! [`GraphConfig::from_text`] runs them: the learning tables, the processes and nodes, the
//! limits, the hosts and their files, the replay, the world.

use super::*;
use crate::keys::HostKeys;

impl GraphConfig {
    /// The robot's, the maps', the motor's and (for its graph) the Khepera's tables.
    pub(super) fn check_learning(&self) -> Result<(), String> {
        self.robot.validate()?;
        self.sensory_map.validate()?;
        self.q_learner.validate()?;
        self.motor.validate()?;
        if self.body == BodyKind::KHEPERA {
            self.khepera.validate()?;
        }
        Ok(())
    }

    /// The world file of each `world` change, from the config's place (as `world`).
    pub(super) fn resolve_change_worlds(&mut self, path: &Path) {
        for c in &mut self.change {
            let mut one = serde_json::json!([{ "set": c.get_ref().set }]);
            somnav_sim::world_change::resolve_changes(&mut one, path);
            if let Some(w) = one[0]["set"].get(somnav_sim::WORLD.name) {
                c.get_mut()
                    .set
                    .insert(somnav_sim::WORLD.name.into(), w.clone());
            }
        }
    }

    /// The `[[change]]` schedule, checked in step order as the processes will apply it, at
    /// the line of the `[[change]]` at fault.
    pub(super) fn check_changes(&self, src: &str, path: &Path) -> Result<(), FileError> {
        // The config's tables as the plan gives them to the processes (the text is valid TOML
        // by now): what each live table is read from.
        let config = toml::from_str::<toml::Table>(src)
            .ok()
            .and_then(|t| serde_json::to_value(t).ok())
            .and_then(|v| v.as_object().cloned())
            .unwrap_or_default();
        let nodes = self.node_keys();
        let owners = somnav_node::schedule::Owners {
            tables: crate::declared::live_tables(),
            config: &config,
            nodes: &nodes,
        };
        owners
            .after(&self.changes())
            .map(|_| ())
            .map_err(|(i, message)| {
                let offset = self.change.get(i).map(|c| c.span().start);
                at_line(src, path, message, offset)
            })
    }

    /// The `[processes.*]` and `[[node]]` tables: names, supervision ranges, commands.
    pub(super) fn check_processes(&self, src: &str, path: &Path) -> Result<(), FileError> {
        let bad = |message: String| at_key(src, path, message);
        let graph = crate::declared::topology();
        let mut names: Vec<&str> = graph
            .start_order(&graph.observers())
            .into_iter()
            .map(|r| r.process_name(self.body))
            .collect();
        if !self.hosts.is_empty() {
            names.push(crate::hosts::BRIDGE);
        }
        for (name, spec) in &self.processes {
            if !names.contains(&name.as_str()) {
                return Err(bad(format!(
                    "[processes.{name}]: no such process; the graph has {}",
                    names.join(", ")
                )));
            }
            let key = |k: &str| format!("processes.{name}.{k}");
            limits::real(&key("window_s"), spec.window_s, 0.1, DAY_S, "seconds").map_err(bad)?;
            limits::whole(&key("backoff_ms"), spec.backoff_ms, 0, 60_000, "ms").map_err(bad)?;
            limits::whole(&key("max_restarts"), spec.max_restarts, 0, 1000, "restarts")
                .map_err(bad)?;
            if let Some(h) = spec.hang_s {
                limits::real(&key("hang_s"), h, 0.1, DAY_S, "seconds").map_err(bad)?;
            }
            process_tables::check_external(name, spec, self.body)
                .map_err(|(m, o)| at_line(src, path, m, o))?;
        }
        process_tables::check_nodes(self, &names).map_err(|(m, o)| at_line(src, path, m, o))?;
        if self.teleop.enabled
            && self
                .processes
                .get(Role::Q_LEARNER.name())
                .is_some_and(|t| t.command.is_some())
        {
            return Err(bad(
                "[teleop] enabled: the operator's commands are taken by somnav-q-learner; a \
                 program of yours in the q-learner's place reads the `teleop` topic itself"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The graph's wait strategy (resolved for its mode), rates and periods.
    pub(super) fn check_limits(&mut self) -> Result<(), String> {
        self.ipc.resolve(self.mode)?;
        limits::real("stall_warn_s", self.stall_warn_s, 0.1, DAY_S, "seconds")?;
        limits::rate_hz(self.rate_hz)?;
        limits::whole(
            "checkpoint.every",
            self.checkpoint.every,
            1,
            u64::from(u32::MAX),
            "steps",
        )?;
        limits::whole(
            "snapshots.every",
            self.snapshots.every,
            1,
            u64::from(u32::MAX),
            "steps",
        )?;
        Ok(())
    }

    /// The graph's name, its hosts and the raw recording's folder.
    pub(super) fn check_hosts(&self, src: &str, path: &Path) -> Result<(), FileError> {
        let at = |(message, offset): hosts::SplitError| FileError {
            path: path.to_path_buf(),
            line: offset.map(|o| line_of(src, o)).or_else(|| {
                somnav_interfaces::key_line::key_of(&message)
                    .and_then(|k| somnav_interfaces::key_line::key_line(src, k))
            }),
            message,
        };
        if let Some(n) = &self.name {
            graph_name(n.get_ref()).map_err(|m| at((m, Some(n.span().start))))?;
        }
        // A host's name goes into lock and folder names (`<graph>@<host>.lock`): a name's
        // rules (letters, digits, '-', '_'), so it can never be a path.
        for (host, h) in &self.hosts {
            graph_name(host).map_err(|m| {
                at((
                    format!(
                        "[hosts.{host:?}]: {}",
                        m.trim_start_matches("name: ")
                            .replace("graph name", "host name")
                    ),
                    Some(h.runs.span().start),
                ))
            })?;
        }
        hosts::check(&self.hosts, &self.zenoh).map_err(at)?;
        if let Some(raw) = &self.record.raw {
            raw_folder(raw.get_ref())
                .map_err(|m| at((format!("[record] raw: {m}"), Some(raw.span().start))))?;
        }
        if !self.hosts.is_empty() && self.name.is_none() {
            return Err(at((
                "a graph on several hosts needs a `name` both launchers share (e.g. name = \"lab\")"
                    .into(),
                hosts::first_host(&self.hosts),
            )));
        }
        Ok(())
    }

    /// Every path the config names, relative to the config's folder.
    pub(super) fn resolve_paths(&mut self, path: &Path) {
        for h in self.hosts.values_mut() {
            for c in [&mut h.iceoryx2_config, &mut h.zenoh_config]
                .into_iter()
                .flatten()
            {
                *c = resolve(c, path);
            }
            if let Some(k) = &mut h.keys {
                *k.get_mut() = resolve(k.get_ref(), path);
            }
        }
        self.world = resolve(&self.world, path);
    }

    /// The files the host tables name that are on this machine: each a config file that can
    /// be read (a Zenoh config: regular, at most 1 MiB, not empty; the bridge reads its JSON5)
    /// and an iceoryx2 config that iceoryx2 takes; a fault is reported at the host's table.
    /// A file that is not here is another machine's: `somnav run --host` checks its host's
    /// ([`GraphConfig::host_files_here`]).
    pub(super) fn check_host_files(&self, src: &str, path: &Path) -> Result<(), FileError> {
        for (host, h) in &self.hosts {
            check_files_of(host, h, src, path, false)?;
        }
        Ok(())
    }

    /// The files host `host`'s table names, each of which must be on this machine: the
    /// host `somnav run --host` runs.
    pub fn host_files_here(&self, host: &str, path: &Path) -> Result<(), FileError> {
        match self.hosts.get(host) {
            Some(h) => check_files_of(host, h, &self.source, path, true),
            None => Ok(()),
        }
    }

    /// The hosts some of whose files (zenoh_config, iceoryx2_config) are not on this machine.
    pub fn hosts_with_files_elsewhere(&self) -> Vec<&str> {
        self.hosts
            .iter()
            .filter(|(_, h)| {
                [&h.zenoh_config, &h.iceoryx2_config]
                    .into_iter()
                    .flatten()
                    .any(|f| !here(f))
            })
            .map(|(n, _)| n.as_str())
            .collect()
    }

    /// The keys of `host` (`[hosts.<host>] keys`), checked where that host runs: its folder
    /// of the lab's keys here, each file PEM, its key readable by the user alone; `None` for a
    /// host without keys.
    pub fn host_keys(&self, host: &str, path: &Path) -> Result<Option<HostKeys>, FileError> {
        let Some(k) = self.hosts.get(host).and_then(|h| h.keys.as_ref()) else {
            return Ok(None);
        };
        crate::keys::check_host(k.get_ref(), host)
            .map(Some)
            .map_err(|e| FileError {
                path: path.to_path_buf(),
                line: Some(line_of(&self.source, k.span().start)),
                message: format!("hosts.{host}.keys: {e}"),
            })
    }

    /// Each host's Zenoh config of the user's, read by Zenoh itself (`somnav-bridge
    /// --check-config`, as the bridge will open it) and judged closed to strangers
    /// ([`crate::hosts::zenoh_config_open`]); a fault is reported at the host's table. Not
    /// part of [`GraphConfig::load`]: it runs the bridge, which `check` and `run` need and
    /// the other readers of a config do not.
    pub fn check_zenoh_configs(&self, path: &Path) -> Result<(), FileError> {
        for (host, h) in &self.hosts {
            // Another machine's file is read there, at `somnav run --host`.
            let Some(file) = h.zenoh_config.as_ref().filter(|f| here(f)) else {
                continue;
            };
            let at = |message: String| FileError {
                path: path.to_path_buf(),
                line: Some(line_of(&self.source, h.runs.span().start)),
                message,
            };
            let z = crate::hosts::read_zenoh_config(file)
                .map_err(|e| at(format!("hosts.{host}.zenoh_config: {e}")))?;
            let insecure = h.insecure.as_ref().is_some_and(|i| *i.get_ref());
            crate::hosts::zenoh_config_open(host, &z, insecure).map_err(at)?;
        }
        Ok(())
    }

    /// A replay's `[replay]` table: there exactly for a replay body, its recording readable.
    pub(super) fn check_replay(&mut self, src: &str, path: &Path) -> Result<(), FileError> {
        match (&mut self.replay, self.body) {
            (None, BodyKind::REPLAY) => {
                return Err(FileError {
                    path: path.to_path_buf(),
                    line: None,
                    message: "body = \"replay\" needs a [replay] table naming the raw recording \
                     (raw = \"runs/<graph>/raw\"), or run `somnav replay DIR`"
                        .into(),
                });
            }
            (Some(r), BodyKind::REPLAY) => {
                let line = line_of(src, r.span().start);
                let spec = r.get_mut();
                spec.raw = resolve(&spec.raw, path);
                let at_replay = |message: String| FileError {
                    path: path.to_path_buf(),
                    line: Some(line),
                    message,
                };
                let recorded = somnav_replay::Recorded::load(&spec.raw)
                    .map_err(|e| at_replay(format!("[replay] raw: {e}")))?;
                if spec.follows_log() && recorded.actions.is_none() {
                    return Err(at_replay(format!(
                        "[replay] follow = \"log\": {} holds no actions (action.iox2) to \
                         follow; follow = \"graph\" replays it without",
                        spec.raw.display()
                    )));
                }
            }
            (Some(r), body) => {
                return Err(FileError {
                    path: path.to_path_buf(),
                    line: Some(line_of(src, r.span().start)),
                    message: format!(
                        "[replay] is for body = \"replay\"; this graph's body is {}: remove \
                         the table or set the body",
                        body.name()
                    ),
                });
            }
            (None, _) => {}
        }
        Ok(())
    }

    /// The world file, and the robot placed in it.
    pub(super) fn check_world(&self, src: &str, path: &Path) -> Result<(), FileError> {
        // A world that cannot be used is reported at the config's `world` line, with the
        // world file's own message (which names its line, if the fault is inside it).
        let at_world = |e: FileError| {
            #[derive(Deserialize)]
            struct WorldKey {
                world: toml::Spanned<PathBuf>,
            }
            let line = parse::<WorldKey>(src, path)
                .ok()
                .map(|k| line_of(src, k.world.span().start));
            FileError {
                path: path.to_path_buf(),
                line,
                message: format!("world: {e}"),
            }
        };
        let world = World::load(&self.world).map_err(at_world)?;
        Body::new(world, self.robot.clone(), 0).map_err(at_world)?;
        Ok(())
    }
}

impl GraphConfig {
    /// The `[[fleet]]` tables: names and ports ([`somnav_node::fleet::check`]), each robot's
    /// world (resolved from the config's place) and start free of walls and of the robots
    /// sharing its world; what a fleet does not take yet is refused at its line with why.
    pub(super) fn check_fleet(&mut self, src: &str, path: &Path) -> Result<(), FileError> {
        if self.fleet.is_empty() {
            return Ok(());
        }
        let lines: Vec<usize> = self
            .fleet
            .iter()
            .map(|r| line_of(src, r.span().start))
            .collect();
        let at = |i: usize, message: String| FileError {
            path: path.to_path_buf(),
            line: Some(lines.get(i).copied().unwrap_or(lines[0])),
            message: format!("[[fleet]] {}: {message}", i + 1),
        };
        let robots: Vec<FleetRobot> = self.fleet.iter().map(|r| r.get_ref().clone()).collect();
        somnav_node::fleet::check(&robots).map_err(|(i, m)| at(i, m))?;
        // What a fleet cannot do yet, said where it is asked for.
        let not_yet = |what: &str| {
            at(
                0,
                format!(
                    "{what}: a fleet runs in one graph on one host, each robot a simulator or \
                     a Khepera, for now (issue 44 goes on)"
                ),
            )
        };
        // A Khepera of the fleet: the [khepera] table's settings on its own port.
        for (i, r) in robots.iter().enumerate() {
            if let Some(port) = r.port.as_ref().filter(|_| r.may_drive_a_khepera()) {
                let mut spec = self.khepera.clone();
                spec.port = port.clone();
                spec.validate().map_err(|m| at(i, m))?;
            }
        }
        if let Some((i, _)) = robots.iter().enumerate().find(|(_, r)| r.host.is_some()) {
            return Err(at(
                i,
                "host: a fleet runs on one host for now (issue 44 goes on); drop it".into(),
            ));
        }
        if self.body != BodyKind::SIM {
            return Err(not_yet(&format!("body = \"{}\"", self.body)));
        }
        if !self.hosts.is_empty() {
            return Err(not_yet("[hosts]"));
        }
        if self.teleop.enabled {
            return Err(not_yet("[teleop] enabled (whose robot would it drive?)"));
        }
        if let Some(name) = ["sim", "khepera", "motor"]
            .into_iter()
            .find(|n| self.processes.get(*n).is_some_and(|t| t.command.is_some()))
        {
            return Err(not_yet(&format!(
                "[processes.{name}] command (a program of yours for every robot)"
            )));
        }
        // Each robot's world: the graph's, shared, or its own.
        let shared = World::load(&self.world).map_err(|e| at(0, format!("world: {e}")))?;
        let mut placed = Vec::with_capacity(robots.len());
        for (i, r) in self.fleet.iter_mut().enumerate() {
            let robot = r.get_mut();
            let world = match &mut robot.world {
                Some(w) => {
                    *w = resolve(w, path);
                    World::load(w).map_err(|e| at(i, format!("world: {e}")))?
                }
                None => shared.clone(),
            };
            placed.push(somnav_sim::fleet::Placed {
                world,
                start: r.get_ref().start,
                shared: r.get_ref().world.is_none(),
            });
        }
        somnav_sim::fleet::bodies(&placed, &self.robot, 0).map_err(|(i, m)| at(i, m))?;
        Ok(())
    }
}

/// Whether `file` is on this machine (a dangling link counts as here: it is refused as such).
fn here(file: &Path) -> bool {
    std::fs::symlink_metadata(file).is_ok()
}

/// Checks the files host `host`'s table `h` names; one not on this machine is refused if
/// `strict`, else left to that host's launcher.
fn check_files_of(
    host: &str,
    h: &crate::hosts::HostSpec,
    src: &str,
    path: &Path,
    strict: bool,
) -> Result<(), FileError> {
    let present = |f: &Path| strict || here(f);
    let at = |message: String| FileError {
        path: path.to_path_buf(),
        line: Some(line_of(src, h.runs.span().start)),
        message,
    };
    if let Some(z) = h.zenoh_config.as_ref().filter(|z| present(z)) {
        let text = limits::read_text(z, "Zenoh config", "name a Zenoh json5 file")
            .map_err(|e| at(format!("hosts.{host}.zenoh_config: {e}")))?;
        if text.trim().is_empty() {
            return Err(at(format!(
                "hosts.{host}.zenoh_config: {} is empty; a Zenoh config is a json5 \
                 object ({{ ... }})",
                z.display()
            )));
        }
    }
    if let Some(k) = h.keys.as_ref().map(|k| k.get_ref())
        && k.exists()
        && !k.is_dir()
    {
        return Err(at(format!(
            "hosts.{host}.keys: {} is no folder; name the folder `somnav keys init \
             DIR --hosts …` made",
            k.display()
        )));
    }
    if let Some(i) = h.iceoryx2_config.as_ref().filter(|i| present(i)) {
        limits::read_text(i, "iceoryx2 config", "name an iceoryx2 TOML file")
            .map_err(|e| at(format!("hosts.{host}.iceoryx2_config: {e}")))?;
        if let Some(why) = somnav_node::port::iceoryx2_config_fault(i) {
            return Err(at(format!(
                "hosts.{host}.iceoryx2_config: iceoryx2 cannot use {} ({why}); fix \
                 the file (see iceoryx2's config/iceoryx2.toml)",
                i.display()
            )));
        }
    }
    Ok(())
}
