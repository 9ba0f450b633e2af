//! The trunk's turn about its own long axis (yaw), from the image.
//!
//! The seed puts the whole trunk at depth 0 and turns it in the image plane
//! only, so a subject who turns the shoulders 40° keeps them square to the
//! camera, and every arm hangs from a shoulder 5–10 cm off. Here:
//! - **Magnitude**, from foreshortening: the shoulders' image width across
//!   the trunk axis against the initial frame's (where the subject faces
//!   the camera) is cos(yaw); the same for the hips, for the pelvis. A width
//!   whose sign flipped (the left shoulder on the image's left) is a turn
//!   past 90°.
//! - **Sign**, which foreshortening cannot give (a turn of +30° and −30°
//!   look alike): from the face. A face is skin on the front of a round
//!   head with hair around the back, so when the head turns toward image
//!   +x its skin blob moves toward the +x side of the head's silhouette
//!   ([`face_turn`]). The sign is kept while the trunk stays turned, and
//!   forgotten once it is square again; without a sign the trunk stays
//!   square (a guessed sign is as often wrong, and wrong costs twice what
//!   square does).
//!
//! The seed's square trunk stays selectable ([`TrunkRule::Plane`]).

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::image::{mask_at, steps_on_mask, ImageGray8};

/// How the trunk turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrunkRule {
    /// In the image plane only (the seed's rule: the trunk at depth 0).
    Plane,
    /// Also about its long axis: shoulders and pelvis by their widths'
    /// foreshortening, signed by the face ([`face_turn`]).
    Yaw,
}

/// A width takes yaw only once it is shorter than this fraction of its
/// initial width: the tracked shoulders and hips wander by a pixel or two
/// on a 40–70 px span, and acos is steepest at 1 (3 % of narrowing is
/// already 14°). acos(0.95) ≈ 18° is the smallest turn seen.
pub const YAW_DEADBAND: f32 = 0.95;

/// A face this far off the head's middle (fraction of the head's
/// half-width at the face's row, [`face_turn`]) gives the sign: a frontal
/// face with symmetric hair sits within a few per cent of it, a head
/// turned 30° about a third of its half-width over.
pub const FACE_TURN_MIN: f32 = 0.12;

/// The longest walk from the face across the head to the background, as a
/// fraction of the body's image height: head breadth is about 0.09 H (with
/// hair 0.1 H, Drillis and Contini), and a face at one side walks nearly
/// all of it to the other; a longer walk ran into a raised arm or a hand.
pub const MAX_HEAD_WALK_OF_HEIGHT: f32 = 0.12;

/// Signed width of the pair (`left`, `right`) across the trunk axis `up`
/// (frontal-plane vectors: X right, Y up): positive while the subject's left
/// point is on the subject's left as seen from the front (image +x for an
/// upright subject facing the camera).
pub fn width_across(left: Vec2, right: Vec2, up: Vec2) -> f32 {
    let Some(up) = up.try_normalize() else {
        return left.x - right.x;
    };
    // The right-hand perpendicular of `up`: +X for an upright trunk.
    let across = Vec2::new(up.y, -up.x);
    (left - right).dot(across)
}

/// Yaw magnitude, radians in [0, π], of a pair whose signed width is
/// `width` against `width0` at the initial frame; 0 within the deadband.
pub fn yaw_magnitude(width: f32, width0: f32, deadband: f32) -> f32 {
    if width0.abs() < f32::EPSILON || !width.is_finite() {
        return 0.0;
    }
    let ratio = width / width0;
    if ratio >= deadband {
        return 0.0;
    }
    (ratio / deadband).clamp(-1.0, 1.0).acos()
}

/// Which way the trunk is turned, carried from frame to frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct YawSign {
    sign: Option<f32>,
}

impl YawSign {
    /// This frame's sign (+1: the trunk's front turned toward image +x),
    /// from the face cue (`face`: [`face_turn`]) and whether the trunk is
    /// `turned` at all. A decisive face sets the sign; a square trunk with
    /// no decisive face forgets it.
    pub fn update(&mut self, turned: bool, face: Option<f32>) -> Option<f32> {
        match face {
            Some(f) if f.abs() >= FACE_TURN_MIN => self.sign = Some(f.signum()),
            _ if !turned => self.sign = None,
            _ => {}
        }
        self.sign
    }
}

/// Where the face sits across its head, in [−1, 1]: the offset of the face
/// blob's centre `face_in_image` from the middle of the head's silhouette
/// along that image row, over the head's half-width there; positive when
/// the face is toward image +x (the head turned so that its front faces
/// +x). `None` unless the walks from the face to the background on both
/// sides end within `max_walk_px` (a hand or a raised arm touching
/// the head joins its silhouette).
pub fn face_turn(silhouette: &ImageGray8, face_in_image: Vec2, max_walk_px: f32) -> Option<f32> {
    if !mask_at(silhouette, face_in_image) {
        return None;
    }
    let toward_plus_x = steps_on_mask(silhouette, face_in_image, Vec2::X, max_walk_px)?;
    let toward_minus_x = steps_on_mask(silhouette, face_in_image, -Vec2::X, max_walk_px)?;
    let span = toward_plus_x + toward_minus_x;
    if span <= 0.0 {
        return None;
    }
    // The head's middle is (plus − minus) / 2 from the face, toward +x.
    Some((toward_minus_x - toward_plus_x) / span)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn width_across_is_measured_across_a_rolled_trunk() {
        // Upright: the left shoulder 20 cm to +x.
        let w = width_across(Vec2::new(20.0, 0.0), Vec2::ZERO, Vec2::Y);
        assert!((w - 20.0).abs() < 1e-5);
        // The trunk rolled 90° to image −x (up along −X): across is +Y.
        let w = width_across(Vec2::new(0.0, 20.0), Vec2::ZERO, -Vec2::X);
        assert!((w - 20.0).abs() < 1e-5, "{w}");
        // Turned past profile: the left shoulder on the image's left.
        let w = width_across(Vec2::new(-5.0, 0.0), Vec2::ZERO, Vec2::Y);
        assert!((w + 5.0).abs() < 1e-5);
    }

    #[test]
    fn yaw_magnitude_is_the_arc_cosine_of_the_width_ratio_beyond_the_deadband() {
        assert_eq!(yaw_magnitude(40.0, 40.0, 0.95), 0.0);
        assert_eq!(yaw_magnitude(38.5, 40.0, 0.95), 0.0);
        let half = yaw_magnitude(0.5 * 0.95 * 40.0, 40.0, 0.95);
        assert!((half - 60f32.to_radians()).abs() < 1e-4, "{half}");
        let profile = yaw_magnitude(0.0, 40.0, 0.95);
        assert!((profile - 90f32.to_radians()).abs() < 1e-4);
        let back = yaw_magnitude(-40.0, 40.0, 0.95);
        assert!((back - 180f32.to_radians()).abs() < 1e-4);
        assert_eq!(yaw_magnitude(10.0, 0.0, 0.95), 0.0);
    }

    #[test]
    fn the_sign_comes_from_a_decisive_face_and_is_forgotten_once_square() {
        let mut sign = YawSign::default();
        // No face yet: turned, but no sign.
        assert_eq!(sign.update(true, None), None);
        assert_eq!(sign.update(true, Some(0.05)), None);
        // The face shows the turn toward −x.
        assert_eq!(sign.update(true, Some(-0.3)), Some(-1.0));
        // Kept while the face is hidden or ambiguous.
        assert_eq!(sign.update(true, None), Some(-1.0));
        assert_eq!(sign.update(true, Some(0.02)), Some(-1.0));
        // Square again: forgotten.
        assert_eq!(sign.update(false, None), None);
        assert_eq!(sign.update(true, None), None);
        // A turned head on a square trunk still gives the sign.
        assert_eq!(sign.update(false, Some(0.4)), Some(1.0));
    }

    /// A head disc of radius 10 px around (50, 30), a face at `face_x`.
    fn head_with_face(face_x: f32) -> (ImageGray8, Vec2) {
        let mut mask = ImageGray8::new(100, 60);
        for y in 0..60u32 {
            for x in 0..100u32 {
                let d = Vec2::new(x as f32 + 0.5 - 50.0, y as f32 + 0.5 - 30.0);
                if d.length() <= 10.0 {
                    mask.set(x, y, 255);
                }
            }
        }
        (mask, Vec2::new(face_x, 30.5))
    }

    #[test]
    fn a_face_off_the_head_s_middle_reads_as_a_turn_toward_that_side() {
        let (mask, centred) = head_with_face(50.0);
        let f = face_turn(&mask, centred, 25.0).expect("inside the head");
        assert!(f.abs() < 0.1, "{f}");
        let (mask, right) = head_with_face(55.0);
        let f = face_turn(&mask, right, 25.0).expect("inside the head");
        assert!((f - 0.5).abs() < 0.1, "{f}");
        let (mask, left) = head_with_face(44.0);
        let f = face_turn(&mask, left, 25.0).expect("inside the head");
        assert!((f + 0.6).abs() < 0.1, "{f}");
    }

    #[test]
    fn a_head_joined_to_an_arm_or_a_face_outside_gives_no_cue() {
        let (mut mask, face) = head_with_face(50.0);
        // A raised arm touching the head on its +x side, out to the edge.
        for x in 55..100u32 {
            for y in 28..33u32 {
                mask.set(x, y, 255);
            }
        }
        assert_eq!(face_turn(&mask, face, 25.0), None);
        let (mask, _) = head_with_face(50.0);
        assert_eq!(face_turn(&mask, Vec2::new(5.0, 5.0), 25.0), None);
    }
}
