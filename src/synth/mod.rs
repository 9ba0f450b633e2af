//! Synthetic webcam recordings of real motion capture (`mocapd synth`).
//!
//! A BVH clip is retargeted to the 17 joints (README, File formats: Joints), scaled to the
//! subject's height, turned to face the camera, pinned in depth and
//! resampled to the video rate; it is then drawn as shaded capsules in front
//! of a static room and filmed by a pinhole camera with optics blur, sensor
//! noise, lighting flicker and lossy compression, following the seed paper's
//! input conditions: background only first, then the person appears and
//! holds the initial pose, then moves.
//!
//! The initial pose is the clip's first frame, held for `hold_s`, unless a
//! start pose is asked for (`start_pose`, `mocapd synth --start-pose
//! t|a|down|crouch`, see [`StartPose`]): then the subject stands upright
//! facing the camera in that pose (T: arms straight out sideways,
//! horizontal; A: arms straight, 45° below horizontal; down: arms along the
//! body, 8° off it; crouch: knees bent, a pose automatic initialisation must
//! refuse), legs straight below the hip joints, for `hold_s`, then blends
//! into the clip's first frame over [`start::TRANSITION_S`] (each bone's
//! rotation slerped, the root position interpolated), then the clip plays.
//! The pose is built on the retargeted 17-joint body with the clip's bone
//! lengths; `truth.jsonl` and `init.json` describe it exactly, so automatic
//! initialisation can be scored against them. `subject_x_cm`
//! (`--subject-x-cm`) moves the subject sideways off the optical axis
//! (positive: image right); with a start pose the hips stand exactly there.
//! `leave_and_return` (`--leave-and-return`) appends, after the clip, a
//! blend back into the held pose, a sideways exit out of the frame, about
//! [`leave::ABSENT_S`] out of it (`present: false` in the truth, empty
//! masks), the way back, and the hold again (see [`leave`]).
//! `second_person` (`--second-person`) adds a bystander in other clothes
//! (green short-sleeved top, khaki trousers, brown shoes, darker skin),
//! standing still in the "down" pose near the image side away from the
//! subject, [`BYSTANDER_BEHIND_CM`] behind, from the frame the subject
//! appears at to the end (not in the background-only frames: a person there
//! would be learnt as part of the empty room, and no background subtraction
//! could see them); the bystander casts a shadow but is in neither the
//! masks, the labels nor the truth.
//!
//! The scene varies the way webcams do (each option off or at the old
//! value by default, so that older recordings stay byte-identical):
//! `fov_deg` (diagonal field of view), `camera_height_cm` and `tilt_deg`
//! (the optical axis' angle below the horizontal), `face` (eyes and a mouth;
//! the eyes are labelled as no modelled class, like the hair, the mouth as
//! skin), `texture` (light stripes on the upper garment, or a yellow square
//! on the chest; labelled as the upper garment), `motion_blur` (the shutter
//! open for that fraction of the frame interval before the frame's time,
//! 4 instants averaged; the masks, labels and truth are the
//! pose at the frame's time) and `crf` (the `ffmpeg` program's libx264 at
//! that constant rate factor instead of OpenCV's writer).
//!
//! Outputs in the output directory:
//! - `video.mp4`: the recording (H.264 when OpenCV's FFmpeg has it, else
//!   MPEG-4 part 2);
//! - `init.json`: the true initial points at the first frame the person is
//!   present (README, File formats: init.json);
//! - `truth.jsonl`: one line per video frame, see [`TruthLine`];
//! - `masks/NNNNN.png`: the person's silhouette (255 = person) per frame,
//!   without the shadow;
//! - `labels/NNNNN.png`: the true part class of each pixel, 8-bit, in the
//!   segment stage's [`crate::segment::PartClass::code`] values (see
//!   [`LabelCodes`]): 0 background, 1 skin, 2 upper garment,
//!   3 lower garment, 4 shoes, 5 hair; non-zero exactly where the mask is
//!   255;
//! - `synth.json`: the [`SynthReport`] (camera intrinsics and pose, timing).
//!
//! Coordinates: pixels have x right, y down, origin at the top-left pixel
//! corner. The 3D truth is in the camera frame in cm: x right, y down, z
//! forward along the optical axis (OpenCV's convention), so that
//! `u = cx + f x / z`, `v = cy + f y / z`.

pub mod body;
pub mod camera;
mod demo;
pub mod leave;
pub mod motion;
pub mod raycast;
pub mod retarget;
pub mod scene;
mod sensor;
pub mod start;
mod writer;

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use body::{Look, Sleeves, Texture};
pub use demo::{
    demo_motion, hands_cross_face_motion, jumping_jacks_motion, legs_cross_motion, reaching_motion,
    side_twist_motion,
};
pub use scene::Background;
pub use start::StartPose;

use crate::bvh::{Bvh, BvhError};
use crate::skeleton::{InitPoints, Joint, JOINT_COUNT};
use body::{body_parts, BodyPoints};
use camera::Camera;
use scene::{build_room, FrameRenderer, Palette, PosedParts};

/// Vertical field of view: a standing subject at the default 3.5 m fills
/// about 70 % of the image height (the person fills most of the frame, as in
/// the seed paper's setting), leaving room for raised hands above the head.
pub const VERTICAL_FOV_DEG: f32 = 38.0;
/// Hair colour, RGB: dark brown, the commonest hair colour; not an option
/// so that hair never takes a clothing or skin class.
const HAIR_RGB: [u8; 3] = [50, 35, 25];
/// Camera height as a fraction of the subject's height: chest height.
const CAMERA_HEIGHT_H: f32 = 0.72;
/// The optical axis passes through this height (fraction of stature): a
/// little above the body's middle, since hands rise above the head (to
/// about 1.25 H) more than feet leave the floor.
const AIM_HEIGHT_H: f32 = 0.56;

/// Depth of the bystander (`second_person`) behind the subject, cm.
pub const BYSTANDER_BEHIND_CM: f32 = 60.0;
/// Margin between the bystander's hips and the image side, as a fraction
/// of stature (the arms-down body is about 0.13 H wide each side).
const BYSTANDER_SIDE_MARGIN_H: f32 = 0.22;
/// The bystander's colours.
const BYSTANDER_PALETTE: Palette = Palette {
    skin: [150, 100, 70],
    upper: [60, 130, 60],
    lower: [150, 130, 90],
    shoes: [90, 55, 30],
    hair: [20, 15, 10],
};

/// Options of `mocapd synth`; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthOptions {
    /// Image width in pixels (even; default 640).
    pub width: u32,
    /// Image height in pixels (even; default 480).
    pub height: u32,
    /// Video frame rate (default 30).
    pub fps: f64,
    /// Seconds of motion after the held initial pose; `None` renders to the
    /// clip's end.
    pub duration_s: Option<f64>,
    /// Cap on the total number of video frames (including the
    /// background-only and holding frames).
    pub max_frames: Option<u64>,
    /// Source frame (0-based) of the initial pose; `None` uses frame 0, or
    /// frame 1 when frame 0 is a converter-inserted pose.
    pub start_frame: Option<usize>,
    /// Seconds of background only at the start (default 0.5).
    pub background_s: f64,
    /// Seconds the person holds the initial pose before moving (default 1).
    pub hold_s: f64,
    /// Upper garment colour, RGB (default a mid blue).
    pub upper_rgb: [u8; 3],
    /// Trousers colour, RGB (default dark denim).
    pub lower_rgb: [u8; 3],
    /// Shoes colour, RGB (default near black).
    pub shoes_rgb: [u8; 3],
    /// Skin colour, RGB (default a light-medium skin tone).
    pub skin_rgb: [u8; 3],
    /// Sleeve length (default long).
    pub sleeves: Sleeves,
    /// Room look (default plain).
    pub background: Background,
    /// Standard deviation of the Gaussian sensor noise, 8-bit levels
    /// (default 2.5, a webcam in room light).
    pub noise_sigma: f32,
    /// Relative amplitude of the global brightness flicker (default 0.02).
    pub flicker: f32,
    /// Soft cast shadow of the person on the wall and floor (default on).
    pub shadow: bool,
    /// Seed of every random choice (room decor, noise, flicker); the same
    /// seed and options give the same files.
    pub seed: u64,
    /// Subject's stature in cm (default 170).
    pub subject_height_cm: f32,
    /// Distance from the camera to the subject in cm (default 350).
    pub camera_distance_cm: f32,
    /// Standard pose held before the clip, blending into its first frame
    /// (default `None`: the clip's first frame is held).
    pub start_pose: Option<StartPose>,
    /// Sideways offset of the subject from the optical axis, cm (positive:
    /// image right; default 0).
    pub subject_x_cm: f32,
    /// After the clip, leave the frame sideways, stay out for
    /// [`leave::ABSENT_S`], come back and hold the initial pose again
    /// (default off).
    pub leave_and_return: bool,
    /// A second, still person in other clothes at the image side, not in
    /// the truth (default off).
    pub second_person: bool,
    /// Diagonal field of view, degrees (`None`: [`VERTICAL_FOV_DEG`]
    /// vertically, 59.7° diagonally at 4:3).
    pub fov_deg: Option<f32>,
    /// Height of the camera's optical centre above the floor, cm (`None`:
    /// [`CAMERA_HEIGHT_H`] of the stature, chest height).
    pub camera_height_cm: Option<f32>,
    /// Angle of the optical axis below the horizontal, degrees (negative:
    /// looking up; `None`: aimed at [`AIM_HEIGHT_H`] of the stature on the
    /// subject).
    pub tilt_deg: Option<f32>,
    /// Motion blur: the shutter is open for this fraction of the frame
    /// interval before each frame's time (0: none, the default; 0.5 is a
    /// webcam's 1/60 s at 30 fps in room light). The masks, labels and
    /// truth are the pose at the frame's time.
    pub motion_blur: f32,
    /// H.264 constant rate factor of ffmpeg's libx264 encoder (the ffmpeg
    /// program; 0 lossless, 23 its default, 51 worst); `None`: OpenCV's
    /// writer at its own quality.
    pub crf: Option<u8>,
    /// Eyes and a mouth on the face (default off; the hair is always
    /// drawn).
    pub face: bool,
    /// Pattern on the upper garment (default plain).
    pub texture: Texture,
}

impl Default for SynthOptions {
    fn default() -> SynthOptions {
        SynthOptions {
            width: 640,
            height: 480,
            fps: 30.0,
            duration_s: None,
            max_frames: None,
            start_frame: None,
            background_s: 0.5,
            hold_s: 1.0,
            upper_rgb: [40, 90, 170],
            lower_rgb: [45, 55, 80],
            shoes_rgb: [30, 28, 28],
            skin_rgb: [224, 172, 140],
            sleeves: Sleeves::Long,
            background: Background::Plain,
            noise_sigma: 2.5,
            flicker: 0.02,
            shadow: true,
            seed: 1,
            subject_height_cm: 170.0,
            camera_distance_cm: 350.0,
            start_pose: None,
            subject_x_cm: 0.0,
            leave_and_return: false,
            second_person: false,
            fov_deg: None,
            camera_height_cm: None,
            tilt_deg: None,
            motion_blur: 0.0,
            crf: None,
            face: false,
            texture: Texture::Plain,
        }
    }
}

/// Errors of [`synthesize`]. Each message names the file or option.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The motion file could not be read or parsed.
    #[error(transparent)]
    Bvh(#[from] BvhError),
    /// The skeleton lacks joints we need.
    #[error("{origin}: cannot map the skeleton to mocapd's joints: no match for {}; the file's joints are: {}", .unmatched.join(", "), .available.join(", "))]
    UnknownSkeleton {
        origin: String,
        unmatched: Vec<&'static str>,
        available: Vec<String>,
    },
    /// The clip has no motion frames, or the start frame is past its end.
    #[error("{origin}: {message}")]
    Motion { origin: String, message: String },
    /// An option is out of range.
    #[error("synth option {key}: {message}")]
    Option { key: &'static str, message: String },
    /// A file or directory could not be written.
    #[error("{path}: {message}")]
    Write { path: PathBuf, message: String },
}

/// Camera intrinsics and pose as written to `synth.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraReport {
    /// Focal length in pixels (fx = fy).
    pub focal_px: f32,
    /// Principal point `[cx, cy]` in pixels.
    pub principal_point_px: [f32; 2],
    /// Optical centre in the room frame (cm; Y up, floor y = 0, subject at
    /// the origin facing +Z).
    pub eye_in_room_cm: [f32; 3],
    /// The room point on the optical axis (cm).
    pub target_in_room_cm: [f32; 3],
    /// Axes of the camera frame used by the 3D truth.
    pub axes: &'static str,
}

/// The values of the `labels/NNNNN.png` images, as written to
/// `synth.json`: the segment stage's [`crate::segment::PartClass`] codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct LabelCodes {
    pub background: u8,
    pub skin: u8,
    pub upper: u8,
    pub lower: u8,
    pub shoes: u8,
    /// Hair: a person pixel of no modelled class (`unknown`).
    pub hair: u8,
}

impl LabelCodes {
    /// The codes used by the renderer.
    pub const fn of_segment_classes() -> LabelCodes {
        use crate::segment::PartClass;
        LabelCodes {
            background: PartClass::Background.code(),
            skin: PartClass::Skin.code(),
            upper: PartClass::Upper.code(),
            lower: PartClass::Lower.code(),
            shoes: PartClass::Shoes.code(),
            hair: PartClass::Unknown.code(),
        }
    }
}

/// What [`synthesize`] produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthReport {
    /// Video frames written.
    pub frames: u64,
    /// First frame with the person (the init.json frame).
    pub init_frame: u64,
    /// First frame where the person moves (with a start pose, the start
    /// of the blend into the clip).
    pub motion_start_frame: u64,
    /// First frame showing the clip's first frame (after the blend from
    /// the start pose; `motion_start_frame` without one).
    pub clip_start_frame: u64,
    /// The start pose held, if any.
    pub start_pose: Option<StartPose>,
    /// Sideways offset of the subject from the optical axis (cm).
    pub subject_x_cm: f32,
    /// With `leave_and_return`: the first frame without the person after
    /// leaving, the first frame with the person again, and the first frame
    /// of the renewed hold.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leave_and_return: Option<LeaveReport>,
    pub fps: f64,
    pub width: u32,
    pub height: u32,
    /// FourCC of the video codec used (`avc1` or `mp4v`; with a `crf`,
    /// `avc1 (ffmpeg libx264, crf N)`).
    pub codec: String,
    /// Source frame of the initial pose.
    pub source_start_frame: usize,
    /// Source units → cm.
    pub scale_cm_per_unit: f32,
    /// Turn about the vertical applied so the subject faces the camera.
    pub facing_turn_deg: f32,
    pub camera: CameraReport,
    /// Values of the true part-label images.
    pub label_codes: LabelCodes,
    /// Mean time to render one frame (body, shadow, room, sensor effects),
    /// without encoding and file writing.
    pub render_ms_per_frame: f64,
    /// Mean wall time per frame including encoding and writing masks.
    pub total_ms_per_frame: f64,
}

/// Frames of the leaving and coming back (see [`SynthReport`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct LeaveReport {
    pub absent_from_frame: u64,
    pub back_from_frame: u64,
    pub hold_again_from_frame: u64,
}

/// One line of `truth.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthLine {
    /// Video frame index.
    pub frame: u64,
    /// `frame / fps`.
    pub time_s: f64,
    /// Whether the person is in the scene (drawn) in this frame. Before the
    /// person appears, the points are those of the initial pose.
    pub present: bool,
    /// Fractional source frame of the pose.
    pub source_frame: f64,
    /// Pixel positions of the 17 joints (may lie outside the image).
    pub points: serde_json::Map<String, serde_json::Value>,
    /// Camera-frame positions of the 17 joints, cm (x right, y down, z
    /// forward).
    pub points_3d_cm: serde_json::Map<String, serde_json::Value>,
    /// Pixel positions of `HeadTop`, `LeftHandTip`, `RightHandTip`,
    /// `LeftToeTip`, `RightToeTip`.
    pub tips: serde_json::Map<String, serde_json::Value>,
    /// With a start pose only: its weight in the drawn pose, 1 while held
    /// (and before the person appears), falling to 0 over the blend, 0 in
    /// the clip. `source_frame` is then the clip frame blended into.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_pose_weight: Option<f64>,
}

/// Renders the BVH file `motion` into `out_dir` (created if needed).
pub fn synthesize(
    motion: &Path,
    out_dir: &Path,
    opts: &SynthOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SynthReport, SynthError> {
    let bvh = Bvh::read_file(motion)?;
    synthesize_bvh(&bvh, &motion.display().to_string(), out_dir, opts, progress)
}

/// Renders an in-memory clip; `origin` names it in errors.
pub fn synthesize_bvh(
    bvh: &Bvh,
    origin: &str,
    out_dir: &Path,
    opts: &SynthOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<SynthReport, SynthError> {
    validate(opts)?;
    let skeleton = retarget::match_skeleton(bvh).map_err(|u| SynthError::UnknownSkeleton {
        origin: origin.to_string(),
        unmatched: u.joints,
        available: bvh.joints.iter().map(|j| j.name.clone()).collect(),
    })?;
    let frame_count = bvh.frame_count();
    if frame_count == 0 {
        return Err(SynthError::Motion {
            origin: origin.to_string(),
            message: "the clip has no motion frames".into(),
        });
    }
    if !(bvh.frame_time_s.is_finite() && bvh.frame_time_s > 0.0) {
        return Err(SynthError::Motion {
            origin: origin.to_string(),
            message: format!("Frame Time {} is not a positive duration", bvh.frame_time_s),
        });
    }
    let start_frame = match opts.start_frame {
        Some(s) if s >= frame_count => {
            return Err(SynthError::Motion {
                origin: origin.to_string(),
                message: format!("start frame {s} is past the last frame {}", frame_count - 1),
            })
        }
        Some(s) => s,
        None => motion::auto_start_frame(bvh, &skeleton),
    };
    let video_motion = motion::video_motion(
        bvh,
        &skeleton,
        start_frame,
        opts.fps,
        opts.duration_s,
        opts.subject_height_cm,
    );
    let mut video_motion = video_motion;
    if opts.subject_x_cm != 0.0 {
        let shift = Vec3::new(opts.subject_x_cm, 0.0, 0.0);
        for pose in &mut video_motion.poses {
            *pose = pose.map(|p| p + shift);
        }
    }
    let start_pose = opts.start_pose.map(|s| {
        start::start_pose_points(
            &video_motion.poses[0],
            s,
            opts.subject_x_cm,
            opts.subject_height_cm,
        )
    });
    let h = opts.subject_height_cm;
    let (eye, target) = camera_placement(opts);
    let camera = Camera::looking_at(opts.width, opts.height, vertical_fov_deg(opts), eye, target);
    let look = Look {
        face: opts.face,
        texture: opts.texture,
    };
    let leave_plan = opts.leave_and_return.then(|| {
        let poses = &video_motion.poses;
        leave::LeaveAndReturn::new(
            poses[poses.len() - 1],
            start_pose.unwrap_or(poses[0]),
            &camera,
            opts.fps,
            opts.hold_s,
            h,
            opts.subject_x_cm >= 0.0,
        )
    });
    let timeline = Timeline::new(
        opts,
        video_motion.poses.len() as u64,
        leave_plan.as_ref().map_or(0, |l| l.frames()),
    );
    let room = build_room(&camera, opts.background, opts.seed);
    let palette = Palette {
        skin: opts.skin_rgb,
        upper: opts.upper_rgb,
        lower: opts.lower_rgb,
        shoes: opts.shoes_rgb,
        hair: HAIR_RGB,
    };
    let bystander = opts.second_person.then(|| {
        let side = if opts.subject_x_cm >= 0.0 { -1.0 } else { 1.0 };
        let depth = camera.eye_in_world.z + BYSTANDER_BEHIND_CM;
        let half_width = depth * 0.5 * opts.width as f32 / camera.focal_px;
        let x = side * (half_width - BYSTANDER_SIDE_MARGIN_H * h);
        let pose = start::start_pose_points(&video_motion.poses[0], StartPose::Down, x, h)
            .map(|p| p - Vec3::Z * BYSTANDER_BEHIND_CM);
        let in_camera = pose.map(|p| camera.camera_from_world(p));
        PosedParts {
            parts_in_world: body_parts(&pose, h, Sleeves::Short, &Look::default()),
            parts_in_camera: body_parts(&in_camera, h, Sleeves::Short, &Look::default()),
        }
    });
    let mut renderer = FrameRenderer::new(&camera);
    let mut sensor = sensor::Sensor::new(&camera, opts.noise_sigma, opts.flicker, opts.seed);
    let mut out = writer::Outputs::create(out_dir, opts.width, opts.height, opts.fps, opts.crf)?;
    // The pose drawn in the frame before (motion blur sweeps from it).
    let mut previous_pose: Option<BodyPoints> = None;

    let started = Instant::now();
    let mut render_s = 0.0;
    let mut init = None;
    for frame in 0..timeline.total {
        let mut present = frame >= timeline.init_frame;
        let k = timeline.motion_index(frame);
        let after_clip = frame.checked_sub(timeline.clip_end_frame);
        let (blended, start_pose_weight) = match (&start_pose, timeline.transition_index(frame)) {
            (None, _) => (None, None),
            (Some(s), None) if frame < timeline.motion_start_frame => (Some(*s), Some(1.0)),
            (Some(_), None) => (None, Some(0.0)),
            (Some(s), Some(t)) => {
                let w = start::transition_weight(t, timeline.transition_frames);
                (
                    Some(start::blend(s, &video_motion.poses[0], w)),
                    Some(1.0 - w as f64),
                )
            }
        };
        let (blended, start_pose_weight) = match (&leave_plan, after_clip) {
            (Some(plan), Some(i)) => {
                let step = plan.step(i);
                present = step.present;
                (
                    Some(step.pose),
                    start_pose.map(|_| f64::from(step.hold_weight)),
                )
            }
            _ => (blended, start_pose_weight),
        };
        let pose = blended.as_ref().unwrap_or(&video_motion.poses[k]);
        let pose_in_camera = pose.map(|p| camera.camera_from_world(p));
        let render_started = Instant::now();
        let posed_at = |pose: &BodyPoints| {
            let in_camera = pose.map(|p| camera.camera_from_world(p));
            PosedParts {
                parts_in_world: body_parts(pose, h, opts.sleeves, &look),
                parts_in_camera: body_parts(&in_camera, h, opts.sleeves, &look),
            }
        };
        let posed = present.then(|| posed_at(pose));
        let mut blur = |shadow: &mut [u8]| sensor.soften_shadow(shadow);
        let bystander_now = bystander
            .as_ref()
            .filter(|_| frame >= timeline.init_frame)
            .map(|b| (b, &BYSTANDER_PALETTE));
        let mut rendered = renderer.render(
            &camera,
            &room,
            posed.as_ref().map(|p| (p, &palette)),
            bystander_now,
            opts.shadow,
            &mut blur,
        );
        if let (true, Some(before)) = (present && opts.motion_blur > 0.0, &previous_pose) {
            // The shutter integrates the motion since `before`: sub-frames
            // spread over the open part of the interval, averaged.
            let mut sum: Vec<f32> = rendered.bgr.iter().map(|&c| f32::from(c)).collect();
            for k in 1..BLUR_SUBFRAMES {
                let s = 1.0 - opts.motion_blur * k as f32 / (BLUR_SUBFRAMES - 1) as f32;
                let sub = posed_at(&before.lerp(pose, s));
                let sub_frame = renderer.render(
                    &camera,
                    &room,
                    Some((&sub, &palette)),
                    bystander_now,
                    opts.shadow,
                    &mut blur,
                );
                for (acc, &c) in sum.iter_mut().zip(&sub_frame.bgr) {
                    *acc += f32::from(c);
                }
            }
            let n = BLUR_SUBFRAMES as f32;
            for (c, acc) in rendered.bgr.iter_mut().zip(&sum) {
                *c = (acc / n).round() as u8;
            }
        }
        previous_pose = present.then_some(*pose);
        let time_s = frame as f64 / opts.fps;
        sensor
            .apply(&mut rendered.bgr, time_s)
            .map_err(|message| SynthError::Write {
                path: out_dir.join(writer::VIDEO_FILE),
                message,
            })?;
        render_s += render_started.elapsed().as_secs_f64();
        out.write_frame(frame, &rendered.bgr, &rendered.mask, &rendered.labels)?;
        let line = truth_line(
            &camera,
            frame,
            time_s,
            present,
            video_motion.source_frames[k],
            &pose_in_camera,
            start_pose_weight,
        );
        out.write_truth(&line)?;
        if frame == timeline.init_frame {
            init = Some(InitPoints {
                frame,
                points_in_image: project_joints(&camera, &pose_in_camera),
            });
        }
        progress(frame + 1, timeline.total);
    }
    let codec = out.finish()?;
    if let Some(init) = &init {
        writer::write_text(&out_dir.join(writer::INIT_FILE), &init.to_json())?;
    }
    let frames = timeline.total.max(1) as f64;
    let report = SynthReport {
        frames: timeline.total,
        init_frame: timeline.init_frame,
        motion_start_frame: timeline.motion_start_frame,
        clip_start_frame: timeline.clip_start_frame,
        start_pose: opts.start_pose,
        subject_x_cm: opts.subject_x_cm,
        leave_and_return: leave_plan.as_ref().map(|l| LeaveReport {
            absent_from_frame: timeline.clip_end_frame + l.absent_from(),
            back_from_frame: timeline.clip_end_frame + l.absent_from() + l.absent_frames,
            hold_again_from_frame: timeline.clip_end_frame + l.hold_again_from(),
        }),
        fps: opts.fps,
        width: opts.width,
        height: opts.height,
        codec,
        source_start_frame: start_frame,
        scale_cm_per_unit: video_motion.scale_cm_per_unit,
        facing_turn_deg: video_motion.facing_turn_deg,
        camera: CameraReport {
            focal_px: camera.focal_px,
            principal_point_px: camera.principal_point_px.to_array(),
            eye_in_room_cm: camera.eye_in_world.to_array(),
            target_in_room_cm: target.to_array(),
            axes: "camera frame in cm: x right, y down, z forward (optical axis)",
        },
        label_codes: LabelCodes::of_segment_classes(),
        render_ms_per_frame: 1e3 * render_s / frames,
        total_ms_per_frame: 1e3 * started.elapsed().as_secs_f64() / frames,
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| SynthError::Write {
        path: out_dir.join(writer::REPORT_FILE),
        message: e.to_string(),
    })?;
    writer::write_text(&out_dir.join(writer::REPORT_FILE), &json)?;
    Ok(report)
}

/// Frame layout of the video: background only, then the held initial pose
/// (with a start pose, then the blend into the clip's first frame), then the
/// motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Timeline {
    init_frame: u64,
    motion_start_frame: u64,
    /// Frames of the blend from the start pose (0 without one).
    transition_frames: u64,
    /// `motion_start_frame + transition_frames`: the clip's first frame.
    clip_start_frame: u64,
    /// The first frame after the clip's last.
    clip_end_frame: u64,
    total: u64,
}

impl Timeline {
    /// `after_frames`: frames after the clip (leaving and coming back).
    fn new(opts: &SynthOptions, motion_frames: u64, after_frames: u64) -> Timeline {
        let init_frame = (opts.background_s * opts.fps).round() as u64;
        let motion_start_frame = init_frame + (opts.hold_s * opts.fps).round() as u64;
        let transition_frames = if opts.start_pose.is_some() {
            (start::TRANSITION_S * opts.fps).round() as u64
        } else {
            0
        };
        let clip_start_frame = motion_start_frame + transition_frames;
        let clip_end_frame = clip_start_frame + motion_frames.saturating_sub(1) + 1;
        let total = clip_end_frame + after_frames;
        Timeline {
            init_frame,
            motion_start_frame,
            transition_frames,
            clip_start_frame,
            clip_end_frame,
            total: opts.max_frames.map_or(total, |m| total.min(m)),
        }
    }

    /// Index into the resampled motion for a video frame (the last pose
    /// after the clip).
    fn motion_index(&self, frame: u64) -> usize {
        (frame.min(self.clip_end_frame - 1)).saturating_sub(self.clip_start_frame) as usize
    }

    /// Index into the blend from the start pose, for its frames.
    fn transition_index(&self, frame: u64) -> Option<u64> {
        (self.motion_start_frame..self.clip_start_frame)
            .contains(&frame)
            .then(|| frame - self.motion_start_frame)
    }
}

/// Sub-frames rendered per video frame for motion blur: at 0.5 of a
/// 30 fps interval, a hand moving 20 px per frame is drawn every 3 px,
/// which the optics' blur and the encoder smooth into one streak.
const BLUR_SUBFRAMES: usize = 4;

/// The vertical field of view for `opts.fov_deg` (diagonal) at the image's
/// aspect ratio, degrees.
fn vertical_fov_deg(opts: &SynthOptions) -> f32 {
    match opts.fov_deg {
        None => VERTICAL_FOV_DEG,
        Some(diagonal) => {
            let (w, h) = (opts.width as f32, opts.height as f32);
            let half = (0.5 * diagonal.to_radians()).tan() * h / w.hypot(h);
            2.0 * half.atan().to_degrees()
        }
    }
}

/// The camera's optical centre and a point on its optical axis, in the
/// room (cm).
fn camera_placement(opts: &SynthOptions) -> (Vec3, Vec3) {
    let h = opts.subject_height_cm;
    let d = opts.camera_distance_cm;
    let eye = Vec3::new(0.0, opts.camera_height_cm.unwrap_or(CAMERA_HEIGHT_H * h), d);
    let target_y = match opts.tilt_deg {
        Some(tilt) => eye.y - d * tilt.to_radians().tan(),
        None => AIM_HEIGHT_H * h,
    };
    (eye, Vec3::new(0.0, target_y, 0.0))
}

fn validate(opts: &SynthOptions) -> Result<(), SynthError> {
    let bad = |key: &'static str, message: String| Err(SynthError::Option { key, message });
    // Even sizes: H.264 and MPEG-4 encoders use 4:2:0 chroma.
    for (key, v) in [("width", opts.width), ("height", opts.height)] {
        if !(16..=8192).contains(&v) || v % 2 != 0 {
            return bad(
                key,
                format!("{v} must be an even number of pixels in 16..=8192"),
            );
        }
    }
    if !(opts.fps.is_finite() && opts.fps > 0.0 && opts.fps <= 240.0) {
        return bad("fps", format!("{} must be in (0, 240]", opts.fps));
    }
    for (key, v) in [("background_s", opts.background_s), ("hold_s", opts.hold_s)] {
        if !(v.is_finite() && (0.0..=60.0).contains(&v)) {
            return bad(key, format!("{v} must be 0..=60 seconds"));
        }
    }
    if opts.background_s * opts.fps < 0.5 {
        return bad(
            "background_s",
            "at least one background-only frame is needed (the seed method starts from it)".into(),
        );
    }
    if let Some(d) = opts.duration_s {
        if !(d.is_finite() && d >= 0.0) {
            return bad(
                "duration_s",
                format!("{d} must be a non-negative number of seconds"),
            );
        }
    }
    let init_frame = (opts.background_s * opts.fps).round() as u64;
    if let Some(m) = opts.max_frames {
        if m <= init_frame {
            return bad(
                "max_frames",
                format!("{m} ends before the person appears at frame {init_frame}"),
            );
        }
    }
    if !(opts.subject_height_cm.is_finite() && (50.0..=250.0).contains(&opts.subject_height_cm)) {
        return bad(
            "subject_height_cm",
            format!("{} must be 50..=250 cm", opts.subject_height_cm),
        );
    }
    let min_distance = opts.subject_height_cm;
    if !(opts.camera_distance_cm.is_finite()
        && opts.camera_distance_cm >= min_distance
        && opts.camera_distance_cm <= 2000.0)
    {
        return bad(
            "camera_distance_cm",
            format!(
                "{} must be {min_distance}..=2000 cm (at least the subject's height)",
                opts.camera_distance_cm
            ),
        );
    }
    if !(opts.subject_x_cm.is_finite() && opts.subject_x_cm.abs() <= 1000.0) {
        return bad(
            "subject_x_cm",
            format!("{} must be -1000..=1000 cm", opts.subject_x_cm),
        );
    }
    if !(opts.noise_sigma.is_finite() && (0.0..=50.0).contains(&opts.noise_sigma)) {
        return bad(
            "noise_sigma",
            format!("{} must be 0..=50 levels", opts.noise_sigma),
        );
    }
    if !(opts.flicker.is_finite() && (0.0..=0.5).contains(&opts.flicker)) {
        return bad("flicker", format!("{} must be 0..=0.5", opts.flicker));
    }
    if let Some(fov) = opts.fov_deg {
        if !(fov.is_finite() && (20.0..=120.0).contains(&fov)) {
            return bad("fov_deg", format!("{fov} must be 20..=120 degrees"));
        }
    }
    if let Some(c) = opts.camera_height_cm {
        if !(c.is_finite() && (10.0..=400.0).contains(&c)) {
            return bad("camera_height_cm", format!("{c} must be 10..=400 cm"));
        }
    }
    if let Some(t) = opts.tilt_deg {
        if !(t.is_finite() && t.abs() <= 45.0) {
            return bad("tilt_deg", format!("{t} must be -45..=45 degrees"));
        }
    }
    if !(opts.motion_blur.is_finite() && (0.0..=1.0).contains(&opts.motion_blur)) {
        return bad(
            "motion_blur",
            format!(
                "{} must be a fraction of the frame interval, 0..=1",
                opts.motion_blur
            ),
        );
    }
    if let Some(crf) = opts.crf {
        if crf > 51 {
            return bad("crf", format!("{crf} must be 0..=51 (libx264's range)"));
        }
    }
    Ok(())
}

fn project_joints(camera: &Camera, pose_in_camera: &BodyPoints) -> [glam::Vec2; JOINT_COUNT] {
    pose_in_camera
        .joints
        .map(|p| camera.project(p).unwrap_or(glam::Vec2::NAN))
}

fn truth_line(
    camera: &Camera,
    frame: u64,
    time_s: f64,
    present: bool,
    source_frame: f64,
    pose_in_camera: &BodyPoints,
    start_pose_weight: Option<f64>,
) -> TruthLine {
    let pixel = |p: Vec3| match camera.project(p) {
        Some(q) => serde_json::json!([q.x, q.y]),
        None => serde_json::Value::Null,
    };
    let mut points = serde_json::Map::new();
    let mut points_3d_cm = serde_json::Map::new();
    for j in Joint::ALL {
        let p = pose_in_camera.joint(j);
        points.insert(j.name().to_string(), pixel(p));
        points_3d_cm.insert(j.name().to_string(), serde_json::json!([p.x, p.y, p.z]));
    }
    let mut tips = serde_json::Map::new();
    let named = [
        ("HeadTop", pose_in_camera.head_top),
        ("LeftHandTip", pose_in_camera.hand_tips[body::LEFT]),
        ("RightHandTip", pose_in_camera.hand_tips[body::RIGHT]),
        ("LeftToeTip", pose_in_camera.toe_tips[body::LEFT]),
        ("RightToeTip", pose_in_camera.toe_tips[body::RIGHT]),
    ];
    for (name, p) in named {
        tips.insert(name.to_string(), pixel(p));
    }
    TruthLine {
        frame,
        time_s,
        present,
        source_frame,
        points,
        points_3d_cm,
        tips,
        start_pose_weight,
    }
}
