//! The spectrum pane: the latest residual window's amplitude spectrum, its peaks labelled on
//! the plot, a cursor; after a shaped move, the raw move's spectrum with the same start and
//! target beneath it and the chain's |H(f)| over both, in dB so that both show; 0–10 Hz
//! unless the modes lie higher (`x`: the whole band). The view it draws and the pane's keys.

use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::Paragraph;
use ratatui::widgets::canvas::{Canvas, Line as CanvasLine, Points};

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
    /// The raw move's spectrum and the chain's |H(f)| at the same frequencies, when this is a
    /// shaped move's window and both are known.
    pub compare: Option<Compare>,
}

/// What a shaped move's spectrum is drawn against.
#[derive(Debug, Clone)]
pub struct Compare {
    /// The raw move's spectrum (same start and target), if there was one.
    pub raw: Option<Vec<(f64, f64)>>,
    /// |H(f)| of the chain the move was shaped with.
    pub response: Vec<(f64, f64)>,
}

/// The zoomed axis's end, Hz, unless a mode lies near or beyond it.
const ZOOM_HZ: f64 = 10.0;
/// The range a dB plot spans below its top.
const DB_RANGE: f64 = 60.0;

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
    /// The whole band instead of 0–10 Hz.
    pub full_band: bool,
    /// The residual view while the rolling window is shown.
    kept: Option<SpectrumView>,
    /// The last drawing, copied back while the view and the focus are unchanged.
    painted: super::painted::Painted,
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
            full_band: false,
            kept: None,
            painted: Default::default(),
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
        let points = points_of(a, band_hi_hz);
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
            compare: None,
        });
        true
    }

    /// Draws the view against the raw move's spectrum `raw` and the response of the chain
    /// `shaper` (a shaped move's window).
    pub fn compare_with(&mut self, raw: Option<Vec<(f64, f64)>>, shaper: &crate::shaping::Shaper) {
        let Some(view) = &mut self.view else {
            return;
        };
        let response = view
            .points
            .iter()
            .map(|&(f, _)| (f, shaper.response(f).norm()))
            .collect();
        view.compare = Some(Compare { raw, response });
    }

    /// Forgets the kept drawing: the next frame draws the spectrum afresh (as after a move).
    pub fn redraw(&self) {
        self.painted.forget();
    }

    /// The pane's own keys (`Scope::Pane(Pane::Spectrum)`; the picks edit the map, which the
    /// app does); what to say, if anything.
    pub(crate) fn act(&mut self, action: Action, key: KeyEvent) -> Option<String> {
        match action {
            Action::RollingWindow => {
                self.rolling = !self.rolling;
                self.rolling_at = f64::NEG_INFINITY;
                // The residual window shown is kept while the rolling one plays, and back after.
                if self.rolling {
                    self.kept = self.view.clone();
                    Some("spectrum: rolling window of the live samples".into())
                } else {
                    self.view = self.kept.take();
                    self.shown = self.tickets;
                    Some(match &self.view {
                        Some(_) => "spectrum: the last residual window again".into(),
                        None => "spectrum: the last residual window (from the next move)".into(),
                    })
                }
            }
            Action::SpectrumZoom => {
                self.full_band = !self.full_band;
                None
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

/// An analysed window's amplitude spectrum up to `band_hi_hz`: (Hz, m/s²).
pub fn points_of(a: &WindowAnalysis, band_hi_hz: f64) -> Vec<(f64, f64)> {
    a.spectrum
        .amplitude
        .iter()
        .enumerate()
        .map(|(k, &v)| (a.spectrum.freq(k), v))
        .filter(|(f, _)| *f <= band_hi_hz)
        .collect()
}

/// How amplitudes fall on the plot's height: linear, or dB below a top.
#[derive(Debug, Clone, Copy)]
enum Scale {
    Linear { top: f64 },
    Db { top_db: f64 },
}

impl Scale {
    fn y(self, a: f64) -> f64 {
        match self {
            Scale::Linear { .. } => a,
            Scale::Db { top_db } => (20.0 * a.max(1e-12).log10()).max(top_db - DB_RANGE),
        }
    }

    fn bounds(self) -> [f64; 2] {
        match self {
            Scale::Linear { top } => [0.0, top * 1.08],
            Scale::Db { top_db } => [top_db - DB_RANGE, top_db + 3.0],
        }
    }
}

/// The axis's end: the band's, or 0–10 Hz unless a mode lies near or beyond it.
fn f_max(pane: &SpectrumPane, view: &SpectrumView) -> f64 {
    let band_end = view.points.last().map_or(20.0, |p| p.0);
    let highest = view.modes.iter().map(|m| m.freq_hz).fold(0.0, f64::max);
    if pane.full_band {
        band_end
    } else {
        band_end.min(ZOOM_HZ.max(1.25 * highest))
    }
}

/// Columns left of the plot for the amplitude labels (a row under it for the frequencies).
const GUTTER: u16 = 7;

/// The plot inside the pane's frame `inner`.
fn plot_of(inner: Rect) -> Rect {
    Rect {
        x: inner.x + GUTTER,
        y: inner.y,
        width: inner.width.saturating_sub(GUTTER),
        height: inner.height.saturating_sub(1),
    }
}

/// The spectrum point under column `x` of a spectrum pane drawn in `area`, if `x` is on its
/// plot.
pub(crate) fn point_at(pane: &SpectrumPane, area: Rect, x: u16) -> Option<usize> {
    let view = pane.view.as_ref()?;
    let plot = plot_of(Rect {
        x: area.x + 1,
        y: area.y + 1,
        width: area.width.saturating_sub(2),
        height: area.height.saturating_sub(2),
    });
    if x < plot.x || x >= plot.x + plot.width || plot.width < 2 {
        return None;
    }
    let f = f_max(pane, view) * f64::from(x - plot.x) / f64::from(plot.width - 1);
    let i = view.points.partition_point(|p| p.0 < f);
    Some(i.min(view.points.len().saturating_sub(1)))
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let pane = &app.spectrum;
    let key = key_of(app);
    pane.painted
        .draw(key, frame, area, |frame| draw_afresh(app, frame, area));
}

/// Everything the pane's drawing reads, folded: the view (its curves, modes, cursor, what it
/// is drawn against), the pane's switches, the focus and the theme.
fn key_of(app: &App) -> u64 {
    let pane = &app.spectrum;
    let k = super::painted::Key::default()
        .s(&app.theme.name)
        .b(app.theme.mono)
        .b(app.view.focus == Pane::Spectrum)
        .b(pane.rolling)
        .b(pane.full_band);
    let Some(view) = &pane.view else {
        return k.done();
    };
    let k = view
        .modes
        .iter()
        .fold(k.points(&view.points), |k, m| {
            k.f(m.freq_hz).f(m.amplitude).f(m.snr_db)
        })
        .points(&view.peaks)
        .u(view.cursor as u64)
        .u(view.axis as u64);
    match &view.compare {
        None => k.b(false),
        Some(c) => k
            .b(true)
            .points(&c.response)
            .points(c.raw.as_deref().unwrap_or(&[]))
            .b(c.raw.is_some()),
    }
    .done()
}

fn draw_afresh(app: &App, frame: &mut Frame, area: Rect) {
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
    let f_max = f_max(pane, view);
    let shown = |pts: &[(f64, f64)]| -> Vec<(f64, f64)> {
        pts.iter().copied().filter(|p| p.0 <= f_max).collect()
    };
    let points = shown(&view.points);
    let raw = view
        .compare
        .as_ref()
        .and_then(|c| c.raw.as_deref())
        .map(shown);
    let top = points
        .iter()
        .chain(raw.iter().flatten())
        .map(|p| p.1)
        .fold(1e-9, f64::max);
    let scale = match &view.compare {
        Some(_) => Scale::Db {
            top_db: 20.0 * top.log10(),
        },
        None => Scale::Linear { top },
    };
    let (cf, ca) = view.points.get(view.cursor).copied().unwrap_or((0.0, 0.0));
    let source = match (&view.compare, pane.rolling) {
        (_, true) => "rolling",
        (Some(c), false) if c.raw.is_some() => "shaped over raw, |H|, dB",
        (Some(_), false) => "shaped, |H|, dB",
        (None, false) => "residual",
    };
    let mut title = format!("Spectrum ({source}): cursor {cf:.2} Hz, {ca:.3} m/s²");
    if view.compare.is_none() || area.width > 120 {
        title.push_str("  peaks:");
        title.push_str(&view.peaks_text);
    }
    let b = block(app, Pane::Spectrum, title);
    let inner = b.inner(area);
    frame.render_widget(b, area);
    if inner.width < 16 || inner.height < 4 {
        return;
    }
    let plot = plot_of(inner);
    let dim = Style::default().fg(app.theme.dim);
    let [y0, y1] = scale.bounds();
    let (top_label, bottom_label) = match scale {
        Scale::Linear { top } => (format!("{top:.2}"), "0".to_string()),
        Scale::Db { .. } => ("0 dB".to_string(), format!("-{DB_RANGE:.0}")),
    };
    let buf = frame.buffer_mut();
    buf.set_stringn(inner.x, plot.y, format!("{top_label:>6}"), 6, dim);
    buf.set_stringn(
        inner.x,
        plot.y + plot.height - 1,
        format!("{bottom_label:>6}"),
        6,
        dim,
    );
    let axis_y = inner.y + inner.height - 1;
    buf.set_string(plot.x, axis_y, "0", dim);
    let mid = format!("{:.0}", f_max / 2.0);
    buf.set_string(plot.x + plot.width / 2 - 1, axis_y, &mid, dim);
    let end = format!("{f_max:.0} Hz");
    buf.set_string(
        (plot.x + plot.width).saturating_sub(end.len() as u16),
        axis_y,
        &end,
        dim,
    );
    let mono = app.theme.mono;
    let accent = app.theme.accent;
    let curve = |pts: &[(f64, f64)]| -> Vec<(f64, f64, f64, f64)> {
        pts.array_windows()
            .map(|[(x0, y0), (x1, y1)]| (*x0, scale.y(*y0), *x1, scale.y(*y1)))
            .collect()
    };
    let shaped = curve(&points);
    let raw_curve = raw.as_deref().map(curve);
    // |H| on the dB scale, 0 dB at the top: where it dips the chain cancels.
    let response: Option<Vec<(f64, f64)>> = view.compare.as_ref().map(|c| {
        let top_db = match scale {
            Scale::Db { top_db } => top_db,
            Scale::Linear { .. } => 0.0,
        };
        shown(&c.response)
            .into_iter()
            .map(|(f, h)| (f, (top_db + 20.0 * h.max(1e-12).log10()).max(y0)))
            .collect()
    });
    let peaks: Vec<(f64, f64, String)> = view
        .modes
        .iter()
        .filter(|m| m.freq_hz <= f_max)
        .zip(&view.peaks)
        .map(|(m, &(f, a))| (f, scale.y(a), format!("{:.2}", m.freq_hz)))
        .collect();
    let (raw_colour, h_colour) = (app.theme.dim, app.theme.warn);
    let (peak_colour, cursor_colour) = (app.theme.warn, app.theme.focus);
    let canvas = Canvas::default()
        .marker(Marker::Braille)
        .x_bounds([0.0, f_max])
        .y_bounds([y0, y1])
        .paint(move |ctx| {
            if let Some(raw) = &raw_curve {
                if mono {
                    // Without colour the raw curve is dotted apart from the shaped line.
                    let dots: Vec<(f64, f64)> = raw.iter().step_by(2).map(|l| (l.0, l.1)).collect();
                    ctx.draw(&Points {
                        coords: &dots,
                        color: raw_colour,
                    });
                } else {
                    for &(x1, y1, x2, y2) in raw {
                        ctx.draw(&CanvasLine {
                            x1,
                            y1,
                            x2,
                            y2,
                            color: raw_colour,
                        });
                    }
                }
                ctx.layer();
            }
            if let Some(h) = &response {
                let every = if mono { 4 } else { 1 };
                let dots: Vec<(f64, f64)> = h.iter().copied().step_by(every).collect();
                ctx.draw(&Points {
                    coords: &dots,
                    color: h_colour,
                });
                ctx.layer();
            }
            for &(x1, y1, x2, y2) in &shaped {
                ctx.draw(&CanvasLine {
                    x1,
                    y1,
                    x2,
                    y2,
                    color: accent,
                });
            }
            ctx.layer();
            ctx.draw(&CanvasLine {
                x1: cf,
                y1: y0,
                x2: cf,
                y2: y1,
                color: cursor_colour,
            });
            for (f, y, label) in &peaks {
                ctx.print(
                    *f,
                    (*y).min(y1),
                    Span::styled(format!("▲{label}"), Style::default().fg(peak_colour)),
                );
            }
        });
    frame.render_widget(canvas, plot);
}
