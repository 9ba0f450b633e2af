//! The One Euro filter (Casiez, Roussel and Vogel, CHI 2012): a first-order
//! low-pass whose cutoff rises with the signal's speed, so that a still
//! joint is smoothed hard (jitter) and a fast one lags little.

use serde::{Deserialize, Serialize};

/// Parameters of the One Euro filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OneEuroConfig {
    /// Cutoff at zero speed, Hz.
    pub min_cutoff_hz: f32,
    /// Cutoff increase per unit of speed (Hz per px/s for image points).
    pub beta: f32,
    /// Cutoff of the speed estimate, Hz (1 Hz in the paper).
    pub d_cutoff_hz: f32,
}

/// Temporal filter applied to the tracked 2D points before lifting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum FilterConfig {
    /// No filtering.
    None,
    /// One Euro filter on every coordinate of every point.
    OneEuro(OneEuroConfig),
}

/// Smoothing factor of a first-order low-pass at `cutoff_hz` for a step of
/// `dt_s` (Casiez et al., eq. 2).
fn alpha(cutoff_hz: f32, dt_s: f32) -> f32 {
    let tau_s = 1.0 / (2.0 * std::f32::consts::PI * cutoff_hz);
    1.0 / (1.0 + tau_s / dt_s)
}

/// One Euro filter state for one scalar signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuro {
    cfg: OneEuroConfig,
    state: Option<(f32, f32)>,
}

impl OneEuro {
    /// A filter that passes its first sample through.
    pub fn new(cfg: OneEuroConfig) -> OneEuro {
        OneEuro { cfg, state: None }
    }

    /// Filters `value` sampled `dt_s` after the previous sample; a
    /// non-positive or non-finite step restarts the filter at `value`.
    pub fn filter(&mut self, value: f32, dt_s: f32) -> f32 {
        let Some((previous, previous_speed)) = self.state else {
            self.state = Some((value, 0.0));
            return value;
        };
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            self.state = Some((value, 0.0));
            return value;
        }
        let raw_speed = (value - previous) / dt_s;
        let a_d = alpha(self.cfg.d_cutoff_hz, dt_s);
        let speed = previous_speed + a_d * (raw_speed - previous_speed);
        let cutoff_hz = self.cfg.min_cutoff_hz + self.cfg.beta * speed.abs();
        let a = alpha(cutoff_hz, dt_s);
        let filtered = previous + a * (value - previous);
        self.state = Some((filtered, speed));
        filtered
    }
}
