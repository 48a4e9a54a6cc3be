//! The files a command writes: every one is checked before the rig is opened (so a command that
//! cannot keep its results never moves the arm), and maps and reports replace their file
//! atomically (so a failed write never leaves a truncated map behind).

use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

use anyhow::anyhow;

use super::terminal::shown;
use super::{Failure, bad_input};

/// Free space below which a filesystem counts as full: not room for a start.
pub(crate) const MIN_FREE_BYTES: u64 = 64 * 1024;

/// How a command writes an output.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Writing {
    /// Replaced whole by [`replace`]: a temporary file in its directory, then a rename.
    Replaced,
    /// Written in place as the command runs (a recording); missing directories are made.
    Streamed,
    /// Replaced whole in a directory that is made first where missing (the data directory
    /// a survey keeps its map in): the nearest existing directory must take it.
    ReplacedMakingDirs,
    /// Read, then replaced whole by what the command made of it (refine's map, a learning
    /// map): a symbolic link is followed to the file it names, the one that was read.
    ReadBack,
}

/// The inputs and outputs of one command, checked together by [`Files::check`].
#[derive(Debug, Default)]
pub(crate) struct Files {
    inputs: Vec<(String, PathBuf)>,
    outputs: Vec<(String, PathBuf, Writing)>,
}

/// What a path is, for telling whether two name the same file.
#[derive(Debug, Clone, PartialEq)]
enum Identity {
    /// An existing file: its device and inode (symlinks and hard links followed).
    Existing(u64, u64),
    /// A file still to be made: its absolute path with every existing directory resolved.
    New(PathBuf),
}

impl Files {
    pub fn new() -> Self {
        Self::default()
    }

    /// A file the command reads (`flag` names it in errors).
    pub fn input(mut self, flag: &str, path: Option<&Path>) -> Self {
        if let Some(p) = path {
            self.inputs.push((flag.into(), p.to_owned()));
        }
        self
    }

    /// A file the command writes whole at the end (a map, a report).
    pub fn output(self, flag: &str, path: Option<&Path>) -> Self {
        self.written(flag, path, Writing::Replaced)
    }

    /// A file the command writes whole at the end into a directory it makes where missing.
    pub fn output_making_dirs(self, flag: &str, path: Option<&Path>) -> Self {
        self.written(flag, path, Writing::ReplacedMakingDirs)
    }

    /// A file the command reads and writes back whole (see [`Writing::ReadBack`]).
    pub fn read_back(self, flag: &str, path: Option<&Path>) -> Self {
        self.written(flag, path, Writing::ReadBack)
    }

    /// A map the command reads, and with `learn` also writes back (`--learn`): then it must be
    /// writable before the arm moves.
    pub fn map(self, flag: &str, path: Option<&Path>, learn: bool) -> Self {
        if learn {
            self.read_back(flag, path)
        } else {
            self.input(flag, path)
        }
    }

    /// A recording, written as the command runs.
    pub fn recording(self, flag: &str, path: Option<&Path>) -> Self {
        self.written(flag, path, Writing::Streamed)
    }

    fn written(mut self, flag: &str, path: Option<&Path>, writing: Writing) -> Self {
        if let Some(p) = path {
            self.outputs.push((flag.into(), p.to_owned(), writing));
        }
        self
    }

    /// The profile file `spec` names, if it names one (a built-in profile is no file).
    pub fn profile(self, spec: Option<&str>) -> Self {
        // As `Profile::resolve` finds it (a built-in profile is no file).
        let path = spec.and_then(|s| match quell::profile::locate(s)? {
            quell::profile::Location::File(path) => Some(path),
            quell::profile::Location::BuiltIn(_) => None,
        });
        self.input("--profile", path.as_deref())
    }

    /// Refuses (exit 2) any output that cannot be written, or that is an input or another
    /// output under another name, before anything is created or moved.
    pub fn check(&self) -> Result<(), Failure> {
        let mut seen: Vec<(&str, &Path, Identity)> = Vec::new();
        for (flag, path) in &self.inputs {
            // An input that cannot be read is its reader's error, with its own message.
            if let Ok(m) = std::fs::metadata(path) {
                seen.push((flag, path, Identity::Existing(m.dev(), m.ino())));
            }
        }
        for (flag, path, writing) in &self.outputs {
            let refuse = |why: String| {
                bad_input(anyhow!(
                    "{flag} {}: {why}; nothing was run",
                    shown(&path.display().to_string())
                ))
            };
            let identity = writable(path, *writing).map_err(refuse)?;
            if let Some((other, other_path, _)) = seen.iter().find(|s| s.2 == identity) {
                let what = if self.inputs.iter().any(|i| i.0 == *other) {
                    "the command reads it"
                } else {
                    "the command writes it twice"
                };
                return Err(refuse(format!(
                    "the same file as {other} {} ({what})",
                    shown(&other_path.display().to_string())
                )));
            }
            seen.push((flag, path, identity));
        }
        Ok(())
    }
}

/// Whether `path` can be written the way `writing` says: why not, or its identity.
fn writable(path: &Path, writing: Writing) -> Result<Identity, String> {
    if writing != Writing::ReadBack
        && let Some(why) = quell::map::store::link_refusal(path)
    {
        return Err(why);
    }
    match std::fs::metadata(path) {
        Ok(m) => {
            let kind = m.file_type();
            if kind.is_dir() {
                return Err("is a directory".into());
            }
            if !kind.is_file() {
                return Err(format!(
                    "not a regular file ({})",
                    quell::input::file_kind(kind)
                ));
            }
            let target = std::fs::canonicalize(path).map_err(|e| e.to_string())?;
            let dir = parent(&target);
            match writing {
                Writing::Replaced | Writing::ReplacedMakingDirs | Writing::ReadBack => {
                    can_create_in(&dir)?
                }
                Writing::Streamed => {
                    // Opening for writing without truncating changes nothing.
                    std::fs::OpenOptions::new()
                        .write(true)
                        .open(path)
                        .map_err(|e| format!("cannot write it: {e}"))?;
                }
            }
            has_room(&dir)?;
            Ok(Identity::Existing(m.dev(), m.ino()))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if std::fs::symlink_metadata(path).is_ok() {
                return Err("a symbolic link to a missing file".into());
            }
            if names_a_directory(path) {
                return Err("names a directory, not a file".into());
            }
            let dir = parent(path);
            let existing = match writing {
                Writing::Replaced | Writing::ReadBack => dir.clone(),
                // The recorder makes the missing directories: the nearest existing one counts.
                Writing::Streamed | Writing::ReplacedMakingDirs => nearest_existing(&dir),
            };
            match std::fs::metadata(&existing) {
                Ok(m) if m.is_dir() => {}
                Ok(_) => {
                    return Err(format!(
                        "{} is not a directory",
                        shown(&existing.display().to_string())
                    ));
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    return Err(format!(
                        "the directory {} does not exist",
                        shown(&existing.display().to_string())
                    ));
                }
                Err(e) => {
                    return Err(format!(
                        "cannot use the directory {}: {e}",
                        shown(&existing.display().to_string())
                    ));
                }
            }
            can_create_in(&existing)?;
            has_room(&existing)?;
            let rest = path.strip_prefix(&existing).unwrap_or(path);
            let base = std::fs::canonicalize(&existing).map_err(|e| e.to_string())?;
            Ok(Identity::New(base.join(rest)))
        }
        Err(e) => Err(format!("cannot check it: {e}")),
    }
}

/// The nearest of `dir` and its ancestors that exists (`.` for a relative path none of
/// whose directories exist): where missing directories would be made.
pub(crate) fn nearest_existing(dir: &Path) -> PathBuf {
    dir.ancestors()
        .find(|a| a.as_os_str().is_empty() || a.exists())
        .map_or_else(|| PathBuf::from("."), dir_or_here)
}

/// Whether `path` can only be a directory: `x/`, `x/.`, `..`.
fn names_a_directory(path: &Path) -> bool {
    let bytes = path.as_os_str().as_bytes();
    bytes.ends_with(b"/") || bytes.ends_with(b"/.") || bytes == b"." || path.file_name().is_none()
}

/// The directory a file is in (`.` for a bare name).
fn parent(path: &Path) -> PathBuf {
    dir_or_here(path.parent().unwrap_or(Path::new("")))
}

fn dir_or_here(dir: &Path) -> PathBuf {
    if dir.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        dir.to_owned()
    }
}

/// Whether a file can be made in `dir`: one is (an unnamed temporary file, gone when closed),
/// which answers for permissions, read-only mounts and quotas alike.
fn can_create_in(dir: &Path) -> Result<(), String> {
    tempfile::tempfile_in(dir).map(drop).map_err(|e| {
        format!(
            "cannot create files in {}: {e}",
            shown(&dir.display().to_string())
        )
    })
}

/// Refuses a full filesystem.
fn has_room(dir: &Path) -> Result<(), String> {
    let free =
        quell::sys::free_bytes(dir).map_err(|e| format!("cannot tell the free space: {e}"))?;
    if free < MIN_FREE_BYTES {
        return Err(format!(
            "the filesystem is full ({} free, No space left on device)",
            quell::input::human_bytes(free)
        ));
    }
    Ok(())
}

pub(crate) use quell::map::store::replace;

/// Writes back a map (refine's) the command read from `path` ([`Writing::ReadBack`]), naming
/// the file and the OS cause on failure.
pub(crate) fn write_map_back(
    flag: &str,
    path: &Path,
    map: &quell::map::FrequencyMap,
) -> Result<(), Failure> {
    map.save_read_back(path).map_err(|e| {
        Failure::Runtime(anyhow::Error::new(e).context(format!(
            "{flag} {}: cannot write the map (the file was left as it was)",
            shown(&path.display().to_string())
        )))
    })
}

/// Writes a map (or a report) to `path` for `flag`, naming the file and the OS cause on failure.
pub(crate) fn write_map(
    flag: &str,
    path: &Path,
    map: &quell::map::FrequencyMap,
) -> Result<(), Failure> {
    replace(path, map.to_toml().as_bytes()).map_err(|e| {
        Failure::Runtime(anyhow::Error::new(e).context(format!(
            "{flag} {}: cannot write the map (the file was left as it was)",
            shown(&path.display().to_string())
        )))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn check(files: Files) -> Result<(), String> {
        files.check().map_err(|f| format!("{:#}", f.error()))
    }

    #[test]
    fn outputs_that_cannot_be_written_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no/such/map.toml");
        let e = check(Files::new().output("--out", Some(&missing))).unwrap_err();
        assert!(e.contains("does not exist"), "{e}");
        // A recording makes its directories.
        check(Files::new().recording("--record", Some(&missing))).unwrap();
        let e = check(Files::new().output("--out", Some(dir.path()))).unwrap_err();
        assert!(e.contains("is a directory"), "{e}");
        for name in ["new/", "new/.", "new/.."] {
            let e = check(Files::new().output("--out", Some(&dir.path().join(name)))).unwrap_err();
            assert!(
                e.contains("names a directory") || e.contains("does not exist"),
                "{e}"
            );
        }
        let e = check(Files::new().output("--out", Some(Path::new("/dev/full")))).unwrap_err();
        assert!(e.contains("not a regular file (a device)"), "{e}");
        check(Files::new().output("--out", Some(&dir.path().join("map.toml")))).unwrap();
    }

    #[test]
    fn an_output_that_is_a_link_is_refused_unless_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, "x").unwrap();
        let link = dir.path().join("out.html");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        for files in [
            Files::new().output("--out", Some(&link)),
            Files::new().recording("--record", Some(&link)),
        ] {
            let e = check(files).unwrap_err();
            assert!(e.contains("is a symbolic link to"), "{e}");
        }
        check(Files::new().read_back("--map", Some(&link))).unwrap();
    }

    #[test]
    fn the_same_file_under_another_name_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let map = dir.path().join("map.toml");
        std::fs::write(&map, "x").unwrap();
        let dotted = dir.path().join(".").join("map.toml");
        let hard = dir.path().join("hard.toml");
        std::fs::hard_link(&map, &hard).unwrap();
        for other in [&map, &hard, &dotted] {
            let e = check(
                Files::new()
                    .input("--map", Some(&map))
                    .recording("--record", Some(other)),
            )
            .unwrap_err();
            assert!(e.contains("the same file as --map"), "{e}");
        }
        // Two outputs not yet made, one through `./`.
        let new = dir.path().join("new.toml");
        let e = check(
            Files::new()
                .output("--out", Some(&new))
                .recording("--record", Some(&dir.path().join("./new.toml"))),
        )
        .unwrap_err();
        assert!(e.contains("writes it twice"), "{e}");
        check(
            Files::new()
                .input("--map", Some(&map))
                .output("--out", Some(&new)),
        )
        .unwrap();
    }

    #[test]
    fn a_replacement_keeps_the_old_file_until_the_new_one_is_whole() {
        let dir = tempfile::tempdir().unwrap();
        let map = dir.path().join("map.toml");
        std::fs::write(&map, "old").unwrap();
        std::fs::set_permissions(&map, std::fs::Permissions::from_mode(0o640)).unwrap();
        replace(&map, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&map).unwrap(), "new");
        let mode = std::fs::metadata(&map).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
        // Nothing left beside it.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        // A directory that cannot take the temporary file: the old file stays.
        assert!(replace(&dir.path().join("no/map.toml"), b"x").is_err());
    }

    use proptest::prelude::*;

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(64))]

        /// Any name from outside: the check never panics, and an output it accepts can be
        /// written (and then is the same file as an input of that name).
        #[test]
        fn an_accepted_output_can_be_written(name in "[a./ \x1b\n\\-]{1,12}") {
            let dir = tempfile::tempdir().unwrap();
            std::fs::create_dir(dir.path().join("a")).unwrap();
            let path = dir.path().join(&name);
            if Files::new().output("--out", Some(&path)).check().is_ok() {
                prop_assert!(replace(&path, b"map").is_ok(), "{name:?} accepted, not writable");
                prop_assert_eq!(std::fs::read(&path).unwrap(), b"map".to_vec());
                let again = Files::new().input("--map", Some(&path)).output("--out", Some(&path));
                prop_assert!(again.check().is_err());
            }
        }
    }
}
