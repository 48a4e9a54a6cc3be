//! X-series control table (Protocol 2.0) and the codes the servos report.

pub(crate) const RETURN_DELAY_TIME: u16 = 9; // 1 byte, 2 µs units
pub(crate) const OPERATING_MODE: u16 = 11; // 1 byte
pub(crate) const TORQUE_ENABLE: u16 = 64; // 1 byte
pub(crate) const HARDWARE_ERROR_STATUS: u16 = 70; // 1 byte
pub(crate) const BUS_WATCHDOG: u16 = 98; // 1 byte, signed, 20 ms units; -1 after a trip
pub(crate) const PROFILE_ACCELERATION: u16 = 108; // 4 bytes
pub(crate) const PROFILE_VELOCITY: u16 = 112; // 4 bytes
pub(crate) const GOAL_POSITION: u16 = 116; // 4 bytes
pub(crate) const PRESENT_POSITION: u16 = 132; // 4 bytes, signed

/// Operating Mode value for position control.
pub(crate) const POSITION_MODE: u8 = 3;
/// Counts per revolution.
pub(crate) const COUNTS_PER_REV: f64 = 4096.0;
/// Profile Velocity register unit, rev/min.
pub(crate) const VELOCITY_UNIT_RPM: f64 = 0.229;
/// Bus Watchdog register unit, ms.
pub(crate) const WATCHDOG_UNIT_MS: u32 = 20;

/// Model numbers of common X-series servos (Ping and address 0 report them).
pub(crate) const MODELS: &[(&str, u16)] = &[
    ("XL330-M077", 1190),
    ("XL330-M288", 1200),
    ("XL430-W250", 1060),
    ("2XL430-W250", 1090),
    ("XC430-W150", 1070),
    ("XC430-W240", 1080),
    ("XM430-W210", 1030),
    ("XM430-W350", 1020),
    ("XH430-W210", 1010),
    ("XH430-W350", 1000),
    ("XH430-V210", 1050),
    ("XH430-V350", 1040),
    ("XM540-W150", 1130),
    ("XM540-W270", 1120),
    ("XH540-W150", 1110),
    ("XH540-W270", 1100),
    ("XH540-V150", 1150),
    ("XH540-V270", 1140),
];

/// The model number of a model name (case and spacing forgiving).
pub(crate) fn model_number(name: &str) -> Option<u16> {
    let name = name.trim();
    MODELS
        .iter()
        .find(|(n, _)| n.eq_ignore_ascii_case(name))
        .map(|&(_, number)| number)
}

/// The name of a model number, or the number itself.
pub fn model_name(number: u16) -> String {
    MODELS.iter().find(|&&(_, n)| n == number).map_or_else(
        || format!("model {number}"),
        |(name, _)| (*name).to_string(),
    )
}

/// The error number (low 7 bits of a status packet's error byte).
pub(crate) fn status_error_name(code: u8) -> String {
    match code & 0x7f {
        1 => "result fail".into(),
        2 => "instruction error".into(),
        3 => "CRC error".into(),
        4 => "data range error".into(),
        5 => "data length error".into(),
        6 => "data limit error".into(),
        7 => "access error".into(),
        n => format!("error {n}"),
    }
}

/// Hardware Error Status bits, decoded.
pub(crate) fn hardware_errors(status: u8) -> String {
    const BITS: [(u8, &str); 6] = [
        (0x01, "input voltage"),
        (0x02, "motor hall sensor"),
        (0x04, "overheating"),
        (0x08, "motor encoder"),
        (0x10, "electrical shock"),
        (0x20, "overload"),
    ];
    let names: Vec<&str> = BITS
        .iter()
        .filter(|(bit, _)| status & bit != 0)
        .map(|&(_, name)| name)
        .collect();
    if names.is_empty() {
        format!("none (status 0x{status:02x})")
    } else {
        format!("{} (status 0x{status:02x})", names.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_servos_are_known() {
        assert_eq!(model_number("XH540-W270"), Some(1100));
        assert_eq!(model_number("xh430-w350"), Some(1000));
        assert_eq!(model_name(1000), "XH430-W350");
        assert_eq!(model_name(4), "model 4");
    }

    #[test]
    fn hardware_errors_decode_every_bit() {
        assert_eq!(hardware_errors(0x24), "overheating, overload (status 0x24)");
        assert_eq!(hardware_errors(0), "none (status 0x00)");
    }
}
