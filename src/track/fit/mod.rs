//! The model-fit tracker (`tracker = "fit"`): analysis-by-synthesis of a 2D
//! body model against the segmentation's label image (skin / upper clothes
//! / lower clothes / shoes). The model is capsules along the bones and
//! discs at the head, hands and feet, with thicknesses and classes measured
//! at the initial frame. Each frame the torso is fitted as one piece
//! (shift, rotation, shrink in width and height), then the head, arms and
//! legs joint by joint, by pattern search on a downscaled grid (coarse
//! levels on one of twice the step); bone lengths are upper limits; a
//! damped constant-velocity prediction pulls weakly. Each search draws the
//! parts it does not move once (a `raster::Layer`), so that a
//! candidate costs only its moving parts' row spans.

mod limb;
mod parts;
mod search;
mod torso;

use std::cell::RefCell;

use glam::Vec2;

use super::flow::{self, FlowParams, PyramidFlow};
use super::raster::{Layer, CLASS_COUNT, EVIDENCE_COUNT};
use super::seed::{bone_lengths_px, TORSO_GROUP};
use super::{TrackConfig, TrackError, TrackOutput};
use crate::image::{ImageBgr8, ImageGray8};
use crate::segment::{ExtremityLabel, Segmentation, SkinLabel};
use crate::skeleton::{InitPoints, Joint, JOINT_COUNT};
use limb::{SearchStart, HEAD_FIRST_LEVEL, REFIT_FIRST_LEVEL};
use parts::{measure_parts, PARTS, PART_COUNT};
use search::{COST_TENTHS, COST_UNIT};
use torso::TorsoPose;

/// Share of the last frame's velocity kept in the prediction: a damped
/// constant-velocity model (half: a wrong step is not repeated in full).
const VELOCITY_DAMPING: f32 = 0.5;
/// Joints whose prediction is their optical flow (when it passes the
/// forward–backward check) instead of constant velocity.
const FLOW_JOINTS: [Joint; 2] = [Joint::LeftFoot, Joint::RightFoot];
/// Below this mean confidence (share of the model's pixels that the
/// labels agree with) the fit has collapsed and the tracker reports lost.
/// A well-tracked frame of the synthetic recordings is above 0.6; a tenth
/// means almost no part lies on its own colour.
const LOST_MEAN_CONFIDENCE: f32 = 0.1;
/// A foot's own flow track restarts at the fitted foot when they are
/// this far apart (fraction of body height): a tenth of the height is a
/// lost track, not a drift.
const FLOW_RESTART_OF_HEIGHT: f32 = 0.05;
/// The most a foot's flow track moves between frames, as a fraction of
/// body height, for the grey rows the flow can read (a fast foot moves
/// about 0.06 H per frame at 30 fps; four times that is kept).
const FLOW_MOTION_OF_HEIGHT: f32 = 0.25;
/// A foot extremity of L(s) is a candidate for a foot predicted within
/// this distance (fraction of body height): a fast foot moves about 0.05 H
/// per frame at 30 fps, and the other foot is usually farther.
const FOOT_CUE_RADIUS_OF_HEIGHT: f32 = 0.2;
/// At the initial frame a foot extremity within this distance of the foot
/// point (fraction of height) is that foot's: it fixes the offset from the
/// contour's extremity (the sole or the toe) to the ankle point.
const FOOT_CUE_MATCH_OF_HEIGHT: f32 = 0.08;
/// The ankle's height above the sole when the initial frame shows no foot
/// extremity (fraction of height; the synthetic and real ankles are about
/// 0.04 H above the ground).
const ANKLE_ABOVE_SOLE_OF_HEIGHT: f32 = 0.04;
/// Most fits of the initial frame while the model settles, and the largest
/// joint move (pixels) of a fit that counts as settled: 8 fits bring the
/// side step's hips to rest (they settled 4–5 px below the first fit).
const INIT_SETTLE_FITS: usize = 8;
const INIT_SETTLED_PX: f32 = 0.5;

/// The model-fit tracker's state.
#[derive(Debug)]
pub struct FitTracker {
    downscale: u32,
    prior_weight: f32,
    lost_area_fraction: f32,
    bone_px: [f32; JOINT_COUNT],
    radius_px: [f32; PART_COUNT],
    class: [u8; PART_COUNT],
    /// Torso-group joints relative to the root at the initial frame.
    torso_local: [Vec2; JOINT_COUNT],
    init_area_px: u64,
    body_height_px: f32,
    /// Where the model, fitted to the initial frame from the initial
    /// points, puts each joint minus the initial point: the model's and the
    /// segmentation's systematic offsets (a shoe lost in its shadow, a
    /// garment wider than its capsule), subtracted from every output.
    bias: [Vec2; JOINT_COUNT],
    /// Left and right foot: from an L(s) foot extremity to the ankle point
    /// ([`foot_cue_offset`]).
    foot_cue_offset: [Vec2; 2],
    /// The joints in model coordinates (output + bias).
    points: [Vec2; JOINT_COUNT],
    prev_points: [Vec2; JOINT_COUNT],
    torso: TorsoPose,
    prev_torso: TorsoPose,
    last_centroid: Option<Vec2>,
    lost: bool,
    /// Evidence at the working scale (label codes).
    grid: ImageGray8,
    flow: PyramidFlow,
    /// The feet's own optical-flow tracks (image coordinates).
    flow_points: [Vec2; 2],
    /// Whether this frame's flow of each foot passed the check (only then
    /// the foot's prediction pulls hard).
    flow_ok: [bool; 2],
    gray: ImageGray8,
    /// The same at twice the step, for the coarse search levels.
    coarse_grid: ImageGray8,
    /// The searches' static layer (reused buffers).
    layer: RefCell<Layer>,
    size: (u32, u32),
}

impl FitTracker {
    /// Measures the model on the initial frame.
    pub fn new(
        cfg: &TrackConfig,
        init: &InitPoints,
        init_frame: &ImageBgr8,
        init_seg: &Segmentation,
    ) -> Result<FitTracker, TrackError> {
        if init_seg.area_px == 0 {
            return Err(TrackError::NoPersonAtInit { frame: init.frame });
        }
        let h = init_seg.body_height_px;
        let p = init.points_in_image;
        let (radius_px, class) = measure_parts(init_seg, &p, h);
        let root = p[Joint::Hips.index()];
        let turn0 = init_seg.axis_deg.unwrap_or(0.0).to_radians();
        let mut torso_local = [Vec2::ZERO; JOINT_COUNT];
        for j in TORSO_GROUP {
            torso_local[j.index()] = Vec2::from_angle(-turn0).rotate(p[j.index()] - root);
        }
        let torso = TorsoPose {
            root,
            turn_rad: turn0,
            scale_x: 1.0,
            scale_y: 1.0,
        };
        let mut tracker = FitTracker {
            downscale: cfg.fit_downscale,
            prior_weight: cfg.fit_prior_weight,
            lost_area_fraction: cfg.lost_area_fraction,
            bone_px: bone_lengths_px(&p),
            radius_px,
            class,
            torso_local,
            init_area_px: init_seg.area_px,
            body_height_px: h,
            points: p,
            prev_points: p,
            torso,
            prev_torso: torso,
            last_centroid: init_seg.centroid_in_image,
            lost: false,
            grid: ImageGray8::new(0, 0),
            flow: PyramidFlow::new(FlowParams {
                window_px: cfg.flow_window_px,
                pyramid_levels: cfg.flow_pyramid_levels,
                max_iterations: cfg.flow_max_iterations,
                epsilon_px: cfg.flow_epsilon_px,
                max_forward_backward_px: cfg.max_forward_backward_px,
            }),
            gray: ImageGray8::new(0, 0),
            flow_points: FLOW_JOINTS.map(|j| p[j.index()]),
            flow_ok: [false; 2],
            coarse_grid: ImageGray8::new(0, 0),
            layer: RefCell::new(Layer::default()),
            size: (init_frame.width, init_frame.height),
            bias: [Vec2::ZERO; JOINT_COUNT],
            foot_cue_offset: FLOW_JOINTS.map(|j| foot_cue_offset(init_seg, p[j.index()], h)),
        };
        tracker.fill_grid(&init_seg.labels);
        flow::to_gray(init_frame, &mut tracker.gray)?;
        tracker.flow.push_frame(&tracker.gray)?;
        let no_cues = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
        // The model settles on the initial frame over a few fits (each one
        // pulled toward the last); the bias is where it comes to rest, or
        // the next frames would carry the rest of the settling as motion.
        let (mut fitted, mut fitted_torso) = tracker.fit_pose(&p, torso, &no_cues);
        for _ in 1..INIT_SETTLE_FITS {
            let (next, next_torso) = tracker.fit_pose(&fitted, fitted_torso, &no_cues);
            let moved_px = next
                .iter()
                .zip(&fitted)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0, f32::max);
            (fitted, fitted_torso) = (next, next_torso);
            if moved_px < INIT_SETTLED_PX {
                break;
            }
        }
        tracker.bias = std::array::from_fn(|i| fitted[i] - p[i]);
        tracker.points = fitted;
        tracker.prev_points = fitted;
        tracker.torso = fitted_torso;
        tracker.prev_torso = fitted_torso;
        Ok(tracker)
    }

    /// Tracks one frame.
    pub fn process(
        &mut self,
        frame: &ImageBgr8,
        seg: &Segmentation,
    ) -> Result<TrackOutput, TrackError> {
        if (frame.width, frame.height) != self.size
            || (seg.labels.width, seg.labels.height) != self.size
        {
            return Err(TrackError::FrameSize {
                expected: self.size,
                got: (frame.width, frame.height),
            });
        }
        let min_area = (self.lost_area_fraction * self.init_area_px as f32) as u64;
        let centroid = match seg.centroid_in_image {
            Some(c) if seg.area_px > 0 && seg.area_px >= min_area => c,
            _ => {
                self.lost = true;
                return Ok(TrackOutput {
                    points_in_image: self.output_points(),
                    confidence: [0.0; JOINT_COUNT],
                    lost: true,
                });
            }
        };
        self.fill_grid(&seg.labels);
        if self.lost {
            // Re-acquisition restarts the flow tracks anywhere.
            flow::to_gray(frame, &mut self.gray)?;
            self.flow.push_frame(&self.gray)?;
        } else {
            // Only the feet are tracked by flow: the rows their tracks
            // (this frame's and the next's) can read.
            let feet_y = FLOW_JOINTS
                .iter()
                .map(|j| self.points[j.index()].y - self.bias[j.index()].y)
                .chain(self.flow_points.iter().map(|p| p.y));
            let (y_min, y_max) = feet_y.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), y| {
                (lo.min(y), hi.max(y))
            });
            let rows = flow::support_rows(
                self.flow.params(),
                y_min,
                y_max,
                FLOW_MOTION_OF_HEIGHT * self.body_height_px,
                frame.height,
            );
            flow::to_gray_rows(frame, &mut self.gray, rows.clone())?;
            self.flow.push_frame_rows(&self.gray, rows)?;
        }
        let mut pred = self.points;
        let mut torso = self.torso;
        if self.lost {
            // Back after a loss: the held pose follows the centroid; no
            // velocity.
            let shift = self.last_centroid.map_or(Vec2::ZERO, |c| centroid - c);
            for q in &mut pred {
                *q += shift;
            }
            torso.root += shift;
            self.prev_points = pred;
            self.prev_torso = torso;
            self.lost = false;
            self.flow_ok = [false; 2];
            for (i, j) in FLOW_JOINTS.iter().enumerate() {
                self.flow_points[i] = pred[j.index()] - self.bias[j.index()];
            }
        } else {
            for (q, prev) in pred.iter_mut().zip(&self.prev_points) {
                *q += VELOCITY_DAMPING * (*q - *prev);
            }
            torso.root += VELOCITY_DAMPING * (self.torso.root - self.prev_torso.root);
            torso.turn_rad += VELOCITY_DAMPING * (self.torso.turn_rad - self.prev_torso.turn_rad);
            // The feet follow their optical flow where it holds: their
            // label evidence is the weakest (see FOOT_PRIOR_FACTOR).
            // They are tracked on their own, from their own last flow
            // position: restarting from the fit's output would carry its
            // drift.
            let flows = self.flow.track(&self.flow_points)?;
            for (i, (j, f)) in FLOW_JOINTS.iter().zip(flows).enumerate() {
                self.flow_ok[i] = f.ok;
                if f.ok {
                    self.flow_points[i] = f.point_in_image;
                    pred[j.index()] = f.point_in_image + self.bias[j.index()];
                }
            }
        }
        self.last_centroid = Some(centroid);
        let hand_cue = |label: SkinLabel| {
            seg.skin_blobs
                .iter()
                .filter(|b| b.label == label)
                .map(|b| b.center_in_image)
                .collect::<Vec<_>>()
        };
        let foot_cue = |side: usize| {
            let j = FLOW_JOINTS[side];
            let near = FOOT_CUE_RADIUS_OF_HEIGHT * self.body_height_px;
            seg.extremities
                .iter()
                .filter(|e| e.label == ExtremityLabel::Foot)
                .map(|e| e.point_in_image + self.foot_cue_offset[side])
                .filter(|c| c.distance(pred[j.index()] - self.bias[j.index()]) <= near)
                .collect::<Vec<_>>()
        };
        let cues = [
            hand_cue(SkinLabel::LeftHand),
            hand_cue(SkinLabel::RightHand),
            foot_cue(0),
            foot_cue(1),
        ];
        let (points, torso) = self.fit_pose(&pred, torso, &cues);
        let confidence = self.confidence(&points, &torso);
        let mean_confidence = confidence.iter().sum::<f32>() / JOINT_COUNT as f32;
        if mean_confidence < LOST_MEAN_CONFIDENCE {
            // Nothing of the model matches: hold the last pose, and
            // re-acquire from the centroid on the next frame.
            self.lost = true;
            return Ok(TrackOutput {
                points_in_image: self.output_points(),
                confidence,
                lost: true,
            });
        }
        // A flow track that has strayed from the fit restarts at it.
        let limit = FLOW_RESTART_OF_HEIGHT * self.body_height_px;
        for (i, j) in FLOW_JOINTS.iter().enumerate() {
            let fitted = points[j.index()] - self.bias[j.index()];
            if fitted.distance(self.flow_points[i]) > limit {
                self.flow_points[i] = fitted;
            }
        }
        self.prev_points = self.points;
        self.prev_torso = self.torso;
        self.points = points;
        self.torso = torso;
        Ok(TrackOutput {
            points_in_image: self.output_points(),
            confidence,
            lost: false,
        })
    }

    /// `POST /correct`: the user puts `joint` at `point_in_image`, and the
    /// track continues from there. A torso joint moves the whole torso
    /// (they are one rigid part of the model, fitted as one), any other
    /// joint moves alone; its velocity restarts at zero, and a foot's flow
    /// track restarts at the point.
    pub fn correct(&mut self, joint: Joint, point_in_image: Vec2) {
        let i = joint.index();
        let target = point_in_image + self.bias[i];
        if TORSO_GROUP.contains(&joint) {
            let shift = target - self.points[i];
            self.torso.root += shift;
            self.prev_torso.root = self.torso.root;
            let mut points = self.points;
            self.torso_points(&self.torso, &mut points);
            for j in TORSO_GROUP {
                self.points[j.index()] = points[j.index()];
                self.prev_points[j.index()] = points[j.index()];
            }
        } else {
            self.points[i] = target;
            self.prev_points[i] = target;
        }
        if let Some(side) = FLOW_JOINTS.iter().position(|j| *j == joint) {
            self.flow_points[side] = point_in_image;
        }
    }

    /// The model's joints minus the initial frame's fit bias.
    pub fn output_points(&self) -> [Vec2; JOINT_COUNT] {
        std::array::from_fn(|i| self.points[i] - self.bias[i])
    }

    /// Fits the model to the current grid from the prediction `pred`
    /// (model coordinates); `cues` are positions (image coordinates) tried
    /// for the left hand, right hand, left foot and right foot: skin-blob
    /// centres and L(s) foot extremities.
    fn fit_pose(
        &self,
        pred: &[Vec2; JOINT_COUNT],
        torso: TorsoPose,
        cues: &[Vec<Vec2>; 4],
    ) -> ([Vec2; JOINT_COUNT], TorsoPose) {
        let mut points = *pred;
        self.torso_points(&torso, &mut points);
        let torso = self.fit_torso(torso, &mut points, pred);
        let head_start = SearchStart {
            cues: &[],
            first_level: HEAD_FIRST_LEVEL,
        };
        self.fit_joint(Joint::Head, None, &mut points, pred, &torso, head_start);
        let cue_in_model = |i: usize, j: Joint| -> Vec<Vec2> {
            cues[i].iter().map(|c| *c + self.bias[j.index()]).collect()
        };
        for (root, middle, end, cue) in [
            (
                Joint::LeftUpperArm,
                Joint::LeftLowerArm,
                Joint::LeftHand,
                cue_in_model(0, Joint::LeftHand),
            ),
            (
                Joint::RightUpperArm,
                Joint::RightLowerArm,
                Joint::RightHand,
                cue_in_model(1, Joint::RightHand),
            ),
            (
                Joint::LeftUpperLeg,
                Joint::LeftLowerLeg,
                Joint::LeftFoot,
                cue_in_model(2, Joint::LeftFoot),
            ),
            (
                Joint::RightUpperLeg,
                Joint::RightLowerLeg,
                Joint::RightFoot,
                cue_in_model(3, Joint::RightFoot),
            ),
        ] {
            // The middle joint first follows the moved root and end.
            points[middle.index()] = self.clamp_middle(points[middle.index()], root, end, &points);
            let ends = Some((root, middle));
            let with_cues = SearchStart {
                cues: &cue,
                first_level: 0,
            };
            let refit = SearchStart {
                cues: &[],
                first_level: REFIT_FIRST_LEVEL,
            };
            self.fit_joint(end, ends, &mut points, pred, &torso, with_cues);
            let middle_start = SearchStart::FULL;
            self.fit_joint(
                middle,
                Some((root, end)),
                &mut points,
                pred,
                &torso,
                middle_start,
            );
            self.fit_joint(end, ends, &mut points, pred, &torso, refit);
        }
        (points, torso)
    }

    fn fill_grid(&mut self, labels: &ImageGray8) {
        let f = self.downscale.max(1);
        sample_grid(labels, f, &mut self.grid);
        sample_grid(labels, 2 * f, &mut self.coarse_grid);
    }

    /// Per joint: the share of its own parts' model pixels that the
    /// evidence agrees with.
    fn confidence(&self, points: &[Vec2; JOINT_COUNT], torso: &TorsoPose) -> [f32; JOINT_COUNT] {
        let shapes = self.shapes(points, torso);
        let f = self.downscale as f32;
        // Per part once (a part belongs to both its joints): its samples
        // and their agreement, in tenths (integers: exact sums).
        let per_part: [(i64, i64); PART_COUNT] = std::array::from_fn(|i| {
            let s = &shapes[i];
            let class = (s.class as usize).min(CLASS_COUNT - 1);
            let [x0, y0, x1, y1] = s.bbox();
            let (gx0, gy0) = ((x0 / f).max(0.0) as u32, (y0 / f).max(0.0) as u32);
            let gx1 = ((x1 / f).max(0.0) as u32).min(self.grid.width);
            let gy1 = ((y1 / f).max(0.0) as u32).min(self.grid.height);
            let (mut agree, mut total) = (0i64, 0i64);
            for y in gy0..gy1 {
                for x in gx0..gx1 {
                    let q = Vec2::new((x as f32 + 0.5) * f, (y as f32 + 0.5) * f);
                    if s.contains(q) {
                        total += 1;
                        let e = (self.grid.get(x, y) as usize).min(EVIDENCE_COUNT - 1);
                        agree += i64::from(10 - COST_TENTHS[class][e]);
                    }
                }
            }
            (agree, total)
        });
        std::array::from_fn(|ji| {
            let j = Joint::ALL[ji];
            let (agree, total) = PARTS
                .iter()
                .zip(&per_part)
                .filter(|(d, _)| d.a == j || d.b == j)
                .fold((0i64, 0i64), |(a, t), (_, (pa, pt))| (a + pa, t + pt));
            if total > 0 {
                agree as f32 * COST_UNIT / total as f32
            } else {
                0.0
            }
        })
    }
}

/// Nearest-neighbour sampling of a label image at one pixel in `f`².
fn sample_grid(labels: &ImageGray8, f: u32, grid: &mut ImageGray8) {
    let (gw, gh) = (labels.width / f, labels.height / f);
    if grid.width != gw || grid.height != gh {
        *grid = ImageGray8::new(gw, gh);
    }
    let (lw, step) = (labels.width as usize, f as usize);
    if gw == 0 {
        return;
    }
    // Row slices cut into fixed-size chunks: no per-sample index
    // arithmetic or bounds check, and the common steps (2 and 4) are
    // constants the compiler vectorises (this runs twice per frame over
    // the whole image).
    for (y, out) in grid.data.chunks_exact_mut(gw as usize).enumerate() {
        let src = (y * step + step / 2) * lw;
        let Some(row) = labels.data.get(src..src + lw) else {
            return;
        };
        match step {
            2 => gather::<2>(out, row),
            4 => gather::<4>(out, row),
            _ => {
                for (o, v) in out.iter_mut().zip(row.iter().skip(step / 2).step_by(step)) {
                    *o = *v;
                }
            }
        }
    }
}

/// `out[k] = row[k * N + N / 2]`.
fn gather<const N: usize>(out: &mut [u8], row: &[u8]) {
    for (o, c) in out.iter_mut().zip(row.chunks_exact(N)) {
        *o = c[N / 2];
    }
}

/// From a foot's L(s) extremity to its ankle point, measured at the
/// initial frame (image pixels).
fn foot_cue_offset(init_seg: &Segmentation, foot_in_image: Vec2, h: f32) -> Vec2 {
    init_seg
        .extremities
        .iter()
        .filter(|e| e.label == ExtremityLabel::Foot)
        .map(|e| foot_in_image - e.point_in_image)
        .filter(|d| d.length() <= FOOT_CUE_MATCH_OF_HEIGHT * h)
        .min_by(|a, b| a.length().total_cmp(&b.length()))
        .unwrap_or(Vec2::new(0.0, -ANKLE_ABOVE_SOLE_OF_HEIGHT * h))
}
