//! The XDG base directories quell keeps its files under: the user's profiles in the config
//! home, the maps a survey made in the data home.
//!
//! Hand-written rather than taken from `dirs` or `etcetera`: both fall back to the password
//! database when `HOME` is unset, where quell says there is no such directory (and names the
//! variables to set) rather than guess.

use std::path::PathBuf;

/// `$XDG_DATA_HOME`, or `~/.local/share` (the spec's default) when that is unset, empty or
/// relative; `None` without an absolute `HOME`.
pub(crate) fn data_home() -> Option<PathBuf> {
    base_dir("XDG_DATA_HOME", ".local/share")
}

/// `$XDG_CONFIG_HOME`, or `~/.config` (the spec's default) when that is unset, empty or
/// relative; `None` without an absolute `HOME`.
#[cfg(feature = "app")]
pub(crate) fn config_home() -> Option<PathBuf> {
    base_dir("XDG_CONFIG_HOME", ".config")
}

/// The directory `var` names, or `default` under the home directory. A relative (or empty)
/// path in either variable is ignored, as the spec says.
fn base_dir(var: &str, default: &str) -> Option<PathBuf> {
    absolute(var).or_else(|| absolute("HOME").map(|home| home.join(default)))
}

fn absolute(var: &str) -> Option<PathBuf> {
    std::env::var_os(var)
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
}
