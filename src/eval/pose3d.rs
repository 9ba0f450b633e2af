//! Evaluation of 3D motion against ground truth: MPJPE (root-relative,
//! after one similarity alignment for the whole take) per joint, jitter,
//! and synthetic ground truth (smooth random motion of a skeleton,
//! projected orthographically or through a pinhole).

use glam::{DMat3, DQuat, DVec3, Quat, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::skeleton::{Joint, Pose, Skeleton, JOINT_COUNT};

/// A similarity transform `y = scale · rotation · x + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    /// Uniform scale.
    pub scale: f64,
    /// Rotation.
    pub rotation: DQuat,
    /// Translation.
    pub translation: DVec3,
}

impl Similarity {
    /// Applies the transform to a point.
    pub fn apply(&self, x: Vec3) -> Vec3 {
        (self.scale * (self.rotation * x.as_dvec3()) + self.translation).as_vec3()
    }
}

/// Sweeps of the Jacobi eigenvalue iteration: each sweep squares the
/// off-diagonal norm, so 30 sweeps are far more than a 4×4 needs to reach
/// f64 precision; the loop stops early once the matrix is diagonal.
const JACOBI_SWEEPS: usize = 30;

/// Squared off-diagonal norm at which the Jacobi iteration stops: the
/// matrix entries are sums of products of cm coordinates (≥ 1 for any real
/// take), so 1e-30 is below f64 rounding of the diagonal.
const JACOBI_CONVERGED: f64 = 1e-30;

/// Eigen-decomposition of a symmetric 4×4 matrix (cyclic Jacobi):
/// eigenvalues and the matching eigenvectors as columns.
fn symmetric_eigen4(mut a: [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..JACOBI_SWEEPS {
        let off: f64 = (0..4)
            .flat_map(|p| ((p + 1)..4).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum();
        if off < JACOBI_CONVERGED {
            break;
        }
        for p in 0..4 {
            for q in (p + 1)..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (row_p, row_q) = (a[p], a[q]);
                a[p] = std::array::from_fn(|k| c * row_p[k] - s * row_q[k]);
                a[q] = std::array::from_fn(|k| s * row_p[k] + c * row_q[k]);
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

/// The least-squares similarity taking `source` onto `target` (Umeyama
/// 1991; the rotation by Horn's 1987 quaternion method, which never yields
/// a reflection). Returns `None` for fewer than one pair, mismatched
/// lengths, or a source without spread.
pub fn align_similarity(source: &[Vec3], target: &[Vec3]) -> Option<Similarity> {
    if source.is_empty() || source.len() != target.len() {
        return None;
    }
    let n = source.len() as f64;
    let mean = |points: &[Vec3]| points.iter().map(|p| p.as_dvec3()).sum::<DVec3>() / n;
    let (source_mean, target_mean) = (mean(source), mean(target));
    let mut m = DMat3::ZERO;
    let mut source_spread = 0.0;
    for (s, t) in source.iter().zip(target) {
        let x = s.as_dvec3() - source_mean;
        let y = t.as_dvec3() - target_mean;
        source_spread += x.length_squared();
        // m.col(j)[i] = Σ x_i y_j
        m += DMat3::from_cols(x * y.x, x * y.y, x * y.z);
    }
    if source_spread <= f64::EPSILON {
        return None;
    }
    let s = |i: usize, j: usize| m.col(j)[i];
    let (sxx, sxy, sxz) = (s(0, 0), s(0, 1), s(0, 2));
    let (syx, syy, syz) = (s(1, 0), s(1, 1), s(1, 2));
    let (szx, szy, szz) = (s(2, 0), s(2, 1), s(2, 2));
    let horn = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (values, vectors) = symmetric_eigen4(horn);
    let best = (0..4)
        .max_by(|&a, &b| values[a].total_cmp(&values[b]))
        .unwrap_or(0);
    let q = [0, 1, 2, 3].map(|r| vectors[r][best]);
    // Horn's quaternion is (w, x, y, z).
    let rotation = DQuat::from_xyzw(q[1], q[2], q[3], q[0]).normalize();
    let mut correlation = 0.0;
    for (s, t) in source.iter().zip(target) {
        let x = s.as_dvec3() - source_mean;
        let y = t.as_dvec3() - target_mean;
        correlation += y.dot(rotation * x);
    }
    let scale = correlation / source_spread;
    Some(Similarity {
        scale,
        rotation,
        translation: target_mean - scale * (rotation * source_mean),
    })
}

/// MPJPE of a take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mpjpe {
    /// Mean error per joint, cm ([`Joint::index`] order).
    pub per_joint_cm: [f32; JOINT_COUNT],
    /// Mean over all joints and frames, cm.
    pub mean_cm: f32,
    /// The one alignment applied to the whole estimated take.
    pub alignment: Similarity,
}

/// Joint positions relative to the Hips.
fn root_relative(frame: &[Vec3; JOINT_COUNT]) -> [Vec3; JOINT_COUNT] {
    let root = frame[Joint::Hips.index()];
    frame.map(|p| p - root)
}

/// Root-relative estimate of every frame after the take's one similarity
/// alignment onto the root-relative truth.
pub fn aligned_root_relative(
    truth: &[[Vec3; JOINT_COUNT]],
    estimate: &[[Vec3; JOINT_COUNT]],
) -> Option<(Vec<[Vec3; JOINT_COUNT]>, Similarity)> {
    if truth.len() != estimate.len() {
        return None;
    }
    let truth_flat: Vec<Vec3> = truth.iter().flat_map(root_relative).collect();
    let estimate_rel: Vec<[Vec3; JOINT_COUNT]> = estimate.iter().map(root_relative).collect();
    let estimate_flat: Vec<Vec3> = estimate_rel.iter().flatten().copied().collect();
    let alignment = align_similarity(&estimate_flat, &truth_flat)?;
    let aligned = estimate_rel
        .iter()
        .map(|frame| frame.map(|p| alignment.apply(p)))
        .collect();
    Some((aligned, alignment))
}

/// MPJPE: root-relative positions, one similarity alignment of the whole
/// estimated take onto the truth (not per frame), mean Euclidean error per
/// joint. `None` when the takes differ in length or are degenerate.
pub fn mpjpe(truth: &[[Vec3; JOINT_COUNT]], estimate: &[[Vec3; JOINT_COUNT]]) -> Option<Mpjpe> {
    let (aligned, alignment) = aligned_root_relative(truth, estimate)?;
    let mut per_joint = [0.0f64; JOINT_COUNT];
    for (t, e) in truth.iter().zip(&aligned) {
        let t = root_relative(t);
        for (sum, (tp, ep)) in per_joint.iter_mut().zip(t.iter().zip(e)) {
            *sum += f64::from(tp.distance(*ep));
        }
    }
    let frames = truth.len() as f64;
    let per_joint_cm = per_joint.map(|s| (s / frames) as f32);
    let mean_cm = per_joint_cm.iter().sum::<f32>() / JOINT_COUNT as f32;
    Some(Mpjpe {
        per_joint_cm,
        mean_cm,
        alignment,
    })
}

/// Jitter: mean norm of the second difference of the root-relative joint
/// positions, cm per frame², over all joints and interior frames (0 for
/// fewer than three frames).
pub fn jitter_cm(frames: &[[Vec3; JOINT_COUNT]]) -> f32 {
    if frames.len() < 3 {
        return 0.0;
    }
    let relative: Vec<_> = frames.iter().map(root_relative).collect();
    let mut sum = 0.0f64;
    for w in relative.windows(3) {
        for ((next, now), before) in w[2].iter().zip(&w[1]).zip(&w[0]) {
            sum += f64::from((*next - 2.0 * *now + *before).length());
        }
    }
    (sum / ((relative.len() - 2) * JOINT_COUNT) as f64) as f32
}

/// Camera models for synthetic 2D points. The world is the skeleton's (Y
/// up, the subject faces +Z toward the camera, cm); images have x right,
/// y down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// Parallel projection: `x = centre.x + px_per_cm · X`,
    /// `y = centre.y − px_per_cm · (Y − aim_height_cm)`.
    Orthographic {
        /// Image scale, px per cm.
        px_per_cm: f32,
        /// Image position of the optical axis, px.
        centre_px: Vec2,
        /// World height the optical axis passes through, cm.
        aim_height_cm: f32,
    },
    /// A pinhole camera on the +Z axis at `distance_cm` from the subject's
    /// plane (Z = 0), at `aim_height_cm`, looking along −Z.
    Pinhole {
        /// Focal length, px.
        focal_px: f32,
        /// Principal point, px.
        centre_px: Vec2,
        /// Camera to subject-plane distance, cm.
        distance_cm: f32,
        /// Height of the camera and its (horizontal) optical axis, cm.
        aim_height_cm: f32,
    },
}

impl Projection {
    /// Image position of a world point.
    pub fn project(&self, point_cm: Vec3) -> Vec2 {
        match *self {
            Projection::Orthographic {
                px_per_cm,
                centre_px,
                aim_height_cm,
            } => centre_px + px_per_cm * Vec2::new(point_cm.x, -(point_cm.y - aim_height_cm)),
            Projection::Pinhole {
                focal_px,
                centre_px,
                distance_cm,
                aim_height_cm,
            } => {
                let depth = (distance_cm - point_cm.z).max(1.0);
                centre_px
                    + (focal_px / depth) * Vec2::new(point_cm.x, -(point_cm.y - aim_height_cm))
            }
        }
    }
}

/// What moves in a synthetic take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionKind {
    /// Arms only (raise, wave, reach), torso and legs nearly still.
    Arms,
    /// Arms, legs and a torso that leans and turns a little.
    WholeBody,
}

/// Ranges of the synthetic joint angles, degrees, after common
/// anthropometric ranges of motion (AAOS, Greene & Heckman 1994) narrowed
/// to everyday motion.
mod ranges {
    /// Arm elevation in the frontal plane: from hanging (−80°) to overhead.
    pub const ARM_ELEVATION_DEG: (f32, f32) = (-80.0, 75.0);
    /// Horizontal flexion of the arm: back 30°, forward 80°.
    pub const ARM_FORWARD_DEG: (f32, f32) = (-30.0, 80.0);
    /// Rotation of the upper arm about itself.
    pub const ARM_TWIST_DEG: (f32, f32) = (-45.0, 45.0);
    /// Elbow flexion.
    pub const ELBOW_DEG: (f32, f32) = (0.0, 130.0);
    /// Hip flexion: extension 20°, flexion 70°.
    pub const HIP_FLEXION_DEG: (f32, f32) = (-20.0, 70.0);
    /// Hip abduction.
    pub const HIP_ABDUCTION_DEG: (f32, f32) = (-5.0, 25.0);
    /// Knee flexion.
    pub const KNEE_DEG: (f32, f32) = (0.0, 100.0);
    /// Torso turn about the vertical.
    pub const TORSO_YAW_DEG: f32 = 10.0;
    /// Torso side lean and forward lean.
    pub const TORSO_LEAN_DEG: f32 = 6.0;
    /// Initial arm elevation: arms hanging in the image plane.
    pub const INITIAL_ARM_ELEVATION_DEG: f32 = -70.0;
}

/// Frequencies of the random sinusoids, Hz: everyday limb motion lies
/// around 0.2–1 Hz (a wave is about 1–2 Hz, reaching slower).
const MOTION_FREQ_HZ: (f32, f32) = (0.15, 0.9);

/// Seconds over which the motion fades in from the initial pose.
const FADE_IN_S: f32 = 1.0;

/// One smooth random signal in [−1, 1]: three sinusoids.
#[derive(Debug, Clone, Copy)]
struct Wiggle {
    terms: [(f32, f32, f32); 3],
}

impl Wiggle {
    fn new(rng: &mut ChaCha8Rng) -> Wiggle {
        // Amplitudes summing to 1 keep the signal in [−1, 1]; the slowest
        // term dominates as in everyday motion.
        let weights = [0.5, 0.3, 0.2];
        Wiggle {
            terms: weights.map(|w| {
                (
                    w,
                    rng.random_range(MOTION_FREQ_HZ.0..MOTION_FREQ_HZ.1),
                    rng.random_range(0.0..std::f32::consts::TAU),
                )
            }),
        }
    }

    fn at(&self, t_s: f32) -> f32 {
        self.terms
            .iter()
            .map(|(w, f, p)| w * (std::f32::consts::TAU * f * t_s + p).sin())
            .sum()
    }
}

/// A value in `range` (degrees) following `wiggle`, faded in from
/// `initial_deg`; radians.
fn angle(range: (f32, f32), initial_deg: f32, wiggle: &Wiggle, t_s: f32) -> f32 {
    let moving = range.0 + (range.1 - range.0) * (0.5 + 0.5 * wiggle.at(t_s));
    let fade = (t_s / FADE_IN_S).clamp(0.0, 1.0);
    let fade = fade * fade * (3.0 - 2.0 * fade);
    (initial_deg + fade * (moving - initial_deg)).to_radians()
}

/// A smooth random take of `frames` poses at `fps` on `skeleton`. Frame 0
/// is the initial pose: torso upright, arms hanging at
/// `INITIAL_ARM_ELEVATION_DEG`, legs straight, everything in the image
/// plane, as the seed's initial pose.
pub fn random_motion(
    skeleton: &Skeleton,
    kind: MotionKind,
    seed: u64,
    frames: usize,
    fps: f32,
) -> Vec<Pose> {
    use ranges::*;
    use Joint::*;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let wiggles: [Wiggle; 24] = std::array::from_fn(|_| Wiggle::new(&mut rng));
    let whole = kind == MotionKind::WholeBody;
    let zero = (0.0, 0.0);
    let torso_lean = if whole {
        (-TORSO_LEAN_DEG, TORSO_LEAN_DEG)
    } else {
        zero
    };
    let torso_yaw = if whole {
        (-TORSO_YAW_DEG, TORSO_YAW_DEG)
    } else {
        zero
    };
    (0..frames)
        .map(|i| {
            let t = i as f32 / fps;
            let a =
                |k: usize, range: (f32, f32), initial: f32| angle(range, initial, &wiggles[k], t);
            let mut pose = Pose::rest(skeleton);
            let mut set = |j: Joint, q: Quat| pose.local_rotations[j.index()] = q;
            set(
                Hips,
                Quat::from_rotation_y(a(0, torso_yaw, 0.0))
                    * Quat::from_rotation_z(a(1, torso_lean, 0.0)),
            );
            set(
                Spine,
                Quat::from_rotation_x(a(2, torso_lean, 0.0))
                    * Quat::from_rotation_z(a(3, torso_lean, 0.0)),
            );
            set(Chest, Quat::from_rotation_y(a(4, torso_yaw, 0.0)));
            set(Neck, Quat::from_rotation_z(a(5, torso_lean, 0.0)));
            for (side, upper, lower, base) in [
                (1.0f32, LeftUpperArm, LeftLowerArm, 6),
                (-1.0, RightUpperArm, RightLowerArm, 10),
            ] {
                let elevation = a(base, ARM_ELEVATION_DEG, INITIAL_ARM_ELEVATION_DEG);
                let forward = a(base + 1, ARM_FORWARD_DEG, 0.0);
                let twist = a(base + 2, ARM_TWIST_DEG, 0.0);
                let elbow = a(base + 3, ELBOW_DEG, 0.0);
                // Left arm rests along +X: Rz(+) raises it, Ry(−) swings it
                // forward; the right arm mirrors both.
                set(
                    upper,
                    Quat::from_rotation_y(-side * forward)
                        * Quat::from_rotation_z(side * elevation)
                        * Quat::from_rotation_x(twist),
                );
                // Elbow flexion brings the forearm forward (+Z).
                set(
                    lower,
                    Quat::from_axis_angle(Vec3::new(0.0, -side, 0.0), elbow),
                );
            }
            for (side, upper, lower, base) in [
                (1.0f32, LeftUpperLeg, LeftLowerLeg, 14),
                (-1.0, RightUpperLeg, RightLowerLeg, 18),
            ] {
                let (flex_range, abduction_range, knee_range) = if whole {
                    (HIP_FLEXION_DEG, HIP_ABDUCTION_DEG, KNEE_DEG)
                } else {
                    (zero, zero, zero)
                };
                let flexion = a(base, flex_range, 0.0);
                let abduction = a(base + 1, abduction_range, 0.0);
                let knee = a(base + 2, knee_range, 0.0);
                set(
                    upper,
                    Quat::from_rotation_z(side * abduction) * Quat::from_rotation_x(-flexion),
                );
                // Knee flexion takes the shin backward (−Z).
                set(lower, Quat::from_rotation_x(knee));
            }
            pose
        })
        .collect()
}

/// Standard-normal sample (Box–Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// 2D points of every frame of `truth` (world joint positions) through
/// `projection`, with Gaussian noise of `noise_px` standard deviation per
/// coordinate.
pub fn project_take(
    truth: &[[Vec3; JOINT_COUNT]],
    projection: &Projection,
    noise_px: f32,
    seed: u64,
) -> Vec<[Vec2; JOINT_COUNT]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    truth
        .iter()
        .map(|frame| {
            frame.map(|p| {
                projection.project(p) + noise_px * Vec2::new(gaussian(&mut rng), gaussian(&mut rng))
            })
        })
        .collect()
}
