//! Learning from every move (the paper's future work: "updating the performance of the input
//! shapers during operation"). The map's modes are right at the nodes, but the frequency a
//! chain should be designed for is not quite the one the arm rings at when still: the arm
//! moves while the impulses act, and that depends on the move. So each mode's chain frequency
//! is corrected by a factor learned from the moves made: `exp(θ·φ(move))`, a regression over
//! the move's travel and end pose, so it generalises to moves never made.
//!
//! One move's residual says how much of a mode is left, not which way its frequency is off
//! (a ZVD's residual grows as the square of the error, either way). So each learning move is
//! shaped with a small probe on each mode's frequency, ±[`PROBE`] (a ZVD loses 0.2 % of a
//! step's vibration to it), and its IMU residual in that mode's band is scored. Over the
//! moves, the score is fitted by
//!
//! `ln score = β·ψ(move) + c·ln((u − θ·φ(move))² + σ²)`,
//!
//! `u` being the log factor the move was shaped with (what was learned then, plus the probe),
//! `β·ψ` how strongly the move excites the mode, `c` how the shaper's residual grows with the
//! error (1 for ZVD and EI, as its square; ½ for ZV and MZV, in proportion), σ what no
//! frequency removes. Probes of both
//! signs tell the sign of the error. Bounded: the factor stays within ±[`MAX_LOG_FACTOR`], one
//! move moves it by at most [`MAX_STEP`] anywhere it has been seen, and a Huber loss keeps one
//! bad window from ruling the fit.
#![allow(
    clippy::indexing_slicing,
    reason = "numeric kernel: parameter vectors and Jacobian rows built here to the length they are indexed by"
)]

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The probe on each mode's frequency during a learning move (log factor, ≈ ±3 %).
pub const PROBE: f64 = 0.03;
/// The largest learned correction, log factor (≈ ±15 %): beyond it the map is wrong, not the
/// chain, and a survey is the cure.
pub const MAX_LOG_FACTOR: f64 = 0.14;
/// The most one learning move changes the factor at any move seen so far, log factor.
pub const MAX_STEP: f64 = 0.02;
/// Observations kept (the oldest go first).
pub const MAX_OBSERVATIONS: usize = 400;
/// Observations of a mode before it is fitted at all.
pub const MIN_OBSERVATIONS: usize = 8;
/// The prior's spread on each coefficient of θ (log factor per feature): small corrections
/// are believed before large ones.
const PRIOR_SD: f64 = 0.05;
/// The spread of a log score about the model, for weighing the prior.
const SCORE_SD: f64 = 0.3;
/// Huber's threshold, in log score: a window 2.7× off the model counts linearly beyond it.
const HUBER: f64 = 1.0;
/// How much better the fit with a correction must explain the scores than the fit without:
/// χ² at 1 % for five coefficients (the two joints' features and the constant).
const EVIDENCE: f64 = 15.1;

/// One learning move, as stored in the map file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Observation {
    pub from_deg: Vec<f64>,
    pub to_deg: Vec<f64>,
    /// Per mode of the map: the log factor its chain frequency was shaped with (learned then
    /// plus the probe).
    pub shaped_log_factor: Vec<f64>,
    /// Per mode: the IMU residual in the mode's band, displacement-equivalent RMS, mm (0 where
    /// the mode was not in the chain: not used).
    pub score_mm: Vec<f64>,
    /// Per mode: `c`, how its shaper's residual grows with the error (see the module's
    /// documentation).
    pub order: Vec<f64>,
}

/// The learned model: per mode, θ; and the observations it was fitted to.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Learned {
    /// Learning moves made (also those whose observations have since been dropped).
    pub moves: usize,
    /// Per mode of the map, θ over [`features`] (empty: nothing learned yet).
    #[serde(default)]
    pub theta: Vec<Vec<f64>>,
    #[serde(default)]
    pub observations: Vec<Observation>,
}

/// What the correction is a regression over: 1, each joint's travel / 90°, each joint's end
/// pose / 90° − ½.
pub fn features(from_deg: &[f64], to_deg: &[f64]) -> Vec<f64> {
    let mut f = vec![1.0];
    f.extend(
        from_deg
            .iter()
            .zip(to_deg)
            .map(|(a, b)| (b - a).abs() / 90.0),
    );
    f.extend(to_deg.iter().map(|b| b / 90.0 - 0.5));
    f
}

/// How strongly a move excites a mode, for the baseline: 1, ln(1 + travel / 10°) per joint,
/// each joint's end pose / 90° − ½.
fn excitation(from_deg: &[f64], to_deg: &[f64]) -> Vec<f64> {
    let mut f = vec![1.0];
    f.extend(
        from_deg
            .iter()
            .zip(to_deg)
            .map(|(a, b)| ((b - a).abs() / 10.0).ln_1p()),
    );
    f.extend(to_deg.iter().map(|b| b / 90.0 - 0.5));
    f
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Learned {
    /// Mode `k`'s learned log factor for a move, bounded (0 where nothing is learned).
    pub fn log_factor(&self, k: usize, from_deg: &[f64], to_deg: &[f64]) -> f64 {
        match self.theta.get(k) {
            Some(theta) if theta.len() == 1 + 2 * to_deg.len() => {
                dot(theta, &features(from_deg, to_deg)).clamp(-MAX_LOG_FACTOR, MAX_LOG_FACTOR)
            }
            _ => 0.0,
        }
    }

    /// The probe for mode `k` on the next learning move: ±[`PROBE`], its sign from the count
    /// of moves learned and the mode (so a session is reproducible and the signs balance).
    pub fn probe(&self, k: usize) -> f64 {
        let mut z = (self.moves as u64)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(k as u64 + 1);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        if z & 1 == 0 { PROBE } else { -PROBE }
    }

    /// Adds a learning move and refits each mode (as many as the observation has), each step
    /// bounded by [`MAX_STEP`].
    pub fn learn(&mut self, observation: Observation) {
        let modes = observation.score_mm.len();
        self.moves += 1;
        self.observations.push(observation);
        if self.observations.len() > MAX_OBSERVATIONS {
            let extra = self.observations.len() - MAX_OBSERVATIONS;
            self.observations.drain(..extra);
        }
        let joints = self.observations[0].to_deg.len();
        let width = 1 + 2 * joints;
        self.theta.resize(modes, vec![0.0; width]);
        for k in 0..modes {
            if self.theta[k].len() != width {
                self.theta[k] = vec![0.0; width];
            }
            let data: Vec<Point> = self
                .observations
                .iter()
                .filter(|o| o.to_deg.len() == joints)
                .filter_map(|o| Point::of(o, k))
                .collect();
            if data.len() < MIN_OBSERVATIONS {
                continue;
            }
            let old = self.theta[k].clone();
            let (Some((fitted, with)), Some((_, without))) =
                (fit(&data, &old, true), fit(&data, &vec![0.0; width], false))
            else {
                continue;
            };
            // A correction the scores do not call for is none: the fit with θ must explain
            // them better than the fit without it by more than chance would (a likelihood
            // ratio against χ² at 1 %, in units of the scores' spread).
            let new = if (without - with) / (SCORE_SD * SCORE_SD) > EVIDENCE {
                fitted
            } else {
                vec![0.0; width]
            };
            // The largest change of the factor at a move seen so far.
            let change = data
                .iter()
                .map(|p| (dot(&new, &p.phi) - dot(&old, &p.phi)).abs())
                .fold(0.0, f64::max);
            let t = if change > MAX_STEP {
                MAX_STEP / change
            } else {
                1.0
            };
            self.theta[k] = old.iter().zip(&new).map(|(o, n)| o + t * (n - o)).collect();
        }
    }
}

/// One mode's view of an observation.
struct Point {
    phi: Vec<f64>,
    psi: Vec<f64>,
    u: f64,
    y: f64,
    c: f64,
}

impl Point {
    fn of(o: &Observation, k: usize) -> Option<Self> {
        let score = *o.score_mm.get(k)?;
        let u = *o.shaped_log_factor.get(k)?;
        let c = *o.order.get(k)?;
        (score > 0.0 && score.is_finite() && u.is_finite() && c > 0.0).then(|| Point {
            phi: features(&o.from_deg, &o.to_deg),
            psi: excitation(&o.from_deg, &o.to_deg),
            u,
            y: score.ln(),
            c,
        })
    }
}

/// The model's log score at `p` for parameters `x` = [θ, β, ln σ], and its gradient.
fn predict(p: &Point, x: &[f64], width: usize) -> (f64, Vec<f64>) {
    let (theta, rest) = x.split_at(width);
    let (beta, s) = rest.split_at(p.psi.len());
    let sigma2 = (2.0 * s[0]).exp();
    let e = p.u - dot(theta, &p.phi);
    let q = e * e + sigma2;
    let value = dot(beta, &p.psi) + p.c * q.ln();
    let mut grad = Vec::with_capacity(x.len());
    grad.extend(p.phi.iter().map(|f| p.c * (-2.0 * e * f) / q));
    grad.extend(p.psi.iter().copied());
    grad.push(p.c * 2.0 * sigma2 / q);
    (value, grad)
}

/// Levenberg–Marquardt on the Huber-weighted log scores with the prior on θ, from `theta0`
/// (held there unless `theta_free`); θ and the loss, or `None` where the fit did not
/// converge to finite numbers.
fn fit(data: &[Point], theta0: &[f64], theta_free: bool) -> Option<(Vec<f64>, f64)> {
    let width = theta0.len();
    let nb = data[0].psi.len();
    let n = width + nb + 1;
    let prior = SCORE_SD / PRIOR_SD;
    // Start: θ as learned, σ at the probe's size, β by least squares given those.
    let mut x: Vec<f64> = theta0.to_vec();
    x.extend(std::iter::repeat_n(0.0, nb));
    x.push(PROBE.ln());
    let baseline: Vec<f64> = data.iter().map(|p| p.y - predict(p, &x, width).0).collect();
    let beta = least_squares(
        &data.iter().map(|p| p.psi.clone()).collect::<Vec<_>>(),
        &baseline,
        1e-6,
    )?;
    x[width..width + nb].copy_from_slice(&beta);
    let loss = |x: &[f64]| -> f64 {
        let fit: f64 = data
            .iter()
            .map(|p| huber(p.y - predict(p, x, width).0))
            .sum();
        fit + x[..width].iter().map(|t| (prior * t).powi(2)).sum::<f64>()
    };
    let mut current = loss(&x);
    let mut lambda = 1e-2;
    for _ in 0..100 {
        // Normal equations of the Huber-weighted (IRLS) problem with the prior.
        let mut jtj = vec![vec![0.0; n]; n];
        let mut jtr = vec![0.0; n];
        for p in data {
            let (v, g) = predict(p, &x, width);
            let r = p.y - v;
            let w = if r.abs() <= HUBER {
                1.0
            } else {
                HUBER / r.abs()
            };
            for a in 0..n {
                jtr[a] += w * g[a] * r;
                for b in 0..n {
                    jtj[a][b] += w * g[a] * g[b];
                }
            }
        }
        for a in 0..width {
            jtj[a][a] += prior * prior;
            jtr[a] -= prior * prior * x[a];
            if !theta_free {
                jtr[a] = 0.0;
                jtj[a].iter_mut().for_each(|v| *v = 0.0);
                for row in &mut jtj {
                    row[a] = 0.0;
                }
                jtj[a][a] = 1.0;
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut damped = jtj.clone();
            for (a, row) in damped.iter_mut().enumerate() {
                row[a] += lambda * (1.0 + jtj[a][a]);
            }
            let Some(step) = solve(damped, jtr.clone()) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = x.iter().zip(&step).map(|(a, d)| a + d).collect();
            let l = loss(&trial);
            if l.is_finite() && l < current {
                let gain = current - l;
                x = trial;
                current = l;
                lambda = (lambda / 3.0).max(1e-9);
                improved = gain > 1e-10;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let theta = x[..width].to_vec();
    (theta.iter().all(|t| t.is_finite()) && current.is_finite()).then_some((theta, current))
}

/// Half the squared residual inside [`HUBER`], linear beyond.
fn huber(r: f64) -> f64 {
    if r.abs() <= HUBER {
        r * r
    } else {
        HUBER * (2.0 * r.abs() - HUBER)
    }
}

/// Ridge least squares: the x minimising |A x − b|² + ridge·|x|².
fn least_squares(a: &[Vec<f64>], b: &[f64], ridge: f64) -> Option<Vec<f64>> {
    let n = a.first()?.len();
    let mut ata = vec![vec![0.0; n]; n];
    let mut atb = vec![0.0; n];
    for (row, &y) in a.iter().zip(b) {
        for i in 0..n {
            atb[i] += row[i] * y;
            for j in 0..n {
                ata[i][j] += row[i] * row[j];
            }
        }
    }
    for (i, row) in ata.iter_mut().enumerate() {
        row[i] += ridge;
    }
    solve(ata, atb)
}

/// `a x = b` by LU decomposition (nalgebra's, with partial pivoting); `None` for a singular
/// system.
fn solve(a: Vec<Vec<f64>>, b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    let x = DMatrix::from_fn(n, n, |i, j| a[i][j])
        .lu()
        .solve(&DVector::from_vec(b))?;
    x.iter()
        .all(|v| v.is_finite())
        .then(|| x.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Scores from a known truth: mode 0's best log factor is `truth(move)`; the score grows
    /// as the square of the miss, on top of an excitation and a floor.
    fn observe(
        learned: &Learned,
        from: [f64; 2],
        to: [f64; 2],
        truth: impl Fn(&[f64], &[f64]) -> f64,
    ) -> Observation {
        let u = learned.log_factor(0, &from, &to) + learned.probe(0);
        let e = u - truth(&from, &to);
        let excitation = 1.0 + (to[1] - from[1]).abs() / 30.0;
        Observation {
            from_deg: from.to_vec(),
            to_deg: to.to_vec(),
            shaped_log_factor: vec![u],
            score_mm: vec![excitation * (e * e + 0.01f64.powi(2))],
            order: vec![1.0],
        }
    }

    fn moves(n: usize, seed: u64) -> Vec<([f64; 2], [f64; 2])> {
        let mut z = seed;
        let mut next = move || {
            z = z
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (z >> 11) as f64 / (1u64 << 53) as f64 * 90.0
        };
        (0..n)
            .map(|_| ([next(), next()], [next(), next()]))
            .collect()
    }

    #[test]
    fn a_correction_that_depends_on_the_travel_is_learned_and_generalises() {
        // Mode 0 wants 6 % lower the farther joint 2 travels.
        let truth = |f: &[f64], t: &[f64]| -0.06 * (t[1] - f[1]).abs() / 90.0 - 0.01;
        let mut learned = Learned::default();
        for (from, to) in moves(60, 1) {
            let o = observe(&learned, from, to, truth);
            learned.learn(o);
        }
        for (from, to) in moves(20, 99) {
            let got = learned.log_factor(0, &from, &to);
            let want = truth(&from, &to);
            assert!(
                (got - want).abs() < 0.012,
                "{from:?}→{to:?}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn nothing_to_learn_learns_nothing_and_a_wild_window_moves_it_little() {
        let mut learned = Learned::default();
        for (from, to) in moves(30, 3) {
            let o = observe(&learned, from, to, |_, _| 0.0);
            learned.learn(o);
        }
        let probe = [([10.0, 10.0], [80.0, 60.0]), ([50.0, 70.0], [20.0, 5.0])];
        for (from, to) in probe {
            assert!(learned.log_factor(0, &from, &to).abs() < 0.01);
        }
        let before: Vec<f64> = probe
            .iter()
            .map(|(f, t)| learned.log_factor(0, f, t))
            .collect();
        let mut wild = observe(&learned, [10.0, 10.0], [80.0, 60.0], |_, _| 0.0);
        wild.score_mm[0] *= 1e4; // a window ruined by a knock on the arm
        learned.learn(wild);
        for ((f, t), b) in probe.iter().zip(before) {
            assert!((learned.log_factor(0, f, t) - b).abs() <= MAX_STEP + 1e-12);
        }
    }

    #[test]
    fn probes_balance_and_the_factor_is_bounded() {
        let mut learned = Learned::default();
        let mut plus = 0;
        for m in 0..200 {
            learned.moves = m;
            plus += usize::from(learned.probe(0) > 0.0);
            assert_eq!(learned.probe(1).abs(), PROBE);
        }
        assert!((80..=120).contains(&plus), "{plus}");
        learned.theta = vec![vec![5.0, 0.0, 0.0, 0.0, 0.0]];
        assert_eq!(
            learned.log_factor(0, &[0.0, 0.0], &[1.0, 1.0]),
            MAX_LOG_FACTOR
        );
        assert_eq!(learned.log_factor(1, &[0.0, 0.0], &[1.0, 1.0]), 0.0);
    }
}
