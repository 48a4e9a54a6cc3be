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
/// then renamed over it. A failure leaves the old file (or none) as it was, and an existing
/// file keeps its permissions. A symbolic link is refused: an output is never written through
/// a link to somewhere else (`ln -s victim out.html` would make quell overwrite the victim).
pub fn replace(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    refuse_link(path)?;
    replace_file(path, contents)
}

/// [`replace`] for a file the command read from `path` and writes back (a map that refine or
/// learning corrects): a symbolic link is followed to the file it names, the one that was read.
pub fn replace_read_back(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    let target = match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => std::fs::canonicalize(path)?,
        _ => path.to_owned(),
    };
    replace_file(&target, contents)
}

/// Why `path` may not be written as an output: it is a symbolic link (`None`: it is not).
pub fn link_refusal(path: &Path) -> Option<String> {
    let meta = std::fs::symlink_metadata(path).ok()?;
    if !meta.file_type().is_symlink() {
        return None;
    }
    let to = std::fs::read_link(path)
        .map(|t| format!(" to {}", t.display()))
        .unwrap_or_default();
    Some(format!(
        "it is a symbolic link{to}: quell writes no output through a link (name the file itself)"
    ))
}

fn refuse_link(path: &Path) -> std::io::Result<()> {
    match link_refusal(path) {
        Some(why) => Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, why)),
        None => Ok(()),
    }
}

fn replace_file(target: &Path, contents: &[u8]) -> std::io::Result<()> {
    let dir = parent(target);
    let existing = std::fs::metadata(target).ok().map(|m| m.permissions());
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
    temporary.persist(target).map_err(|e| e.error)?;
    // The rename itself reaches the disk with the directory.
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// `$XDG_DATA_HOME/quell/maps`, or `~/.local/share/quell/maps` (the XDG default) when that is
/// unset, empty or relative (the spec says to ignore a relative one). `None` without a home.
pub(crate) fn maps_dir() -> Option<PathBuf> {
    Some(crate::xdg::data_home()?.join("quell").join("maps"))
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
    /// Writes the map to `path` atomically (see [`replace`]: never through a symbolic link),
    /// making the data directory first when `path` is in it.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        if let Some(dir) = maps_dir().filter(|d| path.starts_with(d)) {
            std::fs::create_dir_all(dir)?;
        }
        replace(path, self.to_toml().as_bytes())
    }

    /// Writes the map back to the file it was read from at `path` ([`replace_read_back`]: a
    /// symbolic link there is followed to that file).
    pub fn save_read_back(&self, path: &Path) -> std::io::Result<()> {
        replace_read_back(path, self.to_toml().as_bytes())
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
    fn an_output_is_never_written_through_a_link() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, b"precious").unwrap();
        let link = dir.path().join("out.html");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        let e = replace(&link, b"page").unwrap_err();
        assert!(e.to_string().contains("is a symbolic link to"), "{e}");
        assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
        assert!(std::fs::symlink_metadata(&link).unwrap().is_symlink());
        // A map read through a link and written back goes to the file it was read from.
        replace_read_back(&link, b"map").unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"map");
        assert!(std::fs::symlink_metadata(&link).unwrap().is_symlink());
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
