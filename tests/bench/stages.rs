//! Per-frame cost of the estimation stages at 640×480 on one core
//! (criterion): `cargo bench --bench stages`.
//!
//! Input: the built-in demo motion rendered by `mocapd synth` at 640×480
//! (a person raising the right arm and waving), decoded once. Each stage is
//! timed on its own per-frame call (`iter_custom`: the stage's state runs
//! through the recording in order, and is rebuilt, untimed, at its end).

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use mocapd::autoinit::{place, AutoInitConfig, StillnessConfig, StillnessDetector};
use mocapd::capture::{open_replay, ReplayOptions};
use mocapd::image::ImageBgr8;
use mocapd::segment::{SegmentConfig, Segmentation, Segmenter};
use mocapd::skeleton::{InitPoints, Skeleton};
use mocapd::solve::{SolveConfig, SolveInput, Solver};
use mocapd::synth::{demo_motion, synthesize_bvh, SynthOptions};
use mocapd::track::{TrackConfig, TrackOutput, Tracker, TrackerKind};

struct Recording {
    frames: Vec<ImageBgr8>,
    init: InitPoints,
}

/// The demo, with a still bystander beside the subject when
/// `second_person` (`synth --second-person`).
fn record(second_person: bool) -> (tempfile::TempDir, Recording) {
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = SynthOptions {
        max_frames: Some(165),
        second_person,
        ..SynthOptions::default()
    };
    synthesize_bvh(&demo_motion(), "demo", dir.path(), &opts, &mut |_, _| {}).expect("synth");
    let mut source =
        open_replay(dir.path().join("video.mp4"), &ReplayOptions::default()).expect("open");
    let mut frames = Vec::new();
    while let Some((_, frame)) = source.next_frame().expect("decode") {
        frames.push(frame);
    }
    let init = InitPoints::read_file(&dir.path().join("init.json")).expect("init");
    (dir, Recording { frames, init })
}

fn segmenter(rec: &Recording) -> Segmenter {
    segmenter_with(rec, &SegmentConfig::default())
}

fn segmenter_with(rec: &Recording, cfg: &SegmentConfig) -> Segmenter {
    let mut seg = Segmenter::new(cfg);
    let init_frame = rec.init.frame as usize;
    for frame in &rec.frames[..init_frame] {
        seg.learn_background(frame).expect("background");
    }
    seg.set_initial(&rec.frames[init_frame], &rec.init)
        .expect("initial");
    seg
}

fn stages(c: &mut Criterion) {
    let (_dir, rec) = record(false);
    let init_frame = rec.init.frame as usize;
    let moving = &rec.frames[init_frame..];

    let mut group = c.benchmark_group("stage_640x480");
    group.sample_size(20);
    group.bench_function("segment", |b| {
        b.iter_custom(|iters| {
            timed_run(
                iters,
                moving.len(),
                || segmenter(&rec),
                |s, i| {
                    s.process(&moving[i]).expect("segment");
                },
            )
        })
    });

    // The shadow vote on (`segment.shadow_vote_chroma_sigmas`): what it
    // adds to the stage where the scene's cast shadow is its only input.
    let voting = SegmentConfig {
        shadow_vote_chroma_sigmas: 1.5,
        ..SegmentConfig::default()
    };
    group.bench_function("segment_shadow_vote", |b| {
        b.iter_custom(|iters| {
            timed_run(
                iters,
                moving.len(),
                || segmenter_with(&rec, &voting),
                |s, i| {
                    s.process(&moving[i]).expect("segment");
                },
            )
        })
    });

    let mut seg = segmenter(&rec);
    let segs: Vec<Segmentation> = moving
        .iter()
        .map(|f| seg.process(f).expect("segment"))
        .collect();
    let mut outputs: Vec<TrackOutput> = Vec::new();
    for kind in [TrackerKind::Seed, TrackerKind::Fit] {
        let cfg = TrackConfig {
            tracker: kind,
            ..TrackConfig::default()
        };
        let make = || Tracker::new(&cfg, &rec.init, &moving[0], &segs[0]).expect("tracker");
        let name = format!("track_{kind:?}").to_lowercase();
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                timed_run(iters, moving.len() - 1, make, |t, i| {
                    t.process(&moving[i + 1], &segs[i + 1]).expect("track");
                })
            })
        });
        if kind == TrackerKind::Seed {
            let mut tracker = make();
            outputs = (1..moving.len())
                .map(|i| tracker.process(&moving[i], &segs[i]).expect("track"))
                .collect();
        }
    }

    // Automatic initialisation: the stillness test runs on every frame
    // while someone is in view and no session runs; the placement once.
    group.bench_function("autoinit_stillness", |b| {
        b.iter_custom(|iters| {
            timed_run(
                iters,
                segs.len(),
                || StillnessDetector::new(StillnessConfig::default()),
                |d, i| {
                    let _ = d.feed(&segs[i].silhouette, i as f64 / 30.0);
                },
            )
        })
    });
    group.bench_function("autoinit_place", |b| {
        let cfg = AutoInitConfig::default();
        b.iter(|| place(&segs[0], &moving[0], &cfg))
    });
    // While initialising, the segmentation looks at the whole frame (no
    // initial frame yet) and reports the regions beside the silhouette:
    // here a second person's, every frame.
    let (_two_dir, two) = record(true);
    let two_moving = &two.frames[two.init.frame as usize..];
    let waiting = || {
        let mut s = Segmenter::new(&SegmentConfig::default());
        for frame in &two.frames[..two.init.frame as usize] {
            s.learn_background(frame).expect("background");
        }
        s
    };
    group.bench_function("segment_initialising_two_people", |b| {
        b.iter_custom(|iters| {
            timed_run(iters, two_moving.len(), waiting, |s, i| {
                s.process(&two_moving[i]).expect("segment");
            })
        })
    });

    let skeleton = Skeleton::from_init_points(&rec.init, 170.0).expect("skeleton");
    // The solve with the defaults, and without the foot lock beside it
    // (its cost: issue 18 allows no stage 0.3 ms more per frame).
    let no_lock = SolveConfig {
        foot_lock: mocapd::solve::FootLockConfig {
            enabled: false,
            ..Default::default()
        },
        ..SolveConfig::default()
    };
    for (name, cfg) in [
        ("solve", SolveConfig::default()),
        ("solve_no_foot_lock", no_lock),
    ] {
        let make_solver = || Solver::new(skeleton.clone(), &rec.init, &cfg);
        group.bench_function(name, |b| {
            b.iter_custom(|iters| {
                timed_run(iters, outputs.len(), make_solver, |s, i| {
                    let t = &outputs[i];
                    let input = SolveInput {
                        time_s: i as f64 / 30.0,
                        points_in_image: t.points_in_image,
                        confidence: t.confidence,
                        lost: t.lost,
                        centroid_in_image: segs[i + 1].centroid_in_image,
                        axis_deg: segs[i + 1].axis_deg,
                        depth_evidence: [None; mocapd::skeleton::JOINT_COUNT],
                        lower_middle_forward: [None; 4],
                        face_turn: None,
                    };
                    s.process(&input).expect("solve");
                })
            })
        });
    }
    // The studio page's live-view encoder (its own thread, only while a
    // page is connected): downscale to 480 px and JPEG, with the header.
    let mut encoder = mocapd::output::PreviewEncoder::new(&Default::default());
    let images: Vec<_> = moving
        .iter()
        .map(|f| std::sync::Arc::new(f.clone()))
        .collect();
    group.bench_function("preview_encode", |b| {
        let mut i = 0;
        b.iter(|| {
            let frame = mocapd::output::PreviewFrame {
                frame: i as u64,
                time_s: i as f64 / 30.0,
                capture_unix_ms: 0.0,
                image: images[i % images.len()].clone(),
                state: "tracking",
                points: None,
                outline_in_image: segs[i % segs.len()].contour_in_image.clone(),
                skin: Vec::new(),
                motion: Some(vec![0.0; 54]),
                scale: mocapd::image::WorkScale::identity(640, 480),
            };
            i += 1;
            encoder.encode(&frame).expect("encode")
        })
    });
    group.finish();
}

/// Runs `step` on frames 0, 1, … of a stage made by `make`, `iters` times
/// in all, remaking the stage (untimed) after the last frame; returns the
/// time spent in `step` only.
fn timed_run<S>(
    iters: u64,
    frames: usize,
    make: impl Fn() -> S,
    mut step: impl FnMut(&mut S, usize),
) -> Duration {
    let mut total = Duration::ZERO;
    let mut stage = make();
    let mut i = 0;
    for _ in 0..iters {
        if i == frames {
            stage = make();
            i = 0;
        }
        let start = Instant::now();
        step(&mut stage, i);
        total += start.elapsed();
        i += 1;
    }
    total
}

criterion_group!(benches, stages);
criterion_main!(benches);
