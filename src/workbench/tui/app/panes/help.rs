//! The help overlay: every key, from the table the key handling dispatches from, then what the
//! symbols and colours on screen mean; sized to the terminal, wrapped to its width, scrolled
//! with ↑/↓, PgUp/PgDn, Home and End.

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph};

use crate::workbench::tui::app::App;
use crate::workbench::tui::keys::{self, Action};

/// Columns the key names take.
const KEY_COLUMN: usize = 17;
/// The widest the overlay gets.
const MAX_WIDTH: u16 = 110;

/// What the screen's symbols and colours mean, after the keys (colour: the theme's name for
/// it, if the line shows one).
fn symbols(app: &App) -> Vec<(&'static str, String, Option<Color>)> {
    let t = &app.theme;
    let trace = |i: usize| t.trace.get(i).copied();
    vec![
        (
            "IMU x y z",
            "the accelerometer's axes (mono: Braille, dots, half blocks)".into(),
            trace(0),
        ),
        (
            "Spectrum ▏",
            "the cursor; peaks found are marked and listed in the title".into(),
            Some(t.accent),
        ),
        (
            "Map + ◆",
            "a grid node; the selected node (its readout is under the map)".into(),
            None,
        ),
        (
            "Map ? ○",
            "a node missing the mode shown; a node the survey has not measured yet".into(),
            None,
        ),
        (
            "Map A B C",
            "the paper's poses, where they are (not on the nearest node)".into(),
            None,
        ),
        (
            "Map ● × ··",
            "the arm; the jog target; the next move's path in joint space".into(),
            None,
        ),
        (
            "Map colours",
            "low to high over the colour bar's range (mono: ░ ▒ ▓ █)".into(),
            t.heat.first().copied(),
        ),
        (
            "green",
            "a result: a reduction, a map saved".into(),
            Some(t.ok),
        ),
        (
            "yellow",
            "a warning: a refusal, lost samples, a node that does not fit".into(),
            Some(t.warn),
        ),
        (
            "red",
            "an error; the rig failed (the arm holds)".into(),
            Some(t.error),
        ),
        (
            "status bar",
            "state · an error · rig · rig time · the last message (History: e keeps them all)"
                .into(),
            None,
        ),
        (
            "mouse",
            "click: focus a pane or a tab, select a node, place the spectrum cursor, select a \
             history line; wheel: the traces' time span, the spectrum's band, scrolling; \
             Shift-drag selects text"
                .into(),
            None,
        ),
    ]
}

/// Splits `text` into lines of at most `width` characters, at spaces.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(8);
    let mut out = vec![String::new()];
    for word in text.split(' ') {
        let last = out.last_mut().expect("one line at least");
        let len = last.chars().count();
        if len > 0 && len + 1 + word.chars().count() > width {
            out.push(word.to_string());
        } else {
            if len > 0 {
                last.push(' ');
            }
            last.push_str(word);
        }
    }
    out
}

/// Where the overlay goes on a screen of `area`.
pub(crate) fn overlay(area: Rect) -> Rect {
    let width = area
        .width
        .saturating_sub(4)
        .min(MAX_WIDTH)
        .max(area.width.min(40));
    let height = area.height.saturating_sub(2).max(area.height.min(5));
    Rect {
        x: area.x + (area.width - width) / 2,
        y: area.y + (area.height - height) / 2,
        width,
        height,
    }
}

/// Every line of the help for an overlay `width` wide (inside its frame).
pub(crate) fn content(app: &App, width: u16) -> Vec<Line<'static>> {
    let text_width = usize::from(width).saturating_sub(KEY_COLUMN + 1);
    let key_style = Style::default()
        .fg(app.theme.focus)
        .add_modifier(Modifier::BOLD);
    let mut lines = Vec::new();
    let mut entry = |label: &str, what: &str, colour: Option<Color>| {
        for (i, part) in wrap(what, text_width).into_iter().enumerate() {
            let label = if i == 0 { label } else { "" };
            let style = match colour {
                Some(c) if i == 0 && !app.theme.mono => Style::default().fg(c),
                _ => Style::default().fg(app.theme.text),
            };
            lines.push(Line::from(vec![
                Span::styled(format!(" {label:<w$}", w = KEY_COLUMN - 1), key_style),
                Span::styled(part, style),
            ]));
        }
    };
    for (k, what) in keys::help_lines() {
        entry(k, what, None);
    }
    let heading = Style::default()
        .fg(app.theme.dim)
        .add_modifier(Modifier::BOLD);
    let symbols = symbols(app);
    lines.push(Line::default());
    lines.push(Line::from(Span::styled(" Symbols and colours", heading)));
    let mut entry = |label: &str, what: &str, colour: Option<Color>| {
        for (i, part) in wrap(what, text_width).into_iter().enumerate() {
            let label = if i == 0 { label } else { "" };
            let label_style = match colour {
                Some(c) if !app.theme.mono => Style::default().fg(c).add_modifier(Modifier::BOLD),
                _ => key_style,
            };
            lines.push(Line::from(vec![
                Span::styled(format!(" {label:<w$}", w = KEY_COLUMN - 1), label_style),
                Span::styled(part, Style::default().fg(app.theme.text)),
            ]));
        }
    };
    for (label, what, colour) in &symbols {
        entry(label, what, *colour);
    }
    lines
}

/// The first line that can be shown for `total` lines in `rows` (the end in view).
pub(crate) fn last_scroll(total: usize, rows: u16) -> usize {
    total.saturating_sub(usize::from(rows))
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let r = overlay(area);
    let inner_rows = r.height.saturating_sub(2);
    let lines = content(app, r.width.saturating_sub(2));
    let total = lines.len();
    let first = app.view.help_scroll.min(last_scroll(total, inner_rows));
    let shown = usize::from(inner_rows).min(total - first);
    let title = if total > usize::from(inner_rows) {
        format!(
            " Help: keys ({} closes; ↑/↓ PgUp/PgDn scroll: lines {}–{} of {total}) ",
            keys::hint(Action::CloseHelp),
            first + 1,
            first + shown
        )
    } else {
        format!(" Help: keys ({} closes) ", keys::hint(Action::CloseHelp))
    };
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(
            lines
                .into_iter()
                .skip(first)
                .take(shown)
                .collect::<Vec<_>>(),
        )
        .block(Block::default().borders(Borders::ALL).title(title)),
        r,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_wraps_at_spaces_within_the_width() {
        let lines = wrap("one two three four five", 9);
        assert_eq!(lines, ["one two", "three", "four five"]);
        assert!(wrap("", 10) == [""]);
    }

    #[test]
    fn the_overlay_fits_any_screen_of_the_minimum_size_and_up() {
        for (w, h) in [(80, 24), (100, 30), (160, 48), (300, 90)] {
            let r = overlay(Rect::new(0, 0, w, h));
            assert!(r.right() <= w && r.bottom() <= h, "{r:?} in {w}×{h}");
            assert!(r.width >= 76.min(w) && r.width <= MAX_WIDTH, "{r:?}");
        }
    }
}
