//! The workbench keeps its work and asks before moving real servos: the real binary in a
//! 160 × 48 tmux pane, keys sent, the screen and the kept map files read. Every session keeps
//! its maps under a temporary XDG_DATA_HOME, never the real home.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;
mod tmux_support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use hardware_support::Emulator;
use tmux_support::have_tmux;

const QUELL: &str = env!("CARGO_BIN_EXE_quell");
const BENCH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/profiles/bench.toml");

/// `quell ARGS` in a detached tmux session, with XDG_DATA_HOME in `data`; its exit status
/// goes to `exit` beside it. Killed on drop.
struct Pane {
    pane: tmux_support::Pane,
    exit: PathBuf,
}

impl std::ops::Deref for Pane {
    type Target = tmux_support::Pane;
    fn deref(&self) -> &Self::Target {
        &self.pane
    }
}

impl Pane {
    fn start(tag: &str, data: &Path, args: &str) -> Self {
        let name = format!("quell-work-{tag}-{}", std::process::id());
        let exit = data.join(format!("exit-{tag}"));
        let _ = std::fs::remove_file(&exit);
        let script = format!(
            "XDG_DATA_HOME={} {QUELL} {args} 2> {}.err; echo $? > {}; sleep 60",
            data.display(),
            exit.display(),
            exit.display()
        );
        Self {
            pane: tmux_support::Pane::start(name, &script),
            exit,
        }
    }

    fn exit_status(&self, timeout_s: u64) -> String {
        let start = Instant::now();
        while !self.exit.exists() {
            assert!(
                start.elapsed() < Duration::from_secs(timeout_s),
                "quell did not exit"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(100));
        std::fs::read_to_string(&self.exit).unwrap().trim().into()
    }
}

/// A `quell emulate` servo bus (no IMU), its servos standing at `raw` counts (joint 1, 2).
fn emulator(raw: [i64; 2]) -> Emulator {
    Emulator::start(&[
        "--present",
        &format!("1:{}", raw[0]),
        "--present",
        &format!("2:{}", raw[1]),
    ])
}

/// The distinct goals (joint 1, joint 2; raw counts) the bus was sent: the hold the rig
/// streams while idle repeats one.
fn goals(emu: &Emulator) -> std::collections::BTreeSet<(i64, i64)> {
    std::fs::read_to_string(emu.path("log.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["event"] == "sync_write" && v["address"] == 116)
        .map(|v| {
            (
                v["goals"]["1"].as_i64().unwrap_or(-1),
                v["goals"]["2"].as_i64().unwrap_or(-1),
            )
        })
        .collect()
}

/// A 3 × 3 map of the simulated arm (the same joints as the bench profile) at `out`.
fn survey_to(data: &Path, out: Option<&Path>) -> String {
    let mut cmd = Command::new(QUELL);
    cmd.env("XDG_DATA_HOME", data)
        .args(["survey", "--grid", "0,45,90;0,45,90"]);
    if let Some(out) = out {
        cmd.arg("--out").arg(out);
    }
    let run = cmd.output().unwrap();
    assert!(run.status.success(), "{run:?}");
    String::from_utf8_lossy(&run.stderr).into_owned()
}

#[test]
fn on_servos_h_s_m_and_a_raw_step_ask_first_and_a_no_moves_nothing() {
    if !have_tmux() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.toml");
    survey_to(dir.path(), Some(&map));
    // Standing about 31° from home on both joints.
    let emu = emulator([2400, 2400]);
    let pane = Pane::start(
        "asks",
        dir.path(),
        &format!(
            "--profile {BENCH} --port {} --map {}",
            emu.link(),
            map.display()
        ),
    );
    pane.wait_for("Jog", 15);
    let before = goals(&emu);
    pane.keys(&["h"]);
    pane.wait_for(
        "home: the arm moves slowly to (0°, 0°) and settles? y: go",
        5,
    );
    pane.keys(&["n"]);
    pane.wait_for("cancelled: nothing moved", 5);
    pane.keys(&["S"]);
    pane.wait_for("survey: the arm visits 16 nodes", 5);
    pane.keys(&["x"]);
    pane.wait_for("cancelled: nothing moved", 5);
    pane.keys(&["a"]);
    pane.wait_for("pose A", 5);
    pane.keys(&["m"]);
    pane.wait_for("raw move to (45°, 45°)", 5);
    pane.keys(&["Escape"]);
    pane.wait_for("cancelled: nothing moved", 5);
    // A raw jog step (full speed) asks too; a shaped one would not.
    pane.keys(&["a"]);
    pane.wait_for("pose A", 5);
    pane.keys(&["s", "Enter"]);
    pane.wait_for(
        "raw step: the arm jumps at full speed from (31°, 31°) to (45°, 45°)",
        5,
    );
    pane.keys(&["n"]);
    pane.wait_for("cancelled: nothing moved", 5);
    pane.keys(&["s"]);
    assert!(before.len() <= 1, "{before:?}");
    assert_eq!(goals(&emu), before, "a cancelled question moved the arm");
    // Homing hears a stop: space mid-ramp holds the arm short of home.
    pane.keys(&["h"]);
    pane.wait_for("home: the arm moves slowly", 5);
    pane.keys(&["y"]);
    std::thread::sleep(Duration::from_millis(300));
    pane.keys(&["Space"]);
    pane.wait_for("stopped", 5);
    std::thread::sleep(Duration::from_millis(500));
    let held = goals(&emu);
    assert!(
        !held.contains(&(2048, 2048)),
        "homing went on after the stop: {held:?}"
    );
    // A yes homes the arm, by a slow ramp of many small goals, not one step.
    pane.keys(&["h"]);
    pane.wait_for("home: the arm moves slowly", 5);
    pane.keys(&["y"]);
    pane.wait_for("home: the arm is at rest there", 30);
    let ramp = goals(&emu);
    assert!(ramp.len() > 20, "{ramp:?}");
    assert!(ramp.contains(&(2048, 2048)), "{ramp:?}");
    // The map was opened, not changed: q quits at once.
    pane.keys(&["q"]);
    assert_eq!(pane.exit_status(15), "0");
}

#[test]
fn a_survey_is_kept_opened_next_time_and_a_pick_lands_on_its_node_and_u_undoes_it() {
    if !have_tmux() {
        return;
    }
    let data = tempfile::tempdir().unwrap();
    let said = survey_to(data.path(), None);
    let kept = data.path().join("quell/maps/sim.toml");
    assert!(
        said.contains("map written to") && said.contains("quell/maps/sim.toml"),
        "{said}"
    );
    let surveyed = std::fs::read_to_string(&kept).unwrap();
    let pane = Pane::start("kept", data.path(), "");
    let first = pane.wait_for("Jog", 15);
    assert!(!first.contains("no map yet"), "the kept map: {first}");
    assert!(
        first.contains("quell/maps/sim.toml (saved there"),
        "{first}"
    );
    // The shaped move to pose A (45°, 45°) with node (0°, 0°) selected; the pick from its
    // window lands on (45°, 45°).
    pane.keys(&["a"]);
    pane.wait_for("pose A", 5);
    pane.keys(&["Enter"]);
    pane.wait_for("shaped move to (45°, 45°): residual", 30);
    // Jog → History → IMU → Spectrum.
    pane.keys(&["Tab", "Tab", "Tab"]);
    pane.keys(&["Right", "Enter"]);
    pane.wait_for("of node (45°, 45°) set to", 10);
    pane.wait_for("saved to", 5);
    let picked = std::fs::read_to_string(&kept).unwrap();
    assert_ne!(picked, surveyed, "the pick was saved");
    pane.keys(&["u"]);
    pane.wait_for("undid the last map edit", 5);
    assert_eq!(std::fs::read_to_string(&kept).unwrap(), surveyed);
    pane.keys(&["q"]);
    assert_eq!(pane.exit_status(15), "0");
    // --no-map starts empty.
    let empty = Pane::start("empty", data.path(), "--no-map");
    let shown = empty.wait_for("Jog", 15);
    assert!(shown.contains("no map yet"), "{shown}");
    empty.keys(&["q"]);
    assert_eq!(empty.exit_status(15), "0");
}

#[test]
fn a_damaged_kept_map_is_refused_with_a_way_out() {
    if !have_tmux() {
        return;
    }
    let data = tempfile::tempdir().unwrap();
    let dir = data.path().join("quell/maps");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("sim.toml"), "[map]\nmodes = \"two\"\n").unwrap();
    let pane = Pane::start("damaged", data.path(), "");
    assert_eq!(pane.exit_status(15), "2");
    let err = std::fs::read_to_string(data.path().join("exit-damaged.err")).unwrap();
    assert!(
        err.contains("sim.toml") && err.contains("--no-map starts without it"),
        "{err}"
    );
    // The file is left as it was, and --no-map opens the workbench.
    assert!(
        std::fs::read_to_string(dir.join("sim.toml"))
            .unwrap()
            .contains("two")
    );
    let empty = Pane::start("damaged-empty", data.path(), "--no-map");
    empty.wait_for("no map yet", 15);
    empty.keys(&["q"]);
    assert_eq!(empty.exit_status(15), "0");
}
