//! The service's clients: stdin/stdout (client 0) and the connections to its Unix socket, each
//! read and written on threads of its own, so that a slow or silent client never holds up the
//! control loop. Everything a client sends reaches the loop as [`Inbound`] on one channel; what
//! waits to be written to a client is bounded in bytes ([`OUTBOX_BYTES`]).

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use crossbeam_channel::{Receiver, Sender, bounded, unbounded};

use super::protocol::MAX_LINE;

/// Bytes of events a client may have waiting to be written before it is dropped (a single
/// larger event, such as a long trajectory's `done`, is let through alone).
pub const OUTBOX_BYTES: usize = 8 << 20;
/// How long a socket client's write may block before its writer looks whether the client was
/// dropped meanwhile.
const WRITE_TIMEOUT: Duration = Duration::from_millis(100);
/// How long the last word to a dropped client is tried.
const LAST_WORD: Duration = Duration::from_secs(5);
/// How long the check whether a service answers on a socket path waits for it.
pub const LIVENESS: Duration = Duration::from_secs(1);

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

/// What a writer thread is given.
#[derive(Debug)]
enum Out {
    /// An event line, its newline included.
    Line(String),
    /// The last line to a client that was dropped: written if it can be, then the connection
    /// is closed.
    Last(String),
}

/// One client's events, written by its own thread; at most [`OUTBOX_BYTES`] wait.
#[derive(Debug, Clone)]
pub struct Outbox {
    tx: Sender<Out>,
    /// Bytes queued and not yet written (the line being written included).
    queued: Arc<AtomicUsize>,
    /// Set once the client is dropped: its writer writes nothing but the last word.
    dropped: Arc<AtomicBool>,
    /// A socket client's connection, to stop hearing it once it is dropped.
    stream: Option<Arc<UnixStream>>,
}

/// What became of a line sent to a client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sent {
    Queued,
    /// The client is gone (its writer ended).
    Gone,
    /// It is not reading: this many bytes wait already, and the line would pass
    /// [`OUTBOX_BYTES`].
    Overflow {
        queued: usize,
    },
}

impl Outbox {
    /// Queues a line, unless the client is gone or would have more than [`OUTBOX_BYTES`]
    /// waiting.
    pub fn send(&self, mut line: String) -> Sent {
        line.push('\n');
        let n = line.len();
        let before = self.queued.fetch_add(n, Ordering::SeqCst);
        if before > 0 && before.saturating_add(n) > OUTBOX_BYTES {
            self.queued.fetch_sub(n, Ordering::SeqCst);
            return Sent::Overflow { queued: before };
        }
        match self.tx.send(Out::Line(line)) {
            Ok(()) => Sent::Queued,
            Err(_) => {
                self.queued.fetch_sub(n, Ordering::SeqCst);
                Sent::Gone
            }
        }
    }

    /// Drops the client: what waits for it is thrown away, `line` is written if it can be
    /// (within [`LAST_WORD`]) and the connection closed. Its requests are no longer heard.
    pub fn drop_with(&self, mut line: String) {
        self.dropped.store(true, Ordering::SeqCst);
        if let Some(s) = &self.stream {
            // The reader sees the end of its input; the client's own writes fail.
            let _ = s.shutdown(std::net::Shutdown::Read);
        }
        line.push('\n');
        let _ = self.tx.send(Out::Last(line));
    }
}

/// How far a line got.
enum Put {
    Whole,
    /// Given up (the client dropped, or the deadline passed); whether part of it went out.
    Abandoned {
        partly: bool,
    },
}

/// Writes `bytes`, retrying a write that timed out until `give_up` says so or `deadline`
/// passes.
fn put(
    out: &mut impl Write,
    bytes: &[u8],
    give_up: &dyn Fn() -> bool,
    deadline: Option<Instant>,
) -> std::io::Result<Put> {
    let mut rest = bytes;
    while !rest.is_empty() {
        match out.write(rest) {
            Ok(0) => return Err(ErrorKind::WriteZero.into()),
            Ok(n) => rest = rest.get(n..).unwrap_or_default(),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                if give_up() || deadline.is_some_and(|d| Instant::now() >= d) {
                    return Ok(Put::Abandoned {
                        partly: rest.len() < bytes.len(),
                    });
                }
            }
            Err(e) => return Err(e),
        }
    }
    out.flush()?;
    Ok(Put::Whole)
}

/// A writer thread for `out`, one line at a time, flushed; `stream` is the socket `out`
/// writes to (its writes then time out, so that a client that is dropped while a write is
/// blocked is left at once), closed when the writer ends.
fn writer(
    name: String,
    mut out: impl Write + Send + 'static,
    stream: Option<UnixStream>,
) -> std::io::Result<(Outbox, JoinHandle<()>)> {
    let (tx, rx): (Sender<Out>, Receiver<Out>) = unbounded();
    let queued = Arc::new(AtomicUsize::new(0));
    let dropped = Arc::new(AtomicBool::new(false));
    let stream = stream.map(Arc::new);
    if let Some(s) = &stream {
        s.set_write_timeout(Some(WRITE_TIMEOUT))?;
    }
    let outbox = Outbox {
        tx,
        queued: queued.clone(),
        dropped: dropped.clone(),
        stream: stream.clone(),
    };
    let handle = std::thread::Builder::new().name(name).spawn(move || {
        let is_dropped = || dropped.load(Ordering::SeqCst);
        // Whether a line was cut off: the last word then starts on a line of its own.
        let mut cut = false;
        for item in rx {
            match item {
                Out::Line(line) => {
                    let put = if is_dropped() {
                        Ok(Put::Abandoned { partly: false })
                    } else {
                        put(&mut out, line.as_bytes(), &is_dropped, None)
                    };
                    queued.fetch_sub(line.len(), Ordering::SeqCst);
                    match put {
                        Ok(Put::Whole) => {}
                        Ok(Put::Abandoned { partly }) => cut |= partly,
                        Err(_) => break,
                    }
                }
                Out::Last(line) => {
                    let line = if cut { format!("\n{line}") } else { line };
                    let deadline = Instant::now() + LAST_WORD;
                    let _ = put(&mut out, line.as_bytes(), &|| false, Some(deadline));
                    break;
                }
            }
        }
        if let Some(s) = &stream {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    })?;
    Ok((outbox, handle))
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
                // A byte order mark is left out (an editor's, a Windows tool's).
                if buf.starts_with(BOM) {
                    buf.drain(..BOM.len());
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

/// UTF-8's byte order mark.
const BOM: &[u8] = b"\xEF\xBB\xBF";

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
    let (outbox, writer) = writer("quell-stdout".into(), std::io::stdout(), None)?;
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
    /// service that died is replaced; one a live service answers on (or does not answer on
    /// within [`LIVENESS`]), or a file that is no socket, is refused. The socket is its
    /// owner's alone (mode 0600, whatever the umask) from before anyone can connect.
    pub fn listen(path: &Path, inbox: &Sender<Inbound>) -> anyhow::Result<Self> {
        use std::os::unix::fs::FileTypeExt;
        let shown = super::super::terminal::shown(&path.display().to_string());
        if let Ok(meta) = std::fs::symlink_metadata(path) {
            if !meta.file_type().is_socket() {
                return Err(anyhow!(
                    "--socket {shown}: the file is there and is no socket"
                ));
            }
            match liveness(path) {
                Liveness::Stale => std::fs::remove_file(path).with_context(|| {
                    format!("--socket {shown}: cannot replace the stale socket")
                })?,
                Liveness::Answers => {
                    return Err(anyhow!(
                        "--socket {shown}: another service is listening there"
                    ));
                }
                Liveness::Silent => {
                    return Err(anyhow!(
                        "--socket {shown}: a service is listening there but does not take a \
                         connection within {} s (its queue is full, or it hangs): stop it, or \
                         choose another path",
                        LIVENESS.as_secs_f64()
                    ));
                }
                Liveness::Unknown(e) => {
                    return Err(anyhow!(
                        "--socket {shown}: cannot tell whether a service is listening there \
                         ({e}); remove the file if none is"
                    ));
                }
            }
        }
        let listener =
            bind_private(path).with_context(|| format!("--socket {shown}: cannot listen"))?;
        let inbox = inbox.clone();
        std::thread::Builder::new()
            .name("quell-socket".into())
            .spawn(move || {
                for (n, stream) in listener.incoming().enumerate() {
                    let Ok(stream) = stream else { continue };
                    let client = n + 1;
                    let (Ok(write), Ok(close)) = (stream.try_clone(), stream.try_clone()) else {
                        continue;
                    };
                    let Ok((outbox, writer)) =
                        writer(format!("quell-out-{client}"), write, Some(close))
                    else {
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

/// Whether a service listens on a socket file.
enum Liveness {
    /// Nobody: the file was left by a service that died.
    Stale,
    Answers,
    /// A connection was neither taken nor refused within [`LIVENESS`] (a full queue).
    Silent,
    /// The connection failed otherwise (no permission, say).
    Unknown(std::io::Error),
}

/// Tries a connection to `path` for [`LIVENESS`] at most: a connect to a listener whose queue
/// is full blocks until it takes one, so it is tried on a thread of its own (left behind when
/// it does not return).
fn liveness(path: &Path) -> Liveness {
    let (tx, rx) = bounded(1);
    let target = path.to_owned();
    let spawned = std::thread::Builder::new()
        .name("quell-socket-check".into())
        .spawn(move || {
            let _ = tx.send(UnixStream::connect(&target).map(drop));
        });
    if let Err(e) = spawned {
        return Liveness::Unknown(e);
    }
    match rx.recv_timeout(LIVENESS) {
        Ok(Ok(())) => Liveness::Answers,
        Ok(Err(e)) if e.kind() == ErrorKind::ConnectionRefused => Liveness::Stale,
        Ok(Err(e)) => Liveness::Unknown(e),
        Err(_) => Liveness::Silent,
    }
}

/// Binds a socket at `path` that only its owner may connect to: bound in a private (0700)
/// directory beside `path`, made 0600 there, then renamed into place, so that it is never
/// reachable with the umask's permissions.
fn bind_private(path: &Path) -> std::io::Result<UnixListener> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let private = tempfile::Builder::new().prefix(".q").tempdir_in(dir)?;
    std::fs::set_permissions(private.path(), std::fs::Permissions::from_mode(0o700))?;
    let inside = private.path().join("s");
    let listener = UnixListener::bind(&inside)?;
    std::fs::set_permissions(&inside, std::fs::Permissions::from_mode(0o600))?;
    std::fs::rename(&inside, path)?;
    Ok(listener)
}

impl Drop for Socket {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}
