//! Learning the subject at the initial frame: body height, the skin
//! model, the clothes' colour classes and the start of the face and
//! hand tracks, sampled along the initial points' bones.

use glam::Vec2;

use super::classes::{ClassLut, ColourGaussian, SubjectColours};
use super::skin::SkinTracker;
use super::{extent_along, skin_range, PartClass, SegmentError, Segmentation, Segmenter, SkinBlob};
use crate::image::{ImageBgr8, ImageGray8};
use crate::skeleton::{InitPoints, Joint};

/// Radii of the discs sampled for skin at the initial frame, as fractions
/// of height: the synthetic and real faces are about 0.09 H wide (head
/// radius 0.048 H), hands about 0.04 H; the discs stay inside them.
const FACE_SAMPLE_RADIUS_OF_HEIGHT: f32 = 0.035;
const HAND_SAMPLE_RADIUS_OF_HEIGHT: f32 = 0.018;
/// Expected blob areas (fractions of H²) when the initial frame shows no
/// clear face or hand blob: a disc of the face's radius, a hand's.
const FACE_AREA_OF_HEIGHT_SQ: f32 = 0.0072;
const HAND_AREA_OF_HEIGHT_SQ: f32 = 0.0025;
/// An initial blob counts as the face or a hand if its centre is within
/// this distance of the initial point (fraction of height).
const INIT_BLOB_MATCH_OF_HEIGHT: f32 = 0.06;
/// Widths (fractions of height) of the bands drawn along bones to sample
/// clothes at the initial frame; each is below the limb's width (torso
/// 0.2 H, upper arm 0.054 H, thigh 0.084 H, shin 0.06 H) so that samples
/// stay on the garment.
const TORSO_SAMPLE_WIDTH_OF_HEIGHT: f32 = 0.10;
const ARM_SAMPLE_WIDTH_OF_HEIGHT: f32 = 0.025;
const THIGH_SAMPLE_WIDTH_OF_HEIGHT: f32 = 0.05;
const SHIN_SAMPLE_WIDTH_OF_HEIGHT: f32 = 0.035;
/// The shoe sample disc sits this far below the ankle point with this
/// radius (fractions of height; the foot is about 0.05 H thick).
const SHOE_SAMPLE_DROP_OF_HEIGHT: f32 = 0.025;
const SHOE_SAMPLE_RADIUS_OF_HEIGHT: f32 = 0.015;
/// A clothes sample this close (Mahalanobis) to the subject's skin model is
/// bare skin on that bone (short sleeves), not the garment.
const SKIN_EXCLUSION_SIGMAS: f32 = 3.0;

/// The body is a bit taller than the head-centre-to-ankle distance: the
/// head's upper half and the foot below the ankle add about 15 %.
const HEIGHT_FROM_HEAD_TO_ANKLE: f32 = 1.15;

impl Segmenter {
    /// Learns the subject at the initial frame: body height, skin model,
    /// clothes colour classes and the face and hand tracks.
    pub fn set_initial(
        &mut self,
        frame: &ImageBgr8,
        init: &InitPoints,
    ) -> Result<(), SegmentError> {
        init.check_inside(frame.width, frame.height, "initial points")?;
        // Each session decides the automatic shadow vote afresh.
        self.thresholds.vote_chroma_sigmas = self.cfg.shadow_vote_chroma_sigmas;
        let mut first = self.process(frame)?;
        if first.area_px == 0 {
            return Err(SegmentError::NoPersonAtInit { frame: init.frame });
        }
        let p = |j: Joint| init.points_in_image[j.index()];
        if self.cfg.shadow_vote_auto && self.thresholds.vote_chroma_sigmas == 0.0 {
            let height = body_height_at_init(&first, init);
            let missing = torso_missing_share(&first.silhouette, init, height)?;
            if missing >= AUTO_VOTE_MISSING_SHARE {
                tracing::info!(
                    missing_share = missing,
                    "segment: the clothes at the initial frame read as the wall's shadow; \
                     shadow vote on for this session"
                );
                self.thresholds.vote_chroma_sigmas = super::config::SHADOW_VOTE_CHROMA_SIGMAS;
                first = self.process(frame)?;
                if first.area_px == 0 {
                    return Err(SegmentError::NoPersonAtInit { frame: init.frame });
                }
            }
        }
        let height = body_height_at_init(&first, init);
        self.body_height_px = Some(height);

        // Skin: the subject's face and hands, within the broad box.
        let range = skin_range(&self.cfg);
        let mut skin_region = ImageGray8::new(frame.width, frame.height);
        draw::disc(
            &mut skin_region,
            p(Joint::Head),
            FACE_SAMPLE_RADIUS_OF_HEIGHT * height,
        )?;
        for hand in [Joint::LeftHand, Joint::RightHand] {
            draw::disc(
                &mut skin_region,
                p(hand),
                HAND_SAMPLE_RADIUS_OF_HEIGHT * height,
            )?;
        }
        let skin_samples = samples(frame, &first.silhouette, &skin_region, |c| {
            range.contains(c)
        });
        let skin_model = if self.cfg.adapt_skin {
            ColourGaussian::fit(&skin_samples)
        } else {
            None
        };
        let is_skin = |c: [f32; 3]| match &skin_model {
            Some(m) => m.mahalanobis_sq(c) <= SKIN_EXCLUSION_SIGMAS * SKIN_EXCLUSION_SIGMAS,
            None => range.contains(c),
        };

        // Clothes: bands along the bones they cover.
        let mut upper = ImageGray8::new(frame.width, frame.height);
        draw_torso_band(&mut upper, init, height)?;
        for (shoulder, elbow, hand) in [
            (Joint::LeftUpperArm, Joint::LeftLowerArm, Joint::LeftHand),
            (Joint::RightUpperArm, Joint::RightLowerArm, Joint::RightHand),
        ] {
            let arm_w = ARM_SAMPLE_WIDTH_OF_HEIGHT * height;
            draw::band(&mut upper, p(shoulder), p(elbow), arm_w)?;
            // Stop short of the wrist: the hand is skin.
            draw::band(&mut upper, p(elbow), p(elbow).lerp(p(hand), 0.6), arm_w)?;
        }
        let mut lower = ImageGray8::new(frame.width, frame.height);
        let mut shoes = ImageGray8::new(frame.width, frame.height);
        for (hip, knee, ankle) in [
            (Joint::LeftUpperLeg, Joint::LeftLowerLeg, Joint::LeftFoot),
            (Joint::RightUpperLeg, Joint::RightLowerLeg, Joint::RightFoot),
        ] {
            draw::band(
                &mut lower,
                p(hip),
                p(knee),
                THIGH_SAMPLE_WIDTH_OF_HEIGHT * height,
            )?;
            draw::band(
                &mut lower,
                p(knee),
                p(knee).lerp(p(ankle), 0.8),
                SHIN_SAMPLE_WIDTH_OF_HEIGHT * height,
            )?;
            let drop = Vec2::new(0.0, SHOE_SAMPLE_DROP_OF_HEIGHT * height);
            draw::disc(
                &mut shoes,
                p(ankle) + drop,
                SHOE_SAMPLE_RADIUS_OF_HEIGHT * height,
            )?;
        }
        let not_skin = |c: [f32; 3]| !is_skin(c);
        let mut colours = SubjectColours::default();
        colours.models[0] = skin_model;
        colours.models[1] =
            ColourGaussian::fit_shaded(&samples(frame, &first.silhouette, &upper, not_skin));
        colours.models[2] =
            ColourGaussian::fit_shaded(&samples(frame, &first.silhouette, &lower, not_skin));
        colours.models[3] =
            ColourGaussian::fit_shaded(&samples(frame, &first.silhouette, &shoes, not_skin));
        let max_d = self.cfg.class_max_mahalanobis;
        self.lut = ClassLut::build(|c| {
            if colours.models[0].is_none() && range.contains(c) {
                return PartClass::Skin;
            }
            colours.classify(c, max_d)
        });
        self.lut_above_feet = ClassLut::build(|c| {
            if colours.models[0].is_none() && range.contains(c) {
                return PartClass::Skin;
            }
            colours.classify_among(c, max_d, |class| class != PartClass::Shoes)
        });
        self.colours = Some(colours);

        // Tracks: start from the initial blobs (or the points themselves).
        let relabelled = self.process(frame)?;
        let match_px = INIT_BLOB_MATCH_OF_HEIGHT * height;
        // The face at a blob's centroid, a hand at its distal point.
        let at = |b: &SkinBlob, hand: bool| {
            if hand {
                b.distal_in_image
            } else {
                b.center_in_image
            }
        };
        let near_blob = |q: Vec2, hand: bool| {
            relabelled
                .skin_blobs
                .iter()
                .filter(|b| at(b, hand).distance(q) <= match_px)
                .min_by(|a, b| at(a, hand).distance(q).total_cmp(&at(b, hand).distance(q)))
        };
        let h2 = height * height;
        let start = |j: Joint, expected_area: f32, hand: bool| match near_blob(p(j), hand) {
            Some(b) => (at(b, hand), b.area_px as f32),
            None => (p(j), expected_area),
        };
        let face = start(Joint::Head, FACE_AREA_OF_HEIGHT_SQ * h2, false);
        let left = start(Joint::LeftHand, HAND_AREA_OF_HEIGHT_SQ * h2, true);
        let right = start(Joint::RightHand, HAND_AREA_OF_HEIGHT_SQ * h2, true);
        self.tracker = SkinTracker::default();
        self.tracker
            .start([face.0, left.0, right.0], [face.1, left.1, right.1]);
        Ok(())
    }
}

/// The subject's height in the image at the initial frame: the silhouette's
/// extent along its axis, unless the initial points say it is cut off (a
/// silhouette shorter than head-to-ankle is a partial one).
fn body_height_at_init(first: &Segmentation, init: &InitPoints) -> f32 {
    let p = |j: Joint| init.points_in_image[j.index()];
    let ankles = p(Joint::LeftFoot).lerp(p(Joint::RightFoot), 0.5);
    let from_points = HEIGHT_FROM_HEAD_TO_ANKLE * p(Joint::Head).distance(ankles);
    let up = first
        .axis_deg
        .map(|a| Vec2::new(a.to_radians().sin(), -a.to_radians().cos()))
        .unwrap_or(Vec2::new(0.0, -1.0));
    let from_silhouette = extent_along(&first.contour_in_image, up);
    if from_silhouette >= from_points / HEIGHT_FROM_HEAD_TO_ANKLE {
        from_silhouette
    } else {
        from_points.max(1.0)
    }
}

/// With `segment.shadow_vote_auto`: the vote turns on for a session when
/// at least this share of the torso's sample band (the clothes the colour
/// classes learn from) is outside the initial silhouette. With the initial
/// points on the body the band lies inside it (a few per cent fall out at
/// its edges); a shirt that reads as the wall's shadow leaves most of it
/// out.
pub(crate) const AUTO_VOTE_MISSING_SHARE: f32 = 0.25;

/// The share of the torso's sample band outside `silhouette`.
fn torso_missing_share(
    silhouette: &ImageGray8,
    init: &InitPoints,
    height: f32,
) -> Result<f32, SegmentError> {
    let mut band = ImageGray8::new(silhouette.width, silhouette.height);
    draw_torso_band(&mut band, init, height)?;
    let (inside, all) = band
        .data
        .iter()
        .zip(&silhouette.data)
        .filter(|(b, _)| **b != 0)
        .fold((0u32, 0u32), |(i, a), (_, s)| {
            (i + u32::from(*s != 0), a + 1)
        });
    Ok(if all == 0 {
        0.0
    } else {
        1.0 - inside as f32 / all as f32
    })
}

/// The torso's colour-sample band (mid-neck to mid-waist along the spine)
/// drawn into `mask`.
fn draw_torso_band(
    mask: &mut ImageGray8,
    init: &InitPoints,
    height: f32,
) -> Result<(), SegmentError> {
    let p = |j: Joint| init.points_in_image[j.index()];
    let neck_mid = p(Joint::Neck).lerp(p(Joint::Chest), 0.5);
    let waist = p(Joint::Spine).lerp(p(Joint::Hips), 0.5);
    let torso_w = TORSO_SAMPLE_WIDTH_OF_HEIGHT * height;
    draw::band(mask, neck_mid, p(Joint::Chest), torso_w)?;
    draw::band(mask, p(Joint::Chest), waist, torso_w)
}

/// Colours of the pixels inside both `silhouette` and `region` that pass
/// `keep`.
fn samples(
    frame: &ImageBgr8,
    silhouette: &ImageGray8,
    region: &ImageGray8,
    keep: impl Fn([f32; 3]) -> bool,
) -> Vec<[f32; 3]> {
    frame
        .data
        .chunks_exact(3)
        .zip(&silhouette.data)
        .zip(&region.data)
        .filter(|((_, s), r)| **s != 0 && **r != 0)
        .map(|((px, _), _)| [px[0] as f32, px[1] as f32, px[2] as f32])
        .filter(|c| keep(*c))
        .collect()
}

/// Sampling-region drawing on masks.
mod draw {
    use glam::Vec2;
    use opencv::core::{Point, Scalar};
    use opencv::imgproc;

    use crate::image::ImageGray8;
    use crate::segment::cv::{cv_err, gray_view_mut};
    use crate::segment::SegmentError;

    fn pt(p: Vec2) -> Point {
        Point::new(p.x.floor() as i32, p.y.floor() as i32)
    }

    /// A filled disc of radius `r` pixels.
    pub fn disc(m: &mut ImageGray8, c: Vec2, r: f32) -> Result<(), SegmentError> {
        let mut v = gray_view_mut(m)?;
        imgproc::circle(
            &mut v,
            pt(c),
            r.round().max(1.0) as i32,
            Scalar::all(255.0),
            imgproc::FILLED,
            imgproc::LINE_8,
            0,
        )
        .map_err(cv_err("circle"))
    }

    /// A thick line of `width` pixels from `a` to `b`.
    pub fn band(m: &mut ImageGray8, a: Vec2, b: Vec2, width: f32) -> Result<(), SegmentError> {
        let mut v = gray_view_mut(m)?;
        imgproc::line(
            &mut v,
            pt(a),
            pt(b),
            Scalar::all(255.0),
            width.round().max(1.0) as i32,
            imgproc::LINE_8,
            0,
        )
        .map_err(cv_err("line"))
    }
}
