//! Configuration of the segmentation stage (`[segment]` in the config file).

use serde::{Deserialize, Serialize};

use super::background::BackgroundThresholds;
use super::SegmentError;

/// How foreground is told from background.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BackgroundMethod {
    /// Per-pixel mean and spread with separate brightness and chromaticity
    /// tests (Horprasert et al. 1999): cast shadows stay background.
    #[default]
    ShadowAware,
    /// OpenCV's MOG2 (per-pixel Gaussian mixture, Zivkovic 2004) with its
    /// shadow detection, learnt on the same background frames.
    Mog2,
    /// OpenCV's KNN subtractor (Zivkovic and van der Heijden 2006) with its
    /// shadow detection, learnt on the same background frames.
    Knn,
}

/// Parameters of the segmentation stage. Lengths given as `*_of_height` are
/// fractions of the subject's height in the image, measured at the initial
/// frame, so that one configuration fits any distance to the camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// Background subtraction method: `shadow_aware` (per-pixel mean and
    /// spread, separate brightness and chromaticity tests), `mog2` or `knn`
    /// (OpenCV's subtractors with their shadow tests). `shadow_aware`
    /// measures best on the synthetic recordings (IoU 0.98 against about
    /// 0.89 and 0.91).
    pub background: BackgroundMethod,
    /// Smallest per-channel spread of a background pixel, grey levels. With
    /// the seed's single background frame the spread is unmeasured; 3 grey
    /// levels is a webcam's noise after H.264 compression.
    pub noise_floor: f32,
    /// Chromaticity distortion (in spreads) above which a pixel is the
    /// person. 4 spreads (tuned on the synthetic recordings) keeps codec
    /// noise and penumbra tint out and still
    /// takes clothes close in colour to the wall.
    pub chroma_sigmas: f32,
    /// Darker than this fraction of the background brightness is the person
    /// even at the background's chromaticity. Indoor soft shadows keep about
    /// half the light (ambient); dark hair and clothes are far below.
    pub shadow_min_brightness: f32,
    /// The weaker chromaticity threshold (spreads) used next to the previous
    /// frame's silhouette (hysteresis): the person moves little between
    /// frames, so a pixel there needs less evidence. 2.5 spreads still
    /// rejects 96 % of pure noise, and what passes is isolated specks that
    /// the opening removes.
    pub weak_chroma_sigmas: f32,
    /// The weaker darkness threshold used next to the previous silhouette:
    /// a pixel darker than this fraction is the person there (the synthetic
    /// and typical indoor shadows keep about 0.6 of the light).
    pub weak_shadow_min_brightness: f32,
    /// How far around the previous frame's silhouette the weak thresholds
    /// apply, as a fraction of height: 0.03 H is a fast limb's motion per
    /// frame at 30 fps.
    pub hysteresis_reach_of_height: f32,
    /// Brighter than this multiple of the background is the person.
    pub highlight_max_brightness: f32,
    /// A brightness drop within this many spreads is plain background, not
    /// shadow (only the reported background code differs).
    pub brightness_sigmas: f32,
    /// Per-frame blending of the frame into the background mean away from
    /// the person, for slow lighting drift (0 = off: a static camera and
    /// light, where learning would only leak the person into the model).
    pub background_update_rate: f32,
    /// Radius of the opening that removes noise specks, pixels.
    pub open_radius_px: u32,
    /// Radius of the closing that bridges small gaps, pixels.
    pub close_radius_px: u32,
    /// Half-width of the band about the silhouette's edge whose pixels are
    /// re-decided by their share of person (0 = off): the optics and the
    /// codec's chroma subsampling blur an edge over about two pixels.
    pub edge_band_px: u32,
    /// Person and background colours closer than this (grey levels) make
    /// an edge too faint to re-decide.
    pub edge_min_contrast: f32,
    /// Widest strip of the body's own shading (its side turned from the
    /// light) that is added outside the edge where the per-pixel test took
    /// it for a cast shadow, pixels (0 = off): a hand's dark side on the
    /// warm-wood recording is up to 6 px wide at 640x480.
    pub shaded_side_max_px: u32,
    /// Holes in the silhouette smaller than this fraction of its area are
    /// filled (clothes like the wall); larger ones (an arm akimbo) stay.
    pub max_hole_fraction: f32,
    /// Shadow vote (0 = off, the default: the per-pixel test alone). A
    /// shirt a little darker than a wall of nearly its colour passes the
    /// per-pixel test as the wall's cast shadow: its chromaticity
    /// distortion is 2–2.5 spreads, under `chroma_sigmas`, where a shadow
    /// of pure darkening has about 1. No single pixel can tell them apart
    /// without letting camera noise through (the distortion of pure noise
    /// is Rayleigh-distributed: 32 % of it is above 1.5 spreads), but a
    /// neighbourhood can: among the shadow pixels within
    /// `shadow_vote_window_px`, noise puts about a third above this many
    /// spreads, a shirt nearly all. Those above it are the person where at
    /// least `shadow_vote_fraction` of the shadow pixels around them are.
    pub shadow_vote_chroma_sigmas: f32,
    /// With `shadow_vote_chroma_sigmas = 0`: turn the vote on (at
    /// [`SHADOW_VOTE_CHROMA_SIGMAS`]) for a session whose clothes read as
    /// the wall's shadow at its initial frame (a quarter or more of the
    /// torso's sample band outside the silhouette). The default: on the
    /// tuning set it changes nothing in its own scenes or at CRF 30 with
    /// blur and takes the grey outfit from 7.93 to 3.19 % h (11.17 → 8.76
    /// cm); on the report set it turns on for the two recordings whose
    /// clothes the per-pixel test loses and leaves the other eleven exactly
    /// as they were (tests/it/MEASUREMENTS.md, "The shadow vote"). `false`:
    /// the per-pixel test alone, as before.
    pub shadow_vote_auto: bool,
    /// Side of the shadow vote's square neighbourhood, pixels (odd).
    pub shadow_vote_window_px: u32,
    /// Share of a neighbourhood's shadow pixels that must be above
    /// `shadow_vote_chroma_sigmas`. For pure noise the share is exp(−t²/2)
    /// at a threshold of t spreads (0.135 at 2, 0.32 at 1.5), with a
    /// spread of about 0.1 where the codec has made neighbours alike; keep
    /// the fraction three of those above it.
    pub shadow_vote_fraction: f32,
    /// A largest region below this fraction of the image is no person.
    pub min_person_area_fraction: f32,
    /// Skin box in OpenCV's 8-bit YCrCb (Chai and Ngan 1999: Cr 133–173,
    /// Cb 77–127), used before the initial frame and to pick the subject's
    /// skin samples at it.
    pub skin_cr_min: u8,
    /// See `skin_cr_min`.
    pub skin_cr_max: u8,
    /// See `skin_cr_min`.
    pub skin_cb_min: u8,
    /// See `skin_cr_min`.
    pub skin_cb_max: u8,
    /// Darker than this luma, chroma is noise: never skin.
    pub skin_y_min: u8,
    /// Learn the subject's own skin colour at the initial frame (face and
    /// hands) instead of keeping the fixed box; this excludes skin-like
    /// backgrounds such as wood and clothes near skin colour.
    pub adapt_skin: bool,
    /// A pixel farther than this Mahalanobis distance from every learnt
    /// colour class is `unknown`. The initial frame under-samples a class
    /// (codec blur at part edges, shading beyond the sampled bands); 8
    /// (measured on the synthetic recordings: 4 left 5-10 % of person
    /// pixels unknown) keeps far colours such as hair out.
    pub class_max_mahalanobis: f32,
    /// Person pixels within this many pixels of the outline take the class
    /// of the interior next to them instead of their own colour's (a blend
    /// with the room; 0 = off). 1 (the outline's own pixels) raises the
    /// label accuracy on every synthetic recording (warm wood 0.932 →
    /// 0.956, the others to 0.973–0.979), and over 44 synthetic runs the
    /// `fit` tracker's takes are the same within noise (2D error +0.015 %
    /// of height, standard error 0.020; MPJPE +0.03 cm, standard error
    /// 0.16). 2 labels better still on wood (0.970) but is not measured
    /// over seeds.
    pub label_rim_px: u32,
    /// Smallest skin blob kept, as a fraction of height squared. A hand is
    /// about 0.004 H²; a tenth of it is a fingertip-sized speck.
    pub min_skin_blob_of_height_sq: f32,
    /// Farthest a face or hand blob may move between frames. Hands reach
    /// about 3 m/s, 0.06 H per frame at 30 fps; 0.2 leaves margin for
    /// lower frame rates.
    pub max_skin_jump_of_height: f32,
    /// Largest ratio of a blob's area to the tracked one's, either way.
    pub max_skin_area_ratio: f32,
    /// A face blob this many times its usual area, with a hand gone
    /// missing next to it, is reported as a merged face and hand.
    pub merge_area_ratio: f32,
    /// Half-width of the smoothing of L(s) along the contour: 0.01 H is
    /// about a finger's width, below any limb.
    pub l_smoothing_of_height: f32,
    /// Least prominence of an L(s) maximum to count as an extremity: 0.04 H
    /// is half a forearm's width, above the bumps of elbows and knees.
    pub l_min_prominence_of_height: f32,
    /// Half-width of the band about the body axis searched for the head
    /// top: the head's half-breadth is about 0.05 H.
    pub head_band_of_height: f32,
    /// L(s) maxima closer than this to the head top are the head itself.
    pub head_exclusion_of_height: f32,
    /// An extremity lower than this share of the way from the centroid to
    /// the silhouette's bottom is a foot; hanging hands reach about halfway.
    pub foot_zone_fraction: f32,
}

/// The shadow vote's neighbourhood: 9 px is under a forearm's width at
/// 640×480 (about 20 px), so the vote stays within one limb, and holds 81
/// pixels, enough for the share of noise to stay near its mean.
pub const SHADOW_VOTE_WINDOW_PX: u32 = 9;
/// The vote's threshold where it is on. The (threshold, fraction) pairs
/// that keep pure noise's share, exp(−t²/2), three of its spreads (about
/// 12 independent pixels in a window) under the fraction are 1.25 and 0.9,
/// 1.5 and 0.75, 1.75 and 0.6, 2 and 0.45. Over the tuning set in its own
/// scenes, a light grey outfit and CRF 30 with motion blur, their mean
/// MPJPE is 6.24, 6.20, 6.27 and 6.17 cm (6.91 without the vote;
/// `accuracy::segment_sweep`, tests/it/MEASUREMENTS.md): the best two are
/// 0.03 cm apart on one render seed, counted a tie. Of them, 1.5 has the
/// better 2D error (1.51 against 1.53 % h) and still finds a shirt of 2.4
/// spreads under the figure's shading (the unit test
/// `a_shirt_like_the_wall_in_shadow_is_found_by_the_vote_only`: IoU above
/// 0.95, against 0.89 with 2).
pub const SHADOW_VOTE_CHROMA_SIGMAS: f32 = 1.5;
/// The fraction paired with [`SHADOW_VOTE_CHROMA_SIGMAS`]: noise's share
/// above 1.5 spreads is 0.32, its spread about 0.135, and 0.75 is three of
/// those above it.
pub const SHADOW_VOTE_FRACTION: f32 = 0.75;

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            background: BackgroundMethod::ShadowAware,
            noise_floor: 3.0,
            chroma_sigmas: 4.0,
            shadow_min_brightness: 0.4,
            weak_chroma_sigmas: 2.5,
            weak_shadow_min_brightness: 0.5,
            hysteresis_reach_of_height: 0.03,
            highlight_max_brightness: 1.3,
            brightness_sigmas: 3.0,
            background_update_rate: 0.0,
            open_radius_px: 1,
            close_radius_px: 2,
            edge_band_px: 2,
            edge_min_contrast: 12.0,
            shaded_side_max_px: 7,
            max_hole_fraction: 0.01,
            min_person_area_fraction: 0.002,
            shadow_vote_chroma_sigmas: 0.0,
            shadow_vote_auto: true,
            shadow_vote_window_px: SHADOW_VOTE_WINDOW_PX,
            shadow_vote_fraction: SHADOW_VOTE_FRACTION,
            skin_cr_min: 133,
            skin_cr_max: 173,
            skin_cb_min: 77,
            skin_cb_max: 127,
            skin_y_min: 40,
            adapt_skin: true,
            class_max_mahalanobis: 8.0,
            label_rim_px: 1,
            min_skin_blob_of_height_sq: 0.0004,
            max_skin_jump_of_height: 0.2,
            max_skin_area_ratio: 3.0,
            merge_area_ratio: 1.1,
            l_smoothing_of_height: 0.01,
            l_min_prominence_of_height: 0.04,
            head_band_of_height: 0.05,
            head_exclusion_of_height: 0.12,
            foot_zone_fraction: 0.6,
        }
    }
}

impl SegmentConfig {
    /// The shadow-aware background test's thresholds of this configuration.
    pub fn background_thresholds(&self) -> BackgroundThresholds {
        BackgroundThresholds {
            noise_floor: self.noise_floor,
            chroma_sigmas: self.chroma_sigmas,
            shadow_min_brightness: self.shadow_min_brightness,
            highlight_max_brightness: self.highlight_max_brightness,
            brightness_sigmas: self.brightness_sigmas,
            weak_chroma_sigmas: self.weak_chroma_sigmas,
            weak_shadow_min_brightness: self.weak_shadow_min_brightness,
            vote_chroma_sigmas: self.shadow_vote_chroma_sigmas,
        }
    }

    /// Checks every field's range; the error names the first bad field.
    pub fn validate(&self) -> Result<(), SegmentError> {
        let positive = [
            ("noise_floor", self.noise_floor),
            ("chroma_sigmas", self.chroma_sigmas),
            ("brightness_sigmas", self.brightness_sigmas),
            ("weak_chroma_sigmas", self.weak_chroma_sigmas),
            ("class_max_mahalanobis", self.class_max_mahalanobis),
            ("edge_min_contrast", self.edge_min_contrast),
            ("max_skin_jump_of_height", self.max_skin_jump_of_height),
            (
                "l_min_prominence_of_height",
                self.l_min_prominence_of_height,
            ),
            ("head_band_of_height", self.head_band_of_height),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(field, format!("must be a positive number, got {v}")));
            }
        }
        let unit = [
            ("shadow_min_brightness", self.shadow_min_brightness),
            (
                "weak_shadow_min_brightness",
                self.weak_shadow_min_brightness,
            ),
            (
                "hysteresis_reach_of_height",
                self.hysteresis_reach_of_height,
            ),
            ("background_update_rate", self.background_update_rate),
            ("max_hole_fraction", self.max_hole_fraction),
            ("min_person_area_fraction", self.min_person_area_fraction),
            (
                "min_skin_blob_of_height_sq",
                self.min_skin_blob_of_height_sq,
            ),
            ("l_smoothing_of_height", self.l_smoothing_of_height),
            ("head_exclusion_of_height", self.head_exclusion_of_height),
            ("foot_zone_fraction", self.foot_zone_fraction),
        ];
        for (field, v) in unit {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(field, format!("must be within 0..=1, got {v}")));
            }
        }
        let vote = self.shadow_vote_chroma_sigmas;
        if !(vote.is_finite() && (vote == 0.0 || (vote > 0.0 && vote < self.chroma_sigmas))) {
            return Err(bad(
                "shadow_vote_chroma_sigmas",
                format!("must be 0 (off) or between 0 and chroma_sigmas, got {vote}"),
            ));
        }
        let window = self.shadow_vote_window_px;
        if !(3..=31).contains(&window) || window % 2 == 0 {
            return Err(bad(
                "shadow_vote_window_px",
                format!("must be an odd number of pixels from 3 to 31, got {window}"),
            ));
        }
        if !(self.shadow_vote_fraction > 0.0 && self.shadow_vote_fraction <= 1.0) {
            return Err(bad(
                "shadow_vote_fraction",
                format!(
                    "must be within 0..1 (above 0), got {}",
                    self.shadow_vote_fraction
                ),
            ));
        }
        if !(self.highlight_max_brightness.is_finite() && self.highlight_max_brightness >= 1.0) {
            return Err(bad(
                "highlight_max_brightness",
                format!("must be at least 1, got {}", self.highlight_max_brightness),
            ));
        }
        for (field, v) in [
            ("max_skin_area_ratio", self.max_skin_area_ratio),
            ("merge_area_ratio", self.merge_area_ratio),
        ] {
            if !(v.is_finite() && v >= 1.0) {
                return Err(bad(field, format!("must be at least 1, got {v}")));
            }
        }
        if self.label_rim_px > MAX_LABEL_RIM_PX {
            return Err(bad(
                "label_rim_px",
                format!(
                    "must be at most {MAX_LABEL_RIM_PX}, got {}",
                    self.label_rim_px
                ),
            ));
        }
        if self.shaded_side_max_px > MAX_SHADED_SIDE_PX {
            return Err(bad(
                "shaded_side_max_px",
                format!(
                    "must be at most {MAX_SHADED_SIDE_PX}, got {}",
                    self.shaded_side_max_px
                ),
            ));
        }
        if self.skin_cr_min > self.skin_cr_max {
            return Err(bad("skin_cr_min", "must not exceed skin_cr_max".into()));
        }
        if self.skin_cb_min > self.skin_cb_max {
            return Err(bad("skin_cb_min", "must not exceed skin_cb_max".into()));
        }
        Ok(())
    }
}

/// Widest rim relabelled: a limb is a dozen pixels wide at 640×480, and a
/// rim wider than a third of it would have no interior left to vote.
const MAX_LABEL_RIM_PX: u32 = 4;

/// Widest shaded side looked for: a strip wider than a forearm at 640×480
/// would be a shadow of the person's own size.
const MAX_SHADED_SIDE_PX: u32 = 16;

fn bad(field: &'static str, message: String) -> SegmentError {
    SegmentError::Config { field, message }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips_through_toml() {
        let cfg = SegmentConfig::default();
        cfg.validate().expect("valid default");
        let text = toml::to_string(&cfg).expect("serialise");
        let back: SegmentConfig = toml::from_str(&text).expect("parse");
        assert_eq!(back, cfg);
    }

    #[test]
    fn partial_toml_keeps_defaults_and_unknown_keys_fail() {
        let cfg: SegmentConfig = toml::from_str("chroma_sigmas = 4.5").expect("parse");
        assert_eq!(cfg.chroma_sigmas, 4.5);
        assert_eq!(cfg.noise_floor, SegmentConfig::default().noise_floor);
        let err = toml::from_str::<SegmentConfig>("chroma_sigma = 4.5").expect_err("typo");
        assert!(err.to_string().contains("chroma_sigma"), "{err}");
    }

    #[test]
    fn validate_names_the_field() {
        let cfg = SegmentConfig {
            shadow_min_brightness: 1.5,
            ..SegmentConfig::default()
        };
        let err = cfg.validate().expect_err("out of range");
        assert!(err.to_string().contains("shadow_min_brightness"), "{err}");
        let cfg = SegmentConfig {
            skin_cr_min: 200,
            ..SegmentConfig::default()
        };
        assert!(cfg
            .validate()
            .expect_err("min > max")
            .to_string()
            .contains("skin_cr_min"));
    }
}
