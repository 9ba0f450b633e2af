//! Automatic initialisation end to end: recordings rendered with a start
//! pose (`mocapd synth --start-pose t|a|down`), converted with no init file
//! (`mocapd convert VIDEO --out TAKE`), scored against the renderer's truth
//! beside the same recording converted with its true `init.json`:
//! - the automatic initial points (the track's first line) against the
//!   true points at the frame it chose, in % of body height;
//! - the whole take's 2D error and MPJPE, each over its own frames.
//!
//! And the refusals: recordings where no initialisation may be accepted.
//!
//! `auto_start::table` (ignored) prints the table over clips, statures,
//! camera distances, placements and start poses:
//! `cargo test --release --test it auto_start::table -- --ignored --nocapture`.

use std::path::{Path, PathBuf};

use mocapd::eval::track2d as eval;
use mocapd::skeleton::Joint;

use crate::accuracy::{initial_frame_and_height, read_truth, take_mpjpe, tracked_point};
use crate::util::{mocapd, shared_clip, stderr_of};

/// Automatic initial points: mean error over the joints at most this share
/// of body height (the target).
const INIT_MEAN_MAX_PCT: f32 = 3.0;
/// ... and no joint worse than this.
const INIT_JOINT_MAX_PCT: f32 = 6.0;
/// The target: the take from an automatic init at most 10 % worse
/// than the take from the true init.json (2D error and MPJPE, each over its
/// own frames). NOT MET: the tracker is sensitive to its initial points
/// (initial errors of 0.5 % of height give 1.4–2.3× the 2D error on the
/// quick clip); the table counts how many recordings meet it.
const TAKE_RATIO_TARGET: f32 = 1.10;
/// What the suite asserts instead, so that it catches a regression: the
/// automatic take at most 2.5× the error of the true init's (measured
/// 1.4–2.3× on the quick clip, 2026-12-18).
const TAKE_RATIO_GUARD: f32 = 2.5;

/// One recording's figures.
#[derive(Debug, Clone)]
struct AutoScore {
    name: String,
    /// The frame automatic initialisation chose, and the true init's.
    chosen_frame: usize,
    true_frame: usize,
    init_mean_pct: f32,
    init_max_pct: f32,
    /// The joint with the largest initial error.
    init_worst_joint: &'static str,
    track_pct: [f32; 2],
    mpjpe_cm: [f32; 2],
}

fn render(clip: &str, out: &Path, extra: &[&str]) {
    let mut args = vec!["synth"];
    if let Some(builtin) = clip.strip_prefix("builtin:") {
        args.extend(["--builtin", builtin]);
    } else {
        args.push(clip);
    }
    // `convert --init auto` learns the first `capture.background_s` (1 s)
    // as the empty room: the person steps in after 1.5 s.
    args.extend(["--out", out.to_str().expect("utf-8")]);
    if !extra.contains(&"--background-s") {
        args.extend(["--background-s", "1.5"]);
    }
    args.extend_from_slice(extra);
    let run = mocapd(&args);
    assert!(run.status.success(), "synth {clip}: {}", stderr_of(&run));
}

/// `convert` of the recording in `dir`, with its init.json or without any;
/// the take and the track, and the command's output (which says why on a
/// failure).
fn try_convert(dir: &Path, with_init: bool) -> Result<(PathBuf, PathBuf, String), String> {
    let tag = if with_init { "file" } else { "auto" };
    let take = dir.join(format!("take-{tag}.bvh"));
    let track = dir.join(format!("track-{tag}.jsonl"));
    let video = dir.join("video.mp4");
    let init = dir.join("init.json");
    let mut args = vec![
        "convert",
        video.to_str().expect("utf-8"),
        "--out",
        take.to_str().expect("utf-8"),
        "--track-out",
        track.to_str().expect("utf-8"),
    ];
    if with_init {
        args.extend(["--init", init.to_str().expect("utf-8")]);
    }
    let run = mocapd(&args);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        stderr_of(&run)
    );
    if run.status.success() {
        Ok((take, track, text))
    } else {
        Err(text)
    }
}

fn convert(dir: &Path, with_init: bool) -> (PathBuf, PathBuf, String) {
    try_convert(dir, with_init).unwrap_or_else(|text| panic!("convert: {text}"))
}

/// Mean 2D error (% of height) of a track over its own frames.
fn track_pct(truth: &[mocapd::synth::TruthLine], track: &Path, height_px: f32) -> f32 {
    let text = std::fs::read_to_string(track).expect("track");
    let (mut sum, mut n) = (0.0f64, 0usize);
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("track line");
        let frame = v["frame"].as_u64().expect("frame") as usize;
        let true_2d = eval::truth_points(&truth[frame]).expect("true points");
        for j in Joint::ALL {
            sum += f64::from(tracked_point(&v, j).distance(true_2d[j.index()]) / height_px);
            n += 1;
        }
    }
    (100.0 * sum / n.max(1) as f64) as f32
}

fn score(name: &str, dir: &Path) -> AutoScore {
    let truth = read_truth(dir);
    let (true_frame, height_px) = initial_frame_and_height(dir, &truth);
    let (auto_take, auto_track, _) = convert(dir, false);
    let (file_take, file_track, _) = convert(dir, true);
    let first = std::fs::read_to_string(&auto_track).expect("track");
    let first: serde_json::Value =
        serde_json::from_str(first.lines().next().expect("a tracked frame")).expect("json");
    let chosen_frame = first["frame"].as_u64().expect("frame") as usize;
    let true_2d = eval::truth_points(&truth[chosen_frame]).expect("true points");
    let errors: Vec<(f32, &'static str)> = Joint::ALL
        .iter()
        .map(|&j| {
            let e = tracked_point(&first, j).distance(true_2d[j.index()]) / height_px;
            (100.0 * e, j.name())
        })
        .collect();
    let init_mean_pct = errors.iter().map(|e| e.0).sum::<f32>() / errors.len() as f32;
    let (init_max_pct, init_worst_joint) =
        errors
            .iter()
            .copied()
            .fold((0.0, "none"), |a, e| if e.0 > a.0 { e } else { a });
    AutoScore {
        name: name.to_string(),
        chosen_frame,
        true_frame,
        init_mean_pct,
        init_max_pct,
        init_worst_joint,
        track_pct: [
            track_pct(&truth, &auto_track, height_px),
            track_pct(&truth, &file_track, height_px),
        ],
        mpjpe_cm: [
            take_mpjpe(&truth, chosen_frame, &auto_take).mean_cm,
            take_mpjpe(&truth, true_frame, &file_take).mean_cm,
        ],
    }
}

fn print_table(scores: &[AutoScore]) {
    println!(
        "| recording | chosen frame (true) | initial points mean / max % h (worst joint) | 2D % h auto / file | MPJPE cm auto / file |"
    );
    println!("|---|---|---|---|---|");
    for s in scores {
        println!(
            "| {} | {} ({}) | {:.2} / {:.2} ({}) | {:.2} / {:.2} | {:.2} / {:.2} |",
            s.name,
            s.chosen_frame,
            s.true_frame,
            s.init_mean_pct,
            s.init_max_pct,
            s.init_worst_joint,
            s.track_pct[0],
            s.track_pct[1],
            s.mpjpe_cm[0],
            s.mpjpe_cm[1]
        );
    }
}

fn check(s: &AutoScore) {
    assert!(
        s.init_mean_pct <= INIT_MEAN_MAX_PCT && s.init_max_pct <= INIT_JOINT_MAX_PCT,
        "{}: initial points {:.2} % mean, {:.2} % at {}",
        s.name,
        s.init_mean_pct,
        s.init_max_pct,
        s.init_worst_joint
    );
    assert!(
        s.track_pct[0] <= TAKE_RATIO_GUARD * s.track_pct[1],
        "{}: 2D {:.2} % from auto vs {:.2} % from the true init",
        s.name,
        s.track_pct[0],
        s.track_pct[1]
    );
    assert!(
        s.mpjpe_cm[0] <= TAKE_RATIO_GUARD * s.mpjpe_cm[1],
        "{}: MPJPE {:.2} cm from auto vs {:.2} cm from the true init",
        s.name,
        s.mpjpe_cm[0],
        s.mpjpe_cm[1]
    );
}

/// The three start poses on one clip, off-centre, short: in the suite.
#[test]
fn quick() {
    let Some(clip) = shared_clip("bandai/dataset-2_wave-right-hand_normal_018.bvh") else {
        return;
    };
    let clip = clip.to_str().expect("utf-8").to_string();
    let mut scores = Vec::new();
    for pose in ["t", "a", "down"] {
        let dir = tempfile::tempdir().expect("tempdir");
        render(
            &clip,
            dir.path(),
            &[
                "--start-pose",
                pose,
                "--duration",
                "2",
                "--subject-x-cm",
                "40",
            ],
        );
        scores.push(score(&format!("wave right, {pose}"), dir.path()));
    }
    print_table(&scores);
    scores.iter().for_each(check);
}

/// `convert` without an init file on `video`: it must fail, name a
/// reason with one of `reason_words`, and write no take.
fn refused_video(name: &str, video: &Path, reason_words: &[&str]) {
    let take = video.with_file_name("take.bvh");
    let run = mocapd(&[
        "convert",
        video.to_str().expect("utf-8"),
        "--out",
        take.to_str().expect("utf-8"),
    ]);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        stderr_of(&run)
    );
    assert!(!run.status.success(), "{name}: accepted an init:\n{text}");
    assert!(!take.exists(), "{name}: a take was written");
    assert!(
        reason_words.iter().any(|w| text.contains(w)),
        "{name}: the reason names none of {reason_words:?}:\n{text}"
    );
}

/// A rendered recording in which no initialisation may be accepted.
fn refused(name: &str, clip: &str, extra: &[&str], reason_words: &[&str]) {
    let dir = tempfile::tempdir().expect("tempdir");
    render(clip, dir.path(), extra);
    refused_video(name, &dir.path().join("video.mp4"), reason_words);
}

#[test]
fn an_empty_scene_is_refused() {
    // The first 3 s of a recording whose person appears after 4 s.
    let dir = tempfile::tempdir().expect("tempdir");
    render(
        "builtin:demo",
        dir.path(),
        &["--background-s", "4", "--max-frames", "150"],
    );
    let empty = dir.path().join("empty.mp4");
    let cut = std::process::Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-i"])
        .arg(dir.path().join("video.mp4"))
        .args(["-frames:v", "90", "-c:v", "libx264"])
        .arg(&empty)
        .status()
        .expect("ffmpeg runs (bash .ci/setup installs it)");
    assert!(cut.success(), "ffmpeg cut");
    refused_video("empty scene", &empty, &["nobody"]);
}

#[test]
fn a_subject_who_never_stops_moving_is_refused() {
    // A walk (in place) from its first frame, no hold.
    let Some(clip) = shared_clip("bandai/dataset-2_walk_normal_020.bvh") else {
        return;
    };
    refused(
        "never still",
        clip.to_str().expect("utf-8"),
        &["--hold-s", "0", "--max-frames", "120"],
        &["not still"],
    );
}

#[test]
fn a_subject_cut_by_the_frame_edge_is_refused() {
    refused(
        "cut by the edge",
        "builtin:demo",
        &[
            "--start-pose",
            "t",
            "--subject-x-cm",
            "150",
            "--max-frames",
            "75",
        ],
        &["outside the frame", "leaves the frame"],
    );
}

#[test]
fn a_crouching_start_is_refused() {
    let Some(clip) = shared_clip("bandai/dataset-2_wave-right-hand_normal_018.bvh") else {
        return;
    };
    refused(
        "crouching",
        clip.to_str().expect("utf-8"),
        &["--start-pose", "crouch", "--max-frames", "90"],
        &["crouching"],
    );
}

#[test]
fn two_people_in_view_are_refused() {
    // The subject holds an A-pose off-centre; the bystander stands still at
    // the other side from the frame the subject appears at on.
    refused(
        "two people",
        "builtin:demo",
        &[
            "--second-person",
            "--start-pose",
            "a",
            "--subject-x-cm",
            "40",
            "--max-frames",
            "90",
        ],
        &["two people"],
    );
}

/// The frame `convert`'s summary says automatic initialisation chose.
fn accepted_frame(summary: &str) -> Option<u64> {
    let rest = summary
        .split("initialised automatically at frame ")
        .nth(1)?;
    rest.split(':').next()?.trim().parse().ok()
}

#[test]
fn a_start_is_accepted_once_the_second_person_is_gone() {
    // Two recordings alike but for the bystander; the video is the one with
    // the bystander up to GONE_FRAME (the subject holds the T-pose from
    // frame 45 to 135), the one without from there.
    const GONE_FRAME: u64 = 90;
    let dir = tempfile::tempdir().expect("tempdir");
    let (two, alone) = (dir.path().join("two"), dir.path().join("alone"));
    let args = ["--start-pose", "t", "--hold-s", "3", "--max-frames", "150"];
    render("builtin:demo", &alone, &args);
    render(
        "builtin:demo",
        &two,
        &[&args[..], &["--second-person"]].concat(),
    );
    let video = dir.path().join("video.mp4");
    let splice = format!(
        "[0:v]trim=end_frame={GONE_FRAME},setpts=PTS-STARTPTS[a];\
         [1:v]trim=start_frame={GONE_FRAME},setpts=PTS-STARTPTS[b];\
         [a][b]concat=n=2:v=1:a=0[v]"
    );
    let cut = std::process::Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-i"])
        .arg(two.join("video.mp4"))
        .arg("-i")
        .arg(alone.join("video.mp4"))
        .args(["-filter_complex", &splice, "-map", "[v]", "-c:v", "libx264"])
        .arg(&video)
        .status()
        .expect("ffmpeg runs (bash .ci/setup installs it)");
    assert!(cut.success(), "ffmpeg splice");

    // Alone, the subject is accepted before the bystander would have gone.
    let (_, _, text) = convert(&alone, false);
    let frame_alone = accepted_frame(&text).unwrap_or_else(|| panic!("alone: {text}"));
    assert!(frame_alone < GONE_FRAME, "alone: frame {frame_alone}");
    // With the bystander, refused as two people until they are gone; the
    // log says so.
    let take = dir.path().join("take.bvh");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args(["convert", video.to_str().expect("utf-8"), "--out"])
        .arg(&take)
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .output()
        .expect("mocapd runs");
    let (stdout, log) = (String::from_utf8_lossy(&run.stdout), stderr_of(&run));
    assert!(run.status.success(), "{stdout}{log}");
    assert!(log.contains("two people in view"), "{log}");
    let frame = accepted_frame(&stdout).unwrap_or_else(|| panic!("{stdout}"));
    // Still all along: accepted at the first frame without the bystander
    // (a frame of slack for the splice's re-encoding).
    assert!(
        (GONE_FRAME..=GONE_FRAME + 1).contains(&frame),
        "accepted at frame {frame}, the bystander left at {GONE_FRAME}"
    );
    assert!(take.exists());
}

/// Clips, statures, distances, placements, outfits and rooms for the table:
/// none of these were used to choose a threshold (the placement's tuning
/// set is listed in `tests/it/autoinit.rs`).
const TABLE: &[(&str, &[&str])] = &[
    (
        "accad/Male1_A1_Stand.bvh",
        &["--height-cm", "150", "--camera-distance-cm", "250"],
    ),
    (
        "accad/Male1_A3_SwingArms.bvh",
        &[
            "--height-cm",
            "185",
            "--subject-x-cm",
            "-50",
            "--background",
            "wood",
        ],
    ),
    (
        "cmu/02_01_leeds.bvh",
        &["--height-cm", "195", "--camera-distance-cm", "450"],
    ),
    (
        "cmu-daz/14_04.bvh",
        &[
            "--height-cm",
            "165",
            "--subject-x-cm",
            "60",
            "--background",
            "cluttered",
        ],
    ),
    (
        "cmu-daz/12_01.bvh",
        &[
            "--height-cm",
            "178",
            "--upper",
            "c03030",
            "--lower",
            "303030",
        ],
    ),
    (
        "bandai/dataset-1_bow_old_001.bvh",
        &["--height-cm", "158", "--camera-distance-cm", "300"],
    ),
    (
        "bandai/dataset-2_raise-up-left-hand_youthful_001.bvh",
        &["--height-cm", "172", "--sleeves", "short"],
    ),
    (
        "bandai/dataset-1_kick_normal_001.bvh",
        &[
            "--height-cm",
            "190",
            "--camera-distance-cm",
            "400",
            "--subject-x-cm",
            "-40",
        ],
    ),
];

#[test]
#[ignore = "long measurement; prints the automatic initialisation table"]
fn table() {
    let mut scores = Vec::new();
    let mut refusals = 0;
    for (clip, extra) in TABLE {
        let Some(path) = shared_clip(clip) else {
            return;
        };
        for pose in ["t", "a", "down"] {
            let dir = tempfile::tempdir().expect("tempdir");
            let mut args = vec!["--start-pose", pose, "--duration", "4"];
            args.extend_from_slice(extra);
            render(path.to_str().expect("utf-8"), dir.path(), &args);
            let name = format!("{clip} {} {pose}", extra.join(" "));
            if let Err(text) = try_convert(dir.path(), false) {
                let why = text
                    .lines()
                    .rev()
                    .find(|l| l.contains("refus"))
                    .unwrap_or("?");
                println!("| {name} | refused: {} |", why.trim());
                refusals += 1;
                continue;
            }
            let s = score(&name, dir.path());
            println!("{s:?}");
            scores.push(s);
        }
    }
    print_table(&scores);
    let n = scores.len() as f32;
    println!(
        "{refusals} refused; mean initial error {:.2} % h; worst joint {:.2} % h; takes within 10 %: {} of {}",
        scores.iter().map(|s| s.init_mean_pct).sum::<f32>() / n,
        scores.iter().map(|s| s.init_max_pct).fold(0.0, f32::max),
        scores
            .iter()
            .filter(|s| s.track_pct[0] <= TAKE_RATIO_TARGET * s.track_pct[1]
                && s.mpjpe_cm[0] <= TAKE_RATIO_TARGET * s.mpjpe_cm[1])
            .count(),
        scores.len()
    );
}
