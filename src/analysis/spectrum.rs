//! Detrending, windowing and the single-sided amplitude spectrum.

use std::f64::consts::TAU;
use std::sync::Arc;

use realfft::{RealFftPlanner, RealToComplex};

/// A single-sided amplitude spectrum: bin `k` is at `k · bin_hz` Hz, and a sinusoid of
/// amplitude A (in the input's units, m/s² for acceleration) shows a peak of height A.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Spectrum {
    pub bin_hz: f64,
    pub amplitude: Vec<f64>,
}

impl Spectrum {
    pub fn freq(&self, bin: usize) -> f64 {
        bin as f64 * self.bin_hz
    }

    /// Bins whose frequency lies in `[lo, hi]`, clamped to the spectrum.
    pub(crate) fn bins_in(&self, lo: f64, hi: f64) -> std::ops::Range<usize> {
        let first = (lo / self.bin_hz).ceil().max(0.0) as usize;
        let last = ((hi / self.bin_hz).floor() as usize + 1).min(self.amplitude.len());
        first.min(last)..last
    }
}

/// Removes the least-squares straight line (mean and linear trend): gravity and slow drift.
pub fn detrend(x: &[f64]) -> Vec<f64> {
    let n = x.len() as f64;
    if x.len() < 2 {
        return vec![0.0; x.len()];
    }
    let t_mean = (n - 1.0) / 2.0;
    let x_mean = x.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, &v) in x.iter().enumerate() {
        let dt = i as f64 - t_mean;
        sxy += dt * (v - x_mean);
        sxx += dt * dt;
    }
    let slope = sxy / sxx;
    x.iter()
        .enumerate()
        .map(|(i, &v)| v - x_mean - slope * (i as f64 - t_mean))
        .collect()
}

/// Computes amplitude spectra, caching FFT plans and buffers between calls of the same size.
#[derive(Default)]
pub struct SpectrumEngine {
    planner: RealFftPlanner<f64>,
    plan: Option<(usize, Arc<dyn RealToComplex<f64>>)>,
    window: Vec<f64>,
    input: Vec<f64>,
    output: Vec<realfft::num_complex::Complex64>,
}

impl std::fmt::Debug for SpectrumEngine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpectrumEngine").finish_non_exhaustive()
    }
}

impl SpectrumEngine {
    /// Amplitude spectrum of `x` (already detrended) sampled at `fs`: Hann window (when
    /// `hann`), zero padding to the next power of two ≥ `pad_factor · len`, real FFT.
    pub fn amplitude(&mut self, x: &[f64], fs: f64, pad_factor: usize, hann: bool) -> Spectrum {
        let n = x.len();
        let len = if pad_factor <= 1 {
            n.max(2)
        } else {
            (n * pad_factor).next_power_of_two()
        };
        if self.window.len() != n {
            self.window = (0..n)
                .map(|i| 0.5 - 0.5 * (TAU * i as f64 / (n.max(2) - 1) as f64).cos())
                .collect();
        }
        let fft = match &self.plan {
            Some((l, fft)) if *l == len => fft.clone(),
            _ => {
                let fft = self.planner.plan_fft_forward(len);
                self.plan = Some((len, fft.clone()));
                self.input = fft.make_input_vec();
                self.output = fft.make_output_vec();
                fft
            }
        };
        let gain: f64 = if hann {
            self.window.iter().sum()
        } else {
            n as f64
        };
        self.input.fill(0.0);
        for ((dst, &v), &w) in self.input.iter_mut().zip(x).zip(&self.window) {
            *dst = if hann { v * w } else { v };
        }
        // Lengths come from the plan itself, so the FFT cannot fail.
        fft.process(&mut self.input, &mut self.output)
            .expect("buffers sized by the plan");
        let amplitude = self
            .output
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let one_sided = if k == 0 || (len % 2 == 0 && k == len / 2) {
                    1.0
                } else {
                    2.0
                };
                one_sided * c.norm() / gain
            })
            .collect();
        Spectrum {
            bin_hz: fs / len as f64,
            amplitude,
        }
    }
}
