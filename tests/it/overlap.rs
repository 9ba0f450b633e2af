//! The seed paper's failure cases on built-in motions (`mocapd synth
//! --builtin`): D, both hands crossing in front of the face, and E, the
//! legs crossing. After the overlap ends, left and right must keep their
//! identity and the tracker must be back on the true points within one
//! second.

use std::path::Path;

use glam::Vec2;
use mocapd::eval::track2d as eval;
use mocapd::skeleton::Joint;

use crate::util::{mocapd, stderr_of};

/// Two hands "overlap" in the image (with each other or the face) while
/// closer than this share of the body height: about two hand widths.
const HANDS_OVERLAP_OF_HEIGHT: f32 = 0.12;
/// Two feet overlap while closer than this: standing, the built-in
/// skeleton's ankles are 18 cm (0.105 H) apart; a foot is 0.06 H wide.
const FEET_OVERLAP_OF_HEIGHT: f32 = 0.06;
/// Recovery window after the overlap ends (the issue: one second).
const RECOVERY_S: f64 = 1.0;
/// A recovered point is within 5 % of body height of the truth (the
/// issue's tolerance).
const RECOVERED_OF_HEIGHT: f32 = 0.05;

/// Per frame after the initial one: (frame, tracked, true) for a pair of
/// joints and the true head, and the body height in pixels.
struct PairTrack {
    frames: Vec<(usize, [Vec2; 2], [Vec2; 2], Vec2)>,
    body_height_px: f32,
    fps: f64,
}

fn track_pair(builtin: &str, tracker: &str, pair: [Joint; 2], out: &Path) -> PairTrack {
    let rec = out.join("rec");
    let run = mocapd(&[
        "synth",
        "--builtin",
        builtin,
        "--out",
        rec.to_str().expect("utf-8"),
    ]);
    assert!(run.status.success(), "synth: {}", stderr_of(&run));
    let track = out.join("track.jsonl");
    let run = mocapd(&[
        "convert",
        rec.join("video.mp4").to_str().expect("utf-8"),
        "--init",
        rec.join("init.json").to_str().expect("utf-8"),
        "--out",
        out.join("take.bvh").to_str().expect("utf-8"),
        "--track-out",
        track.to_str().expect("utf-8"),
        "--tracker",
        tracker,
    ]);
    assert!(run.status.success(), "convert: {}", stderr_of(&run));
    let truth = eval::read_truth(&rec.join("truth.jsonl")).expect("truth");
    let init = mocapd::skeleton::InitPoints::read_file(&rec.join("init.json")).expect("init");
    let at_init = &truth[init.frame as usize];
    let tip = |name: &str| {
        let v = at_init.tips[name].as_array().expect("tip");
        Vec2::new(
            v[0].as_f64().expect("x") as f32,
            v[1].as_f64().expect("y") as f32,
        )
    };
    let body_height_px = tip("LeftToeTip").y.max(tip("RightToeTip").y) - tip("HeadTop").y;
    let mut frames = Vec::new();
    for line in std::fs::read_to_string(&track).expect("track").lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("track line");
        let frame = v["frame"].as_u64().expect("frame") as usize;
        let true_points = eval::truth_points(&truth[frame]).expect("true points");
        let tracked = pair.map(|j| {
            let e = v["points"][j.name()].as_array().expect("point");
            Vec2::new(
                e[0].as_f64().expect("x") as f32,
                e[1].as_f64().expect("y") as f32,
            )
        });
        frames.push((
            frame,
            tracked,
            pair.map(|j| true_points[j.index()]),
            true_points[Joint::Head.index()],
        ));
    }
    let fps = 1.0 / (truth[1].time_s - truth[0].time_s);
    PairTrack {
        frames,
        body_height_px,
        fps,
    }
}

/// What happened after the overlap (the points with each other, and with
/// the face when `face`): (last overlapping frame, frames checked, frames
/// with both points recovered and not swapped).
fn recovery(track: &PairTrack, overlap_of_height: f32, face: bool) -> (usize, usize, usize) {
    let limit = overlap_of_height * track.body_height_px;
    let h = track.body_height_px;
    let overlapping = |truth: &[Vec2; 2], head: Vec2| {
        truth[0].distance(truth[1]) < limit
            || (face && truth.iter().any(|t| t.distance(head) < limit))
    };
    let last_overlap = track
        .frames
        .iter()
        .filter(|(_, _, truth, head)| overlapping(truth, *head))
        .map(|(f, ..)| *f)
        .max()
        .expect("the motion has an overlap");
    let from = last_overlap + (RECOVERY_S * track.fps).round() as usize;
    let checked: Vec<_> = track.frames.iter().filter(|(f, ..)| *f >= from).collect();
    let good = checked
        .iter()
        .filter(|(_, est, truth, _)| {
            (0..2).all(|i| {
                let own = est[i].distance(truth[i]);
                own < RECOVERED_OF_HEIGHT * h && own < est[i].distance(truth[1 - i])
            })
        })
        .count();
    (last_overlap, checked.len(), good)
}

fn check(case: &str, builtin: &str, pair: [Joint; 2], overlap_of_height: f32, face: bool) {
    let dir = tempfile::tempdir().expect("tempdir");
    let track = track_pair(builtin, "fit", pair, dir.path());
    let (last, checked, good) = recovery(&track, overlap_of_height, face);
    println!(
        "{case}: overlap ends at frame {last}; from {RECOVERY_S} s later, {good} of {checked} frames have both {:?} within 5 % of height and not swapped",
        pair.map(|j| j.name())
    );
    assert!(checked > 0, "{case}: no frames after the recovery window");
    assert_eq!(good, checked, "{case}: identity or recovery lost");
}

#[test]
fn hands_crossing_the_face_keep_identity_and_recover() {
    check(
        "D, hands crossing the face",
        "hands-cross-face",
        [Joint::LeftHand, Joint::RightHand],
        HANDS_OVERLAP_OF_HEIGHT,
        true,
    );
}

#[test]
fn crossing_legs_keep_identity_and_recover() {
    check(
        "E, legs crossing",
        "legs-cross",
        [Joint::LeftFoot, Joint::RightFoot],
        FEET_OVERLAP_OF_HEIGHT,
        false,
    );
}
