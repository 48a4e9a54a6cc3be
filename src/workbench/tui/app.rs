//! The workbench's state and what keys and worker events do to it. Rendering reads it and
//! nothing else (see [`super::render`]).
#![allow(
    clippy::indexing_slicing,
    reason = "per joint, mode and table: lengths the profile check fixed on load or that were built alongside"
)]

use std::collections::HashMap;
use std::path::PathBuf;

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use super::keys::{self, Action, Scope};
use crate::analysis::{Analyzer, Mode};
use crate::map::FrequencyMap;
use crate::method::experiment::PAPER;
use crate::method::survey::SurveyPlan;
use crate::profile::Profile;
use crate::rig::Sample;
use crate::schedule::{Policy, Scheduled, chain_at};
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

/// A rolling buffer of (t, value) points that never reallocates once full.
#[derive(Debug, Clone)]
pub struct Trace {
    points: Vec<(f64, f64)>,
    capacity: usize,
}

impl Trace {
    pub fn new(capacity: usize) -> Self {
        Self {
            points: Vec::with_capacity(2 * capacity),
            capacity,
        }
    }

    pub fn push(&mut self, t: f64, v: f64) {
        if self.points.len() == 2 * self.capacity {
            // Drop the older half in place: no allocation.
            self.points.drain(..self.capacity);
        }
        self.points.push((t, v));
    }

    /// The points from `since` on.
    pub fn since(&self, since: f64) -> &[(f64, f64)] {
        let first = self.points.partition_point(|p| p.0 < since);
        &self.points[first..]
    }

    pub fn last(&self) -> Option<(f64, f64)> {
        self.points.last().copied()
    }
}

/// How often the rolling spectrum is recomputed, s of rig time.
const ROLLING_EVERY_S: f64 = 0.25;

/// The last spectrum shown, with its cursor.
#[derive(Debug, Clone)]
pub struct SpectrumView {
    pub points: Vec<(f64, f64)>,
    pub modes: Vec<Mode>,
    pub cursor: usize,
    pub sample_rate_hz: f64,
    pub window: [Vec<f64>; 3],
    pub axis: usize,
    /// The pose the window was measured at, degrees (`None`: the rolling window of live
    /// samples, which belongs to no node).
    pub pose_deg: Option<Vec<f64>>,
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

/// A survey node's pose (degrees) and residual window (IMU axes).
pub type NodeWindow = (Vec<f64>, [Vec<f64>; 3]);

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
    pub accel: [Trace; 3],
    pub joints: Vec<Trace>,
    pub show_joints: bool,
    pub window_s: f64,
    pub now: f64,
    pub pose_deg: Vec<f64>,
    pub spectrum: Option<SpectrumView>,
    /// Spectrum of the last few seconds of live samples instead of the last residual window.
    pub rolling: bool,
    rolling_at: f64,
    pub map: Option<FrequencyMap>,
    pub map_cursor: Vec<usize>,
    pub map_mode: usize,
    pub survey: Option<(usize, usize)>,
    /// The map node being re-measured (row-major index), if that is what the survey is.
    pub remeasuring: Option<usize>,
    pub target_deg: Vec<f64>,
    pub jog_joint: usize,
    pub shaped: bool,
    pub kind: ShaperKind,
    pub last_move: Option<MoveOutcome>,
    /// Residuals per target, raw and shaped, for the reduction.
    pub results: HashMap<(i64, i64, bool), f64>,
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
    /// Each survey node's pose and residual window (IMU axes), by pose (see `pose_key`), so
    /// that any node's spectrum can be opened from the map pane and picked from.
    pub node_windows: HashMap<Vec<i64>, NodeWindow>,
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

fn key_of(deg: &[f64], shaped: bool) -> (i64, i64, bool) {
    let r = |v: f64| (v * 10.0).round() as i64;
    let at = |i: usize| deg.get(i).copied().unwrap_or(0.0);
    (r(at(0)), r(at(1)), shaped)
}

/// A jog target for `profile` from a pose given in degrees (the paper's have two joints): one
/// value per joint, home where the pose has none, inside the limits.
fn target_for(profile: &Profile, deg: &[f64]) -> Vec<f64> {
    profile
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| {
            deg.get(i)
                .copied()
                .unwrap_or(j.home_deg)
                .clamp(j.min_deg, j.max_deg)
        })
        .collect()
}

impl App {
    pub fn new(
        profile: Profile,
        theme: Theme,
        rig_name: String,
        map: Option<FrequencyMap>,
    ) -> Self {
        let rate = profile.imu.rate_hz;
        let capacity = (rate * 60.0) as usize;
        let n = profile.joints.len();
        let home = profile.home_deg();
        let axes = map
            .as_ref()
            .map_or(profile.survey.grid_deg.len(), |m| m.meta.axes_deg.len());
        Self {
            kind: profile.shaping.kind,
            theme,
            rig_name,
            focus: Pane::Jog,
            maximized: false,
            help: false,
            quit: false,
            suspend: false,
            fault: None,
            accel: [
                Trace::new(capacity),
                Trace::new(capacity),
                Trace::new(capacity),
            ],
            joints: (0..n).map(|_| Trace::new(capacity)).collect(),
            show_joints: false,
            window_s: 10.0,
            now: 0.0,
            pose_deg: home.clone(),
            spectrum: None,
            rolling: false,
            rolling_at: f64::NEG_INFINITY,
            map,
            map_cursor: vec![0; axes],
            map_mode: 0,
            survey: None,
            remeasuring: None,
            target_deg: target_for(&profile, &PAPER[0].to_deg),
            jog_joint: 0,
            shaped: true,
            last_move: None,
            results: HashMap::new(),
            busy: None,
            phase: None,
            message: "ready: a/b/c pick a target, Enter moves, S surveys, ? help".into(),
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
            node_windows: HashMap::new(),
            survey_found: Vec::new(),
            profile,
        }
    }

    /// Takes one sample into the traces (allocation-free).
    pub fn sample(&mut self, s: &Sample) {
        for (trace, v) in self.accel.iter_mut().zip(s.accel) {
            trace.push(s.t, v);
        }
        for (trace, v) in self.joints.iter_mut().zip(&s.joints) {
            trace.push(s.t, v.to_degrees());
        }
        for (p, v) in self.pose_deg.iter_mut().zip(&s.joints) {
            *p = v.to_degrees();
        }
        self.now = s.t;
        self.dirty = true;
    }

    pub fn policy(&self) -> Policy {
        let mut p = Policy::from_profile(&self.profile.shaping);
        p.kind = self.kind;
        p
    }

    /// The chain the map gives at the jog target, or why there is none.
    pub fn chain(&self) -> Result<Scheduled, String> {
        let map = self
            .map
            .as_ref()
            .ok_or("no map yet: survey (S) or start with --map")?;
        chain_at(map, &self.target_deg, &self.policy()).map_err(|e| e.to_string())
    }

    pub fn event(&mut self, event: Event) {
        self.dirty = true;
        match event {
            Event::Samples(samples) => {
                samples.iter().for_each(|s| self.sample(s));
                if self.rolling && self.now - self.rolling_at >= ROLLING_EVERY_S {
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
                        self.map_cursor = vec![0; new.meta.axes_deg.len()];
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
                self.message = format!("error: the rig failed: {e} (q quits)");
                self.fault.get_or_insert(e.to_string());
                self.keep_finished_nodes();
            }
        }
    }

    /// Plays a recording back: the status bar shows where, and the keys drive the playback.
    pub fn replaying(&mut self, status: crate::workbench::worker::ReplayStatus) {
        self.replay = Some(status);
        self.message =
            "replay: p pause, . next result, < > speed; moves are not sent anywhere".into();
    }

    /// The spectrum of the live samples of the last analysis window.
    fn rolling_spectrum(&mut self) {
        self.rolling_at = self.now;
        let since = self.now - self.profile.analysis.window_s;
        let window: [Vec<f64>; 3] =
            [0, 1, 2].map(|c| self.accel[c].since(since).iter().map(|p| p.1).collect());
        if let Err(e) = self.analyse_window(window, None) {
            self.message = format!("rolling spectrum: {e}");
        }
    }

    /// Analyses a window of IMU axes and shows its spectrum, as measured at `pose_deg`.
    fn analyse_window(
        &mut self,
        window: [Vec<f64>; 3],
        pose_deg: Option<Vec<f64>>,
    ) -> Result<(), String> {
        let fs = self.profile.imu.rate_hz;
        let analysis = Analyzer::new(self.profile.analysis_config()).and_then(|mut a| {
            a.analyze_axes(
                [&window[0], &window[1], &window[2]],
                fs,
                crate::analysis::AxisChoice::Auto,
            )
        });
        let a = analysis.map_err(|e| e.to_string())?;
        self.show_spectrum(&a, window, pose_deg);
        Ok(())
    }

    /// Keeps a survey node's residual window (from the live traces) so that its spectrum can
    /// be opened and picked from later, and shows it.
    fn keep_node_window(&mut self, n: &crate::method::survey::NodeDone) {
        let [t0, t1] = n.window_s;
        let window: [Vec<f64>; 3] = [0, 1, 2].map(|c| {
            self.accel[c]
                .since(t0)
                .iter()
                .take_while(|p| p.0 <= t1)
                .map(|p| p.1)
                .collect()
        });
        if window[0].is_empty() {
            return;
        }
        self.node_windows
            .insert(pose_key(&n.pose_deg), (n.pose_deg.clone(), window.clone()));
        if !self.rolling {
            let _ = self.analyse_window(window, Some(n.pose_deg.clone()));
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
                self.map_cursor = vec![0; grid.len()];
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
        self.map_cursor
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
        map.save(path)
            .map_err(|e| format!("cannot save the map to {shown}: {e} (Ctrl-S retries)"))?;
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
            self.map_cursor.resize(m.meta.axes_deg.len(), 0);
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

    fn show_spectrum(
        &mut self,
        a: &crate::analysis::WindowAnalysis,
        window: [Vec<f64>; 3],
        pose_deg: Option<Vec<f64>>,
    ) {
        let axis = a.axis.map_or(0, |x| x.index());
        let points = a
            .spectrum
            .amplitude
            .iter()
            .enumerate()
            .map(|(k, &v)| (a.spectrum.freq(k), v))
            .filter(|(f, _)| *f <= self.profile.analysis.band_hz[1])
            .collect::<Vec<_>>();
        let cursor = match &self.spectrum {
            Some(old) if self.rolling => old.cursor.min(points.len().saturating_sub(1)),
            _ => a
                .modes
                .first()
                .map_or(0, |m| points.partition_point(|p| p.0 < m.freq_hz)),
        };
        self.spectrum = Some(SpectrumView {
            points,
            modes: a.modes.clone(),
            cursor,
            sample_rate_hz: a.sample_rate_hz,
            window,
            axis,
            pose_deg,
        });
    }

    fn move_done(&mut self, outcome: MoveOutcome) {
        // The reduction comes from the IMU's estimate, on any rig (the truth is shown beside).
        if let Some(mm) = outcome.residual.imu_tip_p2p_mm {
            self.results
                .insert(key_of(&outcome.to_deg, outcome.shaped), mm);
        }
        if let (Some(a), false) = (&outcome.analysis, self.rolling) {
            self.show_spectrum(a, outcome.window.clone(), Some(outcome.to_deg.clone()));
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
        self.last_move = Some(outcome);
    }

    /// The reduction at the jog target, once a raw and a shaped move to it exist.
    pub fn reduction(&self) -> Option<(f64, f64, f64)> {
        let raw = self.results.get(&key_of(&self.target_deg, false))?;
        let shaped = self.results.get(&key_of(&self.target_deg, true))?;
        Some((*raw, *shaped, 100.0 * (1.0 - shaped / raw)))
    }

    fn send_move(&mut self) {
        let to: Vec<f64> = self.target_deg.iter().map(|d| d.to_radians()).collect();
        if !self.shaped {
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
        self.map_cursor
            .iter()
            .zip(&axes)
            .fold(0, |index, (&i, a)| index * a.len() + i)
    }

    /// The grid of the map shown (or of the profile's survey when there is no map yet).
    pub fn axes(&self) -> Vec<Vec<f64>> {
        self.map.as_ref().map_or_else(
            || self.profile.survey.grid_deg.clone(),
            |m| m.meta.axes_deg.clone(),
        )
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
                    self.map_cursor.resize(axes, 0);
                }
                if let Some(action) = action {
                    self.act(action, key);
                }
            }
            Route::TooSmall => {
                self.message = "the terminal is too small to draw: only q and space act".into();
            }
            Route::Nothing => {}
        }
    }

    /// Does what a binding says (see [`keys::TABLE`]); `key` is the key that matched it.
    fn act(&mut self, action: Action, key: KeyEvent) {
        let shift = key.modifiers.contains(KeyModifiers::SHIFT);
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
                self.target_deg = target_for(&self.profile, &pose.to_deg);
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
            Action::ToggleShaped => self.shaped = !self.shaped,
            Action::NextShaper => {
                let all = ShaperKind::ALL;
                let i = all.iter().position(|k| *k == self.kind).unwrap_or(0);
                self.kind = all[(i + 1) % all.len()];
            }
            Action::Measure => match self.chain() {
                Ok(c) => {
                    let command = Command::Measure {
                        to: self.target_deg.iter().map(|d| d.to_radians()).collect(),
                        shaper: c.shaper,
                    };
                    let question = format!(
                        "measure: the arm goes home, makes a raw move to ({}), home again, \
                         then a shaped move there",
                        degrees(&self.target_deg)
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
            Action::JogJoint => match key.code {
                KeyCode::Left => self.jog_joint = self.jog_joint.saturating_sub(1),
                KeyCode::Right => {
                    self.jog_joint =
                        (self.jog_joint + 1).min(self.target_deg.len().saturating_sub(1))
                }
                _ => {}
            },
            Action::JogTarget => {
                let step = if shift { 10.0 } else { 1.0 }
                    * if key.code == KeyCode::Up { 1.0 } else { -1.0 };
                if let (Some(j), Some(v)) = (
                    self.profile.joints.get(self.jog_joint),
                    self.target_deg.get_mut(self.jog_joint),
                ) {
                    *v = (*v + step).clamp(j.min_deg, j.max_deg);
                }
            }
            Action::SendMove => self.send_move(),
            Action::RollingWindow => {
                self.rolling = !self.rolling;
                self.rolling_at = f64::NEG_INFINITY;
                self.message = if self.rolling {
                    "spectrum: rolling window of the live samples".into()
                } else {
                    "spectrum: the last residual window (from the next move)".into()
                };
            }
            Action::SpectrumCursor => {
                if let Some(view) = &mut self.spectrum {
                    let step = if shift { 20 } else { 1 };
                    match key.code {
                        KeyCode::Left => view.cursor = view.cursor.saturating_sub(step),
                        KeyCode::Right => {
                            view.cursor =
                                (view.cursor + step).min(view.points.len().saturating_sub(1))
                        }
                        _ => {}
                    }
                }
            }
            Action::Pick(mode) => self.pick(mode),
            Action::PickShown => self.pick(self.map_mode),
            Action::MapSelect => {
                let axes = self.axes();
                let last = |a: usize| axes.get(a).map_or(0, |v| v.len().saturating_sub(1));
                match key.code {
                    KeyCode::Left if !axes.is_empty() => {
                        self.map_cursor[0] = self.map_cursor[0].saturating_sub(1)
                    }
                    KeyCode::Right if !axes.is_empty() => {
                        self.map_cursor[0] = (self.map_cursor[0] + 1).min(last(0))
                    }
                    KeyCode::Down if axes.len() > 1 => {
                        self.map_cursor[1] = self.map_cursor[1].saturating_sub(1)
                    }
                    KeyCode::Up if axes.len() > 1 => {
                        self.map_cursor[1] = (self.map_cursor[1] + 1).min(last(1))
                    }
                    _ => {}
                }
            }
            Action::MapMode => self.map_mode = (self.map_mode + 1) % self.profile.analysis.modes,
            Action::MapMeasure if self.busy.is_some() => {
                self.message = "busy: stop (space) first".into();
            }
            Action::MapMeasure if self.replay.is_some() => {
                self.message = "replay: moves are not sent anywhere".into();
            }
            Action::MapMeasure => {
                let axes = self.axes();
                let grid: Option<Vec<Vec<f64>>> = self
                    .map_cursor
                    .iter()
                    .zip(&axes)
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
            Action::OpenNodeWindow => self.open_node_window(),
            Action::ShowJoints => self.show_joints = !self.show_joints,
            Action::LongerWindow => self.window_s = (self.window_s * 2.0).min(60.0),
            Action::ShorterWindow => self.window_s = (self.window_s / 2.0).max(1.25),
        }
    }

    fn cycle(&mut self, step: isize) {
        let i = Pane::ALL.iter().position(|p| *p == self.focus).unwrap_or(0) as isize;
        let n = Pane::ALL.len() as isize;
        self.focus = Pane::ALL[((i + step).rem_euclid(n)) as usize];
    }

    /// The user's peak pick: the frequency under the cursor, refined by the analysis, stored as
    /// mode `mode` of the selected map node.
    fn pick(&mut self, mode: usize) {
        let Some(view) = &self.spectrum else { return };
        let Some(&(f, _)) = view.points.get(view.cursor) else {
            return;
        };
        let refined = Analyzer::new(self.profile.analysis_config())
            .and_then(|mut a| a.analyze_at(&view.window[view.axis], view.sample_rate_hz, &[f], 0.5))
            .ok()
            .and_then(|w| w.modes.first().copied());
        let Some(found) = refined else {
            self.message = format!("no peak near {f:.2} Hz");
            return;
        };
        let Some(pose) = view.pose_deg.clone() else {
            self.message = "the rolling window belongs to no map node: pick from a move's or a \
                 node's window (w, or Map: o)"
                .into();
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
        let Some((pose, window)) = self.node_windows.get(&pose_key(&pose)).cloned() else {
            self.message = format!(
                "no window of node ({}) in this session: measure it (Enter)",
                degrees(&pose)
            );
            return;
        };
        self.rolling = false;
        self.message = match self.analyse_window(window, Some(pose.clone())) {
            Ok(()) => format!("spectrum: the window of node ({})", degrees(&pose)),
            Err(e) => format!("node ({}): {e}", degrees(&pose)),
        };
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
