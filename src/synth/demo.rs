//! Built-in motions on a simple 17-joint skeleton (the README's joint names, T-pose
//! rest): the demo (stands with the arms down, raises the right arm, waves,
//! and lowers it again, with a little sway; 5.5 s at 30 fps), the seed
//! paper's failure cases D and E, and three scripted whole-body motions
//! that the shared clips lack (jumping jacks, side twists, reaching).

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

/// The skeleton of the built-in motions: the README's joint names, T-pose rest, cm,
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

/// Jumping jacks, the whole-body motion: standing until 0.8 s, then
/// five jacks of 1.1 s (arms from hanging to 70° above horizontal on
/// either side, feet jumping apart 15° per leg, the hips hopping 5 cm),
/// standing again until 7 s.
pub fn jumping_jacks_motion() -> Bvh {
    const START_S: f32 = 0.8;
    const PERIOD_S: f32 = 1.1;
    const JACKS: f32 = 5.0;
    scripted(7.0, |t, line| {
        let phase = ((t - START_S) / PERIOD_S).clamp(0.0, JACKS);
        // 0 → 1 → 0 each period: arms up and feet apart at the middle.
        let s = 0.5 * (1.0 - (std::f32::consts::TAU * phase).cos());
        // Two hops per jack (out and back in), highest between the poses.
        let hop = (std::f32::consts::TAU * phase).sin().abs();
        line[1] = STANDING_HIPS_CM + 5.0 * hop - 1.5 * s;
        let arm_z = ARM_DOWN_DEG - s * (ARM_DOWN_DEG + 70.0);
        set_rotation(line, 5, [-arm_z, 0.0, 0.0]);
        set_rotation(line, 6, [0.0, 0.0, -8.0 * (1.0 - s)]);
        set_rotation(line, 8, [arm_z, 0.0, 0.0]);
        set_rotation(line, 9, [0.0, 0.0, 8.0 * (1.0 - s)]);
        set_rotation(line, 11, [15.0 * s, 0.0, 0.0]);
        set_rotation(line, 14, [-15.0 * s, 0.0, 0.0]);
        // The knees give a little on landing.
        let give = 8.0 * (1.0 - hop);
        for (hip, knee) in [(11, 12), (14, 15)] {
            line[6 + 3 * (hip - 1) + 1] -= give;
            set_rotation(line, knee, [0.0, 2.0 * give, 0.0]);
        }
    })
}

/// Side twists: the arms rise to the sides (0.8–1.6 s), then the trunk
/// twists 45° to each side three times (hips 10°, spine 15°, chest 20° about
/// the vertical, 2 s a cycle), and the arms come down by 8 s.
pub fn side_twist_motion() -> Bvh {
    scripted(8.0, |t, line| {
        let arms = ramp(t, 0.8, 1.6) * (1.0 - ramp(t, 7.2, 8.0));
        let twist = ramp(t, 1.4, 1.8)
            * (1.0 - ramp(t, 6.8, 7.2))
            * (std::f32::consts::TAU * 0.5 * (t - 1.6)).sin();
        set_rotation(line, 0, [0.0, 0.0, 10.0 * twist]);
        set_rotation(line, 1, [0.0, 0.0, 15.0 * twist]);
        set_rotation(line, 2, [0.0, 0.0, 20.0 * twist]);
        // The head keeps facing forward, turning back against the chest.
        set_rotation(line, 4, [0.0, 0.0, -25.0 * twist]);
        let arm_z = ARM_DOWN_DEG * (1.0 - arms) + 5.0 * arms;
        set_rotation(line, 5, [-arm_z, 0.0, 0.0]);
        set_rotation(line, 8, [arm_z, 0.0, 0.0]);
        // The hips turn; the legs turn back so the feet stay planted.
        set_rotation(line, 11, [0.0, 0.0, -10.0 * twist]);
        set_rotation(line, 14, [0.0, 0.0, -10.0 * twist]);
    })
}

/// Reaching: the right hand reaches up and over to the left with the trunk
/// leaning left (0.8–2.0 s, held to 2.6 s, back by 3.6 s), then the left
/// hand reaches forward and down with the trunk bending forward and the
/// knees bending (4.0–5.2 s, held to 5.8 s, back by 6.8 s); 7.5 s.
pub fn reaching_motion() -> Bvh {
    scripted(7.5, |t, line| {
        let up = ramp(t, 0.8, 2.0) * (1.0 - ramp(t, 2.6, 3.6));
        let down = ramp(t, 4.0, 5.2) * (1.0 - ramp(t, 5.8, 6.8));
        line[1] = STANDING_HIPS_CM - 6.0 * down;
        set_rotation(line, 1, [-12.0 * up, 20.0 * down, 0.0]);
        set_rotation(line, 2, [-10.0 * up, 15.0 * down, 0.0]);
        set_rotation(line, 4, [8.0 * up, -15.0 * down, 0.0]);
        // Right arm: hanging → 110° up and over (past the vertical).
        set_rotation(
            line,
            8,
            mix3([ARM_DOWN_DEG, 0.0, 0.0], [-110.0, 0.0, 0.0], up),
        );
        set_rotation(line, 9, [0.0, 0.0, 8.0 * (1.0 - up)]);
        // Left arm: hanging → forward and 20° below horizontal.
        set_rotation(
            line,
            5,
            mix3([-ARM_DOWN_DEG, 0.0, 0.0], [0.0, 20.0, -85.0], down),
        );
        set_rotation(line, 6, [0.0, 0.0, -8.0 * (1.0 - down)]);
        for (hip, knee) in [(11, 12), (14, 15)] {
            set_rotation(line, hip, [0.0, -25.0 * down, 0.0]);
            set_rotation(line, knee, [0.0, 45.0 * down, 0.0]);
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// World joint positions (cm) of `motion` at `t_s`.
    fn at(motion: &Bvh, t_s: f64) -> Vec<Vec3> {
        motion.world_positions((t_s * DEMO_FPS).round() as usize)
    }

    const HEAD: usize = 4;
    const LEFT_HAND: usize = 7;
    const RIGHT_HAND: usize = 10;
    const LEFT_FOOT: usize = 13;
    const RIGHT_FOOT: usize = 16;
    const CHEST: usize = 2;
    const LEFT_UPPER_ARM: usize = 5;
    const RIGHT_UPPER_ARM: usize = 8;

    #[test]
    fn jumping_jacks_raise_the_hands_over_the_head_and_spread_the_feet() {
        let m = jumping_jacks_motion();
        let stand = at(&m, 0.5);
        let jack = at(&m, 0.8 + 0.55);
        for hand in [LEFT_HAND, RIGHT_HAND] {
            assert!(stand[hand].y < stand[HEAD].y - 40.0, "{:?}", stand[hand]);
            assert!(jack[hand].y > jack[HEAD].y, "{:?}", jack[hand]);
        }
        let spread = |p: &[Vec3]| p[LEFT_FOOT].x - p[RIGHT_FOOT].x;
        assert!(spread(&jack) > spread(&stand) + 30.0);
    }

    #[test]
    fn side_twists_turn_the_shoulders_45_degrees_each_way() {
        let m = side_twist_motion();
        // The twist peaks half a second after it starts (0.5 Hz).
        let yaw_deg = |t: f64| {
            let p = at(&m, t);
            let across = p[LEFT_UPPER_ARM] - p[RIGHT_UPPER_ARM];
            across.z.atan2(across.x).to_degrees().abs()
        };
        assert!(yaw_deg(0.5) < 1.0);
        assert!((yaw_deg(2.1) - 45.0).abs() < 3.0, "{}", yaw_deg(2.1));
        assert!((yaw_deg(3.1) - 45.0).abs() < 3.0, "{}", yaw_deg(3.1));
        // The feet stay planted.
        let (a, b) = (at(&m, 0.5), at(&m, 2.1));
        assert!(a[LEFT_FOOT].distance(b[LEFT_FOOT]) < 5.0);
    }

    #[test]
    fn reaching_goes_up_and_over_then_forward_and_down() {
        let m = reaching_motion();
        let over = at(&m, 2.3);
        assert!(
            over[RIGHT_HAND].y > over[HEAD].y + 10.0,
            "{:?}",
            over[RIGHT_HAND]
        );
        assert!(
            over[RIGHT_HAND].x > over[RIGHT_UPPER_ARM].x,
            "{:?}",
            over[RIGHT_HAND]
        );
        let down = at(&m, 5.5);
        assert!(down[LEFT_HAND].z > 40.0, "{:?}", down[LEFT_HAND]);
        assert!(down[LEFT_HAND].y < down[CHEST].y, "{:?}", down[LEFT_HAND]);
    }
}
