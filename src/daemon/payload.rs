//! What travels between the daemon's stages: a frame and what each stage
//! learnt about it, shared by `Arc` so that the fan-out to the sinks is
//! cheap.

use std::sync::Arc;

use crossbeam_channel::Receiver;

use crate::control::{Session, StatusBoard};
use crate::image::{ImageBgr8, WorkScale};
use crate::output::MotionFrame;
use crate::segment::Segmentation;
use crate::track::TrackOutput;

/// A frame and its segmentation, from a session's initial frame on.
#[derive(Debug, Clone)]
pub struct Segmented {
    /// The working image (see [`FrameResult::scale`]).
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
    /// The input's size and the working image's.
    pub scale: WorkScale,
    /// The tracking session the frame belongs to.
    pub session: Arc<Session>,
    /// The session's initial frame: the tracker and solver start here.
    pub starts: bool,
    /// The session's last frame (the background is being learnt again):
    /// the recorder closes its take after it.
    pub ends: bool,
}

/// A segmented frame with its tracked 2D points.
#[derive(Debug, Clone)]
pub struct Tracked {
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
    pub scale: WorkScale,
    pub track: TrackOutput,
    pub session: Arc<Session>,
    pub starts: bool,
    pub ends: bool,
}

/// Everything known about one frame at the end of the pipeline; the sinks
/// take what they need (cheap to clone for the fan-out).
///
/// `frame`, `seg` and `track` are in the **working** image's pixels
/// (`scale.work_size`, `capture.working_width`), which are the input's
/// only when the input is no wider than the working width. Anything shown
/// to a user is in the input's pixels: a point goes there with
/// `scale.to_input(p)` (a per-axis multiplication by
/// `scale.input_from_work()`), the 17 points at once with
/// [`FrameResult::track_in_input`].
#[derive(Debug, Clone)]
pub struct FrameResult {
    /// The working image the stages saw.
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
    /// The input's size and the working image's.
    pub scale: WorkScale,
    /// The 17 points in working pixels (see [`FrameResult::track_in_input`]).
    pub track: TrackOutput,
    pub motion: MotionFrame,
    pub session: Arc<Session>,
    /// See [`Segmented::ends`].
    pub ends: bool,
}

impl FrameResult {
    /// The tracked points in the input's pixels (init.json coordinates of
    /// the camera's or file's frames), with their confidences and state.
    pub fn track_in_input(&self) -> TrackOutput {
        TrackOutput {
            points_in_image: self.track.points_in_image.map(|p| self.scale.to_input(p)),
            ..self.track
        }
    }
}

/// What connects a stage to the control API: the board it reports on and,
/// for the stages that take commands, the receiving end of their channel.
#[derive(Debug, Clone)]
pub struct StageControl<C> {
    pub board: Arc<StatusBoard>,
    pub commands: Option<Receiver<C>>,
}

impl<C> StageControl<C> {
    /// A stage that reports on `board` and takes no commands (`convert`).
    pub fn board_only(board: Arc<StatusBoard>) -> StageControl<C> {
        StageControl {
            board,
            commands: None,
        }
    }
}
