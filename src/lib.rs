//! quell: data-driven input shaping for flexible robot arms.
//!
//! The library holds every step of the method so that the TUI and the headless commands share
//! one implementation: [`shaping`] designs and applies input shapers, [`analysis`] turns a window
//! of IMU samples into vibration modes.

pub mod accel;
pub mod analysis;
pub mod cli;
pub mod emulate;
pub mod experiment;
pub mod input;
pub mod map;
pub mod moves;
pub mod profile;
pub mod recording;
pub mod refine;
pub mod replay;
pub mod rig;
pub mod schedule;
pub mod shaping;
pub mod survey;
pub mod theme;
pub mod tomlfile;
pub mod tui;
pub mod vocabulary;
pub mod worker;

/// What the unit tests share.
#[cfg(test)]
pub(crate) mod testing {
    /// A proptest configuration of `cases` cases whose failures are kept under
    /// `tests/proptest-regressions/` (the repository's top level holds no other folders).
    pub fn proptest_cases(cases: u32) -> proptest::test_runner::Config {
        proptest::test_runner::Config {
            cases,
            failure_persistence: Some(Box::new(
                proptest::test_runner::FileFailurePersistence::SourceParallel(
                    "tests/proptest-regressions",
                ),
            )),
            ..proptest::test_runner::Config::default()
        }
    }
}
