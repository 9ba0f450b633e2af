//! Depth of the limb points (the seed paper's step 2e): a bone of length l whose
//! image is d long has a depth difference sqrt(l² − d²) between its ends
//! (orthographic projection), clamped to 0 when d > l. The seed leaves the
//! sign open; the rules here pick it.

use glam::{Quat, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::ik::LimbRest;
use crate::skeleton::Joint;

/// How the sign of each limb bone's depth difference is chosen. Depth grows
/// toward the camera (+Z: the subject faces the camera).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthSignRule {
    /// Every point at depth 0 (the limbs stay in the image plane).
    Zero,
    /// Every bone's child end toward the camera.
    TowardCamera,
    /// The sign of the supplied depth evidence ([`super::SolveInput::depth_evidence`]);
    /// a bone without evidence goes toward the camera. With the true signs
    /// as evidence this is the seed rule's best case (calibration).
    Evidence,
    /// Per limb, the most plausible of the four sign pairs under temporal
    /// continuity, the bending limit of elbows and knees, a weak prior for
    /// limbs in front of the body, and the evidence when supplied
    /// ([`SignCosts`]).
    Plausible,
}

/// How [`DepthSignRule::Plausible`] finds the depths it chooses signs for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthModel {
    /// The seed's rule as written: each bone's depth difference from its
    /// own image length, sqrt(l² − d²), and only the signs chosen.
    PerBone,
    /// The whole limb at once: the end joint's depth from the root–end
    /// image distance against the sum of both bone lengths, and the middle
    /// joint on the circle those lengths allow, as near its tracked image
    /// as [`SignCosts::middle_fit`] weighs against the other costs. A
    /// tracked knee or elbow that slides along a straight limb (the
    /// segmentation shows no joint inside a trouser leg or a sleeve) then
    /// no longer reads as depth: per bone, a thigh 7 % short and a shin
    /// 4 % long are 37 % of the thigh's length out of the image plane.
    Limb,
}

/// Weights of the [`DepthSignRule::Plausible`] cost; each term is
/// dimensionless (lengths divided by the limb length).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SignCosts {
    /// Squared distance of each bone's depth difference from its
    /// constant-velocity prediction, divided by the squared limb length.
    pub continuity: f32,
    /// Fraction of the previous depth velocity carried into the prediction
    /// (0: constant position, 1: constant velocity).
    pub velocity_carry: f32,
    /// Arms: how far the elbow sits on the unnatural side of its swivel
    /// circle (pointing forward), over the upper-arm length.
    pub bend_limit_arms: f32,
    /// Legs: how far the knee sits on the unnatural side of its swivel
    /// circle (pointing backward), over the thigh length.
    pub bend_limit_legs: f32,
    /// Arms: reward for depth toward the camera (bone depth over limb
    /// length): shoulders flex forward far more than backward and elbows
    /// bring the hand forward, so an arm leaving the image plane goes
    /// forward more often.
    pub front_prior_arms: f32,
    /// Legs: the same reward (hips flex forward 120°, extend 20–30°).
    pub front_prior_legs: f32,
    /// Weight of the supplied evidence (−sign × evidence).
    pub evidence: f32,
    /// [`DepthModel::Limb`]: squared image distance of the middle joint
    /// from its tracked point, divided by the squared limb length.
    pub middle_fit: f32,
}

impl Default for SignCosts {
    /// Weights chosen by the sweep `solve::sweep_sign_costs` of
    /// `tests/it/solve.rs` on the true 2D points of the shared real clips
    /// (8 arm and 10 whole-body motions).
    fn default() -> SignCosts {
        SignCosts {
            continuity: 0.5,
            velocity_carry: 0.8,
            bend_limit_arms: 6.0,
            bend_limit_legs: 10.0,
            front_prior_arms: 0.2,
            front_prior_legs: 0.02,
            evidence: 0.5,
            middle_fit: 3000.0,
        }
    }
}

/// Depth history of one limb: bone depth differences (cm) at the last two
/// frames, `[upper, lower]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LimbDepthState {
    previous_cm: [f32; 2],
    velocity_cm: [f32; 2],
}

/// A bone whose depth magnitude is below this fraction of its length lies
/// (nearly) in the image plane, where the magnitude carries no sign
/// information and a bone-length or noise error clamps it to 0 for several
/// frames: its depth velocity from before is kept through such frames, so
/// that a bone swinging through the plane (a thigh in walking) keeps its
/// direction. 5 % of a 40 cm bone is 2 cm, a 3° tilt.
const IN_PLANE_FRACTION: f32 = 0.05;

/// Per-frame decay of the kept depth velocity while a bone stays in the
/// image plane, so that a bone resting in the plane (arms hanging) forgets
/// its last motion in about a second at 30 fps. 0.9, 0.7 and 0.5 measure
/// within 0.05 cm of each other on the real clips; no decay costs 0.15 cm
/// on noisy arm motions.
const IN_PLANE_VELOCITY_DECAY: f32 = 0.9;

impl LimbDepthState {
    /// Records the depths chosen for this frame for bones of `lengths_cm`.
    pub fn push(&mut self, depths_cm: [f32; 2], lengths_cm: [f32; 2]) {
        for i in 0..2 {
            let in_plane = depths_cm[i].abs() < IN_PLANE_FRACTION * lengths_cm[i]
                && self.previous_cm[i].abs() < IN_PLANE_FRACTION * lengths_cm[i];
            if in_plane {
                self.velocity_cm[i] *= IN_PLANE_VELOCITY_DECAY;
            } else {
                self.velocity_cm[i] = depths_cm[i] - self.previous_cm[i];
            }
            self.previous_cm[i] = depths_cm[i];
        }
    }

    /// Predicted bone depths for the next frame (0 before any frame: the
    /// initial pose is assumed to lie in the image plane).
    fn predict(&self, velocity_carry: f32) -> [f32; 2] {
        [0, 1].map(|i| self.previous_cm[i] + velocity_carry * self.velocity_cm[i])
    }
}

/// Unsigned depth difference of a bone of `length_cm` whose image spans
/// `image_length_cm` (both in cm at the subject's scale).
pub fn depth_magnitude_cm(length_cm: f32, image_length_cm: f32) -> f32 {
    (length_cm * length_cm - image_length_cm * image_length_cm)
        .max(0.0)
        .sqrt()
}

/// One limb's image points in the frontal plane (X right, Y up, cm) and its
/// context for choosing depth signs.
#[derive(Debug, Clone, Copy)]
pub struct LimbImage<'a> {
    /// Rest geometry (bone lengths, swivel-zero direction).
    pub rest: &'a LimbRest,
    /// The limb is an arm (else a leg).
    pub is_arm: bool,
    /// [`super::SolveConfig::limb_deadband`].
    pub deadband: f32,
    /// [`super::SolveConfig::depth_model_arms`] or
    /// [`super::SolveConfig::depth_model_legs`].
    pub model: DepthModel,
    /// World rotation of the limb root's parent (Chest, Hips).
    pub parent_world: Quat,
    /// Root, middle and end points, cm.
    pub points_cm: [Vec2; 3],
    /// Evidence that the middle and end joints are nearer the camera than
    /// their parents, in [−1, 1].
    pub evidence: [Option<f32>; 2],
    /// Evidence that the lower bone's middle (mid-forearm, mid-shin) is
    /// nearer the camera than the limb's root, in [−1, 1]
    /// ([`super::thickness::ThicknessCue`]).
    pub lower_middle_forward: Option<f32>,
    /// [`super::SolveConfig::depth_sign_margin_arms`] or `_legs`: the
    /// sign-cost margin at which a limb's chosen depth counts in full (0:
    /// always in full).
    pub sign_margin_full: f32,
}

/// Radius of the face around the Head point, as a fraction of the
/// Neck–Head distance: the Head joint sits near the middle of the head,
/// and the face reaches about as far out as the neck is below it.
const FACE_RADIUS_OF_NECK: f32 = 0.8;

/// Whether `hand`'s image point lies over the trunk (the quadrilateral of
/// the shoulder and hip joints) or the face (a disc about the Head point),
/// image coordinates.
pub fn over_body(points: &[Vec2; crate::skeleton::JOINT_COUNT], hand: Joint) -> bool {
    let at = |j: Joint| points[j.index()];
    let p = at(hand);
    let head = at(Joint::Head);
    if p.distance(head) <= FACE_RADIUS_OF_NECK * head.distance(at(Joint::Neck)) {
        return true;
    }
    let quad = [
        at(Joint::LeftUpperArm),
        at(Joint::LeftUpperLeg),
        at(Joint::RightUpperLeg),
        at(Joint::RightUpperArm),
    ];
    // Inside a convex polygon: on the same side of every edge.
    let sides = (0..4).map(|i| {
        let (a, b) = (quad[i], quad[(i + 1) % 4]);
        (b - a).perp_dot(p - a)
    });
    let (mut pos, mut neg) = (false, false);
    for side in sides {
        pos |= side > 0.0;
        neg |= side < 0.0;
    }
    !(pos && neg)
}

/// Depth of a lower bone's middle, as a fraction of the limb's length, at
/// which [`LimbImage::lower_middle_forward`] counts in full.
const LOWER_MIDDLE_FULL_OF_LIMB: f32 = 0.1;

/// The depths chosen for one limb.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimbDepths {
    /// Signed bone depth differences `[middle − root, end − middle]`, cm.
    pub depths_cm: [f32; 2],
    /// The middle joint in the frontal plane (X right, Y up, cm): the
    /// tracked point, or where [`DepthModel::Limb`] put it.
    pub middle_cm: Vec2,
}

/// The depths of one limb under `rule`; updates `state`.
pub fn limb_depths(
    rule: DepthSignRule,
    costs: &SignCosts,
    limb: &LimbImage<'_>,
    state: &mut LimbDepthState,
) -> LimbDepths {
    let (upper_cm, lower_cm) = limb.rest.lengths_cm();
    let [root, middle, end] = limb.points_cm;
    let magnitudes = [
        depth_magnitude_cm(limb.deadband * upper_cm, middle.distance(root)),
        depth_magnitude_cm(limb.deadband * lower_cm, end.distance(middle)),
    ];
    let toward = |i: usize| limb.evidence[i].map_or(1.0, |e| if e < 0.0 { -1.0 } else { 1.0 });
    let mut middle_cm = middle;
    let depths = match rule {
        DepthSignRule::Zero => [0.0; 2],
        DepthSignRule::TowardCamera => magnitudes,
        DepthSignRule::Evidence => [magnitudes[0] * toward(0), magnitudes[1] * toward(1)],
        DepthSignRule::Plausible => {
            let (depths, margins) = match limb.model {
                DepthModel::PerBone => most_plausible(costs, limb, magnitudes, state),
                DepthModel::Limb => match most_plausible_limb(costs, limb, state) {
                    Some((middle_from_root, end_z_cm, margin)) => {
                        middle_cm = root + middle_from_root.truncate();
                        (
                            [middle_from_root.z, end_z_cm - middle_from_root.z],
                            [margin; 2],
                        )
                    }
                    // The end on the root: no axis to build the circle on.
                    None => most_plausible(costs, limb, magnitudes, state),
                },
            };
            // The history keeps the chosen branch in full, so that the
            // continuity cost follows it; only what is drawn is shrunk.
            state.push(depths, [upper_cm, lower_cm]);
            let confidence = margins.map(|m| sign_confidence(m, limb.sign_margin_full));
            return LimbDepths {
                depths_cm: [depths[0] * confidence[0], depths[1] * confidence[1]],
                middle_cm,
            };
        }
    };
    state.push(depths, [upper_cm, lower_cm]);
    LimbDepths {
        depths_cm: depths,
        middle_cm,
    }
}

/// How sure the sign choice is, in [0, 1]: the cost margin of the chosen
/// sign over the best candidate with the other sign, against the margin
/// `full` at which the depth counts in full. A sign chosen by a hair is
/// as likely wrong as right, and a wrong sign costs twice the depth in
/// error where depth 0 costs it once: an unsure limb is drawn nearer the
/// image plane. `full` 0: always 1.
pub fn sign_confidence(margin: f32, full: f32) -> f32 {
    if full <= 0.0 {
        1.0
    } else {
        (margin / full).clamp(0.0, 1.0)
    }
}

/// The four sign pairs of a limb.
const SIGN_PAIRS: [[f32; 2]; 4] = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]];

/// The least-cost pair of bone depths, and per bone the cost margin of
/// its sign: how much more the best pair with that bone's other sign
/// costs (infinite for a bone in the image plane, whose sign is moot).
fn most_plausible(
    costs: &SignCosts,
    limb: &LimbImage<'_>,
    magnitudes: [f32; 2],
    state: &LimbDepthState,
) -> ([f32; 2], [f32; 2]) {
    let predicted = state.predict(costs.velocity_carry);
    let pair_costs = SIGN_PAIRS.map(|signs| {
        let depths = [signs[0] * magnitudes[0], signs[1] * magnitudes[1]];
        (sign_pair_cost(costs, limb, depths, predicted), depths)
    });
    let best = (0..SIGN_PAIRS.len())
        .min_by(|&a, &b| pair_costs[a].0.total_cmp(&pair_costs[b].0))
        .unwrap_or(0);
    let margins = [0, 1].map(|bone| {
        if magnitudes[bone] == 0.0 {
            return f32::INFINITY;
        }
        let other = (0..SIGN_PAIRS.len())
            .filter(|&k| SIGN_PAIRS[k][bone] != SIGN_PAIRS[best][bone])
            .map(|k| pair_costs[k].0)
            .fold(f32::INFINITY, f32::min);
        other - pair_costs[best].0
    });
    (pair_costs[best].1, margins)
}

/// Cost of one candidate pair of bone depths (lower is more plausible),
/// with the tracked middle point.
fn sign_pair_cost(
    costs: &SignCosts,
    limb: &LimbImage<'_>,
    depths_cm: [f32; 2],
    predicted_cm: [f32; 2],
) -> f32 {
    let [root, middle, end] = limb.points_cm;
    let middle_from_root = (middle - root).extend(depths_cm[0]);
    let end_from_root = (end - root).extend(depths_cm[0] + depths_cm[1]);
    candidate_cost(costs, limb, middle_from_root, end_from_root, predicted_cm)
}

/// Cost of one candidate limb: middle and end joints relative to the root
/// (X right, Y up, Z toward the camera, cm). The middle joint's image
/// distance from its tracked point is not part of it.
fn candidate_cost(
    costs: &SignCosts,
    limb: &LimbImage<'_>,
    middle_from_root: Vec3,
    end_from_root: Vec3,
    predicted_cm: [f32; 2],
) -> f32 {
    let (upper_cm, lower_cm) = limb.rest.lengths_cm();
    let limb_cm = upper_cm + lower_cm;
    let depths_cm = [middle_from_root.z, end_from_root.z - middle_from_root.z];

    let continuity = ((depths_cm[0] - predicted_cm[0]).powi(2)
        + (depths_cm[1] - predicted_cm[1]).powi(2))
        / (limb_cm * limb_cm);

    let to_parent = limb.parent_world.inverse();
    let middle_local = to_parent * middle_from_root;
    let end_local = to_parent * end_from_root;
    let axis = end_local.normalize_or(Vec3::ZERO);
    let bend_limit = if axis == Vec3::ZERO {
        0.0
    } else {
        let perpendicular = middle_local - middle_local.dot(axis) * axis;
        let natural = limb.rest.swivel_zero_direction(axis);
        let wrong_side = (-perpendicular.dot(natural)).max(0.0) / upper_cm;
        if limb.is_arm {
            // An elbow's natural side is clear only for an arm below the
            // shoulder (it points back); a raised arm's elbow points out,
            // back or forward depending on the humeral rotation.
            wrong_side * (-axis.y).max(0.0)
        } else {
            wrong_side
        }
    };

    let front = -end_from_root.z / limb_cm;

    let mut evidence: f32 = (0..2)
        .filter_map(|i| limb.evidence[i].map(|e| -depths_cm[i].signum() * e.clamp(-1.0, 1.0)))
        .sum();
    if let Some(e) = limb.lower_middle_forward {
        // Soft sign of the lower bone's middle depth: full beyond a tenth
        // of the limb, so that candidates near the image plane differ
        // little (the width there says little).
        let z = 0.5 * (middle_from_root.z + end_from_root.z);
        evidence -=
            e.clamp(-1.0, 1.0) * (z / (LOWER_MIDDLE_FULL_OF_LIMB * limb_cm)).clamp(-1.0, 1.0);
    }

    let (bend_weight, front_weight) = if limb.is_arm {
        (costs.bend_limit_arms, costs.front_prior_arms)
    } else {
        (costs.bend_limit_legs, costs.front_prior_legs)
    };
    costs.continuity * continuity
        + bend_weight * bend_limit
        + front_weight * front
        + costs.evidence * evidence
}

/// Samples of the end joint's depth over its possible range (odd: depth 0
/// is one) and of the middle joint's angle on its circle in the first,
/// coarse search of [`DepthModel::Limb`]: 17 × 24 candidates place the
/// end within 1/16 of its depth range and the middle within 15°, which the
/// refinement then narrows 2⁻⁶ further; coarser grids miss the narrow
/// minimum of a bent limb seen from the side.
const LIMB_END_DEPTH_SAMPLES: usize = 17;
const LIMB_SWIVEL_SAMPLES: usize = 24;
/// Halvings of the steps in the refinement after the coarse search.
const LIMB_REFINE_HALVINGS: usize = 6;
/// Below this root–end distance (cm) the limb has no axis (a hand on its
/// shoulder seen end-on); the per-bone rule takes over.
const LIMB_MIN_AXIS_CM: f32 = 1e-3;

/// [`DepthModel::Limb`]: the middle joint (relative to the root) and the
/// end joint's depth, cm, of the least-cost limb, and the cost margin of
/// the end's depth sign (how much more the best coarse candidate on the
/// other side of the image plane costs; infinite when the limb cannot
/// leave the plane); `None` without an axis.
fn most_plausible_limb(
    costs: &SignCosts,
    limb: &LimbImage<'_>,
    state: &LimbDepthState,
) -> Option<(Vec3, f32, f32)> {
    let (upper_cm, lower_cm) = limb.rest.lengths_cm();
    let limb_cm = upper_cm + lower_cm;
    let [root, middle, end] = limb.points_cm;
    let end_in_plane = end - root;
    let middle_in_plane = middle - root;
    let max_end_z_cm = depth_magnitude_cm(limb.deadband * limb_cm, end_in_plane.length());
    let predicted = state.predict(costs.velocity_carry);
    let cost = |end_z_cm: f32, swivel_rad: f32| -> Option<(f32, Vec3)> {
        let end_from_root = end_in_plane.extend(end_z_cm);
        let middle_from_root = middle_on_circle(upper_cm, lower_cm, end_from_root, swivel_rad)?;
        let miss = middle_from_root
            .truncate()
            .distance_squared(middle_in_plane)
            / (limb_cm * limb_cm);
        let total = costs.middle_fit * miss
            + candidate_cost(costs, limb, middle_from_root, end_from_root, predicted);
        Some((total, middle_from_root))
    };
    let z_step = 2.0 * max_end_z_cm / (LIMB_END_DEPTH_SAMPLES - 1) as f32;
    let swivel_step = std::f32::consts::TAU / LIMB_SWIVEL_SAMPLES as f32;
    // (cost, end depth, swivel, middle joint) of the best candidate.
    let mut best: Option<(f32, f32, f32, Vec3)> = None;
    let consider = |z: f32, swivel: f32, best: &mut Option<(f32, f32, f32, Vec3)>| {
        if let Some((c, middle)) = cost(z, swivel) {
            if best.is_none_or(|b| c < b.0) {
                *best = Some((c, z, swivel, middle));
            }
        }
    };
    // The best coarse cost with the end behind and in front of the plane.
    let mut side_best = [f32::INFINITY; 2];
    for i in 0..LIMB_END_DEPTH_SAMPLES {
        let z = -max_end_z_cm + i as f32 * z_step;
        for j in 0..LIMB_SWIVEL_SAMPLES {
            let swivel = j as f32 * swivel_step;
            if let Some((c, middle)) = cost(z, swivel) {
                if z != 0.0 {
                    let side = &mut side_best[usize::from(z > 0.0)];
                    *side = side.min(c);
                }
                if best.is_none_or(|b| c < b.0) {
                    best = Some((c, z, swivel, middle));
                }
            }
        }
        if max_end_z_cm == 0.0 {
            break;
        }
    }
    let (mut dz, mut ds) = (z_step / 2.0, swivel_step / 2.0);
    for _ in 0..LIMB_REFINE_HALVINGS {
        // The four trials of a round step from where the round started.
        let (_, z, swivel, _) = best?;
        for (tz, ts) in [
            (z + dz, swivel),
            (z - dz, swivel),
            (z, swivel + ds),
            (z, swivel - ds),
        ] {
            if tz.abs() <= max_end_z_cm {
                consider(tz, ts, &mut best);
            }
        }
        dz /= 2.0;
        ds /= 2.0;
    }
    best.map(|(c, z, _, middle_from_root)| {
        let margin = if max_end_z_cm == 0.0 || z == 0.0 {
            f32::INFINITY
        } else {
            side_best[usize::from(z <= 0.0)] - c
        };
        (middle_from_root, z, margin)
    })
}

/// The middle joint of a limb with bones `upper_cm` and `lower_cm` whose
/// end is at `end_from_root`, at angle `swivel_rad` on its circle about the
/// root–end axis (0: the side toward the camera, then toward
/// axis × that side); the circle shrinks to a point on the axis when the
/// end is out of reach. `None` when the end is on the root.
fn middle_on_circle(
    upper_cm: f32,
    lower_cm: f32,
    end_from_root: Vec3,
    swivel_rad: f32,
) -> Option<Vec3> {
    let reach_cm = end_from_root.length();
    if reach_cm < LIMB_MIN_AXIS_CM {
        return None;
    }
    let axis = end_from_root / reach_cm;
    let along_cm = ((upper_cm * upper_cm - lower_cm * lower_cm + reach_cm * reach_cm)
        / (2.0 * reach_cm))
        .clamp(-upper_cm, upper_cm);
    let radius_cm = (upper_cm * upper_cm - along_cm * along_cm).max(0.0).sqrt();
    let toward_camera = Vec3::Z - Vec3::Z.dot(axis) * axis;
    let u = toward_camera
        .try_normalize()
        .unwrap_or_else(|| (Vec3::X - Vec3::X.dot(axis) * axis).normalize_or(Vec3::Y));
    let v = axis.cross(u);
    let (sin, cos) = swivel_rad.sin_cos();
    Some(along_cm * axis + radius_cm * (cos * u + sin * v))
}

#[cfg(test)]
mod tests {

    use super::super::ik::Limb;
    use super::*;

    /// A leg's image (set `is_arm` for an arm) without evidence.
    fn limb_image(rest: &LimbRest, points_cm: [Vec2; 3], model: DepthModel) -> LimbImage<'_> {
        LimbImage {
            rest,
            is_arm: false,
            deadband: 1.0,
            model,
            parent_world: Quat::IDENTITY,
            points_cm,
            evidence: [None; 2],
            lower_middle_forward: None,
            sign_margin_full: 0.0,
        }
    }

    /// The left arm held straight out to the side, its image 70 % of its
    /// length: its rest and its shoulder, elbow and hand in the image (cm).
    fn arm_out_at_70_percent() -> (LimbRest, [Vec2; 3]) {
        let skeleton = crate::skeleton::synthetic_skeleton().expect("skeleton");
        let rest = Limb::LeftArm.rest(&skeleton);
        let (upper_cm, lower_cm) = rest.lengths_cm();
        let shoulder = Vec2::new(20.0, 140.0);
        let elbow = shoulder + Vec2::new(0.7 * upper_cm, 0.0);
        let hand = elbow + Vec2::new(0.7 * lower_cm, 0.0);
        (rest, [shoulder, elbow, hand])
    }

    #[test]
    fn sign_confidence_grows_with_the_margin_and_is_full_when_off() {
        assert_eq!(sign_confidence(0.0, 0.0), 1.0);
        assert_eq!(sign_confidence(0.05, 0.2), 0.25);
        assert_eq!(sign_confidence(0.5, 0.2), 1.0);
        assert_eq!(sign_confidence(f32::INFINITY, 0.2), 1.0);
    }

    #[test]
    fn an_unsure_sign_draws_the_limb_nearer_the_image_plane() {
        // An arm straight out and shortened to 0.7 of its length, no
        // history, no evidence: only the weak front prior tells the signs
        // apart, so the margin is small. With a full margin far above it
        // the depth shrinks; the sign stays.
        let (rest, [shoulder, elbow, hand]) = arm_out_at_70_percent();
        let (upper_cm, _) = rest.lengths_cm();
        let depth_of = |full: f32| {
            let image = LimbImage {
                is_arm: true,
                sign_margin_full: full,
                ..limb_image(&rest, [shoulder, elbow, hand], DepthModel::PerBone)
            };
            let mut state = LimbDepthState::default();
            limb_depths(
                DepthSignRule::Plausible,
                &SignCosts::default(),
                &image,
                &mut state,
            )
            .depths_cm
        };
        let full = depth_of(0.0);
        let unsure = depth_of(100.0);
        assert!(full[0].abs() > 0.5 * upper_cm, "{full:?}");
        assert!(
            unsure[0].abs() < 0.1 * full[0].abs(),
            "{unsure:?} against {full:?}"
        );
        assert!(unsure[0] * full[0] >= 0.0);
    }

    #[test]
    fn a_hand_over_the_trunk_or_the_face_is_over_the_body() {
        use crate::skeleton::JOINT_COUNT;
        // An upright figure, image coordinates (y down), shoulders at
        // x 290 and 350, hips at 303 and 337, head at (320, 103).
        let mut p = [Vec2::ZERO; JOINT_COUNT];
        let mut set = |j: Joint, x: f32, y: f32| p[j.index()] = Vec2::new(x, y);
        set(Joint::Head, 320.0, 103.0);
        set(Joint::Neck, 320.0, 135.0);
        set(Joint::LeftUpperArm, 350.0, 142.0);
        set(Joint::RightUpperArm, 290.0, 142.0);
        set(Joint::LeftUpperLeg, 337.0, 247.0);
        set(Joint::RightUpperLeg, 303.0, 247.0);
        let hand_at = |x: f32, y: f32| {
            let mut q = p;
            q[Joint::LeftHand.index()] = Vec2::new(x, y);
            over_body(&q, Joint::LeftHand)
        };
        assert!(hand_at(320.0, 190.0), "on the chest");
        assert!(hand_at(330.0, 100.0), "on the face");
        assert!(!hand_at(360.0, 250.0), "hanging at the side");
        assert!(!hand_at(350.0, 40.0), "raised above the head");
        assert!(!hand_at(450.0, 142.0), "held out sideways");
    }

    #[test]
    fn the_middle_on_its_circle_keeps_both_bone_lengths() {
        let end = Vec3::new(10.0, -60.0, 20.0);
        for k in 0..12 {
            let swivel = k as f32 * 0.5;
            let middle = middle_on_circle(45.0, 42.0, end, swivel).expect("an axis");
            assert!((middle.length() - 45.0).abs() < 1e-3, "{middle}");
            assert!((middle.distance(end) - 42.0).abs() < 1e-3, "{middle}");
        }
        // Out of reach: the middle on the axis, at the upper length.
        let far = Vec3::new(0.0, -100.0, 0.0);
        let middle = middle_on_circle(45.0, 42.0, far, 1.0).expect("an axis");
        assert!(
            middle.distance(Vec3::new(0.0, -45.0, 0.0)) < 1e-3,
            "{middle}"
        );
        assert!(middle_on_circle(45.0, 42.0, Vec3::ZERO, 0.0).is_none());
    }

    /// A straight leg in the image plane whose knee was tracked 7 % of the
    /// thigh too high: per bone the thigh reads as 37 % of its length out of
    /// the plane; the whole-limb model keeps the leg in the plane.
    #[test]
    fn a_knee_sliding_along_a_straight_leg_is_not_depth() {
        let skeleton = crate::skeleton::synthetic_skeleton().expect("skeleton");
        let rest = Limb::LeftLeg.rest(&skeleton);
        let (thigh_cm, shin_cm) = rest.lengths_cm();
        let hip = Vec2::new(10.0, 90.0);
        let knee = hip - Vec2::new(0.0, 0.93 * thigh_cm);
        let foot = hip - Vec2::new(0.0, thigh_cm + shin_cm);
        let costs = SignCosts::default();
        let depths = |model| {
            let mut state = LimbDepthState::default();
            let image = limb_image(&rest, [hip, knee, foot], model);
            limb_depths(DepthSignRule::Plausible, &costs, &image, &mut state)
        };
        let per_bone = depths(DepthModel::PerBone);
        assert!(per_bone.depths_cm[0].abs() > 0.3 * thigh_cm, "{per_bone:?}");
        let limb = depths(DepthModel::Limb);
        assert!(limb.depths_cm[0].abs() < 0.02 * thigh_cm, "{limb:?}");
        assert!(limb.depths_cm[1].abs() < 0.02 * shin_cm, "{limb:?}");
        // Its knee is back on the leg, at the thigh's length from the hip.
        assert!(
            (limb.middle_cm.distance(hip) - thigh_cm).abs() < 0.02 * thigh_cm,
            "{limb:?}"
        );
    }

    /// A thigh raised toward the camera (image exactly consistent with the
    /// bone lengths): the whole-limb model finds the same knee and foot
    /// depths as the per-bone rule, with the knee where it was tracked.
    #[test]
    fn a_consistent_bent_leg_keeps_its_depths() {
        let skeleton = crate::skeleton::synthetic_skeleton().expect("skeleton");
        let rest = Limb::LeftLeg.rest(&skeleton);
        let (thigh_cm, shin_cm) = rest.lengths_cm();
        let hip = Vec2::new(10.0, 90.0);
        // Thigh 40° toward the camera, shin hanging straight down.
        let tilt = 40f32.to_radians();
        let knee = hip - Vec2::new(0.0, thigh_cm * tilt.cos());
        let foot = knee - Vec2::new(0.0, shin_cm);
        let costs = SignCosts::default();
        let mut state = LimbDepthState::default();
        let image = limb_image(&rest, [hip, knee, foot], DepthModel::Limb);
        let limb = limb_depths(DepthSignRule::Plausible, &costs, &image, &mut state);
        let want = thigh_cm * tilt.sin();
        assert!(
            (limb.depths_cm[0].abs() - want).abs() < 0.03 * thigh_cm,
            "{limb:?}, want ±{want}"
        );
        assert!(limb.depths_cm[1].abs() < 0.05 * shin_cm, "{limb:?}");
        assert!(limb.middle_cm.distance(knee) < 0.02 * thigh_cm, "{limb:?}");
    }

    /// A straight arm held out to the side, its image 70 % of its length
    /// (a trunk twisted 45°): the width of its forearm decides whether the
    /// forearm's middle is in front of the shoulder or behind it (the
    /// front prior alone puts it in front).
    #[test]
    fn a_wide_forearm_is_in_front_a_narrow_one_behind() {
        let (rest, [shoulder, elbow, hand]) = arm_out_at_70_percent();
        let (upper_cm, _) = rest.lengths_cm();
        let costs = SignCosts::default();
        let forearm_middle_cm = |forward: Option<f32>| {
            let image = LimbImage {
                is_arm: true,
                lower_middle_forward: forward,
                ..limb_image(&rest, [shoulder, elbow, hand], DepthModel::PerBone)
            };
            let mut state = LimbDepthState::default();
            let d = limb_depths(DepthSignRule::Plausible, &costs, &image, &mut state).depths_cm;
            d[0] + 0.5 * d[1]
        };
        let quarter = 0.25 * upper_cm;
        assert!(forearm_middle_cm(None) > quarter);
        assert!(forearm_middle_cm(Some(1.0)) > quarter);
        assert!(forearm_middle_cm(Some(-1.0)) < -quarter);
    }
}
