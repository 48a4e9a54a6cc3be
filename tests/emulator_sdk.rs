//! `quell emulate` checked from outside: ROBOTIS's own Python SDK (`dynamixel_sdk`) probes the
//! virtual bus against the e-manual (tests/fixtures/emulate/probes.py), and a second emulator
//! may not take over a link that one serves.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should

mod hardware_support;

use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const QUELL: &str = env!("CARGO_BIN_EXE_quell");

/// A running `quell emulate` on `DIR/bus`; stopped (SIGTERM, then SIGKILL) on drop.
struct Emulator {
    child: Child,
    link: PathBuf,
}

impl Emulator {
    fn start(dir: &Path) -> Self {
        let link = dir.join("bus");
        let child = Command::new(QUELL)
            .arg("emulate")
            .arg("--link")
            .arg(&link)
            .arg("--log")
            .arg(dir.join("log.jsonl"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let started = Instant::now();
        while std::fs::read_link(&link).is_err() {
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "the emulator made no link"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        Self { child, link }
    }

    /// SIGTERM, and its exit within 3 s.
    fn stop(&mut self) -> bool {
        hardware_support::terminate(&mut self.child, Duration::from_secs(3))
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        if !self.stop() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Whether `python3` can import `dynamixel_sdk`; without it the probes cannot run.
fn sdk_available() -> bool {
    Command::new("python3")
        .args(["-c", "import dynamixel_sdk"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn robotis_sdk_finds_the_virtual_bus_as_the_e_manual_describes() {
    if !sdk_available() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have ROBOTIS's SDK: pip install dynamixel-sdk"
        );
        eprintln!("skipped: python3 cannot import dynamixel_sdk (pip install dynamixel-sdk)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let emu = Emulator::start(dir.path());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/emulate/probes.py");
    let mut child = Command::new("python3")
        .arg(&script)
        .arg(&emu.link)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(180);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("the probes did not finish within 180 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stdout = String::new();
    let mut stderr = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    let deviations: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("DEVIATION"))
        .collect();
    assert!(
        status.success() && deviations.is_empty(),
        "{status}: {deviations:#?}\n{stdout}\n{stderr}"
    );
    let probes = stdout.lines().filter(|l| l.starts_with("ok ")).count();
    assert!(probes >= 100, "only {probes} probes ran:\n{stdout}");
    assert!(stdout.contains("0 deviations: none"), "{stdout}");
    // The log tells refused writes from writes: Model Number was never written.
    let log = std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        lines.iter().any(|l| l["event"] == "write_refused"
            && l["address"] == 0
            && l["value"] == 7
            && l["error"] == "access error"),
        "{log}"
    );
    assert!(
        !lines
            .iter()
            .any(|l| l["event"] == "write" && l["address"] == 0),
        "{log}"
    );
}

/// A Ping of ID 1 written straight to the pty, and whether a status packet comes back.
fn ping_answers(link: &Path) -> bool {
    let mut port = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(link)
        .unwrap();
    // Raw mode: no echo or line editing on the client's side either.
    quell::sys::set_raw(std::os::fd::AsRawFd::as_raw_fd(&port)).unwrap();
    port.write_all(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E])
        .unwrap();
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline && got.len() < 14 {
        let mut buf = [0u8; 64];
        match port.read(&mut buf) {
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => panic!("{e}"),
        }
    }
    got.len() >= 14 && got[..5] == [0xFF, 0xFF, 0xFD, 0x00, 0x01] && got[7] == 0x55
}

#[test]
fn a_second_emulator_is_refused_and_the_first_keeps_its_link() {
    let dir = tempfile::tempdir().unwrap();
    let first = Emulator::start(dir.path());
    let target = std::fs::read_link(&first.link).unwrap();
    let out = Command::new(QUELL)
        .arg("emulate")
        .arg("--link")
        .arg(&first.link)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("pid {}", first.child.id())) && stderr.contains("already served"),
        "{stderr}"
    );
    assert_eq!(std::fs::read_link(&first.link).unwrap(), target);
    assert!(ping_answers(&first.link), "the first emulator still serves");
}

#[test]
fn an_emulator_leaves_a_link_that_no_longer_points_at_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut emu = Emulator::start(dir.path());
    let elsewhere = dir.path().join("elsewhere");
    std::fs::write(&elsewhere, "").unwrap();
    std::fs::remove_file(&emu.link).unwrap();
    std::os::unix::fs::symlink(&elsewhere, &emu.link).unwrap();
    assert!(emu.stop(), "the emulator did not stop on SIGTERM");
    assert_eq!(std::fs::read_link(&emu.link).unwrap(), elsewhere);
    assert!(!dir.path().join("bus.lock").exists(), "its lock is gone");
}
