//! Automatic initialisation: once the subject stands still
//! ([`StillnessDetector`]) in a T-pose, an A-pose or with the arms down,
//! [`place`] recognises the pose from one frame's [`Segmentation`] and
//! places the 17 initial points, or refuses with a reason ([`Refusal`]).
//!
//! Evidence first: the head top and the face blob (Head), the hands' skin
//! blobs or the arms' ends (hands), the legs' bottoms (ankles), the legs'
//! centres at knee height (knees), the colour change between the upper
//! and lower clothes (hips). Body proportions (fractions of the stature,
//! each constant names its source) only where the image shows nothing:
//! the heights of the knees and shoulders, elbows inside sleeves, the
//! joints' spacing across the body.
//!
//! Left/right are the subject's own: facing the camera, the subject's left
//! side is on the image's right.

mod still;
#[cfg(test)]
mod tests;

use glam::Vec2;

pub use still::{
    symmetric_difference, StillnessConfig, StillnessDetector, DEFAULT_MAX_DRIFT_CHANGE,
    DEFAULT_MAX_STEP_CHANGE, DEFAULT_STILL_S,
};

use crate::image::{ImageBgr8, ImageGray8};
use crate::segment::{
    ExtremityLabel, OtherRegion, Segmentation, SkinBlob, OTHER_REGION_MIN_OF_LARGEST,
};
use crate::skeleton::{InitPoints, Joint, HAND_TIP_PER_STATURE, HEAD_TOP_PER_STATURE, JOINT_COUNT};

/// The recognised initial pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StartPose {
    /// Arms straight out, horizontal.
    T,
    /// Arms straight, about 45 degrees down.
    A,
    /// Arms along the body.
    Down,
}

/// Placed initial points.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoInit {
    /// Pixels, indexed by [`Joint::index`].
    pub points: [Vec2; JOINT_COUNT],
    /// 0..1 per joint: 0.9 for a point on direct evidence, 0.6 for one
    /// placed by proportions between evidence.
    pub confidence: [f32; JOINT_COUNT],
    /// 0..1 for the whole placement (the weakest of the pose's margins).
    pub overall: f32,
    pub pose: StartPose,
}

impl AutoInit {
    /// The points as the `init.json` type, at `frame`.
    pub fn to_init_points(&self, frame: u64) -> InitPoints {
        InitPoints {
            frame,
            points_in_image: self.points,
        }
    }
}

/// Why no initial points were placed (its `Display` is for `/status` and
/// the log).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("no person in view")]
    NoPerson,
    #[error("not still: held {held_s:.2} s of {needed_s:.2} s")]
    NotStill { held_s: f32, needed_s: f32 },
    #[error("arms not visible: {0}")]
    ArmsNotVisible(&'static str),
    #[error("feet outside the frame")]
    FeetOutsideFrame,
    #[error("head outside the frame")]
    HeadOutsideFrame,
    #[error("head not found above the face")]
    HeadNotFound,
    #[error("face not visible: face the camera")]
    FaceNotVisible,
    /// A person-sized foreground region beside the silhouette (see
    /// [`second_person`]); a second person touching the subject is one
    /// region with them and is not told apart.
    #[error("two people in view")]
    TwoPeople,
    #[error("not upright: body axis {axis_deg:.0} degrees from vertical")]
    NotUpright { axis_deg: f32 },
    #[error("crouching: {0}")]
    Crouching(&'static str),
    #[error("pose not recognised: {0}")]
    PoseNotRecognised(&'static str),
    #[error("pose not recognised: arms at {right_deg:.0} and {left_deg:.0} degrees below horizontal (T, A or arms down expected)")]
    ArmsInNoStartPose { right_deg: f32, left_deg: f32 },
}

/// Thresholds of [`place`] and, in `still`, of the [`StillnessDetector`]:
/// the `[autoinit]` section of the configuration. The defaults were chosen
/// on the tuning set (bandai clips, see `tests/it/autoinit.rs`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoInitConfig {
    /// Largest tilt of the principal axis from vertical, degrees: a person
    /// standing upright with the arms symmetric tilts less than 5; 15
    /// leaves room for a hip shift.
    pub max_tilt_deg: f32,
    /// Pixels the silhouette must keep from the frame's edges (a cut
    /// silhouette's edge lies on the frame's border).
    pub edge_margin_px: u32,
    /// Straight arms: the shoulder-to-hand distance is at least this share
    /// of the arm's length (a bent elbow of 60 degrees gives 0.87).
    pub min_arm_straightness: f32,
    /// Angle of the arm below horizontal, degrees, separating T from A ...
    pub t_max_deg: f32,
    /// ... and A from arms down.
    pub a_max_deg: f32,
    /// Both arms' angles below horizontal differ by at most this, degrees.
    pub max_arm_asymmetry_deg: f32,
    /// A knee farther than this share of the stature from its hip–ankle
    /// line is bent.
    pub max_knee_offset_of_height: f32,
    /// When the subject counts as still (`[autoinit.still]`).
    pub still: StillnessConfig,
}

impl Default for AutoInitConfig {
    fn default() -> Self {
        AutoInitConfig {
            max_tilt_deg: 15.0,
            edge_margin_px: 2,
            min_arm_straightness: 0.85,
            t_max_deg: 22.5,
            a_max_deg: 65.0,
            max_arm_asymmetry_deg: 25.0,
            max_knee_offset_of_height: 0.04,
            still: StillnessConfig::default(),
        }
    }
}

impl AutoInitConfig {
    /// Every out-of-range value, named.
    pub fn problems(&self) -> Vec<String> {
        let mut problems = Vec::new();
        let mut check = |ok: bool, what: String| {
            if !ok {
                problems.push(what);
            }
        };
        check(
            self.still.still_s.is_finite() && (0.0..=10.0).contains(&self.still.still_s),
            format!(
                "autoinit.still.still_s = {}: must be 0–10 s",
                self.still.still_s
            ),
        );
        for (key, v) in [
            ("still.max_step_change", self.still.max_step_change),
            ("still.max_drift_change", self.still.max_drift_change),
            ("min_arm_straightness", self.min_arm_straightness),
            ("max_knee_offset_of_height", self.max_knee_offset_of_height),
        ] {
            check(
                v.is_finite() && v > 0.0 && v <= 1.0,
                format!("autoinit.{key} = {v}: must be in (0, 1]"),
            );
        }
        for (key, v) in [
            ("max_tilt_deg", self.max_tilt_deg),
            ("max_arm_asymmetry_deg", self.max_arm_asymmetry_deg),
        ] {
            check(
                v.is_finite() && v > 0.0 && v < 90.0,
                format!("autoinit.{key} = {v}: must be in (0, 90) degrees"),
            );
        }
        check(
            self.t_max_deg > 0.0 && self.t_max_deg < self.a_max_deg && self.a_max_deg < 90.0,
            format!(
                "autoinit.t_max_deg = {}, a_max_deg = {}: need 0 < t_max_deg < a_max_deg < 90",
                self.t_max_deg, self.a_max_deg
            ),
        );
        problems
    }
}

// Heights above the sole, fractions of the stature H (Drillis & Contini
// 1966, as tabulated in Winter, Biomechanics and Motor Control of Human
// Movement, fig. 4.1).
/// Shoulder joint: the acromion stands at 0.818 H; the joint's centre
/// lies about 0.02 H below it (chosen on the tuning set: 2 % of H).
const SHOULDER_OF_HEIGHT: f32 = 0.798;
/// Hip joint (greater trochanter 0.530 H).
const HIP_OF_HEIGHT: f32 = 0.530;
/// Knee joint 0.285 H.
const KNEE_OF_HEIGHT: f32 = 0.285;
/// Ankle joint 0.039 H.
const ANKLE_OF_HEIGHT: f32 = 0.039;
/// Half the distance between the shoulder joints: the biacromial breadth
/// 0.259 H (Drillis & Contini) less the deltoid's thickness on each side
/// (about 0.03 H) gives joint centres about 0.2 H apart.
const SHOULDER_HALF_OF_HEIGHT: f32 = 0.065;
/// Half the distance between the hip joints: the hip breadth 0.191 H
/// (Drillis & Contini) less the trochanters' soft tissue gives joint
/// centres about 0.1 H apart; on the tuning set's start poses (T and arms
/// down, four bandai clips) the hip joints sat 0.0085 H nearer the middle
/// than that on every clip, so 0.0415.
const HIP_HALF_OF_HEIGHT: f32 = 0.0415;
/// Shoulder joint to hand centre of a straight arm: upper arm 0.186 H +
/// forearm 0.146 H + half the hand 0.054 H (Drillis & Contini).
const ARM_REACH_OF_HEIGHT: f32 = 0.186 + 0.146 + 0.054;
/// The elbow's share of the way from the shoulder to the hand centre:
/// 0.186 / 0.386 = 0.48 by the same segments, but on the tuning set's
/// start poses (T and arms down, four bandai clips) the elbow sat 1.5–1.8 %
/// of H nearer the shoulder than that on every clip (a longer forearm and
/// hand than the tables'), so 0.44.
const ELBOW_FRACTION: f32 = 0.44;
/// The base of the neck stands above the shoulder joints' centres by
/// about 0.025 H: the suprasternal notch is level with the acromion
/// (0.818 H, Drillis & Contini), the joints' centres 0.02 H lower, and
/// the skeletons' neck joint a little above the notch (tuning set).
const NECK_ABOVE_SHOULDER_OF_HEIGHT: f32 = 0.025;
/// Spine and Chest: 1/3 and 2/3 of the way from Hips to Neck (README, File
/// formats: Joints).
const SPINE_FRACTION: f32 = 1.0 / 3.0;
const CHEST_FRACTION: f32 = 2.0 / 3.0;
/// The face blob is looked for this far (share of H) below the head top:
/// the chin is at 0.13 H.
const FACE_REACH_OF_HEIGHT: f32 = 0.16;
/// Skin blobs smaller than this share of H^2 are noise: a hand is about
/// 0.1 H x 0.05 H = 0.005 H^2; a fifth of it is still a hand half hidden.
const MIN_HAND_AREA_OF_HEIGHT_SQ: f32 = 0.001;
/// The colour change between the clothes (the shirt's hem) is looked for
/// between these heights above the sole (shares of H): the waist is at
/// about 0.6 H, the crotch at 0.47 H.
const HEM_SEARCH_OF_HEIGHT: [f32; 2] = [0.47, 0.70];
/// Half the width (share of H) of the column band the hem is read in: the
/// torso's middle, clear of hanging hands (0.1 H out).
const HEM_BAND_HALF_OF_HEIGHT: f32 = 0.03;
/// Rows averaged on each side of a candidate hem row (share of H).
const HEM_WINDOW_OF_HEIGHT: f32 = 0.025;
/// Smallest mean colour change (sum of |dB|+|dG|+|dR|, 8-bit levels) that
/// counts as the hem: sensor noise averaged over the band is a few levels,
/// two garment colours differ by tens.
const HEM_MIN_CONTRAST: f32 = 30.0;
/// The hip joints stand this far (share of H) below the shirt's hem when
/// the shirt ends at the waist: the hem was at 0.57 H on the tuning set,
/// the true hip joints 0.04 H lower (trochanter 0.53 H, Drillis & Contini).
const HIP_BELOW_HEM_OF_HEIGHT: f32 = 0.04;
/// The hem gives the hips only if it agrees with the proportions within
/// this share of H.
const HEM_AGREEMENT_OF_HEIGHT: f32 = 0.06;
/// Confidence of a point on direct image evidence, of one from proportions
/// between evidence, and of one from proportions alone.
const CONF_EVIDENCE: f32 = 0.9;
const CONF_BETWEEN: f32 = 0.7;
const CONF_PROPORTION: f32 = 0.5;
/// A silhouette wider than this share of its height below the arms
/// (at the hips' height) with a face this small is crouching: a standing
/// person's hips are about 0.2 H wide, with hanging hands 0.35 H.
const MAX_HIP_ROW_WIDTH_OF_HEIGHT: f32 = 0.45;

/// The face's centre lies at least this far (share of H) below the head's
/// top: the head centre is 0.065 H below it (half the head's 0.13 H,
/// Drillis & Contini); less than 0.03 H means the top was lost.
const MIN_FACE_BELOW_TOP_OF_HEIGHT: f32 = 0.03;
/// The shoulders' tops are looked for in the columns this far (share of
/// H) to each side of the body's line: outside the head (half width
/// 0.05 H), over the shoulder joints (0.065 H out).
const SHOULDER_PROBE_OF_HEIGHT: f32 = 0.08;
/// The upper arm's radius (share of H): its breadth is about 0.055 H
/// (Drillis & Contini's circumference 0.17 H over pi); the joint lies
/// this far inside the shoulder's top and outer edge.
const ARM_RADIUS_OF_HEIGHT: f32 = 0.028;
/// A shoulder found in the silhouette is used only within this share of
/// H of where the proportions put it.
const SHOULDER_AGREEMENT_OF_HEIGHT: f32 = 0.08;
/// The hanging arms' outer edges are read this far (share of H) below
/// the shoulder joints: past the deltoid's round top.
const SHOULDER_EDGE_BELOW_OF_HEIGHT: f32 = 0.06;
/// A straight arm held out (T or A) is read at these fractions of the way
/// from the shoulder to the hand: past the armpit and the deltoid, short
/// of the hand.
const ARM_LINE_STATIONS: [f32; 6] = [0.35, 0.44, 0.53, 0.62, 0.71, 0.8];
/// The arm's run in a column is looked for this far (share of H) above and
/// below the line from the proportions' shoulder to the hand: the tables'
/// shoulder height misses skeletons with low shoulders by up to 0.07 H,
/// which is 0.045 H at the first station.
const ARM_LINE_SEARCH_OF_HEIGHT: f32 = 0.06;
/// A run thicker than this (share of H) is not the arm alone (it touches
/// the torso or the head): the arm is about 0.055 H thick, a sleeve more.
const ARM_LINE_MAX_THICKNESS_OF_HEIGHT: f32 = 0.09;
/// Fewest stations for an arm line.
const ARM_LINE_MIN_STATIONS: usize = 4;
/// A silhouette shorter than this (pixels) is too small to place 17
/// points on (a joint would be a pixel from the next).
const MIN_HEIGHT_PX: f32 = 40.0;
/// The face blob's centroid sits this far (share of H) below the head's
/// centre: the hair covers the top of the head, so the skin's centre is
/// lower (chosen on the tuning set: +1.2 % of H).
const FACE_BELOW_HEAD_CENTRE_OF_HEIGHT: f32 = 0.012;
/// The legs are told apart at this height above the silhouette's bottom
/// (share of the rough height): mid-shin, above the feet (which may touch)
/// and below the knees (0.285 H).
const SHIN_ROW_OF_HEIGHT: f32 = 0.15;
/// The ankle stands this far (share of the rough height) above its leg's
/// lowest pixel: the ankle's height 0.039 H (Drillis & Contini) plus the
/// foot's forward length seen from a camera above the feet, the toes
/// projecting lower than the heel (chosen on the tuning set, where the
/// true ankle was 0.085 H above the lowest pixel).
const ANKLE_ABOVE_LOWEST_OF_HEIGHT: f32 = 0.085;

/// A foreground region beside the silhouette is a second person when it
/// covers at least this share of the silhouette's area ... A person half
/// again as far from the camera as the subject covers 1 / 1.5^2 = 0.44 of
/// the subject's area, one twice as far 0.25; on the tuning set's
/// single-subject renders no other region reached 0.01 (shadow remnants,
/// hair, a cut-off hand), the bystander of `synth --second-person` 0.54 or
/// more (`tests/it/MEASUREMENTS.md`, "Other foreground regions"). The
/// segmentation lists regions down to [`OTHER_REGION_MIN_OF_LARGEST`].
const SECOND_PERSON_MIN_AREA_OF_SUBJECT: f64 = 0.1;
/// ... and its box is at least this share of the silhouette's height: a
/// person twice as far as the subject stands half as tall; a low object
/// moved in the room (a chair, a bag) is no person. On the same renders
/// the other regions stood at most 0.06 of the height, the bystander 0.78
/// or more.
const SECOND_PERSON_MIN_HEIGHT_OF_SUBJECT: f32 = 0.4;
const _: () = assert!(SECOND_PERSON_MIN_AREA_OF_SUBJECT >= OTHER_REGION_MIN_OF_LARGEST);

/// The largest foreground region of `seg` beside its silhouette (of
/// `subject_height_px`) that is person-sized:
/// [`SECOND_PERSON_MIN_AREA_OF_SUBJECT`] of its area and
/// [`SECOND_PERSON_MIN_HEIGHT_OF_SUBJECT`] of its height.
pub fn second_person(seg: &Segmentation, subject_height_px: f32) -> Option<&OtherRegion> {
    let min_area_px = SECOND_PERSON_MIN_AREA_OF_SUBJECT * seg.area_px as f64;
    let min_height_px = SECOND_PERSON_MIN_HEIGHT_OF_SUBJECT * subject_height_px;
    seg.other_regions.iter().find(|r| {
        let [_, y0, _, y1] = r.bbox_in_image;
        r.area_px >= min_area_px && y1.saturating_sub(y0) as f32 >= min_height_px
    })
}

/// A horizontal run of silhouette pixels `[start, end)`.
type Run = (u32, u32);

/// Runs of set pixels in row `y` between `x0` and `x1`.
fn row_runs(sil: &ImageGray8, y: u32, x0: u32, x1: u32) -> Vec<Run> {
    let mut runs = Vec::new();
    if y >= sil.height {
        return runs;
    }
    let row = &sil.data[(y * sil.width) as usize..((y + 1) * sil.width) as usize];
    let mut start = None;
    for x in x0..x1.min(sil.width) {
        let on = row[x as usize] >= 128;
        match (on, start) {
            (true, None) => start = Some(x),
            (false, Some(s)) => {
                runs.push((s, x));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, x1.min(sil.width)));
    }
    runs
}

/// The silhouette's box `[x0, y0, x1, y1]` (inclusive), from the contour.
fn contour_bbox(contour: &[Vec2]) -> Option<[f32; 4]> {
    let first = contour.first()?;
    let mut b = [first.x, first.y, first.x, first.y];
    for p in contour {
        b = [b[0].min(p.x), b[1].min(p.y), b[2].max(p.x), b[3].max(p.y)];
    }
    Some(b)
}

/// The centres of the two legs in the row `y`: the two widest runs, or the
/// one run split in two halves. Image-left first.
fn leg_centres(sil: &ImageGray8, y: f32, x0: u32, x1: u32, split_x: f32) -> Option<[Vec2; 2]> {
    let yi = y.round().max(0.0) as u32;
    let mut runs = row_runs(sil, yi, x0, x1);
    let yc = yi as f32 + 0.5;
    let centre = |r: &Run| (r.0 + r.1) as f32 / 2.0;
    match runs.len() {
        0 => None,
        1 => {
            let (a, b) = (runs[0].0 as f32, runs[0].1 as f32);
            let m = split_x.clamp(a, b);
            Some([Vec2::new((a + m) / 2.0, yc), Vec2::new((m + b) / 2.0, yc)])
        }
        _ => {
            runs.sort_by_key(|r| std::cmp::Reverse(r.1 - r.0));
            runs.truncate(2);
            runs.sort_by_key(|r| r.0);
            Some([
                Vec2::new(centre(&runs[0]), yc),
                Vec2::new(centre(&runs[1]), yc),
            ])
        }
    }
}

/// The top (pixel edge y) of the silhouette's run up the column through
/// `p`, over three columns (the highest).
fn column_top(sil: &ImageGray8, p: Vec2) -> f32 {
    let xc = p.x.max(0.0) as u32;
    let mut top = p.y;
    for x in xc.saturating_sub(1)..(xc + 2).min(sil.width) {
        let mut y = (p.y.max(0.0) as u32).min(sil.height.saturating_sub(1));
        while y > 0 && sil.get(x, y - 1) >= 128 {
            y -= 1;
        }
        top = top.min(y as f32);
    }
    top
}

/// The height (y) at column `at_x` of a straight arm held out from
/// `shoulder` to `hand`: the least-squares line through the middles of the
/// arm's runs down the columns at [`ARM_LINE_STATIONS`]. `None` when fewer
/// than [`ARM_LINE_MIN_STATIONS`] columns show the arm alone.
fn arm_line_y(
    sil: &ImageGray8,
    shoulder: Vec2,
    hand: Vec2,
    at_x: f32,
    height_px: f32,
) -> Option<f32> {
    let reach = ARM_LINE_SEARCH_OF_HEIGHT * height_px;
    let max_thick = ARM_LINE_MAX_THICKNESS_OF_HEIGHT * height_px;
    let mut centres = Vec::with_capacity(ARM_LINE_STATIONS.len());
    for s in ARM_LINE_STATIONS {
        let guide = shoulder.lerp(hand, s);
        if guide.x < 0.0 || guide.x >= sil.width as f32 {
            continue;
        }
        let x = guide.x as u32;
        let lo = (guide.y - reach).max(0.0) as u32;
        let hi = ((guide.y + reach) as u32).min(sil.height);
        // The run nearest the guide, whole (its ends may lie past the
        // search window).
        let on = |y: u32| sil.get(x, y) >= 128;
        let Some(y_on) = (lo..hi).filter(|&y| on(y)).min_by(|&a, &b| {
            (a as f32 - guide.y)
                .abs()
                .total_cmp(&(b as f32 - guide.y).abs())
        }) else {
            continue;
        };
        let mut top = y_on;
        while top > 0 && on(top - 1) {
            top -= 1;
        }
        let mut bottom = y_on + 1;
        while bottom < sil.height && on(bottom) {
            bottom += 1;
        }
        if (bottom - top) as f32 > max_thick {
            continue;
        }
        centres.push(Vec2::new(x as f32 + 0.5, 0.5 * (top + bottom) as f32));
    }
    if centres.len() < ARM_LINE_MIN_STATIONS {
        return None;
    }
    let n = centres.len() as f32;
    let mean = centres.iter().copied().sum::<Vec2>() / n;
    let (sxx, sxy) = centres.iter().fold((0.0f32, 0.0f32), |(sxx, sxy), c| {
        let d = *c - mean;
        (sxx + d.x * d.x, sxy + d.x * d.y)
    });
    if sxx <= f32::EPSILON {
        return None;
    }
    Some(mean.y + sxy / sxx * (at_x - mean.x))
}

/// The first silhouette pixel's top (y) down the column `x` below the
/// head: from `from_y`, past the head's pixels if the column crosses it,
/// to the first pixel after a gap, before `to_y`.
fn shoulder_top(sil: &ImageGray8, x: f32, from_y: f32, to_y: f32) -> Option<f32> {
    if x < 0.0 || x >= sil.width as f32 {
        return None;
    }
    let xi = x as u32;
    let mut seen_gap = false;
    for y in (from_y.max(0.0) as u32)..(to_y.min(sil.height as f32) as u32) {
        let on = sil.get(xi, y) >= 128;
        if !on {
            seen_gap = true;
        } else if seen_gap {
            return Some(y as f32);
        }
    }
    None
}

/// The two ankles, image-left first: the legs are told apart at the shin
/// row; each ankle is its leg's centre [`ANKLE_ABOVE_LOWEST_OF_HEIGHT`]
/// above that leg's lowest pixel.
fn ankles(
    sil: &ImageGray8,
    bottom_y: f32,
    rough_h: f32,
    x0: u32,
    x1: u32,
    split_x: f32,
) -> Option<[Vec2; 2]> {
    let shin_y = bottom_y - SHIN_ROW_OF_HEIGHT * rough_h;
    let shins = leg_centres(sil, shin_y, x0, x1, split_x)?;
    let reach = (0.5 * shins[0].distance(shins[1])).max(2.0);
    let mut out = [Vec2::ZERO; 2];
    for (k, shin) in shins.iter().enumerate() {
        let (xa, xb) = (
            (shin.x - reach).max(0.0) as u32,
            (shin.x + reach).ceil() as u32,
        );
        let xb = xb.min(sil.width);
        let mut lowest = shin.y as u32;
        for y in (shin.y as u32)..sil.height {
            if (xa..xb).any(|x| sil.get(x, y) >= 128) {
                lowest = y;
            } else {
                break;
            }
        }
        let ankle_y = lowest as f32 + 0.5 - ANKLE_ABOVE_LOWEST_OF_HEIGHT * rough_h;
        let legs = leg_centres(sil, ankle_y, x0, x1, split_x)?;
        out[k] = if k == 0 { legs[0] } else { legs[1] };
        // The run nearest this leg's shin when the legs part.
        out[k] = legs
            .iter()
            .copied()
            .min_by(|a, b| (a.x - shin.x).abs().total_cmp(&(b.x - shin.x).abs()))
            .unwrap_or(out[k]);
    }
    (out[0].x < out[1].x).then_some(out)
}

/// Mean BGR of the silhouette's pixels in row `y` between `xa` and `xb`.
fn row_mean_colour(
    frame: &ImageBgr8,
    sil: &ImageGray8,
    y: u32,
    xa: u32,
    xb: u32,
) -> Option<[f32; 3]> {
    let mut sum = [0.0f32; 3];
    let mut n = 0u32;
    for x in xa..xb.min(frame.width) {
        if sil.get(x, y) >= 128 {
            let p = frame.get(x, y);
            for c in 0..3 {
                sum[c] += p[c] as f32;
            }
            n += 1;
        }
    }
    (n > 0).then(|| sum.map(|s| s / n as f32))
}

/// The row (image y) of the strongest colour change down the torso's
/// middle between `y_from` and `y_to`, with its contrast.
fn hem_row(
    frame: &ImageBgr8,
    sil: &ImageGray8,
    centre_x: f32,
    [y_from, y_to]: [f32; 2],
    height_px: f32,
) -> Option<(f32, f32)> {
    let half = (HEM_BAND_HALF_OF_HEIGHT * height_px).max(1.0);
    let xa = (centre_x - half).max(0.0) as u32;
    let xb = (centre_x + half).ceil().max(0.0) as u32;
    let win = (HEM_WINDOW_OF_HEIGHT * height_px).round().max(1.0) as i64;
    let y0 = (y_from.round() as i64 - win).max(0);
    let y1 = (y_to.round() as i64 + win).min(sil.height as i64 - 1);
    if y1 <= y0 {
        return None;
    }
    let rows: Vec<Option<[f32; 3]>> = (y0..=y1)
        .map(|y| row_mean_colour(frame, sil, y as u32, xa, xb))
        .collect();
    let mean = |a: i64, b: i64| -> Option<[f32; 3]> {
        let mut s = [0.0f32; 3];
        let mut n = 0.0;
        for i in a..b {
            let c = rows.get((i - y0) as usize).copied().flatten()?;
            for k in 0..3 {
                s[k] += c[k];
            }
            n += 1.0;
        }
        (n > 0.0).then(|| s.map(|v| v / n))
    };
    let mut best: Option<(f32, f32)> = None;
    for y in (y0 + win)..=(y1 - win) {
        let (Some(above), Some(below)) = (mean(y - win, y), mean(y, y + win)) else {
            continue;
        };
        let c: f32 = (0..3).map(|k| (above[k] - below[k]).abs()).sum();
        if best.is_none_or(|(_, bc)| c > bc) {
            best = Some((y as f32, c));
        }
    }
    best
}

/// The face: the largest skin blob whose centre lies within
/// [`FACE_REACH_OF_HEIGHT`] below the head top and within a head's width
/// of it.
fn face_blob(blobs: &[SkinBlob], head_top: Vec2, height_px: f32) -> Option<&SkinBlob> {
    blobs
        .iter()
        .filter(|b| {
            let d = b.center_in_image - head_top;
            d.y > 0.0
                && d.y < FACE_REACH_OF_HEIGHT * height_px
                && d.x.abs() < HEAD_TOP_PER_STATURE * height_px
        })
        .max_by_key(|b| b.area_px)
}

/// Angle of `v` below the horizontal, degrees (positive down, image y).
fn below_horizontal_deg(v: Vec2) -> f32 {
    v.y.atan2(v.x.abs()).to_degrees()
}

/// One arm's hand centre: the skin blob on that side farthest from the
/// shoulder, else the hand extremity or the silhouette's point on that side
/// farthest from the shoulder (above the knees), moved back by half a hand.
fn hand_on_side(
    seg: &Segmentation,
    face: Option<&SkinBlob>,
    shoulder: Vec2,
    outward: f32,
    centre_x: f32,
    max_y: f32,
    height_px: f32,
) -> Option<(Vec2, f32)> {
    let min_area = MIN_HAND_AREA_OF_HEIGHT_SQ * height_px * height_px;
    let on_side = |p: Vec2| (p.x - centre_x) * outward > 0.0 && p.y < max_y;
    let blob = seg
        .skin_blobs
        .iter()
        .filter(|b| face.is_none_or(|f| *f != **b))
        .filter(|b| b.area_px as f32 >= min_area && on_side(b.distal_in_image))
        .max_by(|a, b| {
            a.distal_in_image
                .distance(shoulder)
                .total_cmp(&b.distal_in_image.distance(shoulder))
        });
    if let Some(b) = blob {
        return Some((b.distal_in_image, CONF_EVIDENCE));
    }
    let tip = seg
        .extremities
        .iter()
        .filter(|e| e.label == ExtremityLabel::Hand && on_side(e.point_in_image))
        .map(|e| e.point_in_image)
        .chain(seg.contour_in_image.iter().copied().filter(|p| on_side(*p)))
        .max_by(|a, b| a.distance(shoulder).total_cmp(&b.distance(shoulder)))?;
    let back = (shoulder - tip).normalize_or_zero() * HAND_TIP_PER_STATURE * height_px;
    Some((tip + back, CONF_BETWEEN))
}

/// Recognises the initial pose in `seg` (and `frame`, for the clothes'
/// colours) and places the 17 points, or says why not.
pub fn place(
    seg: &Segmentation,
    frame: &ImageBgr8,
    cfg: &AutoInitConfig,
) -> Result<AutoInit, Refusal> {
    let sil = &seg.silhouette;
    let (Some(_centroid), Some(axis_deg), Some(bbox)) = (
        seg.centroid_in_image,
        seg.axis_deg,
        contour_bbox(&seg.contour_in_image),
    ) else {
        return Err(Refusal::NoPerson);
    };
    if seg.area_px == 0 {
        return Err(Refusal::NoPerson);
    }
    // Before any test of the subject's pose: whoever else is in view may
    // be the one the user meant, and no pose of the subject settles it.
    if second_person(seg, bbox[3] - bbox[1] + 1.0).is_some() {
        return Err(Refusal::TwoPeople);
    }
    let m = cfg.edge_margin_px as f32;
    let (w, h) = (sil.width as f32, sil.height as f32);
    if bbox[1] < m {
        return Err(Refusal::HeadOutsideFrame);
    }
    if bbox[3] > h - 1.0 - m {
        return Err(Refusal::FeetOutsideFrame);
    }
    if bbox[0] < m || bbox[2] > w - 1.0 - m {
        return Err(Refusal::ArmsNotVisible("an arm leaves the frame"));
    }
    if axis_deg.abs() > cfg.max_tilt_deg {
        return Err(Refusal::NotUpright { axis_deg });
    }
    let head_top = seg
        .head_top_in_image
        .unwrap_or(Vec2::new((bbox[0] + bbox[2]) / 2.0, bbox[1]));
    // A first stature, head top to the silhouette's bottom; the ankles;
    // then the stature from the head top to the floor under the ankles
    // (as the tables measure it).
    let rough_h = bbox[3] + 0.5 - (head_top.y - 0.5);
    if rough_h < MIN_HEIGHT_PX {
        return Err(Refusal::NoPerson);
    }
    let face = face_blob(&seg.skin_blobs, head_top, rough_h).ok_or(Refusal::FaceNotVisible)?;
    // The head's top straight above the face: the contour's head top may
    // sit on a shoulder or a raised hand when the hair blends with the
    // background; the face must lie well below the top.
    let top_y = column_top(sil, face.center_in_image);
    if face.center_in_image.y - top_y < MIN_FACE_BELOW_TOP_OF_HEIGHT * rough_h {
        return Err(Refusal::HeadNotFound);
    }
    let rough_h = bbox[3] + 0.5 - top_y;
    let head = face.center_in_image - Vec2::Y * FACE_BELOW_HEAD_CENTRE_OF_HEIGHT * rough_h;
    let (x0, x1) = (bbox[0].max(0.0) as u32, (bbox[2] + 1.0) as u32);
    let ankles = ankles(sil, bbox[3], rough_h, x0, x1, head.x).ok_or(Refusal::FeetOutsideFrame)?;
    let mid_ankle = ankles[0].lerp(ankles[1], 0.5);
    let height_px = (mid_ankle.y - top_y) / (1.0 - ANKLE_OF_HEIGHT);
    let floor_y = top_y + height_px;
    let at = |frac: f32| floor_y - frac * height_px;
    // The body's vertical line: head centre to the ankles' midpoint.
    let line_x = |y: f32| {
        let t = (y - head.y) / (mid_ankle.y - head.y).max(1.0);
        head.x + t * (mid_ankle.x - head.x)
    };

    // Hips: the shirt's hem if it agrees with the proportions.
    let hip_prop = at(HIP_OF_HEIGHT);
    let hem = hem_row(
        frame,
        sil,
        line_x(hip_prop),
        [at(HEM_SEARCH_OF_HEIGHT[1]), at(HEM_SEARCH_OF_HEIGHT[0])],
        height_px,
    );
    let (hip_y, hip_conf) = match hem {
        Some((y, c)) if c >= HEM_MIN_CONTRAST => {
            let y = y + HIP_BELOW_HEM_OF_HEIGHT * height_px;
            if (y - hip_prop).abs() <= HEM_AGREEMENT_OF_HEIGHT * height_px {
                (y, CONF_EVIDENCE)
            } else {
                (hip_prop, CONF_PROPORTION)
            }
        }
        _ => (hip_prop, CONF_PROPORTION),
    };
    let hips = Vec2::new(line_x(hip_y), hip_y);
    let hip_half = HIP_HALF_OF_HEIGHT * height_px;
    // Image-left is the subject's right.
    let hip_r = hips - Vec2::X * hip_half;
    let hip_l = hips + Vec2::X * hip_half;

    let knee_y = at(KNEE_OF_HEIGHT);
    let knees = leg_centres(sil, knee_y, x0, x1, line_x(knee_y))
        .ok_or(Refusal::Crouching("no legs at knee height"))?;
    for (knee, hip, ankle) in [(knees[0], hip_r, ankles[0]), (knees[1], hip_l, ankles[1])] {
        let t = (knee.y - hip.y) / (ankle.y - hip.y).max(1.0);
        let on_line = hip.lerp(ankle, t);
        if (knee.x - on_line.x).abs() > cfg.max_knee_offset_of_height * height_px {
            return Err(Refusal::Crouching("knees bent"));
        }
    }
    // The pelvis's run (with any hands touching it; arms held apart are
    // runs of their own).
    let hip_row = row_runs(sil, hip_y.round().max(0.0) as u32, x0, x1);
    let pelvis = hip_row
        .iter()
        .find(|r| (r.0 as f32) <= hips.x && hips.x <= r.1 as f32);
    if let Some(r) = pelvis {
        if (r.1 - r.0) as f32 > MAX_HIP_ROW_WIDTH_OF_HEIGHT * height_px {
            return Err(Refusal::Crouching("silhouette too wide for its height"));
        }
    }

    // Shoulders and neck.
    let sh_prop = at(SHOULDER_OF_HEIGHT);
    let sh_tops = [-1.0f32, 1.0].map(|side| {
        let x = line_x(sh_prop) + side * SHOULDER_PROBE_OF_HEIGHT * height_px;
        shoulder_top(sil, x, head.y, at(HIP_OF_HEIGHT))
            .map(|t| t + ARM_RADIUS_OF_HEIGHT * height_px)
            .filter(|y| (y - sh_prop).abs() <= SHOULDER_AGREEMENT_OF_HEIGHT * height_px)
    });
    // The pose is told with the shoulders where the proportions put them
    // (the shoulders' tops are the arms' tops in a T, not the joints).
    let sh_y = sh_prop;
    let mut sh_conf = CONF_PROPORTION;
    let sh_x = line_x(sh_y);
    let sh_half = SHOULDER_HALF_OF_HEIGHT * height_px;
    let mut sh_r = Vec2::new(sh_x - sh_half, sh_y);
    let mut sh_l = Vec2::new(sh_x + sh_half, sh_y);
    let mut neck = Vec2::new(sh_x, sh_y - NECK_ABOVE_SHOULDER_OF_HEIGHT * height_px);

    // Hands, and the pose from the arms' angles.
    let max_hand_y = at(KNEE_OF_HEIGHT + 0.1);
    let hand_r = hand_on_side(
        seg,
        Some(face),
        sh_r,
        -1.0,
        line_x(sh_y),
        max_hand_y,
        height_px,
    )
    .ok_or(Refusal::ArmsNotVisible("no right hand"))?;
    let hand_l = hand_on_side(
        seg,
        Some(face),
        sh_l,
        1.0,
        line_x(sh_y),
        max_hand_y,
        height_px,
    )
    .ok_or(Refusal::ArmsNotVisible("no left hand"))?;
    let reach = ARM_REACH_OF_HEIGHT * height_px;
    let mut angles = [0.0f32; 2];
    for (k, (sh, (hand, _))) in [(sh_r, hand_r), (sh_l, hand_l)].into_iter().enumerate() {
        let v = hand - sh;
        if v.length() < cfg.min_arm_straightness * reach {
            return Err(Refusal::PoseNotRecognised("an arm is bent"));
        }
        angles[k] = below_horizontal_deg(v);
    }
    if (angles[0] - angles[1]).abs() > cfg.max_arm_asymmetry_deg {
        return Err(Refusal::ArmsInNoStartPose {
            right_deg: angles[0],
            left_deg: angles[1],
        });
    }
    let classify = |a: f32| {
        if a < -cfg.t_max_deg {
            None
        } else if a <= cfg.t_max_deg {
            Some(StartPose::T)
        } else if a <= cfg.a_max_deg {
            Some(StartPose::A)
        } else if a <= 100.0 {
            Some(StartPose::Down)
        } else {
            None
        }
    };
    let pose = match (classify(angles[0]), classify(angles[1])) {
        (Some(a), Some(b)) if a == b => a,
        _ => {
            return Err(Refusal::ArmsInNoStartPose {
                right_deg: angles[0],
                left_deg: angles[1],
            })
        }
    };

    // Arms held out (T, A): the straight arm's own line gives each
    // shoulder's height, when it agrees with the proportions (skeletons'
    // shoulders sit 0.02–0.07 H apart in height from the tables').
    if pose != StartPose::Down {
        for (sh, hand) in [(&mut sh_r, hand_r.0), (&mut sh_l, hand_l.0)] {
            if let Some(y) = arm_line_y(sil, *sh, hand, sh.x, height_px) {
                if (y - sh.y).abs() <= SHOULDER_AGREEMENT_OF_HEIGHT * height_px {
                    sh.y = y;
                    sh_conf = CONF_BETWEEN;
                }
            }
        }
    }
    // Arms down: the shoulders' tops give their height, and their outer
    // edges below give their spacing (the arms hang there), when they
    // agree with the proportions.
    if pose == StartPose::Down {
        if let [Some(a), Some(b)] = sh_tops {
            let y = 0.5 * (a + b);
            sh_r.y = y;
            sh_l.y = y;
            neck.y = y - NECK_ABOVE_SHOULDER_OF_HEIGHT * height_px;
            sh_conf = CONF_BETWEEN;
        }
        let row = (sh_r.y + SHOULDER_EDGE_BELOW_OF_HEIGHT * height_px)
            .round()
            .max(0.0) as u32;
        let runs = row_runs(sil, row, x0, x1);
        let r = ARM_RADIUS_OF_HEIGHT * height_px;
        if let (Some(a), Some(b)) = (runs.first(), runs.last()) {
            let (xr, xl) = (a.0 as f32 + r, b.1 as f32 - r);
            let ok = |x: f32, p: f32| (x - p).abs() <= SHOULDER_AGREEMENT_OF_HEIGHT * height_px;
            if ok(xr, sh_r.x) && ok(xl, sh_l.x) {
                sh_r.x = xr;
                sh_l.x = xl;
            }
        }
    }
    let mut points = [Vec2::ZERO; JOINT_COUNT];
    let mut conf = [CONF_PROPORTION; JOINT_COUNT];
    let mut put = |j: Joint, p: Vec2, c: f32| {
        points[j.index()] = p;
        conf[j.index()] = c;
    };
    put(Joint::Hips, hips, hip_conf);
    put(Joint::Neck, neck, CONF_BETWEEN);
    put(Joint::Spine, hips.lerp(neck, SPINE_FRACTION), CONF_BETWEEN);
    put(Joint::Chest, hips.lerp(neck, CHEST_FRACTION), CONF_BETWEEN);
    put(Joint::Head, head, CONF_EVIDENCE);
    put(Joint::RightUpperArm, sh_r, sh_conf);
    put(Joint::LeftUpperArm, sh_l, sh_conf);
    put(Joint::RightHand, hand_r.0, hand_r.1);
    put(Joint::LeftHand, hand_l.0, hand_l.1);
    put(
        Joint::RightLowerArm,
        sh_r.lerp(hand_r.0, ELBOW_FRACTION),
        CONF_BETWEEN,
    );
    put(
        Joint::LeftLowerArm,
        sh_l.lerp(hand_l.0, ELBOW_FRACTION),
        CONF_BETWEEN,
    );
    put(Joint::RightUpperLeg, hip_r, hip_conf.min(CONF_BETWEEN));
    put(Joint::LeftUpperLeg, hip_l, hip_conf.min(CONF_BETWEEN));
    put(Joint::RightLowerLeg, knees[0], CONF_BETWEEN);
    put(Joint::LeftLowerLeg, knees[1], CONF_BETWEEN);
    put(Joint::RightFoot, ankles[0], CONF_EVIDENCE);
    put(Joint::LeftFoot, ankles[1], CONF_EVIDENCE);

    // The weakest margin: the arm angle's distance from the class bounds.
    let bounds = match pose {
        StartPose::T => [-cfg.t_max_deg, cfg.t_max_deg],
        StartPose::A => [cfg.t_max_deg, cfg.a_max_deg],
        StartPose::Down => [cfg.a_max_deg, 100.0],
    };
    let margin = angles
        .iter()
        .map(|a| ((a - bounds[0]).min(bounds[1] - a) / 10.0).clamp(0.0, 1.0))
        .fold(1.0f32, f32::min);
    let overall = margin.min(conf.iter().sum::<f32>() / JOINT_COUNT as f32 / CONF_EVIDENCE);
    Ok(AutoInit {
        points,
        confidence: conf,
        overall,
        pose,
    })
}
