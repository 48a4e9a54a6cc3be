//! The tip's residual displacement from the IMU alone: what a real arm, with no laser tracker,
//! is judged by.
//!
//! The window's mean specific force is gravity (the vibration averages out): it gives the
//! vertical, and the in-plane horizontal is the direction across it along which the residual
//! varies most. Each world component is fitted with the window's modes (their poles fixed, as
//! the analysis found them) and each mode's complex acceleration amplitude `C` becomes the
//! displacement amplitude `C / p²` (x = Re(D e^(pt)) has ẍ = Re(D p² e^(pt))). The displacement
//! is then the sum of decaying modes: noise and the band edges do not blow up as they do in a
//! double integration, and the decay continues past the window's end, which is what the
//! settling time is extrapolated from.
//!
//! Tilt: the rotation δφ of the sensor tips gravity into the reading (g·δφ across the
//! vertical), which an accelerometer alone cannot tell from acceleration; for a mode at ω it is
//! `g / (ω² R)` of the reading (R the distance from the mode's pivot), a quarter on the
//! simulated arm. Where the arm's link lengths are known ([`Kinematics`]) and the sensor sits
//! at the tip as the profiles mount it (x along the last link, y across it in the plane), each
//! mode is solved for the rotations of the two links that explain both in-plane axes, tilt
//! included, and the tip's displacement follows from them. Without the lengths, the world
//! components are used as measured: the vertical is free of tilt to first order, the
//! horizontal reads high by that fraction.
#![allow(
    clippy::indexing_slicing,
    reason = "three accelerometer axes and per-bin spectra built here to the length of the window"
)]

use realfft::num_complex::Complex64;
use std::f64::consts::TAU;

use super::{Mode, fit};

/// What the tilt correction needs of the arm: a two-link planar arm, the sensor at the tip of
/// link 2 (x along it, y across it in the plane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Link lengths, m.
    pub lengths: [f64; 2],
    /// Angle of link 1 from the horizontal (the shoulder servo's), rad.
    pub link1_rad: f64,
}

/// Longest settling time looked for past the window's start, s.
const MAX_SETTLE_S: f64 = 600.0;
/// Damping assumed for a mode whose damping is unknown, when fitting its amplitude: a lightly
/// damped structural mode's (closer to its decay than none). Its settling is not extrapolated.
const ASSUMED_ZETA: f64 = 0.02;
/// Below this |sin θ₂| the two links' rotations cannot be told apart reliably: the shoulder's
/// sag, which the servo angle does not show, is a few degrees; the tilt is left in then.
const MIN_SIN_THETA2: f64 = 0.34;
/// Rounds of the large-tilt refinement (see [`tilt_corrected`]).
const TILT_ITERATIONS: usize = 8;
/// Gravity must be at least this large in the mean for the vertical to be known, m/s².
const MIN_GRAVITY_MPS2: f64 = 1.0;

/// The IMU's estimate of the tip's residual motion in one window.
#[derive(Debug, Clone, PartialEq)]
pub struct TipEstimate {
    /// Peak-to-peak of the larger world component (horizontal, vertical) over the window, mm.
    pub p2p_mm: f64,
    /// From the window's start until the tip stays within the band for good, s; `None` when a
    /// mode that leaves the band does not decay (its damping is unknown).
    pub settle_s: Option<f64>,
    /// Whether that time lies past the window's end (from the modes' decay).
    pub extrapolated: bool,
}

/// A mode's pole −ζω + jω√(1 − ζ²), rad/s; an unknown damping (the damped fit failed, as it
/// does on a large, nonlinear residual) is taken as [`ASSUMED_ZETA`] for the amplitudes.
fn pole(m: &Mode) -> Complex64 {
    let omega = TAU * m.freq_hz;
    let zeta = m.damping.unwrap_or(ASSUMED_ZETA).clamp(0.0, 0.99);
    Complex64::new(-zeta * omega, omega * (1.0 - zeta * zeta).sqrt())
}

/// Each axis's mean with the window's modes taken out: gravity, even where a large residual
/// does not average out over the window (a stuck, constant axis is its own mean).
fn steady_means(axes: [&[f64]; 3], fs: f64, poles: &[Complex64]) -> Option<[f64; 3]> {
    let mut out = [0.0; 3];
    for (o, a) in out.iter_mut().zip(axes) {
        let mean = a.iter().sum::<f64>() / a.len().max(1) as f64;
        *o = if a.iter().all(|v| *v == a[0]) {
            mean
        } else {
            fit::steady_mean(a, fs, poles)?
        };
    }
    Some(out)
}

/// The world components of the residual specific force (horizontal in the plane, vertical),
/// m/s², the mean taken out; `None` without gravity in the mean.
fn world_components(axes: [&[f64]; 3], fs: f64, poles: &[Complex64]) -> Option<[Vec<f64>; 2]> {
    let n = axes[0].len();
    if n == 0 || axes.iter().any(|a| a.len() != n) {
        return None;
    }
    let mean = steady_means(axes, fs, poles)?;
    let g = (mean[0] * mean[0] + mean[1] * mean[1] + mean[2] * mean[2]).sqrt();
    if !g.is_finite() || g < MIN_GRAVITY_MPS2 {
        return None;
    }
    let up = mean.map(|m| m / g);
    // Two unit vectors across the vertical: e1 from the axis least along it.
    let least = (0..3)
        .min_by(|&a, &b| up[a].abs().total_cmp(&up[b].abs()))
        .unwrap_or(0);
    let mut e1 = [0.0; 3];
    e1[least] = 1.0;
    let d = dot(e1, up);
    e1 = [0, 1, 2].map(|c| e1[c] - d * up[c]);
    let norm = dot(e1, e1).sqrt();
    e1 = e1.map(|v| v / norm);
    let e2 = cross(up, e1);
    let residual = |i: usize| [0, 1, 2].map(|c| axes[c][i] - mean[c]);
    // The in-plane horizontal: the principal direction of the horizontal residual.
    let (mut s11, mut s12, mut s22) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let r = residual(i);
        let (a, b) = (dot(r, e1), dot(r, e2));
        s11 += a * a;
        s12 += a * b;
        s22 += b * b;
    }
    let angle = 0.5 * (2.0 * s12).atan2(s11 - s22);
    let (s, c) = angle.sin_cos();
    let horizontal = [0, 1, 2].map(|k| c * e1[k] + s * e2[k]);
    let project = |dir: [f64; 3]| (0..n).map(|i| dot(residual(i), dir)).collect();
    Some([project(horizontal), project(up)])
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// One world component's displacement as decaying modes: `(pole, amplitude D)`, m.
type Modal = Vec<(Complex64, Complex64)>;

fn displacement_at(modal: &Modal, t: f64) -> f64 {
    modal.iter().map(|(p, d)| (d * (p * t).exp()).re).sum()
}

/// An upper bound on |displacement| from `t` on, m.
fn envelope(modal: &Modal, t: f64) -> f64 {
    modal.iter().map(|(p, d)| d.norm() * (p.re * t).exp()).sum()
}

/// Estimates the tip's residual displacement from three accelerometer axes (specific force,
/// m/s², gravity included) sampled at `fs`, given the window's `modes`; `band_mm` is the
/// settling band. `None` when the window holds no modes or no gravity to find the vertical by.
pub fn estimate(
    axes: [&[f64]; 3],
    fs: f64,
    modes: &[Mode],
    band_mm: f64,
    kinematics: Option<Kinematics>,
) -> Option<TipEstimate> {
    if modes.is_empty() || !(fs.is_finite() && fs > 0.0) {
        return None;
    }
    // Where the joint fit failed, each mode's decay with its frequency held: what the
    // settling time and the tilt correction need.
    let known: Vec<Option<f64>> = modes.iter().map(|m| m.damping).collect();
    let dampings = if known.iter().all(Option::is_some) {
        known
    } else {
        let freqs: Vec<f64> = modes.iter().map(|m| m.freq_hz).collect();
        fit::decay_ratios(&axes, fs, &freqs, &known)
    };
    let modes: Vec<Mode> = modes
        .iter()
        .zip(&dampings)
        .map(|(m, z)| Mode { damping: *z, ..*m })
        .collect();
    let poles: Vec<Complex64> = modes.iter().map(pole).collect();
    let n = axes[0].len();
    let damped = modes.iter().all(|m| m.damping.is_some());
    let corrected = kinematics
        .filter(|_| damped)
        .and_then(|k| tilt_corrected(axes, fs, &poles, k));
    let modal = match corrected {
        Some(modal) => modal,
        None => world_components(axes, fs, &poles)?
            .iter()
            .map(|x| {
                let c = fit::complex_amplitudes(x, fs, &poles)?;
                Some(
                    poles
                        .iter()
                        .zip(c)
                        .map(|(p, c)| (*p, c / (p * p)))
                        .collect(),
                )
            })
            .collect::<Option<Vec<Modal>>>()?,
    };
    let duration = n as f64 / fs;
    let p2p_mm = modal
        .iter()
        .map(|m| {
            let (lo, hi) = (0..n)
                .map(|i| displacement_at(m, i as f64 / fs))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                });
            1e3 * (hi - lo)
        })
        .fold(0.0, f64::max);
    let settle_s = damped.then(|| settle_time(&modal, band_mm / 1e3)).flatten();
    Some(TipEstimate {
        p2p_mm,
        settle_s,
        extrapolated: settle_s.is_some_and(|s| s > duration),
    })
}

/// The tip's world displacement (horizontal, vertical) as decaying modes, each mode solved for
/// the rotations δθ₁ of link 1 and δφ of link 2 (absolute) that explain both in-plane sensor
/// axes, gravity's tilt included:
///
/// ```text
/// a_x = p² L₁ sin θ₂ δθ₁             + g cos φ δφ
/// a_y = p² L₁ cos θ₂ δθ₁ + p² L₂ δφ − g sin φ δφ
/// ```
/// (φ the sensor's angle from the mean specific force, θ₂ = φ − θ₁); `None` without gravity in
/// the mean, or where the two rotations cannot be told apart (the links nearly in line).
fn tilt_corrected(
    axes: [&[f64]; 3],
    fs: f64,
    poles: &[Complex64],
    k: Kinematics,
) -> Option<Vec<Modal>> {
    let n = axes[0].len();
    if n == 0 || axes[1].len() != n {
        return None;
    }
    let mean = steady_means(axes, fs, poles)?;
    let g = mean[0].hypot(mean[1]);
    if !g.is_finite() || g < MIN_GRAVITY_MPS2 {
        return None;
    }
    let phi = mean[0].atan2(mean[1]);
    let theta2 = phi - k.link1_rad;
    if theta2.sin().abs() < MIN_SIN_THETA2 {
        return None;
    }
    let [l1, l2] = k.lengths;
    let cx = fit::complex_amplitudes(axes[0], fs, poles)?;
    let cy = fit::complex_amplitudes(axes[1], fs, poles)?;
    // Normals to the links in the world (the direction each link's rotation moves the tip).
    let n1 = [-k.link1_rad.sin(), k.link1_rad.cos()];
    let n2 = [-phi.sin(), phi.cos()];
    // First order: both rotations from the sensor-frame amplitudes.
    let mut rotations = Vec::with_capacity(poles.len());
    for (kk, &p) in poles.iter().enumerate() {
        let p2 = p * p;
        let (a, b) = (p2 * l1 * theta2.sin(), Complex64::from(g * phi.cos()));
        let (c, d) = (p2 * l1 * theta2.cos(), p2 * l2 - g * phi.sin());
        let det = a * d - b * c;
        // Relative to the no-tilt determinant's scale: below a percent, the solve is noise.
        if det.norm() < 1e-2 * (p2.norm() * g * l1).max(f64::MIN_POSITIVE) {
            return None;
        }
        rotations.push((
            (d * cx[kk] - b * cy[kk]) / det,
            (a * cy[kk] - c * cx[kk]) / det,
        ));
    }
    // A large residual tilts the sensor tens of degrees: rotate every sample into the world
    // by the sensor's angle at that instant (from the rotations found so far), fit the world
    // acceleration, and solve its displacement for the rotations again.
    let world_det = l1 * l2 * (n1[0] * n2[1] - n1[1] * n2[0]);
    if world_det.abs() > 1e-3 * l1 * l2 {
        for _ in 0..TILT_ITERATIONS {
            let mut wx = Vec::with_capacity(n);
            let mut wy = Vec::with_capacity(n);
            for (i, (&fx, &fy)) in axes[0].iter().zip(axes[1]).enumerate() {
                let t = i as f64 / fs;
                let dphi: f64 = poles
                    .iter()
                    .zip(&rotations)
                    .map(|(p, (_, r))| (r * (p * t).exp()).re)
                    .sum();
                let (s, c) = (phi + dphi).sin_cos();
                wx.push(fx * c - fy * s);
                wy.push(fx * s + fy * c);
            }
            let ch = fit::complex_amplitudes(&wx, fs, poles)?;
            let cv = fit::complex_amplitudes(&wy, fs, poles)?;
            for (kk, &p) in poles.iter().enumerate() {
                let (h, v) = (ch[kk] / (p * p), cv[kk] / (p * p));
                // h = L₁n1ₓ δθ₁ + L₂n2ₓ δφ, v likewise.
                let solved = (
                    (h * (l2 * n2[1]) - v * (l2 * n2[0])) / world_det,
                    (v * (l1 * n1[0]) - h * (l1 * n1[1])) / world_det,
                );
                // Halfway to the new solution: the full step overshoots and oscillates.
                let r = &mut rotations[kk];
                *r = (0.5 * (r.0 + solved.0), 0.5 * (r.1 + solved.1));
            }
        }
    }
    let displacement = |c: usize| -> Modal {
        poles
            .iter()
            .zip(&rotations)
            .map(|(p, (d1, dphi))| (*p, d1 * (l1 * n1[c]) + dphi * (l2 * n2[c])))
            .collect()
    };
    Some(vec![displacement(0), displacement(1)])
}

/// From t = 0 until every component stays within ±`band` (m): the last time one is outside,
/// looked for on a grid finer than the fastest mode until the envelope is inside for good.
fn settle_time(modal: &[Modal], band: f64) -> Option<f64> {
    let fastest = modal
        .iter()
        .flatten()
        .map(|(p, _)| p.im)
        .fold(0.0, f64::max);
    // Forty points a period of the fastest mode place the last exit from the band to a few
    // ms; the sample rate does not matter (the modes are known between samples).
    let step = (TAU / fastest.max(1e-9) / 40.0).min(0.05);
    let outside = |t: f64| modal.iter().any(|m| displacement_at(m, t).abs() > band);
    let inside_for_good = |t: f64| modal.iter().all(|m| envelope(m, t) <= band);
    let mut last_outside = None;
    let mut k = 0u64;
    loop {
        let t = k as f64 * step;
        if inside_for_good(t) {
            break;
        }
        if t > MAX_SETTLE_S {
            return None;
        }
        if outside(t) {
            last_outside = Some(t);
        }
        k += 1;
    }
    Some(last_outside.map_or(0.0, |t| t + step))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sensor at angle φ in the vertical plane reading a tip that moves `x(t)` horizontally
    /// and `y(t)` vertically (no tilt).
    fn window(fs: f64, secs: f64, phi: f64, motion: impl Fn(f64) -> [f64; 2]) -> [Vec<f64>; 3] {
        let g = 9.80665;
        let (s, c) = phi.sin_cos();
        let h = 1e-4;
        let mut out = [Vec::new(), Vec::new(), Vec::new()];
        for i in 0..(fs * secs) as usize {
            let t = i as f64 / fs;
            let acc =
                |k: usize| (motion(t + h)[k] - 2.0 * motion(t)[k] + motion(t - h)[k]) / (h * h);
            let f = [acc(0), acc(1) + g];
            out[0].push(f[0] * c + f[1] * s);
            out[1].push(-f[0] * s + f[1] * c);
            out[2].push(0.0);
        }
        out
    }

    fn decay(f: f64, zeta: f64, amp: f64, t: f64) -> f64 {
        let w = TAU * f;
        amp * (-zeta * w * t).exp() * (w * (1.0 - zeta * zeta).sqrt() * t + 0.4).cos()
    }

    fn mode(f: f64, zeta: f64) -> Mode {
        Mode {
            freq_hz: f,
            damping: Some(zeta),
            amplitude: 1.0,
            snr_db: 40.0,
        }
    }

    #[test]
    fn displacement_of_two_modes_at_any_mounting() {
        for phi in [0.0, 0.7, 1.57, 2.5] {
            let motion = |t: f64| {
                [
                    decay(1.9, 0.02, 0.030, t) + decay(3.8, 0.03, 0.004, t),
                    decay(1.9, 0.02, -0.010, t),
                ]
            };
            let w = window(200.0, 4.0, phi, motion);
            let truth = {
                let xs: Vec<f64> = (0..800).map(|i| motion(i as f64 / 200.0)[0]).collect();
                let (lo, hi) = xs
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
                        (l.min(v), h.max(v))
                    });
                1e3 * (hi - lo)
            };
            let est = estimate(
                [&w[0], &w[1], &w[2]],
                200.0,
                &[mode(1.9, 0.02), mode(3.8, 0.03)],
                2.0,
                None,
            )
            .unwrap();
            assert!(
                (est.p2p_mm - truth).abs() < 0.01 * truth,
                "φ {phi}: {} vs {truth}",
                est.p2p_mm
            );
        }
    }

    #[test]
    fn settling_is_extrapolated_from_the_decay() {
        // 30 mm at ζ 0.02, 1.9 Hz: the envelope reaches 2 mm after ln(15)/(ζω) = 11.3 s.
        let w = window(200.0, 4.0, 0.3, |t| [decay(1.9, 0.02, 0.030, t), 0.0]);
        let est = estimate([&w[0], &w[1], &w[2]], 200.0, &[mode(1.9, 0.02)], 2.0, None).unwrap();
        let s = est.settle_s.unwrap();
        let envelope = (15.0f64).ln() / (0.02 * TAU * 1.9);
        assert!(est.extrapolated);
        assert!(
            s <= envelope + 0.01 && s > envelope - 0.6,
            "{s} vs {envelope}"
        );
        // A wider band is reached sooner, inside the window.
        let wide = estimate([&w[0], &w[1], &w[2]], 200.0, &[mode(1.9, 0.02)], 25.0, None).unwrap();
        assert!(!wide.extrapolated && wide.settle_s.unwrap() < 4.0);
        // A damping the joint fit could not give is measured with the frequency held.
        let unknown = Mode {
            damping: None,
            ..mode(1.9, 0.02)
        };
        let held = estimate([&w[0], &w[1], &w[2]], 200.0, &[unknown], 2.0, None).unwrap();
        assert!(
            (held.settle_s.unwrap() / s - 1.0).abs() < 0.1,
            "{held:?} vs {s}"
        );
        // A mode that does not decay in the window, outside the band: no settling time.
        let steady = window(200.0, 4.0, 0.3, |t| [decay(1.9, 0.0, 0.030, t), 0.0]);
        let never = estimate(
            [&steady[0], &steady[1], &steady[2]],
            200.0,
            &[unknown],
            2.0,
            None,
        )
        .unwrap();
        assert_eq!(never.settle_s, None);
    }

    #[test]
    fn no_estimate_without_modes_or_gravity() {
        let w = window(200.0, 4.0, 0.3, |t| [decay(1.9, 0.02, 0.030, t), 0.0]);
        assert_eq!(estimate([&w[0], &w[1], &w[2]], 200.0, &[], 2.0, None), None);
        let zero = vec![0.0; 800];
        assert_eq!(
            estimate([&zero, &zero, &zero], 200.0, &[mode(1.9, 0.02)], 2.0, None),
            None
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

        /// Any lightly damped mode, any amplitude up to 6 g, any in-plane mounting: the
        /// displacement is found within 2 %, and a wider band never settles later.
        #[test]
        fn one_mode_anywhere(
            f in 1.0f64..8.0,
            zeta in 0.005f64..0.08,
            accel in 0.5f64..60.0,
            vertical in 0.0f64..1.0,
            phi in -3.0f64..3.0,
        ) {
            let amp_m = accel / (TAU * f).powi(2);
            let motion = |t: f64| {
                let x = decay(f, zeta, amp_m, t);
                [x * (1.0 - vertical), x * vertical]
            };
            let w = window(200.0, 4.0, phi, motion);
            let truth = (0..2)
                .map(|c| {
                    let xs: Vec<f64> = (0..800).map(|i| motion(i as f64 / 200.0)[c]).collect();
                    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
                    1e3 * (hi - lo)
                })
                .fold(0.0, f64::max);
            let axes = [&w[0][..], &w[1][..], &w[2][..]];
            let est = estimate(axes, 200.0, &[mode(f, zeta)], 2.0, None).unwrap();
            proptest::prop_assert!((est.p2p_mm - truth).abs() < 0.02 * truth + 1e-3,
                "{} vs {truth}", est.p2p_mm);
            let wide = estimate(axes, 200.0, &[mode(f, zeta)], 10.0, None).unwrap();
            proptest::prop_assert!(wide.settle_s.unwrap() <= est.settle_s.unwrap() + 1e-9);
        }
    }
}
