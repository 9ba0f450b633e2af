//! The studio page's live view, wired: frames are tapped in two places
//! (the segment stage, for frames outside a session: learning, waiting,
//! initialising; the fan-out, for tracked frames with their points and
//! pose) into one queue that keeps only the newest [`PREVIEW_QUEUE`]
//! frames, and one thread encodes them and hands them to the live hub.
//! Neither tap ever waits: a frame the encoder has not taken in time is
//! replaced by the next one (counted).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError};

use super::payload::FrameResult;
use crate::control::{DaemonState, LatestView, LiveHub, StatusBoard, SubjectExtent};
use crate::image::{ImageBgr8, WorkScale};
use crate::output::{
    unix_ms_now, PreviewBlob, PreviewConfig, PreviewEncoder, PreviewFrame, PreviewPoint,
    PreviewRate,
};
use crate::pipeline::{Msg, PipelineError, Sink, StageError};
use crate::segment::Segmentation;
use crate::skeleton::Joint;

/// Frames waiting for the encoder: one, so that what the page shows is
/// never more than a frame behind what the taps offered.
pub const PREVIEW_QUEUE: usize = 1;

/// How often the encoder thread looks for the end of the run when no
/// frame comes.
const PREVIEW_POLL: Duration = Duration::from_millis(100);

/// Both taps' shared end of the queue.
#[derive(Debug, Clone)]
pub struct PreviewTap {
    tx: Sender<PreviewFrame>,
    /// To drop the oldest frame when the queue is full.
    rx: Receiver<PreviewFrame>,
    live: Arc<LiveHub>,
    board: Arc<StatusBoard>,
    rate: Arc<Mutex<PreviewRate>>,
    replaced: Arc<AtomicU64>,
}

impl PreviewTap {
    /// Whether the frame at `time_s` should be offered: a page is
    /// connected and the rate allows it. Also records what the frame
    /// showed for the manual placement's prefill.
    fn wants(&self, time_s: f64) -> bool {
        self.live.wanted()
            && self
                .rate
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .take(time_s)
    }

    fn offer(&self, frame: PreviewFrame) {
        let mut frame = frame;
        loop {
            match self.tx.try_send(frame) {
                Ok(()) => return,
                Err(TrySendError::Full(back)) => {
                    if self.rx.try_recv().is_ok() {
                        self.replaced.fetch_add(1, Ordering::Relaxed);
                    }
                    frame = back;
                }
                Err(TrySendError::Disconnected(_)) => return,
            }
        }
    }

    /// The segment stage's tap: a frame outside a session (`seg` when it
    /// was segmented).
    pub fn offer_unsessioned(
        &self,
        msg_frame: u64,
        time_s: f64,
        capture_time: Instant,
        frame: &ImageBgr8,
        seg: Option<&Segmentation>,
        scale: WorkScale,
    ) {
        self.live.set_latest(LatestView {
            frame: msg_frame,
            points: None,
            subject: seg.and_then(|s| subject_extent(s, &scale)),
        });
        if !self.wants(time_s) {
            return;
        }
        self.offer(PreviewFrame {
            frame: msg_frame,
            time_s,
            capture_unix_ms: capture_unix_ms(capture_time),
            image: Arc::new(frame.clone()),
            state: self.board.state().name(),
            points: None,
            outline_in_image: seg.map(|s| s.contour_in_image.clone()).unwrap_or_default(),
            skin: seg.map(skin_of).unwrap_or_default(),
            motion: None,
            scale,
        });
    }
}

/// The subject's head top and height in the input's pixels (the
/// placement's prefill, which the page posts back as input pixels).
fn subject_extent(seg: &Segmentation, scale: &WorkScale) -> Option<SubjectExtent> {
    let head_top = seg.head_top_in_image?;
    (seg.area_px > 0).then_some(SubjectExtent {
        head_top_in_image: scale.to_input(head_top),
        body_height_px: seg.body_height_px * scale.input_from_work().y,
    })
}

fn capture_unix_ms(capture_time: Instant) -> f64 {
    unix_ms_now() - capture_time.elapsed().as_secs_f64() * 1e3
}

fn skin_of(seg: &Segmentation) -> Vec<PreviewBlob> {
    seg.skin_blobs
        .iter()
        .map(|b| PreviewBlob {
            label: b.label.name(),
            center_in_image: b.center_in_image,
            // The disc of the blob's area.
            radius_px: (b.area_px as f32 / std::f32::consts::PI).sqrt(),
        })
        .collect()
}

/// The fan-out's tap: tracked frames with their points and pose.
#[derive(Debug)]
pub struct PreviewTapSink(pub PreviewTap);

impl Sink for PreviewTapSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        let tap = &self.0;
        let result = &msg.payload;
        // The placement's prefill in the input's pixels; the frame below
        // stays in working pixels and its message converts (`scale`).
        tap.live.set_latest(LatestView {
            frame: msg.header.source_seq,
            points: (!result.track.lost).then_some(result.track_in_input().points_in_image),
            subject: subject_extent(&result.seg, &result.scale),
        });
        let points = result.track.points_in_image;
        if !tap.wants(msg.header.frame_time_s) {
            return Ok(());
        }
        let state = if result.track.lost {
            DaemonState::Lost
        } else {
            DaemonState::Tracking
        };
        tap.offer(PreviewFrame {
            frame: msg.header.source_seq,
            time_s: msg.header.frame_time_s,
            capture_unix_ms: capture_unix_ms(msg.header.capture_time),
            image: result.frame.clone(),
            state: state.name(),
            points: Some(
                Joint::ALL
                    .iter()
                    .map(|j| PreviewPoint {
                        name: j.name(),
                        point_in_image: points[j.index()],
                        confidence: result.track.confidence[j.index()],
                    })
                    .collect(),
            ),
            outline_in_image: result.seg.contour_in_image.clone(),
            skin: skin_of(&result.seg),
            motion: Some(result.motion.pose.to_bvh_values()),
            scale: result.scale,
        });
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        Ok(())
    }
}

/// The running encoder thread.
#[derive(Debug)]
pub struct PreviewThread {
    handle: std::thread::JoinHandle<()>,
    replaced: Arc<AtomicU64>,
}

impl PreviewThread {
    /// Waits for the thread, which ends once both taps are gone.
    pub fn join(self) {
        if self.handle.join().is_err() {
            tracing::error!("studio live-view thread panicked");
        }
        let replaced = self.replaced.load(Ordering::Relaxed);
        if replaced > 0 {
            tracing::info!("studio live view: {replaced} frames replaced before encoding");
        }
    }
}

/// Starts the encoder thread; the taps feed it.
pub fn spawn_preview(
    cfg: &PreviewConfig,
    live: Arc<LiveHub>,
    board: Arc<StatusBoard>,
) -> Result<(PreviewTap, PreviewThread), PipelineError> {
    let (tx, rx) = crossbeam_channel::bounded(PREVIEW_QUEUE);
    let replaced = Arc::new(AtomicU64::new(0));
    let tap = PreviewTap {
        tx,
        rx: rx.clone(),
        live: live.clone(),
        board,
        rate: Arc::new(Mutex::new(PreviewRate::new(cfg))),
        replaced: replaced.clone(),
    };
    let mut encoder = PreviewEncoder::new(cfg);
    let handle = std::thread::Builder::new()
        .name("preview".to_string())
        .spawn(move || loop {
            match rx.recv_timeout(PREVIEW_POLL) {
                Ok(frame) => match encoder.encode(&frame) {
                    Ok(message) => live.publish(message),
                    Err(error) => tracing::warn!("{error}"),
                },
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
        })
        .map_err(|source| PipelineError::Spawn {
            stage: "preview".to_string(),
            source,
        })?;
    Ok((tap, PreviewThread { handle, replaced }))
}
