//! TOML files that quell reads (profiles, maps, themes): parsing with errors that name the
//! file, the line and the key, for syntax, type and semantic errors alike. Whatever of the
//! file an error quotes is shortened and has its control characters escaped, so a huge value or
//! an escape sequence in a file never reaches the terminal raw.

use serde::Deserialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

/// Longest value or key quoted in an error, in characters.
pub(crate) const QUOTE_MAX_CHARS: usize = 80;
/// Longest file name (PATH_MAX); a recording's name for its profile is outside input too.
const ORIGIN_MAX_CHARS: usize = 4096;

/// A TOML file that is malformed or says something invalid.
#[derive(Debug, Error, PartialEq)]
#[error("{origin}:{line}: {}{message}", self.key_prefix())]
pub struct TomlError {
    pub origin: String,
    pub line: usize,
    /// Dotted key path (`[[array]]` entries as `array.N`), where the error is about one key.
    pub key: Option<String>,
    pub message: String,
}

impl TomlError {
    /// `key 'a.b': `, unless the message names the key itself (a missing key).
    fn key_prefix(&self) -> String {
        match &self.key {
            Some(k)
                if !self.message.contains(" is missing key '")
                    && !self.message.starts_with("missing key '") =>
            {
                format!("key '{k}': ")
            }
            _ => String::new(),
        }
    }
}

/// Parses `text` (named `origin` in errors) into `T`.
pub fn parse<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, TomlError> {
    toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        let (line, table, key) = locate(text, offset);
        let message = e.message().trim();
        // serde names a missing field at the header of the table that lacks it.
        if let Some(field) = message
            .strip_prefix("missing field `")
            .and_then(|m| m.strip_suffix('`'))
        {
            let field = quote(field);
            let (key, message) = match table {
                None => (field.clone(), format!("missing key '{field}'")),
                Some(t) => (
                    format!("{t}.{field}"),
                    format!("{} is missing key '{field}'", header_of(&t)),
                ),
            };
            return TomlError {
                origin: quote_path(origin),
                line,
                key: Some(key),
                message,
            };
        }
        TomlError {
            origin: quote_path(origin),
            line,
            key: key.or(table),
            message: tidy(message),
        }
    })
}

/// An error about `key` in `table` (`""` for the top level, `name.N` for the N-th, 0-based,
/// `[[name]]` entry), located on the line that sets it.
pub(crate) fn at_key(
    text: &str,
    origin: &str,
    table: &str,
    key: &str,
    message: String,
) -> TomlError {
    TomlError {
        origin: quote_path(origin),
        line: find_key(text, table, key).unwrap_or(1),
        key: Some(if table.is_empty() {
            key.to_string()
        } else {
            format!("{table}.{key}")
        }),
        message,
    }
}

/// Text longer than `limit` bytes that did not come from a file (a recording's copy).
pub fn too_large(origin: &str, limit: u64) -> TomlError {
    TomlError {
        origin: quote_path(origin),
        line: 1,
        key: None,
        message: format!(
            "larger than {} (is it the right file?)",
            crate::input::human_bytes(limit)
        ),
    }
}

/// Text from a file, fit to quote in an error: control characters escaped (`\u{1b}`), at most
/// [`QUOTE_MAX_CHARS`] characters, cut with `…`.
pub fn quote(s: &str) -> String {
    clip(s, QUOTE_MAX_CHARS)
}

/// A file name (or a recording's name for its profile), fit to start an error: control
/// characters escaped, at most PATH_MAX characters.
pub(crate) fn quote_path(s: &str) -> String {
    clip(s, ORIGIN_MAX_CHARS)
}

fn clip(s: &str, max: usize) -> String {
    crate::input::escaped(s, max)
}

/// A message of the TOML parser, which quotes values between `"` or backticks: each quoted run
/// passed through [`quote`], the rest with control characters escaped.
fn tidy(message: &str) -> String {
    let mut out = String::new();
    let mut rest = message;
    while let Some(open) = rest.find(['"', '`']) {
        let q = rest[open..].chars().next().unwrap_or('"');
        out.push_str(&quote_all(&rest[..=open]));
        let after = &rest[open + 1..];
        match after.find(q) {
            Some(close) => {
                out.push_str(&quote(&after[..close]));
                out.push(q);
                rest = &after[close + 1..];
            }
            None => {
                out.push_str(&quote(after));
                return out;
            }
        }
    }
    out.push_str(&quote_all(rest));
    out
}

/// Control characters escaped, no length limit (the parser's own words).
fn quote_all(s: &str) -> String {
    s.chars()
        .flat_map(|c| {
            let escaped: Vec<char> = if c.is_control() {
                c.escape_default().collect()
            } else {
                vec![c]
            };
            escaped
        })
        .collect()
}

/// A table as its header reads: `control` → `[control]`, `joints.1` → `[[joints]] entry 2`.
fn header_of(table: &str) -> String {
    match table
        .rsplit_once('.')
        .map(|(name, i)| (name, i.parse::<usize>()))
    {
        Some((name, Ok(i))) => format!("[[{name}]] entry {}", i + 1),
        _ => format!("[{table}]"),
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

/// Line (1-based) of a byte offset; the table it is in (the one a header on that very line
/// opens, `name.N` for the N-th `[[name]]`), if any; and the dotted key assigned on that line,
/// if any.
fn locate(text: &str, offset: usize) -> (usize, Option<String>, Option<String>) {
    let offset = offset.min(text.len());
    let line = text.bytes().take(offset).filter(|&b| b == b'\n').count() + 1;
    let mut table: Option<String> = None;
    // Entries seen of each array of tables, keyed by its resolved path: `[[nodes.modes]]`
    // counts afresh under each `[[nodes]]`, so its path reads `nodes.3.modes.0`.
    let mut entries = std::collections::HashMap::<String, usize>::new();
    for l in text.lines().take(line) {
        let t = l.trim_start();
        if t.starts_with('[') {
            let name = header_name(t);
            let mut resolved = String::new();
            let segments: Vec<&str> = name.split('.').collect();
            for (i, segment) in segments.iter().enumerate() {
                if !resolved.is_empty() {
                    resolved.push('.');
                }
                resolved.push_str(segment);
                match entries.get(&resolved) {
                    Some(n) if i + 1 < segments.len() => resolved = format!("{resolved}.{}", n - 1),
                    _ => {}
                }
            }
            table = Some(if t.starts_with("[[") {
                let n = entries.entry(resolved.clone()).or_insert(0);
                *n += 1;
                format!("{resolved}.{}", *n - 1)
            } else {
                resolved
            });
        }
    }
    let current = text.lines().nth(line - 1).unwrap_or("");
    let key = current
        .split_once('=')
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('['))
        .map(|k| {
            // Quoted whole: the table's name is from the file too (a NUL in a header).
            quote(&match &table {
                Some(t) => format!("{t}.{k}"),
                None => k.to_string(),
            })
        });
    (line, table.map(|t| quote(&t)), key)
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
    // A key that is itself a table or an array of tables (`[[joints]]`): its first header.
    let path = if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    };
    header_line.or_else(|| {
        text.lines()
            .position(|l| l.trim().starts_with('[') && header_name(l.trim()) == path)
            .map(|n| n + 1)
    })
}

/// `#[serde(deserialize_with = "tomlfile::exactly")]` for a fixed-size array: refuses a list of
/// any other length (serde's own arrays silently drop values past the N-th).
pub fn exactly<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    let values = Vec::<T>::deserialize(d)?;
    let n = values.len();
    values
        .try_into()
        .map_err(|_| serde::de::Error::invalid_length(n, &format!("exactly {N} values").as_str()))
}

#[cfg(test)]
mod tests;
