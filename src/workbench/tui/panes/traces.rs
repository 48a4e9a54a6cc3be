//! The IMU pane: live scrolling traces of the acceleration axes (or the joint angles), the
//! state they scroll from, and the pane's keys.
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
use crate::rig::Sample;
use crate::workbench::tui::app::{App, Pane};
use crate::workbench::tui::keys::Action;

/// A rolling buffer of (t, value) points that never reallocates once full.
#[derive(Debug, Clone)]
pub struct Trace {
    points: Vec<(f64, f64)>,
    capacity: usize,
}

impl Trace {
    pub fn new(capacity: usize) -> Self {
        Self {
            points: Vec::with_capacity(2 * capacity),
            capacity,
        }
    }

    pub fn push(&mut self, t: f64, v: f64) {
        if self.points.len() == 2 * self.capacity {
            // Drop the older half in place: no allocation.
            self.points.drain(..self.capacity);
        }
        self.points.push((t, v));
    }

    /// The points from `since` on.
    pub fn since(&self, since: f64) -> &[(f64, f64)] {
        let first = self.points.partition_point(|p| p.0 < since);
        &self.points[first..]
    }

    pub fn last(&self) -> Option<(f64, f64)> {
        self.points.last().copied()
    }
}

/// The IMU pane's state: the last minute of samples, and how much of it is shown.
#[derive(Debug)]
pub struct ImuPane {
    pub accel: [Trace; 3],
    pub joints: Vec<Trace>,
    pub show_joints: bool,
    pub window_s: f64,
}

impl ImuPane {
    /// Traces for `joints` joints, a minute long at `rate_hz`.
    pub fn new(rate_hz: f64, joints: usize) -> Self {
        let capacity = (rate_hz * 60.0) as usize;
        Self {
            accel: [
                Trace::new(capacity),
                Trace::new(capacity),
                Trace::new(capacity),
            ],
            joints: (0..joints).map(|_| Trace::new(capacity)).collect(),
            show_joints: false,
            window_s: 10.0,
        }
    }

    /// Takes one sample into the traces (allocation-free).
    pub fn sample(&mut self, s: &Sample) {
        for (trace, v) in self.accel.iter_mut().zip(s.accel) {
            trace.push(s.t, v);
        }
        for (trace, v) in self.joints.iter_mut().zip(&s.joints) {
            trace.push(s.t, v.to_degrees());
        }
    }

    /// The live acceleration axes from `t0` to `t1` (rig time), one vector per axis.
    pub fn window(&self, t0: f64, t1: f64) -> [Vec<f64>; 3] {
        [0, 1, 2].map(|c| {
            self.accel[c]
                .since(t0)
                .iter()
                .take_while(|p| p.0 <= t1)
                .map(|p| p.1)
                .collect()
        })
    }

    /// The pane's keys (`Scope::Pane(Pane::Imu)`).
    pub(crate) fn act(&mut self, action: Action) {
        match action {
            Action::ShowJoints => self.show_joints = !self.show_joints,
            Action::LongerWindow => self.window_s = (self.window_s * 2.0).min(60.0),
            Action::ShorterWindow => self.window_s = (self.window_s / 2.0).max(1.25),
            _ => {}
        }
    }
}

/// About this many points per trace are drawn: the chart has a few hundred dots across.
const MAX_POINTS: usize = 600;

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let pane = &app.traces;
    let since = app.now - pane.window_s;
    let traces: Vec<(&str, &[(f64, f64)])> = if pane.show_joints {
        pane.joints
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
            .zip(&pane.accel)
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
                .marker(trace_marker(app.theme.mono, i))
                .graph_type(GraphType::Line)
                .style(Style::default().fg(app.theme.trace[i % app.theme.trace.len()]))
                .data(data)
        })
        .collect();
    let unit = if pane.show_joints { "°" } else { "m/s²" };
    let title = format!(
        "IMU: {} over {:.0} s ({unit}){}",
        if pane.show_joints {
            "joint angles"
        } else {
            "acceleration x y z"
        },
        pane.window_s,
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

/// How trace `i` is drawn: in Braille dots; without colour (mono) each axis in its own
/// marker, so that x, y and z stay apart.
fn trace_marker(mono: bool, i: usize) -> Marker {
    const MONO: [Marker; 3] = [Marker::Braille, Marker::Dot, Marker::HalfBlock];
    if mono {
        MONO[i % MONO.len()]
    } else {
        Marker::Braille
    }
}
