//! `[shaping] type = "auto"`: for each mode of a move, the shortest shaper whose insensitivity
//! band covers what is not known about the mode there.
//!
//! - **What is not known**: the map's leave-one-out uncertainty at the end pose
//!   ([`FrequencyMap::uncertainty_at`]), plus, under the end-pose schedule, how far the
//!   mode's frequency moves along the path (the largest |f(pose) / f(end) − 1| on the straight
//!   path in joint space). The path schedule follows that change itself: counting it there too
//!   gave mode 2 (which moves 20–30 % on long moves) EI instead of ZV, and a longer, worse
//!   chain on random moves (mean 98.1 % against 98.5 %).
//! - **How much vibration is tolerated**: [`AUTO_TOLERANCE`] of the tip's, shared out over
//!   the modes by how much of the tip's vibration each carries (its acceleration amplitude over
//!   ω², at the surveyed node nearest the end pose that measured it), so a mode that barely
//!   moves the tip is not given a long shaper.
//! - **The candidates, shortest first**: ZV (half a period), MZV (¾), ZVD (one period), EI
//!   (one period, the widest band). Where none covers, EI, and the choice says so.
#![allow(
    clippy::indexing_slicing,
    reason = "per mode of the map: lengths the map's check fixed on build"
)]

use crate::map::FrequencyMap;
use crate::shaping::design::design_with_tolerance;
use crate::shaping::{Damping, ShaperKind};

use super::ChainMode;

/// The tip's residual vibration auto aims under, as a share of a step's: the usual 5 %.
pub const AUTO_TOLERANCE: f64 = 0.05;
/// The candidates, shortest first (ZVD before EI: of equal length, ZVD is exact at the mode).
pub const CANDIDATES: [ShaperKind; 4] = [
    ShaperKind::Zv,
    ShaperKind::Mzv,
    ShaperKind::Zvd,
    ShaperKind::Ei,
];
/// Poses read along the path for its frequency change.
const PATH_SAMPLES: usize = 8;

/// One candidate's insensitivity band at the mode's tolerance, % below and above its frequency
/// (`None`: it never brings the vibration that low near the mode).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Band {
    pub kind: ShaperKind,
    pub band_pct: Option<[f64; 2]>,
}

/// The type chosen for one mode, and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Choice {
    pub kind: ShaperKind,
    /// The band to cover, ± % of the mode's frequency: `uncertainty_pct`, plus
    /// `path_change_pct` unless the schedule follows the path.
    pub need_pct: f64,
    /// The map's leave-one-out uncertainty at the end pose, %.
    pub uncertainty_pct: f64,
    /// How far the mode's frequency moves along the path, %.
    pub path_change_pct: f64,
    /// Whether the path schedule follows that change (so it is not in the need).
    pub path_followed: bool,
    /// The share of the tip's vibration this mode carries (0–1).
    pub share: f64,
    /// The residual vibration tolerated on this mode, %.
    pub tolerance_pct: f64,
    /// Every candidate's band at that tolerance, shortest first.
    pub bands: Vec<Band>,
    /// Whether the chosen band covers the need (false: none did, and EI is the widest).
    pub covers: bool,
}

impl Choice {
    /// One line: the choice, what it covers, and what the shorter candidates fell short by.
    pub fn reason(&self) -> String {
        let show = |b: &Band| match b.band_pct {
            Some([lo, hi]) => format!("{} −{lo:.1}…+{hi:.1} %", b.kind),
            None => format!("{} none", b.kind),
        };
        let shorter: Vec<String> = self
            .bands
            .iter()
            .take_while(|b| b.kind != self.kind)
            .map(show)
            .collect();
        let verdict = if self.covers {
            "covers"
        } else {
            "is the widest; none covers"
        };
        let path = if self.path_followed {
            format!(
                "; the path's {:.1} % the schedule follows",
                self.path_change_pct
            )
        } else {
            format!(" + path {:.1}", self.path_change_pct)
        };
        let mut line = format!(
            "{} {verdict} ±{:.1} % (map {:.1}{path}) within {:.1} % vibration ({:.0} % of the \
             tip's)",
            self.kind,
            self.need_pct,
            self.uncertainty_pct,
            self.tolerance_pct,
            100.0 * self.share
        );
        if !shorter.is_empty() {
            line.push_str(&format!("; shorter: {}", shorter.join(", ")));
        }
        line
    }
}

/// The shortest candidate whose band at `tolerance` covers ±`need` (fractions) around
/// `freq_hz`: its kind, whether it covers, and every candidate's band.
pub fn pick(
    freq_hz: f64,
    zeta: f64,
    need: f64,
    tolerance: f64,
    ei_tolerance: f64,
) -> (ShaperKind, bool, Vec<Band>) {
    let bands: Vec<Band> = CANDIDATES
        .iter()
        .map(|&kind| Band {
            kind,
            band_pct: design_with_tolerance(kind, freq_hz, Damping::Zeta(zeta), ei_tolerance)
                .ok()
                .and_then(|s| s.insensitivity_band(freq_hz, zeta, tolerance))
                .map(|(lo, hi)| [100.0 * (1.0 - lo / freq_hz), 100.0 * (hi / freq_hz - 1.0)]),
        })
        .collect();
    let need_pct = 100.0 * need;
    let covering = bands.iter().find(|b| {
        b.band_pct
            .is_some_and(|[lo, hi]| lo >= need_pct && hi >= need_pct)
    });
    match covering {
        Some(b) => (b.kind, true, bands),
        None => (ShaperKind::Ei, false, bands),
    }
}

/// The choice for each of `modes` (the chain's, each with its index among the map's modes) on
/// a move from `from_deg` to `to_deg`; `path_followed` under the path schedule.
pub(crate) fn choose(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    modes: &[(usize, ChainMode)],
    path_followed: bool,
    ei_tolerance: f64,
) -> Vec<Choice> {
    let uncertainty = map.uncertainty_at(to_deg);
    let change = path_change(map, from_deg, to_deg);
    let shares = shares(map, to_deg, modes);
    let n = modes.len().max(1) as f64;
    modes
        .iter()
        .zip(&shares)
        .map(|(&(k, mode), &share)| {
            let u = uncertainty.get(k).copied().flatten().unwrap_or(0.0);
            let c = change.get(k).copied().unwrap_or(0.0);
            let need = if path_followed { u } else { u + c };
            // Each mode may leave its part of the budget: share × vibration ≤ tolerance / n.
            let tolerance = (AUTO_TOLERANCE / (n * share.max(1e-6))).min(1.0);
            let (kind, covers, bands) =
                pick(mode.freq_hz, mode.zeta, need, tolerance, ei_tolerance);
            Choice {
                kind,
                need_pct: 100.0 * need,
                uncertainty_pct: 100.0 * u,
                path_change_pct: 100.0 * c,
                path_followed,
                share,
                tolerance_pct: 100.0 * tolerance,
                bands,
                covers,
            }
        })
        .collect()
}

/// Per map mode: the largest |f(pose) / f(end) − 1| along the straight path (0 where the map
/// cannot tell).
fn path_change(map: &FrequencyMap, from_deg: &[f64], to_deg: &[f64]) -> Vec<f64> {
    let modes = map.meta.modes;
    let freqs = |pose: &[f64]| -> Vec<Option<f64>> {
        let read = map.at(pose, None).unwrap_or_default();
        (0..modes)
            .map(|k| read.get(k).copied().flatten().map(|e| e.freq_hz))
            .collect()
    };
    let end = freqs(to_deg);
    let mut change = vec![0.0f64; modes];
    for s in 0..PATH_SAMPLES {
        let level = s as f64 / PATH_SAMPLES as f64;
        let pose: Vec<f64> = from_deg
            .iter()
            .zip(to_deg)
            .map(|(a, b)| a + level * (b - a))
            .collect();
        for (k, f) in freqs(&pose).into_iter().enumerate() {
            if let (Some(f), Some(Some(e))) = (f, end.get(k))
                && *e > 0.0
            {
                change[k] = change[k].max((f / e - 1.0).abs());
            }
        }
    }
    change
}

/// Each chain mode's share of the tip's vibration: its displacement amplitude (acceleration
/// amplitude / ω²) at the nearest node that measured it, over the sum; equal shares where no
/// node tells.
fn shares(map: &FrequencyMap, to_deg: &[f64], modes: &[(usize, ChainMode)]) -> Vec<f64> {
    let points = crate::map::grid_points(&map.meta.axes_deg);
    let distance = |p: &[f64]| -> f64 {
        p.iter()
            .zip(to_deg)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
    };
    let displacement: Vec<Option<f64>> = modes
        .iter()
        .map(|&(k, _)| {
            map.nodes()
                .iter()
                .zip(&points)
                .filter_map(|(node, p)| node.get(k).copied().flatten().map(|m| (m, p)))
                .min_by(|a, b| distance(a.1).total_cmp(&distance(b.1)))
                .map(|(m, _)| {
                    let omega = std::f64::consts::TAU * m.freq_hz;
                    m.amplitude.abs() / (omega * omega)
                })
        })
        .collect();
    let total: f64 = displacement.iter().flatten().sum();
    if displacement.iter().any(Option::is_none) || total <= 0.0 || !total.is_finite() {
        return vec![1.0 / modes.len().max(1) as f64; modes.len()];
    }
    displacement
        .iter()
        .map(|d| d.unwrap_or(0.0) / total)
        .collect()
}
