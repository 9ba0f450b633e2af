//! The command line (clap). Script authors rely on these names (README, Commands).

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// mocapd: markerless motion capture from one webcam to BVH.
#[derive(Debug, Parser)]
#[command(name = "mocapd", version, about, long_about = None)]
pub struct Cli {
    /// More log output (-v debug, -vv trace). RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Only warnings and errors.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the capture daemon. Without --source it replays the built-in
    /// demo recording as if it were a camera.
    Run(RunArgs),
    /// Convert a video file to a BVH take.
    Convert(ConvertArgs),
    /// Render a mocap BVH clip into a synthetic webcam recording with
    /// known truth (video, init.json, per-frame truth, masks).
    Synth(SynthArgs),
    /// Repair a take that was cut short (killed process, power cut) so
    /// that it imports again.
    Repair(RepairArgs),
    /// List the cameras (/dev/video*: name, driver, bus) with each one's
    /// pixel formats, frame sizes and frame rates.
    Devices,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Configuration file (TOML; see config/default.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Video source: `file:PATH` (a video file or a folder of numbered
    /// images, paced in real time), `v4l2:/dev/videoN` (a Linux camera;
    /// see `mocapd devices`), `nokhwa:INDEX` (a camera through nokhwa,
    /// in builds with the `nokhwa` feature) or `camera-replay:FILE` (an
    /// MJPEG video played as a live camera at its own rate, looping: the
    /// live camera path without a camera).
    #[arg(long, value_name = "SOURCE")]
    pub source: Option<String>,
    /// Where the initial points come from: `auto` (the default: placed
    /// automatically when the subject stands still in a T-pose, A-pose or
    /// with the arms down), `api` (wait for `POST /init`), or an init.json
    /// FILE (README, File formats; `./auto` for a file of that name).
    #[arg(long, value_name = "auto|api|FILE")]
    pub init: Option<InitArg>,
    /// Folder for recorded takes (overrides record.dir).
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// Replay a file source again and again.
    #[arg(long = "loop")]
    pub loop_playback: bool,
    /// The 2D tracker (overrides track.tracker).
    #[arg(long, value_enum)]
    pub tracker: Option<TrackerArg>,
    /// Serve the live BVH stream on ADDR (host:port; default
    /// stream.addr, 127.0.0.1:7001).
    #[arg(long, value_name = "ADDR")]
    pub stream: Option<std::net::SocketAddr>,
    /// Stream format: bvh (header + motion lines) or neuron (Axis Neuron
    /// string frames).
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// Do not serve the BVH stream.
    #[arg(long, conflicts_with = "stream")]
    pub no_stream: bool,
    /// Send the live pose to a VMC receiver at ADDR (host:port, e.g.
    /// 127.0.0.1:39539); overrides vmc.target and turns VMC on.
    #[arg(long, value_name = "ADDR")]
    pub vmc: Option<std::net::SocketAddr>,
    /// Serve the control API on ADDR (host:port; default api.addr,
    /// 127.0.0.1:8080; port 0 picks a free port, printed at start).
    #[arg(long, value_name = "ADDR")]
    pub api: Option<std::net::SocketAddr>,
    /// Do not serve the control API (then `--init api` cannot work).
    #[arg(long, conflicts_with = "api")]
    pub no_api: bool,
    /// Write the 2D track of every session (JSON Lines, as `convert
    /// --track-out`; corrections from the studio page show in it).
    #[arg(long, value_name = "FILE.jsonl")]
    pub track_out: Option<PathBuf>,
}

/// `--init`: automatic, from the API, or a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InitArg {
    Auto,
    Api,
    File(PathBuf),
}

impl std::str::FromStr for InitArg {
    type Err = std::convert::Infallible;

    fn from_str(s: &str) -> Result<InitArg, Self::Err> {
        Ok(match s {
            "auto" => InitArg::Auto,
            "api" => InitArg::Api,
            path => InitArg::File(PathBuf::from(path)),
        })
    }
}

#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Input video file or folder of numbered images.
    pub input: PathBuf,
    /// Where the initial points come from: `auto` (the default: the first
    /// frame where the subject stands still in a T-pose, A-pose or with the
    /// arms down) or an init.json FILE (README, File formats).
    #[arg(long, value_name = "auto|FILE")]
    pub init: Option<InitArg>,
    /// The BVH take to write.
    #[arg(long, value_name = "TAKE.bvh")]
    pub out: PathBuf,
    /// Configuration file (TOML; see config/default.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Frame rate override (frames per second).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Write the 2D track (JSON Lines, one object per frame from the
    /// initial frame on).
    #[arg(long, value_name = "FILE.jsonl")]
    pub track_out: Option<PathBuf>,
    /// Write the segmentation per frame (JSON Lines: centroid, axis, head
    /// top, skin blobs, extremities).
    #[arg(long, value_name = "FILE.jsonl")]
    pub segments_out: Option<PathBuf>,
    /// Write each frame's silhouette as DIR/NNNNN.png (255 = person).
    #[arg(long, value_name = "DIR")]
    pub masks_out: Option<PathBuf>,
    /// Write the input with the segmentation and the tracked skeleton
    /// drawn over it (mp4).
    #[arg(long, value_name = "FILE.mp4")]
    pub debug_video: Option<PathBuf>,
    /// The 2D tracker (overrides track.tracker).
    #[arg(long, value_enum)]
    pub tracker: Option<TrackerArg>,
}

/// `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FormatArg {
    Bvh,
    Neuron,
}

/// `--tracker`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TrackerArg {
    /// The seed paper's rules (optical flow, skin blobs, L(s) maxima).
    Seed,
    /// The 2D capsule body model fitted to the colour-class labels.
    Fit,
}

/// A motion built into `mocapd synth`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BuiltinMotion {
    Demo,
    HandsCrossFace,
    LegsCross,
    JumpingJacks,
    SideTwist,
    Reaching,
}

/// `mocapd synth` options.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Mocap clip (BVH) to render; without it, a built-in motion
    /// (`--builtin`, default the demo).
    #[arg(conflicts_with = "builtin")]
    pub motion: Option<PathBuf>,
    /// Built-in motion to render instead of a clip: `demo` (raise the right
    /// arm and wave), `hands-cross-face` and `legs-cross` (the seed paper's
    /// failure cases D and E), `jumping-jacks`, `side-twist` and `reaching`
    /// (scripted whole-body motions).
    #[arg(long, value_enum)]
    pub builtin: Option<BuiltinMotion>,
    /// Output folder (created).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Image size, WIDTHxHEIGHT (even numbers).
    #[arg(long, default_value = "640x480", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Video frame rate.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Seconds of motion after the held initial pose (default: to the
    /// clip's end).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Cap on the number of video frames written.
    #[arg(long)]
    pub max_frames: Option<u64>,
    /// Clip frame (0-based) of the initial pose (default: 0, or 1 when
    /// frame 0 is a converter-inserted pose).
    #[arg(long)]
    pub start_frame: Option<usize>,
    /// Seconds of background only before the person appears.
    #[arg(long, default_value_t = 0.5)]
    pub background_s: f64,
    /// Seconds the person holds the initial pose before moving.
    #[arg(long, default_value_t = 1.0)]
    pub hold_s: f64,
    /// Upper clothes colour, as RRGGBB hex.
    #[arg(long, value_parser = parse_rgb)]
    pub upper: Option<[u8; 3]>,
    /// Lower clothes colour, as RRGGBB hex.
    #[arg(long, value_parser = parse_rgb)]
    pub lower: Option<[u8; 3]>,
    /// Shoe colour, as RRGGBB hex.
    #[arg(long, value_parser = parse_rgb)]
    pub shoes: Option<[u8; 3]>,
    /// Skin colour, as RRGGBB hex.
    #[arg(long, value_parser = parse_rgb)]
    pub skin: Option<[u8; 3]>,
    /// Sleeve length.
    #[arg(long, value_enum, default_value = "long")]
    pub sleeves: SleevesArg,
    /// The room behind the person.
    #[arg(long, value_enum, default_value = "plain")]
    pub background: BackgroundArg,
    /// Sensor noise, standard deviation in 8-bit levels.
    #[arg(long, default_value_t = 2.5)]
    pub noise: f32,
    /// Relative amplitude of the lighting flicker.
    #[arg(long, default_value_t = 0.02)]
    pub flicker: f32,
    /// Leave out the person's soft cast shadow.
    #[arg(long)]
    pub no_shadow: bool,
    /// Seed of every random choice (same seed, same files).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Subject's stature in cm.
    #[arg(long, default_value_t = 170.0)]
    pub height_cm: f32,
    /// Camera-to-subject distance in cm.
    #[arg(long, default_value_t = 350.0)]
    pub camera_distance_cm: f32,
    /// Stand in a standard pose for the hold time (`--hold-s`), facing the
    /// camera, then blend into the clip's first frame over 0.5 s: `t`
    /// (arms straight out sideways, horizontal), `a` (arms straight, 45°
    /// below horizontal), `down` (arms along the body, 8° off it), `crouch`
    /// (knees bent, arms down: a start automatic initialisation must
    /// refuse). The truth and init.json describe the pose exactly. Default:
    /// hold the clip's first frame.
    #[arg(long, value_enum)]
    pub start_pose: Option<StartPoseArg>,
    /// Sideways offset of the subject from the camera's optical axis, cm
    /// (positive: image right).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub subject_x_cm: f32,
    /// After the clip, blend back into the held pose, move sideways out of
    /// the frame (towards the nearer side), stay out for 2 s (truth
    /// `present: false`), come back and hold the pose again.
    #[arg(long)]
    pub leave_and_return: bool,
    /// Add a second person in other clothes, standing still near the image
    /// side away from the subject from the frame the subject appears at
    /// (after the empty room) to the end; not in the masks, labels or
    /// truth.
    #[arg(long)]
    pub second_person: bool,
    /// Diagonal field of view in degrees, as webcams quote it (55-80° is
    /// common). Default: 38° vertical, 59.7° diagonal at 4:3.
    #[arg(long, value_name = "DEGREES")]
    pub fov_deg: Option<f32>,
    /// Height of the camera above the floor, cm. Default: 0.72 of the
    /// subject's stature (chest height).
    #[arg(long, value_name = "CM")]
    pub camera_height_cm: Option<f32>,
    /// Tilt of the camera: the optical axis' angle below the horizontal in
    /// degrees (negative: looking up). Default: aimed at 0.56 of the
    /// stature on the subject.
    #[arg(long, value_name = "DEGREES", allow_negative_numbers = true)]
    pub tilt_deg: Option<f32>,
    /// Motion blur: the fraction of the frame interval the shutter is open
    /// before each frame (0.5 is 1/60 s at 30 fps); the person is drawn at
    /// 4 instants over it and averaged. Masks, labels and truth keep the
    /// pose at the frame's time.
    #[arg(long, default_value_t = 0.0, value_name = "FRACTION")]
    pub motion_blur: f32,
    /// H.264 quality: encode with the ffmpeg program's libx264 at this
    /// constant rate factor (0 lossless, 23 ffmpeg's default, 28-32 a
    /// webcam stream's look, 51 worst). Default: OpenCV's writer.
    #[arg(long, value_name = "CRF")]
    pub crf: Option<u8>,
    /// Draw eyes and a mouth on the face (the hair is always drawn).
    #[arg(long)]
    pub face: bool,
    /// Pattern of the upper garment: `stripes` (light bands across the
    /// trunk and around the sleeves, 6 cm apart at 170 cm) or `logo` (a
    /// yellow square on the chest).
    #[arg(long, value_enum, default_value = "plain")]
    pub texture: TextureArg,
}

/// `--texture`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TextureArg {
    Plain,
    Stripes,
    Logo,
}

/// `--start-pose`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StartPoseArg {
    T,
    A,
    Down,
    Crouch,
}

/// `--sleeves`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SleevesArg {
    Long,
    Short,
    None,
}

/// `--background`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackgroundArg {
    Plain,
    Cluttered,
    Wood,
}

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("\"{text}\": expected WIDTHxHEIGHT, e.g. 640x480"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("\"{text}\": bad width"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("\"{text}\": bad height"))?;
    Ok((w, h))
}

fn parse_rgb(text: &str) -> Result<[u8; 3], String> {
    let hex = text.trim_start_matches('#');
    if hex.len() != 6 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(format!(
            "\"{text}\": expected a colour as RRGGBB hex, e.g. 2855aa"
        ));
    }
    let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).map_err(|e| e.to_string());
    Ok([byte(0)?, byte(2)?, byte(4)?])
}

#[derive(Debug, Args)]
pub struct RepairArgs {
    /// The take to repair.
    pub take: PathBuf,
}
