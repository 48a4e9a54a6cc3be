//! What the unit tests share, in the library and the binary alike.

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
