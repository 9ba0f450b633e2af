//! The segmentation stage (seed steps 2a–2c): background subtraction with a
//! shadow test, the person's silhouette, its centroid and principal axis,
//! skin regions tracked as face and hands, colour classes of the subject's
//! clothes, and the contour maxima of L(s).
//!
//! OpenCV types stay inside this module; the stage talks in
//! [`crate::image`] types.

pub mod background;
pub mod classes;
pub mod contour;
pub(crate) mod cv;
pub mod moments;
pub mod silhouette;
pub mod skin;

/// Errors of the segmentation stage.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    /// An OpenCV call failed.
    #[error("segmentation: OpenCV {op} failed: {source}")]
    OpenCv {
        op: &'static str,
        source: opencv::Error,
    },
    /// A frame or buffer of another size than the first frame.
    #[error("segmentation: frame is {}x{}, expected {}x{} like the first frame", got.0, got.1, expected.0, expected.1)]
    FrameSize {
        expected: (u32, u32),
        got: (u32, u32),
    },
    /// A frame was processed before any background frame was learnt.
    #[error("segmentation: no background frame learnt before the first processed frame (the frames before the initial frame must show the background only)")]
    NoBackground,
}
