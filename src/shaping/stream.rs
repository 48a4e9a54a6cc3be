//! A streaming shaper for commands sampled at a fixed rate, as the worker sends them.
#![allow(
    clippy::indexing_slicing,
    reason = "a ring buffer: every index is masked by its power-of-two length"
)]

use super::{Shaper, ShaperError};

/// Longest delay a streaming shaper holds, in samples: its history is a power of two above
/// this (8 MiB a joint at most). 30 s of shaper at 10 kHz is 300 000 samples.
pub const MAX_DELAY_SAMPLES: usize = 1 << 19;

/// One impulse as a delay of `whole + frac` samples.
#[derive(Debug, Clone, Copy)]
struct Tap {
    whole: usize,
    frac: f64,
    a: f64,
}

/// Shapes a sampled command one sample at a time. Impulse delays that fall between samples are
/// read by linear interpolation, so the output equals [`Shaper::apply`] on the linearly
/// interpolated input ([`super::Sampled`]) at every sample time. [`StreamingShaper::push`]
/// never allocates.
#[derive(Debug, Clone)]
pub struct StreamingShaper {
    taps: Vec<Tap>,
    /// Ring buffer of past inputs; its length is a power of two so indexing is a mask.
    history: Vec<f64>,
    mask: usize,
    /// Index of the most recent input.
    head: usize,
    primed: bool,
}

impl StreamingShaper {
    /// A filter for `shaper` at a sample period of `dt` seconds. The delay in samples is
    /// checked before the history is allocated, so that no index can wrap.
    pub fn new(shaper: &Shaper, dt: f64) -> Result<Self, ShaperError> {
        let taps = Self::taps(shaper, dt)?;
        let longest = taps.iter().map(|t| t.whole + 2).max().unwrap_or(2);
        let size = longest.next_power_of_two();
        Ok(Self {
            taps,
            history: vec![0.0; size],
            mask: size - 1,
            head: 0,
            primed: false,
        })
    }

    /// Shapes from the next sample on with `shaper` instead, keeping the past inputs: a
    /// time-varying shaper (a trajectory's chain follows the map along its path). The history
    /// grows where the new chain reaches further back, its oldest input standing for what came
    /// before it.
    pub fn retune(&mut self, shaper: &Shaper, dt: f64) -> Result<(), ShaperError> {
        let taps = Self::taps(shaper, dt)?;
        let longest = taps.iter().map(|t| t.whole + 2).max().unwrap_or(2);
        if longest > self.history.len() {
            let size = longest.next_power_of_two();
            let old = self.history.len();
            let oldest = self.history[self.head.wrapping_sub(old - 1) & self.mask];
            let mut history = vec![oldest; size];
            for back in 0..old {
                history[(old - 1 - back) & (size - 1)] =
                    self.history[self.head.wrapping_sub(back) & self.mask];
            }
            self.history = history;
            self.mask = size - 1;
            self.head = old - 1;
        }
        self.taps = taps;
        Ok(())
    }

    /// The taps of `shaper` at a sample period of `dt`, its delay checked first.
    fn taps(shaper: &Shaper, dt: f64) -> Result<Vec<Tap>, ShaperError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ShaperError::BadSamplePeriod(dt));
        }
        let samples = shaper.duration() / dt;
        if samples.is_nan() || samples > MAX_DELAY_SAMPLES as f64 {
            return Err(ShaperError::TooManySamples {
                duration_s: shaper.duration(),
                dt_s: dt,
                samples,
            });
        }
        let taps: Vec<Tap> = shaper
            .impulses()
            .iter()
            .map(|i| {
                let delay = i.t / dt;
                // A delay a hair below an integer is that integer (3.9999999999 → 4).
                let nearest = delay.round();
                let delay = if (delay - nearest).abs() < 1e-9 {
                    nearest
                } else {
                    delay
                };
                Tap {
                    whole: delay.floor() as usize,
                    frac: delay - delay.floor(),
                    a: i.a,
                }
            })
            .collect();
        Ok(taps)
    }

    /// The number of samples by which the output lags: the shaper's duration, rounded up.
    pub fn latency_samples(&self) -> usize {
        self.taps
            .iter()
            .map(|t| t.whole + usize::from(t.frac > 0.0))
            .max()
            .unwrap_or(0)
    }

    /// Forgets the past: the command is taken to have rested at `value` forever.
    pub fn reset(&mut self, value: f64) {
        self.history.fill(value);
        self.primed = true;
    }

    /// Feeds the next input sample and returns the shaped output for the same instant. The
    /// first sample (after construction) also fills the history, as [`Self::reset`] does.
    pub fn push(&mut self, x: f64) -> f64 {
        if !self.primed {
            self.reset(x);
        }
        self.head = (self.head + 1) & self.mask;
        self.history[self.head] = x;
        let mut y = 0.0;
        for tap in &self.taps {
            let newer = self.history[self.head.wrapping_sub(tap.whole) & self.mask];
            let older = self.history[self.head.wrapping_sub(tap.whole + 1) & self.mask];
            y += tap.a * (newer + tap.frac * (older - newer));
        }
        y
    }
}
