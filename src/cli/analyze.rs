//! `quell analyze`: the vibration modes in a recorded accelerometer file.

use std::fs::File;
use std::io::{BufReader, Cursor, Read};
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use serde::Serialize;

use super::{Failure, bad_input, emit, json, parse_band};
use quell::analysis::{AnalysisConfig, Analyzer, Axis, AxisChoice, Mode};
use quell::recording::csv::{AccelUnit, read_csv_from};
use quell::recording::{MAGIC, Recording};

#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// A quell recording (.mcap: one window per recorded move or survey node), or an
    /// accelerometer CSV: Klipper's `#time,accel_x,accel_y,accel_z` (mm/s²) or `time,ax,ay,az`
    /// (m/s²), one window for the file.
    file: PathBuf,
    /// Axis to analyse: x, y, z, or auto (the one with the most energy in the band).
    #[arg(long, default_value = "auto")]
    axis: AxisChoice,
    /// Band searched for modes, LO:HI in Hz.
    #[arg(long, value_name = "LO:HI", default_value = "0.5:20", value_parser = parse_band)]
    band: (f64, f64),
    /// How many modes to report (the strongest).
    #[arg(long, default_value_t = 2)]
    modes: usize,
    /// Acceleration unit in the file (m/s2, mm/s2 or g), overriding what the header implies.
    #[arg(long)]
    unit: Option<AccelUnit>,
    /// Print one JSON document instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct WindowReport {
    /// The pose of the recorded move or survey node (recordings only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pose_deg: Option<Vec<f64>>,
    start_s: f64,
    end_s: f64,
    axis: Option<Axis>,
    sample_rate_hz: f64,
    samples: usize,
    noise_floor: f64,
    modes: Vec<Mode>,
}

#[derive(Debug, Serialize)]
struct Report {
    file: String,
    windows: Vec<WindowReport>,
}

/// One window per recorded move or survey node.
fn run_recording(
    args: &AnalyzeArgs,
    config: AnalysisConfig,
    recording: Recording,
) -> Result<(), Failure> {
    let name = args.file.display().to_string();
    if let Some(w) = &recording.warning {
        eprintln!("warning: {w}");
    }
    // The recorded profile is outside input like any: held to the same bounds as in --replay.
    if let Some((profile, toml)) = recording.profile() {
        let origin = format!("{name} (profile '{profile}')");
        quell::profile::Profile::parse(toml, &origin).map_err(bad_input)?;
    }
    if recording.sample_rate_hz().is_none() {
        return Err(bad_input(anyhow::anyhow!("{name}: no IMU samples")));
    }
    let mut windows = Vec::new();
    for w in recording.analyze_windows(config, args.axis) {
        match w.analysis {
            Ok(a) => windows.push(WindowReport {
                pose_deg: Some(w.pose_deg),
                start_s: w.start_s,
                end_s: w.end_s,
                axis: a.axis,
                sample_rate_hz: w.sample_rate_hz,
                samples: w.samples,
                noise_floor: a.noise_floor,
                modes: a.modes,
            }),
            Err(e) => eprintln!(
                "warning: {name}: window {:.2}–{:.2} s skipped: {e}",
                w.start_s, w.end_s
            ),
        }
    }
    let report = Report {
        file: name,
        windows,
    };
    emit(&if args.json {
        json(&report)?
    } else {
        render(&report, args)
    })
}

pub fn run(args: &AnalyzeArgs) -> Result<(), Failure> {
    let config = AnalysisConfig {
        band: args.band,
        max_modes: args.modes,
        ..AnalysisConfig::default()
    };
    // The settings' bounds (--modes, --band) before any file is read.
    Analyzer::new(config).map_err(|e| bad_input(anyhow::anyhow!("--modes/--band: {e}")))?;
    // The file is opened once and its head kept: a pipe (`/dev/stdin`) cannot be read twice,
    // and sniffing by reopening lost the head of the CSV.
    let name = args.file.display().to_string();
    let cannot_read =
        |e: std::io::Error| bad_input(anyhow::Error::new(e).context(format!("cannot read {name}")));
    let mut file = File::open(&args.file).map_err(cannot_read)?;
    let mut head = Vec::with_capacity(MAGIC.len());
    (&mut file)
        .take(MAGIC.len() as u64)
        .read_to_end(&mut head)
        .map_err(cannot_read)?;
    let named_mcap = args.file.extension().is_some_and(|e| e == "mcap");
    // A .mcap file is a recording whatever it holds: its error says so, not a CSV's.
    if head == MAGIC || named_mcap {
        let mut bytes = head;
        file.read_to_end(&mut bytes).map_err(cannot_read)?;
        let recording = Recording::parse(&bytes, &args.file).map_err(bad_input)?;
        return run_recording(args, config, recording);
    }
    let reader = BufReader::new(Cursor::new(head).chain(file));
    let record = read_csv_from(reader, &args.file, args.unit).map_err(bad_input)?;
    if record.resampled {
        eprintln!(
            "warning: {name}: irregular timestamps ({} gaps); resampled to {:.1} Hz by linear \
             interpolation",
            record.gaps, record.sample_rate_hz
        );
    }
    let mut analyzer = Analyzer::new(config).map_err(bad_input)?;
    let analysis = analyzer
        .analyze_axes(record.axis_slices(), record.sample_rate_hz, args.axis)
        .with_context(|| format!("{name}: cannot analyse"))
        .map_err(bad_input)?;
    let report = Report {
        file: name,
        windows: vec![WindowReport {
            pose_deg: None,
            start_s: record.start_s,
            end_s: record.end_s(),
            axis: analysis.axis,
            sample_rate_hz: record.sample_rate_hz,
            samples: record.len(),
            noise_floor: analysis.noise_floor,
            modes: analysis.modes,
        }],
    };
    emit(&if args.json {
        json(&report)?
    } else {
        render(&report, args)
    })
}

fn render(r: &Report, args: &AnalyzeArgs) -> String {
    let mut out = String::new();
    for w in &r.windows {
        let axis = w.axis.map_or("?".into(), |a| a.to_string());
        out += &format!(
            "{}: {:.2}–{:.2} s, {} samples at {:.1} Hz, axis {axis}{}\n",
            r.file,
            w.start_s,
            w.end_s,
            w.samples,
            w.sample_rate_hz,
            if args.axis == AxisChoice::Auto {
                " (most energy)"
            } else {
                ""
            }
        );
        if w.modes.is_empty() {
            out += &format!(
                "no modes above the noise floor ({:.2e} m/s²) in {}–{} Hz\n",
                w.noise_floor, args.band.0, args.band.1
            );
            continue;
        }
        out += &super::table::modes(&w.modes);
    }
    out
}
