//! Sub-pixel-honest silhouette edges. The per-pixel background test calls a
//! blurred edge pixel "person" as soon as its colour leaves the background's
//! noise band, which for a strong contrast is at a few percent of person
//! in the mix, and only past half for a weak one (dark trousers on a dark
//! floor). Near the edge each pixel is instead given to whichever side
//! holds more than half of it: with B the background colour there and P
//! the person's colour just inside, its share of person is the projection
//! t = (I - B)·(P - B) / |P - B|², and it is person when t >= 1/2.

use opencv::core::{Mat, Point, Rect, Scalar, Size};
use opencv::imgproc;
use opencv::prelude::*;

use super::background::{code, BackgroundModel};
use super::cv::{cv_err, gray_view};
use super::SegmentError;
use crate::image::{ImageBgr8, ImageGray8};

/// Edge refinement parameters (see [`super::SegmentConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeParams {
    /// Half-width of the band about the edge that is re-decided, pixels.
    pub band_px: u32,
    /// Below this colour difference between person and background (grey
    /// levels) the share cannot be told; the first decision stands.
    pub min_contrast: f32,
}

/// Half-size of the window in which the person's colour just inside the
/// edge is averaged: 3 px reaches past the band's inner side on a limb a
/// dozen pixels wide without mixing in the far side of the limb.
const COLOUR_WINDOW_PX: usize = 3;
/// A pixel with at least this share of person belongs to the person: the
/// boundary of a shape lies where its coverage is one half.
const PERSON_SHARE: f32 = 0.5;

/// Reusable buffers of the refinement.
#[derive(Debug, Default)]
pub struct EdgeRefiner {
    inner: Mat,
    outer: Mat,
    /// The window column sums' storage, kept between frames.
    columns: ColumnStorage,
    /// The columns of a row's pixels to re-decide.
    candidates: Vec<usize>,
}

impl EdgeRefiner {
    /// Re-decides in place the pixels of `silhouette` (255 = person) within
    /// `band_px` of its edge, and those inside it that the per-pixel test
    /// did not call strong foreground (`strong` is the background test's
    /// [`code`] image, or any mask that is 255 exactly where the foreground
    /// is strong: elsewhere are gaps that the closing or the hysteresis
    /// filled), from the colour of the strong person pixels nearby. `silhouette_box` = `[x0, y0, x1, y1)` bounds
    /// the silhouette's pixels (from its contour).
    pub fn refine(
        &mut self,
        frame: &ImageBgr8,
        background: &BackgroundModel,
        strong: &ImageGray8,
        silhouette: &mut ImageGray8,
        silhouette_box: [usize; 4],
        p: &EdgeParams,
    ) -> Result<(), SegmentError> {
        if p.band_px == 0 {
            return Ok(());
        }
        let side = 2 * p.band_px as i32 + 1;
        // A square band: OpenCV runs rectangular kernels separably, and it
        // measured better than a disc on the synthetic recordings (demo
        // plain IoU 0.979 → 0.982, every recording up).
        let kernel = imgproc::get_structuring_element(
            imgproc::MORPH_RECT,
            Size::new(side, side),
            Point::new(-1, -1),
        )
        .map_err(cv_err("getStructuringElement"))?;
        let border = imgproc::morphology_default_border_value().map_err(cv_err("border"))?;
        let (w, h) = (frame.width as usize, frame.height as usize);
        let [sx0, sy0, sx1, sy1] = silhouette_box;
        if sx0 >= sx1.min(w) || sy0 >= sy1.min(h) {
            return Ok(());
        }
        // Morphology over the silhouette's box (grown by the band) only,
        // into full-frame buffers that are zero elsewhere.
        let grow = p.band_px as usize + 1;
        let (rx0, ry0) = (sx0.saturating_sub(grow), sy0.saturating_sub(grow));
        let (rx1, ry1) = ((sx1 + grow).min(w), (sy1 + grow).min(h));
        let rect = Rect::new(
            rx0 as i32,
            ry0 as i32,
            (rx1 - rx0) as i32,
            (ry1 - ry0) as i32,
        );
        for buffer in [&mut self.inner, &mut self.outer] {
            if buffer.rows() != h as i32 || buffer.cols() != w as i32 {
                *buffer = Mat::new_rows_cols_with_default(
                    h as i32,
                    w as i32,
                    opencv::core::CV_8UC1,
                    Scalar::all(0.0),
                )
                .map_err(cv_err("Mat::new"))?;
            }
            // No clearing: only the box written below is read.
        }
        {
            let view = gray_view(silhouette)?;
            let src = Mat::roi(&view, rect).map_err(cv_err("roi"))?;
            let anchor = Point::new(-1, -1);
            let constant = opencv::core::BORDER_CONSTANT;
            let mut inner_roi = Mat::roi_mut(&mut self.inner, rect).map_err(cv_err("roi"))?;
            imgproc::erode(&src, &mut inner_roi, &kernel, anchor, 1, constant, border)
                .map_err(cv_err("erode"))?;
            let mut outer_roi = Mat::roi_mut(&mut self.outer, rect).map_err(cv_err("roi"))?;
            imgproc::dilate(&src, &mut outer_roi, &kernel, anchor, 1, constant, border)
                .map_err(cv_err("dilate"))?;
        }
        let inner = self.inner.data_bytes().map_err(cv_err("inner bytes"))?;
        let outer = self.outer.data_bytes().map_err(cv_err("outer bytes"))?;
        // The band reaches at most band_px beyond the silhouette's box.
        let [x0, y0, x1, y1] = [rx0, ry0, rx1, ry1];
        // Window sums of the strong interior's colours: per column, the
        // sums over the window's rows, slid down a row at a time; a
        // candidate's window is then the sum of its 2r + 1 columns. The
        // column sums of a row stay in the L1 cache, where a summed-area
        // table over the box (16 bytes a pixel) went out to the L2 and back:
        // the refinement's own code fell from 1.13 to 0.86 times the
        // background test's time (perf samples on the stage bench).
        let mut columns = ColumnSums::start(
            frame,
            inner,
            &strong.data,
            [x0, y0, x1, y1],
            COLOUR_WINDOW_PX,
            std::mem::take(&mut self.columns),
        );
        let min_contrast_sq = p.min_contrast * p.min_contrast;
        let mut candidates = std::mem::take(&mut self.candidates);
        for y in y0..y1 {
            columns.slide_to(frame, inner, &strong.data, y);
            let span = y * w + x0..y * w + x1;
            // First the row's pixels to re-decide, then their decisions in
            // a loop without unpredictable branches: its loads of the
            // background means (cold: 6 bytes a pixel over the frame) and
            // the window sums then overlap.
            candidates.clear();
            row_candidates(
                &outer[span.clone()],
                &inner[span.clone()],
                &strong.data[span],
                x0,
                &mut candidates,
            );
            for &x in &candidates {
                let i = y * w + x;
                let total = columns.window(x);
                let count = total[0].max(1) as f32;
                let person = [1, 2, 3].map(|k| total[k] as f32 / count);
                let bg = background.mean_bgr(i);
                let d = [0, 1, 2].map(|c| person[c] - bg[c]);
                let d_sq = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                let px = &frame.data[i * 3..i * 3 + 3];
                // Without counted pixels or contrast the share is not
                // used (and may be a division by zero).
                let share = (0..3).map(|c| (px[c] as f32 - bg[c]) * d[c]).sum::<f32>() / d_sq;
                let told = total[0] > 0 && d_sq >= min_contrast_sq;
                let decided = if share >= PERSON_SHARE { 255 } else { 0 };
                if let Some(v) = silhouette.data.get_mut(i) {
                    *v = if told { decided } else { *v };
                }
            }
        }
        self.candidates = candidates;
        self.columns = columns.into_storage();
        Ok(())
    }
}

/// Pixels per step of [`row_candidates`]' scan: sixteen bytes fill an SSE
/// register.
const SCAN_CHUNK_PX: usize = 16;

/// Appends to `candidates` the columns (`x0` + index) of a row's pixels to
/// re-decide: in the band (`outer` non-zero) and not strong interior
/// (`inner` non-zero with `strong` foreground). Chunks without one are
/// skipped by a test that vectorises; the band is a small part of a row.
fn row_candidates(
    outer: &[u8],
    inner: &[u8],
    strong: &[u8],
    x0: usize,
    candidates: &mut Vec<usize>,
) {
    let is_candidate = |o: u8, n: u8, s: u8| (o != 0) & !((n != 0) & (s == code::FOREGROUND));
    let chunks = outer
        .chunks(SCAN_CHUNK_PX)
        .zip(inner.chunks(SCAN_CHUNK_PX))
        .zip(strong.chunks(SCAN_CHUNK_PX));
    for (k, ((o, n), s)) in chunks.enumerate() {
        let any = o
            .iter()
            .zip(n)
            .zip(s)
            .fold(false, |any, ((&o, &n), &s)| any | is_candidate(o, n, s));
        if !any {
            continue;
        }
        let start = x0 + k * SCAN_CHUNK_PX;
        candidates.extend(
            o.iter()
                .zip(n)
                .zip(s)
                .enumerate()
                .filter(|(_, ((&o, &n), &s))| is_candidate(o, n, s))
                .map(|(j, _)| start + j),
        );
    }
}

/// Per column of a box, the sums of (count, B, G, R) of the pixels that
/// are both interior and strong over the rows `y - r..=y + r` (within the
/// box) of the current row `y`. Each step down enters one row and drops
/// the row `2r + 1` above it, whose values a ring of the last `2r + 1`
/// rows keeps, so that each pixel's mask and colour are read once.
///
/// The four sums of a column are 16-bit lanes of one `u64` (see
/// [`lanes`]): every partial sum is a sum of at most `(2r + 2)` rows, or for
/// a window `(2r + 1)²` pixels, of values up to 255, below 2¹⁶ (see
/// [`MAX_WINDOW_SUM`]), so plain 64-bit adds and subtracts never carry or
/// borrow between lanes and stay exact.
struct ColumnSums {
    bbox: [usize; 4],
    r: usize,
    /// The current row.
    y: usize,
    sums: Vec<u64>,
    /// Row `e`'s lanes at ring slot `(e - y0) % (2r + 1)`.
    ring: Vec<u64>,
}

/// Storage of [`ColumnSums`] kept between frames.
#[derive(Debug, Default)]
struct ColumnStorage {
    sums: Vec<u64>,
    ring: Vec<u64>,
}

/// The largest window sum: a (2r + 1)² window of channel values of 255,
/// with r = [`COLOUR_WINDOW_PX`]; it fits a 16-bit lane.
const MAX_WINDOW_SUM: usize = (2 * COLOUR_WINDOW_PX + 1) * (2 * COLOUR_WINDOW_PX + 1) * 255;
const _: () = assert!(MAX_WINDOW_SUM <= u16::MAX as usize);

/// A pixel's (count 1, B, G, R) as the 16-bit lanes of a `u64`.
#[inline]
fn lanes(px: &[u8]) -> u64 {
    let channel = |c: usize| px.get(c).copied().unwrap_or(0) as u64;
    1 | channel(0) << 16 | channel(1) << 32 | channel(2) << 48
}

/// The four 16-bit lanes of `v`, low first.
#[inline]
fn unpack(v: u64) -> [i32; 4] {
    [0, 16, 32, 48].map(|shift| ((v >> shift) & 0xffff) as i32)
}

impl ColumnSums {
    /// The sums for row `bbox[1]` (the box's first), windows of radius `r`
    /// (at most [`COLOUR_WINDOW_PX`], for 16-bit lanes).
    fn start(
        frame: &ImageBgr8,
        inner: &[u8],
        strong: &[u8],
        bbox: [usize; 4],
        r: usize,
        storage: ColumnStorage,
    ) -> ColumnSums {
        let [x0, y0, x1, _] = bbox;
        let ColumnStorage { mut sums, mut ring } = storage;
        sums.clear();
        sums.resize(x1 - x0, 0);
        ring.clear();
        ring.resize((2 * r + 1) * (x1 - x0), 0);
        let mut c = ColumnSums {
            bbox,
            r,
            y: y0,
            sums,
            ring,
        };
        for e in y0..=y0 + r {
            c.enter(frame, inner, strong, e);
        }
        c
    }

    /// The storage, for the next frame.
    fn into_storage(self) -> ColumnStorage {
        ColumnStorage {
            sums: self.sums,
            ring: self.ring,
        }
    }

    /// Moves the sums to row `y` (the current row or the next).
    #[inline]
    fn slide_to(&mut self, frame: &ImageBgr8, inner: &[u8], strong: &[u8], y: usize) {
        if y == self.y {
            return;
        }
        self.y = y;
        self.enter(frame, inner, strong, y + self.r);
    }

    /// Adds row `e`'s strong interior pixels to the sums (nothing for a row
    /// past the box), and takes away those of row `e - (2r + 1)`, whose
    /// ring slot row `e` takes (zeros for a row above the box).
    fn enter(&mut self, frame: &ImageBgr8, inner: &[u8], strong: &[u8], e: usize) {
        let [x0, y0, x1, y1] = self.bbox;
        let bw = x1 - x0;
        let slot = (e - y0) % (2 * self.r + 1);
        let ring = &mut self.ring[slot * bw..(slot + 1) * bw];
        let w = frame.width as usize;
        let span = e * w + x0..e * w + x1;
        let rows = (
            inner.get(span.clone()),
            strong.get(span.clone()),
            frame.data.get(span.start * 3..span.end * 3),
        );
        match rows {
            (Some(inner), Some(strong), Some(px)) if e < y1 => {
                for ((((c, old), &i), &s), px) in self
                    .sums
                    .iter_mut()
                    .zip(ring.iter_mut())
                    .zip(inner)
                    .zip(strong)
                    .zip(px.chunks_exact(3))
                {
                    // A branch, not a mask: the colour is loaded only for
                    // the strong interior, which the background test read
                    // just before; the rest of the box (between the limbs)
                    // may be pixels it skipped, still cold in memory.
                    let new = if i != 0 && s == code::FOREGROUND {
                        lanes(px)
                    } else {
                        0
                    };
                    *c = *c + new - *old;
                    *old = new;
                }
            }
            _ => {
                for (c, old) in self.sums.iter_mut().zip(ring.iter_mut()) {
                    *c -= *old;
                    *old = 0;
                }
            }
        }
    }

    /// Sums of (count, B, G, R) over the window of column `x` (inside the
    /// box) and the current row, clipped to the box. As i32, whose
    /// conversion to f32 is one instruction (u32's is several on x86-64).
    #[inline]
    fn window(&self, x: usize) -> [i32; 4] {
        let [x0, _, x1, _] = self.bbox;
        let a = x.saturating_sub(self.r).max(x0) - x0;
        let b = (x + self.r + 1).min(x1) - x0;
        unpack(self.sums[a..b].iter().sum())
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// The chunked candidate scan finds exactly the pixels of the plain
    /// per-pixel rule, on random rows of every length about a chunk's.
    #[test]
    fn row_candidates_agree_with_the_per_pixel_rule() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut got = Vec::new();
        for _ in 0..300 {
            let len = rng.random_range(0..3 * SCAN_CHUNK_PX + 2);
            let sparse = rng.random_bool(0.5);
            let pick = |rng: &mut ChaCha8Rng, v: u8| {
                if rng.random_bool(if sparse { 0.1 } else { 0.6 }) {
                    v
                } else {
                    0
                }
            };
            let outer: Vec<u8> = (0..len).map(|_| pick(&mut rng, 255)).collect();
            let inner: Vec<u8> = (0..len).map(|_| pick(&mut rng, 255)).collect();
            let strong: Vec<u8> = (0..len)
                .map(|_| [code::FOREGROUND, code::WEAK, code::SHADOW][rng.random_range(0..3)])
                .collect();
            let x0 = rng.random_range(0..100);
            got.clear();
            row_candidates(&outer, &inner, &strong, x0, &mut got);
            let want: Vec<usize> = (0..len)
                .filter(|&j| outer[j] != 0 && !(inner[j] != 0 && strong[j] == code::FOREGROUND))
                .map(|j| x0 + j)
                .collect();
            assert_eq!(got, want);
        }
    }

    /// The slid column sums give every window the direct sum over it, on
    /// random masks, colours and boxes (some thinner than a window).
    #[test]
    fn column_sums_agree_with_direct_window_sums() {
        let (w, h) = (37u32, 29u32);
        let wu = w as usize;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Reused like the refiner's, across boxes of other sizes.
        let mut storage = ColumnStorage::default();
        for _ in 0..30 {
            let mut frame = ImageBgr8::new(w, h);
            rng.fill(&mut frame.data[..]);
            // Dense and sparse interiors.
            let dense = rng.random_range(0.02..0.9);
            let inner: Vec<u8> = (0..wu * h as usize)
                .map(|_| if rng.random_bool(dense) { 255 } else { 0 })
                .collect();
            let strong: Vec<u8> = (0..wu * h as usize)
                .map(|_| match rng.random_range(0..3) {
                    0 => code::FOREGROUND,
                    1 => code::WEAK,
                    _ => code::BACKGROUND,
                })
                .collect();
            let x0 = rng.random_range(0..w as usize - 1);
            let y0 = rng.random_range(0..h as usize - 1);
            let x1 = rng.random_range(x0 + 1..=wu);
            let y1 = rng.random_range(y0 + 1..=h as usize);
            let r = rng.random_range(0..=COLOUR_WINDOW_PX);
            let mut c = ColumnSums::start(
                &frame,
                &inner,
                &strong,
                [x0, y0, x1, y1],
                r,
                std::mem::take(&mut storage),
            );
            for y in y0..y1 {
                c.slide_to(&frame, &inner, &strong, y);
                for x in x0..x1 {
                    let mut want = [0i32; 4];
                    for yy in y.saturating_sub(r).max(y0)..(y + r + 1).min(y1) {
                        for xx in x.saturating_sub(r).max(x0)..(x + r + 1).min(x1) {
                            let i = yy * wu + xx;
                            if inner[i] != 0 && strong[i] == code::FOREGROUND {
                                want[0] += 1;
                                for k in 0..3 {
                                    want[k + 1] += frame.data[3 * i + k] as i32;
                                }
                            }
                        }
                    }
                    assert_eq!(c.window(x), want, "window at ({x}, {y}), r {r}");
                }
            }
            storage = c.into_storage();
        }
    }

    /// A frame of a bright background with a dark square whose edge
    /// columns are 30 % and 70 % person.
    #[test]
    fn edge_pixels_go_to_the_side_holding_more_than_half() {
        let (w, h) = (40u32, 30u32);
        let bg_colour = [200u8, 200, 200];
        let person = [40u8, 40, 40];
        let mix = |share: f32| {
            [0, 1, 2]
                .map(|c| (bg_colour[c] as f32 * (1.0 - share) + person[c] as f32 * share) as u8)
        };
        let mut bg = ImageBgr8::new(w, h);
        bg.data
            .chunks_exact_mut(3)
            .for_each(|p| p.copy_from_slice(&bg_colour));
        let mut model = BackgroundModel::new(w, h, 3.0);
        model.learn(&bg).expect("learn");
        let mut frame = bg.clone();
        for y in 5..25 {
            for x in 10..30 {
                frame.set(x, y, person);
            }
            frame.set(9, y, mix(0.3));
            frame.set(30, y, mix(0.7));
        }
        // A first decision that took both mixed columns.
        let mut sil = ImageGray8::new(w, h);
        for y in 5..25 {
            for x in 9..=30 {
                sil.set(x, y, 255);
            }
        }
        // The model's means are computed on first use.
        let mut codes = ImageGray8::new(w, h);
        let t = super::super::SegmentConfig::default().background_thresholds();
        model.classify(&frame, &t, &mut codes).expect("classify");
        let mut r = EdgeRefiner::default();
        let p = EdgeParams {
            band_px: 2,
            min_contrast: 10.0,
        };
        let strong = sil.clone();
        r.refine(&frame, &model, &strong, &mut sil, [9, 5, 31, 25], &p)
            .expect("refine");
        assert_eq!(sil.get(9, 15), 0, "30 % person column dropped");
        assert_eq!(sil.get(30, 15), 255, "70 % person column kept");
        assert_eq!(sil.get(20, 15), 255, "interior untouched");
        assert_eq!(sil.get(8, 15), 0, "background stays background");
    }
}
