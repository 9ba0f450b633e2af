//! Views of the crate's owned images as OpenCV `Mat`s (no copies), kept
//! inside the segmentation stage.

use opencv::boxed_ref::{BoxedRef, BoxedRefMut};
use opencv::core::{Mat, Vec3b};

use super::SegmentError;
use crate::image::{ImageBgr8, ImageGray8};

/// Wraps an OpenCV error with the operation that failed.
pub(crate) fn cv_err(op: &'static str) -> impl FnOnce(opencv::Error) -> SegmentError {
    move |source| SegmentError::OpenCv { op, source }
}

/// A read-only `CV_8UC1` view of a mask.
pub(crate) fn gray_view(img: &ImageGray8) -> Result<BoxedRef<'_, Mat>, SegmentError> {
    Mat::new_rows_cols_with_data::<u8>(img.height as i32, img.width as i32, &img.data)
        .map_err(cv_err("wrap gray image"))
}

/// A writable `CV_8UC1` view of a mask; OpenCV writes into it in place as
/// long as the size and type match.
pub(crate) fn gray_view_mut(img: &mut ImageGray8) -> Result<BoxedRefMut<'_, Mat>, SegmentError> {
    Mat::new_rows_cols_with_data_mut::<u8>(img.height as i32, img.width as i32, &mut img.data)
        .map_err(cv_err("wrap gray image"))
}

/// A read-only `CV_8UC3` view of a BGR frame.
pub(crate) fn bgr_view(img: &ImageBgr8) -> Result<BoxedRef<'_, Mat>, SegmentError> {
    Mat::new_rows_cols_with_bytes::<Vec3b>(img.height as i32, img.width as i32, &img.data)
        .map_err(cv_err("wrap BGR image"))
}

/// A writable `CV_8UC3` view of a BGR frame.
pub(crate) fn bgr_view_mut(img: &mut ImageBgr8) -> Result<BoxedRefMut<'_, Mat>, SegmentError> {
    Mat::new_rows_cols_with_bytes_mut::<Vec3b>(img.height as i32, img.width as i32, &mut img.data)
        .map_err(cv_err("wrap BGR image"))
}

/// Drawing helpers for unit tests (filled shapes on masks).
#[cfg(test)]
pub(crate) mod test_draw {
    use opencv::core::{Point, Scalar, Size};
    use opencv::imgproc;

    use super::*;

    /// A filled disc of value 255.
    pub fn disc(m: &mut ImageGray8, cx: i32, cy: i32, r: i32) {
        let mut v = gray_view_mut(m).expect("view");
        imgproc::circle(
            &mut v,
            Point::new(cx, cy),
            r,
            Scalar::all(255.0),
            imgproc::FILLED,
            imgproc::LINE_8,
            0,
        )
        .expect("circle");
    }

    /// A filled ellipse of value 255; `angle_deg` turns the `a` axis from
    /// +x toward +y.
    pub fn ellipse(m: &mut ImageGray8, cx: i32, cy: i32, a: i32, b: i32, angle_deg: f64) {
        let mut v = gray_view_mut(m).expect("view");
        imgproc::ellipse(
            &mut v,
            Point::new(cx, cy),
            Size::new(a, b),
            angle_deg,
            0.0,
            360.0,
            Scalar::all(255.0),
            imgproc::FILLED,
            imgproc::LINE_8,
            0,
        )
        .expect("ellipse");
    }
}
