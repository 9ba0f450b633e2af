//! The fit tracker's body model: the part table (capsules and discs
//! along the bones, each with a typical radius and class), its
//! measurement on the initial frame, and its drawing at a pose.

use glam::Vec2;

use super::torso::TorsoPose;
use super::FitTracker;
use crate::image::ImageGray8;
use crate::segment::{PartClass, Segmentation};
use crate::skeleton::{Joint, JOINT_COUNT};
use crate::track::geometry;
use crate::track::raster::Shape;

/// How a part is drawn from its two joints `a`, `b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PartKind {
    /// A capsule from `a` to `b`.
    Bone,
    /// A disc at `a`.
    Disc,
    /// Elbow `a` to the wrist, half a hand short of the hand point `b`.
    Forearm,
    /// The hand about its centre `b`, along the forearm `a`→`b`.
    Hand,
    /// The shoe below the ankle `b`, along the shin `a`→`b`.
    Foot,
}

/// A model part: its joints, how it is drawn, whether it is part of the
/// torso (narrows with the torso's width), its typical radius as a
/// fraction of body height and its default class. Drawn from back to
/// front: torso, legs, head, arms. Radii follow Drillis and Contini's
/// proportions as used by the segmentation stage (torso 0.2 H wide, upper
/// arm 0.054 H, thigh 0.084 H, shin 0.06 H, head radius 0.048 H, hand
/// 0.04 H, foot 0.05 H thick).
pub(super) struct PartDef {
    pub(super) a: Joint,
    pub(super) b: Joint,
    kind: PartKind,
    torso: bool,
    radius_of_height: f32,
    class: PartClass,
}

const fn part(
    a: Joint,
    b: Joint,
    kind: PartKind,
    torso: bool,
    r: f32,
    class: PartClass,
) -> PartDef {
    PartDef {
        a,
        b,
        kind,
        torso,
        radius_of_height: r,
        class,
    }
}

use Joint as J;
use PartClass as C;
use PartKind as K;
pub(super) const PARTS: [PartDef; 22] = [
    part(J::Hips, J::Spine, K::Bone, true, 0.09, C::Upper),
    part(J::Spine, J::Chest, K::Bone, true, 0.10, C::Upper),
    part(J::Chest, J::Neck, K::Bone, true, 0.10, C::Upper),
    part(
        J::LeftUpperLeg,
        J::RightUpperLeg,
        K::Bone,
        true,
        0.06,
        C::Lower,
    ),
    part(
        J::LeftUpperArm,
        J::RightUpperArm,
        K::Bone,
        true,
        0.04,
        C::Upper,
    ),
    part(J::Hips, J::Hips, K::Disc, true, 0.06, C::Lower),
    part(
        J::LeftUpperArm,
        J::LeftUpperArm,
        K::Disc,
        true,
        0.03,
        C::Upper,
    ),
    part(
        J::RightUpperArm,
        J::RightUpperArm,
        K::Disc,
        true,
        0.03,
        C::Upper,
    ),
    part(
        J::LeftUpperLeg,
        J::LeftLowerLeg,
        K::Bone,
        false,
        0.042,
        C::Lower,
    ),
    part(J::LeftLowerLeg, J::LeftFoot, K::Bone, false, 0.03, C::Lower),
    part(
        J::LeftLowerLeg,
        J::LeftFoot,
        K::Foot,
        false,
        0.025,
        C::Shoes,
    ),
    part(
        J::RightUpperLeg,
        J::RightLowerLeg,
        K::Bone,
        false,
        0.042,
        C::Lower,
    ),
    part(
        J::RightLowerLeg,
        J::RightFoot,
        K::Bone,
        false,
        0.03,
        C::Lower,
    ),
    part(
        J::RightLowerLeg,
        J::RightFoot,
        K::Foot,
        false,
        0.025,
        C::Shoes,
    ),
    part(J::Neck, J::Head, K::Bone, false, 0.025, C::Skin),
    part(J::Head, J::Head, K::Disc, false, 0.048, C::Skin),
    part(
        J::LeftUpperArm,
        J::LeftLowerArm,
        K::Bone,
        false,
        0.027,
        C::Upper,
    ),
    part(
        J::LeftLowerArm,
        J::LeftHand,
        K::Forearm,
        false,
        0.023,
        C::Upper,
    ),
    part(J::LeftLowerArm, J::LeftHand, K::Hand, false, 0.02, C::Skin),
    part(
        J::RightUpperArm,
        J::RightLowerArm,
        K::Bone,
        false,
        0.027,
        C::Upper,
    ),
    part(
        J::RightLowerArm,
        J::RightHand,
        K::Forearm,
        false,
        0.023,
        C::Upper,
    ),
    part(
        J::RightLowerArm,
        J::RightHand,
        K::Hand,
        false,
        0.02,
        C::Skin,
    ),
];
pub(super) const PART_COUNT: usize = PARTS.len();
/// Half the hand's drawn segment (hand centre to fingertip is 0.054 H,
/// Drillis and Contini; minus the capsule's radius 0.02 H).
pub(super) const HAND_HALF_OF_HEIGHT: f32 = 0.034;
/// The shoe's drawn segment below the ankle: ankle height 0.039 H minus
/// the capsule's radius, so that the sole is at the floor.
pub(super) const FOOT_DROP_OF_HEIGHT: f32 = 0.015;
/// A measured radius is kept within this factor of the typical one: the
/// measurement across a limb held against the torso sees the torso too.
const RADIUS_RANGE: (f32, f32) = (0.6, 1.4);

/// The half-width of the silhouette across the bone a–b at its middle.
fn measured_radius(silhouette: &ImageGray8, a: Vec2, b: Vec2, max_px: f32) -> Option<f32> {
    let dir = (b - a).normalize_or_zero();
    if dir == Vec2::ZERO {
        return None;
    }
    let mid = a.lerp(b, 0.5);
    let n = dir.perp();
    // A walk that runs out counts as the whole-pixel steps it took.
    let walk = |s: Vec2| {
        geometry::steps_on_mask(silhouette, mid, s, max_px).unwrap_or(max_px.max(0.0).ceil())
    };
    let w = walk(n) + walk(-n);
    (w > 0.0).then_some(w * 0.5)
}

/// The most frequent person class of the label pixels inside `shape`.
fn majority_class(labels: &ImageGray8, shape: &Shape) -> Option<u8> {
    let [x0, y0, x1, y1] = shape.bbox();
    let mut counts = [0u32; 5];
    let (xa, ya) = (x0.max(0.0) as u32, y0.max(0.0) as u32);
    let (xb, yb) = (
        (x1.max(0.0) as u32).min(labels.width.saturating_sub(1)),
        (y1.max(0.0) as u32).min(labels.height.saturating_sub(1)),
    );
    for y in ya..=yb {
        for x in xa..=xb {
            let q = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let c = labels.get(x, y) as usize;
            if (1..5).contains(&c) && shape.contains(q) {
                counts[c] += 1;
            }
        }
    }
    let (best, n) = counts
        .iter()
        .enumerate()
        .skip(1)
        .max_by_key(|(_, n)| **n)
        .map(|(c, n)| (c as u8, *n))?;
    (n > 0).then_some(best)
}

/// The parts' radii and classes, measured on the initial frame at the
/// initial points `p`: the subject's build and clothes, not the typical
/// proportions, decide how wide a part is drawn and which colour it is.
pub(super) fn measure_parts(
    init_seg: &Segmentation,
    p: &[Vec2; JOINT_COUNT],
    h: f32,
) -> ([f32; PART_COUNT], [u8; PART_COUNT]) {
    let mut radius_px = [0.0; PART_COUNT];
    let mut class = [0u8; PART_COUNT];
    for (i, d) in PARTS.iter().enumerate() {
        let typ = d.radius_of_height * h;
        let measured = if d.kind == PartKind::Bone && d.a != d.b {
            measured_radius(
                &init_seg.silhouette,
                p[d.a.index()],
                p[d.b.index()],
                2.0 * RADIUS_RANGE.1 * typ,
            )
        } else {
            None
        };
        radius_px[i] = measured
            .unwrap_or(typ)
            .clamp(RADIUS_RANGE.0 * typ, RADIUS_RANGE.1 * typ);
    }
    let shapes0 = draw_parts(p, &radius_px, &[0; PART_COUNT], 1.0, h);
    for (i, d) in PARTS.iter().enumerate() {
        class[i] = majority_class(&init_seg.labels, &shapes0[i]).unwrap_or(d.class.code());
    }
    (radius_px, class)
}

impl FitTracker {
    pub(super) fn shapes(
        &self,
        points: &[Vec2; JOINT_COUNT],
        t: &TorsoPose,
    ) -> [Shape; PART_COUNT] {
        draw_parts(
            points,
            &self.radius_px,
            &self.class,
            t.scale_x.min(1.0),
            self.body_height_px,
        )
    }

    /// The `moving` parts' shapes for a pose, the others left empty: a
    /// candidate's cost on a layer reads only its moving parts.
    pub(super) fn moving_shapes(
        &self,
        points: &[Vec2; JOINT_COUNT],
        t: &TorsoPose,
        moving: &[bool; PART_COUNT],
    ) -> [Shape; PART_COUNT] {
        draw_parts_where(
            points,
            &self.radius_px,
            &self.class,
            t.scale_x.min(1.0),
            self.body_height_px,
            moving,
        )
    }
}

/// The parts' shapes for a pose; torso parts narrow by `torso_width`.
fn draw_parts(
    points: &[Vec2; JOINT_COUNT],
    radius_px: &[f32; PART_COUNT],
    class: &[u8; PART_COUNT],
    torso_width: f32,
    body_height_px: f32,
) -> [Shape; PART_COUNT] {
    let all = [true; PART_COUNT];
    draw_parts_where(points, radius_px, class, torso_width, body_height_px, &all)
}

/// The same for the parts with `drawn[i]`; the others are an empty disc
/// at the origin (radius -1: no sample is inside it).
fn draw_parts_where(
    points: &[Vec2; JOINT_COUNT],
    radius_px: &[f32; PART_COUNT],
    class: &[u8; PART_COUNT],
    torso_width: f32,
    body_height_px: f32,
    drawn: &[bool; PART_COUNT],
) -> [Shape; PART_COUNT] {
    std::array::from_fn(|i| {
        if !drawn[i] {
            return Shape {
                a: Vec2::ZERO,
                b: Vec2::ZERO,
                r: -1.0,
                class: class[i],
            };
        }
        let d = &PARTS[i];
        let (pa, pb) = (points[d.a.index()], points[d.b.index()]);
        let along = (pb - pa).normalize_or(Vec2::new(0.0, 1.0));
        let hand = HAND_HALF_OF_HEIGHT * body_height_px;
        let (a, b) = match d.kind {
            PartKind::Bone => (pa, pb),
            PartKind::Disc => (pa, pa),
            PartKind::Forearm => (pa, pb - along * hand),
            PartKind::Hand => (pb - along * hand, pb + along * hand),
            PartKind::Foot => (pb, pb + along * FOOT_DROP_OF_HEIGHT * body_height_px),
        };
        let r = if d.torso {
            radius_px[i] * torso_width
        } else {
            radius_px[i]
        };
        Shape {
            a,
            b,
            r,
            class: class[i],
        }
    })
}
