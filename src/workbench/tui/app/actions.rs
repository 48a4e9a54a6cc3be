//! What keys do: routed by the binding table's precedence, the global actions here, the
//! focused pane's to the pane (see [`App::pane_act`]).

use super::*;
use crate::method::plan::{MoveRequest, Plan, PlanError, Shaping, StartPose, plan};

impl App {
    /// What `key` does now, looked up in [`keys::TABLE`] by precedence: the Ctrl keys that act
    /// everywhere, then a pending question (any key answers it), then the too-small
    /// terminal's refusal (only q and space pass), then the help overlay's keys, then the
    /// replay's playback keys, then the global keys, then the focused pane's.
    pub(crate) fn route(&self, key: KeyEvent) -> Route {
        if let Some(action) = keys::lookup(Scope::Always, key) {
            return Route::Act(action);
        }
        if self.ask.is_some() {
            return Route::Act(Action::Answer);
        }
        let global = keys::lookup(Scope::Global, key);
        if self.too_small() && !matches!(global, Some(Action::Quit | Action::Stop)) {
            return Route::TooSmall;
        }
        if self.view.help {
            return keys::lookup(Scope::Help, key).map_or(Route::Nothing, Route::Act);
        }
        if self.rec.replay.is_some()
            && let Some(action) = keys::lookup(Scope::Replay, key)
        {
            return Route::Act(action);
        }
        match global {
            Some(action) => Route::Act(action),
            None => Route::Pane(keys::lookup(Scope::Pane(self.view.focus), key)),
        }
    }

    pub fn key(&mut self, key: KeyEvent) {
        self.press(key);
        self.history.note(self.now, &self.message);
    }

    fn press(&mut self, key: KeyEvent) {
        self.view.dirty = true;
        match self.route(key) {
            Route::Act(action) => self.act(action, key),
            Route::Pane(action) => {
                if self.view.focus == Pane::Map {
                    // The cursor has one index per axis of the grid shown (a map read from a
                    // file or replayed may have another number than the profile's survey).
                    let axes = self.axes().len();
                    self.heatmap.cursor.resize(axes, 0);
                }
                if let Some(action) = action {
                    self.pane_act(action, key);
                }
            }
            Route::TooSmall => {
                self.message = Message::info(format!(
                    "the terminal is too small to draw: only {} and {} act",
                    keys::hint(Action::Quit),
                    keys::hint(Action::Stop)
                ));
            }
            Route::Nothing => {}
        }
    }

    /// Does what a binding says (see [`keys::TABLE`]); `key` is the key that matched it.
    pub(super) fn act(&mut self, action: Action, key: KeyEvent) {
        match action {
            Action::Suspend => self.suspend = true,
            Action::Interrupt => {
                self.outbox.push(Command::Stop);
                self.quit = true;
            }
            Action::Report => {
                self.message = match self.write_report() {
                    Ok(path) => {
                        Message::info(format!("report written to {path} (open it in a browser)"))
                    }
                    Err(e) => Message::error(format!("error: {e}")),
                };
            }
            Action::Save => {
                self.message = match self.save() {
                    Ok(path) => Message::info(format!("map saved to {path}")),
                    Err(e) => Message::error(format!("error: {e}")),
                };
            }
            Action::Answer => {
                if let Some(ask) = self.ask.take() {
                    self.answer(ask, key.code);
                }
            }
            Action::CloseHelp => self.view.help = false,
            Action::HelpScroll => {
                use crate::workbench::tui::app::panes::help;
                let (w, h) = self.view.screen;
                let r = help::overlay(ratatui::layout::Rect::new(0, 0, w, h));
                let rows = r.height.saturating_sub(2);
                let last =
                    help::last_scroll(help::content(self, r.width.saturating_sub(2)).len(), rows);
                let page = usize::from(rows).max(1);
                let at = self.view.help_scroll.min(last);
                self.view.help_scroll = match key.code {
                    KeyCode::Up => at.saturating_sub(1),
                    KeyCode::Down => at + 1,
                    KeyCode::PageUp => at.saturating_sub(page),
                    KeyCode::PageDown => at + page,
                    KeyCode::Home => 0,
                    _ => last,
                }
                .min(last);
            }
            // Going back forgets what the replay showed, the map included: edits are saved
            // (or undone) first, not lost.
            Action::Playback(
                crate::workbench::worker::Playback::Back
                | crate::workbench::worker::Playback::Restart,
            ) if self.doc.unsaved => {
                self.message = Message::info(format!(
                    "the map has unsaved edits, which going back would lose: {} saves them, {} \
                     undoes them",
                    keys::hint(Action::Save),
                    keys::hint(Action::Undo)
                ));
            }
            Action::Playback(playback) => self.outbox.push(Command::Playback(playback)),
            Action::Quit => self.ask_quit(),
            Action::Undo => self.undo(),
            Action::Redo => self.redo(),
            Action::Help => {
                self.view.help = true;
                self.view.help_scroll = 0;
            }
            Action::NextPane => self.cycle(1),
            Action::PreviousPane => self.cycle(-1),
            Action::Maximize => self.view.maximized = !self.view.maximized,
            Action::History => {
                if self.view.focus == Pane::History && self.view.maximized {
                    self.view.maximized = false;
                } else {
                    self.view.focus = Pane::History;
                    self.view.maximized = true;
                }
            }
            Action::Stop => self.outbox.push(Command::Stop),
            Action::Pose(i) => {
                let Some(pose) = PAPER.get(i) else { return };
                self.jog.target_deg = target_for(&self.profile, &pose.to_deg);
                self.view.focus = Pane::Jog;
                self.message = Message::info(format!(
                    "jog target: pose {} ({:.0}°, {:.0}°)",
                    pose.name, pose.to_deg[0], pose.to_deg[1]
                ));
            }
            Action::Home => {
                let home = self.profile.home_deg();
                let to = self.profile.home_rad();
                self.motion(
                    format!(
                        "home: the arm moves slowly to ({}) and settles",
                        degrees(&home)
                    ),
                    vec![Command::Home { to }],
                    None,
                );
            }
            Action::ToggleShaped => self.jog.shaped = !self.jog.shaped,
            Action::ToggleLearn => self.toggle_learning(),
            Action::NextShaper => {
                let all = crate::schedule::ShaperType::ALL;
                let i = all.iter().position(|k| *k == self.jog.kind).unwrap_or(0);
                self.jog.kind = all
                    .iter()
                    .cycle()
                    .nth(i + 1)
                    .copied()
                    .unwrap_or(self.jog.kind);
            }
            // The measurement's moves start at home.
            Action::Measure => match self.measure_plans() {
                Ok((raw, shaped)) => {
                    let command = Command::Measure {
                        raw: Box::new(raw),
                        shaped: Box::new(shaped),
                    };
                    let question = format!(
                        "measure: the arm goes home, makes a raw move to ({}), home again, \
                         then a shaped move there",
                        degrees(&self.jog.target_deg)
                    );
                    self.motion(question, vec![command], None);
                }
                Err(e) => self.message = Message::warning(format!("cannot measure: {e}")),
            },
            Action::Survey => {
                self.survey.remeasuring = None;
                let plan = self.survey_plan(None);
                let grid = &self.profile.survey.grid_deg;
                // On hardware a node waits for the arm to stop ringing: the time, said first.
                let physical = self.profile.rig.kind != crate::profile::RigKind::Sim;
                let estimate = crate::method::survey::estimate(
                    &plan,
                    &crate::rig::JointInfo::of_profile(&self.profile),
                    physical,
                );
                let took = if physical {
                    format!(
                        ", about {} ({:.0} s a node, each waits for the arm to stop ringing)",
                        humantime::format_duration(std::time::Duration::from_secs(
                            estimate.total_s.max(0.0).round() as u64
                        )),
                        estimate.per_node.total_s
                    )
                } else {
                    String::new()
                };
                let question = format!(
                    "survey: the arm visits {} nodes over {}{took}",
                    grid.iter().map(Vec::len).product::<usize>(),
                    grid.iter()
                        .map(|a| {
                            let lo = a.iter().copied().fold(f64::INFINITY, f64::min);
                            let hi = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                            format!("{lo:.0}–{hi:.0}°")
                        })
                        .collect::<Vec<_>>()
                        .join(" × ")
                );
                self.motion(question, vec![Command::Survey(plan)], None);
            }
            Action::Record => {
                self.outbox.push(if self.rec.active {
                    Command::Record(None)
                } else {
                    Command::RecordNew
                });
            }
            // The focused pane's bindings come through `pane_act` (see `key`).
            _ => {}
        }
    }

    /// Does what a binding of the focused pane says: the pane's own keys go to the pane; the
    /// few that reach beyond it (a move, a pick into the map, a node's measure or window)
    /// are the session's.
    pub(super) fn pane_act(&mut self, action: Action, key: KeyEvent) {
        match action {
            Action::SendMove => self.send_move(),
            Action::Pick(mode) => self.pick(mode),
            Action::PickShown => self.pick(self.heatmap.mode),
            Action::MapMeasure => self.measure_node(),
            Action::OpenNodeWindow => self.open_node_window(),
            Action::HistoryOpen => self.open_history_entry(),
            _ => match self.view.focus {
                Pane::Imu => self.traces.act(action),
                Pane::Spectrum => {
                    if let Some(said) = self.spectrum.act(action, key) {
                        self.message = Message::info(said);
                    }
                }
                Pane::Map => {
                    let modes = self.profile.analysis.modes;
                    let axes = map_edits::axes_of(self.doc.map.as_ref(), &self.profile);
                    self.heatmap.act(action, key, axes, modes);
                }
                Pane::Jog => self.jog.act(action, key, &self.profile),
                Pane::History => self.history.act(action, key),
            },
        }
    }

    /// `Enter` in the map pane: (re)measure the selected node.
    pub(super) fn measure_node(&mut self) {
        if self.busy.is_some() {
            self.message =
                Message::warning(format!("busy: stop ({}) first", keys::hint(Action::Stop)));
            return;
        }
        if self.rec.replay.is_some() {
            self.message = Message::warning("replay: moves are not sent anywhere");
            return;
        }
        let axes = self.axes();
        let grid: Option<Vec<Vec<f64>>> = self
            .heatmap
            .cursor
            .iter()
            .zip(axes)
            .map(|(&i, a)| a.get(i).map(|v| vec![*v]))
            .collect();
        let Some(grid) = grid.filter(|g| g.len() == self.profile.joints.len()) else {
            self.message = Message::warning("this map's grid does not fit the profile's joints");
            return;
        };
        let pose: Vec<f64> = grid.iter().filter_map(|g| g.first().copied()).collect();
        let plan = self.survey_plan(Some(grid));
        // With a map, the node's new modes replace its old ones; without one,
        // the one-node survey becomes the map.
        let remeasuring = self.doc.map.as_ref().map(|_| self.selected_node());
        self.message = Message::info("measuring the selected node");
        self.motion(
            format!(
                "measure node ({}): the arm approaches it slowly and steps in",
                degrees(&pose)
            ),
            vec![Command::Survey(plan)],
            remeasuring,
        );
    }

    pub(super) fn cycle(&mut self, step: isize) {
        let i = Pane::ALL
            .iter()
            .position(|p| *p == self.view.focus)
            .unwrap_or(0) as isize;
        let n = Pane::ALL.len() as isize;
        self.view.focus = Pane::ALL
            .get((i + step).rem_euclid(n) as usize)
            .copied()
            .unwrap_or(self.view.focus);
    }

    /// `Enter` in the jog pane: the move to the target, raw or shaped by the map's chain.
    pub(super) fn send_move(&mut self) {
        self.learning_move = None;
        let learn = self.learning && self.doc.map.is_some();
        let request = self.jog.request(&self.profile, learn);
        let planned = self.plan(&self.pose_deg, &request);
        if !self.jog.shaped {
            // A raw step goes out at the servos' full speed: on hardware it is asked first,
            // as `h`, `m` and `S` are (a shaped move is sent at once, as before).
            let question = format!(
                "raw step: the arm jumps at full speed from ({}) to ({}), unshaped",
                degrees(&self.pose_deg),
                degrees(&self.jog.target_deg)
            );
            match planned {
                Ok(p) => self.motion(question, vec![Command::Move(Box::new(p))], None),
                Err(e) => self.message = Message::warning(format!("cannot move: {e}")),
            }
            return;
        }
        match planned {
            Ok(p) => {
                if learn && let Some(scheduled) = p.scheduled.clone() {
                    self.start_learning(scheduled);
                }
                self.outbox.push(Command::Move(Box::new(p)));
            }
            Err(e) => self.message = Message::warning(format!("cannot shape: {e}")),
        }
    }

    /// The move `request` asks for from `from_deg`, planned on the profile's joints and the
    /// map; why not, as the jog pane says it.
    pub(super) fn plan(&self, from_deg: &[f64], request: &MoveRequest) -> Result<Plan, String> {
        let joints = crate::rig::JointInfo::of_profile(&self.profile);
        let from = StartPose::from_deg(from_deg);
        plan(
            &self.profile,
            &joints,
            self.doc.map.as_ref(),
            &from,
            request,
        )
        .map_err(|e| match e {
            PlanError::NoMap => format!(
                "no map yet: survey ({}) or start with --map",
                keys::hint(Action::Survey)
            ),
            e => e.to_string(),
        })
    }

    /// The paper's measurement at the jog target: its raw and its shaped move, both from home.
    fn measure_plans(&self) -> Result<(Plan, Plan), String> {
        let home = self.profile.home_deg();
        let shaped = self.jog.request(&self.profile, false);
        let raw = MoveRequest {
            shaping: Shaping::Raw,
            ..shaped.clone()
        };
        let shaped = MoveRequest {
            shaping: Shaping::Map {
                kind: self.jog.kind,
                schedule: None,
                outside_map: false,
            },
            ..shaped
        };
        Ok((self.plan(&home, &raw)?, self.plan(&home, &shaped)?))
    }

    pub(super) fn survey_plan(&self, grid: Option<Vec<Vec<f64>>>) -> SurveyPlan {
        SurveyPlan::from_profile(&self.profile, grid)
    }
}
