//! The random-move benchmark (`quell experiment --random N --seed S`): the paper's Table I is
//! three moves from one start, but a user's arm makes arbitrary ones. Each random move is made
//! raw and with every variant asked for (a schedule and a shaper type), and the residuals are
//! summarised per variant: mean, worst and median reduction, the time penalty, and the move +
//! settle time against the raw step's.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

use crate::map::FrequencyMap;
use crate::method::experiment::{Bench, ExperimentError, Setup};
use crate::method::moves::{MoveSpec, Residual, Unwatched, execute_measured};
use crate::method::plan::chain;
use crate::rig::{JointInfo, Rig};
use crate::schedule::{Policy, Schedule, ShaperType};

/// The box random moves are drawn in, degrees (the paper's poses lie in it), within each
/// joint's limits.
pub(crate) const BOX_DEG: (f64, f64) = (0.0, 90.0);
/// Least travel of a random move on at least one joint, degrees: a smaller one barely rings.
pub(crate) const MIN_TRAVEL_DEG: f64 = 15.0;

/// One point-to-point move, degrees.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RandomMove {
    pub from_deg: Vec<f64>,
    pub to_deg: Vec<f64>,
}

/// `n` random moves for `joints`, the same for the same `seed`: start and target uniform in
/// [`BOX_DEG`] (within the limits), at least [`MIN_TRAVEL_DEG`] on one joint, whole tenths
/// of a degree (so that a report's poses can be typed back in).
pub fn random_moves(joints: &[JointInfo], n: usize, seed: u64) -> Vec<RandomMove> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let bounds: Vec<(f64, f64)> = joints
        .iter()
        .map(|j| {
            let (lo, hi) = (j.min_rad.to_degrees(), j.max_rad.to_degrees());
            let (a, b) = (BOX_DEG.0.max(lo), BOX_DEG.1.min(hi));
            if a < b { (a, b) } else { (lo, hi) }
        })
        .collect();
    let draw = |rng: &mut Xoshiro256PlusPlus| -> Vec<f64> {
        bounds
            .iter()
            .map(|&(lo, hi)| ((rng.random_range(lo..=hi) * 10.0).round() / 10.0).clamp(lo, hi))
            .collect()
    };
    let mut out = Vec::with_capacity(n);
    // Bounded: a joint range too small for the least travel still ends.
    for _ in 0..n.saturating_mul(1000) {
        if out.len() == n {
            break;
        }
        let from = draw(&mut rng);
        let to = draw(&mut rng);
        let travel = from
            .iter()
            .zip(&to)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if travel >= MIN_TRAVEL_DEG {
            out.push(RandomMove {
                from_deg: from,
                to_deg: to,
            });
        }
    }
    out
}

/// A way of shaping the moves: where the modes are read and which shaper.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Variant {
    pub schedule: Schedule,
    pub shaper: ShaperType,
    /// The chain's goals sent as steps, as the paper's staircase, instead of quell's ramp at
    /// the servos' full speed (see `method::motion`).
    pub goal_steps: bool,
}

/// One shaped move of a variant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Shaped {
    pub variant: Variant,
    pub residual: Residual,
    /// By the truth channel where there is one, else by the IMU, %.
    pub reduction_pct: Option<f64>,
    /// By the IMU alone, %.
    pub imu_reduction_pct: Option<f64>,
    pub time_penalty_s: f64,
    /// The period of the chain's lowest mode at the end pose, s (the penalty's yardstick).
    pub end_period_s: f64,
}

/// One random move: raw, then each variant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MoveResult {
    #[serde(flatten)]
    pub motion: RandomMove,
    pub raw: Residual,
    pub shaped: Vec<Shaped>,
}

/// A variant over all moves.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub variant: Variant,
    pub moves: usize,
    pub mean_reduction_pct: f64,
    pub worst_reduction_pct: f64,
    pub median_reduction_pct: f64,
    /// The same by the IMU alone.
    pub imu_mean_reduction_pct: f64,
    pub mean_time_penalty_s: f64,
    /// The mean period of the lowest mode at the end pose, s.
    pub mean_end_period_s: f64,
    /// Median of move + settle time (from the command's start), s: shaped and raw.
    pub median_settle_s: Option<f64>,
    pub raw_median_settle_s: Option<f64>,
}

/// Makes every move raw and with every variant, telling `on_move` each result as it is
/// measured (a failure keeps what was finished in `out`).
pub fn run(
    bench: &mut Bench<'_>,
    map: &FrequencyMap,
    (moves, variants): (&[RandomMove], &[Variant]),
    out: &mut Vec<MoveResult>,
    on_move: &mut dyn FnMut(usize, &MoveResult),
) -> Result<(), ExperimentError> {
    let (rig, policy, setup) = (&mut *bench.rig, bench.policy, bench.setup);
    for (i, m) in moves.iter().enumerate() {
        let mut result = MoveResult {
            motion: m.clone(),
            raw: measure(rig, m, None, false, setup)?,
            shaped: Vec::with_capacity(variants.len()),
        };
        for &variant in variants {
            let one = shaped_move(rig, map, policy, variant, &result, setup)?;
            result.shaped.extend(one.shaped);
        }
        out.push(result);
        if let Some(last) = out.last() {
            on_move(i, last);
        }
    }
    Ok(())
}

/// `--learn-first`: what the learning moves did to the held-out moves' default shaping.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Learning {
    /// The learning moves, made before the held-out ones are made again.
    pub moves: Vec<RandomMove>,
    /// The held-out mean reduction of the default variant after 0, 1, … learning moves, %.
    pub held_out_mean_pct: Vec<f64>,
    /// The largest fall of that mean from one learning move to the next, points (0 if it
    /// never fell).
    pub largest_drop_pts: f64,
    /// The default variant over the held-out moves with the learned map (none without
    /// learning moves).
    pub after: Option<Summary>,
    /// The learned frequency factor per held-out move and mode (1: none).
    pub factors: Vec<Vec<f64>>,
}

/// Makes `learning` moves with `--learn` on `map` (probes, IMU scores), and after each one the
/// held-out `moves` again with the default `policy`, against their `raw` residuals.
pub fn learn_first(
    bench: &mut Bench<'_>,
    map: &mut FrequencyMap,
    (learning, held_out): (&[RandomMove], &[MoveResult]),
    before_pct: f64,
    on_move: &mut dyn FnMut(usize),
) -> Result<Learning, ExperimentError> {
    let (rig, policy, setup) = (&mut *bench.rig, bench.policy, bench.setup);
    let variant = Variant {
        schedule: policy.schedule,
        shaper: policy.kind,
        goal_steps: false,
    };
    let mut curve = vec![before_pct];
    let mut last: Vec<MoveResult> = Vec::new();
    for (i, m) in learning.iter().enumerate() {
        let scheduled = chain(map, &m.from_deg, &m.to_deg, policy, true)?;
        let spec = spec_of(m, Some(scheduled.shaper.clone()), false, setup);
        let measured = execute_measured(rig, &spec, &setup.analysis, &mut Unwatched)?;
        let observation = crate::method::learn::observe(
            map,
            &m.from_deg,
            &m.to_deg,
            &scheduled,
            &measured.record.residual_axes(),
            setup.sample_rate_hz,
        );
        map.learned.learn(observation);
        last = held_out
            .iter()
            .map(|h| shaped_move(rig, map, policy, variant, h, setup))
            .collect::<Result<_, _>>()?;
        curve.extend(
            summarise(&last, &[variant])
                .first()
                .map(|s| s.mean_reduction_pct),
        );
        on_move(i);
    }
    let largest_drop_pts = curve
        .iter()
        .zip(curve.iter().skip(1))
        .map(|(before, after)| before - after)
        .fold(0.0, f64::max);
    let factors = held_out
        .iter()
        .map(|h| {
            chain(map, &h.motion.from_deg, &h.motion.to_deg, policy, false)
                .map(|s| s.learned_factors)
        })
        .collect::<Result<_, _>>()?;
    Ok(Learning {
        moves: learning.to_vec(),
        held_out_mean_pct: curve,
        largest_drop_pts,
        after: summarise(&last, &[variant]).pop().filter(|s| s.moves > 0),
        factors,
    })
}

/// `held`'s move shaped by `variant` on `map`, against its raw residual.
fn shaped_move(
    rig: &mut dyn Rig,
    map: &FrequencyMap,
    policy: &Policy,
    variant: Variant,
    held: &MoveResult,
    setup: &Setup,
) -> Result<MoveResult, ExperimentError> {
    let m = &held.motion;
    let policy = Policy {
        kind: variant.shaper,
        schedule: variant.schedule,
        ..*policy
    };
    let scheduled = chain(map, &m.from_deg, &m.to_deg, &policy, false)?;
    let lowest_hz = scheduled
        .modes
        .iter()
        .map(|m| m.freq_hz)
        .fold(f64::INFINITY, f64::min);
    let chain = scheduled.shaper;
    let time_penalty_s = chain.duration();
    let residual = measure(rig, m, Some(chain), variant.goal_steps, setup)?;
    let raw = &held.raw;
    let truth = reduction(raw.tip_p2p_mm, residual.tip_p2p_mm);
    let imu = reduction(raw.imu_tip_p2p_mm, residual.imu_tip_p2p_mm);
    Ok(MoveResult {
        motion: m.clone(),
        raw: raw.clone(),
        shaped: vec![Shaped {
            variant,
            reduction_pct: truth.or(imu),
            imu_reduction_pct: imu,
            residual,
            time_penalty_s,
            end_period_s: 1.0 / lowest_hz,
        }],
    })
}

fn spec_of(
    m: &RandomMove,
    shaper: Option<crate::shaping::Shaper>,
    goal_steps: bool,
    setup: &Setup,
) -> MoveSpec {
    MoveSpec {
        from: m.from_deg.iter().map(|d| d.to_radians()).collect(),
        to: m.to_deg.iter().map(|d| d.to_radians()).collect(),
        shaper,
        window_s: setup.window_s,
        control_rate_hz: setup.control_rate_hz,
        // As fast as the limits go: the goals step within a tick or two, the servos saturate.
        limits: goal_steps.then(|| crate::method::motion::Limits {
            vmax_rad_s: crate::method::motion::MAX_VMAX_DEG_S.to_radians(),
            amax_rad_s2: crate::method::motion::MAX_AMAX_DEG_S2.to_radians(),
        }),
    }
}

fn measure(
    rig: &mut dyn Rig,
    m: &RandomMove,
    shaper: Option<crate::shaping::Shaper>,
    goal_steps: bool,
    setup: &Setup,
) -> Result<Residual, ExperimentError> {
    let spec = spec_of(m, shaper, goal_steps, setup);
    let measured = execute_measured(rig, &spec, &setup.analysis, &mut Unwatched)?;
    Ok(measured.residual)
}

fn reduction(raw: Option<f64>, shaped: Option<f64>) -> Option<f64> {
    raw.zip(shaped)
        .filter(|(r, _)| *r > 0.0)
        .map(|(r, s)| 100.0 * (1.0 - s / r))
}

/// Each variant's figures over `results`.
pub fn summarise(results: &[MoveResult], variants: &[Variant]) -> Vec<Summary> {
    variants
        .iter()
        .enumerate()
        .map(|(v, &variant)| {
            let shaped: Vec<&Shaped> = results.iter().filter_map(|r| r.shaped.get(v)).collect();
            let reductions: Vec<f64> = shaped.iter().filter_map(|s| s.reduction_pct).collect();
            let imu: Vec<f64> = shaped.iter().filter_map(|s| s.imu_reduction_pct).collect();
            let settle: Vec<f64> = shaped.iter().filter_map(|s| s.residual.settle_s).collect();
            let raw_settle: Vec<f64> = results.iter().filter_map(|r| r.raw.settle_s).collect();
            Summary {
                variant,
                moves: shaped.len(),
                mean_reduction_pct: mean(&reductions),
                worst_reduction_pct: reductions.iter().copied().fold(f64::NAN, f64::min),
                median_reduction_pct: median(&reductions).unwrap_or(f64::NAN),
                imu_mean_reduction_pct: mean(&imu),
                mean_time_penalty_s: mean(
                    &shaped.iter().map(|s| s.time_penalty_s).collect::<Vec<_>>(),
                ),
                mean_end_period_s: mean(&shaped.iter().map(|s| s.end_period_s).collect::<Vec<_>>()),
                median_settle_s: median(&settle),
                raw_median_settle_s: median(&raw_settle),
            }
        })
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn median(v: &[f64]) -> Option<f64> {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => v.get(n / 2).copied(),
        _ => Some(0.5 * (v.get(n / 2 - 1)? + v.get(n / 2)?)),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;

    fn joints(lo_deg: f64, hi_deg: f64) -> Vec<JointInfo> {
        (0..2)
            .map(|j| JointInfo {
                name: format!("j{j}"),
                min_rad: lo_deg.to_radians(),
                max_rad: hi_deg.to_radians(),
                home_rad: 0.0,
                speed_rad_s: 1.0,
            })
            .collect()
    }

    #[test]
    fn random_moves_are_the_same_for_a_seed_and_keep_to_the_box_and_the_travel() {
        let j = joints(-30.0, 120.0);
        let moves = random_moves(&j, 50, 7);
        assert_eq!(moves, random_moves(&j, 50, 7));
        assert_ne!(moves, random_moves(&j, 50, 8));
        assert_eq!(moves.len(), 50);
        for m in &moves {
            let travel = m
                .from_deg
                .iter()
                .zip(&m.to_deg)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(travel >= MIN_TRAVEL_DEG, "{m:?}");
            for v in m.from_deg.iter().chain(&m.to_deg) {
                assert!((0.0..=90.0).contains(v), "{m:?}");
                assert!(((v * 10.0).round() - v * 10.0).abs() < 1e-9, "{m:?}");
            }
        }
        // Limits inside the box narrow it; a range too small for the travel ends, short.
        let narrow = random_moves(&joints(10.0, 20.0), 5, 1);
        assert!(narrow.is_empty(), "{narrow:?}");
    }

    #[test]
    fn a_summary_is_over_the_moves_made() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert!(mean(&[]).is_nan());
        assert_eq!(reduction(Some(100.0), Some(5.0)), Some(95.0));
        assert_eq!(reduction(Some(0.0), Some(5.0)), None);
        assert_eq!(summarise(&[], &[]).len(), 0);
    }
}
