//! The headless commands never lose finished work, and refuse what they cannot keep before the
//! arm moves (issue 11): run through the binary, one test per class.
//!
//! A full disk is a small tmpfs mounted for the test (root only: under CI the tests that need
//! one fail without it, elsewhere they say so and pass); /dev/full is a device, refused as an
//! output before anything runs.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command as StdCommand, Stdio};
use std::time::{Duration, Instant};

use assert_cmd::Command;
use hardware_support::Emulator;
use serde_json::Value;

const QUELL: &str = env!("CARGO_BIN_EXE_quell");
const FIXTURES: &str = "tests/fixtures/cli";

fn quell(dir: &Path) -> Command {
    let mut c = Command::new(QUELL);
    c.current_dir(dir).timeout(Duration::from_secs(120));
    c
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(FIXTURES)
        .join(name)
}

fn stderr_of(out: &assert_cmd::assert::Assert) -> String {
    String::from_utf8_lossy(&out.get_output().stderr).into_owned()
}

fn stdout_json(out: &assert_cmd::assert::Assert) -> Value {
    serde_json::from_slice(&out.get_output().stdout).expect("a JSON report on stdout")
}

/// The files in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A tmpfs of `size` mounted on a fresh directory, unmounted on drop.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    /// `None` (after saying why) where this machine cannot mount one; under CI that fails.
    fn mount(size: &str) -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let ok = StdCommand::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "none"])
            .arg(dir.path())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            assert!(
                std::env::var_os("CI").is_none(),
                "this test needs to mount a tmpfs (run the tests as root)"
            );
            eprintln!("skipped: cannot mount a tmpfs here (not root?)");
            return None;
        }
        Some(Self { dir })
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    /// Fills the filesystem to the last byte.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.path().join("filler")).unwrap();
        let block = vec![0u8; 4096];
        while f.write_all(&block).is_ok() {}
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = StdCommand::new("umount")
            .arg("-l")
            .arg(self.dir.path())
            .status();
    }
}

/// Exit 2, `error: FLAG PATH: …` naming why, and no sign that anything ran.
fn refused(out: &assert_cmd::assert::Assert, needles: &[&str]) {
    let stderr = stderr_of(out);
    assert_eq!(out.get_output().status.code(), Some(2), "{stderr}");
    assert!(stderr.starts_with("error: "), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "expected '{n}' in: {stderr}");
    }
    assert!(
        !stderr.contains("survey: node")
            && !stderr.contains("recording to")
            && !stderr.contains("move: settling"),
        "it ran: {stderr}"
    );
    assert!(out.get_output().stdout.is_empty());
}

#[test]
fn outputs_that_cannot_be_written_are_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("a-dir")).unwrap();
    std::os::unix::fs::symlink(d.join("gone.toml"), d.join("dangling.toml")).unwrap();
    let map = fixture("map.toml");
    let map = map.to_str().unwrap();
    let bad: [(&str, &str); 5] = [
        ("/dev/full", "not a regular file (a device)"),
        ("/dev/null", "not a regular file (a device)"),
        (
            "no-such-dir/map.toml",
            "the directory no-such-dir does not exist",
        ),
        ("a-dir", "is a directory"),
        ("dangling.toml", "it is a symbolic link to"),
    ];
    for (path, why) in bad {
        let commands: [Vec<&str>; 5] = [
            vec!["survey", "--out", path, "--record", "rec.mcap"],
            vec!["survey", "--record", path, "--out", "new.toml"],
            vec!["move", "--to", "10,10", "--record", path],
            vec![
                "experiment",
                "--map",
                map,
                "--save-map",
                path,
                "--record",
                "rec.mcap",
            ],
            vec!["refine", "--to", "45,45", "--map", map, "--out", path],
        ];
        for args in commands {
            let flag = args[args.iter().position(|a| *a == path).unwrap() - 1];
            if flag == "--record" && path == "no-such-dir/map.toml" {
                continue; // the recorder makes its directories: that one is fine
            }
            let out = quell(d).args(&args).assert();
            refused(&out, &[&format!("{flag} {path}: {why}"), "nothing was run"]);
            assert_eq!(
                listing(d),
                ["a-dir", "dangling.toml"],
                "{args:?} created a file"
            );
        }
    }
}

#[test]
fn a_full_filesystem_is_refused_before_anything_runs() {
    let Some(fs) = Tmpfs::mount("256k") else {
        return;
    };
    fs.fill();
    let out_dir = tempfile::tempdir().unwrap();
    let on_full = fs.path().join("s.mcap");
    let out = quell(out_dir.path())
        .args(["survey", "--out", "map.toml", "--record"])
        .arg(&on_full)
        .assert();
    refused(
        &out,
        &["--record", "the filesystem is full", "No space left"],
    );
    assert!(!on_full.exists(), "the recording was created");
    assert!(listing(out_dir.path()).is_empty());
    let out = quell(out_dir.path())
        .args(["move", "--to", "5,5", "--json", "--record"])
        .arg(fs.path().join("m.mcap"))
        .assert();
    refused(&out, &["the filesystem is full"]);
}

#[test]
fn an_unwritable_default_map_place_is_refused_before_the_survey_runs() {
    // No --out: the map goes to $XDG_DATA_HOME/quell/maps, made at the end. Where that cannot
    // be made, the survey would have lost its map: refused first.
    let Some(fs) = Tmpfs::mount("1m") else {
        return;
    };
    let ro = StdCommand::new("mount")
        .args(["-o", "remount,ro"])
        .arg(fs.path())
        .status()
        .unwrap();
    assert!(ro.success());
    let dir = tempfile::tempdir().unwrap();
    let out = quell(dir.path())
        .env("XDG_DATA_HOME", fs.path().join("data"))
        .args(["survey", "--grid", "0,10;0"])
        .assert();
    refused(
        &out,
        &["the map's default file", "Read-only file system", "--out"],
    );
    assert_eq!(listing(dir.path()), Vec::<String>::new());
}

#[test]
fn a_fifo_profile_is_named_not_waited_on_and_huge_angles_are_told() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("rig.toml");
    let made = StdCommand::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    // Opening a FIFO for reading waits for a writer: it must be refused before that.
    let out = quell(dir.path())
        .timeout(Duration::from_secs(10))
        .args(["--profile", "rig.toml", "move", "--to", "1,1"])
        .assert();
    refused(&out, &["rig.toml", "not a regular file (a FIFO)"]);
    // 309 digits: a number, beyond any angle; said so, and not echoed in full.
    let huge = "9".repeat(309);
    let out = quell(dir.path())
        .args(["move", "--to", &format!("{huge},0")])
        .assert();
    refused(
        &out,
        &["… (269 bytes more)' is too large to be an angle in degrees"],
    );
}

#[test]
fn the_slowest_limits_move_slowly_and_slower_ones_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (v, why) in [
        ("1e-300", "--vmax must be within 0.1–3600 °/s, got 1e-300"),
        ("1e-5", "--vmax must be within 0.1–3600 °/s, got 1e-5"),
    ] {
        let out = quell(d)
            .args(["move", "--to", "10,10", "--vmax", v, "--amax", v])
            .assert();
        refused(&out, &[why]);
    }
    // Accepted limits whose move would outlast a goal stream: refused, not streamed.
    let out = quell(d)
        .args(["move", "--to", "90,90", "--vmax", "0.1", "--amax", "0.1"])
        .assert();
    refused(&out, &["the command would last 901 s: at most 600 s"]);
    // The longest stream at 2 kHz (1.17 M goals, 587 s) stays far below 256 MiB.
    let fast = std::fs::read_to_string("profiles/sim.toml")
        .unwrap()
        .replacen("rate_hz = 200 ", "rate_hz = 2000 ", 1);
    std::fs::write(d.join("fast.toml"), fast).unwrap();
    let out = quell(d)
        .args([
            "--profile",
            "fast.toml",
            "move",
            "--to",
            "88,0",
            "--vmax",
            "0.15",
        ])
        .args(["--amax", "1", "--window", "1", "--json"])
        .assert()
        .success();
    let report = stdout_json(&out);
    let lasts = report["motion"]["duration_s"].as_f64().unwrap();
    assert!((580.0..600.0).contains(&lasts), "{report}");
    let peak = report["peak_rss_mib"].as_f64().unwrap();
    assert!(peak < 256.0, "{peak} MiB");
    println!("a {lasts:.0} s move streamed at 2 kHz: peak {peak} MiB");
}

#[test]
fn a_full_stdout_is_told_and_the_map_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let full = || {
        Stdio::from(
            std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .unwrap(),
        )
    };
    let survey = StdCommand::new(QUELL)
        .current_dir(dir.path())
        .args(["survey", "--grid", "0,10;0", "--out", "map.toml", "--json"])
        .stdout(full())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&survey.stderr);
    assert_eq!(survey.status.code(), Some(1), "{stderr}");
    let last = stderr.lines().last().unwrap();
    assert!(
        last.contains("cannot write to stdout: No space left on device")
            && last.contains("the map is in map.toml")
            && !last.contains("report above"),
        "{stderr}"
    );
    assert_eq!(nodes_of(&dir.path().join("map.toml")), (2, 0));
    let moved = StdCommand::new(QUELL)
        .current_dir(dir.path())
        .args(["move", "--to", "10,10", "--window", "1", "--json"])
        .stdout(full())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&moved.stderr);
    assert_eq!(moved.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("the move was made, but its report could not be written"),
        "{stderr}"
    );
}

#[test]
fn no_output_is_written_through_a_symbolic_link() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("victim.txt"), "precious\n").unwrap();
    std::fs::copy(fixture("map.toml"), d.join("map.toml")).unwrap();
    for name in ["out.html", "out.toml", "out.mcap", "out.csv"] {
        std::os::unix::fs::symlink("victim.txt", d.join(name)).unwrap();
    }
    let cases: &[&[&str]] = &[
        &["report", "map.toml", "--out", "out.html"],
        &["report", "--map", "map.toml", "--out", "out.html"],
        &["survey", "--grid", "0,10;0", "--out", "out.toml"],
        &[
            "survey", "--grid", "0,10;0", "--out", "m.toml", "--record", "out.mcap",
        ],
        &[
            "refine", "--to", "45,45", "--map", "map.toml", "--out", "out.toml",
        ],
        &["experiment", "--map", "map.toml", "--save-map", "out.toml"],
        &["move", "--to", "10,10", "--record", "out.mcap"],
    ];
    for args in cases {
        let out = quell(d).args(*args).assert();
        refused(&out, &["is a symbolic link to victim.txt"]);
        assert_eq!(
            std::fs::read_to_string(d.join("victim.txt")).unwrap(),
            "precious\n",
            "{args:?}"
        );
    }
}

#[test]
fn a_read_only_filesystem_is_refused_before_anything_runs() {
    let Some(fs) = Tmpfs::mount("1m") else {
        return;
    };
    std::fs::write(fs.path().join("map.toml"), "old\n").unwrap();
    let ro = StdCommand::new("mount")
        .args(["-o", "remount,ro"])
        .arg(fs.path())
        .status()
        .unwrap();
    assert!(ro.success());
    for flag in ["--out", "--record"] {
        let target = fs.path().join("map.toml");
        let out = quell(fs.path())
            .args(["survey", flag])
            .arg(&target)
            .assert();
        refused(&out, &[flag, "Read-only file system"]);
    }
    assert_eq!(
        std::fs::read_to_string(fs.path().join("map.toml")).unwrap(),
        "old\n"
    );
}

#[test]
fn an_output_that_is_an_input_is_refused_by_identity_not_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::copy(fixture("map.toml"), d.join("map.toml")).unwrap();
    std::fs::copy("recordings/survey-3x3.mcap", d.join("survey.mcap")).unwrap();
    std::fs::copy("profiles/sim.toml", d.join("rig.toml")).unwrap();
    std::os::unix::fs::symlink("map.toml", d.join("link.toml")).unwrap();
    std::fs::hard_link(d.join("map.toml"), d.join("hard.toml")).unwrap();
    std::fs::create_dir(d.join("sub")).unwrap();
    let before = |name: &str| std::fs::read(d.join(name)).unwrap();
    let (map, survey, rig) = (
        before("map.toml"),
        before("survey.mcap"),
        before("rig.toml"),
    );
    let cases: &[(&[&str], &str)] = &[
        (
            &[
                "move", "--to", "10,10", "--map", "map.toml", "--record", "map.toml",
            ],
            "--record map.toml: the same file as --map map.toml",
        ),
        (
            &[
                "move",
                "--to",
                "10,10",
                "--map",
                "map.toml",
                "--record",
                "./map.toml",
            ],
            "the same file as --map",
        ),
        (
            &[
                "move",
                "--to",
                "10,10",
                "--map",
                "map.toml",
                "--record",
                "sub/../map.toml",
            ],
            "the same file as --map",
        ),
        (
            &[
                "move",
                "--to",
                "10,10",
                "--map",
                "map.toml",
                "--record",
                "link.toml",
            ],
            "--record link.toml: it is a symbolic link to map.toml",
        ),
        (
            &[
                "move",
                "--to",
                "10,10",
                "--map",
                "link.toml",
                "--record",
                "hard.toml",
            ],
            "the same file as --map",
        ),
        (
            &[
                "survey",
                "--from-recording",
                "survey.mcap",
                "--out",
                "./survey.mcap",
            ],
            "--out ./survey.mcap: the same file as --from-recording",
        ),
        (
            &["survey", "--record", "new.mcap", "--out", "./new.mcap"],
            "the command writes it twice",
        ),
        (
            &["survey", "--record", "sub/../new.toml", "--out", "new.toml"],
            "the command writes it twice",
        ),
        (
            &["experiment", "--map", "map.toml", "--save-map", "link.toml"],
            "--save-map link.toml: it is a symbolic link to map.toml",
        ),
        (
            &["experiment", "--save-map", "x.toml", "--record", "./x.toml"],
            "writes it twice",
        ),
        (
            &[
                "--profile",
                "rig.toml",
                "move",
                "--to",
                "5,5",
                "--record",
                "./rig.toml",
            ],
            "the same file as --profile rig.toml",
        ),
        (
            &["--profile", "./rig.toml", "survey", "--out", "rig.toml"],
            "the same file as --profile",
        ),
    ];
    for (args, needle) in cases {
        let out = quell(d).args(*args).assert();
        refused(&out, &[needle]);
    }
    assert_eq!(before("map.toml"), map);
    assert_eq!(before("survey.mcap"), survey);
    assert_eq!(before("rig.toml"), rig);
    assert_eq!(
        listing(d),
        [
            "hard.toml",
            "link.toml",
            "map.toml",
            "rig.toml",
            "sub",
            "survey.mcap"
        ]
    );
    // Refinement stores its correction back into its map by design: read whole first, then
    // replaced by a complete map.
    let out = quell(d)
        .args([
            "refine",
            "--to",
            "45,45",
            "--map",
            "link.toml",
            "--trials",
            "3",
            "--json",
        ])
        .assert()
        .success();
    assert_eq!(stdout_json(&out)["map"], "link.toml");
    let text = std::fs::read_to_string(d.join("map.toml")).unwrap();
    assert!(text.contains("[[corrections]]"), "{text}");
    assert!(
        std::fs::symlink_metadata(d.join("link.toml"))
            .unwrap()
            .file_type()
            .is_symlink(),
        "the link was replaced instead of its target"
    );
}

/// A tmpfs size for `n` moves' recording (measured: a recorded 4 s move to 45°, 45°), so
/// that the disk fills where the test means it to whatever the recording format costs.
fn moves_of_recording(n: f64) -> String {
    static ONE_MOVE: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    let bytes = *ONE_MOVE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        quell(dir.path())
            .args(["move", "--to", "45,45", "--record", "one.mcap"])
            .assert()
            .success();
        std::fs::metadata(dir.path().join("one.mcap"))
            .unwrap()
            .len()
    });
    // Never below what the output check asks for a start (64 KiB), in whole pages.
    let size = ((bytes as f64 * n) as u64).max(80 << 10);
    format!("{}k", size.div_ceil(4096) * 4)
}

/// The nodes of a map file that have modes, and those missing.
fn nodes_of(map: &Path) -> (usize, usize) {
    let map = quell::map::FrequencyMap::load(map).expect("a whole, valid map");
    let measured = map
        .nodes()
        .iter()
        .filter(|n| n.iter().any(Option::is_some))
        .count();
    (measured, map.nodes().len() - measured)
}

/// Exit 1 naming the recording and ENOSPC.
fn recording_filled(out: &assert_cmd::assert::Assert, recording: &Path) -> String {
    let stderr = stderr_of(out);
    assert_eq!(out.get_output().status.code(), Some(1), "{stderr}");
    let last = stderr.lines().last().unwrap_or_default();
    assert!(last.starts_with("error: "), "{stderr}");
    assert!(
        last.contains(&format!("recording {}", recording.display()))
            && last.contains("No space left on device (os error 28)"),
        "{stderr}"
    );
    stderr
}

#[test]
fn a_full_disk_mid_survey_keeps_the_map_of_the_finished_nodes() {
    // Room for about three moves: the survey stops in its second node.
    let Some(fs) = Tmpfs::mount(&moves_of_recording(3.0)) else {
        return;
    };
    let out_dir = tempfile::tempdir().unwrap();
    let recording = fs.path().join("survey.mcap");
    let out = quell(out_dir.path())
        .args(["survey", "--out", "map.toml", "--json", "--record"])
        .arg(&recording)
        .assert();
    let stderr = recording_filled(&out, &recording);
    assert!(
        stderr.contains("the map of the finished nodes is in map.toml"),
        "{stderr}"
    );
    let (measured, missing) = nodes_of(&out_dir.path().join("map.toml"));
    assert!(
        measured >= 1 && missing >= 1,
        "{measured} measured, {missing} missing"
    );
    let report = stdout_json(&out);
    assert_eq!(report["complete"], false);
    assert_eq!(report["nodes"].as_array().unwrap().len(), 16);
    // Stopped after the move in progress: the nodes finished are the nodes reported.
    let done = stderr.matches("survey: node").count();
    assert_eq!(done, measured, "{stderr}");
    assert_eq!(listing(out_dir.path()), ["map.toml"]);
}

#[test]
fn a_full_disk_mid_move_keeps_the_report() {
    // Room for half the move.
    let Some(fs) = Tmpfs::mount(&moves_of_recording(0.5)) else {
        return;
    };
    let recording = fs.path().join("move.mcap");
    let out = quell(fs.path())
        .args(["move", "--to", "45,45", "--json", "--record"])
        .arg(&recording)
        .assert();
    recording_filled(&out, &recording);
    let report = stdout_json(&out);
    assert_eq!(report["to_deg"], serde_json::json!([45.0, 45.0]));
    assert!(
        report["residual"]["tip_p2p_mm"].as_f64().unwrap() > 10.0,
        "{report}"
    );
}

#[test]
fn a_full_disk_mid_experiment_keeps_the_rows_and_never_truncates_a_map() {
    // Room for three and a half moves: a row is two.
    let Some(fs) = Tmpfs::mount(&moves_of_recording(3.5)) else {
        return;
    };
    // The saved map is on the disk that fills: its old version must stay whole.
    let saved = fs.path().join("saved.toml");
    std::fs::write(&saved, "old map\n").unwrap();
    let recording = fs.path().join("experiment.mcap");
    let map = fixture("map.toml");
    let out = quell(fs.path())
        .args(["experiment", "--json", "--map"])
        .arg(&map)
        .arg("--save-map")
        .arg(&saved)
        .arg("--record")
        .arg(&recording)
        .assert();
    let stderr = recording_filled(&out, &recording);
    let rows = stdout_json(&out)["rows"].as_array().unwrap().len();
    assert!((1..3).contains(&rows), "{rows} rows: {stderr}");
    // The map could not be written on the full disk: said so, and the old file is as it was.
    assert!(
        stderr.contains("warning: --save-map") && stderr.contains("left as it was"),
        "{stderr}"
    );
    assert_eq!(std::fs::read_to_string(&saved).unwrap(), "old map\n");
    assert_eq!(listing(fs.path()), ["experiment.mcap", "saved.toml"]);
}

/// A command running in the background, its stderr read as it comes.
struct Running {
    child: Child,
    /// The stderr lines read so far, and a thread reading the rest (a full pipe would block
    /// the command).
    seen: String,
    rest: std::thread::JoinHandle<String>,
}

impl Running {
    /// Starts `quell ARGS` in `dir` and reads its stderr until a line contains `until`.
    fn until(dir: &Path, args: &[&str], until: &str) -> Self {
        let mut child = StdCommand::new(QUELL)
            .current_dir(dir)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stderr = BufReader::new(child.stderr.take().unwrap());
        let mut seen = String::new();
        let started = Instant::now();
        while !seen.lines().any(|l| l.contains(until)) {
            let n = stderr.read_line(&mut seen).unwrap();
            assert!(n > 0, "it ended before '{until}': {seen}");
            assert!(started.elapsed() < Duration::from_secs(60), "{seen}");
        }
        let rest = std::thread::spawn(move || {
            let mut rest = String::new();
            let _ = std::io::Read::read_to_string(&mut stderr, &mut rest);
            rest
        });
        Self { child, seen, rest }
    }

    /// Signals it, waits for it (30 s at most): its exit code, stdout and stderr.
    fn signal(self, sig: i32) -> (Option<i32>, String, String) {
        self.signals(&[sig], Duration::ZERO)
    }

    /// Sends it `sigs`, `gap` apart, then waits as [`Running::signal`] does.
    fn signals(mut self, sigs: &[i32], gap: Duration) -> (Option<i32>, String, String) {
        let sig = sigs.first().copied().unwrap_or(libc::SIGTERM);
        for (k, &s) in sigs.iter().enumerate() {
            if k > 0 {
                std::thread::sleep(gap);
            }
            let _ = quell::sys::signal(self.child.id(), s);
        }
        let mut stdout = String::new();
        // Read while it finishes (its report may not fit in the pipe).
        let mut pipe = self.child.stdout.take().unwrap();
        let reader = std::thread::spawn(move || {
            let _ = std::io::Read::read_to_string(&mut pipe, &mut stdout);
            stdout
        });
        let deadline = Instant::now() + Duration::from_secs(30);
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("it did not stop on signal {sig}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let stdout = reader.join().unwrap();
        let stderr = self.seen + &self.rest.join().unwrap();
        (status.code(), stdout, stderr)
    }
}

/// A survey of [`BIG_GRID`] into `map.toml` in `dir`, cut short: its last line starts with
/// `interrupted` and names the map, which holds every node finished (at least two) and only
/// those, and its report says it is not complete. The nodes finished.
fn kept_the_finished_nodes(dir: &Path, stdout: &str, stderr: &str, interrupted: &str) -> usize {
    let last = stderr.lines().last().unwrap();
    assert!(
        last.starts_with(interrupted)
            && last.contains("the map of the finished nodes is in map.toml"),
        "{stderr}"
    );
    let done = stderr.matches("survey: node").count();
    let (measured, missing) = nodes_of(&dir.join("map.toml"));
    assert!(
        done >= 2 && measured == done && missing == 100 - done,
        "{stderr}"
    );
    let report: Value = serde_json::from_str(stdout).unwrap();
    assert_eq!(report["complete"], false, "{stderr}");
    done
}

/// A survey long enough to be interrupted: 100 nodes.
const BIG_GRID: &str = "0,10,20,30,40,50,60,70,80,90;0,10,20,30,40,50,60,70,80,90";

#[test]
fn a_signal_stops_the_arm_and_keeps_the_finished_nodes() {
    for (sig, name) in [
        (libc::SIGINT, "SIGINT"),
        (libc::SIGTERM, "SIGTERM"),
        (libc::SIGHUP, "SIGHUP"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let args = [
            "survey", "--grid", BIG_GRID, "--out", "map.toml", "--record", "s.mcap", "--json",
        ];
        let (code, stdout, stderr) =
            Running::until(dir.path(), &args, "survey: node 2/100").signal(sig);
        assert_eq!(code, Some(1), "{name}: {stderr}");
        let interrupted = format!("error: interrupted by {name}");
        let done = kept_the_finished_nodes(dir.path(), &stdout, &stderr, &interrupted);
        // The recording is closed properly and holds the same nodes.
        let replay = quell(dir.path())
            .args(["survey", "--from-recording", "s.mcap", "--json"])
            .assert()
            .success();
        let replayed = stdout_json(&replay)["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|n| n["modes"].as_array().unwrap().iter().any(|m| !m.is_null()))
            .count();
        assert_eq!(replayed, done, "{name}");
    }
}

#[test]
fn two_or_three_signals_at_once_still_save_the_finished_nodes() {
    // `kill -TERM $P; kill -TERM $P`, and `timeout`, which signals the child and its group:
    // signals 1 ms apart are one request to stop, not a kill. On the simulator the orderly
    // stop can end before the second arrives; the recording's close makes it longer, and a
    // run counts once the second was heard during it (quell says so).
    for n in [2, 3] {
        let mut heard = false;
        for _ in 0..5 {
            let dir = tempfile::tempdir().unwrap();
            let args = [
                "survey", "--grid", BIG_GRID, "--out", "map.toml", "--record", "s.mcap", "--json",
            ];
            let sigs = vec![libc::SIGTERM; n];
            let (code, stdout, stderr) = Running::until(dir.path(), &args, "survey: node 2/100")
                .signals(&sigs, Duration::from_millis(1));
            assert_eq!(code, Some(1), "{n} signals: {stderr}");
            assert!(!stderr.contains("ending at once"), "{n} signals: {stderr}");
            let interrupted = "error: interrupted by SIGTERM (the arm was stopped)";
            kept_the_finished_nodes(dir.path(), &stdout, &stderr, interrupted);
            if stderr.contains("quell: another signal: still stopping in order") {
                heard = true;
                break;
            }
        }
        assert!(
            heard,
            "in five runs, no second signal came during the orderly stop"
        );
    }
}

#[test]
fn an_interrupted_experiment_keeps_its_rows_and_the_sweep_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let map = fixture("map.toml");
    let mut child = StdCommand::new(QUELL)
        .current_dir(dir.path())
        .args([
            "experiment",
            "--robustness",
            "--json",
            "--record",
            "e.mcap",
            "--map",
        ])
        .arg(&map)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The table is 6 moves (about 1 MB of recording), the sweep 84 more: 3 MB is in the sweep.
    let started = Instant::now();
    while std::fs::metadata(dir.path().join("e.mcap")).map_or(0, |m| m.len()) < 3_000_000 {
        assert!(child.try_wait().unwrap().is_none(), "it ended first");
        assert!(started.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = quell::sys::signal(child.id(), libc::SIGINT);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("error: interrupted by SIGINT"), "{stderr}");
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["rows"].as_array().unwrap().len(), 3, "{report}");
    let sweep = report["robustness"].as_array().unwrap().len();
    assert!(sweep < 27, "{sweep} lines of the sweep");
}

#[test]
fn an_interrupted_survey_never_replaces_an_existing_map() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(fixture("map.toml"), dir.path().join("map.toml")).unwrap();
    let before = std::fs::read(dir.path().join("map.toml")).unwrap();
    let args = ["survey", "--grid", BIG_GRID, "--out", "map.toml"];
    let (code, stdout, stderr) =
        Running::until(dir.path(), &args, "survey: node 1/100").signal(libc::SIGTERM);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("map.toml was left as it was"), "{stderr}");
    assert!(stdout.contains("survey cut short"), "{stdout}");
    assert_eq!(std::fs::read(dir.path().join("map.toml")).unwrap(), before);
    assert_eq!(listing(dir.path()), ["map.toml"]);
}

#[test]
fn negative_values_get_domain_errors_not_parser_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = quell(d)
        .args([
            "move", "--to", "-5,5", "--from", "-5,0", "--window", "1", "--json",
        ])
        .assert()
        .success();
    let report = stdout_json(&out);
    assert_eq!(report["to_deg"], serde_json::json!([-5.0, 5.0]));
    assert_eq!(report["from_deg"], serde_json::json!([-5.0, 0.0]));
    let cases: &[(&[&str], &str)] = &[
        (&["move", "--to", "-50,5"], "-50.00° is outside its limits"),
        (&["move", "--to", "5,5", "--from", "-5,-50"], "start pose"),
        (
            &["move", "--to", "5,5", "--window", "-1"],
            "--window: the residual window must be more than 0",
        ),
        (
            &["move", "--to", "5,5", "--freq", "-1"],
            "--freq: mode 1: frequency must be within",
        ),
        (
            &["move", "--to", "5,5", "--freq", "2", "--damping", "-0.1"],
            "damping",
        ),
        (&["move", "--to", "-5"], "joint"),
        (
            &["move", "--to", "--json"],
            "'--json' is not an angle in degrees",
        ),
        (&["survey", "--grid", "-50,0;0,30"], "-50° is outside joint"),
    ];
    for (args, needle) in cases {
        let out = quell(d).args(*args).assert();
        let stderr = stderr_of(&out);
        assert_eq!(
            out.get_output().status.code(),
            Some(2),
            "{args:?}: {stderr}"
        );
        assert!(
            !stderr.contains("unexpected argument"),
            "{args:?}: {stderr}"
        );
        assert!(
            stderr.contains(needle),
            "{args:?}: expected '{needle}' in {stderr}"
        );
    }
}

fn hostile_names() -> Vec<String> {
    let text = std::fs::read_to_string(fixture("hostile_names.json")).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    v["names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap().to_string())
        .collect()
}

/// No control character but the newlines that end lines.
fn clean(stderr: &str) -> bool {
    !stderr
        .chars()
        .any(|c| (c.is_control() && c != '\n') || ('\u{202a}'..='\u{202e}').contains(&c))
}

#[test]
fn names_with_escape_sequences_never_reach_the_terminal_raw() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for name in hostile_names() {
        // In an error: a profile that does not exist, a map that does not exist.
        for args in [
            vec![
                "--profile".to_string(),
                name.clone(),
                "move".into(),
                "--to".into(),
                "5,5".into(),
            ],
            vec![
                "move".into(),
                "--to".into(),
                "5,5".into(),
                "--map".into(),
                format!("{name}.toml"),
            ],
        ] {
            let out = quell(d).args(&args).assert().code(2);
            let stderr = stderr_of(&out);
            assert!(clean(&stderr), "raw: {stderr:?}");
            assert_eq!(stderr.lines().count(), 1, "{stderr:?}");
        }
        // In a progress line: the recording's name.
        let file = format!("{name}.mcap");
        let out = quell(d)
            .args(["move", "--to", "5,5", "--window", "0.5", "--record", &file])
            .assert()
            .success();
        let stderr = stderr_of(&out);
        assert!(clean(&stderr), "raw: {stderr:?}");
        assert!(stderr.contains("recording to "), "{stderr}");
        assert!(d.join(&file).is_file(), "the file has its real name");
    }
    let out = quell(d)
        .args(["--profile", "\u{1b}[31mred", "move", "--to", "5,5"])
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("\\x1b[31mred"),
        "{}",
        stderr_of(&out)
    );
}

#[test]
fn a_gigantic_input_gives_a_short_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // 8 MB: under the map reader's size limit, over any sensible error line.
    std::fs::write(d.join("nul.toml"), vec![0u8; 8 << 20]).unwrap();
    std::fs::write(d.join("long.toml"), "x".repeat(8 << 20)).unwrap();
    for file in ["nul.toml", "long.toml"] {
        for args in [
            vec!["move", "--to", "5,5", "--map", file],
            vec!["--profile", file, "move", "--to", "5,5"],
        ] {
            let out = quell(d).args(&args).assert().code(2);
            let stderr = stderr_of(&out);
            assert!(stderr.len() < 4000, "{} bytes of stderr", stderr.len());
            assert!(clean(&stderr), "{args:?}");
            assert!(stderr.contains(file), "{stderr}");
        }
    }
}

#[test]
fn on_hardware_a_refused_command_never_touches_the_bus() {
    let emu = Emulator::start(&[]);
    let work = tempfile::tempdir().unwrap();
    let link = emu.path("bus");
    let link = link.to_str().unwrap();
    let map = fixture("map.toml");
    let profile = Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/bench.toml");
    let profile = profile.to_str().unwrap();
    let cases: [Vec<&str>; 3] = [
        vec!["move", "--to", "10,10", "--record", "/dev/full"],
        vec!["survey", "--out", "no-such-dir/map.toml"],
        vec![
            "refine",
            "--to",
            "10,10",
            "--map",
            map.to_str().unwrap(),
            "--out",
            "/dev/full",
        ],
    ];
    for args in cases {
        let out = quell(work.path())
            .args(["--profile", profile, "--port", link])
            .args(&args)
            .assert();
        refused(&out, &["nothing was run"]);
    }
    // Opening the rig writes (torque, watchdog): nothing did.
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(emu.log(), Vec::<Value>::new());
    // A command that is not refused talks to it: the log is live.
    quell(work.path())
        .args([
            "--profile",
            profile,
            "--port",
            link,
            "move",
            "--to",
            "2,2",
            "--window",
            "0.2",
        ])
        .assert()
        .success();
    assert!(
        emu.log().iter().any(|e| e["event"] == "sync_write"),
        "the emulator logged no traffic at all"
    );
}

#[test]
fn export_never_writes_over_its_recording_or_into_a_directory() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/moves-abc.mcap");
    let original = std::fs::read(&bundled).unwrap();
    // A recording that happens to be named like one of export's outputs, exported beside itself.
    std::fs::write(d.join("imu.csv"), &original).unwrap();
    let out = quell(d)
        .args(["export", "imu.csv", "--csv", "."])
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("the same file as FILE"),
        "{}",
        stderr_of(&out)
    );
    assert_eq!(
        std::fs::read(d.join("imu.csv")).unwrap(),
        original,
        "untouched"
    );
    assert!(
        !d.join("joints.csv").exists(),
        "nothing written before the refusal"
    );
    // An output name taken by a directory.
    std::fs::create_dir_all(d.join("x/tip.csv")).unwrap();
    let out = quell(d)
        .args(["export", bundled.to_str().unwrap(), "--csv", "x"])
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("is a directory"),
        "{}",
        stderr_of(&out)
    );
    assert!(!d.join("x/imu.csv").exists());
    // And a healthy export writes all five.
    quell(d)
        .args(["export", bundled.to_str().unwrap(), "--csv", "ok"])
        .assert()
        .success();
    for f in [
        "imu.csv",
        "joints.csv",
        "command.csv",
        "tip.csv",
        "events.jsonl",
    ] {
        assert!(d.join("ok").join(f).is_file(), "{f}");
    }
}
