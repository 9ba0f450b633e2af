//! Integration tests: synth (synthetic recordings with ground truth).

use std::path::{Path, PathBuf};

use mocapd::bvh::Bvh;
use mocapd::skeleton::{InitPoints, Joint};
use mocapd::synth::{
    demo_motion, synthesize, synthesize_bvh, SynthError, SynthOptions, SynthReport, TruthLine,
};
use opencv::core::{Mat, MatTraitConst};
use opencv::prelude::{MatTraitConstManual, VideoCaptureTrait};
use opencv::videoio::{VideoCapture, CAP_ANY};

use crate::util;

/// The shared mocap clips: `../shared/data/mocap` (see `util`), or the
/// directory in `MOCAPD_MOCAP_DIR` when testing from a checkout elsewhere.
fn mocap_dir() -> Option<PathBuf> {
    util::shared_mocap_dir().or_else(|| {
        std::env::var_os("MOCAPD_MOCAP_DIR")
            .map(PathBuf::from)
            .filter(|d| d.is_dir())
    })
}

/// One shared clip, or `None` after saying why the test is skipped.
fn clip(relative: &str) -> Option<PathBuf> {
    let path = mocap_dir()
        .map(|d| d.join(relative))
        .filter(|p| p.is_file());
    if path.is_none() {
        eprintln!("SKIPPED: ../shared/data/mocap/{relative} is absent");
    }
    path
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

#[test]
fn demo_motion_renders_with_consistent_truth() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut calls = 0;
    let report = synthesize_bvh(
        &demo_motion(),
        "demo",
        dir.path(),
        &small(1.0),
        &mut |done, total| {
            calls += 1;
            assert!(done <= total);
        },
    )
    .expect("renders");
    eprintln!("{report:?}");
    assert_eq!(calls, report.frames);
    let truth = read_truth(dir.path());
    assert_eq!(truth.len() as u64, report.frames);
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
