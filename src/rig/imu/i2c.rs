//! The MPU6050 on a Linux i2c-dev bus: the thin part that talks to the kernel. Everything the
//! chip is told lives in `mpu6050.rs`.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::fd::AsRawFd;
use std::time::Instant;

use super::mpu6050::{Mpu6050, Registers, Settings};
use super::{ChipProblem, ImuError, ImuHealth, ImuReading, ImuSource};
use crate::profile::Imu;
use crate::rig::Shared;

/// An i2c-dev file bound to one target address. A register read is a write of the register
/// number followed by a read: two transfers, which the MPU6050 accepts.
pub(crate) struct I2cDev {
    file: File,
}

impl I2cDev {
    pub fn open(bus: &str, address: u16) -> io::Result<Self> {
        let file = OpenOptions::new().read(true).write(true).open(bus)?;
        // Exclusive among quell processes (an advisory lock: other programs are not stopped),
        // so that two sessions never reset and drain the same FIFO.
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holders = crate::rig::port_lock::holders(std::path::Path::new(bus));
                return Err(io::Error::other(crate::rig::port_lock::busy_message(
                    &holders,
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(e),
        }
        crate::sys::i2c_set_slave(file.as_raw_fd(), address)?;
        Ok(Self { file })
    }
}

fn short(what: &str, got: usize, wanted: usize) -> io::Error {
    io::Error::other(format!("short {what}: {got} of {wanted} bytes"))
}

impl Registers for I2cDev {
    fn write(&mut self, reg: u8, value: u8) -> io::Result<()> {
        let n = self.file.write(&[reg, value])?;
        if n != 2 {
            return Err(short("write", n, 2));
        }
        Ok(())
    }

    fn read(&mut self, reg: u8, buf: &mut [u8]) -> io::Result<()> {
        let n = self.file.write(&[reg])?;
        if n != 1 {
            return Err(short("write", n, 1));
        }
        let n = self.file.read(buf)?;
        if n != buf.len() {
            return Err(short("read", n, buf.len()));
        }
        Ok(())
    }
}

/// The MPU6050 over i2c-dev as an [`ImuSource`].
pub struct I2cImu {
    mpu: Mpu6050<I2cDev>,
}

/// Opens the profile's bus, checks and configures the chip, starts its FIFO.
pub fn open(imu: &Imu, session_start: Instant) -> Result<I2cImu, ImuError> {
    let name = format!("MPU6050 on {} at 0x{:02X}", imu.i2c_bus, imu.i2c_address);
    let fault = |problem| ImuError::Chip {
        name: name.clone(),
        problem,
    };
    let settings = Settings::from_profile(imu).map_err(|e| fault(ChipProblem::Settings(e)))?;
    if imu.i2c_address > 0x7F {
        return Err(fault(ChipProblem::Address(imu.i2c_address)));
    }
    let dev = I2cDev::open(&imu.i2c_bus, imu.i2c_address)
        .map_err(|e| fault(ChipProblem::OpenBus(Shared::new(e))))?;
    let mpu = Mpu6050::start(dev, name.clone(), settings, session_start)?;
    Ok(I2cImu { mpu })
}

impl ImuSource for I2cImu {
    fn describe(&self) -> String {
        self.mpu.describe()
    }

    fn rate_hz(&self) -> f64 {
        self.mpu.rate_hz()
    }

    fn poll(&mut self, out: &mut Vec<ImuReading>) -> Result<(), ImuError> {
        self.mpu.poll_with(out, &mut Instant::now)
    }

    fn health(&self) -> ImuHealth {
        self.mpu.health()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::{ImuKind, Profile};

    #[test]
    fn a_missing_bus_is_an_error_naming_it() {
        let mut profile = Profile::resolve(None).unwrap();
        profile.imu.kind = ImuKind::I2c;
        profile.imu.i2c_bus = "/dev/i2c-quell-test-none".into();
        let err = open(&profile.imu, Instant::now())
            .err()
            .unwrap()
            .to_string();
        assert_eq!(
            err,
            "IMU MPU6050 on /dev/i2c-quell-test-none at 0x68: cannot open the bus \
             (No such file or directory (os error 2))"
        );
        profile.imu.rate_hz = 300.0;
        let err = open(&profile.imu, Instant::now())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("rate_hz 300 is not 1000 Hz"), "{err}");
    }

    #[test]
    fn a_bus_another_session_holds_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let bus = dir.path().join("i2c-1");
        std::fs::write(&bus, b"").unwrap();
        let _held = crate::rig::port_lock::open_exclusive(&bus).unwrap();
        let Err(e) = I2cDev::open(bus.to_str().unwrap(), 0x68) else {
            panic!("opened a held bus");
        };
        assert!(e.to_string().starts_with("in use by"), "{e}");
    }
}
