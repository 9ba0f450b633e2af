//! Skin blobs and their association with the face and the two hands over
//! time (seed step 2b), with the seed's failure case, a hand over the face,
//! detected and reported instead of mis-assigned.

use glam::Vec2;
use serde::{Deserialize, Serialize};

use super::SegmentError;
use crate::image::ImageGray8;

/// What a skin blob was associated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkinLabel {
    Face,
    LeftHand,
    RightHand,
    /// The face with one or both hands over it: one blob, positions of the
    /// hands unknown (the seed's failure case).
    FaceAndHand,
    /// A skin-coloured blob matching none of them (bare forearm, knee…).
    Other,
}

impl SkinLabel {
    /// The label's name in every JSON output (its serde name).
    pub const fn name(self) -> &'static str {
        match self {
            SkinLabel::Face => "face",
            SkinLabel::LeftHand => "left_hand",
            SkinLabel::RightHand => "right_hand",
            SkinLabel::FaceAndHand => "face_and_hand",
            SkinLabel::Other => "other",
        }
    }
}

/// One connected skin region inside the silhouette.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinBlob {
    pub label: SkinLabel,
    /// Centroid, pixels (pixel centres at +0.5).
    pub center_in_image: Vec2,
    /// Mean of the blob's pixels within the hand's length of its pixel
    /// farthest from the body: the hand's centre when a bare forearm and
    /// the hand make one blob (about the centroid for a compact blob).
    pub distal_in_image: Vec2,
    /// Pixel count.
    pub area_px: u32,
    /// Bounding box `[x, y, width, height]`, pixels.
    pub bbox: [u32; 4],
}

/// Association parameters (see [`super::SegmentConfig`] for the defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinTrackParams {
    /// Farthest a blob may be from a target's prediction, pixels.
    pub max_jump_px: f32,
    /// Largest ratio between a blob's area and a target's reference area,
    /// either way.
    pub max_area_ratio: f32,
    /// A face blob at least this multiple of the face's reference area,
    /// with a hand missing near it, is a merged face and hand.
    pub merge_area_ratio: f32,
}

/// Most blobs considered per frame, largest first: the association tries
/// every assignment of three targets, so this bounds the work (8 blobs:
/// 9^3 = 729 combinations) while leaving room for forearms and noise.
const MAX_BLOBS: usize = 8;
/// Cost of leaving a target unassigned, in units of (distance / gate)^2:
/// a blob at the gate distance is as good as none.
const MISS_COST: f32 = 1.0;
/// Weight of the log area ratio in the cost: a blob twice the expected
/// size costs as much as one at 0.7 of the gate distance (ln 2 ≈ 0.69).
const AREA_COST_WEIGHT: f32 = 1.0;
/// Share of a track's velocity kept in the prediction: halving it damps the
/// effect of one noisy centre.
const VELOCITY_KEEP: f32 = 0.5;
/// Reference areas adapt this fast to the tracked blobs (per frame), so
/// that slow changes of apparent size (turning, approaching) are followed.
const AREA_ADAPT_RATE: f32 = 0.05;
/// A track that finds no blob widens its gate by one jump per missed frame,
/// up to this many jumps: a hand whose blob was lost for a frame or two
/// (shrunk by a skin-coloured background, or hidden) has moved on by then,
/// and a fixed gate would never find it again. Four jumps (0.8 of the
/// height by default) reach anywhere an arm can put the hand.
const MAX_GATE_JUMPS: f32 = 4.0;
/// A missing hand whose prediction lies within this many face radii
/// (sqrt(area/pi)) of the face blob centre is taken to be over the face.
const MERGE_RADII: f32 = 2.5;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Track {
    position: Vec2,
    velocity: Vec2,
    reference_area: f32,
    /// Frames in a row without a blob (not counting a hand over the face,
    /// whose place is known).
    missed_frames: u32,
}

impl Track {
    fn predicted(&self) -> Vec2 {
        self.position + VELOCITY_KEEP * self.velocity
    }

    /// How far from its prediction this track takes a blob.
    fn gate_px(&self, p: &SkinTrackParams) -> f32 {
        p.max_jump_px * (1.0 + self.missed_frames as f32).min(MAX_GATE_JUMPS)
    }
}

/// Face and hand tracks across frames.
#[derive(Debug, Clone, Default)]
pub struct SkinTracker {
    /// Face, left hand, right hand.
    tracks: [Option<Track>; 3],
    components: Components,
}

const TARGET_LABELS: [SkinLabel; 3] = [SkinLabel::Face, SkinLabel::LeftHand, SkinLabel::RightHand];

impl SkinTracker {
    /// Starts the tracks at known positions and areas (the initial frame).
    pub fn start(&mut self, positions: [Vec2; 3], areas: [f32; 3]) {
        for k in 0..3 {
            self.tracks[k] = Some(Track {
                position: positions[k],
                velocity: Vec2::ZERO,
                reference_area: areas[k],
                missed_frames: 0,
            });
        }
    }

    /// Whether [`SkinTracker::start`] was called.
    pub fn started(&self) -> bool {
        self.tracks.iter().all(Option::is_some)
    }

    /// Connected skin regions of `skin_mask` of at least `min_area_px`,
    /// largest first, labelled [`SkinLabel::Other`]; their distal points are
    /// taken away from `body_centre` over `hand_length_px`. Only the box
    /// `roi` = `[x, y, width, height]` is searched (the silhouette's box:
    /// a sixth of the frame or so).
    pub fn find_blobs(
        &mut self,
        skin_mask: &ImageGray8,
        roi: [u32; 4],
        min_area_px: u32,
        body_centre: Vec2,
        hand_length_px: f32,
    ) -> Result<Vec<SkinBlob>, SegmentError> {
        let rx = roi[0].min(skin_mask.width);
        let ry = roi[1].min(skin_mask.height);
        let rw = roi[2].min(skin_mask.width - rx);
        let rh = roi[3].min(skin_mask.height - ry);
        if rw == 0 || rh == 0 {
            return Ok(Vec::new());
        }
        let offset = Vec2::new(rx as f32, ry as f32);
        let from = body_centre - offset;
        self.components.label(skin_mask, [rx, ry, rx + rw, ry + rh]);
        let mut blobs = Vec::new();
        for id in 0..self.components.count() {
            let stats = self.components.stats(id);
            if stats.area < min_area_px as u64 {
                continue;
            }
            let n = stats.area as f64;
            let (cx, cy) = (stats.sum_x as f64 / n, stats.sum_y as f64 / n);
            let center = Vec2::new(cx as f32 + 0.5, cy as f32 + 0.5) + offset;
            let distal = self
                .components
                .distal_point(id, from, hand_length_px)
                .map_or(center, |q| q + offset);
            let [bx0, by0, bx1, by1] = stats.bbox;
            blobs.push(SkinBlob {
                label: SkinLabel::Other,
                center_in_image: center,
                distal_in_image: distal,
                area_px: stats.area as u32,
                bbox: [bx0 + rx, by0 + ry, bx1 - bx0, by1 - by0],
            });
        }
        blobs.sort_by_key(|b| std::cmp::Reverse(b.area_px));
        Ok(blobs)
    }

    /// Labels `blobs` as face / left hand / right hand by the cheapest
    /// joint assignment to the tracks' predictions, detects a merged face
    /// and hand, and advances the tracks. Returns whether a merge was
    /// detected. Without started tracks the blobs stay `Other`.
    pub fn associate(&mut self, blobs: &mut [SkinBlob], p: &SkinTrackParams) -> bool {
        let [Some(face), Some(left), Some(right)] = self.tracks else {
            return false;
        };
        let tracks = [face, left, right];
        let considered = blobs.len().min(MAX_BLOBS);
        let choice = best_assignment(&tracks, &blobs[..considered], p);

        let mut merged = false;
        let mut over_face = [false; 3];
        if let Some(fi) = choice[0] {
            let face_blob = blobs[fi];
            let face_radius = (tracks[0].reference_area / std::f32::consts::PI).sqrt();
            let grown = face_blob.area_px as f32 >= p.merge_area_ratio * tracks[0].reference_area;
            for hand in 1..3 {
                let near = tracks[hand].predicted().distance(face_blob.center_in_image)
                    <= MERGE_RADII * face_radius;
                if choice[hand].is_none() && near && grown {
                    merged = true;
                    over_face[hand] = true;
                }
            }
        }

        for (k, slot) in choice.iter().enumerate() {
            let Some(track) = self.tracks[k].as_mut() else {
                continue;
            };
            match slot {
                Some(bi) if !(merged && k == 0) => {
                    let blob = &mut blobs[*bi];
                    blob.label = TARGET_LABELS[k];
                    let at = target_point(k, blob);
                    track.velocity = at - track.position;
                    track.position = at;
                    track.missed_frames = 0;
                    track.reference_area +=
                        AREA_ADAPT_RATE * (blob.area_px as f32 - track.reference_area);
                }
                Some(bi) => {
                    // The merged blob: the face centre is biased by the hand,
                    // so the face track holds still.
                    blobs[*bi].label = SkinLabel::FaceAndHand;
                    track.velocity = Vec2::ZERO;
                }
                None if over_face[k] => {
                    // Over the face: it is where the face is, so the gate
                    // stays narrow and no forearm nearby is taken for it.
                    track.position = track.predicted();
                    track.velocity = Vec2::ZERO;
                }
                None => {
                    // Not seen: coast on a decaying velocity and look wider.
                    track.position = track.predicted();
                    track.velocity *= VELOCITY_KEEP;
                    track.missed_frames += 1;
                }
            }
        }
        merged
    }

    /// Current estimates of face, left hand and right hand.
    pub fn positions(&self) -> [Option<Vec2>; 3] {
        self.tracks.map(|t| t.map(|t| t.position))
    }

    /// Where each hand seen in the last frame may be in the next one, as a
    /// disc: one full step of its velocity on, with its blob's radius plus
    /// half the step around that (a hand speeding up or slowing down).
    /// `None` for a hand not seen or at rest (within `min_step_px` a frame),
    /// which the previous silhouette covers. A fast hand outruns that
    /// silhouette's reach, and its blob, pale against a wall of its own
    /// colour, would be lost for the weak test's want of a neighbour.
    pub fn hand_discs(&self, min_step_px: f32) -> [Option<(Vec2, f32)>; 2] {
        [1, 2].map(|k| {
            let t = self.tracks[k]?;
            let step = t.velocity.length();
            (t.missed_frames == 0 && step > min_step_px).then(|| {
                let radius = (t.reference_area.max(0.0) / std::f32::consts::PI).sqrt();
                (t.position + t.velocity, radius + 0.5 * step)
            })
        })
    }
}

/// Where target `k` (0 face, 1 and 2 hands) is in a blob: the face at the
/// centroid, a hand at the distal point.
fn target_point(k: usize, b: &SkinBlob) -> Vec2 {
    if k == 0 {
        b.center_in_image
    } else {
        b.distal_in_image
    }
}

impl SkinBlob {
    /// The position this blob stands for: the hand centre (distal point)
    /// for a hand, the centroid otherwise.
    pub fn position_in_image(&self) -> Vec2 {
        match self.label {
            SkinLabel::LeftHand | SkinLabel::RightHand => self.distal_in_image,
            _ => self.center_in_image,
        }
    }
}

/// For each target (face, left, right) the blob index it gets, or none:
/// the lowest-cost assignment with distinct blobs.
fn best_assignment(
    tracks: &[Track; 3],
    blobs: &[SkinBlob],
    p: &SkinTrackParams,
) -> [Option<usize>; 3] {
    let cost = |k: usize, t: &Track, b: &SkinBlob| -> Option<f32> {
        let d = t.predicted().distance(target_point(k, b)) / t.gate_px(p);
        let ratio = b.area_px as f32 / t.reference_area.max(1.0);
        if d > 1.0 || ratio > p.max_area_ratio || ratio * p.max_area_ratio < 1.0 {
            return None;
        }
        Some(d * d + AREA_COST_WEIGHT * ratio.ln().powi(2))
    };
    let options = blobs.len() + 1;
    let mut best = (f32::INFINITY, [None; 3]);
    for combo in 0..options.pow(3) {
        let pick = [
            combo % options,
            (combo / options) % options,
            combo / (options * options),
        ]
        .map(|i| i.checked_sub(1));
        let distinct = (0..3).all(|a| (a + 1..3).all(|b| pick[a].is_none() || pick[a] != pick[b]));
        if !distinct {
            continue;
        }
        let mut total = 0.0;
        let mut feasible = true;
        for k in 0..3 {
            match pick[k] {
                None => total += MISS_COST,
                Some(bi) => match cost(k, &tracks[k], &blobs[bi]) {
                    Some(c) => total += c,
                    None => feasible = false,
                },
            }
        }
        if feasible && total < best.0 {
            best = (total, pick);
        }
    }
    best.1
}

/// A run of set pixels in one row of the labelled box: `[x0, x1)` at `y`
/// (box coordinates), and its provisional component.
#[derive(Debug, Clone, Copy)]
struct Run {
    y: u32,
    x0: u32,
    x1: u32,
    parent: u32,
}

/// Pixel count, coordinate sums and box `[x0, y0, x1, y1)` of a component,
/// box coordinates.
#[derive(Debug, Clone, Copy)]
struct ComponentStats {
    area: u64,
    sum_x: u64,
    sum_y: u64,
    bbox: [u32; 4],
}

/// 8-connected components of a mask from its runs of set pixels (union-find
/// over runs): a skin mask is a few thousand pixels in a few hundred runs,
/// where a per-pixel labelling (OpenCV's) costs in proportion to the box.
/// Components are numbered in raster order of their first pixel.
#[derive(Debug, Clone, Default)]
struct Components {
    runs: Vec<Run>,
    /// Component number of each run.
    component_of_run: Vec<u32>,
    stats: Vec<ComponentStats>,
}

impl Components {
    /// Labels the set pixels of `mask` inside `bbox` (`[x0, y0, x1, y1)`,
    /// within the mask).
    fn label(&mut self, mask: &ImageGray8, bbox: [u32; 4]) {
        self.runs.clear();
        self.stats.clear();
        self.component_of_run.clear();
        let w = mask.width as usize;
        let [bx0, by0, bx1, by1] = bbox.map(|v| v as usize);
        // Runs of the previous row: `self.runs[prev_start..row_start]`.
        let mut prev_start = 0;
        for y in by0..by1 {
            let row = &mask.data[y * w + bx0..y * w + bx1];
            let row_start = self.runs.len();
            let mut x = 0;
            while let Some(start) = row[x..].iter().position(|&v| v != 0) {
                let x0 = x + start;
                let len = row[x0..]
                    .iter()
                    .position(|&v| v == 0)
                    .unwrap_or(row.len() - x0);
                x = x0 + len;
                let me = self.runs.len() as u32;
                self.runs.push(Run {
                    y: (y - by0) as u32,
                    x0: x0 as u32,
                    x1: x as u32,
                    parent: me,
                });
                // 8-connected: runs of the row above that overlap
                // [x0 - 1, x1 + 1).
                for k in prev_start..row_start {
                    let above = self.runs[k];
                    if above.x1 + 1 > x0 as u32 && above.x0 < x as u32 + 1 {
                        self.union(k as u32, me);
                    }
                }
                if x >= row.len() {
                    break;
                }
            }
            prev_start = row_start;
        }
        // Roots are the earliest run of their component: number the
        // components in that order, then sum their runs.
        for k in 0..self.runs.len() {
            let root = self.find(k as u32) as usize;
            let id = if root == k {
                self.stats.push(ComponentStats {
                    area: 0,
                    sum_x: 0,
                    sum_y: 0,
                    bbox: [u32::MAX, u32::MAX, 0, 0],
                });
                (self.stats.len() - 1) as u32
            } else {
                self.component_of_run[root]
            };
            self.component_of_run.push(id);
            let r = self.runs[k];
            let st = &mut self.stats[id as usize];
            let len = (r.x1 - r.x0) as u64;
            st.area += len;
            // Sum of x0..x1.
            st.sum_x += (r.x0 as u64 + r.x1 as u64 - 1) * len / 2;
            st.sum_y += r.y as u64 * len;
            st.bbox = [
                st.bbox[0].min(r.x0),
                st.bbox[1].min(r.y),
                st.bbox[2].max(r.x1),
                st.bbox[3].max(r.y + 1),
            ];
        }
    }

    fn find(&mut self, mut k: u32) -> u32 {
        while self.runs[k as usize].parent != k {
            let parent = self.runs[k as usize].parent;
            // Path halving.
            self.runs[k as usize].parent = self.runs[parent as usize].parent;
            k = parent;
        }
        k
    }

    /// Joins two runs' components under the earlier root.
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.runs[hi as usize].parent = lo;
        }
    }

    fn count(&self) -> usize {
        self.stats.len()
    }

    fn stats(&self, id: usize) -> ComponentStats {
        self.stats[id]
    }

    /// Pixel centres of component `id` in raster order.
    fn pixels(&self, id: usize) -> impl Iterator<Item = Vec2> + '_ {
        self.runs
            .iter()
            .zip(&self.component_of_run)
            .filter(move |(_, &c)| c as usize == id)
            .flat_map(|(r, _)| {
                (r.x0..r.x1).map(move |x| Vec2::new(x as f32 + 0.5, r.y as f32 + 0.5))
            })
    }

    /// Mean of component `id`'s pixels within `reach_px` of its pixel
    /// farthest from `from` (box coordinates).
    fn distal_point(&self, id: usize, from: Vec2, reach_px: f32) -> Option<Vec2> {
        let far = self
            .pixels(id)
            .max_by(|a, b| a.distance(from).total_cmp(&b.distance(from)))?;
        let (sum, n) = self
            .pixels(id)
            .filter(|q| q.distance(far) <= reach_px)
            .fold((Vec2::ZERO, 0u32), |(s, n), q| (s + q, n + 1));
        (n > 0).then(|| sum / n as f32)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn label_names_are_the_serde_names() {
        use super::SkinLabel::*;
        for label in [Face, LeftHand, RightHand, FaceAndHand, Other] {
            let serde_name = serde_json::to_value(label).expect("json");
            assert_eq!(serde_name.as_str(), Some(label.name()));
        }
    }

    use super::*;
    use crate::segment::cv::test_draw;

    const P: SkinTrackParams = SkinTrackParams {
        max_jump_px: 60.0,
        max_area_ratio: 3.0,
        merge_area_ratio: 1.1,
    };

    fn blob(x: f32, y: f32, area: u32) -> SkinBlob {
        SkinBlob {
            label: SkinLabel::Other,
            center_in_image: Vec2::new(x, y),
            distal_in_image: Vec2::new(x, y),
            area_px: area,
            bbox: [0; 4],
        }
    }

    fn tracker() -> SkinTracker {
        let mut t = SkinTracker::default();
        // Face at top centre; the subject's left hand on the image right.
        t.start(
            [
                Vec2::new(100.0, 40.0),
                Vec2::new(160.0, 120.0),
                Vec2::new(40.0, 120.0),
            ],
            [600.0, 150.0, 150.0],
        );
        t
    }

    #[test]
    fn finds_blobs_largest_first_and_drops_specks() {
        let mut m = ImageGray8::new(100, 80);
        test_draw::disc(&mut m, 30, 30, 10);
        test_draw::disc(&mut m, 70, 50, 5);
        m.set(90, 5, 255);
        let mut t = SkinTracker::default();
        let blobs = t
            .find_blobs(&m, [0, 0, 100, 80], 20, Vec2::new(50.0, 40.0), 6.0)
            .expect("blobs");
        // The same within a box around them, offsets restored.
        let boxed = t
            .find_blobs(&m, [15, 10, 70, 55], 20, Vec2::new(50.0, 40.0), 6.0)
            .expect("blobs");
        assert_eq!(boxed, blobs);
        assert_eq!(blobs.len(), 2);
        assert!(blobs[0].area_px > blobs[1].area_px);
        assert!((blobs[0].center_in_image - Vec2::new(30.5, 30.5)).length() < 0.1);
        assert_eq!(blobs[1].bbox, [65, 45, 11, 11]);
    }

    /// The run labelling agrees with OpenCV's 8-connected labelling (areas,
    /// centroids, boxes) on random speckle masks, where components touch
    /// only diagonally, merge late (U shapes) and meet the box's edges.
    #[test]
    fn run_labelling_matches_opencv() {
        use opencv::core::{Mat, Rect};
        use opencv::imgproc;
        use opencv::prelude::*;
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for density in [0.2f64, 0.4, 0.55] {
            let (w, h) = (57u32, 41u32);
            let mut m = ImageGray8::new(w, h);
            for v in m.data.iter_mut() {
                *v = if rng.random_bool(density) { 255 } else { 0 };
            }
            let roi = [3u32, 2, 50, 37];
            let mut c = Components::default();
            c.label(&m, [roi[0], roi[1], roi[0] + roi[2], roi[1] + roi[3]]);
            let full = crate::segment::cv::gray_view(&m).expect("view");
            let rect = Rect::new(roi[0] as i32, roi[1] as i32, roi[2] as i32, roi[3] as i32);
            let view = Mat::roi(&full, rect).expect("roi");
            let (mut labels, mut stats, mut centroids) =
                (Mat::default(), Mat::default(), Mat::default());
            let n = imgproc::connected_components_with_stats(
                &view,
                &mut labels,
                &mut stats,
                &mut centroids,
                8,
                opencv::core::CV_32S,
            )
            .expect("labelling");
            let mut want: Vec<(i32, [i32; 4], [i64; 2])> = (1..n)
                .map(|i| {
                    let st = |k: i32| *stats.at_2d::<i32>(i, k).expect("stat");
                    let c = centroids.at_row::<f64>(i).expect("centroid");
                    (
                        st(imgproc::CC_STAT_AREA),
                        [
                            st(imgproc::CC_STAT_LEFT),
                            st(imgproc::CC_STAT_TOP),
                            st(imgproc::CC_STAT_WIDTH),
                            st(imgproc::CC_STAT_HEIGHT),
                        ],
                        [(c[0] * 1e6).round() as i64, (c[1] * 1e6).round() as i64],
                    )
                })
                .collect();
            let mut got: Vec<(i32, [i32; 4], [i64; 2])> = (0..c.count())
                .map(|id| {
                    let st = c.stats(id);
                    let [x0, y0, x1, y1] = st.bbox.map(|v| v as i32);
                    let n = st.area as f64;
                    (
                        st.area as i32,
                        [x0, y0, x1 - x0, y1 - y0],
                        [
                            (st.sum_x as f64 / n * 1e6).round() as i64,
                            (st.sum_y as f64 / n * 1e6).round() as i64,
                        ],
                    )
                })
                .collect();
            want.sort_unstable();
            got.sort_unstable();
            assert!(
                want.len() >= 3,
                "density {density}: {} components",
                want.len()
            );
            assert_eq!(got, want, "density {density}");
        }
    }

    #[test]
    fn distal_point_of_forearm_and_hand_is_the_hand() {
        // A bare forearm from (20, 40) to (80, 40) ending in a hand disc.
        let mut m = ImageGray8::new(100, 80);
        for y in 37..44 {
            for x in 20..80 {
                m.set(x, y, 255);
            }
        }
        test_draw::disc(&mut m, 84, 40, 6);
        let mut t = SkinTracker::default();
        let blobs = t
            .find_blobs(&m, [10, 20, 90, 40], 20, Vec2::new(0.0, 40.0), 14.0)
            .expect("blobs");
        assert_eq!(blobs.len(), 1);
        let b = blobs[0];
        assert!(
            b.center_in_image.x < 60.0,
            "centroid mid-forearm: {}",
            b.center_in_image
        );
        assert!(
            (b.distal_in_image - Vec2::new(84.5, 40.5)).length() < 4.0,
            "{}",
            b.distal_in_image
        );
    }

    #[test]
    fn nearest_consistent_assignment_over_frames() {
        let mut t = tracker();
        // Hands moving up, a stray forearm blob in between.
        for step in 0..5 {
            let dy = step as f32 * 10.0;
            let mut blobs = vec![
                blob(100.0, 41.0, 610),
                blob(42.0, 120.0 - dy, 160),
                blob(158.0, 120.0 - dy, 140),
                blob(100.0, 140.0, 90),
            ];
            assert!(!t.associate(&mut blobs, &P));
            let labels: Vec<SkinLabel> = blobs.iter().map(|b| b.label).collect();
            assert_eq!(
                labels,
                vec![
                    SkinLabel::Face,
                    SkinLabel::RightHand,
                    SkinLabel::LeftHand,
                    SkinLabel::Other
                ]
            );
        }
        let [_, left, _] = t.positions();
        assert!((left.expect("left") - Vec2::new(158.0, 80.0)).length() < 0.1);
    }

    #[test]
    fn hand_over_face_is_reported_not_misassigned() {
        let mut t = tracker();
        // The left hand approaches the face...
        for (x, y) in [(150.0, 90.0), (130.0, 60.0), (115.0, 48.0)] {
            let mut blobs = vec![
                blob(100.0, 40.0, 600),
                blob(x, y, 150),
                blob(40.0, 120.0, 150),
            ];
            assert!(!t.associate(&mut blobs, &P));
            assert_eq!(blobs[1].label, SkinLabel::LeftHand);
        }
        // ...and merges with it: one bigger blob.
        let mut blobs = vec![blob(104.0, 42.0, 760), blob(40.0, 120.0, 150)];
        assert!(t.associate(&mut blobs, &P));
        assert_eq!(blobs[0].label, SkinLabel::FaceAndHand);
        assert_eq!(blobs[1].label, SkinLabel::RightHand);
        // The face track did not follow the biased centre.
        let [face, _, _] = t.positions();
        assert_eq!(face, Some(Vec2::new(100.0, 40.0)));
        // The hand separates again and is picked up.
        let mut blobs = vec![
            blob(100.0, 40.0, 600),
            blob(128.0, 58.0, 150),
            blob(40.0, 120.0, 150),
        ];
        assert!(!t.associate(&mut blobs, &P));
        assert_eq!(blobs[1].label, SkinLabel::LeftHand);
    }

    #[test]
    fn hand_gone_away_from_face_is_not_a_merge() {
        let mut t = tracker();
        // Left hand hidden behind the body, face normal size.
        let mut blobs = vec![blob(100.0, 40.0, 600), blob(40.0, 120.0, 150)];
        assert!(!t.associate(&mut blobs, &P));
        assert_eq!(blobs[0].label, SkinLabel::Face);
        // A far-away blob is not taken for the left hand (beyond the gate).
        let mut blobs = vec![blob(100.0, 40.0, 600), blob(300.0, 300.0, 150)];
        t.associate(&mut blobs, &P);
        assert_eq!(blobs[1].label, SkinLabel::Other);
    }

    /// A hand moving fast whose blob vanishes for two frames (shrunk by a
    /// skin-coloured wall) is picked up again where it went, beyond the
    /// one-frame gate from where it was lost.
    #[test]
    fn lost_hand_is_found_again_beyond_one_jump() {
        let mut t = tracker();
        let left = || blob(160.0, 120.0, 150);
        for step in 1..=3 {
            let y = 120.0 - 20.0 * step as f32;
            let mut blobs = vec![blob(100.0, 40.0, 600), blob(40.0, y, 150), left()];
            t.associate(&mut blobs, &P);
            assert_eq!(blobs[1].label, SkinLabel::RightHand, "step {step}");
        }
        for _ in 0..2 {
            let mut blobs = vec![blob(100.0, 40.0, 600), left()];
            t.associate(&mut blobs, &P);
        }
        // Lost at y = 60 moving up 20 px per frame; after two more frames
        // it shows 90 px from there: more than the 60 px gate.
        let mut blobs = vec![blob(100.0, 40.0, 600), blob(45.0, -30.0, 150), left()];
        t.associate(&mut blobs, &P);
        assert_eq!(blobs[1].label, SkinLabel::RightHand);
        // Found, the gate is narrow again.
        let mut blobs = vec![blob(100.0, 40.0, 600), blob(45.0, 60.0, 150), left()];
        t.associate(&mut blobs, &P);
        assert_eq!(blobs[1].label, SkinLabel::Other);
    }

    #[test]
    fn a_fast_hand_is_looked_for_one_step_on() {
        let mut t = tracker();
        assert_eq!(t.hand_discs(5.0), [None, None], "at rest");
        let left = || blob(160.0, 120.0, 150);
        let mut blobs = vec![blob(100.0, 40.0, 600), blob(40.0, 96.0, 150), left()];
        t.associate(&mut blobs, &P);
        assert_eq!(blobs[1].label, SkinLabel::RightHand);
        let [l, r] = t.hand_discs(5.0);
        assert_eq!(l, None, "the left hand did not move");
        let (centre, radius) = r.expect("the right hand moved 24 px");
        assert!(centre.distance(Vec2::new(40.0, 72.0)) < 1e-3, "{centre}");
        // The blob's radius, sqrt(150 / pi) = 6.9, and half the step.
        assert!((radius - (6.91 + 12.0)).abs() < 0.05, "{radius}");
        // Not seen in a frame: no disc.
        let mut blobs = vec![blob(100.0, 40.0, 600), left()];
        t.associate(&mut blobs, &P);
        assert_eq!(t.hand_discs(5.0)[1], None);
    }

    #[test]
    fn unstarted_tracker_labels_nothing() {
        let mut t = SkinTracker::default();
        let mut blobs = vec![blob(1.0, 1.0, 100)];
        assert!(!t.associate(&mut blobs, &P));
        assert_eq!(blobs[0].label, SkinLabel::Other);
    }
}
