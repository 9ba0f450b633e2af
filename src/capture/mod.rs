//! Frame sources. Replay (`replay.rs`) turns a video file or a folder of
//! numbered images into a [`crate::pipeline::Source`] of
//! [`crate::image::ImageBgr8`] frames, paced like a camera or as fast as
//! possible. Live cameras (`live/`) are V4L2 devices on Linux (`v4l2/`)
//! or, with the `nokhwa` cargo feature, any camera nokhwa supports
//! (`nokhwa.rs`). Every kind is a [`FrameSource`]. This module uses only
//! the pipeline's `Source` trait.

mod error;
mod folder;
mod frame_source;
mod libav;
pub mod live;
#[cfg(feature = "nokhwa")]
pub mod nokhwa;
mod pacing;
mod replay;
pub mod scale;
#[cfg(target_os = "linux")]
pub mod v4l2;

pub use error::CaptureError;
pub use folder::{frame_number, list_frames, order_frames, IMAGE_EXTENSIONS};
pub use frame_source::FrameSource;
pub use live::{CameraControls, CameraError, LiveCounters, LiveCounts};
pub use pacing::Pacing;
pub use replay::{open_replay, ReplayOptions, ReplaySource, DEFAULT_FPS};
