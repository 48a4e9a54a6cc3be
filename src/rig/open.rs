//! The rig factory: the rig a profile describes, for every front end (the commands, the
//! workbench, a controller embedding quell). What only a front end knows comes in [`Options`]:
//! the pace, a port named on its command line, whether a servo found outside its limits is
//! brought back.

use super::dynamixel::servos::OutsideLimits;
use super::hardware::HardwareRig;
use super::sim::SimRig;
use super::{Pace, Rig, RigError};
use crate::profile::{ImuKind, Profile, RigKind};

/// What the front end decides about the rig it opens.
#[derive(Debug, Clone, Copy)]
pub struct Options<'a> {
    /// The simulator's pace (hardware runs in real time).
    pub pace: Pace,
    /// The servo port, instead of the profile's.
    pub port: Option<&'a str>,
    /// What to do with a servo that stands outside its limits at start-up.
    pub outside_limits: OutsideLimits,
}

impl Default for Options<'_> {
    fn default() -> Self {
        Self {
            pace: Pace::AsFastAsPossible,
            port: None,
            outside_limits: OutsideLimits::Refuse,
        }
    }
}

/// Opens the rig `profile` describes. A profile the rig cannot run is
/// [`RigError::Profile`] (bad input); a device missing, silent or wrong is a fault.
pub fn open(profile: &Profile, options: Options) -> Result<Box<dyn Rig + Send>, RigError> {
    match profile.rig.kind {
        RigKind::Sim => SimRig::new(profile, options.pace)
            .map(|r| Box::new(r) as Box<dyn Rig + Send>)
            .ok_or_else(|| {
                RigError::Profile(format!("profile '{}' has no [sim] table", profile.name))
            }),
        RigKind::Dynamixel => {
            refuse_missing_imu_device(profile)?;
            HardwareRig::open_with(profile, options.port, options.outside_limits)
                .map(|r| Box::new(r) as Box<dyn Rig + Send>)
        }
    }
}

/// Refuses a hardware IMU whose device is not there before the servos are opened (and torque
/// switched on); only the path is checked: opening a serial bridge can reset its board.
fn refuse_missing_imu_device(profile: &Profile) -> Result<(), RigError> {
    let device = match profile.imu.kind {
        ImuKind::Serial => profile.imu.port.clone(),
        ImuKind::I2c => Some(profile.imu.i2c_bus.clone()),
        ImuKind::None | ImuKind::Sim => None,
    };
    // A serial IMU without a port is the profile's error, told by the IMU's own open.
    match device.filter(|d| !std::path::Path::new(d).exists()) {
        None => Ok(()),
        Some(device) => Err(RigError::NoImuDevice {
            device,
            serial: profile.imu.kind == ImuKind::Serial,
        }),
    }
}
