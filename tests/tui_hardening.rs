//! The workbench and the terminal survive every way out: the real binary in a 160 × 48 tmux
//! pane, ended by keys and signals, with the terminal's state read afterwards (tmux's
//! `alternate_on`, `stty -a` on the pane's tty) and the exit status and stderr checked. Every
//! wait is bounded; a session is killed on drop.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;
mod tmux_support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use hardware_support::Emulator;
use tmux_support::{have_tmux, tmux};

const QUELL: &str = env!("CARGO_BIN_EXE_quell");
const BENCH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/profiles/bench.toml");
const LONG_RECORDING: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/survey-3x3.mcap");

/// One detached tmux session; `quell` runs in a shell that writes its exit status to `exit`
/// and its stderr to `err` in `dir`, then the terminal's modes as quell left them to `stty`.
struct Session {
    pane: tmux_support::Pane,
    dir: tempfile::TempDir,
}

impl std::ops::Deref for Session {
    type Target = tmux_support::Pane;
    fn deref(&self) -> &Self::Target {
        &self.pane
    }
}

impl Session {
    /// `quell ARGS` (a shell word list) in a fresh session, run from a fresh directory.
    fn quell(tag: &str, args: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().display();
        // quell's pid is written by the shell that becomes it (`exec`): the test signals the
        // process it started, found by that pid alone.
        let script = format!(
            "cd {d} && XDG_DATA_HOME={d}/data sh -c 'echo $$ > {d}/pid; exec \"$0\" \"$@\"' \
             {QUELL} {args} 2> {d}/err; echo $? > {d}/exit.tmp; \
             stty -a > {d}/stty; mv {d}/exit.tmp {d}/exit; sleep 60"
        );
        Self::start(tag, dir, &script)
    }

    /// An interactive shell with job control (for Ctrl-Z and `fg`).
    fn shell(tag: &str) -> Self {
        let dir = tempfile::tempdir().unwrap();
        // Maps the workbench keeps go to the test's directory, never the real home.
        let script = format!(
            "env PS1='$ ' XDG_DATA_HOME={}/data bash --norc --noprofile -i",
            dir.path().display()
        );
        Self::start(tag, dir, &script)
    }

    fn start(tag: &str, dir: tempfile::TempDir, script: &str) -> Self {
        let name = format!("quell-hard-{tag}-{}", std::process::id());
        Self {
            pane: tmux_support::Pane::start(name, script),
            dir,
        }
    }

    fn path(&self, file: &str) -> PathBuf {
        self.dir.path().join(file)
    }

    fn alternate_on(&self) -> bool {
        tmux(&["display", "-p", "-t", &self.name, "#{alternate_on}"]).trim() == "1"
    }

    /// `stty -a` of the pane's terminal, read from outside.
    fn modes_now(&self) -> String {
        let tty = tmux(&["display", "-p", "-t", &self.name, "#{pane_tty}"]);
        let out = Command::new("stty")
            .args(["-a", "-F", tty.trim()])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// The pid of the quell the pane's shell started (written as it began).
    fn quell_pid(&self) -> i32 {
        let file = self.path("pid");
        let start = Instant::now();
        loop {
            let text = std::fs::read_to_string(&file).unwrap_or_default();
            if let Ok(pid) = text.trim().parse() {
                return pid;
            }
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "no quell process"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn signal(&self, pid: i32, sig: i32) {
        // The quell this test started, by its pid.
        quell::sys::signal(pid as u32, sig).unwrap();
    }

    /// The exit status quell ended with, waiting at most `timeout_s`.
    fn exit_status(&self, timeout_s: u64) -> String {
        let file = self.path("exit");
        let start = Instant::now();
        while !file.exists() {
            assert!(
                start.elapsed() < Duration::from_secs(timeout_s),
                "quell did not exit within {timeout_s} s; the screen:\n{}",
                self.screen()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        std::fs::read_to_string(file).unwrap().trim().to_string()
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(self.path("err")).unwrap_or_default()
    }

    /// After quell ended: its terminal left cooked (canonical, echoing), on the main screen.
    fn assert_restored(&self) {
        let modes = std::fs::read_to_string(self.path("stty")).unwrap();
        assert!(cooked(&modes), "the terminal is still raw: {modes}");
        assert!(!self.alternate_on(), "still on the alternate screen");
    }
}

/// Whether `stty -a` output shows a cooked terminal (canonical input, echo, signals).
fn cooked(modes: &str) -> bool {
    let words: Vec<&str> = modes.split_whitespace().collect();
    ["icanon", "echo", "isig"]
        .iter()
        .all(|flag| words.contains(flag))
}

fn raw(modes: &str) -> bool {
    let words: Vec<&str> = modes.split_whitespace().collect();
    ["-icanon", "-echo", "-isig"]
        .iter()
        .all(|flag| words.contains(flag))
}

fn wait_until(what: &str, timeout_s: u64, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(
            start.elapsed() < Duration::from_secs(timeout_s),
            "{what}: not within {timeout_s} s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Whether process `pid` is stopped (state T in /proc).
fn stopped(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| s.rsplit_once(") ").map(|(_, rest)| rest.starts_with('T')))
        .unwrap_or(false)
}

#[test]
fn quit_right_after_speeding_up_a_replay_ends_promptly_and_cleanly() {
    if !have_tmux() {
        return;
    }
    let s = Session::quell("replay-q", &format!("--replay {LONG_RECORDING}"));
    s.wait_for("moves are not sent anywhere", 15);
    // 16×: small batches, many of them; then max: the player runs far ahead of the screen.
    for _ in 0..5 {
        s.keys(&[">"]);
    }
    s.keys(&["q"]);
    assert_eq!(s.exit_status(15), "0", "{}", s.stderr());
    s.assert_restored();
}

#[test]
fn sigterm_at_max_replay_speed_ends_with_exit_1() {
    if !have_tmux() {
        return;
    }
    let s = Session::quell("replay-term", &format!("--replay {LONG_RECORDING}"));
    s.wait_for("moves are not sent anywhere", 15);
    let pid = s.quell_pid();
    for _ in 0..6 {
        s.keys(&[">"]);
    }
    s.wait_for("max", 5);
    s.signal(pid, libc::SIGTERM);
    assert_eq!(s.exit_status(15), "1");
    assert!(
        s.stderr().contains("error: interrupted by SIGTERM"),
        "{}",
        s.stderr()
    );
    s.assert_restored();
}

/// A survey on the simulator, recording, ended by `sig`: exit 1 naming the signal, the arm
/// stopped, the recording closed and readable, the terminal restored.
fn a_signal_ends_a_recorded_survey(tag: &str, sig: i32, name: &str) {
    let s = Session::quell(tag, "");
    s.wait_for("Jog", 15);
    let pid = s.quell_pid();
    s.keys(&["r"]);
    s.wait_for("recording to", 10);
    s.keys(&["S"]);
    s.wait_for("survey…", 10);
    std::thread::sleep(Duration::from_millis(500));
    s.signal(pid, sig);
    assert_eq!(s.exit_status(15), "1", "{}", s.stderr());
    let err = s.stderr();
    assert!(
        err.contains(&format!(
            "error: interrupted by {name}: the arm was stopped"
        )),
        "{err}"
    );
    assert!(err.contains("was closed"), "{err}");
    s.assert_restored();
    let recordings: Vec<PathBuf> = std::fs::read_dir(s.path("recordings"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(recordings.len(), 1, "{recordings:?}");
    let read = Command::new(QUELL)
        .arg("analyze")
        .arg(&recordings[0])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&read.stderr);
    assert!(
        !text.contains("damaged") && !text.contains("cannot read"),
        "the recording was closed cleanly: {text}"
    );
}

#[test]
fn sigterm_during_a_recorded_survey_exits_1_with_the_recording_closed() {
    if have_tmux() {
        a_signal_ends_a_recorded_survey("term", libc::SIGTERM, "SIGTERM");
    }
}

#[test]
fn sighup_during_a_recorded_survey_exits_1_with_the_recording_closed() {
    if have_tmux() {
        a_signal_ends_a_recorded_survey("hup", libc::SIGHUP, "SIGHUP");
    }
}

/// A signal from outside on an idle workbench: exit 1 naming it, the terminal restored.
fn an_outside_signal_ends_it(tag: &str, sig: i32, name: &str) {
    let s = Session::quell(tag, "");
    s.wait_for("Jog", 15);
    let pid = s.quell_pid();
    s.signal(pid, sig);
    assert_eq!(s.exit_status(15), "1");
    assert!(
        s.stderr().contains(&format!("interrupted by {name}")),
        "{}",
        s.stderr()
    );
    s.assert_restored();
}

#[test]
fn sigquit_is_handled_like_sigterm() {
    if have_tmux() {
        an_outside_signal_ends_it("quit", libc::SIGQUIT, "SIGQUIT");
    }
}

#[test]
fn sigint_from_outside_is_handled_like_sigterm() {
    if have_tmux() {
        an_outside_signal_ends_it("int", libc::SIGINT, "SIGINT");
    }
}

#[test]
fn an_abort_restores_the_terminal_before_dying_of_it() {
    if !have_tmux() {
        return;
    }
    // SIGABRT is how an allocation failure and a stack overflow end a Rust program: no
    // unwinding, no drop, no panic hook.
    let s = Session::quell("abrt", "");
    s.wait_for("Jog", 15);
    let pid = s.quell_pid();
    s.signal(pid, libc::SIGABRT);
    assert_eq!(s.exit_status(15), "134", "dies of SIGABRT (128 + 6)");
    s.assert_restored();
}

#[test]
fn sigtstp_gives_the_terminal_back_and_sigcont_takes_it_again() {
    if !have_tmux() {
        return;
    }
    let s = Session::quell("tstp", "");
    s.wait_for("Jog", 15);
    let pid = s.quell_pid();
    assert!(s.alternate_on() && raw(&s.modes_now()));
    s.signal(pid, libc::SIGTSTP);
    wait_until("quell stopped", 10, || stopped(pid));
    assert!(!s.alternate_on(), "the main screen while stopped");
    let modes = s.modes_now();
    assert!(cooked(&modes), "cooked while stopped: {modes}");
    s.signal(pid, libc::SIGCONT);
    s.wait_for("resumed", 10);
    assert!(s.alternate_on(), "the workbench's screen again");
    let modes = s.modes_now();
    assert!(raw(&modes), "raw again: {modes}");
    s.keys(&["a"]);
    s.wait_for("pose A", 5);
    s.keys(&["q"]);
    assert_eq!(s.exit_status(15), "0", "{}", s.stderr());
    s.assert_restored();
}

#[test]
fn ctrl_z_then_fg_in_a_shell_redraws_the_workbench() {
    if !have_tmux() {
        return;
    }
    let s = Session::shell("ctrlz");
    s.wait_for("$", 10);
    let exit = s.path("exit");
    // Alone on its line: in `quell; echo $?` bash would run the echo as soon as quell stops.
    s.keys(&[QUELL, "Enter"]);
    s.wait_for("Jog", 15);
    s.keys(&["C-z"]);
    s.wait_for("Stopped", 10);
    assert!(!s.alternate_on(), "the shell's screen while suspended");
    s.keys(&["fg", "Enter"]);
    let back = s.wait_for("resumed", 10);
    assert!(back.contains("Jog") && back.contains("IMU"), "{back}");
    assert!(s.alternate_on());
    assert!(raw(&s.modes_now()), "raw again after fg");
    s.keys(&["b"]);
    s.wait_for("pose B", 5);
    s.keys(&["q"]);
    s.wait_for("$ ", 15);
    s.keys(&[&format!("echo $? > {}", exit.display()), "Enter"]);
    wait_until("quell exited", 15, || exit.exists());
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(std::fs::read_to_string(&exit).unwrap().trim(), "0");
    assert!(!s.alternate_on());
}

/// Every goal the bus was sent (joint 1, joint 2), raw counts.
fn goals(emu: &Emulator) -> Vec<(i64, i64)> {
    read_log(&emu.path("log.jsonl"))
        .iter()
        .filter(|v| v["event"] == "sync_write" && v["address"] == 116)
        .map(|v| {
            (
                v["goals"]["1"].as_i64().unwrap(),
                v["goals"]["2"].as_i64().unwrap(),
            )
        })
        .collect()
}

fn read_log(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// How a workbench on servos left standing somewhere went: what it showed (the screen, or
/// stderr when the rig refused to open), whether it came up, and every goal the bus was sent.
struct StandingRun {
    session: Session,
    shown: String,
    came_up: bool,
    goals: Vec<(i64, i64)>,
}

/// The bench profile's servos left standing at `raw` counts: the workbench opened on them, a
/// stop (space) and a quit (q) pressed. `expect`: what the workbench must show first, if it
/// comes up.
fn stand_and_stop(raw: [i64; 2], expect: &str) -> StandingRun {
    let emu = Emulator::start(&[
        "--present",
        &format!("1:{}", raw[0]),
        "--present",
        &format!("2:{}", raw[1]),
    ]);
    let s = Session::quell(
        &format!("still-{}", raw[0]),
        &format!("--profile {BENCH} --port {}", emu.link()),
    );
    let start = Instant::now();
    // Either the rig refuses to open (exit 1, said on stderr) or the workbench comes up.
    let outcome = loop {
        if s.path("exit").exists() {
            break None;
        }
        let text = s.screen();
        if text.contains("Jog") {
            break Some(text);
        }
        assert!(start.elapsed() < Duration::from_secs(15), "neither: {text}");
        std::thread::sleep(Duration::from_millis(100));
    };
    let came_up = outcome.is_some();
    let shown = match outcome {
        Some(_) => {
            let first = s.wait_for(expect, 5);
            s.keys(&["Space"]);
            s.wait_for("stopped", 5);
            s.keys(&["q"]);
            let status = s.exit_status(15);
            assert!(status == "0" || status == "1", "{status}");
            first
        }
        None => {
            assert_eq!(
                s.exit_status(1),
                "1",
                "a refused start is a runtime failure"
            );
            s.stderr()
        }
    };
    StandingRun {
        goals: goals(&emu),
        session: s,
        shown,
        came_up,
    }
}

#[test]
fn servos_standing_away_from_home_are_held_there_on_stop_and_quit() {
    if !have_tmux() {
        return;
    }
    // 2400 counts: about 31° on both joints, inside the bench's 0..90° but not home (0°).
    let run = stand_and_stop([2400, 2400], "Jog");
    assert!(run.came_up, "{}", run.shown);
    assert!(
        !run.goals.is_empty(),
        "the rig held the arm (it streams its goals)"
    );
    assert!(
        run.goals.iter().all(|g| *g == (2400, 2400)),
        "only the standing pose may be commanded (a stop and a quit hold it), got {:?}",
        run.goals.iter().find(|g| **g != (2400, 2400))
    );
    run.session.assert_restored();
}

#[test]
fn servos_standing_outside_their_limits_are_named_and_not_driven() {
    if !have_tmux() {
        return;
    }
    // 1900 counts: about −13° on joint 1, outside the bench's 0..90°.
    let run = stand_and_stop([1900, 2400], "outside its limits");
    assert!(
        run.shown.contains("outside"),
        "the joint outside its limits is named: {}",
        run.shown
    );
    // The rig refuses to open on such servos: the workbench never comes up, nothing is sent.
    assert!(!run.came_up, "the workbench opened on it: {}", run.shown);
    assert!(
        run.goals.is_empty(),
        "a refused start sends no goal: {:?}",
        run.goals
    );
    run.session.assert_restored();
}

#[test]
fn a_rig_fault_is_shown_and_the_session_ends_with_exit_1_naming_the_servo() {
    if !have_tmux() {
        return;
    }
    // Servo 2 stops answering 3 s into the emulator's life, with the workbench idle on it.
    let emu = Emulator::start(&["--fault", "silent:2@3"]);
    let s = Session::quell("fault", &format!("--profile {BENCH} --port {}", emu.link()));
    s.wait_for("Jog", 15);
    let shown = s.wait_for("the rig failed", 15);
    assert!(shown.contains("servo 2"), "{shown}");
    // The state says so, not `idle`, until the session ends.
    let bar = shown.lines().rev().find(|l| !l.trim().is_empty()).unwrap();
    assert!(bar.trim_start().starts_with("fault "), "{bar}");
    s.keys(&["q"]);
    assert_eq!(s.exit_status(15), "1");
    let err = s.stderr();
    assert!(
        err.contains("error: the rig failed: servo 2 (elbow)"),
        "{err}"
    );
    s.assert_restored();
}

#[test]
fn a_recording_with_odd_events_replays_without_a_crash() {
    if !have_tmux() {
        return;
    }
    // A move to no pose, impulses that make no shaper, a window past the end, a survey over
    // 10¹² nodes, a node outside any survey, an empty grid axis.
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/tui/odd-events.mcap"
    );
    let s = Session::quell("odd", &format!("--replay {fixture}"));
    s.wait_for("moves are not sent anywhere", 15);
    for _ in 0..6 {
        s.keys(&[">"]);
    }
    s.wait_for("■ replay", 20);
    s.keys(&["Tab", "Enter", "Tab", "Enter", "Tab", "Enter"]);
    s.keys(&["q"]);
    assert_eq!(s.exit_status(15), "0", "{}", s.stderr());
    assert!(!s.stderr().contains("panicked"), "{}", s.stderr());
    s.assert_restored();
}
