//! The MPU6050's registers and what a configuration means for them: register facts, the
//! settings for a sample rate, filter and range, and one FIFO frame decoded. Pure: the profile
//! checks its `[imu]` table against it, and the i2c driver (`rig::imu`) writes it.
//!
//! Register facts from the MPU-6000/MPU-6050 Register Map and Descriptions, rev. 4.2.

use crate::vocabulary::STANDARD_GRAVITY;

/// Register addresses.
pub mod reg {
    pub(crate) const SMPLRT_DIV: u8 = 0x19;
    pub(crate) const CONFIG: u8 = 0x1A;
    pub(crate) const ACCEL_CONFIG: u8 = 0x1C;
    pub(crate) const FIFO_EN: u8 = 0x23;
    pub(crate) const INT_STATUS: u8 = 0x3A;
    pub(crate) const USER_CTRL: u8 = 0x6A;
    pub(crate) const PWR_MGMT_1: u8 = 0x6B;
    /// FIFO_COUNT_H; FIFO_COUNT_L follows. Reading H latches both.
    pub(crate) const FIFO_COUNT_H: u8 = 0x72;
    pub const FIFO_R_W: u8 = 0x74;
    pub(crate) const WHO_AM_I: u8 = 0x75;
}

/// PWR_MGMT_1: SLEEP clear, CLKSEL = 1 (PLL on the X gyro, steadier than the internal
/// oscillator).
pub(crate) const PWR_WAKE_PLL_X: u8 = 0x01;
/// FIFO_EN: ACCEL_FIFO_EN (bit 3), the only data we queue: 6 bytes a sample.
pub(crate) const FIFO_EN_ACCEL: u8 = 1 << 3;
/// USER_CTRL: FIFO_EN (bit 6) and FIFO_RESET (bit 2, clears itself).
pub(crate) const USER_FIFO_EN: u8 = 1 << 6;
pub(crate) const USER_FIFO_RESET: u8 = 1 << 2;
/// INT_STATUS: FIFO_OFLOW_INT (bit 4), cleared by reading the register.
pub(crate) const INT_FIFO_OFLOW: u8 = 1 << 4;
/// WHO_AM_I reads 0x68 (bits 6:1) whatever the AD0 pin.
pub(crate) const WHO_AM_I_MPU6050: u8 = 0x68;
/// FIFO capacity, bytes.
pub(crate) const FIFO_BYTES: usize = 1024;
/// One FIFO frame: ACCEL_XOUT, _YOUT, _ZOUT, big-endian.
pub(crate) const FRAME_BYTES: usize = 6;

/// DLPF_CFG settings by accelerometer bandwidth, Hz; 0 is the filter off (260 Hz).
const DLPF: [(f64, u8); 7] = [
    (260.0, 0),
    (184.0, 1),
    (94.0, 2),
    (44.0, 3),
    (21.0, 4),
    (10.0, 5),
    (5.0, 6),
];

/// Register values for a profile's `[imu]` table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Settings {
    pub dlpf_cfg: u8,
    pub smplrt_div: u8,
    /// ACCEL_CONFIG: AFS_SEL in bits 4:3.
    pub accel_config: u8,
    /// The rate these give, Hz.
    pub rate_hz: f64,
    /// m/s² per count.
    pub scale: f64,
}

/// A setting the chip cannot do: the profile key it comes from, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct SettingError {
    pub key: &'static str,
    pub message: String,
}

impl Settings {
    /// The registers for a sample rate (Hz), an accelerometer bandwidth (Hz) and a range (g).
    pub fn new(rate_hz: f64, dlpf_hz: f64, range_g: f64) -> Result<Self, SettingError> {
        let fail = |key, message| SettingError { key, message };
        let dlpf_cfg = dlpf_cfg(dlpf_hz).map_err(|m| fail("dlpf_hz", m))?;
        let smplrt_div = sample_rate_divider(rate_hz, dlpf_cfg).map_err(|m| fail("rate_hz", m))?;
        let afs_sel = match range_g {
            2.0 => 0,
            4.0 => 1,
            8.0 => 2,
            16.0 => 3,
            other => {
                return Err(fail(
                    "range_g",
                    format!("range_g {other} is not 2, 4, 8 or 16"),
                ));
            }
        };
        Ok(Self {
            dlpf_cfg,
            smplrt_div,
            accel_config: afs_sel << 3,
            rate_hz: gyro_output_rate(dlpf_cfg) / (1.0 + f64::from(smplrt_div)),
            scale: mps2_per_count(range_g),
        })
    }

    /// Sample period, s.
    pub(crate) fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// m/s² per accelerometer count at a full-scale range of `range_g`: 16-bit counts over ±range.
pub(crate) fn mps2_per_count(range_g: f64) -> f64 {
    range_g * STANDARD_GRAVITY / 32768.0
}

/// The DLPF_CFG whose accelerometer bandwidth is `dlpf_hz` exactly.
pub(crate) fn dlpf_cfg(dlpf_hz: f64) -> Result<u8, String> {
    DLPF.iter()
        .find(|(hz, _)| (hz - dlpf_hz).abs() < 0.5)
        .map(|&(_, cfg)| cfg)
        .ok_or_else(|| {
            format!(
                "dlpf_hz {dlpf_hz} is not an MPU6050 filter setting: choose 260 (off), 184, 94, \
                 44, 21, 10 or 5"
            )
        })
}

/// The rate SMPLRT_DIV divides: 8 kHz with the filter off, 1 kHz with it on.
pub(crate) fn gyro_output_rate(dlpf_cfg: u8) -> f64 {
    if dlpf_cfg == 0 { 8000.0 } else { 1000.0 }
}

/// SMPLRT_DIV for `rate_hz`: the rate must be the output rate over 1 + SMPLRT_DIV exactly.
pub(crate) fn sample_rate_divider(rate_hz: f64, dlpf_cfg: u8) -> Result<u8, String> {
    let base = gyro_output_rate(dlpf_cfg);
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 1000.0) {
        return Err(format!(
            "rate_hz {rate_hz}: the accelerometer delivers at most 1000 Hz"
        ));
    }
    let ratio = base / rate_hz;
    let n = ratio.round();
    if (ratio - n).abs() > 1e-6 * ratio || !(1.0..=256.0).contains(&n) {
        let lower = base / ratio.ceil().clamp(1.0, 256.0);
        let upper = base / ratio.floor().clamp(1.0, 256.0);
        return Err(format!(
            "rate_hz {rate_hz} is not {base} Hz / (1 + SMPLRT_DIV) with the DLPF {}: the nearest \
             rates are {lower:.4} and {upper:.4} Hz",
            if dlpf_cfg == 0 { "off" } else { "on" }
        ));
    }
    Ok((n - 1.0) as u8)
}

/// One FIFO frame as m/s².
pub(crate) fn decode_frame(frame: &[u8], scale: f64) -> [f64; 3] {
    // Big-endian pairs; a frame cut short (never: FIFO frames are read whole) reads NaN.
    let (pairs, _) = frame.as_chunks::<2>();
    std::array::from_fn(|i| {
        pairs
            .get(i)
            .map_or(f64::NAN, |&p| f64::from(i16::from_be_bytes(p)) * scale)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dlpf_settings_follow_the_register_map() {
        let cfgs: Vec<u8> = [260.0, 184.0, 94.0, 44.0, 21.0, 10.0, 5.0]
            .iter()
            .map(|&hz| dlpf_cfg(hz).unwrap())
            .collect();
        assert_eq!(cfgs, [0, 1, 2, 3, 4, 5, 6]);
        let err = dlpf_cfg(50.0).unwrap_err();
        assert!(err.contains("dlpf_hz 50") && err.contains("44"), "{err}");
    }

    #[test]
    fn the_divider_hits_the_rate_or_refuses() {
        assert_eq!(sample_rate_divider(1000.0, 3), Ok(0));
        assert_eq!(sample_rate_divider(200.0, 3), Ok(4));
        assert_eq!(sample_rate_divider(250.0, 1), Ok(3));
        assert_eq!(sample_rate_divider(1000.0 / 256.0, 6), Ok(255));
        // Filter off: 8 kHz is divided.
        assert_eq!(sample_rate_divider(1000.0, 0), Ok(7));
        assert_eq!(sample_rate_divider(200.0, 0), Ok(39));
        assert_eq!(sample_rate_divider(8000.0 / 256.0, 0), Ok(255));
        let err = sample_rate_divider(300.0, 3).unwrap_err();
        assert!(err.contains("250.0000 and 333.3333"), "{err}");
        assert!(sample_rate_divider(3.0, 3).is_err(), "below 1 kHz / 256");
        assert!(
            sample_rate_divider(2000.0, 0).is_err(),
            "accel tops at 1 kHz"
        );
        assert!(sample_rate_divider(f64::NAN, 3).is_err());
    }

    #[test]
    fn settings_from_a_profile() {
        let s = Settings::new(200.0, 44.0, 16.0).unwrap();
        assert_eq!((s.dlpf_cfg, s.smplrt_div, s.accel_config), (3, 4, 0x18));
        assert_eq!(s.rate_hz, 200.0);
        for (g, byte) in [(2.0, 0x00), (4.0, 0x08), (8.0, 0x10)] {
            let s = Settings::new(500.0, 260.0, g).unwrap();
            assert_eq!((s.accel_config, s.smplrt_div), (byte, 15));
        }
        assert!(Settings::new(300.0, 44.0, 16.0).is_err());
    }

    #[test]
    fn frames_are_big_endian_counts() {
        let scale = 2.0 * STANDARD_GRAVITY / 32768.0;
        let a = decode_frame(&[0x40, 0x00, 0xC0, 0x00, 0x80, 0x00], scale);
        assert_eq!(
            a,
            [STANDARD_GRAVITY, -STANDARD_GRAVITY, -2.0 * STANDARD_GRAVITY]
        );
        let a = decode_frame(&[0x00, 0x01, 0xFF, 0xFF, 0x7F, 0xFF], 1.0);
        assert_eq!(a, [1.0, -1.0, 32767.0]);
    }
}
