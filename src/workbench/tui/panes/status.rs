//! The status bar: state, an error, rig, rig time, recording, learning, the IMU's losses, a
//! replay's place, the last message; the help key at the right end.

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
        "  {} help  {} quit ",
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
    // State, an error and the help key first: on a narrow terminal or with a long rig name
    // (a serial IMU bridge's, cut to half the bar) the rest is what gets cut.
    let error = app.message.starts_with("error");
    let message = Span::styled(
        app.message.clone(),
        Style::default().fg(if error {
            app.theme.error
        } else {
            app.theme.text
        }),
    );
    let mut spans = vec![state];
    if error && app.ask.is_none() {
        spans.push(message.clone());
        spans.push(Span::raw(" "));
    }
    spans.extend([
        Span::styled(
            format!(
                " {} ",
                shortened(&app.rig_name, usize::from(area.width / RIG_NAME_SHARE))
            ),
            Style::default().add_modifier(Modifier::REVERSED),
        ),
        Span::styled(
            format!(" t {:.1} s ", app.now),
            Style::default().fg(app.theme.dim),
        ),
        Span::styled(
            if app.recording { "● rec " } else { "" },
            Style::default().fg(app.theme.error),
        ),
        Span::styled(
            if app.learning { "learning " } else { "" },
            Style::default().fg(app.theme.ok),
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
    ]);
    // A question waiting for y / n comes first, whatever else is said meanwhile.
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
        None if !error => spans.push(message),
        None => {}
    }
    // The help key keeps its place at the right end.
    let hint_width = (KEYS_HINT.chars().count() as u16).min(area.width / 3);
    let left = Rect {
        width: area.width - hint_width,
        ..area
    };
    let right = Rect {
        x: area.x + left.width,
        width: hint_width,
        ..area
    };
    frame.render_widget(Paragraph::new(Line::from(spans)), left);
    frame.render_widget(
        Paragraph::new(Span::styled(
            KEYS_HINT.as_str(),
            Style::default().fg(app.theme.dim),
        ))
        .alignment(ratatui::layout::Alignment::Right),
        right,
    );
}

/// The rig's name takes at most this fraction of the bar (1/2): a serial port's by-id path
/// would leave no room for the message.
const RIG_NAME_SHARE: u16 = 2;

/// `text`, cut to `max` characters with an ellipsis.
fn shortened(text: &str, max: usize) -> String {
    if text.chars().count() <= max {
        return text.to_string();
    }
    let mut out: String = text.chars().take(max.saturating_sub(1)).collect();
    out.push('…');
    out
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

impl App {
    /// The running move's phase for the status bar: which move, what it does, and the time
    /// left where the phase has a known length (the step's stream, the residual window), else
    /// the time it has taken so far.
    pub(crate) fn phase_text(&self) -> Option<String> {
        use crate::method::moves::Phase;
        let (shaped, phase, since) = self.phase?;
        let which = if shaped { "shaped" } else { "raw" };
        let elapsed = (self.now - since).max(0.0);
        let (what, time) = match phase {
            Phase::Settling => ("settling", format!("{elapsed:.1} s")),
            Phase::Streaming { duration_s } => (
                "streaming",
                format!("{:.1} s left", (duration_s - elapsed).max(0.0)),
            ),
            Phase::Arriving => ("arriving", format!("{elapsed:.1} s")),
            Phase::Measuring { window_s } => (
                "measuring",
                format!("{:.1} s left", (window_s - elapsed).max(0.0)),
            ),
            Phase::Watching { max_s } => (
                "watching it settle",
                format!("at most {:.1} s left", (max_s - elapsed).max(0.0)),
            ),
        };
        Some(format!("{which}: {what}, {time}"))
    }
}

#[cfg(test)]
mod phase_tests {
    use super::*;
    use crate::method::moves::Phase;
    use crate::workbench::theme::{Palette, Theme};
    use crate::workbench::worker::Event;

    fn app() -> App {
        let profile = crate::profile::Profile::resolve(Some("sim")).unwrap();
        let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
        App::new(profile, theme, "sim".into(), None)
    }

    #[test]
    fn the_status_bar_shows_the_moves_phase_and_the_time_left() {
        let mut app = app();
        assert_eq!(app.phase_text(), None);
        app.event(Event::Busy("measuring: raw, then shaped".into()));
        app.now = 10.0;
        app.event(Event::Phase {
            shaped: false,
            phase: Phase::Settling,
        });
        app.now = 10.4;
        assert_eq!(app.phase_text().unwrap(), "raw: settling, 0.4 s");
        app.event(Event::Phase {
            shaped: true,
            phase: Phase::Measuring { window_s: 3.0 },
        });
        app.now = 11.2;
        assert_eq!(app.phase_text().unwrap(), "shaped: measuring, 2.2 s left");
        app.now = 20.0;
        assert_eq!(app.phase_text().unwrap(), "shaped: measuring, 0.0 s left");
        app.event(Event::Idle);
        assert_eq!(app.phase_text(), None);
    }
}
