//! The method's inputs are bounded (issue 11): every out-of-bounds quantity, bad map and bad
//! CSV, run through the binary as a user runs it, exits 2 with an error naming the file and
//! line (and key, for maps) or the flag and its bound; no abort (101/134), no hang, and a
//! refused `quell move` or `quell survey` fails before the rig is opened, so nothing moves:
//! `--record` shows it, the recording is created when the rig is opened.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use std::path::{Path, PathBuf};
use std::time::Duration;

use assert_cmd::Command;

/// Longest any of these may take: each is refused at once, so this only catches a hang.
const TIMEOUT: Duration = Duration::from_secs(60);

fn fixture(kind: &str, name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(kind)
        .join(name)
        .to_string_lossy()
        .into_owned()
}

fn quell(args: &[&str]) -> Command {
    let mut cmd = Command::cargo_bin("quell").unwrap();
    cmd.args(args).timeout(TIMEOUT);
    cmd
}

/// Runs `args`, expects exit 2 with one `error: …` containing every needle; returns stderr.
fn refused(args: &[&str], needles: &[&str]) -> String {
    let out = quell(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{args:?}: expected exit 2, stderr: {stderr}"
    );
    assert!(stderr.starts_with("error: "), "{args:?}: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{args:?}: expected '{needle}' in: {stderr}"
        );
    }
    stderr
}

/// A recording path in a fresh directory, and the directory (kept alive by the caller).
fn record_path() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.mcap");
    (dir, path)
}

/// `quell move` refused: exit 2 with the needles, and the rig never opened.
fn move_refused(args: &[&str], needles: &[&str]) {
    let (_dir, record) = record_path();
    let mut all = vec!["move"];
    all.extend_from_slice(args);
    all.extend_from_slice(&["--record", record.to_str().unwrap()]);
    refused(&all, needles);
    assert!(!record.exists(), "{args:?}: the rig was opened");
}

#[test]
fn shaper_quantities_outside_their_physical_bounds() {
    let frequencies: Vec<String> = (0..25)
        .map(|k| (1.0 + 0.5 * k as f64).to_string())
        .collect();
    let many = frequencies.join(",");
    for (args, needles) in [
        (
            vec!["--freq", "1e-6"],
            vec!["--freq: mode 1", "0.05–500 Hz", "got 1e-6 Hz"],
        ),
        (vec!["--freq", "1e-300"], vec!["got 1e-300 Hz"]),
        (vec!["--freq", "2,9000"], vec!["mode 2", "got 9000 Hz"]),
        (
            vec!["--freq", "2", "--damping", "0.9999999999999999"],
            vec!["damping ratio must be within 0–0.7"],
        ),
        (
            vec!["--freq", "2", "--k0", "0.001"],
            vec!["k0 must be within 0.05–1"],
        ),
        (
            vec!["--freq", &many],
            vec!["25 frequencies", "at most 8 modes"],
        ),
        (
            vec!["--type", "zvd", "--freq", "0.05,0.06"],
            vec!["longer than the 30 s"],
        ),
        (
            vec!["--freq", "2", "--bode", "0:1e308:5"],
            vec!["--bode", "FMAX ≤ 10000 Hz"],
        ),
        (
            vec!["--freq", "2", "--bode", "0:10:1000000"],
            vec!["N ≤ 100000"],
        ),
        (vec!["--freq", "2", "--bode", "nan:10:5"], vec!["--bode"]),
    ] {
        let mut all = vec!["shaper"];
        all.extend(args);
        refused(&all, &needles);
    }
    // The bounds themselves are accepted, and a Bode plot up to 10 kHz has no null.
    let out = quell(&[
        "shaper",
        "--freq",
        "0.05,500",
        "--bode",
        "0:10000:5",
        "--json",
    ])
    .output()
    .unwrap();
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        v["bode"]
            .as_array()
            .unwrap()
            .iter()
            .all(|p| p["f_hz"].is_f64() && p["mag"].is_f64())
    );
}

#[test]
fn a_refused_move_fails_before_the_rig_is_opened() {
    let frequencies: Vec<String> = (0..25)
        .map(|k| (1.0 + 0.5 * k as f64).to_string())
        .collect();
    move_refused(&["--to", "30,30", "--freq", "1e-6"], &["0.05–500 Hz"]);
    move_refused(
        &[
            "--to",
            "30,30",
            "--freq",
            "2",
            "--damping",
            "0.9999999999999999",
        ],
        &["damping ratio"],
    );
    move_refused(
        &["--to", "30,30", "--freq", &frequencies.join(",")],
        &["at most 8 modes"],
    );
    move_refused(
        &["--to", "30,30", "--window", "1e12"],
        &["--window", "at most 120 s", "got 1e12 s"],
    );
    move_refused(&["--to", "30,30", "--window", "0"], &["--window"]);
    move_refused(&["--to", "30,30", "--window", "nan"], &["--window"]);
}

#[test]
fn a_control_rate_of_a_gigahertz_is_refused_not_allocated() {
    // `control.rate_hz = 1e9` with a shaper: the streaming shaper allocated delay/dt samples.
    let dir = tempfile::tempdir().unwrap();
    let sim =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/sim.toml"))
            .unwrap();
    let fast = sim.replacen("rate_hz = 200 ", "rate_hz = 1e9 ", 1);
    assert_ne!(fast, sim, "profiles/sim.toml has no 'rate_hz = 200 '");
    let profile = dir.path().join("fast.toml");
    std::fs::write(&profile, fast).unwrap();
    let profile = profile.to_str().unwrap();
    let (_rec_dir, record) = record_path();
    let out = quell(&[
        "--profile",
        profile,
        "move",
        "--to",
        "30,30",
        "--freq",
        "2",
        "--record",
        record.to_str().unwrap(),
    ])
    .output()
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    // The profile's own bound (rate_hz) or the move's (control rate), whichever is first.
    assert!(
        stderr.contains("rate_hz") || stderr.contains("control rate must be within 1–10000 Hz"),
        "{stderr}"
    );
    assert!(!record.exists(), "the rig was opened");
}

#[test]
fn bad_maps_name_file_line_and_key_and_move_nothing() {
    for (name, line, key, needle) in [
        (
            "axes_40.toml",
            11,
            "map.axes_deg",
            "40 axes; a map has at most 16",
        ),
        (
            "grid_1600.toml",
            11,
            "map.axes_deg",
            "1600 points; at most 1024",
        ),
        (
            "node_1e-6_hz.toml",
            40,
            "nodes.3.modes",
            "frequency must be within 0.05–500 Hz",
        ),
        ("node_1e-300_hz.toml", 40, "nodes.3.modes", "got 1e-300 Hz"),
        (
            "damping_almost_1.toml",
            22,
            "nodes.1.modes",
            "damping ratio must be within 0–0.7",
        ),
        ("modes_25.toml", 8, "map.modes", "must be 1 to 8"),
        ("window_1e12.toml", 10, "map.window_s", "at most 120 s"),
        ("syntax.toml", 20, "nodes.0.modes.0.snr_db", ""),
    ] {
        let path = fixture("maps", name);
        let located = format!("{path}:{line}: key '{key}': ");
        move_refused(&["--to", "45,45", "--map", &path], &[&located, needle]);
    }
    // The good map they are made from moves the arm.
    let good = fixture("maps", "good.toml");
    let out = quell(&["move", "--to", "45,45", "--map", &good, "--window", "1"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
}

#[test]
fn a_map_extrapolated_below_zero_hertz_is_an_error_not_a_step() {
    let path = fixture("maps", "extrapolates_below_zero.toml");
    move_refused(
        &["--to", "90,45", "--map", &path, "--allow-outside-map"],
        &[
            &path,
            "mode 1: frequency must be within 0.05–500 Hz",
            "got -7 Hz",
        ],
    );
}

#[test]
fn endless_devices_are_refused_at_once() {
    refused(
        &["move", "--to", "45,45", "--map", "/dev/zero"],
        &["/dev/zero", "not a regular file (a device)"],
    );
    refused(&["analyze", "/dev/zero"], &["/dev/zero:1: a NUL byte"]);
}

#[test]
fn bad_csvs_name_file_and_line() {
    for (name, line, needle) in [
        (
            "far_timestamp.csv",
            1002,
            "time 49000 s is 48999.001 s after",
        ),
        ("long_line.csv", 3, "line longer than 4096 bytes"),
        ("binary.csv", 2, "a NUL byte"),
        ("bad_number.csv", 4, "'two' is not a finite number"),
    ] {
        let path = fixture("csv", name);
        refused(&["analyze", &path], &[&format!("{path}:{line}: "), needle]);
    }
}

#[test]
fn analysis_settings_beyond_their_bounds() {
    let path = fixture("csv", "bom.csv");
    refused(
        &["analyze", &path, "--modes", "1000000"],
        &["--modes", "1000000 modes asked for; 1 to 8"],
    );
    refused(
        &["analyze", &path, "--band", "1e-6:20"],
        &["--band", "from at least 0.05 Hz"],
    );
}

#[test]
fn a_stuck_accelerometer_is_named_not_analysed_into_modes() {
    let path = fixture("csv", "stuck.csv");
    refused(
        &["analyze", &path],
        &[&path, "constant on every axis", "stuck sensor?"],
    );
    refused(
        &["analyze", &path, "--axis", "z"],
        &["axis z is constant", "stuck sensor?"],
    );
}

#[test]
fn a_byte_order_mark_and_a_pipe_lose_nothing() {
    let bom = fixture("csv", "bom.csv");
    let analyse = |args: &[&str], stdin: Option<Vec<u8>>| {
        let mut cmd = quell(args);
        if let Some(bytes) = stdin {
            cmd.write_stdin(bytes);
        }
        let out = cmd.output().unwrap();
        assert!(out.status.success(), "{args:?}: {out:?}");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["windows"][0].clone()
    };
    let from_file = analyse(&["analyze", &bom, "--json"], None);
    assert_eq!(from_file["samples"], 1500);
    let f = from_file["modes"][0]["freq_hz"].as_f64().unwrap();
    assert!((f - 1.9).abs() < 0.01, "{f}");
    // Through a pipe: the format sniff used to swallow its first 8 bytes (the header's).
    let bytes = std::fs::read(&bom).unwrap();
    let from_pipe = analyse(&["analyze", "/dev/stdin", "--json"], Some(bytes));
    assert_eq!(from_pipe["samples"], 1500);
    assert_eq!(from_pipe["modes"], from_file["modes"]);
}

#[test]
fn a_survey_grid_beyond_its_bounds_is_refused_before_the_rig_is_opened() {
    let axis: Vec<String> = (0..1000)
        .map(|k| format!("{:.1}", k as f64 * 0.1))
        .collect();
    let axis = axis.join(",");
    let big = format!("{axis};{axis}");
    let dense: Vec<String> = (0..65).map(|k| k.to_string()).collect();
    let dense = format!("{};0,90", dense.join(","));
    let wide: Vec<String> = (0..40).map(|k| k.to_string()).collect();
    let wide = format!("{0};{0}", wide.join(","));
    for (grid, needle) in [
        (big.as_str(), "axis 1 has 1000 angles; 1 to 64"),
        (dense.as_str(), "axis 1 has 65 angles"),
        (wide.as_str(), "1600 nodes, more than the 1024"),
    ] {
        let (_dir, record) = record_path();
        refused(
            &[
                "survey",
                "--grid",
                grid,
                "--record",
                record.to_str().unwrap(),
            ],
            &["survey grid: ", needle],
        );
        assert!(!record.exists(), "the rig was opened");
    }
}

#[test]
fn a_recorded_survey_of_40_axes_is_refused_before_its_grid_is_built() {
    use quell::recording::{RecordEvent, Recorder};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("forty.mcap");
    let sim =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/sim.toml"))
            .unwrap();
    let mut recorder = Recorder::create(&path, "sim", &sim, 200.0).unwrap();
    let samples: Vec<quell::rig::Sample> = (0..400)
        .map(|n| quell::rig::Sample {
            t: n as f64 / 200.0,
            accel: [0.0, 0.0, 9.8 + 0.01 * (n as f64 * 0.7).sin()],
            joints: vec![0.0; 2],
            commanded: vec![0.0; 2],
            tip: None,
        })
        .collect();
    recorder.samples(&samples).unwrap();
    // 4⁴⁰ points: the product overflowed (exit 101) when the recording's windows were listed.
    let grid = vec![vec![0.0, 1.0, 2.0, 3.0]; 40];
    recorder
        .event(
            &RecordEvent::SurveyStart {
                t: 0.0,
                grid_deg: grid,
            },
            0.0,
        )
        .unwrap();
    recorder
        .event(
            &RecordEvent::SurveyNode {
                t: 2.0,
                pose_deg: vec![0.0; 40],
                modes: vec![],
                window_s: [0.0, 2.0],
            },
            2.0,
        )
        .unwrap();
    recorder.finish().unwrap();
    let path = path.to_str().unwrap();
    refused(
        &["survey", "--from-recording", path],
        &[path, "the grid has 40 axes, the rig 2 joints"],
    );
    // Analysing it is fine: its one window is a window like any other.
    let out = quell(&["analyze", path, "--json"]).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["windows"].as_array().unwrap().len(), 1, "{v}");
}
