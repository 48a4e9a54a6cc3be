//! The spectrum pane: the latest residual window's amplitude spectrum, its peaks, a cursor;
//! the view it draws and the pane's keys.

use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::{Axis, Chart, Dataset, GraphType, Paragraph};

use super::block;
use crate::analysis::{Mode, WindowAnalysis};
use crate::workbench::tui::app::{App, Pane};
use crate::workbench::tui::keys::{self, Action};

/// The empty pane's hints, from the binding table (once: the frame shows them every time).
static ROLLING_HINT: LazyLock<String> = LazyLock::new(|| {
    format!(
        "Rolling window: waiting for samples ({}: back to the last residual).",
        keys::hint(Action::RollingWindow)
    )
});
static EMPTY_HINT: LazyLock<String> = LazyLock::new(|| {
    format!(
        "No residual window yet: make a move ({} in the jog pane).",
        keys::hint(Action::SendMove)
    )
});

/// How often the rolling spectrum is recomputed, s of rig time.
const ROLLING_EVERY_S: f64 = 0.25;

/// The last spectrum shown, with its cursor.
#[derive(Debug, Clone)]
pub struct SpectrumView {
    pub points: Vec<(f64, f64)>,
    pub modes: Vec<Mode>,
    pub cursor: usize,
    pub sample_rate_hz: f64,
    pub window: [Vec<f64>; 3],
    pub axis: usize,
    /// The pose the window was measured at, degrees (`None`: the rolling window of live
    /// samples, which belongs to no node).
    pub pose_deg: Option<Vec<f64>>,
    /// The modes' markers on the curve and their text in the title: worked out once per
    /// spectrum, not per frame.
    peaks: Vec<(f64, f64)>,
    peaks_text: String,
}

/// The spectrum pane's state.
#[derive(Debug)]
pub struct SpectrumPane {
    pub view: Option<SpectrumView>,
    /// Spectrum of the last few seconds of live samples instead of the last residual window.
    pub rolling: bool,
    /// Rig time of the last rolling spectrum asked for.
    rolling_at: f64,
    /// A rolling spectrum is being worked out (one at a time: a slow one is not queued behind).
    pub rolling_asked: bool,
    /// The last ticket given, and that of the view shown (see [`SpectrumPane::ticket`]).
    tickets: u64,
    shown: u64,
}

impl Default for SpectrumPane {
    fn default() -> Self {
        Self {
            view: None,
            rolling: false,
            rolling_at: f64::NEG_INFINITY,
            rolling_asked: false,
            tickets: 0,
            shown: 0,
        }
    }
}

impl SpectrumPane {
    /// Whether a new rolling spectrum is due at rig time `now` (and, if so, that it is asked).
    pub(crate) fn rolling_due(&mut self, now: f64) -> bool {
        if !self.rolling || self.rolling_asked || now - self.rolling_at < ROLLING_EVERY_S {
            return false;
        }
        self.rolling_at = now;
        self.rolling_asked = true;
        true
    }

    /// A number for a view asked for, in the order asked: a spectrum worked out off the UI
    /// thread may come back after a newer one was shown (a move's), and must not cover it.
    pub(crate) fn ticket(&mut self) -> u64 {
        self.tickets += 1;
        self.tickets
    }

    /// Shows an analysed window (up to `band_hi_hz`), as measured at `pose_deg`, unless a
    /// view asked for after `ticket` is shown already (then false); the rolling window keeps
    /// its cursor, any other starts at the first mode.
    pub fn show(
        &mut self,
        ticket: u64,
        a: &WindowAnalysis,
        window: [Vec<f64>; 3],
        pose_deg: Option<Vec<f64>>,
        band_hi_hz: f64,
    ) -> bool {
        if ticket < self.shown {
            return false;
        }
        self.shown = ticket;
        let axis = a.axis.map_or(0, |x| x.index());
        let points = a
            .spectrum
            .amplitude
            .iter()
            .enumerate()
            .map(|(k, &v)| (a.spectrum.freq(k), v))
            .filter(|(f, _)| *f <= band_hi_hz)
            .collect::<Vec<_>>();
        let cursor = match &self.view {
            Some(old) if self.rolling => old.cursor.min(points.len().saturating_sub(1)),
            _ => a
                .modes
                .first()
                .map_or(0, |m| points.partition_point(|p| p.0 < m.freq_hz)),
        };
        let peaks = a
            .modes
            .iter()
            .filter_map(|m| {
                let i = points
                    .partition_point(|p| p.0 < m.freq_hz)
                    .min(points.len().saturating_sub(1));
                points.get(i).map(|p| (m.freq_hz, p.1))
            })
            .collect();
        let peaks_text = a
            .modes
            .iter()
            .map(|m| match m.damping {
                Some(z) => format!("  {:.2} Hz ζ {z:.3}", m.freq_hz),
                None => format!("  {:.2} Hz", m.freq_hz),
            })
            .collect();
        self.view = Some(SpectrumView {
            points,
            modes: a.modes.clone(),
            cursor,
            sample_rate_hz: a.sample_rate_hz,
            window,
            axis,
            pose_deg,
            peaks,
            peaks_text,
        });
        true
    }

    /// The pane's own keys (`Scope::Pane(Pane::Spectrum)`; the picks edit the map, which the
    /// app does); what to say, if anything.
    pub(crate) fn act(&mut self, action: Action, key: KeyEvent) -> Option<String> {
        match action {
            Action::RollingWindow => {
                self.rolling = !self.rolling;
                self.rolling_at = f64::NEG_INFINITY;
                Some(if self.rolling {
                    "spectrum: rolling window of the live samples".into()
                } else {
                    "spectrum: the last residual window (from the next move)".into()
                })
            }
            Action::SpectrumCursor => {
                if let Some(view) = &mut self.view {
                    let step = if key.modifiers.contains(KeyModifiers::SHIFT) {
                        20
                    } else {
                        1
                    };
                    match key.code {
                        KeyCode::Left => view.cursor = view.cursor.saturating_sub(step),
                        KeyCode::Right => {
                            view.cursor =
                                (view.cursor + step).min(view.points.len().saturating_sub(1))
                        }
                        _ => {}
                    }
                }
                None
            }
            _ => None,
        }
    }
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let pane = &app.spectrum;
    if pane.view.is_none() && pane.rolling {
        let p = Paragraph::new(ROLLING_HINT.as_str())
            .style(Style::default().fg(app.theme.dim))
            .block(block(app, Pane::Spectrum, "Spectrum (rolling)".into()));
        frame.render_widget(p, area);
        return;
    }
    let Some(view) = &pane.view else {
        let p = Paragraph::new(EMPTY_HINT.as_str())
            .style(Style::default().fg(app.theme.dim))
            .block(block(app, Pane::Spectrum, "Spectrum".into()));
        frame.render_widget(p, area);
        return;
    };
    let top = view.points.iter().map(|p| p.1).fold(1e-9, f64::max);
    let f_max = view.points.last().map_or(20.0, |p| p.0);
    let (cf, ca) = view.points.get(view.cursor).copied().unwrap_or((0.0, 0.0));
    let cursor = [(cf, 0.0), (cf, top * 1.05)];
    let datasets = vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(app.theme.accent))
            .data(&view.points),
        Dataset::default()
            .marker(Marker::Block)
            .graph_type(GraphType::Scatter)
            .style(Style::default().fg(app.theme.warn))
            .data(&view.peaks),
        // Without colour the cursor is a bar, apart from the peaks' blocks and the curve's dots.
        Dataset::default()
            .marker(if app.theme.mono {
                Marker::Bar
            } else {
                Marker::Braille
            })
            .graph_type(GraphType::Line)
            .style(Style::default().fg(app.theme.focus))
            .data(&cursor),
    ];
    let source = if pane.rolling { "rolling" } else { "residual" };
    let title = format!(
        "Spectrum ({source}): cursor {cf:.2} Hz, {ca:.3} m/s²  peaks:{}",
        view.peaks_text
    );
    let label = |s: String| Span::styled(s, Style::default().fg(app.theme.dim));
    let chart = Chart::new(datasets)
        .block(block(app, Pane::Spectrum, title))
        .x_axis(Axis::default().bounds([0.0, f_max]).labels([
            label("0 Hz".into()),
            label(format!("{:.0}", f_max / 2.0)),
            label(format!("{f_max:.0} Hz")),
        ]))
        .y_axis(
            Axis::default()
                .bounds([0.0, top * 1.05])
                .labels([label("0".into()), label(format!("{top:.2}"))]),
        );
    frame.render_widget(chart, area);
}
