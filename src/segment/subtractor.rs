//! OpenCV's background subtractors as alternatives to the shadow-aware
//! model ([`super::BackgroundMethod::Mog2`] and
//! [`super::BackgroundMethod::Knn`]): MOG2 (Zivkovic 2004, a per-pixel
//! Gaussian mixture) and KNN (Zivkovic and van der Heijden 2006, per-pixel
//! nearest background samples), both with their own shadow test. Learnt on
//! the same background-only frames; frozen afterwards, like the
//! shadow-aware model, so that a person holding still never fades into the
//! background.

use opencv::core::{Mat, Ptr};
use opencv::prelude::*;
use opencv::video::{self, BackgroundSubtractorKNN, BackgroundSubtractorMOG2};

use super::background::code;
use super::cv::{bgr_view, cv_err};
use super::SegmentError;
use crate::image::{ImageBgr8, ImageGray8};

/// OpenCV's defaults (`createBackgroundSubtractorMOG2()` and
/// `createBackgroundSubtractorKNN()`): history in frames, MOG2's squared
/// Mahalanobis threshold and KNN's squared distance threshold.
const HISTORY_FRAMES: i32 = 500;
const MOG2_VAR_THRESHOLD: f64 = 16.0;
const KNN_DIST2_THRESHOLD: f64 = 400.0;
/// Learning rate while learning: negative lets OpenCV pick 1/(frames
/// seen), a plain mean over the background frames (a rate of 1 leaves
/// KNN's sample sets unusable: every pixel foreground).
const LEARN_AUTOMATIC: f64 = -1.0;
/// Learning rate afterwards: none for MOG2. KNN calls every pixel
/// foreground at a rate of exactly 0 (measured; its sample-update intervals
/// come from `log(1 - rate)`), so it gets a rate that renews a sample set
/// about once in a minute of video at 30 fps.
fn frozen_rate(kind: SubtractorKind) -> f64 {
    match kind {
        SubtractorKind::Mog2 => 0.0,
        SubtractorKind::Knn => KNN_FROZEN_RATE,
    }
}
const KNN_FROZEN_RATE: f64 = 1e-3;
/// The value OpenCV's subtractors give shadow pixels (`shadowValue`).
const CV_SHADOW_VALUE: u8 = 127;
/// OpenCV's foreground value.
const CV_FOREGROUND_VALUE: u8 = 255;

/// Which OpenCV subtractor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubtractorKind {
    Mog2,
    Knn,
}

enum Inner {
    Mog2(Ptr<BackgroundSubtractorMOG2>),
    Knn(Ptr<BackgroundSubtractorKNN>),
}

/// One OpenCV background subtractor and its output buffer.
pub struct CvSubtractor {
    kind: SubtractorKind,
    inner: Inner,
    mask: Mat,
    frames: u32,
}

impl std::fmt::Debug for CvSubtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CvSubtractor({:?}, {} frames)", self.kind, self.frames)
    }
}

impl CvSubtractor {
    /// A fresh subtractor with shadow detection on.
    pub fn new(kind: SubtractorKind) -> Result<CvSubtractor, SegmentError> {
        let inner = match kind {
            SubtractorKind::Mog2 => Inner::Mog2(
                video::create_background_subtractor_mog2(HISTORY_FRAMES, MOG2_VAR_THRESHOLD, true)
                    .map_err(cv_err("createBackgroundSubtractorMOG2"))?,
            ),
            SubtractorKind::Knn => Inner::Knn(
                video::create_background_subtractor_knn(HISTORY_FRAMES, KNN_DIST2_THRESHOLD, true)
                    .map_err(cv_err("createBackgroundSubtractorKNN"))?,
            ),
        };
        Ok(CvSubtractor {
            kind,
            inner,
            mask: Mat::default(),
            frames: 0,
        })
    }

    fn apply(&mut self, frame: &ImageBgr8, rate: f64) -> Result<(), SegmentError> {
        let view = bgr_view(frame)?;
        match &mut self.inner {
            Inner::Mog2(s) => BackgroundSubtractorTrait::apply(s, &view, &mut self.mask, rate),
            Inner::Knn(s) => BackgroundSubtractorTrait::apply(s, &view, &mut self.mask, rate),
        }
        .map_err(cv_err("BackgroundSubtractor::apply"))
    }

    /// Learns one background-only frame.
    pub fn learn(&mut self, frame: &ImageBgr8) -> Result<(), SegmentError> {
        self.apply(frame, LEARN_AUTOMATIC)?;
        self.frames += 1;
        Ok(())
    }

    /// Classifies every pixel of `frame` into `out` as
    /// [`code::FOREGROUND`], [`code::SHADOW`] or [`code::BACKGROUND`],
    /// without learning.
    pub fn classify(
        &mut self,
        frame: &ImageBgr8,
        out: &mut ImageGray8,
    ) -> Result<(), SegmentError> {
        if self.frames == 0 {
            return Err(SegmentError::NoBackground);
        }
        self.apply(frame, frozen_rate(self.kind))?;
        let mask = self.mask.data_bytes().map_err(cv_err("mask bytes"))?;
        if mask.len() != out.data.len() {
            return Err(SegmentError::FrameSize {
                expected: (out.width, out.height),
                got: (frame.width, frame.height),
            });
        }
        for (o, &m) in out.data.iter_mut().zip(mask) {
            *o = match m {
                CV_FOREGROUND_VALUE => code::FOREGROUND,
                CV_SHADOW_VALUE => code::SHADOW,
                _ => code::BACKGROUND,
            };
        }
        Ok(())
    }
}
