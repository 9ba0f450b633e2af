//! What the segmentation keeps of one frame for the next: the previous
//! silhouette, whose dilation lets weak foreground count as the person
//! only near where the person was (hysteresis), and whose box bounds
//! where the next frame looks.

use glam::Vec2;

use super::{background, cv, SegmentError};
use crate::image::ImageGray8;

/// The previous frame's silhouette and its dilation, for hysteresis.
#[derive(Debug, Default)]
pub(super) struct PreviousSilhouette {
    /// A copy of the silhouette (the message owns its own), zero outside
    /// `bbox`; kept between frames so that only the boxes are rewritten.
    mask: opencv::core::Mat,
    /// Whether `mask` holds the previous frame's silhouette.
    pub(super) stored: bool,
    /// `[x0, y0, x1, y1)` of the stored silhouette.
    pub(super) bbox: [u32; 4],
    near: opencv::core::Mat,
    /// The box of `near` written last (the rest of it is zero).
    near_written: Option<opencv::core::Rect>,
    empty: Vec<u8>,
}

impl PreviousSilhouette {
    pub(super) fn store(&mut self, silhouette: &ImageGray8, bbox: [u32; 4]) {
        self.stored = self.copy_box(silhouette, bbox).is_ok();
    }

    /// Copies `silhouette`'s pixels in `bbox` into `mask`, and zeros the
    /// box stored before: one copy of both boxes' union from the
    /// silhouette, whose pixels outside `bbox` are zero (rather than a fill
    /// then a copy).
    fn copy_box(&mut self, silhouette: &ImageGray8, bbox: [u32; 4]) -> Result<(), SegmentError> {
        use opencv::core::Scalar;
        use opencv::prelude::*;
        let (w, h) = (silhouette.width, silhouette.height);
        let same_size = self.mask.cols() == w as i32 && self.mask.rows() == h as i32;
        if !same_size {
            self.mask = Mat::new_rows_cols_with_default(
                h as i32,
                w as i32,
                opencv::core::CV_8UC1,
                Scalar::all(0.0),
            )
            .map_err(cv::cv_err("Mat::new"))?;
            self.bbox = [0, 0, 0, 0];
        }
        let wu = w as usize;
        let data = self.mask.data_bytes_mut().map_err(cv::cv_err("bytes"))?;
        let old = background::clip_roi(self.bbox, w, h);
        let new = background::clip_roi(bbox, w, h);
        self.bbox = bbox;
        for y in old[1].min(new[1])..old[3].max(new[3]) {
            if let Some((x0, x1)) = row_span_of_boxes(y, [old, new]) {
                let span = y * wu + x0..y * wu + x1;
                data[span.clone()].copy_from_slice(&silhouette.data[span]);
            }
        }
        Ok(())
    }

    pub(super) fn clear(&mut self) {
        self.stored = false;
    }

    /// The previous silhouette grown by `reach_px`, and the `discs`
    /// (centre, radius) grown likewise; `len` zeros without a silhouette.
    pub(super) fn reach(
        &mut self,
        reach_px: f32,
        discs: &[Option<(Vec2, f32)>],
        len: usize,
    ) -> Result<&[u8], SegmentError> {
        use opencv::core::{Point, Rect, Scalar, Size};
        use opencv::prelude::*;
        let mask = &self.mask;
        if !self.stored || mask.total() != len {
            self.empty.resize(len, 0);
            return Ok(&self.empty);
        }
        let reach = reach_px.round().max(0.0) as u32;
        let (w, h) = (mask.cols().max(0) as u32, mask.rows().max(0) as u32);
        let [x0, y0, x1, y1] = self.bbox;
        let (rx0, ry0) = (x0.saturating_sub(reach + 1), y0.saturating_sub(reach + 1));
        let (rx1, ry1) = ((x1 + reach + 1).min(w), (y1 + reach + 1).min(h));
        if self.near.rows() != mask.rows() || self.near.cols() != mask.cols() {
            self.near = Mat::new_rows_cols_with_default(
                mask.rows(),
                mask.cols(),
                opencv::core::CV_8UC1,
                Scalar::all(0.0),
            )
            .map_err(cv::cv_err("Mat::new"))?;
            self.near_written = None;
        } else if let Some(rect) = self.near_written.take() {
            // Only the last written box can be non-zero.
            Mat::roi_mut(&mut self.near, rect)
                .map_err(cv::cv_err("roi"))?
                .set_to(&Scalar::all(0.0), &opencv::core::no_array())
                .map_err(cv::cv_err("setTo"))?;
        }
        if rx0 < rx1 && ry0 < ry1 {
            let rect = Rect::new(
                rx0 as i32,
                ry0 as i32,
                (rx1 - rx0) as i32,
                (ry1 - ry0) as i32,
            );
            let side = 2 * reach as i32 + 1;
            // A square kernel: separable, so its cost does not grow with
            // reach; and only over the silhouette's box grown by the reach.
            let kernel = opencv::imgproc::get_structuring_element(
                opencv::imgproc::MORPH_RECT,
                Size::new(side, side),
                Point::new(-1, -1),
            )
            .map_err(cv::cv_err("getStructuringElement"))?;
            let src = Mat::roi(mask, rect).map_err(cv::cv_err("roi"))?;
            let mut dst = Mat::roi_mut(&mut self.near, rect).map_err(cv::cv_err("roi"))?;
            opencv::imgproc::dilate(
                &src,
                &mut dst,
                &kernel,
                Point::new(-1, -1),
                1,
                opencv::core::BORDER_CONSTANT,
                opencv::imgproc::morphology_default_border_value().map_err(cv::cv_err("border"))?,
            )
            .map_err(cv::cv_err("dilate"))?;
            self.near_written = Some(rect);
        }
        for &(centre, radius) in discs.iter().flatten() {
            let r = (radius + reach as f32).round() as i32;
            let c = Point::new(centre.x.round() as i32, centre.y.round() as i32);
            let disc = Rect::new(c.x - r, c.y - r, 2 * r + 1, 2 * r + 1)
                & Rect::new(0, 0, w as i32, h as i32);
            if disc.width <= 0 || disc.height <= 0 {
                continue;
            }
            opencv::imgproc::circle(
                &mut self.near,
                c,
                r,
                Scalar::all(255.0),
                opencv::imgproc::FILLED,
                opencv::imgproc::LINE_8,
                0,
            )
            .map_err(cv::cv_err("circle"))?;
            // The next frame clears what was written.
            self.near_written = Some(match self.near_written {
                Some(written) => written | disc,
                None => disc,
            });
        }
        self.near.data_bytes().map_err(cv::cv_err("bytes"))
    }
}

/// The columns `[x0, x1)` of row `y` inside either of two boxes (`[x0, y0,
/// x1, y1)`), spanning the gap between them; `None` outside both.
fn row_span_of_boxes(y: usize, boxes: [[usize; 4]; 2]) -> Option<(usize, usize)> {
    boxes
        .iter()
        .filter(|r| r[0] < r[2] && r[1] <= y && y < r[3])
        .map(|r| (r[0], r[2]))
        .reduce(|p, q| (p.0.min(q.0), p.1.max(q.1)))
}
