//! The service's loop: it owns the rig (the library's rig loop over a [`HeadlessRig`], which
//! catches the signals and records), takes requests from every client, runs the motions one at
//! a time in the order they came, and answers each client on its own connection.
//!
//! While a motion runs, the loop still hears every client at each control tick: `stop` holds
//! the arm at the tick it is heard, `status` is answered at once, a motion from the client
//! that owns the arm is queued behind its own, one from any other client is refused as busy.

use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError};
use serde_json::{Value, json};

mod admit;

use super::clients::{Inbound, Outbox, Sent};
use super::protocol::{self, Ask, MoveRequest, TrajectoryRequest};
use crate::cli::session::HeadlessRig;
use quell::map::FrequencyMap;
use quell::method::motion::{Limits, Motion};
use quell::method::moves::{MAX_STREAM_S, MoveError, Phase, Stream};
use quell::method::plan::{self, PlanError, Shaping, StartPose};
use quell::method::rig_loop::{Observer, RigLoop, Standing, Start};
use quell::method::trajectory::{Point, Trajectory, TrajectoryError};
use quell::profile::Profile;
use quell::rig::{JointInfo, Pace, Rig, RigError, Sample, check_goal};
use quell::schedule::{Schedule, ShaperType};

/// Rig time run per idle step in real time, s: a request waits at most this long for the
/// loop on the simulator (on hardware, one control tick).
const IDLE_TICK_S: f64 = 0.01;
/// How long the loop waits for a request at a time when rig time does not flow (`--pace
/// fast`), so that a signal is heard.
const FAST_IDLE: Duration = Duration::from_millis(50);
/// A `progress` event every this much rig time of a motion, s.
const PROGRESS_S: f64 = 1.0;
/// Motions one client may have waiting behind the one running.
const MAX_QUEUE: usize = 64;

/// What the service is set up with.
pub struct Config {
    pub profile: Profile,
    pub map: Option<FrequencyMap>,
    pub map_path: Option<PathBuf>,
    /// With `--learn`: save the map every this many learning moves (and at the end).
    pub learn_every: Option<usize>,
    pub pace: Pace,
    /// Whether stdin's end ends the service (no socket: stdin is the only client).
    pub stdin_ends: bool,
    pub socket: Option<PathBuf>,
}

/// Why the service ended.
#[derive(Debug, Clone, PartialEq)]
pub enum End {
    /// Stdin closed.
    Input,
    /// SIGINT, SIGTERM or SIGHUP.
    Signal(&'static str),
    /// The recording failed: the motion in progress ran to its end, no new one starts.
    Recording,
    /// Stdout was not read: its events would have grown without bound. The motion in
    /// progress is stopped and the arm held.
    Output,
}

impl End {
    fn reason(&self) -> String {
        match self {
            End::Input => "end of input".into(),
            End::Signal(name) => (*name).to_string(),
            End::Recording => "the recording failed".into(),
            End::Output => "stdout is not read".into(),
        }
    }
}

/// A motion waiting its turn.
struct Queued {
    client: usize,
    id: Option<Value>,
    ask: Ask,
    /// When its line was read.
    at: Instant,
    /// Its goals, made when it was accepted, where nothing was ahead of it (and nothing has
    /// changed since that would make them otherwise: a `shaping` request drops them). A
    /// motion that waited is made again when its turn comes, from where it then starts and
    /// with what the map has learned meanwhile.
    plan: Option<Plan>,
}

/// A motion's goals and what its `done` reports of how they were made: everything that can
/// refuse it has been checked.
enum Plan {
    /// A move, planned by the library ([`plan::plan`]); its goals are made as it runs.
    Move(Box<plan::Plan>),
    Trajectory {
        stream: Stream,
        trajectory: Trajectory,
        /// How much its times were stretched.
        scale: f64,
        kind: Option<ShaperType>,
    },
}

impl Plan {
    /// Where its goals start, rad.
    fn from(&self) -> &[f64] {
        match self {
            Plan::Move(p) => &p.spec.from,
            Plan::Trajectory { stream, .. } => &stream.from,
        }
    }
}

/// A stop request: who asked, when its line was read, and when (wall clock and rig time)
/// the motion heard it and held.
struct StopAsked {
    client: usize,
    id: Option<Value>,
    at: Instant,
    heard: Option<(Instant, f64)>,
    /// How many motions were waiting when it was read: it cancels those, not what came after
    /// it ("stop, then move" in one write moves).
    waiting: usize,
}

impl StopAsked {
    /// The `stopped` event's fields beside `interrupted` and `held_deg`.
    fn timing(&self, now_s: f64) -> Value {
        match self.heard {
            Some((when, t_s)) => json!({
                "t_s": t_s,
                "latency_ms": 1e3 * when.saturating_duration_since(self.at).as_secs_f64(),
            }),
            None => json!({"t_s": now_s, "latency_ms": 1e3 * self.at.elapsed().as_secs_f64()}),
        }
    }
}

/// The motion running.
struct Running {
    client: usize,
    id: Option<Value>,
    start_s: f64,
    next_progress_s: f64,
    phase: &'static str,
    /// Where it leaves the arm (rad), where that is known: where a motion queued behind it
    /// starts.
    ends: Option<Vec<f64>>,
}

/// Everything but the rig: the clients, the queue and the service's state; it hears clients
/// while the rig is busy in a motion.
struct Desk {
    cfg: Config,
    joints: Vec<JointInfo>,
    inbox: Receiver<Inbound>,
    clients: BTreeMap<usize, Outbox>,
    queue: VecDeque<Queued>,
    /// The client whose motions run or wait; others are busy until it is done.
    owner: Option<usize>,
    running: Option<Running>,
    /// The goal the servos hold, rad (`None` until a motion when the arm stood outside its
    /// limits at start-up).
    goal: Option<Vec<f64>>,
    last: Option<Sample>,
    shaping: bool,
    /// The stops asked and not yet answered (each is answered when the arm holds).
    stops: Vec<StopAsked>,
    /// Whether the owner of the motion running has gone.
    owner_gone: bool,
    end: Option<End>,
    /// Why the rig cannot move (a fault), once one happened.
    fault: Option<String>,
    rig_name: String,
    imu_rate_hz: f64,
    has_imu: bool,
    /// Request-to-first-goal latencies of the motions so far, ms.
    latencies_ms: Vec<f64>,
    /// Learning moves not yet saved into the map file.
    unsaved: usize,
    /// What the live IMU stream has put up with, and how the goals streamed (hardware).
    imu: Option<quell::rig::imu::ImuHealth>,
    control: Option<quell::rig::ControlStats>,
    /// The last motion's samples and rig start time, and its residual window's IMU axes
    /// where no sample of it was lost (what a learning move learns from).
    record: Option<Vec<Sample>>,
    started_s: f64,
    window: Option<[Vec<f64>; 3]>,
    /// The clients' writer threads, waited for at the end.
    writers: Vec<std::thread::JoinHandle<()>>,
    /// When the service began: with the process's CPU time, how busy it is.
    began: Instant,
}

pub struct Service {
    /// The rig and the goal it holds (mirrored in `desk.goal` for the desk's answers).
    arm: RigLoop<HeadlessRig>,
    desk: Desk,
}

/// How the service ended, for the exit status.
pub struct Outcome {
    pub rig: HeadlessRig,
    pub end: End,
    /// A failure to tell (the map's save).
    pub failure: Option<anyhow::Error>,
}

impl Service {
    pub fn new(rig: HeadlessRig, cfg: Config, inbox: Receiver<Inbound>) -> Self {
        let desk = Desk {
            joints: rig.joints().to_vec(),
            rig_name: rig.describe(),
            imu_rate_hz: rig.sample_rate_hz(),
            has_imu: rig.has_imu(),
            shaping: cfg.map.is_some(),
            cfg,
            inbox,
            clients: BTreeMap::new(),
            queue: VecDeque::new(),
            owner: None,
            running: None,
            goal: None,
            last: None,
            stops: Vec::new(),
            owner_gone: false,
            end: None,
            fault: None,
            latencies_ms: Vec::new(),
            unsaved: 0,
            imu: None,
            control: None,
            record: None,
            started_s: 0.0,
            window: None,
            writers: Vec::new(),
            began: Instant::now(),
        };
        let arm = RigLoop::new(rig, desk.cfg.profile.analysis_config());
        Self { arm, desk }
    }

    /// Serves until stdin ends (without a socket) or a signal comes; then holds the arm,
    /// tells every client and saves what was learned.
    pub fn run(mut self) -> Outcome {
        self.desk.goal = self.start_pose();
        // On hardware the rig streams a goal every tick: idling is one tick at a time.
        let streams = self.arm.rig_mut().control_stats().is_some()
            || self.desk.cfg.profile.rig.kind != quell::profile::RigKind::Sim;
        let idle_dt = if streams {
            1.0 / self.desk.cfg.profile.control.rate_hz
        } else {
            IDLE_TICK_S
        };
        // In real time, rig time t is due at `epoch + t` (the simulator paces itself so, and
        // hardware's clock is the wall clock). The loop hears clients until the next idle tick
        // is due and only then advances, which does not sleep: a request waits for nothing.
        let epoch = Instant::now() - Duration::from_secs_f64(self.arm.rig_mut().now());
        loop {
            if let Some(name) = self.arm.rig_mut().interrupted() {
                self.desk.end = Some(End::Signal(name));
            } else if self.arm.rig_mut().recording_failed() {
                self.desk.end.get_or_insert(End::Recording);
            }
            if self.desk.end.is_some() {
                break;
            }
            self.desk.imu = self.arm.rig_mut().imu_health();
            self.desk.control = self.arm.rig_mut().control_stats();
            if !self.desk.stops.is_empty() {
                self.hold_idle();
                continue;
            }
            if let Some(job) = self.desk.queue.pop_front() {
                self.run_queued(job);
                continue;
            }
            self.desk.owner = None;
            match self.desk.cfg.pace {
                Pace::AsFastAsPossible => self.desk.wait(FAST_IDLE),
                Pace::RealTime => {
                    // The next tick of the grid k·dt (hardware's own), a hair past now so
                    // that a tick just reached is not due again.
                    let k = (self.arm.rig_mut().now() / idle_dt + 1e-6).floor() + 1.0;
                    let due_s = k * idle_dt;
                    let due = epoch + Duration::from_secs_f64(due_s);
                    self.desk
                        .wait(due.saturating_duration_since(Instant::now()));
                    if Instant::now() >= due {
                        self.idle_step(due_s);
                    }
                }
            }
        }
        self.shut_down()
    }

    /// Where the arm stands at start-up: what a stop holds, unless it stands outside its
    /// limits (then nothing is held until a motion).
    fn start_pose(&mut self) -> Option<Vec<f64>> {
        let standing = self.arm.stand();
        self.desk.last = self.arm.last().cloned();
        match standing {
            Ok(Standing::Inside(pose)) => Some(pose),
            Ok(Standing::Outside { .. } | Standing::Unknown) => None,
            Err(e) => {
                self.desk.fault(&e.to_string());
                None
            }
        }
    }

    /// Rig time flows to `until_s` while nothing runs (the IMU, the recording, the servos'
    /// watchdog).
    fn idle_step(&mut self, until_s: f64) {
        if self.desk.fault.is_some() {
            // The rig is not advanced after a fault: clients are still heard.
            return self.desk.wait(Duration::from_secs_f64(IDLE_TICK_S));
        }
        let mut samples = Vec::new();
        match self.arm.idle(until_s, &mut samples) {
            Ok(()) => {
                if let Some(s) = self.arm.last() {
                    self.desk.last = Some(s.clone());
                }
            }
            Err(RigError::Interrupted { .. }) => {}
            Err(e) => self.desk.fault(&e.to_string()),
        }
    }

    /// A stop with nothing running: the arm holds its goal, every queued motion is dropped.
    fn hold_idle(&mut self) {
        if self.desk.stops.is_empty() {
            return;
        }
        let held = self.arm.hold();
        self.desk.cancel_stopped();
        self.desk
            .answer_stops(None, held.as_deref(), self.arm.rig_mut().now());
    }

    fn run_queued(&mut self, mut job: Queued) {
        if let Some(why) = self.desk.fault.clone() {
            let id = job.id.as_ref();
            return self
                .desk
                .tell(job.client, protocol::error(id, "fault", &why));
        }
        let from = self.motion_start();
        // Made when it was accepted, where it starts from the same goal; else made now.
        let plan = match job.plan.take().filter(|p| p.from() == from.as_slice()) {
            Some(plan) => Ok(Some(plan)),
            None => self.desk.plan(&job.ask, &from),
        };
        let ends = match (&plan, &job.ask) {
            (Ok(Some(Plan::Move(p))), _) => Some(p.spec.to.clone()),
            (Ok(Some(Plan::Trajectory { stream, .. })), _) => Some(stream.to.clone()),
            (_, Ask::Home) => Some(self.desk.home()),
            _ => None,
        };
        self.desk.running = Some(Running {
            client: job.client,
            id: job.id.clone(),
            start_s: self.arm.rig_mut().now(),
            next_progress_s: self.arm.rig_mut().now() + PROGRESS_S,
            phase: "starting",
            ends,
        });
        self.desk.owner_gone = false;
        let result = match (plan, &job.ask) {
            (Err(refused), _) => Err(refused),
            (Ok(Some(Plan::Move(planned))), Ask::Move(_)) => self.run_move(&job, &planned),
            (
                Ok(Some(Plan::Trajectory {
                    stream,
                    trajectory,
                    scale,
                    kind,
                })),
                Ask::Trajectory(_),
            ) => self.run_trajectory(&job, &stream.typed(kind), &trajectory, scale),
            (_, Ask::Home) => self.run_home(),
            _ => Ok(json!({})),
        };
        let running = self.desk.running.take();
        let client = job.client;
        let id = job.id.as_ref();
        match result {
            Ok(mut fields) => {
                if let Value::Object(f) = &mut fields {
                    let mut head = serde_json::Map::new();
                    head.insert("kind".into(), json!(job.ask.kind()));
                    head.extend(std::mem::take(f));
                    *f = head;
                }
                self.desk.tell(client, protocol::event("done", id, fields));
            }
            Err(Failed::Refused(code, why)) => {
                self.desk.tell(client, protocol::error(id, code, &why));
            }
            Err(Failed::Stopped) => {
                let held = self.hold_measured();
                let signal = self.arm.rig_mut().interrupted();
                let reason = if self.desk.owner_gone {
                    "its client went away".to_string()
                } else if let Some(name) = signal {
                    format!("stopped by {name}")
                } else if self.desk.end == Some(End::Output) {
                    "stopped: the service is ending (stdout is not read)".to_string()
                } else {
                    "stopped by a stop request".to_string()
                };
                self.desk
                    .tell(client, protocol::error(id, "stopped", &reason));
                if !self.desk.stops.is_empty() {
                    self.desk.cancel_stopped();
                    let interrupted = running.and_then(|r| r.id);
                    self.desk
                        .answer_stops(interrupted, held.as_deref(), self.arm.rig_mut().now());
                }
            }
            Err(Failed::Fault(why)) => {
                self.hold_measured();
                self.desk.tell(client, protocol::error(id, "fault", &why));
                self.desk.fault(&why);
                self.desk.cancel_queue("cancelled: the rig failed");
            }
        }
        if self.desk.owner_gone {
            self.desk.cancel_queue("cancelled: its client went away");
        }
    }

    /// Where a motion starts: the goal held, or where the arm stands when none is.
    fn motion_start(&self) -> Vec<f64> {
        self.desk.standing()
    }

    /// After a motion that did not finish: the goal is where the arm was last seen (the loop
    /// held it there); where that was, for the stop's answer.
    fn hold_measured(&mut self) -> Option<Vec<f64>> {
        self.desk.goal = self.arm.held().map(<[f64]>::to_vec);
        self.arm.last().map(|s| s.joints.clone())
    }

    fn run_home(&mut self) -> Result<Value, Failed> {
        let home = self.desk.home();
        self.arm.rig_mut().time_next_goal();
        // At rest there, then as long at rest as a move's lead-in (what `quell move` records
        // before its step): a move after a home starts as `quell move` starts its own.
        let mut heard = Heard {
            desk: &mut self.desk,
            phase: "",
        };
        match self
            .arm
            .home(&home, quell::method::moves::LEAD_IN_S, &mut heard)
        {
            Ok(()) => {
                self.desk.goal = Some(home.clone());
                Ok(json!({"pose_deg": degrees(&home), "t_s": self.arm.rig().now()}))
            }
            Err(MoveError::Stopped | MoveError::Rig(RigError::Interrupted { .. })) => {
                Err(Failed::Stopped)
            }
            Err(e) => Err(Failed::Fault(e.to_string())),
        }
    }

    fn run_move(&mut self, job: &Queued, planned: &plan::Plan) -> Result<Value, Failed> {
        let stream = planned.stream(&self.desk.joints).map_err(refused)?;
        let mut fields = self.stream(job, &stream)?;
        if let (Some((s, policy)), Value::Object(f)) = (&planned.scheduled, &mut fields) {
            f.insert(
                "shaper".into(),
                chain_report(s, planned.kind, policy.schedule),
            );
        }
        // What the move taught: from its IMU residual, a window with no sample lost.
        let learning = self.desk.cfg.learn_every.is_some() && self.desk.has_imu;
        if let (true, Some(scheduled), Some(window)) =
            (learning, &planned.scheduled, self.desk.window.take())
        {
            let path = self.desk.cfg.map_path.clone().unwrap_or_default();
            let fs = self.desk.imu_rate_hz;
            let from_deg = degrees(&stream.from);
            if let Some(map) = self.desk.cfg.map.as_mut() {
                let lesson = quell::method::learn::learn(
                    map,
                    (&scheduled.0, &scheduled.1),
                    (&from_deg, &planned.request.to_deg),
                    (&window, fs),
                );
                self.desk.unsaved += 1;
                let every = self.desk.cfg.learn_every.unwrap_or(1);
                let saved = self.desk.unsaved >= every && self.desk.save_map().is_ok();
                if let Value::Object(f) = &mut fields {
                    let mut l = serde_json::to_value(&lesson).unwrap_or_default();
                    set(&mut l, "map", json!(path.display().to_string()));
                    set(&mut l, "saved", json!(saved));
                    f.insert("learning".into(), l);
                }
            }
        }
        Ok(fields)
    }

    fn run_trajectory(
        &mut self,
        job: &Queued,
        stream: &Stream,
        trajectory: &Trajectory,
        scale: f64,
    ) -> Result<Value, Failed> {
        let mut fields = self.stream(job, stream)?;
        let record = self.desk.record.take().unwrap_or_default();
        // Past the reference's end the goals run on for the end chain's delay.
        let lag_s = stream.duration_s() - trajectory.duration_s();
        let waypoints = waypoints(trajectory, &record, self.desk.started_s, lag_s);
        if let Value::Object(f) = &mut fields {
            f.insert("time_scale".into(), json!(scale));
            f.insert("trajectory_s".into(), json!(trajectory.duration_s()));
            f.insert("waypoints".into(), json!(waypoints));
            if let Some(s) = &stream.shaper {
                f.insert(
                    "shaper".into(),
                    json!({"type": stream.kind.map(|k| k.to_string()), "schedule": "along the path", "end_impulses": s.impulses(), "end_duration_s": s.duration()}),
                );
            }
        }
        Ok(fields)
    }

    /// Streams a motion's goals from the goal held and measures its residual (where its
    /// window is not 0 and the rig has an IMU): the fields of its `done`.
    fn stream(&mut self, job: &Queued, stream: &Stream) -> Result<Value, Failed> {
        self.arm.rig_mut().time_next_goal();
        self.desk.started_s = self.arm.rig().now();
        let mut heard = Heard {
            desk: &mut self.desk,
            phase: "streaming",
        };
        let made = self.arm.run_stream(stream, Start::Held, &mut heard);
        let made = made.map_err(|e| self.failed(e))?;
        let latency_ms = self
            .arm
            .rig()
            .first_goal()
            .map(|t| 1e3 * t.duration_since(job.at).as_secs_f64());
        if let Some(l) = latency_ms {
            self.desk.latencies_ms.push(l);
        }
        self.desk.goal = Some(stream.to.clone());
        let record = &made.record;
        let mut fields = json!({
            "from_deg": degrees(&stream.from),
            "to_deg": degrees(&stream.to),
            "latency_ms": latency_ms,
            "command_s": record.command_end_s - record.start_s,
        });
        if let Some(c) = self.arm.rig().control_stats() {
            set(&mut fields, "control", json!(c));
        }
        self.desk.window = None;
        if let Some((residual, _)) = &made.measured {
            let lossy = made.lossy();
            self.desk.window = (!lossy).then(|| made.record.residual_axes());
            set(
                &mut fields,
                "residual",
                serde_json::to_value(residual).unwrap_or_default(),
            );
        }
        self.desk.record = Some(made.record.samples);
        Ok(fields)
    }

    fn failed(&mut self, e: MoveError) -> Failed {
        match e {
            MoveError::Stopped => Failed::Stopped,
            MoveError::Rig(RigError::Interrupted { .. } | RigError::Stopped) => Failed::Stopped,
            MoveError::Rig(RigError::StoppedBy { .. }) => Failed::Stopped,
            e if e.is_bad_input() => refused(e),
            e => Failed::Fault(e.to_string()),
        }
    }

    /// Holds the arm, cancels what waits, tells every client and saves what was learned.
    fn shut_down(mut self) -> Outcome {
        let end = self.desk.end.clone().unwrap_or(End::Input);
        if let Some(goal) = self.desk.goal.clone() {
            let _ = self.arm.rig_mut().command(&goal);
        }
        self.desk.cancel_queue(&format!(
            "cancelled: the service is ending ({})",
            end.reason()
        ));
        // A stop heard as the service ends: the arm holds, as it asked.
        let held = self.desk.goal.clone();
        self.desk
            .answer_stops(None, held.as_deref(), self.arm.rig_mut().now());
        let failure = if self.desk.unsaved > 0 {
            self.desk.save_map().err()
        } else {
            None
        };
        let held = self.desk.goal.as_deref().map(degrees);
        let line = protocol::event(
            "shutdown",
            None,
            json!({"reason": end.reason(), "held_deg": held, "moves": self.desk.latencies_ms.len(),
                   "latency_ms_p50": median(&self.desk.latencies_ms),
                   "uptime_s": self.desk.began.elapsed().as_secs_f64(), "cpu_s": quell::sys::cpu_time_s().ok()}),
        );
        self.desk.broadcast(&line);
        self.desk.close_clients();
        Outcome {
            rig: self.arm.into_rig(),
            end,
            failure,
        }
    }
}

/// Why a motion did not finish.
enum Failed {
    /// Refused before anything moved: the `error` event's code and message.
    Refused(&'static str, String),
    /// Stopped (a stop request, its client gone, a signal): the arm holds where it was.
    Stopped,
    /// The rig failed under it.
    Fault(String),
}

fn refused(e: MoveError) -> Failed {
    let code = match &e {
        MoveError::BadStart(RigError::OutOfLimits { .. })
        | MoveError::BadTarget(RigError::OutOfLimits { .. }) => "limits",
        _ => "bad_request",
    };
    Failed::Refused(code, e.to_string())
}

fn trajectory_refused(e: TrajectoryError) -> Failed {
    let code = match &e {
        TrajectoryError::Goal {
            source: RigError::OutOfLimits { .. },
            ..
        }
        | TrajectoryError::PathOutside { .. }
        | TrajectoryError::TooFast { .. } => "limits",
        TrajectoryError::Shaping { .. } => "shaping",
        _ => "bad_request",
    };
    Failed::Refused(code, e.to_string())
}

/// A plan refused, as the service codes it.
fn plan_refused(e: PlanError) -> Failed {
    match e {
        PlanError::Move(e) => refused(e),
        PlanError::NoMap => no_map(),
        PlanError::Map(e) | PlanError::Modes(e) => {
            Failed::Refused("shaping", format!("the map: {e}"))
        }
    }
}

/// The desk hears a motion's samples (clients, stops, progress) and its phases.
struct Heard<'a> {
    desk: &'a mut Desk,
    phase: &'static str,
}

impl Observer for Heard<'_> {
    fn samples(&mut self, new: &[Sample]) -> bool {
        self.desk.during_phase(new, self.phase)
    }
    fn phase(&mut self, phase: Phase) {
        self.phase = desk_phase(phase);
    }
}

fn no_map() -> Failed {
    Failed::Refused(
        "no_map",
        "shaping needs a map: start the service with --map MAP.toml, or ask for \"shaper\": \"none\"".into(),
    )
}

/// A target's joint count, finiteness and limits, as a refusal.
fn check_target(joints: &[JointInfo], to_deg: &[f64]) -> Result<(), Failed> {
    let to: Vec<f64> = to_deg.iter().map(|d| d.to_radians()).collect();
    check_goal(joints, &to).map_err(|e| refused(MoveError::BadTarget(e)))
}

/// What the phase callback makes of a phase: its name for `progress`.
fn desk_phase(p: Phase) -> &'static str {
    match p {
        Phase::Settling => "settling",
        Phase::Streaming { .. } => "streaming",
        Phase::Arriving => "arriving",
        Phase::Measuring { .. } => "measuring",
        Phase::Watching { .. } => "watching",
    }
}

fn chain_report(
    s: &quell::schedule::Scheduled,
    kind: Option<ShaperType>,
    schedule: Schedule,
) -> Value {
    json!({
        "type": kind.map(|k| k.to_string()),
        "schedule": schedule.to_string(),
        "impulses": s.shaper.impulses(),
        "duration_s": s.shaper.duration(),
        "modes": s.modes,
        "learned_factors": s.learned_factors,
    })
}

/// How long after the reference the servos may still be on their way to a pose, s.
const TRACKING_S: f64 = 0.5;

/// How closely the arm passed each point of `trajectory` (the start left out): the least
/// joint error over the samples of `record` (started at rig time `started_s`) from the point
/// before's time to the point after's, the goals' `lag_s` behind the reference and the servos'
/// tracking after them. Each point looks at its own stretch of time only, so the report is
/// linear in the samples, however many points there are.
fn waypoints(trajectory: &Trajectory, record: &[Sample], started_s: f64, lag_s: f64) -> Vec<Value> {
    let points = trajectory.points();
    let at = |t_s: f64| record.partition_point(|s| s.t - started_s < t_s);
    points
        .iter()
        .zip(points.iter().skip(1))
        .enumerate()
        .map(|(i, (before, p))| {
            let after = points.get(i + 2).map_or(f64::INFINITY, |n| n.t_s);
            let window = record
                .get(at(before.t_s)..at(after + lag_s + TRACKING_S))
                .unwrap_or_default();
            let (err, at_s) = window
                .iter()
                .map(|s| {
                    let e = s
                        .joints
                        .iter()
                        .zip(&p.pos)
                        .map(|(q, g)| (q - g).abs())
                        .fold(0.0, f64::max);
                    (e, s.t - started_s)
                })
                .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
            json!({
                "t_s": p.t_s,
                "pos_deg": degrees(&p.pos),
                "closest_deg": err.to_degrees(),
                "closest_at_s": at_s,
            })
        })
        .collect()
}

/// Sets `key` of an event's fields (an object).
fn set(fields: &mut Value, key: &str, value: Value) {
    if let Value::Object(f) = fields {
        f.insert(key.into(), value);
    }
}

/// Rad to degrees, to a micro-degree.
fn degrees(v: &[f64]) -> Vec<f64> {
    v.iter()
        .map(|r| (r.to_degrees() * 1e6).round() / 1e6)
        .collect()
}

fn median(v: &[f64]) -> Option<f64> {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

impl Desk {
    /// Waits up to `limit` for what clients send, and handles all of it.
    fn wait(&mut self, limit: Duration) {
        match self.inbox.recv_timeout(limit) {
            Ok(first) => {
                self.handle(first);
                self.pump();
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                self.end.get_or_insert(End::Input);
            }
        }
    }

    /// Handles everything clients have sent so far.
    fn pump(&mut self) {
        while let Ok(inbound) = self.inbox.try_recv() {
            self.handle(inbound);
        }
    }

    /// The observer of a motion: each tick's samples; false stops it.
    fn during_phase(&mut self, new: &[Sample], phase: &'static str) -> bool {
        if let Some(s) = new.last() {
            self.last = Some(s.clone());
        }
        if let Some(r) = &mut self.running {
            if !phase.is_empty() {
                r.phase = phase;
            }
            if let Some(s) = new.last()
                && s.t >= r.next_progress_s
            {
                r.next_progress_s = s.t + PROGRESS_S;
                let line = protocol::event(
                    "progress",
                    r.id.as_ref(),
                    json!({"t_s": s.t - r.start_s, "phase": r.phase, "pose_deg": degrees(&s.joints)}),
                );
                let client = r.client;
                self.tell(client, line);
            }
        }
        self.pump();
        if !self.stops.is_empty() {
            // The move holds the arm as soon as this returns.
            let heard = (Instant::now(), self.last.as_ref().map_or(0.0, |s| s.t));
            for stop in &mut self.stops {
                stop.heard.get_or_insert(heard);
            }
            return false;
        }
        !(self.owner_gone || matches!(self.end, Some(End::Signal(_) | End::Output)))
    }

    fn handle(&mut self, inbound: Inbound) {
        match inbound {
            Inbound::Connected {
                client,
                outbox,
                writer,
            } => {
                self.clients.insert(client, outbox);
                self.writers.push(writer);
                let ready = self.ready(client).to_string();
                self.tell(client, ready);
            }
            Inbound::Closed { client } => {
                // Stdin's end leaves stdout open: it still hears how the service ends.
                if client != 0 {
                    self.clients.remove(&client);
                } else if self.cfg.stdin_ends {
                    self.end.get_or_insert(End::Input);
                }
                if self.owner == Some(client) {
                    self.owner_gone = self.running.as_ref().is_some_and(|r| r.client == client);
                    // Stdin's client still hears it; a socket's is gone (telling it is a no-op).
                    let (theirs, others) = std::mem::take(&mut self.queue)
                        .into_iter()
                        .partition::<VecDeque<Queued>, _>(|j| j.client == client);
                    self.queue = others;
                    for job in theirs {
                        let why = "cancelled: its client's input ended";
                        self.tell(client, protocol::error(job.id.as_ref(), "cancelled", why));
                    }
                    self.owner = None;
                }
            }
            Inbound::Line { client, line, at } => {
                let parsed = line
                    .map_err(|message| protocol::Refusal {
                        id: None,
                        code: "bad_json",
                        message,
                    })
                    .and_then(|l| protocol::parse(&l));
                match parsed {
                    Err(r) => self.tell(client, protocol::error(r.id.as_ref(), r.code, &r.message)),
                    Ok((id, ask)) => self.request(client, id, ask, at),
                }
            }
        }
    }

    fn request(&mut self, client: usize, id: Option<Value>, ask: Ask, at: Instant) {
        match ask {
            Ask::Stop => {
                self.stops.push(StopAsked {
                    client,
                    id,
                    at,
                    heard: None,
                    waiting: self.queue.len(),
                });
            }
            Ask::Status => {
                let status = self.status();
                self.tell(client, protocol::event("status", id.as_ref(), status));
            }
            Ask::Shaping(on) => {
                let answer = if on && self.cfg.map.is_none() {
                    protocol::error(
                        id.as_ref(),
                        "no_map",
                        "shaping needs a map: start the service with --map MAP.toml",
                    )
                } else {
                    self.shaping = on;
                    // The motions waiting are made again when their turn comes, as it says.
                    for job in &mut self.queue {
                        job.plan = None;
                    }
                    protocol::event(
                        "done",
                        id.as_ref(),
                        json!({"kind": "shaping", "shaping": if on {"on"} else {"off"}}),
                    )
                };
                self.tell(client, answer);
            }
            ask => {
                // Everything that can refuse it is checked before it is accepted: its goals
                // are made from where the motions before it leave the arm.
                let plan = match self.admit(client, &ask) {
                    Ok(plan) => plan,
                    Err((code, why)) => {
                        return self.tell(client, protocol::error(id.as_ref(), code, &why));
                    }
                };
                let ahead = self.queue.len() + usize::from(self.running.is_some());
                self.tell(
                    client,
                    protocol::event(
                        "accepted",
                        id.as_ref(),
                        json!({"kind": ask.kind(), "ahead": ahead}),
                    ),
                );
                self.owner = Some(client);
                self.queue.push_back(Queued {
                    client,
                    id,
                    ask,
                    at,
                    plan: plan.filter(|_| ahead == 0),
                });
            }
        }
    }

    fn ready(&self, client: usize) -> Value {
        let joints: Vec<Value> = self
            .joints
            .iter()
            .map(|j| {
                json!({"name": j.name, "min_deg": j.min_rad.to_degrees(), "max_deg": j.max_rad.to_degrees(),
                       "home_deg": j.home_rad.to_degrees(), "speed_dps": j.speed_rad_s.to_degrees()})
            })
            .collect();
        json!({
            "event": "ready",
            "client": client,
            "version": env!("CARGO_PKG_VERSION"),
            "rig": self.rig_name,
            "profile": self.cfg.profile.name,
            "pace": match self.cfg.pace { Pace::RealTime => "real", Pace::AsFastAsPossible => "fast" },
            "joints": joints,
            "control_rate_hz": self.cfg.profile.control.rate_hz,
            "imu_rate_hz": self.imu_rate_hz,
            "map": self.cfg.map_path.as_ref().map(|p| p.display().to_string()),
            "shaping": if self.shaping { "on" } else { "off" },
            "shaper": self.cfg.profile.shaping.kind.to_string(),
            "learning": self.cfg.learn_every.is_some(),
            "socket": self.cfg.socket.as_ref().map(|p| p.display().to_string()),
        })
    }

    fn status(&self) -> Value {
        json!({
            "t_s": self.last.as_ref().map(|s| s.t),
            "pose_deg": self.last.as_ref().map(|s| degrees(&s.joints)),
            "goal_deg": self.goal.as_deref().map(degrees),
            "busy": self.running.is_some(),
            "running": self.running.as_ref().map(|r| json!({"client": r.client, "id": r.id, "phase": r.phase})),
            "queued": self.queue.len(),
            "owner": self.owner,
            "map": self.cfg.map_path.as_ref().map(|p| p.display().to_string()),
            "shaping": if self.shaping { "on" } else { "off" },
            "learning": self.cfg.learn_every.map(|every| json!({
                "moves": self.cfg.map.as_ref().map_or(0, |m| m.learned.moves),
                "unsaved": self.unsaved,
                "save_every": every,
            })),
            "fault": self.fault,
            "imu": self.imu,
            "control": self.control,
            "motions": self.latencies_ms.len(),
            "latency_ms_p50": median(&self.latencies_ms),
            "uptime_s": self.began.elapsed().as_secs_f64(),
            "cpu_s": quell::sys::cpu_time_s().ok(),
        })
    }

    fn tell(&mut self, client: usize, line: String) {
        let Some(outbox) = self.clients.get(&client) else {
            return;
        };
        match outbox.send(line) {
            Sent::Queued => {}
            Sent::Gone => {
                self.clients.remove(&client);
            }
            Sent::Overflow { queued } => self.overflowed(client, queued),
        }
    }

    /// A client that does not read what it is told: dropped (told why, if it can still be),
    /// its requests no longer heard; stdout ends the service, which holds the arm.
    fn overflowed(&mut self, client: usize, queued: usize) {
        let Some(outbox) = self.clients.remove(&client) else {
            return;
        };
        let mib = queued as f64 / f64::from(1u32 << 20);
        if client == 0 {
            eprintln!(
                "quell serve: stdout is not read ({mib:.1} MiB of events wait): the service \
                 stops and holds the arm"
            );
            self.end.get_or_insert(End::Output);
            return;
        }
        eprintln!(
            "quell serve: client {client} does not read its events ({mib:.1} MiB wait): \
             dropped"
        );
        outbox.drop_with(protocol::error(
            None,
            "slow_client",
            &format!(
                "{mib:.1} MiB of events waited for this connection to read them (at most {} \
                 MiB): the service closed it",
                super::clients::OUTBOX_BYTES >> 20
            ),
        ));
    }

    fn broadcast(&mut self, line: &str) {
        let clients: Vec<usize> = self.clients.keys().copied().collect();
        for c in clients {
            self.tell(c, line.to_string());
        }
    }

    /// A rig fault: told to every client, and no motion is taken after it.
    fn fault(&mut self, why: &str) {
        if self.fault.is_none() {
            self.broadcast(&protocol::error(None, "fault", why));
        }
        self.fault = Some(why.to_string());
    }

    /// Tells every stop asked that the arm holds `held` (rad), the motion `interrupted`
    /// stopped (`None`: nothing ran).
    fn answer_stops(&mut self, interrupted: Option<Value>, held: Option<&[f64]>, now_s: f64) {
        for stop in std::mem::take(&mut self.stops) {
            let mut fields = stop.timing(now_s);
            set(&mut fields, "interrupted", json!(interrupted));
            set(&mut fields, "held_deg", json!(held.map(degrees)));
            self.tell(
                stop.client,
                protocol::event("stopped", stop.id.as_ref(), fields),
            );
        }
    }

    /// Cancels the motions that waited when the stops were read (those sent after a stop
    /// still run).
    fn cancel_stopped(&mut self) {
        let waiting = self.stops.iter().map(|s| s.waiting).max().unwrap_or(0);
        let cancelled: Vec<Queued> = self.queue.drain(..waiting.min(self.queue.len())).collect();
        for job in cancelled {
            self.tell(
                job.client,
                protocol::error(job.id.as_ref(), "cancelled", "cancelled by a stop"),
            );
        }
        if self.queue.is_empty() {
            self.owner = None;
        }
    }

    fn cancel_queue(&mut self, why: &str) {
        for job in std::mem::take(&mut self.queue) {
            self.tell(
                job.client,
                protocol::error(job.id.as_ref(), "cancelled", why),
            );
        }
        self.owner = None;
    }

    fn save_map(&mut self) -> Result<(), anyhow::Error> {
        let (Some(map), Some(path)) = (&self.cfg.map, &self.cfg.map_path) else {
            return Ok(());
        };
        match quell::method::learn::save(map, path) {
            Ok(()) => {
                self.unsaved = 0;
                Ok(())
            }
            Err(e) => {
                let e = anyhow::Error::from(e);
                self.broadcast(&protocol::error(None, "save", &crate::cli::chained(&e)));
                Err(e)
            }
        }
    }

    /// Closes every client's events: their threads write what is left (for a second at
    /// most: a client that stopped reading is left behind).
    fn close_clients(&mut self) {
        self.clients.clear();
        let deadline = Instant::now() + Duration::from_secs(1);
        for w in std::mem::take(&mut self.writers) {
            while !w.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }
}
