//! Colour classes of the subject (skin, upper clothes, lower clothes,
//! shoes), learnt at the initial frame, and a lookup table that labels any
//! BGR colour with its class in one memory access.

use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::image::ImageGray8;

/// The class of a pixel in the label image ([`PartClass::code`] values).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum PartClass {
    /// Not the person.
    Background = 0,
    /// Face, hands, bare arms.
    Skin = 1,
    /// Upper garment.
    Upper = 2,
    /// Lower garment.
    Lower = 3,
    /// Shoes.
    Shoes = 4,
    /// A person pixel matching no learnt class.
    Unknown = 5,
}

impl PartClass {
    /// The person classes that have a colour model, in table order.
    pub const MODELLED: [PartClass; 4] = [
        PartClass::Skin,
        PartClass::Upper,
        PartClass::Lower,
        PartClass::Shoes,
    ];

    /// The value stored in the label image.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The class of a label-image value (`Unknown` for values out of range).
    pub fn from_code(code: u8) -> PartClass {
        match code {
            0 => PartClass::Background,
            1 => PartClass::Skin,
            2 => PartClass::Upper,
            3 => PartClass::Lower,
            4 => PartClass::Shoes,
            _ => PartClass::Unknown,
        }
    }
}

/// YCrCb box of skin colours (OpenCV's 8-bit YCrCb: Cr, Cb offset by 128).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinRange {
    pub cr_min: u8,
    pub cr_max: u8,
    pub cb_min: u8,
    pub cb_max: u8,
    /// Darker than this luma, chroma is noise: not skin.
    pub y_min: u8,
}

/// OpenCV's 8-bit BGR → YCrCb (ITU-R BT.601, Cr/Cb offset 128).
pub fn bgr_to_ycrcb(bgr: [f32; 3]) -> [f32; 3] {
    let [b, g, r] = bgr;
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    [y, (r - y) * 0.713 + 128.0, (b - y) * 0.564 + 128.0]
}

impl SkinRange {
    /// Whether a colour is inside the box.
    pub fn contains(&self, bgr: [f32; 3]) -> bool {
        let [y, cr, cb] = bgr_to_ycrcb(bgr);
        y >= self.y_min as f32
            && cr >= self.cr_min as f32
            && cr <= self.cr_max as f32
            && cb >= self.cb_min as f32
            && cb <= self.cb_max as f32
    }
}

/// A Gaussian colour model in BGR.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourGaussian {
    pub mean: [f32; 3],
    /// Inverse covariance (symmetric 3×3, row-major).
    pub inv_cov: [[f32; 3]; 3],
    /// ln det of the covariance, for comparing classes of different spread.
    pub ln_det: f32,
    /// Number of samples it was fitted to.
    pub samples: usize,
}

/// Smallest per-channel standard deviation of a class, grey levels: keeps a
/// flat-coloured garment's covariance invertible and tolerates the video
/// codec's noise, which the initial frame alone under-samples.
const MIN_CLASS_SIGMA: f32 = 4.0;
/// Samples beyond this Mahalanobis distance from the first fit are dropped
/// before the refit (3 sigma: the usual outlier cut), so that a few pixels
/// of another part at a garment's edge do not widen its model.
const OUTLIER_SIGMAS: f32 = 3.0;

/// Brightness scales applied to the samples of a shaded surface: the
/// synthetic renderer's diffuse shading spans 0.38 (ambient only) to 1 of
/// the light, and the initial frame's samples from a limb's lit middle sit
/// near the top of that, so the scales reach down to about half.
pub const SHADING_SCALES: [f32; 5] = [0.55, 0.7, 0.85, 1.0, 1.1];

impl ColourGaussian {
    /// Fits mean and covariance to BGR samples, with one outlier-trimming
    /// refit. `None` for fewer than [`MIN_CLASS_SAMPLES`] samples.
    pub fn fit(samples: &[[f32; 3]]) -> Option<ColourGaussian> {
        let first = Self::fit_raw(samples.iter())?;
        let cut = OUTLIER_SIGMAS * OUTLIER_SIGMAS;
        let kept = samples.iter().filter(|s| first.mahalanobis_sq(**s) <= cut);
        Self::fit_raw(kept).or(Some(first))
    }

    /// Like [`ColourGaussian::fit`], for a surface seen under varying
    /// shading: every sample also enters scaled by each of
    /// [`SHADING_SCALES`], so the model stretches along the colour's own
    /// brightness line (a limb's sides turned from the light are darker
    /// than the initial frame's samples across its middle) and stays narrow
    /// across it, where the classes differ.
    pub fn fit_shaded(samples: &[[f32; 3]]) -> Option<ColourGaussian> {
        let first = Self::fit_raw(samples.iter())?;
        let cut = OUTLIER_SIGMAS * OUTLIER_SIGMAS;
        let shaded: Vec<[f32; 3]> = samples
            .iter()
            .filter(|s| first.mahalanobis_sq(**s) <= cut)
            .flat_map(|s| SHADING_SCALES.map(|k| s.map(|v| (v * k).min(255.0))))
            .collect();
        let mut model = Self::fit_raw(shaded.iter()).unwrap_or(first);
        model.samples = first.samples;
        Some(model)
    }

    fn fit_raw<'a>(samples: impl Iterator<Item = &'a [f32; 3]> + Clone) -> Option<ColourGaussian> {
        let n = samples.clone().count();
        if n < MIN_CLASS_SAMPLES {
            return None;
        }
        let mut mean = [0.0f64; 3];
        for s in samples.clone() {
            for c in 0..3 {
                mean[c] += s[c] as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let mut cov = [[0.0f64; 3]; 3];
        for s in samples {
            let d = [0, 1, 2].map(|c| s[c] as f64 - mean[c]);
            for (i, row) in cov.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v += d[i] * d[j];
                }
            }
        }
        let floor = (MIN_CLASS_SIGMA * MIN_CLASS_SIGMA) as f64;
        for (i, row) in cov.iter_mut().enumerate() {
            row.iter_mut().for_each(|v| *v /= n as f64);
            row[i] += floor;
        }
        let (inv, det) = invert3(&cov)?;
        Some(ColourGaussian {
            mean: mean.map(|m| m as f32),
            inv_cov: inv.map(|r| r.map(|v| v as f32)),
            ln_det: det.ln() as f32,
            samples: n,
        })
    }

    /// Squared Mahalanobis distance of a colour.
    pub fn mahalanobis_sq(&self, bgr: [f32; 3]) -> f32 {
        let d = [0, 1, 2].map(|c| bgr[c] - self.mean[c]);
        let mut sum = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                sum += d[i] * self.inv_cov[i][j] * d[j];
            }
        }
        sum
    }
}

/// Fewest samples a class model is fitted from: a 3×3 covariance needs a
/// few dozen pixels to mean anything (a hand at 640×480 has hundreds).
pub const MIN_CLASS_SAMPLES: usize = 20;

fn invert3(m: &[[f64; 3]; 3]) -> Option<([[f64; 3]; 3], f64)> {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    if det <= 0.0 || !det.is_finite() {
        return None;
    }
    let inv_det = 1.0 / det;
    let mut inv = [[0.0; 3]; 3];
    for (i, row) in inv.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            // Cofactor of (j, i): the adjugate is the transposed cofactors.
            let (r0, r1) = ((j + 1) % 3, (j + 2) % 3);
            let (c0, c1) = ((i + 1) % 3, (i + 2) % 3);
            *v = (m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]) * inv_det;
        }
    }
    Some((inv, det))
}

/// Bits kept per channel in the lookup table: 6 bits (steps of 4 grey
/// levels) is below the codec noise and keeps the table at 256 KiB.
const LUT_BITS: u32 = 6;
const LUT_SIDE: usize = 1 << LUT_BITS;
const LUT_SHIFT: u32 = 8 - LUT_BITS;

/// Class of every quantised BGR colour.
#[derive(Clone)]
pub struct ClassLut {
    table: Vec<u8>,
}

impl std::fmt::Debug for ClassLut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ClassLut({} entries)", self.table.len())
    }
}

impl ClassLut {
    /// Builds the table by classifying the centre of every colour cell.
    pub fn build(classify: impl Fn([f32; 3]) -> PartClass) -> ClassLut {
        let mut table = vec![PartClass::Unknown.code(); LUT_SIDE * LUT_SIDE * LUT_SIDE];
        let centre = |i: usize| ((i << LUT_SHIFT) as f32) + ((1 << LUT_SHIFT) as f32 - 1.0) * 0.5;
        for b in 0..LUT_SIDE {
            for g in 0..LUT_SIDE {
                for r in 0..LUT_SIDE {
                    table[(b * LUT_SIDE + g) * LUT_SIDE + r] =
                        classify([centre(b), centre(g), centre(r)]).code();
                }
            }
        }
        ClassLut { table }
    }

    /// Skin by a YCrCb box, everything else unknown (before the initial
    /// frame has taught the subject's colours).
    pub fn from_skin_range(range: &SkinRange) -> ClassLut {
        ClassLut::build(|bgr| {
            if range.contains(bgr) {
                PartClass::Skin
            } else {
                PartClass::Unknown
            }
        })
    }

    /// The class of a BGR pixel.
    #[inline]
    pub fn get(&self, bgr: &[u8]) -> u8 {
        let idx = (((bgr[0] >> LUT_SHIFT) as usize * LUT_SIDE + (bgr[1] >> LUT_SHIFT) as usize)
            * LUT_SIDE)
            + (bgr[2] >> LUT_SHIFT) as usize;
        self.table[idx]
    }
}

/// The learnt colour models of one subject.
#[derive(Debug, Clone, Default)]
pub struct SubjectColours {
    /// Indexed like [`PartClass::MODELLED`]; `None` when the initial frame
    /// gave too few samples of that class (e.g. shoes out of view).
    pub models: [Option<ColourGaussian>; 4],
}

impl SubjectColours {
    /// The most likely modelled class of a colour (smallest
    /// `d² + ln det Σ`, the Gaussian log-likelihood with equal priors), or
    /// `Unknown` when its distance to every model exceeds
    /// `max_mahalanobis`.
    pub fn classify(&self, bgr: [f32; 3], max_mahalanobis: f32) -> PartClass {
        self.classify_among(bgr, max_mahalanobis, |_| true)
    }

    /// Like [`SubjectColours::classify`], among the classes `allowed` passes.
    pub fn classify_among(
        &self,
        bgr: [f32; 3],
        max_mahalanobis: f32,
        allowed: impl Fn(PartClass) -> bool,
    ) -> PartClass {
        let limit = max_mahalanobis * max_mahalanobis;
        let mut best = (f32::INFINITY, PartClass::Unknown);
        for (model, class) in self.models.iter().zip(PartClass::MODELLED) {
            let Some(m) = model.as_ref().filter(|_| allowed(class)) else {
                continue;
            };
            let d_sq = m.mahalanobis_sq(bgr);
            if d_sq > limit {
                continue;
            }
            let score = d_sq + m.ln_det;
            if score < best.0 {
                best = (score, class);
            }
        }
        best.1
    }
}

/// Label value that marks a rim pixel while the rim is relabelled (never a
/// [`PartClass::code`]).
const RIM_MARK: u8 = 255;

/// Relabels the silhouette's rim from the interior next to it. An outline
/// pixel's colour is a mix of the person and the background (the optics'
/// blur, and the codec's chroma at half resolution), and the mix of a blue
/// shirt with warm wood matches the navy trousers, that of navy trousers
/// with wood matches skin. So the pixels within `rim_px` of the outline
/// (`contour`: every outer boundary pixel, as traced) take the most common
/// class among the non-rim person pixels within `rim_px + 1` of them, and
/// keep their own where there is none (a part thinner than the rim).
/// `skin_mask` (255 = skin) follows the changed labels. `scratch` is any
/// buffer, kept by the caller so that no frame allocates.
pub fn relabel_rim(
    contour: &[Vec2],
    rim_px: u32,
    labels: &mut ImageGray8,
    skin_mask: &mut ImageGray8,
    scratch: &mut Vec<RimPixel>,
) {
    scratch.clear();
    if rim_px == 0 || contour.is_empty() {
        return;
    }
    let (w, h) = (labels.width as i64, labels.height as i64);
    let spread = rim_px as i64 - 1;
    // Mark the rim, remembering each rim pixel's own label.
    for p in contour {
        let (cx, cy) = (p.x as i64, p.y as i64);
        for y in (cy - spread).max(0)..=(cy + spread).min(h - 1) {
            for x in (cx - spread).max(0)..=(cx + spread).min(w - 1) {
                let i = (y * w + x) as usize;
                let own = labels.data[i];
                if own != PartClass::Background.code() && own != RIM_MARK {
                    scratch.push(RimPixel {
                        index: i,
                        own,
                        new: own,
                    });
                    labels.data[i] = RIM_MARK;
                }
            }
        }
    }
    // The vote samples the eight compass points one pixel past the rim's
    // width: as good as the whole window on the synthetic recordings, at an
    // eighth of its cost.
    let reach = rim_px as i64 + 1;
    let probes: [(i64, i64); 8] = [
        (reach, 0),
        (-reach, 0),
        (0, reach),
        (0, -reach),
        (reach, reach),
        (-reach, reach),
        (reach, -reach),
        (-reach, -reach),
    ];
    let offsets = probes.map(|(dx, dy)| dy * w + dx);
    let person = PartClass::Skin.code()..=PartClass::Shoes.code();
    for px in scratch.iter_mut() {
        let (cx, cy) = ((px.index as i64) % w, (px.index as i64) / w);
        let mut votes = [0u8; 5];
        let mut vote = |l: u8| {
            if person.contains(&l) {
                votes[l as usize] += 1;
            }
        };
        if cx >= reach && cy >= reach && cx + reach < w && cy + reach < h {
            // Every probe is inside the frame (nearly every rim pixel).
            for off in offsets {
                vote(labels.data[(px.index as i64 + off) as usize]);
            }
        } else {
            for (dx, dy) in probes {
                let (x, y) = (cx + dx, cy + dy);
                if x >= 0 && y >= 0 && x < w && y < h {
                    vote(labels.data[(y * w + x) as usize]);
                }
            }
        }
        // Most votes; the pixel's own class wins a tie (where two parts
        // meet at the outline, e.g. shirt and trousers at the waist's side,
        // any fixed order would push one part's outline into the other's).
        let own_votes = votes.get(px.own as usize).copied().unwrap_or(0);
        let (best, count) =
            votes
                .iter()
                .enumerate()
                .fold((px.own as usize, own_votes), |acc, (class, &n)| {
                    if n > acc.1 {
                        (class, n)
                    } else {
                        acc
                    }
                });
        if count > 0 {
            px.new = best as u8;
        }
    }
    let skin = PartClass::Skin.code();
    for px in scratch.iter() {
        labels.data[px.index] = px.new;
        skin_mask.data[px.index] = if px.new == skin { 255 } else { 0 };
    }
}

/// A pixel of the rim that [`relabel_rim`] relabels: its index in the
/// image, its own class and the class it takes.
#[derive(Debug, Clone, Copy)]
pub struct RimPixel {
    index: usize,
    own: u8,
    new: u8,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(centre: [f32; 3], spread: f32, n: usize) -> Vec<[f32; 3]> {
        // A deterministic lattice around the centre.
        (0..n)
            .map(|k| {
                let f = |m: usize| ((k / m) % 5) as f32 / 2.0 - 1.0;
                [
                    centre[0] + spread * f(1),
                    centre[1] + spread * f(5),
                    centre[2] + spread * f(25),
                ]
            })
            .collect()
    }

    #[test]
    fn gaussian_fit_recovers_mean_and_rejects_far_colours() {
        let g = ColourGaussian::fit(&cloud([40.0, 60.0, 200.0], 10.0, 125)).expect("fit");
        assert!((g.mean[0] - 40.0).abs() < 0.5 && (g.mean[2] - 200.0).abs() < 0.5);
        assert!(g.mahalanobis_sq([40.0, 60.0, 200.0]) < 0.1);
        assert!(g.mahalanobis_sq([200.0, 60.0, 40.0]) > 100.0);
        assert!(ColourGaussian::fit(&cloud([0.0; 3], 1.0, 5)).is_none());
    }

    #[test]
    fn classify_picks_nearest_model_or_unknown() {
        let mut colours = SubjectColours::default();
        colours.models[0] = ColourGaussian::fit(&cloud([120.0, 150.0, 210.0], 8.0, 125));
        colours.models[1] = ColourGaussian::fit(&cloud([180.0, 40.0, 40.0], 8.0, 125));
        colours.models[2] = ColourGaussian::fit(&cloud([40.0, 40.0, 40.0], 8.0, 125));
        assert_eq!(
            colours.classify([122.0, 148.0, 205.0], 4.0),
            PartClass::Skin
        );
        assert_eq!(colours.classify([175.0, 45.0, 38.0], 4.0), PartClass::Upper);
        assert_eq!(colours.classify([42.0, 38.0, 41.0], 4.0), PartClass::Lower);
        assert_eq!(colours.classify([0.0, 250.0, 0.0], 4.0), PartClass::Unknown);
        let lut = ClassLut::build(|c| colours.classify(c, 4.0));
        assert_eq!(lut.get(&[175, 45, 38]), PartClass::Upper.code());
        assert_eq!(lut.get(&[0, 250, 0]), PartClass::Unknown.code());
    }

    #[test]
    fn skin_range_accepts_skin_tones_only() {
        let range = SkinRange {
            cr_min: 133,
            cr_max: 173,
            cb_min: 77,
            cb_max: 127,
            y_min: 40,
        };
        // BGR of light and darker skin, then a blue shirt and grey wall.
        assert!(range.contains([150.0, 180.0, 225.0]));
        assert!(range.contains([60.0, 90.0, 140.0]));
        assert!(!range.contains([200.0, 90.0, 40.0]));
        assert!(!range.contains([180.0, 180.0, 180.0]));
        let lut = ClassLut::from_skin_range(&range);
        assert_eq!(lut.get(&[150, 180, 225]), PartClass::Skin.code());
        assert_eq!(lut.get(&[180, 180, 180]), PartClass::Unknown.code());
    }

    #[test]
    fn ycrcb_matches_opencv_on_grey_and_red() {
        let grey = bgr_to_ycrcb([100.0, 100.0, 100.0]);
        assert!((grey[0] - 100.0).abs() < 0.01 && (grey[1] - 128.0).abs() < 0.01);
        // OpenCV: BGR (0,0,255) → YCrCb (76, 255, 85).
        let red = bgr_to_ycrcb([0.0, 0.0, 255.0]);
        assert!(
            (red[0] - 76.2).abs() < 0.5
                && (red[1] - 255.5).abs() < 1.0
                && (red[2] - 85.0).abs() < 1.0
        );
    }

    /// A 12×10 person: a skin square (left) and an upper-clothes square
    /// (right), whose outline pixels were labelled from mixed colours.
    #[test]
    fn rim_pixels_take_the_class_of_the_interior_next_to_them() {
        let (w, h) = (12u32, 10u32);
        let mut labels = ImageGray8::new(w, h);
        for y in 1..9 {
            for x in 1..11 {
                let class = if x < 6 {
                    PartClass::Skin
                } else {
                    PartClass::Upper
                };
                labels.set(x, y, class.code());
            }
        }
        // Wrong classes on the outline, as a blend with the room gives.
        labels.set(1, 4, PartClass::Lower.code());
        labels.set(10, 5, PartClass::Skin.code());
        labels.set(7, 1, PartClass::Unknown.code());
        let mut contour = Vec::new();
        for x in 1..11 {
            contour.push(Vec2::new(x as f32, 1.0));
            contour.push(Vec2::new(x as f32, 8.0));
        }
        for y in 2..8 {
            contour.push(Vec2::new(1.0, y as f32));
            contour.push(Vec2::new(10.0, y as f32));
        }
        let mut skin = ImageGray8::new(w, h);
        skin.set(10, 5, 255);
        relabel_rim(&contour, 1, &mut labels, &mut skin, &mut Vec::new());
        assert_eq!(labels.get(1, 4), PartClass::Skin.code());
        assert_eq!(labels.get(10, 5), PartClass::Upper.code());
        assert_eq!(labels.get(7, 1), PartClass::Upper.code());
        assert_eq!((skin.get(1, 4), skin.get(10, 5)), (255, 0));
        // The interior and the room are untouched.
        assert_eq!(labels.get(3, 4), PartClass::Skin.code());
        assert_eq!(labels.get(8, 4), PartClass::Upper.code());
        assert_eq!(labels.get(0, 0), PartClass::Background.code());
        // No rim, no change.
        let before = labels.clone();
        relabel_rim(&contour, 0, &mut labels, &mut skin, &mut Vec::new());
        assert_eq!(labels.data, before.data);
    }
}
