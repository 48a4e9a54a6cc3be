//! `quell move`: one raw or shaped step on the profile's rig, and its residual vibration.

use std::time::Instant;

use anyhow::anyhow;
use clap::Args;
use serde::Serialize;

use super::output::Files;
use super::session::Session;
use super::shaper::{ModeArgs, design_chain};
use super::terminal::shown;
use super::{Failure, Pose, bad_input, emit, json, move_failure, recording_path};
use quell::map::FrequencyMap;
use quell::method::moves::{Measured, MoveError, MoveSpec, Phase, Residual, execute_measured};

/// How often a long settling wait says it is still waiting, s.
const HEARTBEAT_S: f64 = 5.0;
use quell::profile::Profile;
use quell::rig::{ControlStats, JointInfo, Rig, check_goal};
use quell::schedule::auto::Choice;
use quell::schedule::{ChainMode, Policy, Schedule, ShaperType, chain_for};
use quell::shaping::design::EI_DEFAULT_TOLERANCE;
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

/// What a `--learn` move taught.
#[derive(Debug, Serialize)]
pub(crate) struct LearnReport {
    /// Learning moves the map has now.
    moves: usize,
    /// Per mode of the chain: the frequency factor it was shaped with (learned and probe).
    shaped_factor: Vec<f64>,
    /// Per mode of the map: the IMU residual in its band, mm (0: not in the chain).
    score_mm: Vec<f64>,
    /// Per mode of the chain: the learned factor for this move now, without a probe.
    learned_factor: Vec<f64>,
    /// The map file it was saved to.
    map: String,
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
    let mut schedule = None;
    let mut map_uncertainty_pct = None;
    let mut choices = Vec::new();
    // With --learn: the map, and the chain as scheduled, to learn into after the move.
    let mut learning = None;
    let (chain, chain_modes) = match (kind, &args.map) {
        (None, _) => (None, None),
        (Some(kind), Some(path)) => {
            let map = load_map(path, &profile)?;
            let mut policy = Policy::from_profile(&profile.shaping)
                .with_kind(Some(kind))
                .with_schedule(args.schedule);
            if args.allow_outside_map {
                policy.margin_deg = None;
            }
            schedule = Some(policy.schedule);
            map_uncertainty_pct = Some(
                map.uncertainty_at(&args.to.0)
                    .into_iter()
                    .map(|u| u.map(|u| 100.0 * u))
                    .collect(),
            );
            let scheduled = if args.learn {
                quell::method::learn::chain(&map, &from_deg, &args.to.0, &policy)
            } else {
                chain_for(&map, &from_deg, &args.to.0, &policy)
            }
            .map_err(|e| bad_input(anyhow!("{}: {e}", shown(&path.display().to_string()))))?;
            choices = scheduled.choices.clone();
            let chain = (
                Some(scheduled.shaper.clone()),
                Some(scheduled.modes.clone()),
            );
            if args.learn {
                learning = Some((map, scheduled, policy, path.clone()));
            }
            chain
        }
        (Some(ShaperType::Fixed(kind)), None) => (
            Some(design_chain(kind, &args.modes, EI_DEFAULT_TOLERANCE)?.0),
            None,
        ),
        // Refused above: auto needs a map.
        (Some(ShaperType::Auto), None) => (None, None),
    };
    let limits = match args.vmax.zip(args.amax) {
        Some((v, a)) => {
            Some(quell::method::motion::Limits::from_deg(v, a).map_err(|e| bad_input(anyhow!(e)))?)
        }
        None => None,
    };
    let spec = MoveSpec {
        from: from_deg.iter().map(|d| d.to_radians()).collect(),
        to: args.to.radians(),
        shaper: chain.clone(),
        window_s,
        control_rate_hz: profile.control.rate_hz,
        limits,
    };
    let m = quell::method::motion::Motion::of_move(
        &spec.from,
        &spec.to,
        limits,
        chain.as_ref().is_some_and(|c| c.impulses().len() > 1),
        &JointInfo::of_profile(&profile),
    );
    let motion_kind = match m {
        quell::method::motion::Motion::Step => None,
        quell::method::motion::Motion::Limited(_) => Some("trapezoid"),
        quell::method::motion::Motion::Ramp { .. } => Some("ramp"),
    };
    let motion = motion_kind.map(|kind| {
        let freqs: Vec<f64> = match &chain_modes {
            Some(modes) => modes.iter().map(|m| m.freq_hz).collect(),
            None => args.modes.freq.clone(),
        };
        MotionReport {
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
        }
    });
    // A refused chain or rate fails here, before the rig is opened (torque on), not on it.
    spec.check().map_err(move_failure)?;
    let mut rig = Session::open(&profile, record.as_deref(), flags)?;
    let wall = Instant::now();
    let rig_start = rig.now();
    let progress = super::progress::Progress::new("move");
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
    let analysis = profile.analysis_config();
    // Settling on hardware waits for stillness, up to a minute: a line every few seconds
    // says it is still waiting, and for how long at most.
    let waiting_since = std::cell::Cell::new(None::<(Instant, Instant)>);
    let mut heartbeat = |_: &[quell::rig::Sample]| {
        if let Some((since, told)) = waiting_since.get()
            && told.elapsed().as_secs_f64() >= HEARTBEAT_S
        {
            let left = quell::rig::hardware::STILL_TIMEOUT_S - since.elapsed().as_secs_f64();
            progress.line(&format!(
                "still settling: waiting for the arm to be still, at most {:.0} s more",
                left.max(0.0)
            ));
            waiting_since.set(Some((since, Instant::now())));
        }
        true
    };
    let moved = execute_measured(&mut rig, &spec, &analysis, &mut heartbeat, &mut |phase| {
        let now = Instant::now();
        waiting_since.set(matches!(phase, Phase::Settling).then_some((now, now)));
        progress.line(&phase.to_string())
    });
    if moved.is_ok() {
        progress.line("done");
    }
    let speed = (rig.now() - rig_start) / wall.elapsed().as_secs_f64().max(1e-9);
    // What the move taught, saved before anything else can fail. A window that lost IMU
    // samples scores what was filled in: it teaches nothing.
    let lossy = moved.as_ref().is_ok_and(|m| {
        m.residual
            .quality
            .as_deref()
            .is_some_and(quell::rig::imu::is_lossy)
    });
    if lossy && learning.is_some() {
        progress.line("the IMU lost samples in the window: nothing learned from this move");
    }
    let learned = match (&moved, learning.filter(|_| !lossy)) {
        (Ok(m), Some((mut map, scheduled, policy, path))) => Some(learn_from(
            &mut map,
            &scheduled,
            &policy,
            (&from_deg, &args.to.0),
            (&m.record.residual_axes(), rig.sample_rate_hz()),
            &path,
        )),
        _ => None,
    }
    .transpose();
    let moved = match learned {
        Ok(l) => moved.map(|m| (m, l)),
        Err(e) => {
            let ending = rig.end();
            return ending.conclude(Err(e), "the move was made, but what it taught is not saved");
        }
    };
    let report = moved.map(
        |(
            Measured {
                record, residual, ..
            },
            learning,
        )| Report {
            rig: rig.describe(),
            from_deg,
            to_deg: args.to.0.clone(),
            shaper: kind.zip(chain).map(|(kind, c)| ShaperReport {
                kind,
                impulses: c.impulses().to_vec(),
                duration_s: c.duration(),
                modes: chain_modes,
                schedule,
                map_uncertainty_pct,
                auto: choices
                    .into_iter()
                    .map(|choice| AutoReport {
                        reason: choice.reason(),
                        choice,
                    })
                    .collect(),
            }),
            motion,
            command_end_s: record.command_end_s - record.start_s,
            residual: rig.has_imu().then_some(residual),
            control: rig.control_stats(),
            imu: rig.imu_health(),
            // Hardware runs in real time: its speed says nothing.
            sim_speed_x: rig.control_stats().is_none().then_some(speed),
            learning,
            peak_rss_mib: quell::sys::peak_rss_bytes()
                .ok()
                .map(|b| (b as f64 / 1048576.0 * 10.0).round() / 10.0),
        },
    );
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

/// Learns from the move just made into `map` and saves it (atomically) to `path`.
fn learn_from(
    map: &mut FrequencyMap,
    scheduled: &quell::schedule::Scheduled,
    policy: &Policy,
    poses: (&[f64], &[f64]),
    window: (&[Vec<f64>; 3], f64),
    path: &std::path::Path,
) -> Result<LearnReport, Failure> {
    let report = learn(map, scheduled, policy, poses, window, path);
    save_learned(map, path)?;
    Ok(report)
}

/// Learns from the move just made into `map` (not saved: see [`save_learned`]); the report
/// names `path` as the map's file.
pub(crate) fn learn(
    map: &mut FrequencyMap,
    scheduled: &quell::schedule::Scheduled,
    policy: &Policy,
    (from_deg, to_deg): (&[f64], &[f64]),
    (window, sample_rate_hz): (&[Vec<f64>; 3], f64),
    path: &std::path::Path,
) -> LearnReport {
    let observation =
        quell::method::learn::observe(map, from_deg, to_deg, scheduled, window, sample_rate_hz);
    let score_mm = observation.score_mm.clone();
    map.learned.learn(observation);
    let now = chain_for(map, from_deg, to_deg, policy)
        .map(|s| s.learned_factors)
        .unwrap_or_default();
    LearnReport {
        moves: map.learned.moves,
        shaped_factor: scheduled.learned_factors.clone(),
        score_mm,
        learned_factor: now,
        map: path.display().to_string(),
    }
}

/// Saves what moves taught `map` (atomically) to `path`.
pub(crate) fn save_learned(map: &FrequencyMap, path: &std::path::Path) -> Result<(), Failure> {
    map.save_read_back(path).map_err(|e| {
        Failure::Runtime(anyhow!(
            "cannot save what the move taught into {}: {e}",
            shown(&path.display().to_string())
        ))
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
            pct(&l.shaped_factor),
            pct(&l.learned_factor),
            l.moves,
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
