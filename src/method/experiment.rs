//! The paper's experiment (Table I): from (0°, 0°) to poses A, B and C, one raw and one shaped
//! move each; and the robustness sweep that tells a user which shaper to choose. Every figure
//! comes from the IMU alone (a real arm has no laser tracker), with the truth channel's beside
//! it where the rig has one.

use serde::Serialize;

use crate::analysis::AnalysisConfig;
use crate::map::FrequencyMap;
use crate::method::moves::{
    MoveError, MoveSpec, Residual, Unwatched, execute, execute_measured, tip_p2p_mm,
};
use crate::method::plan;
use crate::rig::Rig;
use crate::rig::imu::WindowQuality;
use crate::schedule::{ChainMode, Policy, ScheduleError, ShaperType, design_for};
use crate::shaping::{Shaper, ShaperKind};

/// One of the paper's poses and its Table I row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperPose {
    pub name: &'static str,
    pub to_deg: [f64; 2],
    pub raw_mm: f64,
    pub shaped_mm: f64,
    pub reduction_pct: f64,
}

/// The paper's Table I.
pub const PAPER: [PaperPose; 3] = [
    PaperPose {
        name: "A",
        to_deg: [45.0, 45.0],
        raw_mm: 304.0,
        shaped_mm: 29.8,
        reduction_pct: 90.2,
    },
    PaperPose {
        name: "B",
        to_deg: [15.0, 15.0],
        raw_mm: 387.0,
        shaped_mm: 11.1,
        reduction_pct: 97.1,
    },
    PaperPose {
        name: "C",
        to_deg: [75.0, 60.0],
        raw_mm: 218.0,
        shaped_mm: 36.4,
        reduction_pct: 83.3,
    },
];

/// Where every move of the experiment starts.
pub const START_DEG: [f64; 2] = [0.0, 0.0];

/// How the experiment's moves are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    pub window_s: f64,
    pub control_rate_hz: f64,
    pub sample_rate_hz: f64,
    /// How residual windows are analysed (the settling band, the tilt correction's arm).
    pub analysis: AnalysisConfig,
}

/// One pose's raw and shaped moves. The truth channel's figures (`raw_mm`, `shaped_mm`,
/// `reduction_pct`) are null without one; the IMU's are null where a window held no mode to
/// estimate the displacement by.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    pub name: String,
    pub to_deg: Vec<f64>,
    pub raw_mm: Option<f64>,
    pub shaped_mm: Option<f64>,
    pub reduction_pct: Option<f64>,
    pub imu_raw_mm: Option<f64>,
    pub imu_shaped_mm: Option<f64>,
    pub imu_reduction_pct: Option<f64>,
    /// From the command's start until the tip stays within the settling band (IMU), s.
    pub raw_settle_s: Option<f64>,
    pub shaped_settle_s: Option<f64>,
    /// Whether those lie past the window's end, extrapolated from the modes' decay.
    pub raw_settle_extrapolated: bool,
    pub shaped_settle_extrapolated: bool,
    /// The IMU windows' quality (`"ok"`, `"lossy: …"`), where the rig's IMU can lose samples.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_quality: Option<WindowQuality>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shaped_quality: Option<WindowQuality>,
    pub time_penalty_s: f64,
    /// With refinement: the refined chain's residual (truth and IMU), their reductions, and
    /// the trials it took.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined_reduction_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined_imu_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined_imu_reduction_pct: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refined_settle_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trials: Option<usize>,
}

#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error(transparent)]
    Move(#[from] MoveError),
    #[error(transparent)]
    Schedule(#[from] ScheduleError),
    #[error(transparent)]
    Refine(#[from] crate::method::refine::RefineError),
    #[error("the rig has no truth channel: the residual amplitude needs the tip position")]
    NoTruth,
}

fn spec(to_deg: &[f64], shaper: Option<Shaper>, setup: &Setup) -> MoveSpec {
    MoveSpec {
        from: START_DEG.iter().map(|d| d.to_radians()).collect(),
        to: to_deg.iter().map(|d| d.to_radians()).collect(),
        shaper,
        window_s: setup.window_s,
        control_rate_hz: setup.control_rate_hz,
        limits: None,
    }
}

/// True tip residual (mm, peak-to-peak) of one move from [`START_DEG`] to `to_deg`; an error
/// on a rig without a truth channel.
pub fn residual_mm(
    rig: &mut dyn Rig,
    to_deg: &[f64],
    shaper: Option<Shaper>,
    setup: &Setup,
) -> Result<f64, ExperimentError> {
    let record = execute(rig, &spec(to_deg, shaper, setup))?;
    tip_p2p_mm(record.residual()).ok_or(ExperimentError::NoTruth)
}

/// The measured residual (IMU estimate, truth where there is one, settling times) of one move
/// from [`START_DEG`] to `to_deg`.
pub fn residual(
    rig: &mut dyn Rig,
    to_deg: &[f64],
    shaper: Option<Shaper>,
    setup: &Setup,
) -> Result<Residual, ExperimentError> {
    if !rig.has_imu() {
        return Err(MoveError::NoImu.into());
    }
    let spec = spec(to_deg, shaper, setup);
    let measured = execute_measured(rig, &spec, &setup.analysis, &mut Unwatched)?;
    Ok(measured.residual)
}

fn reduction(raw: f64, shaped: f64) -> f64 {
    100.0 * (1.0 - shaped / raw)
}

/// The reduction where both figures are known.
fn reduction_of(raw: Option<f64>, shaped: Option<f64>) -> Option<f64> {
    raw.zip(shaped).map(|(r, s)| reduction(r, s))
}

/// One step of the experiment, told as it begins (for progress: the library never prints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step<'a> {
    /// A move from [`START_DEG`] to the pose: raw (`shaper` none) or shaped, its chain's
    /// frequencies off by `error_pct` (the robustness sweep; 0 otherwise).
    Move {
        pose: &'a str,
        shaper: Option<ShaperType>,
        error_pct: f64,
    },
    /// A refinement trial of the pose's chain, just finished.
    Trial {
        pose: &'a str,
        trial: crate::method::refine::Trial,
    },
    /// The pose's move again, with the refined chain.
    Refined { pose: &'a str },
}

impl std::fmt::Display for Step<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Step::Move {
                pose, shaper: None, ..
            } => write!(f, "raw move to {pose}"),
            Step::Move {
                pose,
                shaper: Some(kind),
                error_pct,
            } if *error_pct != 0.0 => {
                write!(
                    f,
                    "{kind} move to {pose}, frequencies off by {error_pct:+}%"
                )
            }
            Step::Move {
                pose,
                shaper: Some(kind),
                ..
            } => write!(f, "{kind} move to {pose}"),
            Step::Trial { pose, trial } => write!(
                f,
                "refine {pose}: trial {}/{}: IMU score {:.2} mm, best {:.2} mm",
                trial.trial, trial.of, trial.score_mm, trial.best_mm
            ),
            Step::Refined { pose } => write!(f, "refined move to {pose}"),
        }
    }
}

/// What every study of the experiment shares: the rig it moves, the policy the map is read
/// by, and how a move is measured.
pub struct Bench<'a> {
    pub rig: &'a mut dyn Rig,
    pub policy: &'a Policy,
    pub setup: &'a Setup,
}

/// Table I: a raw and a map-shaped move to each of the paper's poses, each row pushed to `rows`
/// as soon as it is measured (a failure keeps the rows before it) and each step told.
pub fn table(
    bench: &mut Bench<'_>,
    map: &FrequencyMap,
    rows: &mut Vec<Row>,
    on_step: &mut dyn FnMut(Step),
) -> Result<(), ExperimentError> {
    let (rig, policy, setup) = (&mut *bench.rig, bench.policy, bench.setup);
    for p in &PAPER {
        let chain = plan::chain(map, &START_DEG, &p.to_deg, policy, false)?.shaper;
        let mv = |shaper| Step::Move {
            pose: p.name,
            shaper,
            error_pct: 0.0,
        };
        on_step(mv(None));
        let raw = residual(rig, &p.to_deg, None, setup)?;
        let time_penalty_s = chain.duration();
        on_step(mv(Some(policy.kind)));
        let shaped = residual(rig, &p.to_deg, Some(chain), setup)?;
        rows.push(Row {
            name: p.name.to_string(),
            to_deg: p.to_deg.to_vec(),
            raw_mm: raw.tip_p2p_mm,
            shaped_mm: shaped.tip_p2p_mm,
            reduction_pct: reduction_of(raw.tip_p2p_mm, shaped.tip_p2p_mm),
            imu_raw_mm: raw.imu_tip_p2p_mm,
            imu_shaped_mm: shaped.imu_tip_p2p_mm,
            imu_reduction_pct: reduction_of(raw.imu_tip_p2p_mm, shaped.imu_tip_p2p_mm),
            raw_settle_s: raw.settle_s,
            shaped_settle_s: shaped.settle_s,
            raw_settle_extrapolated: raw.settle_extrapolated,
            shaped_settle_extrapolated: shaped.settle_extrapolated,
            raw_quality: raw.quality,
            shaped_quality: shaped.quality,
            time_penalty_s,
            refined_mm: None,
            refined_reduction_pct: None,
            refined_imu_mm: None,
            refined_imu_reduction_pct: None,
            refined_settle_s: None,
            trials: None,
        });
    }
    Ok(())
}

/// One line of the robustness sweep: every shaper's reduction with the map's frequencies off by
/// `error_pct`, per pose (A, B, C) and on average, from the IMU (null for a window that held
/// no mode to estimate by; the mean is over the others), and by the truth where there is one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Robustness {
    pub error_pct: f64,
    pub shaper: ShaperKind,
    pub reduction_pct: Vec<Option<f64>>,
    pub mean_reduction_pct: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth_reduction_pct: Option<Vec<f64>>,
}

/// Sweeps a deliberate frequency error over the map's modes for each shaper kind, each line
/// pushed to `out` as soon as it is measured (a failure keeps the lines before it).
pub fn robustness(
    bench: &mut Bench<'_>,
    map: &FrequencyMap,
    (kinds, errors_pct): (&[ShaperKind], &[f64]),
    out: &mut Vec<Robustness>,
    on_step: &mut dyn FnMut(Step),
) -> Result<(), ExperimentError> {
    let (rig, policy, setup) = (&mut *bench.rig, bench.policy, bench.setup);
    let raw: Vec<Residual> = PAPER
        .iter()
        .map(|p| {
            on_step(Step::Move {
                pose: p.name,
                shaper: None,
                error_pct: 0.0,
            });
            residual(rig, &p.to_deg, None, setup)
        })
        .collect::<Result<_, _>>()?;
    for &kind in kinds {
        for &e in errors_pct {
            let mut reductions = Vec::new();
            let mut truth = Vec::new();
            for (p, raw) in PAPER.iter().zip(&raw) {
                let modes: Vec<ChainMode> = plan::chain(map, &p.to_deg, &p.to_deg, policy, false)?
                    .modes
                    .iter()
                    .map(|m| ChainMode {
                        freq_hz: m.freq_hz * (1.0 + e / 100.0),
                        kind,
                        ..*m
                    })
                    .collect();
                let policy = Policy {
                    kind: kind.into(),
                    ..*policy
                };
                let chain = design_for(map, &START_DEG, &p.to_deg, &policy, &modes)?;
                on_step(Step::Move {
                    pose: p.name,
                    shaper: Some(kind.into()),
                    error_pct: e,
                });
                let shaped = residual(rig, &p.to_deg, Some(chain), setup)?;
                reductions.push(reduction_of(raw.imu_tip_p2p_mm, shaped.imu_tip_p2p_mm));
                truth.push(reduction_of(raw.tip_p2p_mm, shaped.tip_p2p_mm));
            }
            let known: Vec<f64> = reductions.iter().flatten().copied().collect();
            out.push(Robustness {
                error_pct: e,
                shaper: kind,
                mean_reduction_pct: if known.is_empty() {
                    f64::NAN
                } else {
                    known.iter().sum::<f64>() / known.len() as f64
                },
                reduction_pct: reductions,
                truth_reduction_pct: truth.into_iter().collect(),
            });
        }
    }
    Ok(())
}

/// Refines the chain of each of the paper's moves (`quell experiment --refine`), stores the
/// corrections in `map`, and measures the move again with the map's corrected chain. A failure
/// keeps what was finished: the corrections stored, the rows measured again.
/// Each trial and move is told to `on_step` as it goes.
pub fn refine_rows(
    bench: &mut Bench<'_>,
    map: &mut FrequencyMap,
    (band, max_trials): ((f64, f64), usize),
    rows: &mut [Row],
    on_step: &mut dyn FnMut(Step),
) -> Result<(), ExperimentError> {
    let (rig, policy, setup) = (&mut *bench.rig, bench.policy, bench.setup);
    let refine_setup = crate::method::refine::RefineSetup {
        window_s: setup.window_s,
        control_rate_hz: setup.control_rate_hz,
        sample_rate_hz: setup.sample_rate_hz,
        band,
        max_trials,
        analysis: setup.analysis,
    };
    for row in rows.iter_mut() {
        let refined = crate::method::refine::refine(
            rig,
            map,
            policy,
            &START_DEG,
            &row.to_deg,
            &refine_setup,
            &mut |trial| {
                on_step(Step::Trial {
                    pose: &row.name,
                    trial: *trial,
                })
            },
        )?;
        row.trials = Some(refined.correction.trials);
        map.set_correction(refined.correction);
    }
    for row in rows.iter_mut() {
        let chain = plan::chain(map, &START_DEG, &row.to_deg, policy, false)?.shaper;
        on_step(Step::Refined { pose: &row.name });
        let refined = residual(rig, &row.to_deg, Some(chain), setup)?;
        row.refined_mm = refined.tip_p2p_mm;
        row.refined_reduction_pct = reduction_of(row.raw_mm, refined.tip_p2p_mm);
        row.refined_imu_mm = refined.imu_tip_p2p_mm;
        row.refined_imu_reduction_pct = reduction_of(row.imu_raw_mm, refined.imu_tip_p2p_mm);
        row.refined_settle_s = refined.settle_s;
    }
    Ok(())
}
