//! The 17-joint skeleton (README, File formats: Joints), initial points, bone lengths and
//! forward kinematics.
mod canonical;
pub mod init;
pub mod joint;
mod model;
mod pose;
#[cfg(test)]
mod tests;

pub use canonical::{synthetic_skeleton, SYNTHETIC_HEIGHT_CM};
pub use init::{InitError, InitPoints};
pub use joint::{Joint, JOINT_COUNT};
pub use model::{
    Skeleton, SkeletonError, ANKLE_HEIGHT_PER_STATURE, ANKLE_TO_TOE_PER_STATURE,
    HAND_TIP_PER_STATURE, HEAD_CENTRE_TO_ANKLE_PER_STATURE, HEAD_TOP_PER_STATURE, MIN_BONE_PX,
    SUBJECT_HEIGHT_RANGE_CM,
};
pub use pose::{Pose, BVH_VALUE_COUNT, ROTATION_EULER, ROTATION_ORDER};
