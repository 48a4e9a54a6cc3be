//! The workbench as a user runs it: the real binary in tmux, keys sent, the screen read.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod tmux_support;
mod zvd_support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use tmux_support::{screen, start_session, tmux, wait_for};

#[test]
fn a_shaped_move_to_pose_a_then_help_then_quit() {
    if Command::new("tmux").arg("-V").output().is_err() {
        assert!(
            std::env::var_os("CI").is_none(),
            "tmux is missing on CI: .ci/run installs it"
        );
        eprintln!("skipped: tmux is not installed");
        return;
    }
    let quell = env!("CARGO_BIN_EXE_quell");
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    let survey = Command::new(quell)
        .args(["survey", "--grid", "0,45,90;0,45,90", "--out"])
        .arg(&map)
        .output()
        .unwrap();
    assert!(survey.status.success());
    let exit_file = dir.path().join("exit");
    let session = format!("quell-e2e-{}", std::process::id());
    let script = format!(
        "XDG_DATA_HOME={}/data {quell} --map {} ; echo $? > {}; sleep 30",
        dir.path().display(),
        map.display(),
        exit_file.display()
    );
    start_session(&session, &script);
    let result = std::panic::catch_unwind(|| {
        let first = wait_for(&session, "Jog", 15);
        assert!(
            first.contains("IMU") && first.contains("Spectrum") && first.contains("Map"),
            "{first}"
        );
        tmux(&["send-keys", "-t", &session, "a"]);
        wait_for(&session, "pose A", 5);
        tmux(&["send-keys", "-t", &session, "Enter"]);
        let done = wait_for(&session, "shaped move to (45°, 45°): residual", 30);
        assert!(done.contains("mode 1"), "{done}");
        tmux(&["send-keys", "-t", &session, "?"]);
        wait_for(&session, "Help: keys", 5);
        tmux(&["send-keys", "-t", &session, "Escape"]);
        tmux(&["send-keys", "-t", &session, "q"]);
        let start = Instant::now();
        while !Path::new(&exit_file).exists() {
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "quell did not exit"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(std::fs::read_to_string(&exit_file).unwrap().trim(), "0");
        // The terminal is restored: the workbench's frame is gone from the main screen.
        let after = screen(&session);
        assert!(
            !after.contains("Help: keys") && !after.contains("┌[Jog]"),
            "{after}"
        );
    });
    tmux(&["kill-session", "-t", &session]);
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}

#[test]
fn a_bundled_survey_replays_into_the_map_and_moves_are_refused() {
    if Command::new("tmux").arg("-V").output().is_err() {
        assert!(std::env::var_os("CI").is_none(), "tmux is missing on CI");
        eprintln!("skipped: tmux is not installed");
        return;
    }
    let quell = env!("CARGO_BIN_EXE_quell");
    let recording = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/survey-3x3.mcap");
    let session = format!("quell-replay-{}", std::process::id());
    let data = tempfile::tempdir().unwrap();
    let script = format!(
        "XDG_DATA_HOME={} {quell} --replay {recording}; sleep 30",
        data.path().display()
    );
    start_session(&session, &script);
    let result = std::panic::catch_unwind(|| {
        let first = wait_for(&session, "moves are not sent anywhere", 15);
        assert!(first.contains("▶ replay"), "{first}");
        // Fastest playback: the survey's nine nodes, then its map.
        for _ in 0..6 {
            tmux(&["send-keys", "-t", &session, ">"]);
        }
        wait_for(&session, "max", 5);
        let done = wait_for(&session, "■ replay", 30);
        assert!(!done.contains("no map yet"), "the survey's map: {done}");
        assert!(done.contains("impulses at"), "a chain from it: {done}");
        tmux(&["send-keys", "-t", &session, "Enter"]);
        wait_for(&session, "error: replay: moves are not sent anywhere", 5);
        // A replay never saves over the kept map unasked: its survey's map is unsaved, and q
        // asks; Esc stays, y saves to the profile's map file and quits.
        tmux(&["send-keys", "-t", &session, "q"]);
        wait_for(&session, "the map has unsaved changes", 5);
        tmux(&["send-keys", "-t", &session, "Escape"]);
        wait_for(&session, "quit cancelled", 5);
        tmux(&["send-keys", "-t", &session, "q"]);
        wait_for(&session, "the map has unsaved changes", 5);
        tmux(&["send-keys", "-t", &session, "y"]);
        let kept = data.path().join("quell/maps");
        let start = Instant::now();
        while std::fs::read_dir(&kept).map_or(0, |d| d.count()) == 0 {
            assert!(start.elapsed() < Duration::from_secs(10), "nothing saved");
            std::thread::sleep(Duration::from_millis(100));
        }
    });
    tmux(&["kill-session", "-t", &session]);
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}

/// Clicks the left button at 0-based (`column`, `row`) of the session's pane, as a terminal
/// reports it in SGR mouse mode.
fn click(session: &str, column: usize, row: usize) {
    let (x, y) = (column + 1, row + 1);
    tmux(&[
        "send-keys",
        "-t",
        session,
        "-l",
        &format!("\x1b[<0;{x};{y}M\x1b[<0;{x};{y}m"),
    ]);
}

#[test]
fn a_survey_fills_the_map_a_measure_fills_the_history_and_help_and_the_mouse_work() {
    if !tmux_support::have_tmux() {
        return;
    }
    let quell = env!("CARGO_BIN_EXE_quell");
    let dir = tempfile::tempdir().unwrap();
    // The simulated arm with a 2 × 2 survey, so that the whole survey takes seconds.
    let sim =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/profiles/sim.toml")).unwrap();
    let grid = "grid_deg = [[0.0, 30.0, 60.0, 90.0], [0.0, 30.0, 60.0, 90.0]]";
    assert!(sim.contains(grid));
    let profile = dir.path().join("small.toml");
    std::fs::write(
        &profile,
        sim.replace(grid, "grid_deg = [[0.0, 90.0], [0.0, 90.0]]")
            .replace("name = \"sim\"", "name = \"small\""),
    )
    .unwrap();
    let session = format!("quell-tuner-{}", std::process::id());
    let script = format!(
        "XDG_DATA_HOME={}/data {quell} --profile {} ; sleep 30",
        dir.path().display(),
        profile.display()
    );
    start_session(&session, &script);
    let result = std::panic::catch_unwind(|| {
        wait_for(&session, "Jog", 15);
        tmux(&["send-keys", "-t", &session, "S"]);
        // Part way: the measured nodes' cells are coloured, the others still to measure.
        let part = wait_for(&session, "survey 2/4", 60);
        let map_rows: Vec<&str> = part.lines().skip(24).collect();
        let cells = |rows: &[&str]| {
            rows.iter()
                .map(|l| l.matches('▀').count() + l.matches('▄').count())
                .sum::<usize>()
        };
        assert!(cells(&map_rows) > 0, "{part}");
        // (The legend names the mark too: only the plot's rows count.)
        let unmeasured = |rows: &[&str]| {
            rows.iter()
                .any(|l| l.contains('○') && !l.contains("to measure"))
        };
        assert!(unmeasured(&map_rows), "nodes still to measure: {part}");
        let done = wait_for(&session, "survey done", 60);
        let map_rows: Vec<&str> = done.lines().skip(24).collect();
        assert!(!unmeasured(&map_rows), "{done}");
        assert!(
            cells(&map_rows) > cells(&part.lines().skip(24).collect::<Vec<_>>()),
            "{done}"
        );
        // Measure at A: the history shows the raw and the shaped move, the reduction, and
        // the spectrum the shaped window over the raw one.
        tmux(&["send-keys", "-t", &session, "a"]);
        wait_for(&session, "pose A", 5);
        tmux(&["send-keys", "-t", &session, "m"]);
        let measured = wait_for(&session, "reduction at this target", 90);
        let history: Vec<&str> = measured.lines().filter(|l| l.contains("45° 45°")).collect();
        assert!(history.iter().any(|l| l.contains(" raw ")), "{measured}");
        assert!(
            history
                .iter()
                .any(|l| l.contains(" zvd ") && l.contains('%')),
            "{measured}"
        );
        assert!(
            measured.contains("Spectrum (shaped over raw, |H|, dB)"),
            "{measured}"
        );
        // A click on the map's top-right node selects it.
        let rows: Vec<&str> = measured.lines().collect();
        let (row, line) = rows
            .iter()
            .enumerate()
            .find(|(_, l)| l.contains("  90° +"))
            .unwrap();
        let col = line
            .chars()
            .enumerate()
            .filter(|c| c.1 == '+')
            .nth(1)
            .unwrap()
            .0;
        click(&session, col, row);
        wait_for(&session, "node (90°, 90°): ", 5);
        // At 80 × 24 the help scrolls.
        tmux(&["resize-window", "-t", &session, "-x", "80", "-y", "24"]);
        tmux(&["send-keys", "-t", &session, "?"]);
        wait_for(&session, "lines 1–20 of", 5);
        tmux(&["send-keys", "-t", &session, "PageDown"]);
        wait_for(&session, "lines 21–40 of", 5);
        tmux(&["send-keys", "-t", &session, "Escape"]);
        tmux(&["send-keys", "-t", &session, "q"]);
    });
    tmux(&["kill-session", "-t", &session]);
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}

#[test]
fn a_zvd_move_replayed_under_a_zv_profile_is_zvd_in_the_history() {
    if Command::new("tmux").arg("-V").output().is_err() {
        assert!(std::env::var_os("CI").is_none(), "tmux is missing on CI");
        eprintln!("skipped: tmux is not installed");
        return;
    }
    let quell = env!("CARGO_BIN_EXE_quell");
    let dir = tempfile::tempdir().unwrap();
    // The built-in sim profile shapes with ZVD; the replay's profile says ZV.
    let (recording, zv) = zvd_support::zvd_recording_and_zv_profile(dir.path());
    let session = format!("quell-zvd-{}", std::process::id());
    let script = format!(
        "XDG_DATA_HOME={} {quell} --profile {zv} --replay {recording}; sleep 30",
        dir.path().join("data").display()
    );
    start_session(&session, &script);
    let result = std::panic::catch_unwind(|| {
        let done = wait_for(&session, "■ replay", 30);
        // The jog pane shapes with the profile's ZV; the history names the move as it was made.
        assert!(done.contains("shaped (zv)"), "{done}");
        let row = done
            .lines()
            .find(|l| l.contains("45° 45°") && l.contains(" mm "))
            .unwrap_or_else(|| panic!("no history row: {done}"));
        assert!(row.contains(" zvd "), "{row}");
    });
    tmux(&["kill-session", "-t", &session]);
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}
