//! Retargeting: find the 17 joints (README, File formats: Joints), plus
//! head top, hand tips and toe tips, in an arbitrary mocap skeleton, by joint-name patterns for the
//! wrists, ankles, head and neck and by the tree structure for the rest.
//!
//! Anthropometric fractions of stature H are from Drillis & Contini (1966),
//! as tabulated in Winter, "Biomechanics and Motor Control of Human Movement":
//! ankle 0.039 H, hip joint 0.530 H, chin 0.870 H, hand length 0.108 H.

use glam::{Affine3A, Vec3};

use super::body::{BodyPoints, LEFT, RIGHT};
use crate::bvh::Bvh;
use crate::skeleton::{Joint, JOINT_COUNT};

/// Wrist names, tried in order (case-insensitive): CMU 131 has both
/// `LeftWrist` and a `lhand` below it, so the wrist goes first; the Daz
/// conversion of CMU names it `lHand` (and the elbow `lForeArm`, the
/// shoulder `lShldr`, found through the tree).
const WRIST_NAMES: [[&str; 5]; 2] = [
    ["LeftWrist", "LeftHand", "Hand_L", "L_Hand", "lHand"],
    ["RightWrist", "RightHand", "Hand_R", "R_Hand", "rHand"],
];
/// Ankle names (CMU both schemes, Bandai, ACCAD, mocapd's own skeleton,
/// the Daz conversion of CMU: `lFoot` below `lShin` below `lThigh`).
const ANKLE_NAMES: [[&str; 5]; 2] = [
    ["LeftAnkle", "LeftFoot", "Foot_L", "L_Foot", "lFoot"],
    ["RightAnkle", "RightFoot", "Foot_R", "R_Foot", "rFoot"],
];
/// The head joint: in mocap skeletons it sits at the base of the skull.
const HEAD_NAMES: [&str; 1] = ["Head"];
/// Substring marking neck joints; the one nearest the root is the base of
/// the neck (CMU `Neck` below `Neck1`, CMU 131 `lowerneck` below `Neck`).
const NECK_SUBSTRING: &str = "neck";
/// Bones shorter than this (file units) are treated as zero length: such
/// joints sit on their parent (CMU `LHipJoint`, `LeftFingerBase`).
const ZERO_BONE_LENGTH: f32 = 1e-4;

/// Skull base to head centre (face) and to vertex as fractions of stature:
/// chin 0.870 H and vertex 1.0 H put the skull base (the top of the neck)
/// near 0.87 H and the face centre near 0.93 H.
pub const HEAD_CENTRE_ABOVE_SKULL_BASE_H: f32 = 0.06;
pub const HEAD_TOP_ABOVE_SKULL_BASE_H: f32 = 0.13;
/// Ankle height above the floor.
pub const ANKLE_HEIGHT_H: f32 = 0.039;
/// Wrist to finger tip.
pub const HAND_LENGTH_H: f32 = 0.108;
/// Ankle to toe tip when a skeleton has no toes.
const FOOT_FORWARD_H: f32 = 0.12;

/// Indices of the source joints the body is taken from.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceSkeleton {
    pub head: usize,
    pub neck: usize,
    pub shoulders: [usize; 2],
    pub elbows: [usize; 2],
    pub wrists: [usize; 2],
    pub hips: [usize; 2],
    pub knees: [usize; 2],
    pub ankles: [usize; 2],
    /// Joint whose End Site is the farthest tip below the head, wrists and
    /// ankles (`None`: no usable tip).
    pub head_tip: Option<usize>,
    pub hand_tips: [Option<usize>; 2],
    pub toe_tips: [Option<usize>; 2],
}

/// Why a skeleton cannot be retargeted: our joints that matched nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Unmatched {
    /// Names of our joints (README, File formats: Joints) not found.
    pub joints: Vec<&'static str>,
}

/// Finds our joints in `bvh`'s hierarchy.
pub fn match_skeleton(bvh: &Bvh) -> Result<SourceSkeleton, Unmatched> {
    let find = |names: &[&str]| {
        names.iter().find_map(|name| {
            bvh.joints
                .iter()
                .position(|j| j.name.eq_ignore_ascii_case(name))
        })
    };
    let mut missing = Vec::new();
    let mut chain = |end: Option<usize>, names: [Joint; 3]| -> Option<[usize; 3]> {
        let lower = end.and_then(|e| distinct_parent(bvh, e));
        let upper = lower.and_then(|l| distinct_parent(bvh, l));
        match (end, lower, upper) {
            (Some(e), Some(l), Some(u)) => Some([u, l, e]),
            _ => {
                let found = [upper, lower, end];
                for (joint, f) in names.iter().zip(found) {
                    if f.is_none() {
                        missing.push(joint.name());
                    }
                }
                None
            }
        }
    };
    let arm_l = chain(
        find(&WRIST_NAMES[LEFT]),
        [Joint::LeftUpperArm, Joint::LeftLowerArm, Joint::LeftHand],
    );
    let arm_r = chain(
        find(&WRIST_NAMES[RIGHT]),
        [Joint::RightUpperArm, Joint::RightLowerArm, Joint::RightHand],
    );
    let leg_l = chain(
        find(&ANKLE_NAMES[LEFT]),
        [Joint::LeftUpperLeg, Joint::LeftLowerLeg, Joint::LeftFoot],
    );
    let leg_r = chain(
        find(&ANKLE_NAMES[RIGHT]),
        [Joint::RightUpperLeg, Joint::RightLowerLeg, Joint::RightFoot],
    );
    let head = find(&HEAD_NAMES);
    let neck = head.and_then(|h| base_of_neck(bvh, h));
    if head.is_none() {
        missing.push(Joint::Head.name());
    }
    if neck.is_none() {
        missing.push(Joint::Neck.name());
    }
    if leg_l.is_none() || leg_r.is_none() {
        missing.push(Joint::Hips.name());
    }
    if neck.is_none() || leg_l.is_none() || leg_r.is_none() {
        missing.push(Joint::Spine.name());
        missing.push(Joint::Chest.name());
    }
    match (arm_l, arm_r, leg_l, leg_r, head, neck) {
        (Some(al), Some(ar), Some(ll), Some(lr), Some(head), Some(neck)) => Ok(SourceSkeleton {
            head,
            neck,
            shoulders: [al[0], ar[0]],
            elbows: [al[1], ar[1]],
            wrists: [al[2], ar[2]],
            hips: [ll[0], lr[0]],
            knees: [ll[1], lr[1]],
            ankles: [ll[2], lr[2]],
            head_tip: farthest_end_site(bvh, head),
            hand_tips: [farthest_end_site(bvh, al[2]), farthest_end_site(bvh, ar[2])],
            toe_tips: [farthest_end_site(bvh, ll[2]), farthest_end_site(bvh, lr[2])],
        }),
        _ => {
            missing.sort_by_key(|name| Joint::from_name(name).map_or(usize::MAX, |j| j.index()));
            missing.dedup();
            Err(Unmatched { joints: missing })
        }
    }
}

/// The nearest ancestor that does not sit at the same place as `joint`.
fn distinct_parent(bvh: &Bvh, joint: usize) -> Option<usize> {
    let mut k = joint;
    loop {
        let j = bvh.joints.get(k)?;
        let parent = j.parent?;
        if j.offset.length() > ZERO_BONE_LENGTH {
            return Some(parent);
        }
        k = parent;
    }
}

/// The neck-named ancestor of the head nearest the root, or else the head's
/// parent.
fn base_of_neck(bvh: &Bvh, head: usize) -> Option<usize> {
    let mut best = None;
    let mut k = bvh.joints.get(head)?.parent;
    while let Some(i) = k {
        let j = bvh.joints.get(i)?;
        if j.name.to_ascii_lowercase().contains(NECK_SUBSTRING) {
            best = Some(i);
        }
        k = j.parent;
    }
    best.or_else(|| distinct_parent(bvh, head))
}

/// Among `joint` and its descendants, the one whose End Site is farthest
/// from `joint` along the bones (pose-independent), if that is not zero.
fn farthest_end_site(bvh: &Bvh, joint: usize) -> Option<usize> {
    // Joints are depth-first, parents first: one forward pass gives every
    // descendant's path length.
    let mut path = vec![None::<f32>; bvh.joints.len()];
    *path.get_mut(joint)? = Some(0.0);
    let mut best: Option<(usize, f32)> = None;
    for (i, j) in bvh.joints.iter().enumerate().skip(joint) {
        if i != joint {
            path[i] = j
                .parent
                .and_then(|p| path.get(p).copied().flatten())
                .map(|d| d + j.offset.length());
        }
        if let (Some(d), Some(end)) = (path[i], j.end_site) {
            let total = d + end.length();
            if total > ZERO_BONE_LENGTH && best.is_none_or(|(_, b)| total > b) {
                best = Some((i, total));
            }
        }
    }
    best.map(|(i, _)| i)
}

/// Source-space positions of one frame (file units, file axes).
#[derive(Debug, Clone)]
struct SourceFrame {
    joints: Vec<Vec3>,
    world_from_joint: Vec<Affine3A>,
}

impl SourceSkeleton {
    fn frame(bvh: &Bvh, frame: usize) -> SourceFrame {
        let world_from_joint = bvh.world_from_joint(frame);
        SourceFrame {
            joints: world_from_joint
                .iter()
                .map(|w| Vec3::from(w.translation))
                .collect(),
            world_from_joint,
        }
    }

    /// Stature of the source subject (file units) from its bone lengths at
    /// `frame`: ankle-to-hip, hip-to-neck and neck-to-skull-base distances
    /// cover 1 − 0.13 − 0.039 of the stature.
    pub fn stature(&self, bvh: &Bvh, frame: usize) -> f32 {
        let f = Self::frame(bvh, frame);
        let p = |i: usize| f.joints.get(i).copied().unwrap_or(Vec3::ZERO);
        let leg = |s: usize| {
            p(self.hips[s]).distance(p(self.knees[s]))
                + p(self.knees[s]).distance(p(self.ankles[s]))
        };
        let hips_centre = 0.5 * (p(self.hips[LEFT]) + p(self.hips[RIGHT]));
        let measured = 0.5 * (leg(LEFT) + leg(RIGHT))
            + hips_centre.distance(p(self.neck))
            + p(self.neck).distance(p(self.head));
        measured / (1.0 - HEAD_TOP_ABOVE_SKULL_BASE_H - ANKLE_HEIGHT_H)
    }

    /// Our body points at a source frame, in file units and axes;
    /// `stature` is [`SourceSkeleton::stature`].
    pub fn body_points(&self, bvh: &Bvh, frame: usize, stature: f32) -> BodyPoints {
        let f = Self::frame(bvh, frame);
        let p = |i: usize| f.joints.get(i).copied().unwrap_or(Vec3::ZERO);
        let tip = |joint: Option<usize>| -> Option<Vec3> {
            let j = joint?;
            let end = bvh.joints.get(j)?.end_site?;
            Some(f.world_from_joint.get(j)?.transform_point3(end))
        };
        let neck = p(self.neck);
        let skull_base = p(self.head);
        let head_up = tip(self.head_tip)
            .map(|t| t - skull_base)
            .filter(|d| d.length() > ZERO_BONE_LENGTH)
            .unwrap_or(skull_base - neck)
            .normalize_or(Vec3::Y);
        let hips = [p(self.hips[LEFT]), p(self.hips[RIGHT])];
        let hips_centre = 0.5 * (hips[LEFT] + hips[RIGHT]);
        let wrists = [p(self.wrists[LEFT]), p(self.wrists[RIGHT])];
        let hand_dir = |s: usize| {
            tip(self.hand_tips[s])
                .map(|t| t - wrists[s])
                .filter(|d| d.length() > ZERO_BONE_LENGTH)
                .unwrap_or(wrists[s] - p(self.elbows[s]))
                .normalize_or(Vec3::NEG_Y)
        };
        let hand_tips = [LEFT, RIGHT].map(|s| wrists[s] + hand_dir(s) * (HAND_LENGTH_H * stature));
        let ankles = [p(self.ankles[LEFT]), p(self.ankles[RIGHT])];
        let left_dir = (hips[LEFT] - hips[RIGHT]).normalize_or(Vec3::X);
        let forward = left_dir.cross(head_up).normalize_or(Vec3::Z);
        let toe_tips = [LEFT, RIGHT].map(|s| {
            tip(self.toe_tips[s])
                .filter(|t| t.distance(ankles[s]) > ZERO_BONE_LENGTH)
                .unwrap_or(ankles[s] + forward * (FOOT_FORWARD_H * stature))
        });
        let mut joints = [Vec3::ZERO; JOINT_COUNT];
        let mut set = |j: Joint, v: Vec3| joints[j.index()] = v;
        set(Joint::Hips, hips_centre);
        set(Joint::Spine, hips_centre.lerp(neck, 1.0 / 3.0));
        set(Joint::Chest, hips_centre.lerp(neck, 2.0 / 3.0));
        set(Joint::Neck, neck);
        set(
            Joint::Head,
            skull_base + head_up * (HEAD_CENTRE_ABOVE_SKULL_BASE_H * stature),
        );
        set(Joint::LeftUpperArm, p(self.shoulders[LEFT]));
        set(Joint::LeftLowerArm, p(self.elbows[LEFT]));
        set(Joint::LeftHand, wrists[LEFT].lerp(hand_tips[LEFT], 0.5));
        set(Joint::RightUpperArm, p(self.shoulders[RIGHT]));
        set(Joint::RightLowerArm, p(self.elbows[RIGHT]));
        set(Joint::RightHand, wrists[RIGHT].lerp(hand_tips[RIGHT], 0.5));
        set(Joint::LeftUpperLeg, hips[LEFT]);
        set(Joint::LeftLowerLeg, p(self.knees[LEFT]));
        set(Joint::LeftFoot, ankles[LEFT]);
        set(Joint::RightUpperLeg, hips[RIGHT]);
        set(Joint::RightLowerLeg, p(self.knees[RIGHT]));
        set(Joint::RightFoot, ankles[RIGHT]);
        BodyPoints {
            joints,
            head_top: skull_base + head_up * (HEAD_TOP_ABOVE_SKULL_BASE_H * stature),
            wrists,
            hand_tips,
            toe_tips,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CMU_131_LIKE: &str = "HIERARCHY
ROOT Hips
{ OFFSET 0 0 0
CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
 
JOINT LHipJoint
{ OFFSET 0 0 0
CHANNELS 3 Zrotation Yrotation Xrotation
   
JOINT LeftHip
{ OFFSET 1 -1 0
CHANNELS 3 Zrotation Yrotation Xrotation
     
JOINT LeftKnee
{ OFFSET 0 -7 0
CHANNELS 3 Zrotation Yrotation Xrotation
       
JOINT LeftAnkle
{ OFFSET 0 -7 0
CHANNELS 3 Zrotation Yrotation Xrotation
          End Site
{ OFFSET 0 -0.5 2
}
}
}
}
}
 
JOINT RHipJoint
{ OFFSET 0 0 0
CHANNELS 3 Zrotation Yrotation Xrotation
   
JOINT RightHip
{ OFFSET -1 -1 0
CHANNELS 3 Zrotation Yrotation Xrotation
     
JOINT RightKnee
{ OFFSET 0 -7 0
CHANNELS 3 Zrotation Yrotation Xrotation
       
JOINT RightAnkle
{ OFFSET 0 -7 0
CHANNELS 3 Zrotation Yrotation Xrotation
          End Site
{ OFFSET 0 -0.5 2
}
}
}
}
}
 
JOINT lowerback
{ OFFSET 0 0 0
CHANNELS 3 Zrotation Yrotation Xrotation
   
JOINT Chest
{ OFFSET 0 4 0
CHANNELS 3 Zrotation Yrotation Xrotation
     
JOINT lowerneck
{ OFFSET 0 2 0
CHANNELS 3 Zrotation Yrotation Xrotation
       
JOINT Neck
{ OFFSET 0 1.5 0
CHANNELS 3 Zrotation Yrotation Xrotation
         
JOINT Head
{ OFFSET 0 1.5 0
CHANNELS 3 Zrotation Yrotation Xrotation
            End Site
{ OFFSET 0 0 0
}
}
}
       
JOINT LeftCollar
{ OFFSET 0 0 0
CHANNELS 3 Zrotation Yrotation Xrotation
         
JOINT LeftShoulder
{ OFFSET 3 1 0
CHANNELS 3 Zrotation Xrotation Yrotation
           
JOINT LeftElbow
{ OFFSET 0 -4 0
CHANNELS 3 Zrotation Xrotation Yrotation
             
JOINT LeftWrist
{ OFFSET 0 -3 0
CHANNELS 3 Zrotation Xrotation Yrotation
               
JOINT lhand
{ OFFSET 0 0 0
CHANNELS 3 Zrotation Xrotation Yrotation
                  End Site
{ OFFSET 0 -1 0
}
}
}
}
}
}
       
JOINT RightCollar
{ OFFSET 0 0 0
CHANNELS 3 Zrotation Yrotation Xrotation
         
JOINT RightShoulder
{ OFFSET -3 1 0
CHANNELS 3 Zrotation Xrotation Yrotation
           
JOINT RightElbow
{ OFFSET 0 -4 0
CHANNELS 3 Zrotation Xrotation Yrotation
             
JOINT RightWrist
{ OFFSET 0 -3 0
CHANNELS 3 Zrotation Xrotation Yrotation
                End Site
{ OFFSET 0 -1 0
}
}
}
}
}
}
}
}
}
MOTION
Frames: 1
Frame Time: 0.0083333
";

    fn names(bvh: &Bvh, idx: &[usize]) -> Vec<String> {
        idx.iter().map(|&i| bvh.joints[i].name.clone()).collect()
    }

    #[test]
    fn maps_the_cmu_131_naming_by_structure() {
        let line = vec!["0"; 6 + 3 * 22].join(" ");
        let text = CMU_131_LIKE.replace(
            "Frame Time: 0.0083333\n",
            &format!("Frame Time: 0.0083333\n{line}\n"),
        );
        let bvh = Bvh::parse(&text, "cmu131.bvh").expect("parses");
        let s = match_skeleton(&bvh).expect("matches");
        // `LeftShoulder` is the shoulder joint here, not the clavicle.
        assert_eq!(names(&bvh, &s.shoulders), ["LeftShoulder", "RightShoulder"]);
        assert_eq!(names(&bvh, &s.elbows), ["LeftElbow", "RightElbow"]);
        assert_eq!(names(&bvh, &s.wrists), ["LeftWrist", "RightWrist"]);
        assert_eq!(names(&bvh, &s.hips), ["LeftHip", "RightHip"]);
        assert_eq!(names(&bvh, &s.ankles), ["LeftAnkle", "RightAnkle"]);
        assert_eq!(names(&bvh, &[s.neck, s.head]), ["lowerneck", "Head"]);
        // The zero-length head End Site is not a usable tip.
        assert_eq!(s.head_tip, None);
        assert_eq!(names(&bvh, &[s.hand_tips[0].expect("tip")]), ["lhand"]);
        let stature = s.stature(&bvh, 0);
        let p = s.body_points(&bvh, 0, stature);
        // Head top straight above the skull base, hand tips below wrists.
        let top = p.head_top - Vec3::new(0.0, 9.0, 0.0);
        assert!(top.x.abs() < 1e-4 && (top.y - HEAD_TOP_ABOVE_SKULL_BASE_H * stature).abs() < 1e-3);
        assert!(p.hand_tips[LEFT].y < p.wrists[LEFT].y);
        assert_eq!(p.joint(Joint::LeftUpperArm), Vec3::new(3.0, 7.0, 0.0));
        assert_eq!(p.joint(Joint::Hips), Vec3::new(0.0, -1.0, 0.0));
    }

    #[test]
    fn an_unknown_skeleton_lists_what_is_missing() {
        let text = "HIERARCHY\nROOT pelvis\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\nJOINT Head\n{\nOFFSET 0 10 0\nCHANNELS 3 Xrotation Yrotation Zrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0\n";
        let bvh = Bvh::parse(text, "odd.bvh").expect("parses");
        let missing = match_skeleton(&bvh).expect_err("cannot match").joints;
        assert!(
            missing.contains(&"LeftHand") && missing.contains(&"RightFoot"),
            "{missing:?}"
        );
        assert!(missing.contains(&"Hips"), "{missing:?}");
        assert!(!missing.contains(&"Head"), "{missing:?}");
    }
}
