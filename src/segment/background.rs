//! Shadow-aware background model after Horprasert, Harwood and Davis (1999,
//! "A statistical approach for real-time robust background subtraction and
//! shadow detection"): per pixel the mean colour E and spread s of the
//! background frames; a new colour I is split into a brightness distortion
//! α (the scale of E closest to I) and a chromaticity distortion CD (the
//! distance of I from the line through E, in units of s). A pixel with the
//! background's chromaticity that is somewhat darker is a cast shadow, not
//! the person.

use super::SegmentError;
use crate::image::{ImageBgr8, ImageGray8};

/// Per-pixel result codes written by [`BackgroundModel::classify`].
pub mod code {
    /// Background (including highlights within range).
    pub const BACKGROUND: u8 = 0;
    /// Background in a cast shadow: same chromaticity, darker.
    pub const SHADOW: u8 = 128;
    /// Foreground (the person, or anything else new).
    pub const FOREGROUND: u8 = 255;
    /// Foreground by the weak thresholds only: person where it continues
    /// the person of the previous frame (hysteresis).
    pub const WEAK: u8 = 192;
    /// A shadow pixel whose chromaticity distortion is above the shadow
    /// vote's threshold: decided by its neighbours
    /// ([`super::super::vote`]), then [`FOREGROUND`] or [`SHADOW`]. Only
    /// with the vote on.
    pub const VOTE: u8 = 160;

    /// Whether a pixel of code `c` is person: strong foreground, or weak
    /// foreground `near` (non-zero) the previous silhouette. Weak
    /// foreground elsewhere is background: camera noise makes much of it.
    /// Without short-circuits, so that loops over rows vectorise.
    #[inline]
    pub fn is_person(c: u8, near: u8) -> bool {
        (c == FOREGROUND) | ((c == WEAK) & (near != 0))
    }
}

/// Thresholds of the per-pixel test (see [`super::SegmentConfig`] for the
/// documented defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackgroundThresholds {
    /// Smallest per-channel spread, grey levels: with one background frame
    /// the measured spread is zero, and camera noise is never below this.
    pub noise_floor: f32,
    /// Chromaticity distortion above this (in spreads) is foreground.
    pub chroma_sigmas: f32,
    /// A pixel darker than this fraction of the background is foreground
    /// even with the background's chromaticity (too dark for a shadow).
    pub shadow_min_brightness: f32,
    /// A pixel brighter than this multiple of the background is foreground.
    pub highlight_max_brightness: f32,
    /// Brightness change within this many spreads is plain background, not
    /// shadow (only changes the reported code).
    pub brightness_sigmas: f32,
    /// The weak chromaticity threshold (spreads), for [`code::WEAK`].
    pub weak_chroma_sigmas: f32,
    /// The weak darkness threshold, for [`code::WEAK`].
    pub weak_shadow_min_brightness: f32,
    /// Shadow pixels with a chromaticity distortion above this (spreads)
    /// are [`code::VOTE`]; 0: none are.
    pub vote_chroma_sigmas: f32,
}

/// Per-pixel background statistics and the planes the test reads.
#[derive(Debug, Clone)]
pub struct BackgroundModel {
    width: u32,
    height: u32,
    frames: u32,
    sum: Vec<[f32; 3]>,
    sum_sq: Vec<[f32; 3]>,
    /// Exact per-pixel mean (kept for slow updates).
    mean: Vec<[f32; 3]>,
    /// The learnt frames' channel sums as integers, while `mean` is their
    /// plain quotient by the frame count (until an update blends a frame
    /// in): [`BackgroundModel::mean_bgr`] then divides them again, the same
    /// f32 division and so the same value, from 6 bytes a pixel where
    /// `mean` takes 12 (the edge refinement reads means at scattered band
    /// pixels, from memory).
    sums_u16: Vec<[u16; 3]>,
    /// Whether `sums_u16` gives the means.
    sums_exact: bool,
    /// The means rounded to grey levels by channel plane (B, G, R), and
    /// the inverse spreads (of the spread codes, see [`SIGMA_CODE_STEPS`])
    /// likewise: a row's values load as vectors, where gathering them from
    /// packed pixels and looking the inverse spreads up cost more than the
    /// test's arithmetic (0.48 → 0.38 ms for a 196x400 box, one core;
    /// 15 bytes a pixel instead of 6, and the pass stays compute-bound).
    planes: [Vec<u8>; 3],
    inv_planes: [Vec<f32>; 3],
    /// `1 / sigma` for each spread code.
    inv_sigma_of_code: [f32; 256],
    noise_floor: f32,
    ready: bool,
}

/// Spreads are stored in quarter grey levels (codes 1..=255, so up to
/// about 64 levels): finer than any threshold built on them needs.
const SIGMA_CODE_STEPS: f32 = 4.0;

/// A background colour within this many spreads of black has no usable
/// brightness ratio (a ratio of noise); such pixels are tested by plain
/// colour distance. Three spreads is the usual "distinguishable from zero".
const DARK_NORM_SIGMAS: f32 = 3.0;

fn sigma_code(sigma: f32) -> u8 {
    (sigma * SIGMA_CODE_STEPS).round().clamp(1.0, 255.0) as u8
}

fn pack(mean: [f32; 3], sigma: [f32; 3]) -> [u8; 6] {
    let m = mean.map(|v| v.round().clamp(0.0, 255.0) as u8);
    let q = sigma.map(sigma_code);
    [m[0], m[1], m[2], q[0], q[1], q[2]]
}

impl BackgroundModel {
    /// An empty model for frames of `width` × `height`.
    pub fn new(width: u32, height: u32, noise_floor: f32) -> BackgroundModel {
        let n = width as usize * height as usize;
        let mut inv_sigma_of_code = [0.0f32; 256];
        for (code, inv) in inv_sigma_of_code.iter_mut().enumerate() {
            *inv = SIGMA_CODE_STEPS / (code.max(1) as f32);
        }
        BackgroundModel {
            width,
            height,
            frames: 0,
            sum: vec![[0.0; 3]; n],
            sum_sq: vec![[0.0; 3]; n],
            mean: vec![[0.0; 3]; n],
            sums_u16: Vec::new(),
            sums_exact: false,
            planes: std::array::from_fn(|_| vec![0; n]),
            inv_planes: std::array::from_fn(|_| vec![0.0; n]),
            inv_sigma_of_code,
            noise_floor,
            ready: false,
        }
    }

    /// Frame size the model was made for.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Number of background frames learnt.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// The background mean colour of pixel `index` (row-major), BGR; zero
    /// before the first classification.
    #[inline]
    pub fn mean_bgr(&self, index: usize) -> [f32; 3] {
        if self.sums_exact {
            let n = self.frames as f32;
            let s = self.sums_u16[index];
            [s[0] as f32 / n, s[1] as f32 / n, s[2] as f32 / n]
        } else {
            self.mean[index]
        }
    }

    /// Adds one background-only frame to the statistics.
    pub fn learn(&mut self, frame: &ImageBgr8) -> Result<(), SegmentError> {
        check_size(frame.width, frame.height, self.width, self.height)?;
        for ((s, q), px) in self
            .sum
            .iter_mut()
            .zip(self.sum_sq.iter_mut())
            .zip(frame.data.chunks_exact(3))
        {
            for c in 0..3 {
                let v = px[c] as f32;
                s[c] += v;
                q[c] += v * v;
            }
        }
        self.frames += 1;
        self.ready = false;
        Ok(())
    }

    /// Computes means and spreads from the learnt frames.
    fn finish(&mut self) -> Result<(), SegmentError> {
        if self.frames == 0 {
            return Err(SegmentError::NoBackground);
        }
        let n = self.frames as f32;
        // Sums of u8 values, exact in f32 (below 2²⁴) and in u16 up to
        // 257 frames.
        self.sums_exact = self.frames as usize * u8::MAX as usize <= u16::MAX as usize;
        if self.sums_exact {
            self.sums_u16.resize(self.sum.len(), [0; 3]);
            for (k, s) in self.sums_u16.iter_mut().zip(&self.sum) {
                *k = s.map(|v| v as u16);
            }
        }
        for (index, ((m, s), q)) in self
            .mean
            .iter_mut()
            .zip(&self.sum)
            .zip(&self.sum_sq)
            .enumerate()
        {
            let mut sigma = [0.0f32; 3];
            for c in 0..3 {
                m[c] = s[c] / n;
                let var = (q[c] / n - m[c] * m[c]).max(0.0);
                sigma[c] = var.sqrt().max(self.noise_floor);
            }
            let k = pack(*m, sigma);
            for c in 0..3 {
                self.planes[c][index] = k[c];
                self.inv_planes[c][index] = self.inv_sigma_of_code[k[3 + c] as usize];
            }
        }
        self.ready = true;
        Ok(())
    }

    /// Classifies every pixel of `frame` into `out` ([`code`] values).
    pub fn classify(
        &mut self,
        frame: &ImageBgr8,
        t: &BackgroundThresholds,
        out: &mut ImageGray8,
    ) -> Result<(), SegmentError> {
        self.classify_in(frame, t, out, [0, 0, self.width, self.height])
    }

    /// Classifies the pixels of `frame` inside `roi` (`[x0, y0, x1, y1)`,
    /// clipped to the frame) into `out`; the rest of `out` is left as it is.
    pub fn classify_in(
        &mut self,
        frame: &ImageBgr8,
        t: &BackgroundThresholds,
        out: &mut ImageGray8,
        roi: [u32; 4],
    ) -> Result<(), SegmentError> {
        check_size(frame.width, frame.height, self.width, self.height)?;
        check_size(out.width, out.height, self.width, self.height)?;
        if !self.ready {
            self.finish()?;
        }
        // The vote's test compiled in only when it is on: the default test
        // then costs what it did before the vote (callgrind: 14 % more
        // instructions in this pass with it compiled in and unused).
        if t.vote_chroma_sigmas > 0.0 {
            self.classify_rows::<true>(frame, t, out, roi);
        } else {
            self.classify_rows::<false>(frame, t, out, roi);
        }
        Ok(())
    }

    /// [`Self::classify_in`]'s pass over the rows, with or without the
    /// shadow vote's test.
    fn classify_rows<const VOTE: bool>(
        &self,
        frame: &ImageBgr8,
        t: &BackgroundThresholds,
        out: &mut ImageGray8,
        roi: [u32; 4],
    ) {
        let chroma_sq = t.chroma_sigmas * t.chroma_sigmas;
        let w = self.width as usize;
        let [x0, y0, x1, y1] = clip_roi(roi, self.width, self.height);
        for y in y0..y1 {
            if y + 1 < y1 {
                self.touch_row(frame, [x0, y + 1, x1]);
            }
            let span = y * w + x0..y * w + x1;
            let out_row = &mut out.data[span.clone()];
            let px_row = &frame.data[span.start * 3..span.end * 3];
            let planes: [&[u8]; 3] = std::array::from_fn(|p| &self.planes[p][span.clone()]);
            let inv_planes: [&[f32]; 3] =
                std::array::from_fn(|p| &self.inv_planes[p][span.clone()]);
            // Lanes of LANES pixels, channels apart (structure of arrays),
            // so that the arithmetic vectorises; the tail pixel by pixel.
            let tail = out_row.len() / LANES * LANES;
            let mut o_chunks = out_row.chunks_exact_mut(LANES);
            let mut p_chunks = px_row.chunks_exact(3 * LANES);
            for (start, (o, px)) in (0..).step_by(LANES).zip((&mut o_chunks).zip(&mut p_chunks)) {
                let (Some(o), Some(px), Some(k)) = (
                    o.first_chunk_mut::<LANES>(),
                    px.first_chunk::<{ 3 * LANES }>(),
                    lanes_of(&planes, start),
                ) else {
                    break;
                };
                let lane = |p: &[f32]| {
                    p.get(start..)
                        .and_then(|q| q.first_chunk::<LANES>())
                        .copied()
                };
                let (Some(ib), Some(ig), Some(ir)) = (
                    lane(inv_planes[0]),
                    lane(inv_planes[1]),
                    lane(inv_planes[2]),
                ) else {
                    break;
                };
                let lanes = Lanes {
                    i: std::array::from_fn(|c| std::array::from_fn(|j| px[3 * j + c] as f32)),
                    e: std::array::from_fn(|c| k[c].map(|v| v as f32)),
                    inv: [ib, ig, ir],
                };
                classify_lanes::<VOTE>(&lanes, t, chroma_sq, o);
            }
            for (j, (o, px)) in o_chunks
                .into_remainder()
                .iter_mut()
                .zip(p_chunks.remainder().chunks_exact(3))
                .enumerate()
            {
                let mean = planes.map(|p| p[tail + j] as f32);
                let inv_sigma = inv_planes.map(|p| p[tail + j]);
                *o = classify_pixel::<VOTE>(
                    [px[0] as f32, px[1] as f32, px[2] as f32],
                    mean,
                    inv_sigma,
                    t,
                    chroma_sq,
                );
            }
        }
    }

    /// Loads one byte of each cache line that the test of the pixels
    /// `x0..x1` of row `y` (clipped) reads, from the frame and the planes,
    /// so that the test finds them in cache when it comes to that row: the
    /// frame is new each time, and its rows' first loads waited on memory
    /// (a third of the test's time, by perf), the hardware prefetcher
    /// catching on only within a row. Plain loads, as prefetch intrinsics
    /// take `unsafe`: they still hold up retirement, but the row's lines
    /// come in together, a row ahead (the stage 1.52 → 1.36 ms per frame,
    /// best of 10 runs, with the run-based moments).
    #[inline]
    pub(crate) fn touch_row(&self, frame: &ImageBgr8, [x0, y, x1]: [usize; 3]) {
        let w = self.width as usize;
        let span = y * w + x0..y * w + x1;
        let mut any = touch_lines(&frame.data, 3 * span.start..3 * span.end, |v| v);
        for (p, q) in self.planes.iter().zip(&self.inv_planes) {
            any |= touch_lines(p, span.clone(), |v| v);
            any |= touch_lines(q, span.clone(), |v| v.to_bits() as u8);
        }
        std::hint::black_box(any);
    }

    /// Blends the current frame into the background mean where `keep_out`
    /// is zero (away from the person), at `rate` per frame, so that slow
    /// lighting drift does not grow into foreground. Spreads stay as learnt.
    pub fn update(
        &mut self,
        frame: &ImageBgr8,
        keep_out: &ImageGray8,
        rate: f32,
    ) -> Result<(), SegmentError> {
        check_size(frame.width, frame.height, self.width, self.height)?;
        check_size(keep_out.width, keep_out.height, self.width, self.height)?;
        if !self.ready {
            self.finish()?;
        }
        self.sums_exact = false;
        for (index, ((m, px), &skip)) in self
            .mean
            .iter_mut()
            .zip(frame.data.chunks_exact(3))
            .zip(&keep_out.data)
            .enumerate()
        {
            if skip != 0 {
                continue;
            }
            for c in 0..3 {
                m[c] += rate * (px[c] as f32 - m[c]);
                self.planes[c][index] = m[c].round().clamp(0.0, 255.0) as u8;
            }
        }
        Ok(())
    }
}

/// Pixels per vectorised step of [`BackgroundModel::classify_in`]: eight
/// f32 lanes fill an AVX register, two SSE ones.
const LANES: usize = 8;

/// The mean planes' bytes of the pixels `start..start + LANES` of a row.
#[inline]
fn lanes_of(planes: &[&[u8]; 3], start: usize) -> Option<[[u8; LANES]; 3]> {
    let lane = |p: &[u8]| {
        p.get(start..)
            .and_then(|q| q.first_chunk::<LANES>())
            .copied()
    };
    Some([lane(planes[0])?, lane(planes[1])?, lane(planes[2])?])
}

/// Colours, background means and inverse spreads of [`LANES`] pixels,
/// by channel.
#[derive(Default)]
struct Lanes {
    i: [[f32; LANES]; 3],
    e: [[f32; LANES]; 3],
    inv: [[f32; LANES]; 3],
}

/// [`classify_pixel`] over the lanes, into `out`.
#[inline]
fn classify_lanes<const VOTE: bool>(
    l: &Lanes,
    t: &BackgroundThresholds,
    chroma_sq: f32,
    out: &mut [u8; LANES],
) {
    for (j, o) in out.iter_mut().enumerate() {
        *o = classify_pixel::<VOTE>(
            [l.i[0][j], l.i[1][j], l.i[2][j]],
            [l.e[0][j], l.e[1][j], l.e[2][j]],
            [l.inv[0][j], l.inv[1][j], l.inv[2][j]],
            t,
            chroma_sq,
        );
    }
}

/// The per-pixel decision: colour `i`, background mean `e` and inverse
/// spreads `inv_sigma`. Written without divisions or early returns (the
/// tests on α are multiplied through by |E'|², and CD² comes from
/// Pythagoras) so that the compiler can vectorise the frame loop.
#[inline]
fn classify_pixel<const VOTE: bool>(
    i: [f32; 3],
    e: [f32; 3],
    inv_sigma: [f32; 3],
    t: &BackgroundThresholds,
    chroma_sq: f32,
) -> u8 {
    // Everything in units of spreads: I' = I/s, E' = E/s.
    let ip = [
        i[0] * inv_sigma[0],
        i[1] * inv_sigma[1],
        i[2] * inv_sigma[2],
    ];
    let ep = [
        e[0] * inv_sigma[0],
        e[1] * inv_sigma[1],
        e[2] * inv_sigma[2],
    ];
    let norm_sq = ep[0] * ep[0] + ep[1] * ep[1] + ep[2] * ep[2];
    let i_sq = ip[0] * ip[0] + ip[1] * ip[1] + ip[2] * ip[2];
    // dot = α |E'|², with α the brightness distortion (the α minimising
    // |I' - α E'|).
    let dot = ip[0] * ep[0] + ip[1] * ep[1] + ip[2] * ep[2];
    // Dark background: plain distance |I' - E'|² = |I'|² - 2 dot + |E'|².
    let dark = norm_sq < DARK_NORM_SIGMAS * DARK_NORM_SIGMAS;
    let dark_fg = i_sq - 2.0 * dot + norm_sq > chroma_sq;
    // CD² |E'|² = |I'|² |E'|² - dot².
    let chroma_fg = i_sq * norm_sq - dot * dot > chroma_sq * norm_sq;
    let too_dark = dot < t.shadow_min_brightness * norm_sq;
    let too_bright = dot > t.highlight_max_brightness * norm_sq;
    // Shadow: (1 - α) |E'| > brightness_sigmas, times |E'|.
    let drop = norm_sq - dot;
    let shadow = drop > 0.0 && drop * drop > t.brightness_sigmas * t.brightness_sigmas * norm_sq;
    let weak_chroma_fg =
        i_sq * norm_sq - dot * dot > t.weak_chroma_sigmas * t.weak_chroma_sigmas * norm_sq;
    let weak_too_dark = dot < t.weak_shadow_min_brightness * norm_sq;
    let fg = if dark {
        dark_fg
    } else {
        chroma_fg | too_dark | too_bright
    };
    let weak = !dark & (weak_chroma_fg | weak_too_dark);
    let shadow = !dark & shadow;
    let vote =
        VOTE && i_sq * norm_sq - dot * dot > t.vote_chroma_sigmas * t.vote_chroma_sigmas * norm_sq;
    if fg {
        code::FOREGROUND
    } else if weak {
        code::WEAK
    } else if shadow & vote {
        code::VOTE
    } else if shadow {
        code::SHADOW
    } else {
        code::BACKGROUND
    }
}

/// Bytes between the loads of [`BackgroundModel::touch_row`]: a cache
/// line.
const CACHE_LINE_BYTES: usize = 64;

/// One byte of each cache line of `bytes[span]` (clipped), or-ed: loads
/// whose only use is to bring the lines into cache.
#[inline]
fn touch_lines<T: Copy>(data: &[T], span: std::ops::Range<usize>, to_byte: impl Fn(T) -> u8) -> u8 {
    let step = (CACHE_LINE_BYTES / std::mem::size_of::<T>()).max(1);
    let end = span.end.min(data.len());
    let mut any = 0u8;
    let mut i = span.start;
    while i < end {
        any |= to_byte(data[i]);
        i += step;
    }
    if span.start < end {
        any |= to_byte(data[end - 1]);
    }
    any
}

/// `roi` clipped to a `width` × `height` frame, as `usize`s; empty when
/// inverted.
pub(crate) fn clip_roi(roi: [u32; 4], width: u32, height: u32) -> [usize; 4] {
    let x1 = roi[2].min(width);
    let y1 = roi[3].min(height);
    let x0 = roi[0].min(x1);
    let y0 = roi[1].min(y1);
    [x0, y0, x1, y1].map(|v| v as usize)
}

fn check_size(w: u32, h: u32, want_w: u32, want_h: u32) -> Result<(), SegmentError> {
    if (w, h) == (want_w, want_h) {
        Ok(())
    } else {
        Err(SegmentError::FrameSize {
            expected: (want_w, want_h),
            got: (w, h),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: BackgroundThresholds = BackgroundThresholds {
        noise_floor: 2.5,
        chroma_sigmas: 5.0,
        shadow_min_brightness: 0.4,
        highlight_max_brightness: 1.3,
        brightness_sigmas: 4.0,
        weak_chroma_sigmas: 2.5,
        weak_shadow_min_brightness: 0.5,
        vote_chroma_sigmas: 0.0,
    };

    fn flat(w: u32, h: u32, bgr: [u8; 3]) -> ImageBgr8 {
        let mut img = ImageBgr8::new(w, h);
        for px in img.data.chunks_exact_mut(3) {
            px.copy_from_slice(&bgr);
        }
        img
    }

    fn one_pixel(bg: [u8; 3], now: [u8; 3]) -> u8 {
        let mut m = BackgroundModel::new(1, 1, T.noise_floor);
        m.learn(&flat(1, 1, bg)).expect("learn");
        let mut out = ImageGray8::new(1, 1);
        m.classify(&flat(1, 1, now), &T, &mut out)
            .expect("classify");
        out.data[0]
    }

    #[test]
    fn vectorised_rows_agree_with_the_per_pixel_test() {
        // 19 px wide: two full lanes of 8 and a tail of 3, per row.
        let (w, h) = (19u32, 3u32);
        let mut bg = ImageBgr8::new(w, h);
        let mut now = ImageBgr8::new(w, h);
        for (k, (b, n)) in bg.data.iter_mut().zip(now.data.iter_mut()).enumerate() {
            *b = (60 + (k / 3 * 37) % 150 + k % 3 * 10) as u8;
            *n = match (k / 3) % 4 {
                0 => *b,
                1 => (*b as u32 * 6 / 10) as u8,
                2 => b.wrapping_add(60),
                _ => (*b as u32 * 2 / 10) as u8,
            };
        }
        let mut m = BackgroundModel::new(w, h, T.noise_floor);
        m.learn(&bg).expect("learn");
        let mut out = ImageGray8::new(w, h);
        m.classify(&now, &T, &mut out).expect("classify");
        let mut seen = std::collections::BTreeSet::new();
        for p in 0..(w * h) as usize {
            let px = &now.data[3 * p..3 * p + 3];
            let want = classify_pixel::<false>(
                [px[0] as f32, px[1] as f32, px[2] as f32],
                m.planes.each_ref().map(|q| q[p] as f32),
                m.inv_planes.each_ref().map(|q| q[p]),
                &T,
                T.chroma_sigmas * T.chroma_sigmas,
            );
            assert_eq!(out.data[p], want, "pixel {p}");
            seen.insert(want);
        }
        assert!(seen.len() >= 3, "codes seen: {seen:?}");
    }

    #[test]
    fn same_colour_is_background() {
        assert_eq!(
            one_pixel([120, 140, 160], [121, 139, 161]),
            code::BACKGROUND
        );
    }

    #[test]
    fn darker_same_chromaticity_is_shadow() {
        // 60 % of the background colour: a soft cast shadow.
        assert_eq!(one_pixel([120, 140, 160], [72, 84, 96]), code::SHADOW);
        // 45 %: shadow by the strong test, foreground by the weak one.
        assert_eq!(one_pixel([120, 140, 160], [54, 63, 72]), code::WEAK);
    }

    #[test]
    fn slight_chroma_change_is_weak_foreground() {
        // About 3.3 spreads off the background's chromaticity line.
        assert_eq!(one_pixel([120, 140, 160], [128, 140, 152]), code::WEAK);
    }

    #[test]
    fn much_darker_is_foreground() {
        // 20 %: dark hair or clothes, not a shadow.
        assert_eq!(one_pixel([120, 140, 160], [24, 28, 32]), code::FOREGROUND);
    }

    #[test]
    fn other_chromaticity_is_foreground_even_at_same_brightness() {
        assert_eq!(
            one_pixel([120, 140, 160], [160, 140, 120]),
            code::FOREGROUND
        );
    }

    #[test]
    fn dark_background_uses_plain_distance() {
        assert_eq!(one_pixel([2, 3, 2], [4, 2, 3]), code::BACKGROUND);
        assert_eq!(one_pixel([2, 3, 2], [60, 50, 70]), code::FOREGROUND);
    }

    #[test]
    fn spread_from_several_frames_tolerates_flicker() {
        // A pixel that flickers by ±20 levels in the background frames is
        // not foreground when it flickers again.
        let mut m = BackgroundModel::new(1, 1, T.noise_floor);
        for v in [100u8, 140, 100, 140] {
            m.learn(&flat(1, 1, [v, v, 120])).expect("learn");
        }
        let mut out = ImageGray8::new(1, 1);
        m.classify(&flat(1, 1, [140, 100, 120]), &T, &mut out)
            .expect("classify");
        assert_ne!(out.data[0], code::FOREGROUND);
        // One frame only: the same change is foreground.
        assert_eq!(
            one_pixel([120, 120, 120], [140, 100, 120]),
            code::FOREGROUND
        );
    }

    #[test]
    fn errors_without_background_and_on_size_mismatch() {
        let mut m = BackgroundModel::new(4, 4, T.noise_floor);
        let mut out = ImageGray8::new(4, 4);
        assert!(matches!(
            m.classify(&flat(4, 4, [0, 0, 0]), &T, &mut out),
            Err(SegmentError::NoBackground)
        ));
        assert!(matches!(
            m.learn(&flat(5, 4, [0, 0, 0])),
            Err(SegmentError::FrameSize { .. })
        ));
    }

    /// The means from the integer sums are the stored f32 means, bit for
    /// bit, for frame counts with non-terminating quotients; after an
    /// update they are the updated ones.
    #[test]
    fn means_from_sums_equal_the_stored_means() {
        let (w, h) = (13u32, 7u32);
        for frames in [1u32, 3, 7, 15, 29, 257, 258] {
            let mut m = BackgroundModel::new(w, h, T.noise_floor);
            for f in 0..frames {
                let mut img = ImageBgr8::new(w, h);
                for (k, v) in img.data.iter_mut().enumerate() {
                    *v = ((k * 37 + f as usize * 101) % 256) as u8;
                }
                m.learn(&img).expect("learn");
            }
            m.finish().expect("finish");
            assert_eq!(m.sums_exact, frames <= 257, "{frames} frames");
            for i in 0..(w * h) as usize {
                let got = m.mean_bgr(i).map(f32::to_bits);
                assert_eq!(
                    got,
                    m.mean[i].map(f32::to_bits),
                    "{frames} frames, pixel {i}"
                );
            }
            m.update(&flat(w, h, [9, 99, 199]), &ImageGray8::new(w, h), 0.5)
                .expect("update");
            for i in 0..(w * h) as usize {
                assert_eq!(m.mean_bgr(i), m.mean[i], "updated pixel {i}");
            }
        }
    }

    #[test]
    fn update_follows_slow_drift_outside_the_person_only() {
        let mut m = BackgroundModel::new(2, 1, T.noise_floor);
        m.learn(&flat(2, 1, [100, 100, 100])).expect("learn");
        let mut person = ImageGray8::new(2, 1);
        person.data[1] = 255;
        let drifted = flat(2, 1, [104, 100, 100]);
        for _ in 0..50 {
            m.update(&drifted, &person, 0.1).expect("update");
        }
        assert!((m.mean[0][0] - 104.0).abs() < 0.1);
        assert_eq!(m.planes[0][0], 104);
        assert_eq!(m.mean[1][0], 100.0);
    }
}
