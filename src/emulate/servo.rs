//! One emulated X-series servo: its control table, the instructions quell uses, position
//! moving toward the goal, the Bus Watchdog and hardware errors.

use crate::rig::dynamixel::control as ct;

/// Control table size (RAM and EEPROM areas of the X series fit in it).
const TABLE_BYTES: usize = 256;
/// First RAM address: below it is EEPROM, writable only with torque off.
const RAM_START: u16 = 64;
/// Firmware version reported by Ping.
const FIRMWARE: u8 = 45;
/// Speed with Profile Velocity 0 ("as fast as it can"), counts/s: about 46 rpm.
const MAX_SPEED_COUNTS_S: f64 = 46.0 / 60.0 * 4096.0;
/// Profile Velocity unit, rev/min.
const VELOCITY_UNIT_RPM: f64 = 0.229;

/// Status packet error numbers.
pub const ERR_INSTRUCTION: u8 = 2;
pub const ERR_CRC: u8 = 3;
pub const ERR_RANGE: u8 = 4;
pub const ERR_LENGTH: u8 = 5;
pub const ERR_ACCESS: u8 = 7;
/// Alert bit of the error byte.
pub const ALERT: u8 = 0x80;

/// An emulated servo.
#[derive(Debug, Clone)]
pub struct VirtualServo {
    pub id: u8,
    table: [u8; TABLE_BYTES],
    /// Position, counts (fractional while moving).
    position: f64,
    /// Emulator time of the last instruction that reached this servo, s.
    last_heard: f64,
}

/// What a write did, for the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteOutcome {
    Done,
    /// Refused with this error number.
    Refused(u8),
}

impl VirtualServo {
    /// A servo of `model` at rest at raw position `position`, torque off.
    pub fn new(id: u8, model: u16, position: i32) -> Self {
        let mut s = Self {
            id,
            table: [0; TABLE_BYTES],
            position: f64::from(position),
            last_heard: 0.0,
        };
        s.put(ct::MODEL_NUMBER, &model.to_le_bytes());
        s.table[6] = FIRMWARE;
        s.table[7] = id;
        s.table[usize::from(ct::RETURN_DELAY_TIME)] = 250; // factory default: 500 µs
        s.table[usize::from(ct::OPERATING_MODE)] = ct::POSITION_MODE;
        s.put(ct::GOAL_POSITION, &position.to_le_bytes());
        s.sync_present();
        s
    }

    fn put(&mut self, address: u16, bytes: &[u8]) {
        let a = usize::from(address);
        self.table[a..a + bytes.len()].copy_from_slice(bytes);
    }

    fn u32_at(&self, address: u16) -> u32 {
        let a = usize::from(address);
        u32::from_le_bytes([
            self.table[a],
            self.table[a + 1],
            self.table[a + 2],
            self.table[a + 3],
        ])
    }

    fn sync_present(&mut self) {
        let raw = self.position.round() as i32;
        self.put(ct::PRESENT_POSITION, &raw.to_le_bytes());
    }

    pub fn model(&self) -> u16 {
        u16::from_le_bytes([self.table[0], self.table[1]])
    }

    pub fn torque_on(&self) -> bool {
        self.table[usize::from(ct::TORQUE_ENABLE)] == 1
    }

    pub fn hardware_error(&self) -> u8 {
        self.table[usize::from(ct::HARDWARE_ERROR_STATUS)]
    }

    /// The Bus Watchdog register, signed.
    pub fn watchdog(&self) -> i8 {
        self.table[usize::from(ct::BUS_WATCHDOG)] as i8
    }

    pub fn goal(&self) -> i32 {
        self.u32_at(ct::GOAL_POSITION) as i32
    }

    /// The error byte of every status packet: the alert bit while a hardware error stands.
    pub fn error_byte(&self, error: u8) -> u8 {
        if self.hardware_error() != 0 {
            error | ALERT
        } else {
            error
        }
    }

    /// An instruction reached this servo at `now`.
    pub fn heard(&mut self, now: f64) {
        self.last_heard = now;
    }

    /// Ping's parameters.
    pub fn ping(&self) -> Vec<u8> {
        let mut p = self.table[0..2].to_vec();
        p.push(FIRMWARE);
        p
    }

    pub fn read(&self, address: u16, len: u16) -> Result<Vec<u8>, u8> {
        let (a, n) = (usize::from(address), usize::from(len));
        if n == 0 || a + n > TABLE_BYTES {
            return Err(ERR_RANGE);
        }
        Ok(self.table[a..a + n].to_vec())
    }

    /// A write as the firmware checks it: EEPROM only with torque off, goals locked after a
    /// watchdog trip, torque refused while a hardware error stands.
    pub fn write(&mut self, address: u16, data: &[u8]) -> WriteOutcome {
        let a = usize::from(address);
        if data.is_empty() || a + data.len() > TABLE_BYTES {
            return WriteOutcome::Refused(ERR_LENGTH);
        }
        let touches = |reg: u16, len: usize| {
            let r = usize::from(reg);
            a < r + len && r < a + data.len()
        };
        if address < RAM_START && self.torque_on() {
            return WriteOutcome::Refused(ERR_ACCESS);
        }
        if touches(ct::GOAL_POSITION, 4) && self.watchdog() == -1 {
            return WriteOutcome::Refused(ERR_ACCESS);
        }
        if touches(ct::TORQUE_ENABLE, 1) {
            let v = data[usize::from(ct::TORQUE_ENABLE) - a];
            if v > 1 {
                return WriteOutcome::Refused(ERR_RANGE);
            }
            if v == 1 && self.hardware_error() != 0 {
                return WriteOutcome::Refused(ERR_ACCESS);
            }
        }
        if touches(ct::BUS_WATCHDOG, 1) {
            let v = data[usize::from(ct::BUS_WATCHDOG) - a] as i8;
            if !(0..=127).contains(&v) {
                return WriteOutcome::Refused(ERR_RANGE);
            }
        }
        if touches(ct::PRESENT_POSITION, 4) || touches(ct::HARDWARE_ERROR_STATUS, 1) {
            return WriteOutcome::Refused(ERR_ACCESS); // read-only
        }
        self.table[a..a + data.len()].copy_from_slice(data);
        WriteOutcome::Done
    }

    /// Reboot: torque off, errors and the watchdog cleared, holding where it is.
    pub fn reboot(&mut self) {
        self.table[usize::from(ct::TORQUE_ENABLE)] = 0;
        self.table[usize::from(ct::HARDWARE_ERROR_STATUS)] = 0;
        self.table[usize::from(ct::BUS_WATCHDOG)] = 0;
        let raw = self.position.round() as i32;
        self.put(ct::GOAL_POSITION, &raw.to_le_bytes());
    }

    /// Injects a hardware error (overload): the firmware switches torque off.
    pub fn fail_hardware(&mut self) {
        self.table[usize::from(ct::HARDWARE_ERROR_STATUS)] = 0x20;
        self.table[usize::from(ct::TORQUE_ENABLE)] = 0;
    }

    /// Puts the servo where something outside measured it (the coupled simulated arm), raw
    /// counts, fractional.
    pub fn set_position(&mut self, raw: f64) {
        self.position = raw;
        self.sync_present();
    }

    /// Puts the servo, at rest, at raw position `raw` (where it was left with torque off): its
    /// goal reads the same, as after power-up.
    pub fn stand_at(&mut self, raw: i32) {
        self.put(ct::GOAL_POSITION, &raw.to_le_bytes());
        self.set_position(f64::from(raw));
    }

    /// Lets `dt` seconds pass at emulator time `now`; true when the watchdog tripped now.
    pub fn step(&mut self, now: f64, dt: f64) -> bool {
        let mut tripped = false;
        let wd = self.watchdog();
        if self.torque_on() && wd > 0 && now - self.last_heard > f64::from(wd) * 0.020 {
            // Stop where it is; goals are locked until 0 is written.
            self.table[usize::from(ct::BUS_WATCHDOG)] = 0xFF;
            let raw = self.position.round() as i32;
            self.put(ct::GOAL_POSITION, &raw.to_le_bytes());
            tripped = true;
        }
        if self.torque_on() {
            let pv = self.u32_at(ct::PROFILE_VELOCITY);
            let speed = if pv == 0 {
                MAX_SPEED_COUNTS_S
            } else {
                (f64::from(pv) * VELOCITY_UNIT_RPM / 60.0 * 4096.0).min(MAX_SPEED_COUNTS_S)
            };
            let error = f64::from(self.goal()) - self.position;
            self.position += error.clamp(-speed * dt, speed * dt);
        }
        self.sync_present();
        tripped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watchdog_trips_and_locks_goals_until_cleared() {
        let mut s = VirtualServo::new(1, 1000, 2048);
        assert_eq!(s.write(ct::TORQUE_ENABLE, &[1]), WriteOutcome::Done);
        assert_eq!(s.write(ct::BUS_WATCHDOG, &[5]), WriteOutcome::Done);
        s.heard(0.0);
        assert!(!s.step(0.05, 0.05));
        assert!(s.step(0.2, 0.15));
        assert_eq!(s.watchdog(), -1);
        assert_eq!(
            s.write(ct::GOAL_POSITION, &3000i32.to_le_bytes()),
            WriteOutcome::Refused(ERR_ACCESS)
        );
        assert_eq!(s.write(ct::BUS_WATCHDOG, &[0]), WriteOutcome::Done);
        assert_eq!(
            s.write(ct::GOAL_POSITION, &3000i32.to_le_bytes()),
            WriteOutcome::Done
        );
    }

    #[test]
    fn position_moves_toward_the_goal_at_its_speed() {
        let mut s = VirtualServo::new(1, 1000, 2048);
        s.write(ct::TORQUE_ENABLE, &[1]);
        s.write(ct::GOAL_POSITION, &2148i32.to_le_bytes());
        s.step(0.01, 0.01);
        let moved =
            i32::from_le_bytes(s.read(ct::PRESENT_POSITION, 4).unwrap().try_into().unwrap());
        assert!((2048 + 20..2048 + 40).contains(&moved), "{moved}");
        for k in 2..100 {
            s.step(k as f64 * 0.01, 0.01);
        }
        assert_eq!(
            s.read(ct::PRESENT_POSITION, 4).unwrap(),
            2148i32.to_le_bytes()
        );
    }

    #[test]
    fn eeprom_is_locked_with_torque_on() {
        let mut s = VirtualServo::new(1, 1000, 2048);
        s.write(ct::TORQUE_ENABLE, &[1]);
        assert_eq!(
            s.write(ct::OPERATING_MODE, &[3]),
            WriteOutcome::Refused(ERR_ACCESS)
        );
    }
}
