//! The hardware rig: Dynamixel servos streamed in real time, plus an optional live IMU.
//!
//! Rig time is seconds since the rig's start `Instant` (monotonic). Goals go out on a fixed
//! grid of control ticks, k / rate_hz: each tick is one Sync Write of Goal Position (the last
//! commanded goal, so the Bus Watchdog is fed even while the arm holds) and one Sync Read of
//! Present Position. The lateness of every write behind its tick is kept for
//! [`Rig::control_stats`].

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use super::dynamixel::ServoBus;
use super::dynamixel::control::WATCHDOG_UNIT_MS;
use super::dynamixel::port::{Dxl2Bus, latency_warning};
use super::dynamixel::servos::{OutsideLimits, Servos, watchdog_register};
use super::imu::quiet::{StuckWatch, ringing_and_target, ringing_mps2};
use super::imu::{self, ImuError, ImuReading, ImuSource};
use super::{ControlStats, JointInfo, Rig, RigError, Sample, ServoProblem, check_goal};
use crate::profile::{Profile, TorqueOnExit};

/// The slow approach of `settle_at`, rad/s.
const SETTLE_SPEED_RAD_S: f64 = 30.0 * std::f64::consts::PI / 180.0;
/// The gentle approach takes at least this long, s.
const SETTLE_MIN_RAMP_S: f64 = 1.0;
/// How close the servos must come to the settle pose, rad (two encoder counts or so).
const SETTLE_TOLERANCE_RAD: f64 = 0.2 * std::f64::consts::PI / 180.0;
/// Longest wait for the servos to reach the settle pose, s.
const SETTLE_TIMEOUT_S: f64 = 10.0;
/// Quiet time after arriving before the first look at the IMU (with one; without one there is
/// nothing to measure, and a short pause lets the servos' own settling pass).
const SETTLE_QUIET_NO_IMU_S: f64 = 0.3;
/// With an IMU, the wait goes on until the arm is still: a lightly damped arm left ringing by
/// the move before (a raw step's residual takes tens of seconds to decay) would otherwise
/// start the next move vibrating, and its window would measure both. Still: the IMU's RMS
/// deviation from its mean over the last [`STILL_WINDOW_S`] is within a couple of noise floors
/// of the sensor, measured in the same window ([`imu::quiet`]). The first look is one window
/// after arriving, then every [`STILL_STEP_S`].
pub const STILL_WINDOW_S: f64 = 0.6;
const STILL_STEP_S: f64 = 0.2;
/// Longest wait for stillness, s.
pub const STILL_TIMEOUT_S: f64 = 60.0;
/// A vibration whose RMS over the last window is above this fraction of a window
/// [`STILL_DECAY_LOOKBACK_S`] before is not dying away (a fan, a hunting servo): waiting would
/// not end it, and the arm is measured as it is. A residual decays faster (the simulated arm's
/// to 0.7 in 2 s).
const STILL_DECAY_RATIO: f64 = 0.9;
const STILL_DECAY_LOOKBACK_S: f64 = 2.0;
/// The Bus Watchdog must outlast this many control periods, or it trips between two goals.
const WATCHDOG_MIN_PERIODS: f64 = 3.0;
/// A live IMU must deliver its first reading this soon after the rig opens, s (a bridge that
/// resets when its port opens, as an Arduino does, needs a moment to boot)...
const IMU_FIRST_READING_S: f64 = 2.5;
/// ...and then one at least this often, s, or every so many of its sample periods if longer.
const IMU_SILENCE_S: f64 = 1.0;
const IMU_SILENCE_PERIODS: f64 = 50.0;
/// Sleep until this close to a tick, then yield-spin: `sleep` alone overshoots by up to a
/// scheduler slice.
const SPIN_S: f64 = 0.0006;
/// SCHED_FIFO priority of the streaming thread: above normal work, far below the kernel's own.
const REALTIME_PRIORITY: i32 = 10;

/// Dynamixel servos and an optional IMU, in real time.
pub struct HardwareRig {
    servos: Servos,
    imu: Option<Box<dyn ImuSource>>,
    imu_buf: Vec<ImuReading>,
    /// Session times of the samples filled in for lost ones, oldest first.
    imu_filled: Vec<f64>,
    joints: Vec<JointInfo>,
    port: String,
    start: Instant,
    dt: f64,
    next_tick: u64,
    goal: Vec<f64>,
    measured: Vec<f64>,
    /// The first fault; the rig refuses to stream after it.
    fault: Option<RigError>,
    /// Lateness of each Sync Write behind its tick, s, and the first and last send times.
    lateness: Vec<f64>,
    sends: Option<(f64, f64)>,
    on_exit: TorqueOnExit,
    /// The Bus Watchdog register, and its timeout, s.
    watchdog: u8,
    watchdog_s: f64,
    signal: Arc<AtomicUsize>,
    signal_ids: Vec<signal_hook::SigId>,
    /// Rig time of the last IMU reading (None: none yet).
    imu_heard: Option<f64>,
    /// The goal of the last Sync Write.
    sent_goal: Vec<f64>,
    /// Watches the readings for a stuck sensor (every axis the same, reading after reading).
    stuck: StuckWatch,
    /// The thread last given real-time priority (the one that streams).
    realtime_thread: Option<std::thread::ThreadId>,
    closed: bool,
}

impl std::fmt::Debug for HardwareRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HardwareRig")
            .field("port", &self.port)
            .field("servos", &self.servos)
            .finish_non_exhaustive()
    }
}

impl HardwareRig {
    /// Opens the profile's servo bus (on `port`, or the profile's `[rig] port`) and IMU, checks
    /// and configures the servos, and holds the arm where it is; a joint outside its limits is
    /// refused.
    pub fn open(profile: &Profile, port: Option<&str>) -> Result<Self, RigError> {
        Self::open_with(profile, port, OutsideLimits::Refuse)
    }

    /// [`open`](Self::open), with a choice for joints that stand outside their limits.
    pub(crate) fn open_with(
        profile: &Profile,
        port: Option<&str>,
        outside: OutsideLimits,
    ) -> Result<Self, RigError> {
        check_watchdog(profile)?;
        let port = port
            .map(str::to_string)
            .or_else(|| profile.rig.port.clone())
            .ok_or_else(|| RigError::NoPort {
                profile: profile.name.clone(),
            })?;
        if !Path::new(&port).exists() {
            return Err(RigError::NoBusDevice { port });
        }
        if let Some(warning) = latency_warning(Path::new(&port)) {
            log::warn!("{warning}");
        }
        let bus = Dxl2Bus::open(&port, profile.rig.baud, profile.rig.timeout_ms)
            .map_err(RigError::Port)?;
        Self::with_bus(profile, Box::new(bus), &port, outside)
    }

    /// The rig on an already open bus (any [`ServoBus`]).
    pub(crate) fn with_bus(
        profile: &Profile,
        bus: Box<dyn ServoBus>,
        port: &str,
        outside: OutsideLimits,
    ) -> Result<Self, RigError> {
        check_watchdog(profile)?;
        let mut servos = Servos::new(profile, bus, port)?;
        let measured = servos.start(&profile.rig, outside)?;
        let start = Instant::now();
        let imu = imu::open(profile, start)?;
        let joints = JointInfo::of_profile(profile);
        let signal = Arc::new(AtomicUsize::new(0));
        let mut signal_ids = Vec::new();
        for sig in [
            signal_hook::consts::SIGINT,
            signal_hook::consts::SIGTERM,
            signal_hook::consts::SIGHUP,
        ] {
            // Without the handler a signal would kill the process mid-stream; the watchdog
            // would still stop the servos, but the exit policy would not run.
            if let Ok(id) = signal_hook::flag::register_usize(sig, signal.clone(), sig as usize) {
                signal_ids.push(id);
            }
        }
        Ok(Self {
            servos,
            imu,
            imu_buf: Vec::new(),
            imu_filled: Vec::new(),
            joints,
            port: port.to_string(),
            start,
            dt: 1.0 / profile.control.rate_hz,
            next_tick: 1,
            goal: measured.clone(),
            sent_goal: measured.clone(),
            measured,
            imu_heard: None,
            fault: None,
            lateness: Vec::new(),
            sends: None,
            on_exit: profile.rig.on_exit,
            watchdog: watchdog_register(profile.rig.watchdog_ms),
            watchdog_s: f64::from(
                u32::from(watchdog_register(profile.rig.watchdog_ms)) * WATCHDOG_UNIT_MS,
            ) / 1e3,
            signal,
            signal_ids,
            stuck: StuckWatch::default(),
            realtime_thread: None,
            closed: false,
        })
    }

    /// Shows the observer the samples of a gentle approach; when it asks to stop, holds where
    /// the arm stands.
    fn heard(
        &mut self,
        samples: &[Sample],
        observer: &mut dyn FnMut(&[Sample]) -> bool,
    ) -> Result<(), RigError> {
        if observer(samples) {
            return Ok(());
        }
        let here = self.measured.clone();
        self.command(&here)?;
        Err(RigError::Stopped)
    }

    fn faulted(&mut self, e: RigError) -> RigError {
        self.fault.get_or_insert_with(|| e.clone());
        e
    }

    /// Asks for real-time scheduling for the thread that streams (once per thread): on a busy
    /// computer a normal thread wakes milliseconds late. Needs CAP_SYS_NICE or an rtprio limit;
    /// without them quell streams at normal priority.
    fn promote_this_thread(&mut self) {
        let me = std::thread::current().id();
        if self.realtime_thread == Some(me) {
            return;
        }
        self.realtime_thread = Some(me);
        match super::realtime::request(REALTIME_PRIORITY) {
            Err(e) if e.kind() != std::io::ErrorKind::Unsupported => log::info!(
                "no real-time priority for the control loop ({e}); goal timing may jitter under \
                 load (see README, Hardware)"
            ),
            _ => {}
        }
    }

    /// Sleeps until rig time `t` (yield-spinning the last fraction of a millisecond).
    fn wait_until(&self, t: f64) {
        loop {
            let left = t - self.now();
            if left <= 0.0 {
                return;
            }
            if left > SPIN_S {
                std::thread::sleep(Duration::from_secs_f64(left - SPIN_S));
            } else {
                std::thread::yield_now();
            }
        }
    }

    /// A signal arrived: stop streaming and hold where the arm is.
    fn stop_on_signal(&mut self) -> Result<(), RigError> {
        let sig = self.signal.load(Ordering::Relaxed);
        if sig == 0 {
            return Ok(());
        }
        let hold = self.measured.clone();
        let held = self.servos.send_goals(&hold).is_ok();
        self.goal = hold;
        let name = signal_hook::low_level::signal_name(sig as i32).unwrap_or("a signal");
        Err(self.faulted(RigError::StoppedBy {
            name: name.to_string(),
            held,
        }))
    }

    /// One control tick: the goal out, the positions in, the samples made.
    fn tick(&mut self, ideal: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
        // A pause between calls (a command computing between moves) may have tripped the
        // watchdog, which locks the goals: clear and arm it again first. A trip while the arm
        // was still travelling stopped it short: that is a failure, not a pause.
        let last_contact = self.sends.map_or(0.0, |(_, last)| last);
        let gap = self.now() - last_contact;
        if gap > 0.5 * self.watchdog_s {
            if let Err(e) = self.check_watchdog_trip(gap) {
                return Err(self.faulted(e));
            }
            let register = self.watchdog;
            if let Err(e) = self.servos.rearm_watchdog(register) {
                return Err(self.faulted(e));
            }
        }
        let sent = self.now();
        let goal = self.goal.clone();
        if let Err(e) = self.servos.send_goals(&goal) {
            return Err(self.faulted(e));
        }
        self.sent_goal = goal;
        self.lateness.push((sent - ideal).max(0.0));
        self.sends = Some(self.sends.map_or((sent, sent), |(first, _)| (first, sent)));
        match self.servos.read_positions() {
            Ok(q) => self.measured = q,
            Err(e) => return Err(self.faulted(e)),
        }
        match &mut self.imu {
            Some(imu) => {
                self.imu_buf.clear();
                if let Err(e) = imu.poll(&mut self.imu_buf) {
                    return Err(self.faulted(e.into()));
                }
                for r in self.imu_buf.iter().filter(|r| !r.filled) {
                    if let Some((a, n, span)) = self.stuck.reading(r.t, r.accel) {
                        log::warn!(
                            "{}: every axis has read exactly ({:.3}, {:.3}, {:.3}) m/s² for \
                             {span:.1} s ({n} readings in a row): a stuck sensor, or a bridge \
                             repeating one line; no vibration can be measured until it changes",
                            imu.describe(),
                            a[0],
                            a[1],
                            a[2]
                        );
                    }
                }
                if let Err(e) = self.check_imu_alive() {
                    return Err(self.faulted(e));
                }
                self.imu_filled
                    .extend(self.imu_buf.iter().filter(|r| r.filled).map(|r| r.t));
                out.extend(self.imu_buf.iter().map(|r| Sample {
                    t: r.t,
                    accel: r.accel,
                    joints: self.measured.clone(),
                    commanded: self.goal.clone(),
                    tip: None,
                }));
            }
            None => out.push(Sample {
                t: self.now(),
                accel: [0.0; 3],
                joints: self.measured.clone(),
                commanded: self.goal.clone(),
                tip: None,
            }),
        }
        Ok(())
    }

    /// After a gap of `gap` s in the stream: a servo whose Bus Watchdog tripped while the arm
    /// was still travelling to the last goal is a failure. (At rest, a trip only held the arm
    /// where it was, and the rearm that follows resumes.)
    fn check_watchdog_trip(&mut self, gap: f64) -> Result<(), RigError> {
        let Some(s) = self.servos.tripped_watchdog()? else {
            return Ok(());
        };
        let at_rest = self
            .measured
            .iter()
            .zip(&self.sent_goal)
            .all(|(q, g)| (q - g).abs() <= SETTLE_TOLERANCE_RAD);
        if at_rest {
            return Ok(());
        }
        Err(self.servos.servo_fault(
            s,
            ServoProblem::WatchdogTripped {
                gap_ms: gap * 1e3,
                allowed_ms: self.watchdog_s * 1e3,
            },
        ))
    }

    /// A live IMU that stopped delivering readings while the bus answers fails the session
    /// within a second or two, naming the port and what it sent, rather than leaving a move
    /// without samples until its arrival timeout.
    fn check_imu_alive(&mut self) -> Result<(), RigError> {
        let Some(imu) = &self.imu else {
            return Ok(());
        };
        let now = self.now();
        if !self.imu_buf.is_empty() {
            self.imu_heard = Some(now);
            return Ok(());
        }
        let (since, limit) = match self.imu_heard {
            None => (0.0, IMU_FIRST_READING_S),
            Some(t) => (t, IMU_SILENCE_S.max(IMU_SILENCE_PERIODS / imu.rate_hz())),
        };
        if now - since <= limit {
            return Ok(());
        }
        let what = match self.imu_heard {
            None => format!("no reading within {limit:.1} s of opening it"),
            Some(_) => format!("no reading for {:.1} s", now - since),
        };
        Err(ImuError::Silent {
            device: imu.describe(),
            what,
            sent: imu.since_last_reading(),
        }
        .into())
    }

    /// Applies the exit policy once (also on drop).
    pub fn close(&mut self) {
        if self.closed {
            return;
        }
        self.closed = true;
        for failure in self.servos.close(self.on_exit) {
            log::warn!("on exit: {failure}");
        }
        for id in self.signal_ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
        // Whatever runs next on this thread (an analysis, the CLI's report) is normal work.
        #[cfg(target_os = "linux")]
        if self.realtime_thread == Some(std::thread::current().id()) {
            crate::sys::normal_priority();
        }
    }
}

/// Refuses a Bus Watchdog shorter than a few control periods: it would trip between goals.
fn check_watchdog(profile: &Profile) -> Result<(), RigError> {
    let rate = profile.control.rate_hz;
    let period_ms = 1e3 / rate;
    let watchdog_ms = u32::from(watchdog_register(profile.rig.watchdog_ms)) * WATCHDOG_UNIT_MS;
    if f64::from(watchdog_ms) >= WATCHDOG_MIN_PERIODS * period_ms {
        return Ok(());
    }
    let need_ms = (WATCHDOG_MIN_PERIODS * period_ms / f64::from(WATCHDOG_UNIT_MS)).ceil()
        * f64::from(WATCHDOG_UNIT_MS);
    let need_rate = WATCHDOG_MIN_PERIODS * 1e3 / f64::from(watchdog_ms);
    let advice = if need_ms <= f64::from(127 * WATCHDOG_UNIT_MS) {
        format!("raise watchdog_ms to at least {need_ms:.0}, or rate_hz to at least {need_rate:.0}")
    } else {
        format!("raise rate_hz to at least {need_rate:.0}")
    };
    let message = format!(
        "{} ms is shorter than {WATCHDOG_MIN_PERIODS} periods of [control] rate_hz = {rate} \
         ({:.0} ms): the servos would stop between goals; {advice}",
        profile.rig.watchdog_ms,
        WATCHDOG_MIN_PERIODS * period_ms
    );
    // Where the profile sets it (its file is not known here, only its name).
    let origin = format!("profile '{}'", profile.name);
    let at = crate::tomlfile::at_key(&profile.source, &origin, "rig", "watchdog_ms", message);
    Err(RigError::Profile(at.to_string()))
}

impl Drop for HardwareRig {
    fn drop(&mut self) {
        self.close();
    }
}

impl Rig for HardwareRig {
    fn describe(&self) -> String {
        let imu = self
            .imu
            .as_ref()
            .map_or_else(|| "no IMU".to_string(), |i| i.describe());
        format!(
            "Dynamixel bus on {} ({} servos), {imu}",
            self.port,
            self.servos.servos().len()
        )
    }

    fn joints(&self) -> &[JointInfo] {
        &self.joints
    }

    fn sample_rate_hz(&self) -> f64 {
        self.imu.as_ref().map_or(1.0 / self.dt, |i| i.rate_hz())
    }

    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn has_truth(&self) -> bool {
        false
    }

    fn has_imu(&self) -> bool {
        self.imu.is_some()
    }

    fn imu_health(&self) -> Option<imu::ImuHealth> {
        self.imu.as_ref().map(|i| i.health())
    }

    fn imu_filled_between(&self, from_s: f64, to_s: f64) -> Option<usize> {
        self.imu.as_ref()?;
        let from = self.imu_filled.partition_point(|&t| t < from_s);
        let to = self.imu_filled.partition_point(|&t| t <= to_s);
        Some(to.saturating_sub(from))
    }

    fn command(&mut self, goal: &[f64]) -> Result<(), RigError> {
        check_goal(&self.joints, goal)?;
        if let Some(f) = &self.fault {
            return Err(f.clone());
        }
        self.goal = goal
            .iter()
            .zip(&self.joints)
            .map(|(g, j)| g.clamp(j.min_rad, j.max_rad))
            .collect();
        Ok(())
    }

    fn advance(&mut self, until_s: f64, out: &mut Vec<Sample>) -> Result<(), RigError> {
        if let Some(f) = &self.fault {
            return Err(f.clone());
        }
        self.promote_this_thread();
        loop {
            self.stop_on_signal()?;
            let ideal = self.next_tick as f64 * self.dt;
            if ideal > until_s {
                break;
            }
            self.wait_until(ideal);
            // Fell a tick or more behind (a stall): skip the missed ticks rather than burst,
            // but not past this call's last tick (later ones carry the next goals).
            let behind = ((self.now() - ideal) / self.dt).floor().max(0.0) as u64;
            let last = ((until_s / self.dt).floor() as u64).max(self.next_tick);
            let k = (self.next_tick + behind).min(last);
            self.tick(k as f64 * self.dt, out)?;
            self.next_tick = k + 1;
        }
        self.wait_until(until_s);
        Ok(())
    }

    fn settle_at(
        &mut self,
        pose: &[f64],
        observer: &mut dyn FnMut(&[Sample]) -> bool,
    ) -> Result<(), RigError> {
        check_goal(&self.joints, pose)?;
        let from = self.measured.clone();
        let distance = from
            .iter()
            .zip(pose)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // A cycloid (speed 1 − cos, from rest to rest) at the same mean speed as a ramp, but
        // never shorter than a second: a ramp's jumps in speed ring the arm, at 30°/s over 50°
        // by about 3 m/s² on the simulated arm, which then took 15 s to die away.
        let ramp_s = if distance > SETTLE_TOLERANCE_RAD {
            (distance / SETTLE_SPEED_RAD_S).max(SETTLE_MIN_RAMP_S)
        } else {
            0.0
        };
        let t0 = self.now();
        let mut scratch = Vec::new();
        loop {
            let u = ((self.now() - t0) / ramp_s.max(1e-9)).min(1.0);
            let f = u - (std::f64::consts::TAU * u).sin() / std::f64::consts::TAU;
            let f = if u >= 1.0 { 1.0 } else { f };
            let goal: Vec<f64> = from
                .iter()
                .zip(pose)
                .map(|(a, b)| a + f * (b - a))
                .collect();
            self.command(&goal)?;
            scratch.clear();
            self.advance(self.next_tick as f64 * self.dt, &mut scratch)?;
            self.heard(&scratch, observer)?;
            if u >= 1.0 {
                break;
            }
        }
        let arrive_by = self.now() + SETTLE_TIMEOUT_S;
        while !self
            .measured
            .iter()
            .zip(pose)
            .all(|(q, p)| (q - p).abs() <= SETTLE_TOLERANCE_RAD)
        {
            if self.now() > arrive_by {
                return Err(self.faulted(RigError::NoArrival {
                    timeout_s: SETTLE_TIMEOUT_S,
                }));
            }
            scratch.clear();
            self.advance(self.next_tick as f64 * self.dt, &mut scratch)?;
            self.heard(&scratch, observer)?;
        }
        let quiet = if self.imu.is_some() {
            STILL_WINDOW_S
        } else {
            SETTLE_QUIET_NO_IMU_S
        };
        scratch.clear();
        let quiet_from = self.now();
        let mut until = quiet_from + quiet;
        loop {
            // A tenth of a second at a time, so that a stop is heard and the traces move.
            while self.now() < until {
                let seen = scratch.len();
                self.advance((self.now() + 0.1).min(until), &mut scratch)?;
                self.heard(scratch.get(seen..).unwrap_or_default(), observer)?;
            }
            if self.imu.is_none() || until - quiet_from >= STILL_TIMEOUT_S {
                return Ok(());
            }
            let w = STILL_WINDOW_S;
            let (now, target) = ringing_and_target(&scratch, until, w);
            if now <= target {
                return Ok(());
            }
            let back = STILL_DECAY_LOOKBACK_S;
            if until - quiet_from >= back + w
                && now > STILL_DECAY_RATIO * ringing_mps2(&scratch, until - back - w, until - back)
            {
                return Ok(());
            }
            let old = scratch.partition_point(|s| s.t < until - back - w);
            scratch.drain(..old);
            until += STILL_STEP_S;
        }
    }

    fn control_stats(&self) -> Option<ControlStats> {
        let (first, last) = self.sends?;
        if self.lateness.len() < 2 || last <= first {
            return None;
        }
        let mut late = self.lateness.clone();
        late.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            let at = ((late.len() - 1) as f64 * p).round() as usize;
            late.get(at).map_or(f64::NAN, |s| 1e3 * s)
        };
        Some(ControlStats {
            rate_hz: (late.len() - 1) as f64 / (last - first),
            jitter_p50_ms: pct(0.5),
            jitter_p99_ms: pct(0.99),
            bus_retries: self.servos.bus_retries(),
        })
    }
}
