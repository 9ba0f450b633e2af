//! The seed paper's tracker (Mizuno et al. 2009, §2.3.1), in its order:
//! head/torso by the silhouette's centroid and principal axis; hands and
//! feet by optical flow corrected toward skin blobs and L(s) maxima
//! (Fig. 5); elbows by flow, checked against the silhouette, re-found by
//! the isolated-region search (Fig. 6, 7) and clamped to the bones; knees
//! by flow and the clamp.

use glam::Vec2;

use super::flow::{self, FlowParams, FlowPoint, PyramidFlow};
use super::geometry::{
    axis_change_deg, clamp_to_bones, isolated_regions, move_rigid, outside_fraction,
};
use super::{TrackConfig, TrackError, TrackOutput};
use crate::image::{ImageBgr8, ImageGray8};
use crate::segment::{ExtremityLabel, Segmentation, SkinLabel};
use crate::skeleton::{
    InitPoints, Joint, ANKLE_HEIGHT_PER_STATURE, HAND_TIP_PER_STATURE, JOINT_COUNT,
};

/// The head/torso group of the seed's Fig. 2, moved as one rigid piece.
pub const TORSO_GROUP: [Joint; 9] = [
    Joint::Hips,
    Joint::Spine,
    Joint::Chest,
    Joint::Neck,
    Joint::Head,
    Joint::LeftUpperArm,
    Joint::RightUpperArm,
    Joint::LeftUpperLeg,
    Joint::RightUpperLeg,
];

/// The limb points tracked by optical flow, in the order of the flow call.
const FLOW_JOINTS: [Joint; 8] = [
    Joint::LeftHand,
    Joint::RightHand,
    Joint::LeftLowerArm,
    Joint::RightLowerArm,
    Joint::LeftFoot,
    Joint::RightFoot,
    Joint::LeftLowerLeg,
    Joint::RightLowerLeg,
];

/// One limb: root (shoulder / hip), middle (elbow / knee), end (hand /
/// ankle).
#[derive(Debug, Clone, Copy)]
struct Limb {
    root: Joint,
    middle: Joint,
    end: Joint,
}

const ARMS: [Limb; 2] = [
    Limb {
        root: Joint::LeftUpperArm,
        middle: Joint::LeftLowerArm,
        end: Joint::LeftHand,
    },
    Limb {
        root: Joint::RightUpperArm,
        middle: Joint::RightLowerArm,
        end: Joint::RightHand,
    },
];
const LEGS: [Limb; 2] = [
    Limb {
        root: Joint::LeftUpperLeg,
        middle: Joint::LeftLowerLeg,
        end: Joint::LeftFoot,
    },
    Limb {
        root: Joint::RightUpperLeg,
        middle: Joint::RightLowerLeg,
        end: Joint::RightFoot,
    },
];

/// Confidence of a point set from direct evidence (skin blob of its own
/// hand, silhouette-consistent elbow): the best the seed can say.
const CONF_EVIDENCE: f32 = 1.0;
/// A point moved to an L(s) maximum: a protrusion, but which limb it
/// belongs to is only inferred from proximity.
const CONF_CONTOUR: f32 = 0.8;
/// Scale of a good flow point's confidence (it fades with the
/// forward–backward error toward half of this).
const CONF_FLOW: f32 = 0.7;
/// A point whose flow failed and that no cue corrected: held with the body.
const CONF_HELD: f32 = 0.2;
/// An elbow re-placed by the isolated-region search.
const CONF_ELBOW_SEARCH: f32 = 0.6;
/// An elbow whose segments leave the silhouette and for which the search
/// found nothing: only the clamp holds it.
const CONF_ELBOW_FAILED: f32 = 0.3;
/// Points of a re-acquired pose: translated, not measured.
const CONF_REACQUIRED: f32 = 0.3;

/// The seed's tracker state.
#[derive(Debug)]
pub struct SeedTracker {
    flow: PyramidFlow,
    max_forward_backward_px: f32,
    max_correction_of_height: f32,
    max_outside_fraction: f32,
    lost_area_fraction: f32,
    /// Each joint's distance to its parent at the initial frame, pixels
    /// (the image bone lengths; 0 for the root).
    bone_px: [f32; JOINT_COUNT],
    /// Toe (L maximum) minus ankle at the initial frame, per foot (left,
    /// right), pixels.
    toe_from_ankle: [Vec2; 2],
    init_area_px: u64,
    body_height_px: f32,
    points: [Vec2; JOINT_COUNT],
    /// Per hand (left, right): `None` when it did not sit on its own blob in
    /// the last frame, else its step onto it (zero when the frame before
    /// was not on the blob).
    hand_step: [Option<Vec2>; 2],
    gray: ImageGray8,
    prev_centroid: Vec2,
    prev_axis_deg: f32,
    lost: bool,
}

/// Each joint's image distance to its parent.
pub fn bone_lengths_px(points: &[Vec2; JOINT_COUNT]) -> [f32; JOINT_COUNT] {
    let mut out = [0.0; JOINT_COUNT];
    for j in Joint::ALL {
        if let Some(p) = j.parent() {
            out[j.index()] = points[j.index()].distance(points[p.index()]);
        }
    }
    out
}

/// The nearest extremity of `label` to `q` within `gate`.
fn nearest_extremity(
    seg: &Segmentation,
    label: ExtremityLabel,
    q: Vec2,
    gate: f32,
) -> Option<Vec2> {
    seg.extremities
        .iter()
        .filter(|e| e.label == label)
        .map(|e| e.point_in_image)
        .filter(|p| p.distance(q) <= gate)
        .min_by(|a, b| a.distance(q).total_cmp(&b.distance(q)))
}

/// The foot L(s) maxima for the left and right toe predictions: each
/// maximum goes to the nearer prediction (so one protrusion never serves
/// both feet), and each foot takes its nearest one within `gate`.
fn assign_feet(seg: &Segmentation, toes: [Vec2; 2], gate: f32) -> [Option<Vec2>; 2] {
    let mut best: [Option<(Vec2, f32)>; 2] = [None, None];
    for e in seg
        .extremities
        .iter()
        .filter(|e| e.label == ExtremityLabel::Foot)
    {
        let q = e.point_in_image;
        let d = toes.map(|t| t.distance(q));
        let side = usize::from(d[1] < d[0]);
        if d[side] <= gate && best[side].is_none_or(|(_, bd)| d[side] < bd) {
            best[side] = Some((q, d[side]));
        }
    }
    best.map(|b| b.map(|(q, _)| q))
}

/// The skin blob of one hand (as associated by the segmentation).
fn hand_blob(seg: &Segmentation, label: SkinLabel) -> Option<Vec2> {
    seg.skin_blobs
        .iter()
        .find(|b| b.label == label)
        .map(|b| b.center_in_image)
}

fn flow_confidence(f: &FlowPoint, max_fb: f32) -> f32 {
    if f.ok {
        CONF_FLOW * (1.0 - 0.5 * (f.forward_backward_px / max_fb).clamp(0.0, 1.0))
    } else {
        CONF_HELD
    }
}

impl SeedTracker {
    /// Starts at the initial points on the initial frame.
    pub fn new(
        cfg: &TrackConfig,
        init: &InitPoints,
        init_frame: &ImageBgr8,
        init_seg: &Segmentation,
    ) -> Result<SeedTracker, TrackError> {
        let (centroid, axis) = match (init_seg.centroid_in_image, init_seg.axis_deg) {
            (Some(c), Some(a)) if init_seg.area_px > 0 => (c, a),
            _ => return Err(TrackError::NoPersonAtInit { frame: init.frame }),
        };
        let mut gray = ImageGray8::new(0, 0);
        flow::to_gray(init_frame, &mut gray)?;
        let mut flow = PyramidFlow::new(FlowParams {
            window_px: cfg.flow_window_px,
            pyramid_levels: cfg.flow_pyramid_levels,
            max_iterations: cfg.flow_max_iterations,
            epsilon_px: cfg.flow_epsilon_px,
            max_forward_backward_px: cfg.max_forward_backward_px,
        });
        flow.push_frame(&gray)?;
        let points = init.points_in_image;
        let h = init_seg.body_height_px;
        let default_toe = Vec2::new(0.0, ANKLE_HEIGHT_PER_STATURE * h);
        let gate = cfg.max_correction_of_height * h;
        let ankles = [Joint::LeftFoot, Joint::RightFoot].map(|j| points[j.index()]);
        let toes = assign_feet(init_seg, ankles.map(|a| a + default_toe), gate);
        let toe_from_ankle = [0, 1].map(|i| toes[i].map_or(default_toe, |t| t - ankles[i]));
        Ok(SeedTracker {
            flow,
            max_forward_backward_px: cfg.max_forward_backward_px,
            max_correction_of_height: cfg.max_correction_of_height,
            max_outside_fraction: cfg.max_outside_fraction,
            lost_area_fraction: cfg.lost_area_fraction,
            bone_px: bone_lengths_px(&points),
            toe_from_ankle,
            init_area_px: init_seg.area_px,
            body_height_px: h,
            points,
            // The initial points are the user's: each hand starts on itself.
            hand_step: [Some(Vec2::ZERO); 2],
            gray,
            prev_centroid: centroid,
            prev_axis_deg: axis,
            lost: false,
        })
    }

    /// `POST /correct`: the user puts `joint` at `point_in_image`, and the
    /// track continues from there (a hand starts on itself again, as at
    /// the initial points).
    pub fn correct(&mut self, joint: Joint, point_in_image: Vec2) {
        self.points[joint.index()] = point_in_image;
        match joint {
            Joint::LeftHand => self.hand_step[0] = Some(Vec2::ZERO),
            Joint::RightHand => self.hand_step[1] = Some(Vec2::ZERO),
            _ => {}
        }
    }

    /// The points as tracked last (or corrected since).
    pub fn output_points(&self) -> [Vec2; JOINT_COUNT] {
        self.points
    }

    fn bone(&self, j: Joint) -> f32 {
        self.bone_px[j.index()]
    }

    /// Tracks one frame.
    pub fn process(
        &mut self,
        frame: &ImageBgr8,
        seg: &Segmentation,
    ) -> Result<TrackOutput, TrackError> {
        if frame.width != self.gray.width || frame.height != self.gray.height {
            return Err(TrackError::FrameSize {
                expected: (self.gray.width, self.gray.height),
                got: (frame.width, frame.height),
            });
        }
        flow::to_gray(frame, &mut self.gray)?;
        self.flow.push_frame(&self.gray)?;
        let min_area = (self.lost_area_fraction * self.init_area_px as f32) as u64;
        let present = match (seg.centroid_in_image, seg.axis_deg) {
            (Some(c), Some(a)) if seg.area_px > 0 && seg.area_px >= min_area => Some((c, a)),
            _ => None,
        };
        let Some((centroid, axis_deg)) = present else {
            self.lost = true;
            return Ok(TrackOutput {
                points_in_image: self.points,
                confidence: [0.0; JOINT_COUNT],
                lost: true,
            });
        };
        if self.lost {
            return Ok(self.reacquire(centroid, axis_deg));
        }
        let mut conf = [1.0f32; JOINT_COUNT];
        let hands_before = ARMS.map(|limb| self.points[limb.end.index()]);

        // Head/torso (Fig. 4): centroid shift, turn about the moved root.
        let shift = centroid - self.prev_centroid;
        let turn = axis_change_deg(self.prev_axis_deg, axis_deg).to_radians();
        let pivot = self.points[Joint::Hips.index()] + shift;
        for j in TORSO_GROUP {
            let p = self.points[j.index()];
            self.points[j.index()] = move_rigid(p, shift, pivot, turn);
        }

        // Limb points by flow; a lost flow point moves with the body.
        let starts: Vec<Vec2> = FLOW_JOINTS.iter().map(|j| self.points[j.index()]).collect();
        let flows = self.flow.track(&starts)?;
        for (j, f) in FLOW_JOINTS.iter().zip(&flows) {
            self.points[j.index()] = if f.ok {
                f.point_in_image
            } else {
                f.point_in_image + shift
            };
            conf[j.index()] = flow_confidence(f, self.max_forward_backward_px);
        }

        let gate = self.max_correction_of_height * seg.body_height_px;
        // Hands (Fig. 5 left): own skin blob, else the L(s) maximum. The
        // blob is taken near the flow's point or near where the hand's
        // last step on its blob leads: a hand moving about the gate per
        // frame blurs, its flow fails and holds it with the body, and the
        // blob is out of the flow point's gate from the next frame on
        // (the scripted reaching over wood lost its right hand so on two
        // of four synth seeds).
        for (k, (limb, label)) in ARMS
            .iter()
            .zip([SkinLabel::LeftHand, SkinLabel::RightHand])
            .enumerate()
        {
            let q = self.points[limb.end.index()];
            let stepped = hands_before[k] + self.hand_step[k].unwrap_or(Vec2::ZERO);
            let near = |c: &Vec2| c.distance(q) <= gate || c.distance(stepped) <= gate;
            let blob = hand_blob(seg, label).filter(near);
            self.hand_step[k] = blob.map(|c| match self.hand_step[k] {
                Some(_) => c - hands_before[k],
                None => Vec2::ZERO,
            });
            if let Some(c) = blob {
                self.points[limb.end.index()] = c;
                conf[limb.end.index()] = CONF_EVIDENCE;
            } else if let Some(tip) = nearest_extremity(seg, ExtremityLabel::Hand, q, gate) {
                // The maximum is the fingertip; the hand point sits half a
                // hand back toward the elbow.
                let back = (self.points[limb.middle.index()] - tip).normalize_or_zero();
                self.points[limb.end.index()] =
                    tip + back * (HAND_TIP_PER_STATURE * self.body_height_px);
                conf[limb.end.index()] = CONF_CONTOUR;
            }
        }
        // Elbows (Fig. 6, 7).
        for limb in ARMS {
            let (c, k) = self.elbow(limb, &seg.silhouette, flows_ok(&flows, limb.middle));
            self.points[limb.middle.index()] = c;
            conf[limb.middle.index()] = conf[limb.middle.index()].min(k);
        }
        // Feet (Fig. 5 right): the toe's L(s) maximum, one per foot.
        let toes = [0, 1].map(|i| self.points[LEGS[i].end.index()] + self.toe_from_ankle[i]);
        for (i, toe) in assign_feet(seg, toes, gate).into_iter().enumerate() {
            if let Some(t) = toe {
                let end = LEGS[i].end;
                self.points[end.index()] = t - self.toe_from_ankle[i];
                conf[end.index()] = CONF_CONTOUR;
            }
        }
        // Knees: flow, then the clamp.
        for limb in LEGS {
            let p = self.clamped(limb);
            self.points[limb.middle.index()] = p;
        }

        self.prev_centroid = centroid;
        self.prev_axis_deg = axis_deg;
        Ok(TrackOutput {
            points_in_image: self.points,
            confidence: conf,
            lost: false,
        })
    }

    /// The middle joint clamped to its two bones.
    fn clamped(&self, limb: Limb) -> Vec2 {
        clamp_to_bones(
            self.points[limb.middle.index()],
            self.points[limb.root.index()],
            self.bone(limb.middle),
            self.points[limb.end.index()],
            self.bone(limb.end),
        )
    }

    /// The elbow rule: keep the flow estimate if both arm segments stay in
    /// the silhouette; else the isolated region nearest the flow estimate;
    /// then the bone clamp. Returns the point and its confidence cap.
    fn elbow(&self, limb: Limb, silhouette: &ImageGray8, flow_ok: bool) -> (Vec2, f32) {
        let shoulder = self.points[limb.root.index()];
        let hand = self.points[limb.end.index()];
        let elbow = self.points[limb.middle.index()];
        let inside = outside_fraction(silhouette, shoulder, elbow) <= self.max_outside_fraction
            && outside_fraction(silhouette, elbow, hand) <= self.max_outside_fraction;
        let (upper, fore) = (self.bone(limb.middle), self.bone(limb.end));
        let (guess, cap) = if inside && flow_ok {
            (elbow, CONF_EVIDENCE)
        } else {
            let found = isolated_regions(silhouette, shoulder, hand, upper, fore, upper);
            match found
                .into_iter()
                .min_by(|a, b| a.distance(elbow).total_cmp(&b.distance(elbow)))
            {
                Some(p) => (p, CONF_ELBOW_SEARCH),
                None => (elbow, CONF_ELBOW_FAILED),
            }
        };
        (clamp_to_bones(guess, shoulder, upper, hand, fore), cap)
    }

    /// The person is back after a loss: the held pose follows the
    /// silhouette's centroid; flow restarts from this frame.
    fn reacquire(&mut self, centroid: Vec2, axis_deg: f32) -> TrackOutput {
        self.hand_step = [None; 2];
        let shift = centroid - self.prev_centroid;
        for p in &mut self.points {
            *p += shift;
        }
        self.prev_centroid = centroid;
        self.prev_axis_deg = axis_deg;
        self.lost = false;
        TrackOutput {
            points_in_image: self.points,
            confidence: [CONF_REACQUIRED; JOINT_COUNT],
            lost: false,
        }
    }
}

fn flows_ok(flows: &[FlowPoint], j: Joint) -> bool {
    FLOW_JOINTS
        .iter()
        .position(|f| *f == j)
        .and_then(|i| flows.get(i))
        .is_some_and(|f| f.ok)
}
