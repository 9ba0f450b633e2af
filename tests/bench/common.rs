//! What the bench commands (and `tests/it/working.rs`) share, included by
//! each with `#[path]`: every bench is its own crate.

use std::path::{Path, PathBuf};
use std::process::Command;

/// `dir/video.mp4` as MJPEG in AVI (`dir/video.avi`, made once), the
/// webcam's format: `ffmpeg -c:v mjpeg -q:v 3`.
pub fn mjpeg(dir: &Path) -> PathBuf {
    let avi = dir.join("video.avi");
    if !avi.exists() {
        let status = Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-i"])
            .arg(dir.join("video.mp4"))
            .args(["-c:v", "mjpeg", "-q:v", "3"])
            .arg(&avi)
            .status()
            .expect("ffmpeg runs");
        assert!(status.success(), "ffmpeg could not encode MJPEG");
    }
    avi
}
