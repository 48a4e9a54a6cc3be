//! The survey (the paper's steps 1–5): a raw step into every pose of a grid, the residual at
//! each analysed, and the modes associated across the grid into a frequency map.
#![allow(
    clippy::indexing_slicing,
    reason = "per joint, mode and table: lengths the profile check fixed on load or that were built alongside"
)]

use std::time::Instant;

use crate::analysis::{AnalysisConfig, Mode};
use crate::map::{BuildError, FrequencyMap, Meta, grid_points};
use crate::method::moves::{
    MoveError, MoveRecord, MoveSpec, execute_observed, measure, measure_window, window_quality,
};
use crate::recording::RecordEvent;
use crate::recording::episodes::{Episode, episodes};
use crate::rig::Rig;
use crate::rig::imu::is_lossy;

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
    /// `"lossy: …"` when that window lost IMU samples even when measured again.
    pub lossy: Option<String>,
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
            .as_ref()
            .map_or(String::new(), |q| format!(" [{q}, measured twice]"))
    }
}

/// The survey's outcome.
#[derive(Debug, Clone)]
pub struct Survey {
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
) -> Result<Survey, MoveError> {
    run_observed(rig, plan, progress, &mut |_| true)
}

/// [`run`], showing `observer` every new sample (see [`crate::method::moves::execute_observed`]).
pub(crate) fn run_observed(
    rig: &mut dyn Rig,
    plan: &SurveyPlan,
    progress: impl FnMut(&NodeDone),
    observer: &mut dyn FnMut(&[crate::rig::Sample]) -> bool,
) -> Result<Survey, MoveError> {
    if !rig.has_imu() {
        return Err(MoveError::NoImu);
    }
    plan.check(rig.joints().len())?;
    let survey = visit_nodes(rig, plan, progress, observer);
    // Whether it finished or not: a replay knows where the survey's steps end.
    rig.note(&RecordEvent::SurveyEnd {
        t: rig.now(),
        completed: survey.is_ok(),
    });
    survey
}

/// The survey proper: every node in visiting order, then the map.
fn visit_nodes(
    rig: &mut dyn Rig,
    plan: &SurveyPlan,
    mut progress: impl FnMut(&NodeDone),
    observer: &mut dyn FnMut(&[crate::rig::Sample]) -> bool,
) -> Result<Survey, MoveError> {
    let wall = Instant::now();
    let rig_start = rig.now();
    let limits: Vec<(f64, f64)> = rig
        .joints()
        .iter()
        .map(|j| (j.min_rad.to_degrees(), j.max_rad.to_degrees()))
        .collect();
    let points = grid_points(&plan.grid_deg);
    let order = visiting_order(&plan.grid_deg);
    let mut found: Vec<Vec<Mode>> = vec![Vec::new(); points.len()];
    let mut records: Vec<Option<MoveRecord>> = vec![None; points.len()];
    rig.note(&RecordEvent::SurveyStart {
        t: rig.now(),
        grid_deg: plan.grid_deg.clone(),
    });
    for (done, &index) in order.iter().enumerate() {
        let node = &points[index];
        let from = approach(node, &limits, plan.approach_deg).ok_or_else(|| MoveError::NoRoom {
            approach_deg: plan.approach_deg,
            node_deg: node.clone(),
        })?;
        let step = |from: &[f64]| MoveSpec {
            from: from.iter().map(|d| d.to_radians()).collect(),
            to: node.iter().map(|d| d.to_radians()).collect(),
            shaper: None,
            window_s: plan.window_s,
            control_rate_hz: plan.control_rate_hz,
            limits: None,
        };
        // A window that lost IMU samples is measured once more; if it loses them again, the
        // node is kept and marked.
        let mut measured =
            |rig: &mut dyn Rig, from: &[f64]| -> Result<(MoveRecord, Option<String>), MoveError> {
                let mut record = execute_observed(rig, &step(from), observer)?;
                let mut quality = window_quality(rig, &record);
                if quality.as_deref().is_some_and(is_lossy) {
                    record = execute_observed(rig, &step(from), observer)?;
                    quality = window_quality(rig, &record);
                }
                Ok((record, quality))
            };
        let (record, mut quality) = measured(rig, &from)?;
        let mut modes = measure(&record, 0.0, rig.sample_rate_hz(), &plan.analysis).modes;
        let mut window_s = [record.command_end_s, record.command_end_s + plan.window_s];
        if plan.probe_deg > 0.0
            && let Some(probe_from) = approach(node, &limits, plan.probe_deg)
        {
            let (probe, probe_quality) = measured(rig, &probe_from)?;
            let probed = measure(&probe, 0.0, rig.sample_rate_hz(), &plan.analysis).modes;
            // The small step's modes, unless it found fewer than the big one.
            if probed.len() >= modes.len() {
                modes = probed;
                window_s = [probe.command_end_s, probe.command_end_s + plan.window_s];
                quality = probe_quality;
            }
        }
        found[index] = modes;
        records[index] = Some(record);
        rig.note(&RecordEvent::SurveyNode {
            t: window_s[1],
            pose_deg: node.clone(),
            modes: found[index].clone(),
            window_s,
        });
        progress(&NodeDone {
            done,
            total: points.len(),
            index,
            pose_deg: node.clone(),
            from_deg: from,
            found: found[index].clone(),
            window_s,
            lossy: quality.filter(|q| is_lossy(q)),
        });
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
    Ok(Survey {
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
        assert_eq!((clean[0].lossy.clone(), moves), (None, 1));
        // Lossy once: measured again, and the second window is clean.
        let (again, moves) = lossy_survey(1);
        assert_eq!((again[0].lossy.clone(), moves), (None, 2));
        assert!(!again[0].found.is_empty());
        // Lossy twice: kept, and marked.
        let (marked, moves) = lossy_survey(2);
        assert_eq!(moves, 2);
        let q = marked[0].lossy.clone().unwrap();
        assert!(q.starts_with("lossy: 5.0 %"), "{q}");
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
