//! Errors of the replay source; each names the file (or folder) concerned.

use std::path::PathBuf;

/// Why a replay input cannot be opened or read on.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error("replay input {path} does not exist")]
    Missing { path: PathBuf },
    #[error("cannot read replay input {path}: {source}")]
    Unreadable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path} is not a video OpenCV's FFmpeg backend can read (corrupt, or not a video)")]
    NotVideo { path: PathBuf },
    #[error("replay input {path} has no frames")]
    ZeroFrames { path: PathBuf },
    #[error("image {path} cannot be decoded (png, jpg or bmp expected)")]
    BadImage { path: PathBuf },
    #[error("image {path} has no frame number in its name (e.g. frame_0012.png)")]
    NoFrameNumber { path: PathBuf },
    #[error("images {first} and {second} have the same frame number {number}")]
    DuplicateFrameNumber {
        first: PathBuf,
        second: PathBuf,
        number: u64,
    },
    #[error(
        "{path}: frame {frame} is {found_width}x{found_height}, \
         but the input started at {width}x{height}"
    )]
    FrameSizeChanged {
        path: PathBuf,
        frame: u64,
        width: u32,
        height: u32,
        found_width: u32,
        found_height: u32,
    },
    #[error("{path}: decoding failed at frame {frame}: {reason}")]
    Decode {
        path: PathBuf,
        frame: u64,
        reason: String,
    },
    #[error("replay frame rate {fps} (option fps_override) must be a positive number")]
    InvalidFps { fps: f64 },
}
