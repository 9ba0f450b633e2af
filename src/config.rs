//! Configuration: `config/default.toml` is the documented copy of
//! [`Config::default`] (a test keeps the two equal).
//!
//! Unknown keys are rejected by serde naming the key; values are then
//! validated all at once so that a user fixes every mistake in one pass.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The built-in defaults, as committed in `config/default.toml`.
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");

/// Errors loading a configuration file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    Parse { path: String, message: String },
    #[error("config file {path}: invalid values:\n  {}", problems.join("\n  "))]
    Invalid { path: String, problems: Vec<String> },
}

/// Everything a run can be configured with.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub subject: SubjectConfig,
    pub capture: CaptureConfig,
    pub pipeline: PipelineConfig,
    pub record: RecordConfig,
    pub segment: crate::segment::SegmentConfig,
    pub track: crate::track::TrackConfig,
    pub solve: crate::solve::SolveConfig,
    pub stream: StreamSection,
    pub vmc: VmcSection,
    pub api: crate::control::ApiConfig,
    /// The studio page's live view (served on the API address).
    pub studio: crate::output::PreviewConfig,
    pub autoinit: crate::autoinit::AutoInitConfig,
}

/// The live BVH stream server of `mocapd run` (README, File formats: Live BVH stream).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StreamSection {
    /// Serve the stream while `mocapd run` runs (`--no-stream` turns it off).
    pub enabled: bool,
    /// Address to listen on, `host:port`; 7001 is the port Axis Neuron's
    /// BVH broadcast uses, so clients written for it connect unchanged.
    /// Loopback by default: another machine needs e.g. `0.0.0.0:7001`.
    pub addr: std::net::SocketAddr,
    /// `bvh`: the HIERARCHY header, then one motion line per frame;
    /// `neuron`: Axis Neuron's string frames `0 <avatar> v1 … vN ||`.
    pub format: crate::output::StreamFormat,
    /// The avatar name in `neuron` frames (no spaces).
    pub avatar_name: String,
    /// Per-client buffering and the slow-client policy.
    pub clients: crate::output::StreamConfig,
}

impl Default for StreamSection {
    fn default() -> Self {
        StreamSection {
            enabled: true,
            addr: std::net::SocketAddr::from(([127, 0, 0, 1], 7001)),
            format: crate::output::StreamFormat::Bvh,
            avatar_name: crate::output::DEFAULT_AVATAR_NAME.to_string(),
            clients: crate::output::StreamConfig::default(),
        }
    }
}

/// The VMC (OSC over UDP) sender of `mocapd run`, off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VmcSection {
    /// Send the live pose to a VMC receiver (VSeeFace, Warudo, VMC4B,
    /// EVMC4U) while `mocapd run` runs; `--vmc ADDR` turns it on.
    pub enabled: bool,
    /// Where to send, `host:port` (39539 is the VMC receivers' default port).
    pub target: std::net::SocketAddr,
    /// The sender's settings.
    pub sender: crate::output::VmcConfig,
}

impl Default for VmcSection {
    fn default() -> Self {
        VmcSection {
            enabled: false,
            target: crate::output::vmc::DEFAULT_VMC_TARGET,
            sender: crate::output::VmcConfig::default(),
        }
    }
}

/// The person being captured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SubjectConfig {
    /// Stature in cm; converts pixels to cm (README, File formats: init.json).
    pub height_cm: f32,
}

/// How `mocapd run` replays a file source or runs a camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureConfig {
    /// `realtime`: paced at the file's frame rate like a camera (the edge
    /// after capture drops the oldest frame when the pipeline lags);
    /// `fast`: as fast as the pipeline goes, nothing dropped.
    pub pacing: PacingConfig,
    /// Frame rate override in frames per second; 0 = the container's rate.
    pub fps: f64,
    /// Replay the file again and again instead of stopping at its end.
    #[serde(rename = "loop")]
    pub loop_playback: bool,
    /// Camera frame width wanted, pixels (the nearest size the driver
    /// offers is used, and logged).
    pub width: u32,
    /// Camera frame height wanted, pixels.
    pub height: u32,
    /// Camera pixel format: `auto` (YUYV where it reaches the size and
    /// rate, else MJPEG), `mjpg` or `yuyv`. A camera's rate is
    /// `capture.fps`, 30 when 0.
    pub format: CameraFormatConfig,
    /// Lock a camera's automatic exposure, white balance and gain once the
    /// background is learnt (unlocked for every relearn, restored on exit),
    /// so that the camera does not re-adjust when the person walks into
    /// the learnt background.
    pub lock_controls: bool,
    /// Without `--init`: seconds of frames learnt as the empty scene before
    /// the daemon waits for the subject (`POST /background` learns again).
    pub background_s: f64,
    /// Width in pixels of the image segmentation and tracking work on: a
    /// larger input (a 1280×720 or 1920×1080 webcam) is decoded or scaled
    /// to at least this width and `working_height`, keeping its aspect
    /// ratio; every output stays in the input's pixels. 0: the input's own
    /// size.
    pub working_width: u32,
    /// Least height of the working image, pixels; 0 (the default): the
    /// width alone decides. 480 works on a 16:9 camera at 854×480, not
    /// 640×360, so that the subject is as many pixels tall as in the
    /// 640×480 frames every pixel constant was chosen on: more accurate,
    /// at more CPU (see [`DEFAULT_WORKING_HEIGHT`]).
    pub working_height: u32,
}

impl CaptureConfig {
    /// `working_width` and `working_height` together.
    pub fn working_size(&self) -> crate::image::WorkingSize {
        crate::image::WorkingSize {
            width: self.working_width,
            height: self.working_height,
        }
    }
}

/// `capture.format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraFormatConfig {
    Auto,
    Mjpg,
    Yuyv,
}

/// Replay pacing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PacingConfig {
    Realtime,
    Fast,
}

/// The stage threads and the channels between them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Capacity of every bounded channel between stages, in messages.
    pub queue_capacity: usize,
    /// How long shutdown waits for the stages to drain before naming the
    /// stuck ones, in seconds.
    pub shutdown_deadline_s: f64,
}

/// Where takes go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Folder for takes recorded by `mocapd run` (relative to the working
    /// directory).
    pub dir: PathBuf,
    /// Open a new take whenever tracking starts (a new init, or the subject
    /// re-acquired after a take was closed); `false`: only on
    /// `POST /record/start`.
    pub auto: bool,
    /// Close the take once the subject has been lost for longer than this,
    /// seconds of media time; the next re-acquisition opens a new take.
    pub close_after_lost_s: f64,
}

impl Default for SubjectConfig {
    fn default() -> Self {
        // The BVH convention (README, File formats): pixels scaled by the
        // configured subject height, default 170 cm.
        SubjectConfig { height_cm: 170.0 }
    }
}

impl Default for CaptureConfig {
    fn default() -> Self {
        CaptureConfig {
            pacing: PacingConfig::Realtime,
            fps: 0.0,
            loop_playback: false,
            // The common webcam size, and the one the seed paper used.
            width: 640,
            height: 480,
            format: CameraFormatConfig::Auto,
            lock_controls: true,
            background_s: DEFAULT_BACKGROUND_S,
            working_width: DEFAULT_WORKING_WIDTH,
            working_height: DEFAULT_WORKING_HEIGHT,
        }
    }
}

impl Default for PipelineConfig {
    fn default() -> Self {
        // A few frames of slack absorb jitter without adding much latency
        // (4 frames = 133 ms at 30 fps at worst on a blocking edge).
        PipelineConfig {
            queue_capacity: 4,
            shutdown_deadline_s: 5.0,
        }
    }
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            dir: PathBuf::from("takes"),
            auto: true,
            close_after_lost_s: DEFAULT_CLOSE_AFTER_LOST_S,
        }
    }
}

/// One second of frames (30 at a webcam's 30 fps) gives every pixel's mean
/// and spread enough samples to settle, and is short enough that a user who
/// starts the daemon and then steps in front of the camera is not kept
/// waiting; the synthetic recordings show the empty room for 0.5 s by
/// default, so tests of this path render a longer empty start.
pub const DEFAULT_BACKGROUND_S: f64 = 1.0;
/// A subject who steps out of view for a moment (to fetch something) stays
/// in the same take; 3 s out of view ends the take.
pub const DEFAULT_CLOSE_AFTER_LOST_S: f64 = 3.0;
// A background learnt for longer than this has seen the lighting change.
const MAX_BACKGROUND_S: f64 = 60.0;

// Plausible human statures; outside this a typo is far likelier than a person.
const MIN_HEIGHT_CM: f32 = 50.0;
const MAX_HEIGHT_CM: f32 = 250.0;
// No webcam or video container goes beyond this.
const MAX_FPS: f64 = 1000.0;
/// Largest camera side asked for: 8K video is 7680 wide.
const MAX_CAMERA_SIDE: u32 = 8192;

/// `capture.working_width` by default: the seed paper's and the common
/// webcam's 640 pixels, the width every stage's pixel constants and every
/// accuracy figure were measured at (a 640×480 input is not scaled).
pub const DEFAULT_WORKING_WIDTH: u32 = 640;

/// `capture.working_height` by default: none, the width alone decides.
/// 480 (a 16:9 camera worked on at 854×480) tracks a 1280×720 input as
/// well as the same scene at 640×480, where 640×360 is 18–42 % worse in
/// 2D on the CPU bench's scenes, but it costs 1.5–2× the CPU per frame
/// at 1280×720 and 1920×1080 (tests/it/MEASUREMENTS.md, "A working
/// height"): a trade for takes recorded offline, not a default for a
/// daemon that shares the machine with a game.
pub const DEFAULT_WORKING_HEIGHT: u32 = 0;
/// Lowest working height: [`MIN_WORKING_WIDTH`]'s 4:3 height.
const MIN_WORKING_HEIGHT: u32 = 120;

/// Narrowest working image: a standing person in a 4:3 frame is then
/// still about 100 pixels tall, where the segment stage's smallest blobs
/// and the tracker's capsules stay several pixels wide.
const MIN_WORKING_WIDTH: u32 = 160;
// Beyond this a queue only hides lag behind memory.
const MAX_QUEUE_CAPACITY: usize = 1024;

impl Config {
    /// Parses TOML text; `origin` names the source in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        config.validate(origin)?;
        Ok(config)
    }

    /// Reads a config file, or returns the defaults when `path` is `None`.
    pub fn load(path: Option<&Path>) -> Result<Config, ConfigError> {
        match path {
            None => Ok(Config::default()),
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
                    path: path.display().to_string(),
                    source,
                })?;
                Config::parse(&text, &path.display().to_string())
            }
        }
    }

    /// Checks every value, listing all problems at once.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let mut problems = Vec::new();
        let h = self.subject.height_cm;
        if !(MIN_HEIGHT_CM..=MAX_HEIGHT_CM).contains(&h) {
            problems.push(format!(
                "subject.height_cm = {h}: must be between {MIN_HEIGHT_CM} and {MAX_HEIGHT_CM}"
            ));
        }
        let fps = self.capture.fps;
        if !(fps == 0.0 || (fps > 0.0 && fps <= MAX_FPS)) {
            problems.push(format!(
                "capture.fps = {fps}: must be 0 (the file's rate) or in (0, {MAX_FPS}]"
            ));
        }
        let (w, h) = (self.capture.width, self.capture.height);
        if !(1..=MAX_CAMERA_SIDE).contains(&w) || !(1..=MAX_CAMERA_SIDE).contains(&h) {
            problems.push(format!(
                "capture.width/height = {w}x{h}: each must be between 1 and {MAX_CAMERA_SIDE}"
            ));
        }
        let wh = self.capture.working_height;
        if !(wh == 0 || (MIN_WORKING_HEIGHT..=MAX_CAMERA_SIDE).contains(&wh) && wh % 2 == 0) {
            problems.push(format!(
                "capture.working_height = {wh}: must be 0 (the width alone decides) or an even \
                 number between {MIN_WORKING_HEIGHT} and {MAX_CAMERA_SIDE}"
            ));
        }
        let ww = self.capture.working_width;
        if !(ww == 0 || (MIN_WORKING_WIDTH..=MAX_CAMERA_SIDE).contains(&ww) && ww % 2 == 0) {
            problems.push(format!(
                "capture.working_width = {ww}: must be 0 (the input's width) or an even number \
                 between {MIN_WORKING_WIDTH} and {MAX_CAMERA_SIDE}"
            ));
        }
        let q = self.pipeline.queue_capacity;
        if !(1..=MAX_QUEUE_CAPACITY).contains(&q) {
            problems.push(format!(
                "pipeline.queue_capacity = {q}: must be between 1 and {MAX_QUEUE_CAPACITY}"
            ));
        }
        let d = self.pipeline.shutdown_deadline_s;
        if !(d.is_finite() && d > 0.0) {
            problems.push(format!("pipeline.shutdown_deadline_s = {d}: must be > 0"));
        }
        let b = self.capture.background_s;
        if !(b.is_finite() && b > 0.0 && b <= MAX_BACKGROUND_S) {
            problems.push(format!(
                "capture.background_s = {b}: must be in (0, {MAX_BACKGROUND_S}]"
            ));
        }
        let c = self.record.close_after_lost_s;
        if !(c.is_finite() && c >= 0.0) {
            problems.push(format!("record.close_after_lost_s = {c}: must be >= 0"));
        }
        problems.extend(self.api.problems());
        problems.extend(self.studio.problems());
        problems.extend(self.autoinit.problems());
        if self.record.dir.as_os_str().is_empty() {
            problems.push("record.dir: must not be empty".to_string());
        }
        // Each stage checks its own section; their messages name the key.
        let sections = [
            self.segment.validate().err().map(|e| e.to_string()),
            self.track.validate().err().map(|e| e.to_string()),
            self.solve.validate().err().map(|e| e.to_string()),
            self.stream.clients.validate().err().map(|e| e.to_string()),
            crate::output::validate_avatar_name(&self.stream.avatar_name)
                .err()
                .map(|e| e.to_string()),
            self.vmc.sender.validate().err().map(|e| e.to_string()),
        ];
        problems.extend(sections.into_iter().flatten());
        if problems.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid {
                path: origin.to_string(),
                problems,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn committed_default_toml_equals_built_in_defaults() {
        let parsed = Config::parse(DEFAULT_TOML, "config/default.toml").expect("parses");
        assert_eq!(parsed, Config::default());
    }

    #[test]
    fn camera_keys_are_validated_and_named() {
        let text = "[capture]\nwidth = 0\nformat = \"yuyv\"\n";
        let msg = Config::parse(text, "c.toml").expect_err("bad").to_string();
        assert!(msg.contains("capture.width/height = 0x480"), "{msg}");
        let err = Config::parse("[capture]\nformat = \"h264\"\n", "c.toml").expect_err("bad");
        assert!(err.to_string().contains("h264"), "{err}");
    }

    #[test]
    fn unknown_key_is_named() {
        let err = Config::parse("[subject]\nheight_cn = 170.0\n", "c.toml").expect_err("bad");
        let msg = err.to_string();
        assert!(msg.contains("c.toml") && msg.contains("height_cn"), "{msg}");
        let err = Config::parse("[subjekt]\n", "c.toml")
            .expect_err("bad")
            .to_string();
        assert!(err.contains("subjekt"), "{err}");
    }

    #[test]
    fn every_invalid_value_is_listed_at_once() {
        let text = "[subject]\nheight_cm = 5.0\n[pipeline]\nqueue_capacity = 0\nshutdown_deadline_s = -1.0\n";
        let msg = Config::parse(text, "c.toml").expect_err("bad").to_string();
        for key in [
            "subject.height_cm",
            "pipeline.queue_capacity",
            "pipeline.shutdown_deadline_s",
        ] {
            assert!(msg.contains(key), "{key} missing from: {msg}");
        }
    }

    #[test]
    fn stage_sections_are_validated_with_the_rest() {
        let text = "[subject]\nheight_cm = 5.0\n[stream]\navatar_name = \"two words\"\n[stream.clients]\nclient_buffer_lines = 0\n[solve.filter]\nkind = \"one_euro\"\nmin_cutoff_hz = 0.0\nbeta = 0.0\nd_cutoff_hz = 1.0\n";
        let msg = Config::parse(text, "c.toml").expect_err("bad").to_string();
        for key in [
            "subject.height_cm",
            "avatar_name",
            "client_buffer_lines",
            "cutoff",
        ] {
            assert!(msg.contains(key), "{key} missing from: {msg}");
        }
        let msg = Config::parse("[vmc]\ntarget = \"localhost\"\n", "c.toml")
            .expect_err("bad address")
            .to_string();
        assert!(msg.contains("target"), "{msg}");
    }

    #[test]
    fn api_and_session_keys_are_validated() {
        let text = "[api]\naddr = \"0.0.0.0:8080\"\nmax_body_bytes = 1\n[capture]\nbackground_s = 0.0\nworking_width = 641\nworking_height = 479\n[record]\nclose_after_lost_s = -1.0\n";
        let msg = Config::parse(text, "c.toml").expect_err("bad").to_string();
        for key in [
            "api.token",
            "api.max_body_bytes",
            "capture.background_s",
            "capture.working_width",
            "capture.working_height",
            "record.close_after_lost_s",
        ] {
            assert!(msg.contains(key), "{key} missing from: {msg}");
        }
    }

    #[test]
    fn wrong_type_is_named() {
        let msg = Config::parse("[capture]\npacing = \"slow\"\n", "c.toml")
            .expect_err("bad")
            .to_string();
        assert!(msg.contains("pacing") || msg.contains("slow"), "{msg}");
    }
}
