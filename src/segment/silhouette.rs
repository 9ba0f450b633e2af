//! From the per-pixel foreground test to the person's silhouette: opening
//! (noise specks), closing (small gaps), the largest outer region, its
//! small holes filled, and its outer contour.
//!
//! The opening and closing work on the box packed 64 pixels to a word
//! (`bits`): OpenCV's filter for elliptic kernels cost about a tenth of
//! the stage, the packed one about a third of that (the stage 1.32 → 1.24
//! ms per frame, best of 10 runs); OpenCV still finds the contours.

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

/// A region of the cleaned foreground other than the largest (which is
/// the silhouette): what [`Silhouetter::extract_in`] erased.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OtherRegion {
    /// Its contour's area, pixels.
    pub area_px: f64,
    /// `[x0, y0, x1, y1)` of its pixels.
    pub bbox_in_image: [u32; 4],
}

/// Only regions of at least this share of the largest region's area are
/// kept in [`Silhouetter::other_regions`]: a second person 1.5 times as
/// far from the camera as the subject covers 1 / 1.5^2 = 0.44 of the
/// subject's area; the largest other region in single-subject renders of
/// the tuning set (a shadow's remnant, hair, a hand cut off at the wrist)
/// was far smaller (see `tests/it/MEASUREMENTS.md`, "Other foreground
/// regions"), and the cut keeps the list to a region or two per frame.
pub const OTHER_REGION_MIN_OF_LARGEST: f64 = 0.1;

/// Reusable buffers and kernels for [`Silhouetter::extract`].
#[derive(Debug)]
pub struct Silhouetter {
    params: SilhouetteParams,
    /// The last [`Silhouetter::extract_in`]'s other regions, largest first.
    others: Vec<OtherRegion>,
    /// The top-level contours' indices and areas (the last trace's).
    outer_areas: Vec<(usize, f64)>,
    open_kernel: Option<Mat>,
    close_kernel: Option<Mat>,
    /// The same as row spans, when both fit [`bits::morph`].
    bit_kernels: Option<[Option<bits::Kernel>; 2]>,
    /// The mask being outlined, the box's pixels row by row.
    closed: Vec<u8>,
    planes: [bits::Plane; 2],
    scratch: bits::Scratch,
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

/// The opening and closing kernels as spans for [`bits::morph`], or
/// `None` when one reaches a word (64 pixels) or more from its centre.
fn bit_kernels(
    open: &Option<Mat>,
    close: &Option<Mat>,
) -> Result<Option<[Option<bits::Kernel>; 2]>, SegmentError> {
    let spans = |k: &Option<Mat>| k.as_ref().map(bits::Kernel::from_mat).transpose();
    let kernels = [spans(open)?, spans(close)?];
    let fit = kernels.iter().flatten().all(bits::Kernel::fits_words);
    Ok(fit.then_some(kernels))
}

impl Silhouetter {
    /// Prepares kernels for `params`.
    pub fn new(params: SilhouetteParams) -> Result<Silhouetter, SegmentError> {
        let open_kernel = kernel(params.open_radius_px)?;
        let close_kernel = kernel(params.close_radius_px)?;
        let bit_kernels = bit_kernels(&open_kernel, &close_kernel)?;
        Ok(Silhouetter {
            params,
            others: Vec::new(),
            outer_areas: Vec::new(),
            open_kernel,
            close_kernel,
            bit_kernels,
            closed: Vec::new(),
            planes: Default::default(),
            scratch: bits::Scratch::default(),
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
    /// zero outside it. The regions it erases, down to
    /// [`OTHER_REGION_MIN_OF_LARGEST`] of the largest, are kept for
    /// [`Silhouetter::other_regions`].
    pub fn extract_in(
        &mut self,
        foreground: &ImageGray8,
        roi: [u32; 4],
        silhouette: &mut ImageGray8,
        contour: &mut Vec<Vec2>,
    ) -> Result<Option<f64>, SegmentError> {
        contour.clear();
        self.others.clear();
        let Some(rect) = roi_rect(roi, foreground.width, foreground.height) else {
            return Ok(None);
        };
        let found = match &self.bit_kernels {
            None => {
                let closed =
                    open_close_cv(foreground, rect, [&self.open_kernel, &self.close_kernel])?;
                copy_out_mat(&closed, &mut self.closed)?;
                self.trace(silhouette, contour, rect, Start::CopyClosed)?
            }
            Some([open, close]) => {
                open_close_bits(
                    foreground,
                    rect,
                    [open, close],
                    &mut self.planes,
                    &mut self.scratch,
                );
                // Straight into the silhouette's box, outlined there.
                self.planes[0].unpack_into(silhouette, [rect.x as usize, rect.y as usize]);
                self.trace(silhouette, contour, rect, Start::InPlace)?
            }
        };
        if let Some(area) = found {
            self.keep_other_regions(area)?;
        }
        Ok(found)
    }

    /// The regions of the cleaned foreground that the last
    /// [`Silhouetter::extract_in`] (or [`Silhouetter::extract`]) erased
    /// beside the silhouette, of at least [`OTHER_REGION_MIN_OF_LARGEST`]
    /// of its area, largest first (none when no silhouette was found).
    pub fn other_regions(&self) -> &[OtherRegion] {
        &self.others
    }

    /// Fills `others` from the last trace's top-level contours other than
    /// the largest (of `largest_area_px`).
    fn keep_other_regions(&mut self, largest_area_px: f64) -> Result<(), SegmentError> {
        let min_area = OTHER_REGION_MIN_OF_LARGEST * largest_area_px;
        let mut largest_seen = false;
        for &(i, area_px) in &self.outer_areas {
            if area_px < min_area {
                continue;
            }
            // The silhouette is the first region of the largest area.
            if area_px == largest_area_px && !largest_seen {
                largest_seen = true;
                continue;
            }
            let c = self.contours.get(i).map_err(cv_err("contour"))?;
            let r = imgproc::bounding_rect(&c).map_err(cv_err("boundingRect"))?;
            let bbox_in_image = [r.x, r.y, r.x + r.width, r.y + r.height].map(|v| v.max(0) as u32);
            self.others.push(OtherRegion {
                area_px,
                bbox_in_image,
            });
        }
        self.others.sort_by(|a, b| b.area_px.total_cmp(&a.area_px));
        Ok(())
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
        copy_out(mask, rect, &mut self.closed);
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
        self.trace(silhouette, contour, rect, Start::InPlace)
    }

    /// The largest region of the mask into `silhouette` and `contour`:
    /// the mask is `self.closed` (placed at `rect`) or, by `start`, the
    /// silhouette's `rect` itself.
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
        let offset = Point::new(rect.x, rect.y);
        // findContours copies its input (with a border, isolated from the
        // pixels around a box): a box of the silhouette is read as is.
        match start {
            Start::CopyClosed => {
                let closed =
                    Mat::new_rows_cols_with_data::<u8>(rect.height, rect.width, &self.closed)
                        .map_err(cv_err("wrap closed mask"))?;
                find_contours(&closed, &mut self.contours, &mut self.hierarchy, offset)?;
            }
            Start::InPlace => {
                let view = gray_view(silhouette)?;
                let mask = Mat::roi(&view, rect).map_err(cv_err("roi"))?;
                find_contours(&mask, &mut self.contours, &mut self.hierarchy, offset)?;
            }
        }
        let best = match self.largest_outer()? {
            Some((best, area)) if area >= self.params.min_area_px => Some((best, area)),
            _ => None,
        };
        let Some((best, area)) = best else {
            clear_box(silhouette, rect);
            return Ok(None);
        };
        if start == Start::CopyClosed {
            copy_box(&self.closed, silhouette, rect);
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

    /// Index and area of the largest top-level contour; every top-level
    /// contour's into `outer_areas`.
    fn largest_outer(&mut self) -> Result<Option<(usize, f64)>, SegmentError> {
        let mut best: Option<(usize, f64)> = None;
        self.outer_areas.clear();
        for (i, h) in self.hierarchy.iter().enumerate() {
            if h[3] >= 0 {
                continue;
            }
            let c = self.contours.get(i).map_err(cv_err("contour"))?;
            let area = imgproc::contour_area(&c, false).map_err(cv_err("contourArea"))?;
            self.outer_areas.push((i, area));
            if best.is_none_or(|(_, a)| area > a) {
                best = Some((i, area));
            }
        }
        Ok(best)
    }
}

/// The outer and hole contours of the mask `m` (its pixels offset by
/// `offset` in the image), two levels (`RETR_CCOMP`), every pixel.
fn find_contours(
    m: &impl opencv::core::ToInputArray,
    contours: &mut Vector<Vector<Point>>,
    hierarchy: &mut Vector<Vec4i>,
    offset: Point,
) -> Result<(), SegmentError> {
    imgproc::find_contours_with_hierarchy(
        m,
        contours,
        hierarchy,
        imgproc::RETR_CCOMP,
        imgproc::CHAIN_APPROX_NONE,
        offset,
    )
    .map_err(cv_err("findContours"))
}

/// Whether [`Silhouetter::trace`]'s silhouette box holds the mask already.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Start {
    /// The mask is in `closed` only: copy it into the box.
    CopyClosed,
    /// The box of the silhouette is the mask (re-outlining in place).
    InPlace,
}

/// Copies `src` (`rect`'s pixels row by row) into `rect` of `img`.
fn copy_box(src: &[u8], img: &mut ImageGray8, rect: Rect) {
    let (w, bw) = (img.width as usize, rect.width as usize);
    let (x0, y0) = (rect.x as usize, rect.y as usize);
    for (k, row) in src.chunks_exact(bw).enumerate() {
        let start = (y0 + k) * w + x0;
        img.data[start..start + bw].copy_from_slice(row);
    }
}

/// Copies the pixels of `img` inside `rect` (within the image) into `out`,
/// row by row.
fn copy_out(img: &ImageGray8, rect: Rect, out: &mut Vec<u8>) {
    let w = img.width as usize;
    let (x0, x1) = (rect.x as usize, (rect.x + rect.width) as usize);
    out.clear();
    for y in rect.y as usize..(rect.y + rect.height) as usize {
        out.extend_from_slice(&img.data[y * w + x0..y * w + x1]);
    }
}

/// The opening then closing of `foreground`'s pixels in `rect` by
/// `kernels` (none: no operation), the box isolated, into `planes[0]`.
fn open_close_bits(
    foreground: &ImageGray8,
    rect: Rect,
    [open, close]: [&Option<bits::Kernel>; 2],
    [a, b]: &mut [bits::Plane; 2],
    scratch: &mut bits::Scratch,
) {
    let (x0, y0) = (rect.x as usize, rect.y as usize);
    let (w, h) = (rect.width as usize, rect.height as usize);
    let stride = foreground.width as usize;
    a.pack(&foreground.data[y0 * stride + x0..], stride, w, h);
    // Opening: erode then dilate; closing: dilate then erode.
    if let Some(k) = open {
        bits::morph(a, k, true, scratch, b);
        bits::morph(b, k, false, scratch, a);
    }
    if let Some(k) = close {
        bits::morph(a, k, false, scratch, b);
        bits::morph(b, k, true, scratch, a);
    }
}

/// OpenCV's opening then closing of `foreground`'s pixels in `rect` by
/// `kernels` (none: no operation), the box isolated: what
/// [`bits::morph`] computes, for kernels too wide for it (and as its
/// reference in the tests).
fn open_close_cv(
    foreground: &ImageGray8,
    rect: Rect,
    kernels: [&Option<Mat>; 2],
) -> Result<Mat, SegmentError> {
    let view = super::cv::gray_view(foreground)?;
    let mut cur = Mat::default();
    Mat::roi(&view, rect)
        .map_err(cv_err("roi"))?
        .copy_to(&mut cur)
        .map_err(cv_err("copy"))?;
    let border = imgproc::morphology_default_border_value().map_err(cv_err("border"))?;
    let border_type = opencv::core::BORDER_CONSTANT | opencv::core::BORDER_ISOLATED;
    for (kernel, op) in kernels
        .into_iter()
        .zip([imgproc::MORPH_OPEN, imgproc::MORPH_CLOSE])
    {
        let Some(k) = kernel else {
            continue;
        };
        let mut next = Mat::default();
        imgproc::morphology_ex(
            &cur,
            &mut next,
            op,
            k,
            Point::new(-1, -1),
            1,
            border_type,
            border,
        )
        .map_err(cv_err("morphologyEx"))?;
        cur = next;
    }
    Ok(cur)
}

/// The bytes of a continuous `CV_8UC1` Mat into `out`.
fn copy_out_mat(m: &Mat, out: &mut Vec<u8>) -> Result<(), SegmentError> {
    out.clear();
    out.extend_from_slice(m.data_bytes().map_err(cv_err("mask bytes"))?);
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

/// Binary morphology on masks packed 64 pixels to a word: the opening and
/// closing of [`Silhouetter::extract_in`], the same pixels as OpenCV's
/// `morphologyEx` with the same kernel and an isolated constant border on
/// 0 / 255 masks (on others, set where OpenCV's grey-level result is
/// non-zero; checked on random masks in the tests), at a fraction of its
/// cost: a
/// word op does 64 pixels, where OpenCV's generic (non-rectangular)
/// kernel filter does one vector op per kernel pixel per 16 or 32 bytes
/// (the open and close took about a tenth of the stage, by perf).
mod bits {
    use opencv::core::Mat;
    use opencv::prelude::*;

    use super::super::cv::cv_err;
    use super::super::SegmentError;
    use crate::image::ImageGray8;

    const WORD_BITS: usize = 64;

    /// A structuring element as the column spans of its rows:
    /// `rows[i] = (dy, shape)` with `shapes[shape]` the spans `dx_lo..=dx_hi`
    /// of that row, offsets from the anchor (the centre, as OpenCV's
    /// `(-1, -1)`).
    #[derive(Debug, Clone, Default)]
    pub struct Kernel {
        rows: Vec<(isize, usize)>,
        shapes: Vec<Vec<(isize, isize)>>,
    }

    impl Kernel {
        /// The spans of a `CV_8UC1` kernel's non-zero elements.
        pub fn from_mat(k: &Mat) -> Result<Kernel, SegmentError> {
            let (kw, kh) = (k.cols().max(0) as usize, k.rows().max(0) as usize);
            let (ax, ay) = ((kw / 2) as isize, (kh / 2) as isize);
            let mut kernel = Kernel::default();
            for r in 0..kh {
                let row = k.at_row::<u8>(r as i32).map_err(cv_err("kernel row"))?;
                let mut spans = Vec::new();
                let mut start = None;
                for (c, &v) in row.iter().chain(std::iter::once(&0)).enumerate() {
                    match (start, v != 0) {
                        (None, true) => start = Some(c),
                        (Some(s), false) => {
                            spans.push((s as isize - ax, c as isize - 1 - ax));
                            start = None;
                        }
                        _ => {}
                    }
                }
                if spans.is_empty() {
                    continue;
                }
                let shape = match kernel.shapes.iter().position(|s| *s == spans) {
                    Some(i) => i,
                    None => {
                        kernel.shapes.push(spans);
                        kernel.shapes.len() - 1
                    }
                };
                kernel.rows.push((r as isize - ay, shape));
            }
            Ok(kernel)
        }
    }

    /// A mask of `width` × `height` pixels, bit `x % 64` of word `x / 64`
    /// of its row for pixel `x`. Each row has a guard word before it (and
    /// the last one after it) so that whole-plane word loops shift across
    /// row ends into the guards, set to the operation's neutral word.
    #[derive(Debug, Clone, Default)]
    pub struct Plane {
        width: usize,
        height: usize,
        words: usize,
        data: Vec<u64>,
    }

    impl Plane {
        fn reset(&mut self, width: usize, height: usize, fill: u64) {
            self.width = width;
            self.height = height;
            self.words = width.div_ceil(WORD_BITS);
            self.data.clear();
            self.data.resize(self.stride() * height + 1, fill);
        }

        /// Words from one row's start to the next's.
        fn stride(&self) -> usize {
            self.words + 1
        }

        /// Index of row `y`'s first word.
        fn start(&self, y: usize) -> usize {
            1 + y * self.stride()
        }

        fn row(&self, y: usize) -> &[u64] {
            &self.data[self.start(y)..self.start(y) + self.words]
        }

        /// Sets the guards and the bits beyond the width to `fill`.
        fn set_outside(&mut self, fill: u64) {
            let tail_bits = self.width % WORD_BITS;
            let pad = if tail_bits == 0 {
                0
            } else {
                u64::MAX << tail_bits
            };
            let stride = self.stride();
            for y in 0..=self.height {
                self.data[y * stride] = fill;
                if y > 0 && self.words > 0 {
                    let last = &mut self.data[y * stride - 1];
                    *last = (*last & !pad) | (fill & pad);
                }
            }
        }

        /// Packs the `width` × `height` pixels starting at `bytes[0]`,
        /// rows `stride` bytes apart (non-zero = set).
        pub fn pack(&mut self, bytes: &[u8], stride: usize, width: usize, height: usize) {
            self.reset(width, height, 0);
            for y in 0..height {
                let src = &bytes[y * stride..y * stride + width];
                let start = self.start(y);
                let dst = &mut self.data[start..start + self.words];
                for (word, px) in dst.iter_mut().zip(src.chunks(WORD_BITS)) {
                    *word = pack_word(px);
                }
            }
        }

        /// Writes the pixels as 0 / 255 bytes into `img`, the plane's
        /// pixel (0, 0) at `[x0, y0]` (the plane within the image).
        pub fn unpack_into(&self, img: &mut ImageGray8, [x0, y0]: [usize; 2]) {
            let stride = img.width as usize;
            for y in 0..self.height {
                let start = (y0 + y) * stride + x0;
                let dst = &mut img.data[start..start + self.width];
                for (&word, px) in self.row(y).iter().zip(dst.chunks_mut(WORD_BITS)) {
                    unpack_word(word, px);
                }
            }
        }
    }

    /// Bit `i` set for each non-zero `px[i]` (up to 64 bytes).
    #[inline]
    fn pack_word(px: &[u8]) -> u64 {
        const LOW7: u64 = u64::from_ne_bytes([0x7f; 8]);
        const HIGH: u64 = u64::from_ne_bytes([0x80; 8]);
        // Gathers the bytes' top bits, byte i's to bit 56 + i.
        const GATHER: u64 = 0x0102_0408_1020_4080;
        let mut word = 0u64;
        let mut chunks = px.chunks_exact(8);
        for (k, c) in (&mut chunks).enumerate() {
            let Some(c) = c.first_chunk::<8>() else {
                break;
            };
            let v = u64::from_le_bytes(*c);
            // Top bit of each byte set iff the byte is non-zero.
            let nonzero = (((v & LOW7) + LOW7) | v) & HIGH;
            word |= ((nonzero >> 7).wrapping_mul(GATHER) >> 56) << (8 * k);
        }
        let done = px.len() - chunks.remainder().len();
        for (i, &v) in chunks.remainder().iter().enumerate() {
            word |= ((v != 0) as u64) << (done + i);
        }
        word
    }

    /// 255 in `px[i]` where bit `i` is set, 0 elsewhere.
    #[inline]
    fn unpack_word(word: u64, px: &mut [u8]) {
        let done = px.len() / 8 * 8;
        let mut chunks = px.chunks_exact_mut(8);
        for (k, c) in (&mut chunks).enumerate() {
            c.copy_from_slice(&BYTES_OF_BITS[((word >> (8 * k)) & 0xff) as usize].to_le_bytes());
        }
        for (i, v) in chunks.into_remainder().iter_mut().enumerate() {
            *v = if word >> (done + i) & 1 != 0 { 255 } else { 0 };
        }
    }

    /// For each byte value, the eight bytes 0 / 255 of its bits.
    const BYTES_OF_BITS: [u64; 256] = {
        let mut table = [0u64; 256];
        let mut b = 0;
        while b < 256 {
            let mut i = 0;
            while i < 8 {
                if b >> i & 1 != 0 {
                    table[b] |= 0xff << (8 * i);
                }
                i += 1;
            }
            b += 1;
        }
        table
    };

    /// Scratch planes for [`morph`].
    #[derive(Debug, Default)]
    pub struct Scratch {
        shapes: Vec<Plane>,
    }

    impl Kernel {
        /// Whether every column offset is within a word of the anchor (as
        /// [`morph`] needs).
        pub fn fits_words(&self) -> bool {
            self.shapes
                .iter()
                .flatten()
                .all(|&(lo, hi)| lo > -(WORD_BITS as isize) && hi < WORD_BITS as isize)
        }
    }

    /// Erosion (`erode`) or dilation of `src` by `kernel` (one that
    /// [`Kernel::fits_words`]) into `dst`, pixels outside the plane neutral
    /// (set for an erosion, clear for a dilation): OpenCV's
    /// `BORDER_CONSTANT` with its default morphology border value, the box
    /// isolated.
    pub fn morph(
        src: &mut Plane,
        kernel: &Kernel,
        erode: bool,
        scratch: &mut Scratch,
        dst: &mut Plane,
    ) {
        if erode {
            morph_as::<true>(src, kernel, scratch, dst);
        } else {
            morph_as::<false>(src, kernel, scratch, dst);
        }
    }

    /// [`morph`], the operation a constant so that the word loops carry
    /// no branch on it: along the rows once per distinct row shape of the
    /// kernel, each offset a pass over the whole plane, then across them.
    fn morph_as<const ERODE: bool>(
        src: &mut Plane,
        kernel: &Kernel,
        scratch: &mut Scratch,
        dst: &mut Plane,
    ) {
        // The neutral word: all set for an erosion, clear for a dilation.
        let fill = if ERODE { u64::MAX } else { 0 };
        let op = |a: u64, b: u64| if ERODE { a & b } else { a | b };
        let (w, h) = (src.width, src.height);
        src.set_outside(fill);
        let d = &src.data;
        let n = d.len();
        scratch
            .shapes
            .resize_with(kernel.shapes.len(), Plane::default);
        for (spans, plane) in kernel.shapes.iter().zip(scratch.shapes.iter_mut()) {
            plane.reset(w, h, fill);
            let out = &mut plane.data;
            for &(lo, hi) in spans {
                for dx in lo..=hi {
                    // Word k's pixels x + dx, from words k and k ± 1 (the
                    // guards at the row ends): the first and last words
                    // are guards, never read as rows.
                    if dx == 0 {
                        for (o, &v) in out.iter_mut().zip(d) {
                            *o = op(*o, v);
                        }
                    } else if dx > 0 {
                        let (r, l) = (dx as u32, WORD_BITS as u32 - dx as u32);
                        for (o, pair) in out[..n - 1].iter_mut().zip(d.windows(2)) {
                            *o = op(*o, (pair[0] >> r) | (pair[1] << l));
                        }
                    } else {
                        let (l, r) = ((-dx) as u32, WORD_BITS as u32 - (-dx) as u32);
                        for (o, pair) in out[1..].iter_mut().zip(d.windows(2)) {
                            *o = op(*o, (pair[1] << l) | (pair[0] >> r));
                        }
                    }
                }
            }
        }
        dst.reset(w, h, fill);
        let stride = dst.stride();
        for &(dy, shape) in &kernel.rows {
            // Rows outside are neutral: only rows y with y + dy inside.
            let y0 = (-dy).max(0) as usize;
            let y1 = (h as isize - dy.max(0)).max(y0 as isize) as usize;
            if y0 >= y1 {
                continue;
            }
            let (start, end) = (dst.start(y0), dst.start(y1 - 1) + dst.words);
            let shift = (dy * stride as isize) as usize;
            let from =
                &scratch.shapes[shape].data[start.wrapping_add(shift)..end.wrapping_add(shift)];
            for (o, &v) in dst.data[start..end].iter_mut().zip(from) {
                *o = op(*o, v);
            }
        }
    }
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

    /// An inline mask ('#' set) as a 0 / 255 image.
    fn mask_of(rows: &[&str]) -> ImageGray8 {
        let mut m = ImageGray8::new(rows[0].len() as u32, rows.len() as u32);
        for (y, row) in rows.iter().enumerate() {
            for (x, c) in row.bytes().enumerate() {
                if c == b'#' {
                    m.set(x as u32, y as u32, 255);
                }
            }
        }
        m
    }

    #[test]
    fn the_regions_beside_the_largest_are_reported_down_to_a_share_of_it() {
        // No clean-up, so the regions are the mask's: A 3x4 (contour area
        // 2 * 3 = 6 through the pixel centres), B 2x2 (area 1, a sixth of
        // A's: reported), C one pixel (area 0: not).
        let fg = mask_of(&[
            "............",
            ".###....##..",
            ".###....##..",
            ".###........",
            ".###.....#..",
            "............",
        ]);
        let bare = SilhouetteParams {
            open_radius_px: 0,
            close_radius_px: 0,
            max_hole_fraction: 0.05,
            min_area_px: 2.0,
        };
        let mut s = Silhouetter::new(bare).expect("kernels");
        let mut sil = ImageGray8::new(fg.width, fg.height);
        let mut contour = Vec::new();
        let area = s.extract(&fg, &mut sil, &mut contour).expect("extract");
        assert_eq!(area, Some(6.0));
        assert_eq!(count(&sil), 12, "only A stays");
        assert_eq!(
            s.other_regions(),
            [OtherRegion {
                area_px: 1.0,
                bbox_in_image: [8, 1, 10, 3],
            }]
        );
        // Two regions of the same area: one is the silhouette, the other
        // beside it.
        let twins = mask_of(&[
            "...........",
            ".###...###.",
            ".###...###.",
            ".###...###.",
            "...........",
        ]);
        let area = s.extract(&twins, &mut sil, &mut contour).expect("extract");
        assert_eq!(area, Some(4.0));
        assert_eq!(s.other_regions().len(), 1);
        let kept_left = sil.get(1, 1) == 255;
        assert_eq!(count(&sil), 9);
        let other = s.other_regions()[0];
        assert_eq!(other.area_px, 4.0);
        let want = if kept_left {
            [7, 1, 10, 4]
        } else {
            [1, 1, 4, 4]
        };
        assert_eq!(other.bbox_in_image, want);
        // Nothing large enough: no silhouette and nothing beside it.
        let specks = mask_of(&["#.#", "...", "#.#"]);
        assert_eq!(
            s.extract(&specks, &mut sil, &mut contour).expect("extract"),
            None
        );
        assert!(s.other_regions().is_empty());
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

    /// The word-packed opening and closing give OpenCV's `morphologyEx`
    /// pixels exactly on 0 / 255 masks, and its non-zero pixels on others:
    /// random masks (sparse to dense, with discs), random boxes within them (widths across word edges),
    /// random radii; kernels reaching a word away fall back to OpenCV.
    #[test]
    fn bit_morphology_equals_opencv_on_random_masks() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let mut planes: [bits::Plane; 2] = Default::default();
        let mut scratch = bits::Scratch::default();
        for case in 0..400 {
            let w = [64, 128, 129, rng.random_range(1..220)][case % 4];
            let h = rng.random_range(1..50);
            let mut fg = ImageGray8::new(w, h);
            let density = [0.03, 0.3, 0.6, 0.97][(case / 4) % 4];
            // Binary masks (the stage's) half the time, any values else.
            let binary = case % 2 == 0;
            for v in fg.data.iter_mut() {
                if rng.random_bool(density) {
                    *v = if binary {
                        255
                    } else {
                        rng.random_range(1..=255)
                    };
                }
            }
            for _ in 0..rng.random_range(0..4) {
                let (cx, cy) = (rng.random_range(0..w as i32), rng.random_range(0..h as i32));
                test_draw::disc(&mut fg, cx, cy, rng.random_range(1..12));
            }
            let (x0, y0) = (rng.random_range(0..w), rng.random_range(0..h));
            let (x1, y1) = (rng.random_range(x0 + 1..=w), rng.random_range(y0 + 1..=h));
            let rect = roi_rect([x0, y0, x1, y1], w, h).expect("non-empty box");
            let big = if case % 25 == 0 { 30 } else { 5 };
            let radii = [rng.random_range(0..4u32), rng.random_range(0..=big)];
            let kernels = radii.map(|r| kernel(r).expect("kernel"));
            let want = open_close_cv(&fg, rect, [&kernels[0], &kernels[1]]).expect("OpenCV");
            let mut want_px = Vec::new();
            copy_out_mat(&want, &mut want_px).expect("bytes");
            let [open, close] = bit_kernels(&kernels[0], &kernels[1])
                .expect("spans")
                .expect("fit a word");
            open_close_bits(&fg, rect, [&open, &close], &mut planes, &mut scratch);
            let mut got = ImageGray8::new(rect.width as u32, rect.height as u32);
            planes[0].unpack_into(&mut got, [0, 0]);
            let got_px = got.data;
            if !binary {
                // OpenCV's grey-level min and max are non-zero where the
                // binary ones are set.
                want_px
                    .iter_mut()
                    .for_each(|v| *v = if *v != 0 { 255 } else { 0 });
            }
            assert_eq!(
                got_px, want_px,
                "case {case}: {w}x{h}, box {rect:?}, radii {radii:?}"
            );
        }
        let wide = kernel(64).expect("kernel");
        assert!(bit_kernels(&None, &wide).expect("spans").is_none());
    }

    /// Through the whole clean-up: the OpenCV fallback (a kernel too wide
    /// for the word path) and the word path agree on the silhouette.
    #[test]
    fn extract_in_bits_and_fallback_agree() {
        let mut fg = ImageGray8::new(150, 100);
        test_draw::disc(&mut fg, 60, 50, 30);
        test_draw::disc(&mut fg, 100, 40, 12);
        fg.set(5, 5, 255);
        let mut bits_path = Silhouetter::new(P).expect("kernels");
        assert!(bits_path.bit_kernels.is_some());
        let mut fallback = Silhouetter::new(P).expect("kernels");
        fallback.bit_kernels = None;
        let (mut a, mut b) = (ImageGray8::new(150, 100), ImageGray8::new(150, 100));
        let (mut ca, mut cb) = (Vec::new(), Vec::new());
        let roi = [3, 2, 140, 97];
        let area_a = bits_path
            .extract_in(&fg, roi, &mut a, &mut ca)
            .expect("bits");
        let area_b = fallback
            .extract_in(&fg, roi, &mut b, &mut cb)
            .expect("OpenCV");
        assert!(area_a.is_some());
        assert_eq!(area_a, area_b);
        assert_eq!(a, b);
        assert_eq!(ca, cb);
    }
}
