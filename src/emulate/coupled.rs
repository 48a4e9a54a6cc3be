//! `quell emulate --sim`: the virtual servos coupled to the simulated flexible arm. The sim's
//! joint goals are the servos' Goal Positions, its measured joint angles their Present
//! Positions, and with `--imu-link` its MPU6050 streams serial-bridge lines on a second pty.
//!
//! Torque off: the arm holds its last goal (the sim has no model of a limp servo under
//! gravity), so switching torque off and on again does not move it.

use std::collections::VecDeque;
use std::io;
use std::path::Path;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::EmulateError;
use super::pty::{Link, Pty};
use super::servo::VirtualServo;
use crate::profile::Profile;
use crate::rig::dynamixel::control::COUNTS_PER_REV;
use crate::rig::sim::SimRig;
use crate::rig::{JointInfo, Pace, Rig, Sample};

/// How one servo's raw counts map to a sim joint angle.
#[derive(Debug, Clone, Copy, PartialEq)]
struct JointMap {
    id: u8,
    zero_raw: i32,
    direction: i32,
}

impl JointMap {
    /// joint rad = direction · (raw − zero_raw) · 2π/4096.
    fn to_rad(self, raw: i32) -> f64 {
        f64::from(self.direction) * f64::from(raw - self.zero_raw) * std::f64::consts::TAU
            / COUNTS_PER_REV
    }

    /// The inverse, fractional (the servo rounds when it reports it).
    fn to_raw(self, rad: f64) -> f64 {
        f64::from(self.zero_raw)
            + f64::from(self.direction) * rad / std::f64::consts::TAU * COUNTS_PER_REV
    }
}

/// How the emulated IMU bridge misbehaves, as real ones do.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuFaults {
    /// Seconds the bridge streams before its link appears; lines nobody reads are queued (on
    /// the pty and in the bridge) up to this age, as a bridge streaming before quell started.
    pub backlog_s: f64,
    /// Chance that a line is lost (0 to 1), drawn from a fixed seed so that a run repeats.
    pub drop: f64,
    /// From this many seconds after start, the sensor is stuck: every line carries the reading
    /// it had then (its timestamps still advance), as a frozen MPU6050 or a bridge that repeats
    /// its last value. `None`: never.
    pub stuck_from_s: Option<f64>,
}

/// The seed of `--imu-drop`'s losses.
const DROP_SEED: u64 = 12;

/// The simulated arm behind the virtual servos.
#[derive(Debug)]
pub struct SimCoupling {
    rig: SimRig,
    joints: Vec<JointMap>,
    imu: Option<ImuStream>,
    /// The goals in force, rad: kept while torque is off.
    goal: Vec<f64>,
    /// m/s² per count at the sim IMU's range.
    lsb: f64,
    samples: Vec<Sample>,
    /// Sim time minus emulator time: the IMU's backlog, streamed before the link appeared.
    lead_s: f64,
    drop: f64,
    rng: Xoshiro256PlusPlus,
    /// Lines lost on purpose (`--imu-drop`).
    lost: u64,
    /// `--imu-stuck`: from when, and the reading it stuck at.
    stuck_from_s: Option<f64>,
    stuck_at: Option<[f64; 3]>,
}

impl SimCoupling {
    /// The sim arm of `sim_profile` under the servos of `bus_profile`, at rest at the bus
    /// profile's home pose; with `imu_link`, its IMU streams on a pty linked there, with
    /// `faults`.
    pub fn new(
        bus_profile: &Profile,
        sim_profile: &Profile,
        imu_link: Option<&Path>,
        faults: ImuFaults,
    ) -> Result<Self, EmulateError> {
        if !(faults.backlog_s.is_finite() && (0.0..=60.0).contains(&faults.backlog_s)) {
            return Err(EmulateError::Backlog {
                backlog_s: faults.backlog_s,
            });
        }
        if !(0.0..1.0).contains(&faults.drop) {
            return Err(EmulateError::DropRate { drop: faults.drop });
        }
        let mut rig = SimRig::new(sim_profile, Pace::AsFastAsPossible).ok_or_else(|| {
            EmulateError::NotASim {
                profile: sim_profile.name.clone(),
            }
        })?;
        if bus_profile.joints.len() != rig.joints().len() {
            return Err(EmulateError::JointCount {
                profile: bus_profile.name.clone(),
                bus: bus_profile.joints.len(),
                sim: rig.joints().len(),
            });
        }
        let joints = bus_profile
            .joints
            .iter()
            .map(|j| {
                Ok(JointMap {
                    id: j.id.ok_or_else(|| EmulateError::NoServoId {
                        joint: j.name.clone(),
                    })?,
                    zero_raw: j.zero_raw,
                    direction: j.direction,
                })
            })
            .collect::<Result<Vec<_>, EmulateError>>()?;
        let home = clamp_to(rig.joints(), &bus_profile.home_rad());
        rig.settle_at(&home, &mut |_| true)?;
        let imu = match imu_link {
            Some(path) => Some(ImuStream::open(path, faults.backlog_s).map_err(|source| {
                EmulateError::ImuPty {
                    path: path.to_owned(),
                    source,
                }
            })?),
            None => None,
        };
        let mut coupling = Self {
            rig,
            joints,
            imu,
            goal: home,
            lsb: crate::models::mpu6050::mps2_per_count(sim_profile.imu.range_g),
            samples: Vec::new(),
            lead_s: 0.0,
            drop: faults.drop,
            rng: Xoshiro256PlusPlus::seed_from_u64(DROP_SEED),
            lost: 0,
            stuck_from_s: faults.stuck_from_s,
            stuck_at: None,
        };
        if coupling.imu.is_some() && faults.backlog_s > 0.0 {
            // The arm rests at home while the bridge streams its backlog.
            let _ = coupling
                .rig
                .advance(faults.backlog_s, &mut coupling.samples);
            coupling.send_samples();
            coupling.lead_s = coupling.rig.now();
        }
        Ok(coupling)
    }

    /// IMU lines lost on purpose (`--imu-drop`).
    pub fn imu_lost(&self) -> u64 {
        self.lost
    }

    fn send_samples(&mut self) {
        let Some(imu) = &mut self.imu else {
            return;
        };
        imu.drain_input();
        for s in &self.samples {
            if self.drop > 0.0 && self.rng.random::<f64>() < self.drop {
                self.lost += 1;
                continue;
            }
            let accel = match self.stuck_from_s {
                Some(from) if s.t - self.lead_s >= from => *self.stuck_at.get_or_insert(s.accel),
                _ => s.accel,
            };
            imu.send(s.t, bridge_line(s.t, accel, self.lsb).as_bytes());
        }
    }

    /// IMU lines dropped because nobody read them.
    pub fn imu_dropped(&self) -> u64 {
        self.imu.as_ref().map_or(0, |i| i.dropped)
    }

    /// Runs the arm on to emulator time `now`: goals from the servos (torque on), IMU lines
    /// out, measured angles back into the servos.
    pub fn step(&mut self, servos: &mut [VirtualServo], now: f64) {
        self.command(servos);
        self.samples.clear();
        // Goals are clamped to the sim's limits, so the rig cannot refuse them.
        let _ = self.rig.advance(now + self.lead_s, &mut self.samples);
        self.send_samples();
        let q = self.rig.state().q;
        for (map, &q) in self.joints.iter().zip(&q) {
            if let Some(s) = servos.iter_mut().find(|s| s.id() == map.id) {
                s.set_position(map.to_raw(q));
            }
        }
    }

    fn command(&mut self, servos: &[VirtualServo]) {
        let mut goal = self.goal.clone();
        for (g, map) in goal.iter_mut().zip(&self.joints) {
            if let Some(s) = servos.iter().find(|s| s.id() == map.id)
                && s.torque_on()
            {
                *g = map.to_rad(s.goal());
            }
        }
        self.goal = clamp_to(self.rig.joints(), &goal);
        let _ = self.rig.command(&self.goal); // within the limits: cannot fail
    }
}

fn clamp_to(joints: &[JointInfo], pose: &[f64]) -> Vec<f64> {
    joints
        .iter()
        .zip(pose)
        .map(|(j, &p)| p.clamp(j.min_rad, j.max_rad))
        .collect()
}

/// `t_us,ax,ay,az\n` in raw counts, as the serial bridge sends it.
fn bridge_line(t: f64, accel: [f64; 3], lsb: f64) -> String {
    // The bridge's microsecond counter is 32 bits and wraps.
    let t_us = (t * 1e6).round() as u64 as u32;
    let [x, y, z] = accel.map(|a| count(a, lsb));
    format!("{t_us},{x},{y},{z}\n")
}

/// One acceleration in counts of `lsb`, clamped to 16 bits.
fn count(a: f64, lsb: f64) -> i16 {
    (a / lsb)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// The IMU's pty: lines go out whole or not at all, never blocking the bus.
#[derive(Debug)]
struct ImuStream {
    pty: Pty,
    _link: Link,
    /// The tail of a line the pty took only part of.
    pending: Vec<u8>,
    /// Lines the pty would not take yet, with their sample times: the bridge's own buffer.
    queue: VecDeque<(f64, Vec<u8>)>,
    /// How old a queued line may grow before it is dropped, s.
    max_age_s: f64,
    dropped: u64,
}

impl ImuStream {
    fn open(link: &Path, max_age_s: f64) -> io::Result<Self> {
        let pty = Pty::open()?;
        let link = Link::create(link, pty.slave_path())?;
        Ok(Self {
            pty,
            _link: link,
            pending: Vec::new(),
            queue: VecDeque::new(),
            max_age_s,
            dropped: 0,
        })
    }

    /// Sends the line of the sample at `t`, after those queued; what the pty does not take
    /// waits, up to `max_age_s`, then is dropped (nobody is reading).
    fn send(&mut self, t: f64, line: &[u8]) {
        self.queue.push_back((t, line.to_vec()));
        while self.flush_pending() {
            let Some((queued, line)) = self.queue.pop_front() else {
                break;
            };
            match self.pty.try_write(&line) {
                Ok(0) | Err(_) => {
                    self.queue.push_front((queued, line));
                    break;
                }
                // Only part went in: the rest goes first next time, so the line stays whole.
                Ok(n) => self
                    .pending
                    .extend_from_slice(line.get(n..).unwrap_or_default()),
            }
        }
        while self
            .queue
            .front()
            .is_some_and(|(queued, _)| t - queued > self.max_age_s)
        {
            self.queue.pop_front();
            self.dropped += 1;
        }
    }

    /// Writes what is left of a cut line; true when nothing is left.
    fn flush_pending(&mut self) -> bool {
        if self.pending.is_empty() {
            return true;
        }
        match self.pty.try_write(&self.pending) {
            Ok(n) => {
                self.pending.drain(..n);
            }
            Err(_) => self.pending.clear(), // the line is lost either way
        }
        self.pending.is_empty()
    }

    /// Reads and discards whatever the client sent (a bridge takes no commands).
    fn drain_input(&self) {
        let mut buf = [0u8; 256];
        while matches!(self.pty.read(&mut buf, std::time::Duration::ZERO), Ok(n) if n > 0) {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::ImuUnits;
    use crate::rig::imu::line::{LineFormat, LineKind, parse_line};

    #[test]
    fn raw_and_radians_round_trip_with_zero_and_direction() {
        let m = JointMap {
            id: 1,
            zero_raw: 1000,
            direction: -1,
        };
        assert!((m.to_rad(1000 - 1024) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((m.to_raw(m.to_rad(3210)) - 3210.0).abs() < 1e-9);
    }

    #[test]
    fn bridge_lines_parse_back_within_a_count() {
        let lsb = crate::models::mpu6050::mps2_per_count(16.0);
        let line = bridge_line(4_294.967_297, [9.80665, -1.0, 1e9], lsb);
        let format = LineFormat {
            units: ImuUnits::Counts,
            range_g: 16.0,
        };
        let LineKind::Sample(s) = parse_line(line.trim_end().as_bytes(), &format) else {
            panic!("{line}");
        };
        assert_eq!(s.t_us, 1); // wrapped
        assert!((s.accel[0] - 9.80665).abs() < 1e-9);
        assert!((s.accel[1] + 1.0).abs() <= lsb / 2.0);
        assert_eq!(s.accel[2], f64::from(i16::MAX) * lsb);
    }

    #[test]
    fn unread_lines_are_dropped_whole_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let mut imu = ImuStream::open(&dir.path().join("imu"), 0.0).unwrap();
        let line = b"4294967295,-32768,-32768,-32768\n";
        for k in 0..20_000 {
            imu.send(f64::from(k) * 1e-3, line); // 640 kB: far more than a pty queues
        }
        assert!(imu.dropped > 0);
        assert!(imu.pending.len() < line.len());
        assert!(imu.queue.len() <= 1);
    }

    #[test]
    fn unread_lines_queue_up_to_the_backlog_then_the_oldest_go() {
        let dir = tempfile::tempdir().unwrap();
        let mut imu = ImuStream::open(&dir.path().join("imu"), 2.0).unwrap();
        let line = b"4294967295,-32768,-32768,-32768\n";
        for k in 0..20_000 {
            imu.send(f64::from(k) * 1e-3, line); // 20 s at 1 kHz
        }
        // At most 2 s of lines wait beyond what the pty holds; the rest were dropped.
        assert!(imu.queue.len() <= 2001, "{}", imu.queue.len());
        assert!(imu.queue.len() > 1000, "{}", imu.queue.len());
        assert!(imu.dropped > 10_000);
        assert_eq!(imu.queue.front().map(|q| q.0 >= 17.999), Some(true));
    }

    #[test]
    fn the_servos_follow_the_simulated_arm() {
        let bench = Profile::resolve(Some("bench")).unwrap();
        let sim = Profile::resolve(Some("sim")).unwrap();
        let mut c = SimCoupling::new(&bench, &sim, None, ImuFaults::default()).unwrap();
        let mut servos = super::super::servos_of(&bench).unwrap();
        use crate::rig::dynamixel::control as ct;
        for s in &mut servos {
            s.write(ct::TORQUE_ENABLE, &[1]);
            s.write(ct::GOAL_POSITION, &(2048i32 + 341).to_le_bytes()); // 30°
        }
        for k in 1..=1500 {
            c.step(&mut servos, f64::from(k) * 1e-3);
        }
        let q = c.rig.state().q;
        assert!((q[0].to_degrees() - 30.0).abs() < 0.1, "{q:?}");
        let present = |s: &VirtualServo| {
            i32::from_le_bytes(s.read(ct::PRESENT_POSITION, 4).unwrap().try_into().unwrap())
        };
        assert!((present(&servos[1]) - 2389).abs() <= 1);
    }
}
