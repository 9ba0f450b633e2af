//! The tracking stage (seed step 2d): the 2D positions of the 17 feature
//! points in every frame, from the frame and its [`Segmentation`].
//!
//! [`Tracker::new`] starts at the initial points on the initial frame;
//! [`Tracker::process`] is called once per following frame. The tracker is
//! chosen by [`TrackConfig::tracker`]. OpenCV types stay inside this module.

mod config;
pub mod draw;
pub mod fit;
#[cfg(test)]
mod fit_tests;
pub mod flow;
pub mod geometry;
mod raster;
pub mod seed;
#[cfg(test)]
mod seed_tests;

use glam::Vec2;

pub use config::{TrackConfig, TrackerKind};
pub use draw::draw_track;
pub use fit::FitTracker;
pub use seed::SeedTracker;

use crate::image::ImageBgr8;
use crate::segment::Segmentation;
use crate::skeleton::{InitPoints, Joint, JOINT_COUNT};

/// Errors of the tracking stage.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// An OpenCV call failed.
    #[error("tracking: OpenCV {op} failed: {source}")]
    OpenCv {
        op: &'static str,
        source: opencv::Error,
    },
    /// A frame of another size than the initial frame.
    #[error("tracking: frame is {}x{}, expected {}x{} like the initial frame", got.0, got.1, expected.0, expected.1)]
    FrameSize {
        expected: (u32, u32),
        got: (u32, u32),
    },
    /// The initial frame's segmentation found no person.
    #[error("tracking: no person in the segmentation of the initial frame {frame}")]
    NoPersonAtInit { frame: u64 },
    /// The initial points do not fit the frame.
    #[error("tracking: {0}")]
    Init(#[from] crate::skeleton::InitError),
    /// A configuration value is out of range.
    #[error("track config: field `{field}` {message}")]
    Config {
        field: &'static str,
        message: String,
    },
}

/// The stage's per-frame result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackOutput {
    /// The 17 points, pixels (init.json coordinates), indexed by
    /// [`Joint::index`]. When `lost`, the last estimate.
    pub points_in_image: [Vec2; JOINT_COUNT],
    /// Per point, in [0, 1]: how directly the frame's evidence placed it
    /// (1 = its own cue, e.g. the hand's skin blob; 0 = no person).
    pub confidence: [f32; JOINT_COUNT],
    /// No person (or too little of one) in the frame: the pose is held.
    pub lost: bool,
}

impl TrackOutput {
    /// One line of the 2D track file (README, File formats), without the
    /// newline:
    /// `{"frame": N, "time_s": t, "state": "tracking"|"lost", "points": {...}}`.
    pub fn to_track_line(&self, frame: u64, time_s: f64) -> String {
        let mut points = serde_json::Map::new();
        for j in Joint::ALL {
            let p = self.points_in_image[j.index()];
            points.insert(j.name().to_owned(), serde_json::json!([p.x, p.y]));
        }
        serde_json::json!({
            "frame": frame,
            "time_s": time_s,
            "state": if self.lost { "lost" } else { "tracking" },
            "points": points,
        })
        .to_string()
    }
}

/// The tracking stage: one of the trackers of [`TrackerKind`].
#[derive(Debug)]
pub enum Tracker {
    /// The seed paper's rules.
    Seed(Box<SeedTracker>),
    /// The capsule-model fit.
    Fit(Box<FitTracker>),
}

impl Tracker {
    /// Starts tracking at the initial points on the initial frame (and its
    /// segmentation).
    pub fn new(
        cfg: &TrackConfig,
        init: &InitPoints,
        init_frame: &ImageBgr8,
        init_seg: &Segmentation,
    ) -> Result<Tracker, TrackError> {
        cfg.validate()?;
        init.check_inside(init_frame.width, init_frame.height, "initial points")?;
        match cfg.tracker {
            TrackerKind::Seed => Ok(Tracker::Seed(Box::new(SeedTracker::new(
                cfg, init, init_frame, init_seg,
            )?))),
            TrackerKind::Fit => Ok(Tracker::Fit(Box::new(FitTracker::new(
                cfg, init, init_frame, init_seg,
            )?))),
        }
    }

    /// Re-seeds `joint` at `point_in_image` (the user's correction): the
    /// next frame is tracked from there.
    pub fn correct(&mut self, joint: Joint, point_in_image: Vec2) {
        match self {
            Tracker::Seed(t) => t.correct(joint, point_in_image),
            Tracker::Fit(t) => t.correct(joint, point_in_image),
        }
    }

    /// The points as tracked last, or corrected since.
    pub fn output_points(&self) -> [Vec2; JOINT_COUNT] {
        match self {
            Tracker::Seed(t) => t.output_points(),
            Tracker::Fit(t) => t.output_points(),
        }
    }

    /// Tracks one frame after the initial one.
    pub fn process(
        &mut self,
        frame: &ImageBgr8,
        seg: &Segmentation,
    ) -> Result<TrackOutput, TrackError> {
        match self {
            Tracker::Seed(t) => t.process(frame, seg),
            Tracker::Fit(t) => t.process(frame, seg),
        }
    }
}
