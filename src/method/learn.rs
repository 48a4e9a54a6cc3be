//! One learning move (`--learn`): its chain carries the learned factors and a probe
//! ([`crate::map::learned`]); its IMU residual, scored in each mode's band, is what the map
//! learns from. The truth channel is never read.

use crate::map::FrequencyMap;
use crate::map::learned::Observation;
use crate::method::refine::band_scores_mm;
use crate::schedule::{Policy, Scheduled};
use crate::shaping::ShaperKind;

/// Each mode's band for its score: its frequency ÷ and × this (the modes of an arm are
/// further apart than 30 %, and the analysis tells them apart to well within it).
const BAND_RATIO: f64 = 1.15;

/// What one learning move taught the map.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Lesson {
    /// Learning moves the map has now.
    pub moves: usize,
    /// Per mode of the chain: the frequency factor it was shaped with (learned and probe).
    pub shaped_factor: Vec<f64>,
    /// Per mode of the map: the IMU residual in its band, mm (0: not in the chain).
    pub score_mm: Vec<f64>,
    /// Per mode of the chain: the learned factor for this move now, without a probe.
    pub learned_factor: Vec<f64>,
}

/// Learns from the move from `from_deg` to `to_deg` just made, shaped by `scheduled` (read by
/// `policy`), into `map` (the caller saves it): from its residual window's IMU axes.
pub fn learn(
    map: &mut FrequencyMap,
    (scheduled, policy): (&Scheduled, &Policy),
    (from_deg, to_deg): (&[f64], &[f64]),
    (window, sample_rate_hz): (&[Vec<f64>; 3], f64),
) -> Lesson {
    let observation = observe(map, from_deg, to_deg, scheduled, window, sample_rate_hz);
    let score_mm = observation.score_mm.clone();
    map.learned.learn(observation);
    let now = crate::method::plan::chain(map, from_deg, to_deg, policy, false)
        .map(|s| s.learned_factors)
        .unwrap_or_default();
    Lesson {
        moves: map.learned.moves,
        shaped_factor: scheduled.learned_factors.clone(),
        score_mm,
        learned_factor: now,
    }
}

/// What moves taught a map could not be saved into its file.
#[derive(Debug, thiserror::Error)]
#[error("cannot save what the move taught into {path}: {source}")]
pub struct SaveError {
    /// The map's file, escaped for a terminal.
    pub path: String,
    pub source: std::io::Error,
}

/// Saves what moves taught `map` into `path`, atomically, and reads it back.
pub fn save(map: &FrequencyMap, path: &std::path::Path) -> Result<(), SaveError> {
    map.save_read_back(path).map_err(|source| SaveError {
        path: crate::input::escaped(&path.display().to_string(), SHOWN_PATH_CHARS),
        source,
    })
}

/// The most characters of a path a message shows.
const SHOWN_PATH_CHARS: usize = 300;

/// How a shaper's residual grows with its frequency error: as its square (ZVD, EI: their
/// residual's derivative is zero at the design) or in proportion (ZV, MZV).
fn order(kind: ShaperKind) -> f64 {
    match kind {
        ShaperKind::Zvd | ShaperKind::Ei => 1.0,
        ShaperKind::Zv | ShaperKind::Mzv => 0.5,
    }
}

/// What a learning move shaped by `scheduled` teaches, from the IMU's residual window (its
/// x, y, z accelerations, `axes`).
pub fn observe(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    scheduled: &Scheduled,
    axes: &[Vec<f64>; 3],
    sample_rate_hz: f64,
) -> Observation {
    let modes = map.meta.modes;
    let mut o = Observation {
        from_deg: from_deg.to_vec(),
        to_deg: to_deg.to_vec(),
        shaped_log_factor: vec![0.0; modes],
        score_mm: vec![0.0; modes],
        order: vec![0.0; modes],
    };
    // Each band is centred where the arm rings: the map's frequency, without the factor.
    let bands: Vec<(f64, f64)> = scheduled
        .modes
        .iter()
        .zip(&scheduled.learned_factors)
        .map(|(mode, factor)| {
            let ringing_hz = mode.freq_hz / factor;
            (ringing_hz / BAND_RATIO, ringing_hz * BAND_RATIO)
        })
        .collect();
    let n = axes.iter().map(Vec::len).min().unwrap_or(0);
    let accel = |i: usize| axes.each_ref().map(|a| a.get(i).copied().unwrap_or(0.0));
    let scores = band_scores_mm(n, accel, sample_rate_hz, &bands);
    for (((&k, mode), &factor), s) in scheduled
        .map_modes
        .iter()
        .zip(&scheduled.modes)
        .zip(&scheduled.learned_factors)
        .zip(scores)
    {
        let (Some(u), Some(score), Some(c)) = (
            o.shaped_log_factor.get_mut(k),
            o.score_mm.get_mut(k),
            o.order.get_mut(k),
        ) else {
            continue;
        };
        if s.is_finite() && s > 0.0 {
            *u = factor.ln();
            *score = s;
            *c = order(mode.kind);
        }
    }
    o
}
