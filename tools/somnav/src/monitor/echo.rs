//! `somnav echo TOPIC` (each message decoded, one line each, JSON lines with `--json`) and
//! `somnav hz TOPIC` (its rate each second, and the gaps in its step numbers), as
//! `ros2 topic echo` / `hz` do. Each opens one polling reader of the topic, which costs its
//! writer a copy per message into one more buffer and no wake-up.

use somnav_node::port::Seat;
use somnav_node::raw::{Columns, ForTopic, for_topic};
use somnav_node::{Inbox, Node, Role};
use std::io::Write;
use std::time::{Duration, Instant};

/// How long a reader sleeps between two looks at an empty buffer.
const POLL: Duration = Duration::from_millis(1);

/// How often a tap looks whether its graph's launcher still runs: it ends with the graph.
const ALIVE: Duration = Duration::from_secs(1);

/// Whether the graph `graph` has a launcher on this machine (each host of a graph over
/// several runs its own).
fn runs(graph: &str) -> anyhow::Result<bool> {
    Ok(somnav_node::discovery::launcher_pid(graph)?.is_some())
}

/// Watches that the tap's graph goes on: `false` once its launcher is gone, said on stderr.
struct Lifeline<'a> {
    graph: &'a str,
    next: Instant,
}

impl Lifeline<'_> {
    fn alive(&mut self) -> anyhow::Result<bool> {
        if Instant::now() < self.next {
            return Ok(true);
        }
        self.next = Instant::now() + ALIVE;
        let on = runs(self.graph)?;
        if !on {
            eprintln!("somnav: graph '{}' ended", self.graph);
        }
        Ok(on)
    }
}

/// What a run of `echo` or `hz` is asked.
#[derive(Debug, Clone, Copy)]
pub enum Tap {
    /// Print messages: as JSON lines or not, one in `every`.
    Echo { json: bool, every: u64 },
    /// Print the rate each second, for `seconds` (none: until Ctrl-C).
    Hz { seconds: Option<f64> },
}

/// Runs `tap` on topic `topic` of graph `graph`.
pub fn run(graph: &str, topic: &str, tap: Tap) -> anyhow::Result<()> {
    let known = || {
        somnav_node::topology::TOPICS
            .iter()
            .map(|t| t.topic)
            .filter(|t| for_topic(t, Known).is_some())
            .collect::<Vec<_>>()
            .join(", ")
    };
    for_topic(topic, Run { graph, tap }).unwrap_or_else(|| {
        anyhow::bail!(
            "no topic '{topic}' in the graph's topology table; the topics are: {}",
            known()
        )
    })
}

struct Known;
impl ForTopic for Known {
    type Out = ();
    fn run<T: Columns>(self) {}
}

struct Run<'a> {
    graph: &'a str,
    tap: Tap,
}

impl ForTopic for Run<'_> {
    type Out = anyhow::Result<()>;
    fn run<T: Columns>(self) -> anyhow::Result<()> {
        anyhow::ensure!(
            runs(self.graph)?,
            "no graph '{}' runs on this machine (no launcher of it answers); `somnav status` \
             lists those that run: start it with `somnav run`, or name another with --graph",
            self.graph
        );
        let mut life = Lifeline {
            graph: self.graph,
            next: Instant::now() + ALIVE,
        };
        let node = Node::open(
            self.graph,
            &format!("tap-{}", std::process::id()),
            Role::CLIENT,
        )?;
        node.seat(Seat::Monitor, Duration::ZERO)?;
        let inbox: Inbox<T> = node.reader(T::MAX_BUFFER)?;
        match self.tap {
            Tap::Echo { json, every } => echo(&node, &inbox, &mut life, json, every.max(1)),
            Tap::Hz { seconds } => hz(&node, &inbox, &mut life, seconds),
        }
    }
}

/// A column's value as JSON: a number where it reads as one, else the text.
fn json_value(v: &str) -> serde_json::Value {
    if let Ok(i) = v.parse::<i64>() {
        return i.into();
    }
    if let Ok(u) = v.parse::<u64>() {
        return u.into();
    }
    match v.parse::<f64>() {
        Ok(f) if f.is_finite() => f.into(),
        _ => v.into(),
    }
}

/// One message as a line: `name=value` pairs, or a JSON object.
pub fn line<T: Columns>(msg: &T, json: bool) -> String {
    let pairs = T::header().into_iter().zip(msg.row());
    if json {
        let object: serde_json::Map<String, serde_json::Value> = pairs
            .map(|(k, v)| (k.to_string(), json_value(&v)))
            .collect();
        serde_json::Value::Object(object).to_string()
    } else {
        pairs
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// Prints one message in `every` until Ctrl-C, the graph's end, or until its output is
/// closed (`| head`).
fn echo<T: Columns>(
    node: &Node,
    inbox: &Inbox<T>,
    life: &mut Lifeline,
    json: bool,
    every: u64,
) -> anyhow::Result<()> {
    let out = std::io::stdout();
    let mut seen = 0u64;
    while !node.stopping() {
        let Some(msg) = inbox.try_recv()? else {
            if !life.alive()? {
                return Ok(());
            }
            std::thread::sleep(POLL);
            continue;
        };
        seen += 1;
        if !(seen - 1).is_multiple_of(every) {
            continue;
        }
        let mut o = out.lock();
        if writeln!(o, "{}", line(&msg, json)).is_err() || o.flush().is_err() {
            // The reader of our output is gone (`| head -3`): done, as `cat` is.
            return Ok(());
        }
    }
    Ok(())
}

/// The rate and the step gaps of a topic over one second.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Second {
    /// Messages in the second.
    pub messages: u64,
    /// Steps that never came between two messages (of a step topic).
    pub missing: u64,
    /// Breaks in the step numbers: a step after the next one expected.
    pub gaps: u64,
    /// The newest step.
    pub last: Option<u64>,
}

impl Second {
    /// A message of step `step` (if it has one).
    pub fn took(&mut self, step: Option<u64>) {
        self.messages += 1;
        if let Some(s) = step {
            if let Some(l) = self.last
                && s > l + 1
            {
                self.gaps += 1;
                self.missing += s - l - 1;
            }
            self.last = Some(s);
        }
    }

    /// The next second, going on from this one's newest step.
    pub fn next(&self) -> Second {
        Second {
            last: self.last,
            ..Second::default()
        }
    }
}

/// Prints the topic's rate each second (and once at the end: of `seconds`, of the graph, or
/// at Ctrl-C); ends quietly when its output is closed (`| head`).
fn hz<T: Columns>(
    node: &Node,
    inbox: &Inbox<T>,
    life: &mut Lifeline,
    seconds: Option<f64>,
) -> anyhow::Result<()> {
    let t0 = Instant::now();
    // The command line holds it to (0, a day].
    let end = seconds.and_then(|s| Duration::try_from_secs_f64(s).ok().map(|d| t0 + d));
    let mut second = Second::default();
    let mut began = t0;
    let mut total = Second::default();
    while !node.stopping() && end.is_none_or(|e| Instant::now() < e) {
        match inbox.try_recv()? {
            Some(m) => {
                second.took(m.step());
                total.took(m.step());
            }
            None => {
                if !life.alive()? {
                    break;
                }
                std::thread::sleep(POLL);
            }
        }
        let span = began.elapsed();
        if span >= Duration::from_secs(1) {
            if say(&second_line(T::TOPIC, &second, span)).is_err() {
                return Ok(()); // The reader of our output is gone (`| head -3`).
            }
            second = second.next();
            began = Instant::now();
        }
    }
    let span = t0.elapsed();
    let _ = say(&format!(
        "{}: {:.1} msgs/s over {:.1} s ({} messages), {} gaps in the step numbers ({} steps missing)",
        T::TOPIC,
        total.messages as f64 / span.as_secs_f64().max(1e-9),
        span.as_secs_f64(),
        total.messages,
        total.gaps,
        total.missing
    ));
    Ok(())
}

/// One line on stdout, flushed; an error once its reader is gone.
fn say(line: &str) -> std::io::Result<()> {
    let mut o = std::io::stdout().lock();
    writeln!(o, "{line}")?;
    o.flush()
}

fn second_line(topic: &str, s: &Second, span: Duration) -> String {
    let step = s.last.map_or(String::new(), |l| format!(", step {l}"));
    format!(
        "{topic}: {:.1} msgs/s, {} gaps ({} steps missing){step}",
        s.messages as f64 / span.as_secs_f64(),
        s.gaps,
        s.missing
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_node::payload::padded;
    use somnav_node::payload::{BodyKind, Flag, SensorFrame};

    #[test]
    fn a_frame_is_one_line_of_pairs_or_a_json_object_with_numbers_as_numbers() {
        let f = SensorFrame {
            step: 3,
            stamp_ns: 9,
            body: BodyKind::SIM,
            robot: 0,
            collided: Flag::YES,
            sensors: 3,
            ranges: padded([0.5, 1.0, 0.25]),
            raw: [0; 8],
            pose: [10.0, 20.5, -1.5],
        };
        let text = line(&f, false);
        assert!(text.starts_with("step=3 stamp_ns=9 body=1 collided=1 sensors=3 range_0=0.5"));
        let v: serde_json::Value = serde_json::from_str(&line(&f, true)).unwrap();
        assert_eq!(v["step"], 3);
        assert_eq!(v["range_2"], 0.25);
        assert_eq!(v["heading_rad"], -1.5);
    }

    #[test]
    fn text_stays_text_in_json() {
        assert_eq!(json_value("4:1 7:0.5"), serde_json::json!("4:1 7:0.5"));
        assert_eq!(json_value("NaN"), serde_json::json!("NaN"));
        assert_eq!(
            json_value("18446744073709551615"),
            serde_json::json!(u64::MAX)
        );
        assert_eq!(json_value("-3"), serde_json::json!(-3));
    }

    #[test]
    fn a_second_counts_messages_and_the_gaps_in_their_steps() {
        let mut s = Second::default();
        for step in [1, 2, 3, 6, 7, 9] {
            s.took(Some(step));
        }
        // 4, 5 and 8 never came: two gaps, three steps.
        assert_eq!((s.messages, s.gaps, s.missing, s.last), (6, 2, 3, Some(9)));
        // The next second goes on from step 9: 11 is one gap.
        let mut n = s.next();
        n.took(Some(11));
        assert_eq!((n.messages, n.gaps, n.missing), (1, 1, 1));
        // A step going back (a restart) is no gap.
        n.took(Some(5));
        assert_eq!(n.gaps, 1);
    }
}
