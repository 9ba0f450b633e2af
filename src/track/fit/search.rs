//! What the torso and limb searches share: a candidate pose's cost (the
//! mismatches of its moving parts over a static layer, plus the pull
//! toward the prediction), the memo of costed candidates, and the
//! schedule of coarse and fine levels.

use glam::Vec2;

use super::parts::PART_COUNT;
use super::{FitTracker, FLOW_JOINTS};
use crate::image::ImageGray8;
use crate::skeleton::Joint;
use crate::track::raster::{Layer, Shape, CLASS_COUNT, EVIDENCE_COUNT};

/// Mismatch cost of a model class (rows: background, skin, upper, lower,
/// shoes) against an evidence code (columns: background, skin, upper,
/// lower, shoes, unknown). An unknown person pixel is half a mismatch for
/// any person class: it is the person, of no learnt colour. Shoes over
/// background cost little: dark shoes on their own shadow are often cut
/// from the silhouette (seen on the synthetic recordings), and a foot
/// pulled up into the shin by that gap is worse than one held in place.
pub(super) const COST_TENTHS: [[i32; EVIDENCE_COUNT]; CLASS_COUNT] = [
    [0, 10, 10, 10, 10, 10],
    [10, 0, 10, 10, 10, 5],
    [10, 10, 0, 10, 10, 5],
    [10, 10, 10, 0, 10, 5],
    [2, 10, 10, 10, 0, 5],
];
/// [`COST_TENTHS`] is in tenths of a mismatch.
pub(super) const COST_UNIT: f32 = 0.1;

/// A foot's pull toward its optical-flow position (when the flow passed
/// its check) is this many times the others' pull: the feet's label
/// evidence is the weakest (dark shoes on their shadow drop out of the
/// silhouette). At 8 the arm-raising recording still lost a foot to a gap
/// in the silhouette; at 50 the flow holds it.
const FOOT_PRIOR_FACTOR: f32 = 20.0;

/// A search's static layer covers the moving parts grown by this many
/// times the farthest its moves can take them: an end's moves drag its
/// middle joint (and turn the hand about it) by about as much again.
pub(super) const LAYER_MARGIN: f32 = 2.0;
/// The first search levels (largest steps) run on the coarse grid.
/// Measured on the stages bench: the torso's 1/200 H level on the coarse
/// grid too, or the torso starting at 1/100 H, was no faster.
pub(super) const COARSE_LEVELS: usize = 2;

/// Most moves per step size before going finer.
pub(super) const MAX_MOVES_PER_STEP: usize = 3;

impl FitTracker {
    /// Draws the parts of `shapes` that are not `moving` on the fine or
    /// coarse grid over the moving parts' box grown by `grow_px`.
    pub(super) fn build_layer(
        &self,
        layer: &mut Layer,
        coarse: bool,
        shapes: &[Shape; PART_COUNT],
        moving: &[bool; PART_COUNT],
        grow_px: f32,
    ) {
        let (grid, f) = self.grid_of(coarse);
        let moved: Vec<Shape> = shapes
            .iter()
            .zip(moving)
            .filter(|(_, m)| **m)
            .map(|(s, _)| *s)
            .collect();
        let [x0, y0, x1, y1] = union_bbox(&moved);
        let bbox = [x0 - grow_px, y0 - grow_px, x1 + grow_px, y1 + grow_px];
        layer.build(grid, f, bbox, shapes, moving, &COST_TENTHS);
    }

    /// The mismatches of the moving parts of `shapes` over `layer`, in
    /// fine-grid samples (the coarse grid's count times the area ratio),
    /// relative to the static layer alone: differences between candidates
    /// are differences of the whole model's mismatches.
    pub(super) fn layer_cost(
        &self,
        layer: &mut Layer,
        coarse: bool,
        shapes: &[Shape; PART_COUNT],
        moving: &[bool; PART_COUNT],
    ) -> f32 {
        let area_ratio = if coarse { 4.0 } else { 1.0 };
        layer.moved_cost(shapes, moving) as f32 * COST_UNIT * area_ratio
    }

    /// The fine or coarse grid and its pixels per sample.
    pub(super) fn grid_of(&self, coarse: bool) -> (&ImageGray8, f32) {
        if coarse {
            (&self.coarse_grid, (2 * self.downscale) as f32)
        } else {
            (&self.grid, self.downscale as f32)
        }
    }

    pub(super) fn prior(&self, j: Joint, p: Vec2, pred: Vec2) -> f32 {
        // In grid pixels: a joint 1/50 H off its prediction costs
        // `prior_weight` mismatching grid pixels.
        let scale = 0.02 * self.body_height_px;
        let flow_held = FLOW_JOINTS
            .iter()
            .zip(self.flow_ok)
            .any(|(f, ok)| *f == j && ok);
        let w = if flow_held { FOOT_PRIOR_FACTOR } else { 1.0 };
        w * self.prior_weight * (p - pred).length_squared() / (scale * scale)
    }
}

/// Costs of the candidates already evaluated on one search layer, keyed
/// by the exact bits of what the candidates vary (a pattern search
/// revisits its previous point after every move). A linear list: a layer
/// sees a few dozen candidates.
#[derive(Default)]
pub(super) struct CostMemo<const N: usize> {
    entries: Vec<([u64; N], f32)>,
}

impl<const N: usize> CostMemo<N> {
    pub(super) fn clear(&mut self) {
        self.entries.clear();
    }

    pub(super) fn get_or_insert(&mut self, key: [Vec2; N], cost: impl FnOnce() -> f32) -> f32 {
        let bits = key.map(|v| (u64::from(v.x.to_bits()) << 32) | u64::from(v.y.to_bits()));
        if let Some((_, c)) = self.entries.iter().find(|(k, _)| *k == bits) {
            return *c;
        }
        let c = cost();
        self.entries.push((bits, c));
        c
    }
}

pub(super) fn union(a: [f32; 4], b: [f32; 4]) -> [f32; 4] {
    [
        a[0].min(b[0]),
        a[1].min(b[1]),
        a[2].max(b[2]),
        a[3].max(b[3]),
    ]
}

fn union_bbox(shapes: &[Shape]) -> [f32; 4] {
    shapes.iter().fold(
        [
            f32::INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
        ],
        |acc, s| union(acc, s.bbox()),
    )
}
