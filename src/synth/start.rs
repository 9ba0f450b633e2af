//! Start poses (`mocapd synth --start-pose`): a standard pose built on the
//! retargeted 17-joint body, held before the clip, and the blend from it
//! into the clip's first frame.
//!
//! The pose keeps the clip's own bone lengths (so the blend and the clip
//! have the same rigid limbs) and the clip's shoulder and hip offsets from
//! the trunk (made left-right symmetric); the trunk, neck and head are
//! upright, the subject faces +Z (the camera), the legs hang straight below
//! the hip joints (feet hip width apart) and the soles touch the floor.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::body::{foot_radius_cm, BodyPoints, LEFT, RIGHT};
use crate::skeleton::{Joint, JOINT_COUNT};

/// A standard pose held before the clip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartPose {
    /// T-pose: arms straight out sideways, horizontal.
    T,
    /// A-pose: arms straight, [`A_POSE_ARM_BELOW_HORIZONTAL_DEG`] below
    /// horizontal.
    A,
    /// Arms hanging along the body, [`DOWN_ARM_OFF_BODY_DEG`] off it so the
    /// hands stay clear of the hips.
    Down,
    /// A crouch: knees bent [`CROUCH_THIGH_FORWARD_DEG`] /
    /// [`CROUCH_SHIN_BACK_DEG`], arms down; not a pose automatic
    /// initialisation may accept.
    Crouch,
}

/// Seconds over which the held start pose blends into the clip's first
/// frame.
pub const TRANSITION_S: f64 = 0.5;
/// A-pose arm angle below horizontal.
pub const A_POSE_ARM_BELOW_HORIZONTAL_DEG: f32 = 45.0;
/// Angle between the hanging arm and the vertical in the "down" pose.
pub const DOWN_ARM_OFF_BODY_DEG: f32 = 8.0;
/// Crouch: thigh forward of the vertical, shin back from the vertical.
pub const CROUCH_THIGH_FORWARD_DEG: f32 = 70.0;
pub const CROUCH_SHIN_BACK_DEG: f32 = 35.0;

impl StartPose {
    /// Arm angle below horizontal (degrees).
    pub fn arm_below_horizontal_deg(self) -> f32 {
        match self {
            StartPose::T => 0.0,
            StartPose::A => A_POSE_ARM_BELOW_HORIZONTAL_DEG,
            StartPose::Down | StartPose::Crouch => 90.0 - DOWN_ARM_OFF_BODY_DEG,
        }
    }
}

/// Number of points of a [`BodyPoints`]: 17 joints, head top, two wrists,
/// two hand tips, two toe tips (the order of [`BodyPoints::all_points`]).
const POINTS: usize = JOINT_COUNT + 7;
const HEAD_TOP: usize = JOINT_COUNT;
const WRIST: [usize; 2] = [JOINT_COUNT + 1, JOINT_COUNT + 2];
const HAND_TIP: [usize; 2] = [JOINT_COUNT + 3, JOINT_COUNT + 4];
const TOE_TIP: [usize; 2] = [JOINT_COUNT + 5, JOINT_COUNT + 6];

fn get(p: &BodyPoints, i: usize) -> Vec3 {
    match i {
        i if i < JOINT_COUNT => p.joints[i],
        HEAD_TOP => p.head_top,
        i if WRIST.contains(&i) => p.wrists[i - WRIST[0]],
        i if HAND_TIP.contains(&i) => p.hand_tips[i - HAND_TIP[0]],
        i => p.toe_tips[i - TOE_TIP[0]],
    }
}

fn set(p: &mut BodyPoints, i: usize, v: Vec3) {
    match i {
        i if i < JOINT_COUNT => p.joints[i] = v,
        HEAD_TOP => p.head_top = v,
        i if WRIST.contains(&i) => p.wrists[i - WRIST[0]] = v,
        i if HAND_TIP.contains(&i) => p.hand_tips[i - HAND_TIP[0]] = v,
        i => p.toe_tips[i - TOE_TIP[0]] = v,
    }
}

/// The bones (parent point, child point), parents before children; the
/// root is the hips.
fn bones() -> [(usize, usize); POINTS - 1] {
    let j = |joint: Joint| joint.index();
    [
        (j(Joint::Hips), j(Joint::Spine)),
        (j(Joint::Spine), j(Joint::Chest)),
        (j(Joint::Chest), j(Joint::Neck)),
        (j(Joint::Neck), j(Joint::Head)),
        (j(Joint::Head), HEAD_TOP),
        (j(Joint::Chest), j(Joint::LeftUpperArm)),
        (j(Joint::LeftUpperArm), j(Joint::LeftLowerArm)),
        (j(Joint::LeftLowerArm), WRIST[LEFT]),
        (WRIST[LEFT], j(Joint::LeftHand)),
        (WRIST[LEFT], HAND_TIP[LEFT]),
        (j(Joint::Chest), j(Joint::RightUpperArm)),
        (j(Joint::RightUpperArm), j(Joint::RightLowerArm)),
        (j(Joint::RightLowerArm), WRIST[RIGHT]),
        (WRIST[RIGHT], j(Joint::RightHand)),
        (WRIST[RIGHT], HAND_TIP[RIGHT]),
        (j(Joint::Hips), j(Joint::LeftUpperLeg)),
        (j(Joint::LeftUpperLeg), j(Joint::LeftLowerLeg)),
        (j(Joint::LeftLowerLeg), j(Joint::LeftFoot)),
        (j(Joint::LeftFoot), TOE_TIP[LEFT]),
        (j(Joint::Hips), j(Joint::RightUpperLeg)),
        (j(Joint::RightUpperLeg), j(Joint::RightLowerLeg)),
        (j(Joint::RightLowerLeg), j(Joint::RightFoot)),
        (j(Joint::RightFoot), TOE_TIP[RIGHT]),
    ]
}

/// Blend from `a` (`s = 0`) to `b` (`s = 1`) on the skeleton: the root
/// (hips) position is interpolated linearly, and each bone's rotation (its
/// direction, the swing from `a` to `b`) by slerp with its length
/// interpolated, so limbs stay rigid through the blend.
pub fn blend(a: &BodyPoints, b: &BodyPoints, s: f32) -> BodyPoints {
    let mut out = *a;
    let root = Joint::Hips.index();
    set(&mut out, root, get(a, root).lerp(get(b, root), s));
    for (parent, child) in bones() {
        let va = get(a, child) - get(a, parent);
        let vb = get(b, child) - get(b, parent);
        let (la, lb) = (va.length(), vb.length());
        let bone = if la > 1e-6 && lb > 1e-6 {
            let (ua, ub) = (va / la, vb / lb);
            let swing = Quat::IDENTITY.slerp(Quat::from_rotation_arc(ua, ub), s);
            swing * ua * (la + (lb - la) * s)
        } else {
            va.lerp(vb, s)
        };
        let base = get(&out, parent);
        set(&mut out, child, base + bone);
    }
    out
}

/// Smooth blend weight (zero slope at both ends) for transition frame `k`
/// of `n`: rises from near 0 to near 1, reaching 1 at the frame after.
pub fn transition_weight(k: u64, n: u64) -> f32 {
    let t = (k + 1) as f32 / (n + 1) as f32;
    t * t * (3.0 - 2.0 * t)
}

/// Coordinates of `v` in the frame with axes `left`, `up`, `forward`.
fn local(v: Vec3, axes: &[Vec3; 3]) -> Vec3 {
    Vec3::new(v.dot(axes[0]), v.dot(axes[1]), v.dot(axes[2]))
}

/// The start pose with the bone lengths and trunk offsets of `clip_first`
/// (a placed pose, world frame: cm, Y up, facing +Z), its hips at
/// `hips_x` sideways and depth 0, and its soles on the floor.
pub fn start_pose_points(
    clip_first: &BodyPoints,
    pose: StartPose,
    hips_x: f32,
    subject_height_cm: f32,
) -> BodyPoints {
    let c = clip_first;
    let j = |joint: Joint| c.joint(joint);
    let up = (j(Joint::Neck) - j(Joint::Hips)).normalize_or(Vec3::Y);
    let across = (j(Joint::LeftUpperLeg) - j(Joint::RightUpperLeg))
        + (j(Joint::LeftUpperArm) - j(Joint::RightUpperArm));
    let left = (across - up * across.dot(up)).normalize_or(Vec3::X);
    let axes = [left, up, left.cross(up)];
    // Left-right symmetric offsets from the trunk in the clip's trunk frame.
    let symmetric = |origin: Vec3, l: Joint, r: Joint| {
        let (a, b) = (local(j(l) - origin, &axes), local(j(r) - origin, &axes));
        Vec3::new(0.5 * (a.x - b.x), 0.5 * (a.y + b.y), 0.5 * (a.z + b.z))
    };
    let mirror = |v: Vec3, side: usize| {
        if side == LEFT {
            v
        } else {
            v * Vec3::new(-1.0, 1.0, 1.0)
        }
    };
    let length = |a: usize, b: usize| get(c, a).distance(get(c, b));

    let mut p = *c;
    let hips = Vec3::ZERO;
    let neck = hips + Vec3::Y * j(Joint::Hips).distance(j(Joint::Neck));
    let head = neck + Vec3::Y * j(Joint::Neck).distance(j(Joint::Head));
    p.joints[Joint::Hips.index()] = hips;
    p.joints[Joint::Spine.index()] = hips.lerp(neck, 1.0 / 3.0);
    p.joints[Joint::Chest.index()] = hips.lerp(neck, 2.0 / 3.0);
    p.joints[Joint::Neck.index()] = neck;
    p.joints[Joint::Head.index()] = head;
    p.head_top = head + Vec3::Y * c.head_top.distance(j(Joint::Head));

    let shoulder = symmetric(j(Joint::Neck), Joint::LeftUpperArm, Joint::RightUpperArm);
    let hip = symmetric(j(Joint::Hips), Joint::LeftUpperLeg, Joint::RightUpperLeg);
    let arms = [
        [Joint::LeftUpperArm, Joint::LeftLowerArm, Joint::LeftHand],
        [Joint::RightUpperArm, Joint::RightLowerArm, Joint::RightHand],
    ];
    let legs = [
        [Joint::LeftUpperLeg, Joint::LeftLowerLeg, Joint::LeftFoot],
        [Joint::RightUpperLeg, Joint::RightLowerLeg, Joint::RightFoot],
    ];
    let below = pose.arm_below_horizontal_deg().to_radians();
    for side in [LEFT, RIGHT] {
        let sign = if side == LEFT { 1.0 } else { -1.0 };
        // Arm: straight, in the frontal plane.
        let [sh, el, ha] = arms[side].map(Joint::index);
        let d = Vec3::new(sign * below.cos(), -below.sin(), 0.0);
        let s = neck + mirror(shoulder, side);
        let e = s + d * length(sh, el);
        let w = e + d * length(el, WRIST[side]);
        p.joints[sh] = s;
        p.joints[el] = e;
        p.wrists[side] = w;
        p.joints[ha] = w + d * length(WRIST[side], ha);
        p.hand_tips[side] = w + d * length(WRIST[side], HAND_TIP[side]);
        // Leg: straight down, or bent in the crouch.
        let [hj, kn, an] = legs[side].map(Joint::index);
        let (thigh, shin) = match pose {
            StartPose::Crouch => {
                let (t, s) = (
                    CROUCH_THIGH_FORWARD_DEG.to_radians(),
                    CROUCH_SHIN_BACK_DEG.to_radians(),
                );
                (
                    Vec3::new(0.0, -t.cos(), t.sin()),
                    Vec3::new(0.0, -s.cos(), -s.sin()),
                )
            }
            _ => (Vec3::NEG_Y, Vec3::NEG_Y),
        };
        let h = hips + mirror(hip, side);
        let k = h + thigh * length(hj, kn);
        let a = k + shin * length(kn, an);
        p.joints[hj] = h;
        p.joints[kn] = k;
        p.joints[an] = a;
        // Foot: the clip's ankle-to-toe vector without its sideways part.
        let foot = local(c.toe_tips[side] - get(c, an), &axes);
        let foot_len = foot.length();
        let dir = Vec3::new(0.0, foot.y, foot.z.max(0.0)).normalize_or(Vec3::Z);
        p.toe_tips[side] = a + dir * foot_len;
    }
    // Soles on the floor, hips at `hips_x` and depth 0.
    let lowest = [LEFT, RIGHT]
        .iter()
        .flat_map(|&s| [p.toe_tips[s].y, p.joints[legs[s][2].index()].y])
        .fold(f32::INFINITY, f32::min);
    let floor_shift = lowest - foot_radius_cm(subject_height_cm);
    p.map(|v| v + Vec3::new(hips_x, -floor_shift, 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{demo_motion, motion::video_motion, retarget::match_skeleton};

    fn first_pose() -> BodyPoints {
        let bvh = demo_motion();
        let skeleton = match_skeleton(&bvh).expect("demo matches");
        video_motion(&bvh, &skeleton, 0, 30.0, Some(0.1), 170.0).poses[0]
    }

    #[test]
    fn start_poses_keep_bone_lengths_and_stand_on_the_floor() {
        let clip = first_pose();
        for pose in [
            StartPose::T,
            StartPose::A,
            StartPose::Down,
            StartPose::Crouch,
        ] {
            let p = start_pose_points(&clip, pose, 12.0, 170.0);
            // The trunk offsets (from chest and hips) are made symmetric.
            let trunk = [Joint::Chest.index(), Joint::Hips.index()];
            for (a, b) in bones().into_iter().filter(|(a, _)| !trunk.contains(a)) {
                let (la, lb) = (
                    get(&clip, a).distance(get(&clip, b)),
                    get(&p, a).distance(get(&p, b)),
                );
                assert!(
                    (la - lb).abs() < 1e-3,
                    "{pose:?} bone {a}-{b}: {la} vs {lb}"
                );
            }
            assert!(
                (p.joint(Joint::Hips) - Vec3::new(12.0, p.joint(Joint::Hips).y, 0.0)).length()
                    < 1e-4
            );
            let sole = p.joint(Joint::LeftFoot).y.min(p.toe_tips[LEFT].y) - foot_radius_cm(170.0);
            assert!(sole.abs() < 1e-3, "{pose:?} {sole}");
            let arm = p.joint(Joint::LeftLowerArm) - p.joint(Joint::LeftUpperArm);
            let below = (-arm.y).atan2(arm.x).to_degrees();
            assert!(
                (below - pose.arm_below_horizontal_deg()).abs() < 1e-3,
                "{pose:?} {below}"
            );
        }
    }

    #[test]
    fn blend_ends_at_both_poses_and_keeps_limbs_rigid() {
        let clip = first_pose();
        let start = start_pose_points(&clip, StartPose::T, 0.0, 170.0);
        let close = |x: &BodyPoints, y: &BodyPoints| {
            x.all_points()
                .iter()
                .zip(y.all_points())
                .all(|(a, b)| a.distance(b) < 1e-3)
        };
        assert!(close(&blend(&start, &clip, 0.0), &start));
        assert!(close(&blend(&start, &clip, 1.0), &clip));
        let mid = blend(&start, &clip, 0.5);
        for (a, b) in bones() {
            let (la, lm) = (
                get(&clip, a).distance(get(&clip, b)),
                get(&mid, a).distance(get(&mid, b)),
            );
            assert!((la - lm).abs() < 1e-3, "bone {a}-{b}");
        }
        assert!(!close(&mid, &start) && !close(&mid, &clip));
    }
}
