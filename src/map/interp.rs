//! Interpolation over the grid: missing nodes filled from their valid neighbours, then
//! multilinear inside the grid and linear outside it.

use crate::analysis::Mode;

use super::Correction;

/// What the map says about one mode at a pose.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Estimate {
    pub freq_hz: f64,
    /// `None` where no node measured a damping.
    pub damping: Option<f64>,
    /// Whether the pose is outside the grid (linear extrapolation).
    pub extrapolated: bool,
}

/// One scalar over the grid with its gaps filled; `None` when no node had a value at all.
#[derive(Debug, Clone, PartialEq)]
pub struct Field(Option<Vec<f64>>);

/// Frequency and damping fields of every mode.
pub fn fields(axes: &[Vec<f64>], nodes: &[Vec<Option<Mode>>], modes: usize) -> Vec<(Field, Field)> {
    (0..modes)
        .map(|k| {
            let freq: Vec<Option<f64>> = nodes.iter().map(|n| n[k].map(|m| m.freq_hz)).collect();
            let damping: Vec<Option<f64>> =
                nodes.iter().map(|n| n[k].and_then(|m| m.damping)).collect();
            (fill(axes, freq), fill(axes, damping))
        })
        .collect()
}

/// Strides of a row-major grid (the last axis fastest).
fn strides(axes: &[Vec<f64>]) -> Vec<usize> {
    let mut s = vec![1; axes.len()];
    for d in (0..axes.len().saturating_sub(1)).rev() {
        s[d] = s[d + 1] * axes[d + 1].len();
    }
    s
}

/// Fills missing values: each pass estimates every missing node from its known neighbours along
/// each axis (linear interpolation between the two sides, or linear extrapolation from two on
/// one side, or the one neighbour there is), averaging over axes, until nothing is missing.
/// A field that varies linearly is filled exactly.
fn fill(axes: &[Vec<f64>], mut values: Vec<Option<f64>>) -> Field {
    if values.iter().all(Option::is_none) {
        return Field(None);
    }
    let strides = strides(axes);
    while values.iter().any(Option::is_none) {
        let mut next = values.clone();
        for i in (0..values.len()).filter(|&i| values[i].is_none()) {
            let mut estimates = Vec::new();
            for (d, axis) in axes.iter().enumerate() {
                let pos = (i / strides[d]) % axis.len();
                let at = |p: isize| -> Option<(f64, f64)> {
                    if p < 0 || p as usize >= axis.len() {
                        return None;
                    }
                    let j = (i as isize + (p - pos as isize) * strides[d] as isize) as usize;
                    values[j].map(|v| (axis[p as usize], v))
                };
                let p = pos as isize;
                let x = axis[pos];
                let line = |(x0, v0): (f64, f64), (x1, v1): (f64, f64)| {
                    v0 + (v1 - v0) * (x - x0) / (x1 - x0)
                };
                let estimate = match (at(p - 1), at(p + 1), at(p - 2), at(p + 2)) {
                    (Some(a), Some(b), _, _) => Some(line(a, b)),
                    (Some(a), None, Some(a2), _) => Some(line(a2, a)),
                    (None, Some(b), _, Some(b2)) => Some(line(b, b2)),
                    (Some((_, v)), None, None, _) | (None, Some((_, v)), _, None) => Some(v),
                    (None, None, _, _) => None,
                };
                estimates.extend(estimate);
            }
            if !estimates.is_empty() {
                next[i] = Some(estimates.iter().sum::<f64>() / estimates.len() as f64);
            }
        }
        if next == values {
            // Isolated from every value along the axes: borrow the mean of what is known.
            let known: Vec<f64> = values.iter().flatten().copied().collect();
            let mean = known.iter().sum::<f64>() / known.len() as f64;
            next.iter_mut()
                .filter(|v| v.is_none())
                .for_each(|v| *v = Some(mean));
        }
        values = next;
    }
    Field(Some(values.into_iter().flatten().collect()))
}

impl Field {
    /// Multilinear interpolation at `pose`, linear extrapolation beyond the grid's edges.
    pub fn at(&self, axes: &[Vec<f64>], pose: &[f64]) -> Option<f64> {
        let values = self.0.as_ref()?;
        let strides = strides(axes);
        // Per axis: the lower corner of the cell and the position u within it.
        let cells: Vec<(usize, f64)> = axes
            .iter()
            .zip(pose)
            .map(|(axis, &x)| {
                if axis.len() == 1 {
                    return (0, 0.0);
                }
                let i = axis
                    .partition_point(|&a| a <= x)
                    .saturating_sub(1)
                    .min(axis.len() - 2);
                (i, (x - axis[i]) / (axis[i + 1] - axis[i]))
            })
            .collect();
        let mut sum = 0.0;
        for corner in 0..(1usize << axes.len()) {
            let mut weight = 1.0;
            let mut index = 0;
            for (d, &(i, u)) in cells.iter().enumerate() {
                let upper = corner >> d & 1 == 1;
                if axes[d].len() == 1 {
                    if upper {
                        weight = 0.0;
                    }
                    continue;
                }
                weight *= if upper { u } else { 1.0 - u };
                index += (i + usize::from(upper)) * strides[d];
            }
            if weight != 0.0 {
                sum += weight * values[index];
            }
        }
        Some(sum)
    }
}

/// Blends the corrections within one mean grid spacing of `pose`: weight 1 at a correction's
/// pose, falling linearly to 0 at that distance.
pub fn correction_at(
    corrections: &[Correction],
    axes: &[Vec<f64>],
    pose: &[f64],
    modes: usize,
) -> Option<(Vec<f64>, Vec<f64>, f64)> {
    let spacing: Vec<f64> = axes
        .iter()
        .map(|a| {
            if a.len() > 1 {
                (a[a.len() - 1] - a[0]) / (a.len() - 1) as f64
            } else {
                30.0
            }
        })
        .collect();
    let radius = spacing.iter().sum::<f64>() / spacing.len() as f64;
    let weighted: Vec<(f64, &Correction)> = corrections
        .iter()
        .map(|c| {
            let d = c
                .pose_deg
                .iter()
                .zip(pose)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            ((1.0 - d / radius).max(0.0), c)
        })
        .filter(|(w, _)| *w > 0.0)
        .collect();
    let total: f64 = weighted.iter().map(|(w, _)| w).sum();
    if total == 0.0 {
        return None;
    }
    let blend = |pick: &dyn Fn(&Correction, usize) -> f64| -> Vec<f64> {
        (0..modes)
            .map(|k| weighted.iter().map(|(w, c)| w * pick(c, k)).sum::<f64>() / total)
            .collect()
    };
    Some((
        blend(&|c, k| c.freq_factor[k]),
        blend(&|c, k| c.k0[k]),
        total.min(1.0),
    ))
}
