//! A headless command's rig session: the rig, its recording, and the two reasons to stop early
//! without losing what is finished.
//!
//! - SIGINT, SIGTERM or SIGHUP (the user asked): the arm holds where it is at once and no
//!   further goal or move is accepted. More signals within a second of the first do not cut
//!   that short (`timeout` signals the child and then its group: two at once); a third that
//!   comes later ends the process at once (exit 1), saying so.
//! - The recording fails (a full disk): the move in progress runs to its end (stopping a shaped
//!   move half way would make the very vibration it avoids), then no new move starts: the
//!   results would have no recording, and the user asked for one.
//!
//! Either way the command then writes what it finished (the map of the nodes surveyed, the
//! rows measured, the report) and exits 1 saying why it stopped.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::anyhow;

use super::terminal::shown;
use super::{Failure, RigFlags, finish_recording, open_recorded_rig};
use quell::recording::RecordEvent;
use quell::rig::recorded::Recorded;
use quell::rig::{ControlStats, JointInfo, Rig, RigError, Sample};

/// The signals a headless command stops on.
const SIGNALS: [i32; 3] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
];

/// The signals, caught while a session lives (the default action comes back after).
struct Signals {
    counted: Arc<quell::sys::SignalCount>,
    ids: Vec<signal_hook::SigId>,
}

impl Signals {
    fn catch() -> Self {
        let counted = Arc::new(quell::sys::SignalCount::default());
        let ids = SIGNALS
            .into_iter()
            .filter_map(|sig| quell::sys::count_signal(sig, counted.clone()).ok())
            .collect();
        Self { counted, ids }
    }

    fn received(&self) -> Option<&'static str> {
        match self.counted.last.load(Ordering::Relaxed) {
            0 => None,
            sig => Some(signal_hook::low_level::signal_name(sig as i32).unwrap_or("a signal")),
        }
    }
}

impl Drop for Signals {
    fn drop(&mut self) {
        for id in self.ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}

/// Why a session stopped early.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Stop {
    /// By this signal (its name), with what the rig said if it stopped itself (the hardware
    /// rig catches the same signals and holds the arm).
    Signal(&'static str, Option<String>),
    /// Its recording failed.
    Recording,
}

/// The rig of a headless command, recorded where asked, stopping as the module says.
pub(crate) struct HeadlessRig {
    rig: Recorded<Box<dyn Rig + Send>>,
    recording: Option<PathBuf>,
    signals: Signals,
    stop: Option<Stop>,
    /// The joints last measured: where the arm holds on a signal.
    last_joints: Option<Vec<f64>>,
    /// When the first goal after a mark was sent (`Some(None)`: marked, none sent yet).
    first_goal: Option<Option<std::time::Instant>>,
}

/// How a session ended: why it stopped early, and its recording's failure.
pub(crate) struct Ending {
    stop: Option<Stop>,
    recording: Option<(PathBuf, Failure)>,
    /// Still caught while the command writes what it finished: a signal then must not kill
    /// it half way (the second one still does).
    _signals: Signals,
}

impl HeadlessRig {
    /// Tells the recording (if any) the map the run was given, so that its report and replay
    /// know what the shaped moves were designed from.
    pub fn note_map(&mut self, map: Option<&quell::map::FrequencyMap>) {
        if let Some(map) = map {
            let t = self.now();
            self.note(&RecordEvent::Map {
                t,
                toml: map.to_toml(),
            });
        }
    }

    /// Opens the profile's rig with the global `flags`, recording to `record` (a path already
    /// resolved by [`super::recording_path`] and checked).
    pub fn open(
        profile: &quell::profile::Profile,
        record: Option<&Path>,
        flags: &RigFlags,
    ) -> Result<Self, Failure> {
        Self::open_paced(profile, record, flags, quell::rig::Pace::AsFastAsPossible)
    }

    /// [`HeadlessRig::open`] at `pace` (the simulator's; hardware runs in real time).
    pub fn open_paced(
        profile: &quell::profile::Profile,
        record: Option<&Path>,
        flags: &RigFlags,
        pace: quell::rig::Pace,
    ) -> Result<Self, Failure> {
        let signals = Signals::catch();
        let rig = open_recorded_rig(profile, record, flags, pace)?;
        Ok(Self {
            rig,
            recording: record.map(Path::to_owned),
            signals,
            stop: None,
            last_joints: None,
            first_goal: None,
        })
    }

    /// The signal that stopped the session, if one came (the arm then holds).
    pub fn interrupted(&mut self) -> Option<&'static str> {
        match self.stopped() {
            Some(Stop::Signal(name, _)) => Some(name),
            _ => None,
        }
    }

    /// Whether the recording asked for has failed (a full disk).
    pub fn recording_failed(&mut self) -> bool {
        matches!(self.stopped(), Some(Stop::Recording))
    }

    /// Starts timing the next goal sent: [`HeadlessRig::first_goal`] then says when it left.
    pub fn time_next_goal(&mut self) {
        self.first_goal = Some(None);
    }

    /// When the first goal after [`HeadlessRig::time_next_goal`] was sent.
    pub fn first_goal(&self) -> Option<std::time::Instant> {
        self.first_goal.flatten()
    }

    /// Why the session stopped early, as soon as it knows.
    fn stopped(&mut self) -> Option<&Stop> {
        if self.stop.is_none() {
            if let Some(name) = self.signals.received() {
                self.stop = Some(Stop::Signal(name, None));
                self.hold();
            } else if self.recording.is_some() && !self.rig.is_recording() {
                self.stop = Some(Stop::Recording);
            }
        }
        self.stop.as_ref()
    }

    /// Holds the arm where it was last measured.
    fn hold(&mut self) {
        if let Some(q) = self.last_joints.clone() {
            let _ = self.rig.command(&q);
        }
    }

    fn refused(stop: &Stop) -> RigError {
        match stop {
            Stop::Signal(name, _) => RigError::Interrupted {
                name: name.to_string(),
            },
            Stop::Recording => RigError::RecordingFailed,
        }
    }

    /// Closes the recording and the rig (on hardware its exit policy applies) and says how
    /// the session ended.
    pub fn end(mut self) -> Ending {
        self.stopped();
        let path = self.recording.clone().unwrap_or_default();
        let failed = finish_recording(&mut self.rig).err().map(|e| (path, e));
        let HeadlessRig {
            rig, stop, signals, ..
        } = self;
        drop(rig);
        Ending {
            stop,
            recording: failed,
            _signals: signals,
        }
    }
}

impl Ending {
    /// The command's outcome, once it has written what it finished: `work` is how its own
    /// part went; a stop explains a failed `work` better than the refusal it caused.
    pub fn conclude(self, work: Result<(), Failure>, kept: &str) -> Result<(), Failure> {
        match (work, &self.stop) {
            (Err(e), None) => {
                if let Some(f) = self.failure(kept) {
                    let text = super::chained(f.error());
                    eprintln!("warning: {}", super::terminal::message(&text));
                }
                // A rig that failed mid-run (a servo lost): say what was kept all the same.
                Err(match e {
                    Failure::Runtime(e) => {
                        Failure::Runtime(anyhow!("{}; {kept}", super::chained(&e)))
                    }
                    input => input,
                })
            }
            (_, _) => self.failure(kept).map_or(Ok(()), Err),
        }
    }

    /// A service's outcome: a signal is how a service is told to end, not a failure; only
    /// the recording's failure is one. `kept` says where its events went.
    pub fn conclude_service(self, work: Result<(), Failure>, kept: &str) -> Result<(), Failure> {
        let Ending {
            recording,
            _signals,
            ..
        } = self;
        let recorded = Ending {
            stop: None,
            recording,
            _signals,
        };
        recorded.conclude(work, kept)
    }

    /// The failure to exit with, if any: the signal, else the recording's failure; `kept` says
    /// what was kept of the results ("the report above").
    pub fn failure(self, kept: &str) -> Option<Failure> {
        // "recording FILE: … No space left on device (os error 28)", the file named once.
        let recording = self.recording.map(|(path, e)| {
            let name = shown(&path.display().to_string());
            let text = super::chained(&e.into_error());
            if text.contains(&name) {
                text
            } else {
                format!("recording {name}: {text}")
            }
        });
        match (self.stop, recording) {
            (Some(Stop::Signal(name, detail)), recording) => {
                if let Some(r) = recording {
                    eprintln!("warning: {}", super::terminal::message(&r));
                }
                let detail = detail.unwrap_or_else(|| "the arm was stopped".into());
                Some(Failure::Runtime(anyhow!(
                    "interrupted by {name} ({detail}); {kept}"
                )))
            }
            (Some(Stop::Recording), Some(r)) => Some(Failure::Runtime(anyhow!(
                "{r}; the arm stopped after the move in progress; {kept}"
            ))),
            (_, Some(r)) => Some(Failure::Runtime(anyhow!("{r}; {kept}"))),
            (Some(Stop::Recording), None) => Some(Failure::Runtime(anyhow!(
                "the recording stopped; the arm stopped after the move in progress; {kept}"
            ))),
            (None, None) => None,
        }
    }
}

impl Rig for HeadlessRig {
    fn describe(&self) -> String {
        self.rig.describe()
    }
    fn joints(&self) -> &[JointInfo] {
        self.rig.joints()
    }
    fn sample_rate_hz(&self) -> f64 {
        self.rig.sample_rate_hz()
    }
    fn now(&self) -> f64 {
        self.rig.now()
    }
    fn has_truth(&self) -> bool {
        self.rig.has_truth()
    }
    fn command(&mut self, goal: &[f64]) -> Result<(), RigError> {
        match self.stopped() {
            Some(s @ Stop::Signal(..)) => Err(Self::refused(s)),
            _ => {
                let sent = self.rig.command(goal);
                if sent.is_ok() && self.first_goal == Some(None) {
                    self.first_goal = Some(Some(std::time::Instant::now()));
                }
                sent
            }
        }
    }
    fn advance(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
        if let Some(s @ Stop::Signal(..)) = &self.stop {
            return Err(Self::refused(s));
        }
        // A signal is noticed after the rig's step: the hardware rig stops streaming on it
        // itself (sending the hold goal), and says so.
        let result = self.rig.advance(until_s, out);
        if let Some(s) = out.last() {
            self.last_joints = Some(s.joints.clone());
        }
        if self.stop.is_none()
            && let Some(name) = self.signals.received()
        {
            let detail = match &result {
                // What the rig itself said of the stop (the hardware names the signal).
                Err(e) if e.is_fault() => Some(e.to_string()),
                _ => None,
            };
            self.stop = Some(Stop::Signal(name, detail));
            self.hold();
        }
        match &self.stop {
            Some(s @ Stop::Signal(..)) => Err(Self::refused(s)),
            _ => result,
        }
    }
    fn settle_at(
        &mut self,
        pose: &[f64],
        observer: &mut dyn FnMut(&[Sample]) -> bool,
    ) -> Result<(), RigError> {
        // Every move starts here: the place to start no new one.
        match self.stopped() {
            Some(s) => Err(Self::refused(s)),
            None => self.rig.settle_at(pose, observer),
        }
    }
    fn note(&mut self, event: &RecordEvent) {
        self.rig.note(event);
    }
    fn has_imu(&self) -> bool {
        self.rig.has_imu()
    }
    fn control_stats(&self) -> Option<ControlStats> {
        self.rig.control_stats()
    }
    fn imu_health(&self) -> Option<quell::rig::imu::ImuHealth> {
        self.rig.imu_health()
    }
    fn imu_filled_between(&self, from_s: f64, to_s: f64) -> Option<usize> {
        self.rig.imu_filled_between(from_s, to_s)
    }
}
