//! What a heatmap colours, sampled on a grid of cells: the interpolated map (the reading
//! moves are shaped from) for frequency, damping and uncertainty, each node's own value for
//! SNR (the map does not interpolate it), and while a survey runs the nodes it has measured.
//! The workbench's map pane samples two per character cell, one above the other (drawn as
//! `▀`), and caches them: they only change with the map, the layer, the mode and the pane's
//! size. The report's heatmaps sample the same values on their pixels, so that both show one
//! reading of the map.

use crate::analysis::Mode;
use crate::map::FrequencyMap;

/// What the heatmap shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Layer {
    Frequency,
    Damping,
    Snr,
    Uncertainty,
}

impl Layer {
    const ALL: [Layer; 4] = [
        Layer::Frequency,
        Layer::Damping,
        Layer::Snr,
        Layer::Uncertainty,
    ];

    /// The next layer (`v`), skipping uncertainty where the map cannot tell one.
    pub fn next(self, has_uncertainty: bool) -> Layer {
        let at = Self::ALL.iter().position(|&l| l == self).unwrap_or(0);
        let next = Self::ALL.get(at + 1).copied().unwrap_or(Self::ALL[0]);
        if next == Layer::Uncertainty && !has_uncertainty {
            next.next(has_uncertainty)
        } else {
            next
        }
    }

    /// The title's words for mode `k` (0-based).
    pub fn title(self, k: usize) -> String {
        let k = k + 1;
        match self {
            Layer::Frequency => format!("mode {k} frequency (Hz)"),
            Layer::Damping => format!("mode {k} damping ζ"),
            Layer::Snr => format!("mode {k} SNR (dB, per node)"),
            Layer::Uncertainty => format!("mode {k} uncertainty (%)"),
        }
    }

    /// A value as the colour bar and the cells label it.
    pub fn label(self, v: f64) -> String {
        match self {
            Layer::Frequency => format!("{v:.2}"),
            Layer::Damping => format!("{v:.3}"),
            Layer::Snr => format!("{v:.0}"),
            Layer::Uncertainty => format!("{v:.1}"),
        }
    }

    /// What one node measured for this layer (uncertainty needs the map).
    fn of_mode(self, m: &Mode) -> Option<f64> {
        match self {
            Layer::Frequency => Some(m.freq_hz),
            Layer::Damping => m.damping,
            Layer::Snr => Some(m.snr_db),
            Layer::Uncertainty => None,
        }
    }
}

/// Where the values come from.
#[derive(Debug, Clone, Copy)]
pub enum Source<'a> {
    /// A whole map.
    Map(&'a FrequencyMap),
    /// The nodes a survey running has measured (row-major, `None`: not reached yet).
    Survey(&'a [Option<Vec<Mode>>]),
}

/// The joint-space rectangle the pane spans and how it falls on `cols` × `rows` cells: the
/// first and last grid nodes on the edges, so that nodes and poses land on exact cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub lo: [f64; 2],
    pub hi: [f64; 2],
    pub cols: usize,
    pub rows: usize,
}

impl Frame {
    pub fn of(axes: [&[f64]; 2], cols: usize, rows: usize) -> Frame {
        let ends = |a: &[f64]| {
            (
                a.first().copied().unwrap_or(0.0),
                a.last().copied().unwrap_or(0.0),
            )
        };
        let ((lo0, hi0), (lo1, hi1)) = (ends(axes[0]), ends(axes[1]));
        Frame {
            lo: [lo0, lo1],
            hi: [hi0, hi1],
            cols,
            rows,
        }
    }

    /// Samples down the pane: two per row.
    fn subrows(&self) -> usize {
        2 * self.rows
    }

    /// Joint 1 at column `c`.
    pub fn q1(&self, c: usize) -> f64 {
        lerp(self.lo[0], self.hi[0], c, self.cols)
    }

    /// Joint 2 at sub-row `s` (0: the top, the highest angle).
    pub fn q2(&self, s: usize) -> f64 {
        lerp(self.hi[1], self.lo[1], s, self.subrows())
    }

    /// The cell (column, sub-row) of a pose, if it lies within the pane's span (half a cell
    /// of slack for rounding).
    pub fn cell_of(&self, pose: &[f64]) -> Option<(usize, usize)> {
        let (&q1, &q2) = (pose.first()?, pose.get(1)?);
        let c = place(q1, self.lo[0], self.hi[0], self.cols)?;
        let s = place(
            self.hi[1] - q2 + self.lo[1],
            self.lo[1],
            self.hi[1],
            self.subrows(),
        )?;
        Some((c, s))
    }
}

/// The value at step `i` of `n` from `a` to `b` (the middle when there is one step).
fn lerp(a: f64, b: f64, i: usize, n: usize) -> f64 {
    if n <= 1 {
        return 0.5 * (a + b);
    }
    a + (b - a) * i as f64 / (n - 1) as f64
}

/// The step of `n` from `lo` to `hi` nearest `v`, if `v` lies within half a step of the span.
fn place(v: f64, lo: f64, hi: f64, n: usize) -> Option<usize> {
    if n == 0 || !v.is_finite() {
        return None;
    }
    if n == 1 || hi <= lo {
        return ((v - 0.5 * (lo + hi)).abs() <= (hi - lo).abs().max(1e-9)).then_some(0);
    }
    let x = (v - lo) / (hi - lo) * (n - 1) as f64;
    (x > -0.5 && x < n as f64 - 0.5).then(|| (x.round().max(0.0) as usize).min(n - 1))
}

/// The index of the axis value nearest `v`.
pub fn nearest(axis: &[f64], v: f64) -> usize {
    axis.iter()
        .enumerate()
        .min_by(|x, y| (x.1 - v).abs().total_cmp(&(y.1 - v).abs()))
        .map_or(0, |x| x.0)
}

/// Every sample's value, row-major from the top-left (`cols` × 2·`rows`), `None` where there
/// is none (a mode missing around it, a node not measured yet).
pub fn sample(
    source: Source<'_>,
    axes: [&[f64]; 2],
    frame: &Frame,
    layer: Layer,
    mode: usize,
) -> Vec<Option<f64>> {
    let mut out = Vec::with_capacity(frame.cols * frame.subrows());
    for s in 0..frame.subrows() {
        for c in 0..frame.cols {
            let pose = [frame.q1(c), frame.q2(s)];
            out.push(value_at(source, axes, &pose, layer, mode));
        }
    }
    out
}

/// The layer's value at `pose`.
pub fn value_at(
    source: Source<'_>,
    axes: [&[f64]; 2],
    pose: &[f64; 2],
    layer: Layer,
    mode: usize,
) -> Option<f64> {
    let node = nearest(axes[0], pose[0]) * axes[1].len() + nearest(axes[1], pose[1]);
    match (source, layer) {
        (Source::Map(map), Layer::Frequency) => map.freq_at(mode, pose),
        (Source::Map(map), Layer::Damping) => map.at(pose, None).ok()?.get(mode).copied()??.damping,
        (Source::Map(map), Layer::Uncertainty) => {
            Some(100.0 * map.uncertainty_at(pose).get(mode).copied()??)
        }
        (Source::Map(map), Layer::Snr) => layer.of_mode(map.node(node).get(mode)?.as_ref()?),
        (Source::Survey(found), _) => layer.of_mode(found.get(node)?.as_ref()?.get(mode)?),
    }
}

/// The lowest and highest of `values`, if any.
pub fn range(values: &[Option<f64>]) -> Option<(f64, f64)> {
    values
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold(None, |acc, &v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_land_on_their_cells_and_off_the_span_on_none() {
        let axes: [&[f64]; 2] = [&[0.0, 30.0, 60.0, 90.0], &[0.0, 30.0, 60.0, 90.0]];
        let f = Frame::of(axes, 61, 15);
        // The corners, the grid's own nodes, and A at (45°, 45°) half-way.
        assert_eq!(f.cell_of(&[0.0, 90.0]), Some((0, 0)));
        assert_eq!(f.cell_of(&[90.0, 0.0]), Some((60, 29)));
        assert_eq!(f.cell_of(&[30.0, 60.0]), Some((20, 10)));
        assert_eq!(f.cell_of(&[45.0, 45.0]), Some((30, 15)));
        assert_eq!(f.cell_of(&[-10.0, 45.0]), None);
        assert_eq!(f.cell_of(&[45.0, 95.0]), None);
        assert_eq!(f.cell_of(&[f64::NAN, 45.0]), None);
        // And the samples are taken where the cells say.
        for (c, s) in [(0, 0), (20, 10), (60, 29)] {
            assert_eq!(f.cell_of(&[f.q1(c), f.q2(s)]), Some((c, s)));
        }
    }

    #[test]
    fn a_survey_colours_only_the_nodes_it_has_measured() {
        let axes: [&[f64]; 2] = [&[0.0, 90.0], &[0.0, 90.0]];
        let mode = |f| Mode {
            freq_hz: f,
            damping: Some(0.02),
            amplitude: 1.0,
            snr_db: 30.0,
        };
        // Node (0°, 0°) and (0°, 90°) measured, joint 1 at 90° not reached.
        let found = vec![Some(vec![mode(1.5)]), Some(vec![mode(2.5)]), None, None];
        let f = Frame::of(axes, 4, 2);
        let v = sample(Source::Survey(&found), axes, &f, Layer::Frequency, 0);
        // Top row (joint 2 high): 2.5 on the left half, nothing on the right.
        assert_eq!(&v[..4], &[Some(2.5), Some(2.5), None, None]);
        assert_eq!(&v[12..], &[Some(1.5), Some(1.5), None, None]);
        assert_eq!(range(&v), Some((1.5, 2.5)));
    }

    #[test]
    fn layers_cycle_and_skip_uncertainty_where_there_is_none() {
        assert_eq!(Layer::Frequency.next(true), Layer::Damping);
        assert_eq!(Layer::Snr.next(true), Layer::Uncertainty);
        assert_eq!(Layer::Snr.next(false), Layer::Frequency);
        assert_eq!(Layer::Uncertainty.next(true), Layer::Frequency);
    }
}
