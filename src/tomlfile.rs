//! TOML files that quell reads (profiles, maps, themes): parsing with errors that name the
//! file, the line and the key, for syntax, type and semantic errors alike.

use serde::de::DeserializeOwned;
use thiserror::Error;

/// A TOML file that is malformed or says something invalid.
#[derive(Debug, Error, PartialEq)]
#[error("{origin}:{line}: {}{message}", key.as_ref().map_or(String::new(), |k| format!("key '{k}': ")))]
pub struct TomlError {
    pub origin: String,
    pub line: usize,
    /// Dotted key path (`[[array]]` entries as `array.N`), where the error is about one key.
    pub key: Option<String>,
    pub message: String,
}

/// Parses `text` (named `origin` in errors) into `T`.
pub fn parse<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, TomlError> {
    toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        let (line, key) = locate(text, offset);
        TomlError {
            origin: origin.to_string(),
            line,
            key,
            message: e.message().trim().to_string(),
        }
    })
}

/// An error about `key` in `table` (`""` for the top level, `name.N` for the N-th, 0-based,
/// `[[name]]` entry), located on the line that sets it.
pub fn at_key(text: &str, origin: &str, table: &str, key: &str, message: String) -> TomlError {
    TomlError {
        origin: origin.to_string(),
        line: find_key(text, table, key).unwrap_or(1),
        key: Some(if table.is_empty() {
            key.to_string()
        } else {
            format!("{table}.{key}")
        }),
        message,
    }
}

/// The table a `[name]` or `[[name]]` header line opens (a trailing comment ignored).
fn header_name(line: &str) -> String {
    let code = line.split('#').next().unwrap_or("");
    code.trim()
        .trim_matches(|c| c == '[' || c == ']')
        .trim()
        .to_string()
}

/// Line (1-based) of a byte offset, and the dotted key assigned on that line, if any.
fn locate(text: &str, offset: usize) -> (usize, Option<String>) {
    let offset = offset.min(text.len());
    let line = text[..offset].matches('\n').count() + 1;
    let mut table = String::new();
    for l in text[..offset].lines() {
        let t = l.trim();
        if t.starts_with('[') {
            table = header_name(t);
        }
    }
    let current = text.lines().nth(line - 1).unwrap_or("");
    let key = current
        .split_once('=')
        .map(|(k, _)| k.trim().to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('['))
        .map(|k| {
            if table.is_empty() {
                k
            } else {
                format!("{table}.{k}")
            }
        });
    (line, key.or_else(|| (!table.is_empty()).then_some(table)))
}

/// Line of `key = …` inside `table` (`joints.1` is the second `[[joints]]`); the table's own
/// header line when the key is not written there; `None` when neither is found.
fn find_key(text: &str, table: &str, key: &str) -> Option<usize> {
    let (name, index) = match table.rsplit_once('.') {
        Some((name, i)) if i.parse::<usize>().is_ok() => (name, i.parse().ok()),
        _ => (table, None),
    };
    let mut current = String::new();
    let mut seen: Option<usize> = None;
    let mut header_line = None;
    for (n, l) in text.lines().enumerate() {
        let t = l.trim();
        if t.starts_with('[') {
            current = header_name(t);
            if current == name && t.starts_with("[[") {
                seen = Some(seen.map_or(0, |s| s + 1));
            }
            let here = current == name && index.is_none_or(|i| seen == Some(i));
            if here {
                header_line = Some(n + 1);
            }
            continue;
        }
        let in_table = current == name && index.is_none_or(|i| seen == Some(i));
        if in_table && t.split_once('=').is_some_and(|(k, _)| k.trim() == key) {
            return Some(n + 1);
        }
    }
    header_line
}
