//! The map pane: the interpolated map (the reading moves are shaped from) over the whole pane,
//! two samples per cell, with its grid nodes, the poses A, B, C, the arm, the jog target and
//! the next move's path at their true poses; axes named by joint, a colour bar with ticks, the
//! selected node's readout; layers for each mode's frequency, damping, SNR and uncertainty;
//! while a survey runs, the nodes it has measured. Here the pane's state, keys and drawing
//! (the map itself is the session's, in the app: surveys, picks and undo change it from
//! everywhere); in [`raster`] the values sampled on the cells.
#![allow(
    clippy::indexing_slicing,
    reason = "a 2-joint heatmap: the cursor and axes are per joint of a map checked to have two, cells per row and column counted here"
)]

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::buffer::Buffer;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::block;
use crate::analysis::Mode;
use crate::method::experiment::PAPER;
use crate::workbench::raster::{self, Layer, Source};
use crate::workbench::theme::{Theme, text_on};
use crate::workbench::tui::app::{App, Pane};
use crate::workbench::tui::keys::{self, Action};

/// The keys the title names, from the binding table (once: the frame shows them every time).
static MODE_KEY: LazyLock<String> = LazyLock::new(|| keys::hint(Action::MapMode));
static LAYER_KEY: LazyLock<String> = LazyLock::new(|| keys::hint(Action::MapLayer));
static SURVEY_KEY: LazyLock<String> = LazyLock::new(|| keys::hint(Action::Survey));
static OPEN_KEY: LazyLock<String> = LazyLock::new(|| keys::hint(Action::OpenNodeWindow));

/// Columns left of the plot for joint 2's ticks (`  90° `), and right of it for the last of
/// joint 1's labels to overhang.
const GUTTER: u16 = 6;
const MARGIN: u16 = 2;
/// The fewest rows the plot keeps before the lines under it give way.
const MIN_PLOT_ROWS: u16 = 3;

/// Shades for mono, lowest to highest.
const SHADES: [char; 4] = ['░', '▒', '▓', '█'];

/// A survey node's pose (degrees) and residual window (IMU axes).
pub type NodeWindow = (Vec<f64>, [Vec<f64>; 3]);

/// The map pane's state.
#[derive(Debug)]
pub struct MapPane {
    /// The selected node: one index per axis of the grid shown.
    pub cursor: Vec<usize>,
    /// The mode shown (0: the first).
    pub mode: usize,
    /// What the cells show.
    pub layer: Layer,
    /// Each survey node's pose and residual window (IMU axes), by pose (see `pose_key`), so
    /// that any node's spectrum can be opened from the map pane and picked from.
    pub node_windows: HashMap<Vec<i64>, NodeWindow>,
    /// Peaks picked by hand this session: (node, mode, the frequency set), so that the
    /// readout says "picked" while the node still has it (an undo takes it away).
    pub picked: Vec<(usize, usize, f64)>,
    /// The last cells sampled and what from (see [`raster`]).
    memo: RefCell<Option<Memo>>,
}

/// Sampled cells and what they were sampled from.
#[derive(Debug)]
struct Memo {
    /// What the cells depend on: the map's nodes and grid (its interpolation is built from
    /// them), compared every frame, not the whole map (its fields and learned moves).
    map: Option<(Vec<Vec<Option<Mode>>>, crate::map::Meta)>,
    found: Vec<Option<Vec<Mode>>>,
    layer: Layer,
    mode: usize,
    frame: raster::Frame,
    values: std::rc::Rc<Vec<Option<f64>>>,
}

impl MapPane {
    pub fn new(axes: usize) -> Self {
        Self {
            cursor: vec![0; axes],
            mode: 0,
            layer: Layer::Frequency,
            node_windows: HashMap::new(),
            picked: Vec::new(),
            memo: RefCell::new(None),
        }
    }

    /// The pane's own keys (`Scope::Pane(Pane::Map)`; measuring a node and opening its
    /// window reach beyond the pane, which the app does), over the grid `axes` of a map
    /// with `modes` modes.
    pub(crate) fn act(&mut self, action: Action, key: KeyEvent, axes: &[Vec<f64>], modes: usize) {
        match action {
            Action::MapSelect => {
                let last = |a: usize| axes.get(a).map_or(0, |v| v.len().saturating_sub(1));
                match key.code {
                    KeyCode::Left if !axes.is_empty() => {
                        self.cursor[0] = self.cursor[0].saturating_sub(1)
                    }
                    KeyCode::Right if !axes.is_empty() => {
                        self.cursor[0] = (self.cursor[0] + 1).min(last(0))
                    }
                    KeyCode::Down if axes.len() > 1 => {
                        self.cursor[1] = self.cursor[1].saturating_sub(1)
                    }
                    KeyCode::Up if axes.len() > 1 => {
                        self.cursor[1] = (self.cursor[1] + 1).min(last(1))
                    }
                    _ => {}
                }
            }
            Action::MapMode => self.mode = (self.mode + 1) % modes.max(1),
            Action::MapLayer => self.layer = self.layer.next(true),
            _ => {}
        }
    }

    /// The values of `frame`'s cells, sampled again only when what they come from changed.
    fn values(
        &self,
        source: Source<'_>,
        axes: [&[f64]; 2],
        frame: &raster::Frame,
    ) -> std::rc::Rc<Vec<Option<f64>>> {
        let (map, found) = match source {
            Source::Map(m) => (Some(m), &[][..]),
            Source::Survey(f) => (None, f),
        };
        let mut memo = self.memo.borrow_mut();
        if let Some(m) = memo.as_ref()
            && m.layer == self.layer
            && m.mode == self.mode
            && &m.frame == frame
            && m.map.as_ref().map(|(n, meta)| (&n[..], meta)) == map.map(|m| (m.nodes(), &m.meta))
            && m.found == found
        {
            return m.values.clone();
        }
        let values = std::rc::Rc::new(raster::sample(source, axes, frame, self.layer, self.mode));
        *memo = Some(Memo {
            map: map.map(|m| (m.nodes().to_vec(), m.meta.clone())),
            found: found.to_vec(),
            layer: self.layer,
            mode: self.mode,
            frame: frame.clone(),
            values: values.clone(),
        });
        values
    }
}

/// What the pane draws from: the survey running (its own grid) or the map.
fn source_of(app: &App) -> Option<(Source<'_>, &[Vec<f64>])> {
    if app.survey.progress.is_some()
        && app.survey.remeasuring.is_none()
        && !app.survey_found().is_empty()
    {
        return Some((Source::Survey(app.survey_found()), app.survey_grid()));
    }
    app.doc
        .map
        .as_ref()
        .map(|m| (Source::Map(m), &m.meta.axes_deg[..]))
}

/// The lines under the plot, most wanted first (those that do not fit go, last first).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Footer {
    Ticks,
    Bar,
    BarTicks,
    Readout,
    Names,
    Legend,
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let pane = &app.heatmap;
    let shown = pane.layer.title(pane.mode);
    let title = match (&app.doc.map, app.survey.progress) {
        (_, Some((done, total))) => format!("Map: survey {done}/{total}… {shown}"),
        (Some(_), None) => format!("Map: {shown}  {} mode  {} layer", *MODE_KEY, *LAYER_KEY),
        (None, None) => format!("Map: no map yet ({} surveys)", *SURVEY_KEY),
    };
    let b = block(app, Pane::Map, title);
    let inner = b.inner(area);
    frame.render_widget(b, area);
    let source = source_of(app);
    let axes: &[Vec<f64>] = source.map_or(app.axes(), |(_, a)| a);
    if axes.len() < 2 {
        frame.render_widget(Paragraph::new("the heatmap shows two joints"), inner);
        return;
    }
    let Some(plot) = plot_of(inner) else {
        return;
    };
    let axes2: [&[f64]; 2] = [&axes[0], &axes[1]];
    let mut footers = vec![
        Footer::Ticks,
        Footer::Bar,
        Footer::BarTicks,
        Footer::Readout,
        Footer::Names,
        Footer::Legend,
    ];
    footers.truncate(usize::from(inner.height - plot.height));
    footers.sort_by_key(|f| match f {
        Footer::Ticks => 0,
        Footer::Names => 1,
        Footer::Bar => 2,
        Footer::BarTicks => 3,
        Footer::Readout => 4,
        Footer::Legend => 5,
    });
    let grid = raster::Frame::of(axes2, usize::from(plot.width), usize::from(plot.height));
    let values = source.map(|(s, _)| pane.values(s, axes2, &grid));
    let range = values.as_deref().and_then(|v| raster::range(v));
    let scale = Scale {
        theme: &app.theme,
        range,
    };
    let buf = frame.buffer_mut();
    if let Some(values) = &values {
        draw_cells(buf, plot, &grid, values, &scale);
    }
    let canvas = Canvas {
        area: plot,
        grid: &grid,
        values: values.as_deref().map(Vec::as_slice),
        scale: &scale,
    };
    draw_marks(app, buf, &canvas, axes2);
    draw_joint_ticks(app, buf, inner, plot, &grid, axes2);
    for (y, footer) in (plot.y + plot.height..).zip(footers) {
        let line_area = Rect {
            x: inner.x,
            y,
            width: inner.width,
            height: 1,
        };
        match footer {
            Footer::Ticks => draw_angle_ticks(app, buf, plot, y, &grid, axes2[0]),
            Footer::Names => draw_line(buf, line_area, names(app)),
            Footer::Bar => draw_bar(app, buf, plot, y, &scale),
            Footer::BarTicks => draw_bar_ticks(app, buf, plot, y, &scale, pane.layer),
            Footer::Readout => draw_line(buf, line_area, readout(app, axes2)),
            Footer::Legend => draw_line(buf, line_area, legend(app)),
        }
    }
}

/// The plot inside the pane's frame `inner`: what the lines under it leave (all six when
/// there is room), `None` when the pane is too small for one.
fn plot_of(inner: Rect) -> Option<Rect> {
    if inner.width < GUTTER + MARGIN + 4 || inner.height < MIN_PLOT_ROWS + 1 {
        return None;
    }
    let footers = (inner.height - MIN_PLOT_ROWS).min(FOOTERS);
    Some(Rect {
        x: inner.x + GUTTER,
        y: inner.y,
        width: inner.width - GUTTER - MARGIN,
        height: inner.height - footers,
    })
}

/// The lines under the plot when all fit.
const FOOTERS: u16 = 6;

/// The grid node nearest the cell (`x`, `y`) of a map pane drawn in `area`, if the cell is on
/// its plot: one index per axis.
pub(crate) fn node_at(app: &App, area: Rect, x: u16, y: u16) -> Option<Vec<usize>> {
    let axes: &[Vec<f64>] = source_of(app).map_or(app.axes(), |(_, a)| a);
    let (a1, a2) = (axes.first()?, axes.get(1)?);
    let plot = plot_of(Rect {
        x: area.x + 1,
        y: area.y + 1,
        width: area.width.saturating_sub(2),
        height: area.height.saturating_sub(2),
    })?;
    if !plot.contains(ratatui::layout::Position { x, y }) {
        return None;
    }
    let grid = raster::Frame::of([a1, a2], usize::from(plot.width), usize::from(plot.height));
    let col = usize::from(x - plot.x);
    let sub = 2 * usize::from(y - plot.y);
    let (q1, q2) = (grid.q1(col), grid.q2(sub));
    Some(vec![raster::nearest(a1, q1), raster::nearest(a2, q2)])
}

/// Colours of values over the range shown.
struct Scale<'a> {
    theme: &'a Theme,
    range: Option<(f64, f64)>,
}

impl Scale<'_> {
    /// Where `v` lies in the range, 0…1.
    fn at(&self, v: f64) -> f64 {
        match self.range {
            Some((lo, hi)) if hi > lo => ((v - lo) / (hi - lo)).clamp(0.0, 1.0),
            _ => 0.5,
        }
    }

    fn colour(&self, v: f64) -> Color {
        self.theme.heat_at(self.at(v))
    }

    fn shade(&self, t: f64) -> char {
        SHADES[((t * (SHADES.len() - 1) as f64).round() as usize).min(SHADES.len() - 1)]
    }
}

/// The plot's cells: the upper sample in the glyph's colour, the lower in the cell's (mono:
/// a shade for their mean).
fn draw_cells(
    buf: &mut Buffer,
    plot: Rect,
    grid: &raster::Frame,
    values: &[Option<f64>],
    scale: &Scale<'_>,
) {
    let cols = grid.cols;
    for row in 0..grid.rows {
        for col in 0..cols {
            let top = values[2 * row * cols + col];
            let bottom = values[(2 * row + 1) * cols + col];
            let Some(cell) = buf.cell_mut((plot.x + col as u16, plot.y + row as u16)) else {
                continue;
            };
            if scale.theme.mono {
                let mean = match (top, bottom) {
                    (Some(a), Some(b)) => Some(0.5 * (a + b)),
                    (a, b) => a.or(b),
                };
                if let Some(v) = mean {
                    cell.set_char(scale.shade(scale.at(v)));
                }
                continue;
            }
            match (top, bottom) {
                (Some(a), Some(b)) => {
                    cell.set_char('▀')
                        .set_fg(scale.colour(a))
                        .set_bg(scale.colour(b));
                }
                (Some(a), None) => {
                    cell.set_char('▀').set_fg(scale.colour(a));
                }
                (None, Some(b)) => {
                    cell.set_char('▄').set_fg(scale.colour(b));
                }
                (None, None) => {}
            }
        }
    }
}

/// The plot: where it is, how poses fall on its cells, their values and colours.
struct Canvas<'a> {
    area: Rect,
    grid: &'a raster::Frame,
    values: Option<&'a [Option<f64>]>,
    scale: &'a Scale<'a>,
}

impl Canvas<'_> {
    /// The value under `pose`'s cell (the mean of its two samples).
    fn under(&self, pose: &[f64]) -> Option<f64> {
        let (col, sub) = self.grid.cell_of(pose)?;
        let values = self.values?;
        let row = sub / 2;
        let top = values[2 * row * self.grid.cols + col];
        let bottom = values[(2 * row + 1) * self.grid.cols + col];
        match (top, bottom) {
            (Some(a), Some(b)) => Some(0.5 * (a + b)),
            (a, b) => a.or(b),
        }
    }

    /// A mark at `pose`, readable on whatever colour is under it.
    fn mark(&self, buf: &mut Buffer, pose: &[f64], symbol: char, emphasis: Modifier) {
        let Some((col, sub)) = self.grid.cell_of(pose) else {
            return;
        };
        let under = self.under(pose);
        let at = (self.area.x + col as u16, self.area.y + (sub / 2) as u16);
        let Some(cell) = buf.cell_mut(at) else {
            return;
        };
        cell.set_char(symbol);
        let theme = self.scale.theme;
        let style = if theme.mono {
            Style::default()
        } else {
            match under {
                Some(v) => {
                    let bg = self.scale.colour(v);
                    Style::default().bg(bg).fg(text_on(bg))
                }
                None => Style::default().fg(theme.text).bg(Color::Reset),
            }
        };
        cell.set_style(style.add_modifier(emphasis | Modifier::BOLD));
    }
}

/// Grid nodes, the next move's path, A, B, C, the jog target and the arm (the arm on top).
fn draw_marks(app: &App, buf: &mut Buffer, canvas: &Canvas<'_>, axes: [&[f64]; 2]) {
    let plain = Modifier::empty();
    // The path first, so that what lies on it stays visible; only at rest, where it is the
    // next move's (while the arm moves it would be redrawn every frame, over SSH too).
    let from = &app.pose_deg;
    let to = &app.jog.target_deg;
    let at_rest = app.busy.is_none();
    if at_rest && from.len() >= 2 && to.len() >= 2 && (from[0] - to[0]).hypot(from[1] - to[1]) > 0.5
    {
        let steps = 2 * usize::from(canvas.area.width.max(canvas.area.height * 2));
        for k in 1..steps {
            let t = k as f64 / steps as f64;
            let p = [
                from[0] + t * (to[0] - from[0]),
                from[1] + t * (to[1] - from[1]),
            ];
            canvas.mark(buf, &p, '·', plain);
        }
    }
    let node_state = node_states(app, axes);
    for (i, &q1) in axes[0].iter().enumerate() {
        for (j, &q2) in axes[1].iter().enumerate() {
            let symbol = match node_state(i * axes[1].len() + j) {
                NodeState::Measured => '+',
                NodeState::Missing => '?',
                NodeState::Unmeasured => '○',
            };
            let selected =
                app.heatmap.cursor.first() == Some(&i) && app.heatmap.cursor.get(1) == Some(&j);
            if selected {
                canvas.mark(buf, &[q1, q2], '◆', Modifier::REVERSED);
            } else {
                canvas.mark(buf, &[q1, q2], symbol, plain);
            }
        }
    }
    // The target under the poses: a jog to A shows the A (and the path ends there).
    if to.len() >= 2 {
        canvas.mark(buf, to, '×', plain);
    }
    for p in PAPER {
        let letter = p.name.chars().next().unwrap_or('?');
        canvas.mark(buf, &p.to_deg, letter, plain);
    }
    if from.len() >= 2 {
        canvas.mark(buf, from, '●', plain);
    }
}

/// What a node has for the mode shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum NodeState {
    Measured,
    Missing,
    Unmeasured,
}

/// Each node's state (by row-major index) for the mode shown.
fn node_states<'a>(app: &'a App, axes: [&[f64]; 2]) -> impl Fn(usize) -> NodeState + 'a {
    let n = axes[0].len() * axes[1].len();
    let mode = app.heatmap.mode;
    move |i: usize| match source_of(app) {
        Some((Source::Survey(found), _)) => match found.get(i) {
            Some(Some(modes)) if modes.get(mode).is_some() => NodeState::Measured,
            Some(Some(_)) => NodeState::Missing,
            _ => NodeState::Unmeasured,
        },
        Some((Source::Map(map), _)) if i < n => match map.node(i).get(mode) {
            Some(Some(_)) => NodeState::Measured,
            _ => NodeState::Missing,
        },
        _ => NodeState::Unmeasured,
    }
}

/// Joint 2's angles left of the plot, at their nodes' rows.
fn draw_joint_ticks(
    app: &App,
    buf: &mut Buffer,
    inner: Rect,
    plot: Rect,
    grid: &raster::Frame,
    axes: [&[f64]; 2],
) {
    let style = Style::default().fg(app.theme.dim);
    let mut used = Vec::new();
    for &q2 in axes[1] {
        let Some((_, sub)) = grid.cell_of(&[grid.lo[0], q2]) else {
            continue;
        };
        let row = sub / 2;
        if used.contains(&row) {
            continue;
        }
        used.push(row);
        let label = format!("{:>w$}", format!("{q2:.0}°"), w = usize::from(GUTTER - 1));
        buf.set_string(inner.x, plot.y + row as u16, label, style);
    }
}

/// Joint 1's angles under the plot, centred on their nodes' columns where they do not crowd.
fn draw_angle_ticks(
    app: &App,
    buf: &mut Buffer,
    plot: Rect,
    y: u16,
    grid: &raster::Frame,
    axis: &[f64],
) {
    let style = Style::default().fg(app.theme.dim);
    let mut free_from = 0u16;
    for &q1 in axis {
        let Some((col, _)) = grid.cell_of(&[q1, grid.lo[1]]) else {
            continue;
        };
        let label = format!("{q1:.0}°");
        let half = (label.chars().count() / 2) as u16;
        let x = (plot.x + col as u16).saturating_sub(half);
        if x < free_from {
            continue;
        }
        buf.set_string(x, y, &label, style);
        free_from = x + label.chars().count() as u16 + 1;
    }
}

/// The colour bar across the plot's width.
fn draw_bar(app: &App, buf: &mut Buffer, plot: Rect, y: u16, scale: &Scale<'_>) {
    if scale.range.is_none() {
        let style = Style::default().fg(app.theme.dim);
        buf.set_string(plot.x, y, "no values yet", style);
        return;
    }
    let n = plot.width.max(2);
    for c in 0..plot.width {
        let t = f64::from(c) / f64::from(n - 1);
        let Some(cell) = buf.cell_mut((plot.x + c, y)) else {
            continue;
        };
        if app.theme.mono {
            cell.set_char(scale.shade(t));
        } else {
            cell.set_char(' ').set_bg(app.theme.heat_at(t));
        }
    }
}

/// Labels under the colour bar: its ends and, where they fit, its quarters.
fn draw_bar_ticks(
    app: &App,
    buf: &mut Buffer,
    plot: Rect,
    y: u16,
    scale: &Scale<'_>,
    layer: Layer,
) {
    let Some((lo, hi)) = scale.range else {
        return;
    };
    let style = Style::default().fg(app.theme.dim);
    let stops: &[f64] = match plot.width {
        w if w >= 40 => &[0.0, 0.25, 0.5, 0.75, 1.0],
        w if w >= 20 => &[0.0, 0.5, 1.0],
        _ => &[0.0, 1.0],
    };
    let last = f64::from(plot.width.saturating_sub(1));
    for &t in stops {
        let label = layer.label(lo + t * (hi - lo));
        let len = label.chars().count() as u16;
        let centre = plot.x + (t * last).round() as u16;
        let x = centre
            .saturating_sub(len / 2)
            .min((plot.x + plot.width).saturating_sub(len))
            .max(plot.x);
        buf.set_string(x, y, &label, style);
    }
}

fn draw_line(buf: &mut Buffer, area: Rect, line: Line<'_>) {
    buf.set_line(area.x, area.y, &line, area.width);
}

/// The axes' joints: `→ shoulder (°)   ↑ elbow (°)`.
fn names(app: &App) -> Line<'static> {
    let joint = |k: usize| {
        app.profile
            .joints
            .get(k)
            .map_or_else(|| format!("joint {}", k + 1), |j| j.name.clone())
    };
    Line::from(Span::styled(
        format!(
            "{:w$}→ {} (joint 1, °)   ↑ {} (joint 2, °)",
            "",
            joint(0),
            joint(1),
            w = usize::from(GUTTER)
        ),
        Style::default().fg(app.theme.dim),
    ))
}

/// The selected node: its pose, each mode's frequency, damping and SNR, and what happened to
/// it (missing, picked, corrected).
fn readout(app: &App, axes: [&[f64]; 2]) -> Line<'static> {
    let cursor = &app.heatmap.cursor;
    let (Some(&i), Some(&j)) = (cursor.first(), cursor.get(1)) else {
        return Line::default();
    };
    let (Some(&q1), Some(&q2)) = (axes[0].get(i), axes[1].get(j)) else {
        return Line::default();
    };
    let index = i * axes[1].len() + j;
    let modes: Option<Vec<Option<Mode>>> = match source_of(app) {
        Some((Source::Survey(found), _)) => found
            .get(index)
            .cloned()
            .flatten()
            .map(|m| m.into_iter().map(Some).collect()),
        Some((Source::Map(map), _)) => map.nodes().get(index).cloned(),
        None => None,
    };
    let mut text = format!("node ({q1:.0}°, {q2:.0}°): ");
    match modes {
        None => text.push_str("not measured yet"),
        Some(modes) => {
            let parts: Vec<String> = modes
                .iter()
                .enumerate()
                .map(|(k, m)| match m {
                    None => format!("mode {} missing", k + 1),
                    Some(m) => {
                        let picked = app
                            .heatmap
                            .picked
                            .iter()
                            .any(|&(n, mk, f)| n == index && mk == k && f == m.freq_hz);
                        format!(
                            "{:.2} Hz ζ {} {:.0} dB{}",
                            m.freq_hz,
                            m.damping.map_or("?".into(), |z| format!("{z:.3}")),
                            m.snr_db,
                            if picked { " picked" } else { "" }
                        )
                    }
                })
                .collect();
            text.push_str(&parts.join(" · "));
        }
    }
    let corrected = app.doc.map.as_ref().is_some_and(|m| {
        m.corrections
            .iter()
            .any(|c| (c.pose_deg[0] - q1).abs() < 0.01 && (c.pose_deg[1] - q2).abs() < 0.01)
    });
    if corrected {
        text.push_str(" · corrected");
    }
    Line::from(Span::styled(
        format!("{:w$}{text}", "", w = usize::from(GUTTER)),
        Style::default().fg(app.theme.text),
    ))
}

/// What the marks mean.
fn legend(app: &App) -> Line<'static> {
    Line::from(Span::styled(
        format!(
            "{:w$}+ node ◆ selected ? missing ○ to measure  A B C poses  ● arm  × target  ·· path  \
             {}: spectrum",
            "",
            *OPEN_KEY,
            w = usize::from(GUTTER)
        ),
        Style::default().fg(app.theme.dim),
    ))
}
