//! The torso search: the torso fitted as one piece (shift, turn, and
//! shrink in width and height), the other joints held at their
//! prediction.

use glam::Vec2;

use super::parts::{PARTS, PART_COUNT};
use super::search::{CostMemo, COARSE_LEVELS, LAYER_MARGIN, MAX_MOVES_PER_STEP};
use super::FitTracker;
use crate::skeleton::{Joint, JOINT_COUNT};
use crate::track::seed::TORSO_GROUP;

/// Torso steps: shift (fraction of height), turn (degrees), shrink.
const TORSO_SHIFT_STEPS_OF_HEIGHT: [f32; 4] = [0.02, 0.01, 0.005, 0.0025];
const TORSO_TURN_STEPS_DEG: [f32; 4] = [4.0, 2.0, 1.0, 0.5];
const TORSO_SCALE_STEPS: [f32; 4] = [0.08, 0.04, 0.02, 0.01];
/// Torso shrink limits: a full profile keeps about 0.4 of the frontal
/// width; leaning toward the camera shortens the torso less.
const TORSO_SCALE_X_RANGE: (f32, f32) = (0.35, 1.1);
const TORSO_SCALE_Y_RANGE: (f32, f32) = (0.6, 1.1);

/// The torso's pose: root position, turn, and shrink along the body's own
/// x (width) and y (height) axes relative to the initial frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct TorsoPose {
    pub(super) root: Vec2,
    pub(super) turn_rad: f32,
    pub(super) scale_x: f32,
    pub(super) scale_y: f32,
}

impl FitTracker {
    pub(super) fn torso_points(&self, t: &TorsoPose, points: &mut [Vec2; JOINT_COUNT]) {
        let rot = Vec2::from_angle(t.turn_rad);
        for j in TORSO_GROUP {
            let l = self.torso_local[j.index()];
            points[j.index()] = t.root + rot.rotate(Vec2::new(l.x * t.scale_x, l.y * t.scale_y));
        }
    }

    /// Fits the torso's 5 parameters; the other joints move with it.
    pub(super) fn fit_torso(
        &self,
        start: TorsoPose,
        points: &mut [Vec2; JOINT_COUNT],
        pred: &[Vec2; JOINT_COUNT],
    ) -> TorsoPose {
        let h = self.body_height_px;
        let carry = |t: &TorsoPose, base: &[Vec2; JOINT_COUNT]| {
            let mut out = *base;
            // The other joints stay at their prediction: carrying the arms
            // along would let raised arms (the torso's colour) lift the
            // torso.
            self.torso_points(t, &mut out);
            out
        };
        let prior = |pts: &[Vec2; JOINT_COUNT]| {
            self.prior(
                Joint::Hips,
                pts[Joint::Hips.index()],
                pred[Joint::Hips.index()],
            ) + self.prior(
                Joint::Neck,
                pts[Joint::Neck.index()],
                pred[Joint::Neck.index()],
            )
        };
        // Parts that move with the torso: those with a torso-group joint.
        let moves =
            |i: usize| TORSO_GROUP.contains(&PARTS[i].a) || TORSO_GROUP.contains(&PARTS[i].b);
        let moving: [bool; PART_COUNT] = std::array::from_fn(moves);
        let mut layer = self.layer.borrow_mut();
        let layer = &mut *layer;
        // The current pose's cost on the current layer, once known.
        let mut here_cost: Option<f32> = None;
        // Poses already costed on the current layer (see fit_joint).
        let mut seen = CostMemo::default();
        let mut best = start;
        for level in 0..TORSO_SHIFT_STEPS_OF_HEIGHT.len() {
            let coarse = level < COARSE_LEVELS;
            if level == 0 || level == COARSE_LEVELS {
                // The static layer over all this phase's moves can reach:
                // per move the shift plus the turn and shrink at the
                // farthest torso joint.
                let pts = carry(&best, points);
                let reach = TORSO_GROUP
                    .iter()
                    .map(|j| pts[j.index()].distance(best.root))
                    .fold(0.0f32, f32::max);
                let phase = if coarse {
                    0..COARSE_LEVELS
                } else {
                    COARSE_LEVELS..TORSO_SHIFT_STEPS_OF_HEIGHT.len()
                };
                let grow: f32 = phase
                    .map(|l| {
                        TORSO_SHIFT_STEPS_OF_HEIGHT[l] * h
                            + (TORSO_TURN_STEPS_DEG[l].to_radians() + TORSO_SCALE_STEPS[l]) * reach
                    })
                    .sum::<f32>()
                    * MAX_MOVES_PER_STEP as f32
                    * LAYER_MARGIN;
                self.build_layer(layer, coarse, &self.shapes(&pts, &best), &moving, grow);
                here_cost = None;
                seen.clear();
            }
            let s = TORSO_SHIFT_STEPS_OF_HEIGHT[level] * h;
            let a = TORSO_TURN_STEPS_DEG[level].to_radians();
            let k = TORSO_SCALE_STEPS[level];
            for _ in 0..MAX_MOVES_PER_STEP {
                let here = here_cost;
                let b = best;
                let candidates = [
                    TorsoPose {
                        root: b.root + Vec2::new(s, 0.0),
                        ..b
                    },
                    TorsoPose {
                        root: b.root - Vec2::new(s, 0.0),
                        ..b
                    },
                    TorsoPose {
                        root: b.root + Vec2::new(0.0, s),
                        ..b
                    },
                    TorsoPose {
                        root: b.root - Vec2::new(0.0, s),
                        ..b
                    },
                    TorsoPose {
                        turn_rad: b.turn_rad + a,
                        ..b
                    },
                    TorsoPose {
                        turn_rad: b.turn_rad - a,
                        ..b
                    },
                    TorsoPose {
                        scale_x: (b.scale_x + k).min(TORSO_SCALE_X_RANGE.1),
                        ..b
                    },
                    TorsoPose {
                        scale_x: (b.scale_x - k).max(TORSO_SCALE_X_RANGE.0),
                        ..b
                    },
                    TorsoPose {
                        scale_y: (b.scale_y + k).min(TORSO_SCALE_Y_RANGE.1),
                        ..b
                    },
                    TorsoPose {
                        scale_y: (b.scale_y - k).max(TORSO_SCALE_Y_RANGE.0),
                        ..b
                    },
                ];
                let mut cost_of = |t: &TorsoPose| {
                    let key = [
                        t.root,
                        Vec2::new(t.turn_rad, 0.0),
                        Vec2::new(t.scale_x, t.scale_y),
                    ];
                    seen.get_or_insert(key, || {
                        let pts = carry(t, points);
                        let shapes = self.moving_shapes(&pts, t, &moving);
                        self.layer_cost(layer, coarse, &shapes, &moving) + prior(&pts)
                    })
                };
                let here = here.unwrap_or_else(|| cost_of(&b));
                let mut pick = (usize::MAX, here);
                for (i, t) in candidates.iter().enumerate() {
                    let c = cost_of(t);
                    if c < pick.1 {
                        pick = (i, c);
                    }
                }
                match candidates.get(pick.0) {
                    Some(t) => {
                        best = *t;
                        here_cost = Some(pick.1);
                    }
                    None => break,
                }
            }
        }
        *points = carry(&best, points);
        best
    }
}
