//! What the mouse does (never needed: every click has its key): a click focuses the pane under
//! it (or the tab), selects the map node nearest it, places the spectrum cursor, selects a
//! history line; the wheel zooms the traces' time span and the spectrum's band and scrolls the
//! history and the help.

use ratatui::crossterm::event::{KeyCode, KeyEvent, MouseButton, MouseEvent, MouseEventKind};
use ratatui::layout::{Position, Rect};

use super::*;
use crate::workbench::tui::app::panes::{heatmap, spectrum};

impl App {
    pub fn mouse(&mut self, m: MouseEvent) {
        if self.ask.is_some() || self.too_small() {
            return;
        }
        self.view.dirty = true;
        let wheel = match m.kind {
            MouseEventKind::ScrollUp => Some(KeyCode::Up),
            MouseEventKind::ScrollDown => Some(KeyCode::Down),
            _ => None,
        };
        if self.view.help {
            if let Some(code) = wheel {
                self.act(Action::HelpScroll, KeyEvent::from(code));
            }
            return;
        }
        let (w, h) = self.view.screen;
        let screen = crate::workbench::tui::layout(self, Rect::new(0, 0, w, h));
        let at = Position {
            x: m.column,
            y: m.row,
        };
        if let (Some(strip), MouseEventKind::Down(MouseButton::Left)) = (screen.tabs, m.kind)
            && strip.contains(at)
        {
            if let Some(p) = crate::workbench::tui::tab_at(m.column, strip) {
                self.view.focus = p;
            }
            return;
        }
        let Some(&(pane, area)) = screen.panes.iter().find(|(_, r)| r.contains(at)) else {
            return;
        };
        match (m.kind, wheel) {
            (MouseEventKind::Down(MouseButton::Left), _) => {
                self.view.focus = pane;
                self.click(pane, area, at);
            }
            (_, Some(code)) => match pane {
                Pane::Imu => self.traces.act(if code == KeyCode::Up {
                    Action::ShorterWindow
                } else {
                    Action::LongerWindow
                }),
                Pane::Spectrum => self.spectrum.full_band = code == KeyCode::Down,
                Pane::History => self
                    .history
                    .act(Action::HistorySelect, KeyEvent::from(code)),
                Pane::Map | Pane::Jog => {}
            },
            _ => {}
        }
    }

    fn click(&mut self, pane: Pane, area: Rect, at: Position) {
        match pane {
            Pane::Map => {
                if let Some(node) = heatmap::node_at(self, area, at.x, at.y) {
                    self.heatmap.cursor = node;
                }
            }
            Pane::Spectrum => {
                if let Some(i) = spectrum::point_at(&self.spectrum, area, at.x)
                    && let Some(view) = &mut self.spectrum.view
                {
                    view.cursor = i;
                }
            }
            Pane::History => {
                // The first line under the frame is the column heads, then the lines from
                // the first shown (as the pane scrolls to keep the selection in view).
                if self.history.log_view || at.y < area.y + 2 {
                    return;
                }
                let rows = usize::from(area.height.saturating_sub(2));
                let first = self.history.selected.saturating_sub(rows.saturating_sub(2));
                let index = first + usize::from(at.y - area.y - 2);
                if index < self.history.entries.len() {
                    self.history.selected = index;
                }
            }
            Pane::Imu | Pane::Jog => {}
        }
    }
}
