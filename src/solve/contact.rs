//! Foot contact: a foot that stands on the floor in the image is held where
//! it stands in the solve, so that it neither slides nor jitters.
//!
//! Webcam mocap's two most common complaints are jitter and sliding feet:
//! every pixel of tracking noise on a standing foot, and every centimetre
//! the root translation wobbles, moves the solved foot over the floor. The
//! evidence that a foot is planted comes from the image alone:
//! - **little motion**: the foot's tracked point (after the 2D filter)
//!   moves slower than [`FootLockConfig::lock_speed_cm_s`] for
//!   [`FootLockConfig::still_s`];
//! - **on the floor line**: it is within [`FootLockConfig::floor_cm`] of
//!   the floor, the lowest the feet have been lately ([`FloorLine`]).
//!
//! A planted foot's world position is frozen at the frame it locked and
//! the leg's IK reaches for that point instead of the tracked one. The
//! lock lets go on the first frame the tracked foot is more than
//! [`FootLockConfig::release_cm`] from it, so that lifting a foot adds no
//! lag beyond the frame that shows it.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// Settings of the foot lock (`[solve.foot_lock]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FootLockConfig {
    /// Lock planted feet at all (off: every foot follows its tracked point,
    /// the seed's rule).
    pub enabled: bool,
    /// A foot is still while its tracked point moves slower than this,
    /// cm/s in the image plane at the subject's scale.
    pub lock_speed_cm_s: f32,
    /// How long a foot must be still before it locks, s.
    pub still_s: f32,
    /// A foot is on the floor while it is at most this high above the
    /// floor line, cm.
    pub floor_cm: f32,
    /// A locked foot lets go once its tracked position is farther than
    /// this from the locked one in the image plane, cm.
    pub release_cm: f32,
}

impl Default for FootLockConfig {
    /// The setting chosen on the tuning set (`accuracy::motion_sweep`,
    /// group "foot"; `eval::sets::TUNING_SET`): foot skate 5.99 → 1.66
    /// cm/s (within 5 cm/s on 12 of 14 recordings, 9 without the lock),
    /// MPJPE 4.77 → 4.73 cm, acceleration error 0.426 → 0.417 cm/frame².
    /// Each value was moved alone (speed 15/60, still 0.033/0.2 s, floor
    /// 4/15 cm, release 2/15 cm): every variant stayed within 0.3 cm/s of
    /// the skate and 0.01 cm/frame² of the acceleration error; speed 60
    /// slides least (1.37) but jitters most (0.426).
    fn default() -> FootLockConfig {
        FootLockConfig {
            enabled: true,
            lock_speed_cm_s: 30.0,
            still_s: 0.1,
            floor_cm: 8.0,
            release_cm: 4.0,
        }
    }
}

/// How fast the floor line rises when no foot is on it, cm/s. The line
/// drops at once to a lower foot, and rises slowly so that a subject who
/// walks away from the camera (feet higher in the image) keeps a floor,
/// while both feet in the air for a hop (0.3–0.5 s) lift it by at most
/// 5 cm, less than a hop's height.
const FLOOR_RISE_CM_S: f32 = 10.0;

/// The floor's height in the frontal plane (cm, Y up): the lowest either
/// foot has been lately.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FloorLine {
    height_cm: Option<f32>,
}

impl FloorLine {
    /// Updates the line with this frame's lower foot height (`dt_s` after
    /// the previous frame) and returns the floor's height, cm.
    pub fn update(&mut self, lower_foot_cm: f32, dt_s: f32) -> f32 {
        let height = match self.height_cm {
            None => lower_foot_cm,
            Some(floor) if lower_foot_cm <= floor => lower_foot_cm,
            Some(floor) => (floor + FLOOR_RISE_CM_S * dt_s.max(0.0)).min(lower_foot_cm),
        };
        self.height_cm = Some(height);
        height
    }
}

/// One foot's contact state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FootContact {
    last_point_cm: Option<Vec2>,
    still_for_s: f32,
    locked_world_cm: Option<Vec3>,
}

impl FootContact {
    /// Whether the image shows the foot planted this frame: its frontal
    /// position `point_cm` (X right, Y up, cm), `dt_s` after the previous
    /// frame, against the floor line's height `floor_cm`.
    pub fn observe(
        &mut self,
        cfg: &FootLockConfig,
        point_cm: Vec2,
        floor_cm: f32,
        dt_s: f32,
    ) -> bool {
        let moving = match self.last_point_cm {
            Some(last) if dt_s > 0.0 => point_cm.distance(last) / dt_s > cfg.lock_speed_cm_s,
            _ => true,
        };
        self.last_point_cm = Some(point_cm);
        let on_floor = point_cm.y - floor_cm <= cfg.floor_cm;
        if moving || !on_floor {
            self.still_for_s = 0.0;
            return false;
        }
        self.still_for_s += dt_s;
        self.still_for_s >= cfg.still_s
    }

    /// The world position the foot is held at this frame, given where the
    /// tracked points put it (`tracked_world_cm`) and whether the image
    /// shows it planted; `None` when it follows the tracked points.
    pub fn hold(
        &mut self,
        cfg: &FootLockConfig,
        tracked_world_cm: Vec3,
        planted: bool,
    ) -> Option<Vec3> {
        match self.locked_world_cm {
            Some(locked) if image_plane_distance(locked, tracked_world_cm) > cfg.release_cm => {
                // Lifting the foot: follow it from this frame on, and only
                // lock again after it has been still once more.
                self.locked_world_cm = None;
                self.still_for_s = 0.0;
                None
            }
            Some(locked) if planted => Some(locked),
            Some(_) => {
                self.locked_world_cm = None;
                None
            }
            None if planted => {
                self.locked_world_cm = Some(tracked_world_cm);
                Some(tracked_world_cm)
            }
            None => None,
        }
    }
}

/// Distance in the image plane (world X and Y), cm: the tracked foot's
/// depth is inferred from its leg's foreshortening and wanders by
/// centimetres while the image shows the foot standing still, so only the
/// image's evidence lets a held foot go.
fn image_plane_distance(a: Vec3, b: Vec3) -> f32 {
    a.truncate().distance(b.truncate())
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f32 = 1.0 / 30.0;

    fn cfg() -> FootLockConfig {
        FootLockConfig::default()
    }

    #[test]
    fn a_still_foot_on_the_floor_locks_after_still_s() {
        let mut foot = FootContact::default();
        let frames_to_lock = (cfg().still_s / DT_S).ceil() as usize + 1;
        let planted: Vec<bool> = (0..frames_to_lock + 2)
            .map(|_| foot.observe(&cfg(), Vec2::new(10.0, 0.0), 0.0, DT_S))
            .collect();
        assert!(
            !planted[..frames_to_lock - 1].iter().any(|p| *p),
            "{planted:?}"
        );
        assert!(planted[frames_to_lock..].iter().all(|p| *p), "{planted:?}");
    }

    #[test]
    fn a_moving_foot_or_a_raised_one_never_locks() {
        let mut moving = FootContact::default();
        let mut raised = FootContact::default();
        let step_cm = 1.2 * cfg().lock_speed_cm_s * DT_S;
        for t in 0..30 {
            let x = step_cm * t as f32;
            assert!(!moving.observe(&cfg(), Vec2::new(x, 0.0), 0.0, DT_S));
            let high = Vec2::new(0.0, cfg().floor_cm + 1.0);
            assert!(!raised.observe(&cfg(), high, 0.0, DT_S));
        }
    }

    #[test]
    fn a_locked_foot_holds_until_the_tracked_one_leaves_it() {
        let mut foot = FootContact::default();
        let locked = Vec3::new(5.0, 0.0, 2.0);
        assert_eq!(foot.hold(&cfg(), locked, true), Some(locked));
        // Jitter below the release distance is held.
        let jitter = locked + Vec3::new(0.5 * cfg().release_cm, 0.0, 0.0);
        assert_eq!(foot.hold(&cfg(), jitter, true), Some(locked));
        // Beyond it the foot follows at once, even while it looks planted.
        let lifted = locked + Vec3::new(0.0, 1.1 * cfg().release_cm, 0.0);
        // Depth alone never lets go: it is inferred, not seen.
        let deeper = locked + Vec3::new(0.0, 0.0, 3.0 * cfg().release_cm);
        assert_eq!(foot.hold(&cfg(), deeper, true), Some(locked));
        assert_eq!(foot.hold(&cfg(), lifted, true), None);
        // And locks again where it now stands.
        assert_eq!(foot.hold(&cfg(), lifted, true), Some(lifted));
        assert_eq!(foot.hold(&cfg(), lifted, false), None);
    }

    #[test]
    fn the_floor_line_drops_at_once_and_rises_slowly() {
        let mut floor = FloorLine::default();
        assert_eq!(floor.update(3.0, DT_S), 3.0);
        assert_eq!(floor.update(-2.0, DT_S), -2.0);
        // Both feet 20 cm up for a third of a second: the line rises by
        // FLOOR_RISE_CM_S / 3 only.
        let mut height = 0.0;
        for _ in 0..10 {
            height = floor.update(18.0, DT_S);
        }
        let want = -2.0 + FLOOR_RISE_CM_S * 10.0 * DT_S;
        assert!((height - want).abs() < 1e-4, "{height} against {want}");
        // It never rises above the lower foot.
        let mut near = FloorLine::default();
        near.update(0.0, DT_S);
        assert_eq!(near.update(0.1, 1.0), 0.1);
    }
}
