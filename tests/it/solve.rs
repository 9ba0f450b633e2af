//! Integration tests: solve. Measures 3D error (MPJPE, root-relative, one
//! similarity alignment per take) and jitter of the solve stage on
//! synthetic takes with known truth, for each depth sign rule, with and
//! without the temporal filter; prints the figures (`--nocapture`).

use glam::{Vec2, Vec3};
use mocapd::skeleton::{InitPoints, Skeleton, JOINT_COUNT};
use mocapd::solve::eval::{self, MotionKind, Projection};
use mocapd::solve::{DepthSignRule, FilterConfig, Limb, SolveConfig, SolveInput, Solver};

/// Video rate of the synthetic takes, Hz.
const FPS: f64 = 30.0;
/// Frames per synthetic take: 10 s.
const FRAMES: usize = 300;
/// Noise of the 2D points in the noisy runs, px: about what a good tracker
/// leaves at 640×480.
const NOISE_PX: f32 = 1.5;

fn orthographic() -> Projection {
    Projection::Orthographic {
        px_per_cm: 2.2,
        centre_px: Vec2::new(320.0, 240.0),
        aim_height_cm: 95.0,
    }
}

/// A webcam 3.5 m away with a 38° vertical field of view at 480 rows.
fn pinhole() -> Projection {
    let focal_px = 240.0 / (19.0f32.to_radians()).tan();
    Projection::Pinhole {
        focal_px,
        centre_px: Vec2::new(320.0, 240.0),
        distance_cm: 350.0,
        aim_height_cm: 95.0,
    }
}

/// The true sign of every limb bone's depth, as evidence in [−1, 1].
fn true_evidence(frame: &[Vec3; JOINT_COUNT]) -> [Option<f32>; JOINT_COUNT] {
    let mut evidence = [None; JOINT_COUNT];
    for limb in Limb::ALL {
        let [root, middle, end] = limb.joints();
        for (child, parent) in [(middle, root), (end, middle)] {
            let dz = frame[child.index()].z - frame[parent.index()].z;
            evidence[child.index()] = Some(if dz >= 0.0 { 1.0 } else { -1.0 });
        }
    }
    evidence
}

/// Truth joint positions and their 2D points for one synthetic take.
struct Take {
    truth: Vec<[Vec3; JOINT_COUNT]>,
    points: Vec<[Vec2; JOINT_COUNT]>,
}

fn take(kind: MotionKind, seed: u64, projection: &Projection, noise_px: f32) -> Take {
    let skeleton = eval::synthetic_skeleton().expect("synthetic skeleton");
    let poses = eval::random_motion(&skeleton, kind, seed, FRAMES, FPS as f32);
    let truth: Vec<_> = poses
        .iter()
        .map(|p| skeleton.forward_kinematics(p))
        .collect();
    let points = eval::project_take(&truth, projection, noise_px, seed ^ 0x5eed);
    Take { truth, points }
}

/// Solved FK joint positions of a take (the solver's skeleton is measured
/// from the take's first frame, as `convert` does from init.json).
fn solve(take: &Take, cfg: &SolveConfig, true_signs: bool) -> Vec<[Vec3; JOINT_COUNT]> {
    let init = InitPoints {
        frame: 0,
        points_in_image: take.points[0],
    };
    let skeleton = Skeleton::from_init_points(&init, 170.0).expect("init skeleton");
    let mut solver = Solver::new(skeleton.clone(), &init, cfg);
    take.points
        .iter()
        .zip(&take.truth)
        .enumerate()
        .map(|(i, (points, truth))| {
            let mut input = SolveInput::from_points(i as f64 / FPS, *points);
            if true_signs {
                input.depth_evidence = true_evidence(truth);
            }
            let out = solver.process(&input).expect("finite input");
            skeleton.forward_kinematics(&out.pose)
        })
        .collect()
}

/// Mean MPJPE and jitter of a configuration over several takes.
#[derive(Debug, Clone, Copy)]
struct Score {
    mpjpe_cm: f32,
    jitter_cm: f32,
}

fn score(takes: &[Take], cfg: &SolveConfig, true_signs: bool) -> Score {
    let mut mpjpe_sum = 0.0;
    let mut jitter_sum = 0.0;
    for take in takes {
        let estimate = solve(take, cfg, true_signs);
        mpjpe_sum += eval::mpjpe(&take.truth, &estimate)
            .expect("same length")
            .mean_cm;
        let (aligned, _) =
            eval::aligned_root_relative(&take.truth, &estimate).expect("same length");
        jitter_sum += eval::jitter_cm(&aligned);
    }
    let n = takes.len() as f32;
    Score {
        mpjpe_cm: mpjpe_sum / n,
        jitter_cm: jitter_sum / n,
    }
}

/// The rules compared: (name, rule, whether the true signs are supplied).
const RULES: [(&str, DepthSignRule, bool); 4] = [
    ("true sign", DepthSignRule::Evidence, true),
    ("depth 0", DepthSignRule::Zero, false),
    ("toward camera", DepthSignRule::TowardCamera, false),
    ("plausible", DepthSignRule::Plausible, false),
];

/// Prints one table of MPJPE/jitter per rule and filter setting and
/// returns the unfiltered and default-filter scores per rule.
fn table(label: &str, takes: &[Take]) -> Vec<(Score, Score)> {
    let truth_jitter: f32 =
        takes.iter().map(|t| eval::jitter_cm(&t.truth)).sum::<f32>() / takes.len() as f32;
    println!(
        "{label}: {} takes × {FRAMES} frames, truth jitter {truth_jitter:.3} cm/frame²",
        takes.len()
    );
    println!(
        "  {:<14} {:>22} {:>22}",
        "rule", "no filter MPJPE/jitter", "One Euro MPJPE/jitter"
    );
    RULES
        .iter()
        .map(|&(name, rule, true_signs)| {
            let filtered = SolveConfig {
                depth_sign: rule,
                ..SolveConfig::default()
            };
            let raw = SolveConfig {
                filter: FilterConfig::None,
                ..filtered
            };
            let (r, f) = (
                score(takes, &raw, true_signs),
                score(takes, &filtered, true_signs),
            );
            println!(
                "  {name:<14} {:>10.2} cm {:>6.3} {:>13.2} cm {:>6.3}",
                r.mpjpe_cm, r.jitter_cm, f.mpjpe_cm, f.jitter_cm
            );
            (r, f)
        })
        .collect()
}

fn takes(
    kind: MotionKind,
    seeds: std::ops::Range<u64>,
    projection: &Projection,
    noise_px: f32,
) -> Vec<Take> {
    seeds.map(|s| take(kind, s, projection, noise_px)).collect()
}

/// Short run (a few takes): the defended rule beats depth 0 and "toward the
/// camera" on arm and whole-body motion through a pinhole camera with
/// noisy points, and the true sign beats everything.
#[test]
fn plausible_sign_beats_depth_zero_and_toward_camera() {
    for (label, kind) in [
        ("arms", MotionKind::Arms),
        ("whole body", MotionKind::WholeBody),
    ] {
        let takes = takes(kind, 0..4, &pinhole(), NOISE_PX);
        let scores = table(&format!("{label}, pinhole, {NOISE_PX} px noise"), &takes);
        let (truth, zero, toward, plausible) = (scores[0].1, scores[1].1, scores[2].1, scores[3].1);
        assert!(
            plausible.mpjpe_cm < zero.mpjpe_cm,
            "{label}: {plausible:?} vs depth 0 {zero:?}"
        );
        assert!(
            plausible.mpjpe_cm < toward.mpjpe_cm,
            "{label}: {plausible:?} vs toward {toward:?}"
        );
        assert!(
            truth.mpjpe_cm <= plausible.mpjpe_cm + 0.5,
            "{label}: true sign {truth:?}"
        );
    }
}

/// Long run: more takes, both cameras, exact and noisy points.
/// `cargo test --release --test it solve::long -- --ignored --nocapture`
#[test]
#[ignore = "long measurement run; prints the tables of the report"]
fn long_measurement_tables() {
    for (label, kind) in [
        ("arms", MotionKind::Arms),
        ("whole body", MotionKind::WholeBody),
    ] {
        for (camera, projection) in [("orthographic", orthographic()), ("pinhole", pinhole())] {
            for noise in [0.0, NOISE_PX] {
                let takes = takes(kind, 0..16, &projection, noise);
                let scores = table(&format!("{label}, {camera}, {noise} px noise"), &takes);
                assert!(scores[3].1.mpjpe_cm < scores[1].1.mpjpe_cm);
            }
        }
    }
}

/// Parameter sweep of the plausible rule's weights (tuning aid).
/// `cargo test --test it solve::sweep -- --ignored --nocapture`
#[test]
#[ignore = "tuning sweep; prints a table"]
fn sweep_sign_costs() {
    let sets: Vec<(&str, Vec<Take>)> = vec![
        ("arms", takes(MotionKind::Arms, 0..6, &pinhole(), NOISE_PX)),
        (
            "whole",
            takes(MotionKind::WholeBody, 0..6, &pinhole(), NOISE_PX),
        ),
    ];
    for front in [0.0, 0.02, 0.1, 0.3] {
        for carry in [0.0, 0.5, 0.8, 1.0] {
            for bend in [0.0, 1.0, 5.0] {
                let mut cfg = SolveConfig::default();
                cfg.sign_costs.front_prior = front;
                cfg.sign_costs.velocity_carry = carry;
                cfg.sign_costs.bend_limit = bend;
                let line: Vec<String> = sets
                    .iter()
                    .map(|(name, t)| format!("{name} {:.2}", score(t, &cfg, false).mpjpe_cm))
                    .collect();
                println!(
                    "front {front} carry {carry} bend {bend}: {}",
                    line.join("  ")
                );
            }
        }
    }
}
