//! Integration tests: the tracking stage on synthetic recordings of the
//! real clips in `../shared/data/mocap`, scored against their truth.
//!
//! `cargo test --test it track::` runs the assertions; the figures for the
//! measurement record (MEASUREMENTS.md) come from the ignored `track::report_`* tests:
//! `cargo test --release --test it track::report -- --ignored --nocapture`.

use std::path::Path;

use mocapd::eval::track2d::{evaluate_recording, EvalReport};
use mocapd::segment::SegmentConfig;
use mocapd::synth::{synthesize, SynthOptions};
use mocapd::track::{TrackConfig, TrackerKind};

use crate::util;

/// Renders `duration_s` seconds of a shared clip at 640×480 into a
/// temporary directory, or `None` (skipped) when the clip is absent.
fn recording(clip: &str, duration_s: f64) -> Option<tempfile::TempDir> {
    let path = util::shared_clip(clip)?;
    let dir = tempfile::tempdir().expect("temp dir");
    let opts = SynthOptions {
        duration_s: Some(duration_s),
        ..SynthOptions::default()
    };
    synthesize(&path, dir.path(), &opts, &mut |_, _| {}).expect("synthesize");
    Some(dir)
}

fn run(dir: &Path, tracker: TrackerKind) -> EvalReport {
    let cfg = TrackConfig {
        tracker,
        ..TrackConfig::default()
    };
    evaluate_recording(dir, &SegmentConfig::default(), &cfg).expect("evaluation runs")
}

#[test]
fn seed_follows_arm_raising_better_than_holding_the_initial_pose() {
    let Some(dir) = recording("bandai/dataset-2_raise-up-both-hands_normal_047.bvh", 3.0) else {
        return;
    };
    let r = run(dir.path(), TrackerKind::Seed);
    eprintln!("seed, raise both hands:\n{}", r.table());
    assert!(r.frames >= 60, "{} frames compared", r.frames);
    assert_eq!(r.lost_frames, 0, "the person never leaves");
    assert!(
        r.mean_error_pct_all < r.hold_mean_error_pct_all,
        "seed {:.2} % vs hold {:.2} %",
        r.mean_error_pct_all,
        r.hold_mean_error_pct_all
    );
}

/// Clips of the evaluation table: (name, clip, seconds).
const REPORT_CLIPS: [(&str, &str, f64); 8] = [
    (
        "raise both",
        "bandai/dataset-2_raise-up-both-hands_normal_047.bvh",
        6.0,
    ),
    (
        "wave both",
        "bandai/dataset-2_wave-both-hands_normal_012.bvh",
        6.0,
    ),
    ("swing arms", "accad/Male1_A3_SwingArms.bvh", 6.0),
    ("sway", "accad/Male1_A2_Sway.bvh", 6.0),
    ("dance", "bandai/dataset-1_dance-short_normal_001.bvh", 6.0),
    ("dance cmu", "cmu/05_06_leeds.bvh", 6.0),
    ("walk", "bandai/dataset-2_walk_normal_020.bvh", 6.0),
    ("hop", "cmu/131_03_3dsmax.bvh", 6.0),
];

#[test]
fn fit_follows_arm_raising() {
    let Some(dir) = recording("bandai/dataset-2_raise-up-both-hands_normal_047.bvh", 3.0) else {
        return;
    };
    let r = run(dir.path(), TrackerKind::Fit);
    eprintln!("fit, raise both hands:\n{}", r.table());
    assert_eq!(r.lost_frames, 0, "the person never leaves");
    // The bar for frontal arm motions: mean ≤ 1 % of body
    // height, ≥ 90 % of points within 5 %.
    assert!(
        r.mean_error_pct_all <= 1.0,
        "fit mean {:.2} %",
        r.mean_error_pct_all
    );
    assert!(
        r.within_pct >= 90.0,
        "fit within 5 %: {:.1} %",
        r.within_pct
    );
    assert!(r.mean_error_pct_all < 0.5 * r.hold_mean_error_pct_all);
}

#[test]
#[ignore = "slow: renders and scores several clips; prints the table of MEASUREMENTS.md"]
fn report_per_clip_and_tracker() {
    // MOCAPD_TRACK_CLIPS=raise,hop limits the table to those names.
    let only = std::env::var("MOCAPD_TRACK_CLIPS").ok();
    for (name, clip, secs) in REPORT_CLIPS {
        if only
            .as_ref()
            .is_some_and(|o| !o.split(',').any(|n| name.starts_with(n.trim())))
        {
            continue;
        }
        let Some(dir) = recording(clip, secs) else {
            continue;
        };
        for kind in [TrackerKind::Seed, TrackerKind::Fit] {
            let r = run(dir.path(), kind);
            println!("== {name} ({clip}), tracker {kind:?}\n{}", r.table());
        }
    }
}
