//! The commands behind the CLI. `main.rs` parses arguments and sets up
//! logging; everything else happens here, with typed errors. The daemon
//! itself is wired in `crate::daemon`; here are the commands around it.

mod demo;
mod summary;

pub use demo::demo_recording;
use summary::print_summary;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use indicatif::{ProgressBar, ProgressStyle};

use crate::bvh::{self, BvhError};
use crate::capture::{self, CameraError, CaptureError, FrameSource, Pacing, ReplayOptions};
use crate::cli::{
    BackgroundArg, BuiltinMotion, Cli, Command, ConvertArgs, FormatArg, InitArg, RepairArgs,
    RunArgs, SleevesArg, SynthArgs, TrackerArg,
};
use crate::config::{Config, ConfigError, PacingConfig};
use crate::control::{InitOrigin, Subject};
use crate::daemon::{estimate, DaemonError, Init, Outputs, TakesOut};
use crate::output::StreamFormat;
use crate::pipeline::{self, EdgeConfig, SignalError};
use crate::skeleton::{InitError, InitPoints, Skeleton, SkeletonError};
use crate::synth::{self, Background, Sleeves, SynthError, SynthOptions, SynthReport};
use crate::track::TrackerKind;

/// Errors of the commands. Each names the file, key or field at fault.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Init(#[from] InitError),
    #[error("init points {path}: {source}")]
    Skeleton { path: String, source: SkeletonError },
    #[error(transparent)]
    Bvh(#[from] BvhError),
    #[error(transparent)]
    Synth(#[from] SynthError),
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Daemon(#[from] DaemonError),
    #[error(transparent)]
    Signal(#[from] SignalError),
    #[error("{0}")]
    Usage(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

impl AppError {
    /// The process exit status for this error: 1 for every error (the
    /// message says which file, key or field).
    pub fn exit_code(&self) -> u8 {
        1
    }
}

/// Runs one parsed command line.
pub fn execute(cli: Cli) -> Result<(), AppError> {
    match cli.command {
        Command::Run(args) => run(&args),
        Command::Convert(args) => convert(&args),
        Command::Synth(args) => synth_command(&args),
        Command::Repair(args) => repair(&args),
        Command::Devices => devices(),
    }
}

fn convert(args: &ConvertArgs) -> Result<(), AppError> {
    let mut config = Config::load(args.config.as_deref())?;
    if let Some(fps) = args.fps {
        config.capture.fps = fps;
        config.validate("--fps")?;
    }
    if let Some(tracker) = args.tracker {
        config.track.tracker = tracker_kind(tracker);
    }
    let options = ReplayOptions {
        fps_override: fps_override(&config),
        pacing: Pacing::Fast,
        loop_playback: false,
        working: config.capture.working_size(),
    };
    let source = capture::open_replay(&args.input, &options)?;
    let init = match &args.init {
        Some(InitArg::File(path)) => Init::File(Box::new(load_init(path, &source, &config)?)),
        Some(InitArg::Auto) | None => Init::Auto {
            reinit_on_leave: false,
        },
        Some(InitArg::Api) => {
            return Err(AppError::Usage(
                "convert has no control API: --init is auto or an init.json FILE".to_string(),
            ))
        }
    };
    let auto = matches!(init, Init::Auto { .. });
    let source: Box<dyn FrameSource> = Box::new(source);
    tracing::info!(
        input = %args.input.display(),
        fps = source.fps(),
        init = ?init_frame(&init),
        "converting"
    );
    let outputs = Outputs {
        takes: TakesOut::File(args.out.clone()),
        api: None,
        track_out: args.track_out.clone(),
        segments_out: args.segments_out.clone(),
        masks_out: args.masks_out.clone(),
        debug_video: args.debug_video.clone(),
        vmc: None,
        stream: false,
    };
    let edge = EdgeConfig::block(config.pipeline.queue_capacity);
    let stop = pipeline::install_signal_flag()?;
    let progress = progress_bar(source.frame_count_hint().unwrap_or(0), "frames");
    let result = estimate(source, init, &config, edge, stop, &outputs, progress)?;
    print_summary(&result, &outputs);
    if auto && result.takes.is_empty() {
        let why = match (&result.init.pose_refusal, &result.init.refusal) {
            (Some(pose), _) => format!("a still subject's pose was refused: {pose}"),
            (None, Some(last)) => format!("last refusal: {last}"),
            (None, None) => "nobody was found in view".to_string(),
        };
        return Err(AppError::Usage(format!(
            "{}: no frame showed a subject standing still in a T-pose, A-pose or with the arms \
             down, so nothing was tracked ({why}); give --init init.json",
            args.input.display()
        )));
    }
    Ok(())
}

/// The initial frame of a file init, for the log.
fn init_frame(init: &Init) -> Option<u64> {
    match init {
        Init::File(subject) => Some(subject.init.frame),
        Init::Auto { .. } | Init::Api => None,
    }
}

fn run(args: &RunArgs) -> Result<(), AppError> {
    let mut config = Config::load(args.config.as_deref())?;
    if args.loop_playback {
        config.capture.loop_playback = true;
    }
    if let Some(dir) = &args.record {
        config.record.dir = dir.clone();
    }
    if let Some(tracker) = args.tracker {
        config.track.tracker = tracker_kind(tracker);
    }
    if let Some(addr) = args.stream {
        config.stream.enabled = true;
        config.stream.addr = addr;
    }
    if args.no_stream {
        config.stream.enabled = false;
    }
    if let Some(format) = args.format {
        config.stream.format = match format {
            FormatArg::Bvh => StreamFormat::Bvh,
            FormatArg::Neuron => StreamFormat::Neuron,
        };
    }
    if let Some(target) = args.vmc {
        config.vmc.enabled = true;
        config.vmc.target = target;
    }
    if let Some(addr) = args.api {
        config.api.enabled = true;
        config.api.addr = addr;
        config.validate("--api")?;
    }
    if args.no_api {
        config.api.enabled = false;
    }
    let spec = match &args.source {
        None => {
            let dir = demo_recording()?;
            eprintln!(
                "mocapd: no --source given: replaying the demo recording {}",
                dir.display()
            );
            SourceSpec::Demo(dir)
        }
        Some(spec) => parse_source(spec)?,
    };
    let init_arg = args.init.clone().unwrap_or(InitArg::Auto);
    if init_arg == InitArg::Api && !config.api.enabled {
        return Err(AppError::Usage(
            "--init api waits for POST /init, but the control API is off: drop --no-api (or \
             set api.enabled = true), or use --init auto or --init FILE"
                .to_string(),
        ));
    }
    // Installed before a camera opens: its reconnect wait watches the flag.
    let stop = pipeline::install_signal_flag()?;
    let source = open_source(&spec, &config, stop.clone())?;
    let live_counters = source.live_counters();
    let init = match &init_arg {
        InitArg::File(path) => Init::File(Box::new(load_init(path, source.as_ref(), &config)?)),
        InitArg::Auto => Init::Auto {
            reinit_on_leave: true,
        },
        InitArg::Api => Init::Api,
    };
    tracing::info!(
        source = %source.describe(),
        fps = source.fps(),
        init = ?init_frame(&init),
        "running"
    );
    // A live source must not fall behind: the edge right after capture drops
    // the oldest frame (counted) when the pipeline lags, never later.
    let edge = if source.is_live() {
        EdgeConfig::drop_oldest(config.pipeline.queue_capacity)
    } else {
        EdgeConfig::block(config.pipeline.queue_capacity)
    };
    let outputs = Outputs {
        takes: TakesOut::Dir,
        api: config.api.enabled.then(|| config.api.clone()),
        track_out: args.track_out.clone(),
        segments_out: None,
        masks_out: None,
        debug_video: None,
        vmc: config.vmc.enabled.then_some(config.vmc.target),
        stream: config.stream.enabled,
    };
    let progress = progress_bar(source.frame_count_hint().unwrap_or(0), "frames");
    let result = estimate(source, init, &config, edge, stop, &outputs, progress)?;
    print_summary(&result, &outputs);
    if let Some(counters) = live_counters {
        let c = counters.snapshot();
        println!(
            "camera: {} frames dropped by the driver, {} dequeue timeouts, {} reconnects, \
             {} corrupt frames skipped",
            c.driver_drops, c.timeouts, c.reconnects, c.corrupt_frames
        );
    }
    Ok(())
}

/// Opens the source of `mocapd run`: a replayed file or a camera.
fn open_source(
    spec: &SourceSpec,
    config: &Config,
    stop: Arc<AtomicBool>,
) -> Result<Box<dyn FrameSource>, AppError> {
    match spec {
        SourceSpec::Demo(dir) => open_file_source(&dir.join("video.mp4"), config),
        SourceSpec::File(path) => open_file_source(path, config),
        SourceSpec::V4l2(path) => open_v4l2(path, config, stop),
        SourceSpec::Nokhwa(index) => open_nokhwa(*index, config, stop),
        SourceSpec::CameraReplay(path) => {
            let opener = capture::live::RecordedCameraOpener::load(path)?;
            Ok(Box::new(capture::live::open_live(
                opener,
                live_options(config),
                stop,
            )?))
        }
    }
}

fn open_file_source(path: &Path, config: &Config) -> Result<Box<dyn FrameSource>, AppError> {
    let options = ReplayOptions {
        fps_override: fps_override(config),
        pacing: match config.capture.pacing {
            PacingConfig::Realtime => Pacing::Realtime,
            PacingConfig::Fast => Pacing::Fast,
        },
        loop_playback: config.capture.loop_playback,
        working: config.capture.working_size(),
    };
    Ok(Box::new(capture::open_replay(path, &options)?))
}

/// The camera settings of `config.capture`.
fn live_options(config: &Config) -> capture::live::LiveOptions {
    use crate::config::CameraFormatConfig;
    let request = capture::live::FormatRequest {
        width: config.capture.width,
        height: config.capture.height,
        fps: fps_override(config).unwrap_or(capture::DEFAULT_FPS),
        format: match config.capture.format {
            CameraFormatConfig::Auto => None,
            CameraFormatConfig::Mjpg => Some(capture::live::PixelFormat::Mjpeg),
            CameraFormatConfig::Yuyv => Some(capture::live::PixelFormat::Yuyv),
        },
    };
    // The segment stage locks the controls when the background is learnt
    // (`SegmentStage::with_camera_controls`), not a timer.
    let mut options = capture::live::LiveOptions::new(request, None);
    options.working = config.capture.working_size();
    options
}

#[cfg(target_os = "linux")]
fn open_v4l2(
    path: &Path,
    config: &Config,
    stop: Arc<AtomicBool>,
) -> Result<Box<dyn FrameSource>, AppError> {
    let opener = capture::v4l2::V4l2Opener {
        path: path.to_path_buf(),
    };
    Ok(Box::new(capture::live::open_live(
        opener,
        live_options(config),
        stop,
    )?))
}

#[cfg(not(target_os = "linux"))]
fn open_v4l2(
    path: &Path,
    _config: &Config,
    _stop: Arc<AtomicBool>,
) -> Result<Box<dyn FrameSource>, AppError> {
    Err(AppError::Usage(format!(
        "--source v4l2:{}: V4L2 is Linux only; use nokhwa:INDEX (a build with \
         --features nokhwa)",
        path.display()
    )))
}

#[cfg(feature = "nokhwa")]
fn open_nokhwa(
    index: u32,
    config: &Config,
    stop: Arc<AtomicBool>,
) -> Result<Box<dyn FrameSource>, AppError> {
    let opener = capture::nokhwa::NokhwaOpener { index };
    Ok(Box::new(capture::live::open_live(
        opener,
        live_options(config),
        stop,
    )?))
}

#[cfg(not(feature = "nokhwa"))]
fn open_nokhwa(
    index: u32,
    _config: &Config,
    _stop: Arc<AtomicBool>,
) -> Result<Box<dyn FrameSource>, AppError> {
    Err(AppError::Usage(format!(
        "--source nokhwa:{index}: this mocapd was built without the nokhwa feature \
         (cargo build --release --features nokhwa); on Linux use v4l2:/dev/videoN"
    )))
}

/// `mocapd devices`.
fn devices() -> Result<(), AppError> {
    #[cfg(target_os = "linux")]
    print!(
        "{}",
        capture::v4l2::describe_devices(&capture::v4l2::list_devices())
    );
    #[cfg(not(target_os = "linux"))]
    println!("V4L2 cameras are listed on Linux only");
    #[cfg(feature = "nokhwa")]
    print!("{}", capture::nokhwa::describe_nokhwa_cameras());
    Ok(())
}

fn tracker_kind(arg: TrackerArg) -> TrackerKind {
    match arg {
        TrackerArg::Seed => TrackerKind::Seed,
        TrackerArg::Fit => TrackerKind::Fit,
    }
}

/// What `--source` names.
#[derive(Debug, Clone, PartialEq)]
enum SourceSpec {
    /// No `--source`: the built-in demo recording in this folder.
    Demo(PathBuf),
    File(PathBuf),
    V4l2(PathBuf),
    /// A camera index for nokhwa.
    Nokhwa(u32),
    /// An MJPEG video played through the live camera path.
    CameraReplay(PathBuf),
}

/// `file:PATH`, `v4l2:/dev/videoN` or `nokhwa:INDEX`.
fn parse_source(spec: &str) -> Result<SourceSpec, AppError> {
    let usage = |message: String| Err(AppError::Usage(message));
    if let Some(path) = spec.strip_prefix("file:") {
        if path.is_empty() {
            return usage("--source file: needs a path, e.g. file:clip.mp4".into());
        }
        Ok(SourceSpec::File(PathBuf::from(path)))
    } else if let Some(path) = spec.strip_prefix("v4l2:") {
        if path.is_empty() {
            return usage(
                "--source v4l2: needs a device, e.g. v4l2:/dev/video0 (see mocapd devices)".into(),
            );
        }
        Ok(SourceSpec::V4l2(PathBuf::from(path)))
    } else if let Some(path) = spec.strip_prefix("camera-replay:") {
        if path.is_empty() {
            return usage(
                "--source camera-replay: needs an MJPEG video, e.g. camera-replay:clip.avi".into(),
            );
        }
        Ok(SourceSpec::CameraReplay(PathBuf::from(path)))
    } else if let Some(index) = spec.strip_prefix("nokhwa:") {
        match index.parse::<u32>() {
            Ok(index) => Ok(SourceSpec::Nokhwa(index)),
            Err(_) => usage(format!(
                "--source {spec}: nokhwa: needs a camera index, e.g. nokhwa:0"
            )),
        }
    } else {
        usage(format!(
            "--source {spec}: unknown source; use file:PATH, v4l2:/dev/videoN, nokhwa:INDEX or \
             camera-replay:FILE"
        ))
    }
}

fn fps_override(config: &Config) -> Option<f64> {
    (config.capture.fps > 0.0).then_some(config.capture.fps)
}

/// Reads init.json and checks it against the source (points inside the
/// frame, the initial frame inside the recording), then builds the
/// skeleton, which fails on bones too short to measure.
fn load_init(path: &Path, source: &dyn FrameSource, config: &Config) -> Result<Subject, AppError> {
    let mut init = InitPoints::read_file(path)?;
    let origin = path.display().to_string();
    let scale = source.scale();
    let (width, height) = scale.input_size;
    init.check_inside(width, height, &origin)?;
    // The file's points are the input's pixels; the stages work on the
    // working image's.
    for p in &mut init.points_in_image {
        *p = scale.to_work(*p);
    }
    if let Some(count) = source.frame_count_hint() {
        if init.frame >= count {
            return Err(AppError::Init(InitError::Invalid {
                path: origin,
                message: format!(
                    "\"frame\": {} is past the end of {} ({count} frames)",
                    init.frame,
                    source.describe()
                ),
            }));
        }
    }
    let skeleton =
        Skeleton::from_init_points(&init, config.subject.height_cm).map_err(|source| {
            AppError::Skeleton {
                path: origin,
                source,
            }
        })?;
    Ok(Subject {
        init,
        skeleton,
        origin: InitOrigin::File,
    })
}

/// A progress bar on stderr; indicatif draws nothing when stderr is not a
/// terminal.
fn progress_bar(total: u64, unit: &str) -> ProgressBar {
    let bar = ProgressBar::new(total);
    if let Ok(style) = ProgressStyle::with_template(&format!(
        "{{spinner}} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} {unit} ({{eta}})"
    )) {
        bar.set_style(style);
    }
    bar
}

fn synth_options(args: &SynthArgs) -> SynthOptions {
    let defaults = SynthOptions::default();
    SynthOptions {
        width: args.size.0,
        height: args.size.1,
        fps: args.fps,
        duration_s: args.duration,
        max_frames: args.max_frames,
        start_frame: args.start_frame,
        background_s: args.background_s,
        hold_s: args.hold_s,
        upper_rgb: args.upper.unwrap_or(defaults.upper_rgb),
        lower_rgb: args.lower.unwrap_or(defaults.lower_rgb),
        shoes_rgb: args.shoes.unwrap_or(defaults.shoes_rgb),
        skin_rgb: args.skin.unwrap_or(defaults.skin_rgb),
        sleeves: match args.sleeves {
            SleevesArg::Long => Sleeves::Long,
            SleevesArg::Short => Sleeves::Short,
            SleevesArg::None => Sleeves::None,
        },
        background: match args.background {
            BackgroundArg::Plain => Background::Plain,
            BackgroundArg::Cluttered => Background::Cluttered,
            BackgroundArg::Wood => Background::Wood,
        },
        noise_sigma: args.noise,
        flicker: args.flicker,
        shadow: !args.no_shadow,
        seed: args.seed,
        subject_height_cm: args.height_cm,
        camera_distance_cm: args.camera_distance_cm,
        start_pose: args.start_pose.map(|p| {
            use crate::cli::StartPoseArg;
            use synth::StartPose;
            match p {
                StartPoseArg::T => StartPose::T,
                StartPoseArg::A => StartPose::A,
                StartPoseArg::Down => StartPose::Down,
                StartPoseArg::Crouch => StartPose::Crouch,
            }
        }),
        subject_x_cm: args.subject_x_cm,
        leave_and_return: args.leave_and_return,
        second_person: args.second_person,
        fov_deg: args.fov_deg,
        camera_height_cm: args.camera_height_cm,
        tilt_deg: args.tilt_deg,
        motion_blur: args.motion_blur,
        crf: args.crf,
        face: args.face,
        texture: match args.texture {
            crate::cli::TextureArg::Plain => synth::Texture::Plain,
            crate::cli::TextureArg::Stripes => synth::Texture::Stripes,
            crate::cli::TextureArg::Logo => synth::Texture::Logo,
        },
    }
}

fn synth_command(args: &SynthArgs) -> Result<(), AppError> {
    let options = synth_options(args);
    let bar = progress_bar(0, "frames");
    let mut progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let report = match &args.motion {
        Some(motion) => synth::synthesize(motion, &args.out, &options, &mut progress)?,
        None => {
            let (motion, name) = match args.builtin.unwrap_or(BuiltinMotion::Demo) {
                BuiltinMotion::Demo => (synth::demo_motion(), "built-in demo motion"),
                BuiltinMotion::HandsCrossFace => (
                    synth::hands_cross_face_motion(),
                    "built-in hands crossing the face",
                ),
                BuiltinMotion::LegsCross => (synth::legs_cross_motion(), "built-in legs crossing"),
                BuiltinMotion::JumpingJacks => {
                    (synth::jumping_jacks_motion(), "built-in jumping jacks")
                }
                BuiltinMotion::SideTwist => (synth::side_twist_motion(), "built-in side twists"),
                BuiltinMotion::Reaching => (synth::reaching_motion(), "built-in reaching"),
            };
            synth::synthesize_bvh(&motion, name, &args.out, &options, &mut progress)?
        }
    };
    bar.finish_and_clear();
    print_synth_report(&args.out, &report);
    Ok(())
}

fn print_synth_report(out: &Path, report: &SynthReport) {
    println!(
        "wrote {} frames ({}x{}, {} fps, {}) to {}",
        report.frames,
        report.width,
        report.height,
        report.fps,
        report.codec,
        out.display()
    );
    println!(
        "  person appears at frame {} (init.json), moves from frame {}",
        report.init_frame, report.motion_start_frame
    );
    println!(
        "  render {:.1} ms/frame, total {:.1} ms/frame",
        report.render_ms_per_frame, report.total_ms_per_frame
    );
}

fn repair(args: &RepairArgs) -> Result<(), AppError> {
    let report = bvh::repair(&args.take)?;
    if !report.changed() {
        println!(
            "{}: intact, {} frames; nothing to do",
            report.path.display(),
            report.frames_kept
        );
        return Ok(());
    }
    println!(
        "{}: repaired: {} complete frames kept (header said {}){}",
        report.path.display(),
        report.frames_kept,
        report.frames_declared,
        if report.dropped_partial_line {
            ", a cut-off last line dropped"
        } else {
            ""
        }
    );
    if let Some(backup) = &report.backup {
        println!("  the original is kept as {}", backup.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Joint;

    #[test]
    fn default_skeleton_has_the_canonical_proportions_at_the_given_stature() {
        let canonical = crate::skeleton::synthetic_skeleton().expect("canonical");
        let same =
            Skeleton::default_proportions(crate::skeleton::SYNTHETIC_HEIGHT_CM).expect("170 cm");
        let short = Skeleton::default_proportions(150.0).expect("150 cm");
        for joint in Joint::ALL.into_iter().filter(|j| j.parent().is_some()) {
            let want = canonical.bone_length_cm(joint);
            let got = same.bone_length_cm(joint);
            assert!(
                (got - want).abs() < 1e-2 * want.max(1.0),
                "{joint:?}: {got} vs {want}"
            );
            let scaled = short.bone_length_cm(joint);
            let ratio = 150.0 / crate::skeleton::SYNTHETIC_HEIGHT_CM;
            assert!(
                (scaled - want * ratio).abs() < 1e-2 * want.max(1.0),
                "{joint:?}: {scaled} vs {}",
                want * ratio
            );
        }
    }

    #[test]
    fn source_specs_parse_by_scheme_and_bad_ones_name_themselves() {
        assert_eq!(
            parse_source("file:clip.mp4").expect("file"),
            SourceSpec::File(PathBuf::from("clip.mp4"))
        );
        assert_eq!(
            parse_source("v4l2:/dev/video2").expect("v4l2"),
            SourceSpec::V4l2(PathBuf::from("/dev/video2"))
        );
        assert_eq!(
            parse_source("nokhwa:1").expect("nokhwa"),
            SourceSpec::Nokhwa(1)
        );
        assert_eq!(
            parse_source("camera-replay:clip.avi").expect("camera replay"),
            SourceSpec::CameraReplay(PathBuf::from("clip.avi"))
        );
        for bad in [
            "v4l2:",
            "file:",
            "camera-replay:",
            "nokhwa:-1",
            "usb:0",
            "/dev/video0",
        ] {
            let msg = parse_source(bad).expect_err(bad).to_string();
            assert!(msg.contains(bad), "{bad}: {msg}");
        }
    }

    #[test]
    fn camera_options_follow_the_capture_section() {
        let mut config = Config::default();
        let options = live_options(&config);
        assert_eq!((options.request.width, options.request.height), (640, 480));
        assert_eq!(options.request.fps, capture::DEFAULT_FPS);
        assert_eq!(options.request.format, None);
        assert_eq!(options.lock_controls_after_s, None);
        config.capture.fps = 15.0;
        config.capture.format = crate::config::CameraFormatConfig::Mjpg;
        let options = live_options(&config);
        assert_eq!(options.request.fps, 15.0);
        assert_eq!(
            options.request.format,
            Some(capture::live::PixelFormat::Mjpeg)
        );
    }
}
