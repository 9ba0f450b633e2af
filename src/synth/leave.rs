//! Leaving and coming back (`mocapd synth --leave-and-return`): after the
//! clip, the subject blends into the hold pose (the start pose, or the
//! clip's first frame without one), moves sideways out of the frame towards
//! the nearer image side at walking speed (the held pose glides; the legs do
//! not step), stays out for [`ABSENT_S`], comes back the same way to the
//! hold position and holds the pose again for the hold time.

use glam::Vec3;

use super::body::BodyPoints;
use super::camera::Camera;
use super::start::{blend, transition_weight, TRANSITION_S};

/// Seconds the subject stays out of the frame.
pub const ABSENT_S: f64 = 2.0;
/// Sideways walking speed, cm/s (a slow walk).
pub const WALK_SPEED_CM_S: f32 = 120.0;
/// Margin beyond the image edge for the farthest body point, as a fraction
/// of stature: more than the widest capsule radius (torso, 0.058 H).
const OUT_MARGIN_H: f32 = 0.1;
/// Search step for the exit offset (cm).
const EXIT_STEP_CM: f32 = 2.0;

/// The frames after the clip.
#[derive(Debug, Clone)]
pub struct LeaveAndReturn {
    /// The clip's last pose.
    from: BodyPoints,
    /// The pose held before leaving and after coming back.
    hold: BodyPoints,
    /// Sideways offset at which the subject is out of the frame (cm, signed).
    exit_cm: f32,
    pub blend_frames: u64,
    pub walk_frames: u64,
    pub absent_frames: u64,
    pub hold_frames: u64,
}

/// One frame of [`LeaveAndReturn`].
#[derive(Debug, Clone, Copy)]
pub struct Step {
    pub pose: BodyPoints,
    /// Whether the person is drawn.
    pub present: bool,
    /// Weight of the hold pose (1 from leaving on).
    pub hold_weight: f32,
}

impl LeaveAndReturn {
    /// Plans the frames; `toward_positive_x` picks the image side.
    pub fn new(
        from: BodyPoints,
        hold: BodyPoints,
        camera: &Camera,
        fps: f64,
        hold_s: f64,
        subject_height_cm: f32,
        toward_positive_x: bool,
    ) -> LeaveAndReturn {
        let sign = if toward_positive_x { 1.0 } else { -1.0 };
        let margin_px = camera.focal_px * OUT_MARGIN_H * subject_height_cm
            / camera.eye_in_world.z.abs().max(1.0);
        let out_of_frame = |dx: f32| {
            hold.all_points().iter().all(|&p| {
                let q = camera.camera_from_world(p + Vec3::X * dx);
                match camera.project(q) {
                    Some(uv) if toward_positive_x => uv.x > camera.width as f32 + margin_px,
                    Some(uv) => uv.x < -margin_px,
                    None => true,
                }
            })
        };
        let mut exit = 0.0;
        while !out_of_frame(sign * exit) && exit < 5000.0 {
            exit += EXIT_STEP_CM;
        }
        let per_frame = WALK_SPEED_CM_S / fps as f32;
        LeaveAndReturn {
            from,
            hold,
            exit_cm: sign * exit,
            blend_frames: (TRANSITION_S * fps).round() as u64,
            walk_frames: ((exit / per_frame).ceil() as u64).max(1),
            absent_frames: (ABSENT_S * fps).round().max(1.0) as u64,
            hold_frames: ((hold_s * fps).round() as u64).max(1),
        }
    }

    /// Frames in all.
    pub fn frames(&self) -> u64 {
        self.blend_frames + 2 * self.walk_frames + self.absent_frames + self.hold_frames
    }

    /// First absent frame, relative to the first frame after the clip.
    pub fn absent_from(&self) -> u64 {
        self.blend_frames + self.walk_frames
    }

    /// First frame of the renewed hold, relative to the first frame after
    /// the clip.
    pub fn hold_again_from(&self) -> u64 {
        self.absent_from() + self.absent_frames + self.walk_frames
    }

    /// Frame `i` after the clip's last frame (0-based).
    pub fn step(&self, i: u64) -> Step {
        let shifted = |fraction: f32| {
            let dx = Vec3::X * (self.exit_cm * fraction);
            self.hold.map(|p| p + dx)
        };
        let held = |pose, present| Step {
            pose,
            present,
            hold_weight: 1.0,
        };
        let walk = self.walk_frames as f32;
        if i < self.blend_frames {
            let w = transition_weight(i, self.blend_frames);
            return Step {
                pose: blend(&self.from, &self.hold, w),
                present: true,
                hold_weight: w,
            };
        }
        let i = i - self.blend_frames;
        if i < self.walk_frames {
            return held(shifted(i as f32 / walk), true);
        }
        let i = i - self.walk_frames;
        if i < self.absent_frames {
            return held(shifted(1.0), false);
        }
        let i = i - self.absent_frames;
        if i < self.walk_frames {
            return held(shifted((self.walk_frames - 1 - i) as f32 / walk), true);
        }
        held(self.hold, true)
    }
}
