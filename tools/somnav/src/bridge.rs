//! The bridge of one host of a graph on several: `somnav-bridge` (iceoryx2's link over Zenoh,
//! `processes/bridge`), started and supervised by the host's launcher, carrying the graph's
//! own services (`somnav/<graph>/*`) and nothing else between this host's iceoryx2 domain and
//! the others'.
//!
//! It runs in the host's iceoryx2 domain like the host's processes (`$SOMNAV_ICEORYX2_CONFIG`,
//! inherited from the launcher), with its node of the plan like them
//! ([`crate::plan::LaunchArgs::bridge_node`]); its Zenoh config is written to
//! `<state>/bridge-<host>/zenoh.json5` from the host's `listen` / `connect` (multicast scouting
//! off: a peer is reached only where the config says), or is the user's `zenoh_config` as it
//! is.

use crate::hosts::ZenohSpec;
use crate::launch;
use crate::plan::PlannedNode;
use crate::restart::{Supervisor, Verdict};
use crate::supervise::State;
use somnav_node::payload::LinkStatus;

use somnav_node::{Events, Inbox, Node};
use std::time::{Duration, Instant};

/// The bridge's process name, in events, status and `[processes.bridge]`.
pub use crate::hosts::BRIDGE as NAME;
pub use crate::hosts::{arriving, crossing, zenoh_config};

/// How long a running bridge may send no link report before its launcher counts the link
/// down: four probe periods, and at least 2 s (it reports once a probe period).
pub fn silence(zenoh: &ZenohSpec) -> Duration {
    Duration::from_millis(zenoh.probe_ms.saturating_mul(4)).max(Duration::from_secs(2))
}

/// The bridge as its launcher keeps it: up or waiting to restart, and its restart policy
/// (`[processes.bridge]`, the defaults unless configured).
pub struct Bridge {
    /// Its node of the plan.
    node: PlannedNode,
    /// The host it links.
    host: String,
    state: State,
    supervisor: Supervisor,
    /// The bridges' link reports (this host's, and the others' that crossed).
    links: Inbox<LinkStatus>,
    /// The link as those reports tell it.
    link: LinkWatch,
    /// When this host's bridge last reported, and how long a silence means it hangs.
    last_report: Instant,
    silent_after: Duration,
    /// Whether this host's bridge has reported at all: its first report follows the link's
    /// first discovery.
    reported: bool,
}

/// The link of one host as its launcher follows it, for the event log: up, down (since which
/// step), back (waiting for the first step over it).
#[derive(Debug, Default)]
pub struct LinkWatch {
    /// The host and the peer it last reached.
    host: String,
    peer: String,
    /// Up by the last report; `None` before the first.
    up: Option<bool>,
    /// Down since (step, when).
    down: Option<(u64, Instant)>,
    /// Up again after an outage of (from step, for how long), until a step goes over it.
    back: Option<(u64, Duration)>,
}

impl LinkWatch {
    /// A watch of `host`'s link, nothing reported yet.
    pub fn new(host: &str) -> LinkWatch {
        LinkWatch {
            host: host.to_string(),
            ..LinkWatch::default()
        }
    }

    /// One report of the host's bridge at `now`, the graph at step `done`.
    pub fn report(&mut self, st: &LinkStatus, now: Instant, done: u64, events: &Events) {
        if !st.peer().is_empty() {
            self.peer = st.peer().to_string();
        }
        if !st.up.is_yes() {
            if self.up == Some(true) {
                self.lost(now, done, events, "no answer from it");
            }
            return;
        }
        let rtt = f64::from(st.rtt_us) / 1e3;
        match self.down.take() {
            Some((from, since)) => {
                let d = now.saturating_duration_since(since);
                events.announce(
                    done,
                    &format!(
                        "link from '{}' to '{}' up again after {:.1} s (round trip {rtt:.2} ms)",
                        self.host,
                        self.peer,
                        d.as_secs_f64()
                    ),
                );
                self.back = Some((from, d));
            }
            None if self.up != Some(true) => events.announce(
                done,
                &format!(
                    "link from '{}' to '{}' up (round trip {rtt:.2} ms)",
                    self.host, self.peer
                ),
            ),
            None => {}
        }
        self.up = Some(true);
    }

    /// The link went down at `now` (step `done`) for `why`: a warning, once per outage.
    pub fn lost(&mut self, now: Instant, done: u64, events: &Events, why: &str) {
        self.up = Some(false);
        self.back = None;
        if self.down.is_some() {
            return;
        }
        self.down = Some((done, now));
        events.warn(
            done,
            &format!(
                "link from '{}' to '{}' down at step {done} ({why}): the robot's side stops \
                 the wheels, the learner's waits with its maps",
                self.host, self.peer
            ),
        );
    }

    /// The graph at step `done`: the first step over a link back after an outage is an event
    /// (sent once the link carries steps again, so the other host records it too).
    pub fn step(&mut self, _now: Instant, done: u64, events: &Events) {
        if let Some((from, d)) = self.back
            && done > from
        {
            events.announce(
                done,
                &format!(
                    "link from '{}' to '{}' back: down {:.1} s from step {from}, steps go on at \
                     step {done}",
                    self.host,
                    self.peer,
                    d.as_secs_f64()
                ),
            );
            self.back = None;
        }
    }
}

impl Bridge {
    /// Starts the bridge of host `host` with its node of the plan (`plan`); `node` (the
    /// launcher's) reads its link reports.
    pub fn start(node: &Node, plan: PlannedNode, host: &str) -> anyhow::Result<Bridge> {
        // Its `[zenoh]` table, as its node carries it (checked with the spec).
        let zenoh: ZenohSpec = plan
            .node
            .params
            .get("zenoh")
            .and_then(|z| serde_json::from_value(z.clone()).ok())
            .unwrap_or_default();
        let links = node.subscriber::<LinkStatus>(16)?;
        let child = launch::start(&plan, false, 1)?;
        Ok(Bridge {
            links,
            link: LinkWatch::new(host),
            host: host.to_string(),
            state: State::Up(child),
            supervisor: Supervisor::new(plan.restart),
            node: plan,
            last_report: Instant::now(),
            silent_after: silence(&zenoh),
            reported: false,
        })
    }

    /// Waits (`within` at most, or until a stop) for the bridge's first link report: its
    /// link has then exported every topic held here, so a writer of a topic that leaves this
    /// host finds its reader at once. Whether it came; false too if the bridge exited first
    /// (its supervision restarts it).
    pub fn wait_first_report(&mut self, within: Duration, node: &Node, events: &Events) -> bool {
        let t0 = Instant::now();
        while !self.reported && t0.elapsed() < within && !node.stopping() {
            if let State::Up(c) = &mut self.state
                && c.try_wait().ok().flatten().is_some()
            {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
            self.watch_link(Instant::now(), 0, events);
        }
        self.reported
    }

    /// Its pid while it runs, else 0.
    pub fn pid(&self) -> u32 {
        match &self.state {
            State::Up(c) => c.id(),
            _ => 0,
        }
    }

    /// Its restarts so far.
    pub fn restarts(&self) -> u32 {
        self.supervisor.total
    }

    /// Looks at the bridge at `now` (the graph at step `done`): the link going down or up is
    /// an event; an exit is an event and a restart by its policy — the link is a fault the
    /// graph survives, its processes wait — a due restart is started; `Err` when the policy
    /// gives up on it.
    pub fn supervise(&mut self, now: Instant, done: u64, events: &Events) -> Result<(), String> {
        self.watch_link(now, done, events);
        match &mut self.state {
            State::Up(c) => {
                let Some(status) = c.try_wait().ok().flatten() else {
                    return Ok(());
                };
                // A bridge that ends, even cleanly, cuts the graph: it is always restarted.
                match self.supervisor.on_exit(false, now) {
                    Verdict::Restart(wait) => {
                        events.warn(
                            done,
                            &format!(
                                "{NAME} exited ({status}) at step {done}: the link to the other \
                                 hosts is down; restart {} in {} ms",
                                self.supervisor.total,
                                wait.as_millis()
                            ),
                        );
                        self.state = State::RestartAt(now + wait);
                        self.link.lost(now, done, events, "its bridge exited");
                        Ok(())
                    }
                    Verdict::Done | Verdict::GiveUp(_) => {
                        let f = format!("{NAME} exited ({status}) and is not restarted again");
                        events.error(done, &f);
                        Err(f)
                    }
                }
            }
            State::RestartAt(t) if *t <= now => match launch::start(&self.node, false, 1) {
                Ok(c) => {
                    events.announce(done, &format!("restarted {NAME} (pid {})", c.id()));
                    self.state = State::Up(c);
                    self.last_report = now;
                    Ok(())
                }
                Err(e) => {
                    let f = format!("cannot restart {NAME}: {e}");
                    events.error(done, &f);
                    Err(f)
                }
            },
            _ => Ok(()),
        }
    }

    /// Reads the link reports of this host's bridge; what they change is an event. A bridge
    /// that runs but stopped reporting (hung, or stopped by a signal) is the link down too.
    fn watch_link(&mut self, now: Instant, done: u64, events: &Events) {
        while let Ok(Some(st)) = self.links.try_recv() {
            if st.host() == self.host {
                self.last_report = now;
                self.reported = true;
                self.link.report(&st, now, done, events);
            }
        }
        // Not before its first report: a bridge starting up is not silent.
        if matches!(self.state, State::Up(_))
            && self.link.up.is_some()
            && now.saturating_duration_since(self.last_report) > self.silent_after
        {
            let why = format!(
                "its bridge reported nothing for {:.1} s: hung or stopped",
                self.silent_after.as_secs_f64()
            );
            self.link.lost(now, done, events, &why);
        }
        self.link.step(now, done, events);
    }

    /// Stops it: SIGTERM, then SIGKILL after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        if let State::Up(c) = &mut self.state {
            launch::stop(c, Instant::now() + grace);
        }
        self.state = State::Gone;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hosts::HostPart;

    fn parts() -> (HostPart, HostPart) {
        let hosts = crate::hosts::two_hosts();
        (
            HostPart::of(&hosts, "robot").unwrap(),
            HostPart::of(&hosts, "learner").unwrap(),
        )
    }

    #[test]
    fn a_bridge_is_silent_after_four_probe_periods_and_at_least_2_s() {
        let z = |probe_ms| ZenohSpec {
            probe_ms,
            ..ZenohSpec::default()
        };
        assert_eq!(silence(&z(500)), Duration::from_secs(2));
        assert_eq!(silence(&z(1500)), Duration::from_secs(6));
        assert_eq!(silence(&z(10)), Duration::from_secs(2));
    }

    #[test]
    fn each_host_wakes_its_bridge_on_the_step_topics_that_leave_it() {
        let (robot, learner) = parts();
        // The frames go to the maps, the actions to the motor, the wheel commands to the
        // learner's recorder (the raw recording is made beside the logger); the percepts
        // stay on their host.
        assert_eq!(crossing(&robot), ["sensor_frame", "wheel_command"]);
        assert_eq!(crossing(&learner), ["action"]);
        // And it wakes the readers of those that arrive.
        assert_eq!(arriving(&robot), ["action"]);
        assert_eq!(arriving(&learner), ["sensor_frame", "wheel_command"]);
    }

    #[test]
    fn the_zenoh_config_names_the_hosts_endpoints_and_scouts_nothing_else() {
        let (robot, learner) = parts();
        let r = crate::plan::zenoh_json5(&robot);
        assert!(
            r.contains(r#"listen: { endpoints: ["tcp/127.0.0.1:7447"] }"#),
            "{r}"
        );
        assert!(r.contains("connect: { endpoints: [] }"), "{r}");
        let l = crate::plan::zenoh_json5(&learner);
        assert!(l.contains("listen: { endpoints: [] }"), "{l}");
        assert!(
            l.contains(r#"connect: { endpoints: ["tcp/127.0.0.1:7447"] }"#),
            "{l}"
        );
        for c in [r, l] {
            assert!(c.contains("multicast: { enabled: false }") && c.contains("mode: \"peer\""));
        }
    }

    #[test]
    fn with_the_labs_keys_the_bridge_speaks_mutual_tls_from_its_hosts_folder() {
        let hosts: std::collections::BTreeMap<String, crate::hosts::HostSpec> = toml::from_str(
            "[robot]\nruns = [\"body\", \"motor\"]\nlisten = [\"tls/0.0.0.0:7447\"]\n\
             keys = \"/etc/lab-keys\"\n[learner]\nruns = [\"sensory-map\"]\n",
        )
        .unwrap();
        let r = crate::plan::zenoh_json5(&HostPart::of(&hosts, "robot").unwrap());
        for want in [
            r#"root_ca_certificate: "/etc/lab-keys/robot/ca.pem""#,
            r#"listen_certificate: "/etc/lab-keys/robot/cert.pem""#,
            r#"listen_private_key: "/etc/lab-keys/robot/key.pem""#,
            r#"connect_certificate: "/etc/lab-keys/robot/cert.pem""#,
            r#"connect_private_key: "/etc/lab-keys/robot/key.pem""#,
            "enable_mtls: true",
            "verify_name_on_connect: true",
        ] {
            assert!(r.contains(want), "no {want} in\n{r}");
        }
        // The learner has none here: no TLS table.
        assert!(
            !crate::plan::zenoh_json5(&HostPart::of(&hosts, "learner").unwrap()).contains("tls")
        );
    }

    fn report(up: bool, rtt_us: u32) -> LinkStatus {
        let mut st = LinkStatus {
            up: up.into(),
            rtt_us,
            ..LinkStatus::default()
        };
        st.set_hosts("robot", "learner");
        st
    }

    #[test]
    fn the_link_going_down_and_coming_back_is_told_once_each_and_then_at_the_first_step_over_it() {
        let events = Events::offline("launcher");
        let mut w = LinkWatch::new("robot");
        let t0 = Instant::now();
        let at = |ms| t0 + Duration::from_millis(ms);
        // Down reports before it was ever up are no outage.
        w.report(&report(false, 0), at(0), 0, &events);
        w.report(&report(true, 1500), at(10), 0, &events);
        w.report(&report(true, 1400), at(20), 3, &events);
        w.step(at(30), 40, &events);
        // Its bridge exits at step 40, then the new one finds no peer yet: one outage.
        w.lost(at(1000), 40, &events, "its bridge exited");
        w.report(&report(false, 0), at(1500), 40, &events);
        w.report(&report(true, 2000), at(3500), 40, &events);
        // No step over it yet; then step 41 is done.
        w.step(at(3600), 40, &events);
        w.step(at(3700), 41, &events);
        w.step(at(3800), 42, &events);
        let texts: Vec<(u64, String)> = events
            .kept()
            .iter()
            .map(|e| (e.step, e.text().to_string()))
            .collect();
        let want = [
            (0, "link from 'robot' to 'learner' up (round trip 1.50 ms)"),
            (
                40,
                "link from 'robot' to 'learner' down at step 40 (its bridge exited): the robot's \
                 side stops the wheels, the learner's waits with its maps",
            ),
            (
                40,
                "link from 'robot' to 'learner' up again after 2.5 s (round trip 2.00 ms)",
            ),
            (
                41,
                "link from 'robot' to 'learner' back: down 2.5 s from step 40, steps go on at \
                 step 41",
            ),
        ];
        let want: Vec<(u64, String)> = want.iter().map(|(s, t)| (*s, t.to_string())).collect();
        assert_eq!(texts, want);
    }
}
