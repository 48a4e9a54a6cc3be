//! The status bar: a question asked, the state, the last message (a move's result, a job's
//! progress, an error), recording, learning, a replay's place, the IMU's losses, the rig time
//! and the rig's name in what room is left; the help key at the right end.

use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use crate::workbench::tui::app::{App, Severity};
use crate::workbench::tui::keys::{self, Action};

/// The keys the bar ends with, from the binding table (once: every frame shows them).
static KEYS_HINT: LazyLock<String> = LazyLock::new(|| {
    format!(
        "  {} help  {} quit ",
        keys::hint(Action::Help),
        keys::hint(Action::Quit)
    )
});

/// The same below [`FULL_HINT_WIDTH`] columns: the help key alone, which lists `q` too.
static SHORT_KEYS_HINT: LazyLock<String> =
    LazyLock::new(|| format!(" {} help ", keys::hint(Action::Help)));

/// From this width on the bar ends with the help and the quit key, below it the help key alone.
const FULL_HINT_WIDTH: u16 = 120;

/// The rig's name is drawn only with at least this many columns for it (`ab…` and a space
/// either side): less says nothing.
const MIN_RIG_NAME: usize = 5;

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let state = match (&app.busy, &app.fault, app.stopped) {
        (Some(what), _, _) => Span::styled(
            match app.phase_text() {
                Some(phase) => format!(" {what} · {phase} "),
                None => format!(" {what} "),
            },
            Style::default()
                .fg(app.theme.warn)
                .add_modifier(Modifier::BOLD),
        ),
        // A rig fault stays said: the workbench's way out of it is to quit (the session then
        // ends in error), so the arm is not idle whatever the worker does meanwhile.
        (None, Some(_), _) => Span::styled(
            " fault ",
            Style::default()
                .fg(app.theme.error)
                .add_modifier(Modifier::BOLD | Modifier::REVERSED),
        ),
        (None, None, true) => Span::styled(
            " stopped ",
            Style::default()
                .fg(app.theme.error)
                .add_modifier(Modifier::BOLD),
        ),
        (None, None, false) => Span::styled(" idle ", Style::default().fg(app.theme.ok)),
    };
    // The help key keeps its place at the right end, but for a question: that says its own
    // keys, and needs the room (a survey's, on hardware, with its time).
    let hint = if app.ask.is_some() {
        ""
    } else if area.width >= FULL_HINT_WIDTH {
        KEYS_HINT.as_str()
    } else {
        SHORT_KEYS_HINT.as_str()
    };
    let hint_width = (width(hint) as u16).min(area.width / 3);
    let left = Rect {
        width: area.width - hint_width,
        ..area
    };
    let right = Rect {
        x: area.x + left.width,
        width: hint_width,
        ..area
    };
    frame.render_widget(
        Paragraph::new(Line::from(spans(app, state, left.width))),
        left,
    );
    frame.render_widget(
        Paragraph::new(Span::styled(hint, Style::default().fg(app.theme.dim)))
            .alignment(ratatui::layout::Alignment::Right),
        right,
    );
}

/// The bar left of the help key, `columns` wide, by priority: a question waiting for y / n,
/// the state (a job's progress), the message (a move's result, a survey's progress, an
/// error), then recording, learning, a replay's place and the IMU's losses as they fit, and
/// at the right end the rig time and the rig's name in what is left (cut with …: a serial
/// port's by-id path is long, and says the least).
fn spans<'a>(app: &App, state: Span<'a>, columns: u16) -> Vec<Span<'a>> {
    let mut room = usize::from(columns);
    let mut out: Vec<Span> = Vec::new();
    let take = |span: Span<'a>, out: &mut Vec<Span<'a>>, room: &mut usize, cut: bool| {
        let w = span.width();
        if w <= *room {
            *room -= w;
            out.push(span);
        } else if cut && *room > 0 {
            let text = shortened(&span.content, *room);
            *room -= width(&text);
            out.push(Span::styled(text, span.style));
        }
    };
    let error = app.message.severity() == Severity::Error;
    let text_style = Style::default().fg(if error {
        app.theme.error
    } else {
        app.theme.text
    });
    // A question comes first, whatever else is said meanwhile.
    match &app.ask {
        Some(ask) => {
            take(
                Span::styled(
                    format!("{} ", ask.question),
                    Style::default()
                        .fg(app.theme.warn)
                        .add_modifier(Modifier::BOLD),
                ),
                &mut out,
                &mut room,
                true,
            );
            take(state, &mut out, &mut room, true);
        }
        None => {
            take(state, &mut out, &mut room, true);
            take(
                Span::styled(app.message.to_string(), text_style),
                &mut out,
                &mut room,
                true,
            );
        }
    }
    // Each after a space.
    let indicators = [
        Span::raw(" "),
        Span::styled(
            if app.rec.active { "● rec " } else { "" },
            Style::default().fg(app.theme.error),
        ),
        Span::styled(
            if app.learning { "learning " } else { "" },
            Style::default().fg(app.theme.ok),
        ),
        Span::styled(
            app.rec.replay.as_ref().map_or(String::new(), |r| {
                let state = match (r.finished, r.paused) {
                    (true, _) => "■",
                    (false, true) => "⏸",
                    (false, false) => "▶",
                };
                format!("{state} replay {:.1}/{:.1} s {} ", r.t, r.end_s, r.speed)
            }),
            Style::default().fg(app.theme.warn),
        ),
        imu_span(app),
    ];
    for span in indicators {
        take(span, &mut out, &mut room, false);
    }
    // Right-aligned: the rig time, then the rig's name in what is left.
    let mut tail: Vec<Span> = Vec::new();
    take(
        Span::styled(
            format!(" t {:.1} s ", app.now),
            Style::default().fg(app.theme.dim),
        ),
        &mut tail,
        &mut room,
        false,
    );
    if room >= MIN_RIG_NAME {
        let name = shortened(&app.rig_name, room - 2);
        tail.push(Span::styled(
            format!(" {name} "),
            Style::default().add_modifier(Modifier::REVERSED),
        ));
        room -= width(&name) + 2;
    }
    out.push(Span::raw(" ".repeat(room)));
    out.extend(tail);
    out
}

/// How many columns `text` takes.
fn width(text: &str) -> usize {
    Span::raw(text).width()
}

/// `text`, cut to `max` columns with an ellipsis.
fn shortened(text: &str, max: usize) -> String {
    if width(text) <= max {
        return text.to_string();
    }
    let mut out = String::new();
    let mut used = 0;
    let mut buf = [0u8; 4];
    for c in text.chars() {
        let w = width(c.encode_utf8(&mut buf));
        if used + w + 1 > max {
            break;
        }
        used += w;
        out.push(c);
    }
    if max > 0 {
        out.push('…');
    }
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
        if let Some(node) = &self.survey.phase {
            return Some(node.line());
        }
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
