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
pub use stream::StreamingShaper;

use thiserror::Error;

/// Two impulses closer than this (seconds) are one impulse.
pub const MERGE_TOLERANCE_S: f64 = 1e-9;
/// How far from 1 the amplitudes of a valid shaper may sum.
const UNIT_SUM_TOLERANCE: f64 = 1e-9;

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
    #[error("frequency must be a positive number of Hz, got {0}")]
    NonPositiveFrequency(f64),
    #[error("damping ratio must be in [0, 1), got {0}")]
    DampingOutOfRange(f64),
    #[error("damping factor k0 must be in (0, 1], got {0}")]
    K0OutOfRange(f64),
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
        let mut previous = f64::NEG_INFINITY;
        for (index, imp) in impulses.iter().enumerate() {
            if !imp.t.is_finite() || imp.t < 0.0 || imp.t <= previous {
                return Err(ShaperError::BadTime { index, t: imp.t });
            }
            previous = imp.t;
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
    pub fn is_positive(&self) -> bool {
        self.impulses.iter().all(|i| i.a >= 0.0)
    }

    /// The convolution of two shapers (the paper's chained shapers: the output of one is the
    /// input of the other). Impulses that land within [`MERGE_TOLERANCE_S`] are merged.
    pub fn convolve(&self, other: &Shaper) -> Shaper {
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

    /// Chains shapers (one per mode) into one sequence; the empty chain is the identity.
    pub fn chain<'a>(shapers: impl IntoIterator<Item = &'a Shaper>) -> Shaper {
        shapers
            .into_iter()
            .fold(Shaper::identity(), |acc, s| acc.convolve(s))
    }
}

#[cfg(test)]
mod tests;
