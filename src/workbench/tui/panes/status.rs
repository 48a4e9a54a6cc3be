//! The status bar: rig, state, recording, last message.

use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use crate::workbench::tui::app::App;
use crate::workbench::tui::keys::{self, Action};

/// The keys the bar ends with, from the binding table (once: every frame shows them).
static KEYS_HINT: LazyLock<String> = LazyLock::new(|| {
    format!(
        "   {} help  {} quit",
        keys::hint(Action::Help),
        keys::hint(Action::Quit)
    )
});

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let state = match (&app.busy, app.stopped) {
        (Some(what), _) => Span::styled(
            match app.phase_text() {
                Some(phase) => format!(" {what} · {phase} "),
                None => format!(" {what} "),
            },
            Style::default()
                .fg(app.theme.warn)
                .add_modifier(Modifier::BOLD),
        ),
        (None, true) => Span::styled(
            " stopped ",
            Style::default()
                .fg(app.theme.error)
                .add_modifier(Modifier::BOLD),
        ),
        (None, false) => Span::styled(" idle ", Style::default().fg(app.theme.ok)),
    };
    let mut spans = vec![
        Span::styled(
            format!(" {} ", app.rig_name),
            Style::default().add_modifier(Modifier::REVERSED),
        ),
        state,
        Span::styled(
            format!("t {:.1} s ", app.now),
            Style::default().fg(app.theme.dim),
        ),
        Span::styled(
            if app.recording { "● rec " } else { "" },
            Style::default().fg(app.theme.error),
        ),
        imu_span(app),
        Span::styled(
            app.replay.as_ref().map_or(String::new(), |r| {
                let state = match (r.finished, r.paused) {
                    (true, _) => "■",
                    (false, true) => "⏸",
                    (false, false) => "▶",
                };
                format!("{state} replay {:.1}/{:.1} s {} ", r.t, r.end_s, r.speed)
            }),
            Style::default().fg(app.theme.warn),
        ),
    ];
    // A question waiting for y / n comes first, whatever else is said meanwhile: a long rig
    // name (a serial IMU bridge's) would push it off a 160-column line.
    match &app.ask {
        Some(ask) => spans.insert(
            0,
            Span::styled(
                format!("{} ", ask.question),
                Style::default()
                    .fg(app.theme.warn)
                    .add_modifier(Modifier::BOLD),
            ),
        ),
        None => spans.push(Span::styled(
            app.message.clone(),
            Style::default().fg(app.theme.text),
        )),
    }
    spans.push(Span::styled(
        KEYS_HINT.as_str(),
        Style::default().fg(app.theme.dim),
    ));
    let line = Line::from(spans);
    frame.render_widget(Paragraph::new(line), area);
}

/// The live IMU stream's losses, on rigs whose IMU can lose samples: what a flaky USB cable
/// does shows here before it spoils a window.
fn imu_span(app: &App) -> Span<'static> {
    let Some(h) = app.imu else {
        return Span::raw("");
    };
    let lossy = h.dropped_samples > 0 || h.garbage_lines > 0 || h.overflows > 0;
    let mut text = format!("IMU {} dropped {} junk", h.dropped_samples, h.garbage_lines);
    if h.overflows > 0 {
        text += &format!(" {} overflows", h.overflows);
    }
    text.push(' ');
    Span::styled(
        text,
        Style::default().fg(if lossy { app.theme.warn } else { app.theme.dim }),
    )
}
