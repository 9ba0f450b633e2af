//! The summary printed at the end of `convert` and `run`.

use crate::daemon::{EstimateResult, Outputs};

pub fn print_summary(result: &EstimateResult, outputs: &Outputs) {
    let report = &result.report;
    eprint!("{report}");
    let elapsed_s = report.elapsed.as_secs_f64();
    let captured = report.stages.first().map_or(0, |s| s.frames_out);
    println!(
        "{captured} frames in {elapsed_s:.2} s ({:.1} fps; source {:.2} fps)",
        captured as f64 / elapsed_s.max(1e-9),
        result.fps
    );
    for stage in &report.stages {
        println!(
            "  {:<13} {:>8.3} ms/frame mean, {:>8.3} p99, {:>8.3} CPU",
            stage.name,
            stage.mean_process.as_secs_f64() * 1e3,
            stage.p99_process.as_secs_f64() * 1e3,
            stage.mean_cpu.as_secs_f64() * 1e3
        );
    }
    if let Some(accepted) = &result.init.accepted {
        println!(
            "initialised automatically at frame {}: the subject stood still in {} \
             (confidence {:.2})",
            accepted.frame,
            pose_words(&accepted.pose),
            accepted.confidence
        );
    } else if let Some(refusal) = &result.init.refusal {
        println!("automatic initialisation never accepted a frame; last refusal: {refusal}");
        if let Some(pose) = &result.init.pose_refusal {
            println!("  the last time the subject stood still, the pose was refused: {pose}");
        }
    }
    let dropped: u64 = report.stages.iter().map(|s| s.drops.total()).sum();
    println!("{dropped} drops in the pipeline");
    if result.takes.is_empty() {
        println!("no take recorded (tracking never started)");
    }
    for take in &result.takes {
        println!(
            "take {}: {} frames ({} lost: pose held; {} repeated for dropped frames)",
            take.path.display(),
            take.summary.frames,
            take.summary.lost,
            take.summary.repeated
        );
    }
    if let Some(stream) = &result.stream {
        println!(
            "stream: {} clients in all, {} lines sent, {} dropped, {} disconnected as slow; \
             capture → socket p50 {:.1} ms, p99 {:.1} ms",
            stream.connected_total,
            stream.lines_sent,
            stream.lines_dropped,
            stream.disconnected_slow,
            stream.write_latency_p50.as_secs_f64() * 1e3,
            stream.write_latency_p99.as_secs_f64() * 1e3
        );
    }
    for (what, path) in [
        ("track", &outputs.track_out),
        ("segments", &outputs.segments_out),
        ("masks", &outputs.masks_out),
        ("debug video", &outputs.debug_video),
    ] {
        if let Some(path) = path {
            println!("{what}: {}", path.display());
        }
    }
}

/// A recognised pose's name in a sentence.
fn pose_words(pose: &str) -> &str {
    match pose {
        "t" => "a T-pose",
        "a" => "an A-pose",
        "down" => "an arms-down pose",
        other => other,
    }
}
