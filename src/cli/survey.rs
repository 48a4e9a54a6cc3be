//! `quell survey`: a raw step into every node of a grid, the modes at each, and the map.

use std::path::PathBuf;

use anyhow::{Context, anyhow};
use clap::Args;
use serde::Serialize;

use super::table::Table;
use super::{
    Failure, bad_input, emit, finish_recording, json, move_failure, open_recorded_rig, parse_angles,
};
use crate::analysis::Mode;
use crate::map::{FrequencyMap, grid_points};
use crate::profile::Profile;
use crate::recording::Recording;
use crate::survey::{NodeDone, Survey, SurveyPlan, run};

#[derive(Debug, Args)]
pub struct SurveyArgs {
    /// The grid, one comma-separated list of angles per joint, separated by ';' (degrees).
    /// Default: the profile's (the paper's 4 × 4 over 0–90°).
    #[arg(long, value_name = "J1S;J2S", value_parser = parse_grid, allow_hyphen_values = true)]
    grid: Option<Grid>,
    /// Write the frequency map here (TOML).
    #[arg(long, value_name = "MAP.toml")]
    out: Option<PathBuf>,
    /// Record the session (MCAP) to this file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Rebuild the map from a recorded survey instead of running one: every node's window is
    /// analysed again (with the recorded profile's analysis settings unless --profile is given).
    #[arg(long, value_name = "FILE.mcap", conflicts_with_all = ["record", "grid"])]
    from_recording: Option<PathBuf>,
    /// Print one JSON document instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Grid(pub Vec<Vec<f64>>);

fn parse_grid(s: &str) -> Result<Grid, String> {
    s.split(';')
        .map(parse_angles)
        .collect::<Result<Vec<_>, _>>()
        .map(Grid)
}

#[derive(Debug, Serialize)]
struct NodeReport {
    pose_deg: Vec<f64>,
    modes: Vec<Option<Mode>>,
}

#[derive(Debug, Serialize)]
struct Report {
    nodes: Vec<NodeReport>,
    sim_time_s: f64,
    wall_time_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    map: Option<String>,
}

/// The survey plan for a profile, with the grid overridden where given.
pub(crate) fn plan(profile: &Profile, grid: Option<&Grid>) -> Result<SurveyPlan, Failure> {
    let grid_deg = grid.map_or_else(|| profile.survey.grid_deg.clone(), |g| g.0.clone());
    if grid_deg.len() != profile.joints.len() {
        return Err(bad_input(anyhow!(
            "--grid has {} axes, the rig has {} joints",
            grid_deg.len(),
            profile.joints.len()
        )));
    }
    for (axis, joint) in grid_deg.iter().zip(&profile.joints) {
        if axis.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad_input(anyhow!(
                "--grid: the angles for '{}' must increase",
                joint.name
            )));
        }
        if let Some(v) = axis
            .iter()
            .find(|v| !(joint.min_deg..=joint.max_deg).contains(*v))
        {
            return Err(bad_input(anyhow!(
                "--grid: {v}° is outside joint '{}' ({}°..{}°)",
                joint.name,
                joint.min_deg,
                joint.max_deg
            )));
        }
    }
    let plan = SurveyPlan::from_profile(profile, Some(grid_deg));
    // The size bounds, before the rig is opened.
    plan.check(profile.joints.len()).map_err(move_failure)?;
    Ok(plan)
}

/// One progress line on stderr per node.
pub(crate) fn progress_line(n: &NodeDone) {
    eprintln!("survey: {}", n.summary());
}

/// Runs the survey of `profile` over `grid` with progress on stderr, recorded to `record`.
pub(crate) fn survey(
    profile: &Profile,
    grid: Option<&Grid>,
    record: Option<&std::path::Path>,
) -> Result<Survey, Failure> {
    let plan = plan(profile, grid)?;
    let mut rig = open_recorded_rig(profile, record)?;
    let result = run(&mut rig, &plan, progress_line);
    finish_recording(&mut rig)?;
    let survey = result.map_err(move_failure)?;
    Ok(survey)
}

/// The map of a recorded survey, analysed again: the recorded profile's unless `profile` names
/// one.
fn replayed(
    file: &std::path::Path,
    profile: Option<&str>,
) -> Result<(FrequencyMap, f64, f64), Failure> {
    let wall = std::time::Instant::now();
    let recording = Recording::read(file).map_err(bad_input)?;
    if let Some(w) = &recording.warning {
        eprintln!("warning: {w}");
    }
    let profile = super::recorded_profile(file, &recording, profile)?;
    let source = format!("survey replayed from {}", file.display());
    let r = crate::survey::from_recording(&recording, &profile, source)
        .map_err(|e| bad_input(anyhow!("{}: {e}", file.display())))?;
    let total = grid_points(&r.map.meta.axes_deg).len();
    if r.nodes_recorded < total {
        eprintln!(
            "warning: {}: {} of the survey's {total} nodes recorded; the others are missing",
            file.display(),
            r.nodes_recorded
        );
    }
    Ok((r.map, r.rig_time_s, wall.elapsed().as_secs_f64()))
}

pub fn run_cli(args: &SurveyArgs, profile: Option<&str>) -> Result<(), Failure> {
    let (map, rig_time_s, wall_time_s) = match &args.from_recording {
        Some(file) => replayed(file, profile)?,
        None => {
            let profile = Profile::resolve(profile).map_err(bad_input)?;
            let s = survey(&profile, args.grid.as_ref(), args.record.as_deref())?;
            (s.map, s.rig_time_s, s.wall_time_s)
        }
    };
    if let Some(path) = &args.out {
        map.save(path)
            .with_context(|| format!("cannot write the map to {}", path.display()))
            .map_err(Failure::Runtime)?;
        eprintln!("survey: map written to {}", path.display());
    }
    let report = Report {
        nodes: grid_points(&map.meta.axes_deg)
            .into_iter()
            .zip(map.nodes())
            .map(|(pose_deg, modes)| NodeReport {
                pose_deg,
                modes: modes.clone(),
            })
            .collect(),
        sim_time_s: rig_time_s,
        wall_time_s,
        map: args.out.as_ref().map(|p| p.display().to_string()),
    };
    emit(&if args.json {
        json(&report)?
    } else {
        render(&report)
    })
}

fn render(r: &Report) -> String {
    let modes = r.nodes.first().map_or(0, |n| n.modes.len());
    let mut header = vec!["pose (°)".to_string()];
    for k in 1..=modes {
        header.push(format!("mode {k} (Hz)"));
        header.push(format!("ζ{k}"));
    }
    let mut t = Table::new(header);
    for n in &r.nodes {
        let mut row = vec![
            n.pose_deg
                .iter()
                .map(|d| format!("{d:.0}"))
                .collect::<Vec<_>>()
                .join(", "),
        ];
        for m in &n.modes {
            match m {
                Some(m) => {
                    row.push(format!("{:.3}", m.freq_hz));
                    row.push(m.damping.map_or("–".into(), |z| format!("{z:.3}")));
                }
                None => {
                    row.push("missing".into());
                    row.push("".into());
                }
            }
        }
        t.row(row);
    }
    format!(
        "{}\n{} nodes in {:.1} s of rig time ({:.2} s wall, {:.0}× real time)\n",
        t.render().trim_end(),
        r.nodes.len(),
        r.sim_time_s,
        r.wall_time_s,
        r.sim_time_s / r.wall_time_s.max(1e-9)
    )
}
