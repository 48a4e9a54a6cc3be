//! One module per pane, each with its state, its keys and its drawing (`traces`: the IMU pane,
//! `spectrum`, `heatmap`: the map pane, `jog`, `history`), and the two strips that only draw (`status`,
//! `help`). A pane's draw reads the app (the theme, the focus, the shared session) and its own
//! state, and nothing else.

pub mod heatmap;
pub mod help;
pub mod history;
pub mod jog;
pub mod painted;
pub mod spectrum;
pub mod status;
pub mod traces;

use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders};

use super::{App, Pane};

/// A pane's frame: its title, highlighted when focused.
pub fn block<'a>(app: &App, pane: Pane, title: String) -> Block<'a> {
    let focused = app.view.focus == pane;
    let mut style = Style::default().fg(if focused {
        app.theme.focus
    } else {
        app.theme.border
    });
    if focused && app.theme.mono {
        style = style.add_modifier(Modifier::BOLD);
    }
    let block = Block::default()
        .borders(Borders::ALL)
        .border_style(style)
        .title(if focused {
            format!("[{title}]")
        } else {
            format!(" {title} ")
        });
    if !focused {
        return block;
    }
    // The focused pane names its own keys on its bottom line.
    let hints = PANE_HINTS
        .iter()
        .find(|(p, _)| *p == pane)
        .map_or("", |(_, h)| h.as_str());
    block.title_bottom(
        Line::from(Span::styled(
            format!(" {hints} "),
            Style::default().fg(app.theme.dim),
        ))
        .right_aligned(),
    )
}

/// Each pane's key hints, from the binding table (once: every frame shows them).
static PANE_HINTS: std::sync::LazyLock<Vec<(Pane, String)>> = std::sync::LazyLock::new(|| {
    Pane::ALL
        .iter()
        .map(|&p| (p, crate::workbench::tui::keys::pane_hints(p)))
        .collect()
});
