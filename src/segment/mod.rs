//! The segmentation stage (seed steps 2a–2c): background subtraction with a
//! shadow test, the person's silhouette, its centroid and principal axis,
//! skin regions tracked as face and hands, colour classes of the subject's
//! clothes, and the contour maxima of L(s).
//!
//! OpenCV types stay inside this module; the stage talks in
//! [`crate::image`] types. Use: [`Segmenter::learn_background`] on the
//! frames before the initial frame, [`Segmenter::set_initial`] on the
//! initial frame, then [`Segmenter::process`] on every frame.

pub mod background;
pub mod classes;
mod coarse;
mod config;
pub mod contour;
pub(crate) mod cv;
pub mod debug;
pub mod edge;
mod initial;
pub mod moments;
mod previous;
pub mod record;
pub mod shading;
pub mod silhouette;
pub mod skin;
pub mod subtractor;
pub mod vote;

use glam::Vec2;
use serde::{Deserialize, Serialize};

pub use classes::PartClass;
pub use config::{
    BackgroundMethod, SegmentConfig, SHADOW_VOTE_CHROMA_SIGMAS, SHADOW_VOTE_FRACTION,
    SHADOW_VOTE_WINDOW_PX,
};
pub use record::{mask_file_name, write_mask_png, ExtremityRecord, SegmentRecord, SkinRecord};
pub use silhouette::{OtherRegion, OTHER_REGION_MIN_OF_LARGEST};
pub use skin::{SkinBlob, SkinLabel};

use crate::image::{ImageBgr8, ImageGray8};
use background::{BackgroundModel, BackgroundThresholds};
use classes::{ClassLut, SkinRange, SubjectColours};
use edge::{EdgeParams, EdgeRefiner};
use previous::PreviousSilhouette;
use silhouette::{SilhouetteParams, Silhouetter};
use skin::{SkinTrackParams, SkinTracker};
use subtractor::{CvSubtractor, SubtractorKind};

/// Errors of the segmentation stage.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    /// An OpenCV call failed.
    #[error("segmentation: OpenCV {op} failed: {source}")]
    OpenCv {
        op: &'static str,
        source: opencv::Error,
    },
    /// A frame or buffer of another size than the first frame.
    #[error("segmentation: frame is {}x{}, expected {}x{} like the first frame", got.0, got.1, expected.0, expected.1)]
    FrameSize {
        expected: (u32, u32),
        got: (u32, u32),
    },
    /// A frame's byte count does not match its stated size.
    #[error("segmentation: {what} of {width}x{height} holds {len} bytes, expected {expected}")]
    BadImage {
        what: &'static str,
        width: u32,
        height: u32,
        len: usize,
        expected: usize,
    },
    /// A frame was processed before any background frame was learnt.
    #[error("segmentation: no background frame learnt before the first processed frame (the frames before the initial frame must show the background only)")]
    NoBackground,
    /// A configuration value is out of range.
    #[error("segment config: field `{field}` {message}")]
    Config {
        field: &'static str,
        message: String,
    },
    /// The initial points do not fit the frame.
    #[error("segmentation: {0}")]
    Init(#[from] crate::skeleton::InitError),
    /// A mask or debug file could not be written.
    #[error("segmentation: cannot write {path}: {message}")]
    Write { path: String, message: String },
    /// No person was found at the initial frame.
    #[error("segmentation: no person found in the initial frame {frame} (is the background learnt from frames without the person?)")]
    NoPersonAtInit { frame: u64 },
}

/// Whether an extremity is a hand or a foot tip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExtremityLabel {
    Hand,
    Foot,
}

/// A prominent local maximum of L(s) on the contour: a protruding part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Extremity {
    pub label: ExtremityLabel,
    /// The contour point, pixels.
    pub point_in_image: Vec2,
    /// Smoothed L there, pixels.
    pub l_value: f32,
    /// Its prominence on the smoothed L(s), pixels.
    pub prominence: f32,
}

/// The stage's per-frame result.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// 255 = person, 0 = not.
    pub silhouette: ImageGray8,
    /// [`PartClass::code`] per pixel (0 outside the silhouette).
    pub labels: ImageGray8,
    /// Silhouette pixels (0 when no person was found).
    pub area_px: u64,
    pub centroid_in_image: Option<Vec2>,
    /// Principal axis from the image's up direction, degrees, in (-90, 90],
    /// positive when its top leans to image +x (see [`moments`]).
    pub axis_deg: Option<f32>,
    pub head_top_in_image: Option<Vec2>,
    /// Skin blobs, largest first.
    pub skin_blobs: Vec<SkinBlob>,
    pub extremities: Vec<Extremity>,
    /// A hand is over the face: one [`SkinLabel::FaceAndHand`] blob, that
    /// hand's blob missing.
    pub face_hand_merged: bool,
    /// Outer contour (pixel centres), the s of L(s).
    pub contour_in_image: Vec<Vec2>,
    /// The subject's height in the image used for the relative thresholds.
    pub body_height_px: f32,
    /// The cleaned foreground's regions apart from the silhouette (which is
    /// its largest), of at least [`OTHER_REGION_MIN_OF_LARGEST`] of its
    /// area, largest first: a second person, or what the background test
    /// took for foreground. Only within the box the stage looked in: the
    /// whole frame until the initial frame, about the subject after it.
    pub other_regions: Vec<OtherRegion>,
}

/// Shoes are the lowest part of a leg: a pixel is a shoe candidate only
/// within this distance (fraction of height) above the lowest silhouette
/// pixel of its column. The shoe seen from the front is about 0.05 H tall
/// (the foot's thickness); trousers as dark as shoes are otherwise
/// indistinguishable by colour.
const SHOE_ZONE_OF_HEIGHT: f32 = 0.055;
/// ... and only within this distance above the silhouette's lowest row: a
/// walking or stepping foot rises less than a shin's length (0.25 H), a
/// hanging hand stays above it.
const FEET_REACH_OF_HEIGHT: f32 = 0.25;
/// The person is looked for within the previous frame's silhouette box grown
/// by this fraction of height: over three times a fast limb's motion per
/// frame at 30 fps (0.03 H, see `hysteresis_reach_of_height`); a person
/// moving farther is found by a second, whole-frame look.
const WORK_MARGIN_OF_HEIGHT: f32 = 0.06;
/// Fallback body height when neither an initial frame nor a silhouette
/// gave one: a person filling most of the frame's height.
const DEFAULT_BODY_HEIGHT_OF_IMAGE: f32 = 0.8;
/// A hand with fingers is about 0.1 H long (anthropometric tables: hand
/// length 0.108 H); the mean of the last 0.1 H of an arm's skin is the hand
/// centre.
const HAND_LENGTH_OF_HEIGHT: f32 = 0.1;
/// The shoulders lie about 0.3 of the way from the face centre down to the
/// silhouette centroid (head centre at 0.07 H below the top, shoulders at
/// 0.18 H, centroid near 0.45 H).
const SHOULDERS_FROM_FACE_TO_CENTROID: f32 = 0.3;
/// Contour points this close (fraction of height) to the highest one in the
/// head band make up the head's flat top: 0.01 H is about 2 px at
/// 640x480, the depth of a raster disc's top row step.
const HEAD_TOP_FLAT_OF_HEIGHT: f32 = 0.01;

/// The segmentation stage: a plain struct, one call per frame.
#[derive(Debug)]
pub struct Segmenter {
    cfg: SegmentConfig,
    thresholds: BackgroundThresholds,
    background: Option<BackgroundModel>,
    /// The OpenCV subtractor when the method is one; the shadow-aware model
    /// is learnt too, for the background colours the edge refinement reads.
    subtractor: Option<CvSubtractor>,
    silhouetter: Option<Silhouetter>,
    lut: ClassLut,
    /// The same without shoes, for pixels above the feet.
    lut_above_feet: ClassLut,
    colours: Option<SubjectColours>,
    tracker: SkinTracker,
    edges: EdgeRefiner,
    shaded: shading::ShadedSides,
    /// The blocks of the coarse-to-fine background test.
    blocks: coarse::TestedBlocks,
    vote: vote::Vote,
    previous: PreviousSilhouette,
    body_height_px: Option<f32>,
    // Reused buffers.
    codes: ImageGray8,
    foreground: ImageGray8,
    skin_mask: ImageGray8,
    l_raw: Vec<f32>,
    l_smooth: Vec<f32>,
    column_bottom: Vec<u32>,
    /// [`classes::relabel_rim`]'s buffer, kept between frames.
    rim_scratch: Vec<classes::RimPixel>,
}

impl Segmenter {
    /// A stage with no background yet. Check `cfg` with
    /// [`SegmentConfig::validate`] first: out-of-range values give useless
    /// segmentations (never a panic).
    pub fn new(cfg: &SegmentConfig) -> Segmenter {
        Segmenter {
            thresholds: cfg.background_thresholds(),
            lut: ClassLut::from_skin_range(&skin_range(cfg)),
            lut_above_feet: ClassLut::from_skin_range(&skin_range(cfg)),
            cfg: cfg.clone(),
            background: None,
            subtractor: None,
            silhouetter: None,
            colours: None,
            tracker: SkinTracker::default(),
            edges: EdgeRefiner::default(),
            shaded: shading::ShadedSides::default(),
            blocks: coarse::TestedBlocks::default(),
            vote: vote::Vote::default(),
            previous: PreviousSilhouette::default(),
            body_height_px: None,
            codes: ImageGray8::new(0, 0),
            foreground: ImageGray8::new(0, 0),
            skin_mask: ImageGray8::new(0, 0),
            l_raw: Vec::new(),
            l_smooth: Vec::new(),
            column_bottom: Vec::new(),
            rim_scratch: Vec::new(),
        }
    }

    /// The learnt colour models (after [`Segmenter::set_initial`]).
    pub fn subject_colours(&self) -> Option<&SubjectColours> {
        self.colours.as_ref()
    }

    /// Adds a background-only frame (the frames before the initial frame).
    pub fn learn_background(&mut self, frame: &ImageBgr8) -> Result<(), SegmentError> {
        check_frame(frame)?;
        let kind = match self.cfg.background {
            BackgroundMethod::ShadowAware => None,
            BackgroundMethod::Mog2 => Some(SubtractorKind::Mog2),
            BackgroundMethod::Knn => Some(SubtractorKind::Knn),
        };
        if let Some(kind) = kind {
            let sub = match &mut self.subtractor {
                Some(s) => s,
                None => self.subtractor.insert(CvSubtractor::new(kind)?),
            };
            sub.learn(frame)?;
        }
        let model = self.background.get_or_insert_with(|| {
            BackgroundModel::new(frame.width, frame.height, self.cfg.noise_floor)
        });
        model.learn(frame)
    }

    /// Segments one frame. Before [`Segmenter::set_initial`] the labels are
    /// only skin (by the configured YCrCb box) or unknown, and the skin
    /// blobs are unlabelled.
    pub fn process(&mut self, frame: &ImageBgr8) -> Result<Segmentation, SegmentError> {
        check_frame(frame)?;
        let (w, h) = (frame.width, frame.height);
        if self.background.is_none() {
            return Err(SegmentError::NoBackground);
        }
        if self.codes.width != w || self.codes.height != h {
            self.codes = ImageGray8::new(w, h);
            self.foreground = ImageGray8::new(w, h);
            self.skin_mask = ImageGray8::new(w, h);
        }
        let full = [0, 0, w, h];
        let work = self.work_box(w, h);
        let mut silhouette = ImageGray8::new(w, h);
        let mut contour = Vec::new();
        let mut found = self.find_silhouette(frame, work, &mut silhouette, &mut contour)?;
        // The person may have moved past the box: look again everywhere.
        if work != full
            && (found.is_none() || !well_inside(contour_box(&contour), work, full, self.guard_px()))
        {
            // The look in the work box may have written pixels that the
            // whole-frame look (over the blocks it tests) does not rewrite.
            silhouette.data.fill(0);
            found = self.find_silhouette(frame, full, &mut silhouette, &mut contour)?;
        }
        let mut seg = Segmentation {
            labels: ImageGray8::new(w, h),
            silhouette,
            area_px: 0,
            centroid_in_image: None,
            axis_deg: None,
            head_top_in_image: None,
            skin_blobs: Vec::new(),
            extremities: Vec::new(),
            face_hand_merged: false,
            contour_in_image: Vec::new(),
            body_height_px: self
                .body_height_px
                .unwrap_or(DEFAULT_BODY_HEIGHT_OF_IMAGE * h as f32),
            other_regions: self
                .silhouetter
                .as_ref()
                .map_or_else(Vec::new, |s| s.other_regions().to_vec()),
        };
        let sil_box = contour_box(&contour);
        let sums = silhouette_rows(&seg.silhouette, sil_box, &mut self.column_bottom);
        let shape = match (found, sums) {
            (Some(_), Some(shape)) => shape,
            _ => {
                self.previous.clear();
                return Ok(seg);
            }
        };
        seg.area_px = shape.area_px;
        seg.centroid_in_image = Some(shape.centroid_in_image);
        seg.axis_deg = Some(shape.axis_deg);
        let body_h = match self.body_height_px {
            Some(hp) => hp,
            None => extent_along(&contour, shape.axis_up_in_image).max(1.0),
        };
        seg.body_height_px = body_h;

        // Labels and skin, over the silhouette's rows only.
        let [x0, y0, x1, y1] = contour_box(&contour);
        let shoe_zone_px = [SHOE_ZONE_OF_HEIGHT, FEET_REACH_OF_HEIGHT].map(|f| f * body_h);
        let [sx0, sy0, sx1, sy1] = label_pixels(
            frame,
            &seg.silhouette,
            [x0, y0, x1.min(w), y1.min(h)],
            shoe_zone_px,
            [&self.lut, &self.lut_above_feet],
            &self.column_bottom,
            &mut seg.labels,
            &mut self.skin_mask,
        );
        classes::relabel_rim(
            &contour,
            self.cfg.label_rim_px,
            &mut seg.labels,
            &mut self.skin_mask,
            &mut self.rim_scratch,
        );
        let min_blob = (self.cfg.min_skin_blob_of_height_sq * body_h * body_h).max(1.0) as u32;
        // Arms hang from the shoulders: a hand is the end of its skin blob
        // farther from the shoulder line than the other end (the elbow).
        let arm_root = match self.tracker.positions()[0] {
            Some(face) => face.lerp(shape.centroid_in_image, SHOULDERS_FROM_FACE_TO_CENTROID),
            None => shape.centroid_in_image,
        };
        // Only the skin pixels' box: the face and hands are a small part of
        // the silhouette's box, and the labelling's cost grows with area.
        let mut blobs = self.tracker.find_blobs(
            &self.skin_mask,
            [sx0, sy0, sx1.saturating_sub(sx0), sy1.saturating_sub(sy0)],
            min_blob,
            arm_root,
            HAND_LENGTH_OF_HEIGHT * body_h,
        )?;
        seg.face_hand_merged = self.tracker.associate(
            &mut blobs,
            &SkinTrackParams {
                max_jump_px: self.cfg.max_skin_jump_of_height * body_h,
                max_area_ratio: self.cfg.max_skin_area_ratio,
                merge_area_ratio: self.cfg.merge_area_ratio,
            },
        );

        // Head top: along the line from the centroid through the face when
        // the face is known (the principal axis tilts when one arm rises),
        // else along the principal axis.
        let up = shape.axis_up_in_image;
        let face = blobs
            .iter()
            .find(|b| matches!(b.label, SkinLabel::Face | SkinLabel::FaceAndHand))
            .map(|b| b.center_in_image);
        let (band_origin, head_up) = match face {
            Some(f) => (
                f,
                (f - shape.centroid_in_image).try_normalize().unwrap_or(up),
            ),
            None => (shape.centroid_in_image, up),
        };
        let head = contour::head_top(
            &contour,
            band_origin,
            head_up,
            self.cfg.head_band_of_height * body_h,
            HEAD_TOP_FLAT_OF_HEIGHT * body_h,
        );
        seg.head_top_in_image = head;
        seg.skin_blobs = blobs;
        if let Some(head) = head {
            seg.extremities = self.extremities(&contour, shape.centroid_in_image, up, head, body_h);
        }
        if self.cfg.background_update_rate > 0.0 {
            // Keep the person and any shadow out of the background.
            for (k, s) in self.codes.data.iter_mut().zip(&seg.silhouette.data) {
                *k = (*k).max(*s);
            }
            model_update(
                &mut self.background,
                frame,
                &self.codes,
                self.cfg.background_update_rate,
            )?;
        }
        seg.contour_in_image = contour;
        self.previous
            .store(&seg.silhouette, contour_box(&seg.contour_in_image));
        Ok(seg)
    }

    /// Where to look for the person: the previous silhouette's box grown by
    /// [`WORK_MARGIN_OF_HEIGHT`], or the whole frame without one (or when
    /// the background is updated, which needs every pixel's code).
    fn work_box(&self, w: u32, h: u32) -> [u32; 4] {
        let full = [0, 0, w, h];
        let (Some(body_h), true) = (self.body_height_px, self.previous.stored) else {
            return full;
        };
        if self.cfg.background_update_rate > 0.0 {
            return full;
        }
        let [x0, y0, x1, y1] = self.previous.bbox;
        if x0 >= x1 || y0 >= y1 {
            return full;
        }
        let margin = (WORK_MARGIN_OF_HEIGHT * body_h).ceil() as u32 + self.guard_px();
        [
            x0.saturating_sub(margin),
            y0.saturating_sub(margin),
            (x1 + margin).min(w),
            (y1 + margin).min(h),
        ]
    }

    /// How close (pixels) a silhouette found in a work box may come to the
    /// box's inner edges: the opening, the closing, the edge band and the
    /// shaded sides each look that far beyond a pixel, so nearer than this
    /// the box may have cut the person.
    fn guard_px(&self) -> u32 {
        self.cfg.open_radius_px
            + self.cfg.close_radius_px
            + self.cfg.edge_band_px
            + self.cfg.shaded_side_max_px
            + 2
    }

    /// Background test, hysteresis, clean-up and edge refinement within
    /// `work` (`[x0, y0, x1, y1)`): the silhouette into `silhouette` (zero
    /// outside it) and its outer contour.
    fn find_silhouette(
        &mut self,
        frame: &ImageBgr8,
        work: [u32; 4],
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
    ) -> Result<Option<f64>, SegmentError> {
        let (w, h) = (frame.width, frame.height);
        let model = self.background.as_mut().ok_or(SegmentError::NoBackground)?;
        let [x0, y0, x1, y1] = background::clip_roi(work, w, h);
        // Coarse to fine when nothing else reads the codes of the pixels
        // it leaves out (the background update reads every pixel's), and
        // the clean-up looks no farther than a block.
        let coarse_to_fine = self.subtractor.is_none()
            && self.cfg.background_update_rate <= 0.0
            && coarse::interaction_px(self.cfg.open_radius_px, self.cfg.close_radius_px)
                <= coarse::TEST_BLOCK_PX;
        // Strong foreground anywhere; weak foreground only near where the
        // person was in the previous frame.
        let reach_px = self
            .body_height_px
            .map_or(0.0, |hp| self.cfg.hysteresis_reach_of_height * hp);
        let discs = self.tracker.hand_discs(reach_px);
        let near = self
            .previous
            .reach(reach_px, &discs, self.codes.data.len())?;
        match &mut self.subtractor {
            // The subtractor's model is the whole frame's.
            Some(sub) => sub.classify(frame, &mut self.codes)?,
            None if coarse_to_fine => {
                self.blocks.classify(
                    model,
                    frame,
                    &self.thresholds,
                    &mut self.codes,
                    near,
                    [x0, y0, x1, y1],
                )?;
            }
            None => model.classify_in(frame, &self.thresholds, &mut self.codes, work)?,
        }

        // All person pixels lie in the tested blocks, a block's side from
        // their box's edges (or at the work box's): the clean-up within
        // that box gives what it gives within the work box, and reads
        // nothing outside it (nor does the edge refinement, within the
        // silhouette's box grown by its band).
        let clean_box = if coarse_to_fine {
            self.blocks.tested_box()
        } else {
            [x0, y0, x1, y1].map(|v| v as u32)
        };
        let [cx0, cy0, cx1, cy1] = background::clip_roi(clean_box, w, h);
        let wu = w as usize;
        let blocks = &self.blocks;
        for y in cy0..cy1 {
            let row = |xa: usize, xb: usize| y * wu + xa..y * wu + xb;
            if !coarse_to_fine {
                let span = row(cx0, cx1);
                person_mask(
                    &mut self.foreground.data[span.clone()],
                    &self.codes.data[span.clone()],
                    &near[span],
                );
                continue;
            }
            for (xa, xb, tested) in blocks.spans(y) {
                // Block edges: the clean box's are the tested blocks'.
                let (xa, xb) = (xa.max(cx0), xb.min(cx1));
                if xa >= xb {
                    continue;
                }
                let span = row(xa, xb);
                if tested {
                    person_mask(
                        &mut self.foreground.data[span.clone()],
                        &self.codes.data[span.clone()],
                        &near[span],
                    );
                } else {
                    self.foreground.data[span.clone()].fill(0);
                    self.codes.data[span].fill(background::code::BACKGROUND);
                }
            }
        }
        if self.thresholds.vote_chroma_sigmas > 0.0 {
            self.vote.decide(
                &mut self.codes,
                &mut self.foreground,
                [cx0, cy0, cx1, cy1],
                self.cfg.shadow_vote_window_px,
                self.cfg.shadow_vote_fraction,
            )?;
        }
        let silhouetter = match &mut self.silhouetter {
            Some(s) => s,
            None => self.silhouetter.insert(Silhouetter::new(SilhouetteParams {
                open_radius_px: self.cfg.open_radius_px,
                close_radius_px: self.cfg.close_radius_px,
                max_hole_fraction: self.cfg.max_hole_fraction,
                min_area_px: (self.cfg.min_person_area_fraction * (w * h) as f32) as f64,
            })?),
        };
        let found = silhouetter.extract_in(&self.foreground, clean_box, silhouette, contour)?;
        let (band, side) = (self.cfg.edge_band_px, self.cfg.shaded_side_max_px);
        if found.is_none() || (band == 0 && side == 0) {
            return Ok(found);
        }
        let [bx0, by0, bx1, by1] = contour_box(contour);
        self.edges.refine(
            frame,
            model,
            &self.codes,
            silhouette,
            [bx0 as usize, by0 as usize, bx1 as usize, by1 as usize],
            &EdgeParams {
                band_px: band,
                min_contrast: self.cfg.edge_min_contrast,
            },
        )?;
        // From the outline before the refinement, which is where the
        // per-pixel test stopped.
        let added = self
            .shaded
            .extend(frame, model, &self.codes, contour, band, side, silhouette);
        // The refinement changes pixels within the band about the
        // silhouette's box only, and the shaded sides within their own
        // box: outline those, not the work box.
        let mut grown = [
            bx0.saturating_sub(band + 1),
            by0.saturating_sub(band + 1),
            bx1 + band + 1,
            by1 + band + 1,
        ];
        if let Some([ax0, ay0, ax1, ay1]) = added {
            grown = [
                grown[0].min(ax0.saturating_sub(1)),
                grown[1].min(ay0.saturating_sub(1)),
                grown[2].max(ax1 + 1),
                grown[3].max(ay1 + 1),
            ];
        }
        let grown = [
            grown[0].max(work[0]),
            grown[1].max(work[1]),
            grown[2].min(work[2]),
            grown[3].min(work[3]),
        ];
        silhouetter.reoutline_in(grown, silhouette, contour)
    }

    /// Prominent L(s) maxima away from the head, labelled hand or foot.
    fn extremities(
        &mut self,
        contour: &[Vec2],
        centroid: Vec2,
        up: Vec2,
        head: Vec2,
        body_h: f32,
    ) -> Vec<Extremity> {
        contour::l_profile(contour, centroid, head, &mut self.l_raw);
        let radius = (self.cfg.l_smoothing_of_height * body_h).round() as usize;
        contour::smooth_circular(&self.l_raw, radius, &mut self.l_smooth);
        let peaks =
            contour::prominent_maxima(&self.l_smooth, self.cfg.l_min_prominence_of_height * body_h);
        let bottom = contour
            .iter()
            .map(|q| (*q - centroid).dot(-up))
            .fold(0.0f32, f32::max);
        let exclusion = self.cfg.head_exclusion_of_height * body_h;
        peaks
            .iter()
            .filter_map(|pk| {
                let q = contour[pk.index];
                if q.distance(head) < exclusion {
                    return None;
                }
                let down = (q - centroid).dot(-up);
                let label = if down >= self.cfg.foot_zone_fraction * bottom {
                    ExtremityLabel::Foot
                } else {
                    ExtremityLabel::Hand
                };
                Some(Extremity {
                    label,
                    point_in_image: q,
                    l_value: pk.value,
                    prominence: pk.prominence,
                })
            })
            .collect()
    }
}

/// 255 where the codes say person ([`background::code::is_person`]), 0
/// elsewhere.
fn person_mask(foreground: &mut [u8], codes: &[u8], near: &[u8]) {
    for ((f, &c), &n) in foreground.iter_mut().zip(codes).zip(near) {
        *f = if background::code::is_person(c, n) {
            255
        } else {
            0
        };
    }
}

fn model_update(
    model: &mut Option<BackgroundModel>,
    frame: &ImageBgr8,
    keep_out: &ImageGray8,
    rate: f32,
) -> Result<(), SegmentError> {
    match model {
        Some(m) => m.update(frame, keep_out, rate),
        None => Err(SegmentError::NoBackground),
    }
}

fn skin_range(cfg: &SegmentConfig) -> SkinRange {
    SkinRange {
        cr_min: cfg.skin_cr_min,
        cr_max: cfg.skin_cr_max,
        cb_min: cfg.skin_cb_min,
        cb_max: cfg.skin_cb_max,
        y_min: cfg.skin_y_min,
    }
}

fn check_frame(frame: &ImageBgr8) -> Result<(), SegmentError> {
    let expected = frame.width as usize * frame.height as usize * 3;
    if frame.data.len() == expected {
        Ok(())
    } else {
        Err(SegmentError::BadImage {
            what: "BGR frame",
            width: frame.width,
            height: frame.height,
            len: frame.data.len(),
            expected,
        })
    }
}

/// `[x0, y0, x1, y1)` of the pixels a contour encloses (its points are
/// pixel centres), or an empty box for no contour.
fn contour_box(contour: &[Vec2]) -> [u32; 4] {
    let init = [u32::MAX, u32::MAX, 0, 0];
    let b = contour.iter().fold(init, |b, q| {
        let (x, y) = (q.x as u32, q.y as u32);
        [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)]
    });
    if b[0] > b[2] {
        [0, 0, 0, 0]
    } else {
        b
    }
}

/// Whether `inner` keeps `guard` pixels from each edge of `outer`, except
/// where that edge is the frame's (`full`).
fn well_inside(inner: [u32; 4], outer: [u32; 4], full: [u32; 4], guard: u32) -> bool {
    let low_ok = |i: usize| outer[i] == full[i] || inner[i] >= outer[i] + guard;
    let high_ok = |i: usize| outer[i] == full[i] || inner[i] + guard <= outer[i];
    low_ok(0) && low_ok(1) && high_ok(2) && high_ok(3)
}

/// Length of the contour's projection on `dir`.
fn extent_along(contour: &[Vec2], dir: Vec2) -> f32 {
    let (lo, hi) = contour
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), q| {
            let t = q.dot(dir);
            (lo.min(t), hi.max(t))
        });
    if hi >= lo {
        hi - lo
    } else {
        0.0
    }
}

/// One pass over the silhouette's rows in `bbox` (`[x0, y0, x1, y1)`, within
/// the frame): its moments, and into `column_bottom` the lowest silhouette
/// row of each column of the box (for [`label_pixels`]).
fn silhouette_rows(
    silhouette: &ImageGray8,
    bbox: [u32; 4],
    column_bottom: &mut Vec<u32>,
) -> Option<moments::ShapeMoments> {
    let w = silhouette.width as usize;
    let [x0, y0, x1, y1] = background::clip_roi(bbox, silhouette.width, silhouette.height);
    column_bottom.clear();
    column_bottom.resize(x1 - x0, 0);
    let mut sums = moments::MomentSums::default();
    for y in y0..y1 {
        let row = &silhouette.data[y * w + x0..y * w + x1];
        moments::for_each_set_run(row, |a, b| {
            sums.add_run(x0 + a, x0 + b, y);
            column_bottom[a..b].fill(y as u32);
        });
    }
    sums.shape()
}

/// Labels the silhouette pixels of `bbox` (`[x0, y0, x1, y1)`) by colour:
/// `luts[0]` (all classes) within `shoe_zone_px[0]` of the lowest
/// silhouette pixel of the column (`column_bottom`, from
/// [`silhouette_rows`] over the same box) and `shoe_zone_px[1]` of the
/// box's bottom,
/// `luts[1]` (no shoes) elsewhere; marks skin in
/// `skin_mask`. Pixels outside the box are left as they are (zero).
/// Returns the box `[x0, y0, x1, y1)` of the skin pixels (empty without).
#[allow(clippy::too_many_arguments)]
fn label_pixels(
    frame: &ImageBgr8,
    silhouette: &ImageGray8,
    bbox: [u32; 4],
    shoe_zone_px: [f32; 2],
    luts: [&ClassLut; 2],
    column_bottom: &[u32],
    labels: &mut ImageGray8,
    skin_mask: &mut ImageGray8,
) -> [u32; 4] {
    let w = frame.width as usize;
    let [x0, y0, x1, y1] = bbox.map(|v| v as usize);
    let mut skin_box = [u32::MAX, u32::MAX, 0, 0];
    if x0 >= x1 || y0 >= y1 {
        return [0, 0, 0, 0];
    }
    let [zone, reach] = shoe_zone_px.map(|v| v.max(0.0) as u32);
    let skin = PartClass::Skin.code();
    let feet_top = (y1 as u32).saturating_sub(reach);
    for y in y0..y1 {
        let feet_row = y as u32 >= feet_top;
        let span = y * w + x0..y * w + x1;
        let px = &frame.data[span.start * 3..span.end * 3];
        for ((((l, &s), c), m), &bottom) in labels.data[span.clone()]
            .iter_mut()
            .zip(&silhouette.data[span.clone()])
            .zip(px.chunks_exact(3))
            .zip(skin_mask.data[span].iter_mut())
            .zip(column_bottom.iter())
        {
            let lut = if feet_row && y as u32 + zone >= bottom {
                luts[0]
            } else {
                luts[1]
            };
            *l = if s != 0 { lut.get(c) } else { 0 };
            *m = if *l == skin { 255 } else { 0 };
        }
        let row = &skin_mask.data[y * w + x0..y * w + x1];
        if let (Some(first), Some(last)) = (
            row.iter().position(|&m| m != 0),
            row.iter().rposition(|&m| m != 0),
        ) {
            skin_box = [
                skin_box[0].min((x0 + first) as u32),
                skin_box[1].min(y as u32),
                skin_box[2].max((x0 + last + 1) as u32),
                y as u32 + 1,
            ];
        }
    }
    if skin_box[0] > skin_box[2] {
        [0, 0, 0, 0]
    } else {
        skin_box
    }
}

#[cfg(test)]
mod tests;
