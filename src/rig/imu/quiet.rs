//! Whether the arm is still, by the IMU: how much it rings over a short window, against the
//! sensor's own noise in that window; and whether the sensor reads anything at all (a stuck
//! sensor, or a bridge repeating one line, reads the very same value on every axis).
#![allow(
    clippy::indexing_slicing,
    reason = "three accelerometer axes (axis < 3), windows(2) pairs, and windows cut by partition_point on the same samples"
)]

use crate::vocabulary::Sample;

/// The arm is quiet when the IMU's RMS deviation from its mean over the window is at most this
/// many times the sensor's noise there (see [`noise_mps2`]): the ringing left is then about
/// 1.7 noise floors, about 2 % of what a 3° probe step leaves on the simulated arm, and the modes
/// measured after it are those measured from rest (within 0.02 % in frequency, 1 % in damping).
pub const QUIET_NOISE_FACTOR: f64 = 2.0;
/// ... and never needs to be below this, m/s² (an MPU6050's noise, all three axes, is about
/// 0.055 at 200 Hz): a quieter sensor does not make the arm wait for less than that.
pub const QUIET_FLOOR_MPS2: f64 = 0.06;

/// The samples timed `from_s..=to_s`.
fn within(samples: &[Sample], from_s: f64, to_s: f64) -> &[Sample] {
    let tail = &samples[samples.partition_point(|s| s.t < from_s)..];
    &tail[..tail.partition_point(|s| s.t <= to_s)]
}

/// The IMU's RMS deviation from its mean over the samples timed `from_s..=to_s`, all three
/// axes together, m/s²; infinite with fewer than two samples there (nothing shows it still).
pub fn ringing_mps2(samples: &[Sample], from_s: f64, to_s: f64) -> f64 {
    let w = within(samples, from_s, to_s);
    if w.len() < 2 {
        return f64::INFINITY;
    }
    let n = w.len() as f64;
    (0..3)
        .map(|axis| {
            let mean = w.iter().map(|s| s.accel[axis]).sum::<f64>() / n;
            w.iter()
                .map(|s| (s.accel[axis] - mean).powi(2))
                .sum::<f64>()
                / n
        })
        .sum::<f64>()
        .sqrt()
}

/// The sensor's noise over the samples timed `from_s..=to_s`, all three axes together, m/s²:
/// the RMS of the sample-to-sample differences over √2, which white noise sets and a ringing
/// of a few Hz barely touches (a 2 Hz swing changes by 6 % of its amplitude in a 200 Hz
/// sample). 0 with fewer than three samples.
pub fn noise_mps2(samples: &[Sample], from_s: f64, to_s: f64) -> f64 {
    let w = within(samples, from_s, to_s);
    if w.len() < 3 {
        return 0.0;
    }
    let n = (w.len() - 1) as f64;
    (0..3)
        .map(|axis| {
            let d: Vec<f64> = w
                .windows(2)
                .map(|p| p[1].accel[axis] - p[0].accel[axis])
                .collect();
            let mean = d.iter().sum::<f64>() / n;
            d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n / 2.0
        })
        .sum::<f64>()
        .sqrt()
}

/// How still the arm must be for a sensor of `noise_mps2`: [`QUIET_NOISE_FACTOR`] times its
/// noise, at least [`QUIET_FLOOR_MPS2`], m/s².
pub fn quiet_target_mps2(noise_mps2: f64) -> f64 {
    (QUIET_NOISE_FACTOR * noise_mps2).max(QUIET_FLOOR_MPS2)
}

/// The ringing over the window `to_s − window_s ..= to_s`, and the target it must come down to.
pub fn ringing_and_target(samples: &[Sample], to_s: f64, window_s: f64) -> (f64, f64) {
    let from = to_s - window_s;
    (
        ringing_mps2(samples, from, to_s),
        quiet_target_mps2(noise_mps2(samples, from, to_s)),
    )
}

/// A sensor that reads exactly the same on every axis for this long is stuck, s: a real
/// accelerometer's noise changes its reading every sample (an MPU6050's by a dozen counts).
pub const STUCK_S: f64 = 0.5;

/// Watches readings for a stuck sensor: every axis the same, bit for bit, reading after
/// reading, for [`STUCK_S`] or longer.
#[derive(Debug, Clone, Default)]
pub struct StuckWatch {
    last: Option<[f64; 3]>,
    /// Time of the first reading of the current run of identical ones.
    run_from: f64,
    run: usize,
    /// Whether the current run was already reported.
    told: bool,
    /// Runs reported so far.
    pub episodes: usize,
}

impl StuckWatch {
    /// Takes one reading (filled-in readings are not the sensor's: skip them); returns the
    /// reading and the run's length (readings, seconds) the first time a run reaches
    /// [`STUCK_S`].
    pub fn reading(&mut self, t: f64, accel: [f64; 3]) -> Option<([f64; 3], usize, f64)> {
        if self.last == Some(accel) {
            self.run += 1;
        } else {
            self.last = Some(accel);
            self.run = 1;
            self.run_from = t;
            self.told = false;
        }
        let span = t - self.run_from;
        if !self.told && self.run >= 3 && span >= STUCK_S {
            self.told = true;
            self.episodes += 1;
            return Some((accel, self.run, span));
        }
        None
    }

    /// Whether the sensor reads stuck right now.
    pub fn stuck(&self) -> bool {
        self.told
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    fn at(t: f64, accel: [f64; 3]) -> Sample {
        Sample {
            t,
            accel,
            joints: vec![0.0, 0.0],
            commanded: vec![0.0, 0.0],
            tip: None,
        }
    }

    /// Deterministic noise of about `sigma` per axis.
    fn noise(i: usize, axis: usize, sigma: f64) -> f64 {
        let x = ((i * 3 + axis) as f64 * 12.9898).sin() * 43_758.545;
        (x - x.floor() - 0.5) * sigma * 12f64.sqrt()
    }

    #[test]
    fn ringing_is_the_deviation_within_the_window_only() {
        let samples: Vec<Sample> = (0..700)
            .map(|i| {
                let t = i as f64 / 200.0;
                let x = if t < 2.0 { (TAU * 2.0 * t).sin() } else { 0.0 };
                at(t, [x, 9.81, 0.0])
            })
            .collect();
        let ringing = ringing_mps2(&samples, 1.0, 2.0);
        assert!((ringing - 0.5f64.sqrt()).abs() < 0.01, "{ringing}");
        assert!(ringing_mps2(&samples, 2.0, 3.5) < 1e-12);
        assert_eq!(ringing_mps2(&samples, 1.0, 1.004), f64::INFINITY);
        assert_eq!(ringing_mps2(&[], 0.0, 1.0), f64::INFINITY);
    }

    #[test]
    fn the_noise_floor_is_told_apart_from_a_slow_ringing() {
        let sigma = 0.03;
        let ringing = |amp: f64| -> Vec<Sample> {
            (0..200)
                .map(|i| {
                    let t = i as f64 / 200.0;
                    let r = amp * (TAU * 1.8 * t).sin();
                    at(
                        t,
                        [
                            r + noise(i, 0, sigma),
                            9.81 + noise(i, 1, sigma),
                            noise(i, 2, sigma),
                        ],
                    )
                })
                .collect()
        };
        let still = ringing(0.0);
        let n = noise_mps2(&still, 0.0, 1.0);
        assert!((n / (sigma * 3f64.sqrt()) - 1.0).abs() < 0.15, "{n}");
        let (r, target) = ringing_and_target(&still, 1.0, 1.0);
        assert!(r <= target, "{r} > {target}");
        // A ringing of 1 m/s² barely moves the noise estimate, and is far from quiet.
        let loud = ringing(1.0);
        assert!((noise_mps2(&loud, 0.0, 1.0) / n - 1.0).abs() < 0.2);
        let (r, target) = ringing_and_target(&loud, 1.0, 1.0);
        assert!(r > 5.0 * target, "{r} vs {target}");
        assert_eq!(quiet_target_mps2(0.0), QUIET_FLOOR_MPS2);
    }

    #[test]
    fn a_constant_reading_is_stuck_after_half_a_second_and_told_once() {
        let mut w = StuckWatch::default();
        let mut told = Vec::new();
        for i in 0..400 {
            let t = i as f64 / 200.0;
            // Noisy for 0.5 s, then the same reading for 1.5 s.
            let a = if t < 0.5 {
                [noise(i, 0, 0.03), 9.81, 0.0]
            } else {
                [0.1, 9.8, 0.2]
            };
            if let Some(hit) = w.reading(t, a) {
                told.push((t, hit));
            }
        }
        assert_eq!(told.len(), 1, "{told:?}");
        assert!((told[0].0 - 1.0).abs() < 0.01, "{told:?}");
        assert!(w.stuck());
        assert_eq!(w.episodes, 1);
        // It moves again: no longer stuck.
        assert!(w.reading(2.0, [0.2, 9.8, 0.2]).is_none());
        assert!(!w.stuck());
    }
}
