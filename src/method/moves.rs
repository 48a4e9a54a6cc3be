//! One move, the paper's way: settle at the start pose, step to the target through a shaper
//! chain (or raw), wait for the command to end, and record the residual window.
//!
//! The command ends when the shaped goal has reached the target (the shaper's delay) *and* the
//! servos have arrived there: a full-speed step still travels for a while after its goal jumps,
//! and that travel is motion, not residual vibration. The residual window starts then.

use thiserror::Error;

use crate::analysis::{AnalysisConfig, Analyzer, AxisChoice, Mode, WindowAnalysis};
use crate::recording::RecordEvent;
use crate::rig::imu::WindowQuality;
use crate::rig::{Rig, RigError, Sample, check_goal};
use crate::shaping::{Shaper, StreamingShaper};

pub use crate::analysis::MAX_WINDOW_S;

/// Samples recorded at the start pose before the step: the step starts this long after the
/// move's `MoveStart` event.
pub const LEAD_IN_S: f64 = 0.2;
/// The servos have arrived when every measured joint is this close to its goal (rad): a bit
/// over two encoder counts.
const ARRIVAL_TOLERANCE_RAD: f64 = 0.2 * std::f64::consts::PI / 180.0;
/// Longest wait for the servos to arrive, s.
const ARRIVAL_TIMEOUT_S: f64 = 20.0;
/// Goal streaming rates, Hz: servo buses take goals at a few kHz at most, and below 1 Hz a
/// step is not streamed at all.
pub(crate) const MIN_CONTROL_RATE_HZ: f64 = 1.0;
pub(crate) const MAX_CONTROL_RATE_HZ: f64 = 10_000.0;
/// Longest command a goal stream holds, s (a move's profile, a trajectory, stretched or not).
pub const MAX_STREAM_S: f64 = 600.0;
/// Most goals a stream holds: 600 s at 2 kHz (about 70 MB for two joints). A stream is built
/// whole before its first goal is sent, so that every goal is checked first; this bounds it.
pub const MAX_STREAM_TICKS: usize = 1_200_000;
/// Longest wait past the residual window's end for a live IMU's last samples, s: longer than
/// the hardware rig's silence limit (1 s), which fails a bridge that stopped first.
const LATE_SAMPLES_S: f64 = 2.0;
/// Longest watch past the residual window for a settling time the window could not tell, s:
/// a raw full-speed step's slowest band crossing on the simulated arm is under 30 s.
pub const MAX_WATCH_S: f64 = 30.0;
/// The watch analyses a new window every this many seconds.
pub(crate) const WATCH_STEP_S: f64 = 2.0;

/// What to do.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveSpec {
    /// Start and target joint angles, rad.
    pub from: Vec<f64>,
    pub to: Vec<f64>,
    /// The chain the step goes through; `None` for a raw step.
    pub shaper: Option<Shaper>,
    /// Length of the residual window, s.
    pub window_s: f64,
    /// Rate at which goals are streamed, Hz.
    pub control_rate_hz: f64,
    /// Velocity and acceleration limits (a trapezoidal profile); `None`: a full-speed step
    /// (shaped, a ramp at the joints' full speed: [`crate::method::motion::Motion::of_move`]).
    pub limits: Option<crate::method::motion::Limits>,
}

/// What happened.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveRecord {
    /// Rig time of the step, s.
    pub start_s: f64,
    /// Rig time the command ended (shaper delay and servo travel included), s.
    pub command_end_s: f64,
    /// Every sample from the lead-in to the end of the residual window.
    pub samples: Vec<Sample>,
}

impl MoveSpec {
    /// Checks the move's quantities against their bounds (the window, 0 where it is not
    /// measured; the control rate; the chain's delay at that rate); [`execute`] does so
    /// before the rig moves.
    pub fn check(&self) -> Result<(), MoveError> {
        if self.window_s != 0.0 {
            check_window(self.window_s)?;
        }
        check_control_rate(self.control_rate_hz)?;
        if let Some(shaper) = &self.shaper {
            StreamingShaper::new(shaper, 1.0 / self.control_rate_hz)
                .map_err(|e| MoveError::BadSpec(format!("shaper: {e}")))?;
        }
        Ok(())
    }
}

/// Checks a residual window length, s.
pub fn check_window(window_s: f64) -> Result<(), MoveError> {
    crate::analysis::check_window(window_s).map_err(MoveError::BadSpec)
}

/// Checks a goal streaming rate, Hz.
pub(crate) fn check_control_rate(rate_hz: f64) -> Result<(), MoveError> {
    if (MIN_CONTROL_RATE_HZ..=MAX_CONTROL_RATE_HZ).contains(&rate_hz) {
        Ok(())
    } else {
        Err(MoveError::BadSpec(format!(
            "the control rate must be within {MIN_CONTROL_RATE_HZ}–{MAX_CONTROL_RATE_HZ} Hz, got \
             {} Hz",
            crate::shaping::show(rate_hz)
        )))
    }
}

impl MoveRecord {
    /// The samples of the residual window.
    pub fn residual(&self) -> &[Sample] {
        self.residual_after(0.0)
    }

    /// The residual window's IMU x, y and z accelerations.
    pub fn residual_axes(&self) -> [Vec<f64>; 3] {
        accel_axes(self.residual())
    }

    /// The residual window's samples from `skip_s` after the command ended.
    pub(crate) fn residual_after(&self, skip_s: f64) -> &[Sample] {
        let first = self
            .samples
            .partition_point(|s| s.t < self.command_end_s + skip_s);
        self.samples.get(first..).unwrap_or_default()
    }
}

#[derive(Debug, Clone, Error, PartialEq)]
pub enum MoveError {
    #[error("start pose: {0}")]
    BadStart(RigError),
    /// A survey node whose approach step does not fit inside the joint limits.
    #[error(
        "start pose: no room for a {approach_deg}° step into {node_deg:?} within the joint limits"
    )]
    NoRoom {
        approach_deg: f64,
        node_deg: Vec<f64>,
    },
    #[error("target: {0}")]
    BadTarget(RigError),
    #[error(transparent)]
    Rig(#[from] RigError),
    #[error("the servos did not reach the target within {0} s")]
    NoArrival(f64),
    #[error("stopped")]
    Stopped,
    /// The IMU's samples stopped short of the residual window's end (a live stream).
    #[error(
        "the IMU's samples stopped {short_s:.2} s before the residual window's end and did not \
         come within {waited_s} s: the window was not measured"
    )]
    ImuShort { short_s: f64, waited_s: f64 },
    #[error("this rig has no IMU ([imu] kind = \"none\"): surveys and refinement measure with it")]
    NoImu,
    /// A quantity of the move or survey outside its bounds.
    #[error("{0}")]
    BadSpec(String),
    /// The survey's nodes did not make a map.
    #[error(transparent)]
    Map(#[from] crate::map::BuildError),
}

impl MoveError {
    /// A rig's gentle approach that did not arrive: stopped (by its observer), or the rig's
    /// failure.
    pub(crate) fn of_settling(e: RigError) -> Self {
        match e {
            RigError::Stopped => MoveError::Stopped,
            e => MoveError::Rig(e),
        }
    }

    /// Whether the request itself was wrong (as opposed to the rig failing).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            MoveError::BadStart(_)
                | MoveError::NoRoom { .. }
                | MoveError::BadTarget(_)
                | MoveError::NoImu
                | MoveError::BadSpec(_)
        )
    }
}

/// Runs one move on `rig`.
pub fn execute(rig: &mut dyn Rig, spec: &MoveSpec) -> Result<MoveRecord, MoveError> {
    execute_phased(rig, spec, &mut Unwatched)
}

/// A phase of a move, told as it begins (for progress: the library never prints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Settling at the start pose.
    Settling,
    /// Streaming the (shaped) step: `duration_s` of goals.
    Streaming { duration_s: f64 },
    /// Waiting for the servos to arrive at the target.
    Arriving,
    /// Measuring the residual window of `window_s`.
    Measuring { window_s: f64 },
    /// Watching the arm past the window, at most `max_s`, for a settling time the window could
    /// not tell.
    Watching { max_s: f64 },
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Phase::Settling => write!(f, "settling at the start pose"),
            Phase::Streaming { duration_s } => {
                write!(f, "streaming the step: {duration_s:.3} s of goals")
            }
            Phase::Arriving => write!(f, "waiting for arrival"),
            Phase::Measuring { window_s } => {
                write!(f, "measuring the residual window: {window_s:.1} s")
            }
            Phase::Watching { max_s } => write!(
                f,
                "watching it settle, up to {max_s:.0} s more (a mode did not decay in the window)"
            ),
        }
    }
}

/// What a move tells whoever runs it (a front end, a survey): the samples as they come, which
/// can stop it, and each phase as it begins.
pub trait Observer {
    /// The samples new since the last call; `false` stops the move, the arm holding where it
    /// is (a stop request, a client gone, a signal).
    fn samples(&mut self, new: &[Sample]) -> bool;
    /// A phase of the move begins.
    fn phase(&mut self, _phase: Phase) {}
}

/// An observer of samples alone, from a closure.
pub struct Samples<F>(pub F);

impl<F: FnMut(&[Sample]) -> bool> Observer for Samples<F> {
    fn samples(&mut self, new: &[Sample]) -> bool {
        (self.0)(new)
    }
}

/// An observer from two closures: of samples, and of phases.
pub struct Phased<F, P>(pub F, pub P);

impl<F: FnMut(&[Sample]) -> bool, P: FnMut(Phase)> Observer for Phased<F, P> {
    fn samples(&mut self, new: &[Sample]) -> bool {
        (self.0)(new)
    }
    fn phase(&mut self, phase: Phase) {
        (self.1)(phase)
    }
}

/// No one watching: the move runs to its end.
pub struct Unwatched;

impl Observer for Unwatched {
    fn samples(&mut self, _new: &[Sample]) -> bool {
        true
    }
}

/// Runs one move, showing `observer` the new samples after every step of rig time (the move
/// stops, holding where the arm is, as soon as it says so) and each phase as it begins.
pub(crate) fn execute_phased(
    rig: &mut dyn Rig,
    spec: &MoveSpec,
    observer: &mut dyn Observer,
) -> Result<MoveRecord, MoveError> {
    check_goal(rig.joints(), &spec.from).map_err(MoveError::BadStart)?;
    check_goal(rig.joints(), &spec.to).map_err(MoveError::BadTarget)?;
    spec.check()?;
    let stream = Stream::of_move(spec, rig.joints())?;
    run_settled(rig, &stream, observer)
}

/// Settles at the stream's start by the rig's gentle approach, rests there for [`LEAD_IN_S`]
/// (a move that stands alone: `quell move`, the workbench, the survey's steps), then streams it.
pub(crate) fn run_settled(
    rig: &mut dyn Rig,
    stream: &Stream,
    observer: &mut dyn Observer,
) -> Result<MoveRecord, MoveError> {
    observer.phase(Phase::Settling);
    rig.settle_at(&stream.from, &mut |new| observer.samples(new))
        .map_err(MoveError::of_settling)?;
    let mut samples = Vec::new();
    rig.command(&stream.from)?;
    note_start(rig, stream);
    let start_s = rig.now() + LEAD_IN_S;
    step(rig, start_s, &mut samples, observer)?;
    run_stream(rig, stream, start_s, samples, observer)
}

/// The goals of a move's command, one per control tick from its step, the last of them the
/// target: a shaped step or profile ([`Stream::of_move`]), or a trajectory shaped along its
/// path ([`crate::method::trajectory`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Stream {
    pub from: Vec<f64>,
    pub to: Vec<f64>,
    /// Rad, one per joint, a tick apart.
    pub goals: Vec<Vec<f64>>,
    /// The tick, s.
    pub dt: f64,
    /// The chain the command went through, for the recording (`None`: raw; for a trajectory,
    /// the chain at its end).
    pub shaper: Option<Shaper>,
    /// Length of the residual window after the command ends, s (0: not measured).
    pub window_s: f64,
    /// The shaper type the chain was designed as, for the recording (`None`: raw, or not
    /// told).
    pub kind: Option<crate::schedule::ShaperType>,
}

impl Stream {
    /// This stream, its chain told as designed by `kind`.
    pub fn typed(self, kind: Option<crate::schedule::ShaperType>) -> Self {
        Self { kind, ..self }
    }

    /// The shaped step (or profile) of `spec`, streamed until every impulse has arrived.
    pub fn of_move(spec: &MoveSpec, joints: &[crate::rig::JointInfo]) -> Result<Self, MoveError> {
        // The window is the caller's to check (0: not measured); the rate is checked here.
        check_control_rate(spec.control_rate_hz)?;
        let dt = 1.0 / spec.control_rate_hz;
        let shaper = spec.shaper.clone().unwrap_or_else(Shaper::identity);
        let mut filters: Vec<StreamingShaper> = spec
            .from
            .iter()
            .map(|&x| {
                let mut f = StreamingShaper::new(&shaper, dt)
                    .map_err(|e| MoveError::BadSpec(format!("shaper: {e}")))?;
                f.reset(x);
                Ok(f)
            })
            .collect::<Result<_, MoveError>>()?;
        let motion = crate::method::motion::Motion::of_move(
            &spec.from,
            &spec.to,
            spec.limits,
            shaper.impulses().len() > 1,
            joints,
        );
        let latency = filters.first().map_or(0, StreamingShaper::latency_samples);
        let ticks = latency + stream_ticks(motion.duration_s(), dt)? + 1;
        let goals = (0..ticks)
            .map(|k| {
                let along = motion.fraction(k as f64 * dt);
                filters
                    .iter_mut()
                    .zip(spec.from.iter().zip(&spec.to))
                    .map(|(f, (&from, &to))| f.push(from + along * (to - from)))
                    .collect()
            })
            .collect();
        Ok(Self {
            from: spec.from.clone(),
            to: spec.to.clone(),
            goals,
            dt,
            shaper: spec.shaper.clone(),
            window_s: spec.window_s,
            kind: None,
        })
    }

    /// How long the goals run, s.
    pub fn duration_s(&self) -> f64 {
        self.goals.len() as f64 * self.dt
    }

    /// Checks every goal (and the target) against the joints before anything is sent.
    pub fn check(&self, joints: &[crate::rig::JointInfo]) -> Result<(), MoveError> {
        check_goal(joints, &self.from).map_err(MoveError::BadStart)?;
        check_goal(joints, &self.to).map_err(MoveError::BadTarget)?;
        self.goals
            .iter()
            .try_for_each(|g| check_goal(joints, g))
            .map_err(MoveError::BadTarget)
    }
}

/// How many ticks of `dt` a command of `duration_s` streams, refused past [`MAX_STREAM_S`] or
/// [`MAX_STREAM_TICKS`] (a profile so slow it would never end, or one whose time overflows).
pub fn stream_ticks(duration_s: f64, dt: f64) -> Result<usize, MoveError> {
    if !(0.0..=MAX_STREAM_S).contains(&duration_s) {
        return Err(MoveError::BadSpec(format!(
            "the command would last {} s: at most {MAX_STREAM_S} s (raise the speed limits)",
            crate::shaping::show(duration_s)
        )));
    }
    let ticks = (duration_s / dt).ceil();
    if ticks > MAX_STREAM_TICKS as f64 {
        return Err(MoveError::BadSpec(format!(
            "the command would stream {ticks} goals ({} s at {} Hz): at most {MAX_STREAM_TICKS}",
            crate::shaping::show(duration_s),
            crate::shaping::show(1.0 / dt)
        )));
    }
    Ok(ticks as usize)
}

/// Lets rig time run to `until`, shows the observer the new samples, and holds where the arm
/// is when it says stop.
pub(crate) fn step(
    rig: &mut dyn Rig,
    until: f64,
    samples: &mut Vec<Sample>,
    observer: &mut dyn Observer,
) -> Result<(), MoveError> {
    let seen = samples.len();
    rig.advance(until, samples)?;
    if observer.samples(samples.get(seen..).unwrap_or_default()) {
        Ok(())
    } else {
        let hold: Vec<f64> = samples.last().map_or_else(Vec::new, |s| s.joints.clone());
        if !hold.is_empty() {
            rig.command(&hold)?;
        }
        Err(MoveError::Stopped)
    }
}

/// Tells a recording the move starts now.
pub(crate) fn note_start(rig: &mut dyn Rig, stream: &Stream) {
    rig.note(&RecordEvent::MoveStart {
        t: rig.now(),
        from_deg: degrees(&stream.from),
        to_deg: degrees(&stream.to),
        shaper: stream.shaper.as_ref().map(|s| s.impulses().to_vec()),
        shaper_type: stream.kind.map(|k| k.to_string()),
    });
}

/// Poses as the user gave them: degrees to a micro-degree (60° → rad → deg is 59.99…).
fn degrees(v: &[f64]) -> Vec<f64> {
    v.iter()
        .map(|r| (r.to_degrees() * 1e6).round() / 1e6)
        .collect()
}

/// Streams `stream`'s goals from `start_s`, one a tick, then holds the target, waits for the
/// servos to arrive and records the residual window.
pub(crate) fn run_stream(
    rig: &mut dyn Rig,
    stream: &Stream,
    start_s: f64,
    mut samples: Vec<Sample>,
    observer: &mut dyn Observer,
) -> Result<MoveRecord, MoveError> {
    let dt = stream.dt;
    observer.phase(Phase::Streaming {
        duration_s: stream.duration_s(),
    });
    for (k, goal) in stream.goals.iter().enumerate() {
        rig.command(goal)?;
        step(rig, start_s + (k + 1) as f64 * dt, &mut samples, observer)?;
    }
    rig.command(&stream.to)?;
    observer.phase(Phase::Arriving);
    let mut t = start_s + stream.duration_s();
    let arrived = |s: &Sample| {
        s.joints
            .iter()
            .zip(&stream.to)
            .all(|(j, g)| (j - g).abs() <= ARRIVAL_TOLERANCE_RAD)
    };
    while !samples.last().is_some_and(arrived) {
        if t - start_s - stream.duration_s() > ARRIVAL_TIMEOUT_S {
            return Err(MoveError::NoArrival(ARRIVAL_TIMEOUT_S));
        }
        t += dt;
        step(rig, t, &mut samples, observer)?;
    }
    let command_end_s = samples.last().map_or(t, |s| s.t);
    // The residual window, a tick at a time so that a stop is heard at the next tick.
    let end = command_end_s + stream.window_s;
    if stream.window_s > 0.0 {
        observer.phase(Phase::Measuring {
            window_s: stream.window_s,
        });
    }
    let mut t = command_end_s;
    while t < end {
        t = (t + dt).min(end);
        step(rig, t, &mut samples, observer)?;
    }
    // A live IMU's samples arrive after their time (the bridge's transport): the window is
    // whole once they have reached its end. One that stopped fails the rig (no reading for a
    // second); a window never measures short without a word.
    if stream.window_s > 0.0 && rig.has_imu() {
        let late_until = end + LATE_SAMPLES_S;
        while samples.last().is_some_and(|s| s.t < end - 2.0 * dt) {
            if t >= late_until {
                let last = samples.last().map_or(command_end_s, |s| s.t);
                return Err(MoveError::ImuShort {
                    short_s: end - last,
                    waited_s: LATE_SAMPLES_S,
                });
            }
            t += dt;
            step(rig, t, &mut samples, observer)?;
        }
    }
    rig.note(&RecordEvent::MoveEnd {
        t: command_end_s,
        to_deg: degrees(&stream.to),
        command_end_s,
        window_s: stream.window_s,
    });
    Ok(MoveRecord {
        start_s,
        command_end_s,
        samples,
    })
}

/// Streams `stream` from where the rig holds now, at once: no settling first and no lead-in
/// (the service's moves, whose arm stands where its last goal left it). Every goal is checked
/// before the first is sent.
pub(crate) fn run_from_here(
    rig: &mut dyn Rig,
    stream: &Stream,
    observer: &mut dyn Observer,
) -> Result<MoveRecord, MoveError> {
    stream.check(rig.joints())?;
    note_start(rig, stream);
    let start_s = rig.now();
    run_stream(rig, stream, start_s, Vec::new(), observer)
}

/// What a move leaves ringing in its residual window (README, `quell move`): the tip's
/// peak-to-peak amplitude (the larger in-plane component), how soon the tip settles, and the
/// modes in the window.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Residual {
    pub window_s: f64,
    /// Peak-to-peak of the tip position (the larger in-plane component), mm; `None` without a
    /// truth channel.
    pub tip_p2p_mm: Option<f64>,
    /// The same from the IMU alone (see [`crate::analysis::displacement`]), mm; `None` when the
    /// window holds no mode to estimate it by.
    pub imu_tip_p2p_mm: Option<f64>,
    /// From the command's start until the tip stays within ±`settle_band_mm` of rest, by the
    /// IMU estimate, s; `None` when it cannot be told (no modes, a mode of unknown damping).
    pub settle_s: Option<f64>,
    /// Whether `settle_s` lies past the window's end, extrapolated from the modes' decay.
    pub settle_extrapolated: bool,
    /// How long past the residual window the arm was watched for `settle_s`, s, where the
    /// window could not tell it (a mode that did not decay in it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub settle_watched_s: Option<f64>,
    /// The same by the truth channel, s; `None` without one, or when the tip was still outside
    /// the band near the window's end.
    pub settle_truth_s: Option<f64>,
    /// The band the settling times are taken in, mm.
    pub settle_band_mm: f64,
    /// Peak-to-peak of the IMU (the largest axis), m/s².
    pub imu_p2p_mps2: f64,
    pub modes: Vec<Mode>,
    /// Why the window could not be analysed (a stuck sensor, a window too short), if so.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub analysis_error: Option<String>,
    /// `"ok"`, or `"lossy: 2.5 % dropped"` when more than 1 % of the window's IMU samples
    /// never arrived (filled in); `None` where the rig cannot lose samples.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality: Option<WindowQuality>,
}

/// The IMU's x, y and z accelerations of `samples`, an axis each.
pub(crate) fn accel_axes(samples: &[Sample]) -> [Vec<f64>; 3] {
    let mut axes: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(samples.len()));
    for s in samples {
        for (axis, a) in axes.iter_mut().zip(s.accel) {
            axis.push(a);
        }
    }
    axes
}

/// Peak-to-peak of one coordinate over samples.
fn p2p(values: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if hi >= lo { hi - lo } else { 0.0 }
}

/// The axis of a window of IMU axes that moves most, peak to peak (0 for empty ones).
pub fn liveliest_axis(axes: &[Vec<f64>; 3]) -> usize {
    (0..3)
        .max_by(|&a, &b| {
            let [x, y] = [a, b].map(|k| axes.get(k).map_or(0.0, |v| p2p(v.iter().copied())));
            x.total_cmp(&y)
        })
        .unwrap_or(0)
}

/// Peak-to-peak of the true tip position over samples (the larger in-plane component), mm;
/// `None` without a truth channel (or without samples).
pub fn tip_p2p_mm(window: &[Sample]) -> Option<f64> {
    if window.is_empty() || window.iter().any(|s| s.tip.is_none()) {
        return None;
    }
    let component =
        |c: fn(&[f64; 2]) -> f64| p2p(window.iter().filter_map(|s| s.tip.as_ref().map(c)));
    Some(1e3 * component(|p| p[0]).max(component(|p| p[1])))
}

/// The tip's rest is taken as its mean over this last stretch of the window, s ...
const TRUTH_REST_S: f64 = 1.0;
/// ... and a tip still outside the band this close to the window's end has not settled, s.
const TRUTH_UNSETTLED_S: f64 = 0.5;

/// From `start_s` until the true tip stays within ±`band_mm` of its rest, s: `samples` run from
/// the command's start to the window's end. `None` without truth, or when the tip was still
/// outside the band in the window's last half second.
pub(crate) fn truth_settle_s(samples: &[Sample], start_s: f64, band_mm: f64) -> Option<f64> {
    let tips: Vec<(f64, [f64; 2])> = samples
        .iter()
        .map(|s| s.tip.map(|p| (s.t, p)))
        .collect::<Option<_>>()?;
    let &(end, _) = tips.last()?;
    let tail: Vec<[f64; 2]> = tips
        .iter()
        .filter(|(t, _)| *t >= end - TRUTH_REST_S)
        .map(|(_, p)| *p)
        .collect();
    let mean = |c: fn(&[f64; 2]) -> f64| tail.iter().map(c).sum::<f64>() / tail.len() as f64;
    let rest = [mean(|p| p[0]), mean(|p| p[1])];
    let band = band_mm / 1e3;
    let outside = |p: &[f64; 2]| (p[0] - rest[0]).abs() > band || (p[1] - rest[1]).abs() > band;
    match tips.iter().rposition(|(_, p)| outside(p)) {
        None => Some(0.0),
        Some(i)
            if tips
                .get(i)
                .is_some_and(|(t, _)| *t > end - TRUTH_UNSETTLED_S) =>
        {
            None
        }
        Some(i) => Some(tips.get(i + 1).map_or(end, |(t, _)| *t) - start_s),
    }
}

/// Measures the residual window of a move, from `skip_s` after the command ended; `analysis`
/// finds its modes (none when the window is too short for the analysis band).
pub fn measure(
    record: &MoveRecord,
    skip_s: f64,
    sample_rate_hz: f64,
    analysis: &AnalysisConfig,
) -> Residual {
    measure_analysed(record, skip_s, sample_rate_hz, analysis).0
}

/// [`measure`], also returning the window's analysis (its spectrum) where it could run.
pub(crate) fn measure_analysed(
    record: &MoveRecord,
    skip_s: f64,
    sample_rate_hz: f64,
    analysis: &AnalysisConfig,
) -> (Residual, Option<WindowAnalysis>) {
    let window = record.residual_after(skip_s);
    let first = record.samples.partition_point(|s| s.t < record.start_s);
    let lead_s = window.first().map_or(0.0, |s| s.t - record.start_s);
    let (mut residual, analysed) = measure_window_after(window, lead_s, sample_rate_hz, analysis);
    residual.settle_truth_s = truth_settle_s(
        record.samples.get(first..).unwrap_or_default(),
        record.start_s,
        analysis.settle_band_mm,
    );
    (residual, analysed)
}

/// [`measure`] on a window of samples, also returning the window's analysis (its spectrum)
/// where the analysis could run; settling times count from the window's start.
pub(crate) fn measure_window(
    window: &[Sample],
    sample_rate_hz: f64,
    analysis: &AnalysisConfig,
) -> (Residual, Option<WindowAnalysis>) {
    let (mut residual, analysed) = measure_window_after(window, 0.0, sample_rate_hz, analysis);
    residual.settle_truth_s = window
        .first()
        .and_then(|f| truth_settle_s(window, f.t, analysis.settle_band_mm));
    (residual, analysed)
}

/// A move made and measured as every command reports it.
#[derive(Debug, Clone)]
pub struct Measured {
    pub record: MoveRecord,
    pub residual: Residual,
    /// The window's analysis (its spectrum), where it could run.
    pub analysis: Option<WindowAnalysis>,
}

/// [`execute_phased`], then the residual ([`measure_analysed`], with the window's IMU quality
/// where the rig can lose samples); where the window could not tell the settling time (a mode
/// that did not decay in it, as the internal resonance of a raw step to pose C holds), the arm
/// is watched past it (see [`settle_in_watch`]) and the watch noted in the recording. A stop
/// during the watch ends the watch, not the move.
pub fn execute_measured(
    rig: &mut dyn Rig,
    spec: &MoveSpec,
    analysis: &AnalysisConfig,
    observer: &mut dyn Observer,
) -> Result<Measured, MoveError> {
    let record = execute_phased(rig, spec, observer)?;
    measure_watched(rig, record, spec.window_s, analysis, observer)
}

/// A move's residual once it is made ([`execute_measured`] after [`execute_phased`], and the
/// [`crate::method::rig_loop::RigLoop`] after either start): its window measured, watched past
/// it where needed.
pub(crate) fn measure_watched(
    rig: &mut dyn Rig,
    record: MoveRecord,
    window_s: f64,
    analysis: &AnalysisConfig,
    observer: &mut dyn Observer,
) -> Result<Measured, MoveError> {
    let fs = rig.sample_rate_hz();
    let (mut residual, analysed) = measure_analysed(&record, 0.0, fs, analysis);
    residual.quality = window_quality(rig, &record);
    if residual.settle_s.is_none() && !residual.modes.is_empty() {
        observer.phase(Phase::Watching { max_s: MAX_WATCH_S });
        let mut samples = record.samples.clone();
        let window_end = record.command_end_s + window_s;
        let mut watched = 0.0;
        'watch: while watched < MAX_WATCH_S {
            let next = window_end + watched + WATCH_STEP_S;
            let mut t = window_end + watched;
            while t < next {
                t = (t + 0.1).min(next);
                let seen = samples.len();
                rig.advance(t, &mut samples)?;
                if !observer.samples(samples.get(seen..).unwrap_or_default()) {
                    break 'watch;
                }
            }
            watched += WATCH_STEP_S;
            if let Some(found) = settle_in_watch(&samples, &record, window_s, watched, fs, analysis)
            {
                found.apply(&mut residual, watched);
                break;
            }
        }
        rig.note(&RecordEvent::SettleWatch {
            t: rig.now(),
            command_end_s: record.command_end_s,
            watched_s: watched,
        });
    }
    Ok(Measured {
        record,
        residual,
        analysis: analysed,
    })
}

/// How whole the move's residual window is, where the rig's IMU can lose samples.
pub(crate) fn window_quality(rig: &dyn Rig, record: &MoveRecord) -> Option<WindowQuality> {
    let window = record.residual();
    let (first, last) = window.first().zip(window.last())?;
    let filled = rig.imu_filled_between(first.t, last.t)?;
    Some(WindowQuality::of(filled, window.len()))
}

/// What one step of a settling watch found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct WatchFound {
    /// From the command's start, s.
    pub settle_s: f64,
    pub extrapolated: bool,
}

impl WatchFound {
    /// Sets the residual's settling time from a watch of `watched_s`.
    pub fn apply(self, residual: &mut Residual, watched_s: f64) {
        residual.settle_s = Some(self.settle_s);
        residual.settle_extrapolated = self.extrapolated;
        residual.settle_watched_s = Some(watched_s);
    }
}

/// The settling time from a window of the residual window's length that ends `watched_s` past
/// it, analysed afresh (its own modes and their decay); `None` when it cannot tell either. Live
/// and replay call it on the same samples, so they agree.
pub(crate) fn settle_in_watch(
    samples: &[Sample],
    record: &MoveRecord,
    window_s: f64,
    watched_s: f64,
    sample_rate_hz: f64,
    analysis: &AnalysisConfig,
) -> Option<WatchFound> {
    let from = record.command_end_s + watched_s;
    let lo = samples.partition_point(|s| s.t < from);
    let hi = samples.partition_point(|s| s.t <= from + window_s);
    let window = samples.get(lo..hi)?;
    let lead_s = window.first()?.t - record.start_s;
    let (residual, _) = measure_window_after(window, lead_s, sample_rate_hz, analysis);
    residual.settle_s.map(|settle_s| WatchFound {
        settle_s,
        extrapolated: residual.settle_extrapolated,
    })
}

/// The tilt correction's arm: the link lengths where the profile knows them, link 1 at the
/// shoulder servo's angle at the window's end.
fn kinematics(
    window: &[Sample],
    analysis: &AnalysisConfig,
) -> Option<crate::analysis::displacement::Kinematics> {
    let lengths = analysis.link_lengths_m?;
    let link1_rad = *window.last()?.joints.first()?;
    Some(crate::analysis::displacement::Kinematics { lengths, link1_rad })
}

/// The window's measures, its settling time counted from `lead_s` before its start (the
/// command's start); the truth's settling time is left to the caller.
fn measure_window_after(
    window: &[Sample],
    lead_s: f64,
    sample_rate_hz: f64,
    analysis: &AnalysisConfig,
) -> (Residual, Option<WindowAnalysis>) {
    let axes = accel_axes(window);
    let imu_p2p_mps2 = axes
        .iter()
        .map(|a| p2p(a.iter().copied()))
        .fold(0.0, f64::max);
    let analysed = Analyzer::new(*analysis).and_then(|mut a| {
        a.analyze_axes(
            [&axes[0], &axes[1], &axes[2]],
            sample_rate_hz,
            AxisChoice::Auto,
        )
    });
    let modes = analysed
        .as_ref()
        .map(|w| w.modes.clone())
        .unwrap_or_default();
    let estimate = crate::analysis::displacement::estimate(
        [&axes[0], &axes[1], &axes[2]],
        sample_rate_hz,
        &modes,
        analysis.settle_band_mm,
        kinematics(window, analysis),
    );
    let residual = Residual {
        window_s: window
            .last()
            .zip(window.first())
            .map_or(0.0, |(l, f)| l.t - f.t),
        tip_p2p_mm: tip_p2p_mm(window),
        imu_tip_p2p_mm: estimate.as_ref().map(|e| e.p2p_mm),
        settle_s: estimate
            .as_ref()
            .and_then(|e| e.settle_s)
            .map(|s| lead_s + s),
        settle_extrapolated: estimate.as_ref().is_some_and(|e| e.extrapolated),
        settle_watched_s: None,
        settle_truth_s: None,
        settle_band_mm: analysis.settle_band_mm,
        imu_p2p_mps2,
        modes,
        analysis_error: analysed.as_ref().err().map(ToString::to_string),
        quality: None,
    };
    (residual, analysed.ok())
}
