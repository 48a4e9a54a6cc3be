//! Exclusive use of a device across processes. quell takes an exclusive `flock` on the servo
//! bus (and the IMU port) before it configures or sends anything, so a second quell is refused
//! before it can switch torque off under the first. (`TIOCEXCL` alone does not stop root.)
//! A refusal names who holds the lock, from /proc/locks and /proc/PID/cmdline.

use std::fs::{File, TryLockError};
use std::path::Path;

/// A process holding a lock on a device.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Holder {
    pub pid: u32,
    /// Its command line, or "" where /proc does not tell (another pid namespace, gone).
    pub command: String,
}

/// How an exclusive open failed.
#[derive(Debug)]
pub(crate) enum OpenError {
    /// Another open file holds the lock; the holders, where /proc tells.
    Busy(Vec<Holder>),
    Io(std::io::Error),
}

/// Opens `path` read-write (non-blocking, not as a controlling terminal) and locks it
/// exclusively, without waiting. Nothing is configured and nothing is sent.
pub(crate) fn open_exclusive(path: &Path) -> Result<File, OpenError> {
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(OpenError::Io)?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(TryLockError::WouldBlock) => Err(OpenError::Busy(holders(path))),
        Err(TryLockError::Error(e)) => Err(OpenError::Io(e)),
    }
}

/// The processes other than this one holding a lock on the file `path` names.
pub(crate) fn holders(path: &Path) -> Vec<Holder> {
    use std::os::unix::fs::MetadataExt;
    let (Ok(meta), Ok(locks)) = (
        std::fs::metadata(path),
        std::fs::read_to_string("/proc/locks"),
    ) else {
        return Vec::new();
    };
    let key = (libc::major(meta.dev()), libc::minor(meta.dev()), meta.ino());
    let me = std::process::id();
    let mut found: Vec<Holder> = parse_locks(&locks)
        .into_iter()
        .filter(|&(_, file)| file == key)
        .map(|(pid, _)| pid)
        .filter(|&pid| pid != me)
        .map(|pid| Holder {
            pid,
            command: command_line(pid),
        })
        .collect();
    found.dedup();
    found
}

/// (pid, (major, minor, inode)) of every granted lock in /proc/locks text; waiters ("->") and
/// lines that do not parse are skipped.
pub(crate) fn parse_locks(text: &str) -> Vec<(u32, (u32, u32, u64))> {
    text.lines()
        .filter_map(|line| {
            let fields: Vec<&str> = line.split_whitespace().collect();
            if fields.get(1) == Some(&"->") {
                return None;
            }
            let at = fields.iter().position(|f| f.matches(':').count() == 2)?;
            let pid = fields.get(at.checked_sub(1)?)?.parse().ok()?;
            let mut parts = fields.get(at)?.split(':');
            let major = u32::from_str_radix(parts.next()?, 16).ok()?;
            let minor = u32::from_str_radix(parts.next()?, 16).ok()?;
            let inode = parts.next()?.parse().ok()?;
            Some((pid, (major, minor, inode)))
        })
        .collect()
}

/// A process's command line, arguments joined by spaces, shortened to a line's worth.
fn command_line(pid: u32) -> String {
    let Ok(raw) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
        return String::new();
    };
    let text = raw
        .split(|&b| b == 0)
        .filter(|a| !a.is_empty())
        .map(String::from_utf8_lossy)
        .collect::<Vec<_>>()
        .join(" ");
    const MAX: usize = 160;
    match text.char_indices().nth(MAX) {
        Some((cut, _)) => format!("{}…", &text[..cut]),
        None => text,
    }
}

/// "in use by pid 1234 (quell move …)", for a refusal.
pub(crate) fn busy_message(holders: &[Holder]) -> String {
    if holders.is_empty() {
        return "in use by another process (it holds an exclusive lock on the port)".into();
    }
    let who: Vec<String> = holders
        .iter()
        .map(|h| match h.command.as_str() {
            "" => format!("pid {}", h.pid),
            command => format!("pid {} ({command})", h.pid),
        })
        .collect();
    format!("in use by {}", who.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn proc_locks_lines_are_read() {
        let text = "1: FLOCK  ADVISORY  WRITE 4242 00:1a:5 0 EOF\n\
                    1: -> FLOCK  ADVISORY  WRITE 4343 00:1a:5 0 EOF\n\
                    2: POSIX  ADVISORY  READ 17 fd:01:1048602 0 EOF\n\
                    garbage line\n";
        assert_eq!(
            parse_locks(text),
            vec![(4242, (0, 0x1a, 5)), (17, (0xfd, 1, 1_048_602))]
        );
    }

    #[test]
    fn a_second_exclusive_open_is_refused_naming_this_process() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("port");
        std::fs::write(&path, b"").unwrap();
        let first = open_exclusive(&path).unwrap();
        // A lock is per open file: a second open in this very process conflicts too.
        let Err(OpenError::Busy(_)) = open_exclusive(&path) else {
            panic!("the second open was not refused");
        };
        // This process is not listed as a holder of its own lock (it is not "another").
        assert!(holders(&path).iter().all(|h| h.pid != std::process::id()));
        drop(first);
        assert!(open_exclusive(&path).is_ok(), "closing releases the lock");
        let message = busy_message(&[Holder {
            pid: 7,
            command: "quell move --to 10,10".into(),
        }]);
        assert_eq!(message, "in use by pid 7 (quell move --to 10,10)");
    }
}
