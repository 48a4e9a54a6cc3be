//! The workbench's session: what the panes share (the profile, the map, the running job, the
//! message line, the question asked, the commands for the worker), the panes themselves (each
//! owns its state, its keys and its drawing: see [`panes`]), and what keys and worker events do
//! to them. Rendering reads it and nothing else (see [`super::render`]).
//!
//! Here the state and the questions asked before arm motion; in `input` what keys do, in
//! `events` what the worker's events do, in `spectra` the spectra asked of the analysis and
//! what comes back, in `map_edits` the map's selection, edits, undo and saving. Each of those
//! `use super::*`: this module's types and imports. The panes are the session's parts: they
//! draw from it (the `App`), and it holds their state and calls on them.

mod actions;
mod events;
mod learning;
mod map_edits;
pub mod message;
mod mouse;
pub mod panes;
mod spectra;

use std::path::PathBuf;

use ratatui::crossterm::event::{KeyCode, KeyEvent};

/// The focus's type, beside the session that holds it.
pub use super::Pane;
use super::analysis::{Analysis, Analyst, Done, Purpose, SpectrumJob};
use super::keys::{self, Action, Scope};
use crate::analysis::Mode;
use crate::map::FrequencyMap;
use crate::method::experiment::PAPER;
use crate::method::survey::SurveyPlan;
use crate::profile::Profile;
use crate::rig::Sample;
use crate::schedule::{Policy, Scheduled};
use crate::workbench::theme::Theme;
use crate::workbench::worker::{Command, Event, MoveOutcome};
pub use message::{Message, Severity};
use panes::heatmap::MapPane;
pub use panes::heatmap::NodeWindow;
use panes::history::HistoryPane;
use panes::jog::{JogPane, target_for};
pub use panes::spectrum::{SpectrumPane, SpectrumView};
use panes::traces::ImuPane;
pub use panes::traces::Trace;

/// Where a key goes, as [`App::route`] finds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Route {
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
    /// An undo that would drop a survey's nodes (or the whole map): y undoes it.
    Undo,
    /// A pick below [`PICK_MIN_SNR_DB`]: y puts it into the map all the same.
    Pick {
        mode: usize,
        found: Mode,
        pose_deg: Vec<f64>,
    },
}

/// How many map edits `u` can undo (and `U` redo).
const UNDO_DEPTH: usize = 32;

/// A manual pick whose peak stands less than this above the window's noise floor (the median
/// amplitude over the analysis band, as the analysis measures SNR) is asked about first: a
/// pick on the noise would move the chain for nothing. The noise's own local maxima reach
/// 6–7 dB in a simulated residual window (the highest within the pick's ±0.5 Hz reach); the
/// analysis finds modes from 15 dB up.
pub(crate) const PICK_MIN_SNR_DB: f64 = 10.0;

/// What a map edit was, for the undo's question and messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Edit {
    /// A survey's nodes (`nodes` of them), whole or cut short.
    Survey { nodes: usize },
    /// One node re-measured.
    Remeasure,
    /// A peak picked in the spectrum pane.
    Pick,
}

impl Edit {
    fn what(self) -> String {
        match self {
            Edit::Survey { nodes } => format!(
                "the survey ({})",
                crate::input::counted(nodes, "measured node")
            ),
            Edit::Remeasure => "the node re-measure".into(),
            Edit::Pick => "the pick".into(),
        }
    }
}

/// One step of the undo (or redo) stack: the map to go back (or forward) to, and the edit
/// between it and the map it replaces.
#[derive(Debug, Clone)]
struct Step {
    map: Option<FrequencyMap>,
    edit: Edit,
}

/// A learning move sent: from, to (degrees), and the chain it was shaped by with its policy.
type LearningMove = (Vec<f64>, Vec<f64>, (Scheduled, crate::schedule::Policy));

/// The survey running or last run, as the workbench follows it.
#[derive(Debug, Default)]
pub struct SurveyState {
    /// Nodes done of the survey running (done, total).
    pub progress: Option<(usize, usize)>,
    /// The map node being re-measured (row-major index), if that is what the survey is.
    pub remeasuring: Option<usize>,
    /// What the running survey's node is doing (a survey's own moves tell no move phase).
    pub phase: Option<crate::method::survey::NodePhase>,
    /// The nodes the whole-grid survey running has finished, and its grid, so that a survey
    /// cut short keeps what it finished.
    pub(super) nodes: crate::method::survey::FinishedNodes,
}

/// The map as a document: the map itself, where it is kept, whether it is saved, its edits.
#[derive(Debug, Default)]
pub struct MapDoc {
    /// The session's map, not the map pane's: surveys, picks in the spectrum pane, the jog
    /// pane's chain and undo all use it.
    pub map: Option<FrequencyMap>,
    /// Where the map is kept (Ctrl-S, and after every survey and edit); `None`: nowhere.
    pub path: Option<PathBuf>,
    /// The map has changes not written to `path`.
    pub unsaved: bool,
    /// The maps before each edit, newest last, for `u`.
    undo: Vec<Step>,
    /// The maps each undo went back from, newest last, for `U` (emptied by a new edit).
    redo: Vec<Step>,
    /// The map the replay began with, for a replay that goes back to its start.
    pub replay_start: Option<FrequencyMap>,
}

/// Where the session's samples go and come from: a recording running, a replay playing.
#[derive(Debug)]
pub struct RecordingState {
    /// A recording runs.
    pub active: bool,
    /// The file being recorded to, while a recording runs.
    pub to: Option<String>,
    /// Where the replay is, when the workbench plays a recording back (`quell --replay`).
    pub replay: Option<crate::workbench::worker::ReplayStatus>,
    /// Where `R` writes a report when no recording runs (`recordings/`, beside recordings).
    pub reports_dir: PathBuf,
}

/// How the screen is laid out and what it shows on top.
#[derive(Debug)]
pub struct View {
    pub focus: Pane,
    pub maximized: bool,
    pub help: bool,
    /// The help overlay's first line shown (clamped when drawn).
    pub help_scroll: usize,
    /// The terminal's size (columns, rows), as the event loop last saw it.
    pub screen: (u16, u16),
    /// Set when something visible changed.
    pub dirty: bool,
}

#[derive(Debug)]
pub struct App {
    pub profile: Profile,
    pub theme: Theme,
    pub rig_name: String,
    pub view: View,
    pub quit: bool,
    /// Ctrl-Z: the event loop gives the terminal back and suspends.
    pub suspend: bool,
    /// The first rig failure of the session: shown, and the session ends in error.
    pub fault: Option<String>,
    pub now: f64,
    pub pose_deg: Vec<f64>,
    /// The panes, each with its own state, keys and drawing.
    pub traces: ImuPane,
    pub spectrum: SpectrumPane,
    pub heatmap: MapPane,
    pub jog: JogPane,
    /// Every move and node of the session, and every message shown.
    pub history: HistoryPane,
    pub doc: MapDoc,
    pub survey: SurveyState,
    pub rec: RecordingState,
    pub busy: Option<String>,
    /// The running move's phase (raw or shaped), and the rig time it began at.
    pub phase: Option<(bool, crate::method::moves::Phase, f64)>,
    /// The status line's message, with its severity.
    pub message: Message,
    pub stopped: bool,
    /// The live IMU stream's counts, on rigs whose IMU can lose samples.
    pub imu: Option<crate::rig::imu::ImuHealth>,
    /// Commands for the worker, taken by the event loop.
    pub outbox: Vec<Command>,
    /// The question shown, waiting for y / n.
    pub ask: Option<Ask>,
    /// Arm motion asks first (a hardware rig).
    pub confirm_motion: bool,
    /// `l` / `--learn`: each shaped jog move is a learning move ([`crate::map::learned`]).
    pub learning: bool,
    /// The learning move under way: its start, target and chain as scheduled.
    learning_move: Option<LearningMove>,
    /// Where spectra are worked out (see [`super::analysis`]).
    analysis: Analysis,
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
            view: View {
                focus: Pane::Jog,
                maximized: false,
                help: false,
                help_scroll: 0,
                screen: (u16::MAX, u16::MAX),
                dirty: true,
            },
            quit: false,
            suspend: false,
            fault: None,
            now: 0.0,
            pose_deg: home.clone(),
            traces: ImuPane::new(profile.imu.rate_hz, profile.joints.len()),
            spectrum: SpectrumPane::default(),
            heatmap: MapPane::new(axes),
            jog: JogPane::new(&profile),
            history: HistoryPane::default(),
            doc: MapDoc {
                map,
                ..MapDoc::default()
            },
            survey: SurveyState::default(),
            rec: RecordingState {
                active: false,
                to: None,
                replay: None,
                // Unit tests press every key: theirs go to the temporary directory, not the
                // repo.
                reports_dir: if cfg!(test) {
                    std::env::temp_dir()
                } else {
                    PathBuf::from("recordings")
                },
            },
            busy: None,
            phase: None,
            message: Message::info(format!(
                "ready: {} pick a target, {} moves, {} surveys, {} help",
                keys::hints(&[Action::Pose(0), Action::Pose(1), Action::Pose(2)], "/"),
                keys::hint(Action::SendMove),
                keys::hint(Action::Survey),
                keys::hint(Action::Help),
            )),
            stopped: false,
            imu: None,
            outbox: Vec::new(),
            ask: None,
            confirm_motion: profile.rig.kind != crate::profile::RigKind::Sim,
            learning: false,
            learning_move: None,
            analysis: Analysis::Inline(Analyst::of(&profile)),
            profile,
        }
    }

    /// The modes found at each node of the whole-grid survey running (row-major; `None`: not
    /// reached yet; empty when none runs).
    pub fn survey_found(&self) -> &[Option<Vec<Mode>>] {
        &self.survey.nodes.found
    }

    /// The grid of the survey running or last run, else the profile's.
    pub fn survey_grid(&self) -> &[Vec<f64>] {
        self.survey.nodes.grid_or(&self.profile.survey.grid_deg)
    }

    /// Takes one sample into the traces (allocation-free).
    pub fn sample(&mut self, s: &Sample) {
        self.traces.sample(s);
        for (p, v) in self.pose_deg.iter_mut().zip(&s.joints) {
            *p = v.to_degrees();
        }
        self.now = s.t;
        self.view.dirty = true;
    }

    pub fn policy(&self) -> Policy {
        self.jog.policy(&self.profile)
    }

    /// The chain the map gives for the move from where the arm stands to the jog target (what
    /// Enter sends), or why there is none (cached: see [`JogPane::chain`]).
    pub fn chain(&self) -> Result<Scheduled, String> {
        self.chain_from(&self.pose_deg)
    }

    /// [`App::chain`] for a move that starts at `from_deg`.
    pub(crate) fn chain_from(&self, from_deg: &[f64]) -> Result<Scheduled, String> {
        self.jog
            .chain(self.doc.map.as_ref(), &self.profile, from_deg)
    }

    /// Arm motion: sent at once on the simulator; on hardware asked first (y / n).
    fn motion(&mut self, question: String, commands: Vec<Command>, remeasuring: Option<usize>) {
        if self.confirm_motion && self.rec.replay.is_none() {
            // y and n are what `answer` reads; the table's `Answer` binding routes them.
            self.message = Message::info(format!("{question}? y: go, any other key: cancel"));
            self.ask = Some(Ask {
                question: self.message.to_string(),
                then: Then::Motion {
                    commands,
                    remeasuring,
                },
            });
        } else {
            if remeasuring.is_some() {
                self.survey.remeasuring = remeasuring;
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
                        self.survey.remeasuring = remeasuring;
                    }
                    self.outbox.extend(commands);
                    self.message = Message::info("going");
                } else {
                    self.message = Message::info("cancelled: nothing moved");
                }
            }
            Then::Quit => match code {
                KeyCode::Char('y') => match self.save() {
                    Ok(path) => {
                        self.message = Message::info(format!("map saved to {path}; quitting"));
                        self.outbox.push(Command::Stop);
                        self.quit = true;
                    }
                    Err(e) => self.message = Message::error(format!("error: {e}; not quitting")),
                },
                KeyCode::Char('n') => {
                    self.outbox.push(Command::Stop);
                    self.quit = true;
                }
                _ => self.message = Message::info("quit cancelled"),
            },
            Then::Undo => {
                if code == KeyCode::Char('y') {
                    self.undo_now();
                } else {
                    self.message = Message::info("kept: nothing undone");
                }
            }
            Then::Pick {
                mode,
                found,
                pose_deg,
            } => {
                if code == KeyCode::Char('y') {
                    self.set_pick(mode, found, &pose_deg);
                } else {
                    self.message = Message::info("pick cancelled: the map is unchanged");
                }
            }
        }
    }

    /// Below the size the panes need nothing is drawn, so no key may start anything unseen.
    pub(crate) fn too_small(&self) -> bool {
        self.view.screen.0 < super::MIN_SIZE.0 || self.view.screen.1 < super::MIN_SIZE.1
    }

    /// `q`: quits, asking first when the map has unsaved changes.
    fn ask_quit(&mut self) {
        if !(self.doc.unsaved && self.doc.map.is_some()) {
            self.outbox.push(Command::Stop);
            self.quit = true;
            return;
        }
        let save = match &self.doc.path {
            Some(p) => format!("y: save to {} and quit", p.display()),
            None => "(nowhere to save it)".into(),
        };
        self.message = Message::info(format!(
            "the map has unsaved changes: {save}, n: quit without saving, Esc: stay"
        ));
        self.ask = Some(Ask {
            question: self.message.to_string(),
            then: Then::Quit,
        });
    }
}
