//! Rig profiles: TOML files under `profiles/` that describe a rig (joints, limits, IMU, and for
//! the simulator the arm's physics). Validated on load; every error names the file, the line
//! and the key.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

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
    pub name: String,
    pub rig: RigKind,
    pub control: Control,
    pub joints: Vec<Joint>,
    pub imu: Imu,
    #[serde(default)]
    pub analysis: Analysis,
    pub sim: Option<Sim>,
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
    #[error("{origin}:{line}: {key}{message}")]
    Invalid {
        origin: String,
        line: usize,
        /// "key 'a.b': " or empty when the error is not about one key.
        key: String,
        message: String,
    },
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
        let profile: Profile = toml::from_str(text).map_err(|e| {
            let offset = e.span().map_or(0, |s| s.start);
            let (line, key) = locate(text, offset);
            ProfileError::Invalid {
                origin: origin.to_string(),
                line,
                key: key.map_or(String::new(), |k| format!("key '{k}': ")),
                message: e.message().trim().to_string(),
            }
        })?;
        profile.validate().map_err(|(table, key, message)| {
            let line = find_key(text, &table, &key).unwrap_or(1);
            let path = if table.is_empty() {
                key
            } else {
                format!("{table}.{key}")
            };
            ProfileError::Invalid {
                origin: origin.to_string(),
                line,
                key: format!("key '{path}': "),
                message,
            }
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

    /// Joint limits and home in radians.
    pub fn limits_rad(&self) -> Vec<(f64, f64)> {
        self.joints
            .iter()
            .map(|j| (j.min_deg.to_radians(), j.max_deg.to_radians()))
            .collect()
    }

    pub fn home_rad(&self) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| j.home_deg.to_radians())
            .collect()
    }
}

/// The table a `[name]` or `[[name]]` header line opens (a trailing comment ignored).
fn header_name(line: &str) -> String {
    let code = line.split('#').next().unwrap_or("");
    code.trim()
        .trim_matches(|c| c == '[' || c == ']')
        .trim()
        .to_string()
}

/// Line (1-based) of a byte offset, and the dotted key assigned on that line, if any.
fn locate(text: &str, offset: usize) -> (usize, Option<String>) {
    let offset = offset.min(text.len());
    let line = text[..offset].matches('\n').count() + 1;
    let mut table = String::new();
    for l in text[..offset].lines() {
        let t = l.trim();
        if t.starts_with('[') {
            table = header_name(t);
        }
    }
    let current = text.lines().nth(line - 1).unwrap_or("");
    let key = current
        .split_once('=')
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('['))
        .map(|k| {
            if table.is_empty() {
                k
            } else {
                format!("{table}.{k}")
            }
        });
    (line, key.or_else(|| (!table.is_empty()).then_some(table)))
}

/// Line of `key = …` inside `table` (`joints.1` is the second `[[joints]]`); the table's own
/// header line when the key is not written there; `None` when neither is found.
fn find_key(text: &str, table: &str, key: &str) -> Option<usize> {
    let (name, index) = match table.rsplit_once('.') {
        Some((name, i)) if i.parse::<usize>().is_ok() => (name, i.parse().ok()),
        _ => (table, None),
    };
    let mut current = String::new();
    let mut seen: Option<usize> = None;
    let mut header_line = None;
    for (n, l) in text.lines().enumerate() {
        let t = l.trim();
        if t.starts_with('[') {
            current = header_name(t);
            if current == name && t.starts_with("[[") {
                seen = Some(seen.map_or(0, |s| s + 1));
            }
            let here = current == name && index.is_none_or(|i| seen == Some(i));
            if here {
                header_line = Some(n + 1);
            }
            continue;
        }
        let in_table = current == name && index.is_none_or(|i| seen == Some(i));
        if in_table && t.split_once('=').is_some_and(|(k, _)| k.trim() == key) {
            return Some(n + 1);
        }
    }
    header_line
}

#[cfg(test)]
mod tests;
