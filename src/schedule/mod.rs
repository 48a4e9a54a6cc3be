//! Pose-scheduled shaping (the paper's step 6): the chain for a move is built from the map at
//! the move's end pose, one shaper per mode, with any refinement correction found near there;
//! along the path by default ([`Schedule::Path`]), its type per mode by [`auto`] where asked.

use thiserror::Error;

use crate::map::{FrequencyMap, MapError};
use crate::shaping::design::design_with_tolerance;
use crate::shaping::{Damping, Shaper, ShaperError, ShaperKind, k0_from_zeta, zeta_from_k0};

pub mod auto;

/// One mode of a scheduled chain.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ChainMode {
    /// Natural frequency the shaper is designed for, Hz.
    pub freq_hz: f64,
    pub zeta: f64,
    pub k0: f64,
    /// Whether a refinement correction changed it.
    pub corrected: bool,
    /// The type of this mode's shaper.
    pub kind: ShaperKind,
}

/// A chain and the modes it was designed for.
#[derive(Debug, Clone, PartialEq)]
pub struct Scheduled {
    pub shaper: Shaper,
    pub modes: Vec<ChainMode>,
    /// Why each mode's type was chosen, for `type = "auto"` (empty for a fixed type).
    pub choices: Vec<auto::Choice>,
    /// Each of `modes`' index among the map's modes.
    pub map_modes: Vec<usize>,
    /// Each mode's frequency factor learned from moves ([`crate::map::learned`]), probe
    /// included; 1 where nothing is learned.
    pub learned_factors: Vec<f64>,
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
    pub kind: ShaperType,
    pub damping: DampingPolicy,
    /// How far outside the map's grid a move may go before it is refused, degrees.
    pub map_margin_deg: f64,
    /// Where along the move the modes are read from (`"path"` unless the profile says
    /// `"end-pose"`, the paper's).
    #[serde(default)]
    pub schedule: Schedule,
}

/// Which shaper a chain is made of: one type for every mode, or per mode the shortest whose
/// band covers what the map does not know there ([`auto`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(try_from = "String", into = "String")]
pub enum ShaperType {
    Fixed(ShaperKind),
    Auto,
}

impl ShaperType {
    /// Every type, in the order the workbench's `t` steps through them.
    pub const ALL: [ShaperType; 5] = [
        ShaperType::Fixed(ShaperKind::Zv),
        ShaperType::Fixed(ShaperKind::Zvd),
        ShaperType::Fixed(ShaperKind::Ei),
        ShaperType::Fixed(ShaperKind::Mzv),
        ShaperType::Auto,
    ];
}

impl From<ShaperKind> for ShaperType {
    fn from(kind: ShaperKind) -> Self {
        ShaperType::Fixed(kind)
    }
}

impl std::fmt::Display for ShaperType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ShaperType::Fixed(kind) => kind.fmt(f),
            ShaperType::Auto => f.write_str("auto"),
        }
    }
}

impl std::str::FromStr for ShaperType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim().eq_ignore_ascii_case("auto") {
            return Ok(ShaperType::Auto);
        }
        s.parse::<ShaperKind>()
            .map(ShaperType::Fixed)
            .map_err(|_| format!("unknown shaper type '{s}' (expected zv, zvd, ei, mzv or auto)"))
    }
}

impl TryFrom<String> for ShaperType {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<ShaperType> for String {
    fn from(t: ShaperType) -> Self {
        t.to_string()
    }
}

/// Where along a move its chain's modes are read from the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// Each impulse's delay from the modes at the pose the arm holds while that delay runs
    /// (the delays stretched as the path goes: see `design_along`).
    #[default]
    Path,
    /// All from the end pose, as the paper.
    EndPose,
}

impl std::fmt::Display for Schedule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Schedule::Path => "path",
            Schedule::EndPose => "end-pose",
        })
    }
}

impl std::str::FromStr for Schedule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "path" => Ok(Schedule::Path),
            "end-pose" => Ok(Schedule::EndPose),
            _ => Err(format!("'{s}' is not a schedule: path or end-pose")),
        }
    }
}

impl Default for Shaping {
    fn default() -> Self {
        Self {
            kind: ShaperType::Fixed(ShaperKind::Zvd),
            damping: DampingPolicy::Measured,
            map_margin_deg: 10.0,
            schedule: Schedule::Path,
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
    pub kind: ShaperType,
    pub damping: DampingPolicy,
    /// How far outside the grid (degrees) the map may extrapolate; `None`: no limit.
    pub margin_deg: Option<f64>,
    pub ei_tolerance: f64,
    /// Apply refinement corrections stored in the map.
    pub corrections: bool,
    pub schedule: Schedule,
}

impl Policy {
    pub fn from_profile(p: &Shaping) -> Self {
        Self {
            kind: p.kind,
            damping: p.damping,
            margin_deg: Some(p.map_margin_deg),
            ei_tolerance: crate::shaping::design::EI_DEFAULT_TOLERANCE,
            corrections: true,
            schedule: p.schedule,
        }
    }

    /// This policy with another shaper type, where one is given (a `--shaper` flag, the
    /// workbench's `t`).
    pub fn with_kind(self, kind: Option<ShaperType>) -> Self {
        Self {
            kind: kind.unwrap_or(self.kind),
            ..self
        }
    }

    /// This policy with another schedule, where one is given (`--schedule`).
    pub fn with_schedule(self, schedule: Option<Schedule>) -> Self {
        Self {
            schedule: schedule.unwrap_or(self.schedule),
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
/// the observed, damped one), for `quell shaper`.
pub fn chain_of_dampings(
    kind: ShaperKind,
    modes: &[(f64, Damping)],
    ei_tolerance: f64,
) -> Result<Shaper, ScheduleError> {
    let typed: Vec<(ShaperKind, f64, Damping)> = modes.iter().map(|&(f, d)| (kind, f, d)).collect();
    chain_typed(&typed, ei_tolerance)
}

/// The one chain builder: a shaper per (type, frequency, damping), chained.
pub fn chain_typed(
    modes: &[(ShaperKind, f64, Damping)],
    ei_tolerance: f64,
) -> Result<Shaper, ScheduleError> {
    Shaper::chain(&design_each(modes, ei_tolerance)?).map_err(ScheduleError::Chain)
}

/// A shaper per (type, frequency, damping), each checked against the design's bounds: a
/// chain's parts, before they are chained as they are or warped along the path.
fn design_each(
    modes: &[(ShaperKind, f64, Damping)],
    ei_tolerance: f64,
) -> Result<Vec<Shaper>, ScheduleError> {
    if modes.len() > crate::shaping::MAX_CHAIN_MODES {
        return Err(ScheduleError::Chain(ShaperError::TooManyModes(modes.len())));
    }
    modes
        .iter()
        .enumerate()
        .map(|(i, &(kind, f, damping))| {
            design_with_tolerance(kind, f, damping, ei_tolerance).map_err(|source| {
                ScheduleError::Shaper {
                    mode: i + 1,
                    source,
                }
            })
        })
        .collect()
}

/// The chain for a move ending at `pose_deg`, read there alone (no path).
pub fn chain_at(
    map: &FrequencyMap,
    pose_deg: &[f64],
    policy: &Policy,
) -> Result<Scheduled, ScheduleError> {
    chain_for(map, pose_deg, pose_deg, policy)
}

/// The map's modes at `pose_deg` with any correction, each with its index among the map's
/// modes (those it has no estimate of are skipped), typed by a fixed policy's type (auto's are
/// chosen after).
#[allow(
    clippy::indexing_slicing,
    reason = "a correction's factors and k0s have one entry per mode of the map, as its check on load fixed"
)]
fn modes_at(
    map: &FrequencyMap,
    pose_deg: &[f64],
    policy: &Policy,
) -> Result<Vec<(usize, ChainMode)>, ScheduleError> {
    let estimates = map.at(pose_deg, policy.margin_deg)?;
    let correction = policy
        .corrections
        .then(|| map.correction_at(pose_deg))
        .flatten();
    let kind = match policy.kind {
        ShaperType::Fixed(kind) => kind,
        ShaperType::Auto => ShaperKind::Zvd,
    };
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
                    kind,
                }
            }
            None => ChainMode {
                freq_hz: e.freq_hz,
                zeta,
                k0: k0_from_zeta(zeta),
                corrected: false,
                kind,
            },
        };
        modes.push((k, mode));
    }
    if modes.is_empty() {
        return Err(ScheduleError::Empty);
    }
    Ok(modes)
}

/// The chain for a move from `from_deg` to `to_deg`: the modes at the end pose, each typed by
/// the policy (or by [`auto`]), designed by the policy's schedule: along the path
/// ([`Schedule::Path`]) or at the end pose.
pub fn chain_for(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    policy: &Policy,
) -> Result<Scheduled, ScheduleError> {
    chain_probed(map, from_deg, to_deg, policy, &[])
}

/// [`chain_for`] with each map mode's frequency also moved by `probe` (a log factor per map
/// mode; empty for none): a learning move's ([`crate::map::learned`]). The learned factor
/// applies where the policy applies corrections.
pub fn chain_probed(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    policy: &Policy,
    probe: &[f64],
) -> Result<Scheduled, ScheduleError> {
    let mut indexed = modes_at(map, to_deg, policy)?;
    let mut learned_factors = Vec::with_capacity(indexed.len());
    for (k, mode) in &mut indexed {
        let learned = if policy.corrections {
            map.learned.log_factor(*k, from_deg, to_deg)
        } else {
            0.0
        };
        let factor = (learned + probe.get(*k).copied().unwrap_or(0.0)).exp();
        mode.freq_hz *= factor;
        learned_factors.push(factor);
    }
    let choices = match policy.kind {
        ShaperType::Fixed(_) => Vec::new(),
        ShaperType::Auto => {
            let choices = auto::choose(
                map,
                from_deg,
                to_deg,
                &indexed,
                policy.schedule == Schedule::Path,
                policy.ei_tolerance,
            );
            for ((_, mode), choice) in indexed.iter_mut().zip(&choices) {
                mode.kind = choice.kind;
            }
            choices
        }
    };
    let map_modes: Vec<usize> = indexed.iter().map(|(k, _)| *k).collect();
    let modes: Vec<ChainMode> = indexed.into_iter().map(|(_, m)| m).collect();
    Ok(Scheduled {
        shaper: design_for(map, from_deg, to_deg, policy, &modes)?,
        modes,
        choices,
        map_modes,
        learned_factors,
    })
}

/// The chain for `modes` (as [`chain_at`] gives them at the end pose, or a refinement's trial
/// of them, each with its type) on a move from `from_deg` to `to_deg`, by the policy's
/// schedule: at the end pose as they are, or along the path ([`Schedule::Path`]).
pub fn design_for(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    policy: &Policy,
    modes: &[ChainMode],
) -> Result<Shaper, ScheduleError> {
    match policy.schedule {
        Schedule::EndPose => chain_of_modes(modes, policy.ei_tolerance),
        Schedule::Path => design_along(map, from_deg, to_deg, policy, modes),
    }
}

/// One shaper per mode, each of its own type, chained.
fn chain_of_modes(modes: &[ChainMode], ei_tolerance: f64) -> Result<Shaper, ScheduleError> {
    chain_typed(&typed(modes), ei_tolerance)
}

/// Each mode as (type, natural frequency, ζ) for [`chain_typed`] and [`design_each`].
fn typed(modes: &[ChainMode]) -> Vec<(ShaperKind, f64, Damping)> {
    modes
        .iter()
        .map(|m| (m.kind, m.freq_hz, Damping::Zeta(m.zeta)))
        .collect()
}

/// The chain for a step from `from_deg` to `to_deg` for the end-pose `modes` (the map's modes
/// with an estimate at the end, in order), its delays read along the path.
///
/// A shaper's impulses are spaced so that the vibration each one starts is cancelled by the
/// next ones: half a period of the mode apart (ZV, ZVD, EI; MZV 3/8). The paper takes that
/// period at the end pose, but between two impulses the arm holds an intermediate pose (after
/// the first of ZV's two halves, the midpoint), and there the mode rings at another frequency.
/// Here each delay of a mode's shaper is stretched by f(end) / f(held), the held pose being
/// where that shaper's impulses so far have taken the step: the vibration then turns through
/// the phase the end-pose design intends between impulses, so the cancellation holds along the
/// path. For impulses half a period apart this is exact for a mode whose frequency follows the
/// pose (the vibration's velocity is zero at each impulse, so nothing is lost where the
/// frequency changes); the amplitudes stay the end pose's (the decay per half period depends
/// on ζ alone). The modes' shapers are then chained as at the end pose.
fn design_along(
    map: &FrequencyMap,
    from_deg: &[f64],
    to_deg: &[f64],
    policy: &Policy,
    modes: &[ChainMode],
) -> Result<Shaper, ScheduleError> {
    if from_deg.len() != to_deg.len() {
        return Err(ScheduleError::Map(MapError::Mismatch(format!(
            "start has {} joints, target {}",
            from_deg.len(),
            to_deg.len()
        ))));
    }
    // The map's modes at the end (uncorrected): each delay is scaled by their ratio to the
    // held pose's, so a correction found at the end pose carries along the path. chain_at
    // keeps the map's order and skips the modes it has no estimate of.
    let at_end = map.at(to_deg, policy.margin_deg)?;
    let estimated: Vec<usize> = at_end
        .iter()
        .enumerate()
        .filter_map(|(k, e)| e.is_some().then_some(k))
        .collect();
    let path = Path {
        map,
        from_deg,
        to_deg,
        end_hz: at_end.iter().map(|e| e.map(|e| e.freq_hz)).collect(),
    };
    let shapers = design_each(&typed(modes), policy.ei_tolerance)?
        .iter()
        .zip(&estimated)
        .map(|(at_end, &k)| path.warp(at_end, k))
        .collect::<Result<Vec<_>, _>>()
        .map_err(ScheduleError::Chain)?;
    Shaper::chain(&shapers).map_err(ScheduleError::Chain)
}

/// A move's path through the map.
struct Path<'a> {
    map: &'a FrequencyMap,
    from_deg: &'a [f64],
    to_deg: &'a [f64],
    /// Each of the map's modes at the end pose, Hz.
    end_hz: Vec<Option<f64>>,
}

impl Path<'_> {
    /// `shaper` (designed at the end pose for the map's mode `k`) with each delay stretched
    /// by [`Path::stretch`] at the level its impulses so far have taken the step to.
    fn warp(&self, shaper: &Shaper, k: usize) -> Result<Shaper, ShaperError> {
        let impulses = shaper.impulses();
        let mut out = Vec::with_capacity(impulses.len());
        let (mut t, mut level) = (0.0, 0.0);
        for (j, imp) in impulses.iter().enumerate() {
            out.push(crate::shaping::Impulse { t, a: imp.a });
            level += imp.a;
            if let Some(next) = impulses.get(j + 1) {
                t += (next.t - imp.t) * self.stretch(k, level);
            }
        }
        Shaper::new(out)
    }

    /// How much longer than at the end pose a delay of mode `k` (the map's index) runs while
    /// the arm holds the fraction `level` of the way: f(end) / f(held); 1 where the map
    /// cannot tell.
    fn stretch(&self, k: usize, level: f64) -> f64 {
        let pose: Vec<f64> = self
            .from_deg
            .iter()
            .zip(self.to_deg)
            .map(|(a, b)| a + level.clamp(0.0, 1.0) * (b - a))
            .collect();
        let held = self.map.freq_at(k, &pose);
        match (self.end_hz.get(k).copied().flatten(), held) {
            (Some(end), Some(held)) if held > 0.0 && end > 0.0 => end / held,
            _ => 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;
    use crate::analysis::Mode;
    use crate::map::Meta;

    /// A one-joint map over 0–90° whose single mode (ζ = `zeta`) runs at `f(q)` Hz.
    fn map_of(f: impl Fn(f64) -> f64, zeta: f64) -> FrequencyMap {
        let axis: Vec<f64> = (0..=6).map(|k| 15.0 * k as f64).collect();
        let nodes = axis
            .iter()
            .map(|&q| {
                vec![Some(Mode {
                    freq_hz: f(q),
                    damping: Some(zeta),
                    amplitude: 1.0,
                    snr_db: 40.0,
                })]
            })
            .collect();
        FrequencyMap::new(Meta::for_test(vec![axis], 1), nodes).unwrap()
    }

    fn policy(kind: ShaperKind, schedule: Schedule) -> Policy {
        Policy::from_profile(&Shaping::default())
            .with_kind(Some(kind.into()))
            .with_schedule(Some(schedule))
    }

    #[test]
    fn auto_takes_the_shortest_shaper_whose_band_covers_the_need() {
        use auto::pick;
        let kind = |need: f64, tolerance: f64| {
            let (kind, covers, bands) = pick(2.0, 0.0, need, tolerance, 0.05);
            assert_eq!(bands.len(), auto::CANDIDATES.len());
            (kind, covers)
        };
        // At 5 % vibration ZV holds ±3 %, MZV −4.9…+5.5 %, ZVD ±14 %, EI ±20 %.
        assert_eq!(kind(0.0, 0.05), (ShaperKind::Zv, true));
        assert_eq!(kind(0.04, 0.05), (ShaperKind::Mzv, true));
        assert_eq!(kind(0.10, 0.05), (ShaperKind::Zvd, true));
        assert_eq!(kind(0.18, 0.05), (ShaperKind::Ei, true));
        assert_eq!(kind(0.30, 0.05), (ShaperKind::Ei, false));
        // A mode allowed more vibration makes do with a shorter shaper.
        assert_eq!(kind(0.10, 0.25), (ShaperKind::Zv, true));
    }

    #[test]
    fn auto_counts_the_paths_change_only_where_the_schedule_does_not_follow_it() {
        // One mode from 2 Hz at 0° to 3 Hz at 90°: a straight line, which the map interpolates
        // without error (leave-one-out near 0), so only the path's change is unknown.
        let map = map_of(|q| 2.0 + q / 90.0, 0.02);
        let auto = |schedule| {
            let p = Policy::from_profile(&Shaping::default())
                .with_kind(Some(ShaperType::Auto))
                .with_schedule(Some(schedule));
            chain_for(&map, &[0.0], &[90.0], &p).unwrap()
        };
        let along = auto(Schedule::Path);
        let c = &along.choices[0];
        assert!((c.path_change_pct - 100.0 / 3.0).abs() < 0.5, "{c:?}");
        assert!(c.path_followed && c.need_pct < 1.0, "{c:?}");
        assert_eq!(
            (c.kind, along.modes[0].kind),
            (ShaperKind::Zv, ShaperKind::Zv)
        );
        assert!((c.share - 1.0).abs() < 1e-12 && (c.tolerance_pct - 5.0).abs() < 1e-9);
        let end = auto(Schedule::EndPose);
        let c = &end.choices[0];
        assert!(!c.path_followed && c.need_pct > 33.0, "{c:?}");
        assert_eq!((c.kind, c.covers), (ShaperKind::Ei, false));
        assert!(c.reason().contains("none covers"), "{}", c.reason());
        // A fixed type chooses nothing.
        let fixed = chain_for(
            &map,
            &[0.0],
            &[90.0],
            &policy(ShaperKind::Zvd, Schedule::Path),
        );
        assert!(fixed.unwrap().choices.is_empty());
    }

    #[test]
    fn a_shaper_type_is_a_shaper_or_auto() {
        assert_eq!("auto".parse::<ShaperType>(), Ok(ShaperType::Auto));
        assert_eq!(
            " ZVD".parse::<ShaperType>(),
            Ok(ShaperType::Fixed(ShaperKind::Zvd))
        );
        let e = "bogus".parse::<ShaperType>().unwrap_err();
        assert!(e.contains("zv, zvd, ei, mzv or auto"), "{e}");
        for t in ShaperType::ALL {
            assert_eq!(t.to_string().parse::<ShaperType>(), Ok(t));
        }
    }

    /// What a step through `shaper` leaves ringing, as a share of a raw step's, for an
    /// undamped mode whose frequency follows the fraction of the step done (`f(level)`), the
    /// arm holding each level between impulses: the vibration turns through ω·Δt between
    /// impulses and keeps its position and velocity where ω changes.
    fn residual(shaper: &Shaper, f: impl Fn(f64) -> f64) -> f64 {
        let (mut x, mut v, mut level) = (0.0f64, 0.0f64, 0.0f64);
        let impulses = shaper.impulses();
        for (j, imp) in impulses.iter().enumerate() {
            // The command steps by a: the deflection from the new rest is a more.
            level += imp.a;
            x -= imp.a;
            let w = std::f64::consts::TAU * f(level);
            let dt = impulses.get(j + 1).map_or(0.0, |n| n.t - imp.t);
            let (s, c) = (w * dt).sin_cos();
            (x, v) = (x * c + v / w * s, -x * w * s + v * c);
        }
        let w = std::f64::consts::TAU * f(1.0);
        x.hypot(v / w)
    }

    #[test]
    fn a_map_that_does_not_vary_gives_the_end_pose_chain() {
        let map = map_of(|_| 2.0, 0.03);
        for kind in ShaperKind::ALL {
            let along = chain_for(&map, &[0.0], &[90.0], &policy(kind, Schedule::Path)).unwrap();
            let end = chain_for(&map, &[0.0], &[90.0], &policy(kind, Schedule::EndPose)).unwrap();
            for (a, b) in along.shaper.impulses().iter().zip(end.shaper.impulses()) {
                assert!(
                    (a.t - b.t).abs() < 1e-9 && (a.a - b.a).abs() < 1e-12,
                    "{kind}"
                );
            }
        }
    }

    #[test]
    fn each_delay_is_read_at_the_pose_the_arm_holds() {
        // 2 Hz at 0°, 3 Hz at 90°: ZV's second impulse comes half a period of the midpoint's
        // 2.5 Hz after the first, not of the end's 3 Hz.
        let map = map_of(|q| 2.0 + q / 90.0, 0.0);
        let zv = chain_for(
            &map,
            &[0.0],
            &[90.0],
            &policy(ShaperKind::Zv, Schedule::Path),
        )
        .unwrap();
        let t = zv.shaper.impulses()[1].t;
        assert!((t - 0.2).abs() < 1e-6, "{t}");
        // The modes reported are still the end pose's.
        assert!((zv.modes[0].freq_hz - 3.0).abs() < 1e-9);
    }

    #[test]
    fn along_the_path_a_mode_that_follows_the_pose_is_left_still() {
        // A mode stiffening 1.5 → 3 Hz over the move, the arm holding each level.
        let f = |q: f64| 1.5 + 1.5 * (q / 90.0).powi(2);
        let map = map_of(f, 0.0);
        let held = |level: f64| f(90.0 * level);
        for kind in [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Ei] {
            let along = chain_for(&map, &[0.0], &[90.0], &policy(kind, Schedule::Path)).unwrap();
            let end = chain_for(&map, &[0.0], &[90.0], &policy(kind, Schedule::EndPose)).unwrap();
            let (a, e) = (residual(&along.shaper, held), residual(&end.shaper, held));
            // EI leaves its tolerance by design; ZV and ZVD nothing.
            let allowed = if kind == ShaperKind::Ei { 0.051 } else { 1e-3 };
            assert!(a < allowed, "{kind} along the path: {a}");
            assert!(e > 0.1, "{kind} at the end pose: {e}");
        }
    }
}
