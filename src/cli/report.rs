//! `quell report`: a recording (and/or a map, an experiment's JSON) as one self-contained
//! HTML page, and its figures as SVG files.

use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use clap::Args;

use super::moves::load_map;
use super::output::{Files, replace};
use super::terminal::shown;
use super::{Failure, bad_input, recorded_profile};
use quell::profile::Profile;
use quell::recording::Recording;
use quell::workbench::report::{Session, build, figures::HeatScale};
use quell::workbench::theme::{Palette, Theme};

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The recording (.mcap): its moves, survey and map, analysed again as the workbench does.
    recording: Option<PathBuf>,
    /// A frequency map to draw (instead of the map the recording's survey makes).
    #[arg(long, value_name = "MAP.toml")]
    map: Option<PathBuf>,
    /// `quell experiment --json`'s output: its tables and robustness sweep.
    #[arg(long, value_name = "E.json")]
    experiment: Option<PathBuf>,
    /// The HTML file to write.
    #[arg(long, value_name = "FILE.html")]
    out: PathBuf,
    /// Also write each figure as an SVG file in this directory.
    #[arg(long, value_name = "DIR")]
    svg: Option<PathBuf>,
}

/// Largest experiment document read (a 1000-move random run is well under 1 MB).
const EXPERIMENT_MAX_BYTES: u64 = 16 * 1024 * 1024;

pub fn run(
    args: &ReportArgs,
    profile_spec: Option<&str>,
    theme: Option<&str>,
) -> Result<(), Failure> {
    if args.recording.is_none() && args.map.is_none() && args.experiment.is_none() {
        return Err(bad_input(anyhow!(
            "nothing to report: give a recording, --map or --experiment"
        )));
    }
    Files::new()
        .input("RECORDING", args.recording.as_deref())
        .input("--map", args.map.as_deref())
        .input("--experiment", args.experiment.as_deref())
        .profile(profile_spec)
        .output("--out", Some(&args.out))
        .check()?;
    if let Some(dir) = &args.svg {
        check_svg_dir(dir)?;
    }
    let recording = match &args.recording {
        Some(path) => Some((path, Recording::read(path).map_err(bad_input)?)),
        None => None,
    };
    let profile = match &recording {
        Some((path, r)) => recorded_profile(path, r, profile_spec)?,
        None => Profile::resolve(profile_spec).map_err(bad_input)?,
    };
    let map = args
        .map
        .as_deref()
        .map(|p| load_map(p, &profile))
        .transpose()?;
    let experiment = args
        .experiment
        .as_deref()
        .map(read_experiment)
        .transpose()?;
    let theme = Theme::resolve(theme, Palette::TrueColor).map_err(bad_input)?;
    let mut session = match &recording {
        Some((path, r)) => Session::of_recording(path.display().to_string(), r, &profile, map),
        None => Session::new("a map".into(), &profile, map),
    };
    session.experiment = experiment;
    let report =
        build(&session, &HeatScale::of_theme(&theme)).map_err(|e| Failure::Runtime(e.into()))?;
    if let Some(dir) = &args.svg {
        write_figures(dir, &report.figures)?;
    }
    replace(&args.out, report.html.as_bytes())
        .with_context(|| format!("cannot write {}", shown(&args.out.display().to_string())))
        .map_err(Failure::Runtime)?;
    eprintln!(
        "report: {} ({} KB, {} figures, {} moves)",
        args.out.display(),
        report.html.len().div_ceil(1024),
        report.figures.len(),
        session.moves.len()
    );
    Ok(())
}

fn read_experiment(path: &Path) -> Result<serde_json::Value, Failure> {
    let text = quell::input::read_text(path, EXPERIMENT_MAX_BYTES)
        .with_context(|| format!("cannot read {}", shown(&path.display().to_string())))
        .map_err(bad_input)?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| {
            format!(
                "{} is not quell experiment --json's output",
                shown(&path.display().to_string())
            )
        })
        .map_err(bad_input)?;
    experiment_shape(&value).map_err(|why| {
        bad_input(anyhow!(
            "{}: {why}: not quell experiment --json's output",
            shown(&path.display().to_string())
        ))
    })?;
    Ok(value)
}

/// Tables an experiment's JSON holds: `rows` (Table I), `moves` and `summary` (`--random`),
/// `robustness` (the sweep).
const EXPERIMENT_TABLES: [&str; 4] = ["rows", "moves", "summary", "robustness"];

/// Whether `value` has the shape of `quell experiment --json`'s output: an object with its
/// settling band and at least one of its tables, each an array of objects.
fn experiment_shape(value: &serde_json::Value) -> Result<(), String> {
    let Some(doc) = value.as_object() else {
        return Err("expected a JSON object".into());
    };
    if !doc
        .get("settle_band_mm")
        .is_some_and(serde_json::Value::is_number)
    {
        return Err("no settle_band_mm number".into());
    }
    let mut tables = 0;
    for key in EXPERIMENT_TABLES {
        let Some(table) = doc.get(key) else { continue };
        let rows = table
            .as_array()
            .ok_or_else(|| format!("{key} is not an array"))?;
        if let Some(i) = rows.iter().position(|r| !r.is_object()) {
            return Err(format!("{key}[{i}] is not an object"));
        }
        tables += 1;
    }
    if tables == 0 {
        return Err(format!(
            "none of its tables ({})",
            EXPERIMENT_TABLES.join(", ")
        ));
    }
    Ok(())
}

/// Refuses an --svg that cannot be the directory the figures go into, before any work.
fn check_svg_dir(dir: &Path) -> Result<(), Failure> {
    let refuse = |why: String| {
        bad_input(anyhow!(
            "--svg {}: {why}; nothing was written",
            shown(&dir.display().to_string())
        ))
    };
    if let Some(why) = quell::map::store::link_refusal(dir) {
        return Err(refuse(why));
    }
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(_) => Err(refuse(
            "is a file: --svg names a directory, the figures are written into it".into(),
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let existing = super::output::nearest_existing(dir);
            if existing.is_dir() {
                Ok(())
            } else {
                Err(refuse(format!(
                    "{} is not a directory",
                    shown(&existing.display().to_string())
                )))
            }
        }
        Err(e) => Err(refuse(format!("cannot check it: {e}"))),
    }
}

fn write_figures(
    dir: &Path,
    figures: &[quell::workbench::report::figures::Figure],
) -> Result<(), Failure> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create {}", shown(&dir.display().to_string())))
        .map_err(bad_input)?;
    for f in figures {
        let path = dir.join(format!("{}.svg", f.name));
        replace(&path, f.svg.as_bytes())
            .with_context(|| format!("cannot write {}", shown(&path.display().to_string())))
            .map_err(Failure::Runtime)?;
    }
    Ok(())
}
