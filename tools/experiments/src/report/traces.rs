//! The robot of one seed, followed (the paper's Fig. 2 and 3): its path before and after
//! learning, then in unknown worlds with what it learnt, and its sensory map at the end.

use super::canvas::{Area, SANS, plot_err};
use crate::agent::Agent;
use crate::run::Prepared;
use plotters::prelude::*;
use somnav_interfaces::{Input, Stream, in_paper_space};
use somnav_q_learner::Selector;
use somnav_sensory_map::MapKind;
use somnav_sim::{Body, World, WorldError};

/// Steps of each trace, and of the inputs drawn under a map.
pub const TRACE_STEPS: u64 = 1000;

/// One path of the robot in one world.
#[derive(Debug, Clone)]
pub struct Trace {
    /// What it shows.
    pub title: String,
    /// The world it ran in.
    pub world: World,
    /// Positions (cm), the start first.
    pub path: Vec<(f64, f64)>,
    /// Where a move collided.
    pub hits: Vec<(f64, f64)>,
}

/// One condition's robot, followed.
#[derive(Debug, Clone)]
pub struct Followed {
    /// The condition.
    pub condition: String,
    /// Its map kind.
    pub kind: MapKind,
    /// Before learning, after learning, then one per unknown world.
    pub traces: Vec<Trace>,
    /// The map's reference vectors after learning.
    pub refs: Vec<Input>,
    /// Its topology (by position).
    pub edges: Vec<(u32, u32)>,
    /// The inputs of the last `TRACE_STEPS` learning steps.
    pub inputs: Vec<Input>,
}

/// A readable name of a map kind.
pub fn kind_name(k: MapKind) -> &'static str {
    match k {
        MapKind::Kohonen => "Kohonen map",
        MapKind::NeuralGas => "Neural Gas",
        MapKind::Gng => "Growing Neural Gas",
    }
}

/// Runs condition `p` with `seed` for `steps` in its world, tracing the first and last
/// `TRACE_STEPS`; then deploys what it learnt (maps frozen, greedy choice with the escape rule,
/// as the generalisation conditions do) for `TRACE_STEPS` in each of `unknown`.
pub fn follow(
    p: &Prepared,
    seed: u64,
    steps: u64,
    unknown: &[World],
) -> Result<Followed, WorldError> {
    let cfg = &p.condition.run;
    let mut agent = if p.fleet.is_empty() {
        Agent::new(cfg, p.world.clone(), seed)?
    } else {
        // Checked at preparation ([`Prepared::new`]): the fleet fits its worlds.
        Agent::fleet(cfg, &p.fleet, seed).map_err(|(i, message)| WorldError {
            path: p.fleet[i].world.source.clone(),
            line: None,
            message,
        })?
    };
    let n = TRACE_STEPS.min(steps);
    let at = |a: &Agent| {
        let q = a.body().pose().pos;
        (q.x, q.y)
    };
    let start = at(&agent);
    let (mut before, mut after) = (vec![start], Vec::new());
    let (mut hits_before, mut hits_after, mut inputs) = (Vec::new(), Vec::new(), Vec::new());
    let (mut t, mut prev) = (0, start);
    // A fleet's robot 0 is traced: the others learn beside it.
    agent.run_scheme(cfg, steps, |k, r, a| {
        if k > 0 {
            return;
        }
        t += 1;
        let now = at(a);
        // The first and the last n steps (they overlap in a run shorter than 2n).
        if t <= n {
            before.push(now);
            if r.collided {
                hits_before.push(now);
            }
        }
        if t > steps - n {
            if after.is_empty() {
                // The trace after learning starts where the robot stood.
                after.push(prev);
            }
            after.push(now);
            inputs.push(a.input());
            if r.collided {
                hits_after.push(now);
            }
        }
        prev = now;
    });
    let mut traces = vec![
        Trace {
            title: format!("before learning: steps 1-{n}"),
            world: p.world.clone(),
            path: before,
            hits: hits_before,
        },
        Trace {
            title: format!("after learning: steps {}-{steps}", steps - n + 1),
            world: p.world.clone(),
            path: after,
            hits: hits_after,
        },
    ];
    let refs = agent.map().reference_vectors().to_vec();
    let edges = agent.map().edges();
    let kind = agent.map().kind();
    for w in unknown {
        agent.replace_body(Body::new(
            w.clone(),
            cfg.robot.clone(),
            Stream::World.seed(seed),
        )?);
        agent.motor_mut().set_selector(Selector::Max);
        agent.motor_mut().set_escape(true);
        let mut path = vec![at(&agent)];
        let mut hits = Vec::new();
        for _ in 0..n {
            let r = agent.step(false, false)[0];
            path.push(at(&agent));
            if r.collided {
                hits.push(at(&agent));
            }
        }
        traces.push(Trace {
            // "world 2: corridors" → "world 2 (unknown)".
            title: format!("{} (unknown)", w.name.split(':').next().unwrap_or(&w.name)),
            world: w.clone(),
            path,
            hits,
        });
    }
    Ok(Followed {
        condition: p.condition.name.clone(),
        kind,
        traces,
        refs,
        edges,
        inputs,
    })
}

/// Pixel size of the traces figure.
pub fn traces_size(rows: usize, cols: usize) -> (u32, u32) {
    (20 + 380 * cols as u32, 60 + 330 * rows as u32)
}

/// Fig. 2: a row per followed robot, a column per trace; walls black, the path blue, collisions
/// red.
pub fn draw_traces(root: &Area, title: &str, robots: &[Followed]) -> anyhow::Result<()> {
    let area = root.titled(title, (SANS, 24)).map_err(plot_err)?;
    let cols = robots.iter().map(|r| r.traces.len()).max().unwrap_or(1);
    let cells = area.split_evenly((robots.len(), cols));
    for (i, robot) in robots.iter().enumerate() {
        for (j, tr) in robot.traces.iter().enumerate() {
            let cell = &cells[i * cols + j];
            let (w, h) = cell.dim_in_pixel();
            let (x, y) = equal_aspect(&tr.world, (w as f64 - 16.0, h as f64 - 44.0));
            let caption = format!(
                "{}: {}, {} collisions",
                kind_name(robot.kind),
                tr.title,
                tr.hits.len()
            );
            let mut chart = ChartBuilder::on(cell)
                .caption(caption, (SANS, 13))
                .margin(8)
                .build_cartesian_2d(x.0..x.1, y.0..y.1)
                .map_err(plot_err)?;
            chart
                .draw_series(tr.world.segments.iter().map(|s| {
                    PathElement::new(vec![(s.a.x, s.a.y), (s.b.x, s.b.y)], BLACK.stroke_width(2))
                }))
                .map_err(plot_err)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    tr.path.clone(),
                    RGBColor(31, 119, 180).mix(0.7).stroke_width(1),
                )))
                .map_err(plot_err)?;
            if let Some(&s) = tr.path.first() {
                chart
                    .draw_series(std::iter::once(Circle::new(s, 4, GREEN.filled())))
                    .map_err(plot_err)?;
            }
            chart
                .draw_series(tr.hits.iter().map(|&p| Circle::new(p, 3, RED.filled())))
                .map_err(plot_err)?;
        }
    }
    Ok(())
}

/// The world's bounds widened on one axis so a cell of `(w, h)` pixels shows it undistorted.
fn equal_aspect(world: &World, (w, h): (f64, f64)) -> ((f64, f64), (f64, f64)) {
    let (lo, hi) = world.bounds;
    let (mut x, mut y) = ((lo.x - 1.0, hi.x + 1.0), (lo.y - 1.0, hi.y + 1.0));
    let (dx, dy) = (x.1 - x.0, y.1 - y.0);
    let cell = (w / h.max(1.0)).max(1e-3);
    if dx / dy < cell {
        let grow = (dy * cell - dx) / 2.0;
        x = (x.0 - grow, x.1 + grow);
    } else {
        let grow = (dx / cell - dy) / 2.0;
        y = (y.0 - grow, y.1 + grow);
    }
    (x, y)
}

/// Pixel size of the maps figure.
pub fn maps_size(n: usize) -> (u32, u32) {
    (20 + 420 * n as u32, 500)
}

/// Fig. 3: each map's reference vectors projected on left × front sensor (near at the upper
/// left, as in the paper), over the inputs of its last steps, with its topology.
pub fn draw_maps(root: &Area, title: &str, robots: &[Followed]) -> anyhow::Result<()> {
    let area = root.titled(title, (SANS, 22)).map_err(plot_err)?;
    let cells = area.split_evenly((1, robots.len()));
    for (robot, cell) in robots.iter().zip(&cells) {
        let caption = format!(
            "{} ({} neurons, {} edges)",
            kind_name(robot.kind),
            robot.refs.len(),
            robot.edges.len()
        );
        // y is −front, labelled as front: 0 (an obstacle ahead) at the top.
        let mut chart = ChartBuilder::on(cell)
            .caption(caption, (SANS, 15))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(-0.02f64..1.02, -1.02f64..0.02)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .light_line_style(WHITE)
            .bold_line_style(RGBColor(225, 225, 225))
            .x_desc("left sensor")
            .y_desc("front sensor")
            .y_label_formatter(&|v| format!("{:.1}", -v))
            .label_style((SANS, 12))
            .axis_desc_style((SANS, 13))
            .draw()
            .map_err(plot_err)?;
        // Eight readings are drawn as the paper's three (`in_paper_space`): left × front.
        let xy = |v: &Input| {
            let [l, f, _] = in_paper_space(v.as_slice());
            (l as f64, -(f as f64))
        };
        chart
            .draw_series(
                robot
                    .inputs
                    .iter()
                    .map(|v| Circle::new(xy(v), 2, RGBColor(200, 200, 200).filled())),
            )
            .map_err(plot_err)?;
        chart
            .draw_series(robot.edges.iter().filter_map(|&(a, b)| {
                let (a, b) = (robot.refs.get(a as usize)?, robot.refs.get(b as usize)?);
                Some(PathElement::new(
                    vec![xy(a), xy(b)],
                    RGBColor(120, 120, 120).stroke_width(1),
                ))
            }))
            .map_err(plot_err)?;
        chart
            .draw_series(
                robot
                    .refs
                    .iter()
                    .map(|v| Circle::new(xy(v), 3, RGBColor(214, 39, 40).filled())),
            )
            .map_err(plot_err)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Experiment;
    use std::path::Path;

    #[test]
    fn a_followed_robot_has_its_traces_its_map_and_its_inputs() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let src = "steps = 300\nseeds = 1\n[defaults]\nworld = \"config/worlds/world1.toml\"\n\
                   [[condition]]\nname = \"g\"\nsensory_map.kind = \"gng\"\n";
        let exp = Experiment::parse(src, &root.join("config/experiments/t.toml")).unwrap();
        let p = Prepared::new(&exp.conditions[0]).unwrap();
        let w2 = World::load(&root.join("config/worlds/world2.toml")).unwrap();
        let f = follow(&p, 1, 300, std::slice::from_ref(&w2)).unwrap();
        assert_eq!(f.kind, MapKind::Gng);
        assert_eq!(f.traces.len(), 3);
        // A run shorter than 2 × 1000 steps: "before" and "after" are the same 300 steps.
        let (before, after, unknown) = (&f.traces[0], &f.traces[1], &f.traces[2]);
        assert_eq!(before.path.len(), 301, "the start and a position per step");
        assert_eq!(after.path, before.path);
        assert_eq!(before.path[0], (p.world.start.x, p.world.start.y));
        assert_eq!(unknown.path.len(), 301);
        assert_eq!(unknown.path[0], (w2.start.x, w2.start.y));
        assert_eq!(unknown.title, "world 2 (unknown)");
        for t in &f.traces {
            assert!(t.hits.iter().all(|h| t.path.contains(h)));
        }
        // The map after 300 steps: 2 units and one every 50 steps, joined by edges.
        assert_eq!(f.refs.len(), 8);
        assert!(f.edges.len() >= 7);
        assert_eq!(f.inputs.len(), 300);
    }

    #[test]
    fn equal_aspect_widens_the_short_side_only() {
        let src = r#"
name = "w"
outer = [[0, 0], [80, 0], [80, 60], [0, 60], [0, 0]]
[start]
x = 10.0
y = 10.0
heading_deg = 0.0
"#;
        let w = World::parse(src, std::path::Path::new("w.toml")).unwrap();
        // A square cell: the 82 × 62 cm view (1 cm margin) becomes 82 × 82.
        let (x, y) = equal_aspect(&w, (100.0, 100.0));
        assert_eq!(x, (-1.0, 81.0));
        assert!(
            (y.0 + 11.0).abs() < 1e-9 && (y.1 - 71.0).abs() < 1e-9,
            "{y:?}"
        );
    }
}
