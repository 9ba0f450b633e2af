//! The canonical synthetic subject: default body proportions as initial
//! points, used wherever a skeleton is needed before any person was
//! measured (the live stream's header before the first init) and by the
//! tests.

use glam::Vec2;

use super::{InitPoints, Joint, Skeleton, SkeletonError, JOINT_COUNT};

/// Stature of the synthetic subject, cm (the default `subject.height_cm`).
pub const SYNTHETIC_HEIGHT_CM: f32 = 170.0;

/// The canonical synthetic subject: initial points of an upright T-pose in
/// a 640×480 image and the skeleton measured from them (170 cm).
pub fn synthetic_skeleton() -> Result<Skeleton, SkeletonError> {
    use Joint::*;
    let mut points = [Vec2::ZERO; JOINT_COUNT];
    let mut set = |j: Joint, x: f32, y: f32| points[j.index()] = Vec2::new(x, y);
    set(Hips, 320.0, 240.0);
    set(Spine, 320.0, 205.0);
    set(Chest, 320.0, 170.0);
    set(Neck, 320.0, 135.0);
    set(Head, 320.0, 103.0);
    set(LeftUpperArm, 350.0, 142.0);
    set(LeftLowerArm, 403.0, 142.0);
    set(LeftHand, 450.0, 142.0);
    set(RightUpperArm, 290.0, 142.0);
    set(RightLowerArm, 237.0, 142.0);
    set(RightHand, 190.0, 142.0);
    set(LeftUpperLeg, 337.0, 247.0);
    set(LeftLowerLeg, 337.0, 330.0);
    set(LeftFoot, 337.0, 410.0);
    set(RightUpperLeg, 303.0, 247.0);
    set(RightLowerLeg, 303.0, 330.0);
    set(RightFoot, 303.0, 410.0);
    let init = InitPoints {
        frame: 0,
        points_in_image: points,
    };
    Skeleton::from_init_points(&init, SYNTHETIC_HEIGHT_CM)
}

/// Offsets of the image points the default skeleton is measured from, px:
/// keeps every projected point at positive coordinates.
const DEFAULT_SKELETON_ORIGIN_PX: f32 = 1000.0;

impl Skeleton {
    /// A skeleton of default proportions at `height_cm`: the canonical
    /// synthetic subject's rest pose, seen from the front at 1 px per cm
    /// and measured like any initial points.
    pub fn default_proportions(height_cm: f32) -> Result<Skeleton, SkeletonError> {
        let canonical = synthetic_skeleton()?;
        let points_in_image = canonical.rest_positions_cm().map(|p| {
            Vec2::new(
                DEFAULT_SKELETON_ORIGIN_PX + p.x,
                DEFAULT_SKELETON_ORIGIN_PX - p.y,
            )
        });
        let init = InitPoints {
            frame: 0,
            points_in_image,
        };
        Skeleton::from_init_points(&init, height_cm)
    }
}
