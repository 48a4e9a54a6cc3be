//! The IMU pane: live scrolling traces of the acceleration axes (or the joint angles).
#![allow(
    clippy::indexing_slicing,
    reason = "per joint, mode and table: lengths the profile check fixed on load or that were built alongside"
)]

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::{Axis, Chart, Dataset, GraphType};

use super::block;
use crate::workbench::tui::app::{App, Pane};

/// About this many points per trace are drawn: the chart has a few hundred dots across.
const MAX_POINTS: usize = 600;

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let since = app.now - app.window_s;
    let traces: Vec<(&str, &[(f64, f64)])> = if app.show_joints {
        app.joints
            .iter()
            .enumerate()
            .map(|(i, t)| {
                (
                    ["joint 1", "joint 2", "joint 3", "joint 4"][i.min(3)],
                    t.since(since),
                )
            })
            .collect()
    } else {
        ["x", "y", "z"]
            .iter()
            .zip(&app.accel)
            .map(|(n, t)| (*n, t.since(since)))
            .collect()
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, pts) in &traces {
        for p in pts.iter() {
            lo = lo.min(p.1);
            hi = hi.max(p.1);
        }
    }
    if hi.is_nan() || lo.is_nan() || hi <= lo {
        (lo, hi) = (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    // Every n-th point, so that a long window costs what the chart can show.
    let decimated: Vec<Vec<(f64, f64)>> = traces
        .iter()
        .map(|(_, pts)| {
            pts.iter()
                .step_by((pts.len() / MAX_POINTS).max(1))
                .copied()
                .collect()
        })
        .collect();
    let datasets: Vec<Dataset> = traces
        .iter()
        .zip(&decimated)
        .enumerate()
        .map(|(i, ((name, _), data))| {
            Dataset::default()
                .name(*name)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(app.theme.trace[i % app.theme.trace.len()]))
                .data(data)
        })
        .collect();
    let unit = if app.show_joints { "°" } else { "m/s²" };
    let title = format!(
        "IMU: {} over {:.0} s ({unit}){}",
        if app.show_joints {
            "joint angles"
        } else {
            "acceleration x y z"
        },
        app.window_s,
        traces
            .iter()
            .filter_map(|(n, p)| p.last().map(|v| format!("  {n} {:.2}", v.1)))
            .collect::<String>()
    );
    let label = |v: f64| Span::styled(format!("{v:.1}"), Style::default().fg(app.theme.dim));
    let chart = Chart::new(datasets)
        .block(block(app, Pane::Imu, title))
        .x_axis(
            Axis::default()
                .bounds([since, app.now.max(since + 1e-3)])
                .labels([label(since.max(0.0)), label(app.now)])
                .style(Style::default().fg(app.theme.dim)),
        )
        .y_axis(
            Axis::default()
                .bounds([lo - pad, hi + pad])
                .labels([label(lo), label(hi)])
                .style(Style::default().fg(app.theme.dim)),
        );
    frame.render_widget(chart, area);
}
