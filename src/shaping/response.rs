//! Frequency response of a shaper and the residual vibration it leaves on a second-order mode.

use std::f64::consts::TAU;

use realfft::num_complex::Complex64;

use super::Shaper;

/// The widest search, as a factor of the design frequency, for the edges of a band.
const BAND_SEARCH_SPAN: f64 = 5.0;

impl Shaper {
    /// Complex frequency response `H(f) = Σ aᵢ e^(−j2πf tᵢ)`; `|H(0)| = 1` for every shaper.
    pub fn response(&self, f_hz: f64) -> Complex64 {
        self.impulses()
            .iter()
            .map(|i| Complex64::from_polar(i.a, -TAU * f_hz * i.t))
            .sum()
    }

    /// Residual-vibration ratio of a mode with natural frequency `f_hz` and damping ratio
    /// `zeta` (Singer & Seering): the amplitude of its vibration after the last impulse,
    /// relative to the vibration a single unit impulse leaves. 1 means no reduction.
    pub(crate) fn residual_vibration(&self, f_hz: f64, zeta: f64) -> f64 {
        let omega = TAU * f_hz;
        let omega_d = omega * (1.0 - zeta * zeta).sqrt();
        let t_end = self.duration();
        // Weights relative to the last impulse keep exp() bounded for long chains.
        let (c, s) = self.impulses().iter().fold((0.0, 0.0), |(c, s), i| {
            let w = i.a * (-zeta * omega * (t_end - i.t)).exp();
            let (sin, cos) = (omega_d * i.t).sin_cos();
            (c + w * cos, s + w * sin)
        });
        c.hypot(s)
    }

    /// The band around `f_hz` where the residual vibration of a mode with ratio `zeta` stays
    /// at or below `tolerance` (0.05 for the usual 5 %): `(f_lo, f_hi)` in Hz, or `None` when
    /// the shaper does not bring the vibration that low anywhere near `f_hz`.
    pub fn insensitivity_band(&self, f_hz: f64, zeta: f64, tolerance: f64) -> Option<(f64, f64)> {
        // Slack for round-off: EI's vibration touches the tolerance exactly at its design point.
        let limit = tolerance * (1.0 + 1e-9) + 1e-12;
        let within = |f: f64| self.residual_vibration(f, zeta) <= limit;
        // Start from the deepest point within ±10 % of the nominal frequency.
        let (start, _) = (0..=200)
            .map(|k| {
                let f = f_hz * (0.9 + 0.2 * k as f64 / 200.0);
                (f, self.residual_vibration(f, zeta))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        if !within(start) {
            return None;
        }
        let edge = |direction: f64| {
            let step = f_hz * 1e-3 * direction;
            let bound = if direction < 0.0 {
                f_hz / BAND_SEARCH_SPAN
            } else {
                f_hz * BAND_SEARCH_SPAN
            };
            let mut inside = start;
            loop {
                let next = inside + step;
                if (next - bound) * direction > 0.0 {
                    return bound;
                }
                if !within(next) {
                    // Bisect between the last point inside and the first outside.
                    let (mut a, mut b) = (inside, next);
                    for _ in 0..50 {
                        let m = 0.5 * (a + b);
                        if within(m) { a = m } else { b = m }
                    }
                    return a;
                }
                inside = next;
            }
        };
        Some((edge(-1.0), edge(1.0)))
    }
}
