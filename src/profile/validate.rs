//! A profile's semantic checks: every quantity within what a desk-sized arm, its servos and its
//! IMU can physically have, and every count that sizes an allocation or a loop bounded, so that
//! a profile that loads is one the simulator, the control loop and the analysis can run. Each
//! error says the key, the value, the bound and its unit.
#![allow(
    clippy::indexing_slicing,
    reason = "the sim table's per-joint lists are indexed by joint after their lengths are checked against the joints above; the 2-joint pose sweep runs only once two joints are known"
)]

use super::{ImuKind, Profile, RigKind, Sim};
use crate::analysis::synth::G;
use crate::tomlfile::quote;

/// The fewest frequency bins of the residual window an analysis band may span.
const MIN_BAND_BINS: f64 = 4.0;

/// (table, key, message): the table as written in the file, `[[joints]]` entries as `joints.N`.
pub(super) type Invalid = (String, String, String);

fn fail<T>(table: &str, key: &str, message: String) -> Result<T, Invalid> {
    Err((table.to_string(), key.to_string(), message))
}

/// A number as short as it reads: `1e9` rather than nine zeros, `1e300` rather than 301 digits.
pub(crate) fn num(v: f64) -> String {
    let a = v.abs();
    if v != 0.0 && v.is_finite() && !(1e-3..1e6).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// `v` within `lo..=hi` (and finite); `why` says where the bound comes from.
fn within(
    table: &str,
    key: &str,
    v: f64,
    (lo, hi): (f64, f64),
    unit: &str,
    why: &str,
) -> Result<(), Invalid> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        return Ok(());
    }
    // Degrees are written 90°, other units 90 Hz.
    let unit = if unit.starts_with('°') {
        unit.to_string()
    } else {
        format!(" {unit}")
    };
    fail(
        table,
        key,
        format!(
            "{}{unit} is outside {}..={}{unit} ({why})",
            num(v),
            num(lo),
            num(hi)
        ),
    )
}

/// An integer within `lo..=hi`.
fn within_int(
    table: &str,
    key: &str,
    v: u64,
    (lo, hi): (u64, u64),
    unit: &str,
    why: &str,
) -> Result<(), Invalid> {
    if (lo..=hi).contains(&v) {
        return Ok(());
    }
    fail(
        table,
        key,
        format!("{v}{unit} is outside {lo}..={hi}{unit} ({why})"),
    )
}

/// A name shown in the workbench and the reports: 1..=`max` printable characters.
fn printable(table: &str, key: &str, s: &str, max: usize) -> Result<(), Invalid> {
    let n = s.chars().count();
    if n == 0 || n > max || s.chars().any(char::is_control) {
        return fail(
            table,
            key,
            format!(
                "'{}' must be 1..={max} printable characters, got {n}",
                quote(s)
            ),
        );
    }
    Ok(())
}

/// The servo bus's control loop: the Dynamixel bus cannot take goals much faster than 2 kHz
/// (a sync write to two servos is ~30 bytes, 0.3 ms at 1 Mbaud), and slower than 1 Hz there is
/// no shaping to do.
const CONTROL_RATE_HZ: (f64, f64) = (1.0, 2000.0);
/// The MPU6050 samples at ~4 Hz (1 kHz / 256) to 1 kHz; below 10 Hz the band above 0.5 Hz no
/// longer fits under Nyquist with room for two modes.
const IMU_RATE_HZ: (f64, f64) = (10.0, 1000.0);
/// The MPU6050's DLPF bandwidths run from 5 Hz to 260 Hz (off).
const DLPF_HZ: (f64, f64) = (5.0, 260.0);
/// A residual window: at least a period of a 4 Hz mode, at most two minutes of samples.
const WINDOW_S: (f64, f64) = (0.25, 120.0);
/// Modes fitted per window: the fit's cost grows with their number, and an arm rarely shows
/// more than a few in the band.
const MODES: (u64, u64) = (1, 8);
/// The settling band: finer than an encoder count at the tip means nothing, a metre is no band.
const SETTLE_BAND_MM: (f64, f64) = (0.01, 1000.0);
const JOINTS: (u64, u64) = (1, 8);
/// The survey grid: per axis and in all (each node is one move and one window).
const GRID_AXIS_POINTS: (usize, usize) = (1, 32);
const GRID_NODES_MAX: usize = 1024;
/// Joint limits: one turn either way (an X-series servo in position mode turns 0..360°).
const JOINT_DEG: f64 = 360.0;
/// X-series Profile Velocity and Profile Acceleration registers.
const PROFILE_RAW_MAX: u64 = 32_767;
/// The baud rates of X-series servos (register 8).
const SERVO_BAUDS: [u32; 8] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
];
/// The Bus Watchdog register counts 20 ms, 1..=127.
const WATCHDOG_MS: (u64, u64) = (20, 127 * 20);
/// The watchdog is fed once per control tick: it must outlast a few late ticks.
const WATCHDOG_TICKS: f64 = 3.0;
/// A status packet takes well under a millisecond at 1 Mbaud and ~15 ms at 9600 baud; beyond a
/// second a dead servo stalls the control loop.
const TIMEOUT_MS: (u64, u64) = (1, 1000);

// The simulated arm's physics: a desk-sized flexible arm, from a millimetre flexure of one gram
// to a ten-metre boom of 100 kg, so that ordinary typos (1e300, a lost decimal point) are
// refused before they reach the integrator.
const LENGTH_M: (f64, f64) = (1e-3, 10.0);
const MASS_KG: (f64, f64) = (1e-3, 100.0);
const TIP_MASS_KG: (f64, f64) = (0.0, 100.0);
const STIFFNESS_NM_PER_RAD: (f64, f64) = (1e-3, 1e5);
const DAMPING_NMS_PER_RAD: (f64, f64) = (0.0, 1e3);
/// 0 (the arm lying flat) to twice the Earth's.
const GRAVITY_MPS2: (f64, f64) = (0.0, 20.0);
/// Up to ten turns a second, several times any X-series servo.
const SERVO_SPEED_DPS: (f64, f64) = (1.0, 3600.0);
const SERVO_GAIN_PER_S: (f64, f64) = (1.0, 1000.0);
/// The physics rate bounds the steps per simulated second (a 4 s window is at most 400 000).
const MIN_STEP_HZ: (f64, f64) = (100.0, 100_000.0);
/// RK4 steps per period of the fastest mode, for the integration to be accurate.
const STEPS_PER_PERIOD: f64 = 20.0;
/// The springs must hold the arm up: the static sag under gravity stays below this.
const SAG_MAX_RAD: f64 = std::f64::consts::FRAC_PI_6;
/// Nor may a full-speed step wind a link further from its servo than this: the sag, the kick
/// of the start and that of the stop together stay under half a turn, where the simulator
/// stops (the lumped spring is a model of small deflections).
const STEP_WIND_MAX_RAD: f64 = std::f64::consts::FRAC_PI_4;

impl Profile {
    pub(super) fn validate(&self) -> Result<(), Invalid> {
        printable("", "name", &self.name, 64)?;
        within(
            "control",
            "rate_hz",
            self.control.rate_hz,
            CONTROL_RATE_HZ,
            "Hz",
            "goal positions streamed to the servos",
        )?;
        self.validate_joints()?;
        self.validate_imu()?;
        self.validate_analysis()?;
        self.validate_survey()?;
        within(
            "shaping",
            "map_margin_deg",
            self.shaping.map_margin_deg,
            (0.0, 90.0),
            "°",
            "how far outside the map a move may go",
        )?;
        self.validate_hardware()?;
        match (self.rig.kind, &self.sim) {
            (RigKind::Dynamixel, _) => Ok(()),
            (RigKind::Sim, None) => {
                fail("rig", "kind", "kind = \"sim\" needs a [sim] table".into())
            }
            (RigKind::Sim, Some(sim)) => {
                if self.joints.len() != 2 {
                    return fail(
                        "",
                        "joints",
                        format!(
                            "the simulated arm has 2 joints, the profile lists {}",
                            self.joints.len()
                        ),
                    );
                }
                validate_sim(sim, self.imu.rate_hz, &self.joints)
            }
        }
    }

    fn validate_joints(&self) -> Result<(), Invalid> {
        if self.joints.is_empty() {
            return fail(
                "",
                "joints",
                "a profile needs at least one [[joints]] entry".into(),
            );
        }
        within_int(
            "",
            "joints",
            self.joints.len() as u64,
            JOINTS,
            " joints",
            "the survey grid grows as the product of the axes",
        )?;
        let mut names = std::collections::BTreeSet::new();
        for (i, j) in self.joints.iter().enumerate() {
            let table = format!("joints.{i}");
            printable(&table, "name", &j.name, 32)?;
            if !names.insert(j.name.as_str()) {
                return fail(
                    &table,
                    "name",
                    format!("a second joint named '{}'", quote(&j.name)),
                );
            }
            if let Some(model) = &j.model {
                printable(&table, "model", model, 32)?;
            }
            let limits = (-JOINT_DEG, JOINT_DEG);
            let why = "one turn either way";
            within(&table, "min_deg", j.min_deg, limits, "°", why)?;
            within(&table, "max_deg", j.max_deg, limits, "°", why)?;
            if j.min_deg >= j.max_deg {
                return fail(
                    &table,
                    "max_deg",
                    format!(
                        "joint '{}': need min_deg < max_deg, got {}° and {}°",
                        j.name,
                        num(j.min_deg),
                        num(j.max_deg)
                    ),
                );
            }
            if !(j.min_deg..=j.max_deg).contains(&j.home_deg) {
                return fail(
                    &table,
                    "home_deg",
                    format!(
                        "joint '{}': home {}° is outside its limits {}°..{}°",
                        j.name,
                        num(j.home_deg),
                        num(j.min_deg),
                        num(j.max_deg)
                    ),
                );
            }
            if let Some(speed) = j.speed_dps {
                within(
                    &table,
                    "speed_dps",
                    speed,
                    SERVO_SPEED_DPS,
                    "°/s",
                    "up to ten turns a second",
                )?;
            }
            let register = "the X-series register's range, raw units";
            for (key, v) in [
                ("profile_velocity", j.profile_velocity),
                ("profile_acceleration", j.profile_acceleration),
            ] {
                within_int(
                    &table,
                    key,
                    u64::from(v),
                    (0, PROFILE_RAW_MAX),
                    "",
                    register,
                )?;
            }
        }
        Ok(())
    }

    fn validate_imu(&self) -> Result<(), Invalid> {
        let imu = &self.imu;
        within(
            "imu",
            "rate_hz",
            imu.rate_hz,
            IMU_RATE_HZ,
            "Hz",
            "what an MPU6050 samples at",
        )?;
        if ![2.0, 4.0, 8.0, 16.0].contains(&imu.range_g) {
            return fail(
                "imu",
                "range_g",
                format!("must be 2, 4, 8 or 16, got {}", num(imu.range_g)),
            );
        }
        within(
            "imu",
            "dlpf_hz",
            imu.dlpf_hz,
            DLPF_HZ,
            "Hz",
            "the MPU6050's filter settings",
        )?;
        within(
            "imu",
            "noise_ug_per_rthz",
            imu.noise_ug_per_rthz,
            (0.0, 10_000.0),
            "µg/√Hz",
            "the MPU6050 has 400",
        )?;
        for b in imu.bias_mps2 {
            within(
                "imu",
                "bias_mps2",
                b,
                (-G, G),
                "m/s²",
                "an accelerometer's offset is well under 1 g",
            )?;
        }
        match imu.kind {
            ImuKind::Serial => {
                match imu.port.as_deref() {
                    None => return fail("imu", "port", "kind = \"serial\" needs a port".into()),
                    Some(port) => printable("imu", "port", port, 4096)?,
                }
                within_int(
                    "imu",
                    "baud",
                    u64::from(imu.baud),
                    (1_200, 4_000_000),
                    " baud",
                    "a serial port's rates",
                )?;
            }
            ImuKind::I2c => {
                printable("imu", "i2c_bus", &imu.i2c_bus, 4096)?;
                if ![0x68, 0x69].contains(&imu.i2c_address) {
                    return fail(
                        "imu",
                        "i2c_address",
                        format!(
                            "the MPU6050 answers at 0x68 (AD0 low) or 0x69 (AD0 high), got 0x{:X}",
                            imu.i2c_address
                        ),
                    );
                }
                let chip =
                    crate::models::mpu6050::Settings::new(imu.rate_hz, imu.dlpf_hz, imu.range_g);
                if let Err(e) = chip {
                    return fail("imu", e.key, format!("the MPU6050 cannot do this: {e}"));
                }
            }
            ImuKind::Sim | ImuKind::None => {}
        }
        Ok(())
    }

    fn validate_analysis(&self) -> Result<(), Invalid> {
        let [lo, hi] = self.analysis.band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return fail(
                "analysis",
                "band_hz",
                format!("need 0 < low < high, got [{}, {}] Hz", num(lo), num(hi)),
            );
        }
        let nyquist = self.imu.rate_hz / 2.0;
        if hi > nyquist {
            return fail(
                "analysis",
                "band_hz",
                format!(
                    "band reaches {} Hz, above the IMU's Nyquist frequency {} Hz",
                    num(hi),
                    num(nyquist)
                ),
            );
        }
        within_int(
            "analysis",
            "modes",
            self.analysis.modes as u64,
            MODES,
            " modes",
            "fitted per window",
        )?;
        within(
            "analysis",
            "window_s",
            self.analysis.window_s,
            WINDOW_S,
            "s",
            "the residual window after a move",
        )?;
        within(
            "analysis",
            "settle_band_mm",
            self.analysis.settle_band_mm,
            SETTLE_BAND_MM,
            "mm",
            "the band the tip settles in",
        )?;
        // A band narrower than a few of the window's frequency bins holds no peak to find:
        // every move would read "no mode found" and every survey node "missing".
        let bins = MIN_BAND_BINS / self.analysis.window_s;
        if hi - lo < bins {
            return fail(
                "analysis",
                "band_hz",
                format!(
                    "the band [{}, {}] Hz is narrower than {} Hz, {MIN_BAND_BINS} bins of the {} s \
                     residual window (1 / window_s apart): no peak could be found in it",
                    num(lo),
                    num(hi),
                    num(bins),
                    num(self.analysis.window_s)
                ),
            );
        }
        for v in self.analysis.link_lengths_m.into_iter().flatten() {
            within(
                "analysis",
                "link_lengths_m",
                v,
                LENGTH_M,
                "m",
                "a desk-sized arm",
            )?;
        }
        Ok(())
    }

    fn validate_survey(&self) -> Result<(), Invalid> {
        let grid = &self.survey.grid_deg;
        if grid.len() != self.joints.len() {
            return fail(
                "survey",
                "grid_deg",
                format!("{} axes for {} joints", grid.len(), self.joints.len()),
            );
        }
        use crate::map::GridProblem;
        let (per_axis, max_nodes) = (GRID_AXIS_POINTS, GRID_NODES_MAX);
        crate::map::check_axes(grid, per_axis.0..=per_axis.1, max_nodes).or_else(|p| {
            let problem = match p {
                GridProblem::AxisLength { axis, len } => format!(
                    "axis {axis} has {len} angles, not {}..={} (each is a surveyed pose)",
                    per_axis.0, per_axis.1
                ),
                GridProblem::NotIncreasing { axis } => {
                    format!("axis {axis} must be strictly increasing")
                }
                GridProblem::TooManyNodes(nodes) => {
                    format!("{nodes} nodes, more than {max_nodes} (each is a move and a window)")
                }
            };
            fail("survey", "grid_deg", problem)
        })?;
        for (axis, joint) in grid.iter().zip(&self.joints) {
            if let Some(v) = axis
                .iter()
                .find(|v| !(joint.min_deg..=joint.max_deg).contains(*v))
            {
                return fail(
                    "survey",
                    "grid_deg",
                    format!(
                        "{}° is outside joint '{}' ({}°..{}°)",
                        num(*v),
                        joint.name,
                        num(joint.min_deg),
                        num(joint.max_deg)
                    ),
                );
            }
        }
        within(
            "survey",
            "approach_deg",
            self.survey.approach_deg,
            (15.0, 180.0),
            "°",
            "a step that excites the modes",
        )?;
        within(
            "survey",
            "probe_deg",
            self.survey.probe_deg,
            (0.0, 15.0),
            "°",
            "a small step, whose residual stays linear; 0 for none",
        )
    }

    /// The checks of a hardware profile: a port, one servo ID per joint, units, IMU source, and
    /// the bus settings the servos' registers can hold.
    fn validate_hardware(&self) -> Result<(), Invalid> {
        for (i, j) in self.joints.iter().enumerate() {
            if j.direction != 1 && j.direction != -1 {
                return fail(
                    &format!("joints.{i}"),
                    "direction",
                    format!("must be 1 or -1, got {}", j.direction),
                );
            }
            if !(0..4096).contains(&j.zero_raw) {
                return fail(
                    &format!("joints.{i}"),
                    "zero_raw",
                    format!("must be a position count 0..4095, got {}", j.zero_raw),
                );
            }
        }
        match (self.rig.kind, self.imu.kind) {
            (RigKind::Sim, ImuKind::Sim) => {}
            (RigKind::Sim, other) => {
                return fail(
                    "imu",
                    "kind",
                    format!(
                        "the simulated arm has the simulated IMU, not \"{}\"",
                        format!("{other:?}").to_lowercase()
                    ),
                );
            }
            (RigKind::Dynamixel, ImuKind::Sim) => {
                return fail(
                    "imu",
                    "kind",
                    "a hardware rig needs \"serial\", \"i2c\" or \"none\"".into(),
                );
            }
            (RigKind::Dynamixel, _) => {}
        }
        if self.rig.kind != RigKind::Dynamixel {
            return Ok(());
        }
        let rig = &self.rig;
        match rig.port.as_deref() {
            None | Some("") => {
                return fail("rig", "port", "kind = \"dynamixel\" needs a port".into());
            }
            Some(port) => printable("rig", "port", port, 4096)?,
        }
        if !SERVO_BAUDS.contains(&rig.baud) {
            return fail(
                "rig",
                "baud",
                format!(
                    "{} baud is not an X-series servo's rate: {}",
                    rig.baud,
                    SERVO_BAUDS.map(|b| b.to_string()).join(", ")
                ),
            );
        }
        within_int(
            "rig",
            "watchdog_ms",
            u64::from(rig.watchdog_ms),
            WATCHDOG_MS,
            " ms",
            "the Bus Watchdog register counts 20 ms, 1..=127",
        )?;
        let tick_ms = 1000.0 / self.control.rate_hz;
        let needed = (WATCHDOG_TICKS * tick_ms).ceil();
        if f64::from(rig.watchdog_ms) < needed {
            let fix = if needed > WATCHDOG_MS.1 as f64 {
                format!(
                    "more than the register's {} ms: raise control.rate_hz",
                    WATCHDOG_MS.1
                )
            } else {
                format!("set watchdog_ms to at least {needed} ms")
            };
            return fail(
                "rig",
                "watchdog_ms",
                format!(
                    "{} ms is less than {WATCHDOG_TICKS} control ticks ({} ms each at \
                     control.rate_hz = {} Hz): the watchdog, fed once a tick, would trip; \
                     {fix}",
                    rig.watchdog_ms,
                    num(tick_ms),
                    num(self.control.rate_hz)
                ),
            );
        }
        within_int(
            "rig",
            "timeout_ms",
            u64::from(rig.timeout_ms),
            TIMEOUT_MS,
            " ms",
            "the wait for a status packet",
        )?;
        if rig.return_delay_us > 508 {
            return fail(
                "rig",
                "return_delay_us",
                format!(
                    "{} µs is outside 0..=508 µs (the register counts 2 µs)",
                    rig.return_delay_us
                ),
            );
        }
        let mut seen = std::collections::BTreeMap::new();
        for (i, j) in self.joints.iter().enumerate() {
            let table = format!("joints.{i}");
            let Some(id) = j.id else {
                return fail(&table, "id", format!("joint '{}' needs a servo id", j.name));
            };
            if id > 252 {
                return fail(&table, "id", format!("servo ids are 0..252, got {id}"));
            }
            if let Some(other) = seen.insert(id, j.name.clone()) {
                return fail(&table, "id", format!("id {id} is already joint '{other}'"));
            }
        }
        Ok(())
    }
}

/// The simulated arm: each parameter in its physical range, then the arm as a whole: its
/// springs hold it up, and the integrator resolves its fastest motion.
fn validate_sim(sim: &Sim, imu_rate_hz: f64, joints: &[super::Joint]) -> Result<(), Invalid> {
    let arrays = [
        ("link_lengths_m", sim.link_lengths_m, LENGTH_M, "m"),
        ("link_masses_kg", sim.link_masses_kg, MASS_KG, "kg"),
        (
            "stiffness_nm_per_rad",
            sim.stiffness_nm_per_rad,
            STIFFNESS_NM_PER_RAD,
            "N·m/rad",
        ),
        (
            "damping_nms_per_rad",
            sim.damping_nms_per_rad,
            DAMPING_NMS_PER_RAD,
            "N·m·s/rad",
        ),
        (
            "servo_speed_dps",
            sim.servo_speed_dps,
            SERVO_SPEED_DPS,
            "°/s",
        ),
        (
            "servo_gain_per_s",
            sim.servo_gain_per_s,
            SERVO_GAIN_PER_S,
            "1/s",
        ),
    ];
    let why = "a desk-sized arm";
    for (key, values, range, unit) in arrays {
        for v in values {
            within("sim", key, v, range, unit, why)?;
        }
    }
    within(
        "sim",
        "tip_mass_kg",
        sim.tip_mass_kg,
        TIP_MASS_KG,
        "kg",
        why,
    )?;
    within(
        "sim",
        "gravity_mps2",
        sim.gravity_mps2,
        GRAVITY_MPS2,
        "m/s²",
        "0 lying flat, 9.81 on Earth",
    )?;
    within(
        "sim",
        "min_step_hz",
        sim.min_step_hz,
        MIN_STEP_HZ,
        "Hz",
        "physics steps per simulated second",
    )?;
    let arm = sim.arm();
    let sag = arm.worst_sag_rad();
    for (i, s) in sag.iter().enumerate() {
        if *s > SAG_MAX_RAD {
            return fail(
                "sim",
                "stiffness_nm_per_rad",
                format!(
                    "joint {}'s spring of {} N·m/rad lets the arm sag about {}° under gravity, more \
                     than {}°: stiffen it, or lighten or shorten the links",
                    i + 1,
                    num(sim.stiffness_nm_per_rad[i]),
                    num(s.to_degrees().round()),
                    SAG_MAX_RAD.to_degrees().round()
                ),
            );
        }
    }
    // A servo stepping at full speed kicks the springs: check the swing it starts at the
    // corners of the workspace and at home, and what spinning joint 1 does to the elbow.
    let speed = sim.servo_speed_dps.map(f64::to_radians);
    let poses = |j: &super::Joint| [j.min_deg, j.home_deg, j.max_deg].map(f64::to_radians);
    let wound = |what: String, wind: f64| {
        fail(
            "sim",
            "servo_speed_dps",
            format!(
                "{what} winds a link about {}° from its servo, more than {}°: slow the \
                 servos, or stiffen the springs",
                num(wind.to_degrees().round()),
                STEP_WIND_MAX_RAD.to_degrees().round()
            ),
        )
    };
    for q1 in poses(&joints[0]) {
        for q2 in poses(&joints[1]) {
            let at = format!("({}°, {}°)", num(q1.to_degrees()), num(q2.to_degrees()));
            let Some(wind) = arm.step_wind_rad([q1, q2], speed) else {
                return fail(
                    "sim",
                    "stiffness_nm_per_rad",
                    format!(
                        "the springs cannot hold the arm up at {at}: stiffen them, or lighten \
                         or shorten the links"
                    ),
                );
            };
            let wind = wind[0].max(wind[1]);
            if wind > STEP_WIND_MAX_RAD {
                return wound(format!("a full-speed step at {at}"), wind);
            }
        }
    }
    let flung = arm.centrifugal_wind_rad(speed[0]);
    if flung > STEP_WIND_MAX_RAD {
        return wound(
            format!("joint 1 turning at {}°/s", num(sim.servo_speed_dps[0])),
            flung,
        );
    }
    // The integrator's step is at most 1/min_step_hz (a whole number of steps per IMU sample).
    let step_hz = (sim.min_step_hz / imu_rate_hz).ceil().max(1.0) * imu_rate_hz;
    let fastest = arm.fastest_rates();
    let gain = sim.servo_gain_per_s[0].max(sim.servo_gain_per_s[1]);
    let needed = [
        (
            STEPS_PER_PERIOD * fastest.mode_hz,
            format!(
                "its stiffest mode (up to {} Hz) needs",
                num(fastest.mode_hz.ceil())
            ),
        ),
        (
            2.0 * fastest.damper_per_s,
            format!(
                "its dampers (decaying at up to {}/s) need",
                num(fastest.damper_per_s.ceil())
            ),
        ),
        (
            2.0 * gain,
            format!("its servo loops (gain {}/s) need", num(gain)),
        ),
    ];
    for (hz, what) in needed {
        if step_hz < hz {
            return fail(
                "sim",
                "min_step_hz",
                format!(
                    "{} Hz is too slow for this arm: {what} at least {} Hz of RK4 steps; at \
                     most {} Hz is allowed, so soften the springs or dampers, or add mass",
                    num(sim.min_step_hz),
                    num(hz.ceil()),
                    num(MIN_STEP_HZ.1)
                ),
            );
        }
    }
    Ok(())
}
