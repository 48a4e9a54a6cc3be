//! The workbench's session: what the panes share (the profile, the map, the running job, the
//! message line, the question asked, the commands for the worker), the panes themselves (each
//! owns its state, its keys and its drawing: see [`super::panes`]), and what keys and worker
//! events do to them. Rendering reads it and nothing else (see [`super::render`]).
#![allow(
    clippy::indexing_slicing,
    reason = "per joint, mode and table: lengths the profile check fixed on load or that were built alongside"
)]

use std::path::PathBuf;

use ratatui::crossterm::event::{KeyCode, KeyEvent};

use super::analysis::{Analysis, Analyst, Done, Job, Purpose};
use super::keys::{self, Action, Scope};
use super::panes::heatmap::MapPane;
pub use super::panes::heatmap::NodeWindow;
use super::panes::jog::{JogPane, target_for};
pub use super::panes::spectrum::{SpectrumPane, SpectrumView};
use super::panes::traces::ImuPane;
pub use super::panes::traces::Trace;
use crate::analysis::Mode;
use crate::map::FrequencyMap;
use crate::method::experiment::PAPER;
use crate::method::survey::SurveyPlan;
use crate::profile::Profile;
use crate::rig::Sample;
use crate::schedule::{Policy, Scheduled};
use crate::shaping::ShaperKind;
use crate::workbench::theme::Theme;
use crate::workbench::worker::{Command, Event, MoveOutcome};

/// The panes, in focus order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Pane {
    Imu,
    Spectrum,
    Map,
    Jog,
}

impl Pane {
    pub const ALL: [Pane; 4] = [Pane::Imu, Pane::Spectrum, Pane::Map, Pane::Jog];
    pub fn title(self) -> &'static str {
        match self {
            Pane::Imu => "IMU",
            Pane::Spectrum => "Spectrum",
            Pane::Map => "Map",
            Pane::Jog => "Jog",
        }
    }
}

/// Where a key goes, as [`App::route`] finds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// A binding's action.
    Act(Action),
    /// To the focused pane: its binding's action, if it has one.
    Pane(Option<Action>),
    /// Refused: the terminal is too small to show what it would do.
    TooSmall,
    /// Nothing (the help overlay swallows the keys it has no binding for).
    Nothing,
}

/// A question the workbench waits on (y / n), and what a yes does.
#[derive(Debug, Clone)]
pub struct Ask {
    pub question: String,
    then: Then,
}

#[derive(Debug, Clone)]
enum Then {
    /// Send these commands (arm motion); `remeasuring` as for a node re-measure.
    Motion {
        commands: Vec<Command>,
        remeasuring: Option<usize>,
    },
    /// Quit with unsaved map changes: y saves first, n drops them.
    Quit,
}

/// How many map edits `u` can undo.
const UNDO_DEPTH: usize = 32;

#[derive(Debug)]
pub struct App {
    pub profile: Profile,
    pub theme: Theme,
    pub rig_name: String,
    pub focus: Pane,
    pub maximized: bool,
    pub help: bool,
    pub quit: bool,
    /// Ctrl-Z: the event loop gives the terminal back and suspends.
    pub suspend: bool,
    /// The first rig failure of the session: shown, and the session ends in error.
    pub fault: Option<String>,
    pub now: f64,
    pub pose_deg: Vec<f64>,
    pub traces: ImuPane,
    pub spectrum: SpectrumPane,
    pub heatmap: MapPane,
    pub jog: JogPane,
    /// The map: the session's, not the map pane's, as surveys, picks in the spectrum pane,
    /// the jog pane's chain and undo all use it.
    pub map: Option<FrequencyMap>,
    pub survey: Option<(usize, usize)>,
    /// The map node being re-measured (row-major index), if that is what the survey is.
    pub remeasuring: Option<usize>,
    pub busy: Option<String>,
    /// The running move's phase (raw or shaped), and the rig time it began at.
    pub phase: Option<(bool, crate::method::moves::Phase, f64)>,
    pub message: String,
    pub stopped: bool,
    pub recording: bool,
    /// The live IMU stream's counts, on rigs whose IMU can lose samples.
    pub imu: Option<crate::rig::imu::ImuHealth>,
    /// The file being recorded to, while a recording runs.
    pub recording_to: Option<String>,
    /// Where the replay is, when the workbench plays a recording back (`quell --replay`).
    pub replay: Option<crate::workbench::worker::ReplayStatus>,
    /// Commands for the worker, taken by the event loop.
    pub outbox: Vec<Command>,
    /// Set when something visible changed.
    pub dirty: bool,
    /// Where the map is kept (Ctrl-S, and after every survey and edit); `None`: nowhere.
    pub map_path: Option<PathBuf>,
    /// The map has changes not written to `map_path`.
    pub unsaved: bool,
    /// The maps before each edit, newest last, for `u`.
    undo: Vec<Option<FrequencyMap>>,
    /// The question shown, waiting for y / n.
    pub ask: Option<Ask>,
    /// Arm motion asks first (a hardware rig).
    pub confirm_motion: bool,
    /// The terminal's size (columns, rows), as the event loop last saw it.
    pub screen: (u16, u16),
    /// Where spectra are worked out (see [`super::analysis`]).
    analysis: Analysis,
    /// The modes found at each node of the whole-grid survey running (row-major; `None`: not
    /// reached yet), so that a survey cut short keeps what it finished.
    survey_found: Vec<Option<Vec<Mode>>>,
}

/// Angles for a message: `45°, 30°`.
fn degrees(deg: &[f64]) -> String {
    deg.iter()
        .map(|d| format!("{d:.0}°"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A pose as a map key, to a tenth of a degree.
fn pose_key(deg: &[f64]) -> Vec<i64> {
    deg.iter().map(|v| (v * 10.0).round() as i64).collect()
}

impl App {
    pub fn new(
        profile: Profile,
        theme: Theme,
        rig_name: String,
        map: Option<FrequencyMap>,
    ) -> Self {
        let home = profile.home_deg();
        let axes = map
            .as_ref()
            .map_or(profile.survey.grid_deg.len(), |m| m.meta.axes_deg.len());
        Self {
            theme,
            rig_name,
            focus: Pane::Jog,
            maximized: false,
            help: false,
            quit: false,
            suspend: false,
            fault: None,
            now: 0.0,
            pose_deg: home.clone(),
            traces: ImuPane::new(profile.imu.rate_hz, profile.joints.len()),
            spectrum: SpectrumPane::default(),
            heatmap: MapPane::new(axes),
            jog: JogPane::new(&profile),
            map,
            survey: None,
            remeasuring: None,
            busy: None,
            phase: None,
            message: format!(
                "ready: {} pick a target, {} moves, {} surveys, {} help",
                keys::hints(&[Action::Pose(0), Action::Pose(1), Action::Pose(2)], "/"),
                keys::hint(Action::SendMove),
                keys::hint(Action::Survey),
                keys::hint(Action::Help),
            ),
            stopped: false,
            recording: false,
            imu: None,
            recording_to: None,
            replay: None,
            outbox: Vec::new(),
            dirty: true,
            map_path: None,
            unsaved: false,
            undo: Vec::new(),
            ask: None,
            confirm_motion: profile.rig.kind != crate::profile::RigKind::Sim,
            screen: (u16::MAX, u16::MAX),
            analysis: Analysis::Inline(Analyst {
                config: profile.analysis_config(),
                rate_hz: profile.imu.rate_hz,
            }),
            survey_found: Vec::new(),
            profile,
        }
    }

    /// Takes one sample into the traces (allocation-free).
    pub fn sample(&mut self, s: &Sample) {
        self.traces.sample(s);
        for (p, v) in self.pose_deg.iter_mut().zip(&s.joints) {
            *p = v.to_degrees();
        }
        self.now = s.t;
        self.dirty = true;
    }

    pub fn policy(&self) -> Policy {
        self.jog.policy(&self.profile)
    }

    /// The chain the map gives at the jog target, or why there is none (cached: see
    /// [`JogPane::chain`]).
    pub fn chain(&self) -> Result<Scheduled, String> {
        self.jog.chain(self.map.as_ref(), &self.profile)
    }

    pub fn event(&mut self, event: Event) {
        self.dirty = true;
        match event {
            Event::Samples(samples) => {
                samples.iter().for_each(|s| self.sample(s));
                if self.spectrum.rolling_due(self.now) {
                    self.rolling_spectrum();
                }
            }
            Event::Busy(what) => {
                self.busy = Some(what.clone());
                self.stopped = false;
                self.message = format!("{what}…");
            }
            Event::Phase { shaped, phase } => self.phase = Some((shaped, phase, self.now)),
            Event::Imu(health) => self.imu = Some(health),
            Event::MoveDone(outcome) => self.move_done(*outcome),
            Event::MeasureDone { raw, shaped } => {
                self.move_done(*raw);
                self.move_done(*shaped);
            }
            Event::SurveyNode(n) => {
                self.survey = Some((n.done + 1, n.total));
                self.message = format!("survey {}", n.summary());
                self.keep_node_window(&n);
                if self.remeasuring.is_none() {
                    if n.done == 0 {
                        self.survey_found.clear();
                    }
                    self.survey_found.resize(n.total, None);
                    if let Some(slot) = self.survey_found.get_mut(n.index) {
                        *slot = Some(n.found.clone());
                    }
                }
            }
            Event::Homed => {
                self.message = "home: the arm is at rest there".into();
            }
            Event::SurveyDone(new) => {
                self.survey = None;
                self.survey_found.clear();
                let before = self.map.clone();
                match (self.remeasuring.take(), &mut self.map) {
                    (Some(index), Some(map)) => {
                        let mut nodes = map.nodes().to_vec();
                        let replaced = match (nodes.get_mut(index), new.nodes().first()) {
                            (Some(slot), Some(found)) => {
                                *slot = found.clone();
                                true
                            }
                            _ => false,
                        };
                        let updated = FrequencyMap::new(map.meta.clone(), nodes)
                            .ok()
                            .filter(|_| replaced);
                        match updated {
                            Some(mut updated) => {
                                updated.corrections = map.corrections.clone();
                                *map = updated;
                                self.message = "node re-measured".into();
                                self.edited(before);
                            }
                            None => {
                                self.message =
                                    "the re-measured node does not fit the map; kept it".into()
                            }
                        }
                    }
                    _ => {
                        self.heatmap.cursor = vec![0; new.meta.axes_deg.len()];
                        self.map = Some(*new);
                        self.message = "survey done: the map is ready".into();
                        self.edited(before);
                    }
                }
            }
            Event::Idle => {
                self.busy = None;
                self.phase = None;
            }
            Event::Stopped => {
                self.busy = None;
                self.phase = None;
                self.survey = None;
                self.remeasuring = None;
                self.stopped = true;
                self.message = "stopped: the arm holds where it is".into();
                self.keep_finished_nodes();
            }
            Event::Recording(path) => {
                self.recording = path.is_some();
                self.recording_to = path.clone();
                self.message = match path {
                    Some(p) => format!("recording to {p}"),
                    None => "recording stopped".into(),
                };
            }
            Event::Replay(status) => {
                if status.finished && !self.replay.as_ref().is_some_and(|r| r.finished) {
                    self.message = "replay: end of the recording".into();
                }
                self.replay = Some(status);
            }
            Event::Error(e) => self.message = format!("error: {e}"),
            Event::Fault(e) => {
                self.message = format!(
                    "error: the rig failed: {e} ({} quits)",
                    keys::hint(Action::Quit)
                );
                self.fault.get_or_insert(e);
                self.keep_finished_nodes();
            }
        }
    }

    /// Plays a recording back: the status bar shows where, and the keys drive the playback.
    pub fn replaying(&mut self, status: crate::workbench::worker::ReplayStatus) {
        self.replay = Some(status);
        use crate::workbench::worker::Playback;
        self.message = format!(
            "replay: {} pause, {} next result, {} speed; moves are not sent anywhere",
            keys::hint(Action::Playback(Playback::TogglePause)),
            keys::hint(Action::Playback(Playback::Step)),
            keys::hints(
                &[
                    Action::Playback(Playback::Slower),
                    Action::Playback(Playback::Faster)
                ],
                " "
            ),
        );
    }

    /// The spectrum of the live samples of the last analysis window.
    fn rolling_spectrum(&mut self) {
        let since = self.now - self.profile.analysis.window_s;
        let window = self.traces.window(since, f64::INFINITY);
        self.ask_spectrum(Purpose::Rolling, window, None);
    }

    /// Asks for the spectrum of a window of IMU axes measured at `pose_deg`, to show.
    fn ask_spectrum(
        &mut self,
        purpose: Purpose,
        window: [Vec<f64>; 3],
        pose_deg: Option<Vec<f64>>,
    ) {
        let ticket = self.spectrum.ticket();
        self.ask_analysis(Job::Window {
            ticket,
            purpose,
            window,
            pose_deg,
        });
    }

    fn ask_analysis(&mut self, job: Job) {
        if let Some(done) = self.analysis.ask(job) {
            self.analysed(done);
        }
    }

    /// From here on the spectrum work runs on a thread of its own (the event loop's
    /// workbench; an app driven directly does it inline: see [`super::analysis`]).
    pub fn analyse_off_thread(&mut self) -> std::io::Result<()> {
        self.analysis = Analysis::spawn(self.analyst())?;
        Ok(())
    }

    fn analyst(&self) -> Analyst {
        Analyst {
            config: self.profile.analysis_config(),
            rate_hz: self.profile.imu.rate_hz,
        }
    }

    /// Where finished spectrum work arrives, for the event loop (never, when inline).
    pub fn analysis_results(&self) -> crossbeam_channel::Receiver<Done> {
        self.analysis.results()
    }

    /// Finished spectrum work: shown (or said) if still wanted.
    pub fn analysed(&mut self, done: Done) {
        self.dirty = true;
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
                            self.message = format!("spectrum: the window of node ({node})");
                        }
                    }
                    Err(e) => match purpose {
                        Purpose::Rolling => self.message = format!("rolling spectrum: {e}"),
                        Purpose::Open => self.message = format!("node ({node}): {e}"),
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

    /// Keeps a survey node's residual window (from the live traces) so that its spectrum can
    /// be opened and picked from later, and shows it.
    fn keep_node_window(&mut self, n: &crate::method::survey::NodeDone) {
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

    /// A survey stopped or failed part way: its finished nodes become the map when there is
    /// none, or replace those nodes of the map when it has the survey's grid (an edit, which
    /// `u` undoes); nothing is ever dropped silently.
    fn keep_finished_nodes(&mut self) {
        let found = std::mem::take(&mut self.survey_found);
        let done = found.iter().filter(|f| f.is_some()).count();
        let grid = self.profile.survey.grid_deg.clone();
        if done == 0 || found.len() != grid.iter().map(Vec::len).product::<usize>() {
            return;
        }
        let source = format!(
            "workbench survey on the {}, cut short after {done} of {} nodes",
            self.rig_name,
            found.len()
        );
        let modes: Vec<Vec<Mode>> = found
            .iter()
            .map(|f| f.clone().unwrap_or_default())
            .collect();
        let rate = self.profile.imu.rate_hz;
        let partial =
            match crate::method::survey::map_of(&self.profile, &grid, &modes, rate, source) {
                Ok(m) => m,
                Err(e) => {
                    self.message = format!(
                        "{}; the finished nodes do not make a map: {e}",
                        self.message
                    );
                    return;
                }
            };
        let before = self.map.clone();
        let kept = match &mut self.map {
            None => {
                self.heatmap.cursor = vec![0; grid.len()];
                self.map = Some(partial);
                format!("the {done} finished nodes make the map (the others missing)")
            }
            Some(map) if map.meta.axes_deg == grid => {
                let mut nodes = map.nodes().to_vec();
                for (i, f) in found.iter().enumerate() {
                    if f.is_some() {
                        nodes[i] = partial.node(i).to_vec();
                    }
                }
                match FrequencyMap::new(map.meta.clone(), nodes) {
                    Ok(mut updated) => {
                        updated.corrections = map.corrections.clone();
                        *map = updated;
                        format!("the {done} finished nodes replace theirs in the map")
                    }
                    Err(e) => {
                        self.message =
                            format!("{}; the finished nodes do not fit: {e}", self.message);
                        return;
                    }
                }
            }
            Some(_) => {
                self.message = format!(
                    "{}; the {done} finished nodes are not kept: the map has another grid",
                    self.message
                );
                return;
            }
        };
        self.message = format!("{}; {kept}", self.message);
        self.edited(before);
    }

    /// The pose of the selected map node, degrees.
    pub fn selected_pose(&self) -> Option<Vec<f64>> {
        self.heatmap
            .cursor
            .iter()
            .zip(self.axes())
            .map(|(&i, a)| a.get(i).copied())
            .collect()
    }

    /// Row-major index of the map node at `pose_deg` (to a hundredth of a degree), if any.
    pub fn node_at(&self, pose_deg: &[f64]) -> Option<usize> {
        let axes = &self.map.as_ref()?.meta.axes_deg;
        if axes.len() != pose_deg.len() {
            return None;
        }
        axes.iter().zip(pose_deg).try_fold(0, |index, (a, p)| {
            let i = a.iter().position(|v| (v - p).abs() < 0.01)?;
            Some(index * a.len() + i)
        })
    }

    /// After a map edit: `before` goes on the undo stack, and the map is saved (not in a
    /// replay, whose maps must not overwrite the kept one unasked: Ctrl-S saves there).
    fn edited(&mut self, before: Option<FrequencyMap>) {
        if self.undo.len() == UNDO_DEPTH {
            self.undo.remove(0);
        }
        self.undo.push(before);
        self.unsaved = true;
        if self.replay.is_none() {
            self.autosave();
        }
    }

    /// Saves and says so after the current message (or why not).
    fn autosave(&mut self) {
        match self.save() {
            Ok(path) => self.message = format!("{}; saved to {path}", self.message),
            Err(e) => self.message = format!("{}; error: {e}", self.message),
        }
    }

    /// Writes the map to `map_path` (atomically); the path written, or why not.
    pub fn save(&mut self) -> Result<String, String> {
        let Some(map) = &self.map else {
            return Err("no map to save yet".into());
        };
        let Some(path) = &self.map_path else {
            return Err(
                "nowhere to save the map (no data directory: set XDG_DATA_HOME or \
                 HOME, or start with --map FILE)"
                    .into(),
            );
        };
        let shown = path.display().to_string();
        map.save(path).map_err(|e| {
            format!(
                "cannot save the map to {shown}: {e} ({} retries)",
                keys::hint(Action::Save)
            )
        })?;
        self.unsaved = false;
        Ok(shown)
    }

    /// `u`: back to the map before the last edit.
    fn undo(&mut self) {
        let Some(before) = self.undo.pop() else {
            self.message = "nothing to undo".into();
            return;
        };
        self.message = match &before {
            Some(_) => "undid the last map edit".into(),
            None => "undid the survey: no map now (the saved file keeps the last map)".into(),
        };
        if let Some(m) = &before {
            self.heatmap.cursor.resize(m.meta.axes_deg.len(), 0);
        }
        let had_map = before.is_some();
        self.map = before;
        self.unsaved = had_map;
        if had_map && self.replay.is_none() {
            self.autosave();
        }
    }

    /// Arm motion: sent at once on the simulator; on hardware asked first (y / n).
    fn motion(&mut self, question: String, commands: Vec<Command>, remeasuring: Option<usize>) {
        if self.confirm_motion && self.replay.is_none() {
            // y and n are what `answer` reads; the table's `Answer` binding routes them.
            self.message = format!("{question}? y: go, any other key: cancel");
            self.ask = Some(Ask {
                question: self.message.clone(),
                then: Then::Motion {
                    commands,
                    remeasuring,
                },
            });
        } else {
            if remeasuring.is_some() {
                self.remeasuring = remeasuring;
            }
            self.outbox.extend(commands);
        }
    }

    /// The answer to the question shown.
    fn answer(&mut self, ask: Ask, code: KeyCode) {
        match ask.then {
            Then::Motion {
                commands,
                remeasuring,
            } => {
                if code == KeyCode::Char('y') && !self.too_small() {
                    if remeasuring.is_some() {
                        self.remeasuring = remeasuring;
                    }
                    self.outbox.extend(commands);
                    self.message = "going".into();
                } else {
                    self.message = "cancelled: nothing moved".into();
                }
            }
            Then::Quit => match code {
                KeyCode::Char('y') => match self.save() {
                    Ok(path) => {
                        self.message = format!("map saved to {path}; quitting");
                        self.outbox.push(Command::Stop);
                        self.quit = true;
                    }
                    Err(e) => self.message = format!("error: {e}; not quitting"),
                },
                KeyCode::Char('n') => {
                    self.outbox.push(Command::Stop);
                    self.quit = true;
                }
                _ => self.message = "quit cancelled".into(),
            },
        }
    }

    /// Below the size the panes need nothing is drawn, so no key may start anything unseen.
    pub fn too_small(&self) -> bool {
        self.screen.0 < super::MIN_SIZE.0 || self.screen.1 < super::MIN_SIZE.1
    }

    /// `q`: quits, asking first when the map has unsaved changes.
    fn ask_quit(&mut self) {
        if !(self.unsaved && self.map.is_some()) {
            self.outbox.push(Command::Stop);
            self.quit = true;
            return;
        }
        let save = match &self.map_path {
            Some(p) => format!("y: save to {} and quit", p.display()),
            None => "(nowhere to save it)".into(),
        };
        self.message =
            format!("the map has unsaved changes: {save}, n: quit without saving, Esc: stay");
        self.ask = Some(Ask {
            question: self.message.clone(),
            then: Then::Quit,
        });
    }

    fn move_done(&mut self, outcome: MoveOutcome) {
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
        self.message = match outcome.residual.imu_tip_p2p_mm {
            Some(mm) => format!(
                "{} move to ({}): residual {mm:.1} mm peak-to-peak (IMU){}",
                if outcome.shaped { "shaped" } else { "raw" },
                outcome
                    .to_deg
                    .iter()
                    .map(|d| format!("{d:.0}°"))
                    .collect::<Vec<_>>()
                    .join(", "),
                outcome
                    .residual
                    .tip_p2p_mm
                    .map_or(String::new(), |t| format!(", truth {t:.1} mm"))
            ),
            None if self.profile.imu.kind == crate::profile::ImuKind::None => {
                "move done (no IMU: nothing measured)".into()
            }
            None => format!(
                "move done: IMU {:.2} m/s² peak-to-peak",
                outcome.residual.imu_p2p_mps2
            ),
        };
        self.jog.moved(outcome);
    }

    /// `Enter` in the jog pane: the move to the target, raw or shaped by the map's chain.
    fn send_move(&mut self) {
        let to: Vec<f64> = self.jog.target_deg.iter().map(|d| d.to_radians()).collect();
        if !self.jog.shaped {
            self.outbox.push(Command::Move { to, shaper: None });
            return;
        }
        match self.chain() {
            Ok(c) => self.outbox.push(Command::Move {
                to,
                shaper: Some(c.shaper),
            }),
            Err(e) => self.message = format!("cannot shape: {e}"),
        }
    }

    fn survey_plan(&self, grid: Option<Vec<Vec<f64>>>) -> SurveyPlan {
        SurveyPlan::from_profile(&self.profile, grid)
    }

    /// Row-major index of the map node under the cursor.
    pub fn selected_node(&self) -> usize {
        let axes = self.axes();
        self.heatmap
            .cursor
            .iter()
            .zip(axes)
            .fold(0, |index, (&i, a)| index * a.len() + i)
    }

    /// The grid of the map shown (or of the profile's survey when there is no map yet).
    pub fn axes(&self) -> &[Vec<f64>] {
        self.map
            .as_ref()
            .map_or(&self.profile.survey.grid_deg, |m| &m.meta.axes_deg)
    }

    /// What `key` does now, looked up in [`keys::TABLE`] by precedence: the Ctrl keys that act
    /// everywhere, then a pending question (any key answers it), then the too-small
    /// terminal's refusal (only q and space pass), then the help overlay's keys, then the
    /// replay's playback keys, then the global keys, then the focused pane's.
    pub fn route(&self, key: KeyEvent) -> Route {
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
        if self.help {
            return keys::lookup(Scope::Help, key).map_or(Route::Nothing, Route::Act);
        }
        if self.replay.is_some()
            && let Some(action) = keys::lookup(Scope::Replay, key)
        {
            return Route::Act(action);
        }
        match global {
            Some(action) => Route::Act(action),
            None => Route::Pane(keys::lookup(Scope::Pane(self.focus), key)),
        }
    }

    pub fn key(&mut self, key: KeyEvent) {
        self.dirty = true;
        match self.route(key) {
            Route::Act(action) => self.act(action, key),
            Route::Pane(action) => {
                if self.focus == Pane::Map {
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
                self.message = format!(
                    "the terminal is too small to draw: only {} and {} act",
                    keys::hint(Action::Quit),
                    keys::hint(Action::Stop)
                );
            }
            Route::Nothing => {}
        }
    }

    /// Does what a binding says (see [`keys::TABLE`]); `key` is the key that matched it.
    fn act(&mut self, action: Action, key: KeyEvent) {
        match action {
            Action::Suspend => self.suspend = true,
            Action::Interrupt => {
                self.outbox.push(Command::Stop);
                self.quit = true;
            }
            Action::Save => {
                self.message = match self.save() {
                    Ok(path) => format!("map saved to {path}"),
                    Err(e) => format!("error: {e}"),
                };
            }
            Action::Answer => {
                if let Some(ask) = self.ask.take() {
                    self.answer(ask, key.code);
                }
            }
            Action::CloseHelp => self.help = false,
            Action::Playback(playback) => self.outbox.push(Command::Playback(playback)),
            Action::Quit => self.ask_quit(),
            Action::Undo => self.undo(),
            Action::Help => self.help = true,
            Action::NextPane => self.cycle(1),
            Action::PreviousPane => self.cycle(-1),
            Action::Maximize => self.maximized = !self.maximized,
            Action::Stop => self.outbox.push(Command::Stop),
            Action::Pose(i) => {
                let Some(pose) = PAPER.get(i) else { return };
                self.jog.target_deg = target_for(&self.profile, &pose.to_deg);
                self.focus = Pane::Jog;
                self.message = format!(
                    "jog target: pose {} ({:.0}°, {:.0}°)",
                    pose.name, pose.to_deg[0], pose.to_deg[1]
                );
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
            Action::NextShaper => {
                let all = ShaperKind::ALL;
                let i = all.iter().position(|k| *k == self.jog.kind).unwrap_or(0);
                self.jog.kind = all[(i + 1) % all.len()];
            }
            Action::Measure => match self.chain() {
                Ok(c) => {
                    let command = Command::Measure {
                        to: self.jog.target_deg.iter().map(|d| d.to_radians()).collect(),
                        shaper: c.shaper,
                    };
                    let question = format!(
                        "measure: the arm goes home, makes a raw move to ({}), home again, \
                         then a shaped move there",
                        degrees(&self.jog.target_deg)
                    );
                    self.motion(question, vec![command], None);
                }
                Err(e) => self.message = format!("cannot measure: {e}"),
            },
            Action::Survey => {
                self.remeasuring = None;
                let plan = self.survey_plan(None);
                let grid = &self.profile.survey.grid_deg;
                let question = format!(
                    "survey: the arm visits {} nodes over {} (a raw step into each)",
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
                let to = (!self.recording).then(crate::recording::default_path);
                self.outbox.push(Command::Record(to));
            }
            // The focused pane's bindings come through `pane_act` (see `key`).
            _ => {}
        }
    }

    /// Does what a binding of the focused pane says: the pane's own keys go to the pane; the
    /// few that reach beyond it (a move, a pick into the map, a node's measure or window)
    /// are the session's.
    fn pane_act(&mut self, action: Action, key: KeyEvent) {
        match action {
            Action::SendMove => self.send_move(),
            Action::Pick(mode) => self.pick(mode),
            Action::PickShown => self.pick(self.heatmap.mode),
            Action::MapMeasure => self.measure_node(),
            Action::OpenNodeWindow => self.open_node_window(),
            _ => match self.focus {
                Pane::Imu => self.traces.act(action),
                Pane::Spectrum => {
                    if let Some(said) = self.spectrum.act(action, key) {
                        self.message = said;
                    }
                }
                Pane::Map => {
                    let modes = self.profile.analysis.modes;
                    let axes = self
                        .map
                        .as_ref()
                        .map_or(&self.profile.survey.grid_deg, |m| &m.meta.axes_deg);
                    self.heatmap.act(action, key, axes, modes);
                }
                Pane::Jog => self.jog.act(action, key, &self.profile),
            },
        }
    }

    /// `Enter` in the map pane: (re)measure the selected node.
    fn measure_node(&mut self) {
        if self.busy.is_some() {
            self.message = format!("busy: stop ({}) first", keys::hint(Action::Stop));
            return;
        }
        if self.replay.is_some() {
            self.message = "replay: moves are not sent anywhere".into();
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
            self.message = "this map's grid does not fit the profile's joints".into();
            return;
        };
        let pose: Vec<f64> = grid.iter().map(|g| g[0]).collect();
        let plan = self.survey_plan(Some(grid));
        // With a map, the node's new modes replace its old ones; without one,
        // the one-node survey becomes the map.
        let remeasuring = self.map.as_ref().map(|_| self.selected_node());
        self.message = "measuring the selected node".into();
        self.motion(
            format!(
                "measure node ({}): the arm approaches it slowly and steps in",
                degrees(&pose)
            ),
            vec![Command::Survey(plan)],
            remeasuring,
        );
    }

    fn cycle(&mut self, step: isize) {
        let i = Pane::ALL.iter().position(|p| *p == self.focus).unwrap_or(0) as isize;
        let n = Pane::ALL.len() as isize;
        self.focus = Pane::ALL[((i + step).rem_euclid(n)) as usize];
    }

    /// The user's peak pick: the frequency under the cursor, refined by the analysis (see
    /// [`App::picked`]).
    fn pick(&mut self, mode: usize) {
        let Some(view) = &self.spectrum.view else {
            return;
        };
        let Some(&(f_hz, _)) = view.points.get(view.cursor) else {
            return;
        };
        let job = Job::Pick {
            mode,
            f_hz,
            axis: view.window[view.axis].clone(),
            fs: view.sample_rate_hz,
            pose_deg: view.pose_deg.clone(),
        };
        self.ask_analysis(job);
    }

    /// A refined pick (`found`, near `f_hz`), stored as mode `mode` of the map node its window
    /// was measured at (`pose_deg`).
    fn picked(&mut self, mode: usize, f_hz: f64, found: Option<Mode>, pose_deg: Option<Vec<f64>>) {
        let Some(found) = found else {
            self.message = format!("no peak near {f_hz:.2} Hz");
            return;
        };
        let Some(pose) = pose_deg else {
            self.message = format!(
                "the rolling window belongs to no map node: pick from a move's or a node's \
                 window ({}, or Map: {})",
                keys::hint(Action::RollingWindow),
                keys::hint(Action::OpenNodeWindow)
            );
            return;
        };
        if self.map.is_none() {
            self.message = format!(
                "picked {:.3} Hz, but there is no map to put it in",
                found.freq_hz
            );
            return;
        }
        let Some(index) = self.node_at(&pose) else {
            self.message = format!(
                "this window was measured at ({}), which is not a node of the map: nothing set",
                degrees(&pose)
            );
            return;
        };
        let before = self.map.clone();
        let Some(map) = &mut self.map else {
            self.message = format!(
                "picked {:.3} Hz, but there is no map to put it in",
                found.freq_hz
            );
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
        if let Ok(mut updated) = FrequencyMap::new(map.meta.clone(), nodes) {
            updated.corrections = map.corrections.clone();
            *map = updated;
            self.message = format!(
                "mode {} of node ({}) set to {:.3} Hz (picked)",
                mode + 1,
                degrees(&pose),
                found.freq_hz
            );
            self.edited(before);
        }
    }

    /// `o` in the map pane: the selected node's survey window in the spectrum pane.
    fn open_node_window(&mut self) {
        let Some(pose) = self.selected_pose() else {
            return;
        };
        let Some((pose, window)) = self.heatmap.node_windows.get(&pose_key(&pose)).cloned() else {
            self.message = format!(
                "no window of node ({}) in this session: measure it ({})",
                degrees(&pose),
                keys::hint(Action::MapMeasure)
            );
            return;
        };
        self.spectrum.rolling = false;
        self.ask_spectrum(Purpose::Open, window, Some(pose));
        self.focus = Pane::Spectrum;
    }
}

impl App {
    /// The running move's phase for the status bar: which move, what it does, and the time
    /// left where the phase has a known length (the step's stream, the residual window), else
    /// the time it has taken so far.
    pub fn phase_text(&self) -> Option<String> {
        use crate::method::moves::Phase;
        let (shaped, phase, since) = self.phase?;
        let which = if shaped { "shaped" } else { "raw" };
        let elapsed = (self.now - since).max(0.0);
        let (what, time) = match phase {
            Phase::Settling => ("settling", format!("{elapsed:.1} s")),
            Phase::Streaming { duration_s } => (
                "streaming",
                format!("{:.1} s left", (duration_s - elapsed).max(0.0)),
            ),
            Phase::Arriving => ("arriving", format!("{elapsed:.1} s")),
            Phase::Measuring { window_s } => (
                "measuring",
                format!("{:.1} s left", (window_s - elapsed).max(0.0)),
            ),
            Phase::Watching { max_s } => (
                "watching it settle",
                format!("at most {:.1} s left", (max_s - elapsed).max(0.0)),
            ),
        };
        Some(format!("{which}: {what}, {time}"))
    }
}

#[cfg(test)]
mod phase_tests {
    use super::*;
    use crate::method::moves::Phase;
    use crate::workbench::theme::{Palette, Theme};

    fn app() -> App {
        let profile = crate::profile::Profile::resolve(Some("sim")).unwrap();
        let theme = Theme::resolve(Some("dark"), Palette::Indexed256).unwrap();
        App::new(profile, theme, "sim".into(), None)
    }

    #[test]
    fn the_status_bar_shows_the_moves_phase_and_the_time_left() {
        let mut app = app();
        assert_eq!(app.phase_text(), None);
        app.event(Event::Busy("measuring: raw, then shaped".into()));
        app.now = 10.0;
        app.event(Event::Phase {
            shaped: false,
            phase: Phase::Settling,
        });
        app.now = 10.4;
        assert_eq!(app.phase_text().unwrap(), "raw: settling, 0.4 s");
        app.event(Event::Phase {
            shaped: true,
            phase: Phase::Measuring { window_s: 3.0 },
        });
        app.now = 11.2;
        assert_eq!(app.phase_text().unwrap(), "shaped: measuring, 2.2 s left");
        app.now = 20.0;
        assert_eq!(app.phase_text().unwrap(), "shaped: measuring, 0.0 s left");
        app.event(Event::Idle);
        assert_eq!(app.phase_text(), None);
    }
}
