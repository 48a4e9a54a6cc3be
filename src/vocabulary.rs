//! The words every layer shares, a leaf of the module graph: what a rig delivers (a sample)
//! and what its IMU stream has put up with. Rigs produce them, recordings store them, the
//! method and the workbench read them; none of those is needed to name them.

/// One time-stamped sample. Every rig uses one time base: seconds since the session started.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub t: f64,
    /// IMU specific force (gravity included) in the sensor frame, m/s².
    pub accel: [f64; 3],
    /// Joint angles as the servos measure them, rad.
    pub joints: Vec<f64>,
    /// Joint goals in force at this instant, rad.
    pub commanded: Vec<f64>,
    /// True tip position in the arm's plane, m, where the rig knows it (the simulator, a laser
    /// tracker).
    pub tip: Option<[f64; 2]>,
}

/// What a source has had to put up with so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ImuHealth {
    /// Readings that arrived and were delivered.
    pub received: u64,
    /// Lines that did not parse, or repeated a timestamp (skipped).
    #[serde(rename = "garbage")]
    pub garbage_lines: u64,
    /// Samples the device took that never arrived (from gaps in its timestamps).
    #[serde(rename = "dropped")]
    pub dropped_samples: u64,
    /// Samples filled in across those gaps, on the live path as the CSV path does.
    pub resampled: u64,
    /// Samples the device took before the port was opened, discarded.
    pub stale_on_open: u64,
    /// FIFO overflows (i2c).
    pub overflows: u64,
}

/// Standard gravity, m/s².
pub const STANDARD_GRAVITY: f64 = 9.80665;
