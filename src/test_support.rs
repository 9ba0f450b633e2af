//! Helpers shared by the unit tests.

use proptest::test_runner::{Config, FileFailurePersistence};

/// Property tests write no regression files (the repository's layout is
/// fixed); a case worth keeping becomes an explicit unit test instead.
pub(crate) fn property_config(cases: u32) -> Config {
    Config {
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::with_cases(cases)
    }
}
