//! Realtime pacing: frame i is due at the first frame's wall time plus
//! i / fps, so a file behaves like a camera running at its own rate.

use std::time::{Duration, Instant};

/// How a replayed file is fed to the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Pacing {
    /// At the file's frame rate, like a camera; pair with a `DropOldest`
    /// edge so that a lagging pipeline drops instead of drifting.
    Realtime,
    /// As fast as the pipeline takes frames; pair with a `Block` edge so
    /// that nothing is lost (file conversion, tests).
    #[default]
    Fast,
}

/// The wall-clock schedule of a realtime replay.
#[derive(Debug, Clone)]
pub(crate) struct Pacer {
    frame_period: Duration,
    start: Option<Instant>,
}

impl Pacer {
    pub(crate) fn new(fps: f64) -> Pacer {
        Pacer {
            frame_period: Duration::from_secs_f64(1.0 / fps),
            start: None,
        }
    }

    /// When frame `index` is due; the first call fixes the schedule's
    /// start at `now`.
    pub(crate) fn due(&mut self, index: u64, now: Instant) -> Instant {
        let start = *self.start.get_or_insert(now);
        // Multiplying (not accumulating) keeps rounding from drifting.
        start + self.frame_period.mul_f64(index as f64)
    }

    /// Sleeps until frame `index` is due. A late frame is not waited for:
    /// the schedule does not shift, so later frames catch up.
    pub(crate) fn wait_for(&mut self, index: u64) {
        let now = Instant::now();
        let due = self.due(index, now);
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_is_anchored_at_the_first_frame() {
        let mut pacer = Pacer::new(25.0);
        let t0 = Instant::now();
        assert_eq!(pacer.due(0, t0), t0);
        // Later "now"s do not move the anchor.
        let later = t0 + Duration::from_secs(3);
        assert_eq!(pacer.due(50, later), t0 + Duration::from_secs(2));
        assert_eq!(pacer.due(1, later), t0 + Duration::from_millis(40));
    }
}
