//! Issue 12, "runs from anywhere, checks before moving, any joint count", through the binary:
//! every command runs in a temporary directory with its own XDG_CONFIG_HOME and HOME, so that
//! nothing is found by being in the repository; the hardware path runs on `quell emulate`,
//! whose log shows whether a refused command touched the servos.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use std::path::{Path, PathBuf};
use std::time::Duration;

use assert_cmd::Command;
use hardware_support::{Emulator, QUELL, lock, pty, stderr_of};
use serde_json::Value;

fn fixture(name: &str) -> String {
    format!(
        "{}/tests/fixtures/anywhere/{name}",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn shipped(name: &str) -> String {
    std::fs::read_to_string(format!("{}/profiles/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// A working directory far from the repository, with its own config and home.
struct Elsewhere {
    cwd: tempfile::TempDir,
    config: tempfile::TempDir,
    home: tempfile::TempDir,
}

impl Elsewhere {
    fn new() -> Self {
        Self {
            cwd: tempfile::tempdir().unwrap(),
            config: tempfile::tempdir().unwrap(),
            home: tempfile::tempdir().unwrap(),
        }
    }

    /// `quell ARGS…` run there, with a timeout.
    fn quell(&self, args: &[&str]) -> Command {
        let mut c = Command::new(QUELL);
        c.current_dir(self.cwd.path())
            .env("XDG_CONFIG_HOME", self.config.path())
            .env("HOME", self.home.path())
            .args(args)
            .timeout(Duration::from_secs(120));
        c
    }

    /// Writes a profile into `$XDG_CONFIG_HOME/quell/profiles/NAME.toml`.
    fn user_profile(&self, name: &str, text: &str) -> PathBuf {
        let dir = self.config.path().join("quell/profiles");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        path
    }

    /// Writes a profile into `./profiles/NAME.toml` of the working directory.
    fn local_profile(&self, name: &str, text: &str) -> PathBuf {
        let dir = self.cwd.path().join("profiles");
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        path
    }
}

fn stdout_json(out: &assert_cmd::assert::Assert) -> Value {
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

/// The Goal Position sync writes in an emulator's log.
fn goal_writes(emu: &Emulator) -> Vec<Value> {
    emu.events("sync_write")
        .into_iter()
        .filter(|v| v["address"] == 116)
        .collect()
}

/// The emulator's IMU link, once it is there (it follows the bus link).
fn assert_untouched(emu: &Emulator, what: &str) {
    let log = emu.log();
    assert!(
        log.is_empty(),
        "{what}: refused, yet {} writes reached the servos: {:?}",
        log.len(),
        log.first()
    );
}

/// bench-sim with its two ports in `dir` (the emulator's), so tests do not share /tmp paths.
fn bench_sim_in(dir: &Path) -> String {
    shipped("bench-sim.toml")
        .replace("\"/tmp/quell-bus\"", &format!("{:?}", dir.join("bus")))
        .replace("\"/tmp/quell-imu\"", &format!("{:?}", dir.join("imu")))
}

#[test]
fn quell_profiles_lists_the_built_in_the_user_and_the_local_profiles_in_lookup_order() {
    let at = Elsewhere::new();
    let mine = shipped("bench.toml").replace("name = \"bench\"", "name = \"mine\"");
    let mine_path = at.user_profile("mine", &mine);
    at.user_profile("broken", "name = \n");
    // A local bench hides the built-in one.
    let local = at.local_profile("bench", &shipped("bench.toml"));

    let out = at.quell(&["profiles"]).assert().success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    println!("{text}");
    for needle in [
        "sim        sim        built-in",
        "bench-sim  dynamixel  built-in",
        "bench      dynamixel  built-in (hidden by the one above)",
        "broken     invalid",
        "broken.toml:1:",
    ] {
        assert!(text.contains(needle), "expected '{needle}' in\n{text}");
    }
    assert!(text.contains(&format!("mine       dynamixel  {}", mine_path.display())));

    let json = stdout_json(&at.quell(&["profiles", "--json"]).assert().success());
    let listed = json["profiles"].as_array().unwrap();
    let find = |name: &str, location: &str| {
        listed
            .iter()
            .find(|p| p["name"] == name && p["location"].as_str().unwrap().contains(location))
            .unwrap_or_else(|| panic!("{name} at {location} not in {json}"))
    };
    assert_eq!(find("bench", "./profiles/bench.toml")["used"], true);
    assert_eq!(find("bench", "built-in")["used"], false);
    assert_eq!(
        find("mine", "quell/profiles/mine.toml")["kind"],
        "dynamixel"
    );
    assert_eq!(find("sim", "built-in")["kind"], "sim");
    assert_eq!(find("bench-sim", "built-in")["kind"], "dynamixel");
    let broken = find("broken", "broken.toml");
    assert!(broken["kind"].is_null());
    assert!(broken["error"].as_str().unwrap().contains("broken.toml:1"));
    assert_eq!(json["searched"][0], "./profiles");
    assert_eq!(
        json["searched"][1],
        at.config
            .path()
            .join("quell/profiles")
            .display()
            .to_string()
    );
    assert!(local.is_file());
}

#[test]
fn without_xdg_config_home_the_user_profiles_are_under_home_dot_config() {
    let at = Elsewhere::new();
    let dir = at.home.path().join(".config/quell/profiles");
    std::fs::create_dir_all(&dir).unwrap();
    let fast = shipped("sim.toml").replace("name = \"sim\"", "name = \"homely\"");
    std::fs::write(dir.join("homely.toml"), fast).unwrap();
    let out = at
        .quell(&[
            "--profile",
            "homely",
            "sim",
            "modes",
            "--at",
            "45,60",
            "--json",
        ])
        .env_remove("XDG_CONFIG_HOME")
        .assert()
        .success();
    assert!(stdout_json(&out)["modes"].as_array().unwrap().len() >= 2);
}

#[test]
fn an_unknown_profile_names_every_place_it_was_looked_for() {
    let at = Elsewhere::new();
    let out = at
        .quell(&["--profile", "nonesuch", "move", "--to", "10,10"])
        .assert()
        .code(2);
    let stderr = stderr_of(&out);
    let user = at.config.path().join("quell/profiles");
    for needle in [
        "error: unknown profile 'nonesuch': not in ./profiles/".to_string(),
        format!("{}/", user.display()),
        "nor built in (sim, bench, bench-sim)".into(),
        "quell profiles".into(),
    ] {
        assert!(stderr.contains(&needle), "expected '{needle}' in {stderr}");
    }
}

#[test]
fn the_built_in_bench_drives_the_emulator_from_any_directory() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let at = Elsewhere::new();
    let out = at
        .quell(&[
            "--profile",
            "bench",
            "--port",
            &emu.link(),
            "move",
            "--to",
            "20,10",
            "--json",
        ])
        .assert()
        .success();
    let report = stdout_json(&out);
    assert_eq!(report["to_deg"], serde_json::json!([20.0, 10.0]));
    let goals = goal_writes(&emu);
    let last = goals.last().expect("goals streamed");
    // 20° and 10° from the zero at 2048, 4096 counts a turn.
    assert_eq!(last["goals"]["1"], 2048 + 228);
    assert_eq!(last["goals"]["2"], 2048 + 114);
}

#[test]
fn the_built_in_bench_sim_resolves_from_any_directory_and_checks_its_grid_before_the_rig() {
    let at = Elsewhere::new();
    let out = at
        .quell(&["--profile", "bench-sim", "survey", "--grid", "0,30;0,200"])
        .assert()
        .code(2);
    let stderr = stderr_of(&out);
    assert!(
        stderr.contains("--grid: 200° is outside joint 'elbow' (0°..90°)"),
        "{stderr}"
    );
}

#[test]
fn a_user_bench_sim_runs_the_whole_hardware_path_from_any_directory() {
    let _serial = lock();
    let dir = tempfile::tempdir().unwrap();
    let profile = bench_sim_in(dir.path());
    let at = Elsewhere::new();
    at.user_profile("bench-sim", &profile);
    let imu = dir.path().join("imu").display().to_string();
    let emu = Emulator::start_in(
        dir,
        &[
            "--profile".into(),
            at.config
                .path()
                .join("quell/profiles/bench-sim.toml")
                .display()
                .to_string(),
            "--sim".into(),
            "--imu-link".into(),
            imu,
        ],
    );
    emu.wait_for_imu();
    // The name finds the user's file (with the emulator's ports), not the built-in one.
    let out = at
        .quell(&["--profile", "bench-sim", "move", "--to", "30,30", "--json"])
        .assert()
        .success();
    let report = stdout_json(&out);
    assert!(
        report["rig"].as_str().unwrap().contains(&emu.link()),
        "{report}"
    );
    let modes = report["residual"]["modes"].as_array().unwrap();
    assert!(!modes.is_empty(), "the IMU saw the arm ring: {report}");
    assert!(!goal_writes(&emu).is_empty());
}

#[test]
fn a_map_from_another_profile_or_with_filled_nodes_is_named_on_load() {
    let at = Elsewhere::new();
    let map = fixture("bench-filled.toml");
    let expect = |stderr: &str| {
        for needle in [
            "bench-filled.toml: the map was surveyed under profile 'bench', not 'sim' (this run's)",
            "bench-filled.toml: mode 1 is missing at 1 of 9 nodes, filled in from their neighbours: (90°, 0°)",
            "bench-filled.toml: mode 2 is missing at 1 of 9 nodes, filled in from their neighbours: (45°, 45°)",
        ] {
            assert!(
                stderr.contains(&format!(
                    "warning: {}",
                    &map[..map.len() - "bench-filled.toml".len()]
                )) && stderr.contains(needle),
                "expected '{needle}' in {stderr}"
            );
        }
    };
    // move --map: the move runs, after the warnings.
    let out = at
        .quell(&["move", "--to", "45,45", "--map", &map, "--json"])
        .assert()
        .success();
    expect(&stderr_of(&out));
    assert_eq!(stdout_json(&out)["shaper"]["type"], "zvd");
    // experiment --map: the table runs to its end.
    let out = at
        .quell(&["experiment", "--map", &map, "--json"])
        .assert()
        .success();
    expect(&stderr_of(&out));
    assert_eq!(stdout_json(&out)["rows"].as_array().unwrap().len(), 3);
    // refine: warned on load, then refused for its target.
    let out = at
        .quell(&["refine", "--to", "45,200", "--map", &map])
        .assert()
        .code(2);
    expect(&stderr_of(&out));

    // A map surveyed here, complete and under this profile, loads without a word.
    let own = at.cwd.path().join("own.toml").display().to_string();
    at.quell(&["survey", "--grid", "0,45,90;0,45,90", "--out", &own])
        .assert()
        .success();
    let out = at
        .quell(&["move", "--to", "45,45", "--map", &own])
        .assert()
        .success();
    let stderr = stderr_of(&out);
    assert!(!stderr.contains("warning"), "{stderr}");
}

#[test]
fn commands_refused_for_their_profile_leave_the_servos_untouched() {
    let _serial = lock();
    let emu = Emulator::start(&[]);
    let at = Elsewhere::new();
    let port = emu.link();
    let map = fixture("bench-filled.toml");
    // The bench has no IMU: nothing that measures may open it.
    for args in [
        vec!["survey", "--grid", "0,30;0,30"],
        vec!["experiment"],
        vec!["experiment", "--map", &map],
        vec!["refine", "--to", "30,30", "--map", &map],
    ] {
        let mut all = vec!["--profile", "bench", "--port", &port];
        all.extend(&args);
        let out = at.quell(&all).assert().code(2);
        let stderr = stderr_of(&out);
        assert!(
            stderr.contains("error: this rig has no IMU ([imu] kind = \"none\")"),
            "{args:?}: {stderr}"
        );
        assert_untouched(&emu, &format!("{args:?}"));
    }
    // A map for another joint count.
    let out = at
        .quell(&[
            "--profile",
            "bench",
            "--port",
            &port,
            "move",
            "--to",
            "30,30",
            "--map",
            &fixture("one-joint-map.toml"),
        ])
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains("the map has 1 joint (shoulder), the profile 2"),
        "{}",
        stderr_of(&out)
    );
    assert_untouched(&emu, "a one-joint map on the bench");
    // An IMU whose device is not there: refused before the servos are opened (torque on).
    let missing = bench_sim_in(at.cwd.path());
    let profile = at.local_profile("no-imu-device", &missing);
    let out = at
        .quell(&[
            "--profile",
            "no-imu-device",
            "--port",
            &port,
            "move",
            "--to",
            "30,30",
        ])
        .assert()
        .code(1);
    let stderr = stderr_of(&out);
    assert!(
        stderr.contains("IMU serial port") && stderr.contains("no such device"),
        "{stderr}"
    );
    assert!(stderr.contains("the servos were not touched"), "{stderr}");
    assert!(profile.is_file());
    assert_untouched(&emu, "an IMU that is not plugged in");
}

#[test]
fn an_experiment_whose_poses_the_limits_refuse_is_refused_before_the_rig_opens() {
    let _serial = lock();
    let dir = tempfile::tempdir().unwrap();
    // The elbow stops at 40°: pose A (45°, 45°) is out of reach.
    let narrow = bench_sim_in(dir.path()).replacen(
        "name = \"elbow\"\nid = 2\nmodel = \"XH430-W350\"\nzero_raw = 2048\ndirection = 1\nmin_deg = 0.0\nmax_deg = 90.0",
        "name = \"elbow\"\nid = 2\nmodel = \"XH430-W350\"\nzero_raw = 2048\ndirection = 1\nmin_deg = 0.0\nmax_deg = 40.0",
        1,
    ) + "[survey]\ngrid_deg = [[0.0, 30.0, 60.0, 90.0], [0.0, 20.0, 40.0]]\napproach_deg = 20.0\n";
    assert!(narrow.contains("max_deg = 40.0"));
    let path = dir.path().join("narrow.toml");
    std::fs::write(&path, &narrow).unwrap();
    let path = path.display().to_string();
    let imu = dir.path().join("imu").display().to_string();
    let emu = Emulator::start_in(
        dir,
        &[
            "--profile".into(),
            path.clone(),
            "--sim".into(),
            "--imu-link".into(),
            imu,
        ],
    );
    emu.wait_for_imu();
    let at = Elsewhere::new();
    for args in [
        vec!["experiment", "--map", &fixture("bench-filled.toml")],
        vec!["experiment"],
    ] {
        let mut all = vec!["--profile", &path];
        all.extend(&args);
        let out = at.quell(&all).assert().code(2);
        let stderr = stderr_of(&out);
        assert!(
            stderr.contains("error: target: joint 2 (elbow): 45.00° is outside its limits"),
            "{args:?}: {stderr}"
        );
        assert_untouched(&emu, &format!("{args:?}"));
    }
}

#[test]
fn a_one_joint_arm_moves_raw_and_shaped_from_its_map_and_refuses_what_needs_two() {
    let _serial = lock();
    let profile = fixture("one-joint.toml");
    let emu = Emulator::start(&["--profile", &profile]);
    let at = Elsewhere::new();
    let port = emu.link();
    let base = ["--profile", profile.as_str(), "--port", port.as_str()];
    let run = |args: &[&str]| {
        let mut all = base.to_vec();
        all.extend(args);
        at.quell(&all)
    };
    // Refused first, with the log still empty: the paper's experiment sets two joints, the
    // survey measures with an IMU this rig does not have, a two-joint target.
    let out = run(&["experiment"]).assert().code(2);
    assert!(
        stderr_of(&out).contains("poses A, B, C, which set 2 joints; profile 'one-joint' has 1"),
        "{}",
        stderr_of(&out)
    );
    run(&["survey"]).assert().code(2);
    let out = run(&["move", "--to", "30,30"]).assert().code(2);
    assert!(
        stderr_of(&out).contains("goal has 2 joint angles, the rig has 1 joint"),
        "{}",
        stderr_of(&out)
    );
    assert_untouched(&emu, "one joint, refused commands");

    // A raw step, read as a table (no second joint to print).
    let out = run(&["move", "--to", "30"]).assert().success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    assert!(text.contains("(0.0°) → (30.0°), raw step"), "{text}");
    // A shaped one, from a one-joint map (whose missing node is named).
    let map = fixture("one-joint-map.toml");
    let out = run(&[
        "move", "--from", "30", "--to", "45", "--map", &map, "--json",
    ])
    .assert()
    .success();
    assert!(
        stderr_of(&out)
            .contains("mode 1 is missing at 1 of 4 nodes, filled in from their neighbours: (60°)"),
        "{}",
        stderr_of(&out)
    );
    let report = stdout_json(&out);
    assert_eq!(report["to_deg"], serde_json::json!([45.0]));
    let modes = report["shaper"]["modes"].as_array().unwrap();
    // Halfway between the nodes at 30° (1.9 Hz) and 60° (filled in: 1.8 Hz).
    let f = modes[0]["freq_hz"].as_f64().unwrap();
    assert!((1.8..1.9).contains(&f), "{report}");
    let goals = goal_writes(&emu);
    assert!(
        goals
            .iter()
            .all(|g| g["goals"].as_object().unwrap().len() == 1)
    );
    assert_eq!(goals.last().unwrap()["goals"]["1"], 2048 + 512);
}

#[test]
fn a_three_joint_arm_moves_end_to_end() {
    let _serial = lock();
    let at = Elsewhere::new();
    let three = shipped("bench.toml")
        .replace("name = \"bench\"", "name = \"three\"")
        .replace("baud = 1000000\n", "baud = 1000000\ntimeout_ms = 200\n")
        + "[[joints]]\nname = \"wrist\"\nid = 3\nmodel = \"XH430-W350\"\nmin_deg = -45.0\nmax_deg = 45.0\n";
    // Without its own survey grid it is refused on load, saying why.
    at.user_profile("three", &three);
    let out = at
        .quell(&["--profile", "three", "move", "--to", "10,20,-30"])
        .assert()
        .code(2);
    assert!(
        stderr_of(&out).contains(
            "key 'survey.grid_deg': the default survey grid is the paper's 4 × 4 over 2 joints, \
             the profile lists 3: give [survey] grid_deg, one list of angles per joint"
        ),
        "{}",
        stderr_of(&out)
    );
    let three = three
        + "[survey]\ngrid_deg = [[0.0, 45.0, 90.0], [0.0, 45.0, 90.0], [-30.0, 0.0, 30.0]]\n\
           approach_deg = 20.0\n";
    let path = at.user_profile("three", &three);
    let emu = Emulator::start(&["--profile", &path.display().to_string()]);
    let out = at
        .quell(&[
            "--profile",
            "three",
            "--port",
            &emu.link(),
            "move",
            "--to",
            "10,20,-30",
        ])
        .assert()
        .success();
    let text = String::from_utf8_lossy(&out.get_output().stdout).into_owned();
    assert!(
        text.contains("(0.0°, 0.0°, 0.0°) → (10.0°, 20.0°, -30.0°)"),
        "{text}"
    );
    let last = goal_writes(&emu).pop().unwrap();
    assert_eq!(last["goals"]["3"], 2048 - 341);
}

#[test]
fn a_simulated_arm_with_one_joint_is_refused_on_load() {
    let at = Elsewhere::new();
    let sim = shipped("sim.toml");
    let start = sim.find("[[joints]]").unwrap();
    let second = start + 1 + sim[start + 1..].find("[[joints]]").unwrap();
    let end = second
        + sim[second..]
            .find("\n[")
            .map_or(sim.len() - second, |e| e + 1);
    let one = format!("{}{}", &sim[..second], &sim[end..]);
    at.local_profile("one-sim", &one);
    let out = at
        .quell(&["--profile", "one-sim", "move", "--to", "10"])
        .assert()
        .code(2);
    let stderr = stderr_of(&out);
    assert!(
        stderr.contains("the simulated arm has 2 joints, the profile lists 1"),
        "{stderr}"
    );
}

fn tmux(args: &[&str]) -> String {
    let out = std::process::Command::new("tmux")
        .args(args)
        .output()
        .expect("tmux runs");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Waits until the tmux session's screen shows `needle` (or panics with what it shows).
fn wait_for_screen(session: &str, needle: &str, timeout_s: u64) -> String {
    let start = std::time::Instant::now();
    loop {
        let text = tmux(&["capture-pane", "-p", "-t", session]);
        if text.contains(needle) {
            return text;
        }
        assert!(
            start.elapsed() < Duration::from_secs(timeout_s),
            "'{needle}' did not appear within {timeout_s} s; the screen:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The workbench in a detached 160 × 48 tmux session, run from `at`; `check` sees it, then it
/// is quit and must exit 0.
fn in_workbench(at: &Elsewhere, name: &str, args: &[&str], check: impl FnOnce(&str)) {
    if std::process::Command::new("tmux")
        .arg("-V")
        .output()
        .is_err()
    {
        assert!(
            std::env::var_os("CI").is_none(),
            "tmux is missing on CI: .ci/run installs it"
        );
        eprintln!("skipped: tmux is not installed");
        return;
    }
    let exit_file = at.cwd.path().join("exit");
    let session = format!("quell-anywhere-{name}-{}", std::process::id());
    let script = format!(
        "cd {:?} && XDG_CONFIG_HOME={:?} HOME={:?} {QUELL} {} ; echo $? > {:?}; sleep 30",
        at.cwd.path(),
        at.config.path(),
        at.home.path(),
        args.iter()
            .map(|a| format!("{a:?}"))
            .collect::<Vec<_>>()
            .join(" "),
        exit_file
    );
    tmux(&[
        "new-session",
        "-d",
        "-s",
        &session,
        "-x",
        "160",
        "-y",
        "48",
        &script,
    ]);
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        check(&session);
        tmux(&["send-keys", "-t", &session, "q"]);
        let start = std::time::Instant::now();
        while !exit_file.exists() {
            if start.elapsed() > Duration::from_secs(3) {
                // The quit may ask first (unsaved work): yes.
                tmux(&["send-keys", "-t", &session, "y"]);
            }
            assert!(
                start.elapsed() < Duration::from_secs(15),
                "quell did not exit"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(std::fs::read_to_string(&exit_file).unwrap().trim(), "0");
    }));
    tmux(&["kill-session", "-t", &session]);
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}

#[test]
fn the_workbench_tells_the_map_warnings_on_its_status_line() {
    let at = Elsewhere::new();
    let map = fixture("bench-filled.toml");
    in_workbench(&at, "sim", &["--map", &map], |session| {
        let screen = wait_for_screen(session, "warning: the map was surveyed", 20);
        assert!(
            screen.contains("under profile 'bench', not 'sim' (this run's); mode 1 is missing"),
            "{screen}"
        );
    });
}

#[test]
fn the_workbench_drives_a_one_joint_arm_with_its_map() {
    let _serial = lock();
    let profile = fixture("one-joint.toml");
    let emu = Emulator::start(&["--profile", &profile]);
    let at = Elsewhere::new();
    let map = fixture("one-joint-map.toml");
    let port = emu.link();
    let args = ["--profile", &profile, "--port", &port, "--map", &map];
    in_workbench(&at, "one", &args, |session| {
        // The status bar gives the warning its room first; the rig's name gets the rest.
        let screen = wait_for_screen(session, "Dynamixel bus on", 20);
        assert!(
            screen.contains("warning: mode 1 is missing at 1 of 4 nodes"),
            "{screen}"
        );
        assert!(
            screen.contains("target shoulder") && !screen.contains("elbow"),
            "one joint: {screen}"
        );
        // Every pane, the map's cursor and the paper's poses (clamped to the one joint).
        for key in [
            "Tab", "Tab", "Tab", "Tab", "Right", "Up", "Down", "c", "Tab",
        ] {
            tmux(&["send-keys", "-t", session, key]);
            std::thread::sleep(Duration::from_millis(200));
        }
        let screen = wait_for_screen(session, "target shoulder 75.0°", 10);
        assert!(screen.contains("Map"), "{screen}");
    });
}

/// Plays a serial IMU bridge on `master` in real time until `stop`: 200 lines a second of
/// gravity on z and a 2.2 Hz sway on x (a one-link arm that never quite settles), m/s².
fn bridge(
    mut master: std::fs::File,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<()> {
    use std::io::Write;
    std::thread::spawn(move || {
        let start = std::time::Instant::now();
        let mut n: u64 = 0;
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let t = n as f64 / 200.0;
            let due = start + Duration::from_secs_f64(t);
            if let Some(wait) = due.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(wait);
            }
            let x = 0.4 * (2.0 * std::f64::consts::PI * 2.2 * t).sin();
            let line = format!("{},{x:.5},0.00000,9.80665\n", (t * 1e6) as u64);
            if master.write_all(line.as_bytes()).is_err() {
                return;
            }
            n += 1;
        }
    })
}

#[test]
fn a_one_joint_arm_is_surveyed_into_a_map_and_moved_from_it() {
    let _serial = lock();
    let (master, _slave, imu) = pty();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let streaming = bridge(master, stop.clone());
    let at = Elsewhere::new();
    let one = std::fs::read_to_string(fixture("one-joint.toml"))
        .unwrap()
        .replace("name = \"one-joint\"", "name = \"one-imu\"")
        .replace(
            "[imu]\nkind = \"none\"\n",
            &format!("[imu]\nkind = \"serial\"\nport = {imu:?}\nunits = \"mps2\"\n"),
        )
        .replace(
            "[survey]\ngrid_deg = [[0.0, 30.0, 60.0]]\napproach_deg = 20.0\n",
            "[survey]\ngrid_deg = [[30.0, 60.0]]\napproach_deg = 20.0\nprobe_deg = 0.0\n\
             [analysis]\nband_hz = [0.5, 20.0]\nmodes = 1\nwindow_s = 2.0\n",
        );
    assert!(one.contains("units = \"mps2\"") && one.contains("window_s = 2.0"));
    let profile = at.user_profile("one-imu", &one).display().to_string();
    let emu = Emulator::start(&["--profile", &profile]);
    let port = emu.link();
    let map = at.cwd.path().join("one.toml").display().to_string();
    let surveyed = at
        .quell(&[
            "--profile",
            "one-imu",
            "--port",
            &port,
            "survey",
            "--out",
            &map,
            "--json",
        ])
        .assert();
    let shaped = at
        .quell(&[
            "--profile",
            "one-imu",
            "--port",
            &port,
            "move",
            "--to",
            "45",
            "--map",
            &map,
            "--json",
        ])
        .assert();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    streaming.join().unwrap();
    let surveyed = surveyed.success();
    println!("survey: {}", stderr_of(&surveyed));
    let text = std::fs::read_to_string(&map).unwrap();
    assert!(text.contains("joints = [\"shoulder\"]"), "{text}");
    assert!(text.contains("axes_deg = [[30.0, 60.0]]"), "{text}");
    let shaped = shaped.success();
    let report = stdout_json(&shaped);
    println!("{report}");
    let f = report["shaper"]["modes"][0]["freq_hz"].as_f64().unwrap();
    assert!((f - 2.2).abs() < 0.05, "the bridge's 2.2 Hz sway: {report}");
    let seen = report["residual"]["modes"][0]["freq_hz"].as_f64().unwrap();
    assert!((seen - 2.2).abs() < 0.05, "{report}");
}

#[test]
fn the_workbench_on_an_imu_that_is_not_plugged_in_is_refused_before_the_servos() {
    let _serial = lock();
    if std::process::Command::new("tmux")
        .arg("-V")
        .output()
        .is_err()
    {
        assert!(
            std::env::var_os("CI").is_none(),
            "tmux is missing on CI: .ci/run installs it"
        );
        eprintln!("skipped: tmux is not installed");
        return;
    }
    let emu = Emulator::start(&[]);
    let at = Elsewhere::new();
    // bench-sim with its IMU port in an empty directory.
    at.local_profile("unplugged", &bench_sim_in(at.home.path()));
    let exit_file = at.cwd.path().join("exit");
    let err_file = at.cwd.path().join("stderr");
    let session = format!("quell-anywhere-unplugged-{}", std::process::id());
    let script = format!(
        "cd {:?} && {QUELL} --profile unplugged --port {:?} 2> {:?}; echo $? > {:?}; sleep 30",
        at.cwd.path(),
        emu.link(),
        err_file,
        exit_file
    );
    tmux(&[
        "new-session",
        "-d",
        "-s",
        &session,
        "-x",
        "160",
        "-y",
        "48",
        &script,
    ]);
    let start = std::time::Instant::now();
    while !exit_file.exists() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(100));
    tmux(&["kill-session", "-t", &session]);
    let code = std::fs::read_to_string(&exit_file).unwrap_or_default();
    let stderr = std::fs::read_to_string(&err_file).unwrap_or_default();
    assert_eq!(code.trim(), "1", "{stderr}");
    assert!(
        stderr.contains("no such device") && stderr.contains("the servos were not touched"),
        "{stderr}"
    );
    assert_untouched(&emu, "the workbench on an unplugged IMU");
}
