//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The repository root (where Cargo.toml is).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared/data/mocap`, or `None` (the caller skips with a message).
pub fn shared_mocap_dir() -> Option<PathBuf> {
    let dir = repo_root().join("../shared/data/mocap");
    dir.is_dir().then_some(dir)
}

/// A clip under `../shared/data/mocap`, or `None` after printing why the
/// test is skipped.
pub fn shared_clip(relative: &str) -> Option<PathBuf> {
    match shared_mocap_dir() {
        Some(dir) if dir.join(relative).is_file() => Some(dir.join(relative)),
        _ => {
            eprintln!("SKIPPED: ../shared/data/mocap/{relative} is absent");
            None
        }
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
