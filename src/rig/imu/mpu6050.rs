//! The MPU6050 read through its FIFO (its registers and settings are [`crate::models::mpu6050`]):
//! the driver, written against a [`Registers`] bus so that everything but the bus itself (Linux
//! i2c-dev, in `i2c.rs`) is tested here against a simulated chip.
//!
//! Register facts from the MPU-6000/MPU-6050 Register Map and Descriptions, rev. 4.2.

use std::io;
use std::time::Instant;

use super::clock::Aligner;
use super::{ChipProblem, ImuError};
use super::{ImuHealth, ImuReading};
use crate::profile::Imu;
use crate::rig::Shared;

pub use crate::models::mpu6050::*;

impl Settings {
    /// The registers for a profile's `[imu]` table.
    pub fn from_profile(imu: &Imu) -> Result<Self, SettingError> {
        Self::new(imu.rate_hz, imu.dlpf_hz, imu.range_g)
    }
}

/// A register bus to the chip: single-byte writes and burst reads from one address.
pub(crate) trait Registers {
    fn write(&mut self, reg: u8, value: u8) -> io::Result<()>;
    fn read(&mut self, reg: u8, buf: &mut [u8]) -> io::Result<()>;
}

/// Frames read in one transfer: a whole FIFO's worth (170 × 6 = 1020 bytes).
const FRAMES_PER_READ: usize = FIFO_BYTES / FRAME_BYTES;

/// An MPU6050 streaming accelerometer frames through its FIFO.
pub(crate) struct Mpu6050<R> {
    regs: R,
    name: String,
    settings: Settings,
    session_start: Instant,
    /// Samples since the last FIFO reset: the FIFO's only clock.
    index: u64,
    aligner: Aligner,
    overflows: u64,
    /// Readings delivered.
    received: u64,
    buf: Vec<u8>,
}

impl<R: Registers> Mpu6050<R> {
    /// Checks the chip, configures it and starts the FIFO. `name` is how errors and
    /// [`describe`](Self::describe) name it ("MPU6050 on /dev/i2c-1 at 0x68").
    pub fn start(
        regs: R,
        name: String,
        settings: Settings,
        session_start: Instant,
    ) -> Result<Self, ImuError> {
        let mut mpu = Self {
            regs,
            name,
            settings,
            session_start,
            index: 0,
            aligner: Aligner::default(),
            overflows: 0,
            received: 0,
            buf: vec![0; FRAMES_PER_READ * FRAME_BYTES],
        };
        let mut who = [0];
        mpu.read(reg::WHO_AM_I, &mut who, "WHO_AM_I")?;
        if who[0] & 0x7E != WHO_AM_I_MPU6050 {
            return Err(mpu.fault(ChipProblem::NotMpu6050(who[0])));
        }
        let s = mpu.settings;
        for (register, value, what) in [
            (reg::PWR_MGMT_1, PWR_WAKE_PLL_X, "PWR_MGMT_1"),
            (reg::SMPLRT_DIV, s.smplrt_div, "SMPLRT_DIV"),
            (reg::CONFIG, s.dlpf_cfg, "CONFIG"),
            (reg::ACCEL_CONFIG, s.accel_config, "ACCEL_CONFIG"),
            (reg::FIFO_EN, FIFO_EN_ACCEL, "FIFO_EN"),
        ] {
            mpu.write(register, value, what)?;
        }
        mpu.reset_fifo()?;
        Ok(mpu)
    }

    fn fault(&self, problem: ChipProblem) -> ImuError {
        ImuError::Chip {
            name: self.name.clone(),
            problem,
        }
    }

    fn write(&mut self, register: u8, value: u8, what: &'static str) -> Result<(), ImuError> {
        self.regs.write(register, value).map_err(|e| {
            self.fault(ChipProblem::Write {
                register: what,
                source: Shared::new(e),
            })
        })
    }

    fn read(&mut self, register: u8, buf: &mut [u8], what: &'static str) -> Result<(), ImuError> {
        self.regs.read(register, buf).map_err(|e| {
            self.fault(ChipProblem::Read {
                register: what,
                source: Shared::new(e),
            })
        })
    }

    /// Empties the FIFO and restarts its clock: what comes next is sample 0.
    fn reset_fifo(&mut self) -> Result<(), ImuError> {
        self.write(reg::USER_CTRL, USER_FIFO_RESET, "USER_CTRL")?;
        self.write(reg::USER_CTRL, USER_FIFO_EN, "USER_CTRL")?;
        let mut status = [0];
        self.read(reg::INT_STATUS, &mut status, "INT_STATUS")?; // clears a stale overflow
        self.index = 0;
        self.aligner.restart();
        Ok(())
    }

    /// Reads every whole frame queued. `now` is asked right after the FIFO count is read:
    /// every counted frame was sampled before it, the newest one by less than a period.
    pub(crate) fn poll_with(
        &mut self,
        out: &mut Vec<ImuReading>,
        now: &mut dyn FnMut() -> Instant,
    ) -> Result<(), ImuError> {
        let mut status = [0];
        self.read(reg::INT_STATUS, &mut status, "INT_STATUS")?;
        let mut count = [0; 2];
        self.read(reg::FIFO_COUNT_H, &mut count, "FIFO_COUNT")?;
        let arrival_s = now()
            .saturating_duration_since(self.session_start)
            .as_secs_f64();
        let count = usize::from(u16::from_be_bytes(count));
        if status[0] & INT_FIFO_OFLOW != 0 || count >= FIFO_BYTES {
            // The oldest samples are gone and the frames may be torn: start over.
            self.overflows += 1;
            return self.reset_fifo();
        }
        let mut frames = count / FRAME_BYTES;
        let period = self.settings.period_s();
        if frames > 0 {
            // The newest frame was sampled less than a period before `now`: only it bounds
            // the delay; the older ones in the batch waited in the FIFO.
            let newest = (self.index + frames as u64 - 1) as f64 * period;
            self.aligner.observe(newest, arrival_s);
        }
        while frames > 0 {
            let n = frames.min(FRAMES_PER_READ);
            let mut buf = std::mem::take(&mut self.buf);
            let batch = buf.get_mut(..n * FRAME_BYTES).unwrap_or_default();
            let read = self.read(reg::FIFO_R_W, batch, "FIFO_R_W");
            self.buf = buf;
            read?;
            let batch = self.buf.get(..n * FRAME_BYTES).unwrap_or_default();
            for frame in batch.chunks_exact(FRAME_BYTES) {
                let device_s = self.index as f64 * period;
                self.index += 1;
                self.received += 1;
                out.push(ImuReading {
                    t: self.aligner.time(device_s),
                    accel: decode_frame(frame, self.settings.scale),
                    filled: false,
                });
            }
            frames -= n;
        }
        Ok(())
    }

    pub fn describe(&self) -> String {
        format!(
            "{} ({} Hz, DLPF_CFG {})",
            self.name, self.settings.rate_hz, self.settings.dlpf_cfg
        )
    }

    pub fn rate_hz(&self) -> f64 {
        self.settings.rate_hz
    }

    pub fn health(&self) -> ImuHealth {
        ImuHealth {
            overflows: self.overflows,
            received: self.received,
            ..ImuHealth::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::Profile;
    use crate::vocabulary::STANDARD_GRAVITY;
    use std::collections::VecDeque;
    use std::time::Duration;

    fn imu(rate_hz: f64, dlpf_hz: f64, range_g: f64) -> Imu {
        let mut imu = Profile::resolve(None).unwrap().imu;
        imu.rate_hz = rate_hz;
        imu.dlpf_hz = dlpf_hz;
        imu.range_g = range_g;
        imu
    }

    /// A simulated MPU6050: a register file, and a FIFO filled at the rate its registers set.
    struct FakeChip {
        regs: [u8; 128],
        fifo: VecDeque<u8>,
        overflowed: bool,
        produced: u64,
        clock_s: f64,
        fail_reads: bool,
    }

    impl FakeChip {
        fn new() -> Self {
            let mut regs = [0; 128];
            regs[usize::from(reg::WHO_AM_I)] = 0x68;
            regs[usize::from(reg::PWR_MGMT_1)] = 0x40; // asleep after power-up
            Self {
                regs,
                fifo: VecDeque::new(),
                overflowed: false,
                produced: 0,
                clock_s: 0.0,
                fail_reads: false,
            }
        }

        fn rate_hz(&self) -> f64 {
            let cfg = self.regs[usize::from(reg::CONFIG)] & 7;
            gyro_output_rate(cfg) / (1.0 + f64::from(self.regs[usize::from(reg::SMPLRT_DIV)]))
        }

        /// Sample k reads (k, -k, 1000) counts.
        fn frame(k: u64) -> [u8; 6] {
            let k = (k % 30000) as i16;
            let mut f = [0; 6];
            f[..2].copy_from_slice(&k.to_be_bytes());
            f[2..4].copy_from_slice(&(-k).to_be_bytes());
            f[4..].copy_from_slice(&1000i16.to_be_bytes());
            f
        }

        fn run_for(&mut self, seconds: f64) {
            self.clock_s += seconds;
            let awake = self.regs[usize::from(reg::PWR_MGMT_1)] & 0x40 == 0;
            let queuing = self.regs[usize::from(reg::USER_CTRL)] & USER_FIFO_EN != 0
                && self.regs[usize::from(reg::FIFO_EN)] & FIFO_EN_ACCEL != 0;
            while (self.produced + 1) as f64 / self.rate_hz() <= self.clock_s + 1e-12 {
                if awake && queuing {
                    for b in Self::frame(self.produced) {
                        if self.fifo.len() == FIFO_BYTES {
                            self.fifo.pop_front();
                            self.overflowed = true;
                        }
                        self.fifo.push_back(b);
                    }
                }
                self.produced += 1;
            }
        }
    }

    impl Registers for &mut FakeChip {
        fn write(&mut self, register: u8, mut value: u8) -> io::Result<()> {
            if register == reg::USER_CTRL {
                if value & USER_FIFO_RESET != 0 {
                    self.fifo.clear();
                }
                value &= !USER_FIFO_RESET; // clears itself
            }
            self.regs[usize::from(register)] = value;
            Ok(())
        }

        fn read(&mut self, register: u8, buf: &mut [u8]) -> io::Result<()> {
            if self.fail_reads {
                return Err(io::Error::other("no ACK"));
            }
            match register {
                reg::FIFO_R_W => {
                    for b in buf {
                        *b = self.fifo.pop_front().expect("read past the FIFO count");
                    }
                }
                reg::FIFO_COUNT_H => {
                    buf.copy_from_slice(&(self.fifo.len() as u16).to_be_bytes()[..buf.len()]);
                }
                reg::INT_STATUS => {
                    buf[0] = if self.overflowed { INT_FIFO_OFLOW } else { 0 };
                    self.overflowed = false;
                }
                r => buf.copy_from_slice(&self.regs[usize::from(r)..usize::from(r) + buf.len()]),
            }
            Ok(())
        }
    }

    #[test]
    fn the_driver_configures_reads_and_recovers_from_overflow() {
        let settings = Settings::from_profile(&imu(200.0, 44.0, 2.0)).unwrap();
        let mut chip = FakeChip::new();
        let start = Instant::now();
        let mut mpu =
            Mpu6050::start(&mut chip, "/dev/i2c-1 @0x68".into(), settings, start).unwrap();
        let mut out = Vec::new();
        let mut sim_s = 0.0;
        let mut step = |mpu: &mut Mpu6050<&mut FakeChip>, out: &mut Vec<ImuReading>, dt: f64| {
            sim_s += dt;
            mpu.regs.run_for(dt);
            let at = start + Duration::from_secs_f64(sim_s);
            mpu.poll_with(out, &mut || at)
        };
        step(&mut mpu, &mut out, 0.1).unwrap();
        assert_eq!(mpu.regs.regs[usize::from(reg::PWR_MGMT_1)], PWR_WAKE_PLL_X);
        assert_eq!(mpu.regs.regs[usize::from(reg::ACCEL_CONFIG)], 0);
        assert_eq!(out.len(), 20, "0.1 s at 200 Hz");
        let scale = 2.0 * STANDARD_GRAVITY / 32768.0;
        assert_eq!(out[3].accel, [3.0 * scale, -3.0 * scale, 1000.0 * scale]);
        for w in out.windows(2) {
            assert!((w[1].t - w[0].t - 0.005).abs() < 1e-9);
        }
        // The newest sample was taken at 0.1 s; the first poll's arrival pins it there.
        assert!((out[19].t - 0.1).abs() < 1e-9, "{}", out[19].t);
        for _ in 0..20 {
            step(&mut mpu, &mut out, 0.05).unwrap();
        }
        assert_eq!(out.len(), 220);
        assert_eq!(mpu.health().overflows, 0);
        // Nobody reads for 3 s: 600 frames into a 170-frame FIFO.
        let before = out.len();
        step(&mut mpu, &mut out, 3.0).unwrap();
        assert_eq!(mpu.health().overflows, 1);
        assert_eq!(out.len(), before, "torn frames are thrown away");
        let last = out.last().unwrap().t;
        step(&mut mpu, &mut out, 0.05).unwrap();
        assert_eq!(out.len(), before + 10);
        assert!(out[before].t >= last);
        assert!((out.last().unwrap().t - 4.15).abs() < 1e-6);
        // A bus that stops answering is an error naming the device.
        mpu.regs.fail_reads = true;
        let err = step(&mut mpu, &mut out, 0.05).unwrap_err().to_string();
        assert!(
            err.starts_with("IMU /dev/i2c-1 @0x68: cannot read INT_STATUS"),
            "{err}"
        );
    }

    #[test]
    fn another_chip_is_refused() {
        let mut chip = FakeChip::new();
        chip.regs[usize::from(reg::WHO_AM_I)] = 0x70; // an MPU6500
        let settings = Settings::from_profile(&imu(200.0, 44.0, 16.0)).unwrap();
        let err = Mpu6050::start(
            &mut chip,
            "/dev/i2c-1 @0x68".into(),
            settings,
            Instant::now(),
        )
        .err()
        .unwrap()
        .to_string();
        assert!(err.contains("WHO_AM_I reads 0x70, not 0x68"), "{err}");
    }
}
