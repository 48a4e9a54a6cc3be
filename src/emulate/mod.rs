//! `quell emulate`: a virtual Dynamixel bus. X-series servos (IDs and models from a profile)
//! answer Protocol 2.0 on a pseudo-terminal as the e-manual says they do, so the hardware
//! path runs, and is tested, without hardware. Replies come after the bytes' wire time at the
//! bus's baud and each servo's Return Delay Time. Faults can be injected; every write can be
//! logged as a JSON line (refused ones as refused, with the error).

pub mod coupled;
mod error;
pub mod fault;
mod instructions;
pub mod packet;
pub mod pty;
pub mod servo;
pub mod table;

use std::collections::VecDeque;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use coupled::SimCoupling;
use fault::{Fault, FaultKind};
use packet::Parser;
use servo::{VirtualServo, WriteOutcome, error_name};

use crate::profile::Profile;
use crate::rig::dynamixel::control;
pub use error::EmulateError;

/// Fast Sync Read and Fast Bulk Read (newer than the dynamixel2 crate's list).
pub(crate) const FAST_SYNC_READ: u8 = 0x8A;
pub(crate) const FAST_BULK_READ: u8 = 0x9A;

/// The longest the loop waits for bytes before it moves the servos on.
const POLL: Duration = Duration::from_millis(1);
/// A reply due within this long is waited for awake, s.
const SPIN_S: f64 = 0.002;
/// Bits per byte on the wire: start, 8 data, stop.
const BITS_PER_BYTE: f64 = 10.0;

/// The servos a profile describes, at rest at their home poses, set to the profile's baud.
pub fn servos_of(profile: &Profile) -> Result<Vec<VirtualServo>, EmulateError> {
    let baud = table::baud_register(profile.rig.baud).ok_or(EmulateError::Baud {
        baud: profile.rig.baud,
    })?;
    let mut servos: Vec<VirtualServo> = Vec::new();
    for j in &profile.joints {
        let id = j.id.ok_or_else(|| EmulateError::NoServoId {
            joint: j.name.clone(),
        })?;
        let model = match &j.model {
            Some(name) => {
                control::model_number(name).ok_or_else(|| EmulateError::UnknownModel {
                    joint: j.name.clone(),
                    model: name.clone(),
                })?
            }
            None => control::model_number("XM430-W350").unwrap_or(1020),
        };
        let counts = (j.home_deg / 360.0 * control::COUNTS_PER_REV).round() as i32;
        let mut servo = VirtualServo::new(id, model, j.zero_raw + j.direction * counts);
        servo.set_baud_register(baud);
        servos.push(servo);
    }
    Ok(servos)
}

/// One status packet (or part of a fast one) and how long its servo waits before sending it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub delay_s: f64,
    pub bytes: Vec<u8>,
}

/// The bus: servos, faults, the log and the replies on their way.
pub struct Emulator {
    servos: Vec<VirtualServo>,
    faults: Vec<(Fault, bool)>,
    log: Option<Box<dyn Write + Send>>,
    /// With `--sim`: the simulated arm that moves the servos.
    sim: Option<SimCoupling>,
    start: Instant,
    last_step: f64,
    /// Send every received byte straight back (a bus with local echo).
    echo: bool,
    /// The bus's bit rate, for wire time.
    baud: u32,
    /// Replies not yet on the wire: when each is complete (emulator time, s), and its bytes.
    pending: VecDeque<(f64, Vec<u8>)>,
    /// When the bus is free again, s.
    bus_free: f64,
    /// The bit rate the client talks at, when known: a servo set to another one hears noise.
    host_baud: Option<u32>,
    /// Servos the instruction in hand reached through their Secondary ID.
    quiet: Vec<usize>,
    /// Servos whose next status packet a due `glitch` fault garbles.
    glitches: Vec<u8>,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator")
            .field("servos", &self.servos)
            .field("faults", &self.faults)
            .field("baud", &self.baud)
            .finish_non_exhaustive()
    }
}

/// A little-endian value for the log (signed when it has 4 bytes, like positions).
fn log_value(data: &[u8]) -> i64 {
    let v = data
        .iter()
        .rev()
        .fold(0i64, |v, &b| (v << 8) | i64::from(b));
    if data.len() == 4 {
        i64::from(v as u32 as i32)
    } else {
        v
    }
}

impl Emulator {
    pub fn new(
        servos: Vec<VirtualServo>,
        faults: Vec<Fault>,
        log: Option<Box<dyn Write + Send>>,
    ) -> Self {
        Self {
            servos,
            faults: faults.into_iter().map(|f| (f, false)).collect(),
            log,
            sim: None,
            start: Instant::now(),
            last_step: 0.0,
            echo: false,
            baud: 1_000_000,
            pending: VecDeque::new(),
            bus_free: 0.0,
            host_baud: None,
            quiet: Vec::new(),
            glitches: Vec::new(),
        }
    }

    /// Couples the servos to the simulated arm: its dynamics replace their own ramp.
    pub fn with_sim(mut self, sim: SimCoupling) -> Self {
        self.sim = Some(sim);
        self
    }

    /// Echoes every received byte back before any reply, as a bus with local echo does.
    pub fn with_echo(mut self, echo: bool) -> Self {
        self.echo = echo;
        self
    }

    /// The bus's bit rate (wire time of every byte).
    pub fn with_baud(mut self, baud: u32) -> Self {
        self.baud = baud.max(1);
        self
    }

    /// IMU lines the coupled simulator dropped because nobody read them.
    pub fn imu_dropped(&self) -> u64 {
        self.sim.as_ref().map_or(0, SimCoupling::imu_dropped)
    }

    /// IMU lines the coupled simulator lost on purpose (`--imu-drop`).
    pub fn imu_lost(&self) -> u64 {
        self.sim.as_ref().map_or(0, SimCoupling::imu_lost)
    }

    /// Seconds since the emulator started.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn fault_active(&self, kind: FaultKind, id: u8, now: f64) -> bool {
        self.faults
            .iter()
            .any(|(f, _)| f.kind == kind && f.id == id && now >= f.at_s)
    }

    fn log(&mut self, line: serde_json::Value) {
        if let Some(w) = &mut self.log {
            // The log is for tests and curious people; a failing disk must not stop the bus.
            let _ = writeln!(w, "{line}").and_then(|()| w.flush());
        }
    }

    /// A write's log line: "write", or "write_refused" with the error.
    #[allow(
        clippy::indexing_slicing,
        reason = "indexing a JSON object by key inserts the key"
    )]
    fn log_write(&mut self, now: f64, id: u8, address: u16, data: &[u8], outcome: WriteOutcome) {
        let mut line = serde_json::json!({
            "t": now, "event": "write", "id": id, "address": address, "value": log_value(data)
        });
        if let WriteOutcome::Refused(e) = outcome {
            line["event"] = "write_refused".into();
            line["error"] = error_name(e).into();
        }
        self.log(line);
    }

    /// Moves the servos on to now: faults that come due, the watchdogs, motion.
    pub fn step(&mut self) {
        self.watch();
        self.advance();
    }

    /// Judges every servo's Bus Watchdog now.
    fn watch(&mut self) {
        let now = self.now();
        let mut tripped = Vec::new();
        for s in &mut self.servos {
            if s.watch(now) {
                tripped.push(s.id());
            }
        }
        for id in tripped {
            self.log(serde_json::json!({"t": now, "event": "watchdog_trip", "id": id}));
        }
    }

    /// Moves the servos on to now: faults that come due, motion.
    #[allow(
        clippy::indexing_slicing,
        reason = "i runs over the fault table's own indices"
    )]
    fn advance(&mut self) {
        let now = self.now();
        let dt = now - self.last_step;
        self.last_step = now;
        for i in 0..self.faults.len() {
            let (f, applied) = self.faults[i];
            if !applied && now >= f.at_s {
                self.faults[i].1 = true;
                if f.kind == FaultKind::HwError
                    && let Some(s) = self.servos.iter_mut().find(|s| s.id() == f.id)
                {
                    s.fail_hardware();
                }
                if f.kind == FaultKind::Glitch {
                    self.glitches.push(f.id);
                }
                let kind = format!("{:?}", f.kind).to_lowercase();
                self.log(serde_json::json!({"t": now, "event": "fault", "id": f.id, "kind": kind}));
            }
        }
        for s in &mut self.servos {
            s.advance(now, dt);
        }
        if let Some(sim) = &mut self.sim {
            sim.step(&mut self.servos, now);
        }
    }

    /// Puts `replies` to an instruction of `wire_len` bytes that arrived at `now` on the
    /// bus's timeline: the instruction's own bytes first, then each servo's Return Delay Time
    /// and bytes, one after the other.
    fn schedule(&mut self, now: f64, wire_len: usize, replies: Vec<Reply>) {
        let byte_s = BITS_PER_BYTE / f64::from(self.host_baud.unwrap_or(self.baud));
        let mut t = now.max(self.bus_free) + wire_len as f64 * byte_s;
        for mut r in replies {
            self.garble_if_due(&mut r.bytes);
            t += r.delay_s + r.bytes.len() as f64 * byte_s;
            self.pending.push_back((t, r.bytes));
        }
        self.bus_free = t;
    }

    /// Flips a bit of the CRC of a status packet (ID at byte 4) from a servo with a glitch due.
    fn garble_if_due(&mut self, bytes: &mut [u8]) {
        let Some(&id) = bytes.get(4) else { return };
        if let Some(at) = self.glitches.iter().position(|&g| g == id)
            && let Some(last) = bytes.last_mut()
        {
            *last ^= 1;
            self.glitches.swap_remove(at);
        }
    }

    /// Serves the bus on `pty` until `stop` is set.
    #[allow(
        clippy::indexing_slicing,
        reason = "the read buffer is cut at the count read into it"
    )]
    pub fn serve(&mut self, pty: &pty::Pty, stop: &AtomicBool) -> std::io::Result<()> {
        realtime();
        let mut parser = Parser::default();
        let mut buf = [0u8; 4096];
        while !stop.load(Ordering::Relaxed) {
            self.send_due(pty)?;
            let now = self.now();
            let wait = self.pending.front().map_or(POLL, |(due, _)| {
                Duration::from_secs_f64((due - now - SPIN_S).max(0.0)).min(POLL)
            });
            let n = pty.read(&mut buf, wait)?;
            if n > 0 {
                if self.echo {
                    pty.write(&buf[..n])?;
                }
                self.host_baud = pty.client_baud();
            }
            self.take_in(&mut parser, &buf[..n]);
        }
        Ok(())
    }

    /// Moves on to now and answers the instructions in `bytes` (what one read brought). The
    /// watchdogs are judged after they are heard: bytes that waited in the pty while this
    /// process was descheduled came on time, and a real servo would have heard them then.
    fn take_in(&mut self, parser: &mut Parser, bytes: &[u8]) {
        self.advance();
        parser.push(bytes);
        while let Some(parsed) = parser.next_packet() {
            let arrived = self.now();
            let replies = self.handle(parsed);
            self.schedule(arrived, parser.last_len(), replies);
        }
        self.watch();
    }

    /// Writes the replies whose time has come. One due within [`SPIN_S`] is waited for
    /// awake: on a loaded machine a second sleep per exchange can cost tens of ms, more than
    /// a host's timeout, where the real bus is never late.
    fn send_due(&mut self, pty: &pty::Pty) -> std::io::Result<()> {
        while let Some(&(due, _)) = self.pending.front() {
            let now = self.now();
            if due > now + SPIN_S {
                return Ok(());
            }
            while self.now() < due {
                std::hint::spin_loop();
            }
            if let Some((_, bytes)) = self.pending.pop_front() {
                pty.write(&bytes)?;
            }
        }
        Ok(())
    }
}

/// SCHED_FIFO priority of the bus: above quell's control loop (10). Real servos are hardware
/// and never starved by the host; on a small machine the control loop's spinning could
/// otherwise keep the emulator off the CPU for longer than a status timeout.
const REALTIME_PRIORITY: i32 = 20;

/// Asks for real-time scheduling for the calling thread; without it (no privilege) the bus
/// still works, with replies late under load.
fn realtime() {
    if let Err(e) = crate::rig::realtime::request(REALTIME_PRIORITY) {
        log::info!(
            "no real-time priority for the virtual bus ({e}); replies may be late under load"
        );
    }
}

/// Opens a pty and claims `link` for it (refused while another emulator serves `link`); the
/// caller makes the link with [`pty::Link::point_to`] once it is ready to serve. The link goes
/// when the [`pty::Link`] is dropped, if it still points at this pty.
pub fn claim(link: &Path) -> std::io::Result<(pty::Pty, pty::Link)> {
    let link = pty::Link::claim(link)?;
    let pty = pty::Pty::open()?;
    Ok((pty, link))
}

#[cfg(test)]
mod tests;
