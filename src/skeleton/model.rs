//! The mocapd skeleton: rest (T-pose) offsets in cm measured from the
//! initial points, and its BVH hierarchy.

use glam::{Vec2, Vec3};

use super::init::InitPoints;
use super::joint::{Joint, JOINT_COUNT};
use super::pose::ROTATION_ORDER;
use crate::bvh::{Bvh, BvhJoint, Channel};

/// Shortest bone accepted in the initial pose, pixels: below one pixel the
/// two clicks are the same point and the bone's direction is noise.
pub const MIN_BONE_PX: f32 = 1.0;

/// Accepted subject heights, cm: the range of adult and child statures with a
/// wide margin; outside it the configured value is a typo (e.g. metres).
pub const SUBJECT_HEIGHT_RANGE_CM: std::ops::RangeInclusive<f32> = 50.0..=272.0;

/// Height of the head centre (the face, where the Head point is clicked)
/// minus the ankle height, as a fraction of stature. Drillis & Contini
/// (1966), as tabulated in Winter, "Biomechanics and Motor Control of Human
/// Movement", fig. 4.1: chin 0.870 H, vertex 1.000 H → face centre ≈ 0.935 H;
/// ankle 0.039 H; 0.935 − 0.039 = 0.896.
pub const HEAD_CENTRE_TO_ANKLE_PER_STATURE: f32 = 0.896;

/// Head centre to the top of the head, fraction of stature: half the
/// chin–vertex height 0.130 H (Drillis & Contini).
pub const HEAD_TOP_PER_STATURE: f32 = 0.065;

/// Hand centre to fingertip, fraction of stature: half the hand length
/// 0.108 H (Drillis & Contini).
pub const HAND_TIP_PER_STATURE: f32 = 0.054;

/// Ankle height above the floor, fraction of stature: 0.039 H (Drillis &
/// Contini).
pub const ANKLE_HEIGHT_PER_STATURE: f32 = 0.039;

/// Ankle to toe tip along the foot, fraction of stature: the foot is
/// 0.152 H long (Drillis & Contini) and the ankle sits about a quarter of it
/// in front of the heel, so about 0.114 H remain ahead of it.
pub const ANKLE_TO_TOE_PER_STATURE: f32 = 0.114;

/// Errors building a skeleton or mapping BVH values onto it.
#[derive(Debug, thiserror::Error)]
pub enum SkeletonError {
    /// An initial point is NaN or infinite.
    #[error("initial point of {joint} is not finite: {point}")]
    NonFinitePoint { joint: Joint, point: Vec2 },
    /// A bone too short to measure in the initial pose.
    #[error(
        "bone {parent}→{child} is {length_px} px long in the initial pose; at least {MIN_BONE_PX} px is needed (are the two points on top of each other?)"
    )]
    DegenerateBone {
        parent: Joint,
        child: Joint,
        length_px: f32,
    },
    /// The configured subject height is not a plausible stature in cm.
    #[error("subject height {height_cm} cm is outside {SUBJECT_HEIGHT_RANGE_CM:?} cm")]
    BadHeight { height_cm: f32 },
    /// The initial pose is not upright (head above the ankles).
    #[error(
        "initial pose: Head (y = {head_y} px) is not above the feet (y = {feet_y} px); the subject must stand upright"
    )]
    NotUpright { head_y: f32, feet_y: f32 },
    /// A BVH motion line does not have the skeleton's channel count.
    #[error("BVH motion line has {found} values, the mocapd skeleton has {expected} channels")]
    ValueCount { expected: usize, found: usize },
    /// A BVH channel value is NaN or infinite.
    #[error("BVH channel {index} of the mocapd skeleton is not finite: {value}")]
    NonFiniteValue { index: usize, value: f32 },
}

/// The 17-joint skeleton in its rest pose (README, File formats: BVH): all rotations zero is
/// a T-pose with arms along ±X (the subject's left along +X), legs straight
/// down, spine and neck straight up, Y up, facing +Z, units cm.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Offset of each joint from its parent in the rest pose, cm. For
    /// `Hips` it is the rest position of the hips above the floor (the
    /// ankles at rest sit at `ANKLE_HEIGHT_PER_STATURE` × stature).
    pub rest_offsets_cm: [Vec3; JOINT_COUNT],
    /// End Site offsets, cm: head top, hand tips and toes.
    pub end_sites_cm: [Option<Vec3>; JOINT_COUNT],
    /// Scale of the initial image: cm per pixel.
    pub cm_per_px: f32,
}

/// Image (x right, y down) to the subject's frontal plane (X = image x, Y up).
fn frontal_from_image(v: Vec2) -> Vec3 {
    Vec3::new(v.x, -v.y, 0.0)
}

impl Skeleton {
    /// Measures the skeleton from the initial points.
    ///
    /// - Spine, chest, neck and head bones: their image lengths, straight up.
    /// - Shoulders (from Chest) and hip joints (from Hips): the image
    ///   offsets, mirrored to a symmetric pair (mean lateral and vertical).
    /// - Limb bones: the longer of the left and right image lengths, since
    ///   an image length can only be shortened by foreshortening.
    /// - Scale: the rest pose's head-centre-to-ankle height in pixels is
    ///   `HEAD_CENTRE_TO_ANKLE_PER_STATURE` × stature.
    pub fn from_init_points(
        init: &InitPoints,
        subject_height_cm: f32,
    ) -> Result<Skeleton, SkeletonError> {
        if !subject_height_cm.is_finite() || !SUBJECT_HEIGHT_RANGE_CM.contains(&subject_height_cm) {
            return Err(SkeletonError::BadHeight {
                height_cm: subject_height_cm,
            });
        }
        let points = &init.points_in_image;
        for joint in Joint::ALL {
            let point = points[joint.index()];
            if !point.is_finite() {
                return Err(SkeletonError::NonFinitePoint { joint, point });
            }
        }
        let at = |j: Joint| points[j.index()];
        let mut length_px = [0.0f32; JOINT_COUNT];
        for child in Joint::ALL {
            let Some(parent) = child.parent() else {
                continue;
            };
            let length = at(child).distance(at(parent));
            if length < MIN_BONE_PX {
                return Err(SkeletonError::DegenerateBone {
                    parent,
                    child,
                    length_px: length,
                });
            }
            length_px[child.index()] = length;
        }
        let feet_y = 0.5 * (at(Joint::LeftFoot).y + at(Joint::RightFoot).y);
        let head_y = at(Joint::Head).y;
        if head_y >= feet_y {
            return Err(SkeletonError::NotUpright { head_y, feet_y });
        }

        let offsets_px = rest_offsets_px(init, &length_px);
        let head_height_px = rest_position(&offsets_px, Joint::Head).y;
        let ankle_height_px = rest_position(&offsets_px, Joint::LeftFoot).y;
        // Positive: by the triangle inequality the rest ankles sit no higher
        // than the image feet, which are below the image head (checked
        // above), which is no higher than the rest head.
        let stature_px = (head_height_px - ankle_height_px) / HEAD_CENTRE_TO_ANKLE_PER_STATURE;
        let cm_per_px = subject_height_cm / stature_px;

        let mut rest_offsets_cm = offsets_px.map(|o| o * cm_per_px);
        // Stand the rest pose on the floor: ankles at their anthropometric height.
        let ankle_height_cm = ANKLE_HEIGHT_PER_STATURE * subject_height_cm;
        rest_offsets_cm[Joint::Hips.index()] =
            Vec3::new(0.0, ankle_height_cm - ankle_height_px * cm_per_px, 0.0);

        let h = subject_height_cm;
        let mut end_sites_cm = [None; JOINT_COUNT];
        end_sites_cm[Joint::Head.index()] = Some(Vec3::new(0.0, HEAD_TOP_PER_STATURE * h, 0.0));
        end_sites_cm[Joint::LeftHand.index()] = Some(Vec3::new(HAND_TIP_PER_STATURE * h, 0.0, 0.0));
        end_sites_cm[Joint::RightHand.index()] =
            Some(Vec3::new(-HAND_TIP_PER_STATURE * h, 0.0, 0.0));
        let toe = Vec3::new(
            0.0,
            -ANKLE_HEIGHT_PER_STATURE * h,
            ANKLE_TO_TOE_PER_STATURE * h,
        );
        end_sites_cm[Joint::LeftFoot.index()] = Some(toe);
        end_sites_cm[Joint::RightFoot.index()] = Some(toe);

        Ok(Skeleton {
            rest_offsets_cm,
            end_sites_cm,
            cm_per_px,
        })
    }

    /// Length of the bone from `joint`'s parent to `joint`, cm (0 for Hips).
    pub fn bone_length_cm(&self, joint: Joint) -> f32 {
        if joint.parent().is_none() {
            0.0
        } else {
            self.rest_offsets_cm[joint.index()].length()
        }
    }

    /// Length of the bone from `joint`'s parent to `joint` in the initial
    /// image, pixels (the value the skeleton uses, after the left/right
    /// choices of [`Skeleton::from_init_points`]).
    pub fn bone_length_px(&self, joint: Joint) -> f32 {
        self.bone_length_cm(joint) / self.cm_per_px
    }

    /// World position of every joint in the rest pose, cm.
    pub fn rest_positions_cm(&self) -> [Vec3; JOINT_COUNT] {
        let mut positions = [Vec3::ZERO; JOINT_COUNT];
        for joint in Joint::ALL {
            let base = joint.parent().map_or(Vec3::ZERO, |p| positions[p.index()]);
            positions[joint.index()] = base + self.rest_offsets_cm[joint.index()];
        }
        positions
    }

    /// The BVH header of this skeleton (no motion): the 17 joints with their
    /// exact names, ROOT Hips with `Xposition Yposition Zposition` and the
    /// rotations in [`ROTATION_ORDER`], every other joint the 3 rotations,
    /// End Sites for head top, hand tips and toes.
    pub fn to_bvh_hierarchy(&self, frame_time_s: f64) -> Bvh {
        let joints = Joint::ALL
            .iter()
            .map(|&joint| {
                let mut channels = Vec::with_capacity(6);
                if joint.parent().is_none() {
                    channels.extend([Channel::Xposition, Channel::Yposition, Channel::Zposition]);
                }
                channels.extend(ROTATION_ORDER);
                BvhJoint {
                    name: joint.name().to_owned(),
                    parent: joint.parent().map(Joint::index),
                    // The root's position channels carry the absolute hips
                    // position, so its OFFSET is zero: three.js's
                    // BVHLoader adds a root OFFSET to them, Blender's
                    // importer does not, and with zero both agree.
                    offset: if joint.parent().is_none() {
                        Vec3::ZERO
                    } else {
                        self.rest_offsets_cm[joint.index()]
                    },
                    channels,
                    end_site: self.end_sites_cm[joint.index()],
                }
            })
            .collect();
        Bvh {
            joints,
            frame_time_s,
            motion: Vec::new(),
        }
    }
}

/// Rest offsets in pixels (frontal plane mapped to X right, Y up), Hips zero.
fn rest_offsets_px(init: &InitPoints, length_px: &[f32; JOINT_COUNT]) -> [Vec3; JOINT_COUNT] {
    use Joint::*;
    let at = |j: Joint| init.points_in_image[j.index()];
    let len = |j: Joint| length_px[j.index()];
    let mut offsets = [Vec3::ZERO; JOINT_COUNT];
    for j in [Spine, Chest, Neck, Head] {
        offsets[j.index()] = Vec3::new(0.0, len(j), 0.0);
    }
    // Symmetric pair of offsets from a centre joint: the subject's left at +X.
    let mirrored = |centre: Joint, left: Joint, right: Joint| {
        let l = frontal_from_image(at(left) - at(centre));
        let r = frontal_from_image(at(right) - at(centre));
        let lateral = 0.5 * (l.x.abs() + r.x.abs());
        let vertical = 0.5 * (l.y + r.y);
        (
            Vec3::new(lateral, vertical, 0.0),
            Vec3::new(-lateral, vertical, 0.0),
        )
    };
    let (left_shoulder, right_shoulder) = mirrored(Chest, LeftUpperArm, RightUpperArm);
    offsets[LeftUpperArm.index()] = left_shoulder;
    offsets[RightUpperArm.index()] = right_shoulder;
    let (left_hip, right_hip) = mirrored(Hips, LeftUpperLeg, RightUpperLeg);
    offsets[LeftUpperLeg.index()] = left_hip;
    offsets[RightUpperLeg.index()] = right_hip;

    let longer = |a: Joint, b: Joint| len(a).max(len(b));
    let upper_arm = longer(LeftLowerArm, RightLowerArm);
    let forearm = longer(LeftHand, RightHand);
    let thigh = longer(LeftLowerLeg, RightLowerLeg);
    let shin = longer(LeftFoot, RightFoot);
    offsets[LeftLowerArm.index()] = Vec3::new(upper_arm, 0.0, 0.0);
    offsets[LeftHand.index()] = Vec3::new(forearm, 0.0, 0.0);
    offsets[RightLowerArm.index()] = Vec3::new(-upper_arm, 0.0, 0.0);
    offsets[RightHand.index()] = Vec3::new(-forearm, 0.0, 0.0);
    for (knee, ankle) in [(LeftLowerLeg, LeftFoot), (RightLowerLeg, RightFoot)] {
        offsets[knee.index()] = Vec3::new(0.0, -thigh, 0.0);
        offsets[ankle.index()] = Vec3::new(0.0, -shin, 0.0);
    }
    offsets
}

/// Rest position of `joint` from offsets (parents before children).
fn rest_position(offsets: &[Vec3; JOINT_COUNT], joint: Joint) -> Vec3 {
    let mut position = Vec3::ZERO;
    let mut current = Some(joint);
    while let Some(j) = current {
        position += offsets[j.index()];
        current = j.parent();
    }
    position
}
