//! The paper's experiment on the whole hardware path, judged by the IMU alone: `quell emulate
//! --sim --imu-link` (virtual servos moved by the simulated arm, its MPU6050 on a serial
//! bridge) under the bench-sim profile. Each pose's IMU-based reduction must lie within 3
//! points of the built-in simulator's truth-based one, on the same map.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use std::time::Duration;

use assert_cmd::Command;
use hardware_support::{Emulator, QUELL, lock, patient};
use serde_json::Value;

/// How far, in points, the IMU's reduction may lie from the simulator's truth.
const TOLERANCE_PTS: f64 = 3.0;

/// Each row's (name, value of `key`) in an experiment's JSON report.
fn reductions(report: &Value, key: &str) -> Vec<(String, f64)> {
    report["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| {
            let value = r[key].as_f64().unwrap_or_else(|| panic!("{key} in {r}"));
            (r["name"].as_str().unwrap().to_string(), value)
        })
        .collect()
}

fn json_of(out: &std::process::Output, what: &str) -> Value {
    assert!(
        out.status.success(),
        "{what} failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn imu_reductions_on_the_hardware_path_match_the_simulators_truth() {
    let _bus = lock();
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    let map_arg = map.to_string_lossy().into_owned();

    // The built-in simulator (the same arm model as the emulator's): its map, and its
    // truth-based reductions on that map.
    let survey = Command::new(QUELL)
        .args(["survey", "--out", &map_arg])
        .timeout(Duration::from_secs(120))
        .output()
        .unwrap();
    assert!(survey.status.success(), "survey: {survey:?}");
    let truth = Command::new(QUELL)
        .args(["experiment", "--map", &map_arg, "--json"])
        .timeout(Duration::from_secs(120))
        .output()
        .unwrap();
    let truth = reductions(
        &json_of(&truth, "the simulator's experiment"),
        "reduction_pct",
    );

    // The hardware path, in real time.
    let emu = Emulator::coupled(&[]);
    // bench-sim as shipped (its arm's link lengths included), on this run's ports, with a
    // patient status timeout and Bus Watchdog (a late answer is no measuring error). The
    // watchdog itself is tested in hardware_pty and hardware_safety.
    let profile = emu.bench_sim(|text| {
        assert!(text.contains("link_lengths_m"), "bench-sim states its arm");
        patient(text)
    });
    let hardware = emu
        .quell(
            &profile.to_string_lossy(),
            &["experiment", "--map", &map_arg, "--json"],
        )
        .timeout(Duration::from_secs(600))
        .output()
        .unwrap();
    let imu = reductions(
        &json_of(&hardware, "the experiment on the hardware path"),
        "imu_reduction_pct",
    );

    assert_eq!(
        truth.iter().map(|r| &r.0).collect::<Vec<_>>(),
        imu.iter().map(|r| &r.0).collect::<Vec<_>>(),
        "the same poses"
    );
    assert_eq!(truth.len(), 3, "poses A, B, C");
    for ((pose, t), (_, m)) in truth.iter().zip(&imu) {
        println!("pose {pose}: simulator truth {t:.2} %, IMU on the hardware path {m:.2} %");
    }
    for ((pose, t), (_, m)) in truth.iter().zip(&imu) {
        assert!(
            (t - m).abs() <= TOLERANCE_PTS,
            "pose {pose}: the IMU's reduction {m:.2} % is more than {TOLERANCE_PTS} points \
             from the simulator's truth {t:.2} %"
        );
    }
}
