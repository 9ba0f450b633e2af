//! The joint-by-joint search of the head, arms and legs: a pattern
//! search of one joint within the bone lengths, after jumps to the
//! image cues and to the limb's other bend.

use glam::Vec2;

use super::parts::{FOOT_DROP_OF_HEIGHT, HAND_HALF_OF_HEIGHT, PARTS, PART_COUNT};
use super::search::{
    union, CostMemo, COARSE_LEVELS, COST_TENTHS, LAYER_MARGIN, MAX_MOVES_PER_STEP,
};
use super::torso::TorsoPose;
use super::FitTracker;
use crate::skeleton::{Joint, JOINT_COUNT};
use crate::track::geometry::clamp_to_bones;

/// Bone lengths may exceed the initial ones by this share (the initial
/// clicks and the pixel grid are not exact).
const BONE_SLACK: f32 = 0.05;
/// Pattern-search step sizes for a joint, as fractions of body height:
/// from about a fast hand's per-frame motion (0.06 H) down to 1/400 H.
const JOINT_STEPS_OF_HEIGHT: [f32; 5] = [0.04, 0.02, 0.01, 0.005, 0.0025];

/// A limb end's second search (after its middle joint's) starts at this
/// level (a step of 1/200 H): it has just been fitted with the larger
/// steps, and the middle joint's search moves it only by its small
/// re-clamping. Measured on the accuracy table: starting at 1/100 H was
/// no better, and slower.
pub(super) const REFIT_FIRST_LEVEL: usize = COARSE_LEVELS + 1;
/// The head's search starts at this level (1/50 H): it sits on the
/// fitted neck, and its prediction is rarely a fast hand's motion away.
/// Measured on the accuracy table (the same elbows and knees starting
/// there lost accuracy on the arm-swing recording).
pub(super) const HEAD_FIRST_LEVEL: usize = 1;

/// From this search level on (the last: a step of 1/400 H, half a fine
/// sample at the default downscale) a joint's pattern polls the 4 axes
/// only: the diagonals' half-sample moves rarely change which samples a
/// part covers, and the axes reach the same points in two moves.
/// Measured on the accuracy table: the axes only from 1/200 H on (for all
/// joints, or for the middle joints and the ends' refits only) was 6–10 %
/// faster but lost up to 0.11 % H of 2D error on the ACCAD clips.
const FINE_AXES_LEVEL: usize = 4;
const D: f32 = std::f32::consts::FRAC_1_SQRT_2;
/// Unit pattern directions: the 4 axes and the 4 diagonals.
const DIRECTIONS: [Vec2; 8] = [
    Vec2::new(1.0, 0.0),
    Vec2::new(-1.0, 0.0),
    Vec2::new(0.0, 1.0),
    Vec2::new(0.0, -1.0),
    Vec2::new(D, D),
    Vec2::new(-D, D),
    Vec2::new(D, -D),
    Vec2::new(-D, -D),
];

/// Where a joint's pattern search starts: positions tried first (image
/// cues in model coordinates) and the first step level.
#[derive(Debug, Clone, Copy)]
pub(super) struct SearchStart<'a> {
    pub(super) cues: &'a [Vec2],
    pub(super) first_level: usize,
}

impl SearchStart<'_> {
    /// No cues, all levels.
    pub(super) const FULL: SearchStart<'static> = SearchStart {
        cues: &[],
        first_level: 0,
    };
}

impl FitTracker {
    pub(super) fn clamp_middle(
        &self,
        p: Vec2,
        root: Joint,
        end: Joint,
        points: &[Vec2; JOINT_COUNT],
    ) -> Vec2 {
        let (upper, lower) = match end {
            Joint::LeftHand => (Joint::LeftLowerArm, Joint::LeftHand),
            Joint::RightHand => (Joint::RightLowerArm, Joint::RightHand),
            Joint::LeftFoot => (Joint::LeftLowerLeg, Joint::LeftFoot),
            _ => (Joint::RightLowerLeg, Joint::RightFoot),
        };
        clamp_to_bones(
            p,
            points[root.index()],
            self.bone_px[upper.index()] * (1.0 + BONE_SLACK),
            points[end.index()],
            self.bone_px[lower.index()] * (1.0 + BONE_SLACK),
        )
    }

    /// Pattern search of one joint. `limb` is (root, other) for a limb's
    /// end (other = the middle joint, re-clamped as the end moves) or
    /// (root, end) for a middle joint; `None` is the head (on the neck).
    pub(super) fn fit_joint(
        &self,
        j: Joint,
        limb: Option<(Joint, Joint)>,
        points: &mut [Vec2; JOINT_COUNT],
        pred: &[Vec2; JOINT_COUNT],
        torso: &TorsoPose,
        start: SearchStart<'_>,
    ) {
        let SearchStart { cues, first_level } = start;
        let h = self.body_height_px;
        let is_middle = matches!(
            j,
            Joint::LeftLowerArm | Joint::RightLowerArm | Joint::LeftLowerLeg | Joint::RightLowerLeg
        );
        // The candidate pose with `j` at `q`, within the bone limits.
        let place = |q: Vec2, pts: &[Vec2; JOINT_COUNT]| -> [Vec2; JOINT_COUNT] {
            let mut out = *pts;
            match limb {
                None => {
                    let neck = pts[Joint::Neck.index()];
                    let reach = self.bone_px[Joint::Head.index()] * (1.0 + BONE_SLACK);
                    out[j.index()] = limit_reach(q, neck, reach);
                }
                Some((root, end)) if is_middle => {
                    out[j.index()] = self.clamp_middle(q, root, end, pts);
                }
                Some((root, middle)) => {
                    let reach = (self.bone_px[middle.index()] + self.bone_px[j.index()])
                        * (1.0 + BONE_SLACK);
                    out[j.index()] = limit_reach(q, pts[root.index()], reach);
                    out[middle.index()] = self.clamp_middle(pts[middle.index()], root, j, &out);
                }
            }
            out
        };
        let moved_parts = |pts: &[Vec2; JOINT_COUNT]| -> [f32; 4] {
            let shapes = self.shapes(pts, torso);
            let mut bbox = [
                f32::INFINITY,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NEG_INFINITY,
            ];
            for (i, d) in PARTS.iter().enumerate() {
                let touches = |x: Joint| d.a == x || d.b == x;
                let hit = touches(j) || limb.is_some_and(|(_, o)| !is_middle && touches(o));
                if hit {
                    bbox = union(bbox, shapes[i].bbox());
                }
            }
            bbox
        };
        let prior_of = |pts: &[Vec2; JOINT_COUNT]| {
            let mut pr = self.prior(j, pts[j.index()], pred[j.index()]);
            if let Some((_, o)) = limb {
                if !is_middle {
                    pr += self.prior(o, pts[o.index()], pred[o.index()]);
                }
            }
            pr
        };
        let moving: [bool; PART_COUNT] = std::array::from_fn(|i| {
            let d = &PARTS[i];
            let touches = |x: Joint| d.a == x || d.b == x;
            touches(j) || limb.is_some_and(|(_, o)| !is_middle && touches(o))
        });
        // The moved joints' positions already costed on a layer: after a
        // move the pattern's opposite point is the old pose, and
        // candidates clamped to a bone's reach often coincide.
        let key_joint = match limb {
            Some((_, o)) if !is_middle => o,
            _ => j,
        };
        let key = |pts: &[Vec2; JOINT_COUNT]| [pts[j.index()], pts[key_joint.index()]];
        // The jumps (bends, cues) are compared on the fine grid, on one
        // layer over all the limb can reach from its root: a candidate's
        // cost there does not depend on the box as long as its parts are
        // inside it.
        let mut jump_costs = CostMemo::default();
        let mut jump_layer_built = false;
        let mut jump_cost = |pts: &[Vec2; JOINT_COUNT]| -> f32 {
            let mut layer = self.layer.borrow_mut();
            if !jump_layer_built {
                jump_layer_built = true;
                let (grid, f) = self.grid_of(false);
                let bbox = match limb {
                    Some((root, other)) => {
                        let (middle, end) = if is_middle { (j, other) } else { (other, j) };
                        let bones = self.bone_px[middle.index()] + self.bone_px[end.index()];
                        let widest = (0..PART_COUNT)
                            .filter(|i| moving[*i])
                            .map(|i| self.radius_px[i])
                            .fold(0.0f32, f32::max);
                        let reach = bones * (1.0 + BONE_SLACK)
                            + widest
                            + (HAND_HALF_OF_HEIGHT + FOOT_DROP_OF_HEIGHT) * h;
                        let c = pts[root.index()];
                        [c.x - reach, c.y - reach, c.x + reach, c.y + reach]
                    }
                    None => moved_parts(pts),
                };
                let shapes = self.shapes(pts, torso);
                layer.build(grid, f, bbox, &shapes, &moving, &COST_TENTHS);
            }
            jump_costs.get_or_insert(key(pts), || {
                let shapes = self.moving_shapes(pts, torso, &moving);
                self.layer_cost(&mut layer, false, &shapes, &moving) + prior_of(pts)
            })
        };
        let mut better = |cand: &[Vec2; JOINT_COUNT], cur: &[Vec2; JOINT_COUNT]| -> bool {
            jump_cost(cand) < jump_cost(cur)
        };
        // The two elbow (knee) positions with both bones at full length
        // for the pose's root and end: a jump out of a wrong bend.
        let bends = |pts: &[Vec2; JOINT_COUNT]| -> Vec<[Vec2; JOINT_COUNT]> {
            let Some((root, other)) = limb else {
                return Vec::new();
            };
            let (middle, end) = if is_middle { (j, other) } else { (other, j) };
            let (upper, lower) = (self.bone_px[middle.index()], self.bone_px[end.index()]);
            circle_intersections(pts[root.index()], upper, pts[end.index()], lower)
                .into_iter()
                .map(|q| {
                    let mut out = *pts;
                    out[middle.index()] = q;
                    out
                })
                .collect()
        };
        let mut cur = *points;
        for cand in bends(&cur) {
            if better(&cand, &cur) {
                cur = cand;
            }
        }
        for &cue in cues {
            let placed = place(cue, &cur);
            let mut best = placed;
            for alt in bends(&placed) {
                if better(&alt, &best) {
                    best = alt;
                }
            }
            if better(&best, &cur) {
                cur = best;
            }
        }
        let mut layer = self.layer.borrow_mut();
        let layer = &mut *layer;
        // The current pose's cost on the current layer, once known.
        let mut here_cost: Option<f32> = None;
        let mut seen = CostMemo::default();
        for (level, step) in JOINT_STEPS_OF_HEIGHT.iter().enumerate().skip(first_level) {
            let s = step * h;
            let coarse = level < COARSE_LEVELS;
            if level == first_level || level == COARSE_LEVELS {
                // The static layer over all this phase's moves can reach
                // (an end's move drags its middle joint by about as much).
                let phase = if coarse {
                    &JOINT_STEPS_OF_HEIGHT[..COARSE_LEVELS]
                } else {
                    &JOINT_STEPS_OF_HEIGHT[COARSE_LEVELS..]
                };
                let grow = phase.iter().sum::<f32>() * h * MAX_MOVES_PER_STEP as f32 * LAYER_MARGIN;
                self.build_layer(layer, coarse, &self.shapes(&cur, torso), &moving, grow);
                here_cost = None;
                seen.clear();
            }
            // The finest step polls the axes only (see FINE_AXES_LEVEL).
            let directions = if level >= FINE_AXES_LEVEL {
                &DIRECTIONS[..4]
            } else {
                &DIRECTIONS[..]
            };
            for _ in 0..MAX_MOVES_PER_STEP {
                let cands: Vec<_> = directions
                    .iter()
                    .map(|d| place(cur[j.index()] + *d * s, &cur))
                    .collect();
                let mut cost_at = |pts: &[Vec2; JOINT_COUNT]| {
                    seen.get_or_insert(key(pts), || {
                        let shapes = self.moving_shapes(pts, torso, &moving);
                        self.layer_cost(layer, coarse, &shapes, &moving) + prior_of(pts)
                    })
                };
                let here = here_cost.unwrap_or_else(|| cost_at(&cur));
                let mut best = (usize::MAX, here);
                for (i, c) in cands.iter().enumerate() {
                    let cost = cost_at(c);
                    if cost < best.1 {
                        best = (i, cost);
                    }
                }
                match cands.get(best.0) {
                    Some(c) => {
                        cur = *c;
                        here_cost = Some(best.1);
                    }
                    None => break,
                }
            }
        }
        *points = cur;
    }
}

/// The intersections of the circles about `a` (radius `ra`) and `b`
/// (radius `rb`); none when they do not meet.
fn circle_intersections(a: Vec2, ra: f32, b: Vec2, rb: f32) -> Vec<Vec2> {
    let d = a.distance(b);
    if d < 1e-6 || d > ra + rb || d < (ra - rb).abs() {
        return Vec::new();
    }
    let dir = (b - a) / d;
    let x = (d * d + ra * ra - rb * rb) / (2.0 * d);
    let y = (ra * ra - x * x).max(0.0).sqrt();
    let base = a + dir * x;
    vec![base + dir.perp() * y, base - dir.perp() * y]
}

fn limit_reach(q: Vec2, centre: Vec2, reach: f32) -> Vec2 {
    let v = q - centre;
    let len = v.length();
    if len > reach && len > 1e-6 {
        centre + v * (reach / len)
    } else {
        q
    }
}
