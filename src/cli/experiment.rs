//! `quell experiment`: the paper's Table I on the rig, with ours beside it.

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;

use super::moves::load_map;
use super::output::{Files, write_map};
use super::session::HeadlessRig;
use super::survey::{plan, survey};
use super::table::Table;
use super::terminal::shown;
use super::{Failure, bad_input, emit, first_failure, json, move_failure, recording_path};
use quell::map::FrequencyMap;
use quell::method::experiment::{
    Bench, ExperimentError, PAPER, Robustness, Row, START_DEG, Setup, refine_rows, robustness,
    table,
};
use quell::method::refine::RefineError;
use quell::method::survey::SurveyPlan;
use quell::profile::Profile;
use quell::rig::Rig;
use quell::schedule::Policy;
use quell::shaping::ShaperKind;

#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// The frequency map to shape with; without one, the profile's survey runs first.
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// Write the map used (surveyed, and with --refine its corrections) here.
    #[arg(long, value_name = "MAP.toml")]
    save_map: Option<PathBuf>,
    /// Refine each move's chain from IMU data (at most --trials shaped moves per pose).
    #[arg(long)]
    refine: bool,
    /// Shaped moves per pose that refinement may make.
    #[arg(long, default_value_t = 30)]
    trials: usize,
    /// Shaper type: zv (the paper's), zvd, ei, mzv or auto (default: the profile's [shaping]).
    #[arg(long)]
    shaper: Option<quell::schedule::ShaperType>,
    /// Where along each move the map's modes are read: path or end-pose (the paper's);
    /// default: the profile's [shaping].
    #[arg(long)]
    schedule: Option<quell::schedule::Schedule>,
    /// Also sweep a deliberate frequency error (−20 % … +20 %) for ZV, ZVD and EI.
    #[arg(long)]
    robustness: bool,
    /// Record the session (the survey and every move, MCAP) to this file.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Print one JSON document instead of tables.
    #[arg(long)]
    json: bool,
    /// Instead of Table I: N random moves (see README), raw and with every schedule and
    /// shaper type (each is nine moves on the rig).
    #[arg(long, value_name = "N", conflicts_with_all = ["refine", "robustness"],
          value_parser = clap::value_parser!(u16).range(1..=1000))]
    random: Option<u16>,
    /// Seed of the random moves (the same seed, the same moves).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// With --random: then make M learning moves (`move --learn`) on other random targets,
    /// the held-out moves again after each, and report how the default shaping improved.
    #[arg(long, value_name = "M", requires = "random",
          value_parser = clap::value_parser!(u16).range(1..=1000))]
    learn_first: Option<u16>,
}

#[derive(Debug, Serialize)]
struct Report {
    shaper: quell::schedule::ShaperType,
    /// The band the settling times are taken in, mm.
    settle_band_mm: f64,
    rows: Vec<Row>,
    #[serde(skip_serializing_if = "Option::is_none")]
    robustness: Option<Vec<Robustness>>,
}

const ERRORS_PCT: [f64; 9] = [-20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0];

/// Where the experiment's map comes from.
enum MapSource {
    Given(FrequencyMap),
    Survey(SurveyPlan),
}

/// What the experiment has finished so far: kept whatever stops it.
#[derive(Default)]
struct Finished {
    map: Option<FrequencyMap>,
    /// False for the map of a survey cut short.
    map_complete: bool,
    rows: Vec<Row>,
    sweep: Vec<Robustness>,
}

/// The experiment's moves on `rig`, everything finished kept in `done`.
fn measure(
    args: &ExperimentArgs,
    profile: &Profile,
    source: MapSource,
    policy: &Policy,
    rig: &mut HeadlessRig,
    done: &mut Finished,
) -> Result<(), Failure> {
    let map = match source {
        MapSource::Given(m) => m,
        MapSource::Survey(plan) => {
            let s = survey(profile, &plan, rig);
            match (s.cut_short, s.map) {
                (None, Some(m)) => m,
                (cut_short, partial) => {
                    done.map = partial;
                    return Err(cut_short.unwrap_or_else(|| {
                        Failure::Runtime(anyhow::anyhow!("the survey made no map"))
                    }));
                }
            }
        }
    };
    done.map_complete = true;
    let map = done.map.insert(map);
    let setup = Setup {
        window_s: profile.analysis.window_s,
        control_rate_hz: profile.control.rate_hz,
        sample_rate_hz: rig.sample_rate_hz(),
        analysis: profile.analysis_config(),
    };
    let failure = |e: ExperimentError| match e {
        ExperimentError::Schedule(_) | ExperimentError::Refine(RefineError::Schedule(_)) => {
            bad_input(e)
        }
        ExperimentError::Move(m) | ExperimentError::Refine(RefineError::Move(m)) => move_failure(m),
        other => Failure::Runtime(other.into()),
    };
    if let Some(n) = args.random {
        let learn = args.learn_first.map(usize::from);
        return super::random::run(
            profile,
            map,
            policy,
            rig,
            (n.into(), args.seed, learn),
            args.json,
        );
    }
    let progress = super::progress::Progress::new("experiment");
    let mut told = |step: quell::method::experiment::Step| progress.line(&step.to_string());
    let mut bench = Bench {
        rig,
        policy,
        setup: &setup,
    };
    table(&mut bench, map, &mut done.rows, &mut told).map_err(failure)?;
    // The sweep reads the map as given: after this run's refinement its corrections would
    // hide the very frequency error the sweep puts in.
    if args.robustness {
        let kinds = [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Ei];
        let sweep = &mut done.sweep;
        robustness(&mut bench, map, (&kinds, &ERRORS_PCT), sweep, &mut told).map_err(failure)?;
    }
    if args.refine {
        let band = (profile.analysis.band_hz[0], profile.analysis.band_hz[1]);
        let rows = &mut done.rows;
        refine_rows(&mut bench, map, (band, args.trials), rows, &mut told).map_err(failure)?;
    }
    Ok(())
}

pub fn run(
    args: &ExperimentArgs,
    profile_spec: Option<&str>,
    flags: &super::RigFlags,
) -> Result<(), Failure> {
    let profile = Profile::resolve(profile_spec).map_err(bad_input)?;
    // The paper's poses A, B, C set two joints: refused before anything opens.
    if profile.joints.len() != 2 {
        return Err(bad_input(anyhow::anyhow!(
            "the experiment moves to the paper's poses A, B, C, which set 2 joints; profile '{}' has {}",
            super::terminal::shown(&profile.name),
            profile.joints.len()
        )));
    }
    let record = recording_path(args.record.as_deref());
    Files::new()
        .profile(profile_spec)
        .input("--map", args.map.as_deref())
        .output("--save-map", args.save_map.as_deref())
        .recording("--record", record.as_deref())
        .check()?;
    super::refuse_without_imu(&profile)?;
    // Every pose is checked against the limits (and a given map) before the rig is opened:
    // a refusal at pose A must not come after the torque is on.
    for p in &PAPER {
        super::moves::refuse_outside_limits(&profile, &START_DEG, &p.to_deg)?;
    }
    let source = match &args.map {
        Some(path) => MapSource::Given(load_map(path, &profile)?),
        None => MapSource::Survey(plan(&profile, None)?),
    };
    let policy = Policy::from_profile(&profile.shaping)
        .with_kind(args.shaper)
        .with_schedule(args.schedule);
    if let (MapSource::Given(map), Some(path)) = (&source, &args.map) {
        for p in &PAPER {
            quell::method::plan::chain(map, &START_DEG, &p.to_deg, &policy, false).map_err(
                |e| {
                    bad_input(anyhow::anyhow!(
                        "{}: pose {}: {e}",
                        shown(&path.display().to_string()),
                        p.name
                    ))
                },
            )?;
        }
    }
    // One rig (and one recording) for the survey and every move.
    let mut rig = HeadlessRig::open(&profile, record.as_deref(), flags)?;
    if let MapSource::Given(map) = &source {
        rig.note_map(Some(map));
    }
    let mut done = Finished::default();
    let work = measure(args, &profile, source, &policy, &mut rig, &mut done);
    let ending = rig.end();
    let mut kept = Vec::new();
    // The map used is kept; one cut short only where it replaces no file.
    let saved = match (&args.save_map, &done.map) {
        (Some(path), Some(map)) if done.map_complete || !path.exists() => {
            let w = write_map("--save-map", path, map);
            if w.is_ok() {
                kept.push(format!(
                    "the map is in {}",
                    shown(&path.display().to_string())
                ));
            }
            w
        }
        _ => Ok(()),
    };
    let emitted = if done.rows.is_empty() {
        Ok(())
    } else {
        if work.is_err() {
            kept.push(format!(
                "{} of the {} rows {} above",
                done.rows.len(),
                PAPER.len(),
                if done.rows.len() == 1 { "is" } else { "are" }
            ));
        }
        let report = Report {
            shaper: policy.kind,
            settle_band_mm: profile.analysis.settle_band_mm,
            rows: done.rows,
            robustness: args.robustness.then_some(done.sweep),
        };
        emit(&if args.json {
            json(&report)?
        } else {
            render(&report)
        })
    };
    let kept = if kept.is_empty() {
        "nothing was finished".to_string()
    } else {
        kept.join("; ")
    };
    ending.conclude(first_failure([work, saved, emitted]), &kept)
}

/// A figure in a table cell, or a dash where it is not known.
fn cell(v: Option<f64>, decimals: usize, unit: &str) -> String {
    v.filter(|v| v.is_finite())
        .map_or("–".into(), |v| format!("{v:.decimals$} {unit}"))
}

/// A settling time, marked `~` when extrapolated past the window.
fn settle_cell(v: Option<f64>, extrapolated: bool) -> String {
    match v {
        Some(s) if extrapolated => format!("~{s:.1} s"),
        Some(s) => format!("{s:.1} s"),
        None => "–".into(),
    }
}

fn render(r: &Report) -> String {
    let refined = r.rows.iter().any(|row| row.trials.is_some());
    let truth = r.rows.iter().any(|row| row.raw_mm.is_some());
    let mut header = vec![
        "pose",
        "to (°)",
        "paper raw",
        "paper IS",
        "paper",
        "IMU raw",
        "IMU IS",
        "IMU",
    ];
    if truth {
        header.extend(["truth raw", "truth IS", "truth"]);
    }
    header.extend(["settle raw", "settle IS", "penalty"]);
    if refined {
        header.extend(["refined", "refined %", "trials"]);
    }
    let mut t = Table::new(header);
    for (row, paper) in r.rows.iter().zip(PAPER) {
        let mut cells = vec![
            row.name.clone(),
            row.to_deg
                .iter()
                .map(|d| format!("{d:.0}"))
                .collect::<Vec<_>>()
                .join(", "),
            format!("{:.0} mm", paper.raw_mm),
            format!("{:.1} mm", paper.shaped_mm),
            format!("{:.1} %", paper.reduction_pct),
            cell(row.imu_raw_mm, 0, "mm"),
            cell(row.imu_shaped_mm, 1, "mm"),
            cell(row.imu_reduction_pct, 1, "%"),
        ];
        if truth {
            cells.extend([
                cell(row.raw_mm, 0, "mm"),
                cell(row.shaped_mm, 1, "mm"),
                cell(row.reduction_pct, 1, "%"),
            ]);
        }
        cells.extend([
            settle_cell(row.raw_settle_s, row.raw_settle_extrapolated),
            settle_cell(row.shaped_settle_s, row.shaped_settle_extrapolated),
            format!("{:.3} s", row.time_penalty_s),
        ]);
        if let Some(n) = row.trials {
            cells.extend([
                cell(row.refined_imu_mm, 1, "mm"),
                cell(row.refined_imu_reduction_pct, 1, "%"),
                n.to_string(),
            ]);
        }
        t.row(cells);
    }
    let lossy: Vec<String> = r
        .rows
        .iter()
        .flat_map(|row| {
            [("raw", &row.raw_quality), ("shaped", &row.shaped_quality)]
                .into_iter()
                .filter_map(move |(which, q)| {
                    q.filter(|q| q.is_lossy())
                        .map(|q| format!("{which} {}: {q}", row.name))
                })
        })
        .collect();
    let mut out = format!(
        "Table I: residual tip vibration (peak-to-peak) from (0°, 0°), raw and shaped ({} chain from the map)\n{}",
        r.shaper,
        t.render()
    );
    out += &format!(
        "IMU: the tip's displacement estimated from the IMU alone; settle: from the command's \
         start until the tip stays within ±{} mm (~ extrapolated past the window from the \
         modes' decay)\n",
        r.settle_band_mm
    );
    if !lossy.is_empty() {
        out += &format!(
            "warning: IMU windows that lost samples (filled in; figures less sure): {}\n",
            lossy.join(", ")
        );
    }
    if let Some(sweep) = &r.robustness {
        out +=
            "\nrobustness: mean reduction (IMU) over A, B, C with the map's frequencies off by\n";
        let kinds: Vec<ShaperKind> = {
            let mut k: Vec<ShaperKind> = sweep.iter().map(|s| s.shaper).collect();
            k.dedup();
            k
        };
        let mut header = vec!["error".to_string()];
        header.extend(kinds.iter().map(|k| k.name().to_uppercase()));
        let mut t = Table::new(header);
        for e in ERRORS_PCT {
            let mut row = vec![format!("{e:+.0} %")];
            for k in &kinds {
                let cell = sweep
                    .iter()
                    .find(|s| s.shaper == *k && s.error_pct == e)
                    .map_or("–".into(), |s| cell(Some(s.mean_reduction_pct), 1, "%"));
                row.push(cell);
            }
            t.row(row);
        }
        out += &t.render();
    }
    out
}
