//! How a take moves against the truth, beyond where its joints are:
//! acceleration error (jitter and lag show up here, not in MPJPE) and foot
//! skate (a foot that slides while the true foot stands still).
//!
//! Both take whole takes, one `[Vec3; JOINT_COUNT]` per frame, in cm, and
//! align the estimate to the truth with one similarity transform for the
//! whole take ([`super::pose3d::align_similarity`]), never per frame, so
//! that a per-frame fit cannot hide motion that is not there.

use glam::Vec3;

use super::pose3d::{align_similarity, aligned_root_relative};
use crate::skeleton::{Joint, JOINT_COUNT};

/// A foot is planted in a frame when its true position moves less than
/// this from the frame before, cm (the definition: less than 1 cm
/// per frame).
pub const PLANTED_MAX_STEP_CM: f32 = 1.0;

/// ... and it is within this of its lowest true height over the take, cm
/// (the 5 cm: the ankle rises a few cm on a heel raise already).
pub const PLANTED_MAX_RISE_CM: f32 = 5.0;

/// The joints whose skate is measured: the ankles, the lowest joints of
/// the 17 (README, File formats: Joints).
const FEET: [Joint; 2] = [Joint::LeftFoot, Joint::RightFoot];

/// Acceleration error as in VIBE (Kocabas et al. 2020): the mean over
/// joints and interior frames of |a_out − a_true|, with
/// a = x\[t+1\] − 2 x\[t\] + x\[t−1\], on the root-relative joints after one
/// similarity alignment of the whole estimated take onto the truth; cm per
/// frame². `None` when the takes differ in length, have fewer than three
/// frames, or the estimate has no spread.
pub fn accel_error_cm(
    truth: &[[Vec3; JOINT_COUNT]],
    estimate: &[[Vec3; JOINT_COUNT]],
) -> Option<f32> {
    if truth.len() < 3 {
        return None;
    }
    let (aligned, _) = aligned_root_relative(truth, estimate)?;
    let truth_rel = root_relative(truth);
    let accel =
        |x: &[[Vec3; JOINT_COUNT]], t: usize, j: usize| x[t + 1][j] - 2.0 * x[t][j] + x[t - 1][j];
    let mut sum = 0.0f64;
    for t in 1..truth.len() - 1 {
        for j in 0..JOINT_COUNT {
            sum += f64::from((accel(&aligned, t, j) - accel(&truth_rel, t, j)).length());
        }
    }
    Some((sum / ((truth.len() - 2) * JOINT_COUNT) as f64) as f32)
}

/// Every frame's joints relative to its Hips.
fn root_relative(take: &[[Vec3; JOINT_COUNT]]) -> Vec<[Vec3; JOINT_COUNT]> {
    take.iter()
        .map(|f| f.map(|p| p - f[Joint::Hips.index()]))
        .collect()
}

/// The largest lag [`lag_frames`] looks for, frames (0.3 s at 30 fps: far
/// more than any filter setting worth keeping adds).
pub const MAX_LAG_FRAMES: usize = 9;

/// How many frames the estimate trails the truth: the shift s (0 to
/// [`MAX_LAG_FRAMES`], refined between frames by a parabola through the
/// best shift and its neighbours) that minimises the mean distance between
/// the estimate's joint velocities at t and the truth's at t − s, on the
/// root-relative joints after one similarity alignment. Velocities rather
/// than positions, so that a constant offset of the take does not flatten
/// the curve. `None` as for [`accel_error_cm`], or with fewer frames than
/// twice the largest shift.
pub fn lag_frames(truth: &[[Vec3; JOINT_COUNT]], estimate: &[[Vec3; JOINT_COUNT]]) -> Option<f32> {
    if truth.len() < 2 * MAX_LAG_FRAMES + 2 {
        return None;
    }
    let (aligned, _) = aligned_root_relative(truth, estimate)?;
    let truth_rel = root_relative(truth);
    let velocity = |x: &[[Vec3; JOINT_COUNT]], t: usize, j: usize| x[t][j] - x[t - 1][j];
    let cost = |shift: usize| {
        let mut sum = 0.0f64;
        let mut n = 0usize;
        for t in (MAX_LAG_FRAMES + 1)..truth.len() {
            for j in 0..JOINT_COUNT {
                let d = velocity(&aligned, t, j) - velocity(&truth_rel, t - shift, j);
                sum += f64::from(d.length());
                n += 1;
            }
        }
        sum / n as f64
    };
    let costs: Vec<f64> = (0..=MAX_LAG_FRAMES).map(cost).collect();
    let best = (0..costs.len())
        .min_by(|a, b| costs[*a].total_cmp(&costs[*b]))
        .expect("shifts");
    if best == 0 || best == MAX_LAG_FRAMES {
        return Some(best as f32);
    }
    let (l, c, r) = (costs[best - 1], costs[best], costs[best + 1]);
    let curvature = l - 2.0 * c + r;
    let offset = if curvature > 0.0 {
        (0.5 * (l - r) / curvature).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    Some((best as f64 + offset) as f32)
}

/// Foot skate of a take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootSkate {
    /// Mean horizontal speed of the estimated foot over the frames where
    /// the true foot is planted, cm/s (both feet pooled).
    pub mean_cm_per_s: f32,
    /// Foot-frames counted (planted in the truth).
    pub planted_frames: usize,
}

/// Foot skate: the estimated ankle's horizontal speed (cm/s) over the
/// frames where the true ankle is planted (it moved less than
/// [`PLANTED_MAX_STEP_CM`] since the frame before and is within
/// [`PLANTED_MAX_RISE_CM`] of its lowest height over the take). Absolute
/// positions, with the truth's +Y up (the floor's normal); the estimate is
/// taken onto the truth by one similarity transform for the whole take, of
/// all joints of all frames, so a take that drifts or slides as a whole is
/// charged for it. `fps` is the take's frame rate. `None` when the takes
/// differ in length, have fewer than two frames or the estimate has no
/// spread; `planted_frames` 0 (and a speed of 0) when no foot stands still.
pub fn foot_skate(
    truth: &[[Vec3; JOINT_COUNT]],
    estimate: &[[Vec3; JOINT_COUNT]],
    fps: f64,
) -> Option<FootSkate> {
    if truth.len() < 2 || truth.len() != estimate.len() || fps.is_nan() || fps <= 0.0 {
        return None;
    }
    let truth_flat: Vec<Vec3> = truth.iter().flatten().copied().collect();
    let estimate_flat: Vec<Vec3> = estimate.iter().flatten().copied().collect();
    let alignment = align_similarity(&estimate_flat, &truth_flat)?;
    let mut sum = 0.0f64;
    let mut planted_frames = 0usize;
    for foot in FEET.map(Joint::index) {
        let lowest = truth
            .iter()
            .map(|f| f[foot].y)
            .fold(f32::INFINITY, f32::min);
        for t in 1..truth.len() {
            let (before, now) = (truth[t - 1][foot], truth[t][foot]);
            let planted =
                now.distance(before) < PLANTED_MAX_STEP_CM && now.y - lowest < PLANTED_MAX_RISE_CM;
            if !planted {
                continue;
            }
            let step = alignment.apply(estimate[t][foot]) - alignment.apply(estimate[t - 1][foot]);
            sum += f64::from(step.x.hypot(step.z)) * fps;
            planted_frames += 1;
        }
    }
    Some(FootSkate {
        mean_cm_per_s: if planted_frames == 0 {
            0.0
        } else {
            (sum / planted_frames as f64) as f32
        },
        planted_frames,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A body of distinct points (spread in all three axes), standing with
    /// the ankles on the floor.
    fn body() -> [Vec3; JOINT_COUNT] {
        std::array::from_fn(|j| {
            let j = j as f32;
            Vec3::new(
                10.0 * (j * 1.3).sin(),
                10.0 + 5.0 * j,
                8.0 * (j * 0.7).cos(),
            )
        })
    }

    fn with_feet_on_floor(mut f: [Vec3; JOINT_COUNT]) -> [Vec3; JOINT_COUNT] {
        f[Joint::LeftFoot.index()].y = 0.0;
        f[Joint::RightFoot.index()].y = 0.0;
        f
    }

    #[test]
    fn accel_error_is_zero_for_the_truth_moved_scaled_and_turned() {
        let truth: Vec<_> = (0..6)
            .map(|t| {
                let mut f = body();
                f[Joint::LeftHand.index()] += Vec3::new(0.0, (t * t) as f32, 0.0);
                f
            })
            .collect();
        let turn = glam::Quat::from_rotation_y(0.7);
        let estimate: Vec<_> = truth
            .iter()
            .map(|f| f.map(|p| 2.0 * (turn * p) + Vec3::new(5.0, -3.0, 40.0)))
            .collect();
        let e = accel_error_cm(&truth, &estimate).expect("error");
        assert!(e < 1e-4, "{e}");
    }

    #[test]
    fn accel_error_of_a_one_frame_spike_on_one_joint() {
        // The truth stands still; the estimate's left hand jumps 17 cm for
        // one frame (t = 2 of 5). Its second differences at t = 1, 2, 3 are
        // +17, −34, +17 cm/frame²; over 3 interior frames and 17 joints the
        // mean is 68 / 51. The alignment moves the rest a little, so allow
        // a few per cent.
        let truth = vec![body(); 5];
        let mut estimate = truth.clone();
        estimate[2][Joint::LeftHand.index()].x += 17.0;
        let e = accel_error_cm(&truth, &estimate).expect("error");
        let want = 68.0 / 51.0;
        assert!((e - want).abs() < 0.1 * want, "{e} against {want}");
    }

    #[test]
    fn lag_of_an_estimate_that_trails_the_truth_by_three_frames() {
        let moving = |t: usize| {
            let mut f = body();
            let phase = t as f32 * 0.2;
            f[Joint::LeftHand.index()] += Vec3::new(20.0 * phase.sin(), 10.0 * phase.cos(), 0.0);
            f[Joint::RightFoot.index()] += Vec3::new(0.0, 0.0, 15.0 * (1.3 * phase).sin());
            f
        };
        let truth: Vec<_> = (3..63).map(moving).collect();
        let late: Vec<_> = (0..60).map(moving).collect();
        let lag = lag_frames(&truth, &late).expect("lag");
        assert!((lag - 3.0).abs() < 0.2, "{lag}");
        let on_time = lag_frames(&truth, &truth).expect("lag");
        assert!(on_time.abs() < 0.2, "{on_time}");
    }

    #[test]
    fn accel_error_needs_three_frames_and_equal_lengths() {
        assert!(accel_error_cm(&[body(); 2], &[body(); 2]).is_none());
        assert!(accel_error_cm(&[body(); 4], &[body(); 3]).is_none());
    }

    #[test]
    fn a_foot_sliding_while_the_true_foot_stands_counts_its_speed() {
        // The true body stands still for 10 frames at 30 fps; in the
        // estimate the left ankle slides 0.5 cm per frame along x (15 cm/s)
        // while the right one stands: the pooled mean is 7.5 cm/s over
        // 2 × 9 planted foot-frames.
        let still = with_feet_on_floor(body());
        let truth = vec![still; 10];
        let estimate: Vec<_> = (0..10)
            .map(|t| {
                let mut f = still;
                f[Joint::LeftFoot.index()].x += 0.5 * t as f32;
                f
            })
            .collect();
        let s = foot_skate(&truth, &estimate, 30.0).expect("skate");
        assert_eq!(s.planted_frames, 18);
        assert!((s.mean_cm_per_s - 7.5).abs() < 0.4, "{s:?}");
    }

    #[test]
    fn vertical_motion_and_a_whole_take_transform_do_not_skate() {
        // The estimate is the truth scaled, turned about the vertical and
        // moved; its feet rise and fall in place (no horizontal motion).
        let truth: Vec<_> = (0..8)
            .map(|t| {
                let mut f = with_feet_on_floor(body());
                f[Joint::LeftFoot.index()].y = 0.3 * (t % 2) as f32;
                f
            })
            .collect();
        let turn = glam::Quat::from_rotation_y(-1.1);
        let estimate: Vec<_> = truth
            .iter()
            .map(|f| f.map(|p| 0.5 * (turn * p) + Vec3::new(-20.0, 7.0, 300.0)))
            .collect();
        let s = foot_skate(&truth, &estimate, 30.0).expect("skate");
        assert_eq!(s.planted_frames, 14);
        assert!(s.mean_cm_per_s < 1e-3, "{s:?}");
    }

    #[test]
    fn a_moving_or_raised_true_foot_is_not_planted() {
        // The true left ankle walks 3 cm per frame (too fast), the right
        // one stands 12 cm above its lowest height after frame 0 (a raised
        // foot): only the right foot's first step could count, and it
        // rises 12 cm in it, so nothing is planted.
        let truth: Vec<_> = (0..6)
            .map(|t| {
                let mut f = with_feet_on_floor(body());
                f[Joint::LeftFoot.index()].x += 3.0 * t as f32;
                if t > 0 {
                    f[Joint::RightFoot.index()].y = 12.0;
                }
                f
            })
            .collect();
        let s = foot_skate(&truth, &truth, 30.0).expect("skate");
        assert_eq!(s.planted_frames, 0);
        assert_eq!(s.mean_cm_per_s, 0.0);
    }
}
