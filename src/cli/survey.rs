//! `quell survey`: a raw step into every node of a grid, the modes at each, and the map.

use std::path::PathBuf;

use anyhow::anyhow;
use clap::Args;
use serde::Serialize;

use super::output::{Files, write_map};
use super::session::HeadlessRig;
use super::table::Table;
use super::terminal::shown;
use super::{
    Failure, bad_input, emit, first_failure, json, move_failure, parse_angles, recording_path,
};
use quell::analysis::Mode;
use quell::map::store::profile_map_path;
use quell::map::{FrequencyMap, grid_points};
use quell::method::survey::{NodeDone, SurveyPlan, map_of, run_phased};
use quell::profile::Profile;
use quell::recording::Recording;
use quell::rig::Rig;
use quell::rig::imu::WindowQuality;

#[derive(Debug, Args)]
pub struct SurveyArgs {
    /// The grid, one comma-separated list of angles per joint, separated by ';' (degrees).
    /// Default: the profile's (the paper's 4 × 4 over 0–90°).
    #[arg(long, value_name = "J1S;J2S", value_parser = parse_grid, allow_hyphen_values = true)]
    grid: Option<Grid>,
    /// Write the frequency map here (TOML). Default for a survey run on the rig: the profile's
    /// map in the data directory ($XDG_DATA_HOME/quell/maps/PROFILE.toml), which the workbench
    /// opens next.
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
    /// `"lossy: …"` when the node's window lost IMU samples even when measured twice.
    #[serde(skip_serializing_if = "Option::is_none")]
    quality: Option<WindowQuality>,
}

#[derive(Debug, Serialize)]
struct Report {
    nodes: Vec<NodeReport>,
    sim_time_s: f64,
    wall_time_s: f64,
    /// Rig time each node took, in visiting order, s: from the end of one node's residual
    /// window to the end of the next (the first from the survey's start), and their mean.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    node_s: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    s_per_node: Option<f64>,
    /// False when the survey was cut short: the nodes not reached are missing.
    complete: bool,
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
        if axis.array_windows().any(|[a, b]| b <= a) {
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
pub(crate) fn progress_line(progress: &super::progress::Progress, n: &NodeDone) {
    progress.line(&n.summary());
}

/// A survey run live: the map when every node was visited, else the map of the nodes that
/// were (the others missing), with the failure that cut it short.
pub(crate) struct Surveyed {
    pub map: Option<FrequencyMap>,
    nodes_done: usize,
    /// Per node (row-major), the quality of a window that stayed lossy.
    lossy: Vec<Option<WindowQuality>>,
    rig_time_s: f64,
    wall_time_s: f64,
    /// Rig time each node took, in visiting order, s.
    node_s: Vec<f64>,
    pub cut_short: Option<Failure>,
}

/// Runs the survey of `plan` with progress on stderr, keeping every node it finishes.
#[allow(
    clippy::indexing_slicing,
    reason = "found and lossy hold one entry per node of the plan, and the survey reports nodes of the plan"
)]
pub(crate) fn survey(profile: &Profile, plan: &SurveyPlan, rig: &mut HeadlessRig) -> Surveyed {
    let wall = std::time::Instant::now();
    let rig_start = rig.now();
    let points = grid_points(&plan.grid_deg);
    let mut found: Vec<Vec<Mode>> = vec![Vec::new(); points.len()];
    let mut lossy: Vec<Option<WindowQuality>> = vec![None; points.len()];
    let mut nodes_done = 0;
    let progress = super::progress::Progress::new("survey");
    // On hardware every step waits for the arm to be still: say how long the survey will
    // take, and what each node waits for, as it does.
    let physical = profile.rig.kind == quell::profile::RigKind::Dynamixel;
    if physical {
        let estimate = quell::method::survey::estimate(plan, rig.joints(), true);
        for (i, line) in estimate.describe().lines().enumerate() {
            if i == 0 {
                progress.line(&format!("expected: {line}"));
            } else {
                progress.line(line.trim_start());
            }
        }
    }
    let mut node_s = Vec::new();
    let mut last_end = rig_start;
    let result = run_phased(
        rig,
        plan,
        |n| {
            progress_line(&progress, n);
            found[n.index] = n.found.clone();
            lossy[n.index] = n.lossy;
            nodes_done += 1;
            node_s.push(n.window_s[1] - last_end);
            last_end = n.window_s[1];
        },
        &mut |_| true,
        &mut |p| {
            if physical {
                progress.line(&p.line());
            }
        },
    );
    let lossy_count = lossy.iter().flatten().count();
    if lossy_count > 0 {
        eprintln!(
            "warning: {lossy_count} node(s) lost IMU samples even when measured twice (see \
             `quality` in the report): check the IMU's cable and port"
        );
    }
    let (rig_time_s, wall_time_s) = (rig.now() - rig_start, wall.elapsed().as_secs_f64());
    match result {
        Ok(s) => Surveyed {
            map: Some(s.map),
            nodes_done,
            lossy,
            rig_time_s: s.rig_time_s,
            wall_time_s: s.wall_time_s,
            node_s,
            cut_short: None,
        },
        Err(e) => {
            let source = format!(
                "survey on the {}, cut short after {nodes_done} of {} nodes",
                rig.describe(),
                points.len()
            );
            let map = (nodes_done > 0)
                .then(|| {
                    map_of(
                        profile,
                        &plan.grid_deg,
                        &found,
                        rig.sample_rate_hz(),
                        source,
                    )
                })
                .and_then(Result::ok);
            Surveyed {
                map,
                nodes_done,
                lossy,
                rig_time_s,
                wall_time_s,
                node_s,
                cut_short: Some(move_failure(e)),
            }
        }
    }
}

/// The map of a recorded survey, analysed again: the recorded profile's unless `profile` names
/// one.
fn replayed(
    file: &std::path::Path,
    profile: Option<&str>,
) -> Result<(FrequencyMap, usize, f64, f64), Failure> {
    let wall = std::time::Instant::now();
    let name = shown(&file.display().to_string());
    let recording = Recording::read(file).map_err(bad_input)?;
    if let Some(w) = &recording.warning {
        eprintln!("warning: {}", super::terminal::message(w));
    }
    let profile = super::recorded_profile(file, &recording, profile)?;
    let source = format!("survey replayed from {}", file.display());
    let r = quell::method::survey::from_recording(&recording, &profile, source)
        .map_err(|e| bad_input(anyhow!("{name}: {e}")))?;
    let total = grid_points(&r.map.meta.axes_deg).len();
    if r.nodes_recorded < total {
        eprintln!(
            "warning: {name}: {} of the survey's {total} nodes recorded; the others are missing",
            r.nodes_recorded
        );
    }
    Ok((
        r.map,
        r.nodes_recorded,
        r.rig_time_s,
        wall.elapsed().as_secs_f64(),
    ))
}

pub fn run_cli(
    args: &SurveyArgs,
    profile_spec: Option<&str>,
    flags: &super::RigFlags,
) -> Result<(), Failure> {
    let record = recording_path(args.record.as_deref());
    // A survey on the rig without --out keeps its map where the workbench finds it.
    let profile = match &args.from_recording {
        Some(_) => None,
        None => Some(Profile::resolve(profile_spec).map_err(bad_input)?),
    };
    let out = match (&args.out, &profile) {
        (Some(path), _) => Some(path.clone()),
        (None, Some(profile)) => Some(default_out(profile)?),
        (None, None) => None,
    };
    // The data directory is made only when there is a map to write (nothing for a refused
    // command), but where it would be made is checked now: a survey whose map could not be
    // kept is not run.
    let files = Files::new()
        .profile(profile_spec)
        .input("--from-recording", args.from_recording.as_deref());
    let files = match &args.out {
        Some(path) => files.output("--out", Some(path)),
        None => files.output_making_dirs(
            "the map's default file (give --out for another)",
            out.as_deref(),
        ),
    }
    .recording("--record", record.as_deref());
    let (surveyed, ending) = match &args.from_recording {
        Some(file) => {
            files.check()?;
            let (map, nodes_done, rig_time_s, wall_time_s) = replayed(file, profile_spec)?;
            let surveyed = Surveyed {
                nodes_done,
                lossy: Vec::new(),
                map: Some(map),
                rig_time_s,
                wall_time_s,
                node_s: Vec::new(),
                cut_short: None,
            };
            (surveyed, None)
        }
        None => {
            let profile = profile.expect("resolved above for a survey on the rig");
            let plan = plan(&profile, args.grid.as_ref())?;
            files.check()?;
            super::refuse_without_imu(&profile)?;
            let mut rig = HeadlessRig::open(&profile, record.as_deref(), flags)?;
            let surveyed = survey(&profile, &plan, &mut rig);
            (surveyed, Some(rig.end()))
        }
    };
    let complete = surveyed.cut_short.is_none();
    // A survey cut short writes the nodes it finished, but never in place of an existing map:
    // a map is replaced only by a complete one.
    let wanted = out.as_ref();
    let out = wanted
        .filter(|p| complete || !p.exists())
        .filter(|_| surveyed.map.is_some());
    let mut kept = Vec::new();
    let written = match (out, &surveyed.map) {
        (Some(path), Some(map)) => {
            let w = match (&args.out, path.parent()) {
                (None, Some(dir)) => std::fs::create_dir_all(dir).map_err(|e| {
                    Failure::Runtime(anyhow::Error::new(e).context(format!(
                        "cannot make the map directory {}",
                        shown(&dir.display().to_string())
                    )))
                }),
                _ => Ok(()),
            }
            .and_then(|()| write_map("--out", path, map));
            if w.is_ok() {
                let name = shown(&path.display().to_string());
                eprintln!("survey: map written to {name}");
                kept.push(if complete {
                    format!("the map is in {name}")
                } else {
                    format!("the map of the finished nodes is in {name}")
                });
            }
            w
        }
        _ => Ok(()),
    };
    if let (Some(path), false, Some(_)) = (wanted, out.is_some(), &surveyed.map) {
        kept.push(format!(
            "{} was left as it was",
            shown(&path.display().to_string())
        ));
    }
    let emitted = match &surveyed.map {
        Some(map) => {
            let report = Report {
                nodes: grid_points(&map.meta.axes_deg)
                    .into_iter()
                    .zip(map.nodes())
                    .enumerate()
                    .map(|(i, (pose_deg, modes))| NodeReport {
                        pose_deg,
                        modes: modes.clone(),
                        quality: surveyed.lossy.get(i).copied().flatten(),
                    })
                    .collect(),
                sim_time_s: surveyed.rig_time_s,
                wall_time_s: surveyed.wall_time_s,
                s_per_node: (!surveyed.node_s.is_empty())
                    .then(|| surveyed.node_s.iter().sum::<f64>() / surveyed.node_s.len() as f64),
                node_s: surveyed.node_s.clone(),
                complete: complete && surveyed.nodes_done == map.nodes().len(),
                map: out
                    .filter(|_| written.is_ok())
                    .map(|p| p.display().to_string()),
            };
            let emitted = emit(&if args.json {
                json(&report)?
            } else {
                render(&report)
            });
            if emitted.is_ok() {
                kept.push(format!(
                    "the finished nodes ({} of {}) are in the report above",
                    surveyed.nodes_done,
                    map.nodes().len()
                ));
            }
            emitted
        }
        None => Ok(()),
    };
    // The first failure is the one to tell: the survey's, then the map's, then stdout's.
    let survey_result = surveyed.cut_short.map_or(Ok(()), Err);
    let work = first_failure([survey_result, written, emitted]);
    let kept = if kept.is_empty() {
        "no node was finished".to_string()
    } else {
        kept.join("; ")
    };
    match ending {
        Some(ending) => ending.conclude(work, &kept),
        None => work,
    }
}

/// The profile's map file in the data directory, for a survey without --out.
fn default_out(profile: &Profile) -> Result<PathBuf, Failure> {
    profile_map_path(&profile.name).ok_or_else(|| {
        bad_input(anyhow!(
            "no data directory to keep the map in (set XDG_DATA_HOME or HOME), or give --out"
        ))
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
                .join(", ")
                + &n.quality
                    .as_ref()
                    .map_or(String::new(), |q| format!(" [{q}]")),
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
    let cut_short = if r.complete {
        ""
    } else {
        "survey cut short: the nodes marked missing were not reached\n"
    };
    format!(
        "{}\n{cut_short}{} nodes in {:.1} s of rig time ({:.2} s wall, {:.0}× real time)\n",
        t.render().trim_end(),
        r.nodes.len(),
        r.sim_time_s,
        r.wall_time_s,
        r.sim_time_s / r.wall_time_s.max(1e-9)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(128))]

        /// A grid written `A,B;C,D` reads back exactly; anything else is an error or finite.
        #[test]
        fn grids_parse_exactly_or_not_at_all(
            axes in proptest::collection::vec(proptest::collection::vec(-1e3f64..1e3, 1..5), 1..4),
            junk in "[-0-9.,; a-z]{0,24}",
        ) {
            let text = axes
                .iter()
                .map(|a| a.iter().map(f64::to_string).collect::<Vec<_>>().join(","))
                .collect::<Vec<_>>()
                .join(";");
            prop_assert_eq!(parse_grid(&text).unwrap(), Grid(axes));
            if let Ok(g) = parse_grid(&junk) {
                prop_assert!(g.0.iter().flatten().all(|x| x.is_finite()));
            }
        }
    }
}
