//! Whole-stage tests on hand-drawn scenes: a figure in three garment
//! colours with skin face and hands, a soft cast shadow beside it, on a
//! textured background, with sensor noise.

use glam::Vec2;
use opencv::core::{Point, Scalar, Size};
use opencv::imgproc;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::cv::gray_view_mut;
use super::*;
use crate::skeleton::{InitPoints, Joint, JOINT_COUNT};

const W: u32 = 640;
const H: u32 = 480;
/// Body height in the scene, pixels.
const BODY_H: f32 = 380.0;
/// Garment and skin albedos (BGR).
const SKIN: [f32; 3] = [130.0, 160.0, 215.0];
const UPPER: [f32; 3] = [170.0, 60.0, 40.0];
const LOWER: [f32; 3] = [60.0, 60.0, 70.0];
const SHOES: [f32; 3] = [30.0, 30.0, 120.0];

#[derive(Clone, Copy, PartialEq)]
enum Backdrop {
    Cluttered,
    Wood,
}

/// A pose: the 17 joints plus hand tips and shoe bottoms.
#[derive(Clone)]
struct Pose {
    joints: [Vec2; JOINT_COUNT],
}

impl Pose {
    fn j(&self, j: Joint) -> Vec2 {
        self.joints[j.index()]
    }

    /// Standing, arms slightly out (the initial pose).
    fn a_pose() -> Pose {
        let mut p = [Vec2::ZERO; JOINT_COUNT];
        let cx = 300.0;
        let set =
            |p: &mut [Vec2; JOINT_COUNT], j: Joint, x: f32, y: f32| p[j.index()] = Vec2::new(x, y);
        set(&mut p, Joint::Hips, cx, 250.0);
        set(&mut p, Joint::Spine, cx, 215.0);
        set(&mut p, Joint::Chest, cx, 180.0);
        set(&mut p, Joint::Neck, cx, 135.0);
        set(&mut p, Joint::Head, cx, 108.0);
        // Subject's left is image right.
        set(&mut p, Joint::LeftUpperArm, cx + 38.0, 142.0);
        set(&mut p, Joint::LeftLowerArm, cx + 62.0, 200.0);
        set(&mut p, Joint::LeftHand, cx + 85.0, 252.0);
        set(&mut p, Joint::RightUpperArm, cx - 38.0, 142.0);
        set(&mut p, Joint::RightLowerArm, cx - 62.0, 200.0);
        set(&mut p, Joint::RightHand, cx - 85.0, 252.0);
        set(&mut p, Joint::LeftUpperLeg, cx + 18.0, 255.0);
        set(&mut p, Joint::LeftLowerLeg, cx + 28.0, 345.0);
        set(&mut p, Joint::LeftFoot, cx + 34.0, 432.0);
        set(&mut p, Joint::RightUpperLeg, cx - 18.0, 255.0);
        set(&mut p, Joint::RightLowerLeg, cx - 28.0, 345.0);
        set(&mut p, Joint::RightFoot, cx - 34.0, 432.0);
        Pose { joints: p }
    }

    /// The left arm raised above the shoulder, the right arm straight out,
    /// moved `dx` to the side.
    fn arms_up(dx: f32) -> Pose {
        let mut p = Pose::a_pose();
        let sh = p.j(Joint::LeftUpperArm);
        p.joints[Joint::LeftLowerArm.index()] = sh + Vec2::new(40.0, -45.0);
        p.joints[Joint::LeftHand.index()] = sh + Vec2::new(75.0, -95.0);
        let rs = p.j(Joint::RightUpperArm);
        p.joints[Joint::RightLowerArm.index()] = rs + Vec2::new(-62.0, 0.0);
        p.joints[Joint::RightHand.index()] = rs + Vec2::new(-125.0, -5.0);
        for q in p.joints.iter_mut() {
            q.x += dx;
        }
        p
    }

    /// Tips of the left hand, right hand, left shoe, right shoe: the far
    /// end of each hand disc along its forearm, the shoe's lowest point.
    fn tips(&self) -> [Vec2; 4] {
        let hand_tip = |elbow: Joint, hand: Joint| {
            let dir = (self.j(hand) - self.j(elbow)).normalize();
            self.j(hand) + dir * HAND_R * BODY_H
        };
        let shoe =
            |ankle: Joint| self.j(ankle) + Vec2::new(0.0, SHOE_DROP * BODY_H + SHOE_RY * BODY_H);
        [
            hand_tip(Joint::LeftLowerArm, Joint::LeftHand),
            hand_tip(Joint::RightLowerArm, Joint::RightHand),
            shoe(Joint::LeftFoot),
            shoe(Joint::RightFoot),
        ]
    }

    fn lerp(&self, other: &Pose, t: f32) -> Pose {
        let mut joints = self.joints;
        for (q, o) in joints.iter_mut().zip(&other.joints) {
            *q = q.lerp(*o, t);
        }
        Pose { joints }
    }

    fn init(&self, frame: u64) -> InitPoints {
        InitPoints {
            frame,
            points_in_image: self.joints,
        }
    }
}

const HEAD_R: f32 = 0.05;
const HAND_R: f32 = 0.024;
const SHOE_DROP: f32 = 0.02;
const SHOE_RX: f32 = 0.035;
const SHOE_RY: f32 = 0.022;

fn pt(p: Vec2) -> Point {
    Point::new(p.x.round() as i32, p.y.round() as i32)
}

/// Draws the part-class image of a pose (PartClass codes, 0 = background).
fn draw_labels(pose: &Pose) -> ImageGray8 {
    let mut labels = ImageGray8::new(W, H);
    let mut v = gray_view_mut(&mut labels).expect("view");
    let code = |c: PartClass| Scalar::all(c.code() as f64);
    let px = |f: f32| (f * BODY_H).round() as i32;
    let line = |v: &mut _, a: Joint, b: Joint, width: f32, c: PartClass| {
        imgproc::line(
            v,
            pt(pose.j(a)),
            pt(pose.j(b)),
            code(c),
            px(width),
            imgproc::LINE_8,
            0,
        )
        .expect("line");
    };
    let disc = |v: &mut _, c: Vec2, r: f32, class: PartClass| {
        imgproc::circle(
            v,
            pt(c),
            px(r),
            code(class),
            imgproc::FILLED,
            imgproc::LINE_8,
            0,
        )
        .expect("circle");
    };
    // Legs and shoes first (the torso overlaps their tops).
    for (hip, knee, ankle) in [
        (Joint::LeftUpperLeg, Joint::LeftLowerLeg, Joint::LeftFoot),
        (Joint::RightUpperLeg, Joint::RightLowerLeg, Joint::RightFoot),
    ] {
        line(&mut v, hip, knee, 0.075, PartClass::Lower);
        line(&mut v, knee, ankle, 0.055, PartClass::Lower);
        let c = pose.j(ankle) + Vec2::new(0.0, SHOE_DROP * BODY_H);
        imgproc::ellipse(
            &mut v,
            pt(c),
            Size::new(px(SHOE_RX), px(SHOE_RY)),
            0.0,
            0.0,
            360.0,
            code(PartClass::Shoes),
            imgproc::FILLED,
            imgproc::LINE_8,
            0,
        )
        .expect("ellipse");
    }
    line(
        &mut v,
        Joint::LeftUpperLeg,
        Joint::RightUpperLeg,
        0.09,
        PartClass::Lower,
    );
    line(&mut v, Joint::Neck, Joint::Head, 0.05, PartClass::Skin);
    // Torso: a quadrilateral from the shoulders to the hips.
    let quad: opencv::core::Vector<Point> = [
        pose.j(Joint::LeftUpperArm) + Vec2::new(4.0, -4.0),
        pose.j(Joint::RightUpperArm) + Vec2::new(-4.0, -4.0),
        pose.j(Joint::RightUpperLeg) + Vec2::new(-10.0, -8.0),
        pose.j(Joint::LeftUpperLeg) + Vec2::new(10.0, -8.0),
    ]
    .iter()
    .map(|&q| pt(q))
    .collect();
    let quads: opencv::core::Vector<opencv::core::Vector<Point>> = std::iter::once(quad).collect();
    imgproc::fill_poly_def(&mut v, &quads, code(PartClass::Upper)).expect("poly");
    disc(&mut v, pose.j(Joint::Head), HEAD_R, PartClass::Skin);
    for (sh, el, hand) in [
        (Joint::LeftUpperArm, Joint::LeftLowerArm, Joint::LeftHand),
        (Joint::RightUpperArm, Joint::RightLowerArm, Joint::RightHand),
    ] {
        line(&mut v, sh, el, 0.05, PartClass::Upper);
        line(&mut v, el, hand, 0.042, PartClass::Upper);
        disc(&mut v, pose.j(hand), HAND_R, PartClass::Skin);
    }
    drop(v);
    labels
}

/// The background colours: a warm wooden wall with plank stripes, or a
/// light wall with coloured posters.
fn backdrop(kind: Backdrop, rng: &mut ChaCha8Rng) -> Vec<[f32; 3]> {
    let mut bg = vec![[0.0f32; 3]; (W * H) as usize];
    let posters: Vec<([u32; 4], [f32; 3])> = (0..12)
        .map(|_| {
            let x = rng.random_range(0..W - 60);
            let y = rng.random_range(0..H - 60);
            let rect = [
                x,
                y,
                x + rng.random_range(20..120),
                y + rng.random_range(20..100),
            ];
            let colour = [0, 1, 2].map(|_| rng.random_range(20.0..235.0));
            (rect, colour)
        })
        .collect();
    for y in 0..H {
        for x in 0..W {
            let c = match kind {
                Backdrop::Wood => {
                    let grain = 12.0 * ((x as f32) * 0.15).sin() + 8.0 * ((x / 40) % 2) as f32;
                    [95.0 + grain * 0.5, 140.0 + grain, 195.0 + grain]
                }
                Backdrop::Cluttered => posters
                    .iter()
                    .find(|(r, _)| x >= r[0] && x < r[2] && y >= r[1] && y < r[3])
                    .map(|(_, c)| *c)
                    .unwrap_or([185.0, 195.0, 190.0]),
            };
            bg[(y * W + x) as usize] = c;
        }
    }
    bg
}

/// A frame: background with the soft shadow of `labels` (shifted right and
/// down, darkened to 58 %), the figure shaded left-to-right, noise ±`noise`.
fn render(
    bg: &[[f32; 3]],
    labels: Option<&ImageGray8>,
    rng: &mut ChaCha8Rng,
    noise: f32,
) -> ImageBgr8 {
    render_dressed(bg, labels, rng, noise, UPPER)
}

/// [`render`] with the shirt in `upper`.
fn render_dressed(
    bg: &[[f32; 3]],
    labels: Option<&ImageGray8>,
    rng: &mut ChaCha8Rng,
    noise: f32,
    upper: [f32; 3],
) -> ImageBgr8 {
    let mut shadow = vec![0.0f32; (W * H) as usize];
    if let Some(l) = labels {
        let mut m = ImageGray8::new(W, H);
        let (sx, sy) = (30i64, 12i64);
        for y in 0..H as i64 {
            for x in 0..W as i64 {
                let (ox, oy) = (x - sx, y - sy);
                if ox >= 0 && oy >= 0 && l.get(ox as u32, oy as u32) != 0 {
                    m.set(x as u32, y as u32, 255);
                }
            }
        }
        let src = m.clone();
        let sv = super::cv::gray_view(&src).expect("view");
        let mut dv = gray_view_mut(&mut m).expect("view");
        // Penumbra about 2.5 % of the image height, as a desk lamp's.
        imgproc::blur_def(&sv, &mut dv, Size::new(13, 13)).expect("blur");
        drop(dv);
        for (s, &v) in shadow.iter_mut().zip(&m.data) {
            *s = v as f32 / 255.0;
        }
    }
    let mut img = ImageBgr8::new(W, H);
    for y in 0..H {
        for x in 0..W {
            let i = (y * W + x) as usize;
            let class = labels
                .map(|l| PartClass::from_code(l.get(x, y)))
                .unwrap_or(PartClass::Background);
            let base = match class {
                PartClass::Skin => SKIN,
                PartClass::Upper => upper,
                PartClass::Lower => LOWER,
                PartClass::Shoes => SHOES,
                _ => bg[i].map(|c| c * (1.0 - 0.42 * shadow[i])),
            };
            // Light from the image left: the figure's right side is darker.
            let shade = if class == PartClass::Background {
                1.0
            } else {
                1.0 - 0.25 * (x as f32 / W as f32)
            };
            let px = base
                .map(|c| (c * shade + rng.random_range(-noise..=noise)).clamp(0.0, 255.0) as u8);
            img.set(x, y, px);
        }
    }
    img
}

fn iou(a: &ImageGray8, truth: &ImageGray8) -> f32 {
    let (mut inter, mut union) = (0u32, 0u32);
    for (&x, &t) in a.data.iter().zip(&truth.data) {
        let (x, t) = (x != 0, t != 0);
        inter += (x && t) as u32;
        union += (x || t) as u32;
    }
    inter as f32 / union.max(1) as f32
}

fn label_accuracy(seg: &Segmentation, truth: &ImageGray8) -> f32 {
    let (mut right, mut total) = (0u32, 0u32);
    for (&l, &t) in seg.labels.data.iter().zip(&truth.data) {
        if t != 0 && l != 0 {
            total += 1;
            right += (l == t) as u32;
        }
    }
    right as f32 / total.max(1) as f32
}

struct Scene {
    seg: Segmenter,
    bg: Vec<[f32; 3]>,
    rng: ChaCha8Rng,
}

/// A segmenter that has learnt `bg` from five noisy empty frames.
fn learnt(bg: &[[f32; 3]], cfg: &SegmentConfig, rng: &mut ChaCha8Rng) -> Segmenter {
    let mut seg = Segmenter::new(cfg);
    for _ in 0..5 {
        seg.learn_background(&render(bg, None, rng, 4.0))
            .expect("learn");
    }
    seg
}

fn scene(kind: Backdrop, cfg: &SegmentConfig) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let bg = backdrop(kind, &mut rng);
    let mut seg = learnt(&bg, cfg, &mut rng);
    let init_pose = Pose::a_pose();
    let labels = draw_labels(&init_pose);
    let frame = render(&bg, Some(&labels), &mut rng, 4.0);
    seg.set_initial(&frame, &init_pose.init(5))
        .expect("initial");
    Scene { seg, bg, rng }
}

fn check_pose(s: &mut Scene, pose: &Pose, kind: &str) -> Segmentation {
    let labels = draw_labels(pose);
    let frame = render(&s.bg, Some(&labels), &mut s.rng, 4.0);
    let out = s.seg.process(&frame).expect("process");
    let score = iou(&out.silhouette, &labels);
    assert!(score >= 0.97, "{kind}: silhouette IoU {score}");
    let acc = label_accuracy(&out, &labels);
    assert!(acc >= 0.95, "{kind}: label accuracy {acc}");
    let tol = 0.05 * BODY_H;
    let find = |label: SkinLabel| {
        out.skin_blobs
            .iter()
            .find(|b| b.label == label)
            .map(|b| b.position_in_image())
    };
    for (label, joint) in [
        (SkinLabel::Face, Joint::Head),
        (SkinLabel::LeftHand, Joint::LeftHand),
        (SkinLabel::RightHand, Joint::RightHand),
    ] {
        let c = find(label)
            .unwrap_or_else(|| panic!("{kind}: no {label:?} blob in {:?}", out.skin_blobs));
        assert!(
            c.distance(pose.j(joint)) < tol,
            "{kind}: {label:?} at {c}, truth {}",
            pose.j(joint)
        );
    }
    for tip in pose.tips() {
        assert!(
            out.extremities
                .iter()
                .any(|e| e.point_in_image.distance(tip) < tol),
            "{kind}: tip {tip} not among {:?}",
            out.extremities
        );
    }
    let top = out.head_top_in_image.expect("head top");
    let true_top = pose.j(Joint::Head) - Vec2::new(0.0, HEAD_R * BODY_H);
    assert!(
        top.distance(true_top) < 4.0,
        "{kind}: head top {top} vs {true_top}"
    );
    assert!(!out.face_hand_merged);
    out
}

#[test]
fn wood_backdrop_with_shadow_segments_and_tracks() {
    let mut s = scene(Backdrop::Wood, &SegmentConfig::default());
    check_pose(&mut s, &Pose::a_pose(), "wood a-pose");
    // Raise the arms over 8 frames (hands move about 25 px per frame).
    for k in 1..=8 {
        let pose = Pose::a_pose().lerp(&Pose::arms_up(0.0), k as f32 / 8.0);
        check_pose(&mut s, &pose, &format!("wood raising {k}"));
    }
    for dx in [3.0, 6.0, 9.0] {
        let out = check_pose(&mut s, &Pose::arms_up(dx), "wood arms up");
        // Both hands and both feet found, each labelled right.
        let hands = out
            .extremities
            .iter()
            .filter(|e| e.label == ExtremityLabel::Hand)
            .count();
        let feet = out
            .extremities
            .iter()
            .filter(|e| e.label == ExtremityLabel::Foot)
            .count();
        assert_eq!((hands, feet), (2, 2), "{:?}", out.extremities);
    }
}

#[test]
fn cluttered_backdrop_with_shadow_segments_and_tracks() {
    let mut s = scene(Backdrop::Cluttered, &SegmentConfig::default());
    check_pose(&mut s, &Pose::a_pose(), "cluttered a-pose");
    for k in 1..=8 {
        let pose = Pose::a_pose().lerp(&Pose::arms_up(0.0), k as f32 / 8.0);
        check_pose(&mut s, &pose, &format!("cluttered raising {k}"));
    }
}

/// The shadow vote on, at its chosen threshold.
fn voting() -> SegmentConfig {
    SegmentConfig {
        shadow_vote_chroma_sigmas: super::config::SHADOW_VOTE_CHROMA_SIGMAS,
        ..SegmentConfig::default()
    }
}

#[test]
fn the_shadow_vote_keeps_cast_shadows_out() {
    // The soft shadow beside the figure stays background (IoU, tips and
    // blobs as without the vote) on both backdrops.
    for kind in [Backdrop::Wood, Backdrop::Cluttered] {
        let mut s = scene(kind, &voting());
        check_pose(&mut s, &Pose::a_pose(), "vote a-pose");
        for k in 1..=8 {
            let pose = Pose::a_pose().lerp(&Pose::arms_up(0.0), k as f32 / 8.0);
            check_pose(&mut s, &pose, &format!("vote raising {k}"));
        }
    }
}

#[test]
fn the_shadow_vote_ignores_camera_noise_above_the_noise_floor() {
    // ±7 levels of uniform noise (a spread of 4, above the 3-level floor,
    // so the spread is the noise's): a third of the shadow's pixels are
    // votes, and they stay shadow.
    // Every (threshold, fraction) pair that keeps pure noise's share
    // three spreads under the fraction (tests/it/accuracy.rs, "safe vote").
    for (sigmas, fraction) in [(1.25, 0.9), (1.5, 0.75), (1.75, 0.6), (2.0, 0.45)] {
        let cfg = SegmentConfig {
            shadow_vote_chroma_sigmas: sigmas,
            shadow_vote_fraction: fraction,
            ..SegmentConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let bg = backdrop(Backdrop::Cluttered, &mut rng);
        let mut seg = Segmenter::new(&cfg);
        for _ in 0..8 {
            seg.learn_background(&render(&bg, None, &mut rng, 7.0))
                .expect("learn");
        }
        let pose = Pose::a_pose();
        let labels = draw_labels(&pose);
        seg.set_initial(&render(&bg, Some(&labels), &mut rng, 7.0), &pose.init(8))
            .expect("initial");
        for k in 0..4 {
            let out = seg
                .process(&render(&bg, Some(&labels), &mut rng, 7.0))
                .expect("process");
            let score = iou(&out.silhouette, &labels);
            assert!(
                score >= 0.96,
                "vote {sigmas}, {fraction}, frame {k}: silhouette IoU {score}"
            );
        }
    }
}

#[test]
fn a_shirt_like_the_wall_in_shadow_is_found_by_the_vote_only() {
    // The cluttered backdrop's wall is (185, 195, 190); this shirt is 0.88
    // of it with 7 levels of tint: 2.4 spreads of chromaticity distortion,
    // under the per-pixel test's 4, so without the vote it is the wall's
    // shadow.
    const SHIRT: [f32; 3] = [167.8, 166.6, 167.2];
    let run = |cfg: &SegmentConfig| -> f32 {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let bg = backdrop(Backdrop::Cluttered, &mut rng);
        let mut seg = learnt(&bg, cfg, &mut rng);
        let pose = Pose::a_pose();
        let labels = draw_labels(&pose);
        let frame = render_dressed(&bg, Some(&labels), &mut rng, 4.0, SHIRT);
        seg.set_initial(&frame, &pose.init(5)).expect("initial");
        let mut worst = 1.0f32;
        for k in 1..=4 {
            let pose = Pose::a_pose().lerp(&Pose::arms_up(0.0), k as f32 / 8.0);
            let labels = draw_labels(&pose);
            let frame = render_dressed(&bg, Some(&labels), &mut rng, 4.0, SHIRT);
            let out = seg.process(&frame).expect("process");
            worst = worst.min(iou(&out.silhouette, &labels));
        }
        worst
    };
    let without = run(&SegmentConfig {
        shadow_vote_auto: false,
        ..SegmentConfig::default()
    });
    let with = run(&voting());
    assert!(without < 0.8, "the per-pixel test alone: IoU {without}");
    assert!(
        with >= 0.95,
        "with the vote: IoU {with} (without {without})"
    );
    // The default: the vote turns itself on at the initial frame.
    let auto = run(&SegmentConfig::default());
    assert!(auto >= 0.95, "with the automatic vote: IoU {auto}");
}

#[test]
fn the_automatic_vote_stays_off_where_the_clothes_contrast() {
    for kind in [Backdrop::Wood, Backdrop::Cluttered] {
        let s = scene(kind, &SegmentConfig::default());
        assert_eq!(s.seg.thresholds.vote_chroma_sigmas, 0.0);
    }
}

#[test]
fn plain_difference_would_take_the_shadow() {
    // Without the shadow test (any darkening is foreground) the shadow
    // joins the silhouette: the test above measures something.
    let cfg = SegmentConfig {
        shadow_min_brightness: 0.99,
        ..SegmentConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let bg = backdrop(Backdrop::Wood, &mut rng);
    let mut seg = Segmenter::new(&cfg);
    seg.learn_background(&render(&bg, None, &mut rng, 4.0))
        .expect("learn");
    let labels = draw_labels(&Pose::a_pose());
    let out = seg
        .process(&render(&bg, Some(&labels), &mut rng, 4.0))
        .expect("process");
    assert!(iou(&out.silhouette, &labels) < 0.9);
}

#[test]
fn hand_over_face_is_flagged() {
    let mut s = scene(Backdrop::Wood, &SegmentConfig::default());
    let mut pose = Pose::a_pose();
    // Bring the left hand up to the face in steps.
    let head = pose.j(Joint::Head);
    let start_hand = pose.j(Joint::LeftHand);
    let start_elbow = pose.j(Joint::LeftLowerArm);
    let mut flagged = false;
    for k in 1..=8 {
        let t = k as f32 / 8.0;
        let hand = start_hand.lerp(head + Vec2::new(6.0, 4.0), t);
        pose.joints[Joint::LeftHand.index()] = hand;
        pose.joints[Joint::LeftLowerArm.index()] =
            start_elbow.lerp(head + Vec2::new(50.0, 60.0), t);
        let labels = draw_labels(&pose);
        let frame = render(&s.bg, Some(&labels), &mut s.rng, 4.0);
        let out = s.seg.process(&frame).expect("process");
        let left = out
            .skin_blobs
            .iter()
            .find(|b| b.label == SkinLabel::LeftHand);
        if out.face_hand_merged {
            flagged = true;
            assert!(out
                .skin_blobs
                .iter()
                .any(|b| b.label == SkinLabel::FaceAndHand));
            assert!(
                left.is_none(),
                "merged yet a left hand blob: {:?}",
                out.skin_blobs
            );
        } else if let Some(b) = left {
            // While apart, the hand blob is the hand, never the face.
            assert!(b.position_in_image().distance(hand) < 0.05 * BODY_H);
        }
    }
    assert!(flagged, "hand over face never flagged");
}

#[test]
fn errors_are_reported_not_panics() {
    let mut seg = Segmenter::new(&SegmentConfig::default());
    let frame = ImageBgr8::new(W, H);
    assert!(matches!(
        seg.process(&frame),
        Err(SegmentError::NoBackground)
    ));
    seg.learn_background(&frame).expect("learn");
    assert!(matches!(
        seg.process(&ImageBgr8::new(320, 240)),
        Err(SegmentError::FrameSize { .. })
    ));
    let broken = ImageBgr8 {
        width: W,
        height: H,
        data: vec![0; 10],
    };
    assert!(matches!(
        seg.process(&broken),
        Err(SegmentError::BadImage { .. })
    ));
    // An empty scene at the initial frame: no person.
    let init = Pose::a_pose().init(1);
    assert!(matches!(
        seg.set_initial(&frame, &init),
        Err(SegmentError::NoPersonAtInit { frame: 1 })
    ));
    let empty = seg.process(&frame).expect("empty frame");
    assert_eq!(empty.area_px, 0);
    assert!(empty.centroid_in_image.is_none() && empty.extremities.is_empty());
}

/// Per-frame time of [`Segmenter::process`] at 640x480 on a drawn scene.
/// Not a pass/fail test (speed is for benchmarks): run with
/// `cargo test --lib segment::tests::timing -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_per_frame_at_640x480() {
    // One core, as the stage runs in its own thread beside the others.
    opencv::core::set_num_threads(1).expect("setNumThreads");
    let mut s = scene(Backdrop::Cluttered, &SegmentConfig::default());
    let frames: Vec<ImageBgr8> = (1..=8)
        .map(|k| {
            let pose = Pose::a_pose().lerp(&Pose::arms_up(0.0), k as f32 / 8.0);
            render(&s.bg, Some(&draw_labels(&pose)), &mut s.rng, 4.0)
        })
        .collect();
    // The fastest of many rounds: the machine is shared, and preemption
    // only ever adds time.
    let rounds = 40;
    let best_ms = |f: &mut dyn FnMut()| {
        (0..rounds)
            .map(|_| {
                let started = std::time::Instant::now();
                f();
                started.elapsed().as_secs_f64() * 1e3 / frames.len() as f64
            })
            .fold(f64::INFINITY, f64::min)
    };
    let seg = &mut s.seg;
    let ms = best_ms(&mut || {
        for f in &frames {
            std::hint::black_box(seg.process(f).expect("process"));
        }
    });
    eprintln!("segment::process at {W}x{H}: {ms:.3} ms per frame (best of {rounds})");
    // CPU time of the whole process (all threads, OpenCV's pool included),
    // which a loaded machine does not inflate the way it does wall time.
    if let Some(before) = process_cpu_s() {
        let runs = 200;
        for k in 0..runs {
            std::hint::black_box(seg.process(&frames[k % frames.len()]).expect("process"));
        }
        if let Some(after) = process_cpu_s() {
            let cpu_ms = (after - before) * 1e3 / runs as f64;
            eprintln!("  CPU time: {cpu_ms:.3} ms per frame over {runs} frames");
        }
    }
    let thresholds = seg.thresholds;
    let model = seg.background.as_mut().expect("model");
    let mut codes = ImageGray8::new(W, H);
    let ms = best_ms(&mut || {
        for f in &frames {
            model
                .classify(f, &thresholds, &mut codes)
                .expect("classify");
        }
    });
    eprintln!("  of which the background test: {ms:.3} ms per frame");
}

/// User plus system CPU seconds of this process, from /proc (Linux).
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields, in clock ticks (100 per second on Linux).
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
