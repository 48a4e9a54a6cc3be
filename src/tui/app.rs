//! The workbench's state and what keys and worker events do to it. Rendering reads it and
//! nothing else (see [`super::render`]).

use std::collections::HashMap;

use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use crate::analysis::{Analyzer, Mode};
use crate::experiment::PAPER;
use crate::map::FrequencyMap;
use crate::profile::Profile;
use crate::rig::Sample;
use crate::schedule::{Policy, Scheduled, chain_at};
use crate::shaping::ShaperKind;
use crate::survey::SurveyPlan;
use crate::theme::Theme;
use crate::worker::{Command, Event, MoveOutcome};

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

/// The keys, with what they do: the help overlay is made from this list.
pub const KEYS: &[(&str, &str)] = &[
    ("q", "quit (stops the arm first)"),
    ("?  Esc", "this help / close it"),
    ("Tab  Shift-Tab", "next / previous pane"),
    ("z", "maximise the focused pane (or back)"),
    ("Ctrl-Z", "stop the arm and suspend (fg resumes)"),
    ("space", "stop: halt the move or survey, hold the arm"),
    (
        "a  b  c",
        "jog target to pose A, B, C (and focus the jog pane)",
    ),
    ("h", "move home (raw)"),
    ("s", "shaped / raw moves"),
    ("t", "shaper type: zv, zvd, ei, mzv"),
    (
        "m",
        "measure at the jog target: raw, then shaped, and the reduction",
    ),
    ("S", "survey the whole grid (builds the map)"),
    ("r", "record on / off"),
    (
        "Jog: ←/→ ↑/↓",
        "choose a joint / change its target (Shift: ×10)",
    ),
    ("Jog: Enter", "send the move"),
    ("Spectrum: ←/→", "move the cursor (Shift: faster)"),
    (
        "Spectrum: Enter",
        "pick the peak under the cursor as the map's shown mode",
    ),
    (
        "Spectrum: 1  2",
        "pick it as mode 1 / mode 2 of the selected map node",
    ),
    (
        "Spectrum: w",
        "last residual window / rolling window of live samples",
    ),
    ("Map: arrows", "select a node"),
    ("Map: Enter  n", "(re)measure the selected node"),
    ("Map: f", "show mode 1 / mode 2"),
    ("IMU: j", "accelerations / joint angles"),
    ("IMU: + -", "longer / shorter time window"),
    ("Replay: p", "pause / play (space too)"),
    ("Replay: .", "to the next move result or survey node"),
    ("Replay: <  >", "slower / faster (1× … 16×, max)"),
];

/// The last spectrum shown, with its cursor.
#[derive(Debug, Clone)]
pub struct SpectrumView {
    pub points: Vec<(f64, f64)>,
    pub modes: Vec<Mode>,
    pub cursor: usize,
    pub sample_rate_hz: f64,
    pub window: [Vec<f64>; 3],
    pub axis: usize,
}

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
    pub message: String,
    pub stopped: bool,
    pub recording: bool,
    /// The file being recorded to, while a recording runs.
    pub recording_to: Option<String>,
    /// Where the replay is, when the workbench plays a recording back (`quell --replay`).
    pub replay: Option<crate::replay::ReplayStatus>,
    /// Commands for the worker, taken by the event loop.
    pub outbox: Vec<Command>,
    /// Set when something visible changed.
    pub dirty: bool,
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
        let home: Vec<f64> = profile.joints.iter().map(|j| j.home_deg).collect();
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
            message: "ready: a/b/c pick a target, Enter moves, S surveys, ? help".into(),
            stopped: false,
            recording: false,
            recording_to: None,
            replay: None,
            outbox: Vec::new(),
            dirty: true,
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
            Event::MoveDone(outcome) => self.move_done(*outcome),
            Event::MeasureDone { raw, shaped } => {
                self.move_done(*raw);
                self.move_done(*shaped);
            }
            Event::SurveyNode(n) => {
                self.survey = Some((n.done + 1, n.total));
                self.message = format!("survey {}", n.summary());
            }
            Event::SurveyDone(new) => {
                self.survey = None;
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
                        self.message = match updated {
                            Some(mut updated) => {
                                updated.corrections = map.corrections.clone();
                                *map = updated;
                                "node re-measured".into()
                            }
                            None => "the re-measured node does not fit the map; kept it".into(),
                        };
                    }
                    _ => {
                        self.map_cursor = vec![0; new.meta.axes_deg.len()];
                        self.map = Some(*new);
                        self.message = "survey done: the map is ready".into();
                    }
                }
            }
            Event::Idle => self.busy = None,
            Event::Stopped => {
                self.busy = None;
                self.survey = None;
                self.remeasuring = None;
                self.stopped = true;
                self.message = "stopped: the arm holds where it is".into();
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
                self.fault.get_or_insert(e);
            }
        }
    }

    /// Plays a recording back: the status bar shows where, and the keys drive the playback.
    pub fn replaying(&mut self, status: crate::replay::ReplayStatus) {
        self.replay = Some(status);
        self.message =
            "replay: p pause, . next result, < > speed; moves are not sent anywhere".into();
    }

    /// The playback keys, in a replay.
    fn playback_key(&mut self, code: KeyCode) -> bool {
        use crate::replay::Playback;
        let playback = match code {
            KeyCode::Char('p' | ' ') => Playback::TogglePause,
            KeyCode::Char('.') => Playback::Step,
            KeyCode::Char('>') => Playback::Faster,
            KeyCode::Char('<') => Playback::Slower,
            _ => return false,
        };
        self.outbox.push(Command::Playback(playback));
        true
    }

    /// The spectrum of the live samples of the last analysis window.
    fn rolling_spectrum(&mut self) {
        self.rolling_at = self.now;
        let since = self.now - self.profile.analysis.window_s;
        let window: [Vec<f64>; 3] =
            [0, 1, 2].map(|c| self.accel[c].since(since).iter().map(|p| p.1).collect());
        let fs = self.profile.imu.rate_hz;
        let analysis = Analyzer::new(self.profile.analysis_config()).and_then(|mut a| {
            a.analyze_axes(
                [&window[0], &window[1], &window[2]],
                fs,
                crate::analysis::AxisChoice::Auto,
            )
        });
        if let Ok(a) = analysis {
            self.show_spectrum(&a, window);
        }
    }

    fn show_spectrum(&mut self, a: &crate::analysis::WindowAnalysis, window: [Vec<f64>; 3]) {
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
        });
    }

    fn move_done(&mut self, outcome: MoveOutcome) {
        // The reduction comes from the IMU's estimate, on any rig (the truth is shown beside).
        if let Some(mm) = outcome.residual.imu_tip_p2p_mm {
            self.results
                .insert(key_of(&outcome.to_deg, outcome.shaped), mm);
        }
        if let (Some(a), false) = (&outcome.analysis, self.rolling) {
            self.show_spectrum(a, outcome.window.clone());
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

    pub fn key(&mut self, key: KeyEvent) {
        self.dirty = true;
        let shift = key.modifiers.contains(KeyModifiers::SHIFT);
        let ctrl = key.modifiers.contains(KeyModifiers::CONTROL);
        // Raw mode turns the terminal's Ctrl-C and Ctrl-Z into keys: they act everywhere.
        match key.code {
            KeyCode::Char('z') if ctrl => {
                self.suspend = true;
                return;
            }
            KeyCode::Char('c') if ctrl => {
                self.outbox.push(Command::Stop);
                self.quit = true;
                return;
            }
            _ => {}
        }
        if self.help {
            if matches!(
                key.code,
                KeyCode::Esc | KeyCode::Char('?') | KeyCode::Char('q')
            ) {
                self.help = false;
            }
            return;
        }
        if self.replay.is_some() && self.playback_key(key.code) {
            return;
        }
        match key.code {
            KeyCode::Char('q') => {
                self.outbox.push(Command::Stop);
                self.quit = true;
            }
            KeyCode::Char('?') => self.help = true,
            KeyCode::Tab => self.cycle(1),
            KeyCode::BackTab => self.cycle(-1),
            KeyCode::Char('z') => self.maximized = !self.maximized,
            KeyCode::Char(' ') => self.outbox.push(Command::Stop),
            KeyCode::Char(c @ ('a' | 'b' | 'c')) => {
                let pose = PAPER[(c as u8 - b'a') as usize];
                self.target_deg = target_for(&self.profile, &pose.to_deg);
                self.focus = Pane::Jog;
                self.message = format!(
                    "jog target: pose {} ({:.0}°, {:.0}°)",
                    pose.name, pose.to_deg[0], pose.to_deg[1]
                );
            }
            KeyCode::Char('h') => {
                let home = self
                    .profile
                    .joints
                    .iter()
                    .map(|j| j.home_deg.to_radians())
                    .collect();
                self.outbox.push(Command::Move {
                    to: home,
                    shaper: None,
                });
            }
            KeyCode::Char('s') => self.shaped = !self.shaped,
            KeyCode::Char('t') => {
                let all = ShaperKind::ALL;
                let i = all.iter().position(|k| *k == self.kind).unwrap_or(0);
                self.kind = all[(i + 1) % all.len()];
            }
            KeyCode::Char('m') => match self.chain() {
                Ok(c) => self.outbox.push(Command::Measure {
                    to: self.target_deg.iter().map(|d| d.to_radians()).collect(),
                    shaper: c.shaper,
                }),
                Err(e) => self.message = format!("cannot measure: {e}"),
            },
            KeyCode::Char('S') => {
                self.remeasuring = None;
                let plan = self.survey_plan(None);
                self.outbox.push(Command::Survey(plan));
            }
            KeyCode::Char('r') => {
                let to = (!self.recording).then(crate::recording::default_path);
                self.outbox.push(Command::Record(to));
            }
            _ => self.pane_key(key, shift),
        }
    }

    fn cycle(&mut self, step: isize) {
        let i = Pane::ALL.iter().position(|p| *p == self.focus).unwrap_or(0) as isize;
        let n = Pane::ALL.len() as isize;
        self.focus = Pane::ALL[((i + step).rem_euclid(n)) as usize];
    }

    fn pane_key(&mut self, key: KeyEvent, shift: bool) {
        match self.focus {
            Pane::Jog => match key.code {
                KeyCode::Left => self.jog_joint = self.jog_joint.saturating_sub(1),
                KeyCode::Right => {
                    self.jog_joint =
                        (self.jog_joint + 1).min(self.target_deg.len().saturating_sub(1))
                }
                KeyCode::Up | KeyCode::Down => {
                    let step = if shift { 10.0 } else { 1.0 }
                        * if key.code == KeyCode::Up { 1.0 } else { -1.0 };
                    if let (Some(j), Some(v)) = (
                        self.profile.joints.get(self.jog_joint),
                        self.target_deg.get_mut(self.jog_joint),
                    ) {
                        *v = (*v + step).clamp(j.min_deg, j.max_deg);
                    }
                }
                KeyCode::Enter => self.send_move(),
                _ => {}
            },
            Pane::Spectrum if key.code == KeyCode::Char('w') => {
                self.rolling = !self.rolling;
                self.rolling_at = f64::NEG_INFINITY;
                self.message = if self.rolling {
                    "spectrum: rolling window of the live samples".into()
                } else {
                    "spectrum: the last residual window (from the next move)".into()
                };
            }
            Pane::Spectrum => {
                if let Some(view) = &mut self.spectrum {
                    let step = if shift { 20 } else { 1 };
                    match key.code {
                        KeyCode::Left => view.cursor = view.cursor.saturating_sub(step),
                        KeyCode::Right => {
                            view.cursor =
                                (view.cursor + step).min(view.points.len().saturating_sub(1))
                        }
                        KeyCode::Char(c @ ('1' | '2')) => self.pick((c as u8 - b'1') as usize),
                        KeyCode::Enter => self.pick(self.map_mode),
                        _ => {}
                    }
                }
            }
            Pane::Map => {
                let axes = self.axes();
                // The cursor has one index per axis of the grid shown (a map read from a file
                // or replayed may have another number than the profile's survey).
                self.map_cursor.resize(axes.len(), 0);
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
                    KeyCode::Char('f') => {
                        self.map_mode = (self.map_mode + 1) % self.profile.analysis.modes
                    }
                    KeyCode::Enter | KeyCode::Char('n') if self.busy.is_some() => {
                        self.message = "busy: stop (space) first".into();
                    }
                    KeyCode::Enter | KeyCode::Char('n') if self.replay.is_some() => {
                        self.message = "replay: moves are not sent anywhere".into();
                    }
                    KeyCode::Enter | KeyCode::Char('n') => {
                        let grid: Option<Vec<Vec<f64>>> = self
                            .map_cursor
                            .iter()
                            .zip(&axes)
                            .map(|(&i, a)| a.get(i).map(|v| vec![*v]))
                            .collect();
                        let Some(grid) = grid.filter(|g| g.len() == self.profile.joints.len())
                        else {
                            self.message =
                                "this map's grid does not fit the profile's joints".into();
                            return;
                        };
                        let plan = self.survey_plan(Some(grid));
                        // With a map, the node's new modes replace its old ones; without one,
                        // the one-node survey becomes the map.
                        self.remeasuring = self.map.as_ref().map(|_| self.selected_node());
                        self.outbox.push(Command::Survey(plan));
                        self.message = "measuring the selected node".into();
                    }
                    _ => {}
                }
            }
            Pane::Imu => match key.code {
                KeyCode::Char('j') => self.show_joints = !self.show_joints,
                KeyCode::Char('+') | KeyCode::Char('=') => {
                    self.window_s = (self.window_s * 2.0).min(60.0)
                }
                KeyCode::Char('-') => self.window_s = (self.window_s / 2.0).max(1.25),
                _ => {}
            },
        }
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
        let index = self.selected_node();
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
                "mode {} of the selected node set to {:.3} Hz (picked)",
                mode + 1,
                found.freq_hz
            );
        }
    }
}
