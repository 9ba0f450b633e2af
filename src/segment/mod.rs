//! The segmentation stage (seed steps 2a–2c): background subtraction with a
//! shadow test, the person's silhouette, its centroid and principal axis,
//! skin regions tracked as face and hands, colour classes of the subject's
//! clothes, and the contour maxima of L(s).
//!
//! OpenCV types stay inside this module; the stage talks in
//! [`crate::image`] types.

pub mod contour;
pub(crate) mod cv;
pub mod moments;

/// Errors of the segmentation stage.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    /// An OpenCV call failed.
    #[error("segmentation: OpenCV {op} failed: {source}")]
    OpenCv {
        op: &'static str,
        source: opencv::Error,
    },
}
