//! The frequency map: vibration modes measured over a grid of joint poses (any number of
//! joints), with the metadata that makes it trustworthy, read and written as TOML, and
//! interpolated at the end pose of every shaped move.
#![allow(
    clippy::indexing_slicing,
    reason = "per node and axis of a grid whose build checked each axis has at least one strictly increasing angle and every node one value per mode"
)]

mod interp;
pub mod learned;
pub mod store;
mod uncertainty;

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::analysis::Mode;
use crate::shaping::design::{check_freq, check_k0, check_zeta};
use crate::shaping::{MAX_CHAIN_MODES, MAX_ZETA, MIN_K0};
use crate::tomlfile::{self, TomlError};

pub use interp::{Estimate, Field, Interpolation};

/// Most joint axes in a map: arms with more joints than this are not surveyed joint by joint.
pub(crate) const MAX_AXES: usize = 16;
/// Most nodes on one axis of a grid (a map's or a survey's): under 1.5° apart over 90°.
pub const MAX_NODES_PER_AXIS: usize = 64;
/// Most nodes in a grid: 1024 steps are hours of surveying on a real arm.
pub const MAX_NODES: usize = 1024;
/// Highest IMU rate a map may record, Hz.
const MAX_SAMPLE_RATE_HZ: f64 = 100_000.0;

/// Where a map came from and how it was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// The profile of the rig it was measured on.
    pub profile: String,
    /// When, RFC 3339.
    pub created: String,
    /// How: "survey", "survey (replayed)", …
    pub source: String,
    pub joints: Vec<String>,
    /// Modes per node.
    pub modes: usize,
    pub sample_rate_hz: f64,
    /// Residual window analysed at each node, s.
    pub window_s: f64,
    /// The grid: one strictly increasing list of angles per joint, degrees.
    pub axes_deg: Vec<Vec<f64>>,
    /// How to read between the nodes ("cubic" unless the file says "linear").
    #[serde(default)]
    pub interpolation: Interpolation,
}

impl Meta {
    /// The metadata of a map measured now, read the default way (cubic).
    pub fn now(
        profile: &str,
        source: String,
        joints: Vec<String>,
        modes: usize,
        sample_rate_hz: f64,
        window_s: f64,
        axes_deg: Vec<Vec<f64>>,
    ) -> Self {
        Self {
            profile: profile.into(),
            created: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
            source,
            joints,
            modes,
            sample_rate_hz,
            window_s,
            axes_deg,
            interpolation: Interpolation::default(),
        }
    }
}

/// A correction found by refinement at one pose: the chain that worked best there, relative to
/// what the map gave (see `quell refine`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Correction {
    pub pose_deg: Vec<f64>,
    /// Per mode: effective shaper frequency / the map's frequency at this pose.
    pub freq_factor: Vec<f64>,
    /// Per mode: the damping factor k0 that worked best.
    pub k0: Vec<f64>,
    /// Shaped moves the search took.
    pub trials: usize,
    /// IMU residual score (displacement-equivalent RMS, mm) before and after.
    pub score_before_mm: f64,
    pub score_after_mm: f64,
}

/// The map in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct FrequencyMap {
    pub meta: Meta,
    /// Per node (row-major over the axes, the last joint fastest), per mode; `None` = missing.
    nodes: Vec<Vec<Option<Mode>>>,
    pub corrections: Vec<Correction>,
    /// What moves made with `--learn` taught (see [`learned`]).
    pub learned: learned::Learned,
    fields: Vec<(Field, Field)>,
    /// [`FrequencyMap::leave_one_out`], worked out once (a map rebuilt per node).
    leave_one_out: uncertainty::Once,
}

/// Why measured nodes do not make a map ([`FrequencyMap::new`]).
#[derive(Debug, Clone, Error, PartialEq)]
pub enum BuildError {
    /// The metadata breaks a rule (`key`: the field it is about).
    #[error("{message}")]
    Meta { key: &'static str, message: String },
    #[error("{got} nodes for a grid of {expected}")]
    NodeCount { got: usize, expected: usize },
    /// A mode no shaper could be designed from (`mode` counts from 1).
    #[error("node {node}, mode {mode}: {why}")]
    Mode {
        node: usize,
        mode: usize,
        why: String,
    },
    #[error("node {node} has {got} modes, the map {expected}")]
    ModeCount {
        node: usize,
        got: usize,
        expected: usize,
    },
}

/// Why a map could not be used.
#[derive(Debug, Error, PartialEq)]
pub enum MapError {
    #[error("cannot read map {path}: {message}")]
    Io { path: String, message: String },
    #[error(transparent)]
    Invalid(#[from] TomlError),
    #[error("{0}")]
    Mismatch(String),
    #[error(
        "joint {joint} at {value_deg:.1}° is {beyond_deg:.1}° outside the map ({lo:.1}°..{hi:.1}°), \
         beyond the {margin_deg:.1}° it may extrapolate; survey there or allow extrapolation"
    )]
    Outside {
        joint: usize,
        value_deg: f64,
        beyond_deg: f64,
        lo: f64,
        hi: f64,
        margin_deg: f64,
    },
}

/// The map file as written: `[map]` then one `[[nodes]]` per grid point.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    map: Meta,
    #[serde(default)]
    nodes: Vec<NodeFile>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    corrections: Vec<Correction>,
    #[serde(default, skip_serializing_if = "learned_nothing")]
    learned: learned::Learned,
}

fn learned_nothing(l: &learned::Learned) -> bool {
    l.moves == 0
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeFile {
    pose_deg: Vec<f64>,
    modes: Vec<ModeFile>,
}

/// One mode at a node; `missing = true` where the survey did not find it.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModeFile {
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    missing: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    freq_hz: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    damping: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    amplitude: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    snr_db: Option<f64>,
}

#[cfg(test)]
impl Meta {
    /// The metadata of a test map over `axes` with `modes` modes (cubic, 200 Hz, 4 s).
    pub(crate) fn for_test(axes: Vec<Vec<f64>>, modes: usize) -> Self {
        Meta {
            profile: "sim".into(),
            created: "2026-12-13T10:00:00Z".into(),
            source: "test".into(),
            joints: (0..axes.len()).map(|j| format!("j{j}")).collect(),
            modes,
            sample_rate_hz: 200.0,
            window_s: 4.0,
            axes_deg: axes,
            interpolation: Interpolation::Cubic,
        }
    }
}

/// Every grid point, row-major (the last axis fastest).
pub fn grid_points(axes: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut points = vec![Vec::new()];
    for axis in axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                axis.iter().map(move |&v| {
                    let mut q = p.clone();
                    q.push(v);
                    q
                })
            })
            .collect();
    }
    points
}

impl FrequencyMap {
    /// A map from measured nodes (in [`grid_points`] order). Checks the same rules as loading.
    pub fn new(meta: Meta, nodes: Vec<Vec<Option<Mode>>>) -> Result<Self, BuildError> {
        check_meta(&meta).map_err(|(key, message)| BuildError::Meta { key, message })?;
        let expected = node_count(&meta.axes_deg);
        if nodes.len() != expected {
            return Err(BuildError::NodeCount {
                got: nodes.len(),
                expected,
            });
        }
        for (i, node) in nodes.iter().enumerate() {
            for (k, m) in node.iter().enumerate() {
                if let Some(m) = m {
                    check_mode(m).map_err(|why| BuildError::Mode {
                        node: i,
                        mode: k + 1,
                        why,
                    })?;
                }
            }
        }
        if let Some(i) = nodes.iter().position(|n| n.len() != meta.modes) {
            return Err(BuildError::ModeCount {
                node: i,
                got: nodes[i].len(),
                expected: meta.modes,
            });
        }
        let fields = interp::fields(&meta.axes_deg, &nodes, meta.modes);
        Ok(Self {
            meta,
            nodes,
            corrections: Vec::new(),
            learned: learned::Learned::default(),
            fields,
            leave_one_out: uncertainty::Once::default(),
        })
    }

    /// The node at grid index `i` (row-major), per mode.
    /// This map with other nodes on the same grid (a node re-measured, a peak picked, a
    /// survey's finished nodes), keeping what refinement and learning found.
    pub fn with_nodes(&self, nodes: Vec<Vec<Option<Mode>>>) -> Result<Self, BuildError> {
        let mut updated = Self::new(self.meta.clone(), nodes)?;
        updated.corrections = self.corrections.clone();
        updated.learned = self.learned.clone();
        Ok(updated)
    }

    pub fn node(&self, i: usize) -> &[Option<Mode>] {
        &self.nodes[i]
    }

    pub fn nodes(&self) -> &[Vec<Option<Mode>>] {
        &self.nodes
    }

    pub(crate) fn joint_count(&self) -> usize {
        self.meta.axes_deg.len()
    }

    /// Checks that the map fits a rig with these joint names.
    pub fn check_joints(&self, joints: &[String]) -> Result<(), MapError> {
        if joints.len() != self.joint_count() {
            return Err(MapError::Mismatch(format!(
                "the map has {} ({}), the profile {} ({})",
                crate::input::counted(self.joint_count(), "joint"),
                self.meta.joints.join(", "),
                joints.len(),
                joints.join(", ")
            )));
        }
        Ok(())
    }

    /// What a user of this map under `profile` should be told before trusting it: a map
    /// surveyed under another profile, and every node whose modes are filled in from its
    /// neighbours (missing in the file), by pose.
    pub fn warnings(&self, profile: &str) -> Vec<String> {
        let mut out = Vec::new();
        if self.meta.profile != profile {
            out.push(format!(
                "the map was surveyed under profile '{}', not '{}' (this run's)",
                tomlfile::quote(&self.meta.profile),
                tomlfile::quote(profile)
            ));
        }
        let points = grid_points(&self.meta.axes_deg);
        for k in 0..self.meta.modes {
            let missing: Vec<&Vec<f64>> = points
                .iter()
                .zip(&self.nodes)
                .filter(|(_, n)| n[k].is_none())
                .map(|(p, _)| p)
                .collect();
            if missing.is_empty() {
                continue;
            }
            if missing.len() == points.len() {
                out.push(format!(
                    "mode {} is missing at every node: no shaper is designed for it",
                    k + 1
                ));
                continue;
            }
            const SHOWN: usize = 8;
            let mut poses: Vec<String> = missing.iter().take(SHOWN).map(|p| pose(p)).collect();
            if missing.len() > SHOWN {
                poses.push(format!("and {} more", missing.len() - SHOWN));
            }
            out.push(format!(
                "mode {} is missing at {} of {} nodes, filled in from their neighbours: {}",
                k + 1,
                missing.len(),
                points.len(),
                poses.join(", ")
            ));
        }
        out
    }

    pub fn load(path: &Path) -> Result<Self, MapError> {
        let text = crate::input::read_text(path, crate::input::MAP_MAX_BYTES).map_err(|e| {
            MapError::Io {
                path: path.display().to_string(),
                message: e.to_string(),
            }
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates map text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str) -> Result<Self, MapError> {
        let file: MapFile = tomlfile::parse(text, origin)?;
        let invalid = |table: &str, key: &str, message: String| {
            MapError::Invalid(tomlfile::at_key(text, origin, table, key, message))
        };
        // The grid's size is checked (by `check_meta`) before the grid is built.
        check_meta(&file.map).map_err(|(key, m)| invalid("map", key, m))?;
        let count = node_count(&file.map.axes_deg);
        if file.nodes.len() != count {
            return Err(invalid(
                "map",
                "axes_deg",
                format!(
                    "the grid has {count} points but the file has {} [[nodes]]",
                    file.nodes.len()
                ),
            ));
        }
        let points = grid_points(&file.map.axes_deg);
        let mut nodes = Vec::with_capacity(points.len());
        for (i, (node, point)) in file.nodes.iter().zip(&points).enumerate() {
            let table = format!("nodes.{i}");
            if node.pose_deg != *point {
                return Err(invalid(
                    &table,
                    "pose_deg",
                    format!(
                        "node {i} is at {:?}, the grid point there is {point:?}",
                        node.pose_deg
                    ),
                ));
            }
            if node.modes.len() != file.map.modes {
                return Err(invalid(
                    &table,
                    "modes",
                    format!(
                        "{} modes listed, the map has {}",
                        node.modes.len(),
                        file.map.modes
                    ),
                ));
            }
            let modes = node
                .modes
                .iter()
                .enumerate()
                .map(|(k, m)| {
                    mode_from_file(m)
                        .map_err(|e| invalid(&table, "modes", format!("mode {}: {e}", k + 1)))
                })
                .collect::<Result<Vec<_>, _>>()?;
            nodes.push(modes);
        }
        for (i, c) in file.corrections.iter().enumerate() {
            check_correction(c, &file.map)
                .map_err(|(key, m)| invalid(&format!("corrections.{i}"), key, m))?;
        }
        check_learned(&file.learned, &file.map)
            .map_err(|(table, key, m)| invalid(&table, key, m))?;
        let mut map =
            Self::new(file.map, nodes).map_err(|m| invalid("map", "axes_deg", m.to_string()))?;
        map.corrections = file.corrections;
        map.learned = file.learned;
        Ok(map)
    }

    /// The map as TOML text.
    pub fn to_toml(&self) -> String {
        let points = grid_points(&self.meta.axes_deg);
        let file = MapFile {
            map: self.meta.clone(),
            nodes: points
                .into_iter()
                .zip(&self.nodes)
                .map(|(pose_deg, modes)| NodeFile {
                    pose_deg,
                    modes: modes.iter().map(mode_to_file).collect(),
                })
                .collect(),
            corrections: self.corrections.clone(),
            learned: self.learned.clone(),
        };
        let body = toml::to_string(&file).expect("a map always serialises");
        format!(
            "# quell frequency map: modes measured over a grid of joint poses (`quell survey`).\n\
             # Each node lists its modes (mode 1 the lowest); `missing = true` where none was found.\n\n{body}"
        )
    }

    /// Per mode, the interpolated frequency and damping at `pose_deg` (as the map's
    /// `interpolation` says inside the grid, linear outside it). With `margin_deg`, a pose farther than that outside the grid
    /// is refused.
    pub fn at(
        &self,
        pose_deg: &[f64],
        margin_deg: Option<f64>,
    ) -> Result<Vec<Option<Estimate>>, MapError> {
        if pose_deg.len() != self.joint_count() {
            return Err(MapError::Mismatch(format!(
                "pose has {} joints, the map {}",
                pose_deg.len(),
                self.joint_count()
            )));
        }
        if let Some(margin) = margin_deg {
            for (j, (&v, axis)) in pose_deg.iter().zip(&self.meta.axes_deg).enumerate() {
                let (lo, hi) = (axis[0], axis[axis.len() - 1]);
                let beyond = (lo - v).max(v - hi);
                if beyond > margin {
                    return Err(MapError::Outside {
                        joint: j + 1,
                        value_deg: v,
                        beyond_deg: beyond,
                        lo,
                        hi,
                        margin_deg: margin,
                    });
                }
            }
        }
        let outside = pose_deg
            .iter()
            .zip(&self.meta.axes_deg)
            .any(|(&v, a)| v < a[0] || v > a[a.len() - 1]);
        Ok(self
            .fields
            .iter()
            .map(|(freq, damping)| {
                let how = self.meta.interpolation;
                let f = freq.at(&self.meta.axes_deg, pose_deg, how)?;
                Some(Estimate {
                    freq_hz: f,
                    damping: damping
                        .at(&self.meta.axes_deg, pose_deg, how)
                        .map(|z| z.clamp(0.0, MAX_ZETA)),
                    extrapolated: outside,
                })
            })
            .collect())
    }

    /// Mode `k`'s interpolated frequency at `pose_deg` alone, Hz, with no margin check: what
    /// the path schedule reads at each held pose (a quarter of [`FrequencyMap::at`]'s work
    /// for two modes).
    pub(crate) fn freq_at(&self, k: usize, pose_deg: &[f64]) -> Option<f64> {
        if pose_deg.len() != self.joint_count() {
            return None;
        }
        self.fields
            .get(k)?
            .0
            .at(&self.meta.axes_deg, pose_deg, self.meta.interpolation)
    }

    /// The refinement correction at `pose_deg`: per mode (frequency factor, k0) blended from the
    /// corrections within one grid spacing, with the blend weight (0 = none applies).
    pub(crate) fn correction_at(&self, pose_deg: &[f64]) -> Option<(Vec<f64>, Vec<f64>, f64)> {
        interp::correction_at(
            &self.corrections,
            &self.meta.axes_deg,
            pose_deg,
            self.meta.modes,
        )
    }

    /// Adds or replaces the correction at a pose.
    pub fn set_correction(&mut self, correction: Correction) {
        self.corrections
            .retain(|c| c.pose_deg != correction.pose_deg);
        self.corrections.push(correction);
    }
}

/// A pose as `(0°, 30°)`.
fn pose(deg: &[f64]) -> String {
    let parts: Vec<String> = deg.iter().map(|d| format!("{d}°")).collect();
    format!("({})", parts.join(", "))
}

/// Points in the grid of `axes`, saturating (the product of 40 axes overflows).
pub(crate) fn node_count(axes: &[Vec<f64>]) -> usize {
    axes.iter().map(Vec::len).fold(1, usize::saturating_mul)
}

/// What is wrong with a grid's axes (see [`check_axes`]); each reader words it for its file.
#[derive(Debug, Clone, PartialEq)]
pub enum GridProblem {
    /// Axis `axis` (from 1) has `len` angles, outside the bounds.
    AxisLength { axis: usize, len: usize },
    /// Axis `axis` (from 1) has a non-finite angle or is not strictly increasing.
    NotIncreasing { axis: usize },
    /// More nodes than the bound (saturating).
    TooManyNodes(usize),
}

/// The one check of a survey grid's axes, without building the grid: each axis holds
/// `per_axis` angles, finite and strictly increasing, and the grid at most `max_nodes` nodes.
/// Axes are checked in order, each wholly before the next.
pub fn check_axes(
    axes: &[Vec<f64>],
    per_axis: std::ops::RangeInclusive<usize>,
    max_nodes: usize,
) -> Result<(), GridProblem> {
    for (j, axis) in axes.iter().enumerate() {
        if !per_axis.contains(&axis.len()) {
            return Err(GridProblem::AxisLength {
                axis: j + 1,
                len: axis.len(),
            });
        }
        if axis.iter().any(|v| !v.is_finite()) || axis.windows(2).any(|w| w[1] <= w[0]) {
            return Err(GridProblem::NotIncreasing { axis: j + 1 });
        }
    }
    match node_count(axes) {
        n if n > max_nodes => Err(GridProblem::TooManyNodes(n)),
        _ => Ok(()),
    }
}

/// Whether a survey over `axes` re-measures one node rather than making a map: the
/// workbench's re-measurement surveys a grid of one node, and its result replaces that node
/// of the map it has (a map of one node is no map).
pub fn is_remeasure(axes: &[Vec<f64>]) -> bool {
    node_count(axes) <= 1
}

fn check_meta(meta: &Meta) -> Result<(), (&'static str, String)> {
    if meta.axes_deg.is_empty() {
        return Err(("axes_deg", "a map needs at least one joint axis".into()));
    }
    if meta.axes_deg.len() > MAX_AXES {
        return Err((
            "axes_deg",
            format!(
                "{} axes; a map has at most {MAX_AXES} (one per joint)",
                meta.axes_deg.len()
            ),
        ));
    }
    if let Some(j) = meta
        .axes_deg
        .iter()
        .position(|a| a.len() > MAX_NODES_PER_AXIS)
    {
        return Err((
            "axes_deg",
            format!(
                "axis {} has {} angles; at most {MAX_NODES_PER_AXIS} are allowed",
                j + 1,
                meta.axes_deg[j].len()
            ),
        ));
    }
    let count = node_count(&meta.axes_deg);
    if count > MAX_NODES {
        return Err((
            "axes_deg",
            format!("the grid has {count} points; at most {MAX_NODES} are allowed"),
        ));
    }
    if meta.joints.len() != meta.axes_deg.len() {
        return Err((
            "joints",
            format!(
                "{} joint names for {} axes",
                meta.joints.len(),
                meta.axes_deg.len()
            ),
        ));
    }
    for (j, axis) in meta.axes_deg.iter().enumerate() {
        if axis.is_empty() || axis.iter().any(|v| !v.is_finite()) {
            return Err((
                "axes_deg",
                format!("axis {} must list finite angles", j + 1),
            ));
        }
        if axis.windows(2).any(|w| w[1] <= w[0]) {
            return Err((
                "axes_deg",
                format!("axis {} is not strictly increasing: {axis:?}", j + 1),
            ));
        }
    }
    if !(1..=MAX_CHAIN_MODES).contains(&meta.modes) {
        return Err((
            "modes",
            format!(
                "must be 1 to {MAX_CHAIN_MODES} (the longest chain), got {}",
                meta.modes
            ),
        ));
    }
    if !(meta.sample_rate_hz > 0.0 && meta.sample_rate_hz <= MAX_SAMPLE_RATE_HZ) {
        return Err((
            "sample_rate_hz",
            format!(
                "must be more than 0 and at most {MAX_SAMPLE_RATE_HZ} Hz, got {}",
                meta.sample_rate_hz
            ),
        ));
    }
    crate::analysis::check_window(meta.window_s).map_err(|e| ("window_s", e))?;
    Ok(())
}

fn check_correction(c: &Correction, meta: &Meta) -> Result<(), (&'static str, String)> {
    if c.pose_deg.len() != meta.axes_deg.len() || c.pose_deg.iter().any(|v| !v.is_finite()) {
        return Err((
            "pose_deg",
            format!("needs {} finite angles", meta.axes_deg.len()),
        ));
    }
    // Refinement moves a frequency by a few per cent; a factor of 2 is a different mode.
    if c.freq_factor.len() != meta.modes || c.freq_factor.iter().any(|f| !(0.5..=2.0).contains(f)) {
        return Err((
            "freq_factor",
            format!(
                "needs {} within 0.5–2",
                crate::input::counted(meta.modes, "factor")
            ),
        ));
    }
    if c.k0.len() != meta.modes || c.k0.iter().any(|&k| check_k0(k).is_err()) {
        return Err((
            "k0",
            format!("needs {} values within {MIN_K0}–1", meta.modes),
        ));
    }
    Ok(())
}

/// A learned model fits the map: θ per mode over the features of its joints, observations
/// of its joints and modes, all finite and θ's corrections within the bound.
fn check_learned(l: &learned::Learned, meta: &Meta) -> Result<(), (String, &'static str, String)> {
    let joints = meta.axes_deg.len();
    let width = 1 + 2 * joints;
    if !l.theta.is_empty()
        && (l.theta.len() != meta.modes
            || l.theta
                .iter()
                .any(|t| t.len() != width || t.iter().any(|v| !v.is_finite())))
    {
        return Err((
            "learned".into(),
            "theta",
            format!(
                "needs {} of {width} finite coefficients",
                crate::input::counted(meta.modes, "list")
            ),
        ));
    }
    if l.observations.len() > learned::MAX_OBSERVATIONS {
        return Err((
            "learned".into(),
            "observations",
            format!("more than {} observations", learned::MAX_OBSERVATIONS),
        ));
    }
    for (i, o) in l.observations.iter().enumerate() {
        let table = format!("learned.observations.{i}");
        let poses_ok = |p: &[f64]| p.len() == joints && p.iter().all(|v| v.is_finite());
        if !poses_ok(&o.from_deg) {
            return Err((table, "from_deg", format!("needs {joints} finite angles")));
        }
        if !poses_ok(&o.to_deg) {
            return Err((table, "to_deg", format!("needs {joints} finite angles")));
        }
        let per_mode = [
            ("shaped_log_factor", &o.shaped_log_factor),
            ("score_mm", &o.score_mm),
            ("order", &o.order),
        ];
        for (key, v) in per_mode {
            if v.len() != meta.modes
                || v.iter()
                    .any(|x| !x.is_finite() || (key != "shaped_log_factor" && *x < 0.0))
            {
                return Err((table, key, format!("needs {} finite values", meta.modes)));
            }
        }
    }
    Ok(())
}

fn mode_from_file(m: &ModeFile) -> Result<Option<Mode>, String> {
    if m.missing {
        return if m.freq_hz.is_some() {
            Err("is marked missing but has a frequency".into())
        } else {
            Ok(None)
        };
    }
    let freq_hz = m
        .freq_hz
        .ok_or("has no freq_hz (write `missing = true` if none was found)")?;
    let mode = Mode {
        freq_hz,
        damping: m.damping,
        amplitude: m.amplitude.unwrap_or(0.0),
        snr_db: m.snr_db.unwrap_or(0.0),
    };
    check_mode(&mode)?;
    Ok(Some(mode))
}

/// A node's mode within the shaper design's bounds: a mode no chain could be designed for
/// (10⁻⁶ Hz, ζ = 1) is refused when the map is read, not when a move is about to use it.
pub(crate) fn check_mode(m: &Mode) -> Result<(), String> {
    check_freq(m.freq_hz).map_err(|e| e.to_string())?;
    if let Some(z) = m.damping {
        check_zeta(z).map_err(|e| e.to_string())?;
    }
    for (what, v) in [("amplitude", m.amplitude), ("snr_db", m.snr_db)] {
        if !v.is_finite() {
            return Err(format!("{what} must be a finite number, got {v}"));
        }
    }
    Ok(())
}

fn mode_to_file(m: &Option<Mode>) -> ModeFile {
    match m {
        None => ModeFile {
            missing: true,
            ..ModeFile::default()
        },
        Some(m) => ModeFile {
            missing: false,
            freq_hz: Some(m.freq_hz),
            damping: m.damping,
            amplitude: Some(m.amplitude),
            snr_db: Some(m.snr_db),
        },
    }
}

#[cfg(test)]
mod tests;
