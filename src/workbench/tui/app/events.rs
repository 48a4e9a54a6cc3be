//! What the worker's events do to the session: samples into the traces, a job's progress and
//! end, a move's result, survey nodes and the map a survey makes, recordings, a replay's
//! position, errors and faults.

use super::*;

impl App {
    pub fn event(&mut self, event: Event) {
        self.handle(event);
        self.history.note(self.now, &self.message);
    }

    fn handle(&mut self, event: Event) {
        self.view.dirty = true;
        match event {
            Event::Samples(samples) => {
                samples.iter().for_each(|s| self.sample(s));
                if self.spectrum.rolling_due(self.now) {
                    self.rolling_spectrum();
                }
            }
            Event::Busy(what) => {
                self.traces.recalled = None;
                self.busy = Some(what.clone());
                self.stopped = false;
                self.message = Message::info(format!("{what}…"));
            }
            Event::Phase { shaped, phase } => self.phase = Some((shaped, phase, self.now)),
            Event::Imu(health) => self.imu = Some(health),
            Event::MoveDone(outcome) => self.move_done(*outcome),
            Event::MeasureDone { raw, shaped } => {
                self.move_done(*raw);
                self.move_done(*shaped);
            }
            Event::SurveyStarted(grid) => self.survey.nodes.grid = Some(grid),
            // Each node's wait said as it comes (on hardware the arm is left to stop ringing).
            Event::SurveyPhase(p) => self.survey.phase = Some(p),
            Event::SurveyNode(n) => {
                self.survey.progress = Some((n.done + 1, n.total));
                self.message = Message::info(format!("survey {}", n.summary()));
                self.history.node(n.pose_deg.clone(), n.summary());
                self.keep_node_window(&n);
                if self.survey.remeasuring.is_none() {
                    self.survey.nodes.node(&n);
                }
            }
            Event::Homed => {
                self.message = Message::info("home: the arm is at rest there");
            }
            Event::SurveyDone(new) => {
                self.survey.progress = None;
                self.survey.nodes.found.clear();
                let before = self.doc.map.clone();
                match (self.survey.remeasuring.take(), &mut self.doc.map) {
                    (Some(index), Some(map)) => {
                        let mut nodes = map.nodes().to_vec();
                        let replaced = match (nodes.get_mut(index), new.nodes().first()) {
                            (Some(slot), Some(found)) => {
                                *slot = found.clone();
                                true
                            }
                            _ => false,
                        };
                        let updated = map.with_nodes(nodes).ok().filter(|_| replaced);
                        match updated {
                            Some(updated) => {
                                *map = updated;
                                self.message = Message::info("node re-measured");
                                self.edited(before, Edit::Remeasure);
                            }
                            None => {
                                self.message = Message::warning(
                                    "the re-measured node does not fit the map; kept it",
                                )
                            }
                        }
                    }
                    _ => {
                        self.heatmap.cursor = vec![0; new.meta.axes_deg.len()];
                        let nodes = new.nodes().len();
                        self.doc.map = Some(*new);
                        self.message = Message::info("survey done: the map is ready");
                        self.edited(before, Edit::Survey { nodes });
                    }
                }
            }
            Event::Idle => {
                self.busy = None;
                self.phase = None;
                self.survey.phase = None;
            }
            Event::Stopped => {
                self.busy = None;
                self.phase = None;
                self.survey.phase = None;
                self.survey.progress = None;
                self.survey.remeasuring = None;
                self.stopped = true;
                self.message = Message::info("stopped: the arm holds where it is");
                self.keep_finished_nodes();
            }
            Event::Recording(path) => {
                self.rec.active = path.is_some();
                self.rec.to = path.clone();
                // The recording keeps the map the moves are shaped from.
                self.note_map();
                self.message = Message::info(match path {
                    Some(p) => format!("recording to {p}"),
                    None => "recording stopped".into(),
                });
            }
            Event::ReplayRestart => self.restart_replay(),
            Event::Replay(status) => {
                if status.finished && !self.rec.replay.as_ref().is_some_and(|r| r.finished) {
                    self.message = Message::info("replay: end of the recording");
                }
                self.rec.replay = Some(status);
            }
            Event::Error(e) => self.message = Message::error(format!("error: {e}")),
            Event::Fault(e) => {
                self.message = Message::error(format!(
                    "error: the rig failed ({} quits): {e}",
                    keys::hint(Action::Quit)
                ));
                self.fault.get_or_insert(e.to_string());
                self.keep_finished_nodes();
            }
        }
    }

    /// Plays a recording back: the status bar shows where, and the keys drive the playback.
    pub fn replaying(&mut self, status: crate::workbench::worker::ReplayStatus) {
        self.rec.replay = Some(status);
        self.doc.replay_start = self.doc.map.clone();
        self.message = Message::info(crate::workbench::tui::app::panes::jog::REPLAY_HINT.clone());
    }

    /// The replay went back to its start: the session is as it was when the replay began (its
    /// map, empty traces and history), the layout and the message log kept.
    fn restart_replay(&mut self) {
        let mut fresh = App::new(
            self.profile.clone(),
            self.theme.clone(),
            self.rig_name.clone(),
            self.doc.replay_start.clone(),
        );
        fresh.view.focus = self.view.focus;
        fresh.view.maximized = self.view.maximized;
        fresh.view.screen = self.view.screen;
        fresh.doc.path = self.doc.path.take();
        fresh.rec.reports_dir = std::mem::take(&mut self.rec.reports_dir);
        fresh.rec.replay = self.rec.replay.take();
        fresh.doc.replay_start = self.doc.replay_start.take();
        fresh.history.log = std::mem::take(&mut self.history.log);
        fresh.history.log_view = self.history.log_view;
        std::mem::swap(&mut fresh.analysis, &mut self.analysis);
        *self = fresh;
        self.message = Message::info("replay: back to the start");
    }

    pub(super) fn move_done(&mut self, outcome: MoveOutcome) {
        if let (Some(a), false) = (&outcome.analysis, self.spectrum.rolling) {
            let ticket = self.spectrum.ticket();
            self.spectrum.show(
                ticket,
                a,
                outcome.window.clone(),
                Some(outcome.to_deg.clone()),
                self.profile.analysis.band_hz[1],
            );
        }
        // The figures first (the status bar cuts at its end): the residual, then the
        // reduction (appended below, once the history pairs the move), what measured them
        // and the truth last.
        let imu_mm = outcome.residual.imu_tip_p2p_mm;
        self.message = Message::info(match imu_mm {
            Some(mm) => format!(
                "{} move to ({}): residual {mm:.1} mm",
                if outcome.shaped { "shaped" } else { "raw" },
                degrees(&outcome.to_deg),
            ),
            None if !self.profile.has_imu() => "move done (no IMU: nothing measured)".into(),
            None => format!(
                "move done: IMU {:.2} m/s² peak-to-peak",
                outcome.residual.imu_p2p_mps2
            ),
        });
        self.traces
            .mark(crate::workbench::tui::app::panes::traces::MoveMark {
                start_s: outcome.start_s,
                end_s: outcome.command_end_s,
                shaped: outcome.shaped,
            });
        let reduction = self
            .history
            .moved(crate::workbench::history::MoveEntry::of_outcome(&outcome));
        if imu_mm.is_some() {
            match reduction {
                Some(pct) if outcome.shaped => {
                    self.message += &format!(", {pct:.1} % reduction");
                }
                // A raw move made after the shaped one gives it its reduction.
                Some(pct) => {
                    self.message += &format!(", the earlier shaped move's reduction {pct:.1} %")
                }
                None => {}
            }
            self.message += &match outcome.residual.tip_p2p_mm {
                Some(t) => format!(" (IMU; truth {t:.1} mm)"),
                None => " (IMU)".into(),
            };
        }
        self.learn_from(&outcome);
        if let Some(m) = self.history.moves().last().cloned() {
            self.overlay_raw(&m);
        }
        self.jog.moved(outcome);
    }

    /// Keeps a survey node's residual window (from the live traces) so that its spectrum can
    /// be opened and picked from later, and shows it.
    pub(super) fn keep_node_window(&mut self, n: &crate::method::survey::NodeDone) {
        let [t0, t1] = n.window_s;
        let window = self.traces.window(t0, t1);
        if window[0].is_empty() {
            return;
        }
        self.heatmap
            .node_windows
            .insert(pose_key(&n.pose_deg), (n.pose_deg.clone(), window.clone()));
        if !self.spectrum.rolling {
            self.ask_spectrum(Purpose::Node, window, Some(n.pose_deg.clone()));
        }
    }
}
