//! Whether the subject has held still long enough to place the initial
//! points: the silhouette's change between consecutive frames, and against
//! the first frame of the still run (slow drift), stays small for
//! [`StillnessConfig::still_s`].

use crate::image::ImageGray8;

use super::Refusal;

/// The detector's thresholds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StillnessConfig {
    /// Seconds the subject must hold still: about 0.5 s (15 frames at
    /// 30 fps) is long enough for a deliberate hold, short enough to wait.
    pub still_s: f64,
    /// Largest symmetric difference between consecutive silhouettes, as a
    /// share of the silhouette's area: sensor noise and the edge jitter of
    /// a still person change about 1 % of the pixels (a one-pixel rim on a
    /// 15 000 px silhouette is about 3 %, but only a fraction flickers);
    /// a limb moving 0.01 H per frame changes more than 3 %.
    pub max_step_change: f32,
    /// Largest symmetric difference against the run's first silhouette:
    /// catches slow motions that stay under the step threshold.
    pub max_drift_change: f32,
}

/// Default hold (s), see [`StillnessConfig::still_s`].
pub const DEFAULT_STILL_S: f64 = 0.5;
/// Default step change, see [`StillnessConfig::max_step_change`].
pub const DEFAULT_MAX_STEP_CHANGE: f32 = 0.03;
/// Default drift change, see [`StillnessConfig::max_drift_change`]: twice
/// the step threshold, so a still person's two independent noisy rims
/// never exceed it.
pub const DEFAULT_MAX_DRIFT_CHANGE: f32 = 0.06;
/// Silhouettes with fewer than this many pixels on the rows read are no person (the
/// segmenter's own minimum is a share of the frame; this guards the ratio).
const MIN_AREA_PX: u64 = 100;

impl Default for StillnessConfig {
    fn default() -> Self {
        StillnessConfig {
            still_s: DEFAULT_STILL_S,
            max_step_change: DEFAULT_MAX_STEP_CHANGE,
            max_drift_change: DEFAULT_MAX_DRIFT_CHANGE,
        }
    }
}

/// Fed one silhouette per frame; says whether the subject is still.
#[derive(Debug, Clone)]
pub struct StillnessDetector {
    cfg: StillnessConfig,
    /// The sampled rows ([`ROW_STEP`]) of this frame, the previous frame
    /// and the still run's first frame, packed; with the image size they
    /// came from.
    current: Vec<u8>,
    previous: Option<Vec<u8>>,
    anchor: Option<Vec<u8>>,
    size: (u32, u32),
    /// Media time the current still run began.
    since_s: Option<f64>,
}

/// The detector reads every `ROW_STEP`-th row: the changed share of a
/// silhouette tens of rows tall is the same on half its rows, at half the
/// cost (0.3 ms budget per 640x480 frame).
const ROW_STEP: usize = 2;

/// Every `row_step`-th row of `image`, packed into `out`.
fn sample_rows(image: &ImageGray8, row_step: usize, out: &mut Vec<u8>) {
    out.clear();
    let w = (image.width as usize).max(1);
    for row in image.data.chunks(w).step_by(row_step.max(1)) {
        out.extend_from_slice(row);
    }
}

/// Pixels set (high bit) in `a` or `b` but not both, and pixels set in `b`.
fn count_changes(a: &[u8], b: &[u8]) -> (u64, u64) {
    // Plain u32 sums over u8 lanes: the compiler vectorises this loop, and
    // 2^32 pixels is far beyond any frame.
    let (mut diff, mut area) = (0u32, 0u32);
    for (&x, &y) in a.iter().zip(b) {
        diff += u32::from((x ^ y) >> 7);
        area += u32::from(y >> 7);
    }
    (u64::from(diff), u64::from(area))
}

/// Pixels set in `a` or `b` but not both, and pixels set in `b`, over
/// every `row_step`-th row (images of the same size).
pub fn symmetric_difference(a: &ImageGray8, b: &ImageGray8, row_step: usize) -> (u64, u64) {
    let (mut sa, mut sb) = (Vec::new(), Vec::new());
    sample_rows(a, row_step, &mut sa);
    sample_rows(b, row_step, &mut sb);
    count_changes(&sa, &sb)
}

impl StillnessDetector {
    pub fn new(cfg: StillnessConfig) -> StillnessDetector {
        StillnessDetector {
            cfg,
            current: Vec::new(),
            previous: None,
            anchor: None,
            size: (0, 0),
            since_s: None,
        }
    }

    /// Forgets the history (after a seek or a camera change).
    pub fn reset(&mut self) {
        self.previous = None;
        self.anchor = None;
        self.since_s = None;
    }

    /// Seconds the subject has been still at the last fed frame.
    pub fn held_s(&self, time_s: f64) -> f64 {
        self.since_s.map_or(0.0, |t| (time_s - t).max(0.0))
    }

    /// One frame's silhouette (255 = person) at media time `time_s`: `Ok`
    /// once the subject has held still for `still_s`, else the reason.
    pub fn feed(&mut self, silhouette: &ImageGray8, time_s: f64) -> Result<(), Refusal> {
        let size = (silhouette.width, silhouette.height);
        if size != self.size {
            self.reset();
            self.size = size;
        }
        sample_rows(silhouette, ROW_STEP, &mut self.current);
        let current = &self.current;
        let step = self.previous.as_ref().map(|p| count_changes(p, current));
        let area = step.map_or_else(|| count_changes(current, current).1, |s| s.1);
        if area < MIN_AREA_PX {
            self.reset();
            return Err(Refusal::NoPerson);
        }
        let step_ok = step.is_some_and(|(d, a)| (d as f32) <= self.cfg.max_step_change * a as f32);
        let drift_ok = self.anchor.as_ref().is_some_and(|anchor| {
            let (d, a) = count_changes(anchor, current);
            (d as f32) <= self.cfg.max_drift_change * a as f32
        });
        if !(step_ok && drift_ok) {
            // A new run starts at this frame.
            let anchor = self.anchor.get_or_insert_with(Vec::new);
            anchor.clear();
            anchor.extend_from_slice(current);
            self.since_s = Some(time_s);
        }
        // The current rows become the previous ones; the old buffer is
        // reused for the next frame.
        let previous = self.previous.get_or_insert_with(Vec::new);
        std::mem::swap(previous, &mut self.current);
        let held = self.held_s(time_s);
        if held + 1e-9 >= self.cfg.still_s {
            Ok(())
        } else {
            Err(Refusal::NotStill {
                held_s: held as f32,
                needed_s: self.cfg.still_s as f32,
            })
        }
    }
}
