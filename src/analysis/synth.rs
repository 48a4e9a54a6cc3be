//! Synthetic IMU records of free decays with MPU6050-like noise: the ground truth the analysis is
//! tested and benchmarked against.

use std::f64::consts::TAU;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

/// Standard gravity, m/s².
pub const G: f64 = 9.80665;
/// The MPU6050's accelerometer noise density: 400 µg/√Hz, in m/s²/√Hz.
pub(crate) const MPU6050_NOISE_DENSITY: f64 = 400e-6 * G;

/// One mode of a synthetic decay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthMode {
    /// Undamped natural frequency, Hz.
    pub freq_hz: f64,
    pub zeta: f64,
    /// Amplitude at t = 0, m/s².
    pub amplitude: f64,
    /// Phase at t = 0, rad.
    pub phase: f64,
}

/// A free decay as an accelerometer axis records it.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeDecay {
    pub modes: Vec<SynthMode>,
    pub sample_rate_hz: f64,
    pub duration_s: f64,
    /// Constant offset (the gravity component on this axis), m/s².
    pub offset: f64,
    /// Slow linear drift, m/s² per s.
    pub drift: f64,
    /// White noise density, m/s²/√Hz (σ per sample = density · √(fs/2)).
    pub noise_density: f64,
    /// Full-scale range in g for 16-bit quantization (2.0 for ±2 g), or `None`.
    pub quantize_range_g: Option<f64>,
    pub seed: u64,
}

impl FreeDecay {
    /// The paper's two modes (1.9 and 3.8 Hz) with damping `zeta`, as an MPU6050 at ±2 g sees
    /// them late in a residual window: 2 and 1 m/s² (14 and 1.8 mm at the tip) on top of
    /// gravity.
    pub fn two_mode(zeta: (f64, f64), sample_rate_hz: f64, duration_s: f64, seed: u64) -> Self {
        Self {
            modes: vec![
                SynthMode {
                    freq_hz: 1.9,
                    zeta: zeta.0,
                    amplitude: 2.0,
                    phase: 0.4,
                },
                SynthMode {
                    freq_hz: 3.8,
                    zeta: zeta.1,
                    amplitude: 1.0,
                    phase: 2.1,
                },
            ],
            sample_rate_hz,
            duration_s,
            offset: 0.7 * G,
            drift: 0.01,
            noise_density: MPU6050_NOISE_DENSITY,
            quantize_range_g: Some(2.0),
            seed,
        }
    }

    pub fn samples(&self) -> Vec<f64> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(self.seed);
        let sigma = self.noise_density * (self.sample_rate_hz / 2.0).sqrt();
        let n = (self.duration_s * self.sample_rate_hz).round() as usize;
        (0..n)
            .map(|i| {
                let t = i as f64 / self.sample_rate_hz;
                let clean: f64 = self
                    .modes
                    .iter()
                    .map(|m| {
                        let wn = TAU * m.freq_hz;
                        let wd = wn * (1.0 - m.zeta * m.zeta).sqrt();
                        m.amplitude * (-m.zeta * wn * t).exp() * (wd * t + m.phase).cos()
                    })
                    .sum();
                let noise: f64 = rng.sample::<f64, _>(StandardNormal) * sigma;
                let v = self.offset + self.drift * t + clean + noise;
                match self.quantize_range_g {
                    Some(range) => {
                        let lsb = 2.0 * range * G / 65536.0;
                        ((v / lsb).round().clamp(-32768.0, 32767.0)) * lsb
                    }
                    None => v,
                }
            })
            .collect()
    }
}

/// Damping pairs (mode 1, mode 2) of the accuracy table.
pub const ACCURACY_ZETAS: [(f64, f64); 6] = [
    (0.01, 0.01),
    (0.02, 0.04),
    (0.04, 0.02),
    (0.08, 0.08),
    (0.01, 0.08),
    (0.08, 0.01),
];
/// Record lengths (s) and sample rates (Hz) of the accuracy table.
pub const ACCURACY_DURATIONS: [f64; 4] = [2.0, 3.0, 4.0, 6.0];
pub const ACCURACY_RATES: [f64; 4] = [100.0, 250.0, 500.0, 1000.0];

/// The accuracy table: two-mode free decays at 1.9 and 3.8 Hz, every damping pair, length and
/// rate above, MPU6050 noise and 16-bit quantization at ±2 g; `seed` picks the noise.
pub fn accuracy_cases(seed: u64) -> Vec<FreeDecay> {
    let mut cases = Vec::new();
    for (i, &z) in ACCURACY_ZETAS.iter().enumerate() {
        for (j, &secs) in ACCURACY_DURATIONS.iter().enumerate() {
            for (k, &fs) in ACCURACY_RATES.iter().enumerate() {
                let case_seed = seed * 1000 + (100 * i + 10 * j + k) as u64;
                cases.push(FreeDecay::two_mode(z, fs, secs, case_seed));
            }
        }
    }
    cases
}
