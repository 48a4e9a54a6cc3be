//! Progress of long headless jobs: one line on stderr per phase, trial or step, with the time
//! since the job began, so that a move, a refinement or an experiment is never silent for
//! tens of seconds. Stdout stays the command's report (one JSON document with `--json`);
//! `--quiet` silences progress. The library never prints (it would garble the workbench): it
//! tells its phases through callbacks, and this reporter shows them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::terminal::message;

/// `--quiet`, set once at start.
static QUIET: AtomicBool = AtomicBool::new(false);

/// Silences (or not) every progress line from now on.
pub(crate) fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Tells one job's progress on stderr, each line `job: what (elapsed s)`.
pub(crate) struct Progress {
    job: &'static str,
    start: Instant,
}

impl Progress {
    /// A reporter for `job` (the command's name), its clock starting now.
    pub(crate) fn new(job: &'static str) -> Self {
        Progress {
            job,
            start: Instant::now(),
        }
    }

    /// One progress line (escaped: it may quote a name from outside), unless `--quiet`.
    pub(crate) fn line(&self, what: &str) {
        if !QUIET.load(Ordering::Relaxed) {
            eprintln!("{}", self.format(what, self.start.elapsed().as_secs_f64()));
        }
    }

    fn format(&self, what: &str, elapsed_s: f64) -> String {
        format!("{}: {} ({elapsed_s:.1} s)", self.job, message(what))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_names_the_job_and_the_time_and_escapes_the_rest() {
        let p = Progress::new("move");
        assert_eq!(
            p.format("settling at the start pose", 1.26),
            "move: settling at the start pose (1.3 s)"
        );
        assert_eq!(p.format("a\x1b[2J\nb", 0.0), "move: a\\x1b[2J\\nb (0.0 s)");
    }
}
