//! The calls into the operating system that Rust cannot check, each wrapped once into a safe
//! function with its SAFETY note: terminal modes, pseudo-terminals, the i2c and termios
//! ioctls, scheduling, signals, free space, CPU time. Everywhere else quell denies `unsafe`
//! (`[lints]` in Cargo.toml).
#![allow(unsafe_code)]

use std::ffi::{CStr, CString};
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::Duration;

fn check(r: libc::c_int) -> io::Result<libc::c_int> {
    if r < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(r)
    }
}

/// The terminal modes of `fd`; `None` when it is not a terminal.
pub(crate) fn terminal_modes(fd: RawFd) -> Option<libc::termios> {
    // SAFETY: tcgetattr writes a termios on success; it is only read then.
    let mut modes: libc::termios = unsafe { std::mem::zeroed() };
    (unsafe { libc::tcgetattr(fd, &mut modes) } == 0).then_some(modes)
}

/// Writes `sequence` to stdout and puts back `modes` on the terminal `fd` (when one was saved):
/// async-signal-safe calls only, for a signal handler.
pub(crate) fn restore_terminal(sequence: &[u8], fd: &AtomicI32, modes: &OnceLock<libc::termios>) {
    // SAFETY: write(2) and tcsetattr(3) are async-signal-safe; the buffer is valid for its
    // length and the termios lives as long as the OnceLock that holds it.
    unsafe {
        libc::write(
            libc::STDOUT_FILENO,
            sequence.as_ptr().cast(),
            sequence.len(),
        );
        let fd = fd.load(Ordering::SeqCst);
        if let Some(modes) = modes.get()
            && fd >= 0
        {
            libc::tcsetattr(fd, libc::TCSANOW, modes);
        }
    }
}

/// On SIGABRT: the terminal restored (see [`restore_terminal`]), then the default action.
pub(crate) fn restore_terminal_on_abort(
    sequence: &'static [u8],
    fd: &'static AtomicI32,
    modes: &'static OnceLock<libc::termios>,
) -> io::Result<signal_hook::SigId> {
    // SAFETY: the action only calls async-signal-safe functions (restore_terminal;
    // emulate_default_handler is documented async-signal-safe).
    unsafe {
        signal_hook::low_level::register(signal_hook::consts::SIGABRT, move || {
            restore_terminal(sequence, fd, modes);
            let _ = signal_hook::low_level::emulate_default_handler(signal_hook::consts::SIGABRT);
        })
    }
}

/// What stderr is told when a second signal arrives during an orderly stop, and when one
/// ends it.
const SECOND_SIGNAL: &[u8] = b"quell: another signal: still stopping in order, saving what is \
finished (a third signal, a second or more after the first, ends quell at once)\n";
const THIRD_SIGNAL: &[u8] = b"quell: a third signal: ending at once; what was not yet saved is \
lost\n";
/// Signals this close after the first are one request, however many (`timeout` signals its
/// child and then the child's group; a key held down repeats), ns.
const SIGNAL_BURST_NS: u64 = 1_000_000_000;

/// CLOCK_MONOTONIC in ns (async-signal-safe).
fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime(2) is async-signal-safe and writes the timespec we own.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// The signals a command has had, shared by its handlers.
#[derive(Debug, Default)]
pub struct SignalCount {
    /// How many arrived.
    pub count: std::sync::atomic::AtomicUsize,
    /// The number of the last one (0: none).
    pub last: std::sync::atomic::AtomicUsize,
    /// When the first came, CLOCK_MONOTONIC ns.
    first_ns: std::sync::atomic::AtomicU64,
}

/// Catches `sig` into `counted`: the first asks for an orderly stop (the command polls
/// `last`); a second says on stderr that the stop goes on; a third or later, once a second
/// has passed since the first, says so and ends the process at once (exit 1). A burst of
/// signals within that second is one request.
pub fn count_signal(
    sig: libc::c_int,
    counted: std::sync::Arc<SignalCount>,
) -> io::Result<signal_hook::SigId> {
    let action = move || {
        let now = monotonic_ns();
        let _ = counted
            .first_ns
            .compare_exchange(0, now, Ordering::SeqCst, Ordering::SeqCst);
        counted.last.store(sig as usize, Ordering::SeqCst);
        let n = counted.count.fetch_add(1, Ordering::SeqCst) + 1;
        let say = |text: &[u8]| {
            // SAFETY: write(2) is async-signal-safe; the buffer is valid for its length.
            unsafe {
                libc::write(libc::STDERR_FILENO, text.as_ptr().cast(), text.len());
            }
        };
        let since_first = now.saturating_sub(counted.first_ns.load(Ordering::SeqCst));
        if n == 2 {
            say(SECOND_SIGNAL);
        } else if n >= 3 && since_first >= SIGNAL_BURST_NS {
            say(THIRD_SIGNAL);
            signal_hook::low_level::exit(1);
        }
    };
    // SAFETY: the action only uses atomics, clock_gettime(2), write(2) and _exit(2), all
    // async-signal-safe, and allocates nothing.
    unsafe { signal_hook::low_level::register(sig, action) }
}

/// SCHED_FIFO at `priority` and a 1 ns timer slack for the calling thread. Needs CAP_SYS_NICE
/// or an rtprio limit.
#[cfg(target_os = "linux")]
pub(crate) fn realtime_priority(priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscalls on the calling thread (pid 0) with a valid parameter.
    let ok = unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong);
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0
    };
    if ok {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Normal scheduling again for the calling thread.
#[cfg(target_os = "linux")]
pub(crate) fn normal_priority() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a plain syscall on the calling thread with a valid parameter.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
    }
}

/// A pseudo-terminal: the master (non-blocking if asked) and the slave (raw: no echo, no line
/// editing until its user sets its own modes), with the slave's path.
pub fn open_pty(nonblocking_master: bool) -> io::Result<(OwnedFd, OwnedFd, PathBuf)> {
    // SAFETY: plain libc calls on descriptors this function owns (each wrapped in an OwnedFd
    // at once); every result is checked; the name buffer is as long as we say and ptsname_r
    // NUL-terminates it.
    unsafe {
        let m = check(libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY))?;
        let master = OwnedFd::from_raw_fd(m);
        check(libc::grantpt(m))?;
        check(libc::unlockpt(m))?;
        let mut name = [0 as libc::c_char; 128];
        let r = libc::ptsname_r(m, name.as_mut_ptr(), name.len());
        if r != 0 {
            return Err(io::Error::from_raw_os_error(r));
        }
        let path = PathBuf::from(CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned());
        let s = check(libc::open(name.as_ptr(), libc::O_RDWR | libc::O_NOCTTY))?;
        let slave = OwnedFd::from_raw_fd(s);
        set_raw(s)?;
        if nonblocking_master {
            let flags = check(libc::fcntl(m, libc::F_GETFL))?;
            check(libc::fcntl(m, libc::F_SETFL, flags | libc::O_NONBLOCK))?;
        }
        Ok((master, slave, path))
    }
}

/// Raw mode on the terminal `fd`: no echo, no line editing, bytes as they come.
pub fn set_raw(fd: RawFd) -> io::Result<()> {
    // SAFETY: termios calls on an open descriptor with a termios we own.
    unsafe {
        let mut tio: libc::termios = std::mem::zeroed();
        check(libc::tcgetattr(fd, &mut tio))?;
        libc::cfmakeraw(&mut tio);
        check(libc::tcsetattr(fd, libc::TCSANOW, &tio))?;
    }
    Ok(())
}

/// Waits up to `timeout` for bytes on `fd` and reads what is there (0 on a timeout or an
/// interrupted wait).
pub(crate) fn read_within(fd: &OwnedFd, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
    let mut pfd = libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // Microseconds matter here (a reply is due after its wire time): ppoll, not poll.
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: one valid pollfd and timespec; buf is valid for its length.
    unsafe {
        let ready = libc::ppoll(&mut pfd, 1, &ts, std::ptr::null());
        if ready < 0 {
            let e = io::Error::last_os_error();
            return if e.kind() == io::ErrorKind::Interrupted {
                Ok(0)
            } else {
                Err(e)
            };
        }
        if ready == 0 || pfd.revents & libc::POLLIN == 0 {
            return Ok(0);
        }
        let n = libc::read(pfd.fd, buf.as_mut_ptr().cast(), buf.len());
        if n < 0 {
            let e = io::Error::last_os_error();
            return match e.kind() {
                io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(0),
                _ => Err(e),
            };
        }
        Ok(n as usize)
    }
}

/// One write(2) of `bytes` to `fd`: the bytes written, or the error.
pub(crate) fn write_once(fd: &OwnedFd, bytes: &[u8]) -> io::Result<usize> {
    // SAFETY: bytes is valid for its length; the fd is open (borrowed from its owner).
    let n = unsafe { libc::write(fd.as_raw_fd(), bytes.as_ptr().cast(), bytes.len()) };
    if n >= 0 {
        Ok(n as usize)
    } else {
        Err(io::Error::last_os_error())
    }
}

/// The termios2 of `fd` (TCGETS2: on a pty master, the slave's settings, its bit rate
/// included); `None` when the ioctl fails.
pub(crate) fn termios2(fd: &OwnedFd) -> Option<libc::termios2> {
    // SAFETY: TCGETS2 fills a termios2 we own.
    unsafe {
        let mut t: libc::termios2 = std::mem::zeroed();
        (libc::ioctl(fd.as_raw_fd(), libc::TCGETS2, &mut t) == 0).then_some(t)
    }
}

/// The ioctl request that binds an i2c-dev file to a 7-bit target address (linux/i2c-dev.h).
const I2C_SLAVE: libc::c_ulong = 0x0703;

/// Addresses later transfers on the i2c-dev `fd` to `address`.
pub(crate) fn i2c_set_slave(fd: RawFd, address: u16) -> io::Result<()> {
    // SAFETY: I2C_SLAVE takes the address as its integer argument; the fd is open.
    // (The request's C type differs between libcs, hence `as _`.)
    let rc = unsafe { libc::ioctl(fd, I2C_SLAVE as _, libc::c_ulong::from(address)) };
    if rc < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(())
    }
}

/// Bytes an unprivileged writer may still use on the filesystem of `dir`.
pub fn free_bytes(dir: &Path) -> io::Result<u64> {
    let name = CString::new(dir.as_os_str().as_bytes())
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    // SAFETY: statvfs writes into the zeroed struct we own; the name is NUL-terminated.
    let mut stat: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(name.as_ptr(), &mut stat) } != 0 {
        return Err(io::Error::last_os_error());
    }
    #[allow(clippy::unnecessary_cast)] // the field types differ between platforms
    Ok(stat.f_bavail as u64 * stat.f_frsize as u64)
}

/// Sends `signal` to process `pid` (tests and the workbench's own children).
pub fn signal(pid: u32, signal: libc::c_int) -> io::Result<()> {
    let pid =
        libc::pid_t::try_from(pid).map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    // SAFETY: kill(2) takes any pid and signal number; it fails cleanly on a bad one.
    check(unsafe { libc::kill(pid, signal) }).map(|_| ())
}

/// This process's resource usage so far.
fn usage() -> io::Result<libc::rusage> {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage fills the whole rusage it is given on success; it is read only then.
    unsafe {
        check(libc::getrusage(libc::RUSAGE_SELF, usage.as_mut_ptr()))?;
        Ok(usage.assume_init())
    }
}

/// The CPU time this process has used, user and system, s.
pub fn cpu_time_s() -> io::Result<f64> {
    let usage = usage()?;
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Ok(s(usage.ru_utime) + s(usage.ru_stime))
}

/// The most memory this process has held resident so far (its high-water mark), bytes.
pub fn peak_rss_bytes() -> io::Result<u64> {
    // ru_maxrss is in KiB on Linux.
    Ok((usage()?.ru_maxrss.max(0) as u64).saturating_mul(1024))
}
