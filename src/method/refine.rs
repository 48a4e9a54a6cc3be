//! Refinement beyond the paper: the modal frequencies at the end pose are not the best chain for
//! a large move (the pose, hence the frequencies, change along it, and large deflections are
//! nonlinear), so the chain is tuned from data. The shaped move is repeated and each trial is
//! scored from the IMU alone (a real arm has no laser tracker in the field); a Nelder–Mead
//! search adjusts each mode's effective frequency and k0 until the score stops improving.
#![allow(
    clippy::indexing_slicing,
    reason = "the simplex search's vertices and parameter vectors are built here, 2 parameters per mode, to the length indexed"
)]

use realfft::RealFftPlanner;

use crate::map::{Correction, FrequencyMap};
use crate::method::moves::{MoveSpec, Residual, execute, measure, window_quality};
use crate::rig::{Rig, Sample};
use crate::schedule::{ChainMode, Policy, design_for};
use crate::shaping::zeta_from_k0;

/// Most trials a refinement makes: each is a shaped move and its residual window (about 5 s
/// on the simulator, more on hardware), and a Nelder–Mead search over two or three factors
/// settles in a few dozen; 500 is well over an hour on the arm.
pub const MAX_TRIALS: usize = 500;

/// What refinement needs to know about the moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineSetup {
    pub window_s: f64,
    pub control_rate_hz: f64,
    pub sample_rate_hz: f64,
    /// Band the score integrates over, Hz.
    pub band: (f64, f64),
    /// Shaped moves allowed.
    pub max_trials: usize,
    /// How each trial's window is measured for the report (the IMU's tip estimate).
    pub analysis: crate::analysis::AnalysisConfig,
}

/// The outcome: the correction to store, and the move's tip residual from the IMU, and from
/// the truth channel where the rig has one (reported, never used by the search).
#[derive(Debug, Clone, PartialEq)]
pub struct Refined {
    pub correction: Correction,
    /// The chain's modes as refined.
    pub modes: Vec<ChainMode>,
    pub tip_before_mm: Option<f64>,
    pub tip_after_mm: Option<f64>,
    /// The IMU's estimate of the same (any rig), and the settling times (IMU), s.
    pub imu_before_mm: Option<f64>,
    pub imu_after_mm: Option<f64>,
    pub settle_before_s: Option<f64>,
    pub settle_after_s: Option<f64>,
    /// Trials whose IMU window lost samples (each made again once).
    pub lossy_trials: usize,
}

/// Displacement-equivalent RMS (mm) of the residual from the IMU: the Hann-windowed power
/// spectrum of each axis divided by ω⁴ and summed over the band (Parseval), so that each mode
/// counts by how far it moves the tip, as the residual amplitude does. (The window keeps the
/// leakage of the record's ends local: weighted by 1/ω⁴, leakage to low frequencies would rule
/// the score.)
pub(crate) fn imu_score_mm(window: &[Sample], sample_rate_hz: f64, band: (f64, f64)) -> f64 {
    band_scores_mm(window.len(), |i| window[i].accel, sample_rate_hz, &[band])[0]
}

/// [`imu_score_mm`] of a window's `n` accelerations (`accel(i)`, the three axes of sample i)
/// in each of `bands`, from one spectrum per axis.
pub(crate) fn band_scores_mm(
    n: usize,
    accel: impl Fn(usize) -> [f64; 3],
    sample_rate_hz: f64,
    bands: &[(f64, f64)],
) -> Vec<f64> {
    if n < 16 {
        return vec![f64::INFINITY; bands.len()];
    }
    let hann: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / (n - 1) as f64).cos())
        .collect();
    let hann_power: f64 = hann.iter().map(|w| w * w).sum();
    let mut planner = RealFftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(n);
    let mut power = vec![0.0; bands.len()];
    for axis in 0..3 {
        let mean = (0..n).map(|i| accel(i)[axis]).sum::<f64>() / n as f64;
        let mut x: Vec<f64> = (0..n)
            .zip(&hann)
            .map(|(i, w)| (accel(i)[axis] - mean) * w)
            .collect();
        let mut spectrum = fft.make_output_vec();
        if fft.process(&mut x, &mut spectrum).is_err() {
            return vec![f64::INFINITY; bands.len()];
        }
        for (k, c) in spectrum.iter().enumerate().skip(1) {
            let f = k as f64 * sample_rate_hz / n as f64;
            let omega2 = (std::f64::consts::TAU * f).powi(2);
            let p = 2.0 * c.norm_sqr() / (n as f64 * hann_power) / (omega2 * omega2);
            for (sum, band) in power.iter_mut().zip(bands) {
                if (band.0..=band.1).contains(&f) {
                    *sum += p;
                }
            }
        }
    }
    power.iter().map(|p| 1e3 * p.sqrt()).collect()
}

/// Per mode (log frequency factor, k0): the search's coordinates.
fn chain_modes(base: &[ChainMode], x: &[f64]) -> Vec<ChainMode> {
    base.iter()
        .enumerate()
        .map(|(k, m)| {
            let k0 = x[2 * k + 1].clamp(0.05, 1.0);
            ChainMode {
                freq_hz: m.freq_hz * x[2 * k].clamp(-0.5, 0.5).exp(),
                zeta: zeta_from_k0(k0),
                k0,
                corrected: true,
                kind: m.kind,
            }
        })
        .collect()
}

/// One finished trial of [`refine`], told as it ends (for progress: the library never prints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trial {
    /// Which trial, from 1, ...
    pub trial: usize,
    /// ... of at most this many.
    pub of: usize,
    /// Its IMU score, mm.
    pub score_mm: f64,
    /// The best IMU score so far, this one included, mm.
    pub best_mm: f64,
}

/// Why a refinement could not finish.
#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    #[error(transparent)]
    Move(#[from] crate::method::moves::MoveError),
    #[error(transparent)]
    Schedule(#[from] crate::schedule::ScheduleError),
}

/// Refines the chain for the move `from_deg` → `to_deg`, starting from the map's (ignoring any
/// correction already stored there).
pub fn refine(
    rig: &mut dyn Rig,
    map: &FrequencyMap,
    policy: &Policy,
    from_deg: &[f64],
    to_deg: &[f64],
    setup: &RefineSetup,
    on_trial: &mut dyn FnMut(&Trial),
) -> Result<Refined, RefineError> {
    if !rig.has_imu() {
        return Err(crate::method::moves::MoveError::NoImu.into());
    }
    let fresh = Policy {
        corrections: false,
        ..*policy
    };
    let base = crate::method::plan::chain(map, to_deg, to_deg, &fresh, false)?.modes;
    let mut trials = 0;
    let mut lossy_trials = 0;
    let mut best_mm = f64::INFINITY;
    let mut measured: Vec<Residual> = Vec::new();
    // One trial: a shaped move, scored from the IMU.
    let mut trial = |x: &[f64], rig: &mut dyn Rig| -> Result<f64, RefineError> {
        // Designed as the schedule will design the corrected chain later: along the path
        // unless the policy says at the end pose.
        let modes = chain_modes(&base, x);
        let spec = MoveSpec {
            from: from_deg.iter().map(|d| d.to_radians()).collect(),
            to: to_deg.iter().map(|d| d.to_radians()).collect(),
            shaper: Some(design_for(map, from_deg, to_deg, policy, &modes)?),
            window_s: setup.window_s,
            control_rate_hz: setup.control_rate_hz,
            limits: None,
        };
        // A window that lost IMU samples scores what was filled in: that trial is made
        // again once, and counted.
        let mut record = execute(rig, &spec)?;
        let mut quality = window_quality(rig, &record);
        if quality.is_some_and(|q| q.is_lossy()) {
            lossy_trials += 1;
            record = execute(rig, &spec)?;
            quality = window_quality(rig, &record);
        }
        trials += 1;
        let mut residual = measure(&record, 0.0, setup.sample_rate_hz, &setup.analysis);
        residual.quality = quality;
        measured.push(residual);
        let score = imu_score_mm(record.residual(), setup.sample_rate_hz, setup.band);
        best_mm = best_mm.min(score);
        on_trial(&Trial {
            trial: trials,
            of: setup.max_trials,
            score_mm: score,
            best_mm,
        });
        Ok(score)
    };
    let start: Vec<f64> = base.iter().flat_map(|m| [0.0, m.k0]).collect();
    let (best, best_score, before) = nelder_mead(&start, setup.max_trials, |x| trial(x, rig))?;
    let modes = chain_modes(&base, &best.0);
    let correction = Correction {
        pose_deg: to_deg.to_vec(),
        freq_factor: modes
            .iter()
            .zip(&base)
            .map(|(m, b)| m.freq_hz / b.freq_hz)
            .collect(),
        k0: modes.iter().map(|m| m.k0).collect(),
        trials,
        score_before_mm: before,
        score_after_mm: best_score,
    };
    Ok(Refined {
        correction,
        modes,
        tip_before_mm: measured.first().and_then(|r| r.tip_p2p_mm),
        tip_after_mm: measured.get(best.1).and_then(|r| r.tip_p2p_mm),
        imu_before_mm: measured.first().and_then(|r| r.imu_tip_p2p_mm),
        imu_after_mm: measured.get(best.1).and_then(|r| r.imu_tip_p2p_mm),
        settle_before_s: measured.first().and_then(|r| r.settle_s),
        settle_after_s: measured.get(best.1).and_then(|r| r.settle_s),
        lossy_trials,
    })
}

/// Nelder–Mead minimisation of `f` from `start` within `budget` evaluations. Returns the best
/// point with the index of the evaluation that found it, its value, and the value at `start`.
#[allow(clippy::type_complexity)]
fn nelder_mead<E>(
    start: &[f64],
    budget: usize,
    mut f: impl FnMut(&[f64]) -> Result<f64, E>,
) -> Result<((Vec<f64>, usize), f64, f64), E> {
    let n = start.len();
    let mut evaluations = 0usize;
    let mut eval = |x: &[f64], count: &mut usize| -> Result<(f64, usize), E> {
        *count += 1;
        Ok((f(x)?, *count - 1))
    };
    // Initial simplex: 3 % on each frequency, −0.1 on each k0.
    let mut simplex: Vec<(Vec<f64>, f64, usize)> = Vec::with_capacity(n + 1);
    let (v0, i0) = eval(start, &mut evaluations)?;
    let before = v0;
    simplex.push((start.to_vec(), v0, i0));
    for i in 0..n {
        if evaluations >= budget {
            break;
        }
        let mut x = start.to_vec();
        x[i] += if i % 2 == 0 { 0.03 } else { -0.1 };
        let (v, idx) = eval(&x, &mut evaluations)?;
        simplex.push((x, v, idx));
    }
    while evaluations < budget && simplex.len() == n + 1 {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let worst = simplex[n].clone();
        let centroid: Vec<f64> = (0..n)
            .map(|j| simplex[..n].iter().map(|s| s.0[j]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            centroid
                .iter()
                .zip(&worst.0)
                .map(|(c, w)| c + t * (c - w))
                .collect()
        };
        let reflected = along(1.0);
        let (vr, ir) = eval(&reflected, &mut evaluations)?;
        if vr < simplex[0].1 && evaluations < budget {
            let expanded = along(2.0);
            let (ve, ie) = eval(&expanded, &mut evaluations)?;
            simplex[n] = if ve < vr {
                (expanded, ve, ie)
            } else {
                (reflected, vr, ir)
            };
        } else if vr < simplex[n - 1].1 {
            simplex[n] = (reflected, vr, ir);
        } else if evaluations < budget {
            let contracted = along(if vr < worst.1 { 0.5 } else { -0.5 });
            let (vc, ic) = eval(&contracted, &mut evaluations)?;
            if vc < worst.1.min(vr) {
                simplex[n] = (contracted, vc, ic);
            } else {
                // Shrink towards the best point, as far as the budget allows.
                let best = simplex[0].0.clone();
                for s in simplex.iter_mut().skip(1) {
                    if evaluations >= budget {
                        break;
                    }
                    let x: Vec<f64> = best
                        .iter()
                        .zip(&s.0)
                        .map(|(b, v)| b + 0.5 * (v - b))
                        .collect();
                    let (v, i) = eval(&x, &mut evaluations)?;
                    *s = (x, v, i);
                }
            }
        }
    }
    let best = simplex
        .into_iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("the simplex has its start point");
    Ok(((best.0, best.2), best.1, before))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nelder_mead_finds_a_quadratic_minimum_within_budget() {
        let target = [0.02, 0.9, -0.01, 0.8];
        let (best, value, before) = nelder_mead(&[0.0, 1.0, 0.0, 1.0], 200, |x| {
            Ok::<f64, ()>(x.iter().zip(&target).map(|(a, b)| (a - b).powi(2)).sum())
        })
        .unwrap();
        assert!(value < 1e-6 && before > value, "{value}");
        assert!(
            best.0
                .iter()
                .zip(&target)
                .all(|(a, b)| (a - b).abs() < 2e-3),
            "{best:?}"
        );
        let mut calls = 0;
        let _ = nelder_mead(&[0.0; 4], 30, |x| {
            calls += 1;
            Ok::<f64, ()>(x[0].abs())
        });
        assert!(calls <= 30, "{calls} evaluations for a budget of 30");
    }

    #[test]
    fn the_score_counts_displacement() {
        // 1 m/s² at 2 Hz moves the tip 6.3 mm; the same acceleration at 4 Hz a quarter of that.
        let fs = 200.0;
        let window = |f: f64| -> Vec<Sample> {
            (0..800)
                .map(|i| {
                    let t = i as f64 / fs;
                    Sample {
                        t,
                        accel: [(std::f64::consts::TAU * f * t).sin(), 0.0, 9.8],
                        joints: vec![],
                        commanded: vec![],
                        tip: None,
                    }
                })
                .collect()
        };
        let (low, high) = (
            imu_score_mm(&window(2.0), fs, (0.5, 20.0)),
            imu_score_mm(&window(4.0), fs, (0.5, 20.0)),
        );
        let expected = 1e3 / (std::f64::consts::TAU * 2.0).powi(2) / 2f64.sqrt();
        // Within the Hann main lobe the 1/ω⁴ weight varies, so a few per cent, not exact.
        assert!((low / expected - 1.0).abs() < 0.05, "{low} vs {expected}");
        assert!((low / high - 4.0).abs() < 0.1);
    }
}
