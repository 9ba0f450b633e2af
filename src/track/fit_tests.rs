//! Fit tracker on the synthetic stick figure of the seed tests, with a
//! label image drawn part by part (skin head and hands, upper-garment
//! torso and arms, lower-garment legs).

use glam::Vec2;

use super::fit::FitTracker;
use super::seed_tests::{
    mask_of, moved, seg_of, segment_distance, t_pose, H, HEAD_RADIUS, LIMB_RADIUS, W,
};
use super::TrackConfig;
use crate::image::{ImageBgr8, ImageGray8};
use crate::segment::{PartClass, Segmentation};
use crate::skeleton::{InitPoints, Joint, JOINT_COUNT};

/// Radius of the drawn hands (skin), pixels.
const HAND_RADIUS: f32 = 5.0;

/// The class of each pixel: front to back, hands, arms, head, legs,
/// torso.
fn labels_of(points: &[Vec2; JOINT_COUNT], silhouette: &ImageGray8) -> ImageGray8 {
    let p = |j: Joint| points[j.index()];
    let mut out = ImageGray8::new(W, H);
    let arm = |q: Vec2| {
        [
            (Joint::LeftUpperArm, Joint::LeftLowerArm),
            (Joint::LeftLowerArm, Joint::LeftHand),
            (Joint::RightUpperArm, Joint::RightLowerArm),
            (Joint::RightLowerArm, Joint::RightHand),
        ]
        .iter()
        .any(|(a, b)| segment_distance(q, p(*a), p(*b)) <= LIMB_RADIUS)
    };
    let leg = |q: Vec2| {
        [
            (Joint::LeftUpperLeg, Joint::LeftLowerLeg),
            (Joint::LeftLowerLeg, Joint::LeftFoot),
            (Joint::RightUpperLeg, Joint::RightLowerLeg),
            (Joint::RightLowerLeg, Joint::RightFoot),
        ]
        .iter()
        .any(|(a, b)| segment_distance(q, p(*a), p(*b)) <= LIMB_RADIUS)
    };
    for y in 0..H {
        for x in 0..W {
            if silhouette.get(x, y) == 0 {
                continue;
            }
            let q = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let class = if q.distance(p(Joint::LeftHand)) <= HAND_RADIUS
                || q.distance(p(Joint::RightHand)) <= HAND_RADIUS
                || q.distance(p(Joint::Head)) <= HEAD_RADIUS
            {
                PartClass::Skin
            } else if arm(q) {
                PartClass::Upper
            } else if leg(q) {
                PartClass::Lower
            } else {
                PartClass::Upper
            };
            out.set(x, y, class.code());
        }
    }
    out
}

fn scene(points: &[Vec2; JOINT_COUNT]) -> (ImageBgr8, Segmentation) {
    let mask = mask_of(points);
    let labels = labels_of(points, &mask);
    let mut seg = seg_of(mask, points);
    seg.labels = labels;
    (ImageBgr8::new(W, H), seg)
}

fn start(points: &[Vec2; JOINT_COUNT]) -> FitTracker {
    let (frame, seg) = scene(points);
    let init = InitPoints {
        frame: 0,
        points_in_image: *points,
    };
    let cfg = TrackConfig {
        // The figure is small: sample every pixel.
        fit_downscale: 1,
        ..TrackConfig::default()
    };
    FitTracker::new(&cfg, &init, &frame, &seg).expect("tracker starts")
}

#[test]
fn a_raised_arm_is_followed_by_elbow_and_hand() {
    let pose = t_pose();
    let mut tracker = start(&pose);
    let shoulder = pose[Joint::LeftUpperArm.index()];
    let mut truth = pose;
    for k in 1..=5 {
        // The left arm (image right) rises 8° per frame about the shoulder.
        let turn = Vec2::from_angle(-(8.0 * k as f32).to_radians());
        truth = pose;
        for j in [Joint::LeftLowerArm, Joint::LeftHand] {
            truth[j.index()] = shoulder + turn.rotate(pose[j.index()] - shoulder);
        }
        let (frame, seg) = scene(&truth);
        let out = tracker.process(&frame, &seg).expect("frame tracks");
        assert!(!out.lost);
    }
    let (frame, seg) = scene(&truth);
    let out = tracker.process(&frame, &seg).expect("frame tracks");
    for j in [
        Joint::LeftLowerArm,
        Joint::LeftHand,
        Joint::RightHand,
        Joint::Head,
    ] {
        let err = out.points_in_image[j.index()].distance(truth[j.index()]);
        assert!(err < 3.0, "{}: error {err} px", j.name());
    }
    assert!(out.confidence[Joint::LeftHand.index()] > 0.5);
}

#[test]
fn a_shifting_figure_is_followed_and_a_vanished_one_held() {
    let pose = t_pose();
    let mut tracker = start(&pose);
    let step = Vec2::new(3.0, 0.0);
    let mut truth = pose;
    for k in 1..=5 {
        truth = moved(&pose, step * k as f32);
        let (frame, seg) = scene(&truth);
        let out = tracker.process(&frame, &seg).expect("frame tracks");
        for j in Joint::ALL {
            let err = out.points_in_image[j.index()].distance(truth[j.index()]);
            // The drawn hands (a disc at the arm's end) are shorter than
            // the model's (a capsule along the forearm): along the arm
            // they are free by a few pixels, so the trailing hand of a
            // sideways shift lags up to two 3 px steps before the disc's
            // end pulls it (measured: 3, 6, 1.3, 0.4, 1.5 px).
            // The elbows have no evidence of their own inside a straight
            // sleeve either: they follow the shoulder and hand by the bone
            // clamp, up to a step late (measured 3.02 px).
            let tolerance = match j {
                Joint::LeftHand | Joint::RightHand => 7.0,
                Joint::LeftLowerArm | Joint::RightLowerArm => 4.0,
                _ => 3.0,
            };
            assert!(err < tolerance, "frame {k} {}: error {err} px", j.name());
        }
    }
    // Gone: lost, the last pose held.
    let empty = ImageGray8::new(W, H);
    let mut seg = seg_of(empty.clone(), &pose);
    seg.labels = empty;
    let held = tracker
        .process(&ImageBgr8::new(W, H), &seg)
        .expect("frame tracks");
    assert!(held.lost);
    assert!(held.confidence.iter().all(|&c| c == 0.0));
    // Back, but every person pixel of an unlearnt colour: no part
    // matches, the fit's confidence collapses and it reports lost.
    let (frame, mut seg) = scene(&truth);
    for v in &mut seg.labels.data {
        if *v != 0 {
            *v = PartClass::Shoes.code();
        }
    }
    let collapsed = tracker.process(&frame, &seg).expect("frame tracks");
    assert!(collapsed.lost);
    // Back 20 px further right: re-acquired there.
    let back = moved(&truth, Vec2::new(20.0, 0.0));
    let (frame, seg) = scene(&back);
    let out = tracker.process(&frame, &seg).expect("frame tracks");
    assert!(!out.lost);
    let err = out.points_in_image[Joint::Head.index()].distance(back[Joint::Head.index()]);
    assert!(err < 3.0, "head error {err} px after re-acquisition");
}
