//! Progress of the long headless jobs, through the binary: one stderr line per phase of a
//! move, per refinement trial and per experiment step; stdout stays the report (one JSON
//! document with `--json`); `--quiet` silences progress.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use assert_cmd::Command;
use serde_json::Value;

fn quell() -> Command {
    let mut c = Command::cargo_bin("quell").unwrap();
    c.timeout(std::time::Duration::from_secs(300));
    c
}

fn stderr(out: &assert_cmd::assert::Assert) -> String {
    String::from_utf8_lossy(&out.get_output().stderr).into_owned()
}

/// The phases of a move, in the order a move goes through them.
const PHASES: [&str; 5] = [
    "move: settling at the start pose (",
    "move: streaming the step: ",
    "move: waiting for arrival (",
    "move: measuring the residual window: ",
    "move: done (",
];

/// The lines of `stderr` that start with `prefix`, in order.
fn lines_with<'a>(stderr: &'a str, prefix: &str) -> Vec<&'a str> {
    stderr.lines().filter(|l| l.starts_with(prefix)).collect()
}

/// Each phase exactly once, in order, each line ending in its elapsed time.
fn shows_the_phases_in_order(stderr: &str) {
    let lines = lines_with(stderr, "move: ");
    assert_eq!(lines.len(), PHASES.len(), "{stderr}");
    for (line, phase) in lines.iter().zip(PHASES) {
        assert!(
            line.starts_with(phase),
            "{line:?} is not {phase:?}\n{stderr}"
        );
        assert!(line.ends_with(" s)"), "{line:?}");
    }
}

#[test]
fn a_move_on_the_simulator_tells_its_phases_in_order() {
    let out = quell()
        .args([
            "move", "--to", "30,30", "--freq", "1.8,4.4", "--window", "2",
        ])
        .assert()
        .success();
    shows_the_phases_in_order(&stderr(&out));
    // Stdout is the report alone.
    let stdout = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    assert!(!stdout.contains("settling at"), "{stdout}");
    assert!(stdout.contains("residual over 2.0 s"), "{stdout}");
}

#[test]
fn with_json_stdout_is_one_document_and_progress_stays_on_stderr() {
    let out = quell()
        .args(["move", "--to", "30,30", "--window", "1", "--json"])
        .assert()
        .success();
    let v: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    assert!(v["residual"].is_object(), "{v}");
    shows_the_phases_in_order(&stderr(&out));
}

#[test]
fn quiet_silences_progress_only() {
    let out = quell()
        .args([
            "--quiet", "move", "--to", "30,30", "--window", "1", "--json",
        ])
        .assert()
        .success();
    assert_eq!(stderr(&out), "");
    let _: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    // An error is still told.
    let out = quell()
        .args(["--quiet", "move", "--to", "30,30", "--window", "-1"])
        .assert()
        .code(2);
    assert!(stderr(&out).starts_with("error: "), "{}", stderr(&out));
}

#[test]
fn refine_tells_each_trial_with_its_score_and_the_best_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    let map = map.to_str().unwrap();
    quell()
        .args(["--quiet", "survey", "--grid", "0,90;0,90", "--out", map])
        .assert()
        .success();
    let out = quell()
        .args([
            "refine", "--to", "45,45", "--map", map, "--trials", "3", "--json",
        ])
        .assert()
        .success();
    let v: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let stderr = stderr(&out);
    let trials = lines_with(&stderr, "refine: trial ");
    assert_eq!(trials.len(), 3, "{stderr}");
    let mut best_so_far = f64::INFINITY;
    for (k, line) in trials.iter().enumerate() {
        assert!(
            line.starts_with(&format!("refine: trial {}/3: IMU score ", k + 1)),
            "{line}"
        );
        // `… IMU score S mm, best B mm (t s)`: B is the least score so far.
        let number = |after: &str| -> f64 {
            let rest = &line[line.find(after).unwrap() + after.len()..];
            rest.split(' ').next().unwrap().parse().unwrap()
        };
        best_so_far = best_so_far.min(number("IMU score "));
        assert!((number("best ") - best_so_far).abs() < 0.006, "{line}");
    }
    // The report's best is the best trial's.
    let after = v["score_after_mm"].as_f64().unwrap();
    assert!(
        (after - best_so_far).abs() < 0.006,
        "{after} vs {best_so_far}"
    );
    // No move phases in refine: one line per trial, not four per move.
    assert!(lines_with(&stderr, "move: ").is_empty(), "{stderr}");
}

#[test]
fn the_experiment_tells_its_steps() {
    let out = quell().args(["experiment", "--json"]).assert().success();
    let _: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    let stderr = stderr(&out);
    // The survey first, node by node, then a raw and a shaped move to each pose, in order.
    let survey = lines_with(&stderr, "survey: node ");
    assert_eq!(survey.len(), 16, "{stderr}");
    let steps: Vec<String> = lines_with(&stderr, "experiment: ")
        .iter()
        .map(|l| l[..l.rfind(" (").unwrap()].to_string())
        .collect();
    let expected: Vec<String> = ["A", "B", "C"]
        .iter()
        .flat_map(|p| {
            [
                format!("experiment: raw move to {p}"),
                format!("experiment: zvd move to {p}"),
            ]
        })
        .collect();
    assert_eq!(steps, expected, "{stderr}");
    let last_node = stderr.rfind("survey: node ").unwrap();
    assert!(last_node < stderr.find("experiment: ").unwrap(), "{stderr}");
    let quiet = quell()
        .args(["--quiet", "experiment", "--json"])
        .assert()
        .success();
    assert_eq!(
        String::from_utf8_lossy(&quiet.get_output().stderr),
        "",
        "the survey's node lines are progress too"
    );
}

#[test]
fn a_move_on_the_emulated_bench_tells_its_phases_in_order() {
    let _serial = hardware_support::lock();
    let emu = hardware_support::Emulator::start(&[]);
    let out = emu
        .quell(
            "bench",
            &["move", "--to", "30,20", "--window", "1", "--json"],
        )
        .assert()
        .success();
    let _: Value = serde_json::from_slice(&out.get_output().stdout).unwrap();
    shows_the_phases_in_order(&stderr(&out));
}
