//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The repository root (where Cargo.toml is).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Set to `1` by `.ci/run`: a test whose shared data is absent then fails
/// (panics, naming the path) instead of skipping, so CI cannot go green by
/// skipping. Unset on a user's clone, where the tests skip with a message.
pub const REQUIRE_DATA_VAR: &str = "MOCAPD_REQUIRE_DATA";

/// Overrides where the mocap clips are (default `../shared/data/mocap`
/// beside the checkout): a checkout elsewhere, or a path that does not
/// exist to try the skip / the failure.
pub const MOCAP_DIR_VAR: &str = "MOCAPD_MOCAP_DIR";

/// Set to `1` by `.ci/run`, which installs Blender: the import tests then
/// fail when `blender` cannot run, instead of skipping.
pub const REQUIRE_BLENDER_VAR: &str = "MOCAPD_REQUIRE_BLENDER";

/// Whether [`REQUIRE_BLENDER_VAR`] is set (to anything but empty or `0`).
pub fn blender_required() -> bool {
    std::env::var_os(REQUIRE_BLENDER_VAR).is_some_and(|v| !v.is_empty() && v != "0")
}

/// Whether [`REQUIRE_DATA_VAR`] is set (to anything but empty or `0`).
pub fn data_required() -> bool {
    std::env::var_os(REQUIRE_DATA_VAR).is_some_and(|v| !v.is_empty() && v != "0")
}

/// Where the mocap clips should be: [`MOCAP_DIR_VAR`] if set, else
/// `../shared/data/mocap`.
pub fn mocap_dir_path() -> PathBuf {
    std::env::var_os(MOCAP_DIR_VAR)
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/data/mocap"))
}

/// A test's shared data (`what`, a path) is absent: prints why the test is
/// skipped, or panics when [`data_required`] (CI).
pub fn skip_missing_data(what: &std::path::Path) {
    assert!(
        !data_required(),
        "{} is absent and {REQUIRE_DATA_VAR} is set: this run must not skip the \
         tests on the shared data (lay shared/ beside the checkout, set \
         {MOCAP_DIR_VAR}, or unset {REQUIRE_DATA_VAR})",
        what.display()
    );
    eprintln!("SKIPPED: {} is absent", what.display());
}

/// The mocap clips' folder ([`mocap_dir_path`]), or `None` after
/// [`skip_missing_data`] (which panics instead when the data is required).
pub fn shared_mocap_dir() -> Option<PathBuf> {
    let dir = mocap_dir_path();
    if dir.is_dir() {
        Some(dir)
    } else {
        skip_missing_data(&dir);
        None
    }
}

/// A clip under the mocap folder, or `None` after [`skip_missing_data`]
/// (which panics instead when the data is required).
pub fn shared_clip(relative: &str) -> Option<PathBuf> {
    let path = mocap_dir_path().join(relative);
    if path.is_file() {
        Some(path)
    } else {
        skip_missing_data(&path);
        None
    }
}

/// Runs the built `mocapd` binary with `args`.
pub fn mocapd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("the mocapd binary runs")
}

/// Stderr of an output as text.
pub fn stderr_of(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}
