//! Pose-scheduled shaping (the paper's step 6): the chain for a move is built from the map at
//! the move's end pose, one shaper per mode, with any refinement correction found near there.
#![allow(
    clippy::indexing_slicing,
    reason = "numeric kernel: every index runs over arrays, grids and windows built here to the length it is indexed by"
)]

use thiserror::Error;

use crate::map::{FrequencyMap, MapError};
use crate::shaping::design::design_with_tolerance;
use crate::shaping::{Damping, Shaper, ShaperError, ShaperKind, k0_from_zeta, zeta_from_k0};

/// One mode of a scheduled chain.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ChainMode {
    /// Natural frequency the shaper is designed for, Hz.
    pub freq_hz: f64,
    pub zeta: f64,
    pub k0: f64,
    /// Whether a refinement correction changed it.
    pub corrected: bool,
}

/// A chain and the modes it was designed for.
#[derive(Debug, Clone, PartialEq)]
pub struct Scheduled {
    pub shaper: Shaper,
    pub modes: Vec<ChainMode>,
}

#[derive(Debug, Error, PartialEq)]
pub enum ScheduleError {
    #[error(transparent)]
    Map(#[from] MapError),
    #[error("the map has no measurement of any mode")]
    Empty,
    #[error("mode {mode}: {source}")]
    Shaper { mode: usize, source: ShaperError },
    #[error("the chain: {0}")]
    Chain(ShaperError),
}

/// How shaped moves are designed from the map: a profile's `[shaping]` table.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shaping {
    #[serde(rename = "type")]
    pub kind: ShaperKind,
    pub damping: DampingPolicy,
    /// How far outside the map's grid a move may go before it is refused, degrees.
    pub map_margin_deg: f64,
}

impl Default for Shaping {
    fn default() -> Self {
        Self {
            kind: ShaperKind::Zv,
            damping: DampingPolicy::Measured,
            map_margin_deg: 10.0,
        }
    }
}

/// Which damping a scheduled shaper uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DampingPolicy {
    /// The damping ratio measured at the nodes, interpolated.
    Measured,
    /// None: k0 = 1, as the paper assumed for a lightly damped arm.
    Undamped,
}

/// How a chain is designed from the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Policy {
    pub kind: ShaperKind,
    pub damping: DampingPolicy,
    /// How far outside the grid (degrees) the map may extrapolate; `None`: no limit.
    pub margin_deg: Option<f64>,
    pub ei_tolerance: f64,
    /// Apply refinement corrections stored in the map.
    pub corrections: bool,
}

impl Policy {
    pub fn from_profile(p: &Shaping) -> Self {
        Self {
            kind: p.kind,
            damping: p.damping,
            margin_deg: Some(p.map_margin_deg),
            ei_tolerance: crate::shaping::design::EI_DEFAULT_TOLERANCE,
            corrections: true,
        }
    }

    /// This policy with another shaper type, where one is given (a `--shaper` flag, the
    /// workbench's `t`).
    pub fn with_kind(self, kind: Option<ShaperKind>) -> Self {
        Self {
            kind: kind.unwrap_or(self.kind),
            ..self
        }
    }
}

/// One shaper per (natural frequency, ζ), chained. Every mode is checked against the shaper
/// design's physical bounds: a map that interpolates or extrapolates to 10⁻³⁰⁰ Hz, or to a
/// negative frequency, is an error here, never a raw step.
pub fn chain_of(
    kind: ShaperKind,
    modes: &[(f64, f64)],
    ei_tolerance: f64,
) -> Result<Shaper, ScheduleError> {
    let modes: Vec<(f64, Damping)> = modes.iter().map(|&(f, z)| (f, Damping::Zeta(z))).collect();
    chain_of_dampings(kind, &modes, ei_tolerance)
}

/// [`chain_of`] with each mode's damping as ζ or as the paper's k0 (the frequency then being
/// the observed, damped one): the one chain builder, for the map's schedule and `quell shaper`.
pub fn chain_of_dampings(
    kind: ShaperKind,
    modes: &[(f64, Damping)],
    ei_tolerance: f64,
) -> Result<Shaper, ScheduleError> {
    if modes.len() > crate::shaping::MAX_CHAIN_MODES {
        return Err(ScheduleError::Chain(ShaperError::TooManyModes(modes.len())));
    }
    let shapers = modes
        .iter()
        .enumerate()
        .map(|(i, &(f, damping))| {
            design_with_tolerance(kind, f, damping, ei_tolerance).map_err(|source| {
                ScheduleError::Shaper {
                    mode: i + 1,
                    source,
                }
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Shaper::chain(&shapers).map_err(ScheduleError::Chain)
}

/// The chain for a move ending at `pose_deg`.
pub fn chain_at(
    map: &FrequencyMap,
    pose_deg: &[f64],
    policy: &Policy,
) -> Result<Scheduled, ScheduleError> {
    let estimates = map.at(pose_deg, policy.margin_deg)?;
    let correction = policy
        .corrections
        .then(|| map.correction_at(pose_deg))
        .flatten();
    let mut modes = Vec::new();
    for (k, estimate) in estimates.iter().enumerate() {
        let Some(e) = estimate else { continue };
        let zeta = match policy.damping {
            DampingPolicy::Measured => e.damping.unwrap_or(0.0),
            DampingPolicy::Undamped => 0.0,
        };
        let mode = match &correction {
            Some((factor, k0, w)) => {
                let k0 = (1.0 - w) * k0_from_zeta(zeta) + w * k0[k];
                ChainMode {
                    freq_hz: e.freq_hz * (1.0 + w * (factor[k] - 1.0)),
                    zeta: zeta_from_k0(k0),
                    k0,
                    corrected: true,
                }
            }
            None => ChainMode {
                freq_hz: e.freq_hz,
                zeta,
                k0: k0_from_zeta(zeta),
                corrected: false,
            },
        };
        modes.push(mode);
    }
    if modes.is_empty() {
        return Err(ScheduleError::Empty);
    }
    let pairs: Vec<(f64, f64)> = modes.iter().map(|m| (m.freq_hz, m.zeta)).collect();
    Ok(Scheduled {
        shaper: chain_of(policy.kind, &pairs, policy.ei_tolerance)?,
        modes,
    })
}
