//! Exact application of a shaper to a continuous reference: `v(t) = Σ aᵢ r(t − tᵢ)`.
#![allow(
    clippy::indexing_slicing,
    reason = "interpolation on a sampled signal: the index is clamped to the samples' range first"
)]

use super::Shaper;

/// A command as a function of time. Before it starts it holds its initial value, after it ends
/// its final value.
pub trait Reference {
    fn value(&self, t: f64) -> f64;
}

/// A step from `from` to `to` at `t0` (the paper's step command: "go at full speed").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub t0: f64,
    pub from: f64,
    pub to: f64,
}

impl Reference for Step {
    fn value(&self, t: f64) -> f64 {
        if t < self.t0 { self.from } else { self.to }
    }
}

/// A move from `from` to `to` starting at `t0` with a trapezoidal velocity profile limited to
/// `v_max` and `a_max` (a triangle when the move is too short to reach `v_max`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    pub t0: f64,
    pub from: f64,
    pub to: f64,
    pub v_max: f64,
    pub a_max: f64,
}

impl Trapezoid {
    /// (time spent accelerating, time at cruise, peak velocity) for this move.
    pub fn phases(&self) -> (f64, f64, f64) {
        let distance = (self.to - self.from).abs();
        let (v, a) = (self.v_max.abs(), self.a_max.abs());
        if distance == 0.0 || v == 0.0 || a == 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let t_acc = v / a;
        if a * t_acc * t_acc >= distance {
            let t_acc = (distance / a).sqrt();
            (t_acc, 0.0, a * t_acc)
        } else {
            (t_acc, (distance - a * t_acc * t_acc) / v, v)
        }
    }

    /// Time from `t0` to arrival.
    pub fn duration(&self) -> f64 {
        let (t_acc, t_cruise, _) = self.phases();
        2.0 * t_acc + t_cruise
    }
}

impl Reference for Trapezoid {
    fn value(&self, t: f64) -> f64 {
        let (t_acc, t_cruise, v_peak) = self.phases();
        let sign = (self.to - self.from).signum();
        let a = if t_acc > 0.0 { v_peak / t_acc } else { 0.0 };
        let tau = t - self.t0;
        let travelled = if tau <= 0.0 {
            0.0
        } else if tau < t_acc {
            0.5 * a * tau * tau
        } else if tau < t_acc + t_cruise {
            0.5 * a * t_acc * t_acc + v_peak * (tau - t_acc)
        } else if tau < 2.0 * t_acc + t_cruise {
            let rest = 2.0 * t_acc + t_cruise - tau;
            (self.to - self.from).abs() - 0.5 * a * rest * rest
        } else {
            return self.to;
        };
        self.from + sign * travelled
    }
}

/// A trajectory sampled every `dt` seconds from `t0`, linearly interpolated between samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Sampled {
    pub t0: f64,
    pub dt: f64,
    pub values: Vec<f64>,
}

impl Reference for Sampled {
    fn value(&self, t: f64) -> f64 {
        let (Some(first), Some(last)) = (self.values.first(), self.values.last()) else {
            return 0.0;
        };
        let x = (t - self.t0) / self.dt;
        // Before the start (or a NaN time): the initial value.
        if x.is_nan() || x <= 0.0 {
            return *first;
        }
        let i = x.floor() as usize;
        if i + 1 >= self.values.len() {
            return *last;
        }
        let frac = x - i as f64;
        self.values[i] + frac * (self.values[i + 1] - self.values[i])
    }
}

impl Shaper {
    /// The shaped command at time `t`: `Σ aᵢ r(t − tᵢ)`.
    pub fn apply(&self, reference: &impl Reference, t: f64) -> f64 {
        self.impulses()
            .iter()
            .map(|i| i.a * reference.value(t - i.t))
            .sum()
    }
}
