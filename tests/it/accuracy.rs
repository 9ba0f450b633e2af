//! End-to-end accuracy: real mocap clips rendered by `mocapd synth`,
//! converted by `mocapd convert`, compared with the renderer's truth —
//! the 2D track in % of body height, the take's 3D joints as MPJPE (cm,
//! root-relative, one similarity alignment for the whole take), each beside
//! the same take solved with depth 0 and with every limb toward the camera.
//!
//! `accuracy::quick` runs in the suite; `accuracy::table` (ignored) prints
//! the table in MEASUREMENTS.md (beside this file):
//! `cargo test --release --test it accuracy::table -- --ignored --nocapture`.

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};
use mocapd::bvh::Bvh;
use mocapd::eval::pose3d::mpjpe;
use mocapd::eval::track2d as eval;
use mocapd::skeleton::{Joint, JOINT_COUNT};
use mocapd::synth::TruthLine;

use crate::util::{mocapd, shared_clip, stderr_of};

/// Figures of one clip.
#[derive(Debug, Clone)]
struct ClipScore {
    name: String,
    frames: usize,
    track_pct: f32,
    within_5pct: f32,
    hold_pct: f32,
    mpjpe_cm: [f32; 3],
    /// The largest MPJPE (default depth rule) among the runs averaged.
    worst_mpjpe_cm: f32,
    per_joint_cm: [f32; JOINT_COUNT],
    /// Mean 2D error per joint, % of body height.
    per_joint_pct: [f32; JOINT_COUNT],
}

impl ClipScore {
    /// The mean of one clip's runs (its renders with several synth seeds).
    fn mean(runs: &[ClipScore]) -> ClipScore {
        let n = runs.len().max(1) as f32;
        let avg = |f: &dyn Fn(&ClipScore) -> f32| runs.iter().map(f).sum::<f32>() / n;
        ClipScore {
            name: runs[0].name.clone(),
            frames: runs[0].frames,
            track_pct: avg(&|r| r.track_pct),
            within_5pct: avg(&|r| r.within_5pct),
            hold_pct: avg(&|r| r.hold_pct),
            mpjpe_cm: std::array::from_fn(|k| avg(&|r| r.mpjpe_cm[k])),
            worst_mpjpe_cm: runs.iter().map(|r| r.worst_mpjpe_cm).fold(0.0, f32::max),
            per_joint_cm: std::array::from_fn(|j| avg(&|r| r.per_joint_cm[j])),
            per_joint_pct: std::array::from_fn(|j| avg(&|r| r.per_joint_pct[j])),
        }
    }
}

const SIGN_RULES: [&str; 3] = ["plausible", "zero", "toward_camera"];

fn render(clip: &Path, out: &Path, seconds: f64, background: &str) {
    render_seeded(clip, out, seconds, background, 1);
}

/// [`render`] with the synth's `--seed` (sensor noise, flicker).
fn render_seeded(clip: &Path, out: &Path, seconds: f64, background: &str, seed: u64) {
    let run = mocapd(&[
        "synth",
        clip.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--duration",
        &seconds.to_string(),
        "--background",
        background,
        "--seed",
        &seed.to_string(),
    ]);
    assert!(
        run.status.success(),
        "synth {}: {}",
        clip.display(),
        stderr_of(&run)
    );
}

/// Renders a built-in motion of `mocapd synth` (all of it) with the
/// synth's `--seed`.
fn render_builtin_seeded(name: &str, out: &Path, background: &str, seed: u64) {
    let run = mocapd(&[
        "synth",
        "--builtin",
        name,
        "--out",
        out.to_str().expect("utf-8"),
        "--background",
        background,
        "--seed",
        &seed.to_string(),
    ]);
    assert!(run.status.success(), "synth {name}: {}", stderr_of(&run));
}

/// The prefix of a table entry that names a built-in motion, not a clip.
const BUILTIN: &str = "builtin:";

fn convert(dir: &Path, rule: &str, tracker: &str) -> (PathBuf, PathBuf) {
    convert_with(dir, rule, tracker, "", "")
}

/// [`convert`] with more configuration (`extra`, TOML without a `[solve]`
/// table) and a `tag` that keeps its outputs apart.
fn convert_with(
    dir: &Path,
    rule: &str,
    tracker: &str,
    extra: &str,
    tag: &str,
) -> (PathBuf, PathBuf) {
    let config = dir.join(format!("{rule}{tag}.toml"));
    std::fs::write(
        &config,
        format!("[solve]\ndepth_sign = \"{rule}\"\n{extra}"),
    )
    .expect("config");
    let take = dir.join(format!("take-{rule}-{tracker}{tag}.bvh"));
    let track = dir.join(format!("track-{rule}-{tracker}{tag}.jsonl"));
    let run = mocapd(&[
        "convert",
        dir.join("video.mp4").to_str().expect("utf-8"),
        "--init",
        dir.join("init.json").to_str().expect("utf-8"),
        "--out",
        take.to_str().expect("utf-8"),
        "--track-out",
        track.to_str().expect("utf-8"),
        "--config",
        config.to_str().expect("utf-8"),
        "--tracker",
        tracker,
    ]);
    assert!(run.status.success(), "convert: {}", stderr_of(&run));
    (take, track)
}

fn point(map: &serde_json::Map<String, serde_json::Value>, name: &str) -> Vec<f32> {
    map[name]
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_f64().expect("number") as f32)
        .collect()
}

/// Joint `j`'s point (pixels) in a line of a `--track-out` file.
pub(crate) fn tracked_point(line: &serde_json::Value, j: Joint) -> Vec2 {
    let e = line["points"][j.name()].as_array().expect("point");
    Vec2::new(
        e[0].as_f64().expect("x") as f32,
        e[1].as_f64().expect("y") as f32,
    )
}

pub(crate) fn read_truth(dir: &Path) -> Vec<TruthLine> {
    eval::read_truth(&dir.join("truth.jsonl")).expect("truth")
}

/// The initial frame of a rendered recording and the body's height in it
/// (head top to the lower toe tip, pixels).
pub(crate) fn initial_frame_and_height(dir: &Path, truth: &[TruthLine]) -> (usize, f32) {
    let init_frame = serde_json::from_str::<serde_json::Value>(
        &std::fs::read_to_string(dir.join("init.json")).expect("init"),
    )
    .expect("json")["frame"]
        .as_u64()
        .expect("frame") as usize;
    let init_line = &truth[init_frame];
    let head_top = point(&init_line.tips, "HeadTop");
    let toes = [
        point(&init_line.tips, "LeftToeTip"),
        point(&init_line.tips, "RightToeTip"),
    ];
    (init_frame, toes[0][1].max(toes[1][1]) - head_top[1])
}

/// Mean 2D error (% of body height) of the joints of a `--track-out` file.
fn mean_track_pct(truth: &[TruthLine], track: &Path, body_height_px: f32) -> f32 {
    let text = std::fs::read_to_string(track).expect("track");
    let (mut sum, mut n) = (0.0f64, 0usize);
    for l in text.lines() {
        let v: serde_json::Value = serde_json::from_str(l).expect("track line");
        let frame = v["frame"].as_u64().expect("frame") as usize;
        let true_2d = eval::truth_points(&truth[frame]).expect("true points");
        for j in Joint::ALL {
            sum += f64::from(tracked_point(&v, j).distance(true_2d[j.index()]) / body_height_px);
            n += 1;
        }
    }
    (100.0 * sum / n.max(1) as f64) as f32
}

/// MPJPE of the take at `take` against the truth of the frames from the
/// initial frame on.
pub(crate) fn take_mpjpe(
    truth: &[TruthLine],
    init_frame: usize,
    take: &Path,
) -> mocapd::eval::pose3d::Mpjpe {
    let take = Bvh::read_file(take).expect("take parses");
    let index: Vec<usize> = Joint::ALL
        .iter()
        .map(|j| take.joint_index(j.name()).expect("joint"))
        .collect();
    let mut truth_3d = Vec::new();
    let mut take_3d = Vec::new();
    for f in 0..take.frame_count() {
        let line = &truth[init_frame + f];
        let world = take.world_positions(f);
        let mut t = [Vec3::ZERO; JOINT_COUNT];
        let mut e = [Vec3::ZERO; JOINT_COUNT];
        for j in Joint::ALL {
            let p = point(&line.points_3d_cm, j.name());
            // Camera frame (x right, y down, z forward) → BVH world
            // (X the subject's left = image right, Y up, Z toward the camera).
            t[j.index()] = Vec3::new(p[0], -p[1], -p[2]);
            e[j.index()] = world[index[j.index()]];
        }
        truth_3d.push(t);
        take_3d.push(e);
    }
    mpjpe(&truth_3d, &take_3d).expect("mpjpe")
}

fn score(name: &str, dir: &Path, tracker: &str) -> ClipScore {
    let truth = read_truth(dir);
    let (init_frame, body_height_px) = initial_frame_and_height(dir, &truth);
    let init_line = &truth[init_frame];
    let init_2d = eval::truth_points(init_line).expect("true initial points");

    let mut mpjpe_cm = [0.0; 3];
    let mut per_joint_cm = [0.0; JOINT_COUNT];
    let mut per_joint_pct = [0.0; JOINT_COUNT];
    let (mut track_pct, mut within_5pct, mut hold_pct, mut frames) = (0.0, 0.0, 0.0, 0);
    for (k, rule) in SIGN_RULES.iter().enumerate() {
        let (take, track) = convert(dir, rule, tracker);
        let m = take_mpjpe(&truth, init_frame, &take);
        mpjpe_cm[k] = m.mean_cm;
        if k == 0 {
            per_joint_cm = m.per_joint_cm;
            let text = std::fs::read_to_string(track).expect("track");
            let (mut sum, mut within, mut hold, mut n) = (0.0f64, 0usize, 0.0f64, 0usize);
            for l in text.lines() {
                let v: serde_json::Value = serde_json::from_str(l).expect("track line");
                let frame = v["frame"].as_u64().expect("frame") as usize;
                let true_2d = eval::truth_points(&truth[frame]).expect("true points");
                for j in Joint::ALL {
                    let t = true_2d[j.index()];
                    let e = tracked_point(&v, j);
                    let err = e.distance(t) / body_height_px;
                    per_joint_pct[j.index()] += err;
                    sum += f64::from(err);
                    within += usize::from(err <= 0.05);
                    hold += f64::from(init_2d[j.index()].distance(t) / body_height_px);
                    n += 1;
                }
            }
            track_pct = (100.0 * sum / n as f64) as f32;
            within_5pct = 100.0 * within as f32 / n as f32;
            hold_pct = (100.0 * hold / n as f64) as f32;
            frames = n / JOINT_COUNT;
            for v in &mut per_joint_pct {
                *v *= 100.0 / frames.max(1) as f32;
            }
        }
    }
    ClipScore {
        name: name.to_string(),
        frames,
        track_pct,
        within_5pct,
        hold_pct,
        mpjpe_cm,
        worst_mpjpe_cm: mpjpe_cm[0],
        per_joint_cm,
        per_joint_pct,
    }
}

fn print_table(tracker: &str, scores: &[ClipScore]) {
    println!("\ntracker = {tracker}");
    println!(
        "| clip | frames | 2D error, % height | within 5 % | hold initial pose | MPJPE cm | worst seed | depth 0 | toward camera |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for s in scores {
        println!(
            "| {} | {} | {:.2} | {:.1} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            s.name,
            s.frames,
            s.track_pct,
            s.within_5pct,
            s.hold_pct,
            s.mpjpe_cm[0],
            s.worst_mpjpe_cm,
            s.mpjpe_cm[1],
            s.mpjpe_cm[2]
        );
    }
    let per_joint = |title: &str, value: &dyn Fn(&ClipScore) -> [f32; JOINT_COUNT]| {
        println!("\n{title}:");
        print!("| clip |");
        for j in Joint::ALL {
            print!(" {} |", j.name());
        }
        println!();
        println!("|---|{}", "---|".repeat(JOINT_COUNT));
        for s in scores {
            print!("| {} |", s.name);
            for v in value(s) {
                print!(" {v:.1} |");
            }
            println!();
        }
    };
    per_joint("2D error per joint, % of body height", &|s| s.per_joint_pct);
    per_joint("MPJPE per joint, cm", &|s| s.per_joint_cm);
}

/// Measured on this clip (3 s, plain background) over synth seeds 1 to 6
/// (`--seed`; the test renders seed 1), printed by [`quick_baselines`]:
///
/// | tracker | 2D error, % height | hold initial pose | ratio | MPJPE cm | depth 0 cm | depth 0 − MPJPE |
/// |---|---|---|---|---|---|---|
/// | `fit` (default), seed 1 | 0.39 | 4.25 | 0.092 | 4.50 | 5.12 | 0.63 |
/// | `fit`, seeds 1–6 | 0.33–0.39 | 4.25 | 0.077–0.092 | 4.28–4.50 | 4.83–5.12 | 0.36–0.63 |
/// | `seed`, seed 1 | 2.73 | 4.25 | 0.643 | 5.20 | 5.27 | 0.07 |
/// | `seed`, seeds 1–6 | 2.62–2.73 | 4.25 | 0.618–0.643 | 4.66–5.20 | 5.08–5.27 | 0.05–0.53 |
///
/// "Hold initial pose" is the 2D error of a tracker that never moves from
/// the initial frame's true points; "depth 0" is the same track solved with
/// every limb in the image plane (`depth_sign = "zero"`), computed here on
/// the same render. The bounds below sit between the measured figures and
/// those baselines, so a tracker that stops following the arm, or a depth
/// rule no better than depth 0, fails.
const QUICK_CLIP: &str = "bandai/dataset-2_wave-right-hand_normal_018.bvh";

/// `fit`'s 2D error must stay below this share of holding the initial pose
/// (measured at most 0.092: room for a 2× regression, none for a tracker
/// that follows the arm only half the way).
const QUICK_FIT_MAX_HOLD_RATIO: f32 = 0.2;
/// `fit`'s take must beat its depth-0 baseline by at least this (cm;
/// measured margin 0.36 to 0.63 cm, 0.63 on the rendered seed).
const QUICK_FIT_MIN_DEPTH0_GAIN_CM: f32 = 0.2;
/// `seed`'s 2D error must stay below this share of holding the initial
/// pose (measured at most 0.643).
const QUICK_SEED_MAX_HOLD_RATIO: f32 = 0.8;

/// A quick end-to-end check on one arm clip, for the default tracker
/// (`fit`) and the seed tracker: each 2D track is clearly better than
/// holding the initial pose, and each take's MPJPE is no worse than the
/// same track solved at depth 0 (figures and margins above).
#[test]
fn quick() {
    let Some(clip) = shared_clip(QUICK_CLIP) else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    render(&clip, dir.path(), 3.0, "plain");
    assert_eq!(
        mocapd::track::TrackerKind::default(),
        mocapd::track::TrackerKind::Fit,
        "quick checks `fit` as the default tracker"
    );

    let fit = score("wave right hand", dir.path(), "fit");
    print_table("fit", std::slice::from_ref(&fit));
    assert!(fit.frames > 60, "fit tracked {} frames", fit.frames);
    assert!(
        fit.track_pct < QUICK_FIT_MAX_HOLD_RATIO * fit.hold_pct,
        "fit: 2D error {:.2} % of height vs holding the initial pose {:.2} %",
        fit.track_pct,
        fit.hold_pct
    );
    assert!(
        fit.mpjpe_cm[0] < fit.mpjpe_cm[1] - QUICK_FIT_MIN_DEPTH0_GAIN_CM,
        "fit: MPJPE {:.2} cm vs depth 0 {:.2} cm",
        fit.mpjpe_cm[0],
        fit.mpjpe_cm[1]
    );

    let seed = score("wave right hand", dir.path(), "seed");
    print_table("seed", std::slice::from_ref(&seed));
    assert!(
        seed.track_pct < QUICK_SEED_MAX_HOLD_RATIO * seed.hold_pct,
        "seed: 2D error {:.2} % of height vs holding the initial pose {:.2} %",
        seed.track_pct,
        seed.hold_pct
    );
    // Measured 5.20 vs 5.27 cm on this render (no margin to spare: the
    // seed tracker's take only just beats depth 0 here).
    assert!(
        seed.mpjpe_cm[0] < seed.mpjpe_cm[1],
        "seed: MPJPE {:.2} cm vs depth 0 {:.2} cm",
        seed.mpjpe_cm[0],
        seed.mpjpe_cm[1]
    );
}

/// The accuracy table's clips: (clip under `../shared/data/mocap`, or
/// `builtin:` and a built-in motion; name; background).
const TABLE_CLIPS: [(&str, &str, &str); 11] = [
    (
        "bandai/dataset-2_raise-up-both-hands_normal_047.bvh",
        "raise both hands",
        "plain",
    ),
    (
        "bandai/dataset-2_wave-right-hand_normal_018.bvh",
        "wave right hand",
        "cluttered",
    ),
    (
        "bandai/dataset-2_wave-both-hands_normal_012.bvh",
        "wave both hands",
        "wood",
    ),
    ("accad/Male1_A3_SwingArms.bvh", "ACCAD swing arms", "plain"),
    (
        "accad/Male1_B22_SideStepLeft.bvh",
        "ACCAD side step",
        "cluttered",
    ),
    ("cmu/02_01_leeds.bvh", "CMU walk", "plain"),
    (
        "bandai/dataset-1_dance-short_normal_001.bvh",
        "Bandai dance",
        "plain",
    ),
    // The whole-body motions that no shared clip has: scripted.
    ("builtin:jumping-jacks", "jumping jacks (scripted)", "plain"),
    ("builtin:side-twist", "side twists (scripted)", "cluttered"),
    ("builtin:reaching", "reaching (scripted)", "wood"),
    (
        "builtin:hands-cross-face",
        "hands over the face (scripted)",
        "plain",
    ),
];

/// Renders [`TABLE_CLIPS`]`[i]` with synth seed `seed` into `dir` (8 s of a
/// clip, all of a built-in motion); `false` when `MOCAPD_CLIPS` (a comma
/// list of parts of the clip's path) leaves it out or its clip is absent.
fn render_table_clip(i: usize, seed: u64, dir: &Path) -> bool {
    let (rel, _, background) = TABLE_CLIPS[i];
    let only = std::env::var("MOCAPD_CLIPS").ok();
    if only.is_some_and(|o| !o.split(',').any(|c| rel.contains(c))) {
        return false;
    }
    if let Some(builtin) = rel.strip_prefix(BUILTIN) {
        render_builtin_seeded(builtin, dir, background, seed);
    } else {
        let Some(clip) = shared_clip(rel) else {
            return false;
        };
        render_seeded(&clip, dir, 8.0, background, seed);
    }
    true
}

#[test]
#[ignore = "long measurement; prints the accuracy table of MEASUREMENTS.md"]
fn table() {
    let trackers = std::env::var("MOCAPD_TRACKERS").unwrap_or_else(|_| "seed,fit".into());
    let seeds = seeds_from_env();
    let root = tempfile::tempdir().expect("tempdir");
    // Per clip, its renders over the synth seeds.
    let mut rendered: Vec<(String, Vec<PathBuf>)> = Vec::new();
    for (i, (_, name, _)) in TABLE_CLIPS.iter().enumerate() {
        let dirs: Vec<PathBuf> = (1..=seeds)
            .filter_map(|seed| {
                let dir = root.path().join(format!("clip{i}-seed{seed}"));
                render_table_clip(i, seed, &dir).then_some(dir)
            })
            .collect();
        if !dirs.is_empty() {
            rendered.push((name.to_string(), dirs));
        }
    }
    println!("synth seeds 1 to {seeds}: each figure is the mean over them");
    for tracker in trackers.split(',') {
        let scores: Vec<ClipScore> = rendered
            .iter()
            .map(|(name, dirs)| {
                let runs: Vec<ClipScore> = dirs.iter().map(|d| score(name, d, tracker)).collect();
                ClipScore::mean(&runs)
            })
            .collect();
        print_table(tracker, &scores);
    }
}

/// `MOCAPD_SEEDS`: how many synth seeds (1, 2, …) a measurement renders
/// each clip with; 4 unless set.
fn seeds_from_env() -> u64 {
    std::env::var("MOCAPD_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4)
}

/// One run of [`seed_spread`]: the clip's index in [`TABLE_CLIPS`], and its
/// 2D error (% of height) and take's MPJPE (cm) with the defaults and with
/// the configuration B.
type SpreadRow = (usize, [f32; 2], Option<[f32; 2]>);

/// A tracker's (`MOCAPD_TRACKER`, default `fit`) 2D error and its takes'
/// MPJPE over several synth seeds (`MOCAPD_SEEDS`, default 4) of the
/// accuracy table's clips (`MOCAPD_CLIPS` filters them), and, with
/// `MOCAPD_CONFIG_B=FILE` (TOML; keys before any table header are
/// `[solve]`'s, and it has no `[solve]` table of its own), the same runs
/// converted with that configuration too, paired. One run per
/// clip moves by up to 0.3 % of height with the sensor noise's seed alone,
/// so a change of a few hundredths on one run says nothing; this says how
/// the mean moves against the spread of the paired differences.
#[test]
#[ignore = "long measurement; prints a tracker's spread over synth seeds"]
fn seed_spread() {
    let seeds = seeds_from_env();
    let config_b = std::env::var("MOCAPD_CONFIG_B").ok().map(|p| {
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("MOCAPD_CONFIG_B {p}: {e}"))
    });
    let tracker = std::env::var("MOCAPD_TRACKER").unwrap_or_else(|_| "fit".into());
    let root = tempfile::tempdir().expect("tempdir");
    let mut rows: Vec<SpreadRow> = Vec::new();
    for seed in 1..=seeds {
        for (i, (_, name, _)) in TABLE_CLIPS.iter().enumerate() {
            let dir = root.path().join(format!("clip{i}-seed{seed}"));
            if !render_table_clip(i, seed, &dir) {
                continue;
            }
            let truth = read_truth(&dir);
            let (init_frame, height) = initial_frame_and_height(&dir, &truth);
            let figures = |(take, track): (PathBuf, PathBuf)| {
                [
                    mean_track_pct(&truth, &track, height),
                    take_mpjpe(&truth, init_frame, &take).mean_cm,
                ]
            };
            let a = figures(convert(&dir, SIGN_RULES[0], &tracker));
            let b = config_b
                .as_deref()
                .map(|extra| figures(convert_with(&dir, SIGN_RULES[0], &tracker, extra, "-b")));
            match b {
                Some(b) => println!(
                    "{name}, seed {seed}: {:.3} % {:.2} cm, with B {:.3} % {:.2} cm",
                    a[0], a[1], b[0], b[1]
                ),
                None => println!("{name}, seed {seed}: {:.3} % {:.2} cm", a[0], a[1]),
            }
            rows.push((i, a, b));
        }
    }
    assert!(!rows.is_empty(), "no clip rendered");
    println!("\nmean over the seeds (A = defaults, B = MOCAPD_CONFIG_B):");
    println!("| clip | 2D error A, % height | B | MPJPE A, cm | B |");
    println!("|---|---|---|---|---|");
    for (i, (_, name, _)) in TABLE_CLIPS.iter().enumerate() {
        let clip: Vec<_> = rows.iter().filter(|r| r.0 == i).collect();
        if clip.is_empty() {
            continue;
        }
        let mean = |f: &dyn Fn(&SpreadRow) -> Option<f32>| {
            let v: Vec<f32> = clip.iter().filter_map(|r| f(r)).collect();
            if v.is_empty() {
                "—".to_string()
            } else {
                format!("{:.2}", v.iter().sum::<f32>() / v.len() as f32)
            }
        };
        println!(
            "| {name} | {} | {} | {} | {} |",
            mean(&|r| Some(r.1[0])),
            mean(&|r| r.2.map(|b| b[0])),
            mean(&|r| Some(r.1[1])),
            mean(&|r| r.2.map(|b| b[1])),
        );
    }
    let n = rows.len() as f32;
    let mean_a = [0, 1].map(|k| rows.iter().map(|r| r.1[k]).sum::<f32>() / n);
    println!(
        "{} runs: mean 2D error {:.3} % of height, mean MPJPE {:.2} cm",
        rows.len(),
        mean_a[0],
        mean_a[1]
    );
    for (k, unit) in [(0, "% of height"), (1, "cm MPJPE")] {
        let diffs: Vec<f32> = rows
            .iter()
            .filter_map(|r| r.2.map(|b| b[k] - r.1[k]))
            .collect();
        if diffs.len() < 2 {
            continue;
        }
        let m = diffs.iter().sum::<f32>() / diffs.len() as f32;
        let var = diffs.iter().map(|d| (d - m) * (d - m)).sum::<f32>() / (diffs.len() - 1) as f32;
        let worse = diffs.iter().filter(|d| **d > 0.0).count();
        println!(
            "B - A, {unit}: mean {m:+.3}, spread {:.3}, standard error {:.3}, B worse in {worse} of {}",
            var.sqrt(),
            (var / diffs.len() as f32).sqrt(),
            diffs.len()
        );
    }
}

/// The clips of the deadband sweep: the table's and two more walks.
const SWEEP_CLIPS: [(&str, &str); 9] = [
    (
        "bandai/dataset-2_raise-up-both-hands_normal_047.bvh",
        "plain",
    ),
    (
        "bandai/dataset-2_wave-right-hand_normal_018.bvh",
        "cluttered",
    ),
    ("bandai/dataset-2_wave-both-hands_normal_012.bvh", "wood"),
    ("accad/Male1_A3_SwingArms.bvh", "plain"),
    ("accad/Male1_B22_SideStepLeft.bvh", "cluttered"),
    ("cmu/02_01_leeds.bvh", "plain"),
    ("bandai/dataset-1_dance-short_normal_001.bvh", "plain"),
    ("bandai/dataset-2_walk_normal_020.bvh", "plain"),
    ("accad/Male1_B3_Walk.bvh", "cluttered"),
];

/// Solves 2D points in process (root from the hips point, as `convert`).
fn solve_points(
    init: &mocapd::skeleton::InitPoints,
    points: &[[Vec2; JOINT_COUNT]],
    cfg: &mocapd::solve::SolveConfig,
    fps: f64,
) -> Vec<[Vec3; JOINT_COUNT]> {
    use mocapd::solve::{SolveInput, Solver};
    let skeleton = mocapd::skeleton::Skeleton::from_init_points(init, 170.0).expect("skeleton");
    let mut solver = Solver::new(skeleton.clone(), init, cfg);
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let out = solver
                .process(&SolveInput::from_points(i as f64 / fps, *p))
                .expect("finite points");
            skeleton.forward_kinematics(&out.pose)
        })
        .collect()
}

/// One sweep clip rendered and tracked by `fit`: the tracked points, the
/// true 2D points and the true 3D joints (Y up, Z toward the camera) of the
/// same frames.
struct SweepClip {
    name: String,
    init: mocapd::skeleton::InitPoints,
    tracked: Vec<[Vec2; JOINT_COUNT]>,
    true_2d: Vec<[Vec2; JOINT_COUNT]>,
    true_3d: Vec<[Vec3; JOINT_COUNT]>,
    fps: f64,
}

impl SweepClip {
    /// MPJPE (cm) of `points` solved with `cfg` against the true joints.
    fn score(&self, points: &[[Vec2; JOINT_COUNT]], cfg: &mocapd::solve::SolveConfig) -> f32 {
        mpjpe(
            &self.true_3d,
            &solve_points(&self.init, points, cfg, self.fps),
        )
        .expect("same length")
        .mean_cm
    }
}

/// Renders and tracks the sweep clips under `root`; a directory that
/// already holds a clip's track (`MOCAPD_SWEEP_DIR`, kept between runs) is
/// reused.
fn sweep_clips(root: &Path) -> Vec<SweepClip> {
    use mocapd::skeleton::InitPoints;
    let mut clips = Vec::new();
    for (i, (rel, background)) in SWEEP_CLIPS.iter().enumerate() {
        let Some(clip) = shared_clip(rel) else {
            continue;
        };
        let dir = root.join(format!("clip{i}"));
        let track = dir.join("track-plausible-fit.jsonl");
        if !track.exists() {
            render(&clip, &dir, 8.0, background);
            convert(&dir, "plausible", "fit");
        }
        let truth = read_truth(&dir);
        let init = InitPoints::read_file(&dir.join("init.json")).expect("init");
        let (mut tracked, mut true_2d, mut true_3d) = (Vec::new(), Vec::new(), Vec::new());
        for line in std::fs::read_to_string(&track).expect("track").lines() {
            let v: serde_json::Value = serde_json::from_str(line).expect("track line");
            let frame = v["frame"].as_u64().expect("frame") as usize;
            let mut points = [Vec2::ZERO; JOINT_COUNT];
            let mut joints = [Vec3::ZERO; JOINT_COUNT];
            for j in Joint::ALL {
                points[j.index()] = tracked_point(&v, j);
                let p = point(&truth[frame].points_3d_cm, j.name());
                joints[j.index()] = Vec3::new(p[0], -p[1], -p[2]);
            }
            tracked.push(points);
            true_2d.push(eval::truth_points(&truth[frame]).expect("true points"));
            true_3d.push(joints);
        }
        clips.push(SweepClip {
            name: rel.to_string(),
            init,
            tracked,
            true_2d,
            true_3d,
            fps: 1.0 / (truth[1].time_s - truth[0].time_s),
        });
    }
    clips
}

/// Where the sweeps render: `MOCAPD_SWEEP_DIR` (kept) or a temporary one.
fn sweep_root() -> (Option<tempfile::TempDir>, PathBuf) {
    match std::env::var_os("MOCAPD_SWEEP_DIR") {
        Some(dir) => (None, PathBuf::from(dir)),
        None => {
            let tmp = tempfile::tempdir().expect("tempdir");
            let path = tmp.path().to_path_buf();
            (Some(tmp), path)
        }
    }
}

/// Prints one row per clip and the mean row.
fn print_sweep(header: &str, rows: &[(String, Vec<f32>)]) {
    if rows.is_empty() {
        return;
    }
    println!("{header}");
    let columns = rows[0].1.len();
    let mut mean = vec![0.0; columns];
    for (name, row) in rows {
        let cells: Vec<String> = row.iter().map(|v| format!("{v:6.2}")).collect();
        println!("{name:<55} {}", cells.join(" "));
        for (m, v) in mean.iter_mut().zip(row) {
            *m += v / rows.len() as f32;
        }
    }
    let cells: Vec<String> = mean.iter().map(|v| format!("{v:6.2}")).collect();
    println!("{:<55} {}", "mean", cells.join(" "));
}

/// `solve.limb_deadband` on the `fit` tracker's points and on the true 2D
/// points of the same frames (MPJPE, cm), beside depth 0 on the tracked
/// points: how much of the end-to-end error is tracking, and what the
/// deadband buys back (one synth seed; the default, 0.98, comes from
/// `seed_spread` over four):
/// `cargo test --release --test it accuracy::deadband -- --ignored --nocapture`.
#[test]
#[ignore = "long measurement; prints the deadband sweep"]
fn deadband_sweep() {
    use mocapd::solve::{DepthModel, DepthSignRule, SolveConfig};
    const DEADBANDS: [f32; 5] = [1.0, 0.98, 0.96, 0.94, 0.92];
    let (_keep, root) = sweep_root();
    let mut rows = Vec::new();
    for clip in sweep_clips(&root) {
        let mut row = Vec::new();
        for deadband in DEADBANDS {
            let cfg = SolveConfig {
                limb_deadband: deadband,
                limb_deadband_legs: deadband,
                depth_model_arms: DepthModel::PerBone,
                depth_model_legs: DepthModel::PerBone,
                ..SolveConfig::default()
            };
            row.push(clip.score(&clip.tracked, &cfg));
            row.push(clip.score(&clip.true_2d, &cfg));
        }
        let zero = SolveConfig {
            depth_sign: DepthSignRule::Zero,
            ..SolveConfig::default()
        };
        row.push(clip.score(&clip.tracked, &zero));
        rows.push((clip.name.clone(), row));
    }
    print_sweep(
        &format!("MPJPE cm per limb_deadband {DEADBANDS:?} (per_bone): (fit points, true points) each, then depth 0 on fit points"),
        &rows,
    );
}

/// `solve.depth_model_legs` (`per_bone` for all limbs, then `limb` for the
/// legs with the arms per bone) and `sign_costs.middle_fit` on the `fit` tracker's
/// points and on the true 2D points (MPJPE, cm), beside depth 0 and
/// "toward the camera" on the tracked points. The defaults come from this
/// table: `cargo test --release --test it accuracy::depth_model -- --ignored --nocapture`
/// (`MOCAPD_SWEEP_DIR=DIR` keeps the renders for the next run).
#[test]
#[ignore = "long measurement; prints the depth-model sweep"]
fn depth_model_sweep() {
    use mocapd::solve::{DepthModel, DepthSignRule, SignCosts, SolveConfig};
    const MIDDLE_FITS: [f32; 3] = [320.0, 1000.0, 3000.0];
    let (_keep, root) = sweep_root();
    let mut rows = Vec::new();
    for clip in sweep_clips(&root) {
        let mut row = Vec::new();
        let per_bone = SolveConfig {
            depth_model_arms: DepthModel::PerBone,
            depth_model_legs: DepthModel::PerBone,
            ..SolveConfig::default()
        };
        row.push(clip.score(&clip.tracked, &per_bone));
        row.push(clip.score(&clip.true_2d, &per_bone));
        for middle_fit in MIDDLE_FITS {
            let cfg = SolveConfig {
                depth_model_legs: DepthModel::Limb,
                sign_costs: SignCosts {
                    middle_fit,
                    ..SignCosts::default()
                },
                ..SolveConfig::default()
            };
            row.push(clip.score(&clip.tracked, &cfg));
            row.push(clip.score(&clip.true_2d, &cfg));
        }
        for rule in [DepthSignRule::Zero, DepthSignRule::TowardCamera] {
            let cfg = SolveConfig {
                depth_sign: rule,
                ..SolveConfig::default()
            };
            row.push(clip.score(&clip.tracked, &cfg));
        }
        rows.push((clip.name.clone(), row));
    }
    print_sweep(
        &format!("MPJPE cm: per_bone, then legs limb with middle_fit {MIDDLE_FITS:?}: (fit points, true points) each; then depth 0 and toward camera on fit points"),
        &rows,
    );
}

/// The figures behind [`quick`]'s bounds: its clip over synth seeds 1 to 6,
/// both trackers, against holding the initial pose and depth 0:
/// `cargo test --release --test it accuracy::quick_baselines -- --ignored --nocapture`.
#[test]
#[ignore = "measurement; prints the figures behind quick's bounds"]
fn quick_baselines() {
    let Some(clip) = shared_clip(QUICK_CLIP) else {
        return;
    };
    for seed in 1..=6 {
        let dir = tempfile::tempdir().expect("tempdir");
        render_seeded(&clip, dir.path(), 3.0, "plain", seed);
        for tracker in ["fit", "seed"] {
            let s = score("wave right hand", dir.path(), tracker);
            println!(
                "synth seed {seed}, {tracker}: 2D {:.3} %, hold {:.3} %, ratio {:.3}; \
                 MPJPE {:.3} cm, depth 0 {:.3} cm, toward camera {:.3} cm",
                s.track_pct,
                s.hold_pct,
                s.track_pct / s.hold_pct,
                s.mpjpe_cm[0],
                s.mpjpe_cm[1],
                s.mpjpe_cm[2]
            );
        }
    }
}

/// The `mocapd convert` configuration (keys of `[solve]`) of the seed
/// paper's depth rule as written: every limb bone per bone, sqrt(l² − d²)
/// without a deadband, no occlusion or thickness evidence; the signs by
/// the plausible rule (the paper leaves them open); every depth in full.
const SEED_DEPTH_RULE: &str = "depth_model_arms = \"per_bone\"\ndepth_model_legs = \"per_bone\"\nlimb_deadband = 1.0\nlimb_deadband_legs = 1.0\nhand_over_body_evidence = false\nthickness_evidence = false\ndepth_sign_margin_arms = 0.0\ndepth_sign_margin_legs = 0.0\n";

/// The defaults but every limb's chosen depth in full, whatever the
/// confidence of its sign (the default before depth that never hurts).
const FULL_DEPTH: &str = "depth_sign_margin_arms = 0.0\ndepth_sign_margin_legs = 0.0\n";

/// The defaults but every foot following its tracked point (the seed's
/// rule; `solve.foot_lock`).
const NO_FOOT_LOCK: &str = "[solve.foot_lock]\nenabled = false\n";

/// The defaults but both One Euro filters at the setting before the
/// tuning-set sweep (`accuracy::motion_sweep`).
const OLD_ONE_EURO: &str = "[solve.filter]\nkind = \"one_euro\"\nmin_cutoff_hz = 1.0\nbeta = 0.03\nd_cutoff_hz = 1.0\n[solve.depth_filter]\nkind = \"one_euro\"\nmin_cutoff_hz = 1.0\nbeta = 0.03\nd_cutoff_hz = 1.0\n";

/// Renders one clip of a set (`mocapd::eval::sets`) with synth seed `seed`
/// into `dir`; `false` when `MOCAPD_CLIPS` (parts of the clip's path or
/// name, comma-separated) leaves it out or the clip is absent.
fn render_set_clip(clip: &mocapd::eval::sets::SetClip, seed: u64, dir: &Path) -> bool {
    use mocapd::eval::sets::{BUILTIN_PREFIX, SET_CLIP_SECONDS};
    let only = std::env::var("MOCAPD_CLIPS").ok();
    if only.is_some_and(|o| {
        !o.split(',')
            .any(|c| clip.motion.contains(c) || clip.name.contains(c))
    }) {
        return false;
    }
    let mut args: Vec<String> = vec!["synth".into()];
    if let Some(builtin) = clip.motion.strip_prefix(BUILTIN_PREFIX) {
        args.extend(["--builtin".into(), builtin.into()]);
    } else {
        let Some(path) = shared_clip(clip.motion) else {
            return false;
        };
        args.push(path.to_str().expect("utf-8").into());
        args.extend(["--duration".into(), SET_CLIP_SECONDS.to_string()]);
    }
    args.extend([
        "--out".into(),
        dir.to_str().expect("utf-8").into(),
        "--seed".into(),
        seed.to_string(),
    ]);
    args.extend(clip.scene.iter().map(|s| s.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let run = mocapd(&refs);
    assert!(
        run.status.success(),
        "synth {}: {}",
        clip.motion,
        stderr_of(&run)
    );
    true
}

/// The room-frame (Y up, floor y = 0) position of a camera-frame point of a
/// recording's truth, from the camera in its `synth.json` (no roll).
fn room_from_camera(dir: &Path) -> impl Fn(Vec3) -> Vec3 {
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("synth.json")).expect("synth.json"))
            .expect("json");
    let v = |key: &str| {
        let a = report["camera"][key].as_array().expect("camera vector");
        Vec3::new(
            a[0].as_f64().expect("x") as f32,
            a[1].as_f64().expect("y") as f32,
            a[2].as_f64().expect("z") as f32,
        )
    };
    let (eye, target) = (v("eye_in_room_cm"), v("target_in_room_cm"));
    let z = (target - eye).normalize();
    let x = z.cross(Vec3::Y).normalize();
    let y = z.cross(x);
    move |c: Vec3| eye + x * c.x + y * c.y + z * c.z
}

/// The figures of one recording of a set.
#[derive(Debug, Clone, Default)]
struct SetScore {
    track_fit_pct: f32,
    track_seed_pct: f32,
    mpjpe_fit_cm: f32,
    mpjpe_full_depth_cm: f32,
    mpjpe_seed_rule_cm: f32,
    depth0_own_cm: f32,
    depth0_true_2d_cm: f32,
    accel_cm: f32,
    skate_cm_s: f32,
    planted: usize,
    lag_frames: f32,
    /// The default take without the foot lock: MPJPE, accel, skate.
    no_lock: [f32; 3],
    /// The default take with the One Euro setting before (1 Hz, β 0.03):
    /// MPJPE, accel, lag.
    old_filter: [f32; 3],
}

impl SetScore {
    fn mean(runs: &[SetScore]) -> SetScore {
        let n = runs.len().max(1) as f32;
        let avg = |f: &dyn Fn(&SetScore) -> f32| runs.iter().map(f).sum::<f32>() / n;
        SetScore {
            track_fit_pct: avg(&|r| r.track_fit_pct),
            track_seed_pct: avg(&|r| r.track_seed_pct),
            mpjpe_fit_cm: avg(&|r| r.mpjpe_fit_cm),
            mpjpe_full_depth_cm: avg(&|r| r.mpjpe_full_depth_cm),
            mpjpe_seed_rule_cm: avg(&|r| r.mpjpe_seed_rule_cm),
            depth0_own_cm: avg(&|r| r.depth0_own_cm),
            depth0_true_2d_cm: avg(&|r| r.depth0_true_2d_cm),
            accel_cm: avg(&|r| r.accel_cm),
            skate_cm_s: avg(&|r| r.skate_cm_s),
            lag_frames: avg(&|r| r.lag_frames),
            no_lock: [0, 1, 2].map(|k| avg(&|r| r.no_lock[k])),
            old_filter: [0, 1, 2].map(|k| avg(&|r| r.old_filter[k])),
            planted: runs.iter().map(|r| r.planted).sum::<usize>() / runs.len().max(1),
        }
    }
}

/// A take's joints (our forward kinematics of the BVH), absolute.
fn take_joints(take: &Path) -> Vec<[Vec3; JOINT_COUNT]> {
    let take = Bvh::read_file(take).expect("take parses");
    let index: Vec<usize> = Joint::ALL
        .iter()
        .map(|j| take.joint_index(j.name()).expect("joint"))
        .collect();
    (0..take.frame_count())
        .map(|f| {
            let world = take.world_positions(f);
            std::array::from_fn(|j| world[index[j]])
        })
        .collect()
}

/// A set recording's truth as the takes are scored against it.
struct SetTruth {
    truth: Vec<TruthLine>,
    init_frame: usize,
    body_height_px: f32,
    fps: f64,
    /// True joints in the room frame (Y up, floor at 0), from the initial
    /// frame on.
    joints_in_room: Vec<[Vec3; JOINT_COUNT]>,
}

impl SetTruth {
    fn read(dir: &Path) -> SetTruth {
        let truth = read_truth(dir);
        let (init_frame, body_height_px) = initial_frame_and_height(dir, &truth);
        let to_room = room_from_camera(dir);
        let fps = 1.0 / (truth[1].time_s - truth[0].time_s);
        let joints_in_room = truth[init_frame..]
            .iter()
            .map(|line| {
                std::array::from_fn(|j| {
                    let p = point(&line.points_3d_cm, Joint::ALL[j].name());
                    to_room(Vec3::new(p[0], p[1], p[2]))
                })
            })
            .collect();
        SetTruth {
            truth,
            init_frame,
            body_height_px,
            fps,
            joints_in_room,
        }
    }

    /// The true joints of a take's frames.
    fn joints_for(&self, frames: usize) -> &[[Vec3; JOINT_COUNT]] {
        &self.joints_in_room[..frames]
    }

    fn mpjpe_cm(&self, joints: &[[Vec3; JOINT_COUNT]]) -> f32 {
        mpjpe(self.joints_for(joints.len()), joints)
            .expect("mpjpe")
            .mean_cm
    }
}

/// How a take moves against the truth: MPJPE, acceleration error, foot
/// skate with its planted foot-frames, and lag (frames).
struct TakeMotion {
    mpjpe_cm: f32,
    accel_cm: f32,
    skate_cm_s: f32,
    planted: usize,
    lag_frames: f32,
}

fn take_motion(truth: &SetTruth, joints: &[[Vec3; JOINT_COUNT]]) -> TakeMotion {
    use mocapd::eval::dynamics::{accel_error_cm, foot_skate, lag_frames};
    let true_3d = truth.joints_for(joints.len());
    let skate = foot_skate(true_3d, joints, truth.fps).expect("skate");
    TakeMotion {
        mpjpe_cm: truth.mpjpe_cm(joints),
        accel_cm: accel_error_cm(true_3d, joints).expect("accel"),
        skate_cm_s: skate.mean_cm_per_s,
        planted: skate.planted_frames,
        lag_frames: lag_frames(true_3d, joints).unwrap_or(f32::NAN),
    }
}

fn score_set_clip(dir: &Path) -> SetScore {
    use mocapd::skeleton::InitPoints;
    use mocapd::solve::{DepthSignRule, SolveConfig};
    let t = SetTruth::read(dir);

    let (take_fit, track_fit) = convert(dir, "plausible", "fit");
    let (take_seed_rule, _) = convert_with(dir, "plausible", "fit", SEED_DEPTH_RULE, "-seedrule");
    let (take_full_depth, _) = convert_with(dir, "plausible", "fit", FULL_DEPTH, "-full");
    let (_, track_seed) = convert(dir, "plausible", "seed");
    let (take_zero, _) = convert(dir, "zero", "fit");
    let fit = take_joints(&take_fit);
    let frames = fit.len();
    let true_2d: Vec<[Vec2; JOINT_COUNT]> = (0..frames)
        .map(|f| eval::truth_points(&t.truth[t.init_frame + f]).expect("true points"))
        .collect();
    let init = InitPoints::read_file(&dir.join("init.json")).expect("init");
    let zero = SolveConfig {
        depth_sign: DepthSignRule::Zero,
        ..SolveConfig::default()
    };
    let motion = take_motion(&t, &fit);
    let (take_no_lock, _) = convert_with(dir, "plausible", "fit", NO_FOOT_LOCK, "-nolock");
    let no_lock = take_motion(&t, &take_joints(&take_no_lock));
    let (take_old_filter, _) = convert_with(dir, "plausible", "fit", OLD_ONE_EURO, "-oldfilter");
    let old_filter = take_motion(&t, &take_joints(&take_old_filter));
    SetScore {
        old_filter: [
            old_filter.mpjpe_cm,
            old_filter.accel_cm,
            old_filter.lag_frames,
        ],
        no_lock: [no_lock.mpjpe_cm, no_lock.accel_cm, no_lock.skate_cm_s],
        track_fit_pct: mean_track_pct(&t.truth, &track_fit, t.body_height_px),
        track_seed_pct: mean_track_pct(&t.truth, &track_seed, t.body_height_px),
        mpjpe_fit_cm: motion.mpjpe_cm,
        mpjpe_full_depth_cm: t.mpjpe_cm(&take_joints(&take_full_depth)),
        mpjpe_seed_rule_cm: t.mpjpe_cm(&take_joints(&take_seed_rule)),
        depth0_own_cm: t.mpjpe_cm(&take_joints(&take_zero)),
        depth0_true_2d_cm: t.mpjpe_cm(&solve_points(&init, &true_2d, &zero, t.fps)),
        accel_cm: motion.accel_cm,
        skate_cm_s: motion.skate_cm_s,
        planted: motion.planted,
        lag_frames: motion.lag_frames,
    }
}

/// `clip` rendered with the synth arguments `scene` added to its own, and
/// the tag its renders' folders carry (`tuning{i}{tag}`). Tests only: the
/// arguments are leaked to give the set's `'static` slices.
fn with_scene(
    clip: &mocapd::eval::sets::SetClip,
    scene: &str,
) -> (mocapd::eval::sets::SetClip, String) {
    let args: Vec<&'static str> = clip
        .scene
        .iter()
        .copied()
        .chain(
            scene
                .split_whitespace()
                .map(|a| &*Box::leak(a.to_string().into_boxed_str())),
        )
        .collect();
    let tag = scene
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    let varied = mocapd::eval::sets::SetClip {
        scene: Box::leak(args.into_boxed_slice()),
        ..*clip
    };
    (varied, tag)
}

/// What one scene setting does to the tuning set's clips: each tuning
/// recording rendered again with `MOCAPD_SCENE` (synth arguments, default
/// `--face`, eyes and a mouth on the head) beside it as it is, the `fit`
/// take's 2D error (% h) and MPJPE (cm) of both. The tuning set's scenes
/// are synth's defaults; the report set varies them, so this is where a
/// cause of the gap between the two can be looked for without looking at
/// the report set:
/// `cargo test --release --test it accuracy::scene_effect -- --ignored --nocapture`
/// (`MOCAPD_SWEEP_DIR=DIR` keeps the renders; `MOCAPD_CLIPS` filters).
#[test]
#[ignore = "long measurement: renders the tuning set twice"]
fn scene_effect() {
    use mocapd::eval::sets::TUNING_SET;
    let scene = std::env::var("MOCAPD_SCENE").unwrap_or_else(|_| "--face".into());
    let (_keep, root) = sweep_root();
    println!("| tuning recording | 2D % h as is | 2D % h with {scene} | MPJPE cm as is | MPJPE cm with {scene} |");
    println!("|---|---|---|---|---|");
    let mut sums = [0.0f32; 4];
    let mut count = 0;
    for (i, clip) in TUNING_SET.iter().enumerate() {
        let (varied, tag) = with_scene(clip, &scene);
        let plain_dir = root.join(format!("tuning{i}"));
        let varied_dir = root.join(format!("tuning{i}{tag}"));
        let plain_ok =
            plain_dir.join("truth.jsonl").exists() || render_set_clip(clip, 1, &plain_dir);
        let varied_ok =
            varied_dir.join("truth.jsonl").exists() || render_set_clip(&varied, 1, &varied_dir);
        if !(plain_ok && varied_ok) {
            continue;
        }
        let mut row = [0.0f32; 4];
        for (k, dir) in [&plain_dir, &varied_dir].into_iter().enumerate() {
            let t = SetTruth::read(dir);
            let (take, track) = convert(dir, "plausible", "fit");
            row[k] = mean_track_pct(&t.truth, &track, t.body_height_px);
            row[2 + k] = t.mpjpe_cm(&take_joints(&take));
        }
        println!(
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} |",
            clip.name, row[0], row[1], row[2], row[3]
        );
        for (s, v) in sums.iter_mut().zip(row) {
            *s += v;
        }
        count += 1;
    }
    let n = count.max(1) as f32;
    println!(
        "| mean of {count} | {:.2} | {:.2} | {:.2} | {:.2} |",
        sums[0] / n,
        sums[1] / n,
        sums[2] / n,
        sums[3] / n
    );
}

/// Segmentation settings of `accuracy::segment_sweep`: (name, TOML).
const SEGMENT_VARIANTS: &[(&str, &str)] = &[
    ("default (chroma 4, weak 2.5, automatic shadow vote)", ""),
    (
        "vote 1.5, window 9, 0.7",
        "[segment]\nshadow_vote_chroma_sigmas = 1.5\nshadow_vote_fraction = 0.7\n",
    ),
    (
        "vote 1.75, window 9, 0.7",
        "[segment]\nshadow_vote_chroma_sigmas = 1.75\nshadow_vote_fraction = 0.7\n",
    ),
    (
        "vote 1.5, window 9, 0.6",
        "[segment]\nshadow_vote_chroma_sigmas = 1.5\nshadow_vote_fraction = 0.6\n",
    ),
    (
        "vote 1.5, window 15, 0.7",
        "[segment]\nshadow_vote_chroma_sigmas = 1.5\nshadow_vote_window_px = 15\nshadow_vote_fraction = 0.7\n",
    ),
    (
        "vote 1.25, window 9, 0.7",
        "[segment]\nshadow_vote_chroma_sigmas = 1.25\nshadow_vote_fraction = 0.7\n",
    ),
    (
        "no vote (the per-pixel test alone, shadow_vote_auto = false)",
        "[segment]\nshadow_vote_auto = false\n",
    ),
    // The pairs below keep pure noise's vote share three of its spreads
    // under the fraction (share exp(−v²/2), spread for about 12
    // independent pixels in a window: sqrt(share (1 − share) / 12)).
    (
        "safe vote 1.5, window 9, 0.75",
        "[segment]\nshadow_vote_chroma_sigmas = 1.5\nshadow_vote_fraction = 0.75\n",
    ),
    (
        "safe vote 1.75, window 9, 0.6",
        "[segment]\nshadow_vote_chroma_sigmas = 1.75\nshadow_vote_fraction = 0.6\n",
    ),
    (
        "safe vote 2, window 9, 0.45",
        "[segment]\nshadow_vote_chroma_sigmas = 2.0\nshadow_vote_fraction = 0.45\n",
    ),
    (
        "safe vote 1.25, window 9, 0.9",
        "[segment]\nshadow_vote_chroma_sigmas = 1.25\nshadow_vote_fraction = 0.9\n",
    ),
    ("chroma 3, weak 2.5", "[segment]\nchroma_sigmas = 3.0\n"),
    (
        "chroma 3, weak 2",
        "[segment]\nchroma_sigmas = 3.0\nweak_chroma_sigmas = 2.0\n",
    ),
    (
        "chroma 2.5, weak 2",
        "[segment]\nchroma_sigmas = 2.5\nweak_chroma_sigmas = 2.0\n",
    ),
    (
        "chroma 2.5, weak 1.5",
        "[segment]\nchroma_sigmas = 2.5\nweak_chroma_sigmas = 1.5\n",
    ),
    (
        "chroma 2, weak 1.5",
        "[segment]\nchroma_sigmas = 2.0\nweak_chroma_sigmas = 1.5\n",
    ),
    (
        "chroma 4, weak 1.5",
        "[segment]\nweak_chroma_sigmas = 1.5\n",
    ),
    (
        "chroma 2, weak 2",
        "[segment]\nchroma_sigmas = 2.0\nweak_chroma_sigmas = 2.0\n",
    ),
    (
        "chroma 2, weak 1.2",
        "[segment]\nchroma_sigmas = 2.0\nweak_chroma_sigmas = 1.2\n",
    ),
    (
        "chroma 1.75, weak 1.5",
        "[segment]\nchroma_sigmas = 1.75\nweak_chroma_sigmas = 1.5\n",
    ),
    (
        "chroma 1.5, weak 1.2",
        "[segment]\nchroma_sigmas = 1.5\nweak_chroma_sigmas = 1.2\n",
    ),
    (
        "chroma 1.5, weak 1",
        "[segment]\nchroma_sigmas = 1.5\nweak_chroma_sigmas = 1.0\n",
    ),
    (
        "chroma 1.75, weak 1.2",
        "[segment]\nchroma_sigmas = 1.75\nweak_chroma_sigmas = 1.2\n",
    ),
    (
        "chroma 1.5, weak 1.5",
        "[segment]\nchroma_sigmas = 1.5\nweak_chroma_sigmas = 1.5\n",
    ),
    (
        "chroma 1.25, weak 1",
        "[segment]\nchroma_sigmas = 1.25\nweak_chroma_sigmas = 1.0\n",
    ),
];

/// The segmentation's thresholds on the tuning set in its own scenes and
/// in one varied scene (`MOCAPD_SCENE`, default a light grey outfit close
/// to the wall's colour, as `accuracy::scene_effect` renders it): the
/// `fit` take's mean 2D error (% h) and MPJPE (cm) per variant and scene,
/// and the worst recording's 2D error:
/// `cargo test --release --test it accuracy::segment_sweep -- --ignored --nocapture`
/// (`MOCAPD_VARIANTS` filters the variants by name; `MOCAPD_SWEEP_DIR`;
/// `MOCAPD_SET=report`: the report set in its own scenes instead, for
/// reporting a variant chosen here).
#[test]
#[ignore = "long measurement: the tuning set in two scenes, per segmentation setting"]
fn segment_sweep() {
    use mocapd::eval::sets::TUNING_SET;
    let scene =
        std::env::var("MOCAPD_SCENE").unwrap_or_else(|_| "--upper c8c8bc --lower 9a9a90".into());
    let only = std::env::var("MOCAPD_VARIANTS").ok();
    let variants: Vec<&(&str, &str)> = SEGMENT_VARIANTS
        .iter()
        .filter(|(name, _)| {
            only.as_ref()
                .is_none_or(|o| o.split(',').any(|p| name.contains(p)))
        })
        .collect();
    let (_keep, root) = sweep_root();
    // [variant][scene] → (2D sum, MPJPE sum, worst 2D, count)
    let mut sums = vec![[(0.0f32, 0.0f32, 0.0f32, 0usize); 2]; variants.len()];
    // `MOCAPD_SET=report`: the report set in its own scenes only, to
    // report a setting chosen on the tuning set (never to choose one).
    let report = std::env::var("MOCAPD_SET").is_ok_and(|s| s == "report");
    let (set, prefix) = if report {
        (mocapd::eval::sets::REPORT_SET, "report")
    } else {
        (TUNING_SET, "tuning")
    };
    for (i, clip) in set.iter().enumerate() {
        let (varied, tag) = with_scene(clip, &scene);
        let dirs = [
            (clip, root.join(format!("{prefix}{i}"))),
            (&varied, root.join(format!("{prefix}{i}{tag}"))),
        ];
        for (k, (c, dir)) in dirs.iter().enumerate() {
            if report && k == 1 {
                continue;
            }
            if !dir.join("truth.jsonl").exists() && !render_set_clip(c, 1, dir) {
                continue;
            }
            let t = SetTruth::read(dir);
            for (v, (_, toml)) in variants.iter().enumerate() {
                let (take, track) =
                    convert_with(dir, "plausible", "fit", toml, &format!("-seg{v}"));
                let pct = mean_track_pct(&t.truth, &track, t.body_height_px);
                let cm = t.mpjpe_cm(&take_joints(&take));
                println!(
                    "{} ({prefix}{i}, scene {k}), {}: {pct:.2} % h, {cm:.2} cm",
                    c.name, variants[v].0
                );
                let s = &mut sums[v][k];
                *s = (s.0 + pct, s.1 + cm, s.2.max(pct), s.3 + 1);
            }
        }
    }
    println!("| variant | own scenes: 2D % h mean (worst), MPJPE cm | with {scene}: 2D % h mean (worst), MPJPE cm |");
    println!("|---|---|---|");
    for ((name, _), s) in variants.iter().zip(&sums) {
        let cell = |(p, c, w, n): (f32, f32, f32, usize)| {
            let n = n.max(1) as f32;
            format!("{:.2} ({w:.2}), {:.2}", p / n, c / n)
        };
        println!("| {name} | {} | {} |", cell(s[0]), cell(s[1]));
    }
}

/// The report set's and the tuning set's accuracy (`mocapd::eval::sets`;
/// README, Headline figures): per recording the 2D error of both trackers,
/// the `fit` take's MPJPE beside the seed paper's depth rule, depth 0 from
/// our own 2D and depth 0 from the true 2D points, and the `fit` take's
/// acceleration error and foot skate, with the targets checked:
/// `cargo test --release --test it accuracy::sets_table -- --ignored --nocapture`
/// (`MOCAPD_SETS=report` or `tuning` for one set, `MOCAPD_SEEDS` synth
/// seeds, default 1; `MOCAPD_CLIPS` filters the clips).
#[test]
#[ignore = "long measurement; prints the report set's and the tuning set's tables"]
fn sets_table() {
    use mocapd::eval::sets::{REPORT_SET, TARGET_FOOT_SKATE_CM_PER_S, TUNING_SET};
    let seeds: u64 = std::env::var("MOCAPD_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let which = std::env::var("MOCAPD_SETS").unwrap_or_else(|_| "report,tuning".into());
    let root = tempfile::tempdir().expect("tempdir");
    for (set_name, set) in [("report", REPORT_SET), ("tuning", TUNING_SET)] {
        if !which.split(',').any(|w| w == set_name) {
            continue;
        }
        println!("\n{set_name} set (synth seeds 1 to {seeds}, means over them):");
        println!(
            "| recording | kind | 2D fit % h | 2D seed % h | MPJPE fit cm | depth in full | MPJPE seed depth rule | depth 0 from own 2D | depth 0 from perfect 2D | accel error cm/frame² | lag frames | foot skate cm/s (planted foot-frames) | no foot lock: MPJPE, accel, skate | One Euro before (1 Hz): MPJPE, accel, lag | targets: 2D, 3D, accel, skate |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        let mut met = [0usize; 4];
        let mut rows = 0usize;
        for (i, clip) in set.iter().enumerate() {
            let runs: Vec<SetScore> = (1..=seeds)
                .filter_map(|seed| {
                    let dir = root.path().join(format!("{set_name}{i}-seed{seed}"));
                    render_set_clip(clip, seed, &dir).then(|| score_set_clip(&dir))
                })
                .collect();
            if runs.is_empty() {
                continue;
            }
            let s = SetScore::mean(&runs);
            let checks = [
                s.track_fit_pct <= clip.category.target_2d_pct(),
                s.mpjpe_fit_cm < s.depth0_true_2d_cm,
                s.accel_cm <= clip.category.target_accel_cm(),
                s.skate_cm_s <= TARGET_FOOT_SKATE_CM_PER_S,
            ];
            for (m, c) in met.iter_mut().zip(checks) {
                *m += usize::from(c);
            }
            rows += 1;
            let mark = |c: bool| if c { "yes" } else { "no" };
            println!(
                "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.1} | {:.1} ({}) | {:.2}, {:.2}, {:.1} | {:.2}, {:.2}, {:.1} | {} {} {} {} |",
                clip.name,
                clip.category.name(),
                s.track_fit_pct,
                s.track_seed_pct,
                s.mpjpe_fit_cm,
                s.mpjpe_full_depth_cm,
                s.mpjpe_seed_rule_cm,
                s.depth0_own_cm,
                s.depth0_true_2d_cm,
                s.accel_cm,
                s.lag_frames,
                s.skate_cm_s,
                s.planted,
                s.no_lock[0],
                s.no_lock[1],
                s.no_lock[2],
                s.old_filter[0],
                s.old_filter[1],
                s.old_filter[2],
                mark(checks[0]),
                mark(checks[1]),
                mark(checks[2]),
                mark(checks[3]),
            );
        }
        println!(
            "\n{set_name}: targets met on {rows} recordings: 2D {} , MPJPE below depth 0 from perfect 2D {}, accel {}, foot skate {}",
            met[0], met[1], met[2], met[3]
        );
        println!("scenes:");
        for clip in set {
            println!("- {}: `{}` {}", clip.name, clip.motion, clip.scene_text());
        }
    }
}

/// Depth that never hurts, chosen on the tuning set only
/// (`mocapd::eval::sets::TUNING_SET`): the `fit` takes' MPJPE (cm, through
/// `mocapd convert`) per `solve.depth_sign_margin_legs` (arms in full) and
/// per `solve.depth_sign_margin_arms` (legs in full), beside depth 0 from
/// the same 2D; the mean and the number of recordings where the depth
/// rule loses to depth 0:
/// `cargo test --release --test it accuracy::depth_confidence_sweep -- --ignored --nocapture`
/// (`MOCAPD_SWEEP_DIR=DIR` keeps the renders).
#[test]
#[ignore = "long measurement; prints the depth-confidence sweep on the tuning set"]
fn depth_confidence_sweep() {
    use mocapd::eval::sets::TUNING_SET;
    const MARGINS: [f32; 6] = [0.0, 0.01, 0.03, 0.1, 0.3, 1.0];
    let (_keep, root) = sweep_root();
    let mut rows = Vec::new();
    for (i, clip) in TUNING_SET.iter().enumerate() {
        let dir = root.join(format!("tuning{i}"));
        if !dir.join("truth.jsonl").exists() && !render_set_clip(clip, 1, &dir) {
            continue;
        }
        let truth = read_truth(&dir);
        let (init_frame, _) = initial_frame_and_height(&dir, &truth);
        let score = |extra: &str, tag: &str| {
            let (take, _) = convert_with(&dir, "plausible", "fit", extra, tag);
            take_mpjpe(&truth, init_frame, &take).mean_cm
        };
        let mut row = Vec::new();
        for (k, m) in MARGINS.iter().enumerate() {
            row.push(score(
                &format!("depth_sign_margin_legs = {m}\n"),
                &format!("-legs{k}"),
            ));
        }
        for (k, m) in MARGINS.iter().enumerate().skip(1) {
            row.push(score(
                &format!("depth_sign_margin_arms = {m}\n"),
                &format!("-arms{k}"),
            ));
        }
        let (zero, _) = convert(&dir, "zero", "fit");
        row.push(take_mpjpe(&truth, init_frame, &zero).mean_cm);
        rows.push((clip.name.to_string(), row));
    }
    print_sweep(
        &format!("MPJPE cm: legs margin {MARGINS:?} (arms 0), then arms margin {:?} (legs 0), then depth 0", &MARGINS[1..]),
        &rows,
    );
    let columns = rows.first().map_or(0, |r| r.1.len());
    let losses: Vec<usize> = (0..columns.saturating_sub(1))
        .map(|c| rows.iter().filter(|r| r.1[c] > r.1[columns - 1]).count())
        .collect();
    println!("recordings worse than depth 0, per column: {losses:?}");
}

/// The variants of `accuracy::motion_sweep`: (group, name, TOML after the
/// `[solve]` keys).
const MOTION_VARIANTS: &[(&str, &str, &str)] = &[
    ("foot", "no lock", "[solve.foot_lock]\nenabled = false\n"),
    ("foot", "default", ""),
    (
        "foot",
        "speed 15",
        "[solve.foot_lock]\nlock_speed_cm_s = 15.0\n",
    ),
    (
        "foot",
        "speed 60",
        "[solve.foot_lock]\nlock_speed_cm_s = 60.0\n",
    ),
    (
        "foot",
        "still 0.033",
        "[solve.foot_lock]\nstill_s = 0.033\n",
    ),
    ("foot", "still 0.2", "[solve.foot_lock]\nstill_s = 0.2\n"),
    ("foot", "floor 4", "[solve.foot_lock]\nfloor_cm = 4.0\n"),
    ("foot", "floor 15", "[solve.foot_lock]\nfloor_cm = 15.0\n"),
    ("foot", "release 2", "[solve.foot_lock]\nrelease_cm = 2.0\n"),
    ("legs", "legs deadband 0.95", "limb_deadband_legs = 0.95\n"),
    ("legs", "legs deadband 0.9", "limb_deadband_legs = 0.9\n"),
    ("legs", "legs deadband 0.85", "limb_deadband_legs = 0.85\n"),
    ("legs", "legs deadband 0.8", "limb_deadband_legs = 0.8\n"),
    ("legs", "legs deadband 0.7", "limb_deadband_legs = 0.7\n"),
    (
        "legs",
        "legs depth 0 (deadband 0.51)",
        "limb_deadband_legs = 0.51\n",
    ),
    (
        "foot",
        "release 15",
        "[solve.foot_lock]\nrelease_cm = 15.0\n",
    ),
    ("trunk", "default", ""),
    ("trunk", "trunk yaw", "trunk = \"yaw\"\n"),
];

/// One Euro settings of `accuracy::motion_sweep`'s "filter" group:
/// (min_cutoff_hz, beta) of both filters (d_cutoff 1 Hz, the paper's).
const ONE_EURO_GRID: &[(f32, f32)] = &[
    (0.3, 0.03),
    (0.3, 0.05),
    (0.5, 0.0),
    (0.5, 0.02),
    (0.5, 0.03),
    (0.5, 0.05),
    (0.5, 0.1),
    (0.7, 0.03),
    (1.0, 0.0),
    (1.0, 0.01),
    (1.0, 0.03),
    (1.0, 0.1),
    (1.0, 0.3),
    (2.0, 0.03),
    (2.0, 0.1),
    (4.0, 0.03),
    (8.0, 0.0),
];

/// Jitter against lag on the tuning set only (`mocapd::eval::sets`): the
/// `fit` takes through `mocapd convert` per foot-lock setting (group
/// "foot") and per One Euro setting (group "filter"), each row the mean
/// over the recordings of MPJPE (cm), acceleration error (cm/frame²), lag
/// (frames), foot skate (cm/s) and how many recordings meet the skate
/// target: `cargo test --release --test it accuracy::motion_sweep --
/// --ignored --nocapture` (`MOCAPD_SWEEP=foot` or `filter`, default both;
/// `trunk` compares the trunk rules; `MOCAPD_VARIANTS`: comma-separated
/// parts of the variants' names to run;
/// `MOCAPD_SWEEP_DIR=DIR` keeps the renders).
#[test]
#[ignore = "long measurement; prints the foot-lock and One Euro sweeps on the tuning set"]
fn motion_sweep() {
    use mocapd::eval::sets::{TARGET_FOOT_SKATE_CM_PER_S, TUNING_SET};
    let groups = std::env::var("MOCAPD_SWEEP").unwrap_or_else(|_| "foot,filter".into());
    let mut variants: Vec<(String, String)> = MOTION_VARIANTS
        .iter()
        .filter(|(group, _, _)| groups.split(',').any(|g| g == *group))
        .map(|(_, name, toml)| (name.to_string(), toml.to_string()))
        .collect();
    if groups.split(',').any(|g| g == "filter") {
        for (min_cutoff, beta) in ONE_EURO_GRID {
            let table = |name: &str| {
                format!("[solve.{name}]\nkind = \"one_euro\"\nmin_cutoff_hz = {min_cutoff}\nbeta = {beta}\nd_cutoff_hz = 1.0\n")
            };
            variants.push((
                format!("one euro {min_cutoff} Hz, beta {beta}"),
                format!("{}{}", table("filter"), table("depth_filter")),
            ));
        }
        let none = "[solve.filter]\nkind = \"none\"\n[solve.depth_filter]\nkind = \"none\"\n";
        variants.push(("no filter".into(), none.into()));
    }
    if let Ok(only) = std::env::var("MOCAPD_VARIANTS") {
        variants.retain(|(name, _)| only.split(',').any(|o| name.contains(o)));
    }
    let (_keep, root) = sweep_root();
    let mut sums = vec![[0.0f32; 5]; variants.len()];
    let mut skate_rows = Vec::new();
    let mut mpjpe_rows = Vec::new();
    let mut count = 0usize;
    for (i, clip) in TUNING_SET.iter().enumerate() {
        let dir = root.join(format!("tuning{i}"));
        if !dir.join("truth.jsonl").exists() && !render_set_clip(clip, 1, &dir) {
            continue;
        }
        let truth = SetTruth::read(&dir);
        let mut skates = Vec::new();
        let mut mpjpes = Vec::new();
        for (k, (_, toml)) in variants.iter().enumerate() {
            let (take, _) = convert_with(&dir, "plausible", "fit", toml, &format!("-motion{k}"));
            let m = take_motion(&truth, &take_joints(&take));
            let met = f32::from(u8::from(m.skate_cm_s <= TARGET_FOOT_SKATE_CM_PER_S));
            for (sum, v) in
                sums[k]
                    .iter_mut()
                    .zip([m.mpjpe_cm, m.accel_cm, m.lag_frames, m.skate_cm_s, met])
            {
                *sum += v;
            }
            skates.push(m.skate_cm_s);
            mpjpes.push(m.mpjpe_cm);
        }
        skate_rows.push((clip.name.to_string(), skates));
        mpjpe_rows.push((clip.name.to_string(), mpjpes));
        count += 1;
    }
    print_sweep(
        "foot skate cm/s per recording, one column per variant",
        &skate_rows,
    );
    print_sweep(
        "MPJPE cm per recording, one column per variant",
        &mpjpe_rows,
    );
    println!("\nmeans over {count} tuning recordings:");
    println!("| variant | MPJPE cm | accel cm/frame² | lag frames | foot skate cm/s | skate target met |");
    println!("|---|---|---|---|---|---|");
    for ((name, _), sum) in variants.iter().zip(&sums) {
        let n = count.max(1) as f32;
        println!(
            "| {name} | {:.2} | {:.3} | {:.2} | {:.2} | {:.0} |",
            sum[0] / n,
            sum[1] / n,
            sum[2] / n,
            sum[3] / n,
            sum[4]
        );
    }
}
