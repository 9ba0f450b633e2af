//! From the per-pixel foreground test to the person's silhouette: opening
//! (noise specks), closing (small gaps), the largest outer region, its
//! small holes filled, and its outer contour.

use glam::Vec2;
use opencv::core::{Mat, Point, Rect, Scalar, Size, Vec4i, Vector};
use opencv::imgproc;
use opencv::prelude::*;

use super::cv::{cv_err, gray_view, gray_view_mut};
use super::SegmentError;
use crate::image::ImageGray8;

/// Clean-up parameters (see [`super::SegmentConfig`] for the defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SilhouetteParams {
    /// Radius of the elliptic opening kernel, pixels (0 = no opening).
    pub open_radius_px: u32,
    /// Radius of the elliptic closing kernel, pixels (0 = no closing).
    pub close_radius_px: u32,
    /// Holes smaller than this fraction of the silhouette area are filled;
    /// bigger ones (an arm akimbo) are real background and stay.
    pub max_hole_fraction: f32,
    /// A largest region smaller than this many pixels is not a person.
    pub min_area_px: f64,
}

/// Reusable buffers and kernels for [`Silhouetter::extract`].
#[derive(Debug)]
pub struct Silhouetter {
    params: SilhouetteParams,
    open_kernel: Option<Mat>,
    close_kernel: Option<Mat>,
    opened: Mat,
    closed: Mat,
    contours: Vector<Vector<Point>>,
    hierarchy: Vector<Vec4i>,
}

fn kernel(radius: u32) -> Result<Option<Mat>, SegmentError> {
    if radius == 0 {
        return Ok(None);
    }
    let side = 2 * radius as i32 + 1;
    imgproc::get_structuring_element(
        imgproc::MORPH_ELLIPSE,
        Size::new(side, side),
        Point::new(-1, -1),
    )
    .map(Some)
    .map_err(cv_err("getStructuringElement"))
}

impl Silhouetter {
    /// Prepares kernels for `params`.
    pub fn new(params: SilhouetteParams) -> Result<Silhouetter, SegmentError> {
        Ok(Silhouetter {
            params,
            open_kernel: kernel(params.open_radius_px)?,
            close_kernel: kernel(params.close_radius_px)?,
            opened: Mat::default(),
            closed: Mat::default(),
            contours: Vector::new(),
            hierarchy: Vector::new(),
        })
    }

    /// Turns `foreground` (non-zero = foreground, 0 = background; pass only
    /// the pixels that count) into the silhouette in `silhouette` (255 =
    /// person) and its outer contour (pixel centres, in OpenCV's tracing
    /// order) in `contour`. Returns the silhouette's contour area, or `None`
    /// (and an empty silhouette) when no region is large enough.
    pub fn extract(
        &mut self,
        foreground: &ImageGray8,
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
    ) -> Result<Option<f64>, SegmentError> {
        let full = [0, 0, foreground.width, foreground.height];
        self.extract_in(foreground, full, silhouette, contour)
    }

    /// Like [`Silhouetter::extract`], looking only at the pixels of
    /// `foreground` inside `roi` (`[x0, y0, x1, y1)`, clipped): outside it
    /// is background, and the morphology treats the box's border as the
    /// image's. Only the box of `silhouette` is cleared: pass one that is
    /// zero outside it.
    pub fn extract_in(
        &mut self,
        foreground: &ImageGray8,
        roi: [u32; 4],
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
    ) -> Result<Option<f64>, SegmentError> {
        contour.clear();
        let Some(rect) = roi_rect(roi, foreground.width, foreground.height) else {
            return Ok(None);
        };
        let view = gray_view(foreground)?;
        let fg = Mat::roi(&view, rect).map_err(cv_err("roi"))?;
        let border = imgproc::morphology_default_border_value().map_err(cv_err("border"))?;
        let anchor = Point::new(-1, -1);
        // Isolated: pixels beyond the box are not read as the border.
        let border_type = opencv::core::BORDER_CONSTANT | opencv::core::BORDER_ISOLATED;
        let source: &Mat = match &self.open_kernel {
            Some(k) => {
                imgproc::morphology_ex(
                    &fg,
                    &mut self.opened,
                    imgproc::MORPH_OPEN,
                    k,
                    anchor,
                    1,
                    border_type,
                    border,
                )
                .map_err(cv_err("morphologyEx open"))?;
                &self.opened
            }
            None => {
                fg.copy_to(&mut self.opened).map_err(cv_err("copy"))?;
                &self.opened
            }
        };
        match &self.close_kernel {
            Some(k) => imgproc::morphology_ex(
                source,
                &mut self.closed,
                imgproc::MORPH_CLOSE,
                k,
                anchor,
                1,
                border_type,
                border,
            )
            .map_err(cv_err("morphologyEx close"))?,
            None => source.copy_to(&mut self.closed).map_err(cv_err("copy"))?,
        }
        self.trace(silhouette, contour, rect, Start::CopyClosed)
    }

    /// Like [`Silhouetter::extract`] without the morphology: the largest
    /// region of `mask`, its small holes filled, and its outer contour. For
    /// a mask already cleaned and then refined at its edges.
    pub fn outline(
        &mut self,
        mask: &ImageGray8,
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
    ) -> Result<Option<f64>, SegmentError> {
        self.outline_in(mask, [0, 0, mask.width, mask.height], silhouette, contour)
    }

    /// Like [`Silhouetter::outline`] over the pixels inside `roi` only
    /// (clearing only that box of `silhouette`, as
    /// [`Silhouetter::extract_in`]).
    pub fn outline_in(
        &mut self,
        mask: &ImageGray8,
        roi: [u32; 4],
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
    ) -> Result<Option<f64>, SegmentError> {
        contour.clear();
        let Some(rect) = roi_rect(roi, mask.width, mask.height) else {
            return Ok(None);
        };
        let view = gray_view(mask)?;
        Mat::roi(&view, rect)
            .map_err(cv_err("roi"))?
            .copy_to(&mut self.closed)
            .map_err(cv_err("copy"))?;
        self.trace(silhouette, contour, rect, Start::CopyClosed)
    }

    /// Like [`Silhouetter::outline_in`] with `silhouette` as its own mask:
    /// re-outlines a silhouette in place (saving a copy of the box).
    pub fn reoutline_in(
        &mut self,
        roi: [u32; 4],
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
    ) -> Result<Option<f64>, SegmentError> {
        contour.clear();
        let Some(rect) = roi_rect(roi, silhouette.width, silhouette.height) else {
            return Ok(None);
        };
        {
            let view = gray_view(silhouette)?;
            Mat::roi(&view, rect)
                .map_err(cv_err("roi"))?
                .copy_to(&mut self.closed)
                .map_err(cv_err("copy"))?;
        }
        self.trace(silhouette, contour, rect, Start::InPlace)
    }

    /// The largest region of `self.closed` into `silhouette` and `contour`.
    /// `rect` is `self.closed`'s place in the image; `start` says whether
    /// `silhouette` already holds `self.closed` there.
    ///
    /// Rather than clearing the box and filling the outer contour (the
    /// costliest draw of the stage), the mask itself is kept and only what
    /// differs from it is drawn: the other regions erased, then the small
    /// holes filled. A region's fill covers exactly its pixels and holes,
    /// so the result is the same.
    fn trace(
        &mut self,
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
        rect: Rect,
        start: Start,
    ) -> Result<Option<f64>, SegmentError> {
        imgproc::find_contours_with_hierarchy(
            &self.closed,
            &mut self.contours,
            &mut self.hierarchy,
            imgproc::RETR_CCOMP,
            imgproc::CHAIN_APPROX_NONE,
            Point::new(rect.x, rect.y),
        )
        .map_err(cv_err("findContours"))?;
        let best = match self.largest_outer()? {
            Some((best, area)) if area >= self.params.min_area_px => Some((best, area)),
            _ => None,
        };
        let Some((best, area)) = best else {
            clear_box(silhouette, rect);
            return Ok(None);
        };
        if start == Start::CopyClosed {
            copy_box(&self.closed, silhouette, rect)?;
        }
        let mut out = gray_view_mut(silhouette)?;
        let draw = |img: &mut _, idx: usize, color: Scalar| {
            imgproc::draw_contours(
                img,
                &self.contours,
                idx as i32,
                color,
                imgproc::FILLED,
                imgproc::LINE_8,
                &opencv::core::no_array(),
                0,
                Point::new(0, 0),
            )
            .map_err(cv_err("drawContours"))
        };
        // Every other region goes, islands in the holes included; those in
        // small holes come back with the hole's fill below.
        for (i, h) in self.hierarchy.iter().enumerate() {
            if h[3] < 0 && i != best {
                draw(&mut out, i, Scalar::all(0.0))?;
            }
        }
        // Small holes are filled; big ones (an arm akimbo) stay as they are
        // in the mask, background within a rim of person pixels.
        let max_hole = self.params.max_hole_fraction as f64 * area;
        for (i, h) in self.hierarchy.iter().enumerate() {
            if h[3] != best as i32 {
                continue;
            }
            let hole = self.contours.get(i).map_err(cv_err("contour"))?;
            let hole_area = imgproc::contour_area(&hole, false).map_err(cv_err("contourArea"))?;
            if hole_area <= max_hole {
                draw(&mut out, i, Scalar::all(255.0))?;
            }
        }
        let outer = self.contours.get(best).map_err(cv_err("contour"))?;
        contour.extend(
            outer
                .iter()
                .map(|p| Vec2::new(p.x as f32 + 0.5, p.y as f32 + 0.5)),
        );
        Ok(Some(area))
    }

    /// Index and area of the largest top-level contour.
    fn largest_outer(&self) -> Result<Option<(usize, f64)>, SegmentError> {
        let mut best: Option<(usize, f64)> = None;
        for (i, h) in self.hierarchy.iter().enumerate() {
            if h[3] >= 0 {
                continue;
            }
            let c = self.contours.get(i).map_err(cv_err("contour"))?;
            let area = imgproc::contour_area(&c, false).map_err(cv_err("contourArea"))?;
            if best.is_none_or(|(_, a)| area > a) {
                best = Some((i, area));
            }
        }
        Ok(best)
    }
}

/// Whether [`Silhouetter::trace`]'s silhouette box holds the mask already.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Start {
    /// The mask is in `closed` only: copy it into the box.
    CopyClosed,
    /// The box of the silhouette is the mask (re-outlining in place).
    InPlace,
}

/// Copies `src` (a `CV_8UC1` Mat of `rect`'s size) into `rect` of `img`.
fn copy_box(src: &Mat, img: &mut ImageGray8, rect: Rect) -> Result<(), SegmentError> {
    let bytes = src.data_bytes().map_err(cv_err("closed bytes"))?;
    let (w, bw) = (img.width as usize, rect.width as usize);
    let (x0, y0) = (rect.x as usize, rect.y as usize);
    for (k, row) in bytes.chunks_exact(bw).enumerate() {
        let start = (y0 + k) * w + x0;
        img.data[start..start + bw].copy_from_slice(row);
    }
    Ok(())
}

/// Zeroes the pixels of `img` inside `rect` (within the image).
fn clear_box(img: &mut ImageGray8, rect: Rect) {
    let w = img.width as usize;
    let (x0, x1) = (rect.x as usize, (rect.x + rect.width) as usize);
    for y in rect.y as usize..(rect.y + rect.height) as usize {
        img.data[y * w + x0..y * w + x1].fill(0);
    }
}

/// `roi` clipped to the image as an OpenCV rectangle, `None` when empty.
fn roi_rect(roi: [u32; 4], width: u32, height: u32) -> Option<Rect> {
    let [x0, y0, x1, y1] = super::background::clip_roi(roi, width, height);
    (x0 < x1 && y0 < y1)
        .then(|| Rect::new(x0 as i32, y0 as i32, (x1 - x0) as i32, (y1 - y0) as i32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::cv::test_draw;

    const P: SilhouetteParams = SilhouetteParams {
        open_radius_px: 1,
        close_radius_px: 2,
        max_hole_fraction: 0.05,
        min_area_px: 50.0,
    };

    fn count(m: &ImageGray8) -> usize {
        m.data.iter().filter(|&&v| v != 0).count()
    }

    #[test]
    fn keeps_largest_region_fills_small_holes_keeps_big_ones() {
        let mut fg = ImageGray8::new(120, 100);
        test_draw::disc(&mut fg, 50, 50, 30);
        // A speck far away and a smaller second region.
        fg.set(110, 5, 255);
        test_draw::disc(&mut fg, 105, 85, 6);
        // A small hole (filled) and a big hole (kept).
        for y in 40..43 {
            for x in 40..43 {
                fg.set(x, y, 0);
            }
        }
        let mut s = Silhouetter::new(P).expect("kernels");
        let mut sil = ImageGray8::new(120, 100);
        let mut contour = Vec::new();
        let area = s.extract(&fg, &mut sil, &mut contour).expect("extract");
        assert!(area.is_some());
        assert_eq!(sil.get(41, 41), 255, "small hole filled");
        assert_eq!(sil.get(105, 85), 0, "second region dropped");
        assert_eq!(sil.get(110, 5), 0, "speck dropped");
        let disc_px = count(&sil);
        assert!((disc_px as f32 - std::f32::consts::PI * 900.0).abs() < 150.0);
        // Contour points lie on the disc rim.
        assert!(contour.len() > 100);
        for q in &contour {
            let r = q.distance(Vec2::new(50.5, 50.5));
            assert!((r - 30.0).abs() < 1.5, "rim point at radius {r}");
        }

        let mut fg2 = ImageGray8::new(120, 100);
        test_draw::disc(&mut fg2, 50, 50, 30);
        let mut hole = ImageGray8::new(120, 100);
        test_draw::disc(&mut hole, 50, 50, 12);
        for (v, h) in fg2.data.iter_mut().zip(&hole.data) {
            if *h != 0 {
                *v = 0;
            }
        }
        s.extract(&fg2, &mut sil, &mut contour).expect("extract");
        assert_eq!(sil.get(50, 50), 0, "big hole kept");
        assert_eq!(sil.get(50, 25), 255, "ring kept");
    }

    #[test]
    fn nothing_big_enough_is_no_person() {
        let mut fg = ImageGray8::new(40, 40);
        test_draw::disc(&mut fg, 20, 20, 3);
        let mut s = Silhouetter::new(P).expect("kernels");
        let mut sil = ImageGray8::new(40, 40);
        let mut contour = Vec::new();
        assert_eq!(s.extract(&fg, &mut sil, &mut contour).expect("ok"), None);
        assert_eq!(count(&sil), 0);
        assert!(contour.is_empty());
    }
}
