//! The daemon's wiring: capture → segment → track → solve → the sinks'
//! fan-out, and the control API's thread beside them.
//!
//! This module and the pipeline runtime are the only places that create
//! threads and channels (the stream server's accept and writer threads in
//! `output/stream` are the one other place: they belong to its sockets).
//! The stages are plain structs in their own folders; [`stages`] adapts
//! them to the pipeline, [`payload`] is what travels between them, and
//! [`estimate`] connects everything for one run of `convert` or `run`.
//! Each sink takes only its narrow part of a frame's [`FrameResult`],
//! converted on the sink's own thread ([`map_sink`]).

mod api_thread;
pub mod auto_init;
pub mod payload;
pub mod preview;
pub mod stages;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use indicatif::ProgressBar;

pub use api_thread::{control_channels, live_hub, spawn_api, ApiThread, API_STOP_DEADLINE};
pub use payload::{FrameResult, Segmented, StageControl, Tracked};
pub use stages::{SegmentStage, SolveStage, TrackStage};

use auto_init::AutoPlacer;
use preview::{spawn_preview, PreviewTapSink};

use crate::capture::{FrameSource, LiveCounters};
use crate::config::Config;
use crate::control::{
    ApiConfig, ApiContext, ApiError, ApiServer, CameraReader, CameraStatus, InitStatus,
    PhaseMachine, RecordCommand, StatusBoard, StreamStatus, Subject,
};
use crate::output::{
    image_in_input, mask_in_input, DebugVideoSink, JsonLinesSink, MasksSink, MotionFrame,
    OutputError, RecordSink, StreamError, StreamHeader, StreamServer, StreamSink, StreamStats,
    TakeCommand, TakeFrame, TakeReport, TakeSummary, TakesConfig, TakesSink, VmcError, VmcSender,
    VmcSink,
};
use crate::pipeline::{
    map_sink, EdgeConfig, Msg, Pipeline, PipelineError, RunOptions, RunReport, ShutdownError,
    StageError,
};
use crate::segment::debug::draw_debug;
use crate::skeleton::{Skeleton, SkeletonError};
use crate::track::draw_track;

/// Errors wiring or running the daemon; each names what failed.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Api(#[from] ApiError),
    #[error(transparent)]
    Bvh(#[from] crate::bvh::BvhError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Stream(#[from] StreamError),
    #[error(transparent)]
    Vmc(#[from] VmcError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error(transparent)]
    Shutdown(#[from] ShutdownError),
    #[error("default skeleton of subject.height_cm: {0}")]
    DefaultSkeleton(SkeletonError),
}

/// Where the initial points come from.
#[derive(Debug)]
pub enum Init {
    /// `--init FILE`: the background is every frame before the file's
    /// `frame`, tracking starts there.
    File(Box<Subject>),
    /// `--init auto`: after `capture.background_s` of background, placed
    /// automatically on a subject standing still in an initial pose. With
    /// `reinit_on_leave` (live), a subject who leaves ends the session and
    /// the next one is initialised afresh; without (`convert`), the first
    /// session lasts to the end.
    Auto { reinit_on_leave: bool },
    /// `--init api`: after the background, wait for `POST /init`.
    Api,
}

/// Where the takes of a run go.
#[derive(Debug)]
pub enum TakesOut {
    /// `convert --out`: one take, the whole recording from the initial
    /// frame on.
    File(PathBuf),
    /// `run`: a take per tracking session in `record.dir` (`[record]`).
    Dir,
}

/// Where a run's outputs go.
#[derive(Debug)]
pub struct Outputs {
    pub takes: TakesOut,
    /// Serve the control API with these settings.
    pub api: Option<ApiConfig>,
    pub track_out: Option<PathBuf>,
    pub segments_out: Option<PathBuf>,
    pub masks_out: Option<PathBuf>,
    pub debug_video: Option<PathBuf>,
    /// VMC target when VMC is on.
    pub vmc: Option<std::net::SocketAddr>,
    /// Serve the BVH stream of `config.stream`.
    pub stream: bool,
}

/// What a finished estimation run reports.
#[derive(Debug)]
pub struct EstimateResult {
    pub report: RunReport,
    /// The closed takes, in the order they closed.
    pub takes: Vec<TakeReport>,
    pub fps: f64,
    /// The BVH stream's final counters, when it ran.
    pub stream: Option<StreamStats>,
    /// What automatic initialisation did (the frame it chose and why, or
    /// its last refusal).
    pub init: InitStatus,
}

/// A take opened only at the first frame: fail now, not after the whole
/// input, when its file cannot be written (the probe file is removed).
fn check_writable(path: &Path) -> Result<(), OutputError> {
    let error = |source| OutputError {
        path: path.display().to_string(),
        source,
    };
    let existed = path.exists();
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map_err(error)?;
    if !existed {
        std::fs::remove_file(path).map_err(error)?;
    }
    Ok(())
}

impl From<RecordCommand> for TakeCommand {
    fn from(command: RecordCommand) -> TakeCommand {
        match command {
            RecordCommand::Start => TakeCommand::Start,
            RecordCommand::Stop => TakeCommand::Stop,
        }
    }
}

fn stream_status(stats: StreamStats) -> StreamStatus {
    StreamStatus {
        clients: stats.clients,
        lines_sent: stats.lines_sent,
        lines_dropped: stats.lines_dropped,
        latency_p50: stats.write_latency_p50,
        latency_p99: stats.write_latency_p99,
    }
}

fn camera_reader(counters: LiveCounters) -> CameraReader {
    CameraReader(Arc::new(move || {
        let c = counters.snapshot();
        CameraStatus {
            driver_drops: c.driver_drops,
            timeouts: c.timeouts,
            reconnects: c.reconnects,
            corrupt_frames: c.corrupt_frames,
        }
    }))
}

/// The motion of a frame: what the take, the stream and VMC take.
fn motion(msg: &Msg<FrameResult>) -> Result<MotionFrame, StageError> {
    Ok(msg.payload.motion.clone())
}

/// The per-session recorder's part of a frame; the session's skeleton is
/// shared until the session changes (one allocation per session).
fn take_frames() -> impl FnMut(&Msg<FrameResult>) -> Result<TakeFrame, StageError> + Send {
    let mut skeleton: Option<(u64, Arc<Skeleton>)> = None;
    move |msg| {
        let result = &msg.payload;
        let id = result.session.id;
        let skeleton = match &skeleton {
            Some((session, skeleton)) if *session == id => skeleton.clone(),
            _ => {
                let shared = Arc::new(result.session.subject.skeleton.clone());
                skeleton = Some((id, shared.clone()));
                shared
            }
        };
        Ok(TakeFrame {
            session: id,
            skeleton,
            motion: result.motion.clone(),
            ends: result.ends,
        })
    }
}

/// The debug video's frame: the working image with the segmentation and
/// the tracked skeleton drawn over it, at the input's size.
fn debug_frame(msg: &Msg<FrameResult>) -> Result<crate::image::ImageBgr8, StageError> {
    let FrameResult {
        frame,
        seg,
        track,
        scale,
        ..
    } = &msg.payload;
    let mut image = draw_debug(frame, seg).map_err(StageError::frame)?;
    draw_track(&mut image, track).map_err(StageError::frame)?;
    image_in_input(&image, scale).map_err(StageError::frame)
}

/// Runs capture → segment → track → solve → outputs until the end of the
/// input or a stop, and closes every output. With a file init the
/// background is learnt up to its frame and tracking starts there;
/// otherwise the daemon learns `capture.background_s` of background and
/// initialises automatically or waits for `POST /init` (see [`Init`]).
pub fn estimate(
    source: Box<dyn FrameSource>,
    init: Init,
    config: &Config,
    capture_edge: EdgeConfig,
    stop: Arc<AtomicBool>,
    outputs: &Outputs,
    progress: ProgressBar,
) -> Result<EstimateResult, DaemonError> {
    // First, so that a busy port fails before any file is created.
    let api = match &outputs.api {
        Some(cfg) => Some(ApiServer::bind(cfg)?),
        None => None,
    };
    let fps = source.fps();
    let scale = source.scale();
    let frame_time_s = 1.0 / fps;
    let camera_counters = source.live_counters();
    let board = Arc::new(StatusBoard::new());
    let channels = control_channels();
    // The studio page's live view, served with the API.
    let live = live_hub();
    let preview = match &api {
        Some(_) => Some(spawn_preview(&config.studio, live.clone(), board.clone())?),
        None => None,
    };
    let (preview_tap, preview_thread) = preview.unzip();
    // The stream and VMC need a skeleton before any init exists: the one
    // of `--init` when given, else default proportions at the configured
    // stature. BVH rotations do not depend on the offsets, so the stream
    // header stays fixed for the daemon's life; later inits only change
    // the takes' headers.
    let header_skeleton = match &init {
        Init::File(subject) => subject.skeleton.clone(),
        Init::Auto { .. } | Init::Api => Skeleton::default_proportions(config.subject.height_cm)
            .map_err(DaemonError::DefaultSkeleton)?,
    };
    let (machine, reinit_on_leave) = match init {
        Init::File(subject) => (
            PhaseMachine::from_file(*subject, config.capture.background_s),
            false,
        ),
        Init::Auto { reinit_on_leave } => (
            PhaseMachine::live(config.capture.background_s, true),
            reinit_on_leave,
        ),
        Init::Api => (
            PhaseMachine::live(config.capture.background_s, false),
            false,
        ),
    };
    board.set_init(InitStatus {
        auto: machine.auto(),
        ..InitStatus::default()
    });
    let block = EdgeConfig::block(config.pipeline.queue_capacity);
    let auto_take = machine.auto();
    let segment = SegmentStage::new(
        &config.segment,
        machine,
        StageControl {
            board: board.clone(),
            commands: Some(channels.segment),
        },
    );
    let camera = source
        .camera_controls()
        .filter(|_| config.capture.lock_controls);
    let segment = segment
        .with_scale(scale)
        .with_camera_controls(camera)
        .with_preview(preview_tap.clone());
    // The stillness test costs about 2 % of a run's instructions (every
    // frame with a person in it): only where an automatic start can be
    // asked for (`--init auto`, or `POST /init {"auto": true}` through the
    // API).
    let segment = if auto_take || api.is_some() {
        segment.with_auto_placer(AutoPlacer::new(
            &config.autoinit,
            config.subject.height_cm,
            reinit_on_leave,
        ))
    } else {
        segment
    };
    let graph = Pipeline::source("capture", source)
        .stage("segment", segment, capture_edge)
        .stage(
            "track",
            TrackStage::new(
                &config.track,
                StageControl {
                    board: board.clone(),
                    commands: Some(channels.track),
                },
            ),
            block,
        )
        .stage("solve", SolveStage::new(&config.solve), block);
    let (mut graph, takes) = match &outputs.takes {
        TakesOut::File(path) => {
            let mut record = if auto_take {
                check_writable(path)?;
                RecordSink::lazy(path, frame_time_s)
            } else {
                RecordSink::create(path, &header_skeleton, frame_time_s)?
            };
            record.progress = Some(progress.clone());
            let summary = record.summary.clone();
            (
                graph.sink("recorder", map_sink(record, take_frames()), block),
                TakesHandle::File(path.clone(), summary),
            )
        }
        TakesOut::Dir => {
            let take_board = board.clone();
            let mut sink = TakesSink::<RecordCommand>::new(
                TakesConfig {
                    dir: config.record.dir.clone(),
                    frame_time_s,
                    auto: config.record.auto,
                    close_after_lost_s: config.record.close_after_lost_s,
                },
                Some(channels.record),
                Some(Box::new(move |take: Option<&Path>| {
                    take_board.set_take(take.map(Path::to_path_buf))
                })),
            )?;
            sink.progress = Some(progress.clone());
            let takes = sink.takes.clone();
            (
                graph.sink("recorder", map_sink(sink, take_frames()), block),
                TakesHandle::Dir(takes),
            )
        }
    };
    if let Some(path) = &outputs.track_out {
        let sink = map_sink(JsonLinesSink::create(path)?, |msg: &Msg<FrameResult>| {
            let line = msg
                .payload
                .track_in_input()
                .to_track_line(msg.header.source_seq, msg.header.frame_time_s);
            Ok(line)
        });
        graph = graph.sink("track-out", sink, block);
    }
    if let Some(path) = &outputs.segments_out {
        let sink = map_sink(JsonLinesSink::create(path)?, |msg: &Msg<FrameResult>| {
            let record = msg.payload.seg.record(msg.header.source_seq);
            serde_json::to_string(&record.to_input(&msg.payload.scale)).map_err(StageError::fatal)
        });
        graph = graph.sink("segments-out", sink, block);
    }
    if let Some(dir) = &outputs.masks_out {
        let sink = map_sink(MasksSink::create(dir)?, |msg: &Msg<FrameResult>| {
            mask_in_input(&msg.payload.seg.silhouette, &msg.payload.scale)
                .map_err(StageError::frame)
        });
        graph = graph.sink("masks-out", sink, block);
    }
    if let Some(path) = &outputs.debug_video {
        let sink = map_sink(DebugVideoSink::new(path, fps), debug_frame);
        graph = graph.sink("debug-video", sink, block);
    }
    let mut stream_summary = None;
    if outputs.stream {
        let header = StreamHeader::from_bvh(&header_skeleton.to_bvh_hierarchy(frame_time_s))
            .with_avatar_name(&config.stream.avatar_name);
        let server = StreamServer::bind(
            config.stream.addr,
            config.stream.format,
            header,
            &config.stream.clients,
        )?;
        eprintln!(
            "mocapd: BVH stream ({} format) on tcp://{} — connect your client there",
            config.stream.format,
            server.local_addr()
        );
        board.set_stream(stream_status(server.stats()));
        let stream_board = board.clone();
        let sink = StreamSink::new(
            server,
            Some(Box::new(move |stats| {
                stream_board.set_stream(stream_status(stats))
            })),
        );
        stream_summary = Some(sink.summary.clone());
        graph = graph.sink("stream", map_sink(sink, motion), block);
    }
    if let Some(addr) = outputs.vmc {
        let sender = VmcSender::new(addr, &config.vmc.sender)?;
        eprintln!("mocapd: sending VMC (OSC/UDP) to {addr}");
        let sink = map_sink(VmcSink::new(sender, header_skeleton.clone()), motion);
        graph = graph.sink("vmc", sink, block);
    }
    if let Some(tap) = &preview_tap {
        graph = graph.sink("preview", PreviewTapSink(tap.clone()), block);
    }
    // Only the stages' copies remain: the encoder ends with them.
    drop(preview_tap);
    let handle = graph.spawn(RunOptions {
        stop,
        shutdown_deadline: Duration::from_secs_f64(config.pipeline.shutdown_deadline_s),
    })?;
    let api_thread = match api {
        Some(server) => {
            let token = outputs
                .api
                .as_ref()
                .map(|a| a.token.as_str())
                .filter(|t| !t.is_empty());
            eprintln!(
                "mocapd: studio page and control API on http://{}/{} — open it in a browser",
                server.local_addr(),
                token.map(|t| format!("?token={t}")).unwrap_or_default()
            );
            let ctx = ApiContext {
                board: board.clone(),
                commands: channels.sender.clone(),
                stats: handle.stats_reader(),
                subject_height_cm: config.subject.height_cm,
                camera: camera_counters.map(camera_reader),
                scale,
                live: live.clone(),
                skeleton_json: skeleton_json(&header_skeleton, frame_time_s),
                takes_dir: matches!(outputs.takes, TakesOut::Dir)
                    .then(|| config.record.dir.clone()),
                outputs_json: serde_json::json!({
                    "bvh_stream": outputs.stream.then(|| config.stream.addr.to_string()),
                    "bvh_stream_format": config.stream.format.to_string(),
                    "vmc": outputs.vmc.map(|a| a.to_string()),
                    "takes_dir": matches!(outputs.takes, TakesOut::Dir)
                        .then(|| config.record.dir.display().to_string()),
                }),
            };
            match spawn_api(server, ctx) {
                Ok(thread) => Some(thread),
                Err(error) => {
                    // The pipeline runs already: stop it and report.
                    handle.stop();
                    let _ = handle.wait();
                    return Err(error.into());
                }
            }
        }
        None => None,
    };
    let report = handle.wait();
    if let Some(thread) = preview_thread {
        thread.join();
    }
    if let Some(thread) = api_thread {
        thread.stop(API_STOP_DEADLINE);
    }
    progress.finish_and_clear();
    let report = report?;
    let stream = stream_summary.and_then(|s| s.lock().ok().and_then(|s| *s));
    Ok(EstimateResult {
        report,
        takes: takes.reports(),
        fps,
        stream,
        init: board.init(),
    })
}

/// The skeleton as the studio page's `hello` gives it: the BVH
/// HIERARCHY's joints in order (root OFFSET zero), each End Site as a
/// joint of its own named `<joint>_end`.
fn skeleton_json(skeleton: &Skeleton, frame_time_s: f64) -> serde_json::Value {
    let bvh = skeleton.to_bvh_hierarchy(frame_time_s);
    let mut joints = Vec::new();
    for joint in &bvh.joints {
        let parent = joint
            .parent
            .and_then(|p| bvh.joints.get(p))
            .map(|p| p.name.clone());
        joints.push(serde_json::json!({
            "name": joint.name,
            "parent": parent,
            "offset_cm": joint.offset.to_array(),
        }));
    }
    for joint in &bvh.joints {
        if let Some(end) = joint.end_site {
            joints.push(serde_json::json!({
                "name": format!("{}_end", joint.name),
                "parent": joint.name,
                "offset_cm": end.to_array(),
            }));
        }
    }
    serde_json::Value::Array(joints)
}

/// Where the recorder sink leaves its closed takes.
enum TakesHandle {
    File(PathBuf, Arc<Mutex<Option<TakeSummary>>>),
    Dir(Arc<Mutex<Vec<TakeReport>>>),
}

impl TakesHandle {
    fn reports(&self) -> Vec<TakeReport> {
        match self {
            TakesHandle::File(path, summary) => summary
                .lock()
                .ok()
                .and_then(|s| *s)
                .map(|summary| TakeReport {
                    path: path.clone(),
                    summary,
                })
                .into_iter()
                .collect(),
            TakesHandle::Dir(takes) => takes.lock().map(|t| t.clone()).unwrap_or_default(),
        }
    }
}
