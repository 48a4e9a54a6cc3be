//! The help overlay: every key, from the table the key handling dispatches from.

use std::sync::LazyLock;

use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph};

use crate::workbench::tui::app::App;
use crate::workbench::tui::keys::{self, Action};

/// The overlay's title, with the key that closes it from the binding table.
static TITLE: LazyLock<String> =
    LazyLock::new(|| format!(" Help: keys ({} closes) ", keys::hint(Action::CloseHelp)));

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let width = 80.min(area.width);
    let height = (keys::help_lines().count() as u16 + 2).min(area.height);
    let r = Rect {
        x: area.x + (area.width - width) / 2,
        y: area.y + (area.height - height) / 2,
        width,
        height,
    };
    let lines: Vec<Line> = keys::help_lines()
        .map(|(k, what)| {
            Line::from(vec![
                Span::styled(
                    format!(" {k:<16}"),
                    Style::default()
                        .fg(app.theme.focus)
                        .add_modifier(Modifier::BOLD),
                ),
                Span::styled(what, Style::default().fg(app.theme.text)),
            ])
        })
        .collect();
    frame.render_widget(Clear, r);
    frame.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(TITLE.as_str())),
        r,
    );
}
