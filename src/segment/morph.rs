//! Grey-level erosion and dilation of a box of a mask by OpenCV's elliptic
//! and rectangular structuring elements, with OpenCV's output exactly (its
//! default border: outside the box counts as the operation's identity, 255
//! for an erosion and 0 for a dilation, and pixels beyond the box are not
//! read). Both elements are symmetric rows of odd widths centred on the
//! anchor, so an operation is one horizontal pass per distinct row width
//! and one vertical pass combining rows: plain slice loops the compiler
//! vectorises, where OpenCV spent a tenth of the stage on padded copies
//! and per-call set-up for boxes of a few hundred pixels a side.

/// Erosion (minimum) or dilation (maximum).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Op {
    Erode,
    Dilate,
}

/// A structuring element symmetric about its centre: the half-width of each
/// of its `2 r + 1` rows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Kernel {
    half_widths: Vec<usize>,
}

impl Kernel {
    /// OpenCV's `MORPH_ELLIPSE` of size `2 radius + 1` (the half-width of
    /// row `dy` is `round(r sqrt(1 - dy² / r²))`, rounding half to even as
    /// `saturate_cast<int>` does).
    pub(crate) fn ellipse(radius: u32) -> Kernel {
        let r = radius as f64;
        let half_widths = (-(radius as i64)..=radius as i64)
            .map(|dy| {
                let dy = dy as f64;
                (r * ((r * r - dy * dy) / (r * r)).sqrt()).round_ties_even() as usize
            })
            .collect();
        Kernel { half_widths }
    }

    /// OpenCV's `MORPH_RECT` square of side `2 radius + 1`.
    pub(crate) fn square(radius: u32) -> Kernel {
        Kernel {
            half_widths: vec![radius as usize; 2 * radius as usize + 1],
        }
    }

    fn radius(&self) -> usize {
        self.half_widths.len() / 2
    }
}

/// A box of a mask: its bytes, rows `stride` apart, `width` × `height`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct View<'a> {
    pub data: &'a [u8],
    pub stride: usize,
    pub width: usize,
    pub height: usize,
}

impl<'a> View<'a> {
    /// A packed `width` × `height` buffer.
    pub(crate) fn packed(data: &'a [u8], width: usize, height: usize) -> View<'a> {
        View {
            data,
            stride: width,
            width,
            height,
        }
    }

    fn row(&self, y: usize) -> &'a [u8] {
        &self.data[y * self.stride..y * self.stride + self.width]
    }
}

/// Scratch planes of the horizontal passes, kept between calls.
#[derive(Debug, Default)]
pub(crate) struct Morphology {
    planes: Vec<Vec<u8>>,
}

impl Morphology {
    /// `op` by `kernel` of `src` into `dst` (rows `dst_stride` apart, the
    /// size of `src`).
    pub(crate) fn apply(
        &mut self,
        op: Op,
        kernel: &Kernel,
        src: View<'_>,
        dst: &mut [u8],
        dst_stride: usize,
    ) {
        let (w, h) = (src.width, src.height);
        if w == 0 || h == 0 {
            return;
        }
        let mut widths = kernel.half_widths.clone();
        widths.sort_unstable();
        widths.dedup();
        self.planes.resize_with(widths.len(), Vec::new);
        for (plane, &half) in self.planes.iter_mut().zip(&widths) {
            plane.resize(w * h, 0);
            for (y, out) in plane.chunks_exact_mut(w).enumerate() {
                horizontal(op, src.row(y), half, out);
            }
        }
        let plane_of = |half: usize| widths.iter().position(|&v| v == half).unwrap_or(0);
        let rows: Vec<(isize, usize)> = kernel
            .half_widths
            .iter()
            .enumerate()
            .map(|(k, &half)| (k as isize - kernel.radius() as isize, plane_of(half)))
            .collect();
        for y in 0..h {
            let out = &mut dst[y * dst_stride..y * dst_stride + w];
            let mut first = true;
            for &(dy, p) in &rows {
                // Rows beyond the box are the identity: skip them.
                let Some(sy) = y.checked_add_signed(dy).filter(|&sy| sy < h) else {
                    continue;
                };
                let row = &self.planes[p][sy * w..sy * w + w];
                if first {
                    out.copy_from_slice(row);
                    first = false;
                } else {
                    combine(op, out, row);
                }
            }
        }
    }
}

/// `acc[i] = op(acc[i], row[i])`.
fn combine(op: Op, acc: &mut [u8], row: &[u8]) {
    match op {
        Op::Erode => acc.iter_mut().zip(row).for_each(|(a, &b)| *a = (*a).min(b)),
        Op::Dilate => acc.iter_mut().zip(row).for_each(|(a, &b)| *a = (*a).max(b)),
    }
}

/// `op` over `[x - half, x + half]` (clipped to the row) of `row` into `out`.
fn horizontal(op: Op, row: &[u8], half: usize, out: &mut [u8]) {
    out.copy_from_slice(row);
    let n = row.len();
    for s in 1..=half.min(n.saturating_sub(1)) {
        combine(op, &mut out[..n - s], &row[s..]);
        combine(op, &mut out[s..], &row[..n - s]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Mat, Point, Rect, Size, BORDER_CONSTANT, BORDER_ISOLATED};
    use opencv::imgproc;
    use opencv::prelude::*;
    use rand::{Rng, SeedableRng};

    /// OpenCV's erode or dilate of the `rect` box of `img` (`w` wide).
    fn opencv_op(op: Op, kernel: &Mat, img: &[u8], w: usize, rect: Rect) -> Vec<u8> {
        let h = img.len() / w;
        let m = Mat::new_rows_cols_with_data::<u8>(h as i32, w as i32, img).expect("wrap");
        let src = Mat::roi(&m, rect).expect("roi");
        let mut out = Mat::default();
        let border = imgproc::morphology_default_border_value().expect("border");
        let anchor = Point::new(-1, -1);
        let t = BORDER_CONSTANT | BORDER_ISOLATED;
        match op {
            Op::Erode => imgproc::erode(&src, &mut out, kernel, anchor, 1, t, border),
            Op::Dilate => imgproc::dilate(&src, &mut out, kernel, anchor, 1, t, border),
        }
        .expect("morphology");
        out.data_bytes().expect("bytes").to_vec()
    }

    #[test]
    fn matches_opencv_on_random_masks_and_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (w, h) = (37, 29);
        let mut morph = Morphology::default();
        for trial in 0..40 {
            // Blobs of 255 on 0, with some grey values for the grey-level case.
            let img: Vec<u8> = (0..w * h)
                .map(|_| match rng.random_range(0..10) {
                    0..=5 => 255,
                    6 => rng.random(),
                    _ => 0,
                })
                .collect();
            let x0 = rng.random_range(0..10);
            let y0 = rng.random_range(0..10);
            let rect = Rect::new(
                x0 as i32,
                y0 as i32,
                rng.random_range(1..=w - x0) as i32,
                rng.random_range(1..=h - y0) as i32,
            );
            let radius = 1 + trial % 4;
            let shapes = [
                (imgproc::MORPH_ELLIPSE, Kernel::ellipse(radius as u32)),
                (imgproc::MORPH_RECT, Kernel::square(radius as u32)),
            ];
            for (shape, kernel) in shapes {
                let side = 2 * radius as i32 + 1;
                let cv_kernel = imgproc::get_structuring_element(
                    shape,
                    Size::new(side, side),
                    Point::new(-1, -1),
                )
                .expect("kernel");
                for op in [Op::Erode, Op::Dilate] {
                    let want = opencv_op(op, &cv_kernel, &img, w, rect);
                    let (bw, bh) = (rect.width as usize, rect.height as usize);
                    let start = rect.y as usize * w + rect.x as usize;
                    let src = View {
                        data: &img[start..],
                        stride: w,
                        width: bw,
                        height: bh,
                    };
                    let mut got = vec![0u8; bw * bh];
                    morph.apply(op, &kernel, src, &mut got, bw);
                    assert_eq!(got, want, "{op:?} shape {shape} radius {radius} {rect:?}");
                }
            }
        }
    }

    #[test]
    fn small_ellipses_are_a_cross_and_a_rounded_square() {
        assert_eq!(Kernel::ellipse(1).half_widths, vec![0, 1, 0]);
        assert_eq!(Kernel::ellipse(2).half_widths, vec![0, 2, 2, 2, 0]);
        assert_eq!(Kernel::square(2).half_widths, vec![2; 5]);
    }
}
