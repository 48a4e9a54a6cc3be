//! The status line's message and how serious it is. The severity is given where the message is
//! made (an error event, a refusal, a warning about lost samples), never read back from its
//! words: the status bar colours it and the message log keeps it by this type.

/// How serious a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum Severity {
    #[default]
    Info,
    /// Something was refused or lost, or needs the user's eye; the session goes on.
    Warning,
    /// Something failed.
    Error,
}

/// A message for the status line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Message {
    text: String,
    severity: Severity,
}

impl Message {
    pub fn info(text: impl Into<String>) -> Self {
        Self::new(Severity::Info, text)
    }

    pub fn warning(text: impl Into<String>) -> Self {
        Self::new(Severity::Warning, text)
    }

    pub fn error(text: impl Into<String>) -> Self {
        Self::new(Severity::Error, text)
    }

    pub fn new(severity: Severity, text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            severity,
        }
    }

    pub fn text(&self) -> &str {
        &self.text
    }

    pub fn severity(&self) -> Severity {
        self.severity
    }

    /// Adds `more` to the message, which is then as serious as its most serious part.
    pub fn push(&mut self, severity: Severity, more: &str) {
        self.text.push_str(more);
        self.severity = self.severity.max(severity);
    }
}

impl std::ops::Deref for Message {
    type Target = str;
    fn deref(&self) -> &str {
        &self.text
    }
}

impl std::fmt::Display for Message {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

/// More of the same message, no more serious.
impl std::ops::AddAssign<&str> for Message {
    fn add_assign(&mut self, more: &str) {
        self.text.push_str(more);
    }
}

impl std::ops::AddAssign<&String> for Message {
    fn add_assign(&mut self, more: &String) {
        self.text.push_str(more);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_is_as_serious_as_its_most_serious_part() {
        let mut m = Message::info("moved");
        m += ", 95 % reduction";
        assert_eq!(m.severity(), Severity::Info);
        m.push(Severity::Warning, "; the IMU lost samples: nothing learned");
        assert_eq!(m.severity(), Severity::Warning);
        m.push(Severity::Info, "; done");
        assert_eq!(m.severity(), Severity::Warning);
        assert_eq!(
            &*m,
            "moved, 95 % reduction; the IMU lost samples: nothing learned; done"
        );
    }
}
