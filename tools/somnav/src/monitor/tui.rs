//! `somnav top`'s terminal UI: the snapshot redrawn four times a second, and the keys that
//! act on the graph (each in a thread of its own, so the screen keeps refreshing while the
//! launcher answers): `s` swap the body, `f` freeze or unfreeze learning, `p` set a
//! parameter, `c` write the checkpoints now, `q` quit, `Q` stop the graph (asked first).

use super::view::{Curves, Snapshot, Watch};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Cell, Paragraph, Row, Sparkline, Table};
use ratatui::{DefaultTerminal, Frame};
use somnav_node::payload::BodyKind;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The screen's refresh: 4 Hz.
const REFRESH: Duration = Duration::from_millis(250);

/// What the bottom line is doing.
enum Mode {
    /// Showing the keys, or the last answer.
    Keys,
    /// Reading `KEY VALUE` for `p`.
    Prompt(String),
    /// Asking whether to stop the graph.
    Confirm,
}

/// The monitor's state between two frames.
struct Screen {
    watch: Watch,
    mode: Mode,
    /// The last answer to a key, and when it came.
    said: Option<(Instant, String)>,
    answers: mpsc::Receiver<String>,
    ask: mpsc::Sender<String>,
}

/// Runs the UI until `q` (or `Q` confirmed, or Ctrl-C).
pub fn run(watch: Watch) -> anyhow::Result<()> {
    let mut terminal = ratatui::try_init().map_err(|e| {
        anyhow::anyhow!("cannot open the terminal for somnav top ({e}); use --once")
    })?;
    // A signal (SIGHUP: its terminal closed; SIGTERM; SIGINT) ends the monitor even while
    // crossterm waits on a terminal that is gone (its poll then never returns).
    std::thread::spawn(|| {
        while !somnav_node::port::stop_requested() {
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(300));
        let _ = ratatui::try_restore();
        std::process::exit(0);
    });
    let (ask, answers) = mpsc::channel();
    let mut screen = Screen {
        watch,
        mode: Mode::Keys,
        said: None,
        answers,
        ask,
    };
    let result = screen.run(&mut terminal);
    ratatui::restore();
    result
}

impl Screen {
    fn run(&mut self, terminal: &mut DefaultTerminal) -> anyhow::Result<()> {
        let mut next = Instant::now();
        loop {
            // SIGHUP (its terminal closed), SIGTERM, SIGINT: the monitor ends.
            if somnav_node::port::stop_requested() {
                return Ok(());
            }
            if Instant::now() >= next {
                self.watch.poll()?;
                while let Ok(a) = self.answers.try_recv() {
                    self.said = Some((Instant::now(), a));
                }
                let snap = self.watch.snapshot();
                terminal.draw(|f| self.draw(f, &snap))?;
                next = Instant::now() + REFRESH;
            }
            let left = next.saturating_duration_since(Instant::now());
            if event::poll(left)?
                && let Event::Key(k) = event::read()?
                && k.kind == KeyEventKind::Press
                && (interrupts(k.code, k.modifiers) || !self.key(k.code))
            {
                return Ok(());
            }
            if matches!(self.mode, Mode::Prompt(_) | Mode::Confirm) {
                // Typing shows at once.
                next = next.min(Instant::now() + Duration::from_millis(30));
            }
        }
    }

    /// Acts on a key; false to quit.
    ///
    /// (Ctrl-C and Ctrl-\\ are taken before, in every mode: [`interrupts`].)
    fn key(&mut self, code: KeyCode) -> bool {
        match std::mem::replace(&mut self.mode, Mode::Keys) {
            Mode::Prompt(mut text) => match code {
                KeyCode::Enter => self.set(&text),
                KeyCode::Esc => {}
                KeyCode::Backspace => {
                    text.pop();
                    self.mode = Mode::Prompt(text);
                }
                KeyCode::Char(c) => {
                    text.push(c);
                    self.mode = Mode::Prompt(text);
                }
                _ => self.mode = Mode::Prompt(text),
            },
            Mode::Confirm => {
                if code == KeyCode::Char('y') {
                    self.stop_graph();
                    return false;
                }
                self.said = Some((Instant::now(), "the graph goes on".into()));
            }
            Mode::Keys => match code {
                KeyCode::Char('q') | KeyCode::Esc => return false,
                KeyCode::Char('Q') => self.mode = Mode::Confirm,
                KeyCode::Char('p') => self.mode = Mode::Prompt(String::new()),
                KeyCode::Char('s') => self.swap(),
                KeyCode::Char('f') => self.freeze(),
                KeyCode::Char('c') => {
                    let graph = self.watch.graph.clone();
                    self.in_background("asking for the checkpoints", move || {
                        crate::live_client::checkpoints(&graph)
                    });
                }
                _ => {}
            },
        }
        true
    }

    /// Runs `job` in a thread; its answer (or error) shows on the bottom line.
    fn in_background(
        &mut self,
        doing: &str,
        job: impl FnOnce() -> anyhow::Result<String> + Send + 'static,
    ) {
        self.said = Some((Instant::now(), format!("{doing} …")));
        let tx = self.ask.clone();
        std::thread::spawn(move || {
            let line = job().unwrap_or_else(|e| format!("refused: {e:#}"));
            let _ = tx.send(line);
        });
    }

    /// `s`: the other body (the simulator for the Khepera, the Khepera for the simulator).
    fn swap(&mut self) {
        let snap = self.watch.snapshot();
        let now = snap
            .processes
            .iter()
            .find(|p| p.state == "up" && (p.name == "sim" || p.name == "khepera"));
        let to = match now.map(|p| p.name.as_str()) {
            Some("sim") => BodyKind::KHEPERA,
            _ => BodyKind::SIM,
        };
        let graph = self.watch.graph.clone();
        self.in_background(&format!("swapping to {}", to.name()), move || {
            let (done, text) = crate::client::ask_swap(None, to, &graph)?;
            anyhow::ensure!(done, "{text}");
            Ok(format!("swap: {text}"))
        });
    }

    /// `f`: learning frozen if it learns, learning again if frozen.
    fn freeze(&mut self) {
        let graph = self.watch.graph.clone();
        self.in_background("asking learning.frozen", move || {
            let frozen = crate::live_client::value_of("learning.frozen", &graph)? == "true";
            let to = if frozen { "false" } else { "true" };
            let answer = crate::live_client::change("learning.frozen", to, &graph)?;
            Ok(format!("learning.frozen = {to}: {answer}"))
        });
    }

    /// `p` then Enter: `KEY VALUE` set as `somnav set` does.
    fn set(&mut self, text: &str) {
        let Some((key, value)) = text.trim().split_once(char::is_whitespace) else {
            self.said = Some((
                Instant::now(),
                "p: type KEY VALUE, e.g. q_learner.temperature 0.05".into(),
            ));
            return;
        };
        let (key, value) = (key.to_string(), value.trim().to_string());
        let graph = self.watch.graph.clone();
        self.in_background(&format!("setting {key}"), move || {
            let answer = crate::live_client::change(&key, &value, &graph)?;
            Ok(format!("{key} = {value}: {answer}"))
        });
    }

    /// `Q` confirmed: the launcher of this machine is asked to stop (SIGTERM, as Ctrl-C on
    /// its terminal would), which stops the graph in order.
    fn stop_graph(&mut self) {
        if let Ok(Some(pid)) = somnav_node::discovery::launcher_pid(&self.watch.graph) {
            // SAFETY: kill only sends a signal to the launcher's pid.
            unsafe {
                libc::kill(pid as libc::pid_t, libc::SIGTERM);
            }
        }
    }

    fn draw(&self, f: &mut Frame, s: &Snapshot) {
        let area = f.area();
        let bottom = self.bottom_line();
        if area.width < 80 {
            let mut lines: Vec<Line> = super::table(s, area.width as usize)
                .into_iter()
                .map(Line::from)
                .collect();
            lines.push(Line::from(bottom));
            f.render_widget(Paragraph::new(lines), area);
            return;
        }
        let procs = s.processes.len() as u16 + 3;
        let topics = s.topics.len() as u16 + 3;
        let links = if s.links.is_empty() {
            0
        } else {
            s.links.len() as u16 + 2
        };
        // The hosts' lines, then a fleet's robots' (under their header).
        let head_lines = s.hosts.len().max(1) + super::robot_lines(s).len();
        let [head, p_area, t_area, l_area, curves, _, foot] = Layout::vertical([
            Constraint::Length(head_lines as u16),
            Constraint::Length(procs),
            Constraint::Length(topics),
            Constraint::Length(links),
            Constraint::Max(17),
            Constraint::Min(0),
            Constraint::Length(1),
        ])
        .areas(area);
        let mut header: Vec<Line> = super::table(s, area.width as usize)
            .into_iter()
            .take(s.hosts.len() + super::robot_lines(s).len())
            .map(Line::from)
            .collect();
        if header.is_empty() {
            header.push(Line::from(format!(
                "graph {}: no launcher heard yet",
                s.graph
            )));
        }
        f.render_widget(Paragraph::new(header), head);
        f.render_widget(processes(s), p_area);
        f.render_widget(topics_table(s), t_area);
        if links > 0 {
            let lines: Vec<Line> = s
                .links
                .iter()
                .map(|l| {
                    Line::from(format!(
                        "{} -> {}: {}  rtt {}/{} µs (median/p99)  down {} times",
                        l.host,
                        l.peer,
                        if l.up { "up" } else { "DOWN" },
                        l.rtt_median_us,
                        l.rtt_p99_us,
                        l.downs
                    ))
                })
                .collect();
            f.render_widget(
                Paragraph::new(lines).block(Block::bordered().title(" links ")),
                l_area,
            );
        }
        draw_curves(f, curves, &self.watch.curves());
        f.render_widget(
            Paragraph::new(bottom).style(Style::default().add_modifier(Modifier::REVERSED)),
            foot,
        );
    }

    fn bottom_line(&self) -> String {
        match &self.mode {
            Mode::Prompt(t) => format!("set KEY VALUE (Enter, Esc): {t}_"),
            Mode::Confirm => "stop the graph? y = stop it, any other key = no".into(),
            Mode::Keys => match &self.said {
                Some((at, text)) if at.elapsed() < Duration::from_secs(8) => text.clone(),
                _ => "s swap body · f freeze/unfreeze · p set a parameter · c checkpoint · q quit · Q stop the graph".into(),
            },
        }
    }
}

/// The processes table.
fn processes(s: &Snapshot) -> Table<'static> {
    let dash = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    let rows = s.processes.iter().map(|p| {
        let style = match p.state.as_str() {
            "up" => Style::default(),
            s if s.starts_with("restarting") => Style::default().fg(Color::Yellow),
            _ => Style::default().fg(Color::Red),
        };
        Row::new(vec![
            Cell::from(p.host.clone()),
            Cell::from(p.name.clone()),
            Cell::from(p.pid.to_string()),
            Cell::from(p.state.clone()),
            Cell::from(p.restarts.to_string()),
            Cell::from(dash(p.cpu_pct.map(|c| format!("{c:.1}")))),
            Cell::from(dash(p.rss_kib.map(|k| format!("{:.1}", k as f64 / 1024.0)))),
            Cell::from(dash(p.step.map(|s| s.to_string()))),
            Cell::from(dash(
                p.hop
                    .as_ref()
                    .map(|h| format!("{:.0}/{:.0}", h.p50_us, h.p99_us)),
            )),
            Cell::from(dash(
                p.hop
                    .as_ref()
                    .map(|h| format!("{:.0}/{:.0}", h.run_p50_us, h.run_p99_us)),
            )),
            Cell::from(p.wait.clone().unwrap_or_default()),
        ])
        .style(style)
    });
    Table::new(
        rows,
        [
            Constraint::Length(8),
            Constraint::Length(12),
            Constraint::Length(7),
            Constraint::Length(18),
            Constraint::Length(3),
            Constraint::Length(6),
            Constraint::Length(7),
            Constraint::Length(8),
            Constraint::Length(11),
            Constraint::Length(11),
            Constraint::Min(6),
        ],
    )
    .header(Row::new(super::PROCESS_COLUMNS).style(Style::default().add_modifier(Modifier::BOLD)))
    .block(
        Block::bordered().title(" processes (hop: p50/p99 from its input's send to its output's) "),
    )
}

/// The topics table.
fn topics_table(s: &Snapshot) -> Table<'static> {
    let rows = s.topics.iter().map(|t| {
        Row::new(vec![
            t.topic.clone(),
            t.writers.join(","),
            t.readers.join(","),
            t.msgs_per_s
                .map_or_else(|| "-".into(), |r| format!("{r:.1}")),
            if t.readers.is_empty() {
                "-".into()
            } else {
                format!("{}/{}", t.deepest, t.buffer)
            },
            t.missed.to_string(),
        ])
    });
    Table::new(
        rows,
        [
            Constraint::Length(14),
            Constraint::Length(20),
            Constraint::Min(20),
            Constraint::Length(9),
            Constraint::Length(9),
            Constraint::Length(7),
        ],
    )
    .header(
        Row::new(["topic", "writers", "readers", "msgs/s", "deepest", "missed"])
            .style(Style::default().add_modifier(Modifier::BOLD)),
    )
    .block(Block::bordered().title(" topics "))
}

/// The learning curves since the monitor started, each a sparkline with its newest value.
fn draw_curves(f: &mut Frame, area: Rect, c: &Curves) {
    let curves: [(&str, &Vec<f32>); 5] = [
        ("collisions/100", &c.collisions_100),
        ("reward", &c.reward_100),
        ("map size", &c.map_size),
        ("temperature", &c.temperature),
        ("forward", &c.forward_100),
    ];
    if area.height < 3 {
        return;
    }
    let title = match c.every {
        0 => " learning (no step yet) ".to_string(),
        1 => " learning: the run so far, a point a step ".to_string(),
        n => format!(" learning: the run so far, a point every {n} steps "),
    };
    let block = Block::bordered().title(title);
    let inner = block.inner(area);
    f.render_widget(block, area);
    // Up to three lines a curve: a taller sparkline draws finer.
    let each = (inner.height / curves.len() as u16).clamp(1, 3);
    let rows = Layout::vertical(vec![Constraint::Length(each); curves.len()]).split(inner);
    for ((name, values), row) in curves.iter().zip(rows.iter()) {
        let [label, line] =
            Layout::horizontal([Constraint::Length(26), Constraint::Min(0)]).areas(*row);
        let newest = values.last().copied().unwrap_or(0.0);
        f.render_widget(Paragraph::new(format!("{name:<15} {newest:>9.3}")), label);
        f.render_widget(
            Sparkline::default().data(scaled(values, line.width as usize)),
            line,
        );
    }
}

/// The newest `width` values of a curve as bars of 0-100 between its least and greatest.
fn scaled(values: &[f32], width: usize) -> Vec<u64> {
    let tail = &values[values.len().saturating_sub(width)..];
    let (lo, hi) = tail
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), v| {
            (l.min(*v), h.max(*v))
        });
    tail.iter()
        .map(|v| {
            if hi > lo {
                (((v - lo) / (hi - lo)) * 100.0).round() as u64 + 1
            } else {
                50
            }
        })
        .collect()
}

/// Whether a key is the terminal's interrupt or quit (Ctrl-C, Ctrl-\\): the raw mode the UI
/// draws in turns them into keys, and they leave as `q` does, the terminal restored.
fn interrupts(code: KeyCode, modifiers: KeyModifiers) -> bool {
    modifiers.contains(KeyModifiers::CONTROL) && matches!(code, KeyCode::Char('c' | '\\' | '4'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ctrl_c_and_ctrl_backslash_leave_as_q_does() {
        assert!(interrupts(KeyCode::Char('c'), KeyModifiers::CONTROL));
        assert!(interrupts(KeyCode::Char('\\'), KeyModifiers::CONTROL));
        assert!(!interrupts(KeyCode::Char('c'), KeyModifiers::NONE));
        assert!(!interrupts(KeyCode::Char('p'), KeyModifiers::CONTROL));
    }

    #[test]
    fn a_curve_is_scaled_between_its_least_and_greatest_newest_values() {
        assert_eq!(scaled(&[0.0, 0.5, 1.0], 10), vec![1, 51, 101]);
        // Only the newest that fit; a flat curve sits in the middle.
        assert_eq!(scaled(&[9.0, 2.0, 2.0], 2), vec![50, 50]);
        assert!(scaled(&[], 5).is_empty());
    }
}
