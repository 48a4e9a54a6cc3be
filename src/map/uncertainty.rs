//! How sure the map is between its nodes: each node's leave-one-out error (the map read at the
//! node's pose without that node, against what the node measured) together with the node's
//! own fit error (see [`fit_error`]), and at any pose the largest such error among the corners
//! of the grid cell it lies in. A smooth field the interpolation
//! follows scores near zero; a node the others do not predict (a fold in the field, a poor
//! peak) scores high, and so do the poses around it.
#![allow(
    clippy::indexing_slicing,
    reason = "per node and mode of a map whose build checked every node's length; corners of the grid cell around a point"
)]

use super::{FrequencyMap, grid_points};

/// Per node and mode, the leave-one-out error.
type Errors = Vec<Vec<Option<f64>>>;

/// The map's leave-one-out errors once worked out. A cache of what the nodes imply, so it is
/// no part of what a map is: two maps are equal whether or not either has worked it out.
#[derive(Debug, Clone, Default)]
pub(crate) struct Once(std::sync::OnceLock<Errors>);

impl PartialEq for Once {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl FrequencyMap {
    /// Per node (grid order) and mode: |f without the node − f measured| / f measured; `None`
    /// where the node missed the mode or the rest of the map cannot tell it. Worked out on
    /// the first call (one map rebuilt per node, about a millisecond for 16 nodes).
    pub fn leave_one_out(&self) -> &[Vec<Option<f64>>] {
        self.leave_one_out
            .0
            .get_or_init(|| self.work_out_leave_one_out())
    }

    fn work_out_leave_one_out(&self) -> Errors {
        let points = grid_points(&self.meta.axes_deg);
        (0..self.nodes.len())
            .map(|i| {
                let mut without = self.nodes.clone();
                without[i] = vec![None; self.meta.modes];
                let Ok(map) = FrequencyMap::new(self.meta.clone(), without) else {
                    return vec![None; self.meta.modes];
                };
                let read = map.at(&points[i], None).unwrap_or_default();
                (0..self.meta.modes)
                    .map(|k| {
                        let measured = self.nodes[i][k]?.freq_hz;
                        let estimate = read.get(k).copied().flatten()?.freq_hz;
                        Some((estimate - measured).abs() / measured)
                    })
                    .collect()
            })
            .collect()
    }

    /// The map's relative frequency uncertainty at `pose_deg`, per mode: the largest error
    /// among the corners of the grid cell holding the pose (the nearest cell outside the
    /// grid), each corner's being its leave-one-out error and twice its fit's relative
    /// standard error added in quadrature; `None` where no corner can tell.
    pub fn uncertainty_at(&self, pose_deg: &[f64]) -> Vec<Option<f64>> {
        let loo = self.leave_one_out();
        let axes = &self.meta.axes_deg;
        // Each axis's two bracketing indices (one on an axis of one angle).
        let brackets: Vec<[usize; 2]> = axes
            .iter()
            .zip(pose_deg)
            .map(|(axis, &v)| {
                // Axes are never empty (the map's check).
                let hi = axis
                    .partition_point(|&a| a < v)
                    .max(1)
                    .min(axis.len().saturating_sub(1));
                [hi.saturating_sub(1), hi]
            })
            .collect();
        let strides: Vec<usize> = (0..axes.len())
            .map(|j| axes[j + 1..].iter().map(Vec::len).product())
            .collect();
        let mut worst: Vec<Option<f64>> = vec![None; self.meta.modes];
        for corner in 0..(1usize << axes.len()) {
            let index: usize = brackets
                .iter()
                .zip(&strides)
                .enumerate()
                .map(|(j, (b, s))| b[(corner >> j) & 1] * s)
                .sum();
            for (k, (w, e)) in worst.iter_mut().zip(&loo[index]).enumerate() {
                if let Some(e) = e {
                    let fit = self.nodes[index][k]
                        .map_or(0.0, |m| 2.0 * fit_error(&m, self.meta.window_s));
                    let e = e.hypot(fit);
                    *w = Some(w.map_or(e, |w: f64| w.max(e)));
                }
            }
        }
        worst
    }
}

/// A node's frequency as fitted: its relative standard error, by the Cramér–Rao bound for a
/// sinusoid in white noise seen for `T` seconds with a spectral peak `snr` over the floor,
/// σ_f = √(12 / snr) / (2π T); `T` is the window, or the mode's decay time 1/(ζω) where that
/// is shorter (a damped mode is heard for less than the window).
pub(crate) fn fit_error(mode: &crate::analysis::Mode, window_s: f64) -> f64 {
    let omega = std::f64::consts::TAU * mode.freq_hz;
    let heard_s = match mode.damping {
        Some(zeta) if zeta > 0.0 => window_s.min(1.0 / (zeta * omega)),
        _ => window_s,
    };
    let snr = 10f64.powf(mode.snr_db / 10.0).max(1.0);
    let sd_hz = (12.0 / snr).sqrt() / (std::f64::consts::TAU * heard_s.max(1e-3));
    sd_hz / mode.freq_hz.max(1e-9)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;
    use crate::analysis::Mode;
    use crate::map::Meta;

    fn map_of(f: impl Fn(f64, f64) -> f64) -> FrequencyMap {
        let axes = vec![vec![0.0, 30.0, 60.0, 90.0], vec![0.0, 30.0, 60.0, 90.0]];
        let nodes = grid_points(&axes)
            .iter()
            .map(|p| {
                vec![Some(Mode {
                    freq_hz: f(p[0], p[1]),
                    damping: Some(0.02),
                    amplitude: 1.0,
                    snr_db: 40.0,
                })]
            })
            .collect();
        FrequencyMap::new(Meta::for_test(axes, 1), nodes).unwrap()
    }

    #[test]
    fn a_nodes_fit_is_less_sure_with_less_snr_and_more_damping() {
        let mode = |snr_db, zeta| Mode {
            freq_hz: 2.0,
            damping: Some(zeta),
            amplitude: 1.0,
            snr_db,
        };
        // 40 dB over 4 s at 2 Hz: σ_f = √(12e-4) / (2π · 4) = 1.4 mHz, 0.07 %.
        let e = fit_error(&mode(40.0, 0.001), 4.0);
        assert!((e - 12e-4f64.sqrt() / (std::f64::consts::TAU * 4.0) / 2.0).abs() < 1e-12);
        assert!(fit_error(&mode(20.0, 0.001), 4.0) > 9.0 * e);
        // ζ = 0.1 at 2 Hz decays in 0.8 s: heard for a fifth of the window.
        assert!((fit_error(&mode(40.0, 0.1), 4.0) / e - 4.0 / 0.7957).abs() < 0.01);
    }

    #[test]
    fn a_field_the_interpolation_follows_is_sure_and_a_bump_is_not() {
        let flat = map_of(|a, b| 2.0 + 0.01 * a + 0.005 * b);
        let u = flat.uncertainty_at(&[45.0, 45.0])[0].unwrap();
        // Only the nodes' fit error is left (40 dB, ζ = 0.02 at 2–3.5 Hz: under 0.5 %).
        assert!(u < 5e-3, "{u}");
        // One node 20 % off the plane: its cell and its neighbours' are unsure, far cells not.
        let bump = map_of(|a, b| {
            let base = 2.0 + 0.01 * a + 0.005 * b;
            if a == 30.0 && b == 30.0 {
                1.2 * base
            } else {
                base
            }
        });
        let near = bump.uncertainty_at(&[40.0, 40.0])[0].unwrap();
        let far = bump.uncertainty_at(&[85.0, 85.0])[0].unwrap();
        assert!(near > 0.1, "{near}");
        assert!(far < near, "{far} vs {near}");
        // Outside the grid: the nearest cell's.
        assert_eq!(
            bump.uncertainty_at(&[100.0, 100.0]),
            bump.uncertainty_at(&[80.0, 80.0])
        );
    }
}
