//! Unit tests on drawn silhouettes: capsules between known joints in a T,
//! an A and arms down; the recognised pose and the points' errors.

use glam::Vec2;

use super::*;
use crate::segment::{OtherRegion, SkinBlob, SkinLabel};

const W: u32 = 640;
const H: u32 = 480;

/// Draws a capsule (segment `a`–`b`, radius `r`) into `img`.
fn capsule(img: &mut ImageGray8, a: Vec2, b: Vec2, r: f32) {
    let (x0, x1) = (a.x.min(b.x) - r, a.x.max(b.x) + r);
    let (y0, y1) = (a.y.min(b.y) - r, a.y.max(b.y) + r);
    for y in (y0.max(0.0) as u32)..(y1.ceil().min(H as f32) as u32) {
        for x in (x0.max(0.0) as u32)..(x1.ceil().min(W as f32) as u32) {
            let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-6)).clamp(0.0, 1.0);
            if p.distance(a + t * ab) <= r {
                img.set(x, y, 255);
            }
        }
    }
}

/// A person of stature `s` px with the sole at `sole`, arms at `arm_deg`
/// below horizontal: the true joints and the segmentation.
fn person(sole: Vec2, s: f32, arm_deg: f32) -> ([Vec2; JOINT_COUNT], Segmentation) {
    let at = |f: f32| sole.y - f * s;
    let cx = sole.x;
    let mut p = [Vec2::ZERO; JOINT_COUNT];
    let hips = Vec2::new(cx, at(HIP_OF_HEIGHT));
    let neck = Vec2::new(
        cx,
        at(SHOULDER_OF_HEIGHT) - NECK_ABOVE_SHOULDER_OF_HEIGHT * s,
    );
    p[Joint::Hips.index()] = hips;
    p[Joint::Neck.index()] = neck;
    p[Joint::Spine.index()] = hips.lerp(neck, 1.0 / 3.0);
    p[Joint::Chest.index()] = hips.lerp(neck, 2.0 / 3.0);
    p[Joint::Head.index()] = Vec2::new(cx, sole.y - s + HEAD_TOP_PER_STATURE * s);
    let dir = |side: f32| {
        let a = arm_deg.to_radians();
        Vec2::new(side * a.cos(), a.sin())
    };
    for (side, sh, el, ha, hip, kn, an) in [
        (
            -1.0,
            Joint::RightUpperArm,
            Joint::RightLowerArm,
            Joint::RightHand,
            Joint::RightUpperLeg,
            Joint::RightLowerLeg,
            Joint::RightFoot,
        ),
        (
            1.0,
            Joint::LeftUpperArm,
            Joint::LeftLowerArm,
            Joint::LeftHand,
            Joint::LeftUpperLeg,
            Joint::LeftLowerLeg,
            Joint::LeftFoot,
        ),
    ] {
        let shoulder = Vec2::new(
            cx + side * SHOULDER_HALF_OF_HEIGHT * s,
            at(SHOULDER_OF_HEIGHT),
        );
        p[sh.index()] = shoulder;
        p[el.index()] = shoulder + dir(side) * 0.186 * s;
        p[ha.index()] = shoulder + dir(side) * ARM_REACH_OF_HEIGHT * s;
        let hx = cx + side * HIP_HALF_OF_HEIGHT * s;
        p[hip.index()] = Vec2::new(hx, hips.y);
        p[kn.index()] = Vec2::new(hx, at(KNEE_OF_HEIGHT));
        p[an.index()] = Vec2::new(hx, at(ANKLE_OF_HEIGHT));
    }
    let mut sil = ImageGray8::new(W, H);
    let r_limb = 0.03 * s;
    capsule(
        &mut sil,
        p[Joint::Head.index()],
        p[Joint::Head.index()],
        0.065 * s,
    );
    capsule(&mut sil, neck, hips, 0.08 * s);
    capsule(
        &mut sil,
        p[Joint::RightUpperArm.index()],
        p[Joint::LeftUpperArm.index()],
        r_limb,
    );
    for (a, b) in [
        (Joint::RightUpperArm, Joint::RightHand),
        (Joint::LeftUpperArm, Joint::LeftHand),
        (Joint::RightUpperLeg, Joint::RightFoot),
        (Joint::LeftUpperLeg, Joint::LeftFoot),
    ] {
        capsule(&mut sil, p[a.index()], p[b.index()], r_limb);
    }
    for f in [Joint::RightFoot, Joint::LeftFoot] {
        let a = p[f.index()];
        // The foot seen from above reaches below the ankle by
        // ANKLE_ABOVE_LOWEST_OF_HEIGHT of the rough height.
        let d = ANKLE_ABOVE_LOWEST_OF_HEIGHT * (1.0 - ANKLE_OF_HEIGHT) * s
            / (1.0 - ANKLE_ABOVE_LOWEST_OF_HEIGHT);
        capsule(&mut sil, a, Vec2::new(a.x, a.y + d - r_limb - 0.5), r_limb);
    }
    let blob = |c: Vec2, r: f32| SkinBlob {
        label: SkinLabel::Other,
        center_in_image: c,
        distal_in_image: c,
        area_px: (std::f32::consts::PI * r * r) as u32,
        bbox: [
            (c.x - r) as u32,
            (c.y - r) as u32,
            (2.0 * r) as u32,
            (2.0 * r) as u32,
        ],
    };
    let mut contour = Vec::new();
    let mut area = 0u64;
    let mut sum = Vec2::ZERO;
    for y in 0..H {
        for x in 0..W {
            if sil.get(x, y) == 0 {
                continue;
            }
            area += 1;
            sum += Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let edge = x == 0
                || y == 0
                || x + 1 == W
                || y + 1 == H
                || sil.get(x - 1, y) == 0
                || sil.get(x + 1, y) == 0
                || sil.get(x, y - 1) == 0
                || sil.get(x, y + 1) == 0;
            if edge {
                contour.push(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            }
        }
    }
    let top = contour
        .iter()
        .copied()
        .min_by(|a, b| a.y.total_cmp(&b.y))
        .unwrap_or(Vec2::ZERO);
    let seg = Segmentation {
        labels: ImageGray8::new(W, H),
        silhouette: sil,
        area_px: area,
        centroid_in_image: Some(sum / area.max(1) as f32),
        axis_deg: Some(0.0),
        head_top_in_image: Some(top),
        skin_blobs: vec![
            blob(p[Joint::Head.index()], 0.05 * s),
            blob(p[Joint::RightHand.index()], 0.03 * s),
            blob(p[Joint::LeftHand.index()], 0.03 * s),
        ],
        extremities: Vec::new(),
        face_hand_merged: false,
        contour_in_image: contour,
        body_height_px: s,
        other_regions: Vec::new(),
    };
    (p, seg)
}

fn max_error_of_height(a: &[Vec2; JOINT_COUNT], b: &[Vec2; JOINT_COUNT], s: f32) -> f32 {
    a.iter()
        .zip(b)
        .map(|(p, q)| p.distance(*q) / s)
        .fold(0.0, f32::max)
}

fn check(arm_deg: f32, want: StartPose, sole: Vec2, s: f32) {
    let (truth, seg) = person(sole, s, arm_deg);
    let frame = ImageBgr8::new(W, H);
    let got = place(&seg, &frame, &AutoInitConfig::default())
        .unwrap_or_else(|r| panic!("arms at {arm_deg}: refused: {r}"));
    assert_eq!(got.pose, want, "arms at {arm_deg}");
    let e = max_error_of_height(&got.points, &truth, s);
    assert!(
        e < 0.03,
        "arms at {arm_deg}: max error {:.1} % of height",
        100.0 * e
    );
}

#[test]
fn recognises_t_a_and_down_anywhere_at_any_size() {
    for (sole, s) in [
        (Vec2::new(320.0, 450.0), 380.0),
        (Vec2::new(200.0, 420.0), 250.0),
    ] {
        check(0.0, StartPose::T, sole, s);
        check(45.0, StartPose::A, sole, s);
        check(85.0, StartPose::Down, sole, s);
    }
}

#[test]
fn refuses_raised_arms_and_cut_feet() {
    let frame = ImageBgr8::new(W, H);
    let (_, seg) = person(Vec2::new(320.0, 450.0), 300.0, -60.0);
    assert!(place(&seg, &frame, &AutoInitConfig::default()).is_err());
    let (_, seg) = person(Vec2::new(320.0, 500.0), 380.0, 85.0);
    assert_eq!(
        place(&seg, &frame, &AutoInitConfig::default()),
        Err(Refusal::FeetOutsideFrame)
    );
}

#[test]
fn refuses_without_a_face_or_a_person() {
    let frame = ImageBgr8::new(W, H);
    let (_, mut seg) = person(Vec2::new(320.0, 450.0), 300.0, 85.0);
    seg.skin_blobs.remove(0);
    assert_eq!(
        place(&seg, &frame, &AutoInitConfig::default()),
        Err(Refusal::FaceNotVisible)
    );
    let (_, mut seg) = person(Vec2::new(320.0, 450.0), 300.0, 85.0);
    seg.contour_in_image.clear();
    seg.centroid_in_image = None;
    assert_eq!(
        place(&seg, &frame, &AutoInitConfig::default()),
        Err(Refusal::NoPerson)
    );
}

#[test]
fn refuses_a_person_sized_region_beside_the_subject_only() {
    let frame = ImageBgr8::new(W, H);
    let cfg = AutoInitConfig::default();
    let (_, mut seg) = person(Vec2::new(380.0, 450.0), 300.0, 85.0);
    let area = seg.area_px as f64;
    // A bystander farther back at the left: 0.6 of the area, 0.8 of the
    // height.
    seg.other_regions = vec![OtherRegion {
        area_px: 0.6 * area,
        bbox_in_image: [20, 200, 120, 440],
    }];
    assert_eq!(place(&seg, &frame, &cfg), Err(Refusal::TwoPeople));
    // Large but low (a chair moved in: 0.3 of the area, 0.2 of the
    // height), or tall but small (0.05 of the area): no second person.
    for (share, bbox) in [(0.3, [20, 380, 200, 440]), (0.05, [20, 200, 30, 440])] {
        seg.other_regions = vec![OtherRegion {
            area_px: share * area,
            bbox_in_image: bbox,
        }];
        assert!(place(&seg, &frame, &cfg).is_ok(), "{share} {bbox:?}");
    }
    // Gone: the same subject is placed.
    seg.other_regions.clear();
    assert_eq!(
        place(&seg, &frame, &cfg).map(|a| a.pose),
        Ok(StartPose::Down)
    );
}

#[test]
fn stillness_needs_the_hold_and_resets_on_motion() {
    let (_, seg) = person(Vec2::new(320.0, 450.0), 300.0, 85.0);
    let (_, moved) = person(Vec2::new(340.0, 450.0), 300.0, 85.0);
    let mut d = StillnessDetector::new(StillnessConfig::default());
    let dt = 1.0 / 30.0;
    let mut t = 0.0;
    for _ in 0..15 {
        assert!(matches!(
            d.feed(&seg.silhouette, t),
            Err(Refusal::NotStill { .. })
        ));
        t += dt;
    }
    assert_eq!(d.feed(&seg.silhouette, t), Ok(()));
    t += dt;
    assert!(matches!(
        d.feed(&moved.silhouette, t),
        Err(Refusal::NotStill { .. })
    ));
    assert_eq!(
        d.feed(&ImageGray8::new(W, H), t + dt),
        Err(Refusal::NoPerson)
    );
}

/// `cargo test --release --lib autoinit::tests::stillness_cost -- --ignored --nocapture`
#[test]
#[ignore]
fn stillness_cost() {
    let (_, seg) = person(Vec2::new(320.0, 450.0), 380.0, 85.0);
    let mut d = StillnessDetector::new(StillnessConfig::default());
    let n = 2000;
    let t0 = std::time::Instant::now();
    for i in 0..n {
        let _ = d.feed(&seg.silhouette, i as f64 / 30.0);
    }
    let ms = t0.elapsed().as_secs_f64() * 1000.0 / n as f64;
    let t0 = std::time::Instant::now();
    let frame = ImageBgr8::new(W, H);
    for _ in 0..200 {
        let _ = place(&seg, &frame, &AutoInitConfig::default());
    }
    let place_ms = t0.elapsed().as_secs_f64() * 1000.0 / 200.0;
    println!("stillness: {ms:.4} ms/frame at {W}x{H}; place: {place_ms:.3} ms");
}

/// A straight arm held out at 30° below the horizontal from a shoulder at
/// (300, 150), beside a torso block: its line, read down the columns from a
/// guess 25 px too high, gives the shoulder's height within a pixel.
#[test]
fn the_arm_line_gives_a_held_out_arm_s_shoulder_height() {
    let mut sil = ImageGray8::new(W, H);
    let shoulder = Vec2::new(300.0, 150.0);
    let dir = Vec2::new(30f32.to_radians().cos(), 30f32.to_radians().sin());
    let hand = shoulder + 150.0 * dir;
    capsule(&mut sil, shoulder, hand, 10.0);
    // The torso, thicker than any arm, under the shoulder's inner side.
    capsule(
        &mut sil,
        Vec2::new(260.0, 150.0),
        Vec2::new(260.0, 300.0),
        40.0,
    );
    let guess = shoulder - Vec2::Y * 25.0;
    let y = arm_line_y(&sil, guess, hand, shoulder.x, 400.0).expect("the arm is in view");
    assert!((y - shoulder.y).abs() < 1.0, "{y}");
    // No arm there: nothing to read.
    let empty = ImageGray8::new(W, H);
    assert_eq!(arm_line_y(&empty, guess, hand, shoulder.x, 400.0), None);
}
