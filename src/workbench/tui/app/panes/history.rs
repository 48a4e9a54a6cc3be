//! The history pane: every move and survey node of the session, newest first, with where the
//! move started, its target, its shaper, its residual (by the IMU), its reduction against the
//! raw move with the same start and target, and its settling time; and (`e`) the log of every
//! message the status line showed, errors and warnings marked, so that none is lost at the
//! next event. Selecting a move or node and pressing Enter shows its spectrum again.

use ratatui::Frame;
use ratatui::crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

use super::block;
use crate::workbench::history;
pub use crate::workbench::history::{Entry, MoveEntry, same_pose};
use crate::workbench::tui::app::{App, Message, Pane, Severity};
use crate::workbench::tui::keys::{self, Action};

/// The most messages kept (a long session's oldest go first).
const MAX_LOG: usize = 1000;

/// A message the status line showed.
#[derive(Debug, Clone, PartialEq)]
pub struct Logged {
    pub t_s: f64,
    pub text: String,
    /// As the message was made (an error event, a refusal, a warning), never read from its
    /// words.
    pub severity: Severity,
}

/// The history pane's state.
#[derive(Debug, Default)]
pub struct HistoryPane {
    /// Oldest first.
    pub entries: Vec<Entry>,
    /// The entry selected, counted from the newest (0: the newest).
    pub selected: usize,
    /// Showing the message log instead of the moves.
    pub log_view: bool,
    pub log: Vec<Logged>,
}

impl HistoryPane {
    /// A move done: kept with its reduction against its raw partner
    /// ([`history::push_move`]); the reduction given, if any.
    pub fn moved(&mut self, entry: MoveEntry) -> Option<f64> {
        self.selected = 0;
        history::push_move(&mut self.entries, entry)
    }

    pub fn node(&mut self, pose_deg: Vec<f64>, summary: String) {
        self.entries.push(Entry::Node { pose_deg, summary });
        self.selected = 0;
    }

    /// Keeps a message the status line shows, once.
    pub fn note(&mut self, t_s: f64, message: &Message) {
        let text = message.text();
        if text.is_empty() || self.log.last().is_some_and(|l| l.text == text) {
            return;
        }
        if self.log.len() == MAX_LOG {
            self.log.remove(0);
        }
        self.log.push(Logged {
            t_s,
            text: text.to_string(),
            severity: message.severity(),
        });
    }

    pub fn moves(&self) -> impl DoubleEndedIterator<Item = &MoveEntry> {
        history::moves(&self.entries)
    }

    /// The raw move a shaped `m` is set against ([`history::raw_at`]). `m` is found in the
    /// history by its start time and shaper; one not in it counts as the newest.
    pub fn raw_for(&self, m: &MoveEntry) -> Option<&MoveEntry> {
        let at = self
            .entries
            .iter()
            .position(|e| match e {
                Entry::Move(e) => {
                    e.t_s.to_bits() == m.t_s.to_bits()
                        && e.shaper == m.shaper
                        && same_pose(&e.to_deg, &m.to_deg)
                }
                Entry::Node { .. } => false,
            })
            .unwrap_or(self.entries.len());
        history::raw_at(&self.entries, at, m)
    }

    /// The last shaped move to `to_deg` with a reduction: (raw mm, shaped mm, %).
    pub fn reduction_to(&self, to_deg: &[f64]) -> Option<(f64, f64, f64)> {
        let shaped = self
            .moves()
            .rev()
            .find(|m| m.shaper != "raw" && same_pose(&m.to_deg, to_deg))?;
        let pct = shaped.reduction_pct?;
        let raw = self.raw_for(shaped)?;
        Some((raw.residual_mm?, shaped.residual_mm?, pct))
    }

    /// The entry selected, if any.
    pub fn selected_entry(&self) -> Option<&Entry> {
        self.entries.iter().rev().nth(self.selected)
    }

    /// The pane's own keys.
    pub(crate) fn act(&mut self, action: Action, key: KeyEvent) {
        match action {
            Action::HistorySelect => {
                let len = if self.log_view {
                    self.log.len()
                } else {
                    self.entries.len()
                };
                match key.code {
                    KeyCode::Up => self.selected = self.selected.saturating_sub(1),
                    KeyCode::Down => self.selected = (self.selected + 1).min(len.saturating_sub(1)),
                    _ => {}
                }
            }
            Action::HistoryLog => {
                self.log_view = !self.log_view;
                self.selected = 0;
            }
            _ => {}
        }
    }
}

fn degrees(deg: &[f64]) -> String {
    deg.iter()
        .map(|d| format!("{d:.0}°"))
        .collect::<Vec<_>>()
        .join(" ")
}

pub fn draw(app: &App, frame: &mut Frame, area: Rect) {
    let h = &app.history;
    let title = if h.log_view {
        format!(
            "History: messages ({}) · {} moves",
            h.log.len(),
            keys::hint(Action::HistoryLog)
        )
    } else {
        format!(
            "History: {} moves and nodes · {} shows again · {} messages",
            h.entries.len(),
            keys::hint(Action::HistoryOpen),
            keys::hint(Action::HistoryLog)
        )
    };
    let b = block(app, Pane::History, title);
    let inner = b.inner(area);
    frame.render_widget(b, area);
    let dim = Style::default().fg(app.theme.dim);
    let rows = usize::from(inner.height);
    let mut lines: Vec<Line> = Vec::new();
    if h.log_view {
        for (k, l) in h
            .log
            .iter()
            .rev()
            .enumerate()
            .skip(h.selected.saturating_sub(rows.saturating_sub(1)))
            .take(rows)
        {
            let colour = match l.severity {
                Severity::Error => app.theme.error,
                Severity::Warning => app.theme.warn,
                Severity::Info => app.theme.text,
            };
            let mut style = Style::default().fg(colour);
            if k == h.selected {
                style = style.add_modifier(Modifier::REVERSED);
            }
            lines.push(Line::from(vec![
                Span::styled(format!("{:>7.1} s  ", l.t_s), dim),
                Span::styled(l.text.clone(), style),
            ]));
        }
    } else {
        lines.push(Line::from(Span::styled(
            format!(
                "{:<9}{:<15}{:<15}{:<8}{:>10}{:>11}{:>9}",
                "t", "from", "to", "shaper", "residual", "reduction", "settle"
            ),
            dim.add_modifier(Modifier::BOLD),
        )));
        let first = h.selected.saturating_sub(rows.saturating_sub(2));
        for (k, e) in h
            .entries
            .iter()
            .rev()
            .enumerate()
            .skip(first)
            .take(rows.saturating_sub(1))
        {
            let text = match e {
                Entry::Move(m) => format!(
                    "{:<9}{:<15}{:<15}{:<8}{:>10}{:>11}{:>9}",
                    format!("{:.1} s", m.t_s),
                    degrees(&m.from_deg),
                    degrees(&m.to_deg),
                    m.shaper,
                    m.residual_mm.map_or("–".into(), |r| format!("{r:.1} mm")),
                    m.reduction_pct
                        .map_or(String::new(), |p| format!("{p:.1} %")),
                    m.settle_s.map_or("–".into(), |s| format!("{s:.1} s")),
                ),
                Entry::Node { pose_deg, summary } => {
                    format!("node     {:<15}{summary}", degrees(pose_deg))
                }
            };
            let colour = match e {
                Entry::Move(m) if m.reduction_pct.is_some() => app.theme.ok,
                Entry::Move(_) => app.theme.text,
                Entry::Node { .. } => app.theme.dim,
            };
            let mut style = Style::default().fg(colour);
            if k == h.selected && app.view.focus == Pane::History {
                style = style.add_modifier(Modifier::REVERSED);
            }
            lines.push(Line::from(Span::styled(text, style)));
        }
        if h.entries.is_empty() {
            lines.push(Line::from(Span::styled(
                "no moves yet: each move and survey node of the session is listed here",
                dim,
            )));
        }
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(from: f64, to: f64, shaper: &str, mm: f64) -> MoveEntry {
        MoveEntry {
            t_s: 0.0,
            from_deg: vec![from, from],
            to_deg: vec![to, to],
            shaper: shaper.into(),
            residual_mm: Some(mm),
            truth_mm: None,
            settle_s: None,
            reduction_pct: None,
            window: Default::default(),
            analysis: None,
            chain: None,
        }
    }

    #[test]
    fn a_shaped_move_is_set_against_the_raw_move_with_its_start_and_target_only() {
        let mut h = HistoryPane::default();
        h.moved(entry(0.0, 45.0, "raw", 20.0));
        h.moved(entry(10.0, 45.0, "raw", 40.0));
        // From elsewhere than either raw move: no reduction.
        h.moved(entry(30.0, 45.0, "ei", 1.0));
        assert_eq!(h.moves().last().unwrap().reduction_pct, None);
        // From home, against the raw move from home (not the later one from 10°).
        h.moved(entry(0.0, 45.0, "zvd", 1.0));
        let pct = h.moves().last().unwrap().reduction_pct.unwrap();
        assert!((pct - 95.0).abs() < 1e-9, "{pct}");
        assert_eq!(h.reduction_to(&[45.0, 45.0]), Some((20.0, 1.0, pct)));
        assert_eq!(h.reduction_to(&[60.0, 60.0]), None);
    }

    #[test]
    fn a_raw_move_made_after_its_shaped_partner_gives_it_its_reduction() {
        let mut h = HistoryPane::default();
        let at = |t: f64, mut e: MoveEntry| {
            e.t_s = t;
            e
        };
        // Shaped first, from home: no raw partner yet.
        assert_eq!(h.moved(at(1.0, entry(0.0, 45.0, "zvd", 1.0))), None);
        assert_eq!(h.moves().last().unwrap().reduction_pct, None);
        // A raw move from elsewhere is no partner.
        assert_eq!(h.moved(at(2.0, entry(10.0, 45.0, "raw", 40.0))), None);
        // The raw move from home, made after it, gives it its reduction.
        let given = h.moved(at(3.0, entry(0.0, 45.0, "raw", 20.0))).unwrap();
        assert!((given - 95.0).abs() < 1e-9, "{given}");
        let shaped = h.moves().next().unwrap().clone();
        assert_eq!(shaped.reduction_pct, Some(given));
        assert_eq!(h.raw_for(&shaped).unwrap().t_s, 3.0);
        assert_eq!(h.reduction_to(&[45.0, 45.0]), Some((20.0, 1.0, given)));
        // A later raw move does not change it: the first after stays its partner.
        h.moved(at(4.0, entry(0.0, 45.0, "raw", 10.0)));
        assert_eq!(h.moves().next().unwrap().reduction_pct, Some(given));
        assert_eq!(h.raw_for(&shaped).unwrap().t_s, 3.0);
        // A shaped move made after raw ones is set against the latest before it.
        let pct = h.moved(at(5.0, entry(0.0, 45.0, "ei", 2.0))).unwrap();
        assert!((pct - 80.0).abs() < 1e-9, "{pct}");
    }

    #[test]
    fn messages_are_kept_once_each_and_bounded() {
        let mut h = HistoryPane::default();
        h.note(0.0, &Message::info("a"));
        h.note(0.1, &Message::info("a"));
        // Kept as it was made: an error however it reads, a warning that says "failed".
        h.note(0.2, &Message::error("b"));
        h.note(0.3, &Message::warning("the rolling spectrum failed"));
        assert_eq!(h.log.len(), 3);
        assert_eq!(h.log[1].severity, Severity::Error);
        assert_eq!(h.log[2].severity, Severity::Warning);
        for k in 0..2 * MAX_LOG {
            h.note(k as f64, &Message::info(format!("m{k}")));
        }
        assert_eq!(h.log.len(), MAX_LOG);
    }
}
