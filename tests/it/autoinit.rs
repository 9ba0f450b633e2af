//! Integration tests: autoinit (automatic initial points) on synthetic
//! recordings, compared with their true init.json.
//!
//! Tuning set (thresholds and fractions were chosen on these only): four
//! bandai clips. Report set: accad, cmu-daz (T-poses) and cmu clips.

use std::path::Path;

use glam::Vec2;
use mocapd::autoinit::{place, AutoInitConfig, Refusal, StartPose};
use mocapd::eval::track2d::{read_truth, read_video, truth_points};
use mocapd::segment::{SegmentConfig, Segmenter};
use mocapd::skeleton::{InitPoints, Joint, ANKLE_HEIGHT_PER_STATURE, JOINT_COUNT};

use crate::util;

/// The tuning clips.
const TUNING: [&str; 4] = [
    "bandai/dataset-1_bye_normal_001.bvh",
    "bandai/dataset-1_byebye_normal_001.bvh",
    "bandai/dataset-1_walk_normal_001.bvh",
    "bandai/dataset-2_wave-both-hands_normal_012.bvh",
];

/// The report clips (other performers and skeletons).
const REPORT: [&str; 12] = [
    "accad/Male1_A1_Stand.bvh",
    "accad/Male1_A2_Sway.bvh",
    "accad/Male1_A3_SwingArms.bvh",
    "accad/Male1_B3_Walk.bvh",
    "cmu-daz/10_01.bvh",
    "cmu-daz/12_01.bvh",
    "cmu-daz/14_04.bvh",
    "cmu-daz/14_07.bvh",
    "cmu-daz/14_12.bvh",
    "cmu-daz/14_17.bvh",
    "cmu/02_01_leeds.bvh",
    "cmu/131_03_3dsmax.bvh",
];

/// The outcome on one recording.
#[derive(Debug)]
struct Outcome {
    result: Result<(StartPose, [f32; JOINT_COUNT]), Refusal>,
    place_ms: f64,
}

/// A recording rendered for the placement, segmented at its init frame.
struct Rendered {
    _dir: tempfile::TempDir,
    out: std::path::PathBuf,
    init: InitPoints,
    frame: mocapd::image::ImageBgr8,
    seg: mocapd::segment::Segmentation,
}

/// Renders `clip` with `synth`, the options `base` and then `extra`, into a
/// temporary folder: the folder, the recording's path, its init.json and
/// its decoded frames.
fn render_frames(
    clip: &Path,
    base: &[&str],
    extra: &[&str],
) -> (
    tempfile::TempDir,
    std::path::PathBuf,
    InitPoints,
    Vec<mocapd::image::ImageBgr8>,
) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("rec");
    let clip_s = clip.to_string_lossy().into_owned();
    let out_s = out.to_string_lossy().into_owned();
    let mut args = vec!["synth", &clip_s, "--out", &out_s, "-q"];
    args.extend_from_slice(base);
    args.extend_from_slice(extra);
    let o = util::mocapd(&args);
    assert!(
        o.status.success(),
        "synth {clip_s}: {}",
        util::stderr_of(&o)
    );
    let init = InitPoints::read_file(&out.join("init.json")).expect("init.json");
    let frames = read_video(&out.join("video.mp4")).expect("video");
    (dir, out, init, frames)
}

/// Renders `clip` (a few frames) with `extra` options into a temporary
/// folder, learns the background on the frames before its init frame and
/// segments that frame.
fn render_and_segment(clip: &Path, extra: &[&str]) -> Rendered {
    let (dir, out, init, mut frames) = render_frames(clip, &["--max-frames", "17"], extra);
    let f = init.frame as usize;
    let mut segmenter = Segmenter::new(&SegmentConfig::default());
    for fr in &frames[..f] {
        segmenter.learn_background(fr).expect("learn");
    }
    let seg = segmenter.process(&frames[f]).expect("process");
    Rendered {
        _dir: dir,
        out,
        init,
        frame: frames.swap_remove(f),
        seg,
    }
}

/// [`render_and_segment`], then `place` at the init frame: per-joint
/// errors in % of the true body height.
fn run_clip(clip: &Path, extra: &[&str]) -> Outcome {
    let r = render_and_segment(clip, extra);
    let init = &r.init;
    let truth = read_truth(&r.out.join("truth.jsonl")).expect("truth");
    let line = truth.iter().find(|l| l.frame == init.frame).expect("line");
    let pts = truth_points(line).expect("points");
    let tip = line
        .tips
        .get("HeadTop")
        .and_then(|v| v.as_array())
        .expect("HeadTop");
    let head_top = Vec2::new(
        tip[0].as_f64().expect("x") as f32,
        tip[1].as_f64().expect("y") as f32,
    );
    let ankles = pts[Joint::LeftFoot.index()].lerp(pts[Joint::RightFoot.index()], 0.5);
    let height = head_top.distance(ankles) / (1.0 - ANKLE_HEIGHT_PER_STATURE);
    let t0 = std::time::Instant::now();
    let placed = place(&r.seg, &r.frame, &AutoInitConfig::default());
    let place_ms = t0.elapsed().as_secs_f64() * 1000.0;
    let result = placed.map(|a| {
        let mut e = [0.0f32; JOINT_COUNT];
        for j in Joint::ALL {
            e[j.index()] =
                100.0 * a.points[j.index()].distance(init.points_in_image[j.index()]) / height;
        }
        (a.pose, e)
    });
    Outcome { result, place_ms }
}

fn summary(name: &str, o: &Outcome) -> String {
    match &o.result {
        Ok((pose, e)) => {
            let mean = e.iter().sum::<f32>() / JOINT_COUNT as f32;
            let (worst, max) = Joint::ALL
                .iter()
                .map(|j| (j.name(), e[j.index()]))
                .fold(("", 0.0f32), |a, b| if b.1 > a.1 { b } else { a });
            format!(
                "{name:<48} {pose:?}  mean {mean:5.2} %  max {max:5.2} % ({worst})  place {:.2} ms",
                o.place_ms
            )
        }
        Err(r) => format!("{name:<48} REFUSED: {r}"),
    }
}

/// One tuning clip, default render: arms down recognised, mean ≤ 3 %, no
/// joint worse than 6 %.
#[test]
fn places_an_arms_down_start_within_the_targets() {
    let Some(clip) = util::shared_clip(TUNING[0]) else {
        return;
    };
    let o = run_clip(&clip, &[]);
    eprintln!("{}", summary(TUNING[0], &o));
    let (pose, e) = o.result.expect("placed");
    assert_eq!(pose, StartPose::Down);
    let mean = e.iter().sum::<f32>() / JOINT_COUNT as f32;
    assert!(mean <= 3.0, "mean {mean:.2} %");
    assert!(e.iter().all(|&v| v <= 6.0), "{e:?}");
}

/// One report clip starting in a T-pose (cmu-daz).
#[test]
fn places_a_t_pose_start() {
    let Some(clip) = util::shared_clip(REPORT[5]) else {
        return;
    };
    let o = run_clip(&clip, &[]);
    eprintln!("{}", summary(REPORT[5], &o));
    let (pose, e) = o.result.expect("placed");
    assert_eq!(pose, StartPose::T);
    assert!(e.iter().all(|&v| v <= 6.0), "{e:?}");
}

/// The table over both sets and a few statures, distances and backgrounds:
/// `cargo test --release --test it autoinit::table -- --ignored --nocapture`.
#[test]
#[ignore]
fn table() {
    let variants: [&[&str]; 3] = [
        &[],
        &[
            "--height-cm",
            "155",
            "--camera-distance-cm",
            "300",
            "--background",
            "wood",
        ],
        &[
            "--height-cm",
            "190",
            "--camera-distance-cm",
            "420",
            "--background",
            "cluttered",
        ],
    ];
    for (set, clips) in [("tuning", &TUNING[..]), ("report", &REPORT[..])] {
        println!("== {set} set");
        let mut per_joint = [0.0f32; JOINT_COUNT];
        let mut worst = [0.0f32; JOINT_COUNT];
        let (mut n, mut refused) = (0usize, 0usize);
        for c in clips {
            let Some(clip) = util::shared_clip(c) else {
                return;
            };
            for v in variants {
                let o = run_clip(&clip, v);
                println!("{}  {}", summary(c, &o), v.join(" "));
                match &o.result {
                    Ok((_, e)) => {
                        n += 1;
                        for j in 0..JOINT_COUNT {
                            per_joint[j] += e[j];
                            worst[j] = worst[j].max(e[j]);
                        }
                    }
                    Err(_) => refused += 1,
                }
            }
        }
        println!("{set}: placed {n}, refused {refused}");
        for j in Joint::ALL {
            println!(
                "{:>14} mean {:5.2} %  max {:5.2} %",
                j.name(),
                per_joint[j.index()] / n.max(1) as f32,
                worst[j.index()]
            );
        }
        let all = per_joint.iter().sum::<f32>() / (n.max(1) * JOINT_COUNT) as f32;
        println!("{:>14} mean {all:5.2} %", "all");
    }
}

/// Signed mean offsets (placed − true, % of height) per joint on the
/// tuning set, for choosing the fractions:
/// `cargo test --release --test it autoinit::offsets -- --ignored --nocapture`.
#[test]
#[ignore]
fn offsets() {
    // MOCAPD_AUTOINIT_CLIP / MOCAPD_AUTOINIT_ARGS: one clip and its synth
    // options instead of the tuning set.
    let one = std::env::var("MOCAPD_AUTOINIT_CLIP").ok();
    let extra = std::env::var("MOCAPD_AUTOINIT_ARGS").unwrap_or_default();
    let extra: Vec<&str> = extra.split_whitespace().collect();
    let clips: Vec<&str> = one.as_deref().map_or(TUNING.to_vec(), |c| vec![c]);
    for c in clips {
        let Some(clip) = util::shared_clip(c) else {
            return;
        };
        let full = run_clip(&clip, &extra);
        println!("{}", summary(c, &full));
        let o = run_clip_signed(&clip, &extra);
        println!("{c}");
        for (j, d) in o {
            println!("{j:>14} {:6.2} {:6.2}", d.x, d.y);
        }
    }
}

fn run_clip_signed(clip: &Path, extra: &[&str]) -> Vec<(&'static str, Vec2)> {
    let r = render_and_segment(clip, extra);
    let (init, s) = (&r.init, &r.seg);
    let h = s.body_height_px;
    match place(s, &r.frame, &AutoInitConfig::default()) {
        Ok(a) => Joint::ALL
            .iter()
            .map(|j| {
                (
                    j.name(),
                    100.0 * (a.points[j.index()] - init.points_in_image[j.index()]) / h,
                )
            })
            .collect(),
        Err(r) => {
            println!("refused: {r}");
            Vec::new()
        }
    }
}

/// The largest foreground region beside the silhouette in each frame from
/// the init frame on (the segmentation as automatic initialisation sees it:
/// no initial frame set), as shares of the silhouette: `[area, height]`
/// per frame (zeros when there is none; `None` when no silhouette).
fn other_region_shares(clip: &Path, extra: &[&str]) -> Vec<Option<[f32; 2]>> {
    let (_dir, _out, init, frames) =
        render_frames(clip, &["--background-s", "1", "--max-frames", "90"], extra);
    let f = init.frame as usize;
    let mut segmenter = Segmenter::new(&SegmentConfig::default());
    for fr in &frames[..f] {
        segmenter.learn_background(fr).expect("learn");
    }
    frames[f..]
        .iter()
        .map(|fr| {
            let seg = segmenter.process(fr).expect("process");
            let ys = seg.contour_in_image.iter().map(|p| p.y);
            let (top, bottom) = ys.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), y| {
                (a.min(y), b.max(y))
            });
            if seg.area_px == 0 || bottom < top {
                return None;
            }
            let height_px = bottom - top + 1.0;
            Some(seg.other_regions.first().map_or([0.0; 2], |r| {
                [
                    (r.area_px / seg.area_px as f64) as f32,
                    (r.bbox_in_image[3] - r.bbox_in_image[1]) as f32 / height_px,
                ]
            }))
        })
        .collect()
}

/// The other foreground regions on single-subject renders of the tuning
/// set (which must not count as a second person) and with a second
/// person (`--second-person`, which must), for choosing the thresholds:
/// `cargo test --release --test it autoinit::other_regions -- --ignored --nocapture`
/// (`MOCAPD_OTHER_REGIONS_SET=report`: the report set instead, to check
/// them).
#[test]
#[ignore]
fn other_regions() {
    let clips: &[&str] = match std::env::var("MOCAPD_OTHER_REGIONS_SET").as_deref() {
        Ok("report") => &REPORT,
        _ => &TUNING,
    };
    let alone: [&[&str]; 8] = [
        &[],
        &["--start-pose", "t"],
        &["--start-pose", "a", "--sleeves", "short"],
        &["--start-pose", "down", "--sleeves", "none"],
        &["--start-pose", "down", "--background", "wood"],
        &["--start-pose", "t", "--background", "cluttered"],
        &[
            "--start-pose",
            "a",
            "--subject-x-cm",
            "60",
            "--texture",
            "stripes",
        ],
        &[
            "--height-cm",
            "190",
            "--camera-distance-cm",
            "250",
            "--start-pose",
            "t",
        ],
    ];
    let two: [&[&str]; 4] = [
        &["--second-person", "--start-pose", "t"],
        &[
            "--second-person",
            "--start-pose",
            "a",
            "--background",
            "wood",
        ],
        &[
            "--second-person",
            "--start-pose",
            "down",
            "--subject-x-cm",
            "40",
        ],
        &[
            "--second-person",
            "--start-pose",
            "t",
            "--background",
            "cluttered",
            "--camera-distance-cm",
            "450",
        ],
    ];
    let mut worst_alone = [0.0f32; 2];
    let mut least_two = [f32::INFINITY; 2];
    for &c in clips {
        let Some(clip) = util::shared_clip(c) else {
            return;
        };
        for v in alone {
            let shares = other_region_shares(&clip, v);
            let max = shares
                .iter()
                .flatten()
                .fold([0.0f32; 2], |m, s| [m[0].max(s[0]), m[1].max(s[1])]);
            println!(
                "alone {c} {}: largest other region {:.3} of the area, {:.3} of the height",
                v.join(" "),
                max[0],
                max[1]
            );
            worst_alone = [worst_alone[0].max(max[0]), worst_alone[1].max(max[1])];
        }
        for v in two {
            let shares = other_region_shares(&clip, v);
            let min = shares
                .iter()
                .flatten()
                .fold([f32::INFINITY; 2], |m, s| [m[0].min(s[0]), m[1].min(s[1])]);
            println!(
                "two   {c} {}: the bystander at least {:.3} of the area, {:.3} of the height",
                v.join(" "),
                min[0],
                min[1]
            );
            least_two = [least_two[0].min(min[0]), least_two[1].min(min[1])];
        }
    }
    println!(
        "alone: at most {:.3} of the area, {:.3} of the height; two people: at least {:.3}, {:.3}",
        worst_alone[0], worst_alone[1], least_two[0], least_two[1]
    );
}
