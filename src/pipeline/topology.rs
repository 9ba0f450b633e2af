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
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::Receiver;

use super::{Msg, Sink, Stage, StageError};
use crate::capture::CameraControls;
use crate::control::{
    drain, ApiContext, ApiServer, DaemonState, InitOrigin, PhaseMachine, RecordCommand,
    SegmentAction, SegmentCommand, Session, StatusBoard, Subject, TakeAction, TakePolicy,
};
use crate::image::ImageBgr8;
use crate::output::{MotionFrame, Recorder, VideoFileWriter};
use crate::segment::debug::draw_debug;
use crate::segment::{mask_file_name, write_mask_png, SegmentConfig, Segmentation, Segmenter};
use crate::skeleton::Skeleton;
use crate::solve::thickness::ThicknessCue;
use crate::solve::{SolveConfig, SolveInput, Solver};
use crate::track::{draw_track, TrackConfig, TrackOutput, Tracker};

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

/// Segmentation: learns the background (the frames before a file init's
/// frame, or the first `capture.background_s` seconds), waits for the
/// subject and an init, learns the subject's colours at the initial frame,
/// then segments every frame. Frames before a session starts are not
/// passed on.
#[derive(Debug)]
pub struct SegmentStage {
    cfg: SegmentConfig,
    segmenter: Segmenter,
    machine: PhaseMachine,
    session: Option<Arc<Session>>,
    sessions_started: u64,
    control: StageControl<SegmentCommand>,
    /// A camera's automatic controls: unlocked while the background is
    /// learnt, locked from the first frame after it (background
    /// subtraction breaks when the camera re-adjusts to the person).
    camera: Option<CameraControls>,
    learning_background: bool,
}

impl SegmentStage {
    /// `machine` decides per frame (see [`PhaseMachine::from_file`] and
    /// [`PhaseMachine::live`]).
    pub fn new(
        cfg: &SegmentConfig,
        machine: PhaseMachine,
        control: StageControl<SegmentCommand>,
    ) -> SegmentStage {
        SegmentStage {
            cfg: cfg.clone(),
            segmenter: Segmenter::new(cfg),
            machine,
            session: None,
            sessions_started: 0,
            control,
            camera: None,
            learning_background: false,
        }
    }

    /// Locks `controls` once the background is learnt and unlocks them for
    /// every relearn.
    pub fn with_camera_controls(mut self, controls: Option<CameraControls>) -> SegmentStage {
        self.camera = controls;
        self
    }

    fn set_learning(&mut self, learning: bool) {
        if learning != self.learning_background {
            self.learning_background = learning;
            if let Some(camera) = &self.camera {
                if learning {
                    camera.request_unlock();
                } else {
                    camera.request_lock();
                }
            }
        }
    }

    /// Applies the queued commands. A relearn during a session makes
    /// `frame` that session's last (segmented with the old background and
    /// returned), so that the recorder closes its take now rather than
    /// when the next session starts.
    fn apply_commands(&mut self, frame: &mut Option<ImageBgr8>) -> Option<Segmented> {
        let commands = drain(self.control.commands.as_ref());
        let relearn = commands
            .iter()
            .any(|c| matches!(c, SegmentCommand::RelearnBackground));
        let mut last = None;
        if relearn {
            if let (Some(session), Some(image)) = (self.session.take(), frame.take()) {
                last = match self.segmenter.process(&image) {
                    Ok(seg) => Some(Segmented {
                        frame: Arc::new(image),
                        seg: Arc::new(seg),
                        session,
                        starts: false,
                        ends: true,
                    }),
                    // The frame cannot end the session: the take closes
                    // when the next one starts.
                    Err(error) => {
                        tracing::warn!("last frame before relearning skipped: {error}");
                        None
                    }
                };
            }
            self.segmenter = Segmenter::new(&self.cfg);
            self.control
                .board
                .end_sessions(DaemonState::LearningBackground);
            self.set_learning(true);
        }
        for command in commands {
            self.machine.command(command);
        }
        last
    }

    /// Learns the subject at `frame`; `None` when an API init fails (the
    /// failure is on the board and the daemon waits for another init).
    fn start_session(
        &mut self,
        frame: &ImageBgr8,
        subject: Subject,
    ) -> Result<Option<Arc<Session>>, StageError> {
        if let Err(error) = self.segmenter.set_initial(frame, &subject.init) {
            return match subject.origin {
                InitOrigin::File => Err(StageError::fatal(error)),
                InitOrigin::Api => {
                    self.control
                        .board
                        .set_last_error(format!("init not applied: {error}"));
                    self.machine.session_failed();
                    self.control.board.set_state(DaemonState::Initialising);
                    Ok(None)
                }
            };
        }
        self.sessions_started += 1;
        let session = Arc::new(Session {
            id: self.sessions_started,
            subject,
        });
        self.control.board.start_session(session.id);
        self.session = Some(session.clone());
        Ok(Some(session))
    }
}

impl Stage for SegmentStage {
    type In = ImageBgr8;
    type Out = Segmented;

    fn process(&mut self, msg: Msg<ImageBgr8>) -> Result<Option<Segmented>, StageError> {
        let mut frame = Some(msg.payload);
        if let Some(last) = self.apply_commands(&mut frame) {
            return Ok(Some(last));
        }
        let Some(frame) = frame else {
            return Ok(None);
        };
        self.control.board.set_frame_size(frame.width, frame.height);
        let action = self
            .machine
            .next_action(msg.header.source_seq, msg.header.frame_time_s);
        self.set_learning(matches!(action, SegmentAction::LearnBackground));
        let (session, starts) = match action {
            SegmentAction::LearnBackground => {
                self.control
                    .board
                    .set_state(DaemonState::LearningBackground);
                self.segmenter
                    .learn_background(&frame)
                    .map_err(StageError::fatal)?;
                return Ok(None);
            }
            SegmentAction::LookForSubject => {
                let seg = self.segmenter.process(&frame).map_err(StageError::frame)?;
                self.machine.subject_seen(seg.area_px > 0);
                if let Some(state) = self.machine.state() {
                    self.control.board.set_state(state);
                }
                return Ok(None);
            }
            SegmentAction::StartSession(subject) => match self.start_session(&frame, *subject)? {
                Some(session) => (session, true),
                None => return Ok(None),
            },
            SegmentAction::Track => match &self.session {
                Some(session) => (session.clone(), false),
                None => return Ok(None),
            },
        };
        let seg = self.segmenter.process(&frame).map_err(StageError::frame)?;
        Ok(Some(Segmented {
            frame: Arc::new(frame),
            seg: Arc::new(seg),
            session,
            starts,
            ends: false,
        }))
    }
}

/// Tracking: starts at a session's initial points on its first frame and
/// reports tracking or lost for the daemon state.
#[derive(Debug)]
pub struct TrackStage {
    cfg: TrackConfig,
    /// The tracker and the session it tracks.
    tracker: Option<(u64, Tracker)>,
    board: Arc<StatusBoard>,
}

impl TrackStage {
    pub fn new(cfg: &TrackConfig, board: Arc<StatusBoard>) -> TrackStage {
        TrackStage {
            cfg: cfg.clone(),
            tracker: None,
            board,
        }
    }
}

impl Stage for TrackStage {
    type In = Segmented;
    type Out = Tracked;

    fn process(&mut self, msg: Msg<Segmented>) -> Result<Option<Tracked>, StageError> {
        let Segmented {
            frame,
            seg,
            session,
            starts,
            ends,
        } = msg.payload;
        let track = if starts {
            let init = &session.subject.init;
            match Tracker::new(&self.cfg, init, &frame, &seg) {
                Ok(tracker) => self.tracker = Some((session.id, tracker)),
                Err(error) => {
                    self.tracker = None;
                    return match session.subject.origin {
                        InitOrigin::File => Err(StageError::fatal(error)),
                        InitOrigin::Api => {
                            self.board
                                .set_last_error(format!("init not applied: {error}"));
                            self.board.set_state(DaemonState::Initialising);
                            Ok(None)
                        }
                    };
                }
            }
            TrackOutput {
                points_in_image: init.points_in_image,
                confidence: [1.0; crate::skeleton::JOINT_COUNT],
                lost: false,
            }
        } else {
            match self.tracker.as_mut() {
                Some((id, tracker)) if *id == session.id => {
                    tracker.process(&frame, &seg).map_err(StageError::frame)?
                }
                // The session's start failed: nothing to track until the
                // next init.
                _ => return Ok(None),
            }
        };
        self.board.report_tracking(session.id, track.lost);
        Ok(Some(Tracked {
            frame,
            seg,
            track,
            session,
            starts,
            ends,
        }))
    }
}

/// Solve: 3D points, limb IK and root motion → a pose per frame, with a
/// solver for each session's skeleton.
#[derive(Debug)]
pub struct SolveStage {
    cfg: SolveConfig,
    solver: Option<(u64, Solver, ThicknessCue)>,
}

impl SolveStage {
    pub fn new(cfg: &SolveConfig) -> SolveStage {
        SolveStage {
            cfg: *cfg,
            solver: None,
        }
    }
}

impl Stage for SolveStage {
    type In = Tracked;
    type Out = FrameResult;

    fn process(&mut self, msg: Msg<Tracked>) -> Result<Option<FrameResult>, StageError> {
        let Tracked {
            frame,
            seg,
            track,
            session,
            starts,
            ends,
        } = msg.payload;
        if starts {
            let subject = &session.subject;
            let solver = Solver::new(subject.skeleton.clone(), &subject.init, &self.cfg);
            let cue = ThicknessCue::new(&subject.init);
            self.solver = Some((session.id, solver, cue));
        }
        let (solver, cue) = match self.solver.as_mut() {
            Some((id, solver, cue)) if *id == session.id => (solver, cue),
            _ => return Ok(None),
        };
        let lower_middle_forward = if self.cfg.reads_thickness() && !track.lost {
            cue.observe(&seg.silhouette, &track.points_in_image)
        } else {
            [None; 4]
        };
        let input = SolveInput {
            time_s: msg.header.frame_time_s,
            points_in_image: track.points_in_image,
            confidence: track.confidence,
            lost: track.lost,
            centroid_in_image: seg.centroid_in_image,
            axis_deg: seg.axis_deg,
            depth_evidence: [None; crate::skeleton::JOINT_COUNT],
            lower_middle_forward,
        };
        let out = solver.process(&input).map_err(StageError::frame)?;
        let motion = MotionFrame {
            pose: out.pose,
            lost: track.lost || out.repeated,
        };
        Ok(Some(FrameResult {
            frame,
            seg,
            track,
            motion,
            session,
            ends,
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
        let summary = close_take(&mut self.recorder)?;
        if let Ok(mut slot) = self.summary.lock() {
            *slot = Some(summary);
        }
        Ok(())
    }
}

/// Closes a take (exact `Frames:`) and says what it holds.
fn close_take(recorder: &mut Recorder) -> Result<TakeSummary, StageError> {
    let (repeated, lost) = (recorder.repeated_frames(), recorder.lost_frames());
    let frames = recorder.close().map_err(StageError::fatal)?;
    Ok(TakeSummary {
        frames,
        repeated,
        lost,
    })
}

/// A closed take and what it holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TakeReport {
    pub path: PathBuf,
    pub summary: TakeSummary,
}

/// Where a [`TakesSink`] puts takes and when it opens and closes them.
#[derive(Debug, Clone)]
pub struct TakesConfig {
    /// Folder for the takes (created).
    pub dir: PathBuf,
    /// Seconds per motion line.
    pub frame_time_s: f64,
    /// Open a take whenever tracking starts.
    pub auto: bool,
    /// Close a take after the subject has been lost this long (media s).
    pub close_after_lost_s: f64,
}

/// The daemon's recorder: a take per tracking session in a folder (see
/// [`TakePolicy`]), each crash-safe through the [`Recorder`]; commands
/// from `/record/start` and `/record/stop`. The closed takes are listed in
/// `takes` as they close.
#[derive(Debug)]
pub struct TakesSink {
    cfg: TakesConfig,
    policy: TakePolicy,
    current: Option<(PathBuf, Recorder)>,
    control: StageControl<RecordCommand>,
    pub progress: Option<indicatif::ProgressBar>,
    pub takes: Arc<std::sync::Mutex<Vec<TakeReport>>>,
}

impl TakesSink {
    /// Creates the folder now, so that a bad `record.dir` fails at start.
    pub fn new(
        cfg: TakesConfig,
        control: StageControl<RecordCommand>,
    ) -> Result<TakesSink, OutputError> {
        std::fs::create_dir_all(&cfg.dir).map_err(|source| OutputError {
            path: cfg.dir.display().to_string(),
            source,
        })?;
        Ok(TakesSink {
            policy: TakePolicy::new(cfg.auto, cfg.close_after_lost_s),
            cfg,
            current: None,
            control,
            progress: None,
            takes: Arc::new(std::sync::Mutex::new(Vec::new())),
        })
    }

    fn open(&mut self, skeleton: &Skeleton) -> Result<(), StageError> {
        let path = new_take_path(&self.cfg.dir).map_err(StageError::fatal)?;
        let recorder =
            Recorder::create(&path, skeleton, self.cfg.frame_time_s).map_err(StageError::fatal)?;
        tracing::info!(take = %path.display(), "take opened");
        self.control.board.set_take(Some(path.clone()));
        self.current = Some((path, recorder));
        Ok(())
    }

    fn close(&mut self) -> Result<(), StageError> {
        let Some((path, mut recorder)) = self.current.take() else {
            return Ok(());
        };
        self.control.board.set_take(None);
        let summary = close_take(&mut recorder)?;
        if let Ok(mut takes) = self.takes.lock() {
            takes.push(TakeReport { path, summary });
        }
        Ok(())
    }
}

impl Sink for TakesSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        for command in drain(self.control.commands.as_ref()) {
            if self.policy.command(command) == Some(TakeAction::Close) {
                self.close()?;
            }
        }
        let index = msg.header.source_seq;
        let result = &msg.payload;
        let action = self.policy.frame(
            result.session.id,
            msg.header.frame_time_s,
            result.motion.lost,
        );
        match action {
            TakeAction::Keep => {}
            TakeAction::Open => self.open(&result.session.subject.skeleton)?,
            TakeAction::Close => self.close()?,
            TakeAction::CloseAndOpen => {
                self.close()?;
                self.open(&result.session.subject.skeleton)?;
            }
        }
        if let Some((_, recorder)) = self.current.as_mut() {
            recorder
                .record(index, &result.motion)
                .map_err(StageError::fatal)?;
        }
        if result.ends {
            self.policy.end_session();
            self.close()?;
        }
        if let Some(progress) = &self.progress {
            progress.set_position(index + 1);
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        self.close()
    }
}

/// `DIR/take-YYYYmmdd-HHMMSS.bvh` (UTC), never overwriting an existing take.
pub fn new_take_path(dir: &Path) -> Result<PathBuf, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError {
        path: dir.display().to_string(),
        source,
    })?;
    let now = time::OffsetDateTime::now_utc();
    let stamp = format!(
        "{:04}{:02}{:02}-{:02}{:02}{:02}",
        now.year(),
        u8::from(now.month()),
        now.day(),
        now.hour(),
        now.minute(),
        now.second()
    );
    let mut path = dir.join(format!("take-{stamp}.bvh"));
    let mut n = 1;
    while path.exists() {
        path = dir.join(format!("take-{stamp}-{n}.bvh"));
        n += 1;
    }
    Ok(path)
}

/// How long the end of a run waits for the API thread to finish the
/// request in hand: a request is answered in well under a millisecond, so
/// only a client stalling mid-body (which tiny_http reads without a
/// timeout) holds it up; the daemon then exits without it.
pub const API_STOP_DEADLINE: Duration = Duration::from_secs(2);

/// The running control API thread.
#[derive(Debug)]
pub struct ApiThread {
    done: Arc<AtomicBool>,
    exited: Receiver<()>,
    handle: std::thread::JoinHandle<()>,
}

/// Tells [`ApiThread::stop`] the thread has exited, also by a panic.
struct ExitSignal(crossbeam_channel::Sender<()>);

impl Drop for ExitSignal {
    fn drop(&mut self) {
        let _ = self.0.send(());
    }
}

impl ApiThread {
    /// Stops the thread and joins it, or leaves it detached after
    /// `deadline` when it is stuck on a client.
    pub fn stop(self, deadline: Duration) {
        self.done.store(true, std::sync::atomic::Ordering::SeqCst);
        match self.exited.recv_timeout(deadline) {
            Ok(()) | Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                if self.handle.join().is_err() {
                    tracing::error!("control API thread panicked");
                }
            }
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => tracing::warn!(
                "control API thread still busy with a client {:.1} s after the run ended; \
                 left behind",
                deadline.as_secs_f64()
            ),
        }
    }
}

/// Starts the control API's one thread, serving until [`ApiThread::stop`].
pub fn spawn_api(server: ApiServer, ctx: ApiContext) -> Result<ApiThread, super::PipelineError> {
    let done = Arc::new(AtomicBool::new(false));
    let (exit_tx, exited) = crossbeam_channel::bounded(1);
    let flag = done.clone();
    let handle = std::thread::Builder::new()
        .name("api".to_string())
        .spawn(move || {
            let _exit = ExitSignal(exit_tx);
            server.serve(&ctx, &flag);
        })
        .map_err(|source| super::PipelineError::Spawn {
            stage: "api".to_string(),
            source,
        })?;
    Ok(ApiThread {
        done,
        exited,
        handle,
    })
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

/// How often the stream sink publishes its counters for `/status`: the
/// latency percentiles sort a window of lines, not worth doing per frame,
/// and a person reading /status sees no difference.
const STREAM_STATUS_INTERVAL: Duration = Duration::from_millis(250);

/// The live BVH stream server at the end of the pipeline; it never blocks
/// on a client (each has its own bounded buffer).
#[derive(Debug)]
pub struct StreamSink {
    pub server: Option<crate::output::StreamServer>,
    /// Where the live counters go for `/status`, with the time they were
    /// last published.
    pub board: Option<(Arc<StatusBoard>, Option<Instant>)>,
    /// Filled with the server's final counters when it closes.
    pub summary: Arc<std::sync::Mutex<Option<crate::output::StreamStats>>>,
}

impl Sink for StreamSink {
    type In = FrameResult;

    fn consume(&mut self, msg: Msg<FrameResult>) -> Result<(), StageError> {
        if let Some(server) = self.server.as_mut() {
            let values = msg.payload.motion.pose.to_bvh_values();
            server.send_frame_captured_at(&values, msg.header.capture_time);
            if let Some((board, published)) = self.board.as_mut() {
                if published.is_none_or(|t| t.elapsed() >= STREAM_STATUS_INTERVAL) {
                    board.set_stream(server.stats());
                    *published = Some(Instant::now());
                }
            }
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

#[cfg(test)]
mod tests {
    //! The segment stage's states and commands, called frame by frame
    //! without threads.
    use super::*;
    use crate::control::ControlChannels;
    use crate::pipeline::Header;

    const SIZE: (u32, u32) = (160, 120);
    const DT_S: f64 = 1.0 / 30.0;

    /// A grey wall with a little deterministic texture, and optionally a
    /// dark blue block where a person would stand.
    fn frame(person: bool) -> ImageBgr8 {
        let (w, h) = SIZE;
        let mut image = ImageBgr8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let i = ((y * w + x) * 3) as usize;
                let texture = ((x * 7 + y * 13) % 5) as u8;
                let inside = person && (60..100).contains(&x) && (20..110).contains(&y);
                let bgr = if inside {
                    [150, 40, 30]
                } else {
                    [170 + texture, 175 + texture, 180 + texture]
                };
                image.data[i..i + 3].copy_from_slice(&bgr);
            }
        }
        image
    }

    fn msg(index: u64, image: ImageBgr8) -> Msg<ImageBgr8> {
        Msg {
            header: Header {
                seq: index,
                source_seq: index,
                capture_time: Instant::now(),
                frame_time_s: index as f64 * DT_S,
            },
            payload: image,
        }
    }

    #[test]
    fn live_segment_stage_goes_through_the_states_and_relearns_on_command() {
        let board = Arc::new(StatusBoard::new());
        let channels = ControlChannels::new();
        let stage = SegmentStage::new(
            &SegmentConfig::default(),
            PhaseMachine::live(0.1),
            StageControl {
                board: board.clone(),
                commands: Some(channels.segment),
            },
        );
        let camera = CameraControls::new();
        let mut stage = stage.with_camera_controls(Some(camera.clone()));
        let mut index = 0;
        let mut feed = |stage: &mut SegmentStage, person: bool| {
            let out = stage.process(msg(index, frame(person))).expect("frame");
            index += 1;
            out
        };
        use crate::capture::live::controls::ControlRequest;
        for _ in 0..3 {
            assert!(feed(&mut stage, false).is_none());
            assert_eq!(board.state(), DaemonState::LearningBackground);
        }
        // The camera's automatic controls stay free while the background
        // is learnt and lock on the first frame after it.
        assert_eq!(camera.take_request(), Some(ControlRequest::Unlock));
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::WaitingForSubject);
        assert_eq!(camera.take_request(), Some(ControlRequest::Lock));
        assert_eq!(board.frame_size(), Some(SIZE));
        assert!(feed(&mut stage, true).is_none());
        assert_eq!(board.state(), DaemonState::Initialising);
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::WaitingForSubject);
        // An API init that cannot be applied (nobody in view) is reported,
        // not fatal, and starts no session.
        let mut points = [glam::Vec2::new(80.0, 60.0); crate::skeleton::JOINT_COUNT];
        points[crate::skeleton::Joint::Head.index()] = glam::Vec2::new(80.0, 20.0);
        let subject = Subject {
            init: crate::skeleton::InitPoints {
                frame: 0,
                points_in_image: points,
            },
            skeleton: crate::skeleton::synthetic_skeleton().expect("skeleton"),
            origin: InitOrigin::Api,
        };
        channels
            .sender
            .segment(SegmentCommand::Init(Box::new(subject)))
            .expect("queued");
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::Initialising);
        assert_eq!(board.session(), 0);
        let error = board.last_error().expect("reported");
        assert!(error.contains("init not applied"), "{error}");
        channels
            .sender
            .segment(SegmentCommand::RelearnBackground)
            .expect("queued");
        assert!(feed(&mut stage, false).is_none());
        assert_eq!(board.state(), DaemonState::LearningBackground);
        assert_eq!(board.session(), 0);
        assert_eq!(camera.take_request(), Some(ControlRequest::Unlock));
    }
}
