//! IMU sources for the hardware rig: a microcontroller streaming lines over a serial port, or
//! the MPU6050 read directly over Linux i2c-dev. Each delivers readings on the session clock
//! (seconds since the rig's start `Instant`), whatever clock the device keeps.

pub mod clock;
mod error;
#[cfg(target_os = "linux")]
pub mod i2c;
pub mod line;
pub mod mpu6050;
pub mod quiet;
pub mod serial;

use std::time::Instant;

use crate::profile::{ImuKind, Profile};

pub use error::{ChipProblem, ImuError, SerialProblem};

/// One accelerometer reading on the session clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Seconds since the session started.
    pub t: f64,
    /// Specific force in the sensor frame, m/s².
    pub accel: [f64; 3],
    /// Filled in (linearly) for a sample the device took that never arrived.
    pub filled: bool,
}

pub use crate::vocabulary::ImuHealth;

/// Share of a window's samples that are filled in above which the window is flagged, %.
pub(crate) const LOSSY_PCT: f64 = 1.0;

/// How whole a residual window's IMU samples are, where the rig's IMU can lose them: shown
/// and serialized as `"ok"` or `"lossy: 2.5 % dropped"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindowQuality {
    /// At most [`LOSSY_PCT`] of the window's samples were filled in.
    Ok,
    /// More were: this share of them, %, never arrived (filled in).
    Lossy { dropped_pct: f64 },
}

impl WindowQuality {
    /// The quality of a window of `total` samples of which `filled` were filled in for ones
    /// that never arrived.
    pub fn of(filled: usize, total: usize) -> Self {
        let pct = if total == 0 {
            0.0
        } else {
            100.0 * filled as f64 / total as f64
        };
        if pct > LOSSY_PCT {
            WindowQuality::Lossy { dropped_pct: pct }
        } else {
            WindowQuality::Ok
        }
    }

    /// Whether the window lost samples: it then teaches nothing.
    pub fn is_lossy(self) -> bool {
        matches!(self, WindowQuality::Lossy { .. })
    }
}

impl std::fmt::Display for WindowQuality {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WindowQuality::Ok => f.write_str("ok"),
            WindowQuality::Lossy { dropped_pct } => write!(f, "lossy: {dropped_pct:.1} % dropped"),
        }
    }
}

impl serde::Serialize for WindowQuality {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// A live IMU.
pub trait ImuSource: Send {
    /// A short description ("MPU6050 over /dev/ttyACM0", …).
    fn describe(&self) -> String;
    /// Nominal sample rate, Hz.
    fn rate_hz(&self) -> f64;
    /// Appends every reading that has arrived since the last call, oldest first, without
    /// blocking for long (at most a few ms). A vanished device is an error; garbage is not.
    fn poll(&mut self, out: &mut Vec<ImuReading>) -> Result<(), ImuError>;
    fn health(&self) -> ImuHealth;
    /// What the device has sent since its last reading, for the message when readings stop:
    /// "it sent nothing", "it sent 57 lines that are not readings (the last: …)".
    fn since_last_reading(&self) -> String {
        "no readings arrived".into()
    }
}

/// The IMU a hardware profile names, started and delivering on the clock of `session_start`;
/// `None` for `kind = "none"`.
pub fn open(
    profile: &Profile,
    session_start: Instant,
) -> Result<Option<Box<dyn ImuSource>>, ImuError> {
    match profile.imu.kind {
        ImuKind::None => Ok(None),
        ImuKind::Serial => Ok(Some(Box::new(serial::SerialImu::open(
            &profile.imu,
            session_start,
        )?))),
        ImuKind::I2c => open_i2c(profile, session_start),
        ImuKind::Sim => Err(ImuError::SimKind),
    }
}

#[cfg(target_os = "linux")]
fn open_i2c(
    profile: &Profile,
    session_start: Instant,
) -> Result<Option<Box<dyn ImuSource>>, ImuError> {
    Ok(Some(Box::new(i2c::open(&profile.imu, session_start)?)))
}

#[cfg(not(target_os = "linux"))]
fn open_i2c(
    profile: &Profile,
    _session_start: Instant,
) -> Result<Option<Box<dyn ImuSource>>, ImuError> {
    Err(ImuError::LinuxOnly {
        bus: profile.imu.i2c_bus.clone(),
    })
}
