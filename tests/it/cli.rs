//! Integration tests: the command line as a user meets it — help, clear
//! errors with a non-zero exit and never a panic.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::util::{mocapd, stderr_of};

/// Frames in the tiny recording.
const TINY_FRAMES: u64 = 60;

/// A tiny demo recording rendered once for all CLI tests.
fn tiny_recording() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mocapd-it-cli-{}", std::process::id()));
        let out = mocapd(&[
            "synth",
            "--out",
            dir.to_str().expect("utf-8 temp path"),
            "--size",
            "320x240",
            "--max-frames",
            "60",
        ]);
        assert!(out.status.success(), "synth failed: {}", stderr_of(&out));
        dir
    })
}

fn assert_clean_failure(out: &std::process::Output, code: i32, needles: &[&str]) {
    let err = stderr_of(out);
    assert_eq!(out.status.code(), Some(code), "exit status; stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    for needle in needles {
        assert!(err.contains(needle), "stderr lacks {needle:?}: {err}");
    }
}

#[test]
fn every_command_has_help() {
    for command in ["run", "convert", "synth", "repair"] {
        let out = mocapd(&[command, "--help"]);
        assert!(out.status.success(), "{command} --help");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Usage: mocapd"), "{command}: {text}");
    }
}

#[test]
fn convert_writes_a_take_with_one_line_per_frame_from_the_initial_frame() {
    let dir = tiny_recording();
    let take = dir.join("take.bvh");
    let track = dir.join("track.jsonl");
    let segments = dir.join("segments.jsonl");
    let masks = dir.join("masks-out");
    let debug = dir.join("debug.mp4");
    let out = mocapd(&[
        "convert",
        dir.join("video.mp4").to_str().expect("utf-8"),
        "--init",
        dir.join("init.json").to_str().expect("utf-8"),
        "--out",
        take.to_str().expect("utf-8"),
        "--track-out",
        track.to_str().expect("utf-8"),
        "--segments-out",
        segments.to_str().expect("utf-8"),
        "--masks-out",
        masks.to_str().expect("utf-8"),
        "--debug-video",
        debug.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "convert failed: {}", stderr_of(&out));
    let init: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("init.json")).expect("init"))
            .expect("json");
    let init_frame = init["frame"].as_u64().expect("frame");
    let parsed = mocapd::bvh::Bvh::read_file(&take).expect("the take parses");
    assert_eq!(parsed.frame_count() as u64, TINY_FRAMES - init_frame);
    assert!((parsed.frame_time_s - 1.0 / 30.0).abs() < 1e-6);
    for joint in mocapd::skeleton::Joint::ALL {
        assert!(
            parsed.joint_index(joint.name()).is_some(),
            "{joint} missing"
        );
    }
    let lines = std::fs::read_to_string(&track).expect("track");
    let first: serde_json::Value =
        serde_json::from_str(lines.lines().next().expect("a line")).expect("json");
    assert_eq!(first["frame"].as_u64(), Some(init_frame));
    assert_eq!(lines.lines().count() as u64, TINY_FRAMES - init_frame);
    let segment_lines = std::fs::read_to_string(&segments).expect("segments");
    assert_eq!(
        segment_lines.lines().count() as u64,
        TINY_FRAMES - init_frame
    );
    let last: serde_json::Value =
        serde_json::from_str(segment_lines.lines().last().expect("a line")).expect("json");
    assert_eq!(last["frame"].as_u64(), Some(TINY_FRAMES - 1));
    assert!(last["centroid"].is_array(), "{last}");
    let mask_names: Vec<String> = std::fs::read_dir(&masks)
        .expect("masks dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(mask_names.len() as u64, TINY_FRAMES - init_frame);
    assert!(
        mask_names.contains(&format!("{init_frame:05}.png")),
        "{mask_names:?}"
    );
    let summary = String::from_utf8_lossy(&out.stdout);
    assert!(
        summary.contains("ms/frame") && summary.contains("take.bvh"),
        "{summary}"
    );
}

#[test]
fn missing_and_corrupt_inputs_are_named() {
    let dir = tiny_recording();
    let init = dir.join("init.json");
    let init = init.to_str().expect("utf-8");
    let out = mocapd(&[
        "convert",
        "/nonexistent/clip.mp4",
        "--init",
        init,
        "--out",
        "/tmp/x.bvh",
    ]);
    assert_clean_failure(&out, 1, &["/nonexistent/clip.mp4"]);

    let corrupt = dir.join("corrupt.mp4");
    std::fs::write(&corrupt, b"this is not a video at all").expect("write");
    let corrupt = corrupt.to_str().expect("utf-8");
    let out = mocapd(&["convert", corrupt, "--init", init, "--out", "/tmp/x.bvh"]);
    assert_clean_failure(&out, 1, &["corrupt.mp4"]);

    let out = mocapd(&["synth", "/nonexistent/motion.bvh", "--out", "/tmp/never"]);
    assert_clean_failure(&out, 1, &["/nonexistent/motion.bvh"]);

    let out = mocapd(&["repair", "/nonexistent/take.bvh"]);
    assert_clean_failure(&out, 1, &["/nonexistent/take.bvh"]);
}

#[test]
fn bad_config_is_named_with_its_key() {
    let dir = tiny_recording();
    let config = dir.join("bad.toml");
    std::fs::write(&config, "[subject]\nheigth_cm = 170\n").expect("write");
    let out = convert_with(
        dir,
        &dir.join("init.json"),
        &["--config", config.to_str().expect("utf-8")],
    );
    assert_clean_failure(&out, 1, &["bad.toml", "heigth_cm"]);

    std::fs::write(
        &config,
        "[subject]\nheight_cm = 17000\n[pipeline]\nqueue_capacity = 0\n",
    )
    .expect("write");
    let out = convert_with(
        dir,
        &dir.join("init.json"),
        &["--config", config.to_str().expect("utf-8")],
    );
    assert_clean_failure(&out, 1, &["subject.height_cm", "pipeline.queue_capacity"]);
}

#[test]
fn malformed_init_points_are_named() {
    let dir = tiny_recording();
    let good: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("init.json")).expect("read"))
            .expect("json");

    let mut missing = good.clone();
    missing["points"]
        .as_object_mut()
        .expect("points")
        .remove("LeftFoot");
    let out = convert_with_init(dir, "missing.json", &missing.to_string());
    assert_clean_failure(&out, 1, &["missing.json", "LeftFoot"]);

    // JSON has no NaN: a NaN written by a careless tool is a syntax error.
    let nan = good
        .to_string()
        .replacen(&good["points"]["Head"][0].to_string(), "NaN", 1);
    let out = convert_with_init(dir, "nan.json", &nan);
    assert_clean_failure(&out, 1, &["nan.json"]);

    let mut outside = good.clone();
    outside["points"]["RightHand"] = serde_json::json!([5000.0, 10.0]);
    let out = convert_with_init(dir, "outside.json", &outside.to_string());
    assert_clean_failure(&out, 1, &["outside.json", "RightHand", "outside"]);

    let mut late = good;
    late["frame"] = serde_json::json!(100000);
    let out = convert_with_init(dir, "late.json", &late.to_string());
    assert_clean_failure(&out, 1, &["late.json", "frame"]);
}

#[test]
fn unknown_source_is_a_usage_error() {
    let out = mocapd(&["run", "--source", "rtsp://camera", "--init", "x.json"]);
    assert_clean_failure(&out, 1, &["rtsp://camera", "file:PATH"]);
}

fn convert_with(dir: &Path, init: &Path, extra: &[&str]) -> std::process::Output {
    let video = dir.join("video.mp4");
    let mut args = vec![
        "convert",
        video.to_str().expect("utf-8"),
        "--init",
        init.to_str().expect("utf-8"),
        "--out",
        "/tmp/mocapd-never.bvh",
    ];
    args.extend_from_slice(extra);
    mocapd(&args)
}

fn convert_with_init(dir: &Path, name: &str, text: &str) -> std::process::Output {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write init");
    convert_with(dir, &path, &[])
}
