//! The jog pane: the target, raw or shaped, the chain the map gives there, the last result.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::block;
use crate::workbench::tui::app::{App, Pane};

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let dim = Style::default().fg(app.theme.dim);
    let text = Style::default().fg(app.theme.text);
    let mut target = vec![Span::styled("target ", dim)];
    for (i, (j, v)) in app.profile.joints.iter().zip(&app.target_deg).enumerate() {
        let style = if i == app.jog_joint {
            Style::default()
                .fg(app.theme.focus)
                .add_modifier(Modifier::BOLD | Modifier::UNDERLINED)
        } else {
            text
        };
        target.push(Span::styled(format!("{} {v:.1}°", j.name), style));
        target.push(Span::raw("  "));
    }
    let mode = if app.shaped {
        format!("shaped ({})", app.kind)
    } else {
        "raw".into()
    };
    let mut lines = vec![];
    if app.replay.is_some() {
        lines.push(Line::from(Span::styled(
            "replay: moves are not sent anywhere (no arm is connected)",
            Style::default()
                .fg(app.theme.warn)
                .add_modifier(Modifier::BOLD),
        )));
    }
    lines.extend([
        Line::from(target),
        Line::from(vec![
            Span::styled("move   ", dim),
            Span::styled(mode, text),
            Span::styled("   s: raw/shaped  t: type", dim),
        ]),
    ]);
    match app.chain() {
        Ok(c) => {
            for (k, m) in c.modes.iter().enumerate() {
                lines.push(Line::from(Span::styled(
                    format!(
                        "mode {}  {:.3} Hz  ζ {:.3}  k0 {:.3}{}",
                        k + 1,
                        m.freq_hz,
                        m.zeta,
                        m.k0,
                        if m.corrected { "  (refined)" } else { "" }
                    ),
                    text,
                )));
            }
            let times: Vec<String> = c
                .shaper
                .impulses()
                .iter()
                .map(|i| format!("{:.3}", i.t))
                .collect();
            lines.push(Line::from(Span::styled(
                format!("impulses at {} s", times.join(" ")),
                dim,
            )));
            lines.push(Line::from(Span::styled(
                format!("time penalty {:.3} s", c.shaper.duration()),
                text,
            )));
        }
        Err(e) => lines.push(Line::from(Span::styled(
            e,
            Style::default().fg(app.theme.warn),
        ))),
    }
    if let Some(last) = &app.last_move {
        let r = &last.residual;
        // From the IMU alone, as on a real arm; the truth beside it where the rig has one.
        let residual = match (r.imu_tip_p2p_mm, r.tip_p2p_mm) {
            (Some(imu), Some(truth)) => format!("{imu:.1} mm p-p (truth {truth:.1})"),
            (Some(imu), None) => format!("{imu:.1} mm p-p"),
            (None, _) => format!("– mm (IMU {:.2} m/s² p-p)", r.imu_p2p_mps2),
        };
        let settle = r.settle_s.map_or(String::new(), |s| {
            let approx = if r.settle_extrapolated { "~" } else { "" };
            format!(", settles {approx}{s:.1} s")
        });
        let quality = r
            .quality
            .as_ref()
            .filter(|q| crate::rig::imu::is_lossy(q))
            .map_or(String::new(), |q| format!(" [{q}]"));
        lines.push(Line::from(vec![
            Span::styled("last   ", dim),
            Span::styled(
                format!(
                    "{} to ({}): {residual}{settle}{quality}",
                    if last.shaped { "shaped" } else { "raw" },
                    last.to_deg
                        .iter()
                        .map(|d| format!("{d:.0}°"))
                        .collect::<Vec<_>>()
                        .join(", "),
                ),
                text,
            ),
        ]));
    }
    if let Some((raw, shaped, pct)) = app.reduction() {
        lines.push(Line::from(Span::styled(
            format!("reduction at this target: {raw:.1} → {shaped:.1} mm = {pct:.1} %"),
            Style::default()
                .fg(app.theme.ok)
                .add_modifier(Modifier::BOLD),
        )));
    }
    lines.push(Line::from(Span::styled(
        "Enter: move  m: measure raw+shaped  a/b/c: poses  h: home",
        dim,
    )));
    frame.render_widget(
        Paragraph::new(lines).block(block(app, Pane::Jog, "Jog".into())),
        area,
    );
}
