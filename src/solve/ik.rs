//! Analytic two-bone limb IK after Tolani, Goswami and Badler (2000),
//! "Real-time inverse kinematics techniques for anthropomorphic limbs".
//!
//! A limb is root joint (shoulder, hip) → middle joint (elbow, knee) → end
//! joint (hand, ankle). The middle joint's flexion follows from the
//! root–end distance alone (law of cosines); the middle joint then lies on a
//! circle about the root→end axis, and the swivel angle picks the point on
//! that circle. Everything here works in the frame of the limb root's
//! parent (Chest for arms, Hips for legs), so the results are the BVH local
//! rotations of the root and middle joints relative to the T-pose rest.

use glam::{Quat, Vec3};

use crate::skeleton::{Joint, Skeleton};

/// Below this length (cm) a vector is treated as zero: far below any bone
/// (≥ 1 px ≈ 0.3 cm at the smallest plausible image scale) and far above
/// f32 rounding of body-sized coordinates (~1e-5 cm).
const TINY_CM: f32 = 1e-4;

/// Below this value of sin(flexion) the limb counts as straight: the hinge
/// plane is undefined and the root joint gets no twist. 1e-4 rad is a
/// bend that moves the middle joint by < 0.01 mm on a 40 cm bone.
const STRAIGHT_SIN: f32 = 1e-4;

/// The rest geometry of one two-bone limb in the frame of its root's parent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimbRest {
    /// Rest offset of the root joint from its parent joint, cm.
    pub root_offset_cm: Vec3,
    /// Rest offset of the middle joint from the root joint, cm.
    pub upper_offset_cm: Vec3,
    /// Rest offset of the end joint from the middle joint, cm.
    pub lower_offset_cm: Vec3,
    /// Unit direction (rest frame, perpendicular to the upper bone) in which
    /// the middle joint points at swivel 0 when the limb lies along its rest
    /// direction: backward (−Z) for elbows, forward (+Z) for knees, their
    /// natural bending sides.
    pub swivel_zero_rest: Vec3,
}

/// The four limbs of the mocapd skeleton.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limb {
    /// LeftUpperArm → LeftLowerArm → LeftHand.
    LeftArm,
    /// RightUpperArm → RightLowerArm → RightHand.
    RightArm,
    /// LeftUpperLeg → LeftLowerLeg → LeftFoot.
    LeftLeg,
    /// RightUpperLeg → RightLowerLeg → RightFoot.
    RightLeg,
}

impl Limb {
    /// All four limbs, arms first (the seed's order: arms, then legs).
    pub const ALL: [Limb; 4] = [Limb::LeftArm, Limb::RightArm, Limb::LeftLeg, Limb::RightLeg];

    /// Root, middle and end joints.
    pub const fn joints(self) -> [Joint; 3] {
        use Joint::*;
        match self {
            Limb::LeftArm => [LeftUpperArm, LeftLowerArm, LeftHand],
            Limb::RightArm => [RightUpperArm, RightLowerArm, RightHand],
            Limb::LeftLeg => [LeftUpperLeg, LeftLowerLeg, LeftFoot],
            Limb::RightLeg => [RightUpperLeg, RightLowerLeg, RightFoot],
        }
    }

    /// True for the arms.
    pub const fn is_arm(self) -> bool {
        matches!(self, Limb::LeftArm | Limb::RightArm)
    }

    /// The limb's rest geometry on `skeleton`.
    pub fn rest(self, skeleton: &Skeleton) -> LimbRest {
        let [root, middle, end] = self.joints();
        let offset = |j: Joint| skeleton.rest_offsets_cm[j.index()];
        // Elbows point backward when the forearm flexes forward from the
        // T-pose; knees point forward since the shin flexes backward.
        let swivel_zero_rest = if self.is_arm() { Vec3::NEG_Z } else { Vec3::Z };
        LimbRest {
            root_offset_cm: offset(root),
            upper_offset_cm: offset(middle),
            lower_offset_cm: offset(end),
            swivel_zero_rest,
        }
    }
}

/// Result of [`solve_limb`], in the frame of the limb root's parent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimbSolution {
    /// Local rotation of the root joint (shoulder, hip).
    pub root_local: Quat,
    /// Local rotation of the middle joint (elbow, knee).
    pub middle_local: Quat,
    /// Middle joint position relative to the root joint, cm.
    pub middle_from_root_cm: Vec3,
    /// End joint position relative to the root joint, cm (the target, or
    /// its nearest reachable point on the root→target ray).
    pub end_from_root_cm: Vec3,
    /// Whether the target was within reach (no clamping of the distance).
    pub reached: bool,
}

impl LimbRest {
    /// Upper and lower bone lengths, cm.
    pub fn lengths_cm(&self) -> (f32, f32) {
        (self.upper_offset_cm.length(), self.lower_offset_cm.length())
    }

    /// Where `solution` puts the end joint, relative to the root joint in
    /// the root's parent frame (forward kinematics of the two bones).
    pub fn reach_of(&self, solution: &LimbSolution) -> Vec3 {
        solution.root_local * (self.upper_offset_cm + solution.middle_local * self.lower_offset_cm)
    }

    /// Unit rest direction of the upper bone.
    fn upper_dir_rest(&self) -> Vec3 {
        self.upper_offset_cm.normalize_or(Vec3::X)
    }

    /// Unit direction of the middle joint at swivel 0 for a root→end axis
    /// `axis` (unit): the rest swivel-zero direction carried along by the
    /// shortest rotation from the rest limb direction to `axis`. It is
    /// continuous everywhere except for an axis opposite to the rest
    /// direction (an arm pointing through the chest, a foot above the hip),
    /// unlike a fixed world reference, which is singular along two
    /// reachable directions.
    pub fn swivel_zero_direction(&self, axis: Vec3) -> Vec3 {
        let carried = Quat::from_rotation_arc(self.upper_dir_rest(), axis) * self.swivel_zero_rest;
        (carried - carried.dot(axis) * axis).normalize_or(self.swivel_zero_rest)
    }
}

/// Tolani–Goswami–Badler analytic IK for one limb.
///
/// `target_from_root_cm` is the end joint's target relative to the root
/// joint, and `swivel_rad` the angle of the middle joint on its circle,
/// measured from [`LimbRest::swivel_zero_direction`] toward `axis ×
/// swivel_zero` (right-handed about the root→end axis), both in the frame of
/// the root's parent. Targets out of reach are moved along the root→target
/// ray to the nearest reachable distance.
pub fn solve_limb(limb: &LimbRest, target_from_root_cm: Vec3, swivel_rad: f32) -> LimbSolution {
    let (upper_cm, lower_cm) = limb.lengths_cm();
    let distance = target_from_root_cm.length();
    let axis = if distance > TINY_CM {
        target_from_root_cm / distance
    } else {
        limb.upper_dir_rest()
    };
    let min_reach = (upper_cm - lower_cm).abs();
    let max_reach = upper_cm + lower_cm;
    let reach = distance.clamp(min_reach, max_reach);
    let reached = (reach - distance).abs() <= TINY_CM;

    // Law of cosines: the angle at the root between the axis and the upper
    // bone fixes the circle's centre and radius.
    let cos_root = if reach > TINY_CM {
        ((upper_cm * upper_cm + reach * reach - lower_cm * lower_cm) / (2.0 * upper_cm * reach))
            .clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let sin_root = (1.0 - cos_root * cos_root).max(0.0).sqrt();
    let u = limb.swivel_zero_direction(axis);
    let v = axis.cross(u);
    let on_circle = swivel_rad.cos() * u + swivel_rad.sin() * v;
    let middle = axis * (upper_cm * cos_root) + on_circle * (upper_cm * sin_root);
    let end = axis * reach;

    let (root_local, middle_local) = limb_rotations(limb, middle, end);
    LimbSolution {
        root_local,
        middle_local,
        middle_from_root_cm: middle,
        end_from_root_cm: end,
        reached,
    }
}

/// Local rotations of the root and middle joints that put the middle joint
/// at `middle` and the end joint at `end` (relative to the root, parent's
/// frame). The root's twist about the upper bone is chosen so that the
/// middle joint is a pure hinge (one rotation axis perpendicular to both
/// bones), as elbows and knees are.
fn limb_rotations(limb: &LimbRest, middle: Vec3, end: Vec3) -> (Quat, Quat) {
    let upper_rest = limb.upper_dir_rest();
    let lower_rest = limb.lower_offset_cm.normalize_or(upper_rest);
    let upper_dir = middle.normalize_or(upper_rest);
    let lower_dir = (end - middle).normalize_or(upper_dir);

    let swing = Quat::from_rotation_arc(upper_rest, upper_dir);
    let hinge_rest = upper_rest.cross(lower_rest);
    let hinge_now = upper_dir.cross(lower_dir);
    let root_local = if hinge_now.length() > STRAIGHT_SIN && hinge_rest.length() > STRAIGHT_SIN {
        // The rest limb is bent (not the case for the mocapd T-pose): keep
        // its hinge axis on the current hinge axis.
        let swung = swing * hinge_rest.normalize();
        twist_about(upper_dir, swung, hinge_now.normalize()) * swing
    } else if hinge_now.length() > STRAIGHT_SIN {
        // Straight rest limb: the hinge at rest is the axis about which the
        // middle joint's swivel-zero side is "behind" the bend; align the
        // swung rest swivel-zero direction with the current bend side (the
        // middle joint's offset from the root→end axis, opposite to where
        // the lower bone goes).
        let swung = swing * limb.swivel_zero_rest;
        let bend_side = -(lower_dir - lower_dir.dot(upper_dir) * upper_dir);
        twist_about(upper_dir, swung, bend_side.normalize_or(swung)) * swing
    } else {
        swing
    };
    let lower_in_root = root_local.inverse() * lower_dir;
    let middle_local = Quat::from_rotation_arc(lower_rest, lower_in_root);
    (root_local, middle_local)
}

/// Rotation about the unit `axis` taking `from` onto `to` (both
/// perpendicular to `axis`).
fn twist_about(axis: Vec3, from: Vec3, to: Vec3) -> Quat {
    let angle = axis.dot(from.cross(to)).atan2(from.dot(to));
    Quat::from_axis_angle(axis, angle)
}

/// The seed's swivel rule (the seed paper's step 3) from a tracked middle joint,
/// all relative to the root joint in the root's parent frame:
/// 1. V = the component of the middle joint perpendicular to root→end;
/// 2. θ = the signed angle from the swivel-zero direction to V (about the
///    root→end axis);
/// 3. if `fold`: θ ≤ −90° → −180° − θ, θ ≥ 90° → 180° − θ, which keeps the
///    middle joint on the natural bending side;
/// 4. swivel = θ.
///
/// A middle joint on the axis (straight limb) gives swivel 0.
pub fn swivel_from_middle(
    limb: &LimbRest,
    target_from_root_cm: Vec3,
    middle_from_root_cm: Vec3,
    fold: bool,
) -> f32 {
    let axis = target_from_root_cm.normalize_or(limb.upper_dir_rest());
    let perpendicular = middle_from_root_cm - middle_from_root_cm.dot(axis) * axis;
    if perpendicular.length() <= TINY_CM {
        return 0.0;
    }
    let u = limb.swivel_zero_direction(axis);
    let v = axis.cross(u);
    let theta = perpendicular.dot(v).atan2(perpendicular.dot(u));
    if fold {
        fold_swivel(theta)
    } else {
        theta
    }
}

/// Step 3 of the seed's swivel rule: reflect θ into (−90°, 90°).
pub fn fold_swivel(theta_rad: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    if theta_rad <= -FRAC_PI_2 {
        -PI - theta_rad
    } else if theta_rad >= FRAC_PI_2 {
        PI - theta_rad
    } else {
        theta_rad
    }
}
