//! The service's clients: stdin/stdout (client 0) and the connections to its Unix socket, each
//! read and written on threads of its own, so that a slow or silent client never holds up the
//! control loop. Everything a client sends reaches the loop as [`Inbound`] on one channel.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Instant;

use anyhow::{Context, anyhow};
use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};

use super::protocol::MAX_LINE;

/// Events a client may fall behind by before it is dropped (its reader stops being heard).
const OUTBOX: usize = 4096;

/// What reaches the service loop from its clients.
#[derive(Debug)]
pub enum Inbound {
    /// A client came: where its events go.
    Connected {
        client: usize,
        outbox: Outbox,
        writer: JoinHandle<()>,
    },
    /// A line (without its newline), and when it was read; `Err` for a line that is not text
    /// or too long.
    Line {
        client: usize,
        line: Result<String, String>,
        at: Instant,
    },
    /// The client's input ended (stdin closed, the connection gone).
    Closed { client: usize },
}

/// One client's events, written by its own thread.
#[derive(Debug, Clone)]
pub struct Outbox(Sender<String>);

impl Outbox {
    /// Queues a line; false when the client is gone or too far behind.
    pub fn send(&self, line: String) -> bool {
        match self.0.try_send(line) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
        }
    }
}

/// A writer thread for `out`, one line at a time, flushed.
fn writer(
    name: String,
    mut out: impl Write + Send + 'static,
) -> std::io::Result<(Outbox, JoinHandle<()>)> {
    let (tx, rx): (Sender<String>, Receiver<String>) = bounded(OUTBOX);
    let handle = std::thread::Builder::new().name(name).spawn(move || {
        for line in rx {
            let written = out
                .write_all(line.as_bytes())
                .and_then(|()| out.write_all(b"\n"))
                .and_then(|()| out.flush());
            if written.is_err() {
                return;
            }
        }
    })?;
    Ok((Outbox(tx), handle))
}

/// A reader thread: each line of `input` to `inbox`, then `Closed`.
fn reader(
    name: String,
    client: usize,
    input: impl Read + Send + 'static,
    inbox: Sender<Inbound>,
) -> std::io::Result<()> {
    std::thread::Builder::new().name(name).spawn(move || {
        let mut input = BufReader::new(input);
        let mut buf = Vec::new();
        loop {
            buf.clear();
            let read = (&mut input)
                .take(MAX_LINE as u64 + 1)
                .read_until(b'\n', &mut buf);
            let at = Instant::now();
            match read {
                Ok(0) | Err(_) => break,
                Ok(_) => {}
            }
            let line = if buf.last() != Some(&b'\n') && buf.len() > MAX_LINE {
                if skip_line(&mut input).is_err() {
                    break;
                }
                Err(format!("a request line is at most {MAX_LINE} bytes"))
            } else {
                while buf.last().is_some_and(|b| *b == b'\n' || *b == b'\r') {
                    buf.pop();
                }
                if buf.iter().all(u8::is_ascii_whitespace) {
                    continue;
                }
                String::from_utf8(std::mem::take(&mut buf))
                    .map_err(|_| "not JSON: the line is not UTF-8 text".to_string())
            };
            if inbox.send(Inbound::Line { client, line, at }).is_err() {
                return;
            }
        }
        let _ = inbox.send(Inbound::Closed { client });
    })?;
    Ok(())
}

/// Skips to the end of the line, a buffer at a time (an overlong line is not kept).
fn skip_line(input: &mut impl BufRead) -> std::io::Result<()> {
    loop {
        let buf = input.fill_buf()?;
        if buf.is_empty() {
            return Ok(());
        }
        match buf.iter().position(|&b| b == b'\n') {
            Some(end) => {
                input.consume(end + 1);
                return Ok(());
            }
            None => {
                let all = buf.len();
                input.consume(all);
            }
        }
    }
}

/// Client 0: stdin and stdout.
pub fn stdio(inbox: &Sender<Inbound>) -> std::io::Result<()> {
    let (outbox, writer) = writer("quell-stdout".into(), std::io::stdout())?;
    let _ = inbox.send(Inbound::Connected {
        client: 0,
        outbox,
        writer,
    });
    reader("quell-stdin".into(), 0, std::io::stdin(), inbox.clone())
}

/// The Unix socket the service listens on; the file is removed when it is dropped.
pub struct Socket {
    path: PathBuf,
}

impl Socket {
    /// Listens on `path`, each connection a client (1, 2, …). A socket file left by a
    /// service that died is replaced; one a live service answers on, or a file that is no
    /// socket, is refused.
    pub fn listen(path: &Path, inbox: &Sender<Inbound>) -> anyhow::Result<Self> {
        use std::os::unix::fs::FileTypeExt;
        let shown = super::super::terminal::shown(&path.display().to_string());
        if let Ok(meta) = std::fs::symlink_metadata(path) {
            if !meta.file_type().is_socket() {
                return Err(anyhow!(
                    "--socket {shown}: the file is there and is no socket"
                ));
            }
            if UnixStream::connect(path).is_ok() {
                return Err(anyhow!(
                    "--socket {shown}: another service is listening there"
                ));
            }
            std::fs::remove_file(path)
                .with_context(|| format!("--socket {shown}: cannot replace the stale socket"))?;
        }
        let listener =
            UnixListener::bind(path).with_context(|| format!("--socket {shown}: cannot listen"))?;
        let inbox = inbox.clone();
        std::thread::Builder::new()
            .name("quell-socket".into())
            .spawn(move || {
                for (n, stream) in listener.incoming().enumerate() {
                    let Ok(stream) = stream else { continue };
                    let client = n + 1;
                    let Ok(write) = stream.try_clone() else {
                        continue;
                    };
                    let Ok((outbox, writer)) = writer(format!("quell-out-{client}"), write) else {
                        continue;
                    };
                    let connected = Inbound::Connected {
                        client,
                        outbox,
                        writer,
                    };
                    if inbox.send(connected).is_err() {
                        return;
                    }
                    let name = format!("quell-in-{client}");
                    if reader(name, client, stream, inbox.clone()).is_err() {
                        let _ = inbox.send(Inbound::Closed { client });
                    }
                }
            })?;
        Ok(Self {
            path: path.to_owned(),
        })
    }
}

impl Drop for Socket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
