//! What travels between the daemon's stages: a frame and what each stage
//! learnt about it, shared by `Arc` so that the fan-out to the sinks is
//! cheap.

use std::sync::Arc;

use crossbeam_channel::Receiver;

use crate::control::{Session, StatusBoard};
use crate::image::ImageBgr8;
use crate::output::MotionFrame;
use crate::segment::Segmentation;
use crate::track::TrackOutput;

/// A frame and its segmentation, from a session's initial frame on.
#[derive(Debug, Clone)]
pub struct Segmented {
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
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
    pub track: TrackOutput,
    pub session: Arc<Session>,
    pub starts: bool,
    pub ends: bool,
}

/// Everything known about one frame at the end of the pipeline; the sinks
/// take what they need (cheap to clone for the fan-out).
#[derive(Debug, Clone)]
pub struct FrameResult {
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
    pub track: TrackOutput,
    pub motion: MotionFrame,
    pub session: Arc<Session>,
    /// See [`Segmented::ends`].
    pub ends: bool,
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
