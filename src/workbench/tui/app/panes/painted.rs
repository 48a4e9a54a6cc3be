//! A pane's last drawing kept, to be copied back into the frame while nothing it shows has
//! changed: live traces redraw the screen 30 times a second, and the spectrum beside them
//! (a Braille canvas of three curves) changes only with a move.

use std::cell::RefCell;

use ratatui::Frame;
use ratatui::buffer::Cell;
use ratatui::layout::Rect;

/// What a drawing showed, folded into one number (see [`Key`]), its area, and its cells.
#[derive(Debug, Default)]
pub struct Painted(RefCell<Option<(u64, Rect, Vec<Cell>)>>);

impl Painted {
    /// Draws with `draw`, unless `key` and `area` are those of the last drawing: its cells are
    /// then copied back. `key` must fold in everything `draw` reads.
    pub fn draw(&self, key: u64, frame: &mut Frame, area: Rect, draw: impl FnOnce(&mut Frame)) {
        let area = area.intersection(frame.area());
        let mut kept = self.0.borrow_mut();
        let buf = frame.buffer_mut();
        if let Some((k, a, cells)) = kept.as_ref()
            && *k == key
            && *a == area
        {
            for (cell, (x, y)) in cells.iter().zip(positions(area)) {
                buf[(x, y)] = cell.clone();
            }
            return;
        }
        draw(frame);
        let buf = frame.buffer_mut();
        let cells = positions(area).map(|(x, y)| buf[(x, y)].clone()).collect();
        *kept = Some((key, area, cells));
    }

    /// Forgets the drawing (the next frame draws afresh).
    pub fn forget(&self) {
        self.0.borrow_mut().take();
    }
}

fn positions(area: Rect) -> impl Iterator<Item = (u16, u16)> {
    (area.top()..area.bottom()).flat_map(move |y| (area.left()..area.right()).map(move |x| (x, y)))
}

/// A drawing's inputs folded into one number (FNV-1a over their bits): cheap next to the
/// drawing, and two different inputs fold alike with odds of 2⁻⁶⁴.
#[derive(Debug, Clone, Copy)]
pub struct Key(u64);

impl Default for Key {
    fn default() -> Self {
        Key(0xcbf2_9ce4_8422_2325)
    }
}

impl Key {
    pub fn u(mut self, v: u64) -> Self {
        for byte in v.to_le_bytes() {
            self.0 = (self.0 ^ u64::from(byte)).wrapping_mul(0x0000_0100_0000_01b3);
        }
        self
    }

    pub fn f(self, v: f64) -> Self {
        self.u(v.to_bits())
    }

    pub fn b(self, v: bool) -> Self {
        self.u(u64::from(v))
    }

    pub fn s(self, v: &str) -> Self {
        v.bytes()
            .fold(self.u(v.len() as u64), |k, b| k.u(u64::from(b)))
    }

    pub fn points(self, pts: &[(f64, f64)]) -> Self {
        pts.iter()
            .fold(self.u(pts.len() as u64), |k, p| k.f(p.0).f(p.1))
    }

    pub fn done(self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use ratatui::widgets::Paragraph;

    #[test]
    fn the_same_key_copies_the_last_drawing_and_another_draws_afresh() {
        let painted = Painted::default();
        let mut terminal = Terminal::new(TestBackend::new(10, 2)).unwrap();
        let mut draws = 0;
        for (key, text) in [(1, "one"), (1, "stale"), (2, "two")] {
            terminal
                .draw(|f| {
                    painted.draw(key, f, f.area(), |f| {
                        draws += 1;
                        f.render_widget(Paragraph::new(text), f.area());
                    })
                })
                .unwrap();
            let shown: String = terminal.backend().buffer().content()[..3]
                .iter()
                .map(|c| c.symbol())
                .collect();
            assert_eq!(shown, if key == 1 { "one" } else { "two" });
        }
        assert_eq!(draws, 2);
        assert_ne!(Key::default().f(1.0).done(), Key::default().f(2.0).done());
        assert_ne!(
            Key::default().points(&[(1.0, 2.0)]).done(),
            Key::default().points(&[(2.0, 1.0)]).done()
        );
    }
}
