//! `quell move`: one raw or shaped step on the profile's rig, and its residual vibration.

use std::time::Instant;

use anyhow::anyhow;
use clap::Args;
use serde::Serialize;

use super::output::Files;
use super::session::HeadlessRig;
use super::shaper::{ModeArgs, freq_failure, mode_dampings};
use super::terminal::shown;
use super::{Failure, Pose, bad_input, emit, json, move_failure, recording_path};
use quell::map::FrequencyMap;
use quell::method::learn::Lesson;
use quell::method::moves::{MoveError, Phase, Residual};
use quell::method::plan::{MoveRequest, Plan, PlanError, Shaping, StartPose, plan};
use quell::method::rig_loop::{Observer, Outcome, RigLoop, Start};

/// How often a long settling wait says it is still waiting, s.
const HEARTBEAT_S: f64 = 5.0;
use quell::profile::Profile;
use quell::rig::{ControlStats, JointInfo, Rig, check_goal};
use quell::schedule::auto::Choice;
use quell::schedule::{ChainMode, Schedule, ShaperType};
use quell::shaping::{Impulse, ShaperKind};

#[derive(Debug, Args)]
pub struct MoveArgs {
    /// Target joint angles in degrees, J1,J2.
    #[arg(long, allow_hyphen_values = true)]
    to: Pose,
    /// Start joint angles in degrees (default: the profile's home).
    #[arg(long, allow_hyphen_values = true)]
    from: Option<Pose>,
    /// none (a raw step), zv, zvd, ei or mzv; default zv when --freq is given, else none.
    #[arg(long)]
    shaper: Option<String>,
    #[command(flatten)]
    modes: ModeArgs,
    /// Design the chain from this frequency map at the target (the paper's method); the type
    /// is --shaper or the profile's.
    #[arg(long, value_name = "MAP.toml", conflicts_with = "freq")]
    map: Option<std::path::PathBuf>,
    /// Let the map extrapolate however far the target is outside its grid.
    #[arg(long)]
    allow_outside_map: bool,
    /// Where along the move the map's modes are read: path (each delay at the pose the arm
    /// holds while it runs) or end-pose (the paper's); default: the profile's [shaping].
    #[arg(long, requires = "map")]
    schedule: Option<Schedule>,
    /// Limit the joints' velocity, °/s (with --amax): a trapezoidal profile instead of a
    /// full-speed step, the joints arriving together, shaped the same way.
    #[arg(
        long,
        value_name = "DEG_S",
        requires = "amax",
        allow_negative_numbers = true
    )]
    vmax: Option<f64>,
    /// Limit the joints' acceleration, °/s² (with --vmax).
    #[arg(
        long,
        value_name = "DEG_S2",
        requires = "vmax",
        allow_negative_numbers = true
    )]
    amax: Option<f64>,
    /// Length of the residual window, s (default: the profile's).
    #[arg(long, allow_negative_numbers = true)]
    window: Option<f64>,
    /// Record the session (MCAP) to this file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<std::path::PathBuf>,
    /// Learn from this move: shape it with the map's learned corrections and a small probe,
    /// score its IMU residual in each mode's band, and save what it taught into --map.
    #[arg(long, requires = "map")]
    learn: bool,
    /// Print one JSON document instead of a table.
    #[arg(long)]
    json: bool,
}

/// What a `--learn` move taught, and where it was saved.
#[derive(Debug, Serialize)]
pub(crate) struct LearnReport {
    #[serde(flatten)]
    pub lesson: Lesson,
    /// The map file it was saved to.
    pub map: String,
}

#[derive(Debug, Serialize)]
pub(crate) struct ShaperReport {
    #[serde(rename = "type")]
    pub kind: ShaperType,
    pub impulses: Vec<Impulse>,
    pub duration_s: f64,
    /// The modes the chain was designed for, when it came from a map.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modes: Option<Vec<ChainMode>>,
    /// Where along the move the map was read, when the chain came from one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Schedule>,
    /// How sure the map is at the target, per mode of the map: the largest leave-one-out
    /// error of the grid cell's nodes, % (see `FrequencyMap::uncertainty_at`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map_uncertainty_pct: Option<Vec<Option<f64>>>,
    /// For `auto`: each mode's type and why.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub auto: Vec<AutoReport>,
}

/// One mode's choice under `type = "auto"`.
#[derive(Debug, Serialize)]
pub(crate) struct AutoReport {
    #[serde(flatten)]
    pub choice: Choice,
    pub reason: String,
}

#[derive(Debug, Serialize)]
struct Report {
    rig: String,
    from_deg: Vec<f64>,
    to_deg: Vec<f64>,
    shaper: Option<ShaperReport>,
    /// How a shaped move (or one with limits) travels: a ramp at the joints' full speed, or
    /// the profile --vmax and --amax make.
    #[serde(skip_serializing_if = "Option::is_none")]
    motion: Option<MotionReport>,
    /// From the step to the end of the command (shaper delay and servo travel), s.
    command_end_s: f64,
    /// `None` without an IMU: there is nothing to analyse.
    residual: Option<Residual>,
    /// How well the goals were streamed in real time (hardware).
    #[serde(skip_serializing_if = "Option::is_none")]
    control: Option<ControlStats>,
    /// What the live IMU stream put up with over the session (hardware).
    #[serde(skip_serializing_if = "Option::is_none")]
    imu: Option<quell::rig::imu::ImuHealth>,
    /// Rig time simulated per second of wall time.
    #[serde(skip_serializing_if = "Option::is_none")]
    sim_speed_x: Option<f64>,
    /// With --learn.
    #[serde(skip_serializing_if = "Option::is_none")]
    learning: Option<LearnReport>,
    /// The process's peak resident memory, MiB (the move's samples and goals held whole).
    #[serde(skip_serializing_if = "Option::is_none")]
    peak_rss_mib: Option<f64>,
}

#[derive(Debug, Serialize)]
struct MotionReport {
    /// "ramp" (a shaped step at the joints' full speed) or "trapezoid" (--vmax, --amax).
    kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    vmax_dps: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    amax_dps2: Option<f64>,
    /// How long the commanded motion lasts (before the chain's delay), s.
    duration_s: f64,
    /// Each mode of the chain (from the map or --freq): the share of a step's vibration the
    /// profile alone leaves it (0 on one of the profile's own zeros).
    profile_vibration: Vec<ProfileVibration>,
}

#[derive(Debug, Serialize)]
struct ProfileVibration {
    freq_hz: f64,
    ratio: f64,
}

/// Below this share of a step's vibration, the profile's timing is said to place a zero on the
/// mode itself.
const PROFILE_ZERO: f64 = 0.1;

/// The shaper type asked for: `None` for a raw step.
fn shaper_kind(args: &MoveArgs, profile: &Profile) -> Result<Option<ShaperType>, Failure> {
    let has_modes = !args.modes.freq.is_empty() || args.map.is_some();
    let kind = match args.shaper.as_deref().map(str::trim) {
        Some("none") => None,
        Some(name) => Some(
            name.parse::<ShaperType>()
                .map_err(|e| bad_input(anyhow!(e)))?,
        ),
        None if !has_modes => None,
        None if args.map.is_some() => Some(profile.shaping.kind),
        None => Some(ShaperKind::Zv.into()),
    };
    match (kind, has_modes) {
        (Some(k), false) => Err(bad_input(anyhow!(
            "--shaper {k} needs the modes: --freq F1[,F2…] or --map MAP.toml"
        ))),
        (Some(ShaperType::Auto), true) if args.map.is_none() => Err(bad_input(anyhow!(
            "--shaper auto needs --map MAP.toml: the map's uncertainty and the path choose each \
             mode's type (with --freq, name one: zv, zvd, ei or mzv)"
        ))),
        (None, true) => Err(bad_input(anyhow!(
            "modes given (--freq or --map), but --shaper is none"
        ))),
        _ => Ok(kind),
    }
}

/// Loads a map and checks it fits the profile's joints; what it cannot be trusted for (another
/// profile's, nodes filled in) is told on stderr.
pub(crate) fn load_map(path: &std::path::Path, profile: &Profile) -> Result<FrequencyMap, Failure> {
    let map = FrequencyMap::load(path).map_err(bad_input)?;
    let names: Vec<String> = profile.joints.iter().map(|j| j.name.clone()).collect();
    map.check_joints(&names)
        .map_err(|e| bad_input(anyhow!("{}: {e}", shown(&path.display().to_string()))))?;
    for w in map.warnings(&profile.name) {
        let text = format!("{}: {w}", path.display());
        eprintln!("warning: {}", super::terminal::message(&text));
    }
    Ok(map)
}

/// Refuses a start or target outside the profile's limits before the rig is even opened (on
/// hardware, opening it switches the torque on); the move checks again on the rig.
pub(crate) fn refuse_outside_limits(
    profile: &Profile,
    from_deg: &[f64],
    to_deg: &[f64],
) -> Result<(), Failure> {
    let joints = JointInfo::of_profile(profile);
    let radians = |d: &[f64]| d.iter().map(|x| x.to_radians()).collect::<Vec<_>>();
    check_goal(&joints, &radians(from_deg))
        .map_err(MoveError::BadStart)
        .and_then(|()| check_goal(&joints, &radians(to_deg)).map_err(MoveError::BadTarget))
        .map_err(move_failure)
}

pub fn run(
    args: &MoveArgs,
    profile_spec: Option<&str>,
    flags: &super::RigFlags,
) -> Result<(), Failure> {
    let profile = Profile::resolve(profile_spec).map_err(bad_input)?;
    let kind = shaper_kind(args, &profile)?;
    let window_s = args.window.unwrap_or(profile.analysis.window_s);
    quell::method::moves::check_window(window_s)
        .map_err(|e| bad_input(anyhow!("--window: {e}")))?;
    let from_deg: Vec<f64> = args
        .from
        .as_ref()
        .map_or_else(|| profile.home_deg(), |p| p.0.clone());
    // Everything that can be refused is refused before the rig is opened (on hardware,
    // opening it switches the torque on) or the recording is created.
    let record = recording_path(args.record.as_deref());
    Files::new()
        .profile(profile_spec)
        .map("--map", args.map.as_deref(), args.learn)
        .recording("--record", record.as_deref())
        .check()?;
    if args.learn && !profile.has_imu() {
        return Err(bad_input(anyhow!(
            "--learn scores the move from the IMU, and this rig has none (profile '{}')",
            profile.name
        )));
    }
    refuse_outside_limits(&profile, &from_deg, &args.to.0)?;
    let map = args
        .map
        .as_deref()
        .map(|p| load_map(p, &profile))
        .transpose()?;
    let request = request_of(args, kind, map.as_ref(), window_s)?;
    let joints = JointInfo::of_profile(&profile);
    // A refused chain or rate fails here, before the rig is opened (torque on), not on it.
    let planned = plan(
        &profile,
        &joints,
        map.as_ref(),
        &StartPose::from_deg(&from_deg),
        &request,
    )
    .map_err(|e| plan_failure(e, args.map.as_deref()))?;
    let chain_modes = planned.scheduled.as_ref().map(|(s, _)| s.modes.clone());
    let map_uncertainty_pct: Option<Vec<Option<f64>>> = map.as_ref().map(|map| {
        map.uncertainty_at(&args.to.0)
            .into_iter()
            .map(|u| u.map(|u| 100.0 * u))
            .collect()
    });
    let motion = motion_report(&planned, &args.modes.freq);
    let mut session = HeadlessRig::open(&profile, record.as_deref(), flags)?;
    session.note_map(map.as_ref());
    let mut rig = RigLoop::new(session, profile.analysis_config());
    let wall = Instant::now();
    let rig_start = rig.rig().now();
    let progress = super::progress::Progress::new("move");
    tell_profile_zeros(&progress, motion.as_ref());
    let moved = rig.run(&planned, Start::Settled, &mut Heartbeat::new(&progress));
    if moved.is_ok() {
        progress.line("done");
    }
    let speed = (rig.rig().now() - rig_start) / wall.elapsed().as_secs_f64().max(1e-9);
    let rig = rig.into_rig();
    // What the move taught, saved before anything else can fail. A window that lost IMU
    // samples scores what was filled in: it teaches nothing.
    let lossy = moved.as_ref().is_ok_and(Outcome::lossy);
    if lossy && args.learn {
        progress.line("the IMU lost samples in the window: nothing learned from this move");
    }
    let learned = match (&moved, map, &planned.scheduled, &args.map) {
        (Ok(m), Some(mut map), Some(scheduled), Some(path)) if args.learn && !lossy => {
            let lesson = quell::method::learn::learn(
                &mut map,
                (&scheduled.0, &scheduled.1),
                (&from_deg, &args.to.0),
                (&m.record.residual_axes(), rig.sample_rate_hz()),
            );
            quell::method::learn::save(&map, path)
                .map_err(|e| Failure::Runtime(e.into()))
                .map(|()| {
                    Some(LearnReport {
                        lesson,
                        map: path.display().to_string(),
                    })
                })
        }
        _ => Ok(None),
    };
    let moved = match learned {
        Ok(l) => moved.map(|m| (m, l)),
        Err(e) => {
            let ending = rig.end();
            return ending.conclude(Err(e), "the move was made, but what it taught is not saved");
        }
    };
    let shown = Shown {
        from_deg,
        chain_modes,
        map_uncertainty_pct,
        motion,
        speed,
    };
    let report =
        moved.map(|(outcome, learning)| report_of(args, &rig, &planned, outcome, learning, shown));
    let ending = rig.end();
    // The move finished: its report is kept whatever happened to the recording.
    let made = report.is_ok();
    let work = match report {
        Ok(report) => emit(&if args.json {
            json(&report)?
        } else {
            render(&report)
        }),
        Err(e) => Err(move_failure(e)),
    };
    let kept = match (made, work.is_ok()) {
        (true, true) => "the move's report is above",
        (true, false) => "the move was made, but its report could not be written",
        (false, _) => "the move was not finished",
    };
    ending.conclude(work, kept)
}

/// The move `args` asks for, shaped as `kind` says: by the map, or by the modes given.
fn request_of(
    args: &MoveArgs,
    kind: Option<ShaperType>,
    map: Option<&FrequencyMap>,
    window_s: f64,
) -> Result<MoveRequest, Failure> {
    let limits = match args.vmax.zip(args.amax) {
        Some((v, a)) => {
            Some(quell::method::motion::Limits::from_deg(v, a).map_err(|e| bad_input(anyhow!(e)))?)
        }
        None => None,
    };
    Ok(MoveRequest {
        to_deg: args.to.0.clone(),
        shaping: match (kind, map) {
            (None, _) => Shaping::Raw,
            (Some(kind), Some(_)) => Shaping::Map {
                kind,
                schedule: args.schedule,
                outside_map: args.allow_outside_map,
            },
            (Some(ShaperType::Fixed(kind)), None) => Shaping::Modes {
                kind,
                modes: mode_dampings(&args.modes)?,
            },
            // Refused before: auto needs a map.
            (Some(ShaperType::Auto), None) => Shaping::Raw,
        },
        limits,
        window_s,
        learn: args.learn,
    })
}

/// Where the profile's own timing already places a zero on a mode of the chain, said.
fn tell_profile_zeros(progress: &super::progress::Progress, motion: Option<&MotionReport>) {
    for (k, v) in motion
        .iter()
        .flat_map(|m| m.profile_vibration.iter().enumerate())
    {
        if v.ratio < PROFILE_ZERO {
            progress.line(&format!(
                "the profile's own timing places a zero near mode {} ({:.2} Hz): alone it \
                 leaves {:.1} % of a step's vibration there",
                k + 1,
                v.freq_hz,
                100.0 * v.ratio
            ));
        }
    }
}

/// The move's phases on stderr; settling on hardware waits for stillness, up to a minute, and
/// a line every few seconds says it is still waiting, and for how long at most.
struct Heartbeat<'a> {
    progress: &'a super::progress::Progress,
    /// Since when it settles, and when it last said so.
    waiting_since: Option<(Instant, Instant)>,
}

impl<'a> Heartbeat<'a> {
    fn new(progress: &'a super::progress::Progress) -> Self {
        Self {
            progress,
            waiting_since: None,
        }
    }
}

impl Observer for Heartbeat<'_> {
    fn samples(&mut self, _new: &[quell::rig::Sample]) -> bool {
        if let Some((since, told)) = self.waiting_since
            && told.elapsed().as_secs_f64() >= HEARTBEAT_S
        {
            let left = quell::rig::hardware::STILL_TIMEOUT_S - since.elapsed().as_secs_f64();
            self.progress.line(&format!(
                "still settling: waiting for the arm to be still, at most {:.0} s more",
                left.max(0.0)
            ));
            self.waiting_since = Some((since, Instant::now()));
        }
        true
    }

    fn phase(&mut self, phase: Phase) {
        let now = Instant::now();
        self.waiting_since = matches!(phase, Phase::Settling).then_some((now, now));
        self.progress.line(&phase.to_string())
    }
}

/// What the report shows that was worked out before the move.
struct Shown {
    from_deg: Vec<f64>,
    chain_modes: Option<Vec<ChainMode>>,
    map_uncertainty_pct: Option<Vec<Option<f64>>>,
    motion: Option<MotionReport>,
    /// Rig time simulated per second of wall time.
    speed: f64,
}

/// The report of a move made.
fn report_of(
    args: &MoveArgs,
    rig: &HeadlessRig,
    planned: &Plan,
    outcome: Outcome,
    learning: Option<LearnReport>,
    shown: Shown,
) -> Report {
    Report {
        rig: rig.describe(),
        from_deg: shown.from_deg,
        to_deg: args.to.0.clone(),
        shaper: outcome
            .kind
            .zip(outcome.shaper.as_ref())
            .map(|(kind, c)| ShaperReport {
                kind,
                impulses: c.impulses().to_vec(),
                duration_s: c.duration(),
                modes: shown.chain_modes,
                schedule: outcome.schedule,
                map_uncertainty_pct: shown.map_uncertainty_pct,
                auto: planned
                    .scheduled
                    .iter()
                    .flat_map(|(s, _)| s.choices.iter().cloned())
                    .map(|choice| AutoReport {
                        reason: choice.reason(),
                        choice,
                    })
                    .collect(),
            }),
        motion: shown.motion,
        command_end_s: outcome.record.command_end_s - outcome.record.start_s,
        residual: rig
            .has_imu()
            .then(|| outcome.measured.map(|(r, _)| r))
            .flatten(),
        control: rig.control_stats(),
        imu: outcome.imu,
        // Hardware runs in real time: its speed says nothing.
        sim_speed_x: rig.control_stats().is_none().then_some(shown.speed),
        learning,
        peak_rss_mib: quell::sys::peak_rss_bytes()
            .ok()
            .map(|b| (b as f64 / 1048576.0 * 10.0).round() / 10.0),
    }
}

/// A plan refused, as the command says it: a map's chain names the map's file, the given
/// modes name `--freq`.
fn plan_failure(e: PlanError, map: Option<&std::path::Path>) -> Failure {
    match e {
        PlanError::Move(e) => move_failure(e),
        PlanError::Map(e) => {
            let path = map.map_or(String::new(), |p| p.display().to_string());
            bad_input(anyhow!("{}: {e}", shown(&path)))
        }
        PlanError::Modes(e) => freq_failure(e),
        e @ PlanError::NoMap => bad_input(anyhow!(e)),
    }
}

/// How a shaped move (or one with limits) travels, and what its profile alone leaves of each
/// mode's vibration; `None` for a full-speed step.
fn motion_report(planned: &Plan, freqs: &[f64]) -> Option<MotionReport> {
    let m = &planned.motion;
    let kind = match m {
        quell::method::motion::Motion::Step => return None,
        quell::method::motion::Motion::Limited(_) => "trapezoid",
        quell::method::motion::Motion::Ramp { .. } => "ramp",
    };
    let freqs: Vec<f64> = match &planned.scheduled {
        Some((s, _)) => s.modes.iter().map(|m| m.freq_hz).collect(),
        None => freqs.to_vec(),
    };
    let limits = planned.spec.limits;
    Some(MotionReport {
        kind,
        vmax_dps: limits.map(|l| l.vmax_rad_s.to_degrees()),
        amax_dps2: limits.map(|l| l.amax_rad_s2.to_degrees()),
        duration_s: m.duration_s(),
        profile_vibration: freqs
            .into_iter()
            .map(|f| ProfileVibration {
                freq_hz: f,
                ratio: m.vibration_ratio(f),
            })
            .collect(),
    })
}

fn render(r: &Report) -> String {
    let shaper = r.shaper.as_ref().map_or("raw step".to_string(), |s| {
        let kinds: Vec<String> = s.auto.iter().map(|a| a.choice.kind.to_string()).collect();
        let kind = if kinds.is_empty() {
            s.kind.to_string()
        } else {
            format!("{} ({})", s.kind, kinds.join(" + "))
        };
        format!(
            "{kind} chain, {} impulses, {:.3} s delay",
            s.impulses.len(),
            s.duration_s
        )
    });
    // Any joint count the profile has.
    let pose = |deg: &[f64]| {
        let parts: Vec<String> = deg.iter().map(|d| format!("{d:.1}°")).collect();
        format!("({})", parts.join(", "))
    };
    let mut out = format!(
        "{}: {} → {}, {shaper}\n",
        r.rig,
        pose(&r.from_deg),
        pose(&r.to_deg)
    );
    for (k, a) in r.shaper.iter().flat_map(|s| s.auto.iter().enumerate()) {
        out += &format!("auto, mode {}: {}\n", k + 1, a.reason);
    }
    out += &format!("command ended {:.3} s after the step\n", r.command_end_s);
    match &r.residual {
        Some(res) => {
            out += &format!(
                "residual over {:.1} s: tip {} peak-to-peak from the IMU, {} by the truth; \
                 IMU {:.3} m/s² peak-to-peak\n",
                res.window_s,
                res.imu_tip_p2p_mm
                    .map_or("– (no mode found)".into(), |mm| format!("{mm:.2} mm")),
                res.tip_p2p_mm
                    .map_or("– (no truth channel)".into(), |mm| format!("{mm:.2} mm")),
                res.imu_p2p_mps2
            );
            out += &format!(
                "settles within ±{} mm {} after the command's start{}\n",
                res.settle_band_mm,
                res.settle_s.map_or("–".into(), |s| format!("{s:.2} s")),
                settle_note(res)
            );
            if !res.modes.is_empty() {
                out += &super::table::modes(&res.modes);
            }
        }
        None => out += "residual: not measured (no IMU)\n",
    }
    if let Some(c) = &r.control {
        out += &format!(
            "control: {:.1} Hz, jitter p50 {:.3} ms, p99 {:.3} ms\n",
            c.rate_hz, c.jitter_p50_ms, c.jitter_p99_ms
        );
        if c.bus_retries > 0 {
            out += &format!(
                "bus: {} read(s) asked twice (a status packet lost or garbled; check the cable)\n",
                c.bus_retries
            );
        }
    }
    if let Some(x) = r.sim_speed_x {
        out += &format!("simulated at {x:.0}× real time\n");
    }
    if let Some(l) = &r.learning {
        let pct = |f: &[f64]| {
            f.iter()
                .map(|x| format!("{:+.1} %", 100.0 * (x - 1.0)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        out += &format!(
            "learned: shaped at {} (learned + probe); now {} for this move; {} learning moves \
             in {}\n",
            pct(&l.lesson.shaped_factor),
            pct(&l.lesson.learned_factor),
            l.lesson.moves,
            l.map
        );
    }
    out
}

/// How the settling time was found, for the table: watched past the window, extrapolated,
/// or with the truth's beside it.
fn settle_note(res: &Residual) -> String {
    let mut notes = Vec::new();
    if let Some(w) = res.settle_watched_s {
        notes.push(format!("watched {w:.0} s past the window"));
    } else if res.settle_s.is_none() && !res.modes.is_empty() {
        notes.push(format!(
            "a mode did not decay within the window, nor in {:.0} s past it",
            quell::method::moves::MAX_WATCH_S
        ));
    }
    if res.settle_extrapolated {
        notes.push("extrapolated from the modes' decay".into());
    }
    if let Some(t) = res.settle_truth_s {
        notes.push(format!("truth {t:.2} s"));
    }
    if notes.is_empty() {
        String::new()
    } else {
        format!(" ({})", notes.join("; "))
    }
}
