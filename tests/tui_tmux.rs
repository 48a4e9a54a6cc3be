//! The workbench as a user runs it: the real binary in tmux, keys sent, the screen read.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod tmux_support;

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
