//! Rig profiles: TOML files under `profiles/` that describe a rig (joints, limits, IMU, and for
//! the simulator the arm's physics). Validated on load; every error names the file, the line
//! and the key.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

use crate::input::{CONFIG_MAX_BYTES, read_text};
use crate::tomlfile::{self, TomlError, exactly};

mod validate;

/// The simulated arm's profile, compiled in so that `quell` works from any directory.
pub const BUILTIN_SIM: &str = include_str!("../../profiles/sim.toml");

/// Every shipped profile, compiled in: `--profile NAME` finds them from any directory.
pub(crate) const BUILTIN: [(&str, &str); 3] = [
    ("sim", BUILTIN_SIM),
    ("bench", include_str!("../../profiles/bench.toml")),
    ("bench-sim", include_str!("../../profiles/bench-sim.toml")),
];

/// What drives the joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigKind {
    /// The built-in simulated flexible arm.
    Sim,
    /// Dynamixel X-series servos (Protocol 2.0) on a serial port (U2D2 or similar).
    Dynamixel,
}

/// `[rig]`: what drives the joints, and for hardware how to reach it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    pub kind: RigKind,
    /// Serial port of the servo bus (hardware).
    #[serde(default)]
    pub port: Option<String>,
    #[serde(default = "default_servo_baud")]
    pub baud: u32,
    /// Return Delay Time written to every servo, µs (the register counts 2 µs; 0 is fastest).
    #[serde(default)]
    pub return_delay_us: u32,
    /// Bus Watchdog: the servos stop by themselves when no goal arrives for this long, ms
    /// (the register counts 20 ms, 1..=127).
    #[serde(default = "default_watchdog_ms")]
    pub watchdog_ms: u32,
    /// How long to wait for a status packet before calling it a fault, ms.
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u32,
    /// What the servos do when quell exits: hold the last position (torque on) or release.
    #[serde(default)]
    pub on_exit: TorqueOnExit,
}

fn default_servo_baud() -> u32 {
    1_000_000
}

fn default_watchdog_ms() -> u32 {
    100
}

fn default_timeout_ms() -> u32 {
    34
}

/// Torque policy on exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TorqueOnExit {
    /// Torque stays on at the last goal: a flexible arm on a drone does not drop.
    #[default]
    Hold,
    /// Torque off: the arm goes limp.
    Release,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// The TOML text it was read from (copied into recordings).
    #[serde(skip)]
    pub source: String,
    pub name: String,
    pub rig: RigConfig,
    pub control: Control,
    pub joints: Vec<Joint>,
    pub imu: Imu,
    #[serde(default)]
    pub analysis: Analysis,
    #[serde(default)]
    pub survey: Survey,
    #[serde(default)]
    pub shaping: Shaping,
    pub sim: Option<Sim>,
}

/// The survey's grid.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Survey {
    /// One list of angles per joint, degrees (the paper's 4 × 4 over 0–90°).
    pub grid_deg: Vec<Vec<f64>>,
    /// Each node is reached by a step of this size on every joint, degrees (≥ 15).
    pub approach_deg: f64,
    /// A second, small step into each node whose residual the map takes (the big step's is too
    /// large to be linear), degrees; 0 to use the big step's.
    #[serde(default = "default_probe")]
    pub probe_deg: f64,
}

fn default_probe() -> f64 {
    3.0
}

impl Default for Survey {
    fn default() -> Self {
        let axis = vec![0.0, 30.0, 60.0, 90.0];
        Self {
            grid_deg: vec![axis.clone(), axis],
            approach_deg: 20.0,
            probe_deg: default_probe(),
        }
    }
}

pub use crate::schedule::{DampingPolicy, Shaping};

impl Profile {
    /// How fast joint `i` turns at full speed, °/s: a raw step travels at it, and a shaped
    /// step is commanded as a ramp at it (the move executor's `Motion::of_move`).
    /// The joint's `speed_dps`, else the simulated servo's (`[sim] servo_speed_dps`), else
    /// [`DEFAULT_JOINT_SPEED_DPS`]; never above the speed its Profile Velocity allows.
    pub fn joint_speed_dps(&self, i: usize) -> f64 {
        let Some(joint) = self.joints.get(i) else {
            return DEFAULT_JOINT_SPEED_DPS;
        };
        let speed = joint
            .speed_dps
            .or_else(|| {
                self.sim
                    .as_ref()
                    .and_then(|s| s.servo_speed_dps.get(i).copied())
            })
            .unwrap_or(DEFAULT_JOINT_SPEED_DPS);
        match joint.profile_velocity {
            0 => speed,
            // 0.229 rpm per unit, 6 °/s per rpm.
            pv => speed.min(f64::from(pv) * 0.229 * 6.0),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Control {
    /// Rate at which shaped goal positions are streamed to the servos, Hz.
    pub rate_hz: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    pub name: String,
    /// Servo model, for the operator (and the hardware check).
    #[serde(default)]
    pub model: Option<String>,
    /// Dynamixel ID on the bus (hardware).
    #[serde(default)]
    pub id: Option<u8>,
    /// Raw position (0..4095 counts per revolution) at which the joint reads 0°.
    #[serde(default = "default_zero_raw")]
    pub zero_raw: i32,
    /// +1 or -1: whether positive joint angles are positive servo counts.
    #[serde(default = "default_direction")]
    pub direction: i32,
    pub min_deg: f64,
    pub max_deg: f64,
    /// Pose the arm rests at; 0° by default.
    #[serde(default)]
    pub home_deg: f64,
    /// Profile Velocity and Profile Acceleration written to the servo, raw units (0: the
    /// servo steps as fast as it can, the paper's raw steps; quell shapes the goals itself).
    #[serde(default)]
    pub profile_velocity: u32,
    #[serde(default)]
    pub profile_acceleration: u32,
    /// The servo's full speed under the arm's load, °/s (default: [`Profile::joint_speed_dps`]).
    #[serde(default)]
    pub speed_dps: Option<f64>,
}

/// A joint's full speed when the profile names none and has no simulated servo to take it
/// from, °/s: an X-series servo (46 rpm unloaded at 12 V) under a light arm, about 33 rpm.
pub const DEFAULT_JOINT_SPEED_DPS: f64 = 200.0;

fn default_zero_raw() -> i32 {
    2048
}

fn default_direction() -> i32 {
    1
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Imu {
    /// Where the samples come from.
    #[serde(default)]
    pub kind: ImuKind,
    #[serde(default = "default_imu_rate")]
    pub rate_hz: f64,
    /// Full-scale range, ±g: 2, 4, 8 or 16.
    #[serde(default = "default_range")]
    pub range_g: f64,
    /// Digital low-pass filter bandwidth, Hz (the MPU6050's DLPF setting; 260 is "off").
    #[serde(default = "default_dlpf")]
    pub dlpf_hz: f64,
    /// White noise density, µg/√Hz (the simulated sensor).
    #[serde(default = "default_noise")]
    pub noise_ug_per_rthz: f64,
    /// Serial bridge: the port and its baud rate.
    #[serde(default)]
    pub port: Option<String>,
    #[serde(default = "default_imu_baud")]
    pub baud: u32,
    /// Serial bridge: whether lines carry raw counts (scaled by `range_g`) or m/s².
    #[serde(default)]
    pub units: ImuUnits,
    /// Direct I²C: the i2c-dev bus and the MPU6050's address (0x68, or 0x69 with AD0 high).
    #[serde(default = "default_i2c_bus")]
    pub i2c_bus: String,
    #[serde(default = "default_i2c_address")]
    pub i2c_address: u16,
    /// Constant bias per axis, m/s².
    #[serde(default, deserialize_with = "exactly")]
    pub bias_mps2: [f64; 3],
    /// Seed of the simulated noise.
    #[serde(default)]
    pub seed: u64,
}

/// Where IMU samples come from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImuKind {
    /// The simulated MPU6050 on the simulated arm.
    #[default]
    Sim,
    /// A microcontroller streaming `t_us,ax,ay,az[,gx,gy,gz]` lines over a serial port.
    Serial,
    /// The MPU6050 read directly over Linux i2c-dev.
    I2c,
    /// No IMU: servos only, moves without measurement.
    None,
}

/// Units of a serial bridge's acceleration fields.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImuUnits {
    /// Raw 16-bit counts, scaled by the profile's `range_g`.
    #[default]
    Counts,
    /// m/s².
    Mps2,
}

fn default_imu_rate() -> f64 {
    200.0
}

fn default_range() -> f64 {
    16.0
}

fn default_dlpf() -> f64 {
    44.0
}

fn default_noise() -> f64 {
    400.0
}

fn default_imu_baud() -> u32 {
    115_200
}

fn default_i2c_bus() -> String {
    "/dev/i2c-1".into()
}

fn default_i2c_address() -> u16 {
    0x68
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Analysis {
    #[serde(deserialize_with = "exactly")]
    pub band_hz: [f64; 2],
    pub modes: usize,
    /// Length of the residual window after a move, s.
    pub window_s: f64,
    /// The tip has settled once it stays within ± this of rest, mm.
    #[serde(default = "default_settle_band")]
    pub settle_band_mm: f64,
    /// The arm's two link lengths, m, for the IMU's tilt correction on a rig without `[sim]`
    /// (which states them itself); without either, the IMU's horizontal reads high.
    #[serde(default, deserialize_with = "exactly_some")]
    pub link_lengths_m: Option<[f64; 2]>,
}

fn exactly_some<'de, D, const N: usize>(d: D) -> Result<Option<[f64; N]>, D::Error>
where
    D: serde::Deserializer<'de>,
{
    exactly(d).map(Some)
}

fn default_settle_band() -> f64 {
    2.0
}

impl Default for Analysis {
    fn default() -> Self {
        Self {
            band_hz: [0.5, 20.0],
            modes: 2,
            window_s: 4.0,
            settle_band_mm: default_settle_band(),
            link_lengths_m: None,
        }
    }
}

/// The simulated arm: two links in a vertical plane, each joint a position-controlled servo in
/// series with a torsional spring and damper (the flexible link lumped at its joint).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sim {
    #[serde(deserialize_with = "exactly")]
    pub link_lengths_m: [f64; 2],
    #[serde(deserialize_with = "exactly")]
    pub link_masses_kg: [f64; 2],
    pub tip_mass_kg: f64,
    #[serde(deserialize_with = "exactly")]
    pub stiffness_nm_per_rad: [f64; 2],
    #[serde(deserialize_with = "exactly")]
    pub damping_nms_per_rad: [f64; 2],
    pub gravity_mps2: f64,
    /// Servo speed limit, °/s (a goal step is taken at this speed).
    #[serde(deserialize_with = "exactly")]
    pub servo_speed_dps: [f64; 2],
    /// Servo position-loop gain, 1/s.
    #[serde(deserialize_with = "exactly")]
    pub servo_gain_per_s: [f64; 2],
    /// Lowest physics rate, Hz (the integrator runs at a multiple of the IMU rate above it).
    pub min_step_hz: f64,
    /// Whether samples carry the true tip position (the laser tracker); `false` runs every
    /// path a real arm takes, judged by the IMU alone.
    #[serde(default = "default_truth")]
    pub truth: bool,
}

fn default_truth() -> bool {
    true
}

impl Sim {
    /// The arm these parameters describe.
    pub fn arm(&self) -> crate::models::arm::Arm {
        crate::models::arm::Arm::new(
            self.link_lengths_m,
            self.link_masses_kg,
            self.tip_mass_kg,
            self.stiffness_nm_per_rad,
            self.damping_nms_per_rad,
            self.gravity_mps2,
        )
    }
}

/// A profile that could not be loaded.
#[derive(Debug, Error)]
pub enum ProfileError {
    #[error("cannot read profile {}", tomlfile::quote_path(&path.display().to_string()))]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Invalid(#[from] TomlError),
    #[error(
        "unknown profile '{}': not in {} (give a name from `quell profiles`, or a path to a .toml)",
        tomlfile::quote(.0),
        searched()
    )]
    Unknown(String),
}

impl Profile {
    /// Resolves `--profile` (default `sim`): a path (anything with a `/` or ending in `.toml`),
    /// or a name looked up as in [`locate`].
    pub fn resolve(spec: Option<&str>) -> Result<Profile, ProfileError> {
        let spec = spec.unwrap_or("sim");
        match locate(spec) {
            Some(Location::File(path)) => Self::load(&path),
            Some(Location::BuiltIn(text)) => Self::parse(text, &builtin_origin(spec)),
            None => Err(ProfileError::Unknown(spec.to_string())),
        }
    }

    pub fn load(path: &Path) -> Result<Profile, ProfileError> {
        let text = read_text(path, CONFIG_MAX_BYTES).map_err(|source| ProfileError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates profile text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Profile, ProfileError> {
        // A recording's copy did not come through `read_text`.
        if text.len() as u64 > CONFIG_MAX_BYTES {
            return Err(tomlfile::too_large(origin, CONFIG_MAX_BYTES).into());
        }
        let mut profile: Profile = tomlfile::parse(text, origin)?;
        profile.source = text.to_string();
        profile
            .check_joint_count()
            .and_then(|()| profile.validate())
            .map_err(|(table, key, message)| {
                tomlfile::at_key(text, origin, &table, &key, message)
            })?;
        Ok(profile)
    }

    /// The joint count checked first, so that a profile with one joint (or three) is told why
    /// it cannot load, not what follows from it: the simulated arm has two links, and the
    /// default survey grid is the paper's 4 × 4 over two joints.
    fn check_joint_count(&self) -> Result<(), validate::Invalid> {
        let n = self.joints.len();
        if self.rig.kind == RigKind::Sim && n != 2 {
            return Err((
                String::new(),
                "joints".into(),
                format!("the simulated arm has 2 joints, the profile lists {n}"),
            ));
        }
        if n != 2 && n > 0 && self.survey == Survey::default() {
            return Err((
                "survey".into(),
                "grid_deg".into(),
                format!(
                    "the default survey grid is the paper's 4 × 4 over 2 joints, the profile \
                     lists {n}: give [survey] grid_deg, one list of angles per joint"
                ),
            ));
        }
        Ok(())
    }

    /// The analysis settings for residual windows on this rig.
    pub fn analysis_config(&self) -> crate::analysis::AnalysisConfig {
        crate::analysis::AnalysisConfig {
            band: (self.analysis.band_hz[0], self.analysis.band_hz[1]),
            max_modes: self.analysis.modes,
            settle_band_mm: self.analysis.settle_band_mm,
            link_lengths_m: self
                .analysis
                .link_lengths_m
                .or(self.sim.as_ref().map(|s| s.link_lengths_m)),
            ..crate::analysis::AnalysisConfig::default()
        }
    }

    /// The home pose, degrees: where moves start unless told, and where `h` goes.
    pub fn home_deg(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.home_deg).collect()
    }

    /// The home pose in radians.
    pub(crate) fn home_rad(&self) -> Vec<f64> {
        self.home_deg().iter().map(|d| d.to_radians()).collect()
    }

    /// Whether the rig has an IMU to measure with (`[imu] kind = "none"`: it has not). The one
    /// decision: a command refuses to measure before the rig is opened, and the rigs built from
    /// the profile answer `Rig::has_imu` from it.
    pub fn has_imu(&self) -> bool {
        self.imu.kind != ImuKind::None
    }
}

/// Where a named profile was found.
#[derive(Debug, Clone, PartialEq)]
pub enum Location {
    File(PathBuf),
    BuiltIn(&'static str),
}

/// Whether `spec` names a file rather than a profile to look up.
pub(crate) fn is_path(spec: &str) -> bool {
    spec.contains('/') || spec.ends_with(".toml")
}

/// The user's profile directory: `$XDG_CONFIG_HOME/quell/profiles`, by default
/// `~/.config/quell/profiles` (a relative XDG_CONFIG_HOME is ignored, as the spec says).
pub(crate) fn user_dir() -> Option<PathBuf> {
    Some(crate::xdg::config_home()?.join("quell").join("profiles"))
}

/// The directories searched for `NAME.toml`, in order: `./profiles`, then [`user_dir`].
pub fn search_dirs() -> Vec<PathBuf> {
    std::iter::once(PathBuf::from("./profiles"))
        .chain(user_dir())
        .collect()
}

/// What an unknown name was looked for in, for its error.
fn searched() -> String {
    let dirs: Vec<String> = search_dirs()
        .iter()
        .map(|d| format!("{}/", tomlfile::quote_path(&d.display().to_string())))
        .collect();
    let builtin: Vec<&str> = BUILTIN.iter().map(|(n, _)| *n).collect();
    format!("{} nor built in ({})", dirs.join(", "), builtin.join(", "))
}

fn builtin_origin(name: &str) -> String {
    format!("<built-in {name} profile>")
}

/// Finds `--profile SPEC`: a path as given; a name in the first of [`search_dirs`] that has
/// `NAME.toml`, else among the compiled-in profiles.
pub fn locate(spec: &str) -> Option<Location> {
    if is_path(spec) {
        return Some(Location::File(PathBuf::from(spec)));
    }
    search_dirs()
        .into_iter()
        .map(|d| d.join(format!("{spec}.toml")))
        .find(|p| p.is_file())
        .map(Location::File)
        .or_else(|| {
            BUILTIN
                .iter()
                .find(|(n, _)| *n == spec)
                .map(|(_, text)| Location::BuiltIn(text))
        })
}

/// One profile `quell profiles` found.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Listed {
    /// What `--profile` takes: the file's stem.
    pub name: String,
    /// The file, or `built-in`.
    pub location: String,
    /// The rig it describes; `None` when the file does not load.
    pub kind: Option<String>,
    /// Why it does not load.
    pub error: Option<String>,
    /// False when a profile of the same name earlier in the search hides it.
    pub used: bool,
}

/// Most `.toml` files listed per directory: a directory of thousands is not a profile set.
const MAX_LISTED_PER_DIR: usize = 256;

/// Every profile `--profile NAME` can reach, in search order, each loaded to say its rig kind.
pub fn list() -> Vec<Listed> {
    let mut found: Vec<Listed> = Vec::new();
    let mut add = |name: String, location: String, loaded: Result<Profile, ProfileError>| {
        let used = !found.iter().any(|f| f.name == name);
        let (kind, error) = match loaded {
            Ok(p) => (Some(kind_name(p.rig.kind).to_string()), None),
            Err(e) => (None, Some(format!("{:#}", anyhow::Error::new(e)))),
        };
        found.push(Listed {
            name,
            location,
            kind,
            error,
            used,
        });
    };
    for dir in search_dirs() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut files: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml") && p.is_file())
            .take(MAX_LISTED_PER_DIR)
            .collect();
        files.sort();
        for path in files {
            let Some(name) = path.file_stem().and_then(|s| s.to_str()) else {
                continue;
            };
            add(
                name.to_string(),
                path.display().to_string(),
                Profile::load(&path),
            );
        }
    }
    for (name, text) in BUILTIN {
        add(
            name.to_string(),
            "built-in".into(),
            Profile::parse(text, &builtin_origin(name)),
        );
    }
    found
}

/// The rig kind as profiles spell it.
pub(crate) fn kind_name(kind: RigKind) -> &'static str {
    match kind {
        RigKind::Sim => "sim",
        RigKind::Dynamixel => "dynamixel",
    }
}

#[cfg(test)]
mod tests;
