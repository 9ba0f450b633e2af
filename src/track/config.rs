//! Configuration of the tracking stage (`[track]` in the config file).

use serde::{Deserialize, Serialize};

use super::TrackError;

/// Which tracker estimates the 17 points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackerKind {
    /// The seed paper's rules (Mizuno et al. 2009, §2.3.1): optical flow,
    /// centroid and principal axis, skin blobs, L(s) maxima, elbow search
    /// and bone-length clamps.
    Seed,
    /// Analysis-by-synthesis: a 2D capsule body model fitted to the
    /// segmentation's label image (see [`super::fit`]). The default: on
    /// the synthetic recordings of the shared clips its mean 2D error is
    /// 0.7 % of body height on arm raising and waving against the seed's
    /// 3.6 % and 6.5 % (`tests/it/track.rs`, `track::report`).
    #[default]
    Fit,
}

/// Parameters of the tracking stage. Lengths given as `*_of_height` are
/// fractions of the subject's height in the image at the initial frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// The tracker (`"fit"`, the default, or `"seed"`).
    pub tracker: TrackerKind,
    /// Lucas–Kanade window side, pixels (odd). 21 is OpenCV's default and
    /// covers a hand at 640×480 (about 25 px wide).
    pub flow_window_px: u32,
    /// Pyramid levels above the full image. 3 levels follow motions of up
    /// to about 2^3 × half a window (~80 px) per frame, more than a hand's
    /// 0.06 H per frame at 30 fps.
    pub flow_pyramid_levels: u32,
    /// Iterations per pyramid level (OpenCV's default criteria: 30).
    pub flow_max_iterations: u32,
    /// Stop when an update is below this, pixels (OpenCV's default 0.01).
    pub flow_epsilon_px: f64,
    /// A flow vector whose backward flow misses the start by more than this
    /// is rejected (Kalal et al. 2010 forward–backward error); 2 px is a
    /// few times the codec noise of a well-tracked point.
    pub max_forward_backward_px: f32,
    /// A hand or foot is corrected toward a skin blob / L(s) maximum no
    /// farther than this from its flow estimate: a fast hand moves about
    /// 0.06 H per frame at 30 fps; at 0.15 H the L(s) maxima that slide up
    /// the legs when the centroid rises (arms raised) captured the feet on
    /// the arm-raising recording, at 0.08 H they do not.
    pub max_correction_of_height: f32,
    /// An arm segment (shoulder–elbow, elbow–hand) leaves the silhouette
    /// when more than this share of its samples lies outside: a few pixels
    /// of a limb's edge are no failure.
    pub max_outside_fraction: f32,
    /// Below this area, as a fraction of the initial frame's silhouette
    /// area, the person is gone: the tracker is lost and holds the pose.
    /// A person turning to profile keeps about half the frontal area.
    pub lost_area_fraction: f32,
    /// The `fit` tracker compares model and label image on a grid of one
    /// sample per `fit_downscale`² pixels (2: 320×240 samples at 640×480,
    /// one sample per 1/200 of a standing body's height).
    pub fit_downscale: u32,
    /// Pull of the damped constant-velocity prediction in the `fit`
    /// tracker: a joint 1/50 of the body height off its prediction costs
    /// as much as this many mismatching grid samples.
    pub fit_prior_weight: f32,
}

impl Default for TrackConfig {
    fn default() -> Self {
        TrackConfig {
            tracker: TrackerKind::default(),
            flow_window_px: 21,
            flow_pyramid_levels: 3,
            flow_max_iterations: 30,
            flow_epsilon_px: 0.01,
            max_forward_backward_px: 2.0,
            max_correction_of_height: 0.08,
            max_outside_fraction: 0.2,
            lost_area_fraction: 0.2,
            fit_downscale: 2,
            fit_prior_weight: 1.0,
        }
    }
}

impl TrackConfig {
    /// Checks every value's range; the error names the field.
    pub fn validate(&self) -> Result<(), TrackError> {
        let bad = |field: &'static str, message: &str| {
            Err(TrackError::Config {
                field,
                message: message.to_owned(),
            })
        };
        if self.flow_window_px < 3 || self.flow_window_px % 2 == 0 {
            return bad("flow_window_px", "must be an odd number of at least 3");
        }
        if self.flow_pyramid_levels > 8 {
            return bad("flow_pyramid_levels", "must be at most 8");
        }
        if self.flow_max_iterations == 0 {
            return bad("flow_max_iterations", "must be at least 1");
        }
        if self.flow_epsilon_px.is_nan() || self.flow_epsilon_px <= 0.0 {
            return bad("flow_epsilon_px", "must be positive");
        }
        if self.max_forward_backward_px.is_nan() || self.max_forward_backward_px <= 0.0 {
            return bad("max_forward_backward_px", "must be positive");
        }
        if !(self.max_correction_of_height > 0.0 && self.max_correction_of_height <= 1.0) {
            return bad("max_correction_of_height", "must be in (0, 1]");
        }
        if !(0.0..=1.0).contains(&self.max_outside_fraction) {
            return bad("max_outside_fraction", "must be in [0, 1]");
        }
        if !(0.0..1.0).contains(&self.lost_area_fraction) {
            return bad("lost_area_fraction", "must be in [0, 1)");
        }
        if !(1..=8).contains(&self.fit_downscale) {
            return bad("fit_downscale", "must be in 1..=8");
        }
        if !(self.fit_prior_weight >= 0.0 && self.fit_prior_weight.is_finite()) {
            return bad("fit_prior_weight", "must be a finite number >= 0");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips_through_toml() {
        let cfg = TrackConfig::default();
        cfg.validate().expect("test value");
        let text = toml::to_string(&cfg).expect("test value");
        let back: TrackConfig = toml::from_str(&text).expect("test value");
        assert_eq!(back, cfg);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let err = toml::from_str::<TrackConfig>("flow_windw_px = 3").expect_err("an error");
        assert!(err.to_string().contains("flow_windw_px"), "{err}");
        let cfg: TrackConfig =
            toml::from_str("tracker = \"seed\"\nflow_window_px = 20").expect("test value");
        let err = cfg.validate().expect_err("an error");
        assert!(err.to_string().contains("flow_window_px"), "{err}");
    }
}
