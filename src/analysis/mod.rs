//! Spectral analysis of residual vibration: a window of IMU samples in, vibration modes out.
//!
//! detrend → Hann window → zero padding → real FFT → amplitude spectrum → automatic peaks above
//! a noise floor, refined below the bin spacing → a least-squares fit of damped sinusoids seeded
//! by those peaks, which gives each mode's natural frequency, damping ratio and amplitude.
#![allow(
    clippy::indexing_slicing,
    reason = "per mode and spectrum bin: bin ranges come from the spectrum's own bins_in, modes from the fit over them, axes are 0..3"
)]

pub mod displacement;
pub mod fit;
pub mod peaks;
pub mod spectrum;
pub mod synth;

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

use peaks::{Peak, PeakCriteria};
pub use spectrum::{Spectrum, SpectrumEngine, detrend};

/// A vibration mode found in a window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Mode {
    /// Undamped natural frequency, Hz.
    pub freq_hz: f64,
    /// Damping ratio ζ, or `None` when the record did not allow a trustworthy estimate.
    pub damping: Option<f64>,
    /// Amplitude of the decay at the window's start, m/s² (the spectral peak height when the
    /// damping fit failed).
    pub amplitude: f64,
    /// Spectral peak height over the noise floor, dB.
    pub snr_db: f64,
}

/// An accelerometer axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub(crate) const ALL: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(["x", "y", "z"][self.index()])
    }
}

/// Which axis to analyse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AxisChoice {
    /// The axis with the most energy in the analysis band.
    #[default]
    Auto,
    Fixed(Axis),
}

impl FromStr for AxisChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "x" => Ok(Self::Fixed(Axis::X)),
            "y" => Ok(Self::Fixed(Axis::Y)),
            "z" => Ok(Self::Fixed(Axis::Z)),
            _ => Err(format!("unknown axis '{s}' (expected x, y, z or auto)")),
        }
    }
}

/// How a window is analysed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalysisConfig {
    /// Frequency band searched for modes, Hz.
    pub band: (f64, f64),
    /// How many modes to return (the strongest).
    pub max_modes: usize,
    /// A peak must stand this far above the noise floor.
    pub min_snr_db: f64,
    /// ... and be this prominent, relative to the noise floor.
    pub min_prominence_db: f64,
    /// Peaks closer than this to a stronger one are not separate modes.
    pub min_separation_hz: f64,
    /// Zero padding: FFT length is the next power of two ≥ this × the window length.
    pub pad_factor: usize,
    /// Fitted modes more damped than this are not the lightly damped structural modes a shaper
    /// targets (a large, nonlinear residual also shows slow, heavily damped intermodulation
    /// products): they are dropped, and the next candidate takes their place.
    pub max_damping: f64,
    /// The tip has settled once it stays within ± this of rest, mm (`[analysis]
    /// settle_band_mm`).
    pub settle_band_mm: f64,
    /// The arm's link lengths, m, where known (the simulator's): they let the tip's
    /// displacement estimate take out the sensor's tilt ([`displacement`]).
    pub link_lengths_m: Option<[f64; 2]>,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self {
            band: (0.5, 20.0),
            max_modes: 2,
            // Noise alone tops 12 dB in about one window in a hundred and never reached 14
            // in 1200 trials; 15 dB keeps false modes out of surveys.
            min_snr_db: 15.0,
            min_prominence_db: 6.0,
            min_separation_hz: 0.25,
            pad_factor: 4,
            max_damping: 0.15,
            settle_band_mm: 2.0,
            link_lengths_m: None,
        }
    }
}

/// Most samples in one window: 17 minutes at 1 kHz; its zero-padded FFT takes about 100 MB.
pub(crate) const MAX_WINDOW_SAMPLES: usize = 1 << 20;
/// Longest residual window, s: two minutes hold six periods of the slowest mode a shaper is
/// designed for, and [`MAX_WINDOW_SAMPLES`] samples at 8 kHz.
pub const MAX_WINDOW_S: f64 = 120.0;

/// Checks a residual window length, s (a map's, a profile's, a move's).
pub fn check_window(window_s: f64) -> Result<(), String> {
    if window_s > 0.0 && window_s <= MAX_WINDOW_S {
        Ok(())
    } else {
        Err(format!(
            "the residual window must be more than 0 and at most {MAX_WINDOW_S} s, got {} s",
            crate::shaping::show(window_s)
        ))
    }
}
/// Most modes asked of one window: the longest chain a shaper is built from.
pub(crate) const MAX_MODES: usize = crate::shaping::MAX_CHAIN_MODES;
/// Most zero padding (FFT length over window length).
const MAX_PAD_FACTOR: usize = 16;
/// The band's low edge may be no lower than the slowest mode a shaper is designed for.
const MIN_BAND_HZ: f64 = crate::shaping::MIN_FREQ_HZ;

/// Why a window could not be analysed.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum AnalysisError {
    #[error("band {0}–{1} Hz is not an increasing frequency range from at least {MIN_BAND_HZ} Hz")]
    BadBand(f64, f64),
    #[error("sample rate must be positive, got {0} Hz")]
    BadSampleRate(f64),
    #[error("window has {0} samples; at least 16 are needed")]
    TooFewSamples(usize),
    #[error("window has {0} samples; at most {MAX_WINDOW_SAMPLES} are analysed")]
    TooManySamples(usize),
    #[error("{0} modes asked for; 1 to {MAX_MODES} (the longest chain) are allowed")]
    BadModeCount(usize),
    #[error("zero padding factor {0}: 1 to {MAX_PAD_FACTOR} are allowed")]
    BadPadFactor(usize),
    #[error(
        "the IMU signal is constant on every axis (within one quantisation step): stuck sensor?"
    )]
    Stuck,
    #[error("axis {0} is constant (within one quantisation step): stuck sensor?")]
    ConstantAxis(Axis),
    #[error("the signal is constant (within one quantisation step): stuck sensor?")]
    Constant,
    #[error("sample {0} is not a finite number")]
    NonFinite(usize),
    #[error(
        "window of {duration_s:.2} s is too short to resolve the band's low edge of {low_hz} Hz \
         (needs at least {needed_s:.2} s, one period)"
    )]
    TooShort {
        duration_s: f64,
        low_hz: f64,
        needed_s: f64,
    },
    #[error(
        "band reaches {high_hz} Hz but the sample rate of {sample_rate_hz:.1} Hz only resolves up \
         to {nyquist_hz:.1} Hz"
    )]
    AboveNyquist {
        high_hz: f64,
        sample_rate_hz: f64,
        nyquist_hz: f64,
    },
}

/// The analysis of one window.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowAnalysis {
    /// The axis analysed (`None` for a single signal).
    pub axis: Option<Axis>,
    pub sample_rate_hz: f64,
    pub spectrum: Spectrum,
    pub noise_floor: f64,
    /// Modes in order of frequency.
    pub modes: Vec<Mode>,
}

/// Runs the analysis; holds FFT plans so that repeated windows of one size plan once.
#[derive(Debug, Default)]
pub struct Analyzer {
    config: AnalysisConfig,
    engine: SpectrumEngine,
}

impl Analyzer {
    pub fn new(config: AnalysisConfig) -> Result<Self, AnalysisError> {
        let (lo, hi) = config.band;
        if !(lo.is_finite() && hi.is_finite() && lo >= MIN_BAND_HZ && hi > lo) {
            return Err(AnalysisError::BadBand(lo, hi));
        }
        if !(1..=MAX_MODES).contains(&config.max_modes) {
            return Err(AnalysisError::BadModeCount(config.max_modes));
        }
        if !(1..=MAX_PAD_FACTOR).contains(&config.pad_factor) {
            return Err(AnalysisError::BadPadFactor(config.pad_factor));
        }
        Ok(Self {
            config,
            engine: SpectrumEngine::default(),
        })
    }

    pub fn config(&self) -> &AnalysisConfig {
        &self.config
    }

    /// Analyses three accelerometer axes sampled at `fs`, on the chosen axis.
    pub fn analyze_axes(
        &mut self,
        axes: [&[f64]; 3],
        fs: f64,
        choice: AxisChoice,
    ) -> Result<WindowAnalysis, AnalysisError> {
        let axis = match choice {
            AxisChoice::Fixed(axis) => axis,
            AxisChoice::Auto => {
                let mut best = None;
                for axis in Axis::ALL {
                    let x = axes[axis.index()];
                    self.check(x, fs)?;
                    if is_constant(x) {
                        continue;
                    }
                    let energy = self.band_energy(x, fs);
                    if best.is_none_or(|(_, e)| energy > e) {
                        best = Some((axis, energy));
                    }
                }
                best.ok_or(AnalysisError::Stuck)?.0
            }
        };
        let mut result = self.analyze(axes[axis.index()], fs).map_err(|e| match e {
            AnalysisError::Constant => AnalysisError::ConstantAxis(axis),
            e => e,
        })?;
        result.axis = Some(axis);
        Ok(result)
    }

    /// Analyses one signal sampled at `fs`: automatic peaks, refined and fitted.
    pub fn analyze(&mut self, x: &[f64], fs: f64) -> Result<WindowAnalysis, AnalysisError> {
        self.check(x, fs)?;
        if is_constant(x) {
            return Err(AnalysisError::Constant);
        }
        let detrended = detrend(x);
        let spectrum = self
            .engine
            .amplitude(&detrended, fs, self.config.pad_factor, true);
        let floor = peaks::noise_floor(&spectrum, self.config.band).max(resolution_floor(x));
        let candidates = self.detect(x, fs, &spectrum, floor);
        let modes = self.select(x, fs, candidates);
        Ok(WindowAnalysis {
            axis: None,
            sample_rate_hz: fs,
            spectrum,
            noise_floor: floor,
            modes,
        })
    }

    /// Refines frequencies a user pointed at (the paper's manual peak picking) with the same
    /// code as the automatic path: the nearest spectral peak to each, then the damped fit.
    /// A pick with no peak within `reach_hz` is left out.
    pub fn analyze_at(
        &mut self,
        x: &[f64],
        fs: f64,
        picks_hz: &[f64],
        reach_hz: f64,
    ) -> Result<WindowAnalysis, AnalysisError> {
        let mut result = self.analyze(x, fs)?;
        let floor = result.noise_floor.max(f64::MIN_POSITIVE);
        let mut chosen: Vec<Scored> = picks_hz
            .iter()
            .filter_map(|&f| peaks::peak_near(&result.spectrum, f, reach_hz))
            .map(|peak| Scored {
                peak,
                snr_db: 20.0 * (peak.amplitude / floor).log10(),
                record_s: x.len() as f64 / fs,
            })
            .collect();
        chosen.sort_by(|p, q| p.peak.freq_hz.total_cmp(&q.peak.freq_hz));
        chosen.dedup_by_key(|s| s.peak.bin);
        result.modes = modes_from_peaks(x, fs, &chosen);
        Ok(result)
    }

    /// Mode peaks of the window: those of its spectrum, and those of its leading half. A Hann
    /// window weighs a record's start least, yet a strongly damped mode lives only there, and
    /// the half-length spectrum sees it twice as well. Candidates of both compete on SNR.
    fn detect(&mut self, x: &[f64], fs: f64, spectrum: &Spectrum, floor: f64) -> Vec<Scored> {
        let record_s = x.len() as f64 / fs;
        let criteria = PeakCriteria {
            band: self.config.band,
            max_peaks: self.config.max_modes + EXTRA_CANDIDATES,
            min_snr_db: self.config.min_snr_db,
            min_prominence_db: self.config.min_prominence_db,
            min_separation_hz: self.config.min_separation_hz,
            record_s,
        };
        let score = |peaks: Vec<Peak>, floor: f64, record_s: f64| {
            peaks.into_iter().map(move |peak| Scored {
                peak,
                snr_db: 20.0 * (peak.amplitude / floor.max(f64::MIN_POSITIVE)).log10(),
                record_s,
            })
        };
        let mut candidates: Vec<Scored> = score(
            peaks::find_peaks(spectrum, floor, &criteria),
            floor,
            record_s,
        )
        .collect();
        let half = &x[..x.len() / 2];
        if self.check(half, fs).is_ok() {
            let half_spectrum =
                self.engine
                    .amplitude(&detrend(half), fs, 2 * self.config.pad_factor, true);
            let half_floor =
                peaks::noise_floor(&half_spectrum, self.config.band).max(resolution_floor(half));
            let half_criteria = PeakCriteria {
                record_s: record_s / 2.0,
                ..criteria
            };
            candidates.extend(score(
                peaks::find_peaks(&half_spectrum, half_floor, &half_criteria),
                half_floor,
                record_s / 2.0,
            ));
        }
        candidates.sort_by(|p, q| q.snr_db.total_cmp(&p.snr_db));
        let mut kept: Vec<Scored> = Vec::new();
        for c in candidates {
            // The same mode seen in both spectra is one mode: within either's main lobe.
            let lobe = (2.0 / c.record_s).max(self.config.min_separation_hz);
            if kept
                .iter()
                .all(|k| (k.peak.freq_hz - c.peak.freq_hz).abs() > lobe)
            {
                kept.push(c);
            }
        }
        kept.truncate(self.config.max_modes + EXTRA_CANDIDATES);
        kept.sort_by(|p, q| p.peak.freq_hz.total_cmp(&q.peak.freq_hz));
        kept
    }

    /// The modes among the candidates. They are fitted together; while the fit gives a
    /// candidate more damping than `max_damping` (not a structural mode: the start of a large,
    /// nonlinear residual also holds heavily damped transients and intermodulation products),
    /// that candidate is dropped and the rest refitted, and while the fit fails, the weakest
    /// is dropped. Of what remains, the `max_modes` that move the tip most are kept, in order of
    /// frequency.
    fn select(&self, x: &[f64], fs: f64, mut candidates: Vec<Scored>) -> Vec<Mode> {
        let n = self.config.max_modes;
        let mut modes = modes_from_peaks(x, fs, &candidates);
        loop {
            let fit_failed = modes.iter().any(|m| m.damping.is_none());
            let overdamped = modes
                .iter()
                .enumerate()
                .filter(|(_, m)| m.damping.is_some_and(|z| z > self.config.max_damping))
                .max_by(|a, b| {
                    a.1.damping
                        .unwrap_or(0.0)
                        .total_cmp(&b.1.damping.unwrap_or(0.0))
                })
                .map(|(i, _)| i);
            let drop = match (overdamped, fit_failed) {
                (Some(i), _) => i,
                (None, true) if candidates.len() > n => candidates
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1.snr_db.total_cmp(&b.1.snr_db))
                    .map_or(0, |(i, _)| i),
                _ => break,
            };
            candidates.remove(drop);
            modes = modes_from_peaks(x, fs, &candidates);
        }
        // Strongest by the displacement each mode causes (acceleration / ω²): what a shaper
        // must cancel, and what ranks a large residual's harmonics below the modes themselves.
        let displacement = |m: &Mode| m.amplitude / m.freq_hz.powi(2);
        modes.sort_by(|p, q| displacement(q).total_cmp(&displacement(p)));
        modes.truncate(n);
        modes.sort_by(|p, q| p.freq_hz.total_cmp(&q.freq_hz));
        modes
    }

    fn check(&self, x: &[f64], fs: f64) -> Result<(), AnalysisError> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(AnalysisError::BadSampleRate(fs));
        }
        if x.len() < 16 {
            return Err(AnalysisError::TooFewSamples(x.len()));
        }
        if x.len() > MAX_WINDOW_SAMPLES {
            return Err(AnalysisError::TooManySamples(x.len()));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(AnalysisError::NonFinite(i));
        }
        let (lo, hi) = self.config.band;
        let duration_s = x.len() as f64 / fs;
        if duration_s < 1.0 / lo {
            return Err(AnalysisError::TooShort {
                duration_s,
                low_hz: lo,
                needed_s: 1.0 / lo,
            });
        }
        if hi > fs / 2.0 {
            return Err(AnalysisError::AboveNyquist {
                high_hz: hi,
                sample_rate_hz: fs,
                nyquist_hz: fs / 2.0,
            });
        }
        Ok(())
    }

    /// Energy in the analysis band (Hann window, no padding): what picks the axis.
    fn band_energy(&mut self, x: &[f64], fs: f64) -> f64 {
        let spectrum = self.engine.amplitude(&detrend(x), fs, 1, true);
        let bins = spectrum.bins_in(self.config.band.0, self.config.band.1);
        spectrum.amplitude[bins].iter().map(|a| a * a).sum()
    }
}

/// The smallest step between the signal's values: a sensor's quantisation step (one count of
/// an MPU6050), or 0 when every sample is the same.
fn quantisation_step(x: &[f64]) -> f64 {
    let mut sorted = x.to_vec();
    sorted.sort_by(f64::total_cmp);
    let step = sorted
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if step.is_finite() { step } else { 0.0 }
}

/// Whether the signal is constant within one quantisation step (at most two adjacent levels):
/// a stuck sensor, which holds no vibration to analyse.
fn is_constant(x: &[f64]) -> bool {
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    hi - lo <= quantisation_step(x)
}

/// The least noise floor the signal can have: the median Hann-windowed amplitude of white
/// quantisation noise (σ = q/√12 gives 2.04 σ/√n), and no less than 10⁻⁹ of the signal's size
/// (the round-off of detrending). Without it, a nearly constant signal's floor is round-off,
/// and its round-off "peaks" stand 60–80 dB above it.
fn resolution_floor(x: &[f64]) -> f64 {
    let n = x.len().max(1) as f64;
    let quantisation = 2.04 * quantisation_step(x) / 12f64.sqrt() / n.sqrt();
    let size = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    quantisation.max(1e-9 * size)
}

/// Peaks beyond the modes asked for that are fitted too, so that a spurious one does not crowd
/// out a real mode.
const EXTRA_CANDIDATES: usize = 2;

/// A detected peak with its signal-to-noise ratio and the length of record it was seen in.
#[derive(Debug, Clone, Copy)]
struct Scored {
    peak: Peak,
    snr_db: f64,
    record_s: f64,
}

/// Damping seed from a peak's half-power width: a Lorentzian's full width is σ/π Hz, widened by
/// the Hann window's own 1.44 bins, which is taken out in quadrature.
fn damping_seed(peak: &Peak, record_s: f64) -> f64 {
    let window_width = 1.44 / record_s;
    let width = (peak.half_power_width_hz.powi(2) - window_width.powi(2))
        .max((0.3 / record_s).powi(2))
        .sqrt();
    (width / (2.0 * peak.freq_hz)).clamp(0.003, 0.2)
}

fn modes_from_peaks(x: &[f64], fs: f64, found: &[Scored]) -> Vec<Mode> {
    let seeds: Vec<fit::Seed> = found
        .iter()
        .map(|s| fit::Seed {
            damped_hz: s.peak.freq_hz,
            zeta: damping_seed(&s.peak, s.record_s),
        })
        .collect();
    let fitted = fit::fit(x, fs, &seeds);
    found
        .iter()
        .enumerate()
        .map(|(k, s)| match &fitted {
            Some(modes) => Mode {
                freq_hz: modes[k].natural_hz,
                damping: Some(modes[k].zeta),
                amplitude: modes[k].amplitude,
                snr_db: s.snr_db,
            },
            None => Mode {
                freq_hz: s.peak.freq_hz,
                damping: None,
                amplitude: s.peak.amplitude,
                snr_db: s.snr_db,
            },
        })
        .collect()
}

/// The plain estimate quell improves on: the highest bin of the unpadded, unwindowed spectrum
/// in the band, and the damping from its half-power bandwidth. Kept for the accuracy
/// comparison, not used by quell itself.
pub fn baseline_estimate(x: &[f64], fs: f64, band: (f64, f64), modes: usize) -> Vec<Mode> {
    let mut engine = SpectrumEngine::default();
    let spectrum = engine.amplitude(&detrend(x), fs, 1, false);
    let floor = peaks::noise_floor(&spectrum, band);
    let criteria = PeakCriteria {
        band,
        max_peaks: modes,
        min_snr_db: 6.0,
        min_prominence_db: 0.0,
        min_separation_hz: 0.5,
        record_s: x.len() as f64 / fs,
    };
    peaks::find_peaks(&spectrum, floor, &criteria)
        .into_iter()
        .map(|p| {
            let f = spectrum.freq(p.bin);
            Mode {
                freq_hz: f,
                damping: Some(p.half_power_width_hz / (2.0 * f)),
                amplitude: spectrum.amplitude[p.bin],
                snr_db: 20.0 * (spectrum.amplitude[p.bin] / floor).log10(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests;
