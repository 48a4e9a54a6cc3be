//! `quell export`: a recording's streams as CSV files.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use super::output::{Files, replace};
use super::terminal::shown;
use super::{Failure, bad_input};
use quell::recording::Recording;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The recording (.mcap).
    file: PathBuf,
    /// Directory for the CSV files: imu.csv (Klipper's `#time,accel_x,accel_y,accel_z`, mm/s²),
    /// joints.csv, command.csv, tip.csv, events.jsonl.
    #[arg(long, value_name = "DIR")]
    csv: PathBuf,
}

/// The files written into the `--csv` directory.
const FILES: [&str; 5] = [
    "imu.csv",
    "joints.csv",
    "command.csv",
    "tip.csv",
    "events.jsonl",
];

pub fn run(args: &ExportArgs) -> Result<(), Failure> {
    std::fs::create_dir_all(&args.csv)
        .with_context(|| format!("cannot create {}", shown(&args.csv.display().to_string())))
        .map_err(bad_input)?;
    // Every file checked before any is written: none may be the recording itself (`--csv .`
    // beside a recording named imu.csv), a directory or a device.
    let outputs = FILES.map(|name| args.csv.join(name));
    outputs
        .iter()
        .fold(
            Files::new().input("FILE", Some(&args.file)),
            |files, path| files.output("--csv", Some(path)),
        )
        .check()?;
    let recording = Recording::read(&args.file).map_err(bad_input)?;
    if let Some(w) = &recording.warning {
        eprintln!("warning: {w}");
    }
    // Angles are unknown (empty) before the first joint message and after a stretch lost to
    // damage: those rows get NaN, so every row has every column.
    let joints = recording
        .samples
        .iter()
        .map(|s| s.joints.len().max(s.commanded.len()))
        .max()
        .unwrap_or(0);
    let names: String = (1..=joints).map(|j| format!(",joint{j}_deg")).collect();
    let mut imu = String::from("#time,accel_x,accel_y,accel_z\n");
    let mut measured = format!("time{names}\n");
    let mut commanded = format!("time{names}\n");
    let mut tip = String::from("time,x_mm,y_mm\n");
    for s in &recording.samples {
        let _ = writeln!(
            imu,
            "{:.6},{:.3},{:.3},{:.3}",
            s.t,
            1e3 * s.accel[0],
            1e3 * s.accel[1],
            1e3 * s.accel[2]
        );
        let deg = |v: &[f64]| {
            (0..joints)
                .map(|j| format!(",{:.4}", v.get(j).map_or(f64::NAN, |r| r.to_degrees())))
                .collect::<String>()
        };
        let _ = writeln!(measured, "{:.6}{}", s.t, deg(&s.joints));
        let _ = writeln!(commanded, "{:.6}{}", s.t, deg(&s.commanded));
        if let Some(p) = s.tip {
            let _ = writeln!(tip, "{:.6},{:.4},{:.4}", s.t, 1e3 * p[0], 1e3 * p[1]);
        }
    }
    let events: String = recording
        .events
        .iter()
        .filter_map(|e| serde_json::to_string(e).ok())
        .map(|l| l + "\n")
        .collect();
    for (path, text) in outputs.iter().zip([imu, measured, commanded, tip, events]) {
        replace(path, text.as_bytes())
            .with_context(|| format!("cannot write {}", shown(&path.display().to_string())))
            .map_err(Failure::Runtime)?;
    }
    eprintln!(
        "exported {} samples and {} events to {}",
        recording.samples.len(),
        recording.events.len(),
        args.csv.display()
    );
    Ok(())
}
