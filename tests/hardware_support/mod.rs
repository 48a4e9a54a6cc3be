//! The virtual servo bus for the hardware tests: a running `quell emulate` stopped by a
//! guard, its JSON log, and helpers shared by the tests that drive the hardware path (a pty
//! to play an IMU bridge on among them).
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should
#![allow(dead_code)] // each test file uses its own part

use std::fs::File;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as StdCommand, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use assert_cmd::Command;
use serde_json::Value;

pub static SERIAL: Mutex<()> = Mutex::new(());

pub const QUELL: &str = env!("CARGO_BIN_EXE_quell");
/// One control tick of the bench profile (200 Hz), s.
pub const TICK_S: f64 = 0.005;

/// A running `quell emulate`; stopped (SIGTERM, then SIGKILL) on drop.
pub struct Emulator {
    pub child: Child,
    dir: tempfile::TempDir,
    pub started: Instant,
}

impl Emulator {
    pub fn start(extra: &[&str]) -> Self {
        let extra: Vec<String> = extra.iter().map(|a| a.to_string()).collect();
        Self::start_in(tempfile::tempdir().unwrap(), &extra)
    }

    /// Started with its files in `dir` (so that `extra` may name paths in it).
    pub fn start_in(dir: tempfile::TempDir, extra: &[String]) -> Self {
        let link = dir.path().join("bus");
        let log = dir.path().join("log.jsonl");
        let child = StdCommand::new(QUELL)
            .arg("emulate")
            .arg("--link")
            .arg(&link)
            .arg("--log")
            .arg(&log)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let started = Instant::now();
        let emulator = Self {
            child,
            dir,
            started,
        };
        while !link.exists() {
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "the emulator made no link"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        emulator
    }

    /// `quell emulate --sim --imu-link` with `extra`: the servos moved by the simulated arm,
    /// its MPU6050 streaming bridge lines on a second virtual port (`imu` in its directory),
    /// once both links are there.
    pub fn coupled(extra: &[&str]) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let imu = dir.path().join("imu").to_string_lossy().into_owned();
        let mut args = vec!["--sim".to_string(), "--imu-link".into(), imu];
        args.extend(extra.iter().map(|a| a.to_string()));
        let emulator = Self::start_in(dir, &args);
        emulator.wait_for_imu();
        emulator
    }

    /// Waits (5 s at most) for the IMU link of an emulator started with `--imu-link` to `imu`
    /// in its directory.
    pub fn wait_for_imu(&self) {
        let deadline = Instant::now() + Duration::from_secs(5);
        while !self.path("imu").exists() {
            assert!(Instant::now() < deadline, "the emulator made no IMU link");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The bench-sim profile as shipped, on this emulator's bus and IMU links, `edit`ed, and
    /// written into its directory.
    pub fn bench_sim(&self, edit: impl FnOnce(String) -> String) -> PathBuf {
        let text = std::fs::read_to_string(Path::new("profiles/bench-sim.toml"))
            .unwrap()
            .replace("\"/tmp/quell-bus\"", &format!("{:?}", self.link()))
            .replace("\"/tmp/quell-imu\"", &format!("{:?}", self.path("imu")));
        let path = self.path("bench-sim.toml");
        std::fs::write(&path, edit(text)).unwrap();
        path
    }

    pub fn link(&self) -> String {
        self.dir.path().join("bus").to_string_lossy().into_owned()
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Every line of the log so far.
    pub fn log(&self) -> Vec<Value> {
        std::fs::read_to_string(self.path("log.jsonl"))
            .unwrap_or_default()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    pub fn events(&self, event: &str) -> Vec<Value> {
        self.log()
            .into_iter()
            .filter(|v| v["event"] == event)
            .collect()
    }

    /// A 10 s move on the bench profile, running in the background (stderr piped), to be
    /// interrupted by the test.
    pub fn long_move_in_background(&self) -> Child {
        StdCommand::new(QUELL)
            .args(["--profile", "bench", "--port", &self.link()])
            .args(["move", "--to", "10,10", "--window", "10"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }

    /// `quell --profile PROFILE --port <link> ARGS…`, with a timeout.
    pub fn quell(&self, profile: &str, args: &[&str]) -> Command {
        let mut c = Command::new(QUELL);
        c.args(["--profile", profile, "--port", &self.link()])
            .args(args)
            .timeout(Duration::from_secs(30));
        c
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        if !terminate(&mut self.child, Duration::from_secs(3)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// SIGTERM to `child`; whether it ended within `grace`.
pub fn terminate(child: &mut Child, grace: Duration) -> bool {
    let _ = quell::sys::signal(child.id(), libc::SIGTERM);
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

/// A profile's text with a patient status timeout and Bus Watchdog: a loaded machine
/// answering late, or a test process descheduled for 166 ms (it happened on CI), is no fault.
pub fn patient(text: String) -> String {
    text.replacen(
        "baud = 1000000\n",
        "baud = 1000000\ntimeout_ms = 250\nwatchdog_ms = 500\n",
        1,
    )
}

pub fn lock() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// The bench profile with one line replaced, written beside the emulator.
pub fn bench_with(emu: &Emulator, name: &str, from: &str, to: &str, nth: usize) -> String {
    let text = std::fs::read_to_string(Path::new("profiles/bench.toml")).unwrap();
    let at = text
        .match_indices(from)
        .nth(nth)
        .expect("line in bench.toml")
        .0;
    let changed = format!("{}{to}{}", &text[..at], &text[at + from.len()..]);
    let path = emu.path(name);
    std::fs::write(&path, changed).unwrap();
    path.to_string_lossy().into_owned()
}

pub fn stderr_of(out: &assert_cmd::assert::Assert) -> String {
    String::from_utf8_lossy(&out.get_output().stderr).into_owned()
}

/// Goal (raw) of each sync write of Goal Position, with its log time.
pub fn goal_stream(emu: &Emulator) -> Vec<(f64, i64, i64)> {
    emu.events("sync_write")
        .iter()
        .filter(|v| v["address"] == 116)
        .map(|v| {
            (
                v["t"].as_f64().unwrap(),
                v["goals"]["1"].as_i64().unwrap(),
                v["goals"]["2"].as_i64().unwrap(),
            )
        })
        .collect()
}

pub fn wait_with_timeout(mut child: Child, limit: Duration) -> std::process::Output {
    let deadline = Instant::now() + limit;
    loop {
        if let Ok(Some(_)) = child.try_wait() {
            return child.wait_with_output().unwrap();
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("the command did not stop within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A pty pair: the master to play a device on (the IMU bridge), the slave (kept open) and
/// its path for the profile.
pub fn pty() -> (File, OwnedFd, String) {
    let (master, slave, path) = quell::sys::open_pty(false).unwrap();
    (File::from(master), slave, path.display().to_string())
}
