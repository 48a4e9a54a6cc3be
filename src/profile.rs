//! Rig profiles: TOML files under `profiles/` that describe a rig (joints, limits, IMU, and for
//! the simulator the arm's physics). Validated on load; every error names the file, the line
//! and the key.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

use crate::tomlfile::{self, TomlError};

/// The simulated arm's profile, compiled in so that `quell` works from any directory.
pub const BUILTIN_SIM: &str = include_str!("../profiles/sim.toml");

/// What drives the joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigKind {
    /// The built-in simulated flexible arm.
    Sim,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// The TOML text it was read from (copied into recordings).
    #[serde(skip)]
    pub source: String,
    pub name: String,
    pub rig: RigKind,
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

/// How shaped moves are designed from the map.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shaping {
    #[serde(rename = "type")]
    pub kind: crate::shaping::ShaperKind,
    pub damping: DampingPolicy,
    /// How far outside the map's grid a move may go before it is refused, degrees.
    pub map_margin_deg: f64,
}

impl Default for Shaping {
    fn default() -> Self {
        Self {
            kind: crate::shaping::ShaperKind::Zv,
            damping: DampingPolicy::Measured,
            map_margin_deg: 10.0,
        }
    }
}

/// Which damping a scheduled shaper uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DampingPolicy {
    /// The damping ratio measured at the nodes, interpolated.
    Measured,
    /// None: k0 = 1, as the paper assumed for a lightly damped arm.
    Undamped,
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
    pub min_deg: f64,
    pub max_deg: f64,
    pub home_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Imu {
    pub rate_hz: f64,
    /// Full-scale range, ±g: 2, 4, 8 or 16.
    pub range_g: f64,
    /// Digital low-pass filter bandwidth, Hz (the MPU6050's DLPF setting; 260 is "off").
    pub dlpf_hz: f64,
    /// White noise density, µg/√Hz.
    pub noise_ug_per_rthz: f64,
    /// Constant bias per axis, m/s².
    #[serde(default)]
    pub bias_mps2: [f64; 3],
    /// Seed of the simulated noise.
    #[serde(default)]
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Analysis {
    pub band_hz: [f64; 2],
    pub modes: usize,
    /// Length of the residual window after a move, s.
    pub window_s: f64,
}

impl Default for Analysis {
    fn default() -> Self {
        Self {
            band_hz: [0.5, 20.0],
            modes: 2,
            window_s: 4.0,
        }
    }
}

/// The simulated arm: two links in a vertical plane, each joint a position-controlled servo in
/// series with a torsional spring and damper (the flexible link lumped at its joint).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sim {
    pub link_lengths_m: [f64; 2],
    pub link_masses_kg: [f64; 2],
    pub tip_mass_kg: f64,
    pub stiffness_nm_per_rad: [f64; 2],
    pub damping_nms_per_rad: [f64; 2],
    pub gravity_mps2: f64,
    /// Servo speed limit, °/s (a goal step is taken at this speed).
    pub servo_speed_dps: [f64; 2],
    /// Servo position-loop gain, 1/s.
    pub servo_gain_per_s: [f64; 2],
    /// Lowest physics rate, Hz (the integrator runs at a multiple of the IMU rate above it).
    pub min_step_hz: f64,
}

/// A profile that could not be loaded.
#[derive(Debug, Error)]
pub enum ProfileError {
    #[error("cannot read profile {}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Invalid(#[from] TomlError),
    #[error("unknown profile '{0}': no file profiles/{0}.toml (give a name or a path to a .toml)")]
    Unknown(String),
}

impl Profile {
    /// Resolves `--profile`: a path (anything with a `/` or ending in `.toml`), or a name looked
    /// up as `profiles/NAME.toml`; `sim` falls back to the compiled-in profile.
    pub fn resolve(spec: Option<&str>) -> Result<Profile, ProfileError> {
        let spec = spec.unwrap_or("sim");
        if spec.contains('/') || spec.ends_with(".toml") {
            return Self::load(Path::new(spec));
        }
        let path = Path::new("profiles").join(format!("{spec}.toml"));
        if path.is_file() {
            Self::load(&path)
        } else if spec == "sim" {
            Self::parse(BUILTIN_SIM, "<built-in sim profile>")
        } else {
            Err(ProfileError::Unknown(spec.to_string()))
        }
    }

    pub fn load(path: &Path) -> Result<Profile, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates profile text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Profile, ProfileError> {
        let mut profile: Profile = tomlfile::parse(text, origin)?;
        profile.source = text.to_string();
        profile.validate().map_err(|(table, key, message)| {
            tomlfile::at_key(text, origin, &table, &key, message)
        })?;
        Ok(profile)
    }

    /// Semantic checks; an error is (table, key, message), the table as written in the file
    /// with `[[joints]]` entries as `joints.N` (0-based).
    fn validate(&self) -> Result<(), (String, String, String)> {
        let fail = |table: &str, key: &str, message: String| {
            Err((table.to_string(), key.to_string(), message))
        };
        let positive = |table: &str, key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                fail(table, key, format!("must be a positive number, got {v}"))
            }
        };
        positive("control", "rate_hz", self.control.rate_hz)?;
        if self.joints.is_empty() {
            return fail(
                "",
                "joints",
                "a profile needs at least one [[joints]] entry".into(),
            );
        }
        for (i, j) in self.joints.iter().enumerate() {
            let table = format!("joints.{i}");
            if !(j.min_deg.is_finite() && j.max_deg.is_finite() && j.min_deg < j.max_deg) {
                return fail(
                    &table,
                    "max_deg",
                    format!(
                        "joint '{}': need min_deg < max_deg, got {} and {}",
                        j.name, j.min_deg, j.max_deg
                    ),
                );
            }
            if !(j.min_deg..=j.max_deg).contains(&j.home_deg) {
                return fail(
                    &table,
                    "home_deg",
                    format!(
                        "joint '{}': home {}° is outside its limits {}°..{}°",
                        j.name, j.home_deg, j.min_deg, j.max_deg
                    ),
                );
            }
        }
        positive("imu", "rate_hz", self.imu.rate_hz)?;
        if self.imu.rate_hz > 1000.0 {
            return fail(
                "imu",
                "rate_hz",
                format!(
                    "the MPU6050 samples at most at 1000 Hz, got {}",
                    self.imu.rate_hz
                ),
            );
        }
        if ![2.0, 4.0, 8.0, 16.0].contains(&self.imu.range_g) {
            return fail(
                "imu",
                "range_g",
                format!("must be 2, 4, 8 or 16, got {}", self.imu.range_g),
            );
        }
        positive("imu", "dlpf_hz", self.imu.dlpf_hz)?;
        if !(self.imu.noise_ug_per_rthz.is_finite() && self.imu.noise_ug_per_rthz >= 0.0) {
            return fail(
                "imu",
                "noise_ug_per_rthz",
                "must be zero or positive".into(),
            );
        }
        let [lo, hi] = self.analysis.band_hz;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return fail(
                "analysis",
                "band_hz",
                format!("need 0 < low < high, got [{lo}, {hi}]"),
            );
        }
        if hi > self.imu.rate_hz / 2.0 {
            return fail(
                "analysis",
                "band_hz",
                format!(
                    "band reaches {hi} Hz, above the IMU's Nyquist frequency {} Hz",
                    self.imu.rate_hz / 2.0
                ),
            );
        }
        if self.analysis.modes == 0 {
            return fail("analysis", "modes", "must be at least 1".into());
        }
        positive("analysis", "window_s", self.analysis.window_s)?;
        if self.survey.grid_deg.len() != self.joints.len() {
            return fail(
                "survey",
                "grid_deg",
                format!(
                    "{} axes for {} joints",
                    self.survey.grid_deg.len(),
                    self.joints.len()
                ),
            );
        }
        for (j, (axis, joint)) in self.survey.grid_deg.iter().zip(&self.joints).enumerate() {
            if axis.is_empty()
                || axis.iter().any(|v| !v.is_finite())
                || axis.windows(2).any(|w| w[1] <= w[0])
            {
                return fail(
                    "survey",
                    "grid_deg",
                    format!("axis {} must be strictly increasing", j + 1),
                );
            }
            if let Some(v) = axis
                .iter()
                .find(|v| !(joint.min_deg..=joint.max_deg).contains(*v))
            {
                return fail(
                    "survey",
                    "grid_deg",
                    format!(
                        "{v}° is outside joint '{}' ({}°..{}°)",
                        joint.name, joint.min_deg, joint.max_deg
                    ),
                );
            }
        }
        if !(self.survey.approach_deg.is_finite() && self.survey.approach_deg >= 15.0) {
            return fail(
                "survey",
                "approach_deg",
                "must be at least 15° (a step that excites the modes)".into(),
            );
        }
        if !(self.survey.probe_deg.is_finite() && self.survey.probe_deg >= 0.0) {
            return fail("survey", "probe_deg", "must be zero or positive".into());
        }
        if !(self.shaping.map_margin_deg.is_finite() && self.shaping.map_margin_deg >= 0.0) {
            return fail(
                "shaping",
                "map_margin_deg",
                "must be zero or positive".into(),
            );
        }
        match (self.rig, &self.sim) {
            (RigKind::Sim, None) => fail("", "sim", "rig = \"sim\" needs a [sim] table".into()),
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
                for (key, values) in [
                    ("link_lengths_m", sim.link_lengths_m),
                    ("link_masses_kg", sim.link_masses_kg),
                    ("stiffness_nm_per_rad", sim.stiffness_nm_per_rad),
                    ("servo_speed_dps", sim.servo_speed_dps),
                    ("servo_gain_per_s", sim.servo_gain_per_s),
                ] {
                    for v in values {
                        positive("sim", key, v)?;
                    }
                }
                if sim
                    .damping_nms_per_rad
                    .iter()
                    .any(|c| !(c.is_finite() && *c >= 0.0))
                {
                    return fail(
                        "sim",
                        "damping_nms_per_rad",
                        "must be zero or positive".into(),
                    );
                }
                if !(sim.tip_mass_kg.is_finite() && sim.tip_mass_kg >= 0.0) {
                    return fail("sim", "tip_mass_kg", "must be zero or positive".into());
                }
                if !(sim.gravity_mps2.is_finite() && sim.gravity_mps2 >= 0.0) {
                    return fail("sim", "gravity_mps2", "must be zero or positive".into());
                }
                positive("sim", "min_step_hz", sim.min_step_hz)
            }
        }
    }

    /// The analysis settings for residual windows on this rig.
    pub fn analysis_config(&self) -> crate::analysis::AnalysisConfig {
        crate::analysis::AnalysisConfig {
            band: (self.analysis.band_hz[0], self.analysis.band_hz[1]),
            max_modes: self.analysis.modes,
            ..crate::analysis::AnalysisConfig::default()
        }
    }

    /// Home pose in radians.
    pub fn home_rad(&self) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| j.home_deg.to_radians())
            .collect()
    }
}

#[cfg(test)]
mod tests;
