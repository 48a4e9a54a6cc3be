//! The serial bridge: a microcontroller streaming `t_us,ax,ay,az[,gx,gy,gz]` lines.
//!
//! A reader thread blocks on the port and stamps every chunk the moment it arrives, so the
//! arrival times the clock fit runs on do not depend on how often the rig calls `poll`.

use std::io::{ErrorKind, Read};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TryRecvError, TrySendError};

use super::clock::{DeviceClock, Gate, fill_gap};
use super::line::{BridgeSample, LineFormat, LineReader};
use super::{ImuError, ImuHealth, ImuReading, ImuSource, SerialProblem};
use crate::profile::{Imu, ImuUnits};
use crate::rig::{Shared, port_lock};

/// How long the reader thread blocks in one read: bounds how long dropping the source takes.
const READ_TIMEOUT: Duration = Duration::from_millis(20);
/// Chunks the reader may queue while nobody polls (a few seconds of a 1 kHz stream); beyond
/// that chunks are dropped, which shows up as garbage and dropped samples, not as memory.
const QUEUE_CHUNKS: usize = 4096;
/// The longest gap filled in, samples: a longer one is a stall the rig reports, not a few
/// lost lines.
const MAX_FILL_SAMPLES: usize = 1000;

enum Chunk {
    Bytes(Instant, Vec<u8>),
    /// The port failed; the thread has stopped.
    Failed(SerialProblem),
}

/// A serial IMU bridge, open and streaming.
pub(crate) struct SerialImu {
    port_name: String,
    baud: u32,
    units: ImuUnits,
    rate_hz: f64,
    session_start: Instant,
    chunks: Receiver<Chunk>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    reader: LineReader,
    clock: DeviceClock,
    parsed: Vec<BridgeSample>,
    /// Holds the stream until it runs live, dropping what was sampled before the open.
    gate: Gate<[f64; 3]>,
    /// Samples from before the open that the gate dropped.
    stale_on_open: u64,
    /// The last sample observed: (device time, accel), the start of a gap to fill.
    last: Option<(f64, [f64; 3])>,
    /// Samples filled in across gaps.
    resampled: u64,
    /// Readings delivered that the device sent (not filled in).
    received: u64,
    /// Observed, not yet timed: (device time, accel, filled in).
    pending: Vec<(f64, [f64; 3], bool)>,
    failure: Option<SerialProblem>,
    /// Bytes, garbage lines and stale stamps seen when the last reading came out.
    at_last_reading: (u64, u64, u64),
}

impl SerialImu {
    /// Opens the profile's port at its baud rate and starts reading.
    pub fn open(imu: &Imu, session_start: Instant) -> Result<Self, ImuError> {
        let Some(port_name) = imu.port.clone() else {
            return Err(ImuError::NoPort);
        };
        let fault = |problem| ImuError::Serial {
            port: port_name.clone(),
            problem,
        };
        // serialport opens exclusively (TIOCEXCL and an exclusive flock): a port another
        // process reads is refused, and the holder named.
        let port = serialport::new(&port_name, imu.baud)
            .timeout(READ_TIMEOUT)
            .open()
            .map_err(|e| {
                let holders = port_lock::holders(Path::new(&port_name));
                let busy =
                    e.kind() == serialport::ErrorKind::NoDevice && Path::new(&port_name).exists();
                if busy || !holders.is_empty() {
                    fault(SerialProblem::Busy {
                        holders: port_lock::busy_message(&holders),
                        source: Shared::new(e),
                    })
                } else {
                    fault(SerialProblem::Open(Shared::new(e)))
                }
            })?;
        // What the port queued before we opened it is old: gone, so that the first reading is
        // a fresh one. (A bridge's own buffer still bursts out; the gate drops that.)
        port.clear(serialport::ClearBuffer::Input)
            .map_err(|e| fault(SerialProblem::Clear(Shared::new(e))))?;
        let open_s = Instant::now()
            .saturating_duration_since(session_start)
            .as_secs_f64();
        let (tx, chunks) = crossbeam_channel::bounded(QUEUE_CHUNKS);
        let stop = Arc::new(AtomicBool::new(false));
        let thread = std::thread::Builder::new()
            .name(format!("imu {port_name}"))
            .spawn({
                let stop = stop.clone();
                move || read_port(port, &tx, &stop)
            })
            .map_err(|e| fault(SerialProblem::Thread(Shared::new(e))))?;
        Ok(Self {
            port_name,
            baud: imu.baud,
            units: imu.units,
            rate_hz: imu.rate_hz,
            session_start,
            chunks,
            stop,
            thread: Some(thread),
            // The flush may have cut a line: the first one is skipped.
            reader: LineReader::new(LineFormat {
                units: imu.units,
                range_g: imu.range_g,
            })
            .skipping_first_line(),
            clock: DeviceClock::new(imu.rate_hz),
            parsed: Vec::new(),
            gate: Gate::new(open_s),
            stale_on_open: 0,
            last: None,
            resampled: 0,
            received: 0,
            pending: Vec::new(),
            failure: None,
            at_last_reading: (0, 0, 0),
        })
    }

    fn fault(&self, problem: SerialProblem) -> ImuError {
        ImuError::Serial {
            port: self.port_name.clone(),
            problem,
        }
    }

    fn take(&mut self, arrived: Instant, bytes: &[u8], out: &mut Vec<ImuReading>) {
        let before = out.len();
        let arrival_s = arrived
            .saturating_duration_since(self.session_start)
            .as_secs_f64();
        self.parsed.clear();
        self.reader.feed(bytes, &mut self.parsed);
        let parsed = std::mem::take(&mut self.parsed);
        for s in &parsed {
            if self.gate.is_live() {
                self.observe(s.t_us, arrival_s, s.accel, out);
            } else if let Some(released) = self.gate.hold(s.t_us, arrival_s, s.accel) {
                self.stale_on_open += released.stale;
                for (raw, arrival, accel) in released.kept {
                    self.observe(raw, arrival, accel, out);
                }
            }
        }
        self.parsed = parsed;
        self.time_pending(out);
        if out.len() > before {
            self.at_last_reading = (
                self.reader.bytes(),
                self.reader.counts().garbage,
                self.clock.stale(),
            );
        }
    }

    /// One sample on into the clock, the gap before it filled in. Lines that came in one
    /// chunk are all observed before any is timed (the last carries the least delay), except
    /// across a device restart, which starts a new fit.
    fn observe(&mut self, raw_us: u32, arrival_s: f64, accel: [f64; 3], out: &mut Vec<ImuReading>) {
        if self.clock.starts_over(raw_us) {
            self.time_pending(out);
            self.last = None;
        }
        let Some(device_s) = self.clock.observe(raw_us, arrival_s) else {
            return;
        };
        if let Some(last) = self.last {
            let gap = fill_gap(
                last,
                (device_s, accel),
                1.0 / self.rate_hz,
                MAX_FILL_SAMPLES,
            );
            self.resampled += gap.len() as u64;
            self.pending
                .extend(gap.into_iter().map(|(t, value)| (t, value, true)));
        }
        self.last = Some((device_s, accel));
        self.received += 1;
        self.pending.push((device_s, accel, false));
    }

    fn time_pending(&mut self, out: &mut Vec<ImuReading>) {
        for (device_s, accel, filled) in self.pending.drain(..) {
            out.push(ImuReading {
                t: self.clock.time(device_s),
                accel,
                filled,
            });
        }
    }
}

/// The reader thread: every chunk goes out stamped with its arrival; a failure ends it.
fn read_port(mut port: Box<dyn serialport::SerialPort>, tx: &Sender<Chunk>, stop: &AtomicBool) {
    let mut buf = [0u8; 4096];
    while !stop.load(Ordering::Relaxed) {
        let chunk = match port.read(&mut buf) {
            Ok(0) => Chunk::Failed(SerialProblem::Closed),
            Ok(n) => Chunk::Bytes(Instant::now(), buf.get(..n).unwrap_or_default().to_vec()),
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) =>
            {
                continue;
            }
            Err(e) => Chunk::Failed(SerialProblem::Read(Shared::new(e))),
        };
        let failed = matches!(chunk, Chunk::Failed(_));
        match tx.try_send(chunk) {
            Ok(()) | Err(TrySendError::Full(Chunk::Bytes(..))) => {}
            Err(TrySendError::Full(failure)) => {
                // The failure must get through; wait for the poller to make room.
                if tx.send(failure).is_err() {
                    return;
                }
            }
            Err(TrySendError::Disconnected(_)) => return,
        }
        if failed {
            return;
        }
    }
}

impl ImuSource for SerialImu {
    fn describe(&self) -> String {
        let units = match self.units {
            ImuUnits::Counts => "counts",
            ImuUnits::Mps2 => "m/s²",
        };
        format!(
            "serial IMU bridge on {} at {} baud ({units})",
            self.port_name, self.baud
        )
    }

    fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    fn poll(&mut self, out: &mut Vec<ImuReading>) -> Result<(), ImuError> {
        if let Some(why) = &self.failure {
            return Err(self.fault(why.clone()));
        }
        loop {
            let why = match self.chunks.try_recv() {
                Ok(Chunk::Bytes(arrived, bytes)) => {
                    self.take(arrived, &bytes, out);
                    continue;
                }
                Ok(Chunk::Failed(why)) => why,
                Err(TryRecvError::Empty) => return Ok(()),
                Err(TryRecvError::Disconnected) => SerialProblem::ReaderGone,
            };
            self.failure = Some(why.clone());
            return Err(self.fault(why));
        }
    }

    fn since_last_reading(&self) -> String {
        let (bytes, garbage, stale) = self.at_last_reading;
        let bytes = self.reader.bytes() - bytes;
        let garbage = self.reader.counts().garbage - garbage;
        let stale = self.clock.stale() - stale;
        if bytes == 0 {
            return "it sent nothing (is the bridge running, at this baud rate?)".into();
        }
        let mut what = Vec::new();
        if garbage > 0 {
            let last = self.reader.last_garbage().unwrap_or_default();
            what.push(format!(
                "{garbage} lines that are not readings (the last began \"{last}\")"
            ));
        }
        if stale > 0 {
            what.push(format!(
                "{stale} lines with repeated or backward timestamps"
            ));
        }
        if what.is_empty() {
            return format!("it sent {bytes} bytes but no reading line");
        }
        format!(
            "it sent {bytes} bytes: {} (is the baud rate or the line format wrong?)",
            what.join(" and ")
        )
    }

    fn health(&self) -> ImuHealth {
        ImuHealth {
            received: self.received,
            // Stale stamps (repeated or out of order) are skipped lines too.
            garbage_lines: self.reader.counts().garbage + self.clock.stale(),
            dropped_samples: self.clock.dropped(),
            resampled: self.resampled,
            stale_on_open: self.stale_on_open,
            overflows: 0,
        }
    }
}

impl Drop for SerialImu {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Dropping the receiver also frees a reader blocked handing over a failure.
        drop(std::mem::replace(
            &mut self.chunks,
            crossbeam_channel::never(),
        ));
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}
