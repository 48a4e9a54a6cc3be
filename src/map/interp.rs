//! Interpolation over the grid: missing nodes filled from their valid neighbours, then a
//! cubic spline (or multilinear) along each axis inside the grid and linear outside it.
#![allow(
    clippy::indexing_slicing,
    reason = "numeric kernel: grids, strides and spline nodes are built here to the lengths they are indexed by"
)]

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
pub(crate) fn fields(
    axes: &[Vec<f64>],
    nodes: &[Vec<Option<Mode>>],
    modes: usize,
) -> Vec<(Field, Field)> {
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

/// How the map is read between (and beyond) its nodes, per axis; a tensor product over axes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Not-a-knot cubic spline through the nodes (on 3 nodes the parabola through them). A
    /// modal frequency is curved over a coarse grid (gravity's share of a joint's stiffness
    /// goes with the cosine of the pose): on the simulated arm's 4 × 4 grid the elbow mode's
    /// worst error is 2.5 % cubic, 4.4 % linear.
    #[default]
    Cubic,
    /// Multilinear: exact at the nodes, straight between them.
    Linear,
}

impl Field {
    /// The field at `pose`: interpolated inside the grid, extrapolated linearly beyond its
    /// edges (along the end slope of each axis' interpolant).
    pub fn at(&self, axes: &[Vec<f64>], pose: &[f64], how: Interpolation) -> Option<f64> {
        let mut values = self.0.clone()?;
        // Row-major with the last axis fastest: each run of `len` values is a line along the
        // last axis; reducing every line to its value at the pose leaves the grid of the axes
        // before it, and so on down to one value.
        for (axis, &x) in axes.iter().zip(pose).rev() {
            values = values
                .chunks(axis.len())
                .map(|line| along(how, axis, line, x))
                .collect();
        }
        Some(values[0])
    }
}

/// One axis: the interpolant through `(xs[i], ys[i])` at `x`.
fn along(how: Interpolation, xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let n = xs.len();
    if n == 1 {
        return ys[0];
    }
    // Second derivatives at the nodes; zero everywhere is the piecewise-linear interpolant.
    let curvature = match how {
        Interpolation::Cubic if n >= 3 => spline_curvatures(xs, ys),
        _ => vec![0.0; n],
    };
    let piece = |i: usize| {
        let h = xs[i + 1] - xs[i];
        let slope = (ys[i + 1] - ys[i]) / h - h * (2.0 * curvature[i] + curvature[i + 1]) / 6.0;
        (h, slope)
    };
    if x < xs[0] {
        let (_, slope) = piece(0);
        return ys[0] + slope * (x - xs[0]);
    }
    if x > xs[n - 1] {
        let i = n - 2;
        let (h, slope) = piece(i);
        let end_slope = slope + h * (curvature[i] + curvature[i + 1]) / 2.0;
        return ys[n - 1] + end_slope * (x - xs[n - 1]);
    }
    let i = xs.partition_point(|&a| a <= x).saturating_sub(1).min(n - 2);
    let (h, slope) = piece(i);
    let t = x - xs[i];
    ys[i]
        + t * (slope + t * (curvature[i] / 2.0 + t * (curvature[i + 1] - curvature[i]) / (6.0 * h)))
}

/// The second derivatives of the not-a-knot cubic spline through 3 or more nodes: interior
/// nodes join with continuous curvature; the third derivative is continuous across the second
/// and the second-to-last node (on 3 nodes, one parabola).
fn spline_curvatures(xs: &[f64], ys: &[f64]) -> Vec<f64> {
    let n = xs.len();
    let h: Vec<f64> = xs.windows(2).map(|w| w[1] - w[0]).collect();
    let mut a = vec![vec![0.0; n + 1]; n]; // augmented rows: coefficients, then the right side
    for i in 1..n - 1 {
        a[i][i - 1] = h[i - 1];
        a[i][i] = 2.0 * (h[i - 1] + h[i]);
        a[i][i + 1] = h[i];
        a[i][n] = 6.0 * ((ys[i + 1] - ys[i]) / h[i] - (ys[i] - ys[i - 1]) / h[i - 1]);
    }
    if n == 3 {
        (a[0][0], a[0][1]) = (1.0, -1.0);
        (a[2][1], a[2][2]) = (1.0, -1.0);
    } else {
        (a[0][0], a[0][1], a[0][2]) = (h[1], -(h[0] + h[1]), h[0]);
        let (p, q) = (h[n - 3], h[n - 2]);
        (a[n - 1][n - 3], a[n - 1][n - 2], a[n - 1][n - 1]) = (q, -(p + q), p);
    }
    solve(a)
}

/// Gaussian elimination with partial pivoting on an augmented n × (n + 1) system (small and
/// well conditioned here: the spline's rows are diagonally dominant but for the two ends).
///
/// Why not nalgebra's LU (tried): it multiplies by the pivot's reciprocal and breaks ties
/// between equal pivots the other way (an even grid has them), which moves the interpolated
/// frequencies in their last bit and every shaped move's residual after the 14th digit; the
/// maps of surveys already made must give the chains they gave, to the digit.
fn solve(mut a: Vec<Vec<f64>>) -> Vec<f64> {
    let n = a.len();
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        a.swap(col, pivot);
        let (upper, lower) = a.split_at_mut(col + 1);
        let pivot_row = &upper[col];
        for row in lower.iter_mut() {
            let factor = row[col] / pivot_row[col];
            for (v, p) in row[col..].iter_mut().zip(&pivot_row[col..]) {
                *v -= factor * p;
            }
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let tail: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
        x[row] = (a[row][n] - tail) / a[row][row];
    }
    x
}

/// Blends the corrections within one mean grid spacing of `pose`: weight 1 at a correction's
/// pose, falling linearly to 0 at that distance.
pub(crate) fn correction_at(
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
