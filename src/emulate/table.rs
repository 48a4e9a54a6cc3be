//! The X-series control table as the ROBOTIS e-manual gives it (XH540-W270 and XH430-W350
//! pages): every item's address, size, access, area, initial value and range.
//!
//! Items below address 64 are the EEPROM area (kept over a reboot, writable only with torque
//! off); the rest is RAM (back to its initial value at every boot).

/// First RAM address.
pub(crate) const RAM_START: u16 = 64;
/// Bytes of the control table: the last Indirect Data item is at 661.
pub(crate) const TABLE_BYTES: usize = 662;
/// Firmware version reported by Ping: 45 has Fast Sync/Bulk Read and the Bus Watchdog.
pub(crate) const FIRMWARE: u8 = 45;

/// Operating Mode values.
pub mod mode {
    pub(crate) const CURRENT: i64 = 0;
    pub(crate) const VELOCITY: i64 = 1;
    pub(crate) const POSITION: i64 = 3;
    pub(crate) const EXTENDED_POSITION: i64 = 4;
    pub(crate) const CURRENT_BASED_POSITION: i64 = 5;
    pub(crate) const PWM: i64 = 16;
}

/// Named addresses the servo model uses.
pub mod addr {
    pub const ID: u16 = 7;
    pub(crate) const BAUD_RATE: u16 = 8;
    pub(crate) const RETURN_DELAY_TIME: u16 = 9;
    pub(crate) const OPERATING_MODE: u16 = 11;
    pub(crate) const PROTOCOL_TYPE: u16 = 13;
    pub(crate) const HOMING_OFFSET: u16 = 20;
    pub(crate) const MOVING_THRESHOLD: u16 = 24;
    pub(crate) const PWM_LIMIT: u16 = 36;
    pub(crate) const CURRENT_LIMIT: u16 = 38;
    pub(crate) const MAX_POSITION_LIMIT: u16 = 48;
    pub(crate) const MIN_POSITION_LIMIT: u16 = 52;
    pub(crate) const TORQUE_ENABLE: u16 = 64;
    pub(crate) const STATUS_RETURN_LEVEL: u16 = 68;
    pub(crate) const REGISTERED_INSTRUCTION: u16 = 69;
    pub(crate) const HARDWARE_ERROR_STATUS: u16 = 70;
    pub(crate) const BUS_WATCHDOG: u16 = 98;
    pub(crate) const GOAL_PWM: u16 = 100;
    pub(crate) const GOAL_CURRENT: u16 = 102;
    pub(crate) const GOAL_VELOCITY: u16 = 104;
    pub(crate) const PROFILE_ACCELERATION: u16 = 108;
    pub(crate) const PROFILE_VELOCITY: u16 = 112;
    pub(crate) const GOAL_POSITION: u16 = 116;
    pub(crate) const REALTIME_TICK: u16 = 120;
    pub(crate) const MOVING: u16 = 122;
    pub(crate) const MOVING_STATUS: u16 = 123;
    pub(crate) const PRESENT_VELOCITY: u16 = 128;
    pub(crate) const PRESENT_POSITION: u16 = 132;
    pub(crate) const VELOCITY_TRAJECTORY: u16 = 136;
    pub(crate) const POSITION_TRAJECTORY: u16 = 140;
    pub(crate) const PRESENT_INPUT_VOLTAGE: u16 = 144;
    pub(crate) const PRESENT_TEMPERATURE: u16 = 146;
    pub(crate) const BACKUP_READY: u16 = 147;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read only: a write is an Access Error.
    R,
    RW,
}

/// What a write may put in an item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    /// Any value of its size (bit fields, external port data, read-only items).
    Any,
    /// `min..=max`; outside is a Data Range Error.
    Span(i64, i64),
    /// One of these (Operating Mode); anything else is a Data Range Error.
    OneOf(&'static [i64]),
    /// `-limit..=limit`, the limit being the item at this address (Goal PWM, Current,
    /// Velocity); outside is a Data Limit Error.
    WithinLimit(u16),
    /// Goal Position: Min..Max Position Limit in position mode (Data Limit Error outside),
    /// ±256 rev in the multi-turn modes (Data Range Error outside).
    GoalPosition,
    /// An Indirect Address: it must point into the RAM area.
    IndirectAddress,
}

/// What an item holds at boot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initial {
    Value(i64),
    /// The value of the item at this address (Goal PWM starts at the PWM Limit).
    SameAs(u16),
    /// Set from what the servo measures (present values, Goal Position = where it stands).
    Live,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Item {
    pub address: u16,
    pub size: u16,
    pub name: &'static str,
    pub access: Access,
    pub initial: Initial,
    pub range: Range,
    pub signed: bool,
}

impl Item {
    pub fn end(&self) -> u16 {
        self.address + self.size
    }

    pub(crate) fn is_eeprom(&self) -> bool {
        self.address < RAM_START
    }

    /// An Indirect Data item: reading and writing it reach the address its Indirect Address
    /// holds.
    pub(crate) fn is_indirect_data(&self) -> bool {
        self.name == INDIRECT_DATA
    }

    /// The item's value in `bytes` (little-endian, sign-extended when signed).
    pub(crate) fn decode(&self, bytes: &[u8]) -> i64 {
        let raw = bytes
            .iter()
            .rev()
            .fold(0u64, |v, &b| (v << 8) | u64::from(b));
        if self.signed {
            let shift = 64 - 8 * u32::from(self.size);
            ((raw << shift) as i64) >> shift
        } else {
            raw as i64
        }
    }
}

const INDIRECT_DATA: &str = "Indirect Data";

/// Where the models of one family differ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ModelSpec {
    pub number: u16,
    /// Current Limit: its initial value and maximum, 2.69 mA units.
    pub current_limit: i64,
    /// Velocity Limit's initial value, 0.229 rpm units.
    pub velocity_limit: i64,
    pub position_p_gain: i64,
    /// The X540 has External Port Modes (56-58) and Data (152-156); the X430 has not.
    pub external_ports: bool,
    /// No-load speed, rev/min: what "Profile Velocity 0" moves at.
    pub no_load_rpm: f64,
}

/// XH540-W270 (e-manual page values; 12 V).
pub(crate) const XH540_W270: ModelSpec = ModelSpec {
    number: 1100,
    current_limit: 2047,
    velocity_limit: 167,
    position_p_gain: 800,
    external_ports: true,
    no_load_rpm: 46.0,
};

/// XH430-W350 (e-manual page values; 12 V).
pub(crate) const XH430_W350: ModelSpec = ModelSpec {
    number: 1000,
    current_limit: 648,
    velocity_limit: 130,
    position_p_gain: 900,
    external_ports: false,
    no_load_rpm: 46.0,
};

impl ModelSpec {
    /// The spec of a model number: the X540 models take the XH540-W270's table, every other
    /// one the XH430-W350's (with its own model number).
    pub fn of(number: u16) -> Self {
        let x540 = (1100..=1159).contains(&number);
        let base = if x540 { XH540_W270 } else { XH430_W350 };
        Self { number, ..base }
    }

    /// The control table of this model, sorted by address.
    pub(crate) fn items(&self) -> Vec<Item> {
        use Access::{R, RW};
        use Initial::{Live, SameAs, Value};
        use Range::{Any, GoalPosition, IndirectAddress, OneOf, Span, WithinLimit};
        let item = |address, size, name, access, initial, range, signed| Item {
            address,
            size,
            name,
            access,
            initial,
            range,
            signed,
        };
        let gain = |address, name, initial| {
            item(address, 2, name, RW, Value(initial), Span(0, 16383), false)
        };
        let present = |address, size, name, signed| item(address, size, name, R, Live, Any, signed);
        const MODES: &[i64] = &[
            mode::CURRENT,
            mode::VELOCITY,
            mode::POSITION,
            mode::EXTENDED_POSITION,
            mode::CURRENT_BASED_POSITION,
            mode::PWM,
        ];
        let mut items = vec![
            item(
                0,
                2,
                "Model Number",
                R,
                Value(self.number.into()),
                Any,
                false,
            ),
            item(2, 4, "Model Information", R, Value(0), Any, false),
            item(
                6,
                1,
                "Firmware Version",
                R,
                Value(FIRMWARE.into()),
                Any,
                false,
            ),
            item(7, 1, "ID", RW, Value(1), Span(0, 252), false),
            item(8, 1, "Baud Rate", RW, Value(1), Span(0, 7), false),
            item(
                9,
                1,
                "Return Delay Time",
                RW,
                Value(250),
                Span(0, 254),
                false,
            ),
            item(10, 1, "Drive Mode", RW, Value(0), Span(0, 5), false),
            item(11, 1, "Operating Mode", RW, Value(3), OneOf(MODES), false),
            // 253..255 switch the Secondary ID off.
            item(12, 1, "Secondary ID", RW, Value(255), Span(0, 255), false),
            item(13, 1, "Protocol Type", RW, Value(2), Span(1, 2), false),
            item(
                20,
                4,
                "Homing Offset",
                RW,
                Value(0),
                Span(-1_044_479, 1_044_479),
                true,
            ),
            item(
                24,
                4,
                "Moving Threshold",
                RW,
                Value(10),
                Span(0, 1023),
                false,
            ),
            item(
                31,
                1,
                "Temperature Limit",
                RW,
                Value(80),
                Span(0, 100),
                false,
            ),
            item(
                32,
                2,
                "Max Voltage Limit",
                RW,
                Value(160),
                Span(95, 160),
                false,
            ),
            item(
                34,
                2,
                "Min Voltage Limit",
                RW,
                Value(95),
                Span(95, 160),
                false,
            ),
            item(36, 2, "PWM Limit", RW, Value(885), Span(0, 885), false),
            item(
                38,
                2,
                "Current Limit",
                RW,
                Value(self.current_limit),
                Span(0, self.current_limit),
                false,
            ),
            item(
                44,
                4,
                "Velocity Limit",
                RW,
                Value(self.velocity_limit),
                Span(0, 1023),
                false,
            ),
            item(
                48,
                4,
                "Max Position Limit",
                RW,
                Value(4095),
                Span(0, 4095),
                false,
            ),
            item(
                52,
                4,
                "Min Position Limit",
                RW,
                Value(0),
                Span(0, 4095),
                false,
            ),
            item(
                60,
                1,
                "Startup Configuration",
                RW,
                Value(0),
                Span(0, 3),
                false,
            ),
            item(63, 1, "Shutdown", RW, Value(52), Any, false),
            item(64, 1, "Torque Enable", RW, Value(0), Span(0, 1), false),
            item(65, 1, "LED", RW, Value(0), Span(0, 1), false),
            item(
                68,
                1,
                "Status Return Level",
                RW,
                Value(2),
                Span(0, 2),
                false,
            ),
            item(69, 1, "Registered Instruction", R, Value(0), Any, false),
            item(70, 1, "Hardware Error Status", R, Value(0), Any, false),
            gain(76, "Velocity I Gain", 1920),
            gain(78, "Velocity P Gain", 100),
            gain(80, "Position D Gain", 0),
            gain(82, "Position I Gain", 0),
            gain(84, "Position P Gain", self.position_p_gain),
            gain(88, "Feedforward 2nd Gain", 0),
            gain(90, "Feedforward 1st Gain", 0),
            // 0 switches it off (and clears a trip), -1 is the trip itself: not writable.
            item(98, 1, "Bus Watchdog", RW, Value(0), Span(0, 127), true),
            item(100, 2, "Goal PWM", RW, SameAs(36), WithinLimit(36), true),
            item(
                102,
                2,
                "Goal Current",
                RW,
                SameAs(38),
                WithinLimit(38),
                true,
            ),
            item(104, 4, "Goal Velocity", RW, Value(0), WithinLimit(44), true),
            item(
                108,
                4,
                "Profile Acceleration",
                RW,
                Value(0),
                Span(0, 32767),
                false,
            ),
            item(
                112,
                4,
                "Profile Velocity",
                RW,
                Value(0),
                Span(0, 32767),
                false,
            ),
            item(116, 4, "Goal Position", RW, Live, GoalPosition, true),
            present(120, 2, "Realtime Tick", false),
            item(122, 1, "Moving", R, Value(0), Any, false),
            item(123, 1, "Moving Status", R, Value(0), Any, false),
            present(124, 2, "Present PWM", true),
            present(126, 2, "Present Current", true),
            present(128, 4, "Present Velocity", true),
            present(132, 4, "Present Position", true),
            present(136, 4, "Velocity Trajectory", true),
            present(140, 4, "Position Trajectory", true),
            present(144, 2, "Present Input Voltage", false),
            present(146, 1, "Present Temperature", false),
            item(147, 1, "Backup Ready", R, Value(0), Any, false),
        ];
        if self.external_ports {
            for k in 0..3 {
                items.push(item(
                    56 + k,
                    1,
                    "External Port Mode",
                    RW,
                    Value(3),
                    Span(0, 3),
                    false,
                ));
                items.push(item(
                    152 + 2 * k,
                    2,
                    "External Port Data",
                    RW,
                    Value(0),
                    Any,
                    false,
                ));
            }
        }
        // Indirect Address n points Indirect Data n at any RAM address; 1-28 and 29-56.
        for (address_base, data_base) in [(168u16, 224u16), (578, 634)] {
            for k in 0..28 {
                let data = data_base + k;
                items.push(item(
                    address_base + 2 * k,
                    2,
                    "Indirect Address",
                    RW,
                    Value(data.into()),
                    IndirectAddress,
                    false,
                ));
                items.push(item(data, 1, INDIRECT_DATA, RW, Value(0), Any, false));
            }
        }
        items.sort_by_key(|i| i.address);
        items
    }
}

/// Baud Rate register values and their bit rates.
pub(crate) const BAUD_RATES: [(u8, u32); 8] = [
    (0, 9_600),
    (1, 57_600),
    (2, 115_200),
    (3, 1_000_000),
    (4, 2_000_000),
    (5, 3_000_000),
    (6, 4_000_000),
    (7, 4_500_000),
];

/// The Baud Rate register value of a bit rate, if the X series has it.
pub(crate) fn baud_register(baud: u32) -> Option<u8> {
    BAUD_RATES
        .iter()
        .find(|&&(_, b)| b == baud)
        .map(|&(r, _)| r)
}

/// The bit rate of a Baud Rate register value.
pub(crate) fn baud_of_register(register: u8) -> u32 {
    BAUD_RATES
        .iter()
        .find(|&&(r, _)| r == register)
        .map_or(57_600, |&(_, b)| b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tables_have_no_overlaps_and_fit() {
        for spec in [XH540_W270, XH430_W350] {
            let items = spec.items();
            for w in items.windows(2) {
                assert!(w[0].end() <= w[1].address, "{:?} overlaps {:?}", w[0], w[1]);
            }
            assert_eq!(usize::from(items.last().unwrap().end()), TABLE_BYTES);
        }
        assert_eq!(XH540_W270.items().len(), XH430_W350.items().len() + 6);
    }

    #[test]
    fn values_decode_with_their_sign() {
        let items = XH540_W270.items();
        let goal = items.iter().find(|i| i.address == 116).unwrap();
        assert_eq!(goal.decode(&(-5i32).to_le_bytes()), -5);
        let watchdog = items.iter().find(|i| i.address == 98).unwrap();
        assert_eq!(watchdog.decode(&[0xFF]), -1);
        let limit = items.iter().find(|i| i.address == 48).unwrap();
        assert_eq!(limit.decode(&4095u32.to_le_bytes()), 4095);
    }

    #[test]
    fn baud_registers_round_trip() {
        assert_eq!(baud_register(1_000_000), Some(3));
        assert_eq!(baud_of_register(3), 1_000_000);
        assert_eq!(baud_register(250_000), None);
    }
}
