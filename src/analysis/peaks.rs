//! Automatic peak picking on an amplitude spectrum, with sub-bin refinement.
#![allow(
    clippy::indexing_slicing,
    reason = "peak search over a spectrum: neighbours k-1, k, k+1 of a bin strictly inside the band"
)]

use std::f64::consts::PI;

use super::spectrum::Spectrum;

/// A spectral peak: refined frequency and height, and how it stands out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Peak {
    pub bin: usize,
    /// Sub-bin frequency from a Gaussian (log-parabolic) fit to the three top bins.
    pub freq_hz: f64,
    /// Interpolated height at `freq_hz`.
    pub amplitude: f64,
    /// Height above the higher of the two valleys that separate it from higher ground.
    pub prominence: f64,
    /// Full width at half power (−3 dB), Hz: a rough damping seed, window broadening included.
    pub half_power_width_hz: f64,
}

/// What counts as a mode peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PeakCriteria {
    pub band: (f64, f64),
    pub max_peaks: usize,
    /// Minimum height above the noise floor.
    pub min_snr_db: f64,
    /// Minimum prominence, relative to the noise floor.
    pub min_prominence_db: f64,
    /// Minimum distance to a stronger peak.
    pub min_separation_hz: f64,
    /// Length of the analysed record in seconds (sets the window's leakage pattern).
    pub record_s: f64,
}

/// Noise floor: the median amplitude in the band. Mode peaks occupy few bins, so the median
/// sits on the noise, and it is robust to the peaks themselves.
pub fn noise_floor(spectrum: &Spectrum, band: (f64, f64)) -> f64 {
    let mut values: Vec<f64> = spectrum.amplitude[spectrum.bins_in(band.0, band.1)].to_vec();
    if values.is_empty() {
        return 0.0;
    }
    let mid = values.len() / 2;
    *values.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Relative height of the Hann window's sidelobe envelope `d` raw bins (units of 1/record)
/// from a peak: how much of a strong peak leaks to that distance.
fn hann_leakage(d_bins: f64) -> f64 {
    if d_bins < 2.0 {
        1.0
    } else {
        1.0 / (PI * d_bins * (d_bins * d_bins - 1.0))
    }
}

/// Finds mode peaks in the band: local maxima above the floor by `min_snr_db`, prominent by
/// `min_prominence_db`, not explained by window leakage from a stronger peak and at least
/// `min_separation_hz` from one; the strongest `max_peaks`, in order of frequency.
pub(crate) fn find_peaks(spectrum: &Spectrum, floor: f64, criteria: &PeakCriteria) -> Vec<Peak> {
    let a = &spectrum.amplitude;
    let bins = spectrum.bins_in(criteria.band.0, criteria.band.1);
    let min_height = floor * 10f64.powf(criteria.min_snr_db / 20.0);
    let min_prominence = floor * 10f64.powf(criteria.min_prominence_db / 20.0);
    let mut candidates: Vec<Peak> = bins
        .clone()
        .filter(|&k| k > 0 && k + 1 < a.len() && a[k] > a[k - 1] && a[k] >= a[k + 1])
        .filter(|&k| a[k] >= min_height)
        .filter_map(|k| {
            let prominence = prominence(a, k, bins.clone());
            (prominence >= min_prominence).then(|| describe(spectrum, k, prominence))
        })
        .collect();
    candidates.sort_by(|p, q| q.amplitude.total_cmp(&p.amplitude));
    let mut kept: Vec<Peak> = Vec::new();
    for p in candidates {
        let explained = kept.iter().any(|q| {
            let distance = (p.freq_hz - q.freq_hz).abs();
            distance < criteria.min_separation_hz
                || p.amplitude < 4.0 * q.amplitude * hann_leakage(distance * criteria.record_s)
        });
        if !explained {
            kept.push(p);
        }
        if kept.len() == criteria.max_peaks {
            break;
        }
    }
    kept.sort_by(|p, q| p.freq_hz.total_cmp(&q.freq_hz));
    kept
}

/// The local maximum nearest `freq_hz` (searching `reach_hz` either side), refined: how a
/// frequency the user points at becomes a peak.
pub(crate) fn peak_near(spectrum: &Spectrum, freq_hz: f64, reach_hz: f64) -> Option<Peak> {
    let a = &spectrum.amplitude;
    let bins = spectrum.bins_in(freq_hz - reach_hz, freq_hz + reach_hz);
    let k = bins
        .clone()
        .filter(|&k| k > 0 && k + 1 < a.len() && a[k] > a[k - 1] && a[k] >= a[k + 1])
        .min_by(|&p, &q| {
            (spectrum.freq(p) - freq_hz)
                .abs()
                .total_cmp(&(spectrum.freq(q) - freq_hz).abs())
        })?;
    Some(describe(spectrum, k, prominence(a, k, 1..a.len())))
}

fn describe(spectrum: &Spectrum, k: usize, prominence: f64) -> Peak {
    let (offset, amplitude) = refine(&spectrum.amplitude, k);
    Peak {
        bin: k,
        freq_hz: (k as f64 + offset) * spectrum.bin_hz,
        amplitude,
        prominence,
        half_power_width_hz: half_power_width(spectrum, k, amplitude),
    }
}

/// Sub-bin offset and height of the peak at bin `k` from a parabola through the logarithms of
/// the three top bins (exact for a Gaussian peak, very close for a Hann-windowed one).
fn refine(a: &[f64], k: usize) -> (f64, f64) {
    let (l, c, r) = (a[k - 1], a[k], a[k + 1]);
    if l <= 0.0 || c <= 0.0 || r <= 0.0 {
        return (0.0, c);
    }
    let (l, c, r) = (l.ln(), c.ln(), r.ln());
    let denominator = l - 2.0 * c + r;
    if denominator >= 0.0 {
        return (0.0, a[k]);
    }
    let offset = (0.5 * (l - r) / denominator).clamp(-0.5, 0.5);
    (offset, (c - 0.25 * (l - r) * offset).exp())
}

/// Height of peak `k` above the higher of the lowest points on each side before the spectrum
/// rises above it (or the range ends).
fn prominence(a: &[f64], k: usize, range: std::ops::Range<usize>) -> f64 {
    let valley = |indices: &mut dyn Iterator<Item = usize>| {
        let mut lowest = a[k];
        for i in indices {
            if a[i] > a[k] {
                break;
            }
            lowest = lowest.min(a[i]);
        }
        lowest
    };
    let left = valley(&mut (range.start..k).rev());
    let right = valley(&mut (k + 1..range.end));
    a[k] - left.max(right)
}

/// Width of the peak where it falls to 1/√2 of `top`, linearly interpolated between bins.
fn half_power_width(spectrum: &Spectrum, k: usize, top: f64) -> f64 {
    let a = &spectrum.amplitude;
    let level = top / 2f64.sqrt();
    let crossing = |step: isize| {
        let mut i = k as isize;
        loop {
            let next = i + step;
            if next < 0 || next as usize >= a.len() {
                return i as f64;
            }
            let (hi, lo) = (a[i as usize], a[next as usize]);
            if lo <= level {
                return i as f64 + step as f64 * (hi - level) / (hi - lo);
            }
            i = next;
        }
    };
    (crossing(1) - crossing(-1)) * spectrum.bin_hz
}
