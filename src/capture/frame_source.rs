//! [`FrameSource`]: what the application needs of any source of BGR frames
//! (a replayed file, a V4L2 camera, a nokhwa camera), so that one boxed
//! source type runs through the same pipeline.

use super::live::{CameraControls, LiveCounters};
use super::replay::ReplaySource;
use crate::image::{ImageBgr8, WorkScale};
use crate::pipeline::Source;

/// A pipeline source of BGR frames that can describe itself.
pub trait FrameSource: Source<Out = ImageBgr8> {
    /// Frames per second (a file's or override; what a camera's driver set).
    fn fps(&self) -> f64;

    /// Width and height of every frame delivered, in pixels: the working
    /// size of [`FrameSource::scale`].
    fn frame_size(&self) -> (u32, u32);

    /// The input's size (the camera's or file's) and the working size the
    /// frames are delivered at; points shown to the user are in the
    /// input's pixels ([`WorkScale::to_input`]). Not scaled by default.
    fn scale(&self) -> WorkScale {
        let (width, height) = self.frame_size();
        WorkScale::identity(width, height)
    }

    /// Frames in the input when known (a file); `None` for a camera.
    fn frame_count_hint(&self) -> Option<u64>;

    /// The input in messages: a path, or a camera and its format.
    fn describe(&self) -> String;

    /// Whether frames arrive on their own clock (a camera, a realtime
    /// replay): the edge after capture must then drop the oldest frame
    /// rather than block (README, Pipeline).
    fn is_live(&self) -> bool;

    /// A camera's counts (driver drops, timeouts, reconnects).
    fn live_counters(&self) -> Option<LiveCounters> {
        None
    }

    /// A camera's automatic-control lock handle.
    fn camera_controls(&self) -> Option<CameraControls> {
        None
    }
}

impl FrameSource for ReplaySource {
    fn fps(&self) -> f64 {
        ReplaySource::fps(self)
    }

    fn frame_size(&self) -> (u32, u32) {
        ReplaySource::frame_size(self)
    }

    fn scale(&self) -> WorkScale {
        ReplaySource::scale(self)
    }

    fn frame_count_hint(&self) -> Option<u64> {
        ReplaySource::frame_count_hint(self)
    }

    fn describe(&self) -> String {
        self.path().display().to_string()
    }

    fn is_live(&self) -> bool {
        self.is_realtime()
    }
}
