//! Putting a device's sample clock on the session clock.
//!
//! The device stamps each sample with its own counter (offset from ours, running a little fast
//! or slow); we only know when each sample *arrived*, which is its true time plus a transport
//! delay that is never negative but jitters (USB frames, the OS scheduler, how often `poll` is
//! called). A least-squares fit through all arrivals would be biased by the mean delay and
//! shaken by its jitter; instead the fit runs through the *earliest* arrival of each one-second
//! block of device time (the lower envelope), which sits within a few µs of the minimum delay.

use std::collections::VecDeque;

/// Extends a wrapping 32-bit microsecond counter to 64 bits.
#[derive(Debug, Clone, Default)]
pub(crate) struct Unwrapper {
    last: Option<u64>,
}

/// What the unwrapper made of a counter value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Unwrapped {
    /// Device time, µs since the device's counter started (modulo nothing).
    Time(u64),
    /// Not after the previous sample but close behind it: a repeated or reordered line.
    Stale,
    /// Far behind the previous sample: the device restarted; the counter is taken afresh.
    Restarted(u64),
}

/// How far back a counter may step and still be called a stale sample rather than a restart, µs.
const STALE_STEP_US: u32 = 1_000_000;
/// The longest forward step taken as the same run of the device, µs; a longer one (no sample
/// for 10 s, or a reboot that the wrap makes look like a step forward) is a restart.
const MAX_STEP_US: u32 = 10_000_000;

impl Unwrapper {
    /// What `raw` would be, without taking it.
    pub(crate) fn classify(&self, raw: u32) -> Unwrapped {
        let Some(last) = self.last else {
            return Unwrapped::Time(u64::from(raw));
        };
        // Modular arithmetic: a forward step across the wrap is as short as any other.
        let step = raw.wrapping_sub(last as u32);
        if step != 0 && step <= MAX_STEP_US {
            Unwrapped::Time(last + u64::from(step))
        } else if step == 0 || step.wrapping_neg() <= STALE_STEP_US {
            Unwrapped::Stale
        } else {
            // The extended time keeps increasing across a restart (into the next lap of the
            // counter, so that its low 32 bits stay the raw value); the aligner starts over.
            Unwrapped::Restarted((((last >> 32) + 1) << 32) | u64::from(raw))
        }
    }

    pub fn unwrap(&mut self, raw: u32) -> Unwrapped {
        let what = self.classify(raw);
        if let Unwrapped::Time(now) | Unwrapped::Restarted(now) = what {
            self.last = Some(now);
        }
        what
    }
}

/// Device time blocks over which the earliest arrival is taken, s.
const BLOCK_S: f64 = 1.0;
/// Blocks the fit spans: long enough to pin the drift to ~1 ppm, short enough to follow a
/// crystal warming up.
const WINDOW_BLOCKS: usize = 30;

/// How far a block's earliest arrival may sit above the fitted line before the block is taken
/// for a burst and left out of the fit, s (USB frames and the scheduler jitter by ~1 ms).
const BURST_S: f64 = 2e-3;

/// lead = offset + drift·(device − pivot).
#[derive(Debug, Clone, Copy)]
struct Line {
    pivot_s: f64,
    offset_s: f64,
    drift: f64,
}

impl Line {
    fn at(self, device_s: f64) -> f64 {
        self.offset_s + self.drift * (device_s - self.pivot_s)
    }
}

/// Least squares of lead against device time.
fn fit_line(points: &[Envelope]) -> Line {
    let n = points.len() as f64;
    let mean_d = points.iter().map(|e| e.device_s).sum::<f64>() / n;
    let mean_l = points.iter().map(|e| e.lead_s).sum::<f64>() / n;
    let (mut sdd, mut sdl) = (0.0, 0.0);
    for e in points {
        sdd += (e.device_s - mean_d).powi(2);
        sdl += (e.device_s - mean_d) * (e.lead_s - mean_l);
    }
    Line {
        pivot_s: mean_d,
        offset_s: mean_l,
        drift: if sdd > 0.0 { sdl / sdd } else { 0.0 },
    }
}

/// The earliest arrival in one block: device time and (host − device) at that sample.
#[derive(Debug, Clone, Copy)]
struct Envelope {
    block: i64,
    device_s: f64,
    lead_s: f64,
    /// Samples in the block.
    count: u32,
}

/// Maps device seconds to session seconds: host = device + offset + drift·(device − pivot).
#[derive(Debug, Clone, Default)]
pub(crate) struct Aligner {
    closed: VecDeque<Envelope>,
    open: Option<Envelope>,
    pivot_s: f64,
    offset_s: f64,
    drift: f64,
    /// Whether the fit runs through two full blocks yet.
    fitted: bool,
    last_out: Option<f64>,
}

impl Aligner {
    /// Registers a sample's device time and the host time it arrived at.
    pub(crate) fn observe(&mut self, device_s: f64, arrival_s: f64) {
        let block = (device_s / BLOCK_S).floor() as i64;
        let point = Envelope {
            block,
            device_s,
            lead_s: arrival_s - device_s,
            count: 1,
        };
        match &mut self.open {
            Some(open) if open.block == block => {
                if point.lead_s < open.lead_s {
                    *open = Envelope {
                        count: open.count,
                        ..point
                    };
                }
                open.count += 1;
            }
            Some(open) => {
                self.closed.push_back(*open);
                if self.closed.len() > WINDOW_BLOCKS {
                    self.closed.pop_front();
                }
                self.open = Some(point);
                self.refit();
            }
            None => self.open = Some(point),
        }
        if !self.fitted {
            // No drift estimate yet: the lowest lead seen so far.
            let lowest = self.closed.iter().chain(&self.open).map(|e| e.lead_s);
            self.offset_s = lowest.fold(f64::INFINITY, f64::min);
            self.pivot_s = device_s;
            self.drift = 0.0;
        }
    }

    /// Session time of a device time, by the fit so far. Outputs never decrease, even as the
    /// fit moves.
    pub fn time(&mut self, device_s: f64) -> f64 {
        let t = device_s + self.offset_s + self.drift * (device_s - self.pivot_s);
        let t = self.last_out.map_or(t, |last| t.max(last));
        self.last_out = Some(t);
        t
    }

    /// Least squares of lead against device time through the closed blocks' envelopes. A
    /// block with less than half the samples of the fullest (the stream's first, partial
    /// block; a stall) has a poorer minimum and is left out. So is a block whose earliest
    /// arrival still sits well above the line through the others: every sample in it waited
    /// (a burst after a stall, a backlog), and delays are never negative, so the lowest
    /// line is the true one.
    fn refit(&mut self) {
        let fullest = self.closed.iter().map(|e| e.count).max().unwrap_or(0);
        let mut used: Vec<Envelope> = self
            .closed
            .iter()
            .filter(|e| 2 * e.count >= fullest)
            .copied()
            .collect();
        let mut fit = None;
        while used.len() >= 2 {
            let line = fit_line(&used);
            let above = |e: &Envelope| e.lead_s - line.at(e.device_s) > BURST_S;
            fit = Some(line);
            let worst = used
                .iter()
                .enumerate()
                .filter(|(_, e)| above(e))
                .max_by(|a, b| {
                    (a.1.lead_s - line.at(a.1.device_s))
                        .total_cmp(&(b.1.lead_s - line.at(b.1.device_s)))
                })
                .map(|(i, _)| i);
            match worst {
                // One at a time: a burst pulls the line up towards itself.
                Some(i) if used.len() > 2 => {
                    used.remove(i);
                }
                _ => break,
            }
        }
        let Some(line) = fit else {
            return;
        };
        self.fitted = true;
        self.pivot_s = line.pivot_s;
        self.offset_s = line.offset_s;
        self.drift = line.drift;
    }

    /// Host clock rate relative to the device's, minus one (ppm × 1e-6).
    #[cfg(test)]
    pub fn drift(&self) -> f64 {
        self.drift
    }

    /// Forgets the fit (the device restarted, its FIFO was reset); session time still never
    /// runs backwards.
    pub(crate) fn restart(&mut self) {
        let floor = self.last_out;
        *self = Self::default();
        self.last_out = floor;
    }
}

/// A device's timestamped stream on the session clock, with its losses counted.
#[derive(Debug, Clone)]
pub(crate) struct DeviceClock {
    unwrapper: Unwrapper,
    aligner: Aligner,
    period_us: f64,
    last_us: Option<u64>,
    dropped: u64,
    stale: u64,
    restarts: u64,
}

impl DeviceClock {
    pub fn new(rate_hz: f64) -> Self {
        Self {
            unwrapper: Unwrapper::default(),
            aligner: Aligner::default(),
            period_us: 1e6 / rate_hz,
            last_us: None,
            dropped: 0,
            stale: 0,
            restarts: 0,
        }
    }

    /// Registers a sample stamped `raw_us` that arrived at `arrival_s`: returns its device
    /// time, s, for [`time`](Self::time), or `None` for a stale (repeated or out-of-order)
    /// stamp, which the caller drops. Samples that arrived together should all be observed
    /// before they are timed: the last of them carries the least delay.
    pub(crate) fn observe(&mut self, raw_us: u32, arrival_s: f64) -> Option<f64> {
        let now_us = match self.unwrapper.unwrap(raw_us) {
            Unwrapped::Time(us) => us,
            Unwrapped::Stale => {
                self.stale += 1;
                return None;
            }
            Unwrapped::Restarted(us) => {
                // The old offset means nothing now; nor does the gap to the old stamps.
                self.aligner.restart();
                self.restarts += 1;
                self.last_us = None;
                us
            }
        };
        if let Some(last) = self.last_us {
            let periods = (now_us - last) as f64 / self.period_us;
            if periods > 1.5 {
                self.dropped += periods.round() as u64 - 1;
            }
        }
        self.last_us = Some(now_us);
        let device_s = now_us as f64 * 1e-6;
        self.aligner.observe(device_s, arrival_s);
        Some(device_s)
    }

    /// Session time of an observed device time.
    pub fn time(&mut self, device_s: f64) -> f64 {
        self.aligner.time(device_s)
    }

    /// [`observe`](Self::observe), then [`time`](Self::time).
    #[cfg(test)]
    pub fn map(&mut self, raw_us: u32, arrival_s: f64) -> Option<f64> {
        let device_s = self.observe(raw_us, arrival_s)?;
        Some(self.time(device_s))
    }

    /// Whether a sample stamped `raw_us` would start a new fit (the device restarted).
    pub(crate) fn starts_over(&self, raw_us: u32) -> bool {
        matches!(self.unwrapper.classify(raw_us), Unwrapped::Restarted(_))
    }

    /// Samples missing from gaps in the device's stamps.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Stamps that repeated or went back (dropped).
    pub fn stale(&self) -> u64 {
        self.stale
    }

    #[cfg(test)]
    pub fn drift(&self) -> f64 {
        self.aligner.drift()
    }
}

/// The samples missing between one at `last` and the next at `next` (device time, s, and
/// value), on the grid of `period_s`: linear between the two, as the CSV path bridges a gap.
/// None for a step under 1.5 periods, or a gap of more than `max` samples (a stall, not lost
/// lines).
pub(crate) fn fill_gap(
    last: (f64, [f64; 3]),
    next: (f64, [f64; 3]),
    period_s: f64,
    max: usize,
) -> Vec<(f64, [f64; 3])> {
    let missing = ((next.0 - last.0) / period_s).round() - 1.0;
    if !(missing >= 1.0 && missing <= max as f64) {
        return Vec::new();
    }
    let missing = missing as usize;
    let step = (next.0 - last.0) / (missing + 1) as f64;
    (1..=missing)
        .map(|k| {
            let frac = k as f64 / (missing + 1) as f64;
            let mut value = last.1;
            for (v, to) in value.iter_mut().zip(next.1) {
                *v = crate::recording::csv::lerp(*v, to, frac);
            }
            (last.0 + k as f64 * step, value)
        })
        .collect()
}

/// How long the lowest lead must hold (within [`BURST_S`]) before a fresh stream is live, s:
/// a backlog drains as a run of ever-lower leads, a live stream's lowest lead holds still.
const LIVE_AFTER_S: f64 = 0.3;
/// The longest a fresh stream is held, s: one that never settles goes live anyway (well before
/// the rig gives up on a first reading).
const HOLD_MAX_S: f64 = 1.5;

/// What the gate made of a fresh stream's samples once it went live.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Released<T> {
    /// Samples taken after the port was opened, oldest first, with their arrivals.
    pub kept: Vec<(u32, f64, T)>,
    /// Samples the device took before the port was opened (queued in the bridge or the port).
    pub stale: u64,
}

/// Holds a fresh stream until it runs live, then lets through only what the device sampled
/// after the port was opened. A bridge that was streaming before (or a port that queued its
/// lines) delivers them as a burst on open: their device stamps are seconds old, their
/// arrivals all now. Once the stream is live its lowest lead (arrival − device time) is the
/// transport delay, and a held sample is stale when its device time plus that delay falls
/// before the open.
#[derive(Debug, Clone)]
pub(crate) struct Gate<T> {
    open_s: f64,
    unwrapper: Unwrapper,
    held: Vec<(u32, f64, f64, T)>,
    lowest_lead_s: f64,
    lowered_at_s: f64,
    first_arrival_s: Option<f64>,
    live: bool,
}

impl<T> Gate<T> {
    /// A gate for a port opened at session time `open_s`.
    pub fn new(open_s: f64) -> Self {
        Self {
            open_s,
            unwrapper: Unwrapper::default(),
            held: Vec::new(),
            lowest_lead_s: f64::INFINITY,
            lowered_at_s: f64::NEG_INFINITY,
            first_arrival_s: None,
            live: false,
        }
    }

    pub(crate) fn is_live(&self) -> bool {
        self.live
    }

    /// Holds a sample stamped `raw_us` that arrived at `arrival_s`; returns what the gate lets
    /// through when this sample makes the stream live. Call only while not live.
    pub fn hold(&mut self, raw_us: u32, arrival_s: f64, value: T) -> Option<Released<T>> {
        let device_s = match self.unwrapper.unwrap(raw_us) {
            Unwrapped::Time(us) => us as f64 * 1e-6,
            // The clock behind the gate counts these.
            Unwrapped::Stale => f64::NAN,
            Unwrapped::Restarted(us) => {
                // What came before the restart belongs to another run of the device.
                let stale = self.held.len() as u64;
                self.held.clear();
                self.lowest_lead_s = f64::INFINITY;
                self.held.push((raw_us, arrival_s, us as f64 * 1e-6, value));
                self.note_lead(arrival_s, us as f64 * 1e-6);
                return (stale > 0).then(|| self.release_stale_only(stale));
            }
        };
        let first = *self.first_arrival_s.get_or_insert(arrival_s);
        if !device_s.is_nan() {
            self.note_lead(arrival_s, device_s);
        }
        self.held.push((raw_us, arrival_s, device_s, value));
        let settled = arrival_s - self.lowered_at_s >= LIVE_AFTER_S;
        if !(settled || arrival_s - first >= HOLD_MAX_S) {
            return None;
        }
        self.live = true;
        let lead = self.lowest_lead_s;
        let mut stale = 0;
        let mut kept = Vec::with_capacity(self.held.len());
        for (raw, arrival, device_s, value) in self.held.drain(..) {
            // A stale stamp (NaN) goes on to be counted by the clock.
            if device_s + lead < self.open_s {
                stale += 1;
            } else {
                kept.push((raw, arrival, value));
            }
        }
        Some(Released { kept, stale })
    }

    fn note_lead(&mut self, arrival_s: f64, device_s: f64) {
        let lead = arrival_s - device_s;
        if lead < self.lowest_lead_s - BURST_S {
            self.lowered_at_s = arrival_s;
        }
        self.lowest_lead_s = self.lowest_lead_s.min(lead);
    }

    fn release_stale_only(&self, stale: u64) -> Released<T> {
        Released {
            kept: Vec::new(),
            stale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{SeedableRng, rngs::Xoshiro256PlusPlus};
    use rand_distr::{Distribution, Exp};

    #[test]
    fn the_counter_unwraps_and_restarts() {
        let mut u = Unwrapper::default();
        assert_eq!(
            u.unwrap(u32::MAX - 10),
            Unwrapped::Time(u64::from(u32::MAX) - 10)
        );
        assert_eq!(u.unwrap(5), Unwrapped::Time(u64::from(u32::MAX) + 6));
        assert_eq!(u.unwrap(5), Unwrapped::Stale);
        assert_eq!(u.unwrap(u32::MAX - 100), Unwrapped::Stale);
        assert_eq!(u.unwrap(1005), Unwrapped::Time(u64::from(u32::MAX) + 1006));
        // Two seconds back: a reboot, not a reordered line; time goes on increasing after it.
        let Unwrapped::Restarted(after) = u.unwrap(1005u32.wrapping_sub(2_000_000)) else {
            panic!("a step of -2 s is a restart");
        };
        assert!(after > u64::from(u32::MAX) + 1006);
        assert_eq!(
            u.unwrap(1005u32.wrapping_sub(1_990_000)),
            Unwrapped::Time(after + 10_000)
        );
        // A reboot from late in the counter's range to zero looks like a long step forward.
        let mut u = Unwrapper::default();
        u.unwrap(3_000_000_000);
        assert!(matches!(u.unwrap(0), Unwrapped::Restarted(_)));
    }

    /// A 200 Hz device whose clock starts near its wrap, runs 100 ppm slow against ours and
    /// sits 12.345 s behind; arrivals carry 0.8 ms of fixed delay plus exponential jitter
    /// (mean 2 ms), optionally delivered on a grid (USB full-speed frames are 1 ms). Returns
    /// the worst error after the first two seconds, s, against true time + fixed delay.
    fn alignment_error(
        seconds: f64,
        seed: u64,
        grid_s: Option<f64>,
        settle_s: f64,
    ) -> (f64, DeviceClock) {
        let rate = 200.0;
        let offset = 12.345;
        let drift = 100e-6;
        let fixed = 0.8e-3;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let jitter = Exp::new(1.0 / 2e-3).unwrap();
        let mut clock = DeviceClock::new(rate);
        let start_us = u32::MAX - 3_000_000; // wraps 3 s in
        let mut worst: f64 = 0.0;
        for k in 0..(seconds * rate) as u64 {
            let device_s = k as f64 / rate;
            let host_true = offset + device_s * (1.0 + drift);
            let mut arrival = host_true + fixed + jitter.sample(&mut rng);
            if let Some(grid) = grid_s {
                arrival = (arrival / grid).ceil() * grid;
            }
            let raw = start_us.wrapping_add((device_s * 1e6).round() as u32);
            let t = clock.map(raw, arrival).unwrap();
            if device_s > settle_s {
                worst = worst.max((t - (host_true + fixed)).abs());
            }
        }
        (worst, clock)
    }

    #[test]
    fn offset_drift_and_jitter_are_recovered() {
        for seed in 0..3 {
            let (worst, clock) = alignment_error(120.0, seed, None, 3.0);
            eprintln!(
                "seed {seed}: worst alignment error {:.1} µs, drift {:.2} ppm",
                worst * 1e6,
                clock.drift() * 1e6
            );
            // A sample period is 5 ms; the jitter alone is 2 ms mean.
            assert!(worst < 0.1e-3, "worst error {worst} s");
            assert!(
                (clock.drift() - 100e-6).abs() < 2e-6,
                "drift {}",
                clock.drift()
            );
            assert_eq!(clock.dropped(), 0);
        }
    }

    /// Delivery on a grid quantises every arrival, the earliest ones too: the envelope can be
    /// off by up to one grid step, as the device's samples slide past the host's frames.
    #[test]
    fn quantised_delivery_costs_at_most_a_grid_step() {
        for seed in 0..3 {
            let (worst, clock) = alignment_error(120.0, seed, Some(1e-3), 10.0);
            eprintln!(
                "seed {seed}, 1 ms frames: worst alignment error {:.1} µs, drift {:.2} ppm",
                worst * 1e6,
                clock.drift() * 1e6
            );
            assert!(worst < 1e-3, "worst error {worst} s");
            assert!(
                (clock.drift() - 100e-6).abs() < 20e-6,
                "drift {}",
                clock.drift()
            );
        }
    }

    #[test]
    fn gaps_in_the_stamps_count_the_missing_samples() {
        let mut clock = DeviceClock::new(100.0); // 10 ms
        let mut t = u32::MAX - 25_000;
        let mut host = 0.0;
        let mut feed = |clock: &mut DeviceClock, step_us: u32| {
            t = t.wrapping_add(step_us);
            host += f64::from(step_us) * 1e-6;
            clock.map(t, host)
        };
        feed(&mut clock, 0);
        feed(&mut clock, 10_000);
        feed(&mut clock, 14_000); // late but not a gap (1.4 periods)
        assert_eq!(clock.dropped(), 0);
        feed(&mut clock, 30_000); // across the wrap: 2 missing
        assert_eq!(clock.dropped(), 2);
        feed(&mut clock, 20_000); // 1 missing
        assert_eq!(clock.dropped(), 3);
        feed(&mut clock, 10_000);
        feed(&mut clock, 60_500); // 5 missing
        assert_eq!(clock.dropped(), 8);
        // A repeated stamp is stale, not a sample and not a gap.
        assert_eq!(clock.map(t, host + 0.001), None);
        assert_eq!(clock.stale(), 1);
        assert_eq!(clock.dropped(), 8);
    }

    /// A 200 Hz device 3 ms behind on the wire, whose samples before `stall_from` are fine,
    /// then all arrive `late_s` late for `stall_s` (a burst after a stall), then fine again.
    /// Returns the worst timing error over the whole stream after the first 3 s.
    fn error_through_a_stall(stall_from: f64, stall_s: f64, late_s: f64) -> f64 {
        let mut clock = DeviceClock::new(200.0);
        let mut worst: f64 = 0.0;
        for k in 0..(60.0 * 200.0) as u32 {
            let device_s = f64::from(k) / 200.0;
            let host = 5.0 + device_s + 3e-3;
            let stalled = (stall_from..stall_from + stall_s).contains(&device_s);
            // In the stall every sample waits for its end, then they come out together.
            let arrival = if stalled {
                stall_from + stall_s + 5.0 + 3e-3 + late_s
            } else {
                host
            };
            let t = clock.map(k * 5_000, arrival).unwrap();
            if device_s > 3.0 {
                worst = worst.max((t - host).abs());
            }
        }
        worst
    }

    #[test]
    fn a_burst_after_a_stall_does_not_throw_the_fit() {
        let worst = error_through_a_stall(20.0, 2.5, 0.3);
        eprintln!(
            "2.5 s stall then a burst: worst error {:.1} µs",
            worst * 1e6
        );
        // Without the rejection the two late blocks tilt the line by tens of ms.
        assert!(worst < 0.2e-3, "worst error {worst} s");
    }

    /// The gate on a stream whose bridge queued `backlog_s` before the open at session
    /// time 10 s: the queue bursts out at once, then the stream runs live.
    fn through_the_gate(backlog_s: f64) -> (Released<u32>, u64, f64) {
        let open_s = 10.0;
        let delay = 2e-3;
        let mut gate = Gate::new(open_s);
        // The device's clock reads 50 s at the open.
        let device_at_open = 50.0;
        let mut released = None;
        let mut held = 0;
        for k in 0u32.. {
            let device_s = device_at_open - backlog_s + f64::from(k) / 200.0;
            let due = open_s + (device_s - device_at_open) + delay;
            // Queued lines all come out 30 ms after the open.
            let arrival = due.max(open_s + 0.03);
            let raw = (device_s * 1e6).round() as u32;
            held += 1;
            if let Some(r) = gate.hold(raw, arrival, k) {
                released = Some(r);
                break;
            }
            assert!(k < 200 * 20, "the gate never opened");
        }
        let released = released.unwrap();
        let first = released.kept.first().map_or(f64::NAN, |k| k.1);
        (released, held, first)
    }

    #[test]
    fn the_gate_drops_what_was_sampled_before_the_open() {
        for backlog in [0.0, 1.0, 6.0] {
            let (released, held, first_arrival) = through_the_gate(backlog);
            let stale = released.stale;
            eprintln!(
                "backlog {backlog} s: held {held}, stale {stale}, kept {}",
                released.kept.len()
            );
            assert!(stale + released.kept.len() as u64 == held);
            // Every sample taken before the open (device time < 50 s) is gone, no later one.
            let expected = (backlog * 200.0).round() as u64;
            assert!(
                stale.abs_diff(expected) <= 1,
                "stale {stale}, expected {expected}"
            );
            // The samples kept are the ones after those dropped, none missing.
            assert_eq!(u64::from(released.kept[0].2), stale);
            assert!(first_arrival >= 10.0);
            // Live within a fraction of a second of the open.
            assert!(held as f64 - expected as f64 <= 0.5 * 200.0, "held {held}");
        }
    }

    proptest::proptest! {
        #![proptest_config(crate::testing::proptest_cases(256))]
        /// Whatever lines a 200 Hz stream loses, filling its gaps puts every sample back on
        /// the device's grid, as many as the clock counted dropped, each between its
        /// neighbours.
        #[test]
        fn filled_gaps_restore_the_grid(lost in proptest::collection::vec(proptest::bool::weighted(0.1), 2..400)) {
            let period = 0.005;
            let mut clock = DeviceClock::new(200.0);
            let mut out: Vec<(f64, [f64; 3])> = Vec::new();
            let mut last: Option<(f64, [f64; 3])> = None;
            let mut filled = 0u64;
            let value = |k: usize| [k as f64, -(k as f64), 1.0];
            for (k, &lost) in lost.iter().enumerate() {
                // The first is kept (a gap is only known once it ends, so the last may be lost).
                if lost && k > 0 {
                    continue;
                }
                let d = clock.observe((k * 5000) as u32, k as f64 * period).unwrap();
                if let Some(l) = last {
                    let gap = fill_gap(l, (d, value(k)), period, 1000);
                    filled += gap.len() as u64;
                    out.extend(gap);
                }
                last = Some((d, value(k)));
                out.push((d, value(k)));
            }
            proptest::prop_assert_eq!(filled, clock.dropped());
            for (i, (t, v)) in out.iter().enumerate() {
                proptest::prop_assert!((t - i as f64 * period).abs() < 1e-9);
                for (c, want) in value(i).iter().enumerate() {
                    proptest::prop_assert!((v[c] - want).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn session_time_never_runs_back_even_across_a_restart() {
        let mut clock = DeviceClock::new(100.0);
        let mut last = f64::NEG_INFINITY;
        for k in 0..500u32 {
            // Arrivals improve over time, pulling the offset earlier.
            let t = clock
                .map(
                    5_000_000 + k * 10_000,
                    1.0 + f64::from(k) * 0.01 + 0.05 / f64::from(k + 1),
                )
                .unwrap();
            assert!(t >= last);
            last = t;
        }
        // The device reboots: its counter starts near zero again, and the new offset is found.
        let t = clock.map(1_000, 6.5).unwrap();
        assert!(t >= last);
        assert!((t - 6.5).abs() < 1e-9);
        let t2 = clock.map(11_000, 6.51).unwrap();
        assert!((t2 - 6.51).abs() < 1e-9);
        assert_eq!(clock.dropped(), 0);
    }
}
