//! Seed tracker on small synthetic scenes: a textured stick figure whose
//! mask, centroid, axis and hand blobs are made by hand.

use glam::Vec2;

use super::seed::SeedTracker;
use super::TrackConfig;
use crate::image::{ImageBgr8, ImageGray8};
use crate::segment::moments::shape_moments;
use crate::segment::{Segmentation, SkinBlob, SkinLabel};
use crate::skeleton::{InitPoints, Joint, JOINT_COUNT};

pub(super) const W: u32 = 200;
pub(super) const H: u32 = 240;
pub(super) const LIMB_RADIUS: f32 = 5.0;
pub(super) const HEAD_RADIUS: f32 = 10.0;

/// A T-pose of a figure about 170 px tall.
pub(super) fn t_pose() -> [Vec2; JOINT_COUNT] {
    let mut p = [Vec2::ZERO; JOINT_COUNT];
    let mut set = |j: Joint, x: f32, y: f32| p[j.index()] = Vec2::new(x, y);
    set(Joint::Hips, 100.0, 140.0);
    set(Joint::Spine, 100.0, 120.0);
    set(Joint::Chest, 100.0, 100.0);
    set(Joint::Neck, 100.0, 80.0);
    set(Joint::Head, 100.0, 62.0);
    set(Joint::LeftUpperArm, 112.0, 84.0);
    set(Joint::LeftLowerArm, 134.0, 84.0);
    set(Joint::LeftHand, 156.0, 84.0);
    set(Joint::RightUpperArm, 88.0, 84.0);
    set(Joint::RightLowerArm, 66.0, 84.0);
    set(Joint::RightHand, 44.0, 84.0);
    set(Joint::LeftUpperLeg, 108.0, 140.0);
    set(Joint::LeftLowerLeg, 110.0, 176.0);
    set(Joint::LeftFoot, 112.0, 212.0);
    set(Joint::RightUpperLeg, 92.0, 140.0);
    set(Joint::RightLowerLeg, 90.0, 176.0);
    set(Joint::RightFoot, 88.0, 212.0);
    p
}

pub(super) fn segment_distance(q: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((q - a).dot(ab) / ab.length_squared().max(1e-9)).clamp(0.0, 1.0);
    q.distance(a + ab * t)
}

/// The figure's mask: capsules along the bones, a disc for the head.
pub(super) fn mask_of(points: &[Vec2; JOINT_COUNT]) -> ImageGray8 {
    let mut m = ImageGray8::new(W, H);
    for y in 0..H {
        for x in 0..W {
            let q = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let on_bone = Joint::ALL.iter().any(|j| {
                j.parent().is_some_and(|par| {
                    *j != Joint::Head
                        && segment_distance(q, points[j.index()], points[par.index()])
                            <= LIMB_RADIUS
                })
            });
            let on_head = q.distance(points[Joint::Head.index()]) <= HEAD_RADIUS;
            if on_bone || on_head {
                m.set(x, y, 255);
            }
        }
    }
    m
}

/// Texture carried by the body: a pattern in body coordinates (image
/// coordinates minus the body's shift), flat grey elsewhere.
pub(super) fn frame_of(mask: &ImageGray8, shift: Vec2) -> ImageBgr8 {
    let mut f = ImageBgr8::new(W, H);
    for y in 0..H {
        for x in 0..W {
            let v = if mask.get(x, y) != 0 {
                let (u, w) = (x as f32 - shift.x, y as f32 - shift.y);
                let t = 128.0
                    + 60.0 * (u * 0.45).sin() * (w * 0.37).cos()
                    + 40.0 * ((u - w) * 0.23).sin();
                t.clamp(0.0, 255.0) as u8
            } else {
                40
            };
            f.set(x, y, [v, v, v]);
        }
    }
    f
}

pub(super) fn seg_of(mask: ImageGray8, points: &[Vec2; JOINT_COUNT]) -> Segmentation {
    let shape = shape_moments(&mask);
    let blob = |label, j: Joint| SkinBlob {
        label,
        center_in_image: points[j.index()],
        distal_in_image: points[j.index()],
        area_px: 80,
        bbox: [0, 0, 1, 1],
    };
    Segmentation {
        labels: ImageGray8::new(W, H),
        area_px: shape.map_or(0, |s| s.area_px),
        centroid_in_image: shape.map(|s| s.centroid_in_image),
        axis_deg: shape.map(|s| s.axis_deg),
        head_top_in_image: None,
        skin_blobs: if shape.is_some() {
            vec![
                blob(SkinLabel::Face, Joint::Head),
                blob(SkinLabel::LeftHand, Joint::LeftHand),
                blob(SkinLabel::RightHand, Joint::RightHand),
            ]
        } else {
            Vec::new()
        },
        extremities: Vec::new(),
        face_hand_merged: false,
        contour_in_image: Vec::new(),
        silhouette: mask,
        body_height_px: 170.0,
        other_regions: Vec::new(),
    }
}

pub(super) fn moved(points: &[Vec2; JOINT_COUNT], shift: Vec2) -> [Vec2; JOINT_COUNT] {
    points.map(|p| p + shift)
}

fn start(points: &[Vec2; JOINT_COUNT]) -> SeedTracker {
    let mask = mask_of(points);
    let frame = frame_of(&mask, Vec2::ZERO);
    let init = InitPoints {
        frame: 0,
        points_in_image: *points,
    };
    SeedTracker::new(
        &TrackConfig::default(),
        &init,
        &frame,
        &seg_of(mask, points),
    )
    .expect("test value")
}

#[test]
fn a_translating_figure_is_followed_by_every_point() {
    let pose = t_pose();
    let mut tracker = start(&pose);
    let step = Vec2::new(3.0, 1.0);
    for k in 1..=6 {
        let shift = step * k as f32;
        let truth = moved(&pose, shift);
        let mask = mask_of(&truth);
        let frame = frame_of(&mask, shift);
        let out = tracker
            .process(&frame, &seg_of(mask, &truth))
            .expect("test value");
        assert!(!out.lost);
        for j in Joint::ALL {
            let err = out.points_in_image[j.index()].distance(truth[j.index()]);
            assert!(err < 1.5, "frame {k} {}: error {err} px", j.name());
        }
        // Hands sit on their own skin blobs: full confidence.
        assert_eq!(out.confidence[Joint::LeftHand.index()], 1.0);
    }
}

#[test]
fn a_hand_speeding_past_the_gate_is_followed_on_its_blob() {
    // The figure stands still while its left hand's blob speeds up to
    // 20 px a frame, past the gate (0.08 of 170 px = 13.6 px) around the
    // flow's point, which the still image holds in place.
    let pose = t_pose();
    let mut tracker = start(&pose);
    let mask = mask_of(&pose);
    let frame = frame_of(&mask, Vec2::ZERO);
    let mut blob_at = pose;
    for (k, step_px) in [10.0, 20.0, 20.0, 20.0].into_iter().enumerate() {
        blob_at[Joint::LeftHand.index()].x += step_px;
        let out = tracker
            .process(&frame, &seg_of(mask.clone(), &blob_at))
            .expect("test value");
        let hand = out.points_in_image[Joint::LeftHand.index()];
        let want = blob_at[Joint::LeftHand.index()];
        assert!(
            hand.distance(want) < 0.5,
            "frame {}: hand at {hand}, its blob at {want}",
            k + 1
        );
    }
}

#[test]
fn a_leaning_figure_turns_the_torso_about_the_root() {
    let pose = t_pose();
    let mut tracker = start(&pose);
    let hips = pose[Joint::Hips.index()];
    let total_deg = 12.0f32;
    let mut out = None;
    for k in 1..=4 {
        let a = (total_deg * k as f32 / 4.0).to_radians();
        let truth = pose.map(|p| hips + Vec2::from_angle(a).rotate(p - hips));
        let mask = mask_of(&truth);
        let frame = frame_of(&mask, Vec2::ZERO);
        out = Some(
            tracker
                .process(&frame, &seg_of(mask, &truth))
                .expect("test value"),
        );
    }
    let out = out.expect("test value");
    let head = out.points_in_image[Joint::Head.index()] - out.points_in_image[Joint::Hips.index()];
    let head0 = pose[Joint::Head.index()] - hips;
    let turned = head0.angle_to(head).to_degrees();
    assert!((turned - total_deg).abs() < 1.5, "turned {turned}°");
    assert!((head.length() - head0.length()).abs() < 1e-3, "rigid");
    // Leaning right in the image (top to +x).
    assert!(head.x > 0.0);
}

#[test]
fn a_vanished_person_is_lost_and_reacquired_where_they_reappear() {
    let pose = t_pose();
    let mut tracker = start(&pose);
    let empty = ImageGray8::new(W, H);
    let out = tracker
        .process(&frame_of(&empty, Vec2::ZERO), &seg_of(empty.clone(), &pose))
        .expect("test value");
    assert!(out.lost);
    assert_eq!(out.points_in_image, pose, "the last pose is held");
    assert!(out.confidence.iter().all(|&c| c == 0.0));
    let shift = Vec2::new(20.0, 0.0);
    let truth = moved(&pose, shift);
    let mask = mask_of(&truth);
    let out = tracker
        .process(&frame_of(&mask, shift), &seg_of(mask, &truth))
        .expect("test value");
    assert!(!out.lost);
    for j in Joint::ALL {
        let err = out.points_in_image[j.index()].distance(truth[j.index()]);
        assert!(err < 1.0, "{}: {err}", j.name());
    }
}

#[test]
fn an_elbow_off_the_silhouette_is_searched_and_clamped_to_the_bones() {
    // The left arm bends: the elbow goes up, the hand comes in. Frame 1
    // shows the bent arm; the flow of an untextured elbow fails, so the
    // isolated-region search must find it.
    let pose = t_pose();
    let mut tracker = start(&pose);
    let mut bent = pose;
    let shoulder = pose[Joint::LeftUpperArm.index()];
    bent[Joint::LeftLowerArm.index()] = shoulder + Vec2::new(16.0, -15.0);
    bent[Joint::LeftHand.index()] = shoulder + Vec2::new(32.0, 0.0);
    let mask = mask_of(&bent);
    let flat = {
        let mut f = frame_of(&mask, Vec2::ZERO);
        // No texture on the arm: its flow has nothing to follow.
        for y in 0..H {
            for x in 0..W {
                if x as f32 > shoulder.x + 4.0 && mask.get(x, y) != 0 {
                    f.set(x, y, [200, 200, 200]);
                }
            }
        }
        f
    };
    let out = tracker
        .process(&flat, &seg_of(mask, &bent))
        .expect("test value");
    let elbow = out.points_in_image[Joint::LeftLowerArm.index()];
    let hand = out.points_in_image[Joint::LeftHand.index()];
    assert!(
        hand.distance(bent[Joint::LeftHand.index()]) < 1e-3,
        "hand on its blob"
    );
    assert!(
        elbow.distance(bent[Joint::LeftLowerArm.index()]) < 4.0,
        "elbow {elbow}"
    );
    assert!(elbow.distance(shoulder) <= 22.0 + 1e-3);
    assert!(elbow.distance(hand) <= 22.0 + 1e-3);
}
