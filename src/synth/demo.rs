//! A built-in motion: a simple 17-joint skeleton (DESIGN §2 names, T-pose
//! rest) that stands with the arms down, raises the right arm, waves, and
//! lowers it again, with a little sway. Five and a half seconds at 30 fps.

use glam::Vec3;

use crate::bvh::{Bvh, BvhJoint, Channel};

/// Frame rate of the demo motion.
const DEMO_FPS: f64 = 30.0;
/// Length of the demo motion.
const DEMO_DURATION_S: f64 = 5.5;
/// Arms hang this far below horizontal when lowered (degrees).
const ARM_DOWN_DEG: f32 = 78.0;
/// The raised right upper arm points this far above horizontal.
const ARM_UP_DEG: f32 = 60.0;
/// Waving: forearm swing amplitude (degrees) and rate (Hz), as in a
/// friendly wave.
const WAVE_AMPLITUDE_DEG: f32 = 28.0;
const WAVE_HZ: f32 = 1.6;

const ROTATIONS: [Channel; 3] = [Channel::Zrotation, Channel::Xrotation, Channel::Yrotation];

fn joint(
    name: &str,
    parent: Option<usize>,
    offset: [f32; 3],
    end_site: Option<[f32; 3]>,
) -> BvhJoint {
    BvhJoint {
        name: name.to_string(),
        parent,
        offset: Vec3::from(offset),
        channels: if parent.is_none() {
            let mut c = vec![Channel::Xposition, Channel::Yposition, Channel::Zposition];
            c.extend(ROTATIONS);
            c
        } else {
            ROTATIONS.to_vec()
        },
        end_site: end_site.map(Vec3::from),
    }
}

/// Smooth 0 → 1 ramp over `[t0, t1]`.
fn ramp(t: f32, t0: f32, t1: f32) -> f32 {
    let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// The skeleton of the built-in motions: DESIGN §2 names, T-pose rest, cm,
/// Y up, facing +Z; proportions after Drillis & Contini for 170 cm.
fn hierarchy() -> Vec<BvhJoint> {
    // Indices follow push order; parents precede children.
    vec![
        joint("Hips", None, [0.0, 0.0, 0.0], None),      // 0
        joint("Spine", Some(0), [0.0, 10.0, 0.0], None), // 1
        joint("Chest", Some(1), [0.0, 15.0, 0.0], None), // 2
        joint("Neck", Some(2), [0.0, 20.0, 0.0], None),  // 3
        joint("Head", Some(3), [0.0, 8.0, 0.0], Some([0.0, 21.0, 1.0])), // 4
        joint("LeftUpperArm", Some(2), [17.0, 19.0, 0.0], None), // 5
        joint("LeftLowerArm", Some(5), [29.0, 0.0, 0.0], None), // 6
        joint(
            "LeftHand",
            Some(6),
            [25.0, 0.0, 0.0],
            Some([18.0, 0.0, 0.0]),
        ), // 7
        joint("RightUpperArm", Some(2), [-17.0, 19.0, 0.0], None), // 8
        joint("RightLowerArm", Some(8), [-29.0, 0.0, 0.0], None), // 9
        joint(
            "RightHand",
            Some(9),
            [-25.0, 0.0, 0.0],
            Some([-18.0, 0.0, 0.0]),
        ), // 10
        joint("LeftUpperLeg", Some(0), [9.0, -5.0, 0.0], None), // 11
        joint("LeftLowerLeg", Some(11), [0.0, -42.0, 0.0], None), // 12
        joint(
            "LeftFoot",
            Some(12),
            [0.0, -41.5, 0.0],
            Some([0.0, -4.5, 15.0]),
        ), // 13
        joint("RightUpperLeg", Some(0), [-9.0, -5.0, 0.0], None), // 14
        joint("RightLowerLeg", Some(14), [0.0, -42.0, 0.0], None), // 15
        joint(
            "RightFoot",
            Some(15),
            [0.0, -41.5, 0.0],
            Some([0.0, -4.5, 15.0]),
        ), // 16
    ]
}

/// The demo clip: a real BVH (hierarchy and motion) in cm, Y up, facing +Z.
/// Proportions follow Drillis & Contini for a 170 cm subject.
pub fn demo_motion() -> Bvh {
    scripted(DEMO_DURATION_S, |t, line| {
        let sway = (std::f32::consts::TAU * 0.4 * t).sin();
        line[0] = 2.0 * sway;
        line[1] = 95.0 - 0.8 * (1.0 - (std::f32::consts::TAU * 0.8 * t).cos());
        line[2] = 0.0;
        set_rotation(line, 0, [-1.5 * sway, 0.0, 3.0 * sway]);
        set_rotation(line, 1, [1.0 * sway, 0.0, 0.0]);
        set_rotation(
            line,
            4,
            [0.0, 4.0 * (std::f32::consts::TAU * 0.3 * t).sin(), 0.0],
        );
        // Left arm hangs and swings a little.
        set_rotation(line, 5, [-ARM_DOWN_DEG, 6.0 * sway, 0.0]);
        set_rotation(line, 6, [0.0, 0.0, -8.0]);
        // Right arm: down, raise (1.0-2.2 s), wave (to 4.3 s), lower (to 5.2 s).
        let up = ramp(t, 1.0, 2.2) * (1.0 - ramp(t, 4.3, 5.2));
        let right_upper_z = ARM_DOWN_DEG - up * (ARM_DOWN_DEG + ARM_UP_DEG);
        let wave = ramp(t, 2.0, 2.4)
            * (1.0 - ramp(t, 4.1, 4.4))
            * WAVE_AMPLITUDE_DEG
            * (std::f32::consts::TAU * WAVE_HZ * (t - 2.0)).sin();
        set_rotation(line, 8, [right_upper_z, 0.0, 0.0]);
        set_rotation(line, 9, [-up * 40.0 + wave, 0.0, 0.0]);
        set_rotation(line, 10, [wave * 0.3, 0.0, 0.0]);
        // Knees flex slightly with the bob.
        let bend = 4.0 * (1.0 - (std::f32::consts::TAU * 0.8 * t).cos());
        for (hip, knee) in [(11, 12), (14, 15)] {
            set_rotation(line, hip, [0.0, -bend, 0.0]);
            set_rotation(line, knee, [0.0, 2.0 * bend, 0.0]);
        }
    })
}

/// Sets joint `i`'s rotation channels (Z, X, Y, degrees) in a motion line
/// of [`hierarchy`]: 6 channels for the root, 3 for every other joint.
fn set_rotation(line: &mut [f32], i: usize, [z, x, y]: [f32; 3]) {
    let start = if i == 0 { 3 } else { 6 + 3 * (i - 1) };
    line[start..start + 3].copy_from_slice(&[z, x, y]);
}

/// A motion of [`hierarchy`] from a per-time pose function (the root's
/// position is set to standing height; `pose` sets rotations).
fn scripted(duration_s: f64, pose: impl Fn(f32, &mut [f32])) -> Bvh {
    let joints = hierarchy();
    let channel_count: usize = joints.iter().map(|j| j.channels.len()).sum();
    let frames = (duration_s * DEMO_FPS).round() as usize;
    let motion = (0..frames)
        .map(|k| {
            let mut line = vec![0.0f32; channel_count];
            line[1] = STANDING_HIPS_CM;
            pose((k as f64 / DEMO_FPS) as f32, &mut line);
            line
        })
        .collect();
    Bvh {
        joints,
        frame_time_s: 1.0 / DEMO_FPS,
        motion,
    }
}

/// Hips height of the built-in skeleton standing (its legs are 83.5 cm,
/// plus the feet's 4.5 cm and a slightly bent knee).
const STANDING_HIPS_CM: f32 = 95.0;

/// Linear blend of two rotation triples.
fn mix3(a: [f32; 3], b: [f32; 3], s: f32) -> [f32; 3] {
    std::array::from_fn(|i| a[i] + s * (b[i] - a[i]))
}

/// The seed paper's failure case D: both hands rise and cross in front of
/// the face (the left hand passes to the right of the face and the right
/// hand to the left, one above the other), hold, and go back down.
/// Arms down until 0.8 s, crossing 0.8–1.8 s, held to 2.6 s, uncrossing
/// 2.6–3.6 s, down again until 5 s. The hands are over the face from about
/// 1.4 s to 3.0 s.
pub fn hands_cross_face_motion() -> Bvh {
    scripted(5.0, |t, line| {
        let s = ramp(t, 0.8, 1.8) * (1.0 - ramp(t, 2.6, 3.6));
        // Upper arm: from hanging (Z ∓78°) to forward and 30–36° up
        // (Y ∓90° turns the arm forward, X tilts it up); the forearm turns
        // 90° inward about Y, so the hand ends in front of the face on the
        // other side. The left arm is a little higher so the hands pass
        // one above the other.
        set_rotation(
            line,
            5,
            mix3([-ARM_DOWN_DEG, 0.0, 0.0], [0.0, -36.0, -90.0], s),
        );
        set_rotation(line, 6, mix3([0.0, 0.0, -8.0], [0.0, 0.0, -95.0], s));
        set_rotation(
            line,
            8,
            mix3([ARM_DOWN_DEG, 0.0, 0.0], [0.0, -28.0, 90.0], s),
        );
        set_rotation(line, 9, mix3([0.0, 0.0, 8.0], [0.0, 0.0, 95.0], s));
    })
}

/// The seed paper's failure case E: the left leg crosses in front of the
/// right one (a cross-step: the left foot swings inward past the right
/// foot and forward), holds, and comes back. Standing until 0.8 s,
/// crossing 0.8–1.8 s, held to 2.4 s, back 2.4–3.4 s, standing until
/// 5 s. The legs overlap in the image from about 1.2 s to 3.0 s.
pub fn legs_cross_motion() -> Bvh {
    scripted(5.0, |t, line| {
        let s = ramp(t, 0.8, 1.8) * (1.0 - ramp(t, 2.4, 3.4));
        set_rotation(line, 5, [-ARM_DOWN_DEG, 0.0, 0.0]);
        set_rotation(line, 8, [ARM_DOWN_DEG, 0.0, 0.0]);
        // Hip: 24° inward (Z) and 18° forward (X); the knee bends a little
        // so the crossing foot clears the standing one.
        set_rotation(line, 11, [-24.0 * s, -18.0 * s, 0.0]);
        set_rotation(line, 12, [0.0, 10.0 * s, 0.0]);
    })
}
