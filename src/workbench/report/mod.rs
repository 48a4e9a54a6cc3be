//! Reports: a session (a recording, or the workbench's own) as one self-contained HTML page
//! that opens in any browser without SSH or a network: the map's heatmaps, Table I beside the
//! paper's, every move with its residual and reduction, each shaped move's residual traces and
//! spectra against its raw move's with the chain's |H(f)|, the experiment's tables and
//! robustness sweep when given, and the profile. Figures are inline SVG ([`figures`]), and can
//! be written alone as files.
//!
//! Everything in it is measured from the IMU, as the workbench shows it; the simulator's truth
//! is given beside it where the recording has one.
#![allow(
    clippy::indexing_slicing,
    reason = "per joint and mode: lengths the profile check fixed on load"
)]

pub mod figures;
mod page;
mod recorded;

use serde_json::Value;

use crate::map::FrequencyMap;
use crate::profile::Profile;
use crate::workbench::history::MoveEntry;
use crate::workbench::raster::Layer;
use figures::{Figure, FigureError, HeatScale, Mark, Spectrum, Sweep, Window};

pub use page::escape;

/// What a report is made from.
#[derive(Debug, Clone)]
pub struct Session {
    /// What the session was: a recording's path, or "workbench session".
    pub source: String,
    pub profile_name: String,
    /// The profile's TOML text.
    pub profile_toml: String,
    pub joints: Vec<String>,
    pub map: Option<FrequencyMap>,
    /// Every move, oldest first, with its reduction against its raw move.
    pub moves: Vec<MoveEntry>,
    /// Survey nodes measured in the session.
    pub nodes: usize,
    /// The analysis band's top, Hz.
    pub band_hi_hz: f64,
    pub sample_rate_hz: f64,
    /// What was damaged or odd in the recording, and the like.
    pub warnings: Vec<String>,
    /// `quell experiment --json`'s document, when one is given.
    pub experiment: Option<Value>,
    /// When the report was made (RFC 3339).
    pub created: String,
}

impl Session {
    /// A session of `profile` with `map` and nothing done yet: no move, no survey node, no
    /// warning. The workbench ([`crate::workbench::tui`]) and a recording
    /// ([`Session::of_recording`]) fill in what theirs did.
    pub fn new(source: String, profile: &Profile, map: Option<FrequencyMap>) -> Session {
        Session {
            source,
            profile_name: profile.name.clone(),
            profile_toml: profile.source.clone(),
            joints: profile.joints.iter().map(|j| j.name.clone()).collect(),
            map,
            moves: Vec::new(),
            nodes: 0,
            band_hi_hz: profile.analysis.band_hz[1],
            sample_rate_hz: profile.imu.rate_hz,
            warnings: Vec::new(),
            experiment: None,
            created: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        }
    }
}

/// A report made: the page and its figures (the page holds them inline too).
#[derive(Debug, Clone)]
pub struct Report {
    pub html: String,
    pub figures: Vec<Figure>,
}

/// Writes `html` to `path` whole or not at all ([`crate::map::store::replace`]), making its
/// directory if need be.
pub fn write(path: &std::path::Path, html: &str) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    crate::map::store::replace(path, html.as_bytes())
}

/// The paper's poses, marked on the heatmaps.
fn paper_marks() -> Vec<Mark> {
    crate::method::experiment::PAPER
        .iter()
        .map(|p| Mark {
            label: p.name.to_string(),
            pose_deg: p.to_deg,
        })
        .collect()
}

/// A move's figures, when it has something to draw: its residual traces and spectra, a shaped
/// move's over its raw move's (same start and target).
pub struct MoveFigures {
    /// Index into the session's moves.
    pub index: usize,
    pub raw: Option<usize>,
    pub traces: Figure,
    pub spectrum: Option<Figure>,
}

/// The latest raw move before `i` from its start to its target (as the history pairs them).
pub fn raw_for(moves: &[MoveEntry], i: usize) -> Option<usize> {
    let m = &moves[i];
    m.chain.as_ref()?;
    (0..i).rev().find(|&j| moves[j].is_raw_of(m))
}

/// Makes the report of `session`, its heatmaps in `scale`.
pub fn build(session: &Session, scale: &HeatScale) -> Result<Report, FigureError> {
    let mut figures = Vec::new();
    let maps = map_figures(session, scale)?;
    figures.extend(maps.iter().cloned());
    let moves = move_figures(session)?;
    for m in &moves {
        figures.push(m.traces.clone());
        figures.extend(m.spectrum.clone());
    }
    let sweep = match session.experiment.as_ref().map(sweeps) {
        Some(s) if !s.is_empty() => Some(figures::robustness(&s)?),
        _ => None,
    };
    figures.extend(sweep.clone());
    let drawn = &moves[..moves.len().min(MAX_MOVES_DRAWN)];
    let html = page::page(session, &maps, drawn, moves.len(), sweep.as_ref());
    Ok(Report { html, figures })
}

/// The map's heatmaps: each mode's frequency, mode 1's damping, and mode 1's uncertainty when
/// the map can tell one.
fn map_figures(session: &Session, scale: &HeatScale) -> Result<Vec<Figure>, FigureError> {
    let Some(map) = &session.map else {
        return Ok(Vec::new());
    };
    let joints = [
        session.joints.first().map_or("joint 1", String::as_str),
        session.joints.get(1).map_or("joint 2", String::as_str),
    ];
    let marks = paper_marks();
    let mut layers: Vec<(Layer, usize)> = (0..map.meta.modes.max(1))
        .map(|k| (Layer::Frequency, k))
        .collect();
    layers.push((Layer::Damping, 0));
    layers.push((Layer::Uncertainty, 0));
    let mut out = Vec::new();
    for (layer, mode) in layers {
        if let Some(f) = figures::heatmap(map, layer, mode, joints, &marks, scale)? {
            out.push(f);
        }
    }
    Ok(out)
}

/// The most moves drawn on the page (about 30 KB each): an experiment's robustness sweep makes
/// 80 moves, which `--svg` still writes every figure of.
pub const MAX_MOVES_DRAWN: usize = 24;

/// Each shaped move's figures over its raw move's, and each raw move no shaped move is set
/// against on its own.
fn move_figures(session: &Session) -> Result<Vec<MoveFigures>, FigureError> {
    let moves = &session.moves;
    let pairs: Vec<Option<usize>> = (0..moves.len()).map(|i| raw_for(moves, i)).collect();
    let mut out = Vec::new();
    for (i, m) in moves.iter().enumerate() {
        let paired_later = pairs.contains(&Some(i));
        if m.chain.is_none() && paired_later || m.window[0].is_empty() {
            continue;
        }
        let raw = pairs[i];
        let fs = m
            .analysis
            .as_ref()
            .map_or(session.sample_rate_hz, |a| a.sample_rate_hz);
        let label_of = |e: &MoveEntry| {
            let mm = e
                .residual_mm
                .map_or(String::new(), |v| format!(", {v:.1} mm"));
            format!("{}{mm}", e.shaper)
        };
        let own = label_of(m);
        let raw_label = raw.map(|j| label_of(&moves[j]));
        let mut windows = Vec::new();
        let mut spectra = Vec::new();
        if let (Some(j), Some(label)) = (raw, raw_label.as_deref()) {
            let r = &moves[j];
            windows.push(Window {
                label,
                axes: &r.window,
                sample_rate_hz: r.analysis.as_ref().map_or(fs, |a| a.sample_rate_hz),
            });
            if let Some(a) = &r.analysis {
                spectra.push(Spectrum { label, analysis: a });
            }
        }
        windows.push(Window {
            label: &own,
            axes: &m.window,
            sample_rate_hz: fs,
        });
        if let Some(a) = &m.analysis {
            spectra.push(Spectrum {
                label: &own,
                analysis: a,
            });
        }
        let what = format!(
            "Move {}: {} from {} to {}",
            i + 1,
            m.shaper,
            crate::workbench::replay::pose(&m.from_deg),
            crate::workbench::replay::pose(&m.to_deg)
        );
        let traces = figures::traces(
            &format!("move-{}-traces", i + 1),
            format!("{what}: residual traces"),
            &windows,
        )?;
        let spectrum = if spectra.is_empty() {
            None
        } else {
            Some(figures::spectra(
                &format!("move-{}-spectrum", i + 1),
                format!("{what}: spectra"),
                &spectra,
                m.chain.as_ref(),
                session.band_hi_hz,
            )?)
        };
        out.push(MoveFigures {
            index: i,
            raw,
            traces,
            spectrum,
        });
    }
    Ok(out)
}

/// The robustness sweep of `quell experiment --robustness --json`: per shaper type, its mean
/// reduction at each frequency error.
fn sweeps(experiment: &Value) -> Vec<Sweep> {
    let Some(lines) = experiment.get("robustness").and_then(Value::as_array) else {
        return Vec::new();
    };
    let mut out: Vec<Sweep> = Vec::new();
    for line in lines {
        let (Some(kind), Some(error), Some(mean)) = (
            line.get("shaper").and_then(Value::as_str),
            line.get("error_pct").and_then(Value::as_f64),
            line.get("mean_reduction_pct").and_then(Value::as_f64),
        ) else {
            continue;
        };
        match out.iter_mut().find(|s| s.label == kind) {
            Some(s) => s.points.push((error, mean)),
            None => out.push(Sweep {
                label: kind.to_string(),
                points: vec![(error, mean)],
            }),
        }
    }
    for s in &mut out {
        s.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out
}
