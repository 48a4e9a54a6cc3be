//! The worker thread: it owns the rig, runs jobs (a move, a measurement, a survey) and streams
//! samples and results to the UI over bounded channels. It never waits on the UI (a full
//! channel drops live samples, never results); the UI never waits on the rig.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, SendTimeoutError, Sender, TryRecvError, TrySendError, bounded};

use crate::analysis::WindowAnalysis;
use crate::map::FrequencyMap;
use crate::method::moves::{MoveError, Residual, measure_analysed};
use crate::method::plan::Plan;
use crate::method::rig_loop::{Observer, RigLoop, Standing, Start};
use crate::method::survey::{NodeDone, NodePhase, SurveyPlan, run_phased};
use crate::profile::Profile;
use crate::recording::Recorder;
use crate::rig::recorded::Recorded;
use crate::rig::{Rig, Sample};
use crate::schedule::ShaperType;
use crate::shaping::Shaper;

mod error;
pub use error::WorkerError;

/// What the UI asks for.
#[derive(Debug, Clone)]
pub enum Command {
    /// One move, planned from the pose the UI saw; made from the goal the worker holds.
    Move(Box<Plan>),
    /// Home (`to`, rad) through the rig's gentle approach (`Rig::settle_at`: hardware ramps
    /// slowly and waits for the ringing to die), never a full-speed step.
    Home {
        to: Vec<f64>,
    },
    /// The paper's measurement: home, the raw move, home, the shaped move (both planned from
    /// home to one target); the reduction.
    Measure {
        raw: Box<Plan>,
        shaped: Box<Plan>,
    },
    /// A survey, or (with one node in the plan's grid) a re-measurement of one node.
    Survey(SurveyPlan),
    /// Halt whatever runs and hold the arm where it is.
    Stop,
    /// Start recording to this file, or (`None`) stop.
    Record(Option<std::path::PathBuf>),
    /// Start recording to a new file under `recordings/`, named when the recording starts (so
    /// that a start refused, in a replay say, leaves no empty file behind).
    RecordNew,
    /// Pause, step, speed (a replay).
    Playback(Playback),
    /// Tell the recording running the map the session shapes from (it was given, or changed
    /// by an edit), so that its report and replay know it.
    NoteMap(Box<FrequencyMap>),
    Quit,
}

/// A finished move, as the UI shows it.
#[derive(Debug, Clone)]
pub struct MoveOutcome {
    /// Where the move started (the arm's pose before the step), degrees.
    pub from_deg: Vec<f64>,
    pub to_deg: Vec<f64>,
    /// Rig time the command began and ended (shaper delay and travel included), s.
    pub start_s: f64,
    pub command_end_s: f64,
    pub shaped: bool,
    /// The shaper type the move was planned with (`None`: raw, or a recording that does not
    /// tell it).
    pub kind: Option<ShaperType>,
    /// The shaper's delay, s (0 raw).
    pub time_penalty_s: f64,
    /// The chain the move was shaped with (`None`: raw).
    pub shaper: Option<Shaper>,
    pub residual: Residual,
    /// The residual window's analysis (spectrum and modes), for the spectrum pane.
    pub analysis: Option<WindowAnalysis>,
    /// The residual window's IMU axes, so that a peak the user picks can be refined.
    pub window: [Vec<f64>; 3],
}

/// What the worker reports.
#[derive(Debug, Clone)]
pub enum Event {
    Samples(Vec<Sample>),
    /// A job started (what it is).
    Busy(String),
    /// A move's phase began: of the raw or the shaped move.
    Phase {
        shaped: bool,
        phase: crate::method::moves::Phase,
    },
    MoveDone(Box<MoveOutcome>),
    MeasureDone {
        raw: Box<MoveOutcome>,
        shaped: Box<MoveOutcome>,
    },
    /// A whole-grid survey began on this grid (a recording's own in a replay).
    SurveyStarted(Vec<Vec<f64>>),
    /// What a survey's node is doing as it begins, and while it waits for the ringing.
    SurveyPhase(NodePhase),
    SurveyNode(NodeDone),
    SurveyDone(Box<FrequencyMap>),
    /// The arm is at rest at home.
    Homed,
    /// The rig failed (communication lost, a servo fault): the session ends in error.
    Fault(WorkerError),
    /// Nothing runs.
    Idle,
    Stopped,
    /// Recording started (to this file) or stopped (`None`).
    Recording(Option<String>),
    /// Where a replay is.
    Replay(ReplayStatus),
    /// A replay went back: what it showed is forgotten, and it plays again from its start
    /// (at once, to where it was sent back to).
    ReplayRestart,
    /// What the live IMU stream has put up with so far (rigs whose IMU can lose samples).
    Imu(crate::rig::imu::ImuHealth),
    /// A request refused or failed, a recording's trouble: shown, the session goes on.
    Error(WorkerError),
}

/// What the user asks of the playback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Playback {
    TogglePause,
    /// To the next move result or survey node (and pause).
    Step,
    /// Back to the move result or survey node before the last one shown (and pause).
    Back,
    /// Back to the start of the recording (and pause).
    Restart,
    Faster,
    Slower,
}

/// Playback speed: a multiple of real time, or as fast as the workbench takes the events.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    Times(f64),
    Max,
}

impl std::fmt::Display for Speed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Speed::Times(x) => write!(f, "{x:.0}×"),
            Speed::Max => write!(f, "max"),
        }
    }
}

/// Where the playback is, for the status bar.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayStatus {
    pub t: f64,
    pub end_s: f64,
    pub speed: Speed,
    pub paused: bool,
    pub finished: bool,
}

/// The UI's end of the worker.
pub struct Worker {
    pub commands: Sender<Command>,
    pub events: Receiver<Event>,
    /// Raised by [`Worker::shutdown`]: the thread stops at its next step even when the command
    /// channel is full or it is inside a job.
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

/// How long [`Worker::shutdown`] waits for the thread. A hardware move checks for a stop every
/// control tick; only a rig stuck in I/O takes longer, and then the servos' watchdog holds.
pub(crate) const SHUTDOWN_LIMIT: Duration = Duration::from_secs(10);

/// Why a shutdown did not end cleanly.
#[derive(Debug, thiserror::Error, PartialEq)]
pub(crate) enum ShutdownError {
    #[error("the worker did not stop within {0:?} (the rig may be stuck in I/O)")]
    Stuck(Duration),
    #[error("the worker thread panicked")]
    Panicked,
}

impl Worker {
    /// Starts the worker thread on `rig`.
    pub fn spawn(rig: Box<dyn Rig + Send>, profile: Profile) -> std::io::Result<Self> {
        let (commands, command_rx) = bounded(16);
        let (event_tx, events) = bounded(256);
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("quell-worker".into())
            .spawn(move || {
                let analysis = profile.analysis_config();
                Thread {
                    arm: RigLoop::new(Recorded::new(rig, None), analysis),
                    profile,
                    commands: command_rx,
                    events: event_tx,
                    stop: stop_flag,
                    imu_told: None,
                }
                .run()
            })?;
        Ok(Self {
            commands,
            events,
            stop,
            handle: Some(handle),
        })
    }

    /// A worker made of a thread already running on these channels (the replay player), which
    /// watches `stop`.
    pub(crate) fn from_thread(
        commands: Sender<Command>,
        events: Receiver<Event>,
        stop: Arc<AtomicBool>,
        handle: JoinHandle<()>,
    ) -> Self {
        Self {
            commands,
            events,
            stop,
            handle: Some(handle),
        }
    }

    /// Stops the arm and the thread, and waits for it (at most [`SHUTDOWN_LIMIT`]). Nothing
    /// here blocks on a channel: the stop goes by flag as well as by command, and the events the
    /// thread still sends meanwhile (the recording closing, a last error) are drained, so a
    /// thread blocked on a full event channel gets free; they are returned, in order.
    pub(crate) fn shutdown(&mut self) -> Result<Vec<Event>, ShutdownError> {
        self.shutdown_within(SHUTDOWN_LIMIT)
    }

    fn shutdown_within(&mut self, limit: Duration) -> Result<Vec<Event>, ShutdownError> {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.commands.try_send(Command::Stop);
        let _ = self.commands.try_send(Command::Quit);
        let mut drained = Vec::new();
        let Some(handle) = self.handle.take() else {
            return Ok(drained);
        };
        let deadline = Instant::now() + limit;
        while !handle.is_finished() {
            if Instant::now() >= deadline {
                // Dropping the handle detaches the thread; the process exit ends it.
                return Err(ShutdownError::Stuck(limit));
            }
            if let Ok(e) = self.events.recv_timeout(Duration::from_millis(10)) {
                drained.push(e);
            }
        }
        drained.extend(self.events.try_iter());
        handle.join().map_err(|_| ShutdownError::Panicked)?;
        Ok(drained)
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}

/// Sends an event the UI must see: blocking while the UI is behind, but never past a shutdown
/// (which drains the channel; this only guards against a UI that stopped draining).
pub(crate) fn send_event(events: &Sender<Event>, stop: &AtomicBool, event: Event) {
    let mut event = event;
    loop {
        match events.send_timeout(event, Duration::from_millis(50)) {
            Ok(()) | Err(SendTimeoutError::Disconnected(_)) => return,
            Err(SendTimeoutError::Timeout(e)) if !stop.load(Ordering::SeqCst) => event = e,
            Err(SendTimeoutError::Timeout(_)) => return,
        }
    }
}

/// Rig time advanced per idle tick, s.
const IDLE_TICK_S: f64 = 0.02;

/// The worker thread's own state: its rig loop, and its ends of the channels.
struct Thread {
    /// The rig (recording the session while a recording runs) and the goal its servos hold:
    /// what a stop keeps; none until a move when the arm stood outside its limits at
    /// start-up (nothing is then held or commanded unasked).
    arm: RigLoop<Recorded<Box<dyn Rig + Send>>>,
    profile: Profile,
    commands: Receiver<Command>,
    events: Sender<Event>,
    stop: Arc<AtomicBool>,
    /// The IMU counts last told to the UI.
    imu_told: Option<crate::rig::imu::ImuHealth>,
}

impl Thread {
    fn run(mut self) {
        let mut samples = Vec::new();
        self.stand();
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return self.record(None);
            }
            match self.commands.recv_timeout(Duration::from_millis(1)) {
                Ok(Command::Quit) => return self.record(None),
                Ok(Command::Stop) => self.stop(),
                Ok(Command::Record(to)) => self.record(to),
                Ok(Command::NoteMap(map)) => self.note_map(&map),
                Ok(Command::RecordNew) => self.record_new(),
                Ok(command) => {
                    if !self.job(command) {
                        return self.record(None);
                    }
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {
                    // Idle: rig time keeps flowing (the live traces), paced by the rig.
                    let until = self.arm.rig().now() + IDLE_TICK_S;
                    if let Err(e) = self.arm.idle(until, &mut samples) {
                        self.send(Event::Fault(e.into()));
                        std::thread::sleep(Duration::from_millis(100));
                    }
                    self.live(&mut samples);
                }
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => return self.record(None),
            }
        }
    }

    /// Where the arm stands at start-up, which is what a stop holds; nothing is held (and a
    /// fault shown) when a joint stands outside its limits: holding there would command an
    /// illegal goal, and driving it back in is the user's call, not the workbench's.
    fn stand(&mut self) {
        match self.arm.stand() {
            Err(e) => self.send(Event::Fault(e.into())),
            Ok(Standing::Outside {
                joint,
                name,
                at_rad,
            }) => {
                let j = self.arm.joints().get(joint - 1).cloned();
                let (min_deg, max_deg) = j.map_or((f64::NAN, f64::NAN), |j| {
                    (j.min_rad.to_degrees(), j.max_rad.to_degrees())
                });
                self.send(Event::Error(WorkerError::StandsOutside {
                    joint,
                    name,
                    at_deg: at_rad.to_degrees(),
                    min_deg,
                    max_deg,
                }));
            }
            Ok(Standing::Inside(_) | Standing::Unknown) => {}
        }
    }

    fn send(&self, event: Event) {
        send_event(&self.events, &self.stop, event);
    }

    /// Ends the recording in progress, and starts one at `to` if given.
    fn record(&mut self, to: Option<std::path::PathBuf>) {
        if let Some(done) = self.arm.rig_mut().finish() {
            self.send(match done {
                Ok(()) => Event::Recording(None),
                Err(e) => Event::Error(WorkerError::RecordingEnd(e)),
            });
        }
        if let Some(path) = to {
            let rate = self.arm.rig().sample_rate_hz();
            match Recorder::create(&path, &self.profile.name, &self.profile.source, rate) {
                Ok(r) => {
                    self.arm.rig_mut().start(r);
                    let _ = self
                        .events
                        .send(Event::Recording(Some(path.display().to_string())));
                }
                Err(e) => {
                    self.send(Event::Error(WorkerError::RecordingStart(e)));
                }
            }
        }
    }

    /// [`Command::RecordNew`]: a recording under a new default name; the name reserved is
    /// given back when the recording cannot start there.
    fn record_new(&mut self) {
        let path = crate::recording::default_path();
        self.record(Some(path.clone()));
        if !self.arm.rig().is_recording() {
            let _ = std::fs::remove_file(&path);
        }
    }

    /// Notes `map` in the recording running, if one is.
    fn note_map(&mut self, map: &FrequencyMap) {
        if self.arm.rig().is_recording() {
            let t = self.arm.rig().now();
            self.arm
                .rig_mut()
                .note(&crate::recording::RecordEvent::Map {
                    t,
                    toml: map.to_toml(),
                });
        }
    }

    /// Reports a write failure that ended the recording.
    fn check_recording(&mut self) {
        if let Some(e) = self.arm.rig_mut().take_error() {
            self.send(Event::Error(WorkerError::RecordingStopped(e)));
            self.send(Event::Recording(None));
        }
    }

    /// Sends live samples (and records them); drops them when the UI is behind.
    fn live(&mut self, samples: &mut Vec<Sample>) {
        self.check_recording();
        self.tell_imu();
        if samples.is_empty() {
            return;
        }
        match self
            .events
            .try_send(Event::Samples(std::mem::take(samples)))
        {
            Ok(()) | Err(TrySendError::Full(_)) => {}
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    /// Tells the UI the IMU's counts when they changed.
    fn tell_imu(&mut self) {
        let health = self.arm.rig().imu_health();
        if let Some(h) = health.filter(|h| Some(*h) != self.imu_told)
            && self.events.try_send(Event::Imu(h)).is_ok()
        {
            self.imu_told = Some(h);
        }
    }

    /// Halts and holds the last goal (nothing, when there is none yet: see `arm`).
    fn stop(&mut self) {
        self.arm.hold();
        self.send(Event::Stopped);
    }

    /// Runs one job; false when the UI asked to quit meanwhile.
    fn job(&mut self, command: Command) -> bool {
        let mut ear = Ear {
            events: self.events.clone(),
            commands: self.commands.clone(),
            stop: self.stop.clone(),
            quit: false,
            shaped: false,
        };
        let result = match command {
            Command::Move(plan) => {
                self.send(Event::Busy(if plan.spec.shaper.is_some() {
                    "shaped move".into()
                } else {
                    "raw move".into()
                }));
                // From the goal held, or (none held yet) from where the arm stands.
                let from = self.arm.standing().unwrap_or_default();
                self.one_move(&plan.starting_at(&from), &mut ear)
                    .map(|o| Event::MoveDone(Box::new(o)))
            }
            Command::Home { to } => {
                self.send(Event::Busy("homing (gentle approach)".into()));
                self.arm.home(&to, 0.0, &mut ear).map(|()| Event::Homed)
            }
            Command::Measure { raw, shaped } => {
                self.send(Event::Busy("measuring: raw, then shaped".into()));
                self.one_move(&raw, &mut ear).and_then(|raw| {
                    let shaped = self.one_move(&shaped, &mut ear)?;
                    Ok(Event::MeasureDone {
                        raw: Box::new(raw),
                        shaped: Box::new(shaped),
                    })
                })
            }
            Command::Survey(plan) => {
                self.send(Event::SurveyStarted(plan.grid_deg.clone()));
                self.send(Event::Busy("survey".into()));
                let (progress, stop) = (self.events.clone(), self.stop.clone());
                let (phases, stopped) = (self.events.clone(), self.stop.clone());
                let surveyed = run_phased(
                    self.arm.rig_mut(),
                    &plan,
                    |n| send_event(&progress, &stop, Event::SurveyNode(n.clone())),
                    &mut |new| ear.samples(new),
                    &mut |p| send_event(&phases, &stopped, Event::SurveyPhase(p.clone())),
                )
                .map(|s| Event::SurveyDone(Box::new(s.map)));
                // The survey moved the arm: it holds the goal it commanded last.
                let held = self.held();
                self.arm
                    .set_held(held.or_else(|| self.arm.held().map(<[f64]>::to_vec)));
                surveyed
            }
            Command::Playback(_) => Ok(Event::Error(WorkerError::NotAReplay)),
            // `run` takes these itself and never passes them here.
            Command::Stop
            | Command::Record(_)
            | Command::RecordNew
            | Command::NoteMap(_)
            | Command::Quit => return true,
        };
        self.check_recording();
        match result {
            Ok(event) => {
                self.send(event);
                self.send(Event::Idle);
            }
            Err(MoveError::Stopped) => self.send(Event::Stopped),
            // The rig failed under the move (not the request): the session ends in error.
            Err(e @ (MoveError::Rig(_) | MoveError::NoArrival(_) | MoveError::Map(_))) => {
                self.send(Event::Fault(e.into()));
                self.send(Event::Idle);
            }
            Err(e) => {
                self.send(Event::Error(e.into()));
                self.send(Event::Idle);
            }
        }
        !ear.quit
    }

    /// The goal the rig holds now, from the next sample.
    fn held(&mut self) -> Option<Vec<f64>> {
        let mut s = Vec::new();
        let rig = self.arm.rig_mut();
        let now = rig.now();
        rig.advance(now + 1.0 / rig.sample_rate_hz(), &mut s).ok()?;
        s.last().map(|s| s.commanded.clone())
    }

    fn one_move(&mut self, plan: &Plan, ear: &mut Ear) -> Result<MoveOutcome, MoveError> {
        ear.shaped = plan.spec.shaper.is_some();
        let made = self.arm.run(plan, Start::Settled, ear)?;
        let to = plan.spec.to.clone();
        let (residual, analysis) = match made.measured {
            Some(measured) => measured,
            // No window (or no IMU) to measure: the residual of what was recorded.
            None => measure_analysed(
                &made.record,
                0.0,
                self.arm.rig().sample_rate_hz(),
                &self.profile.analysis_config(),
            ),
        };
        Ok(outcome_of(
            &made.record,
            residual,
            analysis,
            &to,
            (made.kind, made.shaper.as_ref()),
        ))
    }
}

/// Live samples during a job, and an ear for Stop / Quit (and the shutdown flag); the phases
/// of the move running, for the UI.
struct Ear {
    events: Sender<Event>,
    commands: Receiver<Command>,
    stop: Arc<AtomicBool>,
    /// The UI asked to quit (or went away) meanwhile.
    quit: bool,
    /// Whether the move running is shaped, for its phases.
    shaped: bool,
}

impl Observer for Ear {
    fn samples(&mut self, new: &[Sample]) -> bool {
        if !new.is_empty() {
            let _ = self.events.try_send(Event::Samples(new.to_vec()));
        }
        if self.stop.load(Ordering::SeqCst) {
            self.quit = true;
            return false;
        }
        match self.commands.try_recv() {
            Ok(Command::Stop) => false,
            Ok(Command::Quit) => {
                self.quit = true;
                false
            }
            Ok(_) => {
                let _ = self.events.try_send(Event::Error(WorkerError::Busy));
                true
            }
            Err(TryRecvError::Empty) => true,
            Err(TryRecvError::Disconnected) => {
                self.quit = true;
                false
            }
        }
    }

    fn phase(&mut self, phase: crate::method::moves::Phase) {
        let shaped = self.shaped;
        send_event(&self.events, &self.stop, Event::Phase { shaped, phase });
    }
}

/// What the UI shows of a finished move: its residual, the window's spectrum and modes.
pub fn outcome(
    record: &crate::method::moves::MoveRecord,
    to: &[f64],
    (kind, shaper): (Option<ShaperType>, Option<&Shaper>),
    profile: &Profile,
    sample_rate_hz: f64,
) -> MoveOutcome {
    let (residual, analysis) =
        measure_analysed(record, 0.0, sample_rate_hz, &profile.analysis_config());
    outcome_of(record, residual, analysis, to, (kind, shaper))
}

fn outcome_of(
    record: &crate::method::moves::MoveRecord,
    residual: Residual,
    analysis: Option<crate::analysis::WindowAnalysis>,
    to: &[f64],
    (kind, shaper): (Option<ShaperType>, Option<&Shaper>),
) -> MoveOutcome {
    let window = record.residual_axes();
    let from_deg = record
        .samples
        .iter()
        .take_while(|s| s.t <= record.start_s)
        .last()
        .or(record.samples.first())
        .map_or_else(Vec::new, |s| {
            s.joints.iter().map(|q| q.to_degrees()).collect()
        });
    MoveOutcome {
        from_deg,
        to_deg: to.iter().map(|r| r.to_degrees()).collect(),
        start_s: record.start_s,
        command_end_s: record.command_end_s,
        shaped: shaper.is_some(),
        kind: shaper.and(kind),
        time_penalty_s: shaper.map_or(0.0, |s| s.duration()),
        shaper: shaper.cloned(),
        residual,
        analysis,
        window,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rig::Pace;
    use crate::rig::RigError;
    use crate::rig::sim::SimRig;

    fn wait_for(worker: &Worker, want: impl Fn(&Event) -> bool) -> Event {
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let e = worker
                .events
                .recv_timeout(left)
                .expect("the worker answers");
            if want(&e) {
                return e;
            }
        }
    }

    /// Shuts `worker` down on another thread; panics if that does not return in a minute (a
    /// hang bound, not a speed check: the shutdown itself is bounded by SHUTDOWN_LIMIT).
    pub(crate) fn shut_down_or_hang(mut worker: Worker) -> Result<Vec<Event>, ShutdownError> {
        let (done, result) = bounded(1);
        std::thread::spawn(move || {
            let _ = done.send(worker.shutdown());
        });
        result
            .recv_timeout(Duration::from_secs(60))
            .expect("the shutdown returned")
    }

    /// Waits (bounded) until the UI's event channel is full: a UI that stopped draining.
    pub(crate) fn until_full(worker: &Worker) {
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        while !worker.events.is_full() {
            assert!(
                std::time::Instant::now() < deadline,
                "the channel never filled"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn a_shutdown_ends_a_worker_blocked_on_a_full_event_channel() {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let worker = Worker::spawn(Box::new(rig), profile.clone()).unwrap();
        // Idle samples fill the channel the UI does not read; the survey's reports block on it.
        let grid = vec![vec![0.0, 30.0, 60.0], vec![0.0, 30.0, 60.0]];
        let plan = SurveyPlan::from_profile(&profile, Some(grid));
        let _ = worker.commands.try_send(Command::Survey(plan));
        until_full(&worker);
        let drained = shut_down_or_hang(worker).expect("a clean shutdown");
        assert!(drained.len() >= 256, "what was queued is handed back");
    }

    /// A rig whose bus is gone: every step fails.
    struct Unplugged(Vec<crate::rig::JointInfo>);

    impl Unplugged {
        fn gone() -> RigError {
            RigError::Port(crate::rig::dynamixel::BusError::Io {
                port: "/dev/ttyUSB0".into(),
                detail: "the port is gone".into(),
            })
        }
    }

    impl Rig for Unplugged {
        fn describe(&self) -> String {
            "unplugged".into()
        }
        fn joints(&self) -> &[crate::rig::JointInfo] {
            &self.0
        }
        fn sample_rate_hz(&self) -> f64 {
            100.0
        }
        fn now(&self) -> f64 {
            0.0
        }
        fn has_truth(&self) -> bool {
            false
        }
        fn command(&mut self, _goal: &[f64]) -> Result<(), RigError> {
            Err(Self::gone())
        }
        fn advance(&mut self, _until_s: f64, _out: &mut Vec<Sample>) -> Result<(), RigError> {
            Err(Self::gone())
        }
        fn settle_at(
            &mut self,
            _pose: &[f64],
            _observer: &mut dyn FnMut(&[Sample]) -> bool,
        ) -> Result<(), RigError> {
            Err(Self::gone())
        }
    }

    #[test]
    fn a_failed_rig_is_reported_as_its_typed_error() {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let rig = Unplugged(crate::rig::JointInfo::of_profile(&profile));
        let worker = Worker::spawn(Box::new(rig), profile.clone()).unwrap();
        let Event::Fault(e) = wait_for(&worker, |e| matches!(e, Event::Fault(_))) else {
            unreachable!()
        };
        assert!(
            matches!(&e, WorkerError::Rig(r) if *r == Unplugged::gone()),
            "{e:?}"
        );
        assert_eq!(e.to_string(), "serial port /dev/ttyUSB0: the port is gone");
        // A homing that fails is a fault too, the rig's error inside the move's.
        worker
            .commands
            .send(Command::Home {
                to: profile.home_rad(),
            })
            .unwrap();
        let Event::Fault(e) =
            wait_for(&worker, |e| matches!(e, Event::Fault(WorkerError::Move(_))))
        else {
            unreachable!()
        };
        assert!(
            matches!(&e, WorkerError::Move(MoveError::Rig(r)) if *r == Unplugged::gone()),
            "{e:?}"
        );
        drop(shut_down_or_hang(worker));
    }

    #[test]
    fn a_start_pose_is_where_the_arm_stands() {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let mut rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let standing = vec![0.4, 0.2];
        rig.settle_at(&standing, &mut |_| true).unwrap();
        let mut worker = Worker::spawn(Box::new(rig), profile.clone()).unwrap();
        // A stop right away holds where the arm stands, not home.
        worker.commands.send(Command::Stop).unwrap();
        wait_for(&worker, |e| matches!(e, Event::Stopped));
        let Event::Samples(s) =
            wait_for(&worker, |e| matches!(e, Event::Samples(v) if !v.is_empty()))
        else {
            unreachable!()
        };
        let last = s.last().unwrap();
        for (c, q) in last.commanded.iter().zip(&standing) {
            assert!((c - q).abs() < 1e-3, "{:?} vs {standing:?}", last.commanded);
        }
        worker.shutdown().unwrap();
    }

    /// A raw step to `to` (rad, exactly as given).
    fn raw_to_exactly(profile: &Profile, to: &[f64]) -> Plan {
        let deg: Vec<f64> = to.iter().map(|r| r.to_degrees()).collect();
        let mut plan = crate::method::plan::raw_to(profile, &deg);
        plan.spec.to = to.to_vec();
        plan
    }

    #[test]
    fn a_move_then_a_stop_holds_the_target_not_home() {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let mut worker = Worker::spawn(Box::new(rig), profile.clone()).unwrap();
        let to = vec![0.5, 0.3];
        worker
            .commands
            .send(Command::Move(Box::new(raw_to_exactly(&profile, &to))))
            .unwrap();
        let Event::MoveDone(done) = wait_for(&worker, |e| matches!(e, Event::MoveDone(_))) else {
            unreachable!()
        };
        assert!(done.residual.tip_p2p_mm.unwrap() > 10.0);
        worker.commands.send(Command::Stop).unwrap();
        wait_for(&worker, |e| matches!(e, Event::Stopped));
        let Event::Samples(s) =
            wait_for(&worker, |e| matches!(e, Event::Samples(v) if !v.is_empty()))
        else {
            unreachable!()
        };
        assert_eq!(s.last().unwrap().commanded, to);
        worker.shutdown().unwrap();
    }

    #[test]
    fn home_settles_there_and_a_stop_then_holds_home() {
        let profile = Profile::resolve(Some("sim")).unwrap();
        let rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let mut worker = Worker::spawn(Box::new(rig), profile.clone()).unwrap();
        let send = |c| worker.commands.send(c).unwrap();
        send(Command::Move(Box::new(raw_to_exactly(
            &profile,
            &[0.5, 0.3],
        ))));
        wait_for(&worker, |e| matches!(e, Event::MoveDone(_)));
        send(Command::Home { to: vec![0.0, 0.0] });
        let Event::Busy(what) = wait_for(&worker, |e| matches!(e, Event::Busy(_))) else {
            unreachable!()
        };
        assert!(what.contains("gentle"), "{what}");
        wait_for(&worker, |e| matches!(e, Event::Homed));
        send(Command::Stop);
        wait_for(&worker, |e| matches!(e, Event::Stopped));
        let Event::Samples(s) =
            wait_for(&worker, |e| matches!(e, Event::Samples(v) if !v.is_empty()))
        else {
            unreachable!()
        };
        let last = s.last().unwrap();
        assert_eq!(last.commanded, vec![0.0, 0.0]);
        // At rest there: the simulator's approach leaves no swing.
        assert!(
            last.joints.iter().all(|q| q.abs() < 1e-3),
            "{:?}",
            last.joints
        );
        worker.shutdown().unwrap();
    }

    /// A recording of what `during` has the worker do on the simulated arm, read back.
    fn recorded(during: impl FnOnce(&Worker, &Profile)) -> crate::recording::Recording {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("session.mcap");
        let profile = Profile::resolve(Some("sim")).unwrap();
        let rig = SimRig::new(&profile, Pace::AsFastAsPossible).unwrap();
        let mut worker = Worker::spawn(Box::new(rig), profile.clone()).unwrap();
        worker
            .commands
            .send(Command::Record(Some(path.clone())))
            .unwrap();
        wait_for(&worker, |e| matches!(e, Event::Recording(Some(_))));
        during(&worker, &profile);
        worker.commands.send(Command::Record(None)).unwrap();
        wait_for(&worker, |e| matches!(e, Event::Recording(None)));
        worker.shutdown().unwrap();
        crate::recording::Recording::read(&path).unwrap()
    }

    #[test]
    fn a_recorded_session_holds_its_moves() {
        let recording = recorded(|worker, profile| {
            let raw = raw_to_exactly(profile, &[0.4, 0.4]);
            worker.commands.send(Command::Move(Box::new(raw))).unwrap();
            wait_for(worker, |e| matches!(e, Event::MoveDone(_)));
        });
        assert_eq!(recording.warning, None);
        assert_eq!(recording.windows().len(), 1);
        assert!(recording.samples.len() > 800);
        assert!(recording.map().is_none(), "no map was noted");
    }

    #[test]
    fn a_recording_keeps_the_map_the_workbench_shapes_from() {
        let good = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/maps/good.toml");
        let map = FrequencyMap::load(std::path::Path::new(good)).unwrap();
        let recording = recorded(|worker, _| {
            let noted = Command::NoteMap(Box::new(map.clone()));
            worker.commands.send(noted).unwrap();
        });
        assert_eq!(recording.map().map(|m| m.to_toml()), Some(map.to_toml()));
    }
}
