//! The default blueprint: how a recording opens in the stock viewer.

use crate::rerun::blueprint::components::{PanelState, PlayState};
use crate::rerun::blueprint::{
    BarChartView, Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Spatial2DView,
    Spatial3DView, Tabs, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

/// The layout a recording opens with: the world (Fig. 2) and the event log on the left; the
/// learning curves (Fig. 4-5) above the map (Fig. 3), sensors and Q-values on the right. A
/// series view holds its entity and what is below it: a fleet's robots' series beside the
/// pooled one ([`crate::track::Paths::series`]). A fleet's robots in worlds of their own
/// (`own_worlds`) each have a world view of their own, in tabs beside the shared one.
pub fn blueprint(own_worlds: &[&str]) -> Blueprint {
    let series =
        |name: &str, path: &str| TimeSeriesView::new(name).with_contents([format!("{path}/**")]);
    let shared =
        Spatial2DView::new("world: robot, trail, collisions (Fig. 2)").with_origin("/world");
    let world = if own_worlds.is_empty() {
        shared.into()
    } else {
        let own = own_worlds.iter().map(|n| {
            Spatial2DView::new(format!("world of robot {n}"))
                .with_origin(format!("/worlds/{n}"))
                .into()
        });
        Tabs::new(std::iter::once(shared.into()).chain(own)).into()
    };
    let left = Vertical::new([
        world,
        TextLogView::new("events").with_origin("/events").into(),
    ])
    .with_row_shares([3.0, 1.0]);
    let curves = Horizontal::new([
        series("collisions per 100 steps (Fig. 4)", "/metrics/collisions").into(),
        series("mean reinforcement (Fig. 4)", "/metrics/reward").into(),
        series("clustering error (Fig. 5)", "/metrics/clustering_error").into(),
    ]);
    let map = Tabs::new([
        Spatial2DView::new("sensory map: left × front (Fig. 3)")
            .with_origin("/sensory_map/projection")
            .into(),
        Spatial3DView::new("sensory map: input space")
            .with_origin("/sensory_map/reference_vectors")
            .into(),
    ]);
    let signals = Tabs::new([
        series("IR sensors", "/sensors").into(),
        BarChartView::new("Q-values of the winner")
            .with_origin("/q/values")
            .into(),
        TimeSeriesView::new("Q-learner")
            .with_contents([
                "/q/temperature/**",
                "/q/reward/**",
                "/metrics/forward_share/**",
            ])
            .into(),
        series("sensory map size (neurons)", "/sensory_map/size").into(),
        series("live values (somnav set, [[change]])", "/live").into(),
        series("messages the logger missed", "/logger/gaps").into(),
    ]);
    let right = Vertical::new([
        curves.into(),
        Horizontal::new([map.into(), signals.into()]).into(),
    ]);
    // The side panels start collapsed so the views get the room; the timeline follows the
    // newest step (live: the robot now; a file: the end of the run).
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([2.0, 3.0]))
        .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
        .with_time_panel(
            TimePanel::new()
                .with_timeline("step")
                .with_play_state(PlayState::Following),
        )
}
