//! Where the library's warnings and notes go. Rigs report them as `log` records (a USB latency
//! timer, no real-time priority, an unknown servo model, a servo brought back inside its
//! limits, a failure on exit); headless, each is printed on stderr as `warning: …` or `note: …`,
//! escaped like every message from quell; while the workbench holds the screen they are kept
//! for its status bar instead, where stderr would garble the screen.

use std::sync::Mutex;

use super::terminal::message;

/// `Some` while the workbench holds the screen: the lines kept for it.
static HELD: Mutex<Option<Vec<String>>> = Mutex::new(None);

struct Notes;

static NOTES: Notes = Notes;

impl log::Log for Notes {
    fn enabled(&self, metadata: &log::Metadata) -> bool {
        // quell's own records (dependencies log their protocol chatter at debug and below).
        metadata.level() <= log::Level::Info && metadata.target().starts_with("quell")
    }

    fn log(&self, record: &log::Record) {
        if !self.enabled(record.metadata()) {
            return;
        }
        let kind = if record.level() <= log::Level::Warn {
            "warning"
        } else {
            "note"
        };
        let line = format!("{kind}: {}", message(&record.args().to_string()));
        match HELD.lock().as_deref_mut() {
            Ok(Some(held)) => held.push(line),
            _ => eprintln!("{line}"),
        }
    }

    fn flush(&self) {}
}

/// Sends the library's records here (once, at start).
pub(crate) fn install() {
    if log::set_logger(&NOTES).is_ok() {
        log::set_max_level(log::LevelFilter::Info);
    }
}

/// Keeps records for the workbench from now on.
pub(crate) fn hold() {
    if let Ok(mut held) = HELD.lock() {
        held.get_or_insert_with(Vec::new);
    }
}

/// The records kept since the last call.
pub(crate) fn drain() -> Vec<String> {
    HELD.lock()
        .ok()
        .and_then(|mut held| held.as_mut().map(std::mem::take))
        .unwrap_or_default()
}

/// Prints records again, with those kept and not yet shown first.
pub(crate) fn release() {
    let left = HELD.lock().ok().and_then(|mut held| held.take());
    for line in left.unwrap_or_default() {
        eprintln!("{line}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_kept_while_held_then_printed_again() {
        install();
        hold();
        log::warn!(target: "quell::rig", "a latency timer of 16 ms\x1b[2J");
        log::info!(target: "quell::rig", "no real-time priority");
        log::warn!(target: "dynamixel2", "not ours");
        assert_eq!(
            drain(),
            [
                "warning: a latency timer of 16 ms\\x1b[2J",
                "note: no real-time priority"
            ]
        );
        assert!(drain().is_empty());
        release();
        assert!(drain().is_empty());
    }
}
