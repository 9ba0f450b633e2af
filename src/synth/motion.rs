//! From a source clip to poses at the video rate in the room's world frame:
//! converter-frame skipping, scaling to the subject's height, turning the
//! subject to face the camera, pinning depth, and resampling by time.

use glam::{Quat, Vec3};

use super::body::{foot_radius_cm, BodyPoints, LEFT, RIGHT};
use super::retarget::SourceSkeleton;
use crate::bvh::Bvh;
use crate::skeleton::Joint;

/// A first frame is a converter artefact (CMU's cgspeed conversions start
/// with a T-pose) when its root-relative pose jumps from the next frame by
/// more than this many times the typical frame-to-frame motion after it ...
const CONVERTER_JUMP_RATIO: f32 = 8.0;
/// ... and by more than this fraction of stature (17 cm for 1.7 m): a real
/// body part cannot move that far between two mocap frames at 30-120 fps
/// except in a converter-inserted pose.
const CONVERTER_JUMP_MIN_H: f32 = 0.1;
/// Frames after the first used to measure typical motion.
const TYPICAL_MOTION_FRAMES: usize = 10;

/// Largest root-relative displacement of any body point between two poses.
fn pose_jump(a: &BodyPoints, b: &BodyPoints) -> f32 {
    let ra = a.joint(Joint::Hips);
    let rb = b.joint(Joint::Hips);
    a.all_points()
        .iter()
        .zip(b.all_points())
        .map(|(pa, pb)| (*pa - ra).distance(pb - rb))
        .fold(0.0, f32::max)
}

/// The first frame to use: 1 when frame 0 is a converter-inserted pose (see
/// [`CONVERTER_JUMP_RATIO`]), else 0.
pub fn auto_start_frame(bvh: &Bvh, skeleton: &SourceSkeleton) -> usize {
    let frames = bvh.frame_count();
    if frames < 3 {
        return 0;
    }
    let stature = skeleton.stature(bvh, 1);
    let poses: Vec<BodyPoints> = (0..frames.min(TYPICAL_MOTION_FRAMES + 2))
        .map(|f| skeleton.body_points(bvh, f, stature))
        .collect();
    let first_jump = pose_jump(&poses[0], &poses[1]);
    let mut later: Vec<f32> = poses[1..]
        .windows(2)
        .map(|w| pose_jump(&w[0], &w[1]))
        .collect();
    later.sort_by(f32::total_cmp);
    let typical = later.get(later.len() / 2).copied().unwrap_or(0.0);
    let is_artefact =
        first_jump > CONVERTER_JUMP_RATIO * typical && first_jump > CONVERTER_JUMP_MIN_H * stature;
    usize::from(is_artefact)
}

/// Poses at the video rate, already in the room's world frame (cm).
#[derive(Debug, Clone)]
pub struct VideoMotion {
    /// `poses[k]` is the pose `k / fps` seconds after the initial pose.
    pub poses: Vec<BodyPoints>,
    /// Fractional source frame of each pose.
    pub source_frames: Vec<f64>,
    /// Source units → cm.
    pub scale_cm_per_unit: f32,
    /// Rotation about Y applied to face the camera (degrees).
    pub facing_turn_deg: f32,
}

/// Resamples `bvh` from `start_frame` for at most `max_duration_s` (whole
/// clip when `None`) at `fps`, and places the subject in the room.
pub fn video_motion(
    bvh: &Bvh,
    skeleton: &SourceSkeleton,
    start_frame: usize,
    fps: f64,
    max_duration_s: Option<f64>,
    subject_height_cm: f32,
) -> VideoMotion {
    let last = bvh.frame_count().saturating_sub(1);
    let stature = skeleton.stature(bvh, start_frame);
    let scale = if stature > 0.0 {
        subject_height_cm / stature
    } else {
        1.0
    };
    let available_s = (last - start_frame.min(last)) as f64 * bvh.frame_time_s;
    let duration_s = max_duration_s.map_or(available_s, |d| d.min(available_s));
    // Guard against a rounding step past the clip's end.
    let count = (duration_s * fps + 1e-6).floor() as usize + 1;
    let mut source_frames = Vec::with_capacity(count);
    let mut raw = Vec::with_capacity(count);
    for k in 0..count {
        let f = start_frame as f64 + (k as f64 / fps) / bvh.frame_time_s;
        let i = (f.floor() as usize).min(last);
        let s = (f - i as f64) as f32;
        let a = skeleton.body_points(bvh, i, stature);
        let pose = if s > 0.0 && i < last {
            a.lerp(&skeleton.body_points(bvh, i + 1, stature), s)
        } else {
            a
        };
        source_frames.push(f);
        raw.push(pose);
    }
    let initial = raw[0];
    let hips0 = initial.joint(Joint::Hips);
    let left = (initial.joint(Joint::LeftUpperLeg) - initial.joint(Joint::RightUpperLeg))
        + (initial.joint(Joint::LeftUpperArm) - initial.joint(Joint::RightUpperArm));
    // Turn about Y so the subject's left (hips and shoulders) is +X: the
    // subject then faces +Z, the camera.
    let turn = left.z.atan2(left.x);
    let rotation = Quat::from_rotation_y(turn);
    let placed: Vec<BodyPoints> = raw
        .iter()
        .map(|pose| pose.map(|p| rotation * (p - hips0) * scale))
        .collect();
    // Soles on the floor at the initial pose.
    let first = &placed[0];
    let lowest = [LEFT, RIGHT]
        .iter()
        .flat_map(|&s| {
            [
                first.toe_tips[s].y,
                first.joints[if s == LEFT {
                    Joint::LeftFoot
                } else {
                    Joint::RightFoot
                }
                .index()]
                .y,
            ]
        })
        .fold(f32::INFINITY, f32::min);
    let floor_shift = lowest - foot_radius_cm(subject_height_cm);
    // Centre the sideways range of the hips in the image.
    let (min_x, max_x) = placed
        .iter()
        .map(|p| p.joint(Joint::Hips).x)
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
    let centre_x = 0.5 * (min_x + max_x);
    let poses = placed
        .iter()
        .map(|pose| {
            // Pin depth: no travel along the optical axis.
            let depth = pose.joint(Joint::Hips).z;
            pose.map(|p| p - Vec3::new(centre_x, floor_shift, depth))
        })
        .collect();
    VideoMotion {
        poses,
        source_frames,
        scale_cm_per_unit: scale,
        facing_turn_deg: turn.to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{demo_motion, retarget::match_skeleton};

    #[test]
    fn demo_stature_scale_and_facing() {
        let bvh = demo_motion();
        let skeleton = match_skeleton(&bvh).expect("demo matches");
        // The demo is built to Drillis & Contini proportions of 170 cm.
        let stature = skeleton.stature(&bvh, 0);
        assert!((stature - 170.0).abs() < 5.0, "{stature}");
        let m = video_motion(&bvh, &skeleton, 0, 30.0, Some(1.0), 180.0);
        assert_eq!(m.poses.len(), 31);
        assert!((m.scale_cm_per_unit - 180.0 / stature).abs() < 1e-4);
        let p = &m.poses[0];
        // Facing +Z: the subject's left is +X; hips pinned at depth 0.
        assert!(p.joint(Joint::LeftUpperArm).x > p.joint(Joint::RightUpperArm).x);
        assert!(m.poses.iter().all(|p| p.joint(Joint::Hips).z.abs() < 1e-3));
        let sole = p.joint(Joint::LeftFoot).y.min(p.toe_tips[LEFT].y) - foot_radius_cm(180.0);
        assert!(sole.abs() < 0.5, "{sole}");
    }

    #[test]
    fn a_converter_t_pose_first_frame_is_skipped() {
        let mut bvh = demo_motion();
        let skeleton = match_skeleton(&bvh).expect("demo matches");
        assert_eq!(auto_start_frame(&bvh, &skeleton), 0);
        // All rotations zero: the T-pose, arms up from hanging in one frame.
        let first = &mut bvh.motion[0];
        first.iter_mut().skip(3).for_each(|v| *v = 0.0);
        assert_eq!(auto_start_frame(&bvh, &skeleton), 1);
    }

    #[test]
    fn turns_a_subject_facing_sideways_to_the_camera() {
        let mut bvh = demo_motion();
        // Root Yrotation (channel 5) of 90 degrees: facing +X.
        for line in &mut bvh.motion {
            line[5] += 90.0;
        }
        let skeleton = match_skeleton(&bvh).expect("demo matches");
        let m = video_motion(&bvh, &skeleton, 0, 30.0, Some(0.2), 170.0);
        assert!(
            (m.facing_turn_deg.abs() - 90.0).abs() < 5.0,
            "{}",
            m.facing_turn_deg
        );
        let p = &m.poses[0];
        let left = p.joint(Joint::LeftUpperLeg) - p.joint(Joint::RightUpperLeg);
        assert!(left.x > 0.0 && left.z.abs() < 0.1 * left.x, "{left}");
    }
}
