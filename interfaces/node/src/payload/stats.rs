//! What each process says of itself four times a second, for `somnav top`: its CPU and
//! memory, the hop of the step into it, and a few counts per port. Every figure comes from
//! the node's ports and the serve loop, so a Rust process and a Python node report alike.

use super::{Flag, Payload, put_text, text_of};
use iceoryx2::prelude::ZeroCopySend;

/// Ports a report can describe (a ring process has two, the logger about ten: the first
/// ones opened are kept).
pub const MAX_PORTS: usize = 12;

/// One port of a process: what went through it.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::PortStats@13")]
#[repr(C)]
pub struct PortStats {
    /// The topic, NUL-padded UTF-8.
    pub topic: [u8; 24],
    /// Yes for a port the process writes, no for one it reads.
    pub writes: Flag,
    /// A reader's buffer, in messages (0 for a writer).
    pub buffer: u32,
    /// Messages sent, or taken, since the process started.
    pub count: u64,
    /// A reader of a step topic: steps that never came between two it took (its buffer
    /// overflowed, or the writer skipped them). A step number going back (a restart, a
    /// replay) starts the count afresh from there.
    pub missed: u64,
    /// A reader: the most messages it found waiting at once (taken one after the other
    /// without finding its buffer empty in between).
    pub deepest: u32,
    /// A writer: the topic's readers now.
    pub readers: u32,
}

impl PortStats {
    /// The topic.
    pub fn topic(&self) -> &str {
        text_of(&self.topic)
    }

    /// Sets the topic (cut to 24 bytes).
    pub fn set_topic(&mut self, t: &str) {
        put_text(&mut self.topic, t);
    }
}

/// A process's report of itself (see the module's doc).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::ProcStats@13")]
#[repr(C)]
pub struct ProcStats {
    /// Reports this process sent before this one.
    pub number: u64,
    /// The newest step it took in or sent (0 before the first).
    pub step: u64,
    /// Milliseconds since its node opened.
    pub uptime_ms: u64,
    /// CPU time, user and system, since it started, ns.
    pub cpu_ns: u64,
    /// Resident memory, KiB.
    pub rss_kib: u64,
    /// Hops measured since it started.
    pub hops: u64,
    /// Its pid.
    pub pid: u32,
    /// CPU over the last second, percent of one core.
    pub cpu_pct: f32,
    /// The hop into it — from its input's send to its output's send — median over the last
    /// second, µs (0 with none).
    pub hop_p50_us: f32,
    /// The same, 99th percentile.
    pub hop_p99_us: f32,
    /// The hop's median over the whole run, µs.
    pub run_p50_us: f32,
    /// The hop's 99th percentile over the whole run, µs.
    pub run_p99_us: f32,
    /// Hops measured over the last second.
    pub hops_1s: u32,
    /// Used entries of `ports`.
    pub n_ports: u32,
    /// Between two of its outputs over the last second, median, µs: the body's is the
    /// graph's step time.
    pub period_p50_us: f32,
    /// The same, 99th percentile.
    pub period_p99_us: f32,
    /// Its host in a graph on several (empty on one), NUL-padded UTF-8.
    pub host: [u8; 16],
    /// Its node's name in the graph (`sim`, `q-learner`, a `[[node]]`'s), NUL-padded.
    pub name: [u8; 24],
    /// How it waits for its input (`block`, `adaptive 200 µs`), NUL-padded.
    pub wait: [u8; 24],
    /// Its ports, in the order it opened them.
    pub ports: [PortStats; MAX_PORTS],
}

impl ProcStats {
    /// Its host (empty on one host).
    pub fn host(&self) -> &str {
        text_of(&self.host)
    }

    /// Its node's name.
    pub fn name(&self) -> &str {
        text_of(&self.name)
    }

    /// How it waits.
    pub fn wait(&self) -> &str {
        text_of(&self.wait)
    }

    /// Sets the three names (each cut to its field).
    pub fn set_names(&mut self, host: &str, name: &str, wait: &str) {
        put_text(&mut self.host, host);
        put_text(&mut self.name, name);
        put_text(&mut self.wait, wait);
    }

    /// The ports used.
    pub fn ports(&self) -> &[PortStats] {
        &self.ports[..(self.n_ports as usize).min(MAX_PORTS)]
    }
}

impl Payload for ProcStats {
    const TOPIC: &'static str = "proc_stats";
    /// Every process of a host writes it (as many as its event log has).
    const MAX_PUBLISHERS: usize = 16;
}

/// Points of each curve of [`LearningCurves`].
pub const CURVE_POINTS: usize = 120;

/// The learning of the whole run so far, as the launcher keeps it: a point every `every`
/// steps, the oldest thinned to every other when the curves fill (so `every` doubles), for
/// the monitor's sparklines. Published with each status.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::LearningCurves@13")]
#[repr(C)]
pub struct LearningCurves {
    /// Steps between two points.
    pub every: u64,
    /// Used points of each curve.
    pub n: u32,
    /// The launcher's host (empty on one), NUL-padded UTF-8.
    pub host: [u8; 16],
    /// Collisions per 100 steps.
    pub collisions_100: [f32; CURVE_POINTS],
    /// Mean reward over 100 steps.
    pub reward_100: [f32; CURVE_POINTS],
    /// Neurons of the sensory map.
    pub map_size: [f32; CURVE_POINTS],
    /// The temperature of the decision.
    pub temperature: [f32; CURVE_POINTS],
    /// Share of "straight ahead" over 100 decisions.
    pub forward_100: [f32; CURVE_POINTS],
}

impl Default for LearningCurves {
    fn default() -> Self {
        LearningCurves {
            every: 1,
            n: 0,
            host: [0; 16],
            collisions_100: [0.0; CURVE_POINTS],
            reward_100: [0.0; CURVE_POINTS],
            map_size: [0.0; CURVE_POINTS],
            temperature: [0.0; CURVE_POINTS],
            forward_100: [0.0; CURVE_POINTS],
        }
    }
}

impl LearningCurves {
    /// Its host.
    pub fn host(&self) -> &str {
        text_of(&self.host)
    }

    /// Sets its host (cut to 16 bytes).
    pub fn set_host(&mut self, h: &str) {
        put_text(&mut self.host, h);
    }

    /// The five curves, in the order of the fields, each with its used points.
    pub fn curves(&self) -> [&[f32]; 5] {
        let n = (self.n as usize).min(CURVE_POINTS);
        [
            &self.collisions_100[..n],
            &self.reward_100[..n],
            &self.map_size[..n],
            &self.temperature[..n],
            &self.forward_100[..n],
        ]
    }

    /// Takes the figures of step `step` (collisions/100, reward, map size, temperature,
    /// forward share): a point if `step` is a multiple of `every`; a full set of curves is
    /// first thinned to its even points, and `every` doubled.
    pub fn push(&mut self, step: u64, point: [f32; 5]) {
        if step == 0 || !step.is_multiple_of(self.every) {
            return;
        }
        if self.n as usize == CURVE_POINTS {
            for c in self.all_mut() {
                for i in 0..CURVE_POINTS / 2 {
                    c[i] = c[2 * i + 1];
                }
            }
            self.n = (CURVE_POINTS / 2) as u32;
            self.every *= 2;
            if !step.is_multiple_of(self.every) {
                return;
            }
        }
        let at = self.n as usize;
        for (c, v) in self.all_mut().into_iter().zip(point) {
            c[at] = v;
        }
        self.n += 1;
    }

    fn all_mut(&mut self) -> [&mut [f32; CURVE_POINTS]; 5] {
        [
            &mut self.collisions_100,
            &mut self.reward_100,
            &mut self.map_size,
            &mut self.temperature,
            &mut self.forward_100,
        ]
    }
}

impl Payload for LearningCurves {
    const TOPIC: &'static str = "curves";
    /// Big and twice a second: the newest is all a reader wants.
    const MAX_BUFFER: usize = 4;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_keep_the_whole_run_in_a_fixed_number_of_points() {
        let mut c = LearningCurves::default();
        // Steps 1..=120: one point each, the value its step.
        for s in 1..=120u64 {
            c.push(s, [s as f32; 5]);
        }
        assert_eq!((c.n, c.every), (120, 1));
        // Step 121 is odd: the curves are thinned to steps 2, 4, …, 120, and every = 2.
        c.push(121, [0.0; 5]);
        assert_eq!((c.n, c.every), (60, 2));
        assert_eq!(c.curves()[0][..3], [2.0, 4.0, 6.0]);
        assert_eq!(c.curves()[4][59], 120.0);
        // Step 122 is the next point.
        c.push(122, [122.0; 5]);
        assert_eq!((c.n, c.curves()[1][60]), (61, 122.0));
        // Step 0 (none yet) is no point.
        c.push(0, [9.0; 5]);
        assert_eq!(c.n, 61);
    }
}
