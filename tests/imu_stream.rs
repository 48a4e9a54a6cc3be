//! The IMU stream on the whole hardware path (`quell emulate --sim --imu-link`, the bench-sim
//! profile): lines queued before quell opened the port, and lines lost on the way, must not
//! change what a move measures.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use std::path::Path;

use hardware_support::{Emulator, lock};
use serde_json::Value;

/// A raw move to (30°, 30°) on an emulator started with `extra` IMU options; its report.
fn raw_move_with(extra: &[&str]) -> Value {
    raw_move_recorded(extra, None)
}

/// [`raw_move_with`], recording the session to `record` if given. A servo that missed its
/// reply deadline (34 ms) on this shared, loaded machine is the bus's trouble, not the IMU's:
/// that run is retried once, on a fresh emulator.
fn raw_move_recorded(extra: &[&str], record: Option<&Path>) -> Value {
    match try_raw_move(extra, record) {
        Ok(report) => report,
        Err(why) if why.contains("no response (timed out") => {
            println!("retrying once after a bus timeout: {why}");
            try_raw_move(extra, record).unwrap_or_else(|why| panic!("{why}"))
        }
        Err(why) => panic!("{why}"),
    }
}

fn try_raw_move(extra: &[&str], record: Option<&Path>) -> Result<Value, String> {
    let emu = Emulator::coupled(extra);
    let profile = emu.bench_sim(|t| t);
    let mut move_args = vec!["move", "--to", "30,30", "--window", "4", "--json"];
    let record = record.map(|p| p.to_string_lossy().into_owned());
    if let Some(path) = &record {
        move_args.extend(["--record", path]);
    }
    let out = emu
        .quell(&profile.to_string_lossy(), &move_args)
        .output()
        .unwrap();
    if !out.status.success() {
        return Err(format!(
            "quell move with {extra:?} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(serde_json::from_slice(&out.stdout).unwrap())
}

fn freqs(report: &Value) -> Vec<f64> {
    report["residual"]["modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["freq_hz"].as_f64().unwrap())
        .collect()
}

/// The largest relative difference, %, between each mode of `clean` and the nearest of `found`.
fn worst_mode_error_pct(clean: &[f64], found: &[f64]) -> f64 {
    assert!(
        !clean.is_empty() && !found.is_empty(),
        "{clean:?} {found:?}"
    );
    clean
        .iter()
        .map(|f| {
            found
                .iter()
                .map(|g| 100.0 * (g - f).abs() / f)
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

fn count(report: &Value, what: &str) -> u64 {
    report["imu"][what]
        .as_u64()
        .unwrap_or_else(|| panic!("no imu.{what}: {report}"))
}

#[test]
fn lines_queued_before_open_change_nothing() {
    let _serial = lock();
    let clean = raw_move_with(&[]);
    let clean_modes = freqs(&clean);
    for backlog in ["0", "1", "3", "6"] {
        let report = raw_move_with(&["--imu-backlog-s", backlog]);
        let end = report["command_end_s"].as_f64().unwrap();
        let window = report["residual"]["window_s"].as_f64().unwrap();
        let modes = freqs(&report);
        let error = worst_mode_error_pct(&clean_modes, &modes);
        println!(
            "backlog {backlog} s: command_end_s {end:.3} s, window {window:.3} s, modes \
             {modes:.3?} Hz (clean {clean_modes:.3?}), worst mode error {error:.3} %, \
             stale on open {}, garbage {}",
            count(&report, "stale_on_open"),
            count(&report, "garbage"),
        );
        assert!(end >= 0.0, "{report}");
        assert!((window - 4.0).abs() <= 0.02, "{report}");
        assert!(error <= 0.3, "{report}");
        assert_eq!(report["residual"]["quality"], "ok", "{report}");
        assert_eq!(count(&report, "dropped"), 0, "{report}");
    }
}

#[test]
fn lost_lines_are_filled_in_counted_and_flagged() {
    let _serial = lock();
    let clean = raw_move_with(&[]);
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("lossy.mcap");
    let lossy = raw_move_recorded(&["--imu-drop", "0.025"], Some(&recording));
    let (clean_modes, modes) = (freqs(&clean), freqs(&lossy));
    let error = worst_mode_error_pct(&clean_modes, &modes);
    let (received, dropped, resampled) = (
        count(&lossy, "received"),
        count(&lossy, "dropped"),
        count(&lossy, "resampled"),
    );
    let quality = lossy["residual"]["quality"].as_str().unwrap().to_string();
    println!(
        "2.5 % of lines lost: modes {modes:.3?} Hz (clean {clean_modes:.3?}), worst mode error \
         {error:.3} %, received {received}, dropped {dropped}, resampled {resampled}, quality \
         {quality:?}"
    );
    assert!(error <= 0.3, "{lossy}");
    let share = dropped as f64 / (received + dropped) as f64;
    assert!((0.015..0.035).contains(&share), "{lossy}");
    assert_eq!(resampled, dropped, "{lossy}");
    assert!(quality.starts_with("lossy: "), "{lossy}");
    assert_eq!(count(&clean, "dropped"), 0, "{clean}");
    // The recording keeps the counts, after the move.
    let recorded = quell::recording::Recording::read(&recording).unwrap();
    let health = recorded
        .events
        .iter()
        .find_map(|e| match e {
            quell::recording::RecordEvent::Imu { health, .. } => Some(*health),
            _ => None,
        })
        .expect("an imu event in the recording");
    assert_eq!(health.dropped_samples, dropped);
    assert_eq!(health.resampled, resampled);
    assert_eq!(clean["residual"]["quality"], "ok", "{clean}");
}
