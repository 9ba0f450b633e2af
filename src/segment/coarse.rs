//! The background test coarse to fine: the full test only in blocks of
//! the work box that can matter for the silhouette. A coarse pass tests
//! every [`COARSE_ROW_STRIDE`]th row; then every block holding foreground
//! (strong or weak) has itself and its eight neighbours tested in full,
//! repeated until no tested block with foreground has an untested
//! neighbour. Every pixel within a block's side of a foreground pixel found
//! is then tested, so the person's regions are found whole; the pixels
//! left out are background in the coarse rows and at least a block's side
//! from any foreground found, where the clean-up (which looks at most
//! [`interaction_px`] away) cannot join them to the person. They are
//! written as background.
//!
//! Where the person covers a fraction of the work box (the box is the
//! previous silhouette's grown by a margin, and the limbs leave most of it
//! empty), this skips a large share of the test, the stage's costliest
//! pass.

use super::background::{code, BackgroundModel, BackgroundThresholds};
use super::SegmentError;
use crate::image::{ImageBgr8, ImageGray8};

/// Side of the blocks, pixels: eight pixels match the test's vector lanes
/// and keep the bookkeeping a sixty-fourth of the pixels.
pub const TEST_BLOCK_PX: usize = 8;
/// Every this many rows are tested in the coarse pass: a part of the person
/// shorter than this and farther than a block from the rest would go
/// unseen, and such a part is no limb (an arm is over twenty pixels wide at
/// 640x480).
pub const COARSE_ROW_STRIDE: usize = 4;

/// How far (pixels) the clean-up lets a foreground pixel change the result:
/// the opening then the closing grow and shrink by their radii, so two
/// regions closer than twice their radii can join.
pub fn interaction_px(open_radius_px: u32, close_radius_px: u32) -> usize {
    2 * (open_radius_px + close_radius_px) as usize + 2
}

/// Which blocks of the work box the last [`TestedBlocks::classify`] tested.
#[derive(Debug, Default)]
pub struct TestedBlocks {
    /// The work box, `[x0, y0, x1, y1)`.
    work: [usize; 4],
    cols: usize,
    rows: usize,
    tested: Vec<bool>,
    /// A block holds foreground (strong or weak).
    busy: Vec<bool>,
    /// A busy block's neighbours were queued.
    expanded: Vec<bool>,
    wanted: Vec<bool>,
}

impl TestedBlocks {
    /// Tests the pixels of `work` (`[x0, y0, x1, y1)`, within the frame)
    /// that can matter into `codes`; the codes of the blocks left untested
    /// (see [`TestedBlocks::spans`]) are left as they are. `near` is the
    /// previous silhouette's reach, as for the person mask.
    pub fn classify(
        &mut self,
        model: &mut BackgroundModel,
        frame: &ImageBgr8,
        t: &BackgroundThresholds,
        codes: &mut ImageGray8,
        near: &[u8],
        work: [usize; 4],
    ) -> Result<(), SegmentError> {
        let [x0, y0, x1, y1] = work;
        self.work = work;
        self.cols = (x1 - x0).div_ceil(TEST_BLOCK_PX);
        self.rows = (y1 - y0).div_ceil(TEST_BLOCK_PX);
        let n = self.cols * self.rows;
        for v in [
            &mut self.tested,
            &mut self.busy,
            &mut self.expanded,
            &mut self.wanted,
        ] {
            v.clear();
            v.resize(n, false);
        }
        let w = frame.width as usize;
        for y in (y0..y1).step_by(COARSE_ROW_STRIDE) {
            if y + COARSE_ROW_STRIDE < y1 {
                model.touch_row(frame, [x0, y + COARSE_ROW_STRIDE, x1]);
            }
            model.classify_in(frame, t, codes, roi(x0, y, x1, y + 1))?;
            let by = (y - y0) / TEST_BLOCK_PX;
            for bx in 0..self.cols {
                let (xa, xb) = self.block_cols(bx);
                let span = y * w + xa..y * w + xb;
                if has_person(&codes.data[span.clone()], &near[span]) {
                    self.busy[by * self.cols + bx] = true;
                }
            }
        }
        while self.queue_neighbours() {
            for by in 0..self.rows {
                let mut bx = 0;
                while bx < self.cols {
                    if !self.wanted[by * self.cols + bx] {
                        bx += 1;
                        continue;
                    }
                    let start = bx;
                    while bx < self.cols && self.wanted[by * self.cols + bx] {
                        bx += 1;
                    }
                    self.test_run(model, frame, t, codes, near, [by, start, bx])?;
                }
            }
        }
        Ok(())
    }

    /// Marks in `wanted` the untested blocks next to (or being) a busy
    /// block not expanded before; whether there was any.
    fn queue_neighbours(&mut self) -> bool {
        self.wanted.fill(false);
        let mut any = false;
        for by in 0..self.rows {
            for bx in 0..self.cols {
                let i = by * self.cols + bx;
                if !self.busy[i] || self.expanded[i] {
                    continue;
                }
                self.expanded[i] = true;
                for ny in by.saturating_sub(1)..(by + 2).min(self.rows) {
                    for nx in bx.saturating_sub(1)..(bx + 2).min(self.cols) {
                        let j = ny * self.cols + nx;
                        if !self.tested[j] {
                            self.wanted[j] = true;
                            any = true;
                        }
                    }
                }
            }
        }
        any
    }

    /// Tests in full the blocks `bx0..bx1` of block row `by` (their coarse
    /// rows are tested already) and notes which hold foreground.
    #[allow(clippy::too_many_arguments)]
    fn test_run(
        &mut self,
        model: &mut BackgroundModel,
        frame: &ImageBgr8,
        t: &BackgroundThresholds,
        codes: &mut ImageGray8,
        near: &[u8],
        [by, bx0, bx1]: [usize; 3],
    ) -> Result<(), SegmentError> {
        let (ya, yb) = self.block_rows(by);
        let xa = self.block_cols(bx0).0;
        let xb = self.block_cols(bx1 - 1).1;
        let coarse = |y: usize| (y - self.work[1]) % COARSE_ROW_STRIDE == 0;
        let mut y = ya;
        while y < yb {
            if coarse(y) {
                y += 1;
                continue;
            }
            let start = y;
            while y < yb && !coarse(y) {
                y += 1;
            }
            // Row y is a coarse row: the next run starts after it.
            if y + 1 < yb {
                model.touch_row(frame, [xa, y + 1, xb]);
            }
            model.classify_in(frame, t, codes, roi(xa, start, xb, y))?;
        }
        let w = frame.width as usize;
        for bx in bx0..bx1 {
            let (ca, cb) = self.block_cols(bx);
            let i = by * self.cols + bx;
            self.tested[i] = true;
            self.busy[i] = (ya..yb).any(|y| {
                let span = y * w + ca..y * w + cb;
                has_person(&codes.data[span.clone()], &near[span])
            });
        }
        Ok(())
    }

    /// Pixel columns `[xa, xb)` of block column `bx`.
    fn block_cols(&self, bx: usize) -> (usize, usize) {
        let xa = self.work[0] + bx * TEST_BLOCK_PX;
        (xa, (xa + TEST_BLOCK_PX).min(self.work[2]))
    }

    /// Pixel rows `[ya, yb)` of block row `by`.
    fn block_rows(&self, by: usize) -> (usize, usize) {
        let ya = self.work[1] + by * TEST_BLOCK_PX;
        (ya, (ya + TEST_BLOCK_PX).min(self.work[3]))
    }

    /// The spans of pixel row `y` (within the work box), left to right:
    /// `(xa, xb, tested)` for each maximal run of block columns alike
    /// (runs rather than blocks, so that the passes over them work on long
    /// slices).
    pub fn spans(&self, y: usize) -> impl Iterator<Item = (usize, usize, bool)> + '_ {
        let by = (y - self.work[1]) / TEST_BLOCK_PX;
        let row = self
            .tested
            .get(by * self.cols..(by + 1) * self.cols)
            .unwrap_or(&[]);
        let mut bx = 0;
        std::iter::from_fn(move || {
            let tested = *row.get(bx)?;
            let start = bx;
            while row.get(bx) == Some(&tested) {
                bx += 1;
            }
            Some((self.block_cols(start).0, self.block_cols(bx - 1).1, tested))
        })
    }

    /// `[x0, y0, x1, y1)` of the tested blocks (empty without any).
    pub fn tested_box(&self) -> [u32; 4] {
        let mut b = [usize::MAX, usize::MAX, 0, 0];
        for by in 0..self.rows {
            for bx in 0..self.cols {
                if self.tested[by * self.cols + bx] {
                    let (xa, xb) = self.block_cols(bx);
                    let (ya, yb) = self.block_rows(by);
                    b = [b[0].min(xa), b[1].min(ya), b[2].max(xb), b[3].max(yb)];
                }
            }
        }
        if b[0] >= b[2] {
            [0, 0, 0, 0]
        } else {
            b.map(|v| v as u32)
        }
    }
}

fn roi(x0: usize, y0: usize, x1: usize, y1: usize) -> [u32; 4] {
    [x0, y0, x1, y1].map(|v| v as u32)
}

/// Whether a span of codes holds person ([`code::is_person`]), or shadow
/// pixels the shadow vote will decide (whose neighbours must then be
/// tested too).
fn has_person(codes: &[u8], near: &[u8]) -> bool {
    codes.iter().zip(near).fold(false, |any, (&c, &n)| {
        any | code::is_person(c, n) | (c == code::VOTE)
    })
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn noisy(base: &[[u8; 3]], w: u32, h: u32, rng: &mut ChaCha8Rng) -> ImageBgr8 {
        let mut f = ImageBgr8::new(w, h);
        for (px, b) in f.data.chunks_exact_mut(3).zip(base) {
            for c in 0..3 {
                px[c] = (b[c] as i32 + rng.random_range(-4..=4)).clamp(0, 255) as u8;
            }
        }
        f
    }

    /// Random scenes: a textured background, rectangles of other colours
    /// (some one to three pixels thin), specks, and a random "near" box.
    /// Every tested pixel has the full test's code, every person pixel on a
    /// coarse row is tested, and every person pixel left untested is more
    /// than a block's side from all the tested person pixels.
    #[test]
    fn tested_blocks_agree_with_the_full_test_and_miss_only_far_thin_parts() {
        let (w, h) = (120u32, 90u32);
        let t = crate::segment::SegmentConfig::default().background_thresholds();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..40 {
            let base: Vec<[u8; 3]> = (0..w * h)
                .map(|_| std::array::from_fn(|_| rng.random_range(40..200)))
                .collect();
            let mut model = BackgroundModel::new(w, h, t.noise_floor);
            for _ in 0..4 {
                model.learn(&noisy(&base, w, h, &mut rng)).expect("learn");
            }
            let mut frame = noisy(&base, w, h, &mut rng);
            for _ in 0..rng.random_range(0..6) {
                let (rw, rh) = if rng.random_bool(0.5) {
                    (rng.random_range(1..40), rng.random_range(1..4))
                } else {
                    (rng.random_range(1..30), rng.random_range(1..50))
                };
                let (x, y) = (rng.random_range(0..w), rng.random_range(0..h));
                let colour: [u8; 3] = std::array::from_fn(|_| rng.random_range(0..=255));
                for yy in y..(y + rh).min(h) {
                    for xx in x..(x + rw).min(w) {
                        frame.set(xx, yy, colour);
                    }
                }
            }
            let mut near = vec![0u8; (w * h) as usize];
            let (nx, ny) = (rng.random_range(0..w), rng.random_range(0..h));
            for y in ny..(ny + 40).min(h) {
                for x in nx..(nx + 50).min(w) {
                    near[(y * w + x) as usize] = 255;
                }
            }
            let mut full = ImageGray8::new(w, h);
            model.classify(&frame, &t, &mut full).expect("full test");
            let x0 = rng.random_range(0..w / 3) as usize;
            let y0 = rng.random_range(0..h / 3) as usize;
            let x1 = rng.random_range(2 * w / 3..=w) as usize;
            let y1 = rng.random_range(2 * h / 3..=h) as usize;
            let mut coarse = ImageGray8::new(w, h);
            let mut blocks = TestedBlocks::default();
            blocks
                .classify(&mut model, &frame, &t, &mut coarse, &near, [x0, y0, x1, y1])
                .expect("coarse test");
            let wu = w as usize;
            let person = |i: usize| code::is_person(full.data[i], near[i]);
            let mut tested = vec![false; wu * h as usize];
            for y in y0..y1 {
                for (xa, xb, t) in blocks.spans(y) {
                    for x in xa..xb {
                        tested[y * wu + x] = t;
                    }
                }
            }
            for y in y0..y1 {
                for x in x0..x1 {
                    let i = y * wu + x;
                    if tested[i] {
                        assert_eq!(coarse.data[i], full.data[i], "code at ({x}, {y})");
                        continue;
                    }
                    if !person(i) {
                        continue;
                    }
                    assert_ne!((y - y0) % COARSE_ROW_STRIDE, 0, "coarse row ({x}, {y})");
                    let r = TEST_BLOCK_PX;
                    for yy in y.saturating_sub(r).max(y0)..(y + r + 1).min(y1) {
                        for xx in x.saturating_sub(r).max(x0)..(x + r + 1).min(x1) {
                            let j = yy * wu + xx;
                            assert!(
                                !(tested[j] && person(j)),
                                "untested ({x}, {y}) near tested person ({xx}, {yy})"
                            );
                        }
                    }
                }
            }
        }
    }
}
