//! The 17 joints (README, File formats: Joints), named after Unity's
//! HumanBodyBones.

use serde::{Deserialize, Serialize};

/// Number of joints in the mocapd skeleton.
pub const JOINT_COUNT: usize = 17;

/// One of the 17 joints. The discriminant is the joint's index in every
/// `[T; JOINT_COUNT]` array of the project, and parents come before children.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Joint {
    Hips = 0,
    Spine,
    Chest,
    Neck,
    Head,
    LeftUpperArm,
    LeftLowerArm,
    LeftHand,
    RightUpperArm,
    RightLowerArm,
    RightHand,
    LeftUpperLeg,
    LeftLowerLeg,
    LeftFoot,
    RightUpperLeg,
    RightLowerLeg,
    RightFoot,
}

impl Joint {
    /// Every joint in index order (parents before children).
    pub const ALL: [Joint; JOINT_COUNT] = [
        Joint::Hips,
        Joint::Spine,
        Joint::Chest,
        Joint::Neck,
        Joint::Head,
        Joint::LeftUpperArm,
        Joint::LeftLowerArm,
        Joint::LeftHand,
        Joint::RightUpperArm,
        Joint::RightLowerArm,
        Joint::RightHand,
        Joint::LeftUpperLeg,
        Joint::LeftLowerLeg,
        Joint::LeftFoot,
        Joint::RightUpperLeg,
        Joint::RightLowerLeg,
        Joint::RightFoot,
    ];

    /// Index into `[T; JOINT_COUNT]` arrays.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The exact name used in BVH, init.json, track files and VMC.
    pub const fn name(self) -> &'static str {
        match self {
            Joint::Hips => "Hips",
            Joint::Spine => "Spine",
            Joint::Chest => "Chest",
            Joint::Neck => "Neck",
            Joint::Head => "Head",
            Joint::LeftUpperArm => "LeftUpperArm",
            Joint::LeftLowerArm => "LeftLowerArm",
            Joint::LeftHand => "LeftHand",
            Joint::RightUpperArm => "RightUpperArm",
            Joint::RightLowerArm => "RightLowerArm",
            Joint::RightHand => "RightHand",
            Joint::LeftUpperLeg => "LeftUpperLeg",
            Joint::LeftLowerLeg => "LeftLowerLeg",
            Joint::LeftFoot => "LeftFoot",
            Joint::RightUpperLeg => "RightUpperLeg",
            Joint::RightLowerLeg => "RightLowerLeg",
            Joint::RightFoot => "RightFoot",
        }
    }

    /// The joint with this exact (case-sensitive) name.
    pub fn from_name(name: &str) -> Option<Joint> {
        Joint::ALL.iter().copied().find(|j| j.name() == name)
    }

    /// Parent in the tree rooted at `Hips`.
    pub const fn parent(self) -> Option<Joint> {
        match self {
            Joint::Hips => None,
            Joint::Spine => Some(Joint::Hips),
            Joint::Chest => Some(Joint::Spine),
            Joint::Neck => Some(Joint::Chest),
            Joint::Head => Some(Joint::Neck),
            Joint::LeftUpperArm | Joint::RightUpperArm => Some(Joint::Chest),
            Joint::LeftLowerArm => Some(Joint::LeftUpperArm),
            Joint::LeftHand => Some(Joint::LeftLowerArm),
            Joint::RightLowerArm => Some(Joint::RightUpperArm),
            Joint::RightHand => Some(Joint::RightLowerArm),
            Joint::LeftUpperLeg | Joint::RightUpperLeg => Some(Joint::Hips),
            Joint::LeftLowerLeg => Some(Joint::LeftUpperLeg),
            Joint::LeftFoot => Some(Joint::LeftLowerLeg),
            Joint::RightLowerLeg => Some(Joint::RightUpperLeg),
            Joint::RightFoot => Some(Joint::RightLowerLeg),
        }
    }

    /// Children in index order.
    pub fn children(self) -> impl Iterator<Item = Joint> {
        Joint::ALL
            .into_iter()
            .filter(move |j| j.parent() == Some(self))
    }
}

impl std::fmt::Display for Joint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_match_order_and_parents_come_first() {
        for (i, j) in Joint::ALL.iter().enumerate() {
            assert_eq!(j.index(), i);
            if let Some(p) = j.parent() {
                assert!(p.index() < i, "{j} before its parent {p}");
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for j in Joint::ALL {
            assert_eq!(Joint::from_name(j.name()), Some(j));
        }
        assert_eq!(Joint::from_name("hips"), None);
    }
}
