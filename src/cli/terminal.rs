//! Text from outside (file names, file contents quoted in errors) made safe for a terminal:
//! control characters escaped, so a name with an escape sequence cannot restyle, move or clear
//! the user's terminal or fake a line, and length capped, so a gigantic input never becomes a
//! gigantic error line.

/// Characters of an error message shown at most; the rest is counted.
pub(crate) const MAX_ERROR_CHARS: usize = 2000;
/// Characters of a name (a path) shown at most.
pub(crate) const MAX_NAME_CHARS: usize = 300;

use quell::input::escaped;

/// A name (a path, a profile name) for a message, escaped and capped at [`MAX_NAME_CHARS`].
pub(crate) fn shown(name: &str) -> String {
    escaped(name, MAX_NAME_CHARS)
}

/// An error message for stderr, escaped (an error is one line: a newline in it came from a
/// name or a file) and capped at [`MAX_ERROR_CHARS`].
pub(crate) fn message(text: &str) -> String {
    escaped(text, MAX_ERROR_CHARS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use quell::input::is_unsafe;

    #[test]
    fn escape_sequences_are_shown_not_obeyed() {
        assert_eq!(shown("a\x1b[2Jb\r\0"), "a\\x1b[2Jb\\r\\0");
        assert_eq!(shown("x\ny"), "x\\ny");
        assert_eq!(message("x\ny\tz"), "x\\ny\\tz");
        assert_eq!(shown("\u{202e}txt.exe"), "\\u{202e}txt.exe");
        assert_eq!(shown("\u{9b}31m"), "\\x9b31m");
        assert_eq!(shown("kart°/μ.toml"), "kart°/μ.toml");
    }

    #[test]
    fn a_gigantic_message_is_cut_with_a_count() {
        let text = "\0".repeat(1 << 20);
        let m = message(&text);
        assert!(m.starts_with("\\0\\0"));
        assert!(m.ends_with(&format!("… ({} bytes more)", (1 << 20) - MAX_ERROR_CHARS)));
        assert!(m.chars().count() < 3 * MAX_ERROR_CHARS);
    }

    proptest! {
        #![proptest_config(crate::testing::proptest_cases(256))]
        /// Whatever the input, nothing unsafe reaches the terminal, and the length is bounded.
        #[test]
        fn nothing_unsafe_gets_through(text in ".*", bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let lossy = String::from_utf8_lossy(&bytes).into_owned();
            for input in [text, lossy] {
                let s = shown(&input);
                prop_assert!(!s.chars().any(is_unsafe), "{s:?}");
                prop_assert!(s.chars().count() <= 8 * MAX_NAME_CHARS + 40);
                let m = message(&input);
                prop_assert!(!m.chars().any(is_unsafe));
                // Text with nothing to escape, short enough, is shown as it is.
                if !input.chars().any(is_unsafe) && input.chars().count() <= MAX_NAME_CHARS {
                    prop_assert_eq!(s, input);
                }
            }
        }
    }
}
