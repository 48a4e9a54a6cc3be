//! The MPU6050 at the tip: specific force in the sensor frame through the digital low-pass
//! filter, plus bias and white noise, clipped to the range and quantised to 16 bits.
#![allow(
    clippy::indexing_slicing,
    reason = "the three accelerometer axes: [f64; 3] arrays indexed 0..3"
)]

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;

use crate::analysis::synth::G;
use crate::profile;

#[derive(Debug, Clone)]
pub(crate) struct ImuModel {
    /// Full scale, m/s².
    range: f64,
    /// One count, m/s².
    lsb: f64,
    /// One-pole DLPF coefficient per physics step.
    alpha: f64,
    filtered: Option<[f64; 3]>,
    sigma: f64,
    bias: [f64; 3],
    rng: Xoshiro256PlusPlus,
    seed: u64,
}

impl ImuModel {
    /// An IMU as configured, its filter run every `step_s` seconds.
    pub fn new(config: &profile::Imu, step_s: f64) -> Self {
        let range = config.range_g * G;
        let density = config.noise_ug_per_rthz * 1e-6 * G;
        // Noise bandwidth: the DLPF's (π/2 × its corner for one pole), at most Nyquist.
        let bandwidth = (config.dlpf_hz * std::f64::consts::FRAC_PI_2).min(config.rate_hz / 2.0);
        Self {
            range,
            lsb: 2.0 * range / 65536.0,
            alpha: 1.0 - (-std::f64::consts::TAU * config.dlpf_hz * step_s).exp(),
            filtered: None,
            sigma: density * bandwidth.sqrt(),
            bias: config.bias_mps2,
            rng: Xoshiro256PlusPlus::seed_from_u64(config.seed),
            seed: config.seed,
        }
    }

    /// Forgets the filter's state and starts the noise afresh for an arm put at rest at `q`:
    /// the same rest pose gives the same noise from there on, so that a move made from rest
    /// reads the same whatever came before it (a served move after a home, and `quell move`
    /// in a process of its own, measure alike).
    pub fn rest_at(&mut self, q: &[f64]) {
        self.reset();
        // FNV-1a over the pose's bits, folded into the profile's seed.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in q.iter().flat_map(|x| x.to_bits().to_le_bytes()) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
        self.rng = Xoshiro256PlusPlus::seed_from_u64(self.seed ^ h);
    }

    /// Feeds the true specific force (sensor frame) of one physics step through the DLPF.
    pub fn filter(&mut self, force: [f64; 3]) {
        let y = self.filtered.get_or_insert(force);
        for (y, f) in y.iter_mut().zip(force) {
            *y += self.alpha * (f - *y);
        }
    }

    /// Forgets the filter's state (the arm was put somewhere new).
    pub fn reset(&mut self) {
        self.filtered = None;
    }

    /// Takes one sample: filtered force + bias + noise, clipped and quantised.
    pub fn read(&mut self) -> [f64; 3] {
        let y = self.filtered.unwrap_or([0.0; 3]);
        let mut out = [0.0; 3];
        for i in 0..3 {
            let noise: f64 = self.rng.sample::<f64, _>(StandardNormal) * self.sigma;
            let v = (y[i] + self.bias[i] + noise).clamp(-self.range, self.range - self.lsb);
            out[i] = (v / self.lsb).round() * self.lsb;
        }
        out
    }
}
