//! Apparent thickness as depth evidence (issue: "the apparent thickness of
//! the limb against its thickness at the initial frame"). The camera is a
//! pinhole: a forearm 40 cm nearer than the body at 3.5 m looks 13 % wider,
//! one 40 cm farther 10 % narrower, whatever its foreshortening. The width
//! is the silhouette's, across the bone, where the limb stands free (both
//! sides reach the background); its reference is learnt while the bone's
//! image has its full length (the bone lies in the image plane, at the
//! body's depth).

use glam::Vec2;

use crate::image::ImageGray8;
use crate::image::{mask_at, steps_on_mask};
use crate::skeleton::{InitPoints, Joint, JOINT_COUNT};

/// Stations along a bone where its width is measured (fractions from the
/// parent joint): away from the joints, whose silhouette bulges (elbow,
/// hand, sleeve ends). Many: one station's width is whole pixels, and the
/// mean over a slanted edge's steps is finer.
const STATIONS: [f32; 9] = [0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7];
/// Fewest free stations for a width.
const MIN_FREE_STATIONS: usize = 5;
/// A walk across the limb longer than this fraction of the body's image
/// height left the limb over the body (limbs are at most 0.06 H in radius,
/// Drillis and Contini): no free width there.
const MAX_WALK_OF_HEIGHT: f32 = 0.09;
/// A width is the reference only while the bone's image is at least this
/// fraction of its initial length: then it lies within acos(0.95) ≈ 18° of
/// the image plane, at most a third of its length out of it.
const REFERENCE_LENGTH_SHARE: f32 = 0.95;
/// Widths averaged into the reference (median): a few frames of the held
/// initial pose.
const REFERENCE_SAMPLES: usize = 5;
/// Width ratios within this of 1 are no evidence: a pixel of a 10 px wide
/// forearm is 10 %, and the edge decision wobbles by that much.
const DEAD_ZONE: f32 = 0.08;
/// A width ratio this far past the dead zone is full evidence (±1): 20 %
/// wider is a forearm about 60 cm nearer than the body at 3.5 m (an arm
/// reaching forward); the dead zone's 8 % is about 26 cm.
const FULL_EVIDENCE_RATIO: f32 = 0.12;

/// The forearms measured, (elbow, hand), in [`crate::solve::Limb::ALL`]
/// order (the arms come first). The upper arms are not: near the shoulder
/// the sleeve and the deltoid bulge, and their width followed the true
/// depth no better than chance on the synthetic recordings.
const FOREARMS: [(Joint, Joint); 2] = [
    (Joint::LeftLowerArm, Joint::LeftHand),
    (Joint::RightLowerArm, Joint::RightHand),
];

/// The half-width of the silhouette across the bone `a`→`b` where the limb
/// stands free: the mean over [`STATIONS`] of the walks from the bone
/// across to the background (without the widest and the narrowest), `None`
/// unless [`MIN_FREE_STATIONS`] end in the background within `max_px`
/// steps on both sides.
pub fn free_half_width(silhouette: &ImageGray8, a: Vec2, b: Vec2, max_px: f32) -> Option<f32> {
    let dir = (b - a).try_normalize()?;
    let n = dir.perp();
    let mut widths = [0.0f32; STATIONS.len()];
    let mut free = 0;
    for &s in &STATIONS {
        let at = a.lerp(b, s);
        if !mask_at(silhouette, at) {
            continue;
        }
        let walk = |step: Vec2| steps_on_mask(silhouette, at, step, max_px);
        if let (Some(left), Some(right)) = (walk(n), walk(-n)) {
            widths[free] = (left + right) * 0.5;
            free += 1;
        }
    }
    if free < MIN_FREE_STATIONS {
        return None;
    }
    let widths = &mut widths[..free];
    widths.sort_by(f32::total_cmp);
    let kept = &widths[1..free - 1];
    Some(kept.iter().sum::<f32>() / kept.len() as f32)
}

/// Per forearm, its reference width and the depth evidence of each frame.
#[derive(Debug, Clone)]
pub struct ThicknessCue {
    init_length_px: [f32; 2],
    max_walk_px: f32,
    samples: [Vec<f32>; 2],
    reference_px: [Option<f32>; 2],
}

impl ThicknessCue {
    /// A cue for the subject of `init` (no reference yet).
    pub fn new(init: &InitPoints) -> ThicknessCue {
        let p = |j: Joint| init.points_in_image[j.index()];
        let ys = init.points_in_image.iter().map(|q| q.y);
        let height_px = ys.clone().fold(f32::MIN, f32::max) - ys.fold(f32::MAX, f32::min);
        ThicknessCue {
            init_length_px: FOREARMS.map(|(a, b)| p(a).distance(p(b))),
            max_walk_px: (MAX_WALK_OF_HEIGHT * height_px).max(2.0),
            samples: Default::default(),
            reference_px: [None; 2],
        }
    }

    /// This frame's evidence, per limb in [`crate::solve::Limb::ALL`]
    /// order (the legs' is always `None`), that the middle of the forearm
    /// is nearer the camera than the body, in [−1, 1]: a forearm wider
    /// than its reference is nearer, a narrower one farther.
    pub fn observe(
        &mut self,
        silhouette: &ImageGray8,
        points: &[Vec2; JOINT_COUNT],
    ) -> [Option<f32>; 4] {
        let mut evidence = [None; 4];
        for (k, &(a, b)) in FOREARMS.iter().enumerate() {
            let (pa, pb) = (points[a.index()], points[b.index()]);
            let Some(width) = free_half_width(silhouette, pa, pb, self.max_walk_px) else {
                continue;
            };
            match self.reference_px[k] {
                Some(reference) => evidence[k] = strength(width / reference - 1.0),
                None => {
                    if pa.distance(pb) >= REFERENCE_LENGTH_SHARE * self.init_length_px[k] {
                        let s = &mut self.samples[k];
                        s.push(width);
                        if s.len() >= REFERENCE_SAMPLES {
                            s.sort_by(f32::total_cmp);
                            self.reference_px[k] = Some(s[s.len() / 2]);
                        }
                    }
                }
            }
        }
        evidence
    }
}

/// Evidence of a relative width change: none within [`DEAD_ZONE`], ±1 at
/// [`FULL_EVIDENCE_RATIO`] beyond it.
fn strength(change: f32) -> Option<f32> {
    (change.abs() > DEAD_ZONE).then(|| {
        (change.signum() * (change.abs() - DEAD_ZONE) / FULL_EVIDENCE_RATIO).clamp(-1.0, 1.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A vertical bar of half-width `r` about x = 20, rows 5..45.
    fn bar(r: u32) -> ImageGray8 {
        let mut m = ImageGray8::new(40, 50);
        for y in 5..45 {
            for x in 20 - r..20 + r {
                m.set(x, y, 255);
            }
        }
        m
    }

    #[test]
    fn half_width_of_a_free_bar_and_none_over_the_body() {
        let a = Vec2::new(20.0, 10.0);
        let b = Vec2::new(20.0, 40.0);
        let w = free_half_width(&bar(5), a, b, 12.0).expect("free");
        assert!((w - 5.0).abs() <= 0.5, "{w}");
        // The same bar merged into a body: the walk never reaches the room.
        let mut body = bar(5);
        for y in 5..45 {
            for x in 0..40 {
                body.set(x, y, 255);
            }
        }
        assert_eq!(free_half_width(&body, a, b, 12.0), None);
    }

    fn init() -> InitPoints {
        let mut points = [Vec2::ZERO; JOINT_COUNT];
        for (j, y) in [
            (Joint::Head, 0.0),
            (Joint::LeftFoot, 200.0),
            (Joint::LeftUpperArm, 10.0),
            (Joint::LeftLowerArm, 25.0),
            (Joint::LeftHand, 40.0),
            (Joint::RightUpperArm, 10.0),
            (Joint::RightLowerArm, 25.0),
            (Joint::RightHand, 40.0),
        ] {
            points[j.index()] = Vec2::new(20.0, y);
        }
        InitPoints {
            frame: 0,
            points_in_image: points,
        }
    }

    #[test]
    fn a_wider_forearm_is_nearer_a_narrower_one_farther() {
        let init = init();
        let mut cue = ThicknessCue::new(&init);
        let points = init.points_in_image;
        for _ in 0..REFERENCE_SAMPLES {
            assert_eq!(cue.observe(&bar(5), &points), [None; 4]);
        }
        // Same width: no evidence.
        assert_eq!(cue.observe(&bar(5), &points), [None; 4]);
        // 40 % wider: both forearms forward, in full.
        assert_eq!(
            cue.observe(&bar(7), &points),
            [Some(1.0), Some(1.0), None, None]
        );
        let narrow = cue.observe(&bar(4), &points);
        assert!(narrow[0].is_some_and(|e| e < 0.0) && narrow[1].is_some_and(|e| e < 0.0));
    }
}
