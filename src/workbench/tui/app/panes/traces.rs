//! The IMU pane: live scrolling traces of the acceleration axes (or the joint angles), each
//! move marked where its command began (raw or shaped) and ended; scaled to the residual after
//! the last move's command (the transient clipped, and the title says so) unless `g` asks for
//! the whole window; the state they scroll from, and the pane's keys.
#![allow(
    clippy::indexing_slicing,
    reason = "per trace axis (three accelerometer axes, the profile's joints) and a palette indexed modulo its length"
)]

use ratatui::Frame;
use ratatui::layout::{Constraint, Rect};
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::{Axis, Chart, Dataset, GraphType};

use super::block;
use crate::rig::Sample;
use crate::workbench::tui::app::{App, Pane};
use crate::workbench::tui::keys::{self, Action};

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
    /// The moves of the last minute: command start and end (rig time), shaped or raw.
    pub marks: Vec<MoveMark>,
    /// Scale to the whole window, transient included (`g`), instead of the residual.
    pub whole_scale: bool,
    /// A past move's residual shown instead of the live traces (the history's Enter), until
    /// Esc or the next job.
    pub recalled: Option<Recalled>,
}

/// A move's residual window shown again: its axes and, for a shaped move, its raw move's.
#[derive(Debug, Clone)]
pub struct Recalled {
    /// What it is: "shaped move from (0°, 0°) to (45°, 45°) at 12.3 s".
    pub what: String,
    pub axes: [Vec<f64>; 3],
    pub raw: Option<[Vec<f64>; 3]>,
    pub sample_rate_hz: f64,
}

/// Where a move's command began and ended on the traces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveMark {
    pub start_s: f64,
    pub end_s: f64,
    pub shaped: bool,
}

/// Marks kept (a minute of moves at the shortest).
const MAX_MARKS: usize = 64;
/// The residual after a command must span this much of the window before the scale follows
/// it, s.
const MIN_RESIDUAL_S: f64 = 0.5;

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
            marks: Vec::new(),
            whole_scale: false,
            recalled: None,
        }
    }

    /// A move done: marked on the traces.
    pub fn mark(&mut self, mark: MoveMark) {
        if self.marks.len() == MAX_MARKS {
            self.marks.remove(0);
        }
        self.marks.push(mark);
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
            Action::WholeScale => self.whole_scale = !self.whole_scale,
            Action::LiveTraces => self.recalled = None,
            _ => {}
        }
    }
}

/// About this many points per trace are drawn: the chart has a few hundred dots across.
const MAX_POINTS: usize = 600;

/// A recalled move's residual: its three axes about their means against the time after the
/// command ended, and its raw move's liveliest axis under them.
fn draw_recalled(app: &App, frame: &mut Frame, area: Rect, r: &Recalled) {
    let fs = r.sample_rate_hz.max(1e-9);
    let about_mean = |v: &[f64]| -> Vec<(f64, f64)> {
        let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
        v.iter()
            .enumerate()
            .map(|(i, x)| (i as f64 / fs, x - mean))
            .collect()
    };
    /// A curve: its legend, its points, its colour.
    type Series = (String, Vec<(f64, f64)>, ratatui::style::Color);
    let mut series: Vec<Series> = Vec::new();
    if let Some(raw) = &r.raw {
        let axis = crate::method::moves::liveliest_axis(raw);
        series.push((
            format!("raw {}", ["x", "y", "z"][axis]),
            about_mean(&raw[axis]),
            app.theme.dim,
        ));
    }
    for (i, name) in ["x", "y", "z"].iter().enumerate() {
        series.push((
            (*name).to_string(),
            about_mean(&r.axes[i]),
            app.theme.trace[i % app.theme.trace.len()],
        ));
    }
    let end = series
        .iter()
        .filter_map(|s| s.1.last().map(|p| p.0))
        .fold(0.1, f64::max);
    let top = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1.abs()))
        .filter(|v| v.is_finite())
        .fold(1e-6, f64::max)
        * 1.05;
    let datasets: Vec<Dataset> = series
        .iter()
        .enumerate()
        .map(|(i, (name, data, colour))| {
            Dataset::default()
                .name(name.as_str())
                .marker(trace_marker(app.theme.mono, i))
                .graph_type(GraphType::Line)
                .style(Style::default().fg(*colour))
                .data(data)
        })
        .collect();
    let label = |v: f64| Span::styled(format!("{v:.1}"), Style::default().fg(app.theme.dim));
    let title = format!(
        "IMU: {} again (m/s² about each axis's mean; {} live)",
        r.what,
        keys::hint(Action::LiveTraces)
    );
    let chart = Chart::new(datasets)
        .block(block(app, Pane::Imu, title))
        .hidden_legend_constraints((Constraint::Ratio(1, 3), Constraint::Ratio(2, 3)))
        .x_axis(
            Axis::default()
                .bounds([0.0, end])
                .labels([label(0.0), label(end)])
                .style(Style::default().fg(app.theme.dim)),
        )
        .y_axis(
            Axis::default()
                .bounds([-top, top])
                .labels([label(-top), label(top)])
                .style(Style::default().fg(app.theme.dim)),
        );
    frame.render_widget(chart, area);
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    if let Some(r) = &app.traces.recalled {
        draw_recalled(app, frame, area, r);
        return;
    }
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
    // The residual after the last command in view, if enough of it shows: the ±1 m/s² that
    // matters, not the move's ±30.
    let residual_from = pane
        .marks
        .iter()
        .rev()
        .find(|m| m.end_s >= since)
        .map(|m| m.end_s)
        .filter(|&end| !pane.whole_scale && !pane.show_joints && app.now - end >= MIN_RESIDUAL_S);
    // On the residual scale each axis is drawn about its mean after the command (gravity
    // would otherwise set the scale); on the whole window as measured.
    let offsets: Vec<f64> = traces
        .iter()
        .map(|(_, pts)| {
            let Some(from) = residual_from else {
                return 0.0;
            };
            let (sum, n) = pts
                .iter()
                .filter(|p| p.0 >= from)
                .fold((0.0, 0usize), |(s, n), p| (s + p.1, n + 1));
            if n == 0 { 0.0 } else { sum / n as f64 }
        })
        .collect();
    let range = |from: f64| {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for ((_, pts), off) in traces.iter().zip(&offsets) {
            for p in pts.iter().filter(|p| p.0 >= from) {
                lo = lo.min(p.1 - off);
                hi = hi.max(p.1 - off);
            }
        }
        (lo, hi)
    };
    let (all_lo, all_hi) = range(since);
    let (mut lo, mut hi) = residual_from.map_or((all_lo, all_hi), range);
    if hi.is_nan() || lo.is_nan() || hi <= lo {
        (lo, hi) = (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0);
    }
    let clipped = all_lo < lo - 1e-9 || all_hi > hi + 1e-9;
    let pad = 0.05 * (hi - lo);
    // Every n-th point, so that a long window costs what the chart can show: two points per
    // Braille dot column.
    let max_points = (4 * usize::from(area.width)).clamp(100, MAX_POINTS);
    let decimated: Vec<Vec<(f64, f64)>> = traces
        .iter()
        .zip(&offsets)
        .map(|((_, pts), off)| {
            pts.iter()
                .step_by((pts.len() / max_points).max(1))
                .map(|p| (p.0, p.1 - off))
                .collect()
        })
        .collect();
    let mut datasets: Vec<Dataset> = traces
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
    // Each move's command start (raw or shaped) and end, as vertical dotted lines.
    let (y0, y1) = (lo - pad, hi + pad);
    let vertical = |t: f64| (0..=24).map(move |k| (t, y0 + (y1 - y0) * f64::from(k) / 24.0));
    let in_view = |t: &f64| *t >= since && *t <= app.now;
    let starts = |shaped: bool| -> Vec<(f64, f64)> {
        pane.marks
            .iter()
            .filter(|m| m.shaped == shaped)
            .map(|m| m.start_s)
            .filter(in_view)
            .flat_map(vertical)
            .collect()
    };
    let ends: Vec<(f64, f64)> = pane
        .marks
        .iter()
        .map(|m| m.end_s)
        .filter(in_view)
        .flat_map(vertical)
        .collect();
    let (raw_starts, shaped_starts) = (starts(false), starts(true));
    let mark_marker = if app.theme.mono {
        Marker::Bar
    } else {
        Marker::Braille
    };
    for (name, data, colour) in [
        ("raw", &raw_starts, app.theme.warn),
        ("shaped", &shaped_starts, app.theme.ok),
        ("end", &ends, app.theme.dim),
    ] {
        if !data.is_empty() {
            datasets.push(
                Dataset::default()
                    .name(name)
                    .marker(mark_marker)
                    .graph_type(GraphType::Scatter)
                    .style(Style::default().fg(colour))
                    .data(data),
            );
        }
    }
    let unit = if pane.show_joints { "°" } else { "m/s²" };
    let scale = match (residual_from, clipped) {
        (Some(_), true) => {
            format!(" residual about each axis's mean ({all_lo:.0}…{all_hi:.0} clipped)")
        }
        (Some(_), false) => " residual about each axis's mean".into(),
        (None, _) => String::new(),
    };
    let title = format!(
        "IMU: {} over {:.0} s ({unit}){scale}{}",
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
        .hidden_legend_constraints((Constraint::Ratio(1, 3), Constraint::Ratio(2, 3)))
        .x_axis(
            Axis::default()
                .bounds([since, app.now.max(since + 1e-3)])
                .labels([label(since.max(0.0)), label(app.now)])
                .style(Style::default().fg(app.theme.dim)),
        )
        .y_axis(
            Axis::default()
                .bounds([y0, y1])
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
