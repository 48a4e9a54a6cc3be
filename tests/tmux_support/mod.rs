//! tmux for the workbench tests: a detached 160 × 48 session running a script, its screen read
//! and keys sent, killed on drop. Shared by the tests that run the workbench as a user does.
#![allow(dead_code)] // each test file uses its own part of it

use std::process::Command;
use std::time::{Duration, Instant};

/// Runs `tmux ARGS`; its stdout.
pub fn tmux(args: &[&str]) -> String {
    let out = Command::new("tmux").args(args).output().expect("tmux runs");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Whether tmux is here; on CI it must be (`.ci/run` installs it).
pub fn have_tmux() -> bool {
    if Command::new("tmux").arg("-V").output().is_ok() {
        return true;
    }
    assert!(std::env::var_os("CI").is_none(), "tmux is missing on CI");
    eprintln!("skipped: tmux is not installed");
    false
}

/// A detached 160 × 48 tmux session named `name` running `script`.
pub fn start_session(name: &str, script: &str) {
    tmux(&[
        "new-session",
        "-d",
        "-s",
        name,
        "-x",
        "160",
        "-y",
        "48",
        script,
    ]);
}

/// What the session's pane shows.
pub fn screen(name: &str) -> String {
    tmux(&["capture-pane", "-p", "-t", name])
}

/// Waits until the session's screen shows `needle` (or panics with what it shows).
pub fn wait_for(name: &str, needle: &str, timeout_s: u64) -> String {
    let start = Instant::now();
    loop {
        let text = screen(name);
        if text.contains(needle) {
            return text;
        }
        if start.elapsed() > Duration::from_secs(timeout_s) {
            panic!("'{needle}' did not appear within {timeout_s} s; the screen:\n{text}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A session that is killed on drop.
pub struct Pane {
    pub name: String,
}

impl Pane {
    pub fn start(name: String, script: &str) -> Self {
        start_session(&name, script);
        Self { name }
    }

    pub fn screen(&self) -> String {
        screen(&self.name)
    }

    pub fn keys(&self, keys: &[&str]) {
        let mut args = vec!["send-keys", "-t", &self.name];
        args.extend_from_slice(keys);
        tmux(&args);
    }

    /// Waits until the screen shows `needle` (or panics with what it shows).
    pub fn wait_for(&self, needle: &str, timeout_s: u64) -> String {
        wait_for(&self.name, needle, timeout_s)
    }
}

impl Drop for Pane {
    fn drop(&mut self) {
        tmux(&["kill-session", "-t", &self.name]);
    }
}
