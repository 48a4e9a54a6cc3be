//! `l`: learning from each shaped jog move, as `quell move --learn` does. The move is shaped
//! with the map's learned factors and a probe; when it is done, its IMU residual teaches the
//! map, which is saved where the session keeps it.

use super::{App, Message, Severity};
use crate::schedule::Scheduled;
use crate::workbench::worker::MoveOutcome;

impl App {
    /// `l` (and `--learn` at the start).
    pub fn toggle_learning(&mut self) {
        if self.rec.replay.is_some() {
            self.message = Message::info("a replay makes no moves: nothing to learn from");
            return;
        }
        self.learning = !self.learning;
        self.message = match (self.learning, self.profile.has_imu()) {
            (true, false) => {
                self.learning = false;
                Message::warning("learning needs the IMU: this rig has none")
            }
            (true, true) => {
                let moves = self.doc.map.as_ref().map_or(0, |m| m.learned.moves);
                Message::info(format!(
                    "learning: each shaped move probes the modes and teaches the map ({moves} \
                     learning moves so far)"
                ))
            }
            (false, _) => Message::info("learning off"),
        };
    }

    /// A learning move is sent: kept until it is done.
    pub(super) fn start_learning(&mut self, scheduled: (Scheduled, crate::schedule::Policy)) {
        self.learning_move = Some((
            self.pose_deg.clone(),
            self.jog.target_deg.clone(),
            scheduled,
        ));
    }

    /// A move is done: if it was a learning move, the map learns from its IMU window.
    pub(super) fn learn_from(&mut self, outcome: &MoveOutcome) {
        let Some((from, to, (scheduled, policy))) = self.learning_move.take() else {
            return;
        };
        if !outcome.shaped || outcome.to_deg.len() != to.len() {
            return;
        }
        if outcome.residual.quality.is_some_and(|q| q.is_lossy()) {
            self.message
                .push(Severity::Warning, "; the IMU lost samples: nothing learned");
            return;
        }
        let Some(map) = self.doc.map.as_mut() else {
            return;
        };
        let rate = self.profile.imu.rate_hz;
        let lesson = crate::method::learn::learn(
            map,
            (&scheduled, &policy),
            (&from, &to),
            (&outcome.window, rate),
        );
        let moves = lesson.moves;
        // A redo would bring back a map without what was just learned.
        self.doc.redo.clear();
        self.doc.unsaved = true;
        self.message += &format!("; learned ({moves} learning moves)");
        self.autosave();
    }
}
