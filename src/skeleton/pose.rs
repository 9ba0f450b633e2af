//! Poses of the mocapd skeleton, forward kinematics and the mapping to BVH
//! channel values.

use glam::{Affine3A, EulerRot, Quat, Vec3};

use super::joint::{Joint, JOINT_COUNT};
use super::model::{Skeleton, SkeletonError};
use crate::bvh::{Bvh, Channel};

/// The one BVH rotation order of every mocapd joint: `Zrotation Xrotation
/// Yrotation`, i.e. `R = Rz(z) * Rx(x) * Ry(y)`. ZXY is what the Bandai,
/// ACCAD and most CMU conversions use, and it puts the gimbal lock at ±90°
/// about X (bending forward), which arms and legs reach rarely.
pub const ROTATION_ORDER: [Channel; 3] =
    [Channel::Zrotation, Channel::Xrotation, Channel::Yrotation];

/// The glam Euler order equal to [`ROTATION_ORDER`]:
/// `Quat::from_euler(ROTATION_EULER, z, x, y) == Rz(z) * Rx(x) * Ry(y)`.
pub const ROTATION_EULER: EulerRot = EulerRot::ZXY;

/// Values per motion line of the mocapd BVH: root position (3) plus three
/// rotations per joint.
pub const BVH_VALUE_COUNT: usize = 3 + 3 * JOINT_COUNT;

/// A pose of the 17-joint skeleton.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// World position of the Hips, cm.
    pub root_position_cm: Vec3,
    /// Rotation of each joint relative to its parent's frame (for Hips:
    /// relative to the world); identity everywhere is the rest T-pose.
    pub local_rotations: [Quat; JOINT_COUNT],
}

impl Pose {
    /// The rest pose of `skeleton`: all rotations identity, hips at their
    /// rest position.
    pub fn rest(skeleton: &Skeleton) -> Pose {
        Pose {
            root_position_cm: skeleton.rest_offsets_cm[Joint::Hips.index()],
            local_rotations: [Quat::IDENTITY; JOINT_COUNT],
        }
    }

    /// BVH channel values of this pose for [`Skeleton::to_bvh_hierarchy`]:
    /// Hips `X Y Z` position (cm), then for each joint in index order the
    /// [`ROTATION_ORDER`] angles in degrees.
    pub fn to_bvh_values(&self) -> Vec<f32> {
        let mut values = Vec::with_capacity(BVH_VALUE_COUNT);
        values.extend(self.root_position_cm.to_array());
        for rotation in &self.local_rotations {
            let (z, x, y) = rotation.normalize().to_euler(ROTATION_EULER);
            values.extend([z.to_degrees(), x.to_degrees(), y.to_degrees()]);
        }
        values
    }

    /// The pose a motion line of [`Skeleton::to_bvh_hierarchy`] describes.
    pub fn from_bvh_values(values: &[f32]) -> Result<Pose, SkeletonError> {
        if values.len() != BVH_VALUE_COUNT {
            return Err(SkeletonError::ValueCount {
                expected: BVH_VALUE_COUNT,
                found: values.len(),
            });
        }
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(SkeletonError::NonFiniteValue { index, value });
        }
        let mut local_rotations = [Quat::IDENTITY; JOINT_COUNT];
        for (rotation, angles) in local_rotations.iter_mut().zip(values[3..].chunks_exact(3)) {
            *rotation = Quat::from_euler(
                ROTATION_EULER,
                angles[0].to_radians(),
                angles[1].to_radians(),
                angles[2].to_radians(),
            );
        }
        Ok(Pose {
            root_position_cm: Vec3::new(values[0], values[1], values[2]),
            local_rotations,
        })
    }
}

impl Skeleton {
    /// World transform of every joint in `pose` (cm): parent's world
    /// transform × translate(rest offset) × local rotation; the Hips are
    /// translated to `root_position_cm` instead of their offset.
    pub fn world_from_joint(&self, pose: &Pose) -> [Affine3A; JOINT_COUNT] {
        let mut worlds = [Affine3A::IDENTITY; JOINT_COUNT];
        for joint in Joint::ALL {
            let i = joint.index();
            let rotation = pose.local_rotations[i].normalize();
            worlds[i] = match joint.parent() {
                None => Affine3A::from_rotation_translation(rotation, pose.root_position_cm),
                Some(parent) => {
                    worlds[parent.index()]
                        * Affine3A::from_rotation_translation(rotation, self.rest_offsets_cm[i])
                }
            };
        }
        worlds
    }

    /// World position of every joint in `pose`, cm.
    pub fn forward_kinematics(&self, pose: &Pose) -> [Vec3; JOINT_COUNT] {
        self.world_from_joint(pose)
            .map(|world| Vec3::from(world.translation))
    }

    /// World rotation of every joint in `pose` (the product of the local
    /// rotations from the root down).
    pub fn world_rotations(&self, pose: &Pose) -> [Quat; JOINT_COUNT] {
        let mut rotations = [Quat::IDENTITY; JOINT_COUNT];
        for joint in Joint::ALL {
            let local = pose.local_rotations[joint.index()].normalize();
            rotations[joint.index()] = match joint.parent() {
                None => local,
                Some(parent) => rotations[parent.index()] * local,
            };
        }
        rotations
    }

    /// World position of every End Site in `pose`, cm (`None` for joints
    /// without one).
    pub fn end_site_world_positions(&self, pose: &Pose) -> [Option<Vec3>; JOINT_COUNT] {
        let worlds = self.world_from_joint(pose);
        let mut ends = [None; JOINT_COUNT];
        for (i, end) in ends.iter_mut().enumerate() {
            *end = self.end_sites_cm[i].map(|e| worlds[i].transform_point3(e));
        }
        ends
    }

    /// A complete BVH document of `poses` on this skeleton.
    pub fn to_bvh(&self, poses: &[Pose], frame_time_s: f64) -> Bvh {
        let mut bvh = self.to_bvh_hierarchy(frame_time_s);
        bvh.motion = poses.iter().map(Pose::to_bvh_values).collect();
        bvh
    }
}
