//! Unit tests of the solve stage.

use glam::{Quat, Vec2, Vec3};
use proptest::prelude::*;

use super::ik::{fold_swivel, solve_limb, swivel_from_middle, Limb};
use super::*;
use crate::eval::pose3d::{self as eval, MotionKind, Projection};
use crate::skeleton::{InitPoints, Joint, Pose, Skeleton, JOINT_COUNT};
use crate::test_support::property_config;

fn skeleton() -> Skeleton {
    crate::skeleton::synthetic_skeleton().expect("synthetic skeleton")
}

/// Smallest difference of two angles, radians.
fn angle_gap(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(std::f32::consts::TAU);
    d.min(std::f32::consts::TAU - d)
}

fn unit_vector(theta: f32, z: f32) -> Vec3 {
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * theta.cos(), r * theta.sin(), z)
}

/// FK(IK(target)) reaches the target within 1e-4 of the limb length and
/// the middle joint lands at the requested swivel.
fn check_ik_case(
    limb_index: usize,
    parent_axis: (f32, f32),
    parent_angle: f32,
    dir: (f32, f32),
    reach_fraction: f32,
    swivel: f32,
) -> Result<(), TestCaseError> {
    let skeleton = skeleton();
    let limb = Limb::ALL[limb_index];
    let rest = limb.rest(&skeleton);
    let (upper_cm, lower_cm) = rest.lengths_cm();
    let axis = unit_vector(dir.0, dir.1);
    // The swivel-zero direction is singular only for an axis opposite
    // to the rest limb (through the body); stay clear of it.
    prop_assume!(axis.dot(rest.upper_offset_cm.normalize()) > -0.95);
    let min_reach = (upper_cm - lower_cm).abs();
    let max_reach = upper_cm + lower_cm;
    let distance = min_reach + reach_fraction * (max_reach - min_reach);
    let target_local = axis * distance;

    let [root, middle, end] = limb.joints();
    let parent = root.parent().expect("limb roots have parents");
    let mut pose = Pose::rest(&skeleton);
    pose.local_rotations[parent.index()] =
        Quat::from_axis_angle(unit_vector(parent_axis.0, parent_axis.1), parent_angle);
    let parent_world = skeleton.world_rotations(&pose)[parent.index()];
    let root_world = skeleton.forward_kinematics(&pose)[root.index()];
    let target_world = root_world + parent_world * target_local;

    let solution = solve_limb(&rest, target_local, swivel);
    prop_assert!(solution.reached);
    pose.local_rotations[root.index()] = solution.root_local;
    pose.local_rotations[middle.index()] = solution.middle_local;
    let positions = skeleton.forward_kinematics(&pose);
    let limb_cm = upper_cm + lower_cm;
    let miss_cm = positions[end.index()].distance(target_world);
    prop_assert!(miss_cm <= 1e-4 * limb_cm, "end misses by {miss_cm} cm");
    prop_assert!(
        (positions[middle.index()].distance(root_world) - upper_cm).abs() <= 1e-4 * limb_cm
    );

    let middle_local = parent_world.inverse() * (positions[middle.index()] - root_world);
    let radius = (middle_local - middle_local.dot(axis) * axis).length();
    // The swivel is only defined when the middle joint is off the axis.
    prop_assume!(radius > 0.01 * upper_cm);
    let measured = swivel_from_middle(&rest, target_local, middle_local, false);
    prop_assert!(
        angle_gap(measured, swivel) < 1e-3,
        "swivel {measured} for {swivel}"
    );
    Ok(())
}

/// A case proptest once shrank to: the target at the limb's minimum reach
/// with zero rotations everywhere.
#[test]
fn ik_reaches_target_at_minimum_reach_from_rest() {
    check_ik_case(0, (0.0, 0.0), 0.0, (0.0, 0.0), 0.02, 0.0).expect("IK case holds");
}

proptest! {
    #![proptest_config(property_config(512))]

    /// The IK property for random parent rotations, reachable targets and
    /// swivel angles.
    #[test]
    fn ik_reaches_target_at_requested_swivel(
        limb_index in 0usize..4,
        parent_axis in (0.0f32..std::f32::consts::TAU, -1.0f32..1.0),
        parent_angle in -1.0f32..1.0,
        dir in (0.0f32..std::f32::consts::TAU, -1.0f32..1.0),
        reach_fraction in 0.02f32..0.98,
        swivel in -3.1f32..3.1,
    ) {
        check_ik_case(limb_index, parent_axis, parent_angle, dir, reach_fraction, swivel)?;
    }

    /// The elbow and knee are pure hinges bending their natural way: the
    /// middle joint's local rotation is about the rest hinge axis, with a
    /// non-negative angle.
    #[test]
    fn middle_joint_is_a_forward_hinge(
        limb_index in 0usize..4,
        dir in (0.0f32..std::f32::consts::TAU, -1.0f32..1.0),
        reach_fraction in 0.05f32..0.95,
        swivel in -3.1f32..3.1,
    ) {
        let skeleton = skeleton();
        let limb = Limb::ALL[limb_index];
        let rest = limb.rest(&skeleton);
        let (upper_cm, lower_cm) = rest.lengths_cm();
        let axis = unit_vector(dir.0, dir.1);
        prop_assume!(axis.dot(rest.upper_offset_cm.normalize()) > -0.95);
        let distance = (upper_cm - lower_cm).abs() + reach_fraction * 2.0 * upper_cm.min(lower_cm);
        let solution = solve_limb(&rest, axis * distance, swivel);
        let (hinge, angle) = solution.middle_local.to_axis_angle();
        let rest_dir = rest.upper_offset_cm.normalize();
        // Flexion moves the lower bone away from the swivel-zero side.
        let natural_hinge = rest_dir.cross(-rest.swivel_zero_rest);
        prop_assert!(angle >= 0.0);
        prop_assert!(hinge.dot(natural_hinge) > 0.999, "hinge {hinge} vs {natural_hinge}");
    }
}

#[test]
fn fold_keeps_the_swivel_within_a_quarter_turn() {
    use std::f32::consts::PI;
    assert_eq!(fold_swivel(0.3), 0.3);
    assert!((fold_swivel(2.0 * PI / 3.0) - PI / 3.0).abs() < 1e-6);
    assert!((fold_swivel(-2.0 * PI / 3.0) + PI / 3.0).abs() < 1e-6);
    assert!((fold_swivel(PI / 2.0) - PI / 2.0).abs() < 1e-6);
}

#[test]
fn out_of_reach_target_is_clamped_along_its_ray() {
    let skeleton = skeleton();
    let rest = Limb::LeftArm.rest(&skeleton);
    let (upper_cm, lower_cm) = rest.lengths_cm();
    let target = Vec3::new(0.0, 2.0 * (upper_cm + lower_cm), 0.0);
    let solution = solve_limb(&rest, target, 0.0);
    assert!(!solution.reached);
    assert!((solution.end_from_root_cm - Vec3::Y * (upper_cm + lower_cm)).length() < 1e-3);
}

#[test]
fn one_euro_passes_constants_and_smooths_noise() {
    let cfg = OneEuroConfig {
        min_cutoff_hz: 1.0,
        beta: 0.0,
        d_cutoff_hz: 1.0,
    };
    let mut constant = OneEuro::new(cfg);
    for _ in 0..100 {
        assert_eq!(constant.filter(5.0, 1.0 / 30.0), 5.0);
    }
    let mut noisy = OneEuro::new(cfg);
    let samples: Vec<f32> = (0..300)
        .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
        .collect();
    let out: Vec<f32> = samples
        .iter()
        .map(|&s| noisy.filter(s, 1.0 / 30.0))
        .collect();
    let tail_amplitude = out[200..].iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(
        tail_amplitude < 0.3,
        "alternating ±1 leaves ±{tail_amplitude}"
    );
}

#[test]
fn alignment_recovers_a_similarity() {
    let source: Vec<Vec3> = (0..40)
        .map(|i| {
            let t = i as f32;
            Vec3::new(
                t.sin() * 30.0,
                (0.7 * t).cos() * 50.0,
                (1.3 * t).sin() * 20.0,
            )
        })
        .collect();
    let rotation = Quat::from_euler(glam::EulerRot::ZXY, 0.4, -1.1, 2.0);
    let target: Vec<Vec3> = source
        .iter()
        .map(|&p| 1.3 * (rotation * p) + Vec3::new(5.0, -2.0, 9.0))
        .collect();
    let similarity = eval::align_similarity(&source, &target).expect("spread");
    assert!((similarity.scale - 1.3).abs() < 1e-6);
    for (s, t) in source.iter().zip(&target) {
        assert!(similarity.apply(*s).distance(*t) < 1e-3);
    }
}

fn truth_frames(skeleton: &Skeleton, poses: &[Pose]) -> Vec<[Vec3; JOINT_COUNT]> {
    poses
        .iter()
        .map(|p| skeleton.forward_kinematics(p))
        .collect()
}

fn orthographic() -> Projection {
    Projection::Orthographic {
        px_per_cm: 2.2,
        centre_px: Vec2::new(320.0, 240.0),
        aim_height_cm: 95.0,
    }
}

/// Evidence that each limb joint is nearer the camera than its parent,
/// from the truth.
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

/// Solves a take and returns the FK joint positions of the solved poses.
fn solve_take(
    truth: &[[Vec3; JOINT_COUNT]],
    points: &[[Vec2; JOINT_COUNT]],
    cfg: &SolveConfig,
    with_evidence: bool,
) -> Vec<[Vec3; JOINT_COUNT]> {
    let init = InitPoints {
        frame: 0,
        points_in_image: points[0],
    };
    let skeleton = Skeleton::from_init_points(&init, 170.0).expect("init skeleton");
    let mut solver = Solver::new(skeleton.clone(), &init, cfg);
    points
        .iter()
        .zip(truth)
        .enumerate()
        .map(|(i, (p, t))| {
            let mut input = SolveInput::from_points(i as f64 / 30.0, *p);
            if with_evidence {
                input.depth_evidence = true_evidence(t);
            }
            let out = solver.process(&input).expect("finite input");
            skeleton.forward_kinematics(&out.pose)
        })
        .collect()
}

#[test]
fn exact_points_with_true_signs_reproduce_the_arms() {
    let truth_skeleton = skeleton();
    let poses = eval::random_motion(&truth_skeleton, MotionKind::Arms, 7, 150, 30.0);
    let truth = truth_frames(&truth_skeleton, &poses);
    let points = eval::project_take(&truth, &orthographic(), 0.0, 1);
    // The method as written: exact points, no filter, no deadband.
    let cfg = SolveConfig {
        depth_sign: DepthSignRule::Evidence,
        filter: FilterConfig::None,
        depth_filter: FilterConfig::None,
        limb_deadband: 1.0,
        limb_deadband_legs: 1.0,
        ..SolveConfig::default()
    };
    let estimate = solve_take(&truth, &points, &cfg, true);
    let error = eval::mpjpe(&truth, &estimate).expect("same length");
    assert!(error.mean_cm < 0.2, "MPJPE {} cm", error.mean_cm);
    let zero = SolveConfig {
        depth_sign: DepthSignRule::Zero,
        ..cfg
    };
    let flat =
        eval::mpjpe(&truth, &solve_take(&truth, &points, &zero, false)).expect("same length");
    assert!(
        flat.mean_cm > 5.0 * error.mean_cm.max(0.1),
        "depth 0 gives {}",
        flat.mean_cm
    );
}

#[test]
fn lost_frame_repeats_the_last_pose() {
    let skeleton = skeleton();
    let poses = eval::random_motion(&skeleton, MotionKind::WholeBody, 3, 40, 30.0);
    let truth = truth_frames(&skeleton, &poses);
    let points = eval::project_take(&truth, &orthographic(), 0.0, 1);
    let init = InitPoints {
        frame: 0,
        points_in_image: points[0],
    };
    let mut solver = Solver::new(skeleton, &init, &SolveConfig::default());
    let tracked = solver
        .process(&SolveInput::from_points(0.0, points[30]))
        .expect("finite");
    let mut lost = SolveInput::from_points(1.0 / 30.0, points[10]);
    lost.lost = true;
    let repeated = solver.process(&lost).expect("lost frames never fail");
    assert!(repeated.repeated);
    assert_eq!(repeated.pose, tracked.pose);
}

#[test]
fn non_finite_point_is_an_error_naming_the_joint() {
    let skeleton = skeleton();
    let rest = skeleton.forward_kinematics(&Pose::rest(&skeleton));
    let points = rest.map(|p| orthographic().project(p));
    let init = InitPoints {
        frame: 0,
        points_in_image: points,
    };
    let mut solver = Solver::new(skeleton, &init, &SolveConfig::default());
    let mut bad = points;
    bad[Joint::LeftHand.index()].x = f32::NAN;
    let err = solver
        .process(&SolveInput::from_points(0.0, bad))
        .expect_err("NaN point");
    assert!(err.to_string().contains("LeftHand"), "{err}");
}

#[test]
fn config_validation_names_the_bad_key() {
    assert!(SolveConfig::default().validate().is_ok());
    let mut cfg = SolveConfig::default();
    cfg.sign_costs.velocity_carry = 1.5;
    let err = cfg.validate().expect_err("carry above 1");
    assert!(
        err.to_string().contains("sign_costs.velocity_carry"),
        "{err}"
    );
    let cfg: SolveConfig = toml::from_str(
        "depth_filter = { kind = \"one_euro\", min_cutoff_hz = 0.0, beta = 0.0, d_cutoff_hz = 1.0 }",
    )
    .expect("parses");
    let err = cfg.validate().expect_err("zero cutoff");
    assert!(
        err.to_string().contains("depth_filter.min_cutoff_hz"),
        "{err}"
    );
}

#[test]
fn config_round_trips_through_toml_and_rejects_unknown_keys() {
    let cfg = SolveConfig::default();
    let text = toml::to_string(&cfg).expect("serialises");
    let back: SolveConfig = toml::from_str(&text).expect("parses");
    assert_eq!(back, cfg);
    assert!(toml::from_str::<SolveConfig>("depth_sine = \"zero\"").is_err());
    let zero: SolveConfig = toml::from_str("depth_sign = \"zero\"").expect("parses");
    assert_eq!(zero.depth_sign, DepthSignRule::Zero);
}

proptest! {
    #![proptest_config(property_config(128))]

    /// Whatever finite points the tracker sends (limbs far too long or
    /// collapsed, torso upside down), every rule gives finite rotations and
    /// positions.
    #[test]
    fn solver_output_is_finite_for_any_finite_points(
        coords in proptest::collection::vec((-200.0f32..840.0, -200.0f32..680.0), JOINT_COUNT * 3),
        rule_index in 0usize..4,
        lean in any::<bool>(),
        yaw in any::<bool>(),
        face in -1.0f32..1.0,
    ) {
        let skeleton = skeleton();
        let rest = skeleton.forward_kinematics(&Pose::rest(&skeleton));
        let init = InitPoints {
            frame: 0,
            points_in_image: rest.map(|p| orthographic().project(p)),
        };
        let rules = [
            DepthSignRule::Zero,
            DepthSignRule::TowardCamera,
            DepthSignRule::Evidence,
            DepthSignRule::Plausible,
        ];
        let cfg = SolveConfig {
            depth_sign: rules[rule_index],
            torso_lean: lean,
            trunk: if yaw { TrunkRule::Yaw } else { TrunkRule::Plane },
            ..SolveConfig::default()
        };
        let mut solver = Solver::new(skeleton.clone(), &init, &cfg);
        for (frame, chunk) in coords.chunks_exact(JOINT_COUNT).enumerate() {
            let mut points = [Vec2::ZERO; JOINT_COUNT];
            for (p, &(x, y)) in points.iter_mut().zip(chunk) {
                *p = Vec2::new(x, y);
            }
            let mut input = SolveInput::from_points(frame as f64 / 30.0, points);
            input.face_turn = Some(face);
            let out = solver
                .process(&input)
                .expect("finite points are accepted");
            prop_assert!(out.pose.local_rotations.iter().all(|q| q.is_finite()));
            prop_assert!(out.points_cm.iter().all(|p| p.is_finite()));
            let positions = skeleton.forward_kinematics(&out.pose);
            prop_assert!(positions.iter().all(|p| p.is_finite()));
        }
    }
}

/// A subject standing with the trunk turned by `yaw_deg` about the
/// vertical (arms hanging), solved from exact orthographic points with the
/// face cue `face`: the error of the shoulders, cm.
fn shoulder_error_when_turned(yaw_deg: f32, cfg: &SolveConfig, face: Option<f32>) -> f32 {
    let skeleton = skeleton();
    let rest = Pose::rest(&skeleton);
    let mut turned = rest;
    turned.local_rotations[Joint::Hips.index()] = Quat::from_rotation_y(yaw_deg.to_radians());
    let truth = truth_frames(&skeleton, &[rest, turned, turned]);
    let points = eval::project_take(&truth, &orthographic(), 0.0, 1);
    let init = InitPoints {
        frame: 0,
        points_in_image: points[0],
    };
    let solved_skeleton = Skeleton::from_init_points(&init, 170.0).expect("init skeleton");
    let mut solver = Solver::new(solved_skeleton.clone(), &init, cfg);
    let mut last = None;
    for (i, p) in points.iter().enumerate() {
        let mut input = SolveInput::from_points(i as f64 / 30.0, *p);
        input.face_turn = face;
        last = Some(solver.process(&input).expect("finite").pose);
    }
    let solved = solved_skeleton.forward_kinematics(&last.expect("frames"));
    let hips = |f: &[Vec3; JOINT_COUNT]| f[Joint::Hips.index()];
    [Joint::LeftUpperArm, Joint::RightUpperArm]
        .iter()
        .map(|j| {
            let t = truth[2][j.index()] - hips(&truth[2]);
            let s = solved[j.index()] - hips(&solved);
            t.distance(s)
        })
        .fold(0.0, f32::max)
}

#[test]
fn a_turned_trunk_puts_the_shoulders_where_they_are_once_the_face_gives_the_sign() {
    let exact = SolveConfig {
        filter: FilterConfig::None,
        depth_filter: FilterConfig::None,
        foot_lock: FootLockConfig {
            enabled: false,
            ..FootLockConfig::default()
        },
        ..SolveConfig::default()
    };
    let plane = SolveConfig {
        trunk: TrunkRule::Plane,
        ..exact
    };
    let yaw = SolveConfig {
        trunk: TrunkRule::Yaw,
        ..exact
    };
    for yaw_deg in [-50.0f32, 40.0] {
        let face = Some(yaw_deg.to_radians().sin());
        let square = shoulder_error_when_turned(yaw_deg, &plane, face);
        let turned = shoulder_error_when_turned(yaw_deg, &yaw, face);
        assert!(
            square > 5.0,
            "{yaw_deg}°: the square trunk is {square} cm off"
        );
        assert!(
            turned < 1.0,
            "{yaw_deg}°: the turned trunk is {turned} cm off"
        );
        // The wrong sign from the face puts them mirrored, further off.
        let wrong = shoulder_error_when_turned(yaw_deg, &yaw, face.map(|f| -f));
        assert!(
            wrong > square,
            "{yaw_deg}°: wrong sign {wrong} vs square {square}"
        );
        // No face: no sign, so square.
        let blind = shoulder_error_when_turned(yaw_deg, &yaw, None);
        assert!((blind - square).abs() < 1e-3, "{blind} vs {square}");
    }
}

#[test]
fn centroid_and_principal_axis_drive_the_root_when_configured() {
    let skeleton = skeleton();
    let rest = skeleton.forward_kinematics(&Pose::rest(&skeleton));
    let points = rest.map(|p| orthographic().project(p));
    let init = InitPoints {
        frame: 0,
        points_in_image: points,
    };
    let cfg = SolveConfig {
        root_translation: RootTranslation::Centroid,
        root_rotation: RootRotation::PrincipalAxis,
        filter: FilterConfig::None,
        depth_filter: FilterConfig::None,
        ..SolveConfig::default()
    };
    let mut solver = Solver::new(skeleton.clone(), &init, &cfg);
    let mut first = SolveInput::from_points(0.0, points);
    first.centroid_in_image = Some(Vec2::new(300.0, 250.0));
    first.axis_deg = Some(2.0);
    let at_start = solver.process(&first).expect("finite");
    let mut moved = first;
    moved.time_s = 1.0 / 30.0;
    moved.centroid_in_image = Some(Vec2::new(310.0, 245.0));
    moved.axis_deg = Some(12.0);
    let out = solver.process(&moved).expect("finite");
    let shift_cm = out.pose.root_position_cm - at_start.pose.root_position_cm;
    let s = skeleton.cm_per_px;
    // Image x right → +X; image y down → −Y.
    assert!(
        (shift_cm - Vec3::new(10.0 * s, 5.0 * s, 0.0)).length() < 1e-3,
        "{shift_cm}"
    );
    // The axis leaning 10° more toward image +x is a −10° roll about +Z.
    let up = out.pose.local_rotations[Joint::Hips.index()] * Vec3::Y;
    let roll_deg = (-up.x).atan2(up.y).to_degrees();
    assert!((roll_deg + 10.0).abs() < 0.01, "roll {roll_deg}°");
}

/// The rest pose's points with 1.5 px of deterministic jitter on every
/// point, for `frames` frames; from `lift_from` on the left foot rises
/// 2 px per frame.
fn standing_with_jitter(frames: usize, lift_from: usize) -> Vec<[Vec2; JOINT_COUNT]> {
    let skeleton = skeleton();
    let rest = skeleton
        .forward_kinematics(&Pose::rest(&skeleton))
        .map(|p| orthographic().project(p));
    (0..frames)
        .map(|t| {
            let mut points = rest;
            for (j, p) in points.iter_mut().enumerate() {
                let phase = (t * 7 + j * 13) as f32;
                *p += 1.5 * Vec2::new(phase.sin(), (1.7 * phase).cos());
            }
            if t >= lift_from {
                points[Joint::LeftFoot.index()].y -= 2.0 * (t - lift_from) as f32;
            }
            points
        })
        .collect()
}

fn solved_feet(points: &[[Vec2; JOINT_COUNT]], cfg: &SolveConfig) -> Vec<[Vec3; 2]> {
    let truth = vec![[Vec3::ZERO; JOINT_COUNT]; points.len()];
    solve_take(&truth, points, cfg, false)
        .iter()
        .map(|f| [f[Joint::LeftFoot.index()], f[Joint::RightFoot.index()]])
        .collect()
}

/// Path length of each foot over the frames from `from`, cm.
fn foot_paths_cm(feet: &[[Vec3; 2]], from: usize) -> [f32; 2] {
    let mut path = [0.0; 2];
    for t in from + 1..feet.len() {
        for (k, p) in path.iter_mut().enumerate() {
            *p += feet[t][k].distance(feet[t - 1][k]);
        }
    }
    path
}

#[test]
fn planted_feet_hold_still_through_point_jitter() {
    let points = standing_with_jitter(60, usize::MAX);
    let locked = solved_feet(&points, &SolveConfig::default());
    let free = solved_feet(
        &points,
        &SolveConfig {
            foot_lock: FootLockConfig {
                enabled: false,
                ..FootLockConfig::default()
            },
            ..SolveConfig::default()
        },
    );
    let settle = 10;
    let (held, loose) = (foot_paths_cm(&locked, settle), foot_paths_cm(&free, settle));
    for k in 0..2 {
        assert!(held[k] < 0.01, "held foot {k} moved {} cm", held[k]);
        assert!(
            loose[k] > 1.0,
            "the jitter moves a free foot: {} cm",
            loose[k]
        );
    }
}

#[test]
fn a_lifted_foot_follows_its_point_on_the_frame_it_leaves() {
    let lift_from = 30;
    let points = standing_with_jitter(50, lift_from);
    let free_cfg = SolveConfig {
        foot_lock: FootLockConfig {
            enabled: false,
            ..FootLockConfig::default()
        },
        ..SolveConfig::default()
    };
    let truth = vec![[Vec3::ZERO; JOINT_COUNT]; points.len()];
    let locked = solve_take(&truth, &points, &SolveConfig::default(), false);
    let free = solve_take(&truth, &points, &free_cfg, false);
    // Once the lifted foot has risen past the floor margin, no lag: the
    // held solve puts it where the free one does, relative to the hips
    // (the held right foot may lower the whole body by millimetres).
    let (hips, foot) = (Joint::Hips.index(), Joint::LeftFoot.index());
    for t in lift_from + 10..50 {
        let gap = (locked[t][foot] - locked[t][hips]).distance(free[t][foot] - free[t][hips]);
        assert!(gap < 0.05, "frame {t}: lifted foot {gap} cm from its point");
    }
    // The other foot stays held.
    let right: Vec<[Vec3; 2]> = locked
        .iter()
        .map(|f| [f[Joint::RightFoot.index()]; 2])
        .collect();
    assert!(foot_paths_cm(&right, 10)[0] < 0.01);
}
