//! The survey (the paper's steps 1–5): a raw step into every pose of a grid, the residual at
//! each analysed, and the modes associated across the grid into a frequency map.
#![allow(
    clippy::indexing_slicing,
    reason = "per node of the survey's grid and per mode the profile names: node lists and results are built to the grid's size"
)]

use std::time::Instant;

use crate::analysis::{AnalysisConfig, Mode};
use crate::map::{BuildError, FrequencyMap, Meta, grid_points};
use crate::method::moves::{
    MoveError, MoveRecord, MoveSpec, execute_phased, measure, measure_window, window_quality,
};
use crate::recording::RecordEvent;
use crate::recording::episodes::{Episode, episodes};
use crate::rig::Rig;

pub use crate::map::{MAX_NODES, MAX_NODES_PER_AXIS};

/// Checks a survey grid against `joints` and the size bounds, without building it: one axis
/// per joint, each a strictly increasing list of finite angles, within the node bounds.
pub(crate) fn check_grid(grid_deg: &[Vec<f64>], joints: usize) -> Result<(), String> {
    if grid_deg.len() != joints {
        return Err(format!(
            "the grid has {} axes, the rig {joints} joints",
            grid_deg.len()
        ));
    }
    use crate::map::GridProblem;
    crate::map::check_axes(grid_deg, 1..=MAX_NODES_PER_AXIS, MAX_NODES).map_err(|p| match p {
        GridProblem::AxisLength { axis, len } => {
            format!("axis {axis} has {len} angles; 1 to {MAX_NODES_PER_AXIS} are allowed")
        }
        GridProblem::NotIncreasing { axis } => {
            format!("axis {axis} must list finite, strictly increasing angles")
        }
        GridProblem::TooManyNodes(total) => {
            format!("the grid has {total} nodes, more than the {MAX_NODES} a survey may visit")
        }
    })
}

/// What to survey.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyPlan {
    /// One list of angles per joint, degrees.
    pub grid_deg: Vec<Vec<f64>>,
    /// Size of the step into each node, on every joint, degrees.
    pub approach_deg: f64,
    /// Size of a second, small step into each node whose residual is analysed for the map, on
    /// every joint, degrees; 0 to analyse the big step's. After a step of 15° or more a flexible
    /// arm swings too far to be linear (the simulated elbow mode hardens by up to 8 %), and the
    /// shaped moves the map serves leave small, linear residuals.
    pub probe_deg: f64,
    /// The residual window analysed at each node, s.
    pub window_s: f64,
    pub control_rate_hz: f64,
    pub analysis: AnalysisConfig,
    /// Written into the map's metadata.
    pub profile_name: String,
}

impl SurveyPlan {
    /// Checks the plan against a rig of `joints` joints: the grid (see [`check_grid`]), the
    /// window and the control rate. [`run`] does so before the rig moves.
    pub fn check(&self, joints: usize) -> Result<(), MoveError> {
        check_grid(&self.grid_deg, joints)
            .map_err(|e| MoveError::BadSpec(format!("survey grid: {e}")))?;
        crate::method::moves::check_window(self.window_s)?;
        crate::method::moves::check_control_rate(self.control_rate_hz)?;
        // The analysis settings too: a survey must not fail once it has visited every node.
        crate::analysis::Analyzer::new(self.analysis)
            .map_err(|e| MoveError::BadSpec(format!("analysis: {e}")))?;
        for (what, step) in [("approach", self.approach_deg), ("probe", self.probe_deg)] {
            if !(0.0..=360.0).contains(&step) {
                return Err(MoveError::BadSpec(format!(
                    "the {what} step must be within 0–360°, got {step}°"
                )));
            }
        }
        Ok(())
    }

    /// The profile's survey (its grid, or `grid_deg` where given).
    pub fn from_profile(
        profile: &crate::profile::Profile,
        grid_deg: Option<Vec<Vec<f64>>>,
    ) -> Self {
        Self {
            grid_deg: grid_deg.unwrap_or_else(|| profile.survey.grid_deg.clone()),
            approach_deg: profile.survey.approach_deg,
            probe_deg: profile.survey.probe_deg,
            window_s: profile.analysis.window_s,
            control_rate_hz: profile.control.rate_hz,
            analysis: profile.analysis_config(),
            profile_name: profile.name.clone(),
        }
    }
}

/// Progress, one event per node, in visiting order.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeDone {
    /// Position in the visiting order (0-based) and the number of nodes.
    pub done: usize,
    pub total: usize,
    /// Row-major grid index of the node.
    pub index: usize,
    pub pose_deg: Vec<f64>,
    pub from_deg: Vec<f64>,
    /// The modes found there, before association across the grid.
    pub found: Vec<Mode>,
    /// Rig time of the residual window they were found in, s.
    pub window_s: [f64; 2],
    /// Set when that window lost IMU samples even when measured again.
    pub lossy: Option<crate::rig::imu::WindowQuality>,
}

impl NodeDone {
    /// One line: the node and the modes found there.
    pub fn summary(&self) -> String {
        let modes: Vec<String> = self
            .found
            .iter()
            .map(|m| match m.damping {
                Some(z) => format!("{:.3} Hz (ζ {z:.3})", m.freq_hz),
                None => format!("{:.3} Hz", m.freq_hz),
            })
            .collect();
        format!(
            "node {}/{} at ({}): {}",
            self.done + 1,
            self.total,
            self.pose_deg
                .iter()
                .map(|d| format!("{d:.0}°"))
                .collect::<Vec<_>>()
                .join(", "),
            if modes.is_empty() {
                "no modes found".into()
            } else {
                modes.join(", ")
            }
        ) + &self
            .lossy
            .map_or(String::new(), |q| format!(" [{q}, measured twice]"))
    }
}

/// A survey made: its map, its nodes' moves and what it took.
#[derive(Debug, Clone)]
pub struct Surveyed {
    pub map: FrequencyMap,
    /// Every node's move, in row-major grid order.
    pub records: Vec<MoveRecord>,
    /// Rig time the survey took, and wall time.
    pub rig_time_s: f64,
    pub wall_time_s: f64,
}

/// The start of the step into `node`: `step` degrees away on every joint, from below on
/// joints 1, 3, … and from above on joints 2, 4, … (the other side where the limits leave no
/// room). Steps of alternating sign excite the higher modes, the joints moving against each
/// other, which a step of one sign on every joint barely moves; the base mode rings either way.
/// `None` when a joint has no room on either side.
pub fn approach(node: &[f64], limits_deg: &[(f64, f64)], step: f64) -> Option<Vec<f64>> {
    node.iter()
        .zip(limits_deg)
        .enumerate()
        .map(|(j, (&n, &(lo, hi)))| {
            let below = (n - step >= lo).then_some(n - step);
            let above = (n + step <= hi).then_some(n + step);
            if j % 2 == 0 {
                below.or(above)
            } else {
                above.or(below)
            }
        })
        .collect()
}

/// Visiting order: row-major with every other row reversed (boustrophedon), so that a real
/// arm travels little between nodes.
pub(crate) fn visiting_order(axes: &[Vec<f64>]) -> Vec<usize> {
    let last = axes.last().map_or(1, Vec::len);
    let rows = grid_points(axes).len() / last;
    (0..rows)
        .flat_map(|r| {
            let row: Vec<usize> = (0..last).map(|c| r * last + c).collect();
            if r % 2 == 1 {
                row.into_iter().rev().collect::<Vec<_>>()
            } else {
                row
            }
        })
        .collect()
}

/// Runs the survey on `rig`, calling `progress` after every node.
pub fn run(
    rig: &mut dyn Rig,
    plan: &SurveyPlan,
    progress: impl FnMut(&NodeDone),
) -> Result<Surveyed, MoveError> {
    run_observed(rig, plan, progress, &mut |_| true)
}

/// [`run`], showing `observer` every new sample (see [`crate::method::moves::execute_phased`]).
pub(crate) fn run_observed(
    rig: &mut dyn Rig,
    plan: &SurveyPlan,
    progress: impl FnMut(&NodeDone),
    observer: &mut dyn FnMut(&[crate::rig::Sample]) -> bool,
) -> Result<Surveyed, MoveError> {
    run_phased(rig, plan, progress, observer, &mut |_| {})
}

/// [`run_observed`], telling `phase` what each node is doing as it begins (and, while the arm
/// is left to stop ringing, how far the IMU still has to go, about every second).
pub fn run_phased(
    rig: &mut dyn Rig,
    plan: &SurveyPlan,
    progress: impl FnMut(&NodeDone),
    observer: &mut dyn FnMut(&[crate::rig::Sample]) -> bool,
    phase: &mut dyn FnMut(&NodePhase),
) -> Result<Surveyed, MoveError> {
    if !rig.has_imu() {
        return Err(MoveError::NoImu);
    }
    plan.check(rig.joints().len())?;
    let survey = visit_nodes(rig, plan, progress, observer, phase);
    // Whether it finished or not: a replay knows where the survey's steps end.
    rig.note(&RecordEvent::SurveyEnd {
        t: rig.now(),
        completed: survey.is_ok(),
    });
    survey
}

/// What a node is doing, told as it begins.
#[derive(Debug, Clone, PartialEq)]
pub struct NodePhase {
    /// Position in the visiting order (0-based) and the number of nodes.
    pub done: usize,
    pub total: usize,
    pub pose_deg: Vec<f64>,
    pub step: NodeStep,
}

/// A node's phases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeStep {
    /// Bringing the arm to the start of a step of `step_deg` into the node.
    Settling {
        step_deg: f64,
    },
    /// Waiting for the arm to stop ringing before the step: the IMU's ringing now and the level
    /// it must come down to (a couple of its noise floors), m/s².
    Ringing {
        ringing_mps2: f64,
        target_mps2: f64,
    },
    /// The step into the node, then its residual window.
    Stepping {
        step_deg: f64,
    },
    Measuring {
        window_s: f64,
    },
    /// Stopping the step's ringing (at `freq_hz`) with a shaped counter-step, then a shaped
    /// move to the next node's start.
    Damping {
        freq_hz: f64,
    },
}

impl NodePhase {
    /// One short line (60 characters or so, so that a progress line fits 80 columns): the
    /// node, its pose and what it is doing.
    pub fn line(&self) -> String {
        let what = match self.step {
            NodeStep::Settling { step_deg } => format!("to the start of a {step_deg:.0}° step"),
            NodeStep::Ringing {
                ringing_mps2,
                target_mps2,
            } => format!("arm ringing, IMU {ringing_mps2:.2} → {target_mps2:.2} m/s²"),
            NodeStep::Stepping { step_deg } => format!("{step_deg:.0}° step in"),
            NodeStep::Measuring { window_s } => format!("measuring {window_s:.1} s of residual"),
            NodeStep::Damping { freq_hz } => format!("stopping its {freq_hz:.2} Hz ringing"),
        };
        format!(
            "at node {}/{} ({}): {what}",
            self.done + 1,
            self.total,
            pose_text(&self.pose_deg)
        )
    }
}

/// `30°, 45°`.
fn pose_text(pose_deg: &[f64]) -> String {
    pose_deg
        .iter()
        .map(|d| format!("{d:.0}°"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// How long a survey is expected to take, per node and in all (rig time, s).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SurveyEstimate {
    pub nodes: usize,
    /// Bringing the arm to the first node's start, from wherever it stands (gently, on
    /// hardware), and letting it come to rest there.
    pub first_settle_s: f64,
    pub per_node: NodeEstimate,
    pub total_s: f64,
}

/// One node's share of a survey's time, s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NodeEstimate {
    /// The shaped move from the node before to this node's start (ZVDD for every mode).
    pub travel_s: f64,
    /// The IMU's look for stillness before the step (hardware only: the simulator starts every
    /// step from rest).
    pub quiet_s: f64,
    /// The lead-in and the step itself, until the servos arrive.
    pub step_s: f64,
    /// The residual window.
    pub window_s: f64,
    /// Waiting for the moment of the counter-step that stops the step's ringing (up to one
    /// period of the lowest mode).
    pub damping_s: f64,
    /// A survey does not watch past the window (moves do, up to
    /// [`crate::method::moves::MAX_WATCH_S`], for a settling time).
    pub watch_s: f64,
    pub total_s: f64,
}

/// The lowest mode's period assumed before any is measured, s (the simulated arm's base mode
/// is 1.6–2.5 Hz over its range).
const ASSUMED_PERIOD_S: f64 = 0.55;

/// The expected duration of `plan` on a rig with `joints`; `physical` for hardware (every
/// step waits for the IMU to read quiet, and the first settles gently from where the arm
/// stands), not for the simulator (which starts each step at rest). The workbench can show it
/// before a survey starts, as `quell survey` does on hardware. Nodes whose probe finds fewer
/// modes than the analysis looks for take a second, bigger step, which this does not count.
pub fn estimate(
    plan: &SurveyPlan,
    joints: &[crate::rig::JointInfo],
    physical: bool,
) -> SurveyEstimate {
    let nodes = grid_points(&plan.grid_deg).len();
    let speed = joints
        .iter()
        .map(|j| j.speed_rad_s)
        .fold(f64::INFINITY, f64::min)
        .to_degrees();
    let speed = if speed.is_finite() && speed > 0.0 {
        speed
    } else {
        100.0
    };
    let step_deg = if plan.probe_deg > 0.0 {
        plan.probe_deg
    } else {
        plan.approach_deg
    };
    // The widest spacing of the grid, the longest travel between neighbouring nodes.
    let spacing = plan
        .grid_deg
        .iter()
        .flat_map(|axis| axis.windows(2).map(|w| w[1] - w[0]))
        .fold(0.0, f64::max);
    let travel_s = (spacing + step_deg) / speed + 3.0 * ASSUMED_PERIOD_S;
    let quiet_s = if physical {
        crate::rig::hardware::STILL_WINDOW_S + 0.1
    } else {
        0.0
    };
    let step_s = crate::method::moves::LEAD_IN_S + step_deg / speed + 0.1;
    let damping_s = ASSUMED_PERIOD_S;
    let per_node = NodeEstimate {
        travel_s,
        quiet_s,
        step_s,
        window_s: plan.window_s,
        damping_s,
        watch_s: 0.0,
        total_s: travel_s + quiet_s + step_s + plan.window_s + damping_s,
    };
    let first_settle_s = if physical {
        // The gentle approach (30°/s, at least a second) over half the range, and the ringing
        // it leaves to die down.
        90.0 / 2.0 / 30.0 + 1.0 + 3.0
    } else {
        0.0
    };
    SurveyEstimate {
        nodes,
        first_settle_s,
        per_node,
        // The first node is reached by the gentle settle, not a shaped move.
        total_s: first_settle_s + nodes as f64 * per_node.total_s
            - if nodes > 0 { per_node.travel_s } else { 0.0 },
    }
}

impl SurveyEstimate {
    /// Two lines for a person: the total, and what each node waits for.
    pub fn describe(&self) -> String {
        let n = &self.per_node;
        let quiet = if n.quiet_s > 0.0 {
            format!(", {:.1} s for the IMU to read quiet", n.quiet_s)
        } else {
            String::new()
        };
        format!(
            "{} nodes, about {:.0} s ({:.1} s a node)\n  a node: {:.1} s shaped move to its \
             start{quiet}, a {:.1} s step, the {:.1} s residual window, up to {:.1} s to \
             stop its ringing; no settle watch",
            self.nodes, self.total_s, n.total_s, n.travel_s, n.step_s, n.window_s, n.damping_s
        )
    }
}

/// The counter-step that stops a step's ringing: a step back toward the step's start by
/// `fraction` of it, at `at_s` (rig time), shaped as a ZV for the other mode where there is one
/// (`second`: its delay, s, and the share of the counter-step taken first), so that it rings
/// that one no more than it was.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CounterStep {
    at_s: f64,
    fraction: f64,
    second: Option<(f64, f64)>,
    freq_hz: f64,
}

/// The damped angular frequency and decay rate of a mode, 1/s.
fn decay(m: &Mode) -> (f64, f64) {
    let z = m.damping.unwrap_or(0.0).clamp(0.0, 0.5);
    let wd = std::f64::consts::TAU * m.freq_hz;
    (wd, z * wd / (1.0 - z * z).sqrt())
}

/// The counter-step for a step made at `step_s` whose residual (with `modes`) is still ringing
/// at `now_s`. A raw step of size s at t₀ rings each mode as s·g(t − t₀); a second step of −s·k at
/// t₀ + n periods of the mode adds −s·k·g(t − t₀ − nT), which is in phase with the first, so
/// k = e^(−σ·nT) cancels that mode: input shaping's zero-vibration condition, applied late. The
/// mode that rings most by now is cancelled; the counter-step goes through a ZV for the other
/// (the strongest other), and its timing and size are corrected for the ZV's delay.
fn counter_step(step_s: f64, now_s: f64, modes: &[Mode]) -> Option<CounterStep> {
    let left = |m: &Mode| m.amplitude * (-decay(m).1 * (now_s - step_s)).exp();
    let main = modes
        .iter()
        .filter(|m| m.freq_hz.is_finite() && m.freq_hz > 0.0)
        .max_by(|a, b| left(a).total_cmp(&left(b)))?;
    let (wd, sigma) = decay(main);
    let other = modes
        .iter()
        .filter(|m| {
            m.freq_hz.is_finite() && m.freq_hz > 0.0 && (m.freq_hz - main.freq_hz).abs() > 1e-6
        })
        .max_by(|a, b| a.amplitude.total_cmp(&b.amplitude));
    // The ZV for the other mode: impulses (1 − b) at 0 and b at half its period.
    let (half, b) = other.map_or((0.0, 0.0), |o| {
        let z = o.damping.unwrap_or(0.0).clamp(0.0, 0.5);
        let k = (-z * std::f64::consts::PI / (1.0 - z * z).sqrt()).exp();
        (0.5 / o.freq_hz, k / (1.0 + k))
    });
    let a = 1.0 - b;
    // What the ZV does to the main mode: c = a + b·e^((σ − iω)·half) = |c|·e^(−iψ), as one step
    // ψ/ω later, |c|·e^(−σψ/ω) as large.
    let grow = (sigma * half).exp();
    let (cr, ci) = (
        a + b * grow * (wd * half).cos(),
        -b * grow * (wd * half).sin(),
    );
    let mag = cr.hypot(ci);
    let shift = -ci.atan2(cr) / wd;
    let period = std::f64::consts::TAU / wd;
    let n = ((now_s + shift - step_s) / period).ceil().max(1.0);
    let effective = step_s + n * period;
    let fraction = (-sigma * (effective - step_s)).exp() / (mag * (-sigma * shift).exp());
    (fraction.is_finite() && fraction > 0.0 && fraction < 1.0 && mag > 0.1).then_some(CounterStep {
        at_s: effective - shift,
        fraction,
        second: (half > 0.0).then_some((half, a)),
        freq_hz: main.freq_hz,
    })
}

/// [`crate::method::moves::step`] on an emptied `buf`: only this stretch's samples are kept.
fn run_to(
    rig: &mut dyn Rig,
    until: f64,
    buf: &mut Vec<crate::rig::Sample>,
    observer: &mut dyn FnMut(&[crate::rig::Sample]) -> bool,
) -> Result<(), MoveError> {
    buf.clear();
    crate::method::moves::step(
        rig,
        until,
        buf,
        &mut crate::method::moves::Samples(observer),
    )
}

/// After a node's last step (from `from` into `node`, rad, made at `record.start_s`): stops its
/// ringing with a counter-step, then moves, shaped by the node's `modes`, to `next` (the next
/// node's first start, rad), so that the next step starts from an arm at rest instead of
/// waiting tens of seconds for a lightly damped arm to ring down. Nothing is measured here;
/// the next step's settling still checks with the IMU that the arm is quiet.
#[allow(clippy::too_many_arguments, reason = "one node's state, passed once")]
fn damp_and_travel(
    rig: &mut dyn Rig,
    plan: &SurveyPlan,
    record: &MoveRecord,
    from: &[f64],
    node: &[f64],
    modes: &[Mode],
    next: Option<&[f64]>,
    observer: &mut dyn FnMut(&[crate::rig::Sample]) -> bool,
    tell: &mut dyn FnMut(NodeStep),
) -> Result<(), MoveError> {
    let dt = 1.0 / plan.control_rate_hz;
    let mut buf = Vec::new();
    let pose = |k: f64| -> Vec<f64> {
        node.iter()
            .zip(from)
            .map(|(n, f)| n - k * (n - f))
            .collect()
    };
    let mut here = node.to_vec();
    if let Some(c) = counter_step(record.start_s, rig.now(), modes) {
        tell(NodeStep::Damping { freq_hz: c.freq_hz });
        // On the control grid: a goal takes effect at the tick it is sent on.
        let at = (c.at_s / dt).round() * dt;
        // A tenth of a second at a time (a stop is heard), on a clock of its own: a rig's
        // `now` may stop a hair short of where it was asked to go.
        let mut t = rig.now();
        while t < at {
            t = (t + 0.1).min(at);
            run_to(rig, t, &mut buf, observer)?;
        }
        match c.second {
            Some((half, first)) => {
                rig.command(&pose(first * c.fraction))?;
                let at = at + (half / dt).round() * dt;
                run_to(rig, at, &mut buf, observer)?;
                here = pose(c.fraction);
                rig.command(&here)?;
            }
            None => {
                here = pose(c.fraction);
                rig.command(&here)?;
            }
        }
    }
    let Some(next) = next else {
        return Ok(());
    };
    // The move on, shaped for every mode the node has (ZVD: robust to the modes' drift on the
    // way); without modes the next step's own settling moves the arm.
    // ZVD through a ZV (ZVDD): the modes shift by up to a quarter between nodes 30° apart
    // (the simulated elbow's from 5.3 to 3.9 Hz), where a ZVD alone leaves a tenth of a step's
    // ringing and this a few hundredths.
    let shapers: Vec<crate::shaping::Shaper> = modes
        .iter()
        .flat_map(|m| {
            let z = m.damping.unwrap_or(0.0);
            [
                crate::shaping::design::zvd(m.freq_hz, z).ok(),
                crate::shaping::design::zv(m.freq_hz, z).ok(),
            ]
        })
        .flatten()
        .collect();
    if shapers.is_empty() {
        return Ok(());
    }
    let Ok(chain) = crate::shaping::Shaper::chain(&shapers) else {
        return Ok(());
    };
    let spec = MoveSpec {
        from: here,
        to: next.to_vec(),
        shaper: Some(chain),
        window_s: 0.0,
        control_rate_hz: plan.control_rate_hz,
        limits: None,
    };
    let Ok(stream) = crate::method::moves::Stream::of_move(&spec, rig.joints()) else {
        return Ok(());
    };
    if stream.check(rig.joints()).is_err() {
        return Ok(());
    }
    let t0 = rig.now();
    for (k, goal) in stream.goals.iter().enumerate() {
        rig.command(goal)?;
        run_to(rig, t0 + (k + 1) as f64 * dt, &mut buf, observer)?;
    }
    rig.command(next)?;
    Ok(())
}

/// The survey proper: every node in visiting order, then the map.
fn visit_nodes(
    rig: &mut dyn Rig,
    plan: &SurveyPlan,
    mut progress: impl FnMut(&NodeDone),
    observer: &mut dyn FnMut(&[crate::rig::Sample]) -> bool,
    phase: &mut dyn FnMut(&NodePhase),
) -> Result<Surveyed, MoveError> {
    use std::cell::RefCell;
    let wall = Instant::now();
    let rig_start = rig.now();
    let limits: Vec<(f64, f64)> = rig
        .joints()
        .iter()
        .map(|j| (j.min_rad.to_degrees(), j.max_rad.to_degrees()))
        .collect();
    let points = grid_points(&plan.grid_deg);
    let order = visiting_order(&plan.grid_deg);
    let total = points.len();
    let mut found: Vec<Vec<Mode>> = vec![Vec::new(); total];
    let mut records: Vec<Option<MoveRecord>> = vec![None; total];
    let fs = rig.sample_rate_hz();
    rig.note(&RecordEvent::SurveyStart {
        t: rig.now(),
        grid_deg: plan.grid_deg.clone(),
    });
    // The first step into a node: the small probe where it has room, else the big step.
    let first_start = |node: &[f64]| -> Option<Vec<f64>> {
        (plan.probe_deg > 0.0)
            .then(|| approach(node, &limits, plan.probe_deg))
            .flatten()
            .or_else(|| approach(node, &limits, plan.approach_deg))
    };
    // Phases told, and the IMU's ringing while a step's settling waits for quiet.
    struct Told<'p> {
        phase: &'p mut dyn FnMut(&NodePhase),
        node: Option<(usize, Vec<f64>)>,
        total: usize,
        settling: bool,
        seen: Vec<crate::rig::Sample>,
        told_at: f64,
    }
    impl Told<'_> {
        fn tell(&mut self, step: NodeStep) {
            if let Some((done, pose)) = &self.node {
                (self.phase)(&NodePhase {
                    done: *done,
                    total: self.total,
                    pose_deg: pose.clone(),
                    step,
                });
            }
        }
        fn samples(&mut self, samples: &[crate::rig::Sample]) {
            if !self.settling || samples.is_empty() {
                return;
            }
            self.seen.extend_from_slice(samples);
            let now = samples.last().map_or(0.0, |s| s.t);
            let w = crate::rig::hardware::STILL_WINDOW_S;
            let first = self.seen.first().map_or(now, |s| s.t);
            if now - first >= w && now - self.told_at >= 1.0 {
                self.told_at = now;
                let (ringing_mps2, target_mps2) =
                    crate::rig::imu::quiet::ringing_and_target(&self.seen, now, w);
                if ringing_mps2.is_finite() && ringing_mps2 > target_mps2 {
                    self.tell(NodeStep::Ringing {
                        ringing_mps2,
                        target_mps2,
                    });
                }
                let old = self.seen.partition_point(|s| s.t < now - w);
                self.seen.drain(..old);
            }
        }
    }
    let told = RefCell::new(Told {
        phase,
        node: None,
        total,
        settling: false,
        seen: Vec::new(),
        told_at: f64::NEG_INFINITY,
    });
    let mut watched = |samples: &[crate::rig::Sample]| -> bool {
        told.borrow_mut().samples(samples);
        observer(samples)
    };
    for (done, &index) in order.iter().enumerate() {
        let node = &points[index];
        told.borrow_mut().node = Some((done, node.clone()));
        let from = approach(node, &limits, plan.approach_deg).ok_or_else(|| MoveError::NoRoom {
            approach_deg: plan.approach_deg,
            node_deg: node.clone(),
        })?;
        let rad = |v: &[f64]| -> Vec<f64> { v.iter().map(|d| d.to_radians()).collect() };
        let step = |from: &[f64]| MoveSpec {
            from: rad(from),
            to: rad(node),
            shaper: None,
            window_s: plan.window_s,
            control_rate_hz: plan.control_rate_hz,
            limits: None,
        };
        // A window that lost IMU samples is measured once more; if it loses them again, the
        // node is kept and marked.
        let measured = |rig: &mut dyn Rig,
                        from: &[f64],
                        watched: &mut dyn FnMut(&[crate::rig::Sample]) -> bool|
         -> Result<
            (
                MoveRecord,
                Option<crate::rig::imu::WindowQuality>,
                Vec<Mode>,
            ),
            MoveError,
        > {
            let size = from
                .iter()
                .zip(node)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let mut once = |rig: &mut dyn Rig| {
                let on_phase = |p: crate::method::moves::Phase| {
                    use crate::method::moves::Phase;
                    let mut t = told.borrow_mut();
                    t.settling = matches!(p, Phase::Settling);
                    t.seen.clear();
                    t.told_at = f64::NEG_INFINITY;
                    match p {
                        Phase::Settling => t.tell(NodeStep::Settling { step_deg: size }),
                        Phase::Streaming { .. } => t.tell(NodeStep::Stepping { step_deg: size }),
                        Phase::Measuring { window_s } => t.tell(NodeStep::Measuring { window_s }),
                        Phase::Arriving | Phase::Watching { .. } => {}
                    }
                };
                let mut heard = crate::method::moves::Phased(&mut *watched, on_phase);
                let r = execute_phased(rig, &step(from), &mut heard);
                told.borrow_mut().settling = false;
                r
            };
            let mut record = once(rig)?;
            let mut quality = window_quality(rig, &record);
            if quality.is_some_and(|q| q.is_lossy()) {
                record = once(rig)?;
                quality = window_quality(rig, &record);
            }
            let modes = measure(&record, 0.0, fs, &plan.analysis).modes;
            Ok((record, quality, modes))
        };
        let window_of = |r: &MoveRecord| [r.command_end_s, r.command_end_s + plan.window_s];
        // The probe first: where it finds every mode the analysis looks for, the big step could
        // not add one (its modes would be set aside), and is not made. Otherwise the big step
        // too, and the small step's modes are taken unless it found fewer, as ever.
        let probe_from = (plan.probe_deg > 0.0)
            .then(|| approach(node, &limits, plan.probe_deg))
            .flatten();
        let (record, last_from, last_modes, modes, window_s, quality) = match probe_from {
            Some(pf) => {
                let (probe, probe_quality, probed) = measured(rig, &pf, &mut watched)?;
                if probed.len() >= plan.analysis.max_modes {
                    let w = window_of(&probe);
                    (probe, pf, probed.clone(), probed, w, probe_quality)
                } else {
                    damp_and_travel(
                        rig,
                        plan,
                        &probe,
                        &rad(&pf),
                        &rad(node),
                        &probed,
                        Some(&rad(&from)),
                        &mut watched,
                        &mut |s| told.borrow_mut().tell(s),
                    )?;
                    let (big, big_quality, big_modes) = measured(rig, &from, &mut watched)?;
                    let chosen = if probed.len() >= big_modes.len() {
                        (probed, window_of(&probe), probe_quality)
                    } else {
                        (big_modes.clone(), window_of(&big), big_quality)
                    };
                    (big, from.clone(), big_modes, chosen.0, chosen.1, chosen.2)
                }
            }
            None => {
                let (big, big_quality, big_modes) = measured(rig, &from, &mut watched)?;
                let w = window_of(&big);
                (
                    big,
                    from.clone(),
                    big_modes.clone(),
                    big_modes,
                    w,
                    big_quality,
                )
            }
        };
        found[index] = modes;
        rig.note(&RecordEvent::SurveyNode {
            t: window_s[1],
            pose_deg: node.clone(),
            modes: found[index].clone(),
            window_s,
        });
        progress(&NodeDone {
            done,
            total,
            index,
            pose_deg: node.clone(),
            from_deg: from,
            found: found[index].clone(),
            window_s,
            lossy: quality.filter(|q| q.is_lossy()),
        });
        let next = order
            .get(done + 1)
            .and_then(|&j| first_start(&points[j]))
            .map(|p| rad(&p));
        damp_and_travel(
            rig,
            plan,
            &record,
            &rad(&last_from),
            &rad(node),
            &last_modes,
            next.as_deref(),
            &mut watched,
            &mut |s| told.borrow_mut().tell(s),
        )?;
        records[index] = Some(record);
    }
    let meta = Meta::now(
        &plan.profile_name,
        format!("survey on the {}", rig.describe()),
        rig.joints().iter().map(|j| j.name.clone()).collect(),
        plan.analysis.max_modes,
        rig.sample_rate_hz(),
        plan.window_s,
        plan.grid_deg.clone(),
    );
    let map = map_of_nodes(meta, &found).map_err(MoveError::Map)?;
    Ok(Surveyed {
        map,
        records: records.into_iter().flatten().collect(),
        rig_time_s: rig.now() - rig_start,
        wall_time_s: wall.elapsed().as_secs_f64(),
    })
}

/// Why a recording's survey could not be rebuilt ([`from_recording`]).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum RebuildError {
    #[error("the recording holds no IMU samples")]
    NoImu,
    #[error("the recording holds no survey")]
    NoSurvey,
    #[error("the survey has {nodes} nodes, more than the {MAX_NODES} a survey may visit")]
    TooManyNodes { nodes: usize },
    /// The recorded grid breaks a rule ([`check_grid`] says which).
    #[error("the survey's grid: {0}")]
    Grid(String),
    #[error("node {pose_deg:?} is not on the survey's grid")]
    OffGrid { pose_deg: Vec<f64> },
    #[error(transparent)]
    Map(#[from] BuildError),
}

/// A survey read back from a recording.
#[derive(Debug, Clone)]
pub struct Replayed {
    pub map: FrequencyMap,
    /// Nodes of the grid the recording holds (fewer than the grid when it was cut short).
    pub nodes_recorded: usize,
    /// Rig time the recorded survey took, s.
    pub rig_time_s: f64,
}

/// Rebuilds the map of the last survey in `recording` (of more than one node: a workbench
/// re-measurement of one node is not a survey): each node's residual window is analysed again
/// from the recorded samples, bit for bit what the live analysis saw, and the peaks are
/// associated across the grid as live. Nodes the recording lacks (cut short) are missing.
pub fn from_recording(
    recording: &crate::recording::Recording,
    profile: &crate::profile::Profile,
    source: String,
) -> Result<Replayed, RebuildError> {
    let analysis = &profile.analysis_config();
    let joints = &profile.joints;
    let sample_rate_hz = recording.sample_rate_hz().ok_or(RebuildError::NoImu)?;
    let survey = episodes(recording)
        .into_iter()
        .rev()
        .find_map(|e| match e {
            Episode::Survey(s) if !s.is_remeasure() => Some(s),
            _ => None,
        })
        .ok_or(RebuildError::NoSurvey)?;
    let nodes = &survey.nodes;
    if nodes.len() > MAX_NODES {
        return Err(RebuildError::TooManyNodes { nodes: nodes.len() });
    }
    let axes = survey
        .grid_deg
        .map_or_else(|| axes_of(nodes.iter().map(|n| n.pose_deg)), <[_]>::to_vec);
    // Checked before the grid is built: a recorded grid of 40 axes is 2⁴⁰ points.
    check_grid(&axes, joints.len()).map_err(RebuildError::Grid)?;
    let points = grid_points(&axes);
    let mut found: Vec<Vec<Mode>> = vec![Vec::new(); points.len()];
    for node in nodes {
        let pose = node.pose_deg;
        let Some(index) = points.iter().position(|p| distance(p, pose) < 1e-9) else {
            return Err(RebuildError::OffGrid {
                pose_deg: pose.to_vec(),
            });
        };
        let samples = recording.window(node.window_s[0], node.window_s[1]);
        found[index] = measure_window(samples, sample_rate_hz, analysis).0.modes;
    }
    let map = map_of(profile, &axes, &found, sample_rate_hz, source)?;
    Ok(Replayed {
        map,
        nodes_recorded: nodes.len(),
        rig_time_s: nodes.last().map_or(0.0, |n| n.window_s[1] - survey.t),
    })
}

/// The map of the modes `found` at each node of `axes` (row-major), associated across the grid,
/// with `profile`'s metadata.
pub fn map_of(
    profile: &crate::profile::Profile,
    axes: &[Vec<f64>],
    found: &[Vec<Mode>],
    sample_rate_hz: f64,
    source: String,
) -> Result<FrequencyMap, crate::map::BuildError> {
    let modes = profile.analysis.modes;
    let meta = Meta::now(
        &profile.name,
        source,
        profile.joints.iter().map(|j| j.name.clone()).collect(),
        modes,
        sample_rate_hz,
        profile.analysis.window_s,
        axes.to_vec(),
    );
    map_of_nodes(meta, found)
}

/// The nodes a survey under way has finished, as its [`NodeDone`]s tell them, and its grid:
/// what a stop keeps ([`keep_finished`]). The workbench and a recording's report follow a
/// survey with it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FinishedNodes {
    /// The grid of the survey under way or last run (a recording's own in a replay); `None`
    /// before any.
    pub grid: Option<Vec<Vec<f64>>>,
    /// The modes found at each node (row-major; `None`: not reached yet; empty when no whole
    /// survey runs).
    pub found: Vec<Option<Vec<Mode>>>,
}

impl FinishedNodes {
    /// A node measured (the first of a survey starts it afresh).
    pub fn node(&mut self, n: &NodeDone) {
        if n.done == 0 {
            self.found.clear();
        }
        self.found.resize(n.total, None);
        if let Some(slot) = self.found.get_mut(n.index) {
            *slot = Some(n.found.clone());
        }
    }

    /// The grid, or `default` (the profile's) before any survey.
    pub fn grid_or<'a>(&'a self, default: &'a [Vec<f64>]) -> &'a [Vec<f64>] {
        self.grid.as_deref().unwrap_or(default)
    }
}

/// What a survey stopped part way keeps ([`keep_finished`]).
#[derive(Debug, Clone)]
pub enum Kept {
    /// There was no map: the finished nodes make one (the others missing).
    New(FrequencyMap),
    /// The map has the survey's grid: the finished nodes replace theirs in it.
    Replaced(FrequencyMap),
}

/// Why a survey stopped part way keeps none of its finished nodes ([`keep_finished`]).
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum KeepError {
    #[error("the finished nodes do not make a map: {0}")]
    NoMap(BuildError),
    #[error("the finished nodes do not fit: {0}")]
    Misfit(BuildError),
    #[error("the {done} finished nodes are not kept: the map has another grid")]
    OtherGrid { done: usize },
}

/// What a survey stopped or failed part way keeps, the one rule for the workbench and a
/// recording's report: the modes `found` at its finished nodes (row-major over `grid`; `None`:
/// not reached) make the map when there is none, or replace those nodes of `map` when it has
/// the survey's grid. The map made says it is `what`, cut short after so many nodes. `None`:
/// nothing to keep (no node finished, or `found` is not over `grid`).
pub fn keep_finished(
    profile: &crate::profile::Profile,
    map: Option<&FrequencyMap>,
    grid: &[Vec<f64>],
    found: &[Option<Vec<Mode>>],
    sample_rate_hz: f64,
    what: &str,
) -> Option<Result<Kept, KeepError>> {
    let done = found.iter().filter(|f| f.is_some()).count();
    if done == 0 || found.len() != grid.iter().map(Vec::len).product::<usize>() {
        return None;
    }
    let source = format!("{what}, cut short after {done} of {} nodes", found.len());
    let modes: Vec<Vec<Mode>> = found
        .iter()
        .map(|f| f.clone().unwrap_or_default())
        .collect();
    let partial = match map_of(profile, grid, &modes, sample_rate_hz, source) {
        Ok(m) => m,
        Err(e) => return Some(Err(KeepError::NoMap(e))),
    };
    Some(match map {
        None => Ok(Kept::New(partial)),
        Some(map) if map.meta.axes_deg == grid => {
            let mut nodes = map.nodes().to_vec();
            for (i, f) in found.iter().enumerate() {
                if f.is_some() {
                    nodes[i] = partial.node(i).to_vec();
                }
            }
            map.with_nodes(nodes)
                .map(Kept::Replaced)
                .map_err(KeepError::Misfit)
        }
        Some(_) => Err(KeepError::OtherGrid { done }),
    })
}

/// The one way a survey's map is made: the modes `found` at each node of the grid in `meta`
/// (row-major), associated across the grid.
fn map_of_nodes(meta: Meta, found: &[Vec<Mode>]) -> Result<FrequencyMap, crate::map::BuildError> {
    let nodes = associate(&meta.axes_deg, found, meta.modes);
    FrequencyMap::new(meta, nodes)
}

/// The grid axes that poses lie on: each joint's distinct angles, increasing.
fn axes_of<'a>(poses: impl Iterator<Item = &'a [f64]>) -> Vec<Vec<f64>> {
    let mut axes: Vec<Vec<f64>> = Vec::new();
    for pose in poses {
        axes.resize(pose.len().max(axes.len()), Vec::new());
        for (axis, &v) in axes.iter_mut().zip(pose) {
            if !axis.iter().any(|a| (a - v).abs() < 1e-9) {
                axis.push(v);
            }
        }
    }
    axes.iter_mut().for_each(|a| a.sort_by(f64::total_cmp));
    axes
}

/// Assigns the peaks found at each node to modes 1..=`modes` consistently across the grid.
/// Where a node found every mode, they are in order of frequency (mode 1 the lowest, the base
/// mode). Where it found fewer, each peak goes to the mode whose frequency at the nearest
/// complete node is closest (in ratio), and the others are missing: a gap is never filled with
/// a neighbour's peak here (interpolation fills gaps, and knows it does).
pub(crate) fn associate(
    axes: &[Vec<f64>],
    found: &[Vec<Mode>],
    modes: usize,
) -> Vec<Vec<Option<Mode>>> {
    // A peak no shaper could be designed for (outside the physical band) is not a mode.
    let found: Vec<Vec<Mode>> = found
        .iter()
        .map(|peaks| {
            peaks
                .iter()
                .copied()
                .filter(|m| crate::map::check_mode(m).is_ok())
                .collect()
        })
        .collect();
    let found = &found[..];
    let points = grid_points(axes);
    let complete: Vec<usize> = (0..found.len())
        .filter(|&i| found[i].len() >= modes)
        .collect();
    found
        .iter()
        .enumerate()
        .map(|(i, peaks)| {
            let mut slots: Vec<Option<Mode>> = vec![None; modes];
            if peaks.len() >= modes {
                // The analysis returns peaks in order of frequency.
                for (slot, peak) in slots.iter_mut().zip(peaks) {
                    *slot = Some(*peak);
                }
                return slots;
            }
            let Some(&reference) = complete.iter().min_by(|&&a, &&b| {
                distance(&points[a], &points[i]).total_cmp(&distance(&points[b], &points[i]))
            }) else {
                // No complete node anywhere: take the peaks in order.
                for (slot, peak) in slots.iter_mut().zip(peaks) {
                    *slot = Some(*peak);
                }
                return slots;
            };
            for peak in peaks {
                let best = (0..modes).filter(|&k| slots[k].is_none()).min_by(|&a, &b| {
                    let gap = |k: usize| (peak.freq_hz / found[reference][k].freq_hz).ln().abs();
                    gap(a).total_cmp(&gap(b))
                });
                if let Some(k) = best {
                    slots[k] = Some(*peak);
                }
            }
            slots
        })
        .collect()
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{JointInfo, RigError, Sample};

    /// The simulator with an IMU that loses 5 % of the samples of its first `lossy` windows.
    struct Lossy {
        sim: crate::rig::sim::SimRig,
        lossy: usize,
        asked: std::cell::Cell<usize>,
        moves: usize,
    }

    impl Rig for Lossy {
        fn describe(&self) -> String {
            "lossy".into()
        }
        fn joints(&self) -> &[JointInfo] {
            self.sim.joints()
        }
        fn sample_rate_hz(&self) -> f64 {
            self.sim.sample_rate_hz()
        }
        fn now(&self) -> f64 {
            self.sim.now()
        }
        fn has_truth(&self) -> bool {
            false
        }
        fn command(&mut self, goal: &[f64]) -> Result<(), RigError> {
            self.sim.command(goal)
        }
        fn advance(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
            self.sim.advance(until_s, out)
        }
        fn settle_at(
            &mut self,
            pose: &[f64],
            observer: &mut dyn FnMut(&[Sample]) -> bool,
        ) -> Result<(), RigError> {
            self.sim.settle_at(pose, observer)
        }
        fn note(&mut self, event: &RecordEvent) {
            self.moves += usize::from(matches!(event, RecordEvent::MoveStart { .. }));
        }
        fn imu_filled_between(&self, from_s: f64, to_s: f64) -> Option<usize> {
            let k = self.asked.get();
            self.asked.set(k + 1);
            let samples = (to_s - from_s) * self.sample_rate_hz();
            Some(if k < self.lossy {
                (0.05 * samples) as usize
            } else {
                0
            })
        }
    }

    fn lossy_survey(lossy: usize) -> (Vec<NodeDone>, usize) {
        let profile = crate::profile::Profile::resolve(Some("sim")).unwrap();
        let sim = crate::rig::sim::SimRig::new(&profile, crate::rig::Pace::AsFastAsPossible);
        let mut rig = Lossy {
            sim: sim.unwrap(),
            lossy,
            asked: 0.into(),
            moves: 0,
        };
        let mut plan = SurveyPlan::from_profile(&profile, Some(vec![vec![30.0], vec![30.0]]));
        plan.probe_deg = 0.0;
        let mut nodes = Vec::new();
        run(&mut rig, &plan, |n| nodes.push(n.clone())).unwrap();
        (nodes, rig.moves)
    }

    #[test]
    fn a_lossy_node_window_is_measured_again_and_marked_if_lossy_again() {
        let (clean, moves) = lossy_survey(0);
        assert_eq!((clean[0].lossy, moves), (None, 1));
        // Lossy once: measured again, and the second window is clean.
        let (again, moves) = lossy_survey(1);
        assert_eq!((again[0].lossy, moves), (None, 2));
        assert!(!again[0].found.is_empty());
        // Lossy twice: kept, and marked.
        let (marked, moves) = lossy_survey(2);
        assert_eq!(moves, 2);
        let q = marked[0].lossy.unwrap();
        assert!(q.to_string().starts_with("lossy: 5.0 %"), "{q}");
        assert!(
            marked[0]
                .summary()
                .ends_with("[lossy: 5.0 % dropped, measured twice]")
        );
        assert!(!marked[0].found.is_empty());
    }

    fn mode(f: f64) -> Mode {
        Mode {
            freq_hz: f,
            damping: Some(0.02),
            amplitude: 1.0,
            snr_db: 30.0,
        }
    }

    #[test]
    fn approach_steps_into_every_node_within_limits() {
        let limits = [(-10.0, 100.0), (-10.0, 100.0)];
        assert_eq!(
            approach(&[0.0, 90.0], &limits, 20.0),
            Some(vec![20.0, 70.0])
        );
        assert_eq!(
            approach(&[45.0, 5.0], &limits, 20.0),
            Some(vec![25.0, 25.0])
        );
        assert_eq!(
            approach(&[45.0, 45.0], &limits, 20.0),
            Some(vec![25.0, 65.0])
        );
        assert_eq!(approach(&[0.0], &[(0.0, 10.0)], 20.0), None);
    }

    #[test]
    fn the_estimate_counts_every_part_of_a_node_and_the_first_settle_on_hardware() {
        let profile = crate::profile::Profile::resolve(Some("sim")).unwrap();
        let plan = SurveyPlan::from_profile(&profile, None);
        let joints = crate::rig::JointInfo::of_profile(&profile);
        let hw = estimate(&plan, &joints, true);
        let sim = estimate(&plan, &joints, false);
        assert_eq!(hw.nodes, 16);
        let n = hw.per_node;
        let parts = n.travel_s + n.quiet_s + n.step_s + n.window_s + n.damping_s + n.watch_s;
        assert!((n.total_s - parts).abs() < 1e-9);
        assert_eq!(n.window_s, plan.window_s);
        assert!(n.quiet_s > 0.0 && sim.per_node.quiet_s == 0.0);
        assert!(hw.first_settle_s > 0.0 && sim.first_settle_s == 0.0);
        let total = hw.first_settle_s + 16.0 * n.total_s - n.travel_s;
        assert!((hw.total_s - total).abs() < 1e-9);
        // The default survey on the simulator measures 5.2 s a node; the estimate is near.
        assert!((4.5..7.5).contains(&sim.per_node.total_s), "{sim:?}");
        assert!(
            hw.describe().starts_with("16 nodes, about "),
            "{}",
            hw.describe()
        );
    }

    #[test]
    fn the_counter_step_comes_a_whole_number_of_periods_after_the_step() {
        // One mode: no ZV; the step back is e^(−σ·nT) of the step.
        let m = Mode {
            freq_hz: 2.0,
            damping: Some(0.02),
            amplitude: 1.0,
            snr_db: 30.0,
        };
        let c = counter_step(1.0, 5.1, &[m]).unwrap();
        let (wd, sigma) = decay(&m);
        let period = std::f64::consts::TAU / wd;
        let n = (c.at_s - 1.0) / period;
        assert!((n - n.round()).abs() < 1e-9 && c.at_s >= 5.1, "{c:?}");
        assert!((c.fraction - (-sigma * (c.at_s - 1.0)).exp()).abs() < 1e-12);
        assert_eq!(c.second, None);
        // Two modes: the ringing one is cancelled, through a ZV for the other.
        let c = counter_step(1.0, 5.1, &[m, mode(5.0)]).unwrap();
        assert_eq!(c.freq_hz, 2.0);
        let (half, first) = c.second.unwrap();
        assert!(
            (half - 0.1).abs() < 1e-9 && (0.5..0.6).contains(&first),
            "{c:?}"
        );
        assert!(counter_step(1.0, 5.1, &[]).is_none());
    }

    #[test]
    fn the_order_snakes_through_the_grid() {
        let axes = vec![vec![0.0, 1.0, 2.0], vec![0.0, 1.0]];
        assert_eq!(visiting_order(&axes), vec![0, 1, 3, 2, 4, 5]);
    }

    #[test]
    fn a_lone_peak_joins_the_mode_it_resembles() {
        let axes = vec![vec![0.0, 30.0], vec![0.0]];
        let found = vec![vec![mode(1.9), mode(3.8)], vec![mode(3.6)]];
        let nodes = associate(&axes, &found, 2);
        assert_eq!(nodes[1][0], None, "mode 1 missing, not borrowed");
        assert_eq!(nodes[1][1].unwrap().freq_hz, 3.6);
        let found = vec![vec![mode(1.9), mode(3.8)], vec![mode(2.0)], vec![]];
        let axes = vec![vec![0.0, 30.0, 60.0], vec![0.0]];
        let nodes = associate(&axes, &found, 2);
        assert_eq!(nodes[1][0].unwrap().freq_hz, 2.0);
        assert_eq!(nodes[1][1], None);
        assert_eq!(nodes[2], vec![None, None]);
    }
}
