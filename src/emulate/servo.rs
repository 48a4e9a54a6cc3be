//! One emulated X-series servo: its control table checked on every write as the firmware
//! does (access, whole items, EEPROM lock, ranges and limits), a profile generator moving it
//! toward its goal, the live items (Present Position and Velocity, Moving, Moving Status,
//! Realtime Tick), the Bus Watchdog, hardware errors, Reg Write/Action, Clear, Reboot and
//! Factory Reset.
#![allow(
    clippy::indexing_slicing,
    reason = "the servo's control table: addresses are the model's and a write is checked to fit the table before it is copied"
)]

use super::table::{
    self, Access, Initial, Item, ModelSpec, RAM_START, Range, TABLE_BYTES, addr, mode,
};

/// Status packet error numbers (Protocol 2.0).
pub(crate) const ERR_RESULT_FAIL: u8 = 1;
pub(crate) const ERR_INSTRUCTION: u8 = 2;
pub(crate) const ERR_CRC: u8 = 3;
pub(crate) const ERR_RANGE: u8 = 4;
pub(crate) const ERR_LENGTH: u8 = 5;
pub(crate) const ERR_LIMIT: u8 = 6;
pub(crate) const ERR_ACCESS: u8 = 7;
/// Alert bit of the error byte.
pub(crate) const ALERT: u8 = 0x80;

/// Velocity unit (Profile Velocity, Present Velocity…), rev/min.
const VELOCITY_UNIT_RPM: f64 = 0.229;
/// Profile Acceleration unit, rev/min².
const ACCELERATION_UNIT_RPM2: f64 = 214.577;
const COUNTS_PER_REV: f64 = 4096.0;
/// Goal Position range of the multi-turn modes: ±256 rev.
const MULTI_TURN_GOAL: i64 = 1_048_575;
/// What a servo on a 12 V bench supply reports.
const INPUT_VOLTAGE_DV: u16 = 120;
const TEMPERATURE_C: u8 = 30;
/// Control Table Backup's fixed parameters after the option ("CTRL").
pub(crate) const BACKUP_KEY: [u8; 4] = [0x43, 0x54, 0x52, 0x4C];
/// Clear's parameters: reset the multi-turn count ("DXL\"" after option 0x01).
pub(crate) const CLEAR_MULTI_TURN: [u8; 5] = [0x01, 0x44, 0x58, 0x4C, 0x22];

/// Moving Status bits.
const IN_POSITION: u8 = 0x01;
const PROFILE_ONGOING: u8 = 0x02;
const PROFILE_RECTANGULAR: u8 = 0x10;
const PROFILE_TRIANGULAR: u8 = 0x20;
const PROFILE_TRAPEZOIDAL: u8 = 0x30;

/// An emulated servo.
#[derive(Debug, Clone)]
pub struct VirtualServo {
    spec: ModelSpec,
    items: Vec<Item>,
    table: Vec<u8>,
    /// Where the horn is, counts (fractional while moving; set from outside when coupled).
    position: f64,
    /// Position at the previous step, for Present Velocity when moved from outside.
    last_position: f64,
    /// Moved by something outside (the coupled simulated arm), not by its own trajectory.
    moved_from_outside: bool,
    /// Measured velocity, counts/s.
    velocity: f64,
    /// The profile generator's output: Position and Velocity Trajectory, counts and counts/s.
    trajectory: f64,
    trajectory_velocity: f64,
    profile_ongoing: bool,
    profile_type: u8,
    /// Emulator time of the last instruction that reached this servo, s.
    last_heard: f64,
    /// A Reg Write waiting for Action: address and data.
    registered: Option<(u16, Vec<u8>)>,
    /// What Control Table Backup stored: (address, bytes) of each item it keeps.
    backup: Option<Vec<(u16, Vec<u8>)>>,
}

/// What a write did, for the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteOutcome {
    Done,
    /// Refused with this error number; nothing was written.
    Refused(u8),
}

impl WriteOutcome {
    pub fn result(self) -> Result<(), u8> {
        match self {
            WriteOutcome::Done => Ok(()),
            WriteOutcome::Refused(e) => Err(e),
        }
    }
}

/// The name of an error number, for the log.
pub(crate) fn error_name(error: u8) -> &'static str {
    match error & 0x7F {
        ERR_RESULT_FAIL => "result fail",
        ERR_INSTRUCTION => "instruction error",
        ERR_CRC => "CRC error",
        ERR_RANGE => "data range error",
        ERR_LENGTH => "data length error",
        ERR_LIMIT => "data limit error",
        ERR_ACCESS => "access error",
        _ => "error",
    }
}

impl VirtualServo {
    /// A servo of `model` at rest at raw position `position`, torque off, its control table at
    /// factory values except the ID (and a 1 Mbaud bus; see [`Self::set_baud_register`]).
    pub fn new(id: u8, model: u16, position: i32) -> Self {
        let spec = ModelSpec::of(model);
        let mut s = Self {
            spec,
            items: spec.items(),
            table: vec![0; TABLE_BYTES],
            position: f64::from(position),
            last_position: f64::from(position),
            moved_from_outside: false,
            velocity: 0.0,
            trajectory: f64::from(position),
            trajectory_velocity: 0.0,
            profile_ongoing: false,
            profile_type: 0,
            last_heard: 0.0,
            registered: None,
            backup: None,
        };
        s.reset_area(|_| true);
        s.put(addr::ID, &[id]);
        s.set_baud_register(table::baud_register(1_000_000).unwrap_or(3));
        s.boot();
        s
    }

    /// Sets the Baud Rate register, as when the servo was configured for its bus.
    pub(crate) fn set_baud_register(&mut self, register: u8) {
        self.put(addr::BAUD_RATE, &[register]);
    }

    fn put(&mut self, address: u16, bytes: &[u8]) {
        let a = usize::from(address);
        self.table[a..a + bytes.len()].copy_from_slice(bytes);
    }

    fn item_at(&self, address: u16) -> Option<Item> {
        let i = self.items.partition_point(|it| it.end() <= address);
        self.items
            .get(i)
            .copied()
            .filter(|it| it.address <= address)
    }

    /// The value of the item at `address`.
    fn value(&self, address: u16) -> i64 {
        let item = self.item_at(address).expect("a defined item");
        let (a, e) = (usize::from(item.address), usize::from(item.end()));
        item.decode(&self.table[a..e])
    }

    fn set(&mut self, address: u16, value: i64) {
        let item = self.item_at(address).expect("a defined item");
        let bytes = value.to_le_bytes();
        self.put(item.address, &bytes[..usize::from(item.size)]);
    }

    /// Items matching `which` back to their initial values (the Live ones are set by `boot`).
    fn reset_area(&mut self, which: impl Fn(&Item) -> bool) {
        for item in self.items.clone() {
            if !which(&item) {
                continue;
            }
            match item.initial {
                Initial::Value(v) => self.set(item.address, v),
                Initial::SameAs(other) => {
                    let v = self.value(other);
                    self.set(item.address, v);
                }
                Initial::Live => {}
            }
        }
    }

    /// What a servo does at power-up: RAM at its initial values, holding where it stands.
    fn boot(&mut self) {
        self.reset_area(|i| !i.is_eeprom());
        self.put(addr::BACKUP_READY, &[u8::from(self.backup.is_some())]);
        let raw = self.position.round() as i64;
        self.set(addr::GOAL_POSITION, raw);
        self.trajectory = self.position;
        self.trajectory_velocity = 0.0;
        self.velocity = 0.0;
        self.last_position = self.position;
        self.profile_ongoing = false;
        self.profile_type = 0;
        self.registered = None;
        self.set(addr::PRESENT_INPUT_VOLTAGE, INPUT_VOLTAGE_DV.into());
        self.set(addr::PRESENT_TEMPERATURE, TEMPERATURE_C.into());
        self.sync_present();
    }

    fn sync_present(&mut self) {
        self.set(addr::PRESENT_POSITION, self.position.round() as i64);
        self.set(addr::PRESENT_VELOCITY, to_velocity_units(self.velocity));
        self.set(addr::POSITION_TRAJECTORY, self.trajectory.round() as i64);
        self.set(
            addr::VELOCITY_TRAJECTORY,
            to_velocity_units(self.trajectory_velocity),
        );
        let moving = self.profile_ongoing
            || to_velocity_units(self.velocity).abs() > self.value(addr::MOVING_THRESHOLD);
        self.set(addr::MOVING, i64::from(moving));
        let mut status = 0;
        if self.position_mode() {
            status |= self.profile_type;
            if self.profile_ongoing {
                status |= PROFILE_ONGOING;
            } else if (f64::from(self.goal()) - self.position).abs() <= 1.0 {
                status |= IN_POSITION;
            }
        }
        self.set(addr::MOVING_STATUS, status.into());
    }

    pub fn id(&self) -> u8 {
        self.table[usize::from(addr::ID)]
    }

    pub fn model(&self) -> u16 {
        self.spec.number
    }

    pub(crate) fn torque_on(&self) -> bool {
        self.table[usize::from(addr::TORQUE_ENABLE)] == 1
    }

    pub(crate) fn hardware_error(&self) -> u8 {
        self.table[usize::from(addr::HARDWARE_ERROR_STATUS)]
    }

    /// The Bus Watchdog register, signed: -1 after a trip.
    pub fn watchdog(&self) -> i8 {
        self.table[usize::from(addr::BUS_WATCHDOG)] as i8
    }

    pub fn goal(&self) -> i32 {
        self.value(addr::GOAL_POSITION) as i32
    }

    /// 0: answers Ping only; 1: Ping and reads; 2: everything.
    pub(crate) fn status_return_level(&self) -> u8 {
        self.table[usize::from(addr::STATUS_RETURN_LEVEL)]
    }

    /// Return Delay Time, s (the register counts 2 µs).
    pub(crate) fn return_delay_s(&self) -> f64 {
        f64::from(self.table[usize::from(addr::RETURN_DELAY_TIME)]) * 2e-6
    }

    /// The Secondary ID it also listens to (253-255: none).
    pub(crate) fn secondary_id(&self) -> Option<u8> {
        let id = self.table[12];
        (id <= 252).then_some(id)
    }

    /// Its bit rate, from the Baud Rate register.
    pub fn baud(&self) -> u32 {
        table::baud_of_register(self.table[usize::from(addr::BAUD_RATE)])
    }

    /// Whether it speaks Protocol 2.0 (Protocol Type 2); with 1 it no longer hears this bus.
    pub(crate) fn speaks_protocol_2(&self) -> bool {
        self.table[usize::from(addr::PROTOCOL_TYPE)] == 2
    }

    fn position_mode(&self) -> bool {
        matches!(
            self.value(addr::OPERATING_MODE),
            mode::POSITION | mode::EXTENDED_POSITION | mode::CURRENT_BASED_POSITION
        )
    }

    /// The error byte of every status packet: the alert bit while a hardware error stands.
    pub(crate) fn error_byte(&self, error: u8) -> u8 {
        if self.hardware_error() != 0 {
            error | ALERT
        } else {
            error
        }
    }

    /// An instruction reached this servo at `now`.
    pub(crate) fn heard(&mut self, now: f64) {
        self.last_heard = now;
    }

    /// Ping's parameters.
    pub fn ping(&self) -> Vec<u8> {
        let mut p = self.model().to_le_bytes().to_vec();
        p.push(table::FIRMWARE);
        p
    }

    /// `len` bytes from `address`; an Indirect Data byte reads the address it points at, and
    /// gaps between items read 0. Outside the control table, or with no item at all in the
    /// range: Access Error.
    pub fn read(&self, address: u16, len: u16) -> Result<Vec<u8>, u8> {
        let end = usize::from(address) + usize::from(len);
        if len == 0 {
            return Err(ERR_LENGTH);
        }
        if end > TABLE_BYTES || (address..address + len).all(|a| self.item_at(a).is_none()) {
            return Err(ERR_ACCESS);
        }
        Ok((address..address + len)
            .map(|a| self.table[usize::from(self.resolve(a))])
            .collect())
    }

    /// Where a byte really lives: an Indirect Data byte is the byte its Indirect Address holds.
    fn resolve(&self, address: u16) -> u16 {
        match self.item_at(address) {
            Some(item) if item.is_indirect_data() => {
                let n = if address < 578 {
                    address - 224
                } else {
                    address - 634 + 28
                };
                let pointer = if n < 28 {
                    168 + 2 * n
                } else {
                    578 + 2 * (n - 28)
                };
                let target = self.value(pointer) as u16;
                if usize::from(target) < TABLE_BYTES {
                    target
                } else {
                    address
                }
            }
            _ => address,
        }
    }

    /// A write as the firmware checks it: all or nothing.
    pub fn write(&mut self, address: u16, data: &[u8]) -> WriteOutcome {
        match self.plan(address, data) {
            Ok(runs) => {
                for (a, bytes) in runs {
                    self.apply(a, &bytes);
                }
                WriteOutcome::Done
            }
            Err(e) => WriteOutcome::Refused(e),
        }
    }

    /// The write as runs of bytes on real addresses (Indirect Data resolved), each checked.
    fn plan(&self, address: u16, data: &[u8]) -> Result<Vec<(u16, Vec<u8>)>, u8> {
        if data.is_empty() {
            return Err(ERR_LENGTH);
        }
        if usize::from(address) + data.len() > TABLE_BYTES {
            return Err(ERR_ACCESS);
        }
        let mut runs: Vec<(u16, Vec<u8>, bool)> = Vec::new();
        for (k, &byte) in data.iter().enumerate() {
            let a = address + k as u16;
            let target = self.resolve(a);
            let indirect = target != a;
            match runs.last_mut() {
                Some((start, bytes, ind))
                    if *ind == indirect && *start as usize + bytes.len() == target as usize =>
                {
                    bytes.push(byte);
                }
                _ => runs.push((target, vec![byte], indirect)),
            }
        }
        for (a, bytes, _) in &runs {
            self.check(*a, bytes)?;
        }
        Ok(runs.into_iter().map(|(a, b, _)| (a, b)).collect())
    }

    /// The firmware's checks of a write to real addresses, in its order: whole defined items,
    /// writable, EEPROM unlocked, goals unlocked, each value in its range and limits.
    fn check(&self, address: u16, data: &[u8]) -> Result<(), u8> {
        let end = address + data.len() as u16;
        let mut items = Vec::new();
        let mut a = address;
        while a < end {
            let item = self.item_at(a).ok_or(ERR_ACCESS)?; // not defined
            if item.address != a || item.end() > end {
                return Err(ERR_LENGTH); // part of a multi-byte item
            }
            items.push(item);
            a = item.end();
        }
        if items.iter().any(|i| i.access == Access::R) {
            return Err(ERR_ACCESS);
        }
        if self.torque_on() && items.iter().any(Item::is_eeprom) {
            return Err(ERR_ACCESS);
        }
        let goals = [
            addr::GOAL_PWM,
            addr::GOAL_CURRENT,
            addr::GOAL_VELOCITY,
            addr::GOAL_POSITION,
        ];
        if self.watchdog() == -1 && items.iter().any(|i| goals.contains(&i.address)) {
            return Err(ERR_RANGE); // goals read-only after a trip: the manual's Data Range Error
        }
        for item in &items {
            let from = usize::from(item.address - address);
            let v = item.decode(&data[from..from + usize::from(item.size)]);
            self.check_range(item, v)?;
            if item.address == addr::TORQUE_ENABLE && v == 1 && self.hardware_error() != 0 {
                return Err(ERR_RESULT_FAIL); // "if Torque cannot be enabled": Result Fail
            }
        }
        Ok(())
    }

    fn check_range(&self, item: &Item, v: i64) -> Result<(), u8> {
        let within = |lo: i64, hi: i64, error: u8| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(error)
            }
        };
        match item.range {
            Range::Any => Ok(()),
            Range::Span(lo, hi) => within(lo, hi, ERR_RANGE),
            Range::OneOf(values) => {
                if values.contains(&v) {
                    Ok(())
                } else {
                    Err(ERR_RANGE)
                }
            }
            Range::WithinLimit(limit) => {
                let limit = self.value(limit);
                within(-limit, limit, ERR_LIMIT)
            }
            Range::GoalPosition if self.value(addr::OPERATING_MODE) == mode::POSITION => within(
                self.value(addr::MIN_POSITION_LIMIT),
                self.value(addr::MAX_POSITION_LIMIT),
                ERR_LIMIT,
            ),
            Range::GoalPosition => within(-MULTI_TURN_GOAL, MULTI_TURN_GOAL, ERR_RANGE),
            Range::IndirectAddress => {
                within(i64::from(RAM_START), TABLE_BYTES as i64 - 1, ERR_RANGE)
            }
        }
    }

    /// Writes checked bytes, with what the firmware does on top.
    fn apply(&mut self, address: u16, data: &[u8]) {
        let end = address + data.len() as u16;
        let touches = |reg: u16| (address..end).contains(&reg);
        let mode_before = self.value(addr::OPERATING_MODE);
        let offset_before = self.value(addr::HOMING_OFFSET);
        let torque_before = self.torque_on();
        self.put(address, data);
        if touches(addr::OPERATING_MODE) && self.value(addr::OPERATING_MODE) != mode_before {
            // The manual: switching mode resets the profile and the PWM/current goals.
            self.set(addr::PROFILE_VELOCITY, 0);
            self.set(addr::PROFILE_ACCELERATION, 0);
            let (pwm, current) = (self.value(addr::PWM_LIMIT), self.value(addr::CURRENT_LIMIT));
            self.set(addr::GOAL_PWM, pwm);
            self.set(addr::GOAL_CURRENT, current);
        }
        // Present Position = the horn's position + Homing Offset: the whole frame moves.
        let shift = (self.value(addr::HOMING_OFFSET) - offset_before) as f64;
        self.position += shift;
        self.last_position += shift;
        self.trajectory += shift;
        if touches(addr::TORQUE_ENABLE) && self.torque_on() != torque_before {
            self.trajectory = self.position;
            self.trajectory_velocity = 0.0;
            self.profile_ongoing = false;
        }
        if touches(addr::GOAL_POSITION) && self.torque_on() && self.position_mode() {
            self.start_profile();
        }
        self.sync_present();
    }

    /// A new Goal Position: which profile reaches it (Moving Status bits 4-5).
    fn start_profile(&mut self) {
        let pv = self.value(addr::PROFILE_VELOCITY);
        let pa = self.value(addr::PROFILE_ACCELERATION);
        self.profile_type = if pv == 0 {
            0
        } else if pa == 0 {
            PROFILE_RECTANGULAR
        } else {
            let (v, a) = (self.max_speed(), self.acceleration());
            let distance = (f64::from(self.goal()) - self.trajectory).abs();
            if v * v / a <= distance {
                PROFILE_TRAPEZOIDAL
            } else {
                PROFILE_TRIANGULAR
            }
        };
        self.profile_ongoing = true;
    }

    /// Profile Velocity as counts/s (0: as fast as the motor goes).
    fn max_speed(&self) -> f64 {
        let no_load = rpm_to_counts(self.spec.no_load_rpm);
        match self.value(addr::PROFILE_VELOCITY) {
            0 => no_load,
            pv => rpm_to_counts(pv as f64 * VELOCITY_UNIT_RPM).min(no_load),
        }
    }

    /// Profile Acceleration as counts/s² (0: infinite).
    fn acceleration(&self) -> f64 {
        match self.value(addr::PROFILE_ACCELERATION) {
            0 => f64::INFINITY,
            pa => pa as f64 * ACCELERATION_UNIT_RPM2 / 3600.0 * COUNTS_PER_REV,
        }
    }

    /// Reg Write: checked when Action runs it, as the firmware does.
    pub(crate) fn reg_write(&mut self, address: u16, data: &[u8]) {
        self.registered = Some((address, data.to_vec()));
        self.put(addr::REGISTERED_INSTRUCTION, &[1]);
    }

    /// Action: the registered write, or `None` when nothing was registered.
    pub fn action(&mut self) -> Option<(u16, Vec<u8>, WriteOutcome)> {
        let (address, data) = self.registered.take()?;
        self.put(addr::REGISTERED_INSTRUCTION, &[0]);
        let outcome = self.write(address, &data);
        Some((address, data, outcome))
    }

    /// Clear with these parameters: only the multi-turn reset, only while stopped.
    pub fn clear(&mut self, params: &[u8]) -> Result<(), u8> {
        if params != CLEAR_MULTI_TURN || self.value(addr::MOVING) != 0 {
            return Err(ERR_RESULT_FAIL);
        }
        let turn = self.position.rem_euclid(COUNTS_PER_REV);
        let shift = turn - self.position;
        self.position = turn;
        self.last_position += shift;
        self.trajectory += shift;
        let goal = (f64::from(self.goal()) + shift).round() as i64;
        self.set(addr::GOAL_POSITION, goal);
        self.sync_present();
        Ok(())
    }

    /// Control Table Backup: 0x01 stores the EEPROM area, the gains, the profile and the
    /// Indirect Addresses; 0x02 puts the stored EEPROM back (the caller then reboots it).
    /// Only with torque off, else Result Fail.
    pub(crate) fn backup(&mut self, params: &[u8]) -> Result<u8, u8> {
        let (&option, key) = params.split_first().ok_or(ERR_RESULT_FAIL)?;
        if key != BACKUP_KEY || self.torque_on() {
            return Err(ERR_RESULT_FAIL);
        }
        let kept = |i: &Item| {
            i.is_eeprom()
                || (76..=90).contains(&i.address)
                || [addr::PROFILE_ACCELERATION, addr::PROFILE_VELOCITY].contains(&i.address)
                || i.range == Range::IndirectAddress
        };
        match option {
            0x01 => {
                let stored = self
                    .items
                    .iter()
                    .filter(|i| i.access == Access::RW && kept(i))
                    .map(|i| {
                        let (a, e) = (usize::from(i.address), usize::from(i.end()));
                        (i.address, self.table[a..e].to_vec())
                    })
                    .collect();
                self.backup = Some(stored);
                self.put(addr::BACKUP_READY, &[1]);
            }
            0x02 => {
                let stored = self.backup.clone().ok_or(ERR_RESULT_FAIL)?;
                for (a, bytes) in stored.iter().filter(|(a, _)| *a < RAM_START) {
                    self.put(*a, bytes);
                }
            }
            _ => return Err(ERR_RESULT_FAIL),
        }
        Ok(option)
    }

    /// Reboot: RAM back to its initial values (torque off, errors and the watchdog cleared),
    /// EEPROM kept, holding where it stands.
    pub(crate) fn reboot(&mut self) {
        self.boot();
    }

    /// Factory Reset: 0xFF everything, 0x01 all but the ID, 0x02 all but the ID and baud;
    /// then a reboot.
    pub(crate) fn factory_reset(&mut self, option: u8) -> Result<(), u8> {
        let keep: &[u16] = match option {
            0xFF => &[],
            0x01 => &[addr::ID],
            0x02 => &[addr::ID, addr::BAUD_RATE],
            _ => return Err(ERR_RANGE),
        };
        self.reset_area(|i| i.is_eeprom() && !keep.contains(&i.address));
        self.boot();
        Ok(())
    }

    /// Injects a hardware error (overload): the firmware switches torque off.
    pub(crate) fn fail_hardware(&mut self) {
        self.table[usize::from(addr::HARDWARE_ERROR_STATUS)] = 0x20;
        self.table[usize::from(addr::TORQUE_ENABLE)] = 0;
        self.profile_ongoing = false;
    }

    /// Puts the servo where something outside measured it (the coupled simulated arm), raw
    /// counts, fractional.
    pub(crate) fn set_position(&mut self, raw: f64) {
        self.position = raw;
        self.moved_from_outside = true;
        self.sync_present();
    }

    /// Puts the servo, at rest, at raw position `raw` (where it was left with torque off): its
    /// goal reads the same, as after power-up.
    pub fn stand_at(&mut self, raw: i32) {
        self.position = f64::from(raw);
        self.boot();
    }

    /// Lets `dt` seconds pass at emulator time `now`; true when the watchdog tripped now.
    pub fn step(&mut self, now: f64, dt: f64) -> bool {
        let tripped = self.watch(now);
        self.advance(now, dt);
        tripped
    }

    /// Judges the Bus Watchdog at `now`; true when it tripped now.
    pub fn watch(&mut self, now: f64) -> bool {
        let wd = self.watchdog();
        if !(self.torque_on() && wd > 0 && now - self.last_heard > f64::from(wd) * 0.020) {
            return false;
        }
        // Stop where it is; goals are locked until 0 is written.
        self.table[usize::from(addr::BUS_WATCHDOG)] = 0xFF;
        self.set(addr::GOAL_POSITION, self.position.round() as i64);
        self.trajectory = self.position;
        self.trajectory_velocity = 0.0;
        self.profile_ongoing = false;
        true
    }

    /// Lets `dt` seconds of motion pass, up to emulator time `now`.
    pub fn advance(&mut self, now: f64, dt: f64) {
        if dt > 0.0 {
            self.advance_trajectory(dt);
            self.velocity = if self.moved_from_outside {
                (self.position - self.last_position) / dt
            } else {
                self.trajectory_velocity
            };
            self.last_position = self.position;
        }
        self.set(
            addr::REALTIME_TICK,
            ((now * 1000.0) as i64).rem_euclid(32768),
        );
        self.sync_present();
    }

    /// The profile generator, and an ideal motor following it.
    fn advance_trajectory(&mut self, dt: f64) {
        if !self.torque_on() {
            self.trajectory = self.position;
            self.trajectory_velocity = 0.0;
            return;
        }
        let a = self.acceleration();
        let v_target = if self.position_mode() {
            let error = f64::from(self.goal()) - self.trajectory;
            let braking = if a.is_finite() {
                (2.0 * a * error.abs()).sqrt()
            } else {
                f64::INFINITY
            };
            error.signum() * self.max_speed().min(braking)
        } else if self.value(addr::OPERATING_MODE) == mode::VELOCITY {
            rpm_to_counts(self.value(addr::GOAL_VELOCITY) as f64 * VELOCITY_UNIT_RPM)
        } else {
            0.0 // current and PWM control: no model of the load, so it stays
        };
        let v = if a.is_finite() {
            let dv = (v_target - self.trajectory_velocity).clamp(-a * dt, a * dt);
            self.trajectory_velocity + dv
        } else {
            v_target
        };
        let mut next = self.trajectory + v * dt;
        let mut v = v;
        if self.position_mode() {
            let goal = f64::from(self.goal());
            let passed = (goal - self.trajectory).signum() != (goal - next).signum();
            if passed || (goal - next).abs() < 1e-6 {
                next = goal;
                v = 0.0;
                self.profile_ongoing = false;
            }
        }
        self.trajectory = next;
        self.trajectory_velocity = v;
        if !self.moved_from_outside {
            self.position = next; // an ideal motor; when coupled, the arm says where it is
        }
    }
}

fn rpm_to_counts(rpm: f64) -> f64 {
    rpm / 60.0 * COUNTS_PER_REV
}

/// counts/s in the 0.229 rpm unit of Present Velocity.
fn to_velocity_units(counts_s: f64) -> i64 {
    (counts_s / COUNTS_PER_REV * 60.0 / VELOCITY_UNIT_RPM).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::dynamixel::control as ct;

    fn xh540() -> VirtualServo {
        VirtualServo::new(1, 1100, 2048)
    }

    fn read_i32(s: &VirtualServo, address: u16) -> i32 {
        i32::from_le_bytes(s.read(address, 4).unwrap().try_into().unwrap())
    }

    #[test]
    fn the_watchdog_trips_and_locks_goals_until_cleared() {
        let mut s = xh540();
        assert_eq!(s.write(ct::TORQUE_ENABLE, &[1]), WriteOutcome::Done);
        assert_eq!(s.write(ct::BUS_WATCHDOG, &[5]), WriteOutcome::Done);
        s.heard(0.0);
        assert!(!s.step(0.05, 0.05));
        assert!(s.step(0.2, 0.15));
        assert_eq!(s.watchdog(), -1);
        assert_eq!(
            s.write(ct::GOAL_POSITION, &3000i32.to_le_bytes()),
            WriteOutcome::Refused(ERR_RANGE)
        );
        assert_eq!(
            s.write(ct::BUS_WATCHDOG, &[0xFF]),
            WriteOutcome::Refused(ERR_RANGE)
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
        let moved = read_i32(&s, ct::PRESENT_POSITION);
        assert!((2048 + 20..2048 + 40).contains(&moved), "{moved}");
        assert_eq!(s.read(addr::MOVING, 1).unwrap(), [1]);
        for k in 2..100 {
            s.step(k as f64 * 0.01, 0.01);
        }
        assert_eq!(read_i32(&s, ct::PRESENT_POSITION), 2148);
        assert_eq!(s.read(addr::MOVING, 2).unwrap(), [0, IN_POSITION]);
    }

    #[test]
    fn a_trapezoidal_profile_accelerates_cruises_and_reports_its_kind() {
        let mut s = xh540();
        s.write(ct::TORQUE_ENABLE, &[1]);
        s.write(ct::PROFILE_VELOCITY, &100u32.to_le_bytes()); // 22.9 rpm: 1563 counts/s
        s.write(ct::PROFILE_ACCELERATION, &20u32.to_le_bytes()); // 4883 counts/s²
        s.write(ct::GOAL_POSITION, &3048i32.to_le_bytes());
        let mut peak = 0;
        for k in 1..=2000 {
            s.step(k as f64 * 1e-3, 1e-3);
            let status = s.read(addr::MOVING_STATUS, 1).unwrap()[0];
            if k == 10 {
                assert_eq!(status, PROFILE_TRAPEZOIDAL | PROFILE_ONGOING);
            }
            peak = peak.max(read_i32(&s, addr::PRESENT_VELOCITY));
        }
        assert_eq!(peak, 100, "cruises at Profile Velocity");
        assert_eq!(read_i32(&s, ct::PRESENT_POSITION), 3048);
        let status = s.read(addr::MOVING_STATUS, 1).unwrap()[0];
        assert_eq!(status, PROFILE_TRAPEZOIDAL | IN_POSITION);
    }

    #[test]
    fn writes_are_checked_like_the_firmware() {
        let mut s = xh540();
        let refused = |s: &mut VirtualServo, a: u16, d: &[u8]| match s.write(a, d) {
            WriteOutcome::Refused(e) => e,
            WriteOutcome::Done => 0,
        };
        assert_eq!(
            refused(&mut s, 0, &[7, 0]),
            ERR_ACCESS,
            "Model Number is read-only"
        );
        assert_eq!(refused(&mut s, 14, &[0]), ERR_ACCESS, "14 is not defined");
        assert_eq!(
            refused(&mut s, 116, &[0, 0]),
            ERR_LENGTH,
            "half a Goal Position"
        );
        assert_eq!(refused(&mut s, 118, &[0, 0]), ERR_LENGTH);
        assert_eq!(refused(&mut s, 11, &[2]), ERR_RANGE, "no Operating Mode 2");
        assert_eq!(refused(&mut s, 9, &[255]), ERR_RANGE);
        assert_eq!(refused(&mut s, 116, &5000i32.to_le_bytes()), ERR_LIMIT);
        assert_eq!(refused(&mut s, 38, &2048u16.to_le_bytes()), ERR_RANGE);
        assert_eq!(refused(&mut s, 102, &(-2048i16).to_le_bytes()), ERR_LIMIT);
        assert_eq!(
            refused(&mut s, 660, &[0, 0, 0]),
            ERR_ACCESS,
            "past the table"
        );
        assert_eq!(refused(&mut s, 11, &[4]), 0);
        assert_eq!(
            refused(&mut s, 116, &5000i32.to_le_bytes()),
            0,
            "multi-turn"
        );
        s.write(ct::TORQUE_ENABLE, &[1]);
        assert_eq!(refused(&mut s, 11, &[3]), ERR_ACCESS, "EEPROM locked");
        // Nothing of a refused write lands.
        assert_eq!(s.read(0, 2).unwrap(), 1100u16.to_le_bytes());
        assert_eq!(s.read(11, 1).unwrap(), [4]);
        s.fail_hardware();
        assert_eq!(refused(&mut s, 64, &[1]), ERR_RESULT_FAIL);
    }

    #[test]
    fn indirect_data_reaches_its_address() {
        let mut s = xh540();
        assert_eq!(s.write(168, &116u16.to_le_bytes()), WriteOutcome::Done);
        assert_eq!(s.write(170, &117u16.to_le_bytes()), WriteOutcome::Done);
        assert_eq!(s.write(172, &118u16.to_le_bytes()), WriteOutcome::Done);
        assert_eq!(s.write(174, &119u16.to_le_bytes()), WriteOutcome::Done);
        assert_eq!(s.write(224, &2100i32.to_le_bytes()), WriteOutcome::Done);
        assert_eq!(s.goal(), 2100);
        assert_eq!(s.read(224, 4).unwrap(), 2100i32.to_le_bytes());
        assert_eq!(s.write(224, &[0, 0]), WriteOutcome::Refused(ERR_LENGTH));
        assert_eq!(s.write(168, &[10, 0]), WriteOutcome::Refused(ERR_RANGE));
    }

    #[test]
    fn reboot_resets_ram_and_keeps_eeprom() {
        let mut s = xh540();
        s.write(addr::RETURN_DELAY_TIME, &[0]);
        s.write(ct::PROFILE_VELOCITY, &50u32.to_le_bytes());
        s.write(addr::STATUS_RETURN_LEVEL, &[1]);
        s.write(ct::TORQUE_ENABLE, &[1]);
        s.reboot();
        assert!(!s.torque_on());
        assert_eq!(s.read(ct::PROFILE_VELOCITY, 4).unwrap(), [0; 4]);
        assert_eq!(s.status_return_level(), 2);
        assert_eq!(s.read(addr::RETURN_DELAY_TIME, 1).unwrap(), [0]);
        s.write(addr::ID, &[9]);
        s.factory_reset(0x01).unwrap();
        assert_eq!((s.id(), s.return_delay_s()), (9, 500e-6));
        s.factory_reset(0xFF).unwrap();
        assert_eq!((s.id(), s.baud()), (1, 57_600));
    }

    #[test]
    fn homing_offset_moves_present_position() {
        let mut s = xh540();
        assert_eq!(
            s.write(addr::HOMING_OFFSET, &1000i32.to_le_bytes()),
            WriteOutcome::Done
        );
        s.step(0.001, 0.001);
        assert_eq!(read_i32(&s, ct::PRESENT_POSITION), 3048);
        s.write(addr::HOMING_OFFSET, &(-48i32).to_le_bytes());
        assert_eq!(read_i32(&s, ct::PRESENT_POSITION), 2000);
    }

    #[test]
    fn clear_folds_the_turns_when_stopped() {
        let mut s = xh540();
        s.write(ct::OPERATING_MODE, &[4]);
        s.stand_at(4096 * 3 + 100);
        assert_eq!(s.clear(&[1, 2, 3, 4, 5]), Err(ERR_RESULT_FAIL));
        assert_eq!(s.clear(&CLEAR_MULTI_TURN), Ok(()));
        assert_eq!(read_i32(&s, ct::PRESENT_POSITION), 100);
        assert_eq!(s.goal(), 100);
    }
}
