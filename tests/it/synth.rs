//! Integration tests: synth (synthetic recordings with ground truth).

use std::path::{Path, PathBuf};

use mocapd::skeleton::{InitPoints, Joint};
use mocapd::synth::{
    demo_motion, leave, start, synthesize, synthesize_bvh, Background, Sleeves, StartPose,
    SynthError, SynthOptions, SynthReport, TruthLine,
};
use opencv::core::{Mat, MatTraitConst};
use opencv::prelude::{MatTraitConstManual, VideoCaptureTrait};
use opencv::videoio::{VideoCapture, CAP_ANY};

use crate::util;

/// One shared clip (see [`util::shared_clip`]), or `None` after saying why
/// the test is skipped (a failure when `MOCAPD_REQUIRE_DATA` is set).
fn clip(relative: &str) -> Option<PathBuf> {
    util::shared_clip(relative)
}

fn small(duration_s: f64) -> SynthOptions {
    SynthOptions {
        width: 320,
        height: 240,
        duration_s: Some(duration_s),
        ..SynthOptions::default()
    }
}

fn read_truth(dir: &Path) -> Vec<TruthLine> {
    std::fs::read_to_string(dir.join("truth.jsonl"))
        .expect("truth.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("truth line parses"))
        .collect()
}

fn read_mask(dir: &Path, frame: u64) -> Mat {
    let path = dir.join(format!("masks/{frame:05}.png"));
    let m = opencv::imgcodecs::imread(
        path.to_str().expect("utf8"),
        opencv::imgcodecs::IMREAD_GRAYSCALE,
    )
    .expect("imread");
    assert_eq!(m.rows(), 240, "mask {}", path.display());
    m
}

fn mask_bytes(dir: &Path, frame: u64) -> Vec<u8> {
    read_mask(dir, frame).data_bytes().expect("bytes").to_vec()
}

fn decode(dir: &Path) -> Vec<Vec<u8>> {
    let mut cap = VideoCapture::from_file(dir.join("video.mp4").to_str().expect("utf8"), CAP_ANY)
        .expect("open video");
    let mut frames = Vec::new();
    let mut m = Mat::default();
    while cap.read(&mut m).expect("read") && !m.empty() {
        frames.push(m.data_bytes().expect("bytes").to_vec());
    }
    frames
}

fn xy(v: &serde_json::Value) -> [f64; 2] {
    let a = v.as_array().expect("[x, y]");
    [a[0].as_f64().expect("x"), a[1].as_f64().expect("y")]
}

/// Checks every contract of a recording that holds for any clip; returns the
/// truth lines.
fn check_recording(dir: &Path, report: &SynthReport) -> Vec<TruthLine> {
    let truth = read_truth(dir);
    assert_eq!(truth.len() as u64, report.frames, "{}", dir.display());
    let (f, c) = (
        report.camera.focal_px as f64,
        report.camera.principal_point_px,
    );
    for line in &truth {
        assert_eq!(
            line.present,
            line.frame >= report.init_frame,
            "frame {}",
            line.frame
        );
        let mask = mask_bytes(dir, line.frame);
        let area = mask.iter().filter(|&&m| m == 255).count();
        assert!(mask.iter().all(|&m| m == 0 || m == 255), "binary mask");
        if line.present {
            assert!(area > 500, "frame {}: person area {area}", line.frame);
        } else {
            assert_eq!(
                area, 0,
                "frame {}: person drawn before appearing",
                line.frame
            );
        }
        for j in Joint::ALL {
            // 2D truth is the pinhole projection of the 3D truth.
            let p3 = line.points_3d_cm[j.name()].as_array().expect("xyz");
            let [x, y, z] = [0, 1, 2].map(|i| p3[i].as_f64().expect("number"));
            let [u, v] = xy(&line.points[j.name()]);
            assert!(
                (u - (c[0] as f64 + f * x / z)).abs() < 1e-2,
                "{} {u}",
                j.name()
            );
            assert!(
                (v - (c[1] as f64 + f * y / z)).abs() < 1e-2,
                "{} {v}",
                j.name()
            );
            // Every joint lies inside a drawn body part.
            let inside =
                u >= 0.0 && v >= 0.0 && u < report.width as f64 && v < report.height as f64;
            if line.present && inside {
                let i = v as usize * report.width as usize + u as usize;
                assert_eq!(
                    mask[i],
                    255,
                    "frame {}: {} at [{u}, {v}] outside the mask",
                    line.frame,
                    j.name()
                );
            }
        }
    }
    // init.json: the true points at the first frame with the person.
    let init = InitPoints::read_file(&dir.join("init.json")).expect("init.json");
    assert_eq!(init.frame, report.init_frame);
    let at_init = &truth[report.init_frame as usize];
    for j in Joint::ALL {
        let [u, v] = xy(&at_init.points[j.name()]);
        let p = init.points_in_image[j.index()];
        assert!(
            (p.x as f64 - u).abs() < 1e-3 && (p.y as f64 - v).abs() < 1e-3,
            "{}",
            j.name()
        );
    }
    // Rigid limbs: bone lengths in the 3D truth stay put while moving
    // (interpolating positions between source frames shortens them a bit).
    let p3 = |line: &TruthLine, j: Joint| {
        let a = line.points_3d_cm[j.name()].as_array().expect("xyz");
        [0, 1, 2].map(|i| a[i].as_f64().expect("number"))
    };
    let dist = |a: [f64; 3], b: [f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    for (a, b) in [
        (Joint::LeftUpperArm, Joint::LeftLowerArm),
        (Joint::RightLowerLeg, Joint::RightFoot),
        (Joint::LeftUpperLeg, Joint::LeftLowerLeg),
    ] {
        let lengths: Vec<f64> = truth.iter().map(|l| dist(p3(l, a), p3(l, b))).collect();
        let (lo, hi) = lengths
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        assert!(
            hi / lo < MAX_BONE_STRETCH,
            "{}: {}-{} from {lo} to {hi} cm",
            dir.display(),
            a.name(),
            b.name()
        );
    }
    // Stature in pixels: head top to the lowest person pixel at the initial
    // pose, against the pinhole size of the subject at the camera distance.
    let mask = mask_bytes(dir, report.init_frame);
    let lowest_row = (0..mask.len())
        .rev()
        .find(|&p| mask[p] == 255)
        .map_or(0, |p| p / report.width as usize);
    let stature_px = lowest_row as f64 + 1.0 - xy(&at_init.tips["HeadTop"])[1];
    let expected_px = f * SUBJECT_HEIGHT_CM / CAMERA_DISTANCE_CM;
    let ratio = stature_px / expected_px;
    eprintln!(
        "{}: stature {stature_px:.1} px, pinhole {expected_px:.1} px",
        dir.display()
    );
    assert!(
        (MIN_STATURE_RATIO..MAX_STATURE_RATIO).contains(&ratio),
        "{}: stature ratio {ratio}",
        dir.display()
    );
    // Facing the camera: the subject's left appears on the image right.
    let x_of = |j: Joint| xy(&at_init.points[j.name()])[0];
    assert!(
        x_of(Joint::LeftUpperArm) > x_of(Joint::RightUpperArm),
        "{}",
        dir.display()
    );
    assert!(
        x_of(Joint::LeftUpperLeg) > x_of(Joint::RightUpperLeg),
        "{}",
        dir.display()
    );
    truth
}

/// Largest accepted ratio of a limb's longest to shortest length over a
/// recording (linear interpolation between 120 fps frames shortens a
/// swinging limb by well under 1 %).
const MAX_BONE_STRETCH: f64 = 1.02;
/// Defaults of `SynthOptions` used by the stature check.
const SUBJECT_HEIGHT_CM: f64 = 170.0;
const CAMERA_DISTANCE_CM: f64 = 350.0;
/// The rendered stature at the initial pose over the pinhole size: the
/// subject stands a little in front of or behind the depth of the hips,
/// the camera looks slightly down, and initial poses are not all upright
/// (measured 0.97 .. 1.04 over the shared clips and the demo).
const MIN_STATURE_RATIO: f64 = 0.85;
const MAX_STATURE_RATIO: f64 = 1.1;

/// Intersection over union of the truth masks with the person found in the
/// decoded video by differencing against the mean background-only frame,
/// over the frames with the person.
fn video_mask_iou(dir: &Path, report: &SynthReport) -> f64 {
    let frames = decode(dir);
    assert_eq!(frames.len() as u64, report.frames, "decoded frame count");
    let n = frames[0].len();
    let bg_frames = &frames[..report.init_frame as usize];
    let background: Vec<f32> = (0..n)
        .map(|i| bg_frames.iter().map(|f| f[i] as f32).sum::<f32>() / bg_frames.len() as f32)
        .collect();
    let (mut inter, mut union) = (0u64, 0u64);
    for frame in report.init_frame..report.frames {
        let mask = mask_bytes(dir, frame);
        let video = &frames[frame as usize];
        for (p, &m) in mask.iter().enumerate() {
            let changed = (0..3)
                .any(|c| (video[3 * p + c] as f32 - background[3 * p + c]).abs() > DIFF_THRESHOLD);
            let truth = m == 255;
            inter += u64::from(changed && truth);
            union += u64::from(changed || truth);
        }
    }
    inter as f64 / union.max(1) as f64
}

/// A change of more than this many 8-bit levels in any channel marks a
/// person pixel: ten times the default noise sigma (2.5), above flicker
/// (2 % of 255 ≈ 5) and compression error.
const DIFF_THRESHOLD: f32 = 25.0;

#[test]
fn demo_motion_renders_with_consistent_truth() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut calls = 0;
    let opts = SynthOptions {
        shadow: false,
        ..small(1.0)
    };
    let report = synthesize_bvh(
        &demo_motion(),
        "demo",
        dir.path(),
        &opts,
        &mut |done, total| {
            calls += 1;
            assert!(done <= total);
        },
    )
    .expect("renders");
    assert_eq!(calls, report.frames);
    // 0.5 s background, 1 s hold, 1 s of motion at 30 fps.
    assert_eq!(
        (report.init_frame, report.motion_start_frame, report.frames),
        (15, 45, 76)
    );
    let truth = check_recording(dir.path(), &report);
    // Holding still for the hold time, then moving.
    let head = |f: usize| xy(&truth[f].points["RightHand"]);
    assert_eq!(head(15), head(44));
    assert_ne!(head(44), head(75));
    let iou = video_mask_iou(dir.path(), &report);
    eprintln!("demo IoU {iou:.3}");
    assert!(iou > MIN_IOU, "{iou}");
}

/// Lowest IoU of video-vs-truth masks accepted: measured 0.895 .. 0.922 over
/// the 21 shared clips and the demo at 320x240 (the misses are the blurred,
/// compressed one-pixel rims of thin limbs).
const MIN_IOU: f64 = 0.85;

/// Every `.bvh` under the shared mocap folders, sorted.
fn shared_clips() -> Option<Vec<PathBuf>> {
    let dir = util::shared_mocap_dir()?;
    let mut clips: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("mocap dir")
        .flatten()
        .filter(|e| e.path().is_dir())
        .flat_map(|d| {
            std::fs::read_dir(d.path())
                .expect("clip dir")
                .flatten()
                .map(|e| e.path())
        })
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    clips.sort();
    Some(clips)
}

#[test]
fn every_shared_clip_renders_and_its_mask_matches_the_video() {
    let Some(clips) = shared_clips() else { return };
    assert!(clips.len() >= 20, "{clips:?}");
    let opts = SynthOptions {
        shadow: false,
        ..small(1.5)
    };
    let mut worst = 1.0f64;
    for clip in &clips {
        let dir = tempfile::tempdir().expect("tempdir");
        let report =
            synthesize(clip, dir.path(), &opts, &mut |_, _| {}).unwrap_or_else(|e| panic!("{e}"));
        check_recording(dir.path(), &report);
        let iou = video_mask_iou(dir.path(), &report);
        eprintln!(
            "{}: IoU {iou:.3}, start {}, scale {:.3}",
            clip.display(),
            report.source_start_frame,
            report.scale_cm_per_unit
        );
        worst = worst.min(iou);
        assert!(iou > MIN_IOU, "{}: IoU {iou}", clip.display());
    }
    eprintln!("worst IoU {worst:.3}");
}

/// Renders a clip for looking at: `MOCAPD_SYNTH_OUT=/tmp/x MOCAPD_SYNTH_CLIP=cmu/01_01.bvh
/// cargo test --test it synth::render_for_inspection -- --ignored` (demo motion
/// without a clip).
#[test]
#[ignore = "writes to MOCAPD_SYNTH_OUT for manual inspection"]
fn render_for_inspection() {
    let Ok(out) = std::env::var("MOCAPD_SYNTH_OUT") else {
        eprintln!("SKIPPED: MOCAPD_SYNTH_OUT is not set");
        return;
    };
    let opts = SynthOptions {
        duration_s: std::env::var("MOCAPD_SYNTH_DURATION")
            .ok()
            .and_then(|d| d.parse().ok()),
        background: match std::env::var("MOCAPD_SYNTH_BACKGROUND").as_deref() {
            Ok("cluttered") => Background::Cluttered,
            Ok("wood") => Background::Wood,
            _ => Background::Plain,
        },
        sleeves: match std::env::var("MOCAPD_SYNTH_SLEEVES").as_deref() {
            Ok("short") => Sleeves::Short,
            Ok("none") => Sleeves::None,
            _ => Sleeves::Long,
        },
        ..SynthOptions::default()
    };
    let report = match std::env::var("MOCAPD_SYNTH_CLIP") {
        Ok(name) => {
            let Some(path) = clip(&name) else { return };
            synthesize(&path, Path::new(&out), &opts, &mut |_, _| {})
        }
        Err(_) => synthesize_bvh(
            &demo_motion(),
            "demo",
            Path::new(&out),
            &opts,
            &mut |_, _| {},
        ),
    }
    .expect("renders");
    eprintln!("{}", serde_json::to_string_pretty(&report).expect("json"));
}

#[test]
fn the_shadow_darkens_the_room_but_is_not_in_the_mask() {
    let render = |shadow: bool| {
        let dir = tempfile::tempdir().expect("tempdir");
        let opts = SynthOptions {
            shadow,
            noise_sigma: 0.0,
            flicker: 0.0,
            max_frames: Some(20),
            ..small(0.5)
        };
        let report = synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {})
            .expect("renders");
        (dir, report)
    };
    let (with, report) = render(true);
    let (without, _) = render(false);
    let frame = report.init_frame + 2;
    let mask = mask_bytes(with.path(), frame);
    assert_eq!(
        mask,
        mask_bytes(without.path(), frame),
        "shadow changed the mask"
    );
    let a = &decode(with.path())[frame as usize];
    let b = &decode(without.path())[frame as usize];
    let darker = mask
        .iter()
        .enumerate()
        .filter(|&(p, &m)| m == 0 && (0..3).all(|c| a[3 * p + c] as i32 + 15 < b[3 * p + c] as i32))
        .count();
    let area = mask.iter().filter(|&&m| m == 255).count();
    eprintln!("shadow/person area {:.2}", darker as f64 / area as f64);
    // The visible shadow is a good part of the person's area (measured
    // 0.63 for the demo; part of it is hidden behind the person).
    assert!(
        darker as f64 > 0.3 * area as f64,
        "shadow {darker} px, person {area} px"
    );
}

#[test]
fn same_seed_same_truth_and_masks_and_other_backgrounds_keep_the_mask() {
    let render = |background: Background, seed: u64| {
        let dir = tempfile::tempdir().expect("tempdir");
        let opts = SynthOptions {
            background,
            seed,
            max_frames: Some(24),
            ..small(0.5)
        };
        synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {}).expect("renders");
        dir
    };
    let a = render(Background::Plain, 5);
    let b = render(Background::Plain, 5);
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).expect("file");
    assert_eq!(read(a.path(), "truth.jsonl"), read(b.path(), "truth.jsonl"));
    assert_eq!(
        read(a.path(), "masks/00020.png"),
        read(b.path(), "masks/00020.png")
    );
    // The encoder may pick slightly different bits run to run (threads); the
    // pictures must agree.
    let (va, vb) = (decode(a.path()), decode(b.path()));
    assert_eq!(va.len(), vb.len());
    let mean_diff = va
        .iter()
        .zip(&vb)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (*p as f64 - *q as f64).abs()))
        .sum::<f64>()
        / (va.len() * va[0].len()) as f64;
    assert!(
        mean_diff < 0.5,
        "same seed, videos differ by {mean_diff} levels"
    );
    for background in [Background::Cluttered, Background::Wood] {
        let c = render(background, 6);
        assert_eq!(mask_bytes(a.path(), 20), mask_bytes(c.path(), 20));
        let frames = decode(c.path());
        assert_ne!(
            frames[0],
            decode(a.path())[0],
            "{background:?} looks like plain"
        );
    }
}

#[test]
fn a_120_fps_walk_is_resampled_by_time_and_pinned_in_depth() {
    let Some(path) = clip("cmu/02_01_leeds.bvh") else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let report = synthesize(&path, dir.path(), &small(2.0), &mut |_, _| {}).expect("renders");
    let truth = read_truth(dir.path());
    let motion = &truth[report.motion_start_frame as usize..];
    // 120 fps source, 30 fps video: four source frames per video frame.
    for w in motion.windows(2) {
        // (`Frame Time: 0.008333` is 4.00016 source frames per video frame.)
        assert!((w[1].source_frame - w[0].source_frame - 4.0).abs() < 1e-3);
    }
    // The walk goes forward by over a metre in 2 s; the hips stay at one depth
    // up to the camera's small downward tilt times the vertical bob.
    let hips_z: Vec<f64> = motion
        .iter()
        .map(|l| l.points_3d_cm["Hips"][2].as_f64().expect("z"))
        .collect();
    let spread = hips_z.iter().cloned().fold(f64::MIN, f64::max)
        - hips_z.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread < 2.0, "hips depth varies by {spread} cm");
    // The feet do move: it is a walk.
    let foot_x: Vec<f64> = motion
        .iter()
        .map(|l| xy(&l.points["LeftFoot"])[1])
        .collect();
    let foot_spread = foot_x.iter().cloned().fold(f64::MIN, f64::max)
        - foot_x.iter().cloned().fold(f64::MAX, f64::min);
    assert!(foot_spread > 3.0, "{foot_spread}");
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("nope.bvh");
    let err =
        synthesize(&missing, dir.path(), &small(1.0), &mut |_, _| {}).expect_err("missing file");
    assert!(
        matches!(err, SynthError::Bvh(_)) && err.to_string().contains("nope.bvh"),
        "{err}"
    );

    let text = "HIERARCHY\nROOT pelvis\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n";
    let odd = dir.path().join("odd.bvh");
    std::fs::write(&odd, text).expect("write");
    let err =
        synthesize(&odd, dir.path(), &small(1.0), &mut |_, _| {}).expect_err("unknown skeleton");
    let msg = err.to_string();
    assert!(
        msg.contains("odd.bvh")
            && msg.contains("LeftHand")
            && msg.contains("Head")
            && msg.contains("pelvis"),
        "{msg}"
    );

    for (opts, key) in [
        (
            SynthOptions {
                width: 321,
                ..small(1.0)
            },
            "width",
        ),
        (
            SynthOptions {
                fps: 0.0,
                ..small(1.0)
            },
            "fps",
        ),
        (
            SynthOptions {
                max_frames: Some(3),
                ..small(1.0)
            },
            "max_frames",
        ),
        (
            SynthOptions {
                camera_distance_cm: 50.0,
                ..small(1.0)
            },
            "camera_distance_cm",
        ),
        (
            SynthOptions {
                start_frame: Some(100_000),
                ..small(1.0)
            },
            "start frame",
        ),
    ] {
        let err = synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {})
            .expect_err(key);
        assert!(err.to_string().contains(key), "{err}");
    }
}

#[test]
fn sleeves_change_the_arm_colour_but_not_the_silhouette() {
    let render = |sleeves: Sleeves| {
        let dir = tempfile::tempdir().expect("tempdir");
        let opts = SynthOptions {
            sleeves,
            noise_sigma: 0.0,
            flicker: 0.0,
            max_frames: Some(18),
            ..small(0.5)
        };
        synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {}).expect("renders");
        dir
    };
    let long = render(Sleeves::Long);
    let bare = render(Sleeves::None);
    let mask = mask_bytes(long.path(), 16);
    assert_eq!(mask, mask_bytes(bare.path(), 16));
    let (a, b) = (&decode(long.path())[16], &decode(bare.path())[16]);
    let person: Vec<usize> = (0..mask.len()).filter(|&p| mask[p] == 255).collect();
    let recoloured = person
        .iter()
        .filter(|&&p| (0..3).any(|c| (a[3 * p + c] as i32 - b[3 * p + c] as i32).abs() > 40))
        .count();
    // Both arms are about a tenth of the silhouette.
    let share = recoloured as f64 / person.len() as f64;
    assert!(share > 0.05 && share < 0.3, "{share}");
}

fn read_labels(dir: &Path, frame: u64) -> Vec<u8> {
    let path = dir.join(format!("labels/{frame:05}.png"));
    let m = opencv::imgcodecs::imread(
        path.to_str().expect("utf8"),
        opencv::imgcodecs::IMREAD_UNCHANGED,
    )
    .expect("imread");
    assert_eq!(
        m.channels(),
        1,
        "label image {} is 8-bit grey",
        path.display()
    );
    m.data_bytes().expect("bytes").to_vec()
}

#[test]
fn label_images_agree_with_masks_and_name_each_part() {
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = SynthOptions {
        sleeves: Sleeves::Short,
        max_frames: Some(40),
        ..small(1.0)
    };
    let report =
        synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {}).expect("renders");
    let codes = report.label_codes;
    assert_eq!(
        [
            codes.background,
            codes.skin,
            codes.upper,
            codes.lower,
            codes.shoes,
            codes.hair
        ],
        [0, 1, 2, 3, 4, 5]
    );
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("synth.json")).expect("json"),
    )
    .expect("parses");
    assert_eq!(json["label_codes"]["shoes"], 4, "{json}");
    let truth = read_truth(dir.path());
    for line in &truth {
        let mask = mask_bytes(dir.path(), line.frame);
        let labels = read_labels(dir.path(), line.frame);
        assert_eq!(labels.len(), mask.len());
        for (p, (&l, &m)) in labels.iter().zip(&mask).enumerate() {
            assert!(l <= codes.hair, "frame {} pixel {p}: label {l}", line.frame);
            assert_eq!(
                l != 0,
                m == 255,
                "frame {} pixel {p}: label {l}, mask {m}",
                line.frame
            );
        }
        if !line.present {
            continue;
        }
        // Every class is seen on a standing subject with bare forearms.
        for code in 1..=codes.hair {
            let n = labels.iter().filter(|&&l| l == code).count();
            assert!(n > 20, "frame {}: class {code} has {n} px", line.frame);
        }
        // The joints sit on the parts they belong to.
        let at = |name: &str| {
            let [x, y] = xy(&line.points[name]);
            labels[y as usize * 320 + x as usize]
        };
        assert_eq!(at("Chest"), codes.upper, "frame {}", line.frame);
        assert_eq!(at("LeftLowerLeg"), codes.lower, "frame {}", line.frame);
        assert_eq!(at("Head"), codes.skin, "frame {}", line.frame);
    }
}

/// The 3D truth of joint `j` (camera frame, cm).
fn p3(line: &TruthLine, j: Joint) -> [f64; 3] {
    let a = line.points_3d_cm[j.name()].as_array().expect("xyz");
    [0, 1, 2].map(|i| a[i].as_f64().expect("number"))
}

/// Angle of the upper arm's image direction (shoulder to elbow) below the
/// image horizontal, degrees (negative: above).
fn upper_arm_below_horizontal_deg(line: &TruthLine, shoulder: Joint, elbow: Joint) -> f64 {
    let [su, sv] = xy(&line.points[shoulder.name()]);
    let [eu, ev] = xy(&line.points[elbow.name()]);
    (ev - sv).atan2((eu - su).abs()).to_degrees()
}

fn render_demo(opts: &SynthOptions) -> (tempfile::TempDir, SynthReport) {
    let dir = tempfile::tempdir().expect("tempdir");
    let report =
        synthesize_bvh(&demo_motion(), "demo", dir.path(), opts, &mut |_, _| {}).expect("renders");
    (dir, report)
}

/// Blend frames move no joint more than this many pixels per frame at
/// 320x240 (the 0.5 s blend of a T-pose into the demo's arms-down first
/// frame moves the hands about 6 px per frame).
const MAX_BLEND_STEP_PX: f64 = 15.0;

#[test]
fn start_poses_are_held_with_their_arm_angles_then_blend_into_the_clip() {
    let plain_opts = SynthOptions {
        shadow: false,
        ..small(0.5)
    };
    let (plain_dir, plain) = render_demo(&plain_opts);
    let plain_truth = read_truth(plain_dir.path());
    // (pose, lowest and highest accepted angle below horizontal).
    for (pose, lo, hi) in [
        (StartPose::T, -10.0, 10.0),
        (StartPose::A, 35.0, 55.0),
        (StartPose::Down, 70.0, 90.0),
    ] {
        let opts = SynthOptions {
            start_pose: Some(pose),
            ..plain_opts.clone()
        };
        let (dir, report) = render_demo(&opts);
        let truth = check_recording(dir.path(), &report);
        let blend_frames = (start::TRANSITION_S * opts.fps).round() as u64;
        assert_eq!(
            (
                report.init_frame,
                report.motion_start_frame,
                report.clip_start_frame
            ),
            (15, 45, 45 + blend_frames),
            "{pose:?}"
        );
        assert_eq!(report.frames, plain.frames + blend_frames, "{pose:?}");
        let held = &truth[report.init_frame as usize..report.motion_start_frame as usize];
        for line in held {
            assert_eq!(line.points, held[0].points, "{pose:?} frame {}", line.frame);
            assert_eq!(line.points_3d_cm, held[0].points_3d_cm, "{pose:?}");
            assert_eq!(line.start_pose_weight, Some(1.0), "{pose:?}");
        }
        for (shoulder, elbow) in [
            (Joint::LeftUpperArm, Joint::LeftLowerArm),
            (Joint::RightUpperArm, Joint::RightLowerArm),
        ] {
            let below = upper_arm_below_horizontal_deg(&held[0], shoulder, elbow);
            eprintln!(
                "{pose:?} {}: {below:.1} deg below horizontal",
                shoulder.name()
            );
            assert!(
                (lo..=hi).contains(&below),
                "{pose:?} {}: {below}",
                shoulder.name()
            );
        }
        // Upright, legs straight: the hips above the knees above the ankles
        // on one image column each (within 3 px).
        for leg in [
            [Joint::LeftUpperLeg, Joint::LeftLowerLeg, Joint::LeftFoot],
            [Joint::RightUpperLeg, Joint::RightLowerLeg, Joint::RightFoot],
        ] {
            let [h, k, a] = leg.map(|j| xy(&held[0].points[j.name()]));
            assert!(
                (h[0] - a[0]).abs() < 3.0 && (k[0] - a[0]).abs() < 3.0,
                "{pose:?}"
            );
            assert!(h[1] < k[1] && k[1] < a[1], "{pose:?}");
        }
        // The blend is smooth and ends exactly at the clip, which then plays
        // as without a start pose.
        for w in truth[report.motion_start_frame as usize - 1..=report.clip_start_frame as usize]
            .windows(2)
        {
            for j in Joint::ALL {
                let ([u0, v0], [u1, v1]) = (xy(&w[0].points[j.name()]), xy(&w[1].points[j.name()]));
                let step = (u1 - u0).hypot(v1 - v0);
                assert!(
                    step < MAX_BLEND_STEP_PX,
                    "{pose:?} frame {}: {} moves {step:.1} px",
                    w[1].frame,
                    j.name()
                );
            }
        }
        for (k, line) in truth[report.clip_start_frame as usize..].iter().enumerate() {
            let same = &plain_truth[plain.motion_start_frame as usize + k];
            assert_eq!(line.points, same.points, "{pose:?} clip frame {k}");
            assert_eq!(line.start_pose_weight, Some(0.0));
        }
        let iou = video_mask_iou(dir.path(), &report);
        eprintln!("{pose:?} IoU {iou:.3}");
        assert!(iou > MIN_IOU, "{pose:?} IoU {iou}");
    }
}

#[test]
fn without_a_start_pose_the_clip_s_first_frame_is_held_as_before() {
    let (dir, report) = render_demo(&SynthOptions {
        shadow: false,
        ..small(0.5)
    });
    assert_eq!(report.start_pose, None);
    assert_eq!(report.clip_start_frame, report.motion_start_frame);
    let text = std::fs::read_to_string(dir.path().join("truth.jsonl")).expect("truth");
    assert!(
        !text.contains("start_pose_weight"),
        "new field in the old truth"
    );
    let truth = read_truth(dir.path());
    let first = &truth[report.motion_start_frame as usize];
    assert_eq!(first.source_frame, 0.0);
    for line in &truth[..report.motion_start_frame as usize] {
        assert_eq!(line.points, first.points, "frame {}", line.frame);
        assert_eq!(line.source_frame, 0.0);
    }
}

#[test]
fn subject_x_moves_the_subject_off_the_optical_axis() {
    const X_CM: f64 = 60.0;
    let (dir, report) = render_demo(&SynthOptions {
        shadow: false,
        start_pose: Some(StartPose::Down),
        subject_x_cm: X_CM as f32,
        ..small(0.3)
    });
    let truth = read_truth(dir.path());
    let init = &truth[report.init_frame as usize];
    // The camera sits on the room's centre line, unturned: the hips' camera
    // x is the offset.
    let hips = p3(init, Joint::Hips);
    assert!((hips[0] - X_CM).abs() < 1e-3, "{hips:?}");
    // The drawn person's centre column is right of the image centre by the
    // pinhole offset.
    let mask = mask_bytes(dir.path(), report.init_frame);
    let w = report.width as usize;
    let (sum, n) = mask
        .iter()
        .enumerate()
        .filter(|(_, &m)| m == 255)
        .fold((0.0, 0.0), |(s, n), (i, _)| {
            (s + (i % w) as f64 + 0.5, n + 1.0)
        });
    let expected =
        report.camera.principal_point_px[0] as f64 + report.camera.focal_px as f64 * X_CM / hips[2];
    assert!(
        ((sum / n) - expected).abs() < 4.0,
        "{} vs {expected}",
        sum / n
    );
    // Other joints in the mask, init.json, and so on, hold as centred.
    let video_iou = video_mask_iou(dir.path(), &report);
    assert!(video_iou > MIN_IOU, "{video_iou}");
}

#[test]
fn a_crouching_start_bends_the_knees_and_lowers_the_hips() {
    let base = SynthOptions {
        shadow: false,
        ..small(0.3)
    };
    let held = |pose| {
        let (dir, report) = render_demo(&SynthOptions {
            start_pose: Some(pose),
            ..base.clone()
        });
        read_truth(dir.path())[report.init_frame as usize].clone()
    };
    let (down, crouch) = (held(StartPose::Down), held(StartPose::Crouch));
    // Camera y is down: lower hips have a larger y.
    let drop = p3(&crouch, Joint::Hips)[1] - p3(&down, Joint::Hips)[1];
    assert!(drop > 0.1 * SUBJECT_HEIGHT_CM, "hips drop {drop} cm");
    let angle = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        let u = [0, 1, 2].map(|i| a[i] - b[i]);
        let v = [0, 1, 2].map(|i| c[i] - b[i]);
        let dot: f64 = (0..3).map(|i| u[i] * v[i]).sum();
        let n = |x: [f64; 3]| x.iter().map(|e| e * e).sum::<f64>().sqrt();
        (dot / (n(u) * n(v))).acos().to_degrees()
    };
    let knee = |l: &TruthLine| {
        angle(
            p3(l, Joint::LeftUpperLeg),
            p3(l, Joint::LeftLowerLeg),
            p3(l, Joint::LeftFoot),
        )
    };
    assert!(knee(&down) > 175.0, "{}", knee(&down));
    assert!(knee(&crouch) < 120.0, "{}", knee(&crouch));
}

#[test]
fn leave_and_return_empties_the_frame_for_two_seconds_then_holds_the_start_pose_again() {
    let opts = SynthOptions {
        shadow: false,
        start_pose: Some(StartPose::A),
        leave_and_return: true,
        ..small(0.3)
    };
    let (dir, report) = render_demo(&opts);
    let l = report.leave_and_return.expect("leave report");
    let truth = read_truth(dir.path());
    assert_eq!(truth.len() as u64, report.frames);
    let absent = l.absent_from_frame..l.back_from_frame;
    assert!(
        absent.end - absent.start >= (leave::ABSENT_S * opts.fps).round() as u64,
        "{absent:?}"
    );
    assert!(report.clip_start_frame < l.absent_from_frame);
    assert!(l.back_from_frame < l.hold_again_from_frame && l.hold_again_from_frame < report.frames);
    let first_hold = &truth[report.init_frame as usize];
    for line in &truth {
        let expected = line.frame >= report.init_frame && !absent.contains(&line.frame);
        assert_eq!(line.present, expected, "frame {}", line.frame);
        let mask = mask_bytes(dir.path(), line.frame);
        let area = mask.iter().filter(|&&m| m == 255).count();
        if !line.present {
            assert_eq!(area, 0, "frame {}: drawn while absent", line.frame);
        }
        for j in Joint::ALL {
            let [u, v] = xy(&line.points[j.name()]);
            let inside =
                u >= 0.0 && v >= 0.0 && u < report.width as f64 && v < report.height as f64;
            if line.present && inside {
                let i = v as usize * report.width as usize + u as usize;
                assert_eq!(
                    mask[i],
                    255,
                    "frame {}: {} outside the mask",
                    line.frame,
                    j.name()
                );
            }
        }
        if line.frame >= l.hold_again_from_frame {
            // Holding the start pose again, where it stood at first.
            assert_eq!(line.points, first_hold.points, "frame {}", line.frame);
            assert_eq!(line.start_pose_weight, Some(1.0));
            assert!(area > 500, "frame {}: area {area}", line.frame);
        }
    }
    // Just before leaving the frame, every joint is out of the image.
    let gone = &truth[l.absent_from_frame as usize];
    assert!(Joint::ALL
        .iter()
        .all(|j| xy(&gone.points[j.name()])[0] > report.width as f64));
    let init = InitPoints::read_file(&dir.path().join("init.json")).expect("init.json");
    assert_eq!(init.frame, report.init_frame);
    let iou = video_mask_iou(dir.path(), &report);
    assert!(iou > MIN_IOU, "{iou}");
}

#[test]
fn a_second_person_is_drawn_but_kept_out_of_the_masks_labels_and_truth() {
    let base = SynthOptions {
        start_pose: Some(StartPose::Down),
        ..small(0.3)
    };
    let (alone_dir, alone) = render_demo(&base);
    let (dir, report) = render_demo(&SynthOptions {
        second_person: true,
        ..base.clone()
    });
    assert_eq!(report.frames, alone.frames);
    assert_eq!(read_truth(dir.path()), read_truth(alone_dir.path()));
    for frame in [0, report.init_frame, report.frames - 1] {
        assert_eq!(
            mask_bytes(dir.path(), frame),
            mask_bytes(alone_dir.path(), frame),
            "frame {frame}"
        );
        assert_eq!(
            read_labels(dir.path(), frame),
            read_labels(alone_dir.path(), frame),
            "frame {frame}"
        );
    }
    // The bystander is in the video from the frame the subject appears at,
    // on the image's left (the subject is centred, x >= 0), and not before
    // (the empty room the background is learnt from).
    let (with, without) = (decode(dir.path()), decode(alone_dir.path()));
    let w = report.width as usize;
    let changed_columns = |frame: usize| -> Vec<usize> {
        (0..with[frame].len() / 3)
            .filter(|&p| {
                (0..3).any(|c| {
                    (with[frame][3 * p + c] as f32 - without[frame][3 * p + c] as f32).abs()
                        > DIFF_THRESHOLD
                })
            })
            .map(|p| p % w)
            .collect()
    };
    assert!(report.init_frame > 0);
    assert_eq!(changed_columns(0), Vec::<usize>::new(), "empty room");
    let changed = changed_columns(report.init_frame as usize);
    assert!(changed.len() > 500, "{} changed pixels", changed.len());
    assert!(
        changed.iter().all(|&x| x < w / 3),
        "bystander not at the left side"
    );
}

/// A 640×480 recording's mask of `frame`.
fn mask_640(dir: &Path, frame: u64) -> Vec<u8> {
    let path = dir.join(format!("masks/{frame:05}.png"));
    let m = opencv::imgcodecs::imread(
        path.to_str().expect("utf8"),
        opencv::imgcodecs::IMREAD_GRAYSCALE,
    )
    .expect("imread");
    assert_eq!((m.cols(), m.rows()), (640, 480), "mask {}", path.display());
    m.data_bytes().expect("bytes").to_vec()
}

/// The recording of the demo with `opts` at 640×480 (the face's marks are
/// a few pixels there), no noise or flicker, the first 70 frames (the
/// right arm rises from frame 45).
fn render_clean(opts: SynthOptions) -> (tempfile::TempDir, SynthReport) {
    render_demo(&SynthOptions {
        noise_sigma: 0.0,
        flicker: 0.0,
        max_frames: Some(70),
        duration_s: Some(2.0),
        ..opts
    })
}

/// Pixels (indices) whose colour differs by more than [`DIFF_THRESHOLD`]
/// in some channel between two decoded frames.
fn changed_pixels(a: &[u8], b: &[u8]) -> Vec<usize> {
    (0..a.len() / 3)
        .filter(|&p| {
            (0..3).any(|c| (a[3 * p + c] as f32 - b[3 * p + c] as f32).abs() > DIFF_THRESHOLD)
        })
        .collect()
}

#[test]
fn field_of_view_camera_height_and_tilt_place_the_camera_as_asked() {
    let (plain_dir, plain) = render_clean(SynthOptions::default());
    // 80° diagonal at 4:3: tan(half vertical) = tan 40° × 3/5.
    let (wide_dir, wide) = render_clean(SynthOptions {
        fov_deg: Some(80.0),
        ..SynthOptions::default()
    });
    let want_focal = 240.0 / (40f32.to_radians().tan() * 0.6);
    assert!(
        (wide.camera.focal_px - want_focal).abs() < 0.01 * want_focal,
        "{} against {want_focal}",
        wide.camera.focal_px
    );
    // The default is 59.7° diagonal: the same view when asked for.
    let (_, same) = render_clean(SynthOptions {
        fov_deg: Some(59.7),
        ..SynthOptions::default()
    });
    assert!((same.camera.focal_px - plain.camera.focal_px).abs() < 0.01 * plain.camera.focal_px);
    // A wider view draws the subject smaller, by the focal lengths' ratio.
    let height_px = |dir: &Path, frame: u64| {
        let line = &read_truth(dir)[frame as usize];
        xy(&line.tips["LeftToeTip"])[1] - xy(&line.tips["HeadTop"])[1]
    };
    let ratio =
        height_px(wide_dir.path(), wide.init_frame) / height_px(plain_dir.path(), plain.init_frame);
    let want = f64::from(wide.camera.focal_px / plain.camera.focal_px);
    assert!((ratio - want).abs() < 0.02, "{ratio} against {want}");

    // Camera at 150 cm, 10° down or up: the optical axis meets the
    // subject's plane 350 tan 10° below or above the camera, and looking
    // up puts the subject lower in the image.
    let tilted = |tilt: f32| {
        render_clean(SynthOptions {
            camera_height_cm: Some(150.0),
            tilt_deg: Some(tilt),
            ..SynthOptions::default()
        })
    };
    let ((down_dir, down), (up_dir, up)) = (tilted(10.0), tilted(-10.0));
    assert_eq!(down.camera.eye_in_room_cm, [0.0, 150.0, 350.0]);
    let drop = 350.0 * 10f32.to_radians().tan();
    assert!((down.camera.target_in_room_cm[1] - (150.0 - drop)).abs() < 0.1);
    assert!((up.camera.target_in_room_cm[1] - (150.0 + drop)).abs() < 0.1);
    let hips_v = |dir: &Path, frame: u64| xy(&read_truth(dir)[frame as usize].points["Hips"])[1];
    assert!(
        hips_v(up_dir.path(), up.init_frame) > hips_v(down_dir.path(), down.init_frame) + 50.0,
        "looking up should show the subject lower"
    );
}

#[test]
fn motion_blur_smears_moving_limbs_and_keeps_masks_and_truth() {
    let (sharp_dir, sharp) = render_clean(SynthOptions::default());
    let (blur_dir, blurred) = render_clean(SynthOptions {
        motion_blur: 0.8,
        ..SynthOptions::default()
    });
    assert_eq!(read_truth(blur_dir.path()), read_truth(sharp_dir.path()));
    let (a, b) = (decode(sharp_dir.path()), decode(blur_dir.path()));
    // Held still: the same picture.
    let held = blurred.init_frame + 10;
    assert!(changed_pixels(&a[held as usize], &b[held as usize]).is_empty());
    // Moving: the arm leaves a trail outside its silhouette at the frame's
    // time, and the mask is that silhouette, unblurred.
    let mut trail = 0;
    for frame in blurred.motion_start_frame + 5..sharp.frames {
        let mask = mask_640(blur_dir.path(), frame);
        assert_eq!(mask, mask_640(sharp_dir.path(), frame), "frame {frame}");
        trail += changed_pixels(&a[frame as usize], &b[frame as usize])
            .iter()
            .filter(|&&p| mask[p] == 0)
            .count();
    }
    assert!(trail > 200, "{trail} trail pixels");
}

#[test]
fn crf_encodes_with_ffmpeg_and_a_higher_crf_makes_a_smaller_file() {
    let (fine_dir, fine) = render_clean(SynthOptions {
        crf: Some(18),
        ..SynthOptions::default()
    });
    let (coarse_dir, coarse) = render_clean(SynthOptions {
        crf: Some(40),
        ..SynthOptions::default()
    });
    assert!(fine.codec.contains("crf 18"), "{}", fine.codec);
    let size = |dir: &Path| {
        std::fs::metadata(dir.join("video.mp4"))
            .expect("video")
            .len()
    };
    assert!(
        size(coarse_dir.path()) * 2 < size(fine_dir.path()),
        "crf 40 {} bytes, crf 18 {}",
        size(coarse_dir.path()),
        size(fine_dir.path())
    );
    // Every frame decodes, and crf 18 is close to the drawn picture (the
    // OpenCV-written default), crf 40 farther.
    let (plain_dir, _) = render_clean(SynthOptions::default());
    let plain = decode(plain_dir.path());
    let (f, c) = (decode(fine_dir.path()), decode(coarse_dir.path()));
    assert_eq!(f.len() as u64, fine.frames);
    assert_eq!(c.len() as u64, coarse.frames);
    let mean_abs = |x: &[u8], y: &[u8]| {
        x.iter()
            .zip(y)
            .map(|(&p, &q)| (p as f64 - q as f64).abs())
            .sum::<f64>()
            / x.len() as f64
    };
    let frame = fine.motion_start_frame as usize + 10;
    assert!(mean_abs(&f[frame], &plain[frame]) < mean_abs(&c[frame], &plain[frame]));
}

#[test]
fn face_marks_and_textures_recolour_only_their_part_of_the_silhouette() {
    let (plain_dir, plain) = render_clean(SynthOptions::default());
    let frame = plain.init_frame + 5;
    let truth = &read_truth(plain_dir.path())[frame as usize];
    let at = |name: &str| {
        let [x, y] = xy(&truth.points[name]);
        glam::Vec2::new(x as f32, y as f32)
    };
    let body_px = (xy(&truth.tips["LeftToeTip"])[1] - xy(&truth.tips["HeadTop"])[1]) as f32;
    let plain_video = decode(plain_dir.path());
    let mask = mask_640(plain_dir.path(), frame);
    let labels = read_labels(plain_dir.path(), frame);
    let changes = |opts: SynthOptions| {
        let (dir, _) = render_clean(opts);
        assert_eq!(mask_640(dir.path(), frame), mask, "the silhouette stays");
        let video = decode(dir.path());
        let changed = changed_pixels(&video[frame as usize], &plain_video[frame as usize]);
        (changed, read_labels(dir.path(), frame))
    };
    let pixel = |p: usize| glam::Vec2::new((p % 640) as f32 + 0.5, (p / 640) as f32 + 0.5);

    // Eyes and mouth: dark marks within the head, eyes labelled as no
    // modelled class, the rest of the labels unchanged.
    let (face, face_labels) = changes(SynthOptions {
        face: true,
        ..SynthOptions::default()
    });
    assert!(face.len() > 15, "{} face pixels", face.len());
    assert!(face
        .iter()
        .all(|&p| pixel(p).distance(at("Head")) < 0.07 * body_px));
    let relabelled: Vec<usize> = (0..labels.len())
        .filter(|&p| labels[p] != face_labels[p])
        .collect();
    assert!(!relabelled.is_empty());
    assert!(relabelled
        .iter()
        .all(|&p| face_labels[p] == 5 && pixel(p).distance(at("Head")) < 0.07 * body_px));

    // Stripes: on the upper garment only, a large share of it, labels kept.
    let (stripes, stripe_labels) = changes(SynthOptions {
        texture: mocapd::synth::Texture::Stripes,
        ..SynthOptions::default()
    });
    assert_eq!(stripe_labels, labels);
    // The optics' blur carries a stripe's edge a pixel past the garment.
    let on_upper = |changed: &[usize]| {
        changed.iter().filter(|&&p| labels[p] == 2).count() as f32 / changed.len() as f32
    };
    let upper = labels.iter().filter(|&&l| l == 2).count();
    assert!(on_upper(&stripes) > 0.95, "{}", on_upper(&stripes));
    let share = stripes.len() as f32 / upper as f32;
    assert!(share > 0.3 && share < 0.7, "{share}");

    // A logo: a square on the chest.
    let (logo, logo_labels) = changes(SynthOptions {
        texture: mocapd::synth::Texture::Logo,
        ..SynthOptions::default()
    });
    assert_eq!(logo_labels, labels);
    assert!(logo.len() > 40, "{} logo pixels", logo.len());
    let chest_top = at("Chest").lerp(at("Neck"), 0.5);
    assert!(on_upper(&logo) > 0.95, "{}", on_upper(&logo));
    assert!(logo
        .iter()
        .all(|&p| pixel(p).distance(chest_top) < 0.08 * body_px));
}

#[test]
fn new_scene_options_out_of_range_name_their_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (opts, key) in [
        (
            SynthOptions {
                fov_deg: Some(150.0),
                ..small(0.5)
            },
            "fov_deg",
        ),
        (
            SynthOptions {
                tilt_deg: Some(-60.0),
                ..small(0.5)
            },
            "tilt_deg",
        ),
        (
            SynthOptions {
                camera_height_cm: Some(f32::NAN),
                ..small(0.5)
            },
            "camera_height_cm",
        ),
        (
            SynthOptions {
                motion_blur: 1.5,
                ..small(0.5)
            },
            "motion_blur",
        ),
        (
            SynthOptions {
                crf: Some(60),
                ..small(0.5)
            },
            "crf",
        ),
    ] {
        let err = synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {})
            .expect_err(key);
        assert!(err.to_string().contains(key), "{err}");
    }
}
