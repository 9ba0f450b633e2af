//! The mocapd topology: capture → segment → track → solve → outputs.
//!
//! Each estimation stage is a plain struct in its own folder; the adapters
//! here give them the pipeline's [`Stage`] shape and handle the initial
//! frame (DESIGN §1: the frames before it show the background only, the
//! person holds the initial pose at it). This file and `runtime.rs` are the
//! only places that create threads and channels.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{Msg, Sink, Stage, StageError};
use crate::image::ImageBgr8;
use crate::output::{MotionFrame, Recorder, VideoFileWriter};
use crate::segment::debug::draw_debug;
use crate::segment::{mask_file_name, write_mask_png, SegmentConfig, Segmentation, Segmenter};
use crate::skeleton::{InitPoints, Skeleton};
use crate::solve::{SolveConfig, SolveInput, Solver};
use crate::track::{draw_track, TrackConfig, TrackOutput, Tracker};

/// A frame and its segmentation, from the initial frame on.
#[derive(Debug, Clone)]
pub struct Segmented {
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
}

/// A segmented frame with its tracked 2D points.
#[derive(Debug, Clone)]
pub struct Tracked {
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
    pub track: TrackOutput,
}

/// Everything known about one frame at the end of the pipeline; the sinks
/// take what they need (cheap to clone for the fan-out).
#[derive(Debug, Clone)]
pub struct FrameResult {
    pub frame: Arc<ImageBgr8>,
    pub seg: Arc<Segmentation>,
    pub track: TrackOutput,
    pub motion: MotionFrame,
}

/// Segmentation: learns the background from the frames before the initial
/// frame (which it does not pass on), learns the subject's colours at the
/// initial frame, then segments every frame.
#[derive(Debug)]
pub struct SegmentStage {
    segmenter: Segmenter,
    init: InitPoints,
    initialised: bool,
}

impl SegmentStage {
    pub fn new(cfg: &SegmentConfig, init: InitPoints) -> SegmentStage {
        SegmentStage {
            segmenter: Segmenter::new(cfg),
            init,
            initialised: false,
        }
    }
}

impl Stage for SegmentStage {
    type In = ImageBgr8;
    type Out = Segmented;

    fn process(&mut self, msg: Msg<ImageBgr8>) -> Result<Option<Segmented>, StageError> {
        let index = msg.header.source_seq;
        let frame = msg.payload;
        if index < self.init.frame {
            self.segmenter
                .learn_background(&frame)
                .map_err(StageError::fatal)?;
            return Ok(None);
        }
        if !self.initialised {
            // On a live edge the initial frame itself may have been dropped:
            // the first frame at or after it stands in (the person holds the
            // initial pose for a while).
            self.segmenter
                .set_initial(&frame, &self.init)
                .map_err(StageError::fatal)?;
            self.initialised = true;
        }
        let seg = self.segmenter.process(&frame).map_err(StageError::frame)?;
        Ok(Some(Segmented {
            frame: Arc::new(frame),
            seg: Arc::new(seg),
        }))
    }
}

/// Tracking: starts at the initial points on the first segmented frame.
#[derive(Debug)]
pub struct TrackStage {
    cfg: TrackConfig,
    init: InitPoints,
    tracker: Option<Tracker>,
}

impl TrackStage {
    pub fn new(cfg: &TrackConfig, init: InitPoints) -> TrackStage {
        TrackStage {
            cfg: cfg.clone(),
            init,
            tracker: None,
        }
    }
}

impl Stage for TrackStage {
    type In = Segmented;
    type Out = Tracked;

    fn process(&mut self, msg: Msg<Segmented>) -> Result<Option<Tracked>, StageError> {
        let Segmented { frame, seg } = msg.payload;
        let track = match self.tracker.as_mut() {
            Some(tracker) => tracker.process(&frame, &seg).map_err(StageError::frame)?,
            None => {
                let tracker =
                    Tracker::new(&self.cfg, &self.init, &frame, &seg).map_err(StageError::fatal)?;
                self.tracker = Some(tracker);
                TrackOutput {
                    points_in_image: self.init.points_in_image,
                    confidence: [1.0; crate::skeleton::JOINT_COUNT],
                    lost: false,
                }
            }
        };
        Ok(Some(Tracked { frame, seg, track }))
    }
}

/// Solve: 3D points, limb IK and root motion → a pose per frame.
#[derive(Debug)]
pub struct SolveStage {
    solver: Solver,
}

impl SolveStage {
    pub fn new(skeleton: Skeleton, init: &InitPoints, cfg: &SolveConfig) -> SolveStage {
        SolveStage {
            solver: Solver::new(skeleton, init, cfg),
        }
    }
}

impl Stage for SolveStage {
    type In = Tracked;
    type Out = FrameResult;

    fn process(&mut self, msg: Msg<Tracked>) -> Result<Option<FrameResult>, StageError> {
        let Tracked { frame, seg, track } = msg.payload;
        let input = SolveInput {
            time_s: msg.header.frame_time_s,
            points_in_image: track.points_in_image,
            confidence: track.confidence,
            lost: track.lost,
            centroid_in_image: seg.centroid_in_image,
            axis_deg: seg.axis_deg,
            depth_evidence: [None; crate::skeleton::JOINT_COUNT],
        };
        let out = self.solver.process(&input).map_err(StageError::frame)?;
        let motion = MotionFrame {
            pose: out.pose,
            lost: track.lost || out.repeated,
        };
        Ok(Some(FrameResult {
            frame,
            seg,
            track,
            motion,
        }))
    }
}

/// What the recorder reports when its take is closed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TakeSummary {
    /// Motion lines in the closed take.
    pub frames: u64,
    /// Lines repeating the last pose for frames that never arrived.
    pub repeated: u64,
    /// Lines where the subject was lost (pose held).
    pub lost: u64,
}

/// The take recorder at the end of the pipeline. `progress` is advanced
/// per frame; `summary` is filled when the take is closed.
#[derive(Debug)]
pub struct RecordSink {
    pub recorder: Recorder,
    pub progress: Option<indicatif::ProgressBar>,
    pub summary: Arc<std::sync::Mutex<Option<TakeSummary>>>,
}

impl Sink for RecordSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        let index = msg.header.source_seq;
        self.recorder
            .record(index, &msg.payload.motion)
            .map_err(StageError::fatal)?;
        if let Some(progress) = &self.progress {
            progress.set_position(index + 1);
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        let (repeated, lost) = (self.recorder.repeated_frames(), self.recorder.lost_frames());
        let frames = self.recorder.close().map_err(StageError::fatal)?;
        if let Ok(mut slot) = self.summary.lock() {
            *slot = Some(TakeSummary {
                frames,
                repeated,
                lost,
            });
        }
        Ok(())
    }
}

/// Errors opening an output file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct OutputError {
    pub path: String,
    pub source: std::io::Error,
}

/// A JSON Lines file: `--track-out` or `--segments-out`.
#[derive(Debug)]
pub struct JsonLinesSink {
    path: PathBuf,
    out: BufWriter<File>,
    kind: JsonLinesKind,
}

/// What a [`JsonLinesSink`] writes per frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JsonLinesKind {
    /// The 2D track (DESIGN §3).
    Track,
    /// The segmentation record (centroid, axis, skin, extremities).
    Segments,
}

impl JsonLinesSink {
    pub fn create(path: &Path, kind: JsonLinesKind) -> Result<JsonLinesSink, OutputError> {
        let file = File::create(path).map_err(|source| OutputError {
            path: path.display().to_string(),
            source,
        })?;
        Ok(JsonLinesSink {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            kind,
        })
    }

    fn io(&self, source: std::io::Error) -> StageError {
        StageError::fatal(OutputError {
            path: self.path.display().to_string(),
            source,
        })
    }
}

impl Sink for JsonLinesSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        let index = msg.header.source_seq;
        let line = match self.kind {
            JsonLinesKind::Track => msg
                .payload
                .track
                .to_track_line(index, msg.header.frame_time_s),
            JsonLinesKind::Segments => {
                serde_json::to_string(&msg.payload.seg.record(index)).map_err(StageError::fatal)?
            }
        };
        let result = writeln!(self.out, "{line}");
        result.map_err(|e| self.io(e))
    }

    fn finish(&mut self) -> Result<(), StageError> {
        let result = self.out.flush();
        result.map_err(|e| self.io(e))
    }
}

/// `--masks-out DIR`: each frame's silhouette as `DIR/NNNNN.png`.
#[derive(Debug)]
pub struct MasksSink {
    dir: PathBuf,
}

impl MasksSink {
    pub fn create(dir: &Path) -> Result<MasksSink, OutputError> {
        std::fs::create_dir_all(dir).map_err(|source| OutputError {
            path: dir.display().to_string(),
            source,
        })?;
        Ok(MasksSink {
            dir: dir.to_path_buf(),
        })
    }
}

impl Sink for MasksSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        let path = self.dir.join(mask_file_name(msg.header.source_seq));
        write_mask_png(&path, &msg.payload.seg.silhouette).map_err(StageError::fatal)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        Ok(())
    }
}

/// `--debug-video FILE`: the input with the segmentation (class tint,
/// outline, centroid and axis, skin blobs, extremities) and the tracked
/// skeleton drawn over it — what a user opens to see why a take went wrong.
#[derive(Debug)]
pub struct DebugVideoSink {
    path: PathBuf,
    fps: f64,
    writer: Option<VideoFileWriter>,
}

impl DebugVideoSink {
    /// The file is opened at the first frame (its size is known then).
    pub fn new(path: &Path, fps: f64) -> DebugVideoSink {
        DebugVideoSink {
            path: path.to_path_buf(),
            fps,
            writer: None,
        }
    }
}

impl Sink for DebugVideoSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        let FrameResult {
            frame, seg, track, ..
        } = &msg.payload;
        let mut image = draw_debug(frame, seg).map_err(StageError::frame)?;
        draw_track(&mut image, track).map_err(StageError::frame)?;
        let writer = match self.writer.as_mut() {
            Some(writer) => writer,
            None => self.writer.insert(
                VideoFileWriter::create(&self.path, image.width, image.height, self.fps)
                    .map_err(StageError::fatal)?,
            ),
        };
        writer.write(&image).map_err(StageError::fatal)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        match self.writer.take() {
            Some(writer) => writer.finish().map_err(StageError::fatal),
            None => Ok(()),
        }
    }
}

/// The VMC sender at the end of the pipeline.
#[derive(Debug)]
pub struct VmcOut(pub crate::output::VmcSink);

impl Sink for VmcOut {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        let motion = msg.with_payload(msg.payload.motion.clone());
        self.0.consume(motion)
    }

    fn finish(&mut self) -> Result<(), StageError> {
        self.0.finish()
    }
}

/// The live BVH stream server at the end of the pipeline; it never blocks
/// on a client (each has its own bounded buffer).
#[derive(Debug)]
pub struct StreamSink {
    pub server: Option<crate::output::StreamServer>,
    /// Filled with the server's final counters when it closes.
    pub summary: Arc<std::sync::Mutex<Option<crate::output::StreamStats>>>,
}

impl Sink for StreamSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        if let Some(server) = self.server.as_mut() {
            let values = msg.payload.motion.pose.to_bvh_values();
            server.send_frame_captured_at(&values, msg.header.capture_time);
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        if let Some(server) = self.server.take() {
            let stats = server.close();
            if let Ok(mut slot) = self.summary.lock() {
                *slot = Some(stats);
            }
            tracing::info!(
                lines_sent = stats.lines_sent,
                lines_dropped = stats.lines_dropped,
                clients_total = stats.connected_total,
                disconnected_slow = stats.disconnected_slow,
                "stream closed"
            );
        }
        Ok(())
    }
}
