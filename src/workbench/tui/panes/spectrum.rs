//! The spectrum pane: the latest residual window's amplitude spectrum, its peaks, a cursor.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::symbols::Marker;
use ratatui::text::Span;
use ratatui::widgets::{Axis, Chart, Dataset, GraphType, Paragraph};

use super::block;
use crate::workbench::tui::app::{App, Pane};

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    if app.spectrum.is_none() && app.rolling {
        let p =
            Paragraph::new("Rolling window: waiting for samples (w: back to the last residual).")
                .style(Style::default().fg(app.theme.dim))
                .block(block(app, Pane::Spectrum, "Spectrum (rolling)".into()));
        frame.render_widget(p, area);
        return;
    }
    let Some(view) = &app.spectrum else {
        let p = Paragraph::new("No residual window yet: make a move (Enter in the jog pane).")
            .style(Style::default().fg(app.theme.dim))
            .block(block(app, Pane::Spectrum, "Spectrum".into()));
        frame.render_widget(p, area);
        return;
    };
    let top = view.points.iter().map(|p| p.1).fold(1e-9, f64::max);
    let f_max = view.points.last().map_or(20.0, |p| p.0);
    let (cf, ca) = view.points.get(view.cursor).copied().unwrap_or((0.0, 0.0));
    let cursor = [(cf, 0.0), (cf, top * 1.05)];
    let peaks: Vec<(f64, f64)> = view
        .modes
        .iter()
        .filter_map(|m| {
            let i = view
                .points
                .partition_point(|p| p.0 < m.freq_hz)
                .min(view.points.len().saturating_sub(1));
            view.points.get(i).map(|p| (m.freq_hz, p.1))
        })
        .collect();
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
            .data(&peaks),
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::default().fg(app.theme.focus))
            .data(&cursor),
    ];
    let peaks_text: String = view
        .modes
        .iter()
        .map(|m| match m.damping {
            Some(z) => format!("  {:.2} Hz ζ {z:.3}", m.freq_hz),
            None => format!("  {:.2} Hz", m.freq_hz),
        })
        .collect();
    let source = if app.rolling { "rolling" } else { "residual" };
    let title = format!("Spectrum ({source}): cursor {cf:.2} Hz, {ca:.3} m/s²  peaks:{peaks_text}");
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
