//! The plan of a graph: the spec (the checked config) and the run's options
//! ([`LaunchArgs`]) resolved into one [`NodePlan`] per process — its name, role, readers, step range and its own parameters — built without
//! starting anything. Each process gets its node as one JSON document
//! ([`somnav_node::args::PLAN_ENV`]) and never reads the config file, so a graph does not
//! depend on its file once it started: a file deleted or edited during a run changes
//! nothing, not even for a process restarted later.

use crate::declared::topology;
use crate::graph_config::{External, GraphConfig};
use crate::hosts::{self, HostPart};
use crate::placement;
use crate::restart::RestartPolicy;
use serde::Serialize;
use serde_json::{Map, Value};
use somnav_node::Role;
use somnav_node::args::{NodePlan, Viewer};
use somnav_node::config::Mode;
use somnav_node::declare::Place;
use somnav_node::declare::run_keys;
use somnav_node::live::ChangeSpec;
use somnav_node::payload::BodyKind;
use somnav_node::schedule::Owners;
use somnav_node::wait::Affinity;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The config's top-level keys every task reads: how it waits, how often it checkpoints,
/// the run's seed.
const EVERY_TASK: &[&str] = &["mode", "ipc", "checkpoint", "seed"];

mod fleet;
mod owners;
mod tables;
pub use fleet::SEATED;
pub use tables::{RAW_INDEX, tables};

/// What every process of one graph is started with.
#[derive(Debug, Clone)]
pub struct LaunchArgs {
    /// The graph config.
    pub config: PathBuf,
    /// The graph's name.
    pub graph: String,
    /// The run's seed.
    pub seed: u64,
    /// Where the learning processes keep their checkpoints.
    pub state_dir: PathBuf,
    /// The logger's recording (`--record FILE`), in its node alone.
    pub record: Option<PathBuf>,
    /// The logger's live viewer (`--connect URL`, `--spawn`), in its node alone.
    pub viewer: Option<Viewer>,
    /// The folder the recorder writes every message into, raw (`--raw DIR`); none: no
    /// recorder.
    pub raw: Option<PathBuf>,
    /// The run's last graph step (`--steps`), passed to the body.
    pub last_step: Option<u64>,
    /// The run's pauses (`--pause-at STEP --pause-until FILE`, repeatable), in step order,
    /// passed to the body (the simulator): the step each holds at and the file that releases it.
    pub pause: Vec<(u64, PathBuf)>,
    /// This host's part, for a graph on several hosts (`None`: all of it runs here).
    pub part: Option<HostPart>,
    /// The programs of the user's, by name: the roles they play (`[processes.<name>]
    /// command`, by process name) and the `[[node]]`s.
    pub externals: BTreeMap<String, External>,
    /// Whether the launcher's progress watch reads every per-step topic written here (it
    /// does in `somnav run`: [`crate::progress`]), one more reader for each writer to wait
    /// for.
    pub progress: bool,
    /// Which CPUs each process runs on (`[ipc] affinity`).
    pub affinity: Affinity,
    /// The config's tables, paths resolved ([`crate::plan::tables`]): each process's
    /// parameters are taken from here.
    pub tables: serde_json::Map<String, serde_json::Value>,
    /// The config's text, kept by the recorder with a raw recording.
    pub source: String,
    /// The iceoryx2 config of this host's domain (`[hosts.<name>] iceoryx2_config`, else
    /// the launcher's `$SOMNAV_ICEORYX2_CONFIG`); none: iceoryx2's own.
    pub iceoryx2: Option<somnav_node::port::Domain>,
    /// How long an orphaned process may take to finish, in seconds (the launcher's
    /// `$SOMNAV_CLOSE_GRACE_S`); none: the default.
    pub close_grace_s: Option<u64>,
    /// Whether the learners start from their checkpoints (`--resume`).
    pub resume: bool,
    /// Where the launcher writes `metrics.csv` (`--out`).
    pub out: Option<PathBuf>,
}

impl LaunchArgs {
    /// The observers this launcher starts: those the run gives a value of a key that
    /// switches it on ([`somnav_node::declare::Watch::on`]: the logger a recording or a
    /// viewer, the recorder a raw folder).
    pub fn observers(&self) -> Vec<Role> {
        let given = self.run_values();
        let graph = topology();
        graph
            .observers()
            .into_iter()
            .filter(|r| {
                graph
                    .watch(*r)
                    .is_some_and(|w| w.on.iter().any(|k| given.contains_key(*k)))
            })
            .collect()
    }

    /// The processes this launcher starts, in start order: the recorder and the logger if
    /// asked for, the control loop — those of its host only, for a graph on several.
    pub fn processes(&self) -> Vec<Role> {
        topology()
            .start_order(&self.observers())
            .into_iter()
            .filter(|r| self.part.as_ref().is_none_or(|p| p.runs(*r)))
            .collect()
    }

    /// The roles that run here: the launcher and its processes.
    pub fn running(&self) -> Vec<Role> {
        let mut r = vec![Role::LAUNCHER];
        r.extend(self.processes());
        r
    }

    /// How many readers the per-step output of `role` waits for: those that run here, and
    /// the bridge if any reader runs on another host (it subscribes for them all).
    pub fn readers(&self, role: Role) -> usize {
        let running = self.running();
        // A program of the user's reading the topic beside its role's input (never a body's:
        // the config refuses that, so the name is the role's).
        let extra = topology().output(role).map_or(0, |l| {
            self.externals
                .iter()
                .filter(|(name, e)| {
                    e.reads.contains(&l.topic)
                        && (e.node
                            || running
                                .iter()
                                .any(|r| r.is_process() && r.name() == name.as_str()))
                })
                .count()
        });
        let watch = usize::from(self.progress && topology().output(role).is_some());
        // A fleet's robots each run a body and a motor: every one of them reads.
        let robots = self.fleet().len().max(1);
        let seated = topology().output(role).map_or(0, |l| {
            l.readers
                .iter()
                .filter(|r| running.contains(r) && SEATED.contains(r))
                .count()
        });
        let here = topology().readers(role, &running) + extra + watch + seated * (robots - 1);
        let far = self.part.as_ref().is_some_and(|p| {
            topology()
                .output(role)
                .is_some_and(|l| l.readers.iter().any(|r| p.others_run(*r)))
        });
        here + usize::from(far)
    }
}

impl LaunchArgs {
    /// The node of the process of `role` (the body: of kind `body`): `resume` from its
    /// checkpoint, a body starting at step `first_step`; its reader count from the topology
    /// table, its parameters the config keys it reads.
    pub fn node(&self, role: Role, body: BodyKind, resume: bool, first_step: u64) -> NodePlan {
        let name = role.process_name(body);
        // The keys its crate declares it reads ([`crate::declared`]), and how every task
        // waits and checkpoints.
        let run = self.run_values();
        let params = EVERY_TASK
            .iter()
            .copied()
            .chain(crate::declared::keys(role, body))
            .filter_map(|k| Some((k.to_string(), run.get(k).or(self.tables.get(k))?.clone())))
            .collect();
        let body = role == Role::BODY;
        let input = topology().input(role);
        // A program of the user's in the role's place reads and writes what it declares
        // beside the role's own topics.
        let mut inputs: Vec<String> = input.map(|l| l.topic.to_string()).into_iter().collect();
        let mut outputs: Vec<String> = topology()
            .output(role)
            .map(|l| l.topic.to_string())
            .into_iter()
            .collect();
        if let Some(e) = self.externals.get(name) {
            for t in &e.reads {
                if !inputs.iter().any(|i| i == t) {
                    inputs.push(t.to_string());
                }
            }
            for t in &e.writes {
                if !outputs.contains(t) {
                    outputs.push(t.clone());
                }
            }
        }
        NodePlan {
            seed: Some(self.seed),
            state_dir: Some(self.state_dir.clone()),
            resume,
            readers: self.readers(role).max(1),
            inputs,
            outputs,
            first_step,
            last_step: self.last_step.filter(|_| body),
            params,
            ..self.base(name, role)
        }
    }

    /// What this run gives its processes beside the config's tables, by the names of
    /// [`run_keys`]: a node takes those its process's `Keys` type names (the simulator its
    /// pauses, the logger its recording and viewer, the recorder its folder and the config's
    /// text), so no node carries a field of another role's.
    fn run_values(&self) -> Map<String, Value> {
        let json = |v: serde_json::Result<Value>| v.ok();
        let given = [
            (
                run_keys::PAUSES,
                (!self.pause.is_empty())
                    .then(|| json(serde_json::to_value(&self.pause)))
                    .flatten(),
            ),
            (
                run_keys::RRD,
                self.record
                    .as_ref()
                    .and_then(|p| json(serde_json::to_value(p))),
            ),
            (
                run_keys::VIEWER,
                self.viewer
                    .as_ref()
                    .and_then(|v| json(serde_json::to_value(v))),
            ),
            (
                run_keys::RAW_DIR,
                self.raw
                    .as_ref()
                    .and_then(|p| json(serde_json::to_value(p))),
            ),
            (
                run_keys::CONFIG_TEXT,
                Some(Value::String(self.source.clone())),
            ),
        ];
        given
            .into_iter()
            .filter_map(|(k, v)| Some((k.to_string(), v?)))
            .collect()
    }

    /// The node of the `[[node]]` `name`, a program of the user's beside the graph's roles:
    /// what it reads and writes, the run's seed, state folder and last step.
    pub fn user_node(&self, name: &str, e: &External) -> NodePlan {
        let mut params = Map::new();
        if !e.keys.is_empty() {
            params.insert("keys".into(), Value::Object(e.keys.clone()));
        }
        NodePlan {
            params,
            seed: Some(self.seed),
            state_dir: Some(self.state_dir.clone()),
            inputs: e.reads.iter().map(|t| t.to_string()).collect(),
            outputs: e.writes.clone(),
            last_step: self.last_step,
            ..self.base(name, Role::NODE)
        }
    }

    /// The node of this host's bridge, for a graph on several hosts: it reads the per-step
    /// topics written here and read on another host and writes those that arrive from one;
    /// its parameters are the `[zenoh]` table and the Zenoh config it opens — its text (the
    /// user's file as it was at the start, or the one made from `listen` / `connect`), so a
    /// restarted bridge does not depend on the file.
    pub fn bridge_node(&self) -> Option<NodePlan> {
        let part = self.part.as_ref()?;
        let mut params = Map::new();
        if let Some(z) = self.tables.get("zenoh") {
            params.insert("zenoh".into(), z.clone());
        }
        let (label, text) = match &part.spec.zenoh_config {
            // Read and checked by the spec (`check_zenoh_configs`) before any plan is made.
            Some(file) => (
                file.display().to_string(),
                std::fs::read_to_string(file).unwrap_or_default(),
            ),
            None => (
                format!("[hosts.{}] listen / connect", part.name),
                zenoh_json5(part),
            ),
        };
        params.insert(
            "zenoh_config".into(),
            serde_json::json!({ "from": label, "json5": text }),
        );
        Some(NodePlan {
            state_dir: Some(self.state_dir.clone()),
            inputs: hosts::crossing(part)
                .iter()
                .map(|t| t.to_string())
                .collect(),
            outputs: hosts::arriving(part)
                .iter()
                .map(|t| t.to_string())
                .collect(),
            params,
            ..self.base(hosts::BRIDGE, Role::BRIDGE)
        })
    }

    /// A node `name` in role `role` of this graph, placed where this launcher runs: its host,
    /// iceoryx2 domain and close grace ([`somnav_node::port::Site`]).
    fn base(&self, name: &str, role: Role) -> NodePlan {
        let part = self.part.as_ref();
        NodePlan {
            host: part.map(|p| p.name.clone()).unwrap_or_default(),
            iceoryx2: self.iceoryx2.clone(),
            close_grace_s: self.close_grace_s,
            ..NodePlan::new(name, role, self.config.clone(), self.graph.clone())
        }
    }

    /// The program a process named `name` runs: the user's command for it, else our binary
    /// `somnav-<name>` beside the launcher.
    pub fn program(&self, name: &str) -> std::io::Result<Vec<String>> {
        if let Some(e) = self.externals.get(name) {
            return Ok(e.command.clone());
        }
        let exe = placement::bin_dir()?.join(format!("somnav-{name}"));
        Ok(vec![exe.display().to_string()])
    }

    /// The plan of this run: its header and every node, each with how it is started and
    /// supervised, built once before anything starts. The nodes in start order: the bridge
    /// (on a graph over several hosts), the observers, the `[[node]]`s, then the control
    /// loop; beside them the bodies a swap may start.
    pub fn plan(&self, cfg: &GraphConfig) -> Plan {
        let allowed = placement::allowed_cpus();
        let planned = |node: NodePlan, role: Role, body: BodyKind, spec: RestartPolicy| {
            let external = self.externals.contains_key(&node.name);
            // A fleet's robot's node runs its role's program (`sim-a` is `somnav-sim`).
            let program = match role {
                _ if external => node.name.clone(),
                Role::NODE | Role::BRIDGE => node.name.clone(),
                _ => role.process_name(body).to_string(),
            };
            PlannedNode {
                program: self
                    .program(&program)
                    .unwrap_or_else(|_| vec![format!("somnav-{program}")]),
                host: self.part.as_ref().map(|p| p.name.clone()),
                cpus: match role {
                    // Where the kernel puts it: a hop between the hosts with threads of its
                    // own (zenoh's), neither of the loop's core nor an observer.
                    Role::BRIDGE => None,
                    _ => self
                        .affinity
                        .cpus(topology().place(role) == Some(Place::Loop), &allowed),
                },
                restart: spec,
                kind: Kind {
                    role,
                    body,
                    external,
                },
                node,
            }
        };
        let resume = self.resume;
        let bridge = self
            .bridge_node()
            .map(|n| planned(n, Role::BRIDGE, cfg.body, cfg.process(hosts::BRIDGE)));
        let users: Vec<PlannedNode> = self
            .externals
            .iter()
            .filter(|(_, e)| e.node)
            .map(|(name, e)| {
                planned(
                    self.user_node(name, e),
                    Role::NODE,
                    cfg.body,
                    cfg.node_spec(name),
                )
            })
            .collect();
        let mut nodes: Vec<PlannedNode> = bridge.into_iter().collect();
        let mut users = Some(users);
        for r in self.processes() {
            // The user's [[node]]s after the observers, before the ring: what they read is
            // counted among its writers' readers, so they are there before its first message.
            if !topology().observes(r)
                && let Some(u) = users.take()
            {
                nodes.extend(u);
            }
            let fleet = self.fleet();
            if SEATED.contains(&r) && !fleet.is_empty() {
                // Each robot its body and its motor, in the fleet's order.
                for (k, robot) in fleet.iter().enumerate() {
                    let node = self.seated_node(r, k, robot, resume);
                    let body = if r == Role::BODY {
                        robot.body
                    } else {
                        cfg.body
                    };
                    let spec = cfg.process(r.process_name(body));
                    nodes.push(planned(node, r, body, spec));
                }
                continue;
            }
            let node = self.node(r, cfg.body, resume, 1);
            let spec = cfg.process(&node.name);
            nodes.push(planned(node, r, cfg.body, spec));
        }
        nodes.extend(users.into_iter().flatten());
        // A swap starts the other body from the step it is asked at (a replay is never
        // swapped in or out); one whose table cannot drive a robot is refused, with why.
        let mut swaps = Vec::new();
        let mut unswappable = BTreeMap::new();
        // A fleet's robot swaps to its other body: each its own node.
        if !cfg.fleet.is_empty() {
            (swaps, unswappable) = self.fleet_swaps(cfg, &planned);
        }
        let swapping = cfg.body != BodyKind::REPLAY
            && cfg.fleet.is_empty()
            && self.part.as_ref().is_none_or(|p| p.runs(Role::BODY));
        for b in [BodyKind::SIM, BodyKind::KHEPERA]
            .into_iter()
            .filter(|b| swapping && *b != cfg.body)
        {
            match (b, cfg.khepera.validate()) {
                (BodyKind::KHEPERA, Err(m)) => {
                    unswappable.insert(b.name().to_string(), m);
                }
                _ => {
                    let node = self.node(Role::BODY, b, false, 1);
                    swaps.push(planned(node, Role::BODY, b, cfg.process(b.name())));
                }
            }
        }
        Plan {
            graph: self.graph.clone(),
            config: self.config.clone(),
            host: self.part.as_ref().map(|p| p.name.clone()),
            body: cfg.body,
            mode: cfg.mode,
            seed: self.seed,
            steps: self.last_step,
            state_dir: self.state_dir.clone(),
            out: self.out.clone(),
            resume,
            stall_warn_s: cfg.stall_warn_s,
            live: LivePlan {
                schedule: self
                    .tables
                    .get("change")
                    .cloned()
                    .unwrap_or(Value::Array(Vec::new())),
                owners: owners::live_owners(&self.externals, &self.fleet()),
                config: self.tables.clone(),
                changes: cfg.changes(),
                nodes: cfg.node_keys(),
            },
            nodes,
            swaps,
            unswappable,
        }
    }
}

/// The plan of a run: what `somnav run` starts, supervises, swaps and steers, and what
/// `somnav graph --json` prints — one document, written by the run as `plan.json` in its
/// state folder.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// The graph's name: the prefix of its iceoryx2 services.
    pub graph: String,
    /// The config it was made from (a label: nothing reads the file again).
    pub config: PathBuf,
    /// This launcher's host, for a graph on several; none on one machine.
    pub host: Option<String>,
    /// Which body the graph starts with.
    pub body: BodyKind,
    /// How the body paces the graph.
    pub mode: Mode,
    /// The run's seed.
    pub seed: u64,
    /// The run's last step (`--steps`); none: until a stop.
    pub steps: Option<u64>,
    /// Where the learners keep their checkpoints and the launcher its journal.
    pub state_dir: PathBuf,
    /// Where `metrics.csv` and `changes.csv` go (`--out`).
    pub out: Option<PathBuf>,
    /// Whether the learners start from their checkpoints (`--resume`).
    pub resume: bool,
    /// How long the graph may go without a step before the launcher says it stalled.
    pub stall_warn_s: f64,
    /// The live parameters: the config's schedule and who owns each table.
    pub live: LivePlan,
    /// Every node this launcher starts, in start order.
    pub nodes: Vec<PlannedNode>,
    /// The bodies a swap may start in the body's place (`somnav swap`).
    pub swaps: Vec<PlannedNode>,
    /// The bodies a swap may not start, each with why (a `[khepera]` table that cannot
    /// drive a robot).
    pub unswappable: BTreeMap<String, String>,
}

/// The live parameters of a plan.
#[derive(Debug, Clone, Serialize)]
pub struct LivePlan {
    /// The config's `[[change]]` schedule.
    pub schedule: Value,
    /// Each live table (or a `[[node]]`'s name) and the processes that own its keys.
    pub owners: BTreeMap<String, Vec<String>>,
    /// The config's tables and top-level keys the live tables are read from, the schedule
    /// and each `[[node]]`'s keys: what the launcher checks a `somnav set` against and
    /// answers a `somnav get` from (each node holds its own).
    #[serde(skip)]
    pub config: Map<String, Value>,
    /// The schedule, with the `--set` changes.
    #[serde(skip)]
    pub changes: Vec<ChangeSpec>,
    /// Each `[[node]]`'s keys.
    #[serde(skip)]
    pub nodes: BTreeMap<String, BTreeMap<String, Value>>,
}

impl LivePlan {
    /// What a change is checked by: the declared live tables, read from this plan's config,
    /// and the nodes' keys.
    pub fn owners(&self) -> Owners<'_> {
        Owners {
            tables: crate::declared::live_tables(),
            config: &self.config,
            nodes: &self.nodes,
        }
    }
}

impl Plan {
    /// The document `somnav graph --json` prints and the run writes as `plan.json`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The node named `name`, among those that start and those a swap may start.
    pub fn node(&self, name: &str) -> Option<&PlannedNode> {
        self.nodes
            .iter()
            .chain(&self.swaps)
            .find(|n| n.node.name == name)
    }

    /// The processes that own the live key `key` (`q_learner.temperature`): those of its
    /// table, or the `[[node]]` it is a key of.
    pub fn owners_of(&self, key: &str) -> Vec<String> {
        let section = key.split_once('.').map_or(key, |(s, _)| s);
        self.live.owners.get(section).cloned().unwrap_or_default()
    }

    /// The replay's `[replay]` table, for a graph whose body is a replay.
    pub fn replay(&self) -> Option<somnav_node::config::ReplaySpec> {
        let body = self.body(BodyKind::REPLAY)?;
        serde_json::from_value(body.node.params.get("replay")?.clone()).ok()
    }

    /// The node of the body of kind `body`, the running one or one a swap may start.
    pub fn body(&self, body: BodyKind) -> Option<&PlannedNode> {
        self.body_of(None, body)
    }

    /// The node of `body` for robot `robot` of a fleet (none: the lone robot's).
    pub fn body_of(&self, robot: Option<&str>, body: BodyKind) -> Option<&PlannedNode> {
        self.nodes.iter().chain(&self.swaps).find(|n| {
            n.kind.role == Role::BODY && n.kind.body == body && n.robot().as_deref() == robot
        })
    }
}

/// What the launcher knows of a node beside its document: its role and body kind, and
/// whether its program is the user's (for the fix a failed start names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kind {
    /// The role it plays.
    pub role: Role,
    /// For a body: which (the others ignore it).
    pub body: BodyKind,
    /// Whether the user's command runs it.
    pub external: bool,
}

/// A node of the plan as the launcher holds it: what its process receives (`node`, in
/// `$SOMNAV_PLAN`) and how the launcher starts and supervises it.
#[derive(Debug, Clone, Serialize)]
pub struct PlannedNode {
    /// What the process receives.
    #[serde(flatten)]
    pub node: NodePlan,
    /// The program and its arguments: our binary, or the user's command.
    pub program: Vec<String>,
    /// The host it runs on, for a graph on several; none on one machine.
    pub host: Option<String>,
    /// The CPUs it may run on (`[ipc] affinity`); none: wherever the kernel puts it.
    pub cpus: Option<Vec<usize>>,
    /// Its restart policy (`[processes.<name>]`, `[[node]]`).
    pub restart: RestartPolicy,
    /// Its role and body kind.
    #[serde(skip)]
    pub kind: Kind,
}

impl PlannedNode {
    /// The fleet's robot it serves (its seat's name); none for the lone robot's and the
    /// shared processes.
    pub fn robot(&self) -> Option<String> {
        let seat = self.node.params.get(somnav_node::fleet::SEAT)?;
        serde_json::from_value::<somnav_node::fleet::Seat>(seat.clone())
            .ok()
            .map(|s| s.name)
    }

    /// One line of `somnav check`: name, role, program, what it reads and writes, its readers
    /// and the config keys it gets.
    pub fn line(&self) -> String {
        let n = &self.node;
        let list = |v: &[String]| {
            if v.is_empty() {
                "-".to_string()
            } else {
                v.join(",")
            }
        };
        let keys: Vec<&str> = n.params.keys().map(String::as_str).collect();
        format!(
            "{:<12} {:<12} reads {:<26} writes {:<22} readers {}  params {}  ({})",
            n.name,
            n.role,
            list(&n.inputs),
            list(&n.outputs),
            n.readers,
            if keys.is_empty() {
                "-".into()
            } else {
                keys.join(",")
            },
            self.program.join(" ")
        )
    }
}

/// The Zenoh config (json5) of a host's bridge: peer mode, its endpoints, no scouting beyond
/// them, and with the lab's keys TLS with mutual authentication (the peer's certificate must
/// come from the lab's CA, and name the address dialled).
pub fn zenoh_json5(part: &HostPart) -> String {
    let quote = |s: &str| serde_json::Value::from(s).to_string();
    let list = |v: &[toml::Spanned<String>]| {
        v.iter()
            .map(|e| quote(e.get_ref()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let tls = part.spec.keys.as_ref().map_or_else(String::new, |dir| {
        let k = crate::keys::HostKeys::of(dir.get_ref(), &part.name);
        let file = |p: &Path| {
            quote(
                &std::path::absolute(p)
                    .unwrap_or(p.to_path_buf())
                    .to_string_lossy(),
            )
        };
        let (ca, cert, key) = (file(&k.ca), file(&k.cert), file(&k.key));
        format!(
            "  transport: {{ link: {{ tls: {{\n    root_ca_certificate: {ca},\n    \
             listen_certificate: {cert},\n    listen_private_key: {key},\n    \
             connect_certificate: {cert},\n    connect_private_key: {key},\n    \
             enable_mtls: true,\n    verify_name_on_connect: true,\n  }} }} }},\n"
        )
    });
    format!(
        "{{\n  mode: \"peer\",\n  listen: {{ endpoints: [{}] }},\n  connect: {{ endpoints: [{}] }},\n  \
         scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},\n{tls}}}\n",
        list(&part.spec.listen),
        list(&part.spec.connect)
    )
}

#[cfg(test)]
mod reader_tests;
#[cfg(test)]
mod tests;
