//! Frame sources. Replay (`replay.rs`) turns a video file or a folder of
//! numbered images into a [`crate::pipeline::Source`] of
//! [`crate::image::ImageBgr8`] frames, paced like a camera or as fast as
//! possible. This module uses only the pipeline's `Source` trait.

mod error;
mod folder;
mod pacing;
mod replay;

pub use error::CaptureError;
pub use folder::{frame_number, list_frames, order_frames, IMAGE_EXTENSIONS};
pub use pacing::Pacing;
pub use replay::{open_replay, ReplayOptions, ReplaySource, DEFAULT_FPS};
