//! The spectra the spectrum pane shows and picks from: asked of the analysis (inline or on its
//! thread, see [`crate::workbench::tui::analysis`]) and shown, said or put into the map when
//! they come back.

use super::*;

impl App {
    /// The spectrum of the live samples of the last analysis window.
    pub(super) fn rolling_spectrum(&mut self) {
        let since = self.now - self.profile.analysis.window_s;
        let window = self.traces.window(since, f64::INFINITY);
        self.ask_spectrum(Purpose::Rolling, window, None);
    }

    /// Asks for the spectrum of a window of IMU axes measured at `pose_deg`, to show.
    pub(super) fn ask_spectrum(
        &mut self,
        purpose: Purpose,
        window: [Vec<f64>; 3],
        pose_deg: Option<Vec<f64>>,
    ) {
        let ticket = self.spectrum.ticket();
        self.ask_analysis(SpectrumJob::Window {
            ticket,
            purpose,
            window,
            pose_deg,
        });
    }

    pub(super) fn ask_analysis(&mut self, job: SpectrumJob) {
        if let Some(done) = self.analysis.ask(job) {
            self.analysed(done);
        }
    }

    /// From here on the spectrum work runs on a thread of its own (the event loop's
    /// workbench; an app driven directly does it inline: see [`super::analysis`]).
    pub(crate) fn analyse_off_thread(&mut self) -> std::io::Result<()> {
        self.analysis = Analysis::spawn(Analyst::of(&self.profile))?;
        Ok(())
    }

    /// Where finished spectrum work arrives, for the event loop (never, when inline).
    pub(crate) fn analysis_results(&self) -> crossbeam_channel::Receiver<Done> {
        self.analysis.results()
    }

    /// Finished spectrum work: shown (or said) if still wanted.
    pub fn analysed(&mut self, done: Done) {
        self.view.dirty = true;
        match done {
            Done::Window {
                ticket,
                purpose,
                window,
                pose_deg,
                analysis,
            } => {
                if purpose == Purpose::Rolling {
                    self.spectrum.rolling_asked = false;
                }
                // A rolling spectrum once the pane shows residual windows again, or a survey
                // node's once it rolls, is no longer wanted.
                let wanted = match purpose {
                    Purpose::Rolling => self.spectrum.rolling,
                    Purpose::Node => !self.spectrum.rolling,
                    Purpose::Open => true,
                };
                if !wanted {
                    return;
                }
                let band_hi = self.profile.analysis.band_hz[1];
                let node = pose_deg.as_deref().map(degrees).unwrap_or_default();
                match analysis {
                    Ok(a) => {
                        let shown = self.spectrum.show(ticket, &a, window, pose_deg, band_hi);
                        if shown && purpose == Purpose::Open {
                            self.message =
                                Message::info(format!("spectrum: the window of node ({node})"));
                        }
                    }
                    Err(e) => match purpose {
                        Purpose::Rolling => {
                            self.message = Message::warning(format!("rolling spectrum: {e}"))
                        }
                        Purpose::Open => {
                            self.message = Message::warning(format!("node ({node}): {e}"))
                        }
                        Purpose::Node => {}
                    },
                }
            }
            Done::Pick {
                mode,
                f_hz,
                pose_deg,
                found,
            } => self.picked(mode, f_hz, found, pose_deg),
        }
    }

    /// The user's peak pick: the frequency under the cursor, refined by the analysis (see
    /// [`App::picked`]).
    pub(super) fn pick(&mut self, mode: usize) {
        let Some(view) = &self.spectrum.view else {
            return;
        };
        let (Some(&(f_hz, _)), Some(axis)) =
            (view.points.get(view.cursor), view.window.get(view.axis))
        else {
            return;
        };
        let job = SpectrumJob::Pick {
            mode,
            f_hz,
            axis: axis.clone(),
            fs: view.sample_rate_hz,
            pose_deg: view.pose_deg.clone(),
        };
        self.ask_analysis(job);
    }

    /// A refined pick (`found`, near `f_hz`), stored as mode `mode` of the map node its window
    /// was measured at (`pose_deg`); one that stands less than [`PICK_MIN_SNR_DB`] above the
    /// window's noise floor is asked about first (y / n).
    pub(super) fn picked(
        &mut self,
        mode: usize,
        f_hz: f64,
        found: Option<Mode>,
        pose_deg: Option<Vec<f64>>,
    ) {
        let Some(found) = found else {
            self.message = Message::info(format!("no peak near {f_hz:.2} Hz"));
            return;
        };
        let Some(pose) = pose_deg else {
            self.message = Message::info(format!(
                "the rolling window belongs to no map node: pick from a move's or a node's \
                 window ({}, or Map: {})",
                keys::hint(Action::RollingWindow),
                keys::hint(Action::OpenNodeWindow)
            ));
            return;
        };
        let Some(index) = self.pick_node(found.freq_hz, &pose) else {
            return;
        };
        let modes = self.doc.map.as_ref().map_or(0, |m| m.meta.modes);
        if mode >= modes || index >= self.doc.map.as_ref().map_or(0, |m| m.nodes().len()) {
            return;
        }
        // The SNR is the analysis' own: the peak over the median amplitude of the band.
        if found.snr_db.is_nan() || found.snr_db < PICK_MIN_SNR_DB {
            self.message = Message::info(format!(
                "the peak at {:.3} Hz is {:.1} dB above the noise floor (amplitude {:.3} m/s²), \
                 below {PICK_MIN_SNR_DB:.0} dB: likely noise. Set it as mode {} of node ({}) \
                 anyway? y: set it, any other key: cancel",
                found.freq_hz,
                found.snr_db,
                found.amplitude,
                mode + 1,
                degrees(&pose)
            ));
            self.ask = Some(Ask {
                question: self.message.to_string(),
                then: Then::Pick {
                    mode,
                    found,
                    pose_deg: pose,
                },
            });
            return;
        }
        self.set_pick(mode, found, &pose);
    }

    /// The map node a pick of `freq_hz` measured at `pose` goes to (row-major), or why none
    /// (said).
    fn pick_node(&mut self, freq_hz: f64, pose: &[f64]) -> Option<usize> {
        if self.doc.map.is_none() {
            self.message = Message::warning(format!(
                "picked {freq_hz:.3} Hz, but there is no map to put it in"
            ));
            return None;
        }
        let index = self.node_at(pose);
        if index.is_none() {
            self.message = Message::warning(format!(
                "this window was measured at ({}), which is not a node of the map: nothing set",
                degrees(pose)
            ));
        }
        index
    }

    /// Sets mode `mode` of the node at `pose` to the pick `found` (an edit: saved, undoable).
    pub(super) fn set_pick(&mut self, mode: usize, found: Mode, pose: &[f64]) {
        let Some(index) = self.pick_node(found.freq_hz, pose) else {
            return;
        };
        let before = self.doc.map.clone();
        let Some(map) = &mut self.doc.map else {
            return;
        };
        if mode >= map.meta.modes {
            return;
        }
        let mut nodes = map.nodes().to_vec();
        let Some(slot) = nodes.get_mut(index).and_then(|n| n.get_mut(mode)) else {
            return;
        };
        *slot = Some(found);
        if let Ok(updated) = map.with_nodes(nodes) {
            *map = updated;
            self.heatmap.picked.push((index, mode, found.freq_hz));
            self.message = Message::info(format!(
                "mode {} of node ({}) set to {:.3} Hz (picked, {:.0} dB above the noise)",
                mode + 1,
                degrees(pose),
                found.freq_hz,
                found.snr_db
            ));
            self.edited(before, Edit::Pick);
        }
    }

    /// `o` in the map pane: the selected node's survey window in the spectrum pane.
    pub(super) fn open_node_window(&mut self) {
        let Some(pose) = self.selected_pose() else {
            return;
        };
        let Some((pose, window)) = self.heatmap.node_windows.get(&pose_key(&pose)).cloned() else {
            self.message = Message::info(format!(
                "no window of node ({}) in this session: measure it ({})",
                degrees(&pose),
                keys::hint(Action::MapMeasure)
            ));
            return;
        };
        self.spectrum.rolling = false;
        self.ask_spectrum(Purpose::Open, window, Some(pose));
        self.view.focus = Pane::Spectrum;
    }

    /// Enter in the history pane: the selected move's residual spectrum (or node's survey
    /// window) in the spectrum pane again.
    pub(super) fn open_history_entry(&mut self) {
        use crate::workbench::tui::app::panes::history::Entry;
        match self.history.selected_entry().cloned() {
            Some(Entry::Move(m)) => {
                let Some(analysis) = &m.analysis else {
                    self.message = Message::info("that move's window had nothing to analyse");
                    return;
                };
                self.spectrum.rolling = false;
                let ticket = self.spectrum.ticket();
                self.spectrum.show(
                    ticket,
                    analysis,
                    m.window.clone(),
                    Some(m.to_deg.clone()),
                    self.profile.analysis.band_hz[1],
                );
                self.overlay_raw(&m);
                let what = format!(
                    "{} move from ({}) to ({}) at {:.1} s",
                    m.shaper,
                    degrees(&m.from_deg),
                    degrees(&m.to_deg),
                    m.t_s
                );
                self.traces.recalled = Some(crate::workbench::tui::app::panes::traces::Recalled {
                    what: what.clone(),
                    axes: m.window.clone(),
                    raw: self.history.raw_for(&m).map(|r| r.window.clone()),
                    sample_rate_hz: analysis.sample_rate_hz,
                });
                self.message = Message::info(format!(
                    "{what}: its spectrum and traces again ({} in the IMU pane: live traces)",
                    keys::hint(Action::LiveTraces)
                ));
                self.view.focus = Pane::Spectrum;
            }
            Some(Entry::Node { pose_deg, .. }) => {
                let Some((pose, window)) =
                    self.heatmap.node_windows.get(&pose_key(&pose_deg)).cloned()
                else {
                    self.message =
                        Message::info(format!("no window of node ({}) kept", degrees(&pose_deg)));
                    return;
                };
                self.spectrum.rolling = false;
                self.ask_spectrum(Purpose::Open, window, Some(pose));
                self.view.focus = Pane::Spectrum;
            }
            None => {}
        }
    }

    /// A shaped move's spectrum shown: the raw move with its start and target beneath it and
    /// its chain's |H(f)| over both.
    pub(super) fn overlay_raw(
        &mut self,
        m: &crate::workbench::tui::app::panes::history::MoveEntry,
    ) {
        let Some(chain) = &m.chain else { return };
        let shows_it = self
            .spectrum
            .view
            .as_ref()
            .is_some_and(|v| v.window == m.window);
        if !shows_it {
            return;
        }
        let band_hi = self.profile.analysis.band_hz[1];
        let raw = self
            .history
            .raw_for(m)
            .and_then(|r| r.analysis.as_ref())
            .map(|a| crate::workbench::tui::app::panes::spectrum::points_of(a, band_hi));
        self.spectrum.compare_with(raw, chain);
    }
}
