//! What went wrong with a live IMU: the profile's `[imu]` table, the serial bridge's port, the
//! MPU6050 on i2c, or a stream that went silent. OS and serial errors are kept as sources.

use std::io;

use thiserror::Error;

use super::mpu6050::{SettingError, WHO_AM_I_MPU6050};
use crate::rig::Shared;

#[derive(Debug, Clone, Error, PartialEq)]
pub enum ImuError {
    #[error("IMU serial bridge: the profile's [imu] table names no port")]
    NoPort,
    #[error(
        "IMU kind \"sim\": the simulated IMU belongs to the simulated rig; a hardware rig reads \
         \"serial\", \"i2c\" or \"none\""
    )]
    SimKind,
    #[error("IMU MPU6050 on {bus}: i2c-dev is Linux-only; use a serial bridge (kind = \"serial\")")]
    LinuxOnly { bus: String },
    /// The serial bridge's port.
    #[error("IMU serial port {port}: {problem}")]
    Serial {
        port: String,
        #[source]
        problem: SerialProblem,
    },
    /// The MPU6050 read over i2c-dev (`name`: "MPU6050 on /dev/i2c-1 at 0x68").
    #[error("IMU {name}: {problem}")]
    Chip {
        name: String,
        #[source]
        problem: ChipProblem,
    },
    /// Readings stopped while the servos answer: `what` (for how long), `sent` (what the
    /// device sent meanwhile).
    #[error("{device}: {what} while the servos answer: {sent}")]
    Silent {
        device: String,
        what: String,
        sent: String,
    },
}

/// What the serial bridge's port did.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum SerialProblem {
    /// Another process holds it (`holders`: who, as `port_lock::busy_message` says).
    #[error("{holders} ({source})")]
    Busy {
        holders: String,
        source: Shared<serialport::Error>,
    },
    #[error("cannot open ({0})")]
    Open(#[source] Shared<serialport::Error>),
    #[error("cannot discard what it queued before ({0})")]
    Clear(#[source] Shared<serialport::Error>),
    #[error("cannot start its reader thread ({0})")]
    Thread(#[source] Shared<io::Error>),
    #[error("the port was closed (end of file)")]
    Closed,
    #[error("read failed ({0}): unplugged or reset?")]
    Read(#[source] Shared<io::Error>),
    #[error("the reader thread stopped")]
    ReaderGone,
}

/// What the MPU6050 or its i2c bus did.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ChipProblem {
    /// The profile's settings are beyond the chip.
    #[error(transparent)]
    Settings(SettingError),
    #[error("i2c_address 0x{0:X} is not a 7-bit address")]
    Address(u16),
    #[error("cannot open the bus ({0})")]
    OpenBus(#[source] Shared<io::Error>),
    #[error(
        "WHO_AM_I reads 0x{0:02X}, not 0x{WHO_AM_I_MPU6050:02X}: not an MPU6050 (wrong \
         address, or another chip)"
    )]
    NotMpu6050(u8),
    #[error("cannot write {register} ({source})")]
    Write {
        register: &'static str,
        source: Shared<io::Error>,
    },
    #[error("cannot read {register} ({source})")]
    Read {
        register: &'static str,
        source: Shared<io::Error>,
    },
}
