//! The drawn body: capsules around the 17 joints plus head top, hand tips and
//! toe tips, each with a clothing class.
//!
//! Radii are fractions of the subject's stature so that any subject height
//! gives the same build. They are rounded from the segment breadths in
//! Drillis & Contini (1966) / Winter, "Biomechanics and Motor Control of
//! Human Movement" (head breadth 0.09 H, thigh breadth about 0.09 H, ...),
//! for a medium build in casual clothes.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::raycast::Capsule;
use crate::skeleton::{Joint, JOINT_COUNT};

/// Which side a paired body point belongs to (index into the pairs below).
pub const LEFT: usize = 0;
/// See [`LEFT`].
pub const RIGHT: usize = 1;

/// Every point the body is drawn from (one pose), in one frame (cm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPoints {
    /// The 17 joints (README, File formats: Joints), indexed by [`Joint::index`].
    pub joints: [Vec3; JOINT_COUNT],
    /// Top of the head (vertex).
    pub head_top: Vec3,
    /// Wrists, `[LEFT, RIGHT]` (the hand joints are the hands' centres).
    pub wrists: [Vec3; 2],
    /// Finger tips, `[LEFT, RIGHT]`.
    pub hand_tips: [Vec3; 2],
    /// Toe tips, `[LEFT, RIGHT]`.
    pub toe_tips: [Vec3; 2],
}

impl BodyPoints {
    /// The same pose with every point mapped by `f`.
    pub fn map(&self, f: impl Fn(Vec3) -> Vec3) -> BodyPoints {
        BodyPoints {
            joints: self.joints.map(&f),
            head_top: f(self.head_top),
            wrists: self.wrists.map(&f),
            hand_tips: self.hand_tips.map(&f),
            toe_tips: self.toe_tips.map(&f),
        }
    }

    /// Linear blend between two poses (`s = 0` gives `self`); used to
    /// resample a clip's rate to the video rate.
    pub fn lerp(&self, other: &BodyPoints, s: f32) -> BodyPoints {
        let mix = |a: Vec3, b: Vec3| a.lerp(b, s);
        BodyPoints {
            joints: std::array::from_fn(|i| mix(self.joints[i], other.joints[i])),
            head_top: mix(self.head_top, other.head_top),
            wrists: std::array::from_fn(|i| mix(self.wrists[i], other.wrists[i])),
            hand_tips: std::array::from_fn(|i| mix(self.hand_tips[i], other.hand_tips[i])),
            toe_tips: std::array::from_fn(|i| mix(self.toe_tips[i], other.toe_tips[i])),
        }
    }

    /// Joint `j`.
    pub fn joint(&self, j: Joint) -> Vec3 {
        self.joints[j.index()]
    }

    /// Every point, for bounds and transforms.
    pub fn all_points(&self) -> Vec<Vec3> {
        let mut v = self.joints.to_vec();
        v.push(self.head_top);
        v.extend(self.wrists);
        v.extend(self.hand_tips);
        v.extend(self.toe_tips);
        v
    }
}

/// Sleeve length of the upper garment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sleeves {
    /// Sleeves down to the wrists: only face and hands are skin.
    #[default]
    Long,
    /// Sleeves to the elbows: forearms are skin.
    Short,
    /// No sleeves: whole arms are skin.
    None,
}

/// A pattern on the upper garment (`mocapd synth --texture`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Texture {
    /// One colour.
    #[default]
    Plain,
    /// Light bands across the trunk and around the sleeves, [`STRIPE_PERIOD_H`]
    /// apart: edges inside the garment that are not the body's.
    Stripes,
    /// A yellow square on the chest, [`LOGO_SIDE_H`] wide.
    Logo,
}

/// How the subject looks beyond the colours: marks on the face and the
/// garment's pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Look {
    /// Eyes and a mouth on the face (the hair is always drawn).
    pub face: bool,
    /// The upper garment's pattern.
    pub texture: Texture,
}

/// Where the eyes and the mouth are drawn, in the frame the part is given in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceMarks {
    /// The head joint (head centre).
    pub centre: Vec3,
    /// Stature, cm (the marks' sizes are fractions of it).
    pub stature_cm: f32,
}

/// A textured upper garment's frame, in the frame the part is given in:
/// the pattern runs along `up` from `origin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Garment {
    pub texture: Texture,
    /// Trunk: the hips; sleeve: the shoulder.
    pub origin: Vec3,
    /// Along the trunk or the upper arm.
    pub up: Vec3,
    /// The body's left (across the chest).
    pub left: Vec3,
    /// The body's front.
    pub forward: Vec3,
    /// Distance of the logo's centre from `origin` along `up`, cm (the
    /// trunk only; `None` on a sleeve, which shows no logo).
    pub logo_along_cm: Option<f32>,
    /// Stature, cm.
    pub stature_cm: f32,
}

/// Stripe period as a fraction of stature: 6 cm bands at 170 cm, about
/// 12 px at the default distance, like a broad-striped shirt.
pub const STRIPE_PERIOD_H: f32 = 0.035;
/// The logo's side as a fraction of stature: 8.5 cm at 170 cm.
pub const LOGO_SIDE_H: f32 = 0.05;
/// The logo's centre on the trunk, as a fraction of the hips-to-neck
/// distance from the hips: chest height.
const LOGO_ALONG_TRUNK: f32 = 0.72;

/// The colour class a body part is drawn with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    Skin,
    /// Skin face with hair on the top and back; `up` and `forward` are the
    /// head's axes in the frame the part is given in; `face` draws eyes and
    /// a mouth.
    Head {
        up: Vec3,
        forward: Vec3,
        face: Option<FaceMarks>,
    },
    /// The upper garment, plain (`None`) or with a pattern.
    Upper(Option<Garment>),
    Lower,
    Shoes,
}

/// One drawn body part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Part {
    pub capsule: Capsule,
    pub material: Material,
}

// Radii and placements as fractions of stature H (see the module comment).
/// Head radius: head breadth ≈ 0.09 H, plus hair.
const HEAD_RADIUS_H: f32 = 0.048;
/// Neck radius: neck breadth ≈ 0.055 H.
const NECK_RADIUS_H: f32 = 0.028;
/// Each torso half: two side-by-side capsules give the chest's elliptic
/// cross-section (breadth ≈ 0.22 H, depth ≈ 0.12 H).
const TORSO_RADIUS_H: f32 = 0.058;
/// How far each torso half sits from the midline, as a fraction of the
/// shoulder (top) and hip (bottom) half-widths.
const TORSO_TOP_SPREAD: f32 = 0.5;
const TORSO_BOTTOM_SPREAD: f32 = 0.7;
/// Torso ends inset along the trunk so the round caps meet the shoulders
/// and the pelvis instead of sticking out above the shoulders.
const TORSO_TOP_INSET_H: f32 = 0.045;
const TORSO_BOTTOM_INSET_H: f32 = 0.06;
/// Pelvis: hip breadth ≈ 0.19 H.
const PELVIS_RADIUS_H: f32 = 0.055;
/// Pelvis axis raised above the hip joints (the iliac crest is above them).
const PELVIS_LIFT_H: f32 = 0.02;
const UPPER_ARM_RADIUS_H: f32 = 0.027;
const FOREARM_RADIUS_H: f32 = 0.022;
const HAND_RADIUS_H: f32 = 0.02;
const THIGH_RADIUS_H: f32 = 0.042;
const SHIN_RADIUS_H: f32 = 0.03;
const FOOT_RADIUS_H: f32 = 0.024;
/// Head capsule axis ends relative to the head centre along the head's up
/// direction, chosen so the capsule spans chin (−0.06 H) to vertex (+0.07 H).
const HEAD_AXIS_BELOW_CENTRE_H: f32 = 0.012;

/// Radius of the foot capsules (also used to put the soles on the floor).
pub fn foot_radius_cm(subject_height_cm: f32) -> f32 {
    FOOT_RADIUS_H * subject_height_cm
}

/// The capsules of one pose. Order matters only for equal depths.
pub fn body_parts(
    points: &BodyPoints,
    subject_height_cm: f32,
    sleeves: Sleeves,
    look: &Look,
) -> Vec<Part> {
    let h = subject_height_cm;
    let j = |joint: Joint| points.joint(joint);
    let part = |a: Vec3, b: Vec3, radius_h: f32, material: Material| Part {
        capsule: Capsule {
            a,
            b,
            radius_cm: radius_h * h,
        },
        material,
    };
    let hips = j(Joint::Hips);
    let neck = j(Joint::Neck);
    let trunk_up = (neck - hips).normalize_or(Vec3::Y);
    let mut parts = Vec::with_capacity(18);

    // Head and neck.
    let head = j(Joint::Head);
    let head_up = (points.head_top - head).normalize_or(trunk_up);
    let head_radius = HEAD_RADIUS_H * h;
    let head_axis_top = points.head_top - head_up * head_radius;
    let head_axis_bottom = head - head_up * (HEAD_AXIS_BELOW_CENTRE_H * h);
    let left = j(Joint::LeftUpperArm) - j(Joint::RightUpperArm);
    let forward = left.cross(head_up).normalize_or(Vec3::Z);
    parts.push(part(
        head_axis_bottom,
        head_axis_top,
        HEAD_RADIUS_H,
        Material::Head {
            up: head_up,
            forward,
            face: look.face.then_some(FaceMarks {
                centre: head,
                stature_cm: h,
            }),
        },
    ));
    parts.push(part(neck, head, NECK_RADIUS_H, Material::Skin));

    // Torso halves and pelvis.
    let hip_joints = [j(Joint::LeftUpperLeg), j(Joint::RightUpperLeg)];
    let shoulders = [j(Joint::LeftUpperArm), j(Joint::RightUpperArm)];
    let body_left = left.normalize_or(Vec3::X);
    let body_forward = body_left.cross(trunk_up).normalize_or(Vec3::Z);
    let shirt = (look.texture != Texture::Plain).then_some(Garment {
        texture: look.texture,
        origin: hips,
        up: trunk_up,
        left: body_left,
        forward: body_forward,
        logo_along_cm: Some(LOGO_ALONG_TRUNK * neck.distance(hips)),
        stature_cm: h,
    });
    let trunk_upper = Material::Upper(shirt);
    for side in [LEFT, RIGHT] {
        let top =
            neck + (shoulders[side] - neck) * TORSO_TOP_SPREAD - trunk_up * (TORSO_TOP_INSET_H * h);
        let bottom = hips
            + (hip_joints[side] - hips) * TORSO_BOTTOM_SPREAD
            + trunk_up * (TORSO_BOTTOM_INSET_H * h);
        parts.push(part(bottom, top, TORSO_RADIUS_H, trunk_upper));
    }
    // A middle capsule fills the groove between the halves at the front
    // and back.
    parts.push(part(
        hips + trunk_up * (TORSO_BOTTOM_INSET_H * h),
        neck - trunk_up * (TORSO_TOP_INSET_H * h),
        TORSO_RADIUS_H,
        trunk_upper,
    ));
    let lift = trunk_up * (PELVIS_LIFT_H * h);
    parts.push(part(
        hip_joints[LEFT] + lift,
        hip_joints[RIGHT] + lift,
        PELVIS_RADIUS_H,
        Material::Lower,
    ));

    // Arms.
    let elbows = [j(Joint::LeftLowerArm), j(Joint::RightLowerArm)];
    let hand_radius = HAND_RADIUS_H * h;
    for side in [LEFT, RIGHT] {
        // Stripes go round the sleeve from the shoulder; a logo is on the
        // chest only.
        let sleeve = |from: Vec3, to: Vec3| {
            Material::Upper(shirt.map(|g| Garment {
                origin: from,
                up: (to - from).normalize_or(Vec3::NEG_Y),
                logo_along_cm: None,
                ..g
            }))
        };
        let upper_sleeve = sleeve(shoulders[side], elbows[side]);
        let (upper_arm_material, forearm_material) = match sleeves {
            Sleeves::Long => (upper_sleeve, sleeve(elbows[side], points.wrists[side])),
            Sleeves::Short => (upper_sleeve, Material::Skin),
            Sleeves::None => (Material::Skin, Material::Skin),
        };
        parts.push(part(
            shoulders[side],
            elbows[side],
            UPPER_ARM_RADIUS_H,
            upper_arm_material,
        ));
        parts.push(part(
            elbows[side],
            points.wrists[side],
            FOREARM_RADIUS_H,
            forearm_material,
        ));
        let wrist = points.wrists[side];
        let hand_dir = (points.hand_tips[side] - wrist).normalize_or(Vec3::NEG_Y);
        let hand_end = points.hand_tips[side] - hand_dir * hand_radius;
        parts.push(part(wrist, hand_end, HAND_RADIUS_H, Material::Skin));
    }

    // Legs.
    let knees = [j(Joint::LeftLowerLeg), j(Joint::RightLowerLeg)];
    let ankles = [j(Joint::LeftFoot), j(Joint::RightFoot)];
    let foot_radius = foot_radius_cm(h);
    for side in [LEFT, RIGHT] {
        parts.push(part(
            hip_joints[side],
            knees[side],
            THIGH_RADIUS_H,
            Material::Lower,
        ));
        parts.push(part(
            knees[side],
            ankles[side],
            SHIN_RADIUS_H,
            Material::Lower,
        ));
        let foot_dir = (points.toe_tips[side] - ankles[side]).normalize_or(Vec3::Z);
        let toe_end = points.toe_tips[side] - foot_dir * foot_radius;
        parts.push(part(ankles[side], toe_end, FOOT_RADIUS_H, Material::Shoes));
    }
    parts
}
