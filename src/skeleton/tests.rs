//! Unit tests of the skeleton, poses and their BVH mapping.

use glam::{Mat3, Quat, Vec2, Vec3};
use proptest::prelude::*;

use super::*;
use crate::bvh::Bvh;

/// A plausible initial pose in a 640×480 image: standing, arms out.
fn init_points() -> InitPoints {
    use Joint::*;
    let mut points = [Vec2::ZERO; JOINT_COUNT];
    let mut set = |j: Joint, x: f32, y: f32| points[j.index()] = Vec2::new(x, y);
    set(Hips, 320.0, 230.0);
    set(Spine, 320.5, 193.0);
    set(Chest, 320.0, 157.0);
    set(Neck, 320.0, 120.0);
    set(Head, 321.0, 80.0);
    set(LeftUpperArm, 356.0, 128.0);
    set(LeftLowerArm, 410.0, 131.0);
    set(LeftHand, 460.0, 133.0);
    set(RightUpperArm, 285.0, 129.0);
    set(RightLowerArm, 232.0, 130.0);
    set(RightHand, 181.0, 132.0);
    set(LeftUpperLeg, 338.0, 238.0);
    set(LeftLowerLeg, 341.0, 320.0);
    set(LeftFoot, 342.0, 400.0);
    set(RightUpperLeg, 302.0, 238.0);
    set(RightLowerLeg, 299.0, 319.0);
    set(RightFoot, 298.0, 401.0);
    InitPoints {
        frame: 15,
        points_in_image: points,
    }
}

fn skeleton() -> Skeleton {
    Skeleton::from_init_points(&init_points(), 170.0).expect("plausible points")
}

#[test]
fn rest_pose_is_a_t_pose_of_the_subjects_height() {
    use Joint::*;
    let skeleton = skeleton();
    let rest = skeleton.forward_kinematics(&Pose::rest(&skeleton));
    let p = |j: Joint| rest[j.index()];
    // Arms straight out along ±X, the subject's left along +X.
    assert!(p(LeftHand).x > p(LeftLowerArm).x && p(LeftLowerArm).x > p(LeftUpperArm).x);
    assert!(p(RightHand).x < p(RightLowerArm).x && p(RightLowerArm).x < p(RightUpperArm).x);
    assert_eq!(p(LeftHand).y, p(LeftUpperArm).y);
    // Legs straight down, spine and neck straight up.
    assert_eq!(p(LeftFoot).x, p(LeftUpperLeg).x);
    assert!(p(LeftFoot).y < p(LeftLowerLeg).y && p(LeftLowerLeg).y < p(LeftUpperLeg).y);
    for j in [Spine, Chest, Neck, Head] {
        assert_eq!(p(j).x, 0.0);
        assert!(p(j).y > p(j.parent().expect("has parent")).y);
    }
    assert!(rest.iter().all(|q| q.z == 0.0));
    // Head top at stature, toes on the floor.
    let ends = skeleton.end_site_world_positions(&Pose::rest(&skeleton));
    let head_top = ends[Head.index()].expect("head top end site");
    assert!((head_top.y - 170.0).abs() < 0.01, "head top at {head_top}");
    let toe = ends[LeftFoot.index()].expect("toe end site");
    assert!(toe.y.abs() < 0.01 && toe.z > 0.0, "toe at {toe}");
}

#[test]
fn bone_lengths_come_from_the_image_scaled_to_cm() {
    let skeleton = skeleton();
    let points = init_points().points_in_image;
    let px = |a: Joint, b: Joint| points[a.index()].distance(points[b.index()]);
    // Head-centre-to-ankle in the rest pose, in px: the vertical chain.
    let chain_px = px(Joint::Head, Joint::Neck)
        + px(Joint::Neck, Joint::Chest)
        + px(Joint::Chest, Joint::Spine)
        + px(Joint::Spine, Joint::Hips)
        + 8.0 // hip joints sit 8 px below Hips in the image
        + px(Joint::LeftLowerLeg, Joint::LeftUpperLeg).max(px(Joint::RightLowerLeg, Joint::RightUpperLeg))
        + px(Joint::LeftFoot, Joint::LeftLowerLeg).max(px(Joint::RightFoot, Joint::RightLowerLeg));
    let expected_cm_per_px = 170.0 * HEAD_CENTRE_TO_ANKLE_PER_STATURE / chain_px;
    assert!((skeleton.cm_per_px - expected_cm_per_px).abs() < 1e-4);
    let forearm_px =
        px(Joint::LeftHand, Joint::LeftLowerArm).max(px(Joint::RightHand, Joint::RightLowerArm));
    let forearm_cm = skeleton.bone_length_cm(Joint::LeftHand);
    assert!((forearm_cm - forearm_px * skeleton.cm_per_px).abs() < 1e-3);
    assert_eq!(forearm_cm, skeleton.bone_length_cm(Joint::RightHand));
    assert!((skeleton.bone_length_px(Joint::RightHand) - forearm_px).abs() < 1e-3);
    assert_eq!(skeleton.bone_length_cm(Joint::Hips), 0.0);
    // A plausible adult: forearm 20–35 cm.
    assert!((20.0..35.0).contains(&forearm_cm), "{forearm_cm}");
}

#[test]
fn degenerate_initial_points_are_rejected_naming_the_problem() {
    let mut init = init_points();
    init.points_in_image[Joint::LeftLowerArm.index()] =
        init.points_in_image[Joint::LeftUpperArm.index()];
    let err = Skeleton::from_init_points(&init, 170.0).expect_err("zero bone");
    assert!(matches!(
        err,
        SkeletonError::DegenerateBone {
            parent: Joint::LeftUpperArm,
            child: Joint::LeftLowerArm,
            ..
        }
    ));
    assert!(
        err.to_string().contains("LeftUpperArm→LeftLowerArm"),
        "{err}"
    );

    let mut init = init_points();
    init.points_in_image[Joint::Neck.index()].x = f32::NAN;
    let err = Skeleton::from_init_points(&init, 170.0).expect_err("NaN");
    assert!(err.to_string().contains("Neck"), "{err}");

    for height in [1.7, 0.0, f32::NAN, 1000.0] {
        assert!(matches!(
            Skeleton::from_init_points(&init_points(), height),
            Err(SkeletonError::BadHeight { .. })
        ));
    }

    let mut upside_down = init_points();
    for p in &mut upside_down.points_in_image {
        p.y = 480.0 - p.y;
    }
    assert!(matches!(
        Skeleton::from_init_points(&upside_down, 170.0),
        Err(SkeletonError::NotUpright { .. })
    ));
}

#[test]
fn forward_kinematics_rotates_children_about_the_joint() {
    let skeleton = skeleton();
    let mut pose = Pose::rest(&skeleton);
    // Left arm raised 90° about +Z: +X turns to +Y.
    pose.local_rotations[Joint::LeftUpperArm.index()] =
        Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
    let positions = skeleton.forward_kinematics(&pose);
    let shoulder = positions[Joint::LeftUpperArm.index()];
    let hand = positions[Joint::LeftHand.index()];
    let arm_cm =
        skeleton.bone_length_cm(Joint::LeftLowerArm) + skeleton.bone_length_cm(Joint::LeftHand);
    assert!(
        hand.abs_diff_eq(shoulder + Vec3::new(0.0, arm_cm, 0.0), 1e-3),
        "{hand}"
    );
    // Moving the root moves everything; world rotations compose.
    pose.root_position_cm += Vec3::new(10.0, 0.0, -5.0);
    pose.local_rotations[Joint::LeftLowerArm.index()] = Quat::from_rotation_x(0.3);
    let moved = skeleton.forward_kinematics(&pose);
    assert!(
        moved[Joint::LeftUpperArm.index()].abs_diff_eq(shoulder + Vec3::new(10.0, 0.0, -5.0), 1e-4)
    );
    let world = skeleton.world_rotations(&pose);
    let want = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2) * Quat::from_rotation_x(0.3);
    assert!(world[Joint::LeftHand.index()].abs_diff_eq(want, 1e-6));
}

/// Angles in degrees, kept off the gimbal lock at x = ±90°.
fn zxy_degrees() -> impl Strategy<Value = (f32, f32, f32)> {
    (-179.0f32..179.0, -85.0f32..85.0, -179.0f32..179.0)
}

proptest! {
    #![proptest_config(crate::test_support::property_config(256))]

    /// The required check of the rotation order against explicit matrices.
    #[test]
    fn rotation_order_is_rz_rx_ry((z, x, y) in zxy_degrees()) {
        let explicit = Mat3::from_rotation_z(z.to_radians())
            * Mat3::from_rotation_x(x.to_radians())
            * Mat3::from_rotation_y(y.to_radians());
        let euler = Mat3::from_quat(Quat::from_euler(ROTATION_EULER, z.to_radians(), x.to_radians(), y.to_radians()));
        prop_assert!(euler.abs_diff_eq(explicit, 1e-5), "{euler} vs {explicit}");

        // Pose → BVH values recovers the angles from the matrix product.
        let mut pose = Pose { root_position_cm: Vec3::new(1.0, 2.0, 3.0), local_rotations: [Quat::IDENTITY; JOINT_COUNT] };
        pose.local_rotations[Joint::Chest.index()] = Quat::from_mat3(&explicit);
        let values = pose.to_bvh_values();
        prop_assert_eq!(values.len(), BVH_VALUE_COUNT);
        prop_assert_eq!(&values[..3], &[1.0, 2.0, 3.0]);
        let chest = 3 + 3 * Joint::Chest.index();
        for (got, want) in values[chest..chest + 3].iter().zip([z, x, y]) {
            prop_assert!((got - want).abs() < 0.02, "{:?} vs {:?}", &values[chest..chest + 3], (z, x, y));
        }
        let back = Pose::from_bvh_values(&values).expect("valid values");
        prop_assert!(back.local_rotations[Joint::Chest.index()].abs_diff_eq(Quat::from_mat3(&explicit), 1e-5)
            || back.local_rotations[Joint::Chest.index()].abs_diff_eq(-Quat::from_mat3(&explicit), 1e-5));
    }

    /// The BVH the skeleton writes, read back by the general parser and its
    /// forward kinematics, puts every joint where `forward_kinematics` does.
    #[test]
    fn bvh_forward_kinematics_agrees_with_the_skeleton(
        angles in proptest::collection::vec(zxy_degrees(), JOINT_COUNT),
        root in proptest::array::uniform3(-100.0f32..100.0),
    ) {
        let skeleton = skeleton();
        let mut pose = Pose { root_position_cm: Vec3::from(root), local_rotations: [Quat::IDENTITY; JOINT_COUNT] };
        for (rotation, (z, x, y)) in pose.local_rotations.iter_mut().zip(&angles) {
            *rotation = Quat::from_euler(ROTATION_EULER, z.to_radians(), x.to_radians(), y.to_radians());
        }
        let text = skeleton.to_bvh(&[pose], 1.0 / 30.0).to_text();
        let bvh = Bvh::parse(&text, "skeleton.bvh").expect("parses");
        let names: Vec<&str> = bvh.joints.iter().map(|j| j.name.as_str()).collect();
        let want_names: Vec<&str> = Joint::ALL.iter().map(|j| j.name()).collect();
        prop_assert_eq!(names, want_names);
        let from_bvh = bvh.world_positions(0);
        let from_skeleton = skeleton.forward_kinematics(&pose);
        for (a, b) in from_bvh.iter().zip(&from_skeleton) {
            prop_assert!(a.abs_diff_eq(*b, 1e-2), "{} vs {}", a, b);
        }
        let ends = bvh.end_site_world_positions(0);
        for (a, b) in ends.iter().zip(skeleton.end_site_world_positions(&pose)) {
            match (a, b) {
                (Some(a), Some(b)) => prop_assert!(a.abs_diff_eq(b, 1e-2)),
                (None, None) => {}
                _ => prop_assert!(false, "end sites differ"),
            }
        }
    }
}

#[test]
fn bvh_values_of_the_wrong_shape_are_rejected() {
    assert!(matches!(
        Pose::from_bvh_values(&[0.0; 10]),
        Err(SkeletonError::ValueCount {
            expected: BVH_VALUE_COUNT,
            found: 10
        })
    ));
    let mut values = vec![0.0; BVH_VALUE_COUNT];
    values[7] = f32::INFINITY;
    assert!(matches!(
        Pose::from_bvh_values(&values),
        Err(SkeletonError::NonFiniteValue { index: 7, .. })
    ));
}

#[test]
fn hierarchy_has_the_design_channels() {
    use crate::bvh::Channel::*;
    let bvh = skeleton().to_bvh_hierarchy(0.04);
    assert_eq!(bvh.frame_time_s, 0.04);
    assert_eq!(
        bvh.joints[0].channels,
        [Xposition, Yposition, Zposition, Zrotation, Xrotation, Yrotation]
    );
    assert!(bvh.joints[1..]
        .iter()
        .all(|j| j.channels == [Zrotation, Xrotation, Yrotation]));
    let with_ends: Vec<&str> = bvh
        .joints
        .iter()
        .filter(|j| j.end_site.is_some())
        .map(|j| j.name.as_str())
        .collect();
    assert_eq!(
        with_ends,
        ["Head", "LeftHand", "RightHand", "LeftFoot", "RightFoot"]
    );
    assert_eq!(bvh.channel_count(), BVH_VALUE_COUNT);
    // The root OFFSET is zero and the position channels carry where the
    // hips are: at rest, standing height above the floor.
    assert_eq!(bvh.joints[0].offset, glam::Vec3::ZERO);
    let rest = Pose::rest(&skeleton()).to_bvh_values();
    let hips_height_cm = skeleton().rest_offsets_cm[Joint::Hips.index()].y;
    assert!(hips_height_cm > 50.0, "{hips_height_cm}");
    assert_eq!(rest[..3], [0.0, hips_height_cm, 0.0]);
}
