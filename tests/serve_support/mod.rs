//! A running `quell serve` for the tests: its stdin to write requests on, its stdout read on a
//! thread into events, and clients on its socket; stopped (SIGTERM, then SIGKILL) on drop.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)] // a test that panics fails, as it should
#![allow(dead_code)] // each test file uses its own part

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

pub const QUELL: &str = env!("CARGO_BIN_EXE_quell");
/// Longest wait for one event: a bound on a hang, not a speed check.
pub const PATIENCE: Duration = Duration::from_secs(120);

/// Lines from a reader, parsed, on a channel.
pub struct Events {
    rx: Receiver<Value>,
    pub seen: Vec<Value>,
    /// Events not taken by `until` yet.
    pending: Vec<Value>,
}

impl Events {
    pub fn of(input: impl std::io::Read + Send + 'static) -> Self {
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(input).lines() {
                let Ok(line) = line else { return };
                let v: Value = serde_json::from_str(&line)
                    .unwrap_or_else(|e| panic!("an event that is no JSON ({e}): {line}"));
                if tx.send(v).is_err() {
                    return;
                }
            }
        });
        Self {
            rx,
            seen: Vec::new(),
            pending: Vec::new(),
        }
    }

    /// The first event not taken yet that `want` accepts (every event is kept in `seen`).
    pub fn until(&mut self, want: impl Fn(&Value) -> bool) -> Value {
        if let Some(i) = self.pending.iter().position(&want) {
            return self.pending.remove(i);
        }
        let deadline = Instant::now() + PATIENCE;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let v = self
                .rx
                .recv_timeout(left)
                .unwrap_or_else(|_| panic!("no such event; seen: {:#?}", self.seen));
            self.seen.push(v.clone());
            if want(&v) {
                return v;
            }
            self.pending.push(v);
        }
    }

    /// The next event about request `id` of kind `event`.
    pub fn about(&mut self, event: &str, id: &str) -> Value {
        self.until(|v| v["event"] == event && v["id"] == id)
    }

    /// The next final event about `id`: its done, error or stopped.
    pub fn outcome(&mut self, id: &str) -> Value {
        self.until(|v| {
            v["id"] == id
                && ["done", "error", "stopped"].contains(&v["event"].as_str().unwrap_or(""))
        })
    }

    /// Whatever arrives within `wait`.
    pub fn drain(&mut self, wait: Duration) -> Vec<Value> {
        let mut out = Vec::new();
        out.append(&mut self.pending);
        while let Ok(v) = self.rx.recv_timeout(wait) {
            self.seen.push(v.clone());
            out.push(v);
        }
        out
    }
}

pub struct Served {
    pub child: Child,
    stdin: Option<ChildStdin>,
    pub events: Events,
    /// What it wrote on stderr so far (also passed on to the test's own stderr).
    stderr: Arc<Mutex<String>>,
}

/// A thread that keeps what `input` says, passing it on to the test's stderr.
pub fn keep_stderr(input: impl std::io::Read + Send + 'static) -> Arc<Mutex<String>> {
    let kept = Arc::new(Mutex::new(String::new()));
    let into = kept.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(input).lines() {
            let Ok(line) = line else { return };
            eprintln!("{line}");
            let mut kept = into.lock().unwrap();
            kept.push_str(&line);
            kept.push('\n');
        }
    });
    kept
}

impl Served {
    /// `quell [GLOBAL…] serve ARGS…`, once it is ready.
    pub fn start(global: &[&str], args: &[&str]) -> Self {
        let mut command = Command::new(QUELL);
        command.args(global).arg("serve").args(args);
        Self::spawn(command)
    }

    /// `command` (a `quell serve`, however it is started) with its stdin, stdout and stderr
    /// piped, once it is ready.
    pub fn spawn(mut command: Command) -> Self {
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stdin = child.stdin.take();
        let events = Events::of(child.stdout.take().unwrap());
        let stderr = keep_stderr(child.stderr.take().unwrap());
        let mut served = Self {
            child,
            stdin,
            events,
            stderr,
        };
        let ready = served.events.until(|v| v["event"] == "ready");
        assert_eq!(ready["client"], 0, "{ready}");
        served
    }

    pub fn send(&mut self, line: &str) {
        let stdin = self.stdin.as_mut().unwrap();
        stdin.write_all(line.as_bytes()).unwrap();
        stdin.write_all(b"\n").unwrap();
        stdin.flush().unwrap();
    }

    /// What it has written on stderr so far.
    pub fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }

    /// Closes stdin: the end of input.
    pub fn close_stdin(&mut self) {
        self.stdin.take();
    }

    /// Waits (bounded) for the process to end; its exit code.
    pub fn wait(&mut self) -> Option<i32> {
        let deadline = Instant::now() + PATIENCE;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status.code();
            }
            assert!(Instant::now() < deadline, "the service did not end");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    pub fn signal(&self, sig: i32) {
        quell::sys::signal(self.child.id(), sig).unwrap();
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        if !super::hardware_support::terminate(&mut self.child, Duration::from_secs(5)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A client on the service's socket.
pub struct Client {
    stream: UnixStream,
    pub events: Events,
    pub ready: Value,
}

impl Client {
    pub fn connect(path: &Path) -> Self {
        let deadline = Instant::now() + PATIENCE;
        let stream = loop {
            match UnixStream::connect(path) {
                Ok(s) => break s,
                Err(e) => {
                    assert!(Instant::now() < deadline, "cannot connect: {e}");
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        };
        let mut events = Events::of(stream.try_clone().unwrap());
        let ready = events.until(|v| v["event"] == "ready");
        Self {
            stream,
            events,
            ready,
        }
    }

    pub fn send(&mut self, line: &str) {
        self.stream.write_all(line.as_bytes()).unwrap();
        self.stream.write_all(b"\n").unwrap();
    }
}

/// A connection to the service: stdin and stdout, or a socket client.
pub trait Conn {
    fn send(&mut self, line: &str);
    fn events(&mut self) -> &mut Events;
}

impl Conn for Served {
    fn send(&mut self, line: &str) {
        Served::send(self, line);
    }
    fn events(&mut self) -> &mut Events {
        &mut self.events
    }
}

impl Conn for Client {
    fn send(&mut self, line: &str) {
        Client::send(self, line);
    }
    fn events(&mut self) -> &mut Events {
        &mut self.events
    }
}

/// `quell survey` (the profile's grid): a map for the tests, written to `path`.
pub fn survey(global: &[&str], path: &Path) {
    let out = Command::new(QUELL)
        .args(global)
        .args(["survey", "--quiet", "--out"])
        .arg(path)
        .output()
        .unwrap();
    assert!(out.status.success(), "survey: {out:?}");
}

/// `quell move … --json`'s report.
pub fn quell_move(global: &[&str], args: &[&str]) -> Value {
    let out = Command::new(QUELL)
        .args(global)
        .args(["move", "--quiet", "--json"])
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "move: {out:?}");
    serde_json::from_slice(&out.stdout).unwrap()
}
