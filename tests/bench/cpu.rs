//! Whole-process CPU of `mocapd convert` per frame at three input sizes,
//! beside single-thread decoding alone in the same run, and the accuracy
//! at each size: `cargo bench --bench cpu` (issue 19).
//!
//! The same scenes (the built-in demo and jumping jacks, `mocapd synth`,
//! T start pose, true init.json) are rendered at 640×480, 1280×720 and
//! 1920×1080 (cached under cargo's target tmp dir) and encoded as H.264
//! (synth's own mp4) and MJPEG (`ffmpeg -c:v mjpeg -q:v 3`, AVI, the
//! webcam format). For each file:
//! - `mocapd convert FILE --init init.json`: user + sys CPU of the whole
//!   process (start-up included) from `/usr/bin/time`, per frame, median of
//!   `MOCAPD_CPU_RUNS` (default 3) runs;
//! - that figure divided by the same scene's 640×480 H.264 figure, the two
//!   converted alternately (the test machine's host changes speed within
//!   minutes: the ratio holds where either figure alone does not);
//! - `ffmpeg -threads 1 -i FILE -f null -`: the same for decoding alone;
//! - the take's 2D error (% of body height) and 3D error (MPJPE, cm) against
//!   the render's truth, beside those at 640×480 of the same scene.
//!
//! Also `mocapd convert` at the input's own size (`capture.working_width =
//! 0`) once per file, to tell what the working width costs in accuracy
//! from what the scene's framing does.

#[path = "common.rs"]
mod common;
use common::mjpeg;

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{Vec2, Vec3};
use mocapd::bvh::Bvh;
use mocapd::eval::pose3d::mpjpe;
use mocapd::eval::track2d::{read_truth, truth_points};
use mocapd::skeleton::{Joint, JOINT_COUNT};
use mocapd::synth::{
    demo_motion, jumping_jacks_motion, synthesize_bvh, StartPose, SynthOptions, TruthLine,
};

const SIZES: [(u32, u32); 3] = [(640, 480), (1280, 720), (1920, 1080)];

/// Runs of each timed command; the median is reported (a shared machine's
/// load comes and goes).
const DEFAULT_RUNS: usize = 3;

struct Scene {
    name: &'static str,
    motion: fn() -> Bvh,
}

const SCENES: [Scene; 2] = [
    Scene {
        name: "demo",
        motion: demo_motion,
    },
    Scene {
        name: "jumping-jacks",
        motion: jumping_jacks_motion,
    },
];

fn main() {
    // `cargo bench` passes `--bench`; a filter argument is not used here.
    let runs = std::env::var("MOCAPD_CPU_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(DEFAULT_RUNS);
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bench-cpu");
    let mocapd = PathBuf::from(env!("CARGO_BIN_EXE_mocapd"));
    let native = root.join("native.toml");
    std::fs::create_dir_all(&root).expect("bench dir");
    std::fs::write(&native, "[capture]\nworking_width = 0\n").expect("config");
    println!(
        "mocapd bench-cpu: {runs} runs per figure (median), {}",
        machine()
    );
    let startup = median(
        (0..runs)
            .map(|_| cpu_s(Command::new(&mocapd).arg("--version"), &root))
            .collect(),
    );
    println!(
        "start-up alone (`mocapd --version`): {:.0} ms CPU",
        startup * 1e3
    );
    println!();
    println!(
        "| scene | input | format | frames | convert CPU ms/frame | ÷ 640×480 H.264 | decode alone ms/frame | convert − decode | 2D error % height | vs 640×480 | 3D MPJPE cm | vs 640×480 | 2D / 3D at the input's own size |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for scene in &SCENES {
        let mut reference: Option<(f32, f32)> = None;
        // The scene's 640×480 H.264 conversion, run beside every other
        // file's (alternating): the test machine's host changes speed
        // within minutes (README, "CPU per frame"), and the ratio of two
        // figures taken side by side holds where either alone does not.
        let reference_dir = render(&root, scene, SIZES[0].0, SIZES[0].1);
        let reference_frames = read_truth(&reference_dir.join("truth.jsonl"))
            .expect("truth")
            .len() as f64;
        let reference_convert = || {
            let mut c = Command::new(&mocapd);
            c.arg("convert")
                .arg(reference_dir.join("video.mp4"))
                .arg("--init")
                .arg(reference_dir.join("init.json"))
                .arg("--out")
                .arg(root.join("reference-take.bvh"))
                .arg("-q");
            c
        };
        for &(w, h) in &SIZES {
            let dir = render(&root, scene, w, h);
            let truth = read_truth(&dir.join("truth.jsonl")).expect("truth");
            for format in ["H.264", "MJPEG"] {
                let video = match format {
                    "H.264" => dir.join("video.mp4"),
                    _ => mjpeg(&dir),
                };
                let take = dir.join(format!("take-{format}.bvh"));
                let track = dir.join(format!("track-{format}.jsonl"));
                let convert = |config: Option<&Path>| {
                    let mut c = Command::new(&mocapd);
                    c.arg("convert")
                        .arg(&video)
                        .arg("--init")
                        .arg(dir.join("init.json"))
                        .arg("--out")
                        .arg(&take)
                        .arg("--track-out")
                        .arg(&track)
                        .arg("-q");
                    if let Some(config) = config {
                        c.arg("--config").arg(config);
                    }
                    c
                };
                let frames = truth.len() as f64;
                let is_reference = (w, h) == SIZES[0] && format == "H.264";
                let mut convert_runs = Vec::new();
                let mut reference_runs = Vec::new();
                for _ in 0..runs {
                    convert_runs.push(cpu_s(&mut convert(None), &root));
                    if !is_reference {
                        reference_runs.push(cpu_s(&mut reference_convert(), &root));
                    }
                }
                let convert_s = median(convert_runs);
                let cpu_ratio = if is_reference {
                    1.0
                } else {
                    (convert_s / frames) / (median(reference_runs) / reference_frames)
                };
                let (err_2d, err_3d) = errors(&dir, &truth, &track, &take);
                let decode_s = median(
                    (0..runs)
                        .map(|_| {
                            cpu_s(
                                Command::new("ffmpeg")
                                    .args(["-v", "error", "-threads", "1", "-i"])
                                    .arg(&video)
                                    .args(["-f", "null", "-"]),
                                &root,
                            )
                        })
                        .collect(),
                );
                let own = if (w, h) == SIZES[0] {
                    "(the same)".to_string()
                } else {
                    cpu_s(&mut convert(Some(&native)), &root);
                    let (a, b) = errors(&dir, &truth, &track, &take);
                    format!("{a:.2} / {b:.2}")
                };
                let convert_ms = 1e3 * convert_s / frames;
                if is_reference {
                    reference = Some((err_2d, err_3d));
                }
                let (ref_2d, ref_3d) = reference.expect("640x480 first");
                let decode_ms = 1e3 * decode_s / frames;
                println!(
                    "| {} | {w}×{h} | {format} | {frames} | {convert_ms:.2} | {cpu_ratio:.2} | {decode_ms:.2} | {:.2} | {err_2d:.2} | {:+.0} % | {err_3d:.2} | {:+.0} % | {own} |",
                    scene.name,
                    convert_ms - decode_ms,
                    100.0 * (err_2d / ref_2d - 1.0),
                    100.0 * (err_3d / ref_3d - 1.0),
                );
            }
        }
    }
}

/// The CPU model and core count, for the record.
fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".to_string());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let load = load.split_whitespace().next().unwrap_or("?").to_string();
    format!("{model}, {cores} cores, load average {load} at the start")
}

/// Renders `scene` at `width`×`height` once (kept for later runs).
fn render(root: &Path, scene: &Scene, width: u32, height: u32) -> PathBuf {
    let dir = root.join(format!("{}-{width}x{height}", scene.name));
    if dir.join("truth.jsonl").exists() {
        return dir;
    }
    let opts = SynthOptions {
        width,
        height,
        start_pose: Some(StartPose::T),
        ..SynthOptions::default()
    };
    eprintln!("rendering {} at {width}x{height} …", scene.name);
    let _ = std::fs::remove_dir_all(&dir);
    synthesize_bvh(&(scene.motion)(), scene.name, &dir, &opts, &mut |_, _| {}).expect("synth");
    dir
}

/// User + sys CPU seconds of `command` (whole process) from GNU time.
fn cpu_s(command: &mut Command, root: &Path) -> f64 {
    let report = root.join("time.txt");
    let program = command.get_program().to_owned();
    let args: Vec<_> = command.get_args().map(|a| a.to_owned()).collect();
    let status = Command::new("/usr/bin/time")
        .args(["-f", "%U %S", "-o"])
        .arg(&report)
        .arg(program)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .expect("/usr/bin/time runs (Debian package `time`)");
    assert!(status.success(), "{command:?} failed");
    let text = std::fs::read_to_string(&report).expect("time report");
    text.split_whitespace()
        .filter_map(|v| v.parse::<f64>().ok())
        .sum()
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn named(map: &serde_json::Map<String, serde_json::Value>, name: &str) -> Vec<f32> {
    map[name]
        .as_array()
        .expect("array")
        .iter()
        .map(|v| v.as_f64().expect("number") as f32)
        .collect()
}

/// The 2D error (% of body height, mean over joints and frames of the
/// track) and the take's MPJPE (cm).
fn errors(dir: &Path, truth: &[TruthLine], track: &Path, take: &Path) -> (f32, f32) {
    let init: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("init.json")).expect("init"))
            .expect("json");
    let init_frame = init["frame"].as_u64().expect("frame") as usize;
    let tips = &truth[init_frame].tips;
    let head_top = named(tips, "HeadTop");
    let toe = named(tips, "LeftToeTip")[1].max(named(tips, "RightToeTip")[1]);
    let body_height_px = toe - head_top[1];
    let (mut sum, mut n) = (0.0f64, 0usize);
    for line in std::fs::read_to_string(track).expect("track").lines() {
        let v: serde_json::Value = serde_json::from_str(line).expect("track line");
        let frame = v["frame"].as_u64().expect("frame") as usize;
        let true_2d = truth_points(&truth[frame]).expect("true points");
        for j in Joint::ALL {
            let p = v["points"][j.name()].as_array().expect("point");
            let p = Vec2::new(
                p[0].as_f64().expect("x") as f32,
                p[1].as_f64().expect("y") as f32,
            );
            sum += f64::from(p.distance(true_2d[j.index()]) / body_height_px);
            n += 1;
        }
    }
    let take = Bvh::read_file(take).expect("take parses");
    let index: Vec<usize> = Joint::ALL
        .iter()
        .map(|j| take.joint_index(j.name()).expect("joint"))
        .collect();
    let (mut truth_3d, mut take_3d) = (Vec::new(), Vec::new());
    for f in 0..take.frame_count() {
        let line = &truth[init_frame + f];
        let world = take.world_positions(f);
        let mut t = [Vec3::ZERO; JOINT_COUNT];
        let mut e = [Vec3::ZERO; JOINT_COUNT];
        for j in Joint::ALL {
            let p = named(&line.points_3d_cm, j.name());
            // Camera axes (x right, y down, z forward) to BVH world axes.
            t[j.index()] = Vec3::new(p[0], -p[1], -p[2]);
            e[j.index()] = world[index[j.index()]];
        }
        truth_3d.push(t);
        take_3d.push(e);
    }
    let m = mpjpe(&truth_3d, &take_3d).expect("mpjpe");
    ((100.0 * sum / n.max(1) as f64) as f32, m.mean_cm)
}
