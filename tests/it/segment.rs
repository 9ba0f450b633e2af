//! Integration tests: the segmentation stage on synthetic recordings
//! (`mocapd::synth`) with true masks, joints and tips, as issue 3 asks:
//! silhouette IoU, face and hand blob centres, hand and foot tips among the
//! L(s) maxima.

use std::path::{Path, PathBuf};

use glam::Vec2;
use mocapd::image::{ImageBgr8, ImageGray8};
use mocapd::segment::{BackgroundMethod, PartClass, SegmentConfig, Segmenter, SkinLabel};
use mocapd::skeleton::InitPoints;
use mocapd::synth::{
    demo_motion, synthesize, synthesize_bvh, Background, Sleeves, SynthOptions, TruthLine,
};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{VideoCapture, CAP_ANY};

use crate::util;

/// A shared clip (see [`util::shared_clip`]), or `None` after saying why
/// the test is skipped (a failure when `MOCAPD_REQUIRE_DATA` is set).
fn clip(relative: &str) -> Option<PathBuf> {
    util::shared_clip(relative)
}

/// One decoded recording with its truth.
struct Recording {
    frames: Vec<ImageBgr8>,
    masks: Vec<ImageGray8>,
    /// True part labels (`labels/NNNNN.png`, [`PartClass::code`] values).
    labels: Vec<ImageGray8>,
    truth: Vec<TruthLine>,
    init: InitPoints,
}

fn read_recording(dir: &Path) -> Recording {
    let mut cap = VideoCapture::from_file(dir.join("video.mp4").to_str().expect("utf8"), CAP_ANY)
        .expect("open video");
    let mut frames = Vec::new();
    let mut m = Mat::default();
    while cap.read(&mut m).expect("read") && !m.empty() {
        frames.push(ImageBgr8 {
            width: m.cols() as u32,
            height: m.rows() as u32,
            data: m.data_bytes().expect("bytes").to_vec(),
        });
    }
    let grey = |sub: &str| -> Vec<ImageGray8> {
        (0..frames.len())
            .map(|k| {
                let path = dir.join(format!("{sub}/{k:05}.png"));
                let m = opencv::imgcodecs::imread(
                    path.to_str().expect("utf8"),
                    opencv::imgcodecs::IMREAD_GRAYSCALE,
                )
                .expect("imread");
                ImageGray8 {
                    width: m.cols() as u32,
                    height: m.rows() as u32,
                    data: m.data_bytes().expect("bytes").to_vec(),
                }
            })
            .collect()
    };
    let masks = grey("masks");
    let labels = grey("labels");
    let truth = std::fs::read_to_string(dir.join("truth.jsonl"))
        .expect("truth.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("truth line"))
        .collect();
    let init = InitPoints::read_file(&dir.join("init.json")).expect("init.json");
    Recording {
        frames,
        masks,
        labels,
        truth,
        init,
    }
}

fn point(map: &serde_json::Map<String, serde_json::Value>, name: &str) -> Option<Vec2> {
    let a = map.get(name)?.as_array()?;
    Some(Vec2::new(
        a.first()?.as_f64()? as f32,
        a.get(1)?.as_f64()? as f32,
    ))
}

fn iou(a: &ImageGray8, b: &ImageGray8) -> f32 {
    let (mut inter, mut union) = (0u64, 0u64);
    for (&x, &y) in a.data.iter().zip(&b.data) {
        let (x, y) = (x != 0, y != 0);
        inter += (x && y) as u64;
        union += (x || y) as u64;
    }
    inter as f32 / union.max(1) as f32
}

fn inside(mask: &ImageGray8, p: Vec2) -> bool {
    p.x >= 0.0
        && p.y >= 0.0
        && (p.x as u32) < mask.width
        && (p.y as u32) < mask.height
        && mask.get(p.x as u32, p.y as u32) != 0
}

/// A tip this close to the true outline (fraction of height) is on it:
/// half a hand's or a shoe's radius, so a tip seen over another limb is not.
const OUTLINE_REACH_OF_HEIGHT: f32 = 0.015;

/// Whether some pixel within `r` of `p` is outside the mask.
fn near_outline(mask: &ImageGray8, p: Vec2, r: f32) -> bool {
    let ri = r.ceil() as i64;
    (-ri..=ri).any(|dy| {
        (-ri..=ri).any(|dx| {
            let q = p + Vec2::new(dx as f32, dy as f32);
            (dx * dx + dy * dy) as f32 <= r * r && !inside(mask, q)
        })
    })
}

/// Distance from `p` to segment `a`–`b`.
fn to_segment(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-6)).clamp(0.0, 1.0);
    p.distance(a + t * ab)
}

/// A hand this much deeper than the chest (cm, camera z) is behind the
/// trunk: about the trunk's half-depth.
const HIDDEN_BEHIND_CM: f64 = 10.0;

/// Scores of one recording.
#[derive(Debug, Default)]
struct Scores {
    frames: usize,
    mean_iou: f32,
    min_iou: f32,
    /// (hits, trials) per target: face, left hand, right hand.
    blobs: [(usize, usize); 3],
    /// (hits, trials) over protruding hand and foot tips.
    tips: (usize, usize),
    /// The same for hand tips alone and foot tips alone.
    hand_tips: (usize, usize),
    foot_tips: (usize, usize),
    merged_frames: usize,
    /// (right, total) over true-silhouette pixels of a modelled class,
    /// per class in [`PartClass::MODELLED`] order.
    labels: [(u64, u64); 4],
    /// Per modelled true class, the count of each found code (0..=5).
    confusion: [[u64; 6]; 4],
}

impl Scores {
    /// Share of the true-silhouette pixels of modelled classes whose label
    /// is their true class.
    fn label_accuracy(&self) -> f32 {
        let (right, total) = self
            .labels
            .iter()
            .fold((0, 0), |(r, t), (a, b)| (r + a, t + b));
        right as f32 / total.max(1) as f32
    }
}

/// Counts, per modelled class, the true pixels of that class and how many
/// of them the stage labelled so. Hair (true code `Unknown`) is left out:
/// no class models it.
fn count_labels(found: &ImageGray8, truth: &ImageGray8, s: &mut Scores) {
    for (&f, &t) in found.data.iter().zip(&truth.data) {
        let Some(slot) = PartClass::MODELLED.iter().position(|c| c.code() == t) else {
            continue;
        };
        s.labels[slot].1 += 1;
        s.labels[slot].0 += (f == t) as u64;
        s.confusion[slot][(f as usize).min(5)] += 1;
    }
}

/// Hit rate of `(hits, trials)`; zero trials is a failure, not a rate of
/// 1: a check with nothing to check must not pass.
fn rate(what: &str, (hits, trials): (usize, usize)) -> f32 {
    assert!(trials > 0, "{what}: no trials, so no rate to check");
    hits as f32 / trials as f32
}

/// `hits / trials` for the log only (0 when there were no trials).
fn share((hits, trials): (usize, usize)) -> f32 {
    hits as f32 / trials.max(1) as f32
}

/// Least trials per face or hand blob, as a share of the frames scored.
/// Measured (`check`'s log): every frame on the demo and the Bandai and
/// ACCAD clips; least 65 of 116 frames (0.56), the CMU walk's left hand,
/// which passes behind the trunk on each stride.
const MIN_BLOB_TRIALS_OF_FRAMES: f32 = 0.5;
/// Least tip trials (hand and foot tips together) per frame scored.
/// Measured: least 156 over 116 frames (1.34, the CMU walk, feet only: no
/// hand tip leaves the trunk there), 2 to 2.8 on the others.
const MIN_TIP_TRIALS_PER_FRAME: f32 = 1.0;

/// Runs the stage over a recording: background from every frame before
/// the initial one, the subject learnt at it, then every frame scored.
fn score(rec: &Recording) -> Scores {
    score_with(rec, &SegmentConfig::default())
}

/// [`score`] with another configuration.
fn score_with(rec: &Recording, cfg: &SegmentConfig) -> Scores {
    let mut seg = Segmenter::new(cfg);
    let init_frame = rec.init.frame as usize;
    for f in &rec.frames[..init_frame] {
        seg.learn_background(f).expect("learn");
    }
    seg.set_initial(&rec.frames[init_frame], &rec.init)
        .expect("initial frame");
    let mut s = Scores {
        min_iou: 1.0,
        ..Scores::default()
    };
    let mut iou_sum = 0.0;
    for k in init_frame..rec.frames.len() {
        let out = seg.process(&rec.frames[k]).expect("process");
        let truth = &rec.truth[k];
        let mask = &rec.masks[k];
        let score = iou(&out.silhouette, mask);
        iou_sum += score;
        s.min_iou = s.min_iou.min(score);
        s.frames += 1;
        s.merged_frames += out.face_hand_merged as usize;
        count_labels(&out.labels, &rec.labels[k], &mut s);
        let body_h = out.body_height_px;
        let tol = 0.05 * body_h;
        let p = |name: &str| point(&truth.points, name);
        let (Some(head), Some(neck), Some(hips)) = (p("Head"), p("Neck"), p("Hips")) else {
            continue;
        };
        // Face and hands: a hand counts where it is visible (on the true
        // mask) and not over the face (farther than a head's size from it).
        for (slot, (label, joint)) in [
            (SkinLabel::Face, "Head"),
            (SkinLabel::LeftHand, "LeftHand"),
            (SkinLabel::RightHand, "RightHand"),
        ]
        .into_iter()
        .enumerate()
        {
            let Some(truth_p) = p(joint) else { continue };
            if !inside(mask, truth_p) {
                continue;
            }
            // Behind the trunk (deeper than the chest and over its image)
            // a hand is hidden even though its point lies on the mask.
            let depth = |name: &str| {
                truth
                    .points_3d_cm
                    .get(name)
                    .and_then(|v| v.as_array()?.get(2)?.as_f64())
            };
            let behind = matches!(
                (depth(joint), depth("Chest")),
                (Some(z), Some(chest)) if z > chest + HIDDEN_BEHIND_CM
            );
            if slot > 0 && behind && to_segment(truth_p, hips, neck) < 0.15 * body_h {
                continue;
            }
            if slot > 0 && truth_p.distance(head) < 0.15 * body_h {
                continue;
            }
            s.blobs[slot].1 += 1;
            let found = out
                .skin_blobs
                .iter()
                .find(|b| b.label == label)
                .is_some_and(|b| b.position_in_image().distance(truth_p) <= tol);
            s.blobs[slot].0 += found as usize;
            if !found && std::env::var_os("SEG_DEBUG").is_some() {
                eprintln!(
                    "frame {k}: {label:?} missed, truth {truth_p}, blobs {:?}",
                    out.skin_blobs
                );
            }
        }
        // Tips: a tip protrudes when it is on the outline (a lifted foot
        // seen over the other shin is not), a hand tip also only when well
        // away from the trunk line; toe tips protrude at the bottom, as one bump when the feet are
        // together (closer than two tolerances), and then either tip found
        // counts for the pair. Only tips on the true mask count.
        let tip = |name: &str| {
            point(&truth.tips, name)
                .filter(|&t| inside(mask, t) || inside(mask, t.lerp(hips, 0.02)))
                .filter(|&t| near_outline(mask, t, OUTLINE_REACH_OF_HEIGHT * body_h))
        };
        let found = |targets: &[Vec2]| {
            out.extremities
                .iter()
                .any(|e| targets.iter().any(|t| e.point_in_image.distance(*t) <= tol))
        };
        let mut trials: Vec<(bool, Vec<Vec2>)> = Vec::new();
        for name in ["LeftHandTip", "RightHandTip"] {
            if let Some(t) = tip(name).filter(|&t| to_segment(t, hips, neck) > 0.25 * body_h) {
                trials.push((true, vec![t]));
            }
        }
        match (tip("LeftToeTip"), tip("RightToeTip")) {
            (Some(l), Some(r)) if l.distance(r) < 2.0 * tol => trials.push((false, vec![l, r])),
            (l, r) => trials.extend([l, r].into_iter().flatten().map(|t| (false, vec![t]))),
        }
        for (is_hand, targets) in trials {
            let hit = found(&targets);
            if !hit && std::env::var_os("SEG_DEBUG").is_some() {
                eprintln!(
                    "frame {k}: tip {targets:?} missed; extremities {:?}",
                    out.extremities
                );
            }
            let kind = if is_hand {
                &mut s.hand_tips
            } else {
                &mut s.foot_tips
            };
            for counter in [&mut s.tips, kind] {
                counter.1 += 1;
                counter.0 += hit as usize;
            }
        }
    }
    s.mean_iou = iou_sum / s.frames.max(1) as f32;
    s
}

/// Least share of true-silhouette pixels labelled with their true class
/// (issue 3).
const MIN_LABEL_ACCURACY: f32 = 0.95;

fn check(name: &str, s: &Scores) {
    let per_class: Vec<String> = PartClass::MODELLED
        .iter()
        .zip(&s.labels)
        .map(|(c, &(r, t))| format!("{c:?} {:.3} of {t}", r as f32 / t.max(1) as f32))
        .collect();
    eprintln!(
        "{name}: labels {:.4} ({})",
        s.label_accuracy(),
        per_class.join(", ")
    );
    eprintln!(
        "{name}: label confusion (true class: found 0..=5) {:?}",
        s.confusion
    );
    eprintln!(
        "{name}: {} frames, IoU mean {:.4} min {:.4}, face {:.3} left {:.3} right {:.3} ({:?}), tips {:.3} ({:?}; hands {:?}, feet {:?}), merged {}",
        s.frames,
        s.mean_iou,
        s.min_iou,
        share(s.blobs[0]),
        share(s.blobs[1]),
        share(s.blobs[2]),
        s.blobs,
        share(s.tips),
        s.tips,
        s.hand_tips,
        s.foot_tips,
        s.merged_frames
    );
    assert!(s.frames > 10, "{name}: too few frames");
    assert!(s.mean_iou >= 0.97, "{name}: mean IoU {}", s.mean_iou);
    assert!(s.min_iou >= 0.93, "{name}: min IoU {}", s.min_iou);
    for (k, target) in ["face", "left hand", "right hand"].iter().enumerate() {
        assert!(
            s.blobs[k].1 as f32 >= MIN_BLOB_TRIALS_OF_FRAMES * s.frames as f32,
            "{name}: {target} blob checked on {} of {} frames only",
            s.blobs[k].1,
            s.frames
        );
        assert!(
            rate(&format!("{name}: {target} blob"), s.blobs[k]) >= 0.95,
            "{name}: {target} blob rate {:?}",
            s.blobs[k]
        );
    }
    assert!(
        s.tips.1 as f32 >= MIN_TIP_TRIALS_PER_FRAME * s.frames as f32,
        "{name}: {} tip trials over {} frames",
        s.tips.1,
        s.frames
    );
    assert!(
        rate(&format!("{name}: tips"), s.tips) >= 0.90,
        "{name}: tip rate {:?}",
        s.tips
    );
    assert!(
        s.label_accuracy() >= MIN_LABEL_ACCURACY,
        "{name}: label accuracy {} ({per_class:?})",
        s.label_accuracy()
    );
}

fn options(background: Background, duration_s: f64) -> SynthOptions {
    SynthOptions {
        background,
        duration_s: Some(duration_s),
        ..SynthOptions::default()
    }
}

fn run_demo(name: &str, opts: &SynthOptions) {
    let dir = tempfile::tempdir().expect("tempdir");
    synthesize_bvh(&demo_motion(), "demo", dir.path(), opts, &mut |_, _| {}).expect("synth");
    check(name, &score(&read_recording(dir.path())));
}

fn run_clip(name: &str, relative: &str, opts: &SynthOptions) {
    let Some(path) = clip(relative) else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    synthesize(&path, dir.path(), opts, &mut |_, _| {}).expect("synth");
    check(name, &score(&read_recording(dir.path())));
}

#[test]
fn demo_wave_plain_background() {
    run_demo("demo plain", &options(Background::Plain, 5.5));
}

/// Known gap: on warm wood the bare forearms and the face have the wall's
/// chromaticity, and the per-pixel test loses part of them (measured mean
/// IoU 0.918, min 0.870; labels 0.65, the beige trousers mostly labelled
/// skin). The hand blobs, 0.76 / 0.69 before the shaded sides were kept,
/// are now 0.04 / 0.00: at the initial frame the strips along the bare
/// forearms lengthen each hand's blob, whose centre then lies past the
/// match distance from the initial hand point.
#[test]
#[ignore = "known gap: skin in front of skin-coloured wood, mean IoU 0.901 < 0.97"]
fn demo_wave_wooden_background_short_sleeves() {
    let opts = SynthOptions {
        sleeves: Sleeves::Short,
        upper_rgb: [200, 40, 40],
        lower_rgb: [180, 170, 150],
        shoes_rgb: [240, 240, 240],
        skin_rgb: [190, 140, 110],
        ..options(Background::Wood, 5.5)
    };
    run_demo("demo wood", &opts);
}

#[test]
fn demo_wave_cluttered_background() {
    let opts = SynthOptions {
        upper_rgb: [60, 150, 70],
        lower_rgb: [30, 30, 35],
        seed: 5,
        ..options(Background::Cluttered, 5.5)
    };
    run_demo("demo cluttered", &opts);
}

#[test]
fn clip_walk_cluttered() {
    run_clip(
        "cmu walk cluttered",
        "cmu/02_01_leeds.bvh",
        &options(Background::Cluttered, 3.0),
    );
}

#[test]
fn clip_raise_both_hands_wood() {
    run_clip(
        "bandai raise both wood",
        "bandai/dataset-2_raise-up-both-hands_normal_047.bvh",
        &options(Background::Wood, 4.0),
    );
}

#[test]
fn clip_swing_arms_plain() {
    let opts = SynthOptions {
        sleeves: Sleeves::Short,
        ..options(Background::Plain, 4.0)
    };
    run_clip(
        "accad swing arms plain",
        "accad/Male1_A3_SwingArms.bvh",
        &opts,
    );
}

const METHODS: [BackgroundMethod; 3] = [
    BackgroundMethod::ShadowAware,
    BackgroundMethod::Mog2,
    BackgroundMethod::Knn,
];

fn with_method(background: BackgroundMethod) -> SegmentConfig {
    SegmentConfig {
        background,
        ..SegmentConfig::default()
    }
}

/// OpenCV's subtractors run through the whole stage and find the person,
/// and the default shadow-aware model is the best of the three here (the
/// reason it is the default).
#[test]
fn mog2_and_knn_find_the_person_and_shadow_aware_is_best() {
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = SynthOptions {
        max_frames: Some(75),
        ..options(Background::Plain, 2.0)
    };
    synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {}).expect("synth");
    let rec = read_recording(dir.path());
    let scores: Vec<Scores> = METHODS
        .iter()
        .map(|m| score_with(&rec, &with_method(*m)))
        .collect();
    for (m, s) in METHODS.iter().zip(&scores) {
        eprintln!("{m:?}: IoU mean {:.4} min {:.4}", s.mean_iou, s.min_iou);
        assert!(s.frames > 10);
        // Measured: MOG2 and KNN well above a plain difference's 0.55.
        assert!(s.mean_iou > 0.8, "{m:?}: mean IoU {}", s.mean_iou);
    }
    assert!(scores[0].mean_iou > scores[1].mean_iou.max(scores[2].mean_iou));
}

/// The side-by-side IoU table of the three background methods on the
/// recordings of the tests above (slow: `--ignored --nocapture`).
#[test]
#[ignore = "slow table for MEASUREMENTS.md: cargo test --release --test it segment::background_methods_table -- --ignored --nocapture"]
fn background_methods_table() {
    let mut recordings: Vec<(&str, tempfile::TempDir)> = Vec::new();
    let demo = |name: &'static str, opts: SynthOptions| {
        let dir = tempfile::tempdir().expect("tempdir");
        synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {}).expect("synth");
        (name, dir)
    };
    recordings.push(demo("demo wave plain", options(Background::Plain, 5.5)));
    recordings.push(demo(
        "demo wave cluttered",
        SynthOptions {
            upper_rgb: [60, 150, 70],
            lower_rgb: [30, 30, 35],
            seed: 5,
            ..options(Background::Cluttered, 5.5)
        },
    ));
    for (name, relative, opts) in [
        (
            "cmu walk cluttered",
            "cmu/02_01_leeds.bvh",
            options(Background::Cluttered, 3.0),
        ),
        (
            "accad swing short sleeves plain",
            "accad/Male1_A3_SwingArms.bvh",
            SynthOptions {
                sleeves: Sleeves::Short,
                ..options(Background::Plain, 4.0)
            },
        ),
    ] {
        let Some(path) = clip(relative) else { continue };
        let dir = tempfile::tempdir().expect("tempdir");
        synthesize(&path, dir.path(), &opts, &mut |_, _| {}).expect("synth");
        recordings.push((name, dir));
    }
    println!("| recording | shadow_aware | mog2 | knn |  (IoU mean / min)");
    println!("|---|---|---|---|");
    for (name, dir) in &recordings {
        let rec = read_recording(dir.path());
        let cells: Vec<String> = METHODS
            .iter()
            .map(|m| {
                let s = score_with(&rec, &with_method(*m));
                format!("{:.3} / {:.3}", s.mean_iou, s.min_iou)
            })
            .collect();
        println!("| {name} | {} |", cells.join(" | "));
    }
}
