//! Reading a text file from outside (a profile, map, theme or CSV) with a size bound, so that
//! `/dev/zero`, a 1 GB file of NULs or the wrong file picked by a tab completion gives a clear
//! error at once instead of exhausting memory or printing a gigabyte of error line; and text
//! from outside made safe to print (a name with an escape sequence cannot restyle or clear the
//! user's terminal).

use std::io::Read;
use std::path::Path;

/// `n` and the noun, plural unless one: "1 joint", "2 joints".
pub fn counted(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// Profiles, themes: hand-written TOML of a few KB.
pub const CONFIG_MAX_BYTES: u64 = 1 << 20;
/// Maps: thousands of nodes at most.
pub(crate) const MAP_MAX_BYTES: u64 = 16 << 20;

/// Reads `path` as UTF-8 text of at most `limit` bytes. Works on pipes and devices too
/// (`/dev/stdin`): it never reads more than `limit + 1` bytes. A NUL byte means a binary file.
pub fn read_text(path: &Path, limit: u64) -> std::io::Result<String> {
    // A FIFO or a device would block the open or never end: only regular files are read.
    let kind = std::fs::metadata(path)?.file_type();
    if !kind.is_file() {
        return Err(invalid(format!("not a regular file ({})", file_kind(kind))));
    }
    let file = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(invalid(format!(
            "larger than {} (is it the right file?)",
            human_bytes(limit)
        )));
    }
    if let Some(at) = bytes.iter().position(|&b| b == 0) {
        return Err(invalid(format!(
            "a binary file, not text (a NUL byte at offset {at})"
        )));
    }
    String::from_utf8(bytes).map_err(|e| {
        // Where an editor shows it: the line, and the column in characters.
        let at = e.utf8_error().valid_up_to();
        let before =
            String::from_utf8_lossy(e.as_bytes().get(..at).unwrap_or_default()).into_owned();
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        invalid(format!(
            "not UTF-8 text (an invalid byte on line {line}, column {column}, offset {at}: \
             saved as Latin-1?)"
        ))
    })
}

/// What a file that is not a regular one is, for errors.
pub fn file_kind(kind: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if kind.is_dir() {
        "a directory"
    } else if kind.is_fifo() {
        "a FIFO"
    } else if kind.is_char_device() || kind.is_block_device() {
        "a device"
    } else if kind.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

/// Whether `c` must not reach a terminal raw: C0 and C1 controls, DEL, and the bidirectional
/// overrides and isolates (they reorder what follows them on the line).
pub fn is_unsafe(c: char) -> bool {
    c.is_control() || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// `text` on one line with every unsafe character escaped (`\x1b`, `\r`, `\n`, `\0`,
/// `\u{202e}`), cut after `max` characters with a note of what was left off.
pub fn escaped(text: &str, max: usize) -> String {
    let mut out = String::with_capacity(text.len().min(max + 32));
    for (shown, (at, c)) in text.char_indices().enumerate() {
        if shown >= max {
            out.push_str(&format!("… ({} bytes more)", text.len() - at));
            return out;
        }
        match c {
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            '\0' => out.push_str("\\0"),
            c if is_unsafe(c) && (c as u32) < 0x100 => {
                out.push_str(&format!("\\x{:02x}", c as u32));
            }
            c if is_unsafe(c) => out.push_str(&format!("\\u{{{:x}}}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, message)
}

/// `1048576` → `1 MiB`.
pub fn human_bytes(n: u64) -> String {
    match n {
        n if n >= 1 << 30 && n % (1 << 30) == 0 => format!("{} GiB", n >> 30),
        n if n >= 1 << 20 && n % (1 << 20) == 0 => format!("{} MiB", n >> 20),
        n if n >= 1 << 10 && n % (1 << 10) == 0 => format!("{} KiB", n >> 10),
        n => format!("{n} bytes"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_device_a_fifo_or_a_directory_is_refused_before_it_is_opened() {
        let e = read_text(Path::new("/dev/zero"), 1024).unwrap_err();
        assert!(
            e.to_string().contains("not a regular file (a device)"),
            "{e}"
        );
        let dir = tempfile::tempdir().unwrap();
        let e = read_text(dir.path(), 1024).unwrap_err();
        assert!(e.to_string().contains("(a directory)"), "{e}");
        let fifo = dir.path().join("fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            // Opened, it would wait for a writer for ever.
            let e = read_text(&fifo, 1024).unwrap_err();
            assert!(e.to_string().contains("(a FIFO)"), "{e}");
        }
    }

    #[test]
    fn nul_and_non_utf8_bytes_are_named_with_their_offset() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        std::fs::write(&path, b"ab\0c").unwrap();
        assert!(
            read_text(&path, 100)
                .unwrap_err()
                .to_string()
                .contains("offset 2")
        );
        std::fs::write(&path, b"abc\xff").unwrap();
        assert!(
            read_text(&path, 100)
                .unwrap_err()
                .to_string()
                .contains("offset 3")
        );
        // The line and the column (in characters) an editor shows.
        std::fs::write(&path, b"a = 1\nname = \"\xe2\x9c\x93 caf\xe9\"").unwrap();
        let e = read_text(&path, 100).unwrap_err().to_string();
        assert!(e.contains("on line 2, column 14, offset 21"), "{e}");
        std::fs::write(&path, "ok ✓").unwrap();
        assert_eq!(read_text(&path, 100).unwrap(), "ok ✓");
    }
}
