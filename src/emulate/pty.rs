//! A pseudo-terminal whose slave side stands in for a USB serial adapter, reached through a
//! symlink (like socat's `link=`).

use std::io;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The master side, and the slave kept open so that the master never sees a hang-up between
/// clients.
#[derive(Debug)]
pub struct Pty {
    master: OwnedFd,
    _slave: OwnedFd,
    slave_path: PathBuf,
}

impl Pty {
    pub fn open() -> io::Result<Self> {
        let (master, slave, slave_path) = crate::sys::open_pty(true)?;
        Ok(Self {
            master,
            _slave: slave,
            slave_path,
        })
    }

    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// Waits up to `timeout` for bytes from the client and reads what is there.
    pub fn read(&self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        crate::sys::read_within(&self.master, buf, timeout)
    }

    /// The bit rate the client set on its side of the pty, when it is one an X-series servo
    /// can run at (a client that set none leaves the pty's 38400: unknown).
    pub(crate) fn client_baud(&self) -> Option<u32> {
        // On a master, TCGETS2 reports the slave's settings.
        let t = crate::sys::termios2(&self.master)?;
        let baud = match t.c_cflag & libc::CBAUD {
            libc::BOTHER => t.c_ospeed,
            libc::B9600 => 9_600,
            libc::B57600 => 57_600,
            libc::B115200 => 115_200,
            libc::B1000000 => 1_000_000,
            libc::B2000000 => 2_000_000,
            libc::B3000000 => 3_000_000,
            libc::B4000000 => 4_000_000,
            _ => return None,
        };
        super::table::baud_register(baud).map(|_| baud)
    }

    /// Writes a reply; when no client drains the slave and its queue is full, the rest is
    /// dropped (a real bus would lose it too).
    pub fn write(&self, mut bytes: &[u8]) -> io::Result<()> {
        while !bytes.is_empty() {
            let n = self.try_write(bytes)?;
            if n == 0 {
                return Ok(());
            }
            bytes = bytes.get(n..).unwrap_or_default();
        }
        Ok(())
    }

    /// Writes what the slave's queue takes now, without waiting: the bytes written (0 when
    /// it is full).
    pub(crate) fn try_write(&self, bytes: &[u8]) -> io::Result<usize> {
        loop {
            match crate::sys::write_once(&self.master, bytes) {
                Ok(n) => return Ok(n),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(0),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }
}

/// The symlink at `path` to a pty, held with a lock file beside it (`PATH.lock`, holding the
/// pid) so that a second emulator cannot take it over. On drop the link is removed only if it
/// still points at this pty, then the lock.
#[derive(Debug)]
pub struct Link {
    path: PathBuf,
    /// What the link points at, once made.
    target: Option<PathBuf>,
    lock_path: PathBuf,
    _lock: std::fs::File,
}

impl Link {
    /// Links `path` to `target` at once (see [`Self::claim`] and [`Self::point_to`]).
    pub fn create(path: &Path, target: &Path) -> io::Result<Self> {
        let mut link = Self::claim(path)?;
        link.point_to(target)?;
        Ok(link)
    }

    /// Takes `path` for a link: refused while another emulator serves it, or when a real
    /// file is there. Nothing is changed on disk but the lock.
    pub fn claim(path: &Path) -> io::Result<Self> {
        let lock_path = lock_path_of(path);
        let lock = take_lock(&lock_path, path)?;
        let link = Self {
            path: path.to_owned(),
            target: None,
            lock_path,
            _lock: lock,
        };
        if std::fs::symlink_metadata(path).is_ok_and(|m| !m.file_type().is_symlink()) {
            return Err(io::Error::new(
                io::ErrorKind::AlreadyExists,
                format!("{} exists and is not a symlink", path.display()),
            ));
        }
        Ok(link)
    }

    /// Makes the link, replacing a stale one (the lock says nobody serves it).
    pub fn point_to(&mut self, target: &Path) -> io::Result<()> {
        if std::fs::symlink_metadata(&self.path).is_ok_and(|m| m.file_type().is_symlink()) {
            std::fs::remove_file(&self.path)?;
        }
        std::os::unix::fs::symlink(target, &self.path)?;
        self.target = Some(target.to_owned());
        Ok(())
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        if let Some(target) = &self.target
            && std::fs::read_link(&self.path).is_ok_and(|t| &t == target)
        {
            let _ = std::fs::remove_file(&self.path);
        }
        // Removed while still held: whoever opened it meanwhile sees it is gone and retries.
        let _ = std::fs::remove_file(&self.lock_path);
    }
}

fn lock_path_of(link: &Path) -> PathBuf {
    let mut name = link.file_name().unwrap_or_default().to_os_string();
    name.push(".lock");
    link.with_file_name(name)
}

/// Takes the lock file exclusively and writes our pid in it; refuses, naming the holder's
/// pid, when another process holds it.
fn take_lock(lock_path: &Path, link: &Path) -> io::Result<std::fs::File> {
    use std::io::{Read, Seek, Write};
    use std::os::unix::fs::MetadataExt;
    for _ in 0..10 {
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(lock_path)?;
        // flock(2), as the rigs lock their ports.
        if let Err(e) = file.try_lock() {
            if let std::fs::TryLockError::Error(e) = e {
                return Err(e);
            }
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            let holder = match pid.trim() {
                "" => "another process".to_string(),
                pid => format!("another quell emulate (pid {pid})"),
            };
            return Err(io::Error::new(
                io::ErrorKind::AddrInUse,
                format!(
                    "{} is already served by {holder}; stop it or pick another --link",
                    link.display()
                ),
            ));
        }
        // The holder before us may have removed the file after we opened it: then our lock
        // is on a file nobody else will look at, and we start again.
        let same = std::fs::metadata(lock_path).is_ok_and(|m| {
            file.metadata()
                .is_ok_and(|f| f.ino() == m.ino() && f.dev() == m.dev())
        });
        if !same {
            continue;
        }
        file.set_len(0)?;
        file.rewind()?;
        write!(file, "{}", std::process::id())?;
        file.flush()?;
        return Ok(file);
    }
    Err(io::Error::other(format!(
        "cannot take the lock {}: it keeps changing",
        lock_path.display()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_link_is_refused_and_a_stale_one_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bus");
        std::os::unix::fs::symlink("/nonexistent/pty", &path).unwrap(); // stale
        let first = Link::create(&path, Path::new("/dev/null")).unwrap();
        assert_eq!(std::fs::read_link(&path).unwrap(), Path::new("/dev/null"));
        let e = Link::create(&path, Path::new("/dev/zero")).unwrap_err();
        assert!(
            e.to_string()
                .contains(&format!("pid {}", std::process::id())),
            "{e}"
        );
        assert_eq!(std::fs::read_link(&path).unwrap(), Path::new("/dev/null"));
        // Someone re-pointed the link: it is not ours to remove any more.
        std::fs::remove_file(&path).unwrap();
        std::os::unix::fs::symlink("/dev/zero", &path).unwrap();
        drop(first);
        assert_eq!(std::fs::read_link(&path).unwrap(), Path::new("/dev/zero"));
        assert!(!lock_path_of(&path).exists());
        let again = Link::create(&path, Path::new("/dev/null")).unwrap();
        drop(again);
        assert!(std::fs::symlink_metadata(&path).is_err(), "ours: removed");
    }
}
