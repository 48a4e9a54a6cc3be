//! The survey on the whole hardware path (`quell emulate --sim --imu-link`, the bench-sim
//! profile): it says how long it will take before it starts and what each node waits for, a
//! node takes no more than a couple of times the simulator's (which starts every step from
//! rest), its modes are the simulator's, and a stuck IMU is warned about.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use std::path::Path;
use std::time::Duration;

use assert_cmd::Command;
use hardware_support::{Emulator, QUELL, lock, patient};
use serde_json::Value;

/// `survey --grid GRID --json --out OUT` run by `command`: its report and its stderr.
fn survey(mut command: Command, grid: &str, out: &Path, limit: Duration) -> (Value, String) {
    let run = command
        .args(["survey", "--grid", grid, "--json", "--out"])
        .arg(out)
        .timeout(limit)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(run.status.success(), "{stderr}");
    (serde_json::from_slice(&run.stdout).unwrap(), stderr)
}

fn survey_on(emu: &Emulator, grid: &str) -> (Value, String) {
    let profile = emu.bench_sim(patient);
    let command = emu.quell(profile.to_str().unwrap(), &[]);
    survey(
        command,
        grid,
        &emu.path("map.toml"),
        Duration::from_secs(180),
    )
}

fn sim_survey(grid: &str) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map.toml");
    survey(Command::new(QUELL), grid, &out, Duration::from_secs(60)).0
}

#[test]
fn a_hardware_survey_tells_its_duration_first_and_each_nodes_wait_and_is_near_the_simulators_pace()
{
    let _bus = lock();
    let emu = Emulator::coupled(&[]);
    let grid = "30;0,30,60";
    let (report, stderr) = survey_on(&emu, grid);
    let lines: Vec<&str> = stderr.lines().collect();
    // The estimate comes before anything else the survey says, and names every part of a node.
    let expected = lines
        .iter()
        .position(|l| l.starts_with("survey: expected: 3 nodes, about "))
        .unwrap_or_else(|| panic!("no estimate: {stderr}"));
    let first_node = lines
        .iter()
        .position(|l| l.starts_with("survey: at node 1/3") || l.starts_with("survey: node 1/3"))
        .unwrap();
    assert!(expected < first_node, "{stderr}");
    let parts = lines[expected + 1];
    for part in [
        "shaped move",
        "read quiet",
        "step",
        "residual window",
        "ringing",
    ] {
        assert!(parts.contains(part), "{part}: {parts}");
    }
    // Each node says what it waits for, pose first, within 80 columns.
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("survey: at node 2/3 (30°, 30°): ")),
        "{stderr}"
    );
    assert!(
        lines.iter().any(|l| l.contains("arm ringing, IMU ")),
        "the first settle waits for the ringing its approach leaves: {stderr}"
    );
    for l in lines.iter().filter(|l| l.starts_with("survey: at node")) {
        assert!(
            l.chars().count() <= 80,
            "{} columns: {l}",
            l.chars().count()
        );
    }
    // Rig seconds a node: after the first (which settles from wherever the arm stood), within
    // twice the simulator's; all of them, well within three times. (Before the survey stopped
    // its ringing with a counter-step and shaped moves between nodes, a node took 54 s here, the
    // simulator 8.6.)
    let sim = sim_survey(grid);
    let sim_per_node = sim["s_per_node"].as_f64().unwrap();
    let node_s: Vec<f64> = report["node_s"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(node_s.len(), 3, "{report}");
    let later = (node_s[1] + node_s[2]) / 2.0;
    assert!(
        later <= 2.0 * sim_per_node,
        "{node_s:?} s a node against the simulator's {sim_per_node}"
    );
    let mean = report["s_per_node"].as_f64().unwrap();
    assert!(mean <= 3.0 * sim_per_node, "{mean} against {sim_per_node}");
    // The modes are the simulator's: frequencies within 0.3 %, damping within 5 %.
    for (hw, sim) in report["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(sim["nodes"].as_array().unwrap())
    {
        for (h, s) in hw["modes"]
            .as_array()
            .unwrap()
            .iter()
            .zip(sim["modes"].as_array().unwrap())
        {
            let ratio = |k: &str| h[k].as_f64().unwrap() / s[k].as_f64().unwrap();
            assert!((ratio("freq_hz") - 1.0).abs() < 0.003, "{h} vs {s}");
            assert!((ratio("damping") - 1.0).abs() < 0.05, "{h} vs {s}");
        }
    }
}

/// A 1 s move on the emulator's bench-sim: whether it succeeded, and its stderr.
fn small_move(emu: &Emulator) -> (bool, String) {
    let profile = emu.bench_sim(patient);
    let run = emu
        .quell(
            profile.to_str().unwrap(),
            &["move", "--to", "10,10", "--window", "1", "--json"],
        )
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    (run.status.success(), stderr)
}

#[test]
fn a_stuck_imu_is_warned_about() {
    let _bus = lock();
    let emu = Emulator::coupled(&["--imu-stuck", "0.5"]);
    let (_, stderr) = small_move(&emu);
    let warning = stderr
        .lines()
        .find(|l| l.starts_with("warning: ") && l.contains("stuck sensor"))
        .unwrap_or_else(|| panic!("no warning: {stderr}"));
    assert!(warning.contains("every axis has read exactly"), "{warning}");
    // Once, not once a tick.
    assert_eq!(stderr.matches("stuck sensor").count(), 1, "{stderr}");
    // A healthy bridge is not suspected.
    let emu = Emulator::coupled(&[]);
    let (ok, stderr) = small_move(&emu);
    assert!(ok, "{stderr}");
    assert!(!stderr.contains("stuck"), "{stderr}");
}
