//! Bad profiles, themes and recorded profiles through the real binary: one committed fixture per
//! class of defect (tests/fixtures/profiles/, tests/fixtures/themes/), each refused with exit 2
//! and an error naming the file, the line (the one marked `# <- `) and the key, before any rig
//! is opened; nothing panics, hangs or prints raw control characters.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

use std::path::Path;
use std::process::{Command, Output};

use assert_cmd::cargo::CommandCargoExt;

const PROFILES: &str = "tests/fixtures/profiles";
const THEMES: &str = "tests/fixtures/themes";

fn quell(args: &[&str]) -> Output {
    Command::cargo_bin("quell")
        .unwrap()
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

/// The line of a fixture that its error must name.
fn marked_line(path: &str) -> usize {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).unwrap();
    let lines: Vec<usize> = text
        .lines()
        .enumerate()
        .filter(|(_, l)| l.contains("# <- "))
        .map(|(n, _)| n + 1)
        .collect();
    assert_eq!(lines.len(), 1, "{path}: one line marked '# <- '");
    lines[0]
}

/// Exit 2, nothing on stdout, and one `error: FILE:LINE: …` line naming `key` and saying
/// `message`, with no control character.
fn assert_refused(out: &Output, path: &str, key: &str, message: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{path}: {stderr}");
    assert!(out.stdout.is_empty(), "{path}: stdout {:?}", out.stdout);
    let line = marked_line(path);
    let head = format!("error: {path}:{line}: ");
    assert!(
        stderr.starts_with(&head),
        "{path}: want {head}…, got {stderr}"
    );
    assert!(stderr.contains(key), "{path}: want {key}: {stderr}");
    assert!(stderr.contains(message), "{path}: want {message}: {stderr}");
    assert!(
        !stderr.trim_end().chars().any(char::is_control),
        "{path}: {stderr:?}"
    );
    assert!(stderr.len() < 600, "{path}: {} bytes", stderr.len());
}

/// (fixture, key as shown, what the message must say)
const BAD_PROFILES: [(&str, &str, &str); 14] = [
    (
        "rate-huge",
        "key 'control.rate_hz'",
        "1e9 Hz is outside 1..=2000 Hz",
    ),
    (
        "rate-tiny",
        "key 'control.rate_hz'",
        "1e-6 Hz is outside 1..=2000 Hz",
    ),
    (
        "window-huge",
        "key 'analysis.window_s'",
        "1e9 s is outside 0.25..=120 s",
    ),
    (
        "modes-huge",
        "key 'analysis.modes'",
        "1000000000 modes is outside 1..=8 modes",
    ),
    (
        "min-step-huge",
        "key 'sim.min_step_hz'",
        "1e12 Hz is outside 100..=100000 Hz",
    ),
    (
        "stiffness-extreme",
        "key 'sim.stiffness_nm_per_rad'",
        "1e300 N·m/rad is outside 0.001..=100000 N·m/rad",
    ),
    (
        "arm-too-stiff-for-step",
        "key 'sim.min_step_hz'",
        "1000 Hz is too slow for this arm",
    ),
    (
        "arm-sags",
        "key 'sim.stiffness_nm_per_rad'",
        "lets the arm sag",
    ),
    (
        "band-three-values",
        "key 'analysis.band_hz'",
        "invalid length 3, expected exactly 2 values",
    ),
    (
        "control-missing-rate",
        "[control] is missing key 'rate_hz'",
        "missing key",
    ),
    (
        "watchdog-trips",
        "key 'rig.watchdog_ms'",
        "100 ms is less than 3 control ticks (500 ms each at control.rate_hz = 2 Hz)",
    ),
    (
        "name-escape",
        "key 'name'",
        "'\\x1b[2J\\x1b]0;owned\\x07' must be 1..=64 printable characters",
    ),
    (
        "value-long",
        "key 'control.rate_hz'",
        "… (19920 bytes more)\", expected f64",
    ),
    (
        "grid-huge",
        "key 'survey.grid_deg'",
        "axis 1 has 33 angles, not 1..=32",
    ),
];

#[test]
fn every_bad_profile_is_refused_by_move_and_sim_modes() {
    for (name, key, message) in BAD_PROFILES {
        let path = format!("{PROFILES}/{name}.toml");
        let out = quell(&["--profile", &path, "move", "--to", "10,10"]);
        assert_refused(&out, &path, key, message);
        let out = quell(&["--profile", &path, "sim", "modes", "--at", "45,60"]);
        assert_refused(&out, &path, key, message);
    }
    // The directory holds more bad profiles than this table: tests/bad_inputs.rs runs every
    // one (this table's too) from its manifest, bad.toml, and fails on a file it does not list.
}

#[test]
fn every_bad_profile_is_refused_by_profile_load_too() {
    for (name, key, message) in BAD_PROFILES {
        let path = format!("{PROFILES}/{name}.toml");
        let full = Path::new(env!("CARGO_MANIFEST_DIR")).join(&path);
        let e = quell::profile::Profile::load(&full)
            .unwrap_err()
            .to_string();
        let head = format!("{}:{}: ", full.display(), marked_line(&path));
        assert!(e.starts_with(&head), "{e}");
        assert!(e.contains(key) && e.contains(message), "{e}");
    }
}

#[test]
fn a_device_a_binary_file_or_a_huge_file_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let nul = dir.path().join("nul.toml");
    std::fs::write(&nul, vec![0u8; 4 << 20]).unwrap();
    let nul = nul.display().to_string();
    for (path, message) in [
        ("/dev/zero", "not a regular file (a device)"),
        (nul.as_str(), "larger than 1 MiB (is it the right file?)"),
    ] {
        let out = quell(&["--profile", path, "move", "--to", "10,10"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert_eq!(
            stderr.trim_end(),
            format!("error: cannot read profile {path}: {message}")
        );
    }
    let small = dir.path().join("small.toml");
    std::fs::write(&small, b"name = \"sim\"\0\n").unwrap();
    let out = quell(&[
        "--profile",
        small.to_str().unwrap(),
        "sim",
        "modes",
        "--at",
        "0,0",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("a binary file, not text (a NUL byte at offset 12)"),
        "{stderr}"
    );
}

/// A recording carries its profile's text: built here through the public Recorder API (the
/// recording format is changing), with `analysis.modes = 1e9`.
#[test]
fn a_recordings_bad_profile_is_refused_with_the_recordings_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad-profile.mcap");
    let toml = quell::profile::BUILTIN_SIM.replacen("modes = 2", "modes = 1000000000", 1);
    let recorder = quell::recording::Recorder::create(&path, "sim", &toml, 200.0).unwrap();
    recorder.finish().unwrap();
    let file = path.display().to_string();
    let line = toml.lines().position(|l| l.starts_with("modes =")).unwrap() + 1;
    let head = format!("error: {file} (profile 'sim'):{line}: key 'analysis.modes': ");
    for args in [
        vec!["analyze", file.as_str()],
        vec!["survey", "--from-recording", file.as_str()],
    ] {
        let out = quell(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.starts_with(&head), "{args:?}: {stderr}");
        assert!(stderr.contains("outside 1..=8 modes"), "{stderr}");
    }
    // --replay opens the workbench, which needs a terminal: `script` gives it one.
    if let Some(out) = in_a_terminal(&format!("--replay {file}")) {
        assert_eq!(out.status.code(), Some(2), "{out:?}");
        let shown = String::from_utf8_lossy(&out.stdout);
        assert!(shown.contains(&head), "{shown}");
    }
}

/// `quell ARGS` on a pseudo-terminal under `script` (util-linux), bounded by `timeout`: its
/// exit status and what it showed; `None` when `script` is missing (not on CI).
fn in_a_terminal(args: &str) -> Option<Output> {
    if Command::new("script").arg("--version").output().is_err() {
        assert!(
            std::env::var_os("CI").is_none(),
            "script (util-linux) is missing on CI"
        );
        eprintln!("skipped: script is not installed");
        return None;
    }
    let quell = env!("CARGO_BIN_EXE_quell");
    let out = Command::new("timeout")
        .args([
            "60",
            "script",
            "-qec",
            &format!("{quell} {args}"),
            "/dev/null",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert_ne!(out.status.code(), Some(124), "timed out: {out:?}");
    Some(out)
}

/// (fixture, key as shown, what the message must say)
const BAD_THEMES: [(&str, &str, &str); 5] = [
    (
        "colour-bad",
        "key 'colors.accent'",
        "'#5fafe' is not a colour",
    ),
    (
        "colour-escape",
        "key 'colors.accent'",
        "'\\x1b[31m' is not a colour",
    ),
    (
        "colour-missing",
        "[colors] is missing key 'error'",
        "missing key",
    ),
    (
        "heat-too-many",
        "key 'colors.heat'",
        "needs 1..=64 colours, got 65",
    ),
    (
        "field-unknown",
        "key 'colors.sparkle'",
        "unknown field `sparkle`",
    ),
];

#[test]
fn every_bad_theme_is_refused_before_the_workbench_starts() {
    // More bad themes lie beside these: tests/bad_inputs.rs runs them all from bad.toml.
    for (name, key, message) in BAD_THEMES {
        let path = format!("{THEMES}/{name}.toml");
        let full = Path::new(env!("CARGO_MANIFEST_DIR")).join(&path);
        let e = quell::workbench::theme::Theme::resolve(
            Some(full.to_str().unwrap()),
            quell::workbench::theme::Palette::Ansi16,
        )
        .unwrap_err()
        .to_string();
        let head = format!("{}:{}: ", full.display(), marked_line(&path));
        assert!(
            e.starts_with(&head) && e.contains(key) && e.contains(message),
            "{e}"
        );
        let Some(out) = in_a_terminal(&format!("--theme {path}")) else {
            continue;
        };
        let shown = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(2), "{path}: {shown}");
        let want = format!("error: {path}:{}: ", marked_line(&path));
        assert!(
            shown.starts_with(&want),
            "{path}: want {want}, got {shown:?}"
        );
        assert!(shown.contains(key) && shown.contains(message), "{shown}");
        assert!(!shown.trim_end().chars().any(char::is_control), "{shown:?}");
    }
    let out = in_a_terminal("--theme /dev/zero");
    if let Some(out) = out {
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stdout).contains("not a regular file (a device)"));
    }
}
