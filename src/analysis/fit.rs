//! Damping (and refined frequency) from a least-squares fit of damped sinusoids to the record.
//!
//! The model is `c₀ + c₁τ + Σₖ e^(−σₖt) (aₖ cos ωₖt + bₖ sin ωₖt)`, fitted by Levenberg–Marquardt
//! from the spectral peaks as seeds. Before the fit the record is low-passed and decimated (two
//! cascaded boxcars): an LTI filter maps each damped exponential onto itself with a new complex
//! amplitude, so σ and ω are untouched, and the fit runs on a few hundred samples instead of
//! thousands. Amplitudes are then solved on the full-rate record.
#![allow(
    clippy::indexing_slicing,
    reason = "numeric kernel: parameter vectors hold 4 values per mode (2 for the linear part) by construction"
)]

use nalgebra::{DMatrix, DVector};
use realfft::num_complex::Complex64;
use std::f64::consts::TAU;

/// Initial guess for one mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seed {
    pub damped_hz: f64,
    pub zeta: f64,
}

/// One fitted mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fitted {
    /// Undamped natural frequency √(σ² + ω_d²) / 2π.
    pub natural_hz: f64,
    pub zeta: f64,
    /// Amplitude of the decay at the first sample of the record (input units).
    pub amplitude: f64,
}

/// Decimated sample rate: at least this many samples per period of the fastest mode ...
const SAMPLES_PER_PERIOD: f64 = 8.0;
/// ... and never below this rate.
const MIN_DECIMATED_RATE_HZ: f64 = 40.0;
const MAX_ITERATIONS: usize = 60;
/// How far a fitted frequency may wander from its seed before the fit is not trusted.
const MAX_FREQ_DRIFT: f64 = 0.15;
/// Damping ratios above this are not a lightly damped mode, and not trusted.
const MAX_ZETA: f64 = 0.5;

/// Fits the seeded modes to `x` sampled at `fs`. `None` when the fit does not converge to a
/// set of decaying modes near their seeds.
pub fn fit(x: &[f64], fs: f64, seeds: &[Seed]) -> Option<Vec<Fitted>> {
    if seeds.is_empty() {
        return Some(Vec::new());
    }
    let fastest = seeds.iter().map(|s| s.damped_hz).fold(0.0, f64::max);
    let target_rate = (SAMPLES_PER_PERIOD * fastest).max(MIN_DECIMATED_RATE_HZ);
    let factor = ((fs / target_rate).floor() as usize).max(1);
    let y = decimate(x, factor);
    let h = factor as f64 / fs;
    if y.len() < 4 * seeds.len() + 4 {
        return None;
    }
    // Seeds from the spectrum first; if that fails, a common light-damping guess.
    let retry: Vec<Seed> = seeds.iter().map(|s| Seed { zeta: 0.02, ..*s }).collect();
    let (poles, _) = [seeds, retry.as_slice()]
        .into_iter()
        .filter_map(|attempt| levenberg_marquardt(&y, h, attempt))
        .find(|(poles, _)| plausible(poles, seeds))?;
    let linear = linear_fit(x, 1.0 / fs, &poles)?;
    Some(
        poles
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let natural = p.norm();
                Fitted {
                    natural_hz: natural / TAU,
                    zeta: -p.re / natural,
                    amplitude: linear[2 + 2 * k].hypot(linear[3 + 2 * k]),
                }
            })
            .collect(),
    )
}

/// Two cascaded moving averages of `factor` samples (a triangle), keeping every `factor`-th
/// output once the filter is full.
fn decimate(x: &[f64], factor: usize) -> Vec<f64> {
    if factor <= 1 {
        return x.to_vec();
    }
    let boxcar = |v: &[f64]| -> Vec<f64> {
        let mut sum: f64 = v[..factor.min(v.len())].iter().sum();
        let mut out = Vec::with_capacity(v.len().saturating_sub(factor) + 1);
        if v.len() < factor {
            return out;
        }
        out.push(sum / factor as f64);
        for i in factor..v.len() {
            sum += v[i] - v[i - factor];
            out.push(sum / factor as f64);
        }
        out
    };
    boxcar(&boxcar(x)).into_iter().step_by(factor).collect()
}

/// Poles −σ + jω of every mode, given as the nonlinear half of a parameter vector.
fn poles_of(params: &[f64]) -> Vec<Complex64> {
    params[2..]
        .chunks(4)
        .map(|m| Complex64::new(-m[2], m[3]))
        .collect()
}

/// Sum of squared residuals of the model with `params` on `y` (sample spacing `h`); with
/// `normal` it also accumulates JᵀJ and Jᵀr for the Gauss–Newton step.
fn evaluate(
    y: &[f64],
    h: f64,
    params: &[f64],
    mut normal: Option<(&mut DMatrix<f64>, &mut DVector<f64>)>,
) -> f64 {
    let modes = (params.len() - 2) / 4;
    let span = y.len() as f64 * h;
    let steps: Vec<Complex64> = poles_of(params).iter().map(|p| (p * h).exp()).collect();
    let mut phasors = vec![Complex64::new(1.0, 0.0); modes];
    let mut gradient = vec![0.0; params.len()];
    if let Some((jtj, jtr)) = normal.as_mut() {
        jtj.fill(0.0);
        jtr.fill(0.0);
    }
    let mut cost = 0.0;
    for (j, &yj) in y.iter().enumerate() {
        let t = j as f64 * h;
        let tau = t / span;
        let mut model = params[0] + params[1] * tau;
        gradient[0] = 1.0;
        gradient[1] = tau;
        for (k, w) in phasors.iter_mut().enumerate() {
            let m = &params[2 + 4 * k..6 + 4 * k];
            let (u, v) = (w.re, w.im);
            let term = m[0] * u + m[1] * v;
            model += term;
            let g = &mut gradient[2 + 4 * k..6 + 4 * k];
            g[0] = u;
            g[1] = v;
            g[2] = -t * term;
            g[3] = t * (m[1] * u - m[0] * v);
            *w *= steps[k];
        }
        let r = yj - model;
        cost += r * r;
        if let Some((jtj, jtr)) = normal.as_mut() {
            for a in 0..gradient.len() {
                jtr[a] += gradient[a] * r;
                for b in a..gradient.len() {
                    jtj[(a, b)] += gradient[a] * gradient[b];
                }
            }
        }
    }
    if let Some((jtj, _)) = normal {
        jtj.fill_lower_triangle_with_upper_triangle();
    }
    cost
}

/// Levenberg–Marquardt from `seeds`; returns the poles and the final cost.
fn levenberg_marquardt(y: &[f64], h: f64, seeds: &[Seed]) -> Option<(Vec<Complex64>, f64)> {
    let seed_poles: Vec<Complex64> = seeds
        .iter()
        .map(|s| {
            let omega_d = TAU * s.damped_hz;
            let omega_n = omega_d / (1.0 - s.zeta * s.zeta).sqrt();
            Complex64::new(-s.zeta * omega_n, omega_d)
        })
        .collect();
    let linear = linear_fit(y, h, &seed_poles)?;
    let mut params = vec![linear[0], linear[1]];
    for (k, p) in seed_poles.iter().enumerate() {
        params.extend([linear[2 + 2 * k], linear[3 + 2 * k], -p.re, p.im]);
    }
    let n = params.len();
    let mut jtj = DMatrix::zeros(n, n);
    let mut jtr = DVector::zeros(n);
    let mut cost = evaluate(y, h, &params, Some((&mut jtj, &mut jtr)));
    let mut lambda = 1e-3;
    for _ in 0..MAX_ITERATIONS {
        let mut improved = false;
        while lambda < 1e12 {
            let mut damped = jtj.clone();
            for i in 0..n {
                damped[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = params.iter().zip(step.iter()).map(|(p, d)| p + d).collect();
            let trial_cost = evaluate(y, h, &trial, None);
            if trial_cost.is_finite() && trial_cost < cost {
                let gain = (cost - trial_cost) / cost.max(f64::MIN_POSITIVE);
                params = trial;
                cost = evaluate(y, h, &params, Some((&mut jtj, &mut jtr)));
                lambda = (lambda / 3.0).max(1e-12);
                improved = gain > 1e-12;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    let poles = poles_of(&params);
    poles
        .iter()
        .all(|p| p.re.is_finite() && p.im.is_finite())
        .then_some((poles, cost))
}

/// Decaying, lightly damped, near their seeds and distinct from each other.
fn plausible(poles: &[Complex64], seeds: &[Seed]) -> bool {
    let near_seeds = poles.iter().zip(seeds).all(|(p, s)| {
        let zeta = -p.re / p.norm();
        let drift = (p.im / TAU - s.damped_hz).abs() / s.damped_hz;
        p.re < 0.0 && zeta < MAX_ZETA && drift < MAX_FREQ_DRIFT
    });
    let distinct = poles.iter().enumerate().all(|(i, p)| {
        poles[i + 1..]
            .iter()
            .all(|q| (p.im - q.im).abs() > 0.01 * p.im.abs().max(q.im.abs()))
    });
    near_seeds && distinct
}

/// The complex amplitude `Cₖ` of each mode with its pole `pₖ` fixed, so that the record is
/// `c₀ + c₁τ + Σₖ Re(Cₖ e^(pₖt))` (t from the first sample); `None` when the fit is singular.
pub(crate) fn complex_amplitudes(
    x: &[f64],
    fs: f64,
    poles: &[Complex64],
) -> Option<Vec<Complex64>> {
    let linear = linear_fit(x, 1.0 / fs, poles)?;
    // a cos ωt + b sin ωt = Re((a − jb) e^(jωt)).
    Some(
        (0..poles.len())
            .map(|k| Complex64::new(linear[2 + 2 * k], -linear[3 + 2 * k]))
            .collect(),
    )
}

/// The record's mean with its modes taken out, `c₀ + c₁/2` (what is left of gravity when a
/// large decaying residual does not average out over the window); `None` when the fit is
/// singular.
pub(crate) fn steady_mean(x: &[f64], fs: f64, poles: &[Complex64]) -> Option<f64> {
    let linear = linear_fit(x, 1.0 / fs, poles)?;
    Some(linear[0] + 0.5 * linear[1])
}

/// Grid of damping ratios [`decay_ratios`] searches, log-spaced: 0.002 … 0.25.
const DECAY_GRID: usize = 48;
const DECAY_GRID_RANGE: (f64, f64) = (0.002, 0.25);
/// Rounds of coordinate descent over the modes in [`decay_ratios`].
const DECAY_ROUNDS: usize = 3;

/// Each mode's damping ratio with its natural frequency held, for windows where the joint fit
/// fails (a large, nonlinear residual: harmonics and a drifting frequency throw
/// Levenberg–Marquardt off, but the modes still decay). `known` keeps a mode's fitted damping;
/// the others are chosen in turn, a few rounds, on a log grid of ζ, as the ζ whose fixed-pole
/// linear fit leaves the least residual summed over `records` (the IMU's axes). `None` for a
/// mode whose best ζ is at the grid's end (no decay this model can tell).
pub(crate) fn decay_ratios(
    records: &[&[f64]],
    fs: f64,
    natural_hz: &[f64],
    known: &[Option<f64>],
) -> Vec<Option<f64>> {
    let (lo, hi) = DECAY_GRID_RANGE;
    let grid: Vec<f64> = (0..DECAY_GRID)
        .map(|i| lo * (hi / lo).powf(i as f64 / (DECAY_GRID - 1) as f64))
        .collect();
    let mut zetas: Vec<f64> = known.iter().map(|z| z.unwrap_or(0.02)).collect();
    let cost = |zetas: &[f64]| -> f64 {
        let poles: Vec<Complex64> = natural_hz
            .iter()
            .zip(zetas)
            .map(|(f, z)| {
                let w = TAU * f;
                Complex64::new(-z * w, w * (1.0 - z * z).sqrt())
            })
            .collect();
        records
            .iter()
            .map(|x| solve(x, 1.0 / fs, &poles).map_or(f64::INFINITY, |(_, rss)| rss))
            .sum()
    };
    let unknown: Vec<usize> = (0..known.len()).filter(|&k| known[k].is_none()).collect();
    let mut at_edge = vec![false; known.len()];
    for _ in 0..DECAY_ROUNDS {
        for &k in &unknown {
            let mut best = (f64::INFINITY, 0);
            for (i, &z) in grid.iter().enumerate() {
                zetas[k] = z;
                let c = cost(&zetas);
                if c < best.0 {
                    best = (c, i);
                }
            }
            zetas[k] = grid[best.1];
            at_edge[k] = best.0.is_infinite() || best.1 == 0 || best.1 == DECAY_GRID - 1;
        }
    }
    (0..known.len())
        .map(|k| match known[k] {
            Some(z) => Some(z),
            None => (!at_edge[k]).then_some(zetas[k]),
        })
        .collect()
}

/// Linear least squares for `[c₀, c₁, a₁, b₁, …]` with the poles fixed (normal equations; the
/// columns are nearly orthogonal, and the trend column is scaled to the record's length).
fn linear_fit(y: &[f64], h: f64, poles: &[Complex64]) -> Option<Vec<f64>> {
    solve(y, h, poles).map(|(c, _)| c)
}

/// [`linear_fit`]'s solution and its residual sum of squares (yᵀy − cᵀAᵀy at the optimum).
fn solve(y: &[f64], h: f64, poles: &[Complex64]) -> Option<(Vec<f64>, f64)> {
    let n = 2 + 2 * poles.len();
    let span = y.len() as f64 * h;
    let steps: Vec<Complex64> = poles.iter().map(|p| (p * h).exp()).collect();
    let mut phasors = vec![Complex64::new(1.0, 0.0); poles.len()];
    let mut ata = DMatrix::<f64>::zeros(n, n);
    let mut aty = DVector::<f64>::zeros(n);
    let mut row = vec![0.0; n];
    for (j, &yj) in y.iter().enumerate() {
        row[0] = 1.0;
        row[1] = j as f64 * h / span;
        for (k, w) in phasors.iter_mut().enumerate() {
            row[2 + 2 * k] = w.re;
            row[3 + 2 * k] = w.im;
            *w *= steps[k];
        }
        for a in 0..n {
            aty[a] += row[a] * yj;
            for b in a..n {
                ata[(a, b)] += row[a] * row[b];
            }
        }
    }
    ata.fill_lower_triangle_with_upper_triangle();
    let solution = ata.cholesky()?.solve(&aty);
    let yy: f64 = y.iter().map(|v| v * v).sum();
    let rss = (yy - solution.dot(&aty)).max(0.0);
    (solution.iter().all(|v| v.is_finite()) && rss.is_finite())
        .then(|| (solution.iter().copied().collect(), rss))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decay(fs: f64, secs: f64, modes: &[(f64, f64, f64)]) -> Vec<f64> {
        (0..(fs * secs) as usize)
            .map(|i| {
                let t = i as f64 / fs;
                9.81 + 0.05 * t
                    + modes
                        .iter()
                        .map(|&(f, z, a)| {
                            let wn = TAU * f;
                            a * (-z * wn * t).exp() * (wn * (1.0 - z * z).sqrt() * t + 0.3).cos()
                        })
                        .sum::<f64>()
            })
            .collect()
    }

    #[test]
    fn noiseless_fit_is_exact() {
        let x = decay(1000.0, 4.0, &[(1.9, 0.02, 1.0), (3.8, 0.05, 0.5)]);
        let seeds = [
            Seed {
                damped_hz: 1.93,
                zeta: 0.04,
            },
            Seed {
                damped_hz: 3.75,
                zeta: 0.02,
            },
        ];
        let fitted = fit(&x, 1000.0, &seeds).unwrap();
        assert!((fitted[0].natural_hz - 1.9).abs() < 1e-6, "{fitted:?}");
        assert!((fitted[1].natural_hz - 3.8).abs() < 1e-6);
        assert!((fitted[0].zeta - 0.02).abs() < 1e-6);
        assert!((fitted[1].zeta - 0.05).abs() < 1e-6);
        assert!((fitted[0].amplitude - 1.0).abs() < 1e-6);
        assert!((fitted[1].amplitude - 0.5).abs() < 1e-6);
    }

    #[test]
    fn decay_ratios_hold_the_frequencies_and_find_the_dampings() {
        let x = decay(200.0, 4.0, &[(1.9, 0.02, 1.0), (3.8, 0.05, 0.5)]);
        let y: Vec<f64> = x.iter().map(|v| 0.3 * v).collect();
        let found = decay_ratios(&[&x, &y], 200.0, &[1.9, 3.8], &[None, Some(0.05)]);
        let z = found[0].unwrap();
        // The grid's step is 11 % of ζ.
        assert!((z / 0.02 - 1.0).abs() < 0.08, "{found:?}");
        assert_eq!(found[1], Some(0.05));
        // A mode that does not decay in the record has no damping to tell.
        let steady = decay(200.0, 4.0, &[(1.9, 0.0, 1.0)]);
        assert_eq!(decay_ratios(&[&steady], 200.0, &[1.9], &[None]), vec![None]);
    }

    #[test]
    fn decimation_keeps_every_factor_th_filtered_sample() {
        let x: Vec<f64> = (0..20).map(|i| i as f64).collect();
        // Triangle of 2·3 − 1 taps centred 2 samples back: a ramp comes out delayed by 2.
        assert_eq!(decimate(&x, 3), vec![2.0, 5.0, 8.0, 11.0, 14.0, 17.0]);
        assert_eq!(decimate(&x, 1), x);
    }
}
