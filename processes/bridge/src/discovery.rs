//! When the bridge runs the link's discovery: iceoryx2-link's `discover` lists every service
//! of the domain and reads every node's details of each (a TOML file per node and service),
//! ~70 % of a core at one every 200 ms with a graph on each side in the debug build, which
//! starved two graphs on this 2-core machine. The domain's directories of nodes and services
//! change when a process starts, ends or creates a service; only then (and for a settling time
//! after, while the new process opens its ports) is a discovery every `fast` period needed,
//! with one every `slow` period as a backstop.

use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The names under the domain's node and service directories: what changes when a process of
/// the domain starts or ends, or a service is created or removed.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct Listing(Vec<String>);

impl Listing {
    /// Reads the names directly under `dirs` (a missing directory lists nothing); a node's
    /// own directory is one of them.
    pub fn read(dirs: &[PathBuf]) -> Self {
        let mut names = Vec::new();
        for dir in dirs {
            for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                names.push(entry.file_name().to_string_lossy().into_owned());
            }
        }
        names.sort_unstable();
        Listing(names)
    }
}

/// The schedule of discoveries: every `fast` period while the domain's listing changed within
/// `settle`, else every `slow` period.
#[derive(Debug)]
pub struct Schedule {
    fast: Duration,
    slow: Duration,
    settle: Duration,
    seen: Option<Listing>,
    changed: Instant,
    last: Option<Instant>,
}

impl Schedule {
    /// A schedule whose first look discovers (the listing is new).
    pub fn new(fast: Duration, slow: Duration, settle: Duration, now: Instant) -> Self {
        Self {
            fast,
            slow,
            settle,
            seen: None,
            changed: now,
            last: None,
        }
    }

    /// The period between looks at the listing.
    pub fn period(&self) -> Duration {
        self.fast
    }

    /// Something the listing does not show changed (the link to a peer came up or went, so
    /// the peer's services may have): discover as after a change of the listing.
    pub fn stir(&mut self, now: Instant) {
        self.changed = now;
    }

    /// Given the domain's listing `now`, whether to discover now (and counts it done).
    pub fn due(&mut self, listing: Listing, now: Instant) -> bool {
        if self.seen.as_ref() != Some(&listing) {
            self.seen = Some(listing);
            self.changed = now;
        }
        let settling = now.saturating_duration_since(self.changed) <= self.settle;
        let backstop = self
            .last
            .is_none_or(|t| now.saturating_duration_since(t) >= self.slow);
        let due = settling || backstop;
        if due {
            self.last = Some(now);
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: &[&str]) -> Listing {
        Listing(n.iter().map(|s| s.to_string()).collect())
    }

    #[test]
    fn it_discovers_while_the_domain_changes_and_then_only_on_the_backstop() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut s = Schedule::new(ms(200), ms(2000), ms(1000), t0);
        // The first look, and every look within the settling second after it.
        assert!(s.due(names(&["a"]), t0));
        assert!(s.due(names(&["a"]), t0 + ms(200)));
        assert!(s.due(names(&["a"]), t0 + ms(1000)));
        // Quiet: none until 2 s after the last discovery.
        assert!(!s.due(names(&["a"]), t0 + ms(1200)));
        assert!(!s.due(names(&["a"]), t0 + ms(2800)));
        assert!(s.due(names(&["a"]), t0 + ms(3000)));
        assert!(!s.due(names(&["a"]), t0 + ms(3200)));
        // A process starts (a new node): at once, and while it opens its ports.
        assert!(s.due(names(&["a", "b"]), t0 + ms(3400)));
        assert!(s.due(names(&["a", "b"]), t0 + ms(4400)));
        assert!(!s.due(names(&["a", "b"]), t0 + ms(4600)));
        // One ends: at once again.
        assert!(s.due(names(&["b"]), t0 + ms(4800)));
        assert!(!s.due(names(&["b"]), t0 + ms(6000)));
        // The link came back: the peer's services are looked at as after a change.
        s.stir(t0 + ms(6100));
        assert!(s.due(names(&["b"]), t0 + ms(6200)));
        assert!(s.due(names(&["b"]), t0 + ms(7000)));
        assert!(!s.due(names(&["b"]), t0 + ms(7200)));
    }

    #[test]
    fn a_listing_names_what_is_under_each_directory_and_a_missing_one_lists_nothing() {
        let dir = std::env::temp_dir().join(format!("somnav-listing-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("nodes/n1")).unwrap();
        std::fs::write(dir.join("nodes/x.node_monitor"), "").unwrap();
        let dirs = [dir.join("nodes"), dir.join("services")];
        assert_eq!(Listing::read(&dirs), names(&["n1", "x.node_monitor"]));
        std::fs::create_dir_all(dir.join("services")).unwrap();
        std::fs::write(dir.join("services/s.service"), "").unwrap();
        assert_eq!(
            Listing::read(&dirs),
            names(&["n1", "s.service", "x.node_monitor"])
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
