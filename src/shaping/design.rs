//! Shaper design: ZV (in the paper's k0 form and in damping-ratio form), ZVD, EI and MZV.
//!
//! Frequencies given with a damping ratio ζ are undamped natural frequencies; each formula then
//! works on the damped period `T_d = 1 / (f √(1 − ζ²))`. Frequencies given with the paper's
//! damping factor k0 are the observed vibration frequency, `T = 1 / f`, exactly as the paper has
//! it.

use std::f64::consts::{PI, SQRT_2};
use std::fmt;
use std::str::FromStr;

use super::{
    Impulse, MAX_DURATION_S, MAX_FREQ_HZ, MAX_ZETA, MIN_FREQ_HZ, MIN_K0, Shaper, ShaperError,
};

/// The shaper families quell designs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShaperKind {
    /// Zero vibration: two impulses half a period apart (the paper's shaper).
    Zv,
    /// Zero vibration and derivative: three impulses over one period, robust to frequency error.
    Zvd,
    /// Extra insensitive: vibration limited to a tolerance V over a wide frequency band.
    Ei,
    /// Modified ZV: three impulses over ¾ of a period, between ZV and ZVD in robustness.
    Mzv,
}

impl ShaperKind {
    pub(crate) const ALL: [ShaperKind; 4] = [Self::Zv, Self::Zvd, Self::Ei, Self::Mzv];

    pub fn name(self) -> &'static str {
        match self {
            Self::Zv => "zv",
            Self::Zvd => "zvd",
            Self::Ei => "ei",
            Self::Mzv => "mzv",
        }
    }
}

impl fmt::Display for ShaperKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ShaperKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| format!("unknown shaper type '{s}' (expected zv, zvd, ei or mzv)"))
    }
}

/// How a mode's damping is given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Damping {
    /// Damping ratio ζ in [0, 1); the frequency is the undamped natural frequency.
    Zeta(f64),
    /// The paper's damping factor k0 in (0, 1]; the frequency is the observed one, T = 1/f.
    K0(f64),
}

/// The paper's damping factor for a damping ratio: the decay over half a damped period.
pub fn k0_from_zeta(zeta: f64) -> f64 {
    (-zeta * PI / (1.0 - zeta * zeta).sqrt()).exp()
}

/// The damping ratio whose half-period decay is `k0` (the inverse of [`k0_from_zeta`]).
pub fn zeta_from_k0(k0: f64) -> f64 {
    let l = 0.0 - k0.ln(); // (not -ln, which gives -0 for k0 = 1)
    l / (PI * PI + l * l).sqrt()
}

/// Checks a mode frequency against the physical band ([`MIN_FREQ_HZ`]–[`MAX_FREQ_HZ`]).
pub(crate) fn check_freq(freq_hz: f64) -> Result<(), ShaperError> {
    if (MIN_FREQ_HZ..=MAX_FREQ_HZ).contains(&freq_hz) {
        Ok(())
    } else {
        Err(ShaperError::FrequencyOutOfRange(freq_hz))
    }
}

/// Checks a damping ratio against 0–[`MAX_ZETA`].
pub(crate) fn check_zeta(zeta: f64) -> Result<(), ShaperError> {
    if (0.0..=MAX_ZETA).contains(&zeta) {
        Ok(())
    } else {
        Err(ShaperError::DampingOutOfRange(zeta))
    }
}

/// Checks a damping factor against [`MIN_K0`]–1.
pub(crate) fn check_k0(k0: f64) -> Result<(), ShaperError> {
    if (MIN_K0..=1.0).contains(&k0) {
        Ok(())
    } else {
        Err(ShaperError::K0OutOfRange(k0))
    }
}

/// Damped period of a mode with natural frequency `freq_hz` and ratio `zeta`.
fn damped_period(freq_hz: f64, zeta: f64) -> f64 {
    1.0 / (freq_hz * (1.0 - zeta * zeta).sqrt())
}

/// Impulses at `k · step` with amplitudes `weights[k] · K^k`, normalised to unit sum, where K is
/// the decay of the mode over one step. Every shaper here is of this form.
fn geometric(weights: &[f64], step: f64, decay_per_step: f64) -> Shaper {
    let raw: Vec<(f64, f64)> = weights
        .iter()
        .enumerate()
        .map(|(k, w)| (k as f64 * step, w * decay_per_step.powi(k as i32)))
        .collect();
    let sum: f64 = raw.iter().map(|(_, a)| a).sum();
    let impulses = raw
        .into_iter()
        .map(|(t, a)| Impulse { t, a: a / sum })
        .collect();
    Shaper { impulses }
}

/// The paper's ZV shaper: `1/(1+k0)` at 0 and `k0/(1+k0)` at T/2, with T = 1/`freq_hz`.
pub(crate) fn zv_k0(freq_hz: f64, k0: f64) -> Result<Shaper, ShaperError> {
    check_freq(freq_hz)?;
    check_k0(k0)?;
    Ok(geometric(&[1.0, 1.0], 0.5 / freq_hz, k0))
}

/// ZV from the natural frequency and damping ratio: k0 = exp(−ζπ/√(1−ζ²)), T the damped period.
pub fn zv(freq_hz: f64, zeta: f64) -> Result<Shaper, ShaperError> {
    check_freq(freq_hz)?;
    check_zeta(zeta)?;
    Ok(geometric(
        &[1.0, 1.0],
        damped_period(freq_hz, zeta) / 2.0,
        k0_from_zeta(zeta),
    ))
}

/// ZVD: ZV convolved with itself; amplitudes 1, 2K, K² over (1+K)² at 0, T_d/2, T_d.
pub fn zvd(freq_hz: f64, zeta: f64) -> Result<Shaper, ShaperError> {
    check_freq(freq_hz)?;
    check_zeta(zeta)?;
    Ok(geometric(
        &[1.0, 2.0, 1.0],
        damped_period(freq_hz, zeta) / 2.0,
        k0_from_zeta(zeta),
    ))
}

/// EI with vibration tolerance `v_tol`: the residual vibration near the design frequency is
/// allowed to rise to `v_tol` (a hump) instead of being held at zero, which opens two zeros either
/// side and widens the band where vibration stays below the tolerance. Undamped amplitudes
/// (1+V)/4, (1−V)/2, (1+V)/4 at 0, T/2, T, weighted by the mode's decay for damping; with damping
/// the hump tilts, so V is adjusted until the hump's top is exactly `v_tol`.
pub fn ei(freq_hz: f64, zeta: f64, v_tol: f64) -> Result<Shaper, ShaperError> {
    check_freq(freq_hz)?;
    check_zeta(zeta)?;
    if !(v_tol.is_finite() && v_tol > 0.0 && v_tol < 1.0) {
        return Err(ShaperError::ToleranceOutOfRange(v_tol));
    }
    let step = damped_period(freq_hz, zeta) / 2.0;
    let k = k0_from_zeta(zeta);
    let build = |v: f64| {
        let edge = (1.0 + v) / 4.0;
        geometric(&[edge, (1.0 - v) / 2.0, edge], step, k)
    };
    let mut v = v_tol;
    let mut shaper = build(v);
    for _ in 0..6 {
        let top = hump_top(&shaper, freq_hz, zeta);
        if top <= 0.0 || (top - v_tol).abs() < 1e-12 {
            break;
        }
        let next = v * v_tol / top;
        if !(next > 0.0 && next < 1.0) {
            break;
        }
        v = next;
        shaper = build(v);
    }
    Ok(shaper)
}

/// The highest residual vibration within ±8 % of `freq_hz` (golden-section search): for EI, the
/// top of the hump between its two zeros.
fn hump_top(shaper: &Shaper, freq_hz: f64, zeta: f64) -> f64 {
    let vib = |f: f64| shaper.residual_vibration(f, zeta);
    let ratio = (5.0f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (0.92 * freq_hz, 1.08 * freq_hz);
    for _ in 0..80 {
        let c = b - ratio * (b - a);
        let d = a + ratio * (b - a);
        if vib(c) > vib(d) { b = d } else { a = c }
    }
    vib(0.5 * (a + b))
}

/// MZV: three impulses 3/8 of a damped period apart, whose phasors (135° apart) close a
/// triangle: amplitudes 1, √2, 1 over 2 + √2, weighted by the decay over each step.
pub fn mzv(freq_hz: f64, zeta: f64) -> Result<Shaper, ShaperError> {
    check_freq(freq_hz)?;
    check_zeta(zeta)?;
    let step = 0.375 * damped_period(freq_hz, zeta);
    let decay = k0_from_zeta(zeta).powf(0.75);
    Ok(geometric(&[1.0, SQRT_2, 1.0], step, decay))
}

/// Default EI vibration tolerance (5 %).
pub const EI_DEFAULT_TOLERANCE: f64 = 0.05;

/// Designs one shaper of `kind` for a mode. With [`Damping::K0`] the frequency is the observed
/// vibration frequency (as in the paper); it is converted to the natural frequency for the
/// damping-ratio formulas, so ZV designed either way is the same shaper.
pub fn design(kind: ShaperKind, freq_hz: f64, damping: Damping) -> Result<Shaper, ShaperError> {
    design_with_tolerance(kind, freq_hz, damping, EI_DEFAULT_TOLERANCE)
}

/// [`design`] with EI's vibration tolerance given (the other kinds ignore it).
pub(crate) fn design_with_tolerance(
    kind: ShaperKind,
    freq_hz: f64,
    damping: Damping,
    ei_tolerance: f64,
) -> Result<Shaper, ShaperError> {
    let (natural_hz, zeta) = match damping {
        Damping::Zeta(z) => (freq_hz, z),
        Damping::K0(k0) => {
            if kind == ShaperKind::Zv {
                return zv_k0(freq_hz, k0);
            }
            check_freq(freq_hz)?;
            check_k0(k0)?;
            let z = zeta_from_k0(k0);
            (freq_hz / (1.0 - z * z).sqrt(), z)
        }
    };
    let shaper = match kind {
        ShaperKind::Zv => zv(natural_hz, zeta),
        ShaperKind::Zvd => zvd(natural_hz, zeta),
        ShaperKind::Ei => ei(natural_hz, zeta, ei_tolerance),
        ShaperKind::Mzv => mzv(natural_hz, zeta),
    }?;
    // Within the bounds above a shaper lasts at most 28 s; kept as a guard on the formulas.
    if shaper.duration() > MAX_DURATION_S {
        return Err(ShaperError::TooLong(shaper.duration()));
    }
    Ok(shaper)
}
