//! The map pane: a heatmap of one mode's frequency over the joint grid, with the values where
//! they fit, missing nodes, the arm's pose and the poses A, B, C; the pane's selection, the
//! survey windows it can open, and its keys. (The map itself is the session's, in the app:
//! surveys, picks and undo change it from everywhere.)
#![allow(
    clippy::indexing_slicing,
    reason = "per joint, mode and table: lengths the profile check fixed on load or that were built alongside"
)]

use std::collections::HashMap;
use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::block;
use crate::method::experiment::PAPER;
use crate::workbench::tui::app::{App, Pane};
use crate::workbench::tui::keys::{self, Action};

/// The keys the title names, from the binding table (once: the frame shows them every time).
static MODE_KEY: LazyLock<String> = LazyLock::new(|| keys::hint(Action::MapMode));
static SURVEY_KEY: LazyLock<String> = LazyLock::new(|| keys::hint(Action::Survey));

/// Width of one cell, characters.
const CELL: usize = 7;

/// A survey node's pose (degrees) and residual window (IMU axes).
pub type NodeWindow = (Vec<f64>, [Vec<f64>; 3]);

/// The map pane's state.
#[derive(Debug)]
pub struct MapPane {
    /// The selected node: one index per axis of the grid shown.
    pub cursor: Vec<usize>,
    /// The mode shown (0: the first).
    pub mode: usize,
    /// Each survey node's pose and residual window (IMU axes), by pose (see `pose_key`), so
    /// that any node's spectrum can be opened from the map pane and picked from.
    pub node_windows: HashMap<Vec<i64>, NodeWindow>,
}

impl MapPane {
    pub fn new(axes: usize) -> Self {
        Self {
            cursor: vec![0; axes],
            mode: 0,
            node_windows: HashMap::new(),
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
            Action::MapMode => self.mode = (self.mode + 1) % modes,
            _ => {}
        }
    }
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let axes = app.axes();
    let title = match (&app.map, app.survey) {
        (_, Some((done, total))) => format!("Map: survey {done}/{total}…"),
        (Some(_), None) => format!(
            "Map: mode {} frequency (Hz), {} toggles",
            app.heatmap.mode + 1,
            *MODE_KEY
        ),
        (None, None) => format!("Map: no map yet ({} surveys)", *SURVEY_KEY),
    };
    let b = block(app, Pane::Map, title);
    let inner = b.inner(area);
    frame.render_widget(b, area);
    if axes.len() < 2 {
        frame.render_widget(Paragraph::new("the heatmap shows two joints"), inner);
        return;
    }
    let (a1, a2) = (&axes[0], &axes[1]);
    let values: Vec<Vec<Option<f64>>> = a2
        .iter()
        .enumerate()
        .map(|(j, _)| {
            a1.iter()
                .enumerate()
                .map(|(i, _)| {
                    app.map
                        .as_ref()
                        .and_then(|m| {
                            m.node(i * a2.len() + j)
                                .get(app.heatmap.mode)
                                .copied()
                                .flatten()
                        })
                        .map(|m| m.freq_hz)
                })
                .collect()
        })
        .collect();
    let known: Vec<f64> = values.iter().flatten().flatten().copied().collect();
    let (lo, hi) = known
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let marks = |i: usize, j: usize| -> String {
        let mut s = String::new();
        let near = |p: &[f64]| {
            let ci = a1
                .iter()
                .enumerate()
                .min_by(|x, y| (x.1 - p[0]).abs().total_cmp(&(y.1 - p[0]).abs()))
                .map(|x| x.0);
            let cj = a2
                .iter()
                .enumerate()
                .min_by(|x, y| (x.1 - p[1]).abs().total_cmp(&(y.1 - p[1]).abs()))
                .map(|x| x.0);
            ci == Some(i) && cj == Some(j)
        };
        for p in PAPER {
            if near(&p.to_deg) {
                s.push_str(p.name);
            }
        }
        if app.pose_deg.len() >= 2 && near(&app.pose_deg) {
            s.push('*');
        }
        s
    };
    let mut lines = Vec::new();
    // Joint 2 upwards, joint 1 across.
    for (j, row) in values.iter().enumerate().rev() {
        let mut spans = vec![Span::styled(
            format!("{:>5.0}° ", a2[j]),
            Style::default().fg(app.theme.dim),
        )];
        for (i, v) in row.iter().enumerate() {
            let cursor = &app.heatmap.cursor;
            let selected = cursor.first() == Some(&i) && cursor.get(1) == Some(&j);
            let text = match v {
                Some(f) => format!("{f:.2}{}", marks(i, j)),
                None if app.map.is_some() => format!("--{}", marks(i, j)),
                None => format!("·{}", marks(i, j)),
            };
            let mut style = match v {
                Some(f) if !app.theme.mono => {
                    let t = if hi > lo { (f - lo) / (hi - lo) } else { 0.5 };
                    let bg = app.theme.heat_at(t);
                    Style::default()
                        .bg(bg)
                        .fg(crate::workbench::theme::text_on(bg))
                }
                _ => Style::default().fg(app.theme.text),
            };
            if selected {
                style = style.add_modifier(Modifier::REVERSED | Modifier::BOLD);
            }
            spans.push(Span::styled(format!("{text:^CELL$}"), style));
        }
        lines.push(Line::from(spans));
    }
    let mut axis = vec![Span::raw("       ")];
    axis.extend(a1.iter().map(|v| {
        Span::styled(
            format!("{:^CELL$}", format!("{v:.0}°")),
            Style::default().fg(app.theme.dim),
        )
    }));
    lines.push(Line::from(axis));
    if known.is_empty() {
        lines.push(Line::from(Span::styled(
            "  A B C: the paper's poses, *: the arm",
            Style::default().fg(app.theme.dim),
        )));
    } else {
        let scale: Vec<Span> = (0..8)
            .map(|k| {
                let t = k as f64 / 7.0;
                if app.theme.mono {
                    Span::raw("")
                } else {
                    Span::styled("  ", Style::default().bg(app.theme.heat_at(t)))
                }
            })
            .collect();
        let mut legend = vec![Span::styled(
            format!("  {lo:.2} "),
            Style::default().fg(app.theme.dim),
        )];
        legend.extend(scale);
        legend.push(Span::styled(
            format!(" {hi:.2} Hz   A B C poses, * arm"),
            Style::default().fg(app.theme.dim),
        ));
        lines.push(Line::from(legend));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}
