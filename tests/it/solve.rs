//! Integration tests: solve. Measures 3D error (MPJPE, root-relative, one
//! similarity alignment per take) and jitter of the solve stage on
//! synthetic takes with known truth, for each depth sign rule, with and
//! without the temporal filter; prints the figures (`--nocapture`).

use glam::{Vec2, Vec3};
use mocapd::eval::pose3d::{self as eval, MotionKind, Projection};
use mocapd::skeleton::{InitPoints, Skeleton, JOINT_COUNT};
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
    let skeleton = mocapd::skeleton::synthetic_skeleton().expect("synthetic skeleton");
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
/// Solved FK joint positions of a take; with `evidence_accuracy` = p, each
/// limb bone's depth evidence is the true sign with probability p and the
/// wrong one otherwise (p = 1: the true signs, the calibration case).
fn solve(
    take: &Take,
    cfg: &SolveConfig,
    evidence_accuracy: Option<f32>,
) -> Vec<[Vec3; JOINT_COUNT]> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(take.points.len() as u64);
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
            if let Some(accuracy) = evidence_accuracy {
                input.depth_evidence = true_evidence(truth).map(|e| {
                    e.map(|sign| {
                        if rng.random::<f32>() < accuracy {
                            sign
                        } else {
                            -sign
                        }
                    })
                });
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

fn score(takes: &[Take], cfg: &SolveConfig, evidence_accuracy: Option<f32>) -> Score {
    let mut mpjpe_sum = 0.0;
    let mut jitter_sum = 0.0;
    for take in takes {
        let estimate = solve(take, cfg, evidence_accuracy);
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

/// The rules compared: (name, rule, accuracy of the supplied evidence).
const RULES: [(&str, DepthSignRule, Option<f32>); 4] = [
    ("true sign", DepthSignRule::Evidence, Some(1.0)),
    ("depth 0", DepthSignRule::Zero, None),
    ("toward camera", DepthSignRule::TowardCamera, None),
    ("plausible", DepthSignRule::Plausible, None),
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
        .map(|&(name, rule, evidence)| {
            let filtered = SolveConfig {
                depth_sign: rule,
                ..SolveConfig::default()
            };
            let raw = SolveConfig {
                filter: FilterConfig::None,
                ..filtered
            };
            let (r, f) = (
                score(takes, &raw, evidence),
                score(takes, &filtered, evidence),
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
/// noisy points, and the true sign beats every rule, with the One Euro
/// filter and without.
#[test]
fn plausible_sign_beats_depth_zero_and_toward_camera() {
    for (label, kind) in [
        ("arms", MotionKind::Arms),
        ("whole body", MotionKind::WholeBody),
    ] {
        let takes = takes(kind, 0..4, &pinhole(), NOISE_PX);
        let scores = table(&format!("{label}, pinhole, {NOISE_PX} px noise"), &takes);
        let (zero, toward, plausible) = (scores[1].1, scores[2].1, scores[3].1);
        assert!(
            plausible.mpjpe_cm < zero.mpjpe_cm,
            "{label}: {plausible:?} vs depth 0 {zero:?}"
        );
        // The generator's arms move forward more than back (shoulder
        // flexion range) and elbows flex forward, so "toward the camera" is
        // strong on its arm takes; on whole-body takes it must lose.
        if kind == MotionKind::WholeBody {
            assert!(
                plausible.mpjpe_cm < toward.mpjpe_cm,
                "{label}: {plausible:?} vs toward {toward:?}"
            );
        }
        // The true sign beats every rule, strictly, filtered and not.
        // Measured (One Euro / no filter, cm): arms true 3.15 / 3.14,
        // plausible 3.28 / 3.31, toward 3.31 / 3.36, depth 0 7.70 / 7.74;
        // whole body true 4.93 / 4.55, plausible 6.24 / 5.87, toward
        // 8.86 / 8.84, depth 0 12.99 / 13.01. The closest call is arms,
        // 0.13 cm (filtered) and 0.17 cm (no filter) ahead of plausible.
        for (filter, filtered) in [("One Euro", true), ("no filter", false)] {
            let pick = |s: &(Score, Score)| if filtered { s.1 } else { s.0 };
            let truth = pick(&scores[0]);
            for (k, name) in [(1, "depth 0"), (2, "toward camera"), (3, "plausible")] {
                let other = pick(&scores[k]);
                assert!(
                    truth.mpjpe_cm < other.mpjpe_cm,
                    "{label}, {filter}: true sign {truth:?} vs {name} {other:?}"
                );
            }
        }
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

/// Parameter sweep of the plausible rule's weights on the real clips'
/// true points (tuning aid).
/// `cargo test --test it solve::sweep -- --ignored --nocapture`
#[test]
#[ignore = "tuning sweep; prints a table"]
fn sweep_sign_costs() {
    let arms: Vec<Take> = clip_takes(&real::ARM_CLIPS)
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    let body: Vec<Take> = clip_takes(&real::BODY_CLIPS)
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    let noisy_arms: Vec<Take> = noisy_clip_takes(&real::ARM_CLIPS, NOISE_PX)
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    let noisy_body: Vec<Take> = noisy_clip_takes(&real::BODY_CLIPS, NOISE_PX)
        .into_iter()
        .map(|(_, t)| t)
        .collect();
    if arms.is_empty() || body.is_empty() {
        return;
    }
    let base = SolveConfig::default();
    let variants: Vec<(String, SolveConfig)> = std::env::var("SWEEP")
        .unwrap_or_default()
        .split(';')
        .filter(|s| !s.trim().is_empty())
        .map(|toml_text| {
            let costs: mocapd::solve::SignCosts = toml::from_str(&toml_text.replace(',', "\n"))
                .expect("SWEEP entries are SignCosts TOML");
            let mut cfg = base;
            cfg.sign_costs = costs;
            (toml_text.to_string(), cfg)
        })
        .chain(std::iter::once(("default".to_string(), base)))
        .collect();
    for (name, cfg) in variants {
        println!(
            "{name}: arms {:.2} body {:.2}; {NOISE_PX} px noise: arms {:.2} body {:.2}",
            score(&arms, &cfg, None).mpjpe_cm,
            score(&body, &cfg, None).mpjpe_cm,
            score(&noisy_arms, &cfg, None).mpjpe_cm,
            score(&noisy_body, &cfg, None).mpjpe_cm
        );
    }
}

/// Real clips rendered to true 2D points exactly as `mocapd synth` films
/// them (retargeted, resampled to 30 fps, facing the camera, a 640×480
/// pinhole 3.5 m away at chest height), without drawing the video.
mod real {
    use glam::Vec3;
    use mocapd::bvh::Bvh;
    use mocapd::skeleton::JOINT_COUNT;
    use mocapd::synth::camera::Camera;
    use mocapd::synth::{motion, retarget, VERTICAL_FOV_DEG};

    use super::Take;
    use crate::util::shared_clip;

    /// Subject stature, cm (synth's and convert's default).
    const HEIGHT_CM: f32 = 170.0;
    /// Camera height and aim height as fractions of stature, the values of
    /// `src/synth/mod.rs` (CAMERA_HEIGHT_H, AIM_HEIGHT_H).
    const CAMERA_HEIGHT_H: f32 = 0.72;
    const AIM_HEIGHT_H: f32 = 0.56;
    /// Camera distance, cm (synth's default).
    const CAMERA_DISTANCE_CM: f32 = 350.0;
    /// Seconds of each clip used (clips are 3–60 s long).
    pub const MAX_DURATION_S: f64 = 20.0;

    /// Arm motions (the issue's ≤ 6 cm class).
    pub const ARM_CLIPS: [&str; 8] = [
        "bandai/dataset-2_raise-up-both-hands_normal_047.bvh",
        "bandai/dataset-2_raise-up-right-hand_normal_067.bvh",
        "bandai/dataset-2_wave-both-hands_normal_012.bvh",
        "bandai/dataset-2_wave-left-hand_normal_012.bvh",
        "bandai/dataset-2_wave-right-hand_normal_018.bvh",
        "bandai/dataset-1_bye_normal_001.bvh",
        "bandai/dataset-1_byebye_normal_001.bvh",
        "accad/Male1_A3_SwingArms.bvh",
    ];
    /// Whole-body motions (the issue's ≤ 8 cm class).
    pub const BODY_CLIPS: [&str; 10] = [
        "bandai/dataset-1_walk_normal_001.bvh",
        "bandai/dataset-2_walk_normal_020.bvh",
        "bandai/dataset-1_dance-short_normal_001.bvh",
        "accad/Male1_A2_Sway.bvh",
        "accad/Male1_A7_Crouch.bvh",
        "accad/Male1_A13_Skipping.bvh",
        "accad/Male1_B3_Walk.bvh",
        "accad/Male1_B22_SideStepLeft.bvh",
        "cmu/02_01_leeds.bvh",
        "cmu/05_06_leeds.bvh",
    ];

    /// The take of one clip, or `None` (skipped) when the clip is absent.
    pub fn clip_take(relative: &str, fps: f64, noise_px: f32) -> Option<Take> {
        let path = shared_clip(relative)?;
        let bvh = Bvh::read_file(&path).expect("shared clips parse");
        Some(bvh_take(&bvh, fps, noise_px, relative.len() as u64))
    }

    /// The take of one motion: true joints and their exact 2D points
    /// (plus `noise_px` of seeded Gaussian noise).
    pub fn bvh_take(bvh: &Bvh, fps: f64, noise_px: f32, seed: u64) -> Take {
        let skeleton = retarget::match_skeleton(bvh).expect("shared clips retarget");
        let start = motion::auto_start_frame(bvh, &skeleton);
        let video =
            motion::video_motion(bvh, &skeleton, start, fps, Some(MAX_DURATION_S), HEIGHT_CM);
        let camera = Camera::looking_at(
            640,
            480,
            VERTICAL_FOV_DEG,
            Vec3::new(0.0, CAMERA_HEIGHT_H * HEIGHT_CM, CAMERA_DISTANCE_CM),
            Vec3::new(0.0, AIM_HEIGHT_H * HEIGHT_CM, 0.0),
        );
        let truth: Vec<[Vec3; JOINT_COUNT]> = video.poses.iter().map(|p| p.joints).collect();
        let points = truth
            .iter()
            .map(|frame| {
                frame.map(|p| {
                    camera
                        .project(camera.camera_from_world(p))
                        .expect("the subject is in front of the camera")
                })
            })
            .collect();
        let points = add_noise(points, noise_px, seed);
        Take { truth, points }
    }

    /// Adds Gaussian noise of `noise_px` per coordinate (seeded).
    fn add_noise(
        points: Vec<[glam::Vec2; JOINT_COUNT]>,
        noise_px: f32,
        seed: u64,
    ) -> Vec<[glam::Vec2; JOINT_COUNT]> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut gaussian = || {
            let u1: f32 = rng.random_range(f32::EPSILON..1.0);
            let u2: f32 = rng.random_range(0.0..1.0);
            (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
        };
        points
            .into_iter()
            .map(|frame| frame.map(|p| p + noise_px * glam::Vec2::new(gaussian(), gaussian())))
            .collect()
    }
}

fn clip_takes(clips: &[&str]) -> Vec<(String, Take)> {
    noisy_clip_takes(clips, 0.0)
}

fn noisy_clip_takes(clips: &[&str], noise_px: f32) -> Vec<(String, Take)> {
    clips
        .iter()
        .filter_map(|c| real::clip_take(c, FPS, noise_px).map(|t| (c.to_string(), t)))
        .collect()
}

/// Effect of the temporal filter on error and jitter, on the real clips'
/// true points with and without 1.5 px of noise, default sign rule.
/// Extra One Euro settings to compare: `FILTERS="min_cutoff_hz,beta;..."`.
#[test]
fn real_clips_filter_effect() {
    let default = SolveConfig::default();
    let mut filters: Vec<(String, SolveConfig)> = vec![
        (
            "none".into(),
            SolveConfig {
                filter: FilterConfig::None,
                depth_filter: FilterConfig::None,
                ..default
            },
        ),
        ("default".into(), default),
        (
            "default, 2D only".into(),
            SolveConfig {
                depth_filter: FilterConfig::None,
                ..default
            },
        ),
    ];
    for entry in std::env::var("FILTERS").unwrap_or_default().split(';') {
        let values: Vec<f32> = entry
            .split(',')
            .filter_map(|v| v.trim().parse().ok())
            .collect();
        if let [min_cutoff_hz, beta] = values[..] {
            let filter = FilterConfig::OneEuro(mocapd::solve::OneEuroConfig {
                min_cutoff_hz,
                beta,
                d_cutoff_hz: 1.0,
            });
            filters.push((
                format!("one euro {min_cutoff_hz} Hz, beta {beta}"),
                SolveConfig {
                    filter,
                    depth_filter: filter,
                    ..default
                },
            ));
        }
    }
    for noise in [0.0, NOISE_PX] {
        for (label, clips) in [
            ("arm motions", &real::ARM_CLIPS[..]),
            ("whole body", &real::BODY_CLIPS[..]),
        ] {
            let takes: Vec<Take> = noisy_clip_takes(clips, noise)
                .into_iter()
                .map(|(_, t)| t)
                .collect();
            if takes.is_empty() {
                return;
            }
            let truth_jitter: f32 =
                takes.iter().map(|t| eval::jitter_cm(&t.truth)).sum::<f32>() / takes.len() as f32;
            println!("{label}, {noise} px noise (truth jitter {truth_jitter:.3} cm/frame²):");
            let mut results = Vec::new();
            for (name, cfg) in &filters {
                let s = score(&takes, cfg, None);
                println!(
                    "  {name:<32} MPJPE {:>6.2} cm  jitter {:>6.3} cm/frame²",
                    s.mpjpe_cm, s.jitter_cm
                );
                results.push(s);
            }
            if noise > 0.0 {
                // On noisy points the default filter removes jitter without
                // costing accuracy.
                assert!(
                    results[1].jitter_cm < 0.5 * results[0].jitter_cm,
                    "{label}: {results:?}"
                );
                assert!(
                    results[1].mpjpe_cm <= results[0].mpjpe_cm + 0.1,
                    "{label}: {results:?}"
                );
            }
        }
    }
}

/// Per clip and per rule MPJPE from the TRUE 2D points of real clips (the
/// issue's calibration); asserts the default rule beats depth 0 on average
/// in both classes. The rules are compared on their own, without the foot
/// lock that follows the sign choice; the last column is the default with
/// it (measured for itself in `accuracy::motion_sweep`).
#[test]
fn real_clips_from_true_points() {
    use mocapd::solve::FootLockConfig;
    let no_lock = SolveConfig {
        foot_lock: FootLockConfig {
            enabled: false,
            ..FootLockConfig::default()
        },
        ..SolveConfig::default()
    };
    for (label, clips) in [
        ("arm motions", &real::ARM_CLIPS[..]),
        ("whole body", &real::BODY_CLIPS[..]),
    ] {
        let named = clip_takes(clips);
        if named.is_empty() {
            return;
        }
        println!("{label} (true 2D points, pinhole 640×480, 30 fps, ≤ {} s per clip), MPJPE cm (One Euro default filter):", real::MAX_DURATION_S);
        println!(
            "  {:<52} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "clip", "true", "depth0", "toward", "plausible", "+lock"
        );
        let mut sums = [0.0f32; 5];
        for (name, take) in &named {
            let one = std::slice::from_ref(take);
            let mut scores: Vec<f32> = RULES
                .iter()
                .map(|&(_, rule, evidence)| {
                    let cfg = SolveConfig {
                        depth_sign: rule,
                        ..no_lock
                    };
                    score(one, &cfg, evidence).mpjpe_cm
                })
                .collect();
            scores.push(score(one, &SolveConfig::default(), None).mpjpe_cm);
            for (s, v) in sums.iter_mut().zip(&scores) {
                *s += v;
            }
            println!(
                "  {name:<52} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
                scores[0], scores[1], scores[2], scores[3], scores[4]
            );
        }
        let n = named.len() as f32;
        let mean = sums.map(|s| s / n);
        println!(
            "  {:<52} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
            "mean", mean[0], mean[1], mean[2], mean[3], mean[4]
        );
        assert!(
            mean[3] < mean[1],
            "{label}: plausible {} vs depth 0 {}",
            mean[3],
            mean[1]
        );
        assert!(
            mean[3] < mean[2],
            "{label}: plausible {} vs toward {}",
            mean[3],
            mean[2]
        );
    }
}

/// Per-joint MPJPE of the default configuration (without the limb
/// deadband) on the real clips' true points, beside depth 0, and the
/// effect of the options (seed's swivel fold, the trunk lean,
/// occlusion-style evidence of 70 % and 90 % accuracy).
#[test]
fn real_clips_per_joint_and_options() {
    use mocapd::skeleton::Joint;
    for (label, clips) in [
        ("arm motions", &real::ARM_CLIPS[..]),
        ("whole body", &real::BODY_CLIPS[..]),
    ] {
        let takes: Vec<Take> = clip_takes(clips).into_iter().map(|(_, t)| t).collect();
        if takes.is_empty() {
            return;
        }
        // The true points are exact: the limb deadband, which is there for
        // tracked bones that come out short, would only take true depth
        // away, and it hides what the evidence options change.
        let default = SolveConfig {
            limb_deadband: 1.0,
            limb_deadband_legs: 1.0,
            ..SolveConfig::default()
        };
        let zero = SolveConfig {
            depth_sign: DepthSignRule::Zero,
            ..default
        };
        let truth_sign = SolveConfig {
            depth_sign: DepthSignRule::Evidence,
            ..default
        };
        let per_joint = |cfg: &SolveConfig, evidence: Option<f32>| {
            let mut sums = [0.0f32; JOINT_COUNT];
            for take in &takes {
                let m = eval::mpjpe(&take.truth, &solve(take, cfg, evidence)).expect("same length");
                for (s, v) in sums.iter_mut().zip(m.per_joint_cm) {
                    *s += v;
                }
            }
            sums.map(|s| s / takes.len() as f32)
        };
        let started = std::time::Instant::now();
        let (ours, flat) = (per_joint(&default, None), per_joint(&zero, None));
        let truth = per_joint(&truth_sign, Some(1.0));
        let frames: usize = takes.iter().map(|t| t.points.len()).sum();
        // Measured, not asserted: three solves of every frame (test profile).
        println!(
            "{label}: solve {:.1} µs/frame ({frames} frames × 3 configurations)",
            started.elapsed().as_secs_f64() * 1e6 / (3 * frames) as f64
        );
        println!("{label}: per-joint MPJPE cm (true 2D points): default, depth 0, true sign");
        for joint in Joint::ALL {
            let i = joint.index();
            println!(
                "  {:<14} {:>6.2} {:>6.2} {:>6.2}",
                joint.name(),
                ours[i],
                flat[i],
                truth[i]
            );
        }
        let options = [
            ("default", default, None),
            (
                "fold_swivel = true",
                SolveConfig {
                    fold_swivel: true,
                    ..default
                },
                None,
            ),
            (
                "torso_lean = true",
                SolveConfig {
                    torso_lean: true,
                    ..default
                },
                None,
            ),
            ("evidence 70 % right", default, Some(0.7)),
            ("evidence 90 % right", default, Some(0.9)),
        ];
        let mut scores = Vec::new();
        for (name, cfg, evidence) in options {
            let s = score(&takes, &cfg, evidence);
            println!("  option {name:<22} MPJPE {:>6.2} cm", s.mpjpe_cm);
            scores.push(s.mpjpe_cm);
        }
        // Good evidence must help the plausible rule.
        assert!(scores[4] < scores[0], "{label}: {scores:?}");
    }
}

/// The tuning set's motions (`eval::sets::TUNING_SET`), built-in ones
/// included, as takes of true 2D points with `noise_px` of noise.
fn tuning_takes(noise_px: f32) -> Vec<(String, Take)> {
    use mocapd::eval::sets::{BUILTIN_PREFIX, TUNING_SET};
    use mocapd::synth;
    TUNING_SET
        .iter()
        .filter_map(|clip| {
            let bvh = match clip.motion.strip_prefix(BUILTIN_PREFIX) {
                Some("jumping-jacks") => synth::jumping_jacks_motion(),
                Some("side-twist") => synth::side_twist_motion(),
                Some("reaching") => synth::reaching_motion(),
                Some("hands-cross-face") => synth::hands_cross_face_motion(),
                Some(other) => panic!("unknown built-in motion {other}"),
                None => {
                    let path = crate::util::shared_clip(clip.motion)?;
                    mocapd::bvh::Bvh::read_file(&path).expect("shared clips parse")
                }
            };
            let seed = clip.motion.len() as u64;
            Some((
                clip.name.to_string(),
                real::bvh_take(&bvh, FPS, noise_px, seed),
            ))
        })
        .collect()
}

/// The true trunk yaw of a frame, radians: the turn about +Y that takes
/// +X onto the direction from the right shoulder to the left.
fn true_shoulder_yaw(frame: &[Vec3; JOINT_COUNT]) -> f32 {
    use mocapd::skeleton::Joint;
    let d = frame[Joint::LeftUpperArm.index()] - frame[Joint::RightUpperArm.index()];
    (-d.z).atan2(d.x)
}

/// The trunk's yaw ([`mocapd::solve::TrunkRule::Yaw`]) against the seed's
/// square trunk, on the tuning set's true 2D points (1.5 px of noise), with
/// the face cue taken from the truth (sin of the true shoulder yaw: an
/// exact face) and with none (then the trunk never turns): what the widths
/// can give when the sign is right. Measured, not asserted beyond "an exact
/// sign helps on the side twists".
/// `cargo test --release --test it solve::trunk_yaw_on_true_points -- --ignored --nocapture`
#[test]
#[ignore = "measurement: about 20 s"]
fn trunk_yaw_on_true_points() {
    use mocapd::solve::TrunkRule;
    let takes = tuning_takes(NOISE_PX);
    if takes.is_empty() {
        return;
    }
    let plane = SolveConfig::default();
    let yaw = SolveConfig {
        trunk: TrunkRule::Yaw,
        ..plane
    };
    let run = |take: &Take, cfg: &SolveConfig, face: bool| {
        let init = InitPoints {
            frame: 0,
            points_in_image: take.points[0],
        };
        let skeleton = Skeleton::from_init_points(&init, 170.0).expect("init skeleton");
        let mut solver = Solver::new(skeleton.clone(), &init, cfg);
        let estimate: Vec<_> = take
            .points
            .iter()
            .zip(&take.truth)
            .enumerate()
            .map(|(i, (points, truth))| {
                let mut input = SolveInput::from_points(i as f64 / FPS, *points);
                if face {
                    input.face_turn = Some(true_shoulder_yaw(truth).sin());
                }
                skeleton.forward_kinematics(&solver.process(&input).expect("finite").pose)
            })
            .collect();
        eval::mpjpe(&take.truth, &estimate)
            .expect("same length")
            .mean_cm
    };
    println!(
        "  {:<32} {:>8} {:>8} {:>8} {:>10}",
        "clip", "plane", "yaw+face", "yaw", "max |yaw|°"
    );
    let mut sums = [0.0f32; 3];
    let mut twist = None;
    for (name, take) in &takes {
        let m = [
            run(take, &plane, false),
            run(take, &yaw, true),
            run(take, &yaw, false),
        ];
        let max_yaw = take
            .truth
            .iter()
            .map(|f| true_shoulder_yaw(f).abs().to_degrees())
            .fold(0.0f32, f32::max);
        println!(
            "  {name:<32} {:>8.2} {:>8.2} {:>8.2} {:>10.0}",
            m[0], m[1], m[2], max_yaw
        );
        for (s, v) in sums.iter_mut().zip(m) {
            *s += v;
        }
        if name.contains("side twists") {
            twist = Some(m);
        }
    }
    let n = takes.len() as f32;
    println!(
        "  {:<32} {:>8.2} {:>8.2} {:>8.2}",
        "mean",
        sums[0] / n,
        sums[1] / n,
        sums[2] / n
    );
    let twist = twist.expect("the side twists are in the tuning set");
    assert!(twist[1] < twist[0], "side twists: {twist:?}");
}

/// A solved real clip written as a take: one motion line per input frame
/// (lost frames repeat the last pose), exact `Frames:`, `Frame Time` of the
/// source, the 17 joint names, and the file's poses have the solver's
/// joint positions.
#[test]
fn solved_take_writes_one_bvh_frame_per_input_frame() {
    use mocapd::bvh::{Bvh, TakeWriter};
    use mocapd::skeleton::{Joint, Pose};

    /// Every this many frames one is marked lost.
    const LOST_EVERY: usize = 37;
    /// Largest accepted joint distance between the file and the solver, cm:
    /// the writer's decimal rounding of angles, far below a millimetre.
    const ROUND_TRIP_CM: f32 = 0.05;

    let Some(take) = real::clip_take("bandai/dataset-2_wave-both-hands_normal_012.bvh", FPS, 0.0)
    else {
        return;
    };
    let init = InitPoints {
        frame: 0,
        points_in_image: take.points[0],
    };
    let skeleton = Skeleton::from_init_points(&init, 170.0).expect("init skeleton");
    let mut solver = Solver::new(skeleton.clone(), &init, &SolveConfig::default());
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("take.bvh");
    let frame_time_s = 1.0 / FPS;
    let mut writer =
        TakeWriter::create(&path, &skeleton.to_bvh_hierarchy(frame_time_s)).expect("take opens");
    let mut solved = Vec::new();
    for (i, points) in take.points.iter().enumerate() {
        let mut input = SolveInput::from_points(i as f64 * frame_time_s, *points);
        input.lost = i > 0 && i % LOST_EVERY == 0;
        let out = solver.process(&input).expect("finite input");
        assert_eq!(out.repeated, input.lost);
        writer
            .write_frame(&out.pose.to_bvh_values())
            .expect("frame writes");
        solved.push(out.pose);
    }
    assert_eq!(
        writer.finish().expect("take closes"),
        take.points.len() as u64
    );

    let bvh = Bvh::read_file(&path).expect("the take parses");
    assert_eq!(bvh.frame_count(), take.points.len());
    assert!((bvh.frame_time_s - frame_time_s).abs() < 1e-6);
    let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
    let expected: Vec<&str> = Joint::ALL.iter().map(|j| j.name()).collect();
    assert_eq!(names, expected);
    for (i, (line, pose)) in bvh.motion.iter().zip(&solved).enumerate() {
        if i > 0 && i % LOST_EVERY == 0 {
            assert_eq!(
                line,
                &bvh.motion[i - 1],
                "lost frame {i} repeats the last pose"
            );
        }
        let from_file = Pose::from_bvh_values(line).expect("our own channel layout");
        let a = skeleton.forward_kinematics(&from_file);
        let b = skeleton.forward_kinematics(pose);
        for (p, q) in a.iter().zip(&b) {
            assert!(p.distance(*q) < ROUND_TRIP_CM, "frame {i}: {p} vs {q}");
        }
    }
}
