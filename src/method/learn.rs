//! One learning move (`--learn`): its chain carries the learned factors and a probe
//! ([`crate::map::learned`]); its IMU residual, scored in each mode's band, is what the map
//! learns from. The truth channel is never read.

use crate::map::FrequencyMap;
use crate::map::learned::Observation;
use crate::method::refine::band_scores_mm;
use crate::schedule::{Policy, ScheduleError, Scheduled, chain_probed};
use crate::shaping::ShaperKind;

/// Each mode's band for its score: its frequency ÷ and × this (the modes of an arm are
/// further apart than 30 %, and the analysis tells them apart to well within it).
const BAND_RATIO: f64 = 1.15;

/// The chain of a learning move: the learned factors and this move's probes.
pub fn chain(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    policy: &Policy,
) -> Result<Scheduled, ScheduleError> {
    let probe: Vec<f64> = (0..map.meta.modes).map(|k| map.learned.probe(k)).collect();
    chain_probed(map, from_deg, to_deg, policy, &probe)
}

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
