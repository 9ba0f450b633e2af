//! Automatic initialisation inside the segment stage: the stillness test
//! on every frame while someone is in view, then the placement of the 17
//! points (`crate::autoinit`), turned into a [`Subject`] as a `POST /init`
//! would be.

use crate::autoinit::{place, AutoInitConfig, StartPose, StillnessConfig, StillnessDetector};
use crate::control::{AcceptedInit, InitOrigin, Subject};
use crate::image::ImageBgr8;
use crate::segment::Segmentation;
use crate::skeleton::{InitPoints, Skeleton};

/// With automatic initialisation on, a session ends when nobody has been in
/// view for this long (media seconds): the subject left, and whoever steps
/// in next is initialised afresh. Longer than a frame or two of a failed
/// segmentation (a person crossing a light change), shorter than the take
/// policy's 3 s so the take closes with the session.
pub const SUBJECT_LEFT_AFTER_S: f64 = 1.0;

/// Why a frame was not used to initialise.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refused {
    /// Nobody still in view yet ("not still", "no person in view").
    NotYet(String),
    /// Someone stood still, but not in a pose that qualifies.
    Pose(String),
}

/// The segment stage's automatic placer.
#[derive(Debug)]
pub struct AutoPlacer {
    cfg: AutoInitConfig,
    still_cfg: StillnessConfig,
    still: StillnessDetector,
    /// The last stillness verdict ([`AutoPlacer::observe`]).
    still_now: Result<(), String>,
    height_cm: f32,
    /// End a session when its subject leaves (live), so that the next
    /// person is initialised afresh.
    reinit_on_leave: bool,
    /// Media time of the first frame without a person during a session.
    absent_since_s: Option<f64>,
}

impl AutoPlacer {
    /// Placements measured at `height_cm` (the skeleton's scale).
    pub fn new(cfg: &AutoInitConfig, height_cm: f32, reinit_on_leave: bool) -> AutoPlacer {
        let still_cfg = cfg.still;
        AutoPlacer {
            cfg: *cfg,
            still_cfg,
            still: StillnessDetector::new(still_cfg),
            still_now: Err("no frame yet".to_string()),
            height_cm,
            reinit_on_leave,
            absent_since_s: None,
        }
    }

    /// Feeds the stillness test; call on every frame someone may be in
    /// view, placing or not.
    pub fn observe(&mut self, seg: &Segmentation, time_s: f64) {
        self.still_now = self
            .still
            .feed(&seg.silhouette, time_s)
            .map_err(|refusal| refusal.to_string());
    }

    /// The subject at `frame` when they stand still in an initial pose;
    /// else why not (for `/status` and the log): [`Refused::NotYet`] while
    /// they are not still, [`Refused::Pose`] when they are but the pose
    /// does not qualify.
    pub fn try_place(
        &mut self,
        frame_index: u64,
        seg: &Segmentation,
        frame: &ImageBgr8,
    ) -> Result<(Subject, AcceptedInit), Refused> {
        self.still_now.clone().map_err(Refused::NotYet)?;
        let placed =
            place(seg, frame, &self.cfg).map_err(|refusal| Refused::Pose(refusal.to_string()))?;
        let init: InitPoints = placed.to_init_points(frame_index);
        let skeleton = Skeleton::from_init_points(&init, self.height_cm)
            .map_err(|e| Refused::Pose(format!("the placed points make no skeleton: {e}")))?;
        let accepted = AcceptedInit {
            frame: frame_index,
            pose: pose_name(placed.pose).to_string(),
            confidence: placed.overall,
        };
        Ok((
            Subject {
                init,
                skeleton,
                origin: InitOrigin::Auto,
            },
            accepted,
        ))
    }

    /// During a session: whether nobody has been in view for
    /// [`SUBJECT_LEFT_AFTER_S`].
    pub fn subject_left(&mut self, seg: &Segmentation, time_s: f64) -> bool {
        if !self.reinit_on_leave || seg.area_px > 0 {
            self.absent_since_s = None;
            return false;
        }
        let since_s = *self.absent_since_s.get_or_insert(time_s);
        if time_s - since_s >= SUBJECT_LEFT_AFTER_S {
            self.absent_since_s = None;
            self.still = StillnessDetector::new(self.still_cfg);
            true
        } else {
            false
        }
    }
}

/// The pose's name in `/status` (`t`, `a`, `down`, as `synth --start-pose`).
fn pose_name(pose: StartPose) -> &'static str {
    match pose {
        StartPose::T => "t",
        StartPose::A => "a",
        StartPose::Down => "down",
    }
}
