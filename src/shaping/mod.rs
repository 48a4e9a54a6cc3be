//! Input shapers: impulse sequences, their design, chaining, frequency response and application.
//!
//! A shaper is a short sequence of impulses `(tᵢ, aᵢ)` with `tᵢ ≥ 0` ascending and `Σ aᵢ = 1`.
//! Convolving a command with it (`v(t) = Σ aᵢ r(t − tᵢ)`) cancels the vibration of the modes it
//! was designed for; see [`design`] for ZV (the paper's shaper), ZVD, EI and MZV.

mod apply;
pub mod design;
mod response;
mod stream;

pub use apply::{Reference, Sampled, Step, Trapezoid};
pub use design::{Damping, ShaperKind, design, k0_from_zeta, zeta_from_k0};
pub use stream::{MAX_DELAY_SAMPLES, StreamingShaper};

use thiserror::Error;

/// Two impulses closer than this (seconds) are one impulse.
pub(crate) const MERGE_TOLERANCE_S: f64 = 1e-9;

/// The physical bounds of what a shaper is designed for, checked where shapers are built so
/// that every caller (command line, workbench, map, refinement) gets them.
///
/// Slowest mode, Hz: a 20 s period is drift, not a structural mode, and its ZVD lasts 20 s.
pub(crate) const MIN_FREQ_HZ: f64 = 0.05;
/// Fastest mode, Hz: servo goals stream at 1 kHz at most, and a shaper cannot act above its
/// Nyquist frequency.
pub(crate) const MAX_FREQ_HZ: f64 = 500.0;
/// Most damping (ratio ζ): a mode damped more barely rings (its overshoot is under 5 %), and as
/// ζ → 1 the damped period, so the shaper, grows without bound (10⁸ periods at ζ = 1 − 10⁻¹⁶).
pub(crate) const MAX_ZETA: f64 = 0.7;
/// Least damping factor k0 (the paper's form of [`MAX_ZETA`]: k0 = 0.05 is ζ = 0.69).
pub(crate) const MIN_K0: f64 = 0.05;
/// Most modes in a chain: each shaper multiplies the impulses (2ᴺ for N ZV shapers).
pub const MAX_CHAIN_MODES: usize = 8;
/// Most impulses in a shaper: a chain of [`MAX_CHAIN_MODES`] three-impulse shapers, rounded up.
pub(crate) const MAX_IMPULSES: usize = 8192;
/// Longest shaper, s: the delay it adds to every move.
pub(crate) const MAX_DURATION_S: f64 = 30.0;
/// How far from 1 the amplitudes of a valid shaper may sum.
const UNIT_SUM_TOLERANCE: f64 = 1e-9;

/// A number for an error message: as written for everyday sizes, in exponent form for the
/// extreme ones (10⁻³⁰⁰ is `1e-300`, not three hundred zeros).
pub fn show(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// One impulse of a shaper: amplitude `a` at delay `t` seconds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Impulse {
    #[serde(rename = "t_s")]
    pub t: f64,
    pub a: f64,
}

/// Why a shaper could not be built.
#[derive(Debug, Error, PartialEq)]
pub enum ShaperError {
    #[error(
        "frequency must be within {MIN_FREQ_HZ}–{MAX_FREQ_HZ} Hz (slower is drift, not a \
         structural mode; faster is beyond a servo's control rate), got {} Hz", show(*.0)
    )]
    FrequencyOutOfRange(f64),
    #[error(
        "damping ratio must be within 0–{MAX_ZETA} (a mode damped more barely rings, and its \
         shaper grows without bound as ζ → 1), got {}", show(*.0)
    )]
    DampingOutOfRange(f64),
    #[error("damping factor k0 must be within {MIN_K0}–1 (ζ 0.69–0), got {}", show(*.0))]
    K0OutOfRange(f64),
    #[error("a chain of {0} shapers is too long: at most {MAX_CHAIN_MODES} modes")]
    TooManyModes(usize),
    #[error("{0} impulses are too many: at most {MAX_IMPULSES}")]
    TooManyImpulses(usize),
    #[error("the shaper lasts {} s, longer than the {MAX_DURATION_S} s a move may be delayed", show(*.0))]
    TooLong(f64),
    #[error("sample period must be a positive number of seconds, got {}", show(*.0))]
    BadSamplePeriod(f64),
    #[error(
        "the shaper's {duration_s:.3} s delay is {samples:.3e} samples at a {dt_s:.3e} s sample \
         period, more than the {MAX_DELAY_SAMPLES} a streaming shaper holds (lower the control rate)"
    )]
    TooManySamples {
        duration_s: f64,
        dt_s: f64,
        samples: f64,
    },
    #[error("vibration tolerance must be in (0, 1), got {0}")]
    ToleranceOutOfRange(f64),
    #[error("a shaper needs at least one impulse")]
    Empty,
    #[error("impulse {index}: time {t} s is negative, not finite, or not after the one before")]
    BadTime { index: usize, t: f64 },
    #[error("impulse amplitudes must be finite and sum to 1, they sum to {0}")]
    NotUnitSum(f64),
}

/// A validated impulse sequence (a single shaper or a chain of them).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Shaper {
    impulses: Vec<Impulse>,
}

impl Shaper {
    /// Builds a shaper from impulses, checking the invariants every other function relies on.
    pub fn new(impulses: Vec<Impulse>) -> Result<Self, ShaperError> {
        if impulses.is_empty() {
            return Err(ShaperError::Empty);
        }
        if impulses.len() > MAX_IMPULSES {
            return Err(ShaperError::TooManyImpulses(impulses.len()));
        }
        let mut previous = f64::NEG_INFINITY;
        for (index, imp) in impulses.iter().enumerate() {
            if !imp.t.is_finite() || imp.t < 0.0 || imp.t <= previous {
                return Err(ShaperError::BadTime { index, t: imp.t });
            }
            previous = imp.t;
        }
        if previous > MAX_DURATION_S {
            return Err(ShaperError::TooLong(previous));
        }
        let sum: f64 = impulses.iter().map(|i| i.a).sum();
        if !sum.is_finite() || (sum - 1.0).abs() > UNIT_SUM_TOLERANCE {
            return Err(ShaperError::NotUnitSum(sum));
        }
        Ok(Self { impulses })
    }

    /// The shaper that changes nothing: one unit impulse at 0.
    pub fn identity() -> Self {
        Self {
            impulses: vec![Impulse { t: 0.0, a: 1.0 }],
        }
    }

    pub fn impulses(&self) -> &[Impulse] {
        &self.impulses
    }

    /// The time penalty: how much later than the unshaped command the shaped one ends.
    pub fn duration(&self) -> f64 {
        self.impulses.last().map_or(0.0, |i| i.t)
    }

    /// True when no impulse is negative: such a shaper never overshoots a monotonic command.
    #[cfg(test)]
    pub(crate) fn is_positive(&self) -> bool {
        self.impulses.iter().all(|i| i.a >= 0.0)
    }

    /// The convolution of two shapers (the paper's chained shapers: the output of one is the
    /// input of the other). Impulses that land within [`MERGE_TOLERANCE_S`] are merged.
    pub(crate) fn convolve(&self, other: &Shaper) -> Shaper {
        let mut all: Vec<Impulse> = self
            .impulses
            .iter()
            .flat_map(|p| {
                other.impulses.iter().map(move |q| Impulse {
                    t: p.t + q.t,
                    a: p.a * q.a,
                })
            })
            .collect();
        all.sort_by(|x, y| x.t.total_cmp(&y.t));
        let mut merged: Vec<Impulse> = Vec::with_capacity(all.len());
        for imp in all {
            match merged.last_mut() {
                Some(last) if imp.t - last.t <= MERGE_TOLERANCE_S => last.a += imp.a,
                _ => merged.push(imp),
            }
        }
        Shaper { impulses: merged }
    }

    /// Chains shapers (one per mode) into one sequence; the empty chain is the identity. The
    /// chain's length and duration are checked before anything is convolved.
    pub fn chain<'a>(shapers: impl IntoIterator<Item = &'a Shaper>) -> Result<Shaper, ShaperError> {
        let shapers: Vec<&Shaper> = shapers.into_iter().collect();
        if shapers.len() > MAX_CHAIN_MODES {
            return Err(ShaperError::TooManyModes(shapers.len()));
        }
        let duration: f64 = shapers.iter().map(|s| s.duration()).sum();
        if duration > MAX_DURATION_S {
            return Err(ShaperError::TooLong(duration));
        }
        let impulses = shapers
            .iter()
            .try_fold(1usize, |n, s| n.checked_mul(s.impulses.len()))
            .unwrap_or(usize::MAX);
        if impulses > MAX_IMPULSES {
            return Err(ShaperError::TooManyImpulses(impulses));
        }
        Ok(shapers
            .into_iter()
            .fold(Shaper::identity(), |acc, s| acc.convolve(s)))
    }
}

#[cfg(test)]
mod tests;
