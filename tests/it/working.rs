//! The working width (issue 19): a 1280×720 recording is segmented and
//! tracked at 640×360, and every output is back in the input's pixels.
//! A wrong scale anywhere (points halved, masks at the working size)
//! fails here by far more than the tolerances.

use std::path::Path;
use std::process::Command;

use mocapd::eval::track2d::{read_truth, truth_points};
use mocapd::skeleton::Joint;
use opencv::imgcodecs;
use opencv::prelude::*;

use crate::util::{mocapd, stderr_of};

// The benches' MJPEG encoding, the same for the tests.
#[path = "../bench/common.rs"]
mod common;
use common::mjpeg;

/// Frames rendered: 0.5 s of background, the 1 s held T-pose and the
/// start of the motion.
const FRAMES: &str = "60";

/// Mean 2D error allowed, fraction of body height: the held pose and the
/// first motion track within about 1 % at 640×480 (README); a point at
/// half or double its place would be 20–50 % off.
const MAX_TRACK_ERROR: f32 = 0.03;

/// Least IoU of a written mask with the true silhouette (the segmenter's
/// IoU is 0.97–0.98 at 640×480; a mask at the working size would not
/// even have the input's size).
const MIN_MASK_IOU: f64 = 0.9;

fn render(dir: &Path) {
    let out = mocapd(&[
        "synth",
        "--builtin",
        "demo",
        "--start-pose",
        "t",
        "--size",
        "1280x720",
        "--max-frames",
        FRAMES,
        "--out",
        dir.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(out.status.success(), "synth: {}", stderr_of(&out));
}

/// Mean 2D error of a `--track-out` file against the truth, in fractions
/// of the body height (head top to toes at the initial frame).
fn track_error(dir: &Path, track: &Path) -> f32 {
    let truth = read_truth(&dir.join("truth.jsonl")).expect("truth");
    let init: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("init.json")).expect("init"))
            .expect("json");
    let tips = &truth[init["frame"].as_u64().expect("frame") as usize].tips;
    let y = |name: &str| tips[name][1].as_f64().expect("y") as f32;
    let height = y("LeftToeTip").max(y("RightToeTip")) - y("HeadTop");
    let (mut sum, mut n) = (0.0, 0);
    for line in std::fs::read_to_string(track).expect("track").lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("line");
        let true_2d =
            truth_points(&truth[v["frame"].as_u64().expect("frame") as usize]).expect("truth");
        for j in Joint::ALL {
            let p = &v["points"][j.name()];
            let p = glam::Vec2::new(
                p[0].as_f64().expect("x") as f32,
                p[1].as_f64().expect("y") as f32,
            );
            sum += p.distance(true_2d[j.index()]) / height;
            n += 1;
        }
    }
    assert!(n > 0, "an empty track");
    sum / n as f32
}

fn iou(a: &Mat, b: &Mat) -> f64 {
    let (a, b) = (a.data_bytes().expect("a"), b.data_bytes().expect("b"));
    let both = a.iter().zip(b).filter(|(x, y)| **x > 0 && **y > 0).count();
    let either = a.iter().zip(b).filter(|(x, y)| **x > 0 || **y > 0).count();
    both as f64 / either.max(1) as f64
}

fn check_outputs(dir: &Path, video: &Path, label: &str) {
    let out_dir = dir.join(format!("out-{label}"));
    std::fs::create_dir_all(&out_dir).expect("out dir");
    let track = out_dir.join("track.jsonl");
    let masks = out_dir.join("masks");
    let segments = out_dir.join("segments.jsonl");
    let out = mocapd(&[
        "convert",
        video.to_str().expect("utf-8"),
        "--init",
        dir.join("init.json").to_str().expect("utf-8"),
        "--out",
        out_dir.join("take.bvh").to_str().expect("utf-8"),
        "--track-out",
        track.to_str().expect("utf-8"),
        "--masks-out",
        masks.to_str().expect("utf-8"),
        "--segments-out",
        segments.to_str().expect("utf-8"),
        "-q",
    ]);
    assert!(out.status.success(), "{label}: {}", stderr_of(&out));
    let error = track_error(dir, &track);
    assert!(
        error < MAX_TRACK_ERROR,
        "{label}: mean 2D error {:.2} % of height",
        100.0 * error
    );
    // The last frame's mask: the input's size, on the true silhouette.
    let last = FRAMES.parse::<u32>().expect("frames") - 1;
    let name = format!("{last:05}.png");
    let read = |path: &Path| {
        imgcodecs::imread(path.to_str().expect("utf-8"), imgcodecs::IMREAD_GRAYSCALE)
            .expect("mask reads")
    };
    let written = read(&masks.join(&name));
    assert_eq!((written.cols(), written.rows()), (1280, 720), "{label}");
    let truth = read(&dir.join("masks").join(&name));
    let overlap = iou(&written, &truth);
    assert!(overlap > MIN_MASK_IOU, "{label}: mask IoU {overlap:.3}");
    // Segment centroids in the input's pixels: the person stands in the
    // middle of the 1280-pixel-wide image.
    let text = std::fs::read_to_string(&segments).expect("segments");
    let record: serde_json::Value =
        serde_json::from_str(text.lines().last().expect("a line")).expect("json");
    let x = record["centroid"][0].as_f64().expect("centroid x");
    assert!((560.0..720.0).contains(&x), "{label}: centroid x {x}");
}

#[test]
fn a_720p_recording_is_worked_on_at_640_and_answered_in_its_own_pixels() {
    let dir = tempfile::tempdir().expect("tempdir");
    render(dir.path());
    // H.264 (the libav reader) and MJPEG (libjpeg's reduced decoding).
    check_outputs(dir.path(), &dir.path().join("video.mp4"), "h264");
    check_outputs(dir.path(), &mjpeg(dir.path()), "mjpeg");
}

/// The same 720p recording as MJPEG, played as a live camera
/// (`--source camera-replay:`): the live path (negotiation, MJPEG decoded
/// at the working size, the drop-oldest edge) tracks it as `convert` does,
/// in the input's pixels.
#[test]
fn a_720p_mjpeg_camera_is_worked_on_at_640_through_the_live_path() {
    crate::daemon::share_the_machine();
    let dir = tempfile::tempdir().expect("tempdir");
    render(dir.path());
    let avi = mjpeg(dir.path());
    let track = dir.path().join("track.jsonl");
    let child = Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args(["run", "--no-api", "--no-stream", "--source"])
        .arg(format!("camera-replay:{}", avi.display()))
        .arg("--init")
        .arg(dir.path().join("init.json"))
        .arg("--track-out")
        .arg(&track)
        .arg("--record")
        .arg(dir.path().join("takes"))
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("mocapd run starts");
    // One pass of the 2 s recording and a little more: the camera loops.
    std::thread::sleep(std::time::Duration::from_millis(3500));
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let out = child.wait_with_output().expect("mocapd run exits");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{:?}: {stdout}", out.status);
    assert!(stdout.contains("camera: "), "{stdout}");
    // The first pass only: the frame numbers of later passes go on.
    let frames: u64 = FRAMES.parse().expect("frames");
    let first_pass: String = std::fs::read_to_string(&track)
        .expect("track")
        .lines()
        .filter(|line| {
            let v: serde_json::Value = serde_json::from_str(line).expect("line");
            v["frame"].as_u64().is_some_and(|f| f < frames)
        })
        .map(|line| format!("{line}\n"))
        .collect();
    assert!(first_pass.lines().count() >= 20, "{first_pass}");
    let first_pass_track = dir.path().join("first-pass.jsonl");
    std::fs::write(&first_pass_track, first_pass).expect("write");
    let error = track_error(dir.path(), &first_pass_track);
    assert!(
        error < MAX_TRACK_ERROR,
        "camera replay: mean 2D error {:.2} % of height",
        100.0 * error
    );
}

/// A camera replay of a missing file or of a video that is not Motion JPEG
/// is refused before the run starts, naming the file.
#[test]
fn a_camera_replay_of_a_missing_or_non_mjpeg_file_is_a_clear_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("missing.avi");
    let h264 = crate::daemon::recording(dir.path(), 20).join("video.mp4");
    for (video, why) in [(&missing, "cannot open"), (&h264, "Motion JPEG")] {
        let source = format!("camera-replay:{}", video.display());
        let out = mocapd(&["run", "--no-api", "--no-stream", "--source", &source]);
        let stderr = stderr_of(&out);
        assert!(!out.status.success(), "{source}: {stderr}");
        assert!(
            stderr.contains(&video.display().to_string()) && stderr.contains(why),
            "{source}: {stderr}"
        );
    }
}
