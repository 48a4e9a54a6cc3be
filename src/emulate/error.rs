//! What the emulator refuses: a profile its servos cannot be built from, faults out of range,
//! a simulated arm that does not fit the bus, and what failed setting the arm up.

use std::path::PathBuf;

use crate::rig::RigError;

#[derive(Debug, thiserror::Error)]
pub enum EmulateError {
    #[error(
        "baud {baud} is not one an X-series servo has (9600, 57600, 115200, 1M, 2M, 3M, 4M, 4.5M)"
    )]
    Baud { baud: u32 },
    #[error("joint {joint} has no servo id")]
    NoServoId { joint: String },
    #[error("joint {joint}: unknown model '{model}'")]
    UnknownModel { joint: String, model: String },
    #[error("the IMU backlog must be 0 to 60 s, got {backlog_s} s")]
    Backlog { backlog_s: f64 },
    #[error("the IMU drop rate must be at least 0 and below 1, got {drop}")]
    DropRate { drop: f64 },
    #[error("profile '{profile}' is not a simulator")]
    NotASim { profile: String },
    #[error("profile '{profile}' has {bus} joints, the simulated arm {sim}")]
    JointCount {
        profile: String,
        bus: usize,
        sim: usize,
    },
    /// The simulated arm could not be brought to the bus profile's home.
    #[error(transparent)]
    Rig(#[from] RigError),
    /// The IMU's pty or its link could not be made.
    #[error("IMU pty at {}: {source}", path.display())]
    ImuPty {
        path: PathBuf,
        source: std::io::Error,
    },
}
