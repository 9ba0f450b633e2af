//! The built-in demo recording, rendered once into the user's cache.

use std::path::PathBuf;

use super::{progress_bar, AppError};
use crate::synth::{self, StartPose, SynthOptions};

/// Bumped whenever the demo's look or motion changes, so that an old cached
/// render is not reused.
const DEMO_VERSION: &str = "demo-v2";
/// The demo's empty room lasts longer than `capture.background_s` (1 s),
/// so that the background is learnt before the person steps in.
const DEMO_BACKGROUND_S: f64 = 1.5;
const DEMO_COMPLETE_MARKER: &str = "complete.json";

/// Renders the built-in demo motion once into the user's cache folder
/// (`$MOCAPD_CACHE_DIR`, else `$XDG_CACHE_HOME/mocapd`, else
/// `~/.cache/mocapd`) and returns its folder.
pub fn demo_recording() -> Result<PathBuf, AppError> {
    let dir = cache_dir().join(DEMO_VERSION);
    let marker = dir.join(DEMO_COMPLETE_MARKER);
    if marker.is_file() {
        return Ok(dir);
    }
    eprintln!(
        "mocapd: rendering the demo recording into {} (once)",
        dir.display()
    );
    let bar = progress_bar(0, "frames");
    let mut progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let report = synth::synthesize_bvh(
        &synth::demo_motion(),
        "built-in demo motion",
        &dir,
        // The person steps in, holds a T-pose, then moves: the daemon
        // initialises automatically, as it would for a user.
        &SynthOptions {
            background_s: DEMO_BACKGROUND_S,
            start_pose: Some(StartPose::T),
            ..SynthOptions::default()
        },
        &mut progress,
    )?;
    bar.finish_and_clear();
    let text = serde_json::to_string_pretty(&report).unwrap_or_default();
    std::fs::write(&marker, text).map_err(|source| AppError::Io {
        path: marker.display().to_string(),
        source,
    })?;
    Ok(dir)
}

fn cache_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("MOCAPD_CACHE_DIR") {
        return PathBuf::from(dir);
    }
    if let Some(dir) = std::env::var_os("XDG_CACHE_HOME") {
        return PathBuf::from(dir).join("mocapd");
    }
    match std::env::var_os("HOME") {
        Some(home) => PathBuf::from(home).join(".cache/mocapd"),
        None => std::env::temp_dir().join("mocapd-cache"),
    }
}
