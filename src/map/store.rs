//! Where maps are kept between sessions, and how any map file is written: atomically, so a
//! failed write (a full disk, a pulled cable) never leaves a truncated map behind.

use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// The directory of a file, `.` for a bare name.
fn parent(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_owned(),
        _ => PathBuf::from("."),
    }
}

/// Replaces `path` with `contents` atomically: written to a temporary file beside it, synced,
/// then renamed over it. A failure leaves the old file (or none) as it was. A symlink's target
/// is replaced, and an existing file keeps its permissions.
pub fn replace(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    let target = match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => std::fs::canonicalize(path)?,
        _ => path.to_owned(),
    };
    let dir = parent(&target);
    let existing = std::fs::metadata(&target).ok().map(|m| m.permissions());
    let mut temporary = tempfile::Builder::new()
        .prefix(".quell-")
        .suffix(".tmp")
        // A new file gets what `File::create` gives (0666 less the umask).
        .permissions(std::fs::Permissions::from_mode(0o666))
        .tempfile_in(&dir)?;
    if let Some(p) = existing {
        temporary.as_file().set_permissions(p)?;
    }
    temporary.write_all(contents)?;
    temporary.as_file().sync_all()?;
    temporary.persist(&target).map_err(|e| e.error)?;
    // The rename itself reaches the disk with the directory.
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// `$XDG_DATA_HOME/quell/maps`, or `~/.local/share/quell/maps` (the XDG default) when that is
/// unset, empty or relative (the spec says to ignore a relative one). `None` without a home.
pub(crate) fn maps_dir() -> Option<PathBuf> {
    let absolute = |v: std::ffi::OsString| Some(PathBuf::from(v)).filter(|p| p.is_absolute());
    let data = std::env::var_os("XDG_DATA_HOME")
        .and_then(absolute)
        .or_else(|| {
            std::env::var_os("HOME")
                .and_then(absolute)
                .map(|h| h.join(".local/share"))
        })?;
    Some(data.join("quell").join("maps"))
}

/// The file a profile's last map is kept in: `PROFILE.toml` in [`maps_dir`]. A profile name
/// that is not a plain file name (a path, a dot name) is reduced to its safe characters.
pub fn profile_map_path(profile_name: &str) -> Option<PathBuf> {
    let safe: String = profile_name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || matches!(c, '-' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect();
    let safe = if safe.is_empty() {
        "profile".into()
    } else {
        safe
    };
    Some(maps_dir()?.join(format!("{safe}.toml")))
}

impl super::FrequencyMap {
    /// Writes the map to `path` atomically (see [`replace`]), making the data directory first
    /// when `path` is in it.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        if let Some(dir) = maps_dir().filter(|d| path.starts_with(d)) {
            std::fs::create_dir_all(dir)?;
        }
        replace(path, self.to_toml().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_names_become_plain_file_names() {
        let dir = maps_dir();
        for (name, file) in [
            ("bench", "bench.toml"),
            ("bench-sim", "bench-sim.toml"),
            ("../etc/passwd", "___etc_passwd.toml"),
            ("", "profile.toml"),
        ] {
            let path = profile_map_path(name);
            assert_eq!(path, dir.as_ref().map(|d| d.join(file)), "{name}");
        }
    }

    #[test]
    fn a_failed_replace_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.toml");
        replace(&path, b"old").unwrap();
        // Not writable as a file: a directory in the way of the rename.
        let blocked = dir.path().join("blocked");
        std::fs::create_dir(&blocked).unwrap();
        std::fs::write(blocked.join("x"), b"x").unwrap();
        assert!(replace(&blocked, b"new").is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        replace(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
    }
}
