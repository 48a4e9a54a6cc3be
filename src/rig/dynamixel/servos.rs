//! The profile's joints as servos on a [`ServoBus`]: start-up checks and configuration, unit
//! conversion, goal streaming and position reads, faults named by servo, the exit policy.
#![allow(
    clippy::indexing_slicing,
    reason = "per servo: indices run over the servos the profile lists, and the hardware state vectors are built to that length"
)]

use super::control::{self, COUNTS_PER_REV};
use super::{BusError, ServoBus};
use crate::profile::{Profile, RigConfig, TorqueOnExit};
use crate::rig::{RigError, ServoProblem};

/// One joint's servo.
#[derive(Debug, Clone, PartialEq)]
pub struct Servo {
    pub id: u8,
    pub name: String,
    pub model: Option<String>,
    pub zero_raw: i32,
    pub direction: i32,
    pub min_rad: f64,
    pub max_rad: f64,
    pub profile_velocity: u32,
    pub profile_acceleration: u32,
}

impl Servo {
    /// Raw Goal Position for a joint angle.
    pub(crate) fn to_raw(&self, rad: f64) -> i32 {
        let counts = rad / std::f64::consts::TAU * COUNTS_PER_REV;
        self.zero_raw + self.direction * counts.round() as i32
    }

    /// Joint angle of a raw Present Position.
    pub(crate) fn angle_of_raw(&self, raw: i32) -> f64 {
        f64::from(self.direction * (raw - self.zero_raw)) / COUNTS_PER_REV * std::f64::consts::TAU
    }

    /// The raw positions inside the joint's limits, lowest first: every goal sent is in it.
    pub(crate) fn raw_limits(&self) -> (i32, i32) {
        let counts = |rad: f64| rad / std::f64::consts::TAU * COUNTS_PER_REV;
        let (a, b) = if self.direction >= 0 {
            (counts(self.min_rad), counts(self.max_rad))
        } else {
            (-counts(self.max_rad), -counts(self.min_rad))
        };
        // A hair of slack for limits that fall exactly on a count.
        let lo = self.zero_raw + (a - 1e-9).ceil() as i32;
        let hi = self.zero_raw + (b + 1e-9).floor() as i32;
        (lo, hi.max(lo))
    }

    /// Raw Goal Position for a joint angle, never outside the limits.
    pub(crate) fn goal_raw(&self, rad: f64) -> i32 {
        let (lo, hi) = self.raw_limits();
        self.to_raw(rad.clamp(self.min_rad, self.max_rad))
            .clamp(lo, hi)
    }

    /// Whether a raw position counts as inside the limits at start-up: a joint resting on its
    /// limit may read a count or two beyond it.
    pub(crate) fn stands_inside(&self, raw: i32) -> bool {
        let q = self.angle_of_raw(raw);
        (self.min_rad - STANDING_SLACK_RAD..=self.max_rad + STANDING_SLACK_RAD).contains(&q)
    }

    /// "servo 2 (elbow)": how errors name it.
    pub(crate) fn label(&self) -> String {
        format!("servo {} ({})", self.id, self.name)
    }
}

/// How far outside its limits a joint may stand at start-up and still be taken as on them
/// (its hold goal is then the limit itself), rad: two encoder counts.
const STANDING_SLACK_RAD: f64 = 0.18 * std::f64::consts::PI / 180.0;
/// Profile Velocity of the slow approach back inside the limits (`--recover`), register units
/// of 0.229 rev/min: 4 is about 5.5°/s.
const RECOVER_VELOCITY: u32 = 4;
/// The approach aims this far inside the nearest limit, rad (less on a narrower range).
const RECOVER_MARGIN_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;
/// Extra time allowed for the approach beyond its travel at the approach speed, s.
const RECOVER_SLACK_S: f64 = 5.0;

/// What start-up does with a joint that stands outside its limits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum OutsideLimits {
    /// Refuse: no torque, no goal; say where it stands and how to bring it back.
    #[default]
    Refuse,
    /// Drive it slowly back inside (asked for with `--recover`), then start as usual.
    Recover,
}

/// The slow approach's speed, degrees per second.
pub(crate) fn recover_speed_deg_s() -> f64 {
    f64::from(RECOVER_VELOCITY) * control::VELOCITY_UNIT_RPM * 360.0 / 60.0
}

/// The Bus Watchdog register for a timeout in ms (20 ms units, 1..=127).
pub(crate) fn watchdog_register(ms: u32) -> u8 {
    ms.div_ceil(control::WATCHDOG_UNIT_MS).clamp(1, 127) as u8
}

/// The servos of a profile on one bus.
pub(crate) struct Servos {
    bus: Box<dyn ServoBus>,
    servos: Vec<Servo>,
    ids: Vec<u8>,
    port: String,
}

impl std::fmt::Debug for Servos {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Servos")
            .field("port", &self.port)
            .field("servos", &self.servos)
            .finish()
    }
}

impl Servos {
    /// The profile's joints on `bus` (reached through `port`, for messages).
    pub fn new(profile: &Profile, bus: Box<dyn ServoBus>, port: &str) -> Result<Self, RigError> {
        let servos = profile
            .joints
            .iter()
            .map(|j| {
                let id = j.id.ok_or_else(|| RigError::NoServoId {
                    joint: j.name.clone(),
                })?;
                Ok(Servo {
                    id,
                    name: j.name.clone(),
                    model: j.model.clone(),
                    zero_raw: j.zero_raw,
                    direction: j.direction,
                    min_rad: j.min_deg.to_radians(),
                    max_rad: j.max_deg.to_radians(),
                    profile_velocity: j.profile_velocity,
                    profile_acceleration: j.profile_acceleration,
                })
            })
            .collect::<Result<Vec<_>, RigError>>()?;
        let ids = servos.iter().map(|s| s.id).collect();
        Ok(Self {
            bus,
            servos,
            ids,
            port: port.to_string(),
        })
    }

    pub fn servos(&self) -> &[Servo] {
        &self.servos
    }

    /// Reads that had to be asked twice so far.
    pub fn bus_retries(&self) -> u64 {
        self.bus.retries()
    }

    /// A bus error as a rig fault naming the servo.
    fn fault(&self, e: BusError) -> RigError {
        let Some(id) = e.id() else {
            return RigError::Port(e);
        };
        let who = self
            .servos
            .iter()
            .find(|s| s.id == id)
            .map_or_else(|| format!("servo {id}"), Servo::label);
        let hint = match e {
            BusError::Timeout { .. } => {
                "; check its power and cable (and that nothing else uses the port)"
            }
            _ => "",
        };
        RigError::Bus {
            who,
            source: e,
            hint,
        }
    }

    /// What servo `s` said, as a fault naming it.
    pub(crate) fn servo_fault(&self, s: usize, problem: ServoProblem) -> RigError {
        let servo = &self.servos[s];
        RigError::Servo {
            id: servo.id,
            joint: servo.name.clone(),
            problem,
        }
    }

    fn write(&mut self, s: usize, address: u16, data: &[u8]) -> Result<(), RigError> {
        let id = self.servos[s].id;
        match self.bus.write(id, address, data) {
            Ok(false) => Ok(()),
            Ok(true) => Err(self.hardware_fault(s)),
            Err(e) => Err(self.fault(e)),
        }
    }

    /// The decoded Hardware Error Status of servo `s`, as a fault.
    fn hardware_fault(&mut self, s: usize) -> RigError {
        let problem = match self
            .bus
            .read(self.servos[s].id, control::HARDWARE_ERROR_STATUS, 1)
        {
            Ok(r) => ServoProblem::Hardware { status: r.data[0] },
            Err(e) => ServoProblem::HardwareUnread(e),
        };
        self.servo_fault(s, problem)
    }

    /// Start-up: every servo answers with the profile's model and is configured for position
    /// control with torque off; its position is read. A joint outside its limits is refused
    /// (nothing sent, torque left off) or, with [`OutsideLimits::Recover`], driven slowly back
    /// inside. Then every servo holds where it stands with torque on and its Bus Watchdog
    /// armed. Returns the joint angles read.
    pub fn start(&mut self, rig: &RigConfig, outside: OutsideLimits) -> Result<Vec<f64>, RigError> {
        for s in 0..self.servos.len() {
            self.check_model(s, rig.baud)?;
        }
        let delay = (rig.return_delay_us / 2).min(254) as u8;
        let mut present = Vec::with_capacity(self.servos.len());
        for s in 0..self.servos.len() {
            let servo = self.servos[s].clone();
            // The EEPROM registers are writable only with torque off; a tripped watchdog
            // (-1) locks the goal registers until 0 is written.
            self.write(s, control::TORQUE_ENABLE, &[0])?;
            self.write(s, control::BUS_WATCHDOG, &[0])?;
            let hw = self
                .bus
                .read(servo.id, control::HARDWARE_ERROR_STATUS, 1)
                .map_err(|e| self.fault(e))?;
            if hw.data[0] != 0 {
                return Err(self.hardware_fault(s));
            }
            self.write(s, control::OPERATING_MODE, &[control::POSITION_MODE])?;
            self.write(s, control::RETURN_DELAY_TIME, &[delay])?;
            self.write(
                s,
                control::PROFILE_ACCELERATION,
                &servo.profile_acceleration.to_le_bytes(),
            )?;
            self.write(
                s,
                control::PROFILE_VELOCITY,
                &servo.profile_velocity.to_le_bytes(),
            )?;
            present.push(self.read_raw(s)?);
        }
        let astray: Vec<usize> = (0..self.servos.len())
            .filter(|&s| !self.servos[s].stands_inside(present[s]))
            .collect();
        if !astray.is_empty() {
            match outside {
                OutsideLimits::Refuse => return Err(self.outside_limits(&astray, &present)),
                OutsideLimits::Recover => self.recover(&astray, &mut present)?,
            }
        }
        let watchdog = watchdog_register(rig.watchdog_ms);
        let mut angles = Vec::with_capacity(self.servos.len());
        for (s, &raw) in present.iter().enumerate() {
            // Hold where it stands (on the limit, for one a count beyond it): no jump to a goal
            // left from an earlier session.
            let servo = &self.servos[s];
            let hold = servo.goal_raw(servo.angle_of_raw(raw));
            self.write(s, control::GOAL_POSITION, &hold.to_le_bytes())?;
            self.write(s, control::TORQUE_ENABLE, &[1])?;
            self.write(s, control::BUS_WATCHDOG, &[watchdog])?;
            angles.push(self.servos[s].angle_of_raw(hold));
        }
        Ok(angles)
    }

    /// Where a servo stands, for messages: "-20.0° (raw 1820)".
    fn standing(&self, s: usize, raw: i32) -> String {
        format!(
            "{:.1}° (raw {raw})",
            self.servos[s].angle_of_raw(raw).to_degrees()
        )
    }

    fn limits(&self, s: usize) -> String {
        let servo = &self.servos[s];
        format!(
            "{:.1}°..{:.1}°",
            servo.min_rad.to_degrees(),
            servo.max_rad.to_degrees()
        )
    }

    /// The refusal: which joints stand where, and how to bring them back.
    fn outside_limits(&self, astray: &[usize], present: &[i32]) -> RigError {
        let each: Vec<String> = astray
            .iter()
            .map(|&s| {
                format!(
                    "{} stands at {}, outside its limits {}",
                    self.servos[s].label(),
                    self.standing(s, present[s]),
                    self.limits(s)
                )
            })
            .collect();
        RigError::StandsOutside {
            astray: each,
            speed_deg_s: recover_speed_deg_s(),
        }
    }

    /// Where the approach aims: just inside the limit nearest to `raw`.
    fn recovery_goal(&self, s: usize, raw: i32) -> i32 {
        let servo = &self.servos[s];
        let q = servo.angle_of_raw(raw);
        let margin = RECOVER_MARGIN_RAD.min(0.5 * (servo.max_rad - servo.min_rad));
        let aim = if q < servo.min_rad {
            servo.min_rad + margin
        } else {
            servo.max_rad - margin
        };
        servo.goal_raw(aim)
    }

    /// The slow approach: low Profile Velocity, the goal just inside the nearest limit, torque
    /// on, then wait (bounded) until every joint stands inside. On failure torque goes off.
    fn recover(&mut self, astray: &[usize], present: &mut [i32]) -> Result<(), RigError> {
        let speed = recover_speed_deg_s().to_radians();
        let mut travel_s: f64 = 0.0;
        for &s in astray {
            let goal = self.recovery_goal(s, present[s]);
            let servo = self.servos[s].clone();
            log::info!(
                "{} stands at {}, outside its limits {}: bringing it to {:.1}° at \
                 {:.1}°/s (--recover)",
                servo.label(),
                self.standing(s, present[s]),
                self.limits(s),
                servo.angle_of_raw(goal).to_degrees(),
                recover_speed_deg_s()
            );
            let velocity = match servo.profile_velocity {
                0 => RECOVER_VELOCITY,
                v => v.min(RECOVER_VELOCITY),
            };
            self.write(s, control::PROFILE_VELOCITY, &velocity.to_le_bytes())?;
            self.write(s, control::GOAL_POSITION, &goal.to_le_bytes())?;
            self.write(s, control::TORQUE_ENABLE, &[1])?;
            travel_s = travel_s
                .max((servo.angle_of_raw(goal) - servo.angle_of_raw(present[s])).abs() / speed);
        }
        let limit_s = travel_s + RECOVER_SLACK_S;
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(limit_s);
        loop {
            std::thread::sleep(std::time::Duration::from_millis(20));
            let mut all_inside = true;
            for &s in astray {
                present[s] = match self.read_raw(s) {
                    Ok(raw) => raw,
                    Err(e) => return Err(self.abandon_recovery(astray, e)),
                };
                let (lo, hi) = self.servos[s].raw_limits();
                all_inside &= (lo..=hi).contains(&present[s]);
            }
            if all_inside {
                break;
            }
            if std::time::Instant::now() > deadline {
                let stuck: Vec<String> = astray
                    .iter()
                    .map(|&s| {
                        format!(
                            "{} at {}",
                            self.servos[s].label(),
                            self.standing(s, present[s])
                        )
                    })
                    .collect();
                let e = RigError::RecoverFailed { limit_s, stuck };
                return Err(self.abandon_recovery(astray, e));
            }
        }
        for &s in astray {
            let velocity = self.servos[s].profile_velocity;
            self.write(s, control::PROFILE_VELOCITY, &velocity.to_le_bytes())?;
        }
        Ok(())
    }

    /// A failed approach: torque off again (best effort), and the error.
    fn abandon_recovery(&mut self, astray: &[usize], e: RigError) -> RigError {
        for &s in astray {
            let _ = self
                .bus
                .write(self.servos[s].id, control::TORQUE_ENABLE, &[0]);
        }
        e
    }

    /// Clears a possibly tripped Bus Watchdog and arms it again at `register` (20 ms units):
    /// after a pause in streaming longer than the watchdog, goals would be locked.
    pub(crate) fn rearm_watchdog(&mut self, register: u8) -> Result<(), RigError> {
        for s in 0..self.servos.len() {
            self.write(s, control::BUS_WATCHDOG, &[0])?;
            self.write(s, control::BUS_WATCHDOG, &[register])?;
        }
        Ok(())
    }

    /// The first servo whose Bus Watchdog has tripped (reads -1), if any.
    pub(crate) fn tripped_watchdog(&mut self) -> Result<Option<usize>, RigError> {
        for s in 0..self.servos.len() {
            let r = self
                .bus
                .read(self.servos[s].id, control::BUS_WATCHDOG, 1)
                .map_err(|e| self.fault(e))?;
            if r.data[0] as i8 == -1 {
                return Ok(Some(s));
            }
        }
        Ok(None)
    }

    fn read_raw(&mut self, s: usize) -> Result<i32, RigError> {
        let r = self
            .bus
            .read(self.servos[s].id, control::PRESENT_POSITION, 4)
            .map_err(|e| self.fault(e))?;
        if r.alert {
            return Err(self.hardware_fault(s));
        }
        Ok(i32::from_le_bytes([
            r.data[0], r.data[1], r.data[2], r.data[3],
        ]))
    }

    fn check_model(&mut self, s: usize, baud: u32) -> Result<(), RigError> {
        let servo = self.servos[s].clone();
        let found = self.bus.ping(servo.id).map_err(|e| match e {
            BusError::Timeout { after_ms, .. } => self.servo_fault(
                s,
                ServoProblem::Missing {
                    port: self.port.clone(),
                    id: servo.id,
                    after_ms,
                    baud,
                },
            ),
            e => self.fault(e),
        })?;
        let Some(name) = servo.model.as_deref() else {
            return Ok(());
        };
        match control::model_number(name) {
            Some(expected) if expected != found => Err(self.servo_fault(
                s,
                ServoProblem::WrongModel {
                    found,
                    name: name.to_string(),
                    expected,
                },
            )),
            Some(_) => Ok(()),
            None => {
                log::warn!(
                    "{}: model '{name}' is not in quell's table; the bus reports {} ({found})",
                    servo.label(),
                    control::model_name(found)
                );
                Ok(())
            }
        }
    }

    /// One Sync Write of Goal Position, each goal clamped to its joint's limits.
    pub(crate) fn send_goals(&mut self, goals: &[f64]) -> Result<(), RigError> {
        let mut data = Vec::with_capacity(4 * self.servos.len());
        for (servo, &g) in self.servos.iter().zip(goals) {
            data.extend_from_slice(&servo.goal_raw(g).to_le_bytes());
        }
        let ids = self.ids.clone();
        self.bus
            .sync_write(control::GOAL_POSITION, &ids, &data)
            .map_err(|e| self.fault(e))
    }

    /// One Sync Read of Present Position: joint angles, rad.
    pub(crate) fn read_positions(&mut self) -> Result<Vec<f64>, RigError> {
        let ids = self.ids.clone();
        let replies = self
            .bus
            .sync_read(&ids, control::PRESENT_POSITION, 4)
            .map_err(|e| self.fault(e))?;
        if let Some(s) = replies.iter().position(|r| r.alert) {
            return Err(self.hardware_fault(s));
        }
        Ok(self
            .servos
            .iter()
            .zip(&replies)
            .map(|(servo, r)| {
                servo.angle_of_raw(i32::from_le_bytes([
                    r.data[0], r.data[1], r.data[2], r.data[3],
                ]))
            })
            .collect())
    }

    /// Applies the exit policy to every servo, best effort: hold keeps torque on at the last
    /// goal and disarms the watchdog (no trip, no lock for the next session); release switches
    /// torque off. Returns what failed.
    pub fn close(&mut self, policy: TorqueOnExit) -> Vec<String> {
        let mut failures = Vec::new();
        for s in 0..self.servos.len() {
            let steps: &[(u16, u8)] = match policy {
                TorqueOnExit::Hold => &[(control::BUS_WATCHDOG, 0)],
                TorqueOnExit::Release => &[(control::BUS_WATCHDOG, 0), (control::TORQUE_ENABLE, 0)],
            };
            for &(address, value) in steps {
                if let Err(e) = self.bus.write(self.servos[s].id, address, &[value]) {
                    if e.id().is_none() {
                        failures.push(e.to_string()); // the port is gone: no use going on
                        return failures;
                    }
                    failures.push(format!("{}: {e}", self.servos[s].label()));
                    break;
                }
            }
        }
        failures
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo(direction: i32) -> Servo {
        Servo {
            id: 1,
            name: "shoulder".into(),
            model: None,
            zero_raw: 2048,
            direction,
            min_rad: 0.0,
            max_rad: 1.0,
            profile_velocity: 0,
            profile_acceleration: 0,
        }
    }

    #[test]
    fn joint_degrees_follow_direction_and_zero() {
        let s = servo(1);
        assert_eq!(s.to_raw(90f64.to_radians()), 2048 + 1024);
        assert!((s.angle_of_raw(2048 + 1024) - 90f64.to_radians()).abs() < 1e-12);
        let r = servo(-1);
        assert_eq!(r.to_raw(90f64.to_radians()), 2048 - 1024);
        assert!((r.angle_of_raw(2048 - 512) - 45f64.to_radians()).abs() < 1e-12);
        assert_eq!(r.label(), "servo 1 (shoulder)");
    }

    #[test]
    fn goals_never_leave_the_limits_in_raw_counts() {
        use proptest::prelude::*;
        let check = |direction: i32, zero_raw: i32, min_deg: f64, max_deg: f64, goal: f64| {
            let s = Servo {
                zero_raw,
                min_rad: min_deg.to_radians(),
                max_rad: max_deg.to_radians(),
                ..servo(direction)
            };
            let raw = s.goal_raw(goal);
            let q = s.angle_of_raw(raw);
            assert!(
                s.min_rad - 1e-12 <= q && q <= s.max_rad + 1e-12,
                "{direction} {zero_raw} {min_deg}..{max_deg}: goal {goal} went to raw {raw} = {}°",
                q.to_degrees()
            );
        };
        // 10° is not a whole number of counts: the limit raw rounds inward.
        check(1, 2048, -10.0, 10.0, 1.0);
        check(-1, 2048, -10.0, 10.0, -1.0);
        check(-1, 1000, 3.3, 47.1, f64::NAN);
        proptest!(ProptestConfig::with_cases(256), |(
            direction in prop_oneof![Just(1), Just(-1)],
            zero in 0i32..4096,
            min in -180.0f64..170.0,
            span in 0.1f64..180.0,
            goal in -4.0f64..4.0,
        )| {
            check(direction, zero, min, min + span, goal);
        });
        let s = servo(1);
        assert_eq!(s.raw_limits(), (2048, 2048 + 651)); // 1 rad is 651.9 counts: rounded in
        assert!(s.stands_inside(2047), "one count under the limit is on it");
        assert!(!s.stands_inside(2040));
    }
}
