//! How sure the map is between its nodes: each node's leave-one-out error (the map read at the
//! node's pose without that node, against what the node measured), and at any pose the largest
//! such error among the corners of the grid cell it lies in. A smooth field the interpolation
//! follows scores near zero; a node the others do not predict (a fold in the field, a poor
//! peak) scores high, and so do the poses around it.
#![allow(
    clippy::indexing_slicing,
    reason = "per node and mode: lengths the map's check fixed on build"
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

    /// The map's relative frequency uncertainty at `pose_deg`, per mode: the largest
    /// leave-one-out error among the corners of the grid cell holding the pose (the nearest
    /// cell outside the grid); `None` where no corner can tell.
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
            for (w, e) in worst.iter_mut().zip(&loo[index]) {
                if let Some(e) = e {
                    *w = Some(w.map_or(*e, |w: f64| w.max(*e)));
                }
            }
        }
        worst
    }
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
    fn a_field_the_interpolation_follows_is_sure_and_a_bump_is_not() {
        let flat = map_of(|a, b| 2.0 + 0.01 * a + 0.005 * b);
        let u = flat.uncertainty_at(&[45.0, 45.0])[0].unwrap();
        assert!(u < 1e-6, "{u}");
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
