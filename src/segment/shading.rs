//! The shaded sides of the body. A limb turned from the light darkens
//! towards its far edge, down to the ambient share of its colour; where the
//! wall behind has the same chromaticity (skin before warm wood), the
//! per-pixel test calls that strip a cast shadow, and the edge refinement,
//! which mixes the lit colour inside with the wall's, calls it background.
//! The silhouette then ends a few pixels short on the dark side of every
//! hand, the face and the neck.
//!
//! A cast shadow and a shaded side differ in their outer end: a soft
//! shadow's penumbra brightens over many pixels, while the body's own edge
//! returns to the wall's brightness within the optics' blur, a pixel or
//! two. So, from each point of the outline, the brightness ratio to the
//! background is read outwards along the image axis nearest the outline's
//! normal; a strip at least [`MIN_DEPTH`] darker than the wall that ends
//! sharply within `max_px` is the person, up to where it has brightened
//! half-way back to the wall (its edge at half coverage, as in
//! [`super::edge`]).

use glam::Vec2;

use super::background::{code, BackgroundModel};
use crate::image::{ImageBgr8, ImageGray8};

/// A strip is at least this much darker than the wall at its darkest
/// (a fifth of its brightness): far above the noise of the ratio (about
/// 0.015 for a wall of 200 grey levels and noise of 3) and above the
/// darkening that the optics' blur spreads just outside a lit body.
pub const MIN_DEPTH: f32 = 0.2;
/// The strip is at least this long (pixels): the blurred edge of a dark
/// garment darkens one or two pixels outside it, which the edge refinement
/// has already decided; 3 is what measured best of 2–4 on the warm-wood
/// recording without adding pixels on the others.
pub const MIN_LEN_PX: usize = 3;
/// At the strip's end the brightness rises by at least this share of the
/// strip's depth in one pixel: a soft shadow's penumbra (the renderer's box
/// blur spans a dozen pixels at 480 rows) rises by a tenth at most.
pub const SHARP_END_SHARE: f32 = 1.0 / 3.0;
/// Points of the outline this many steps either side give its tangent: a
/// 4-pixel chord, past the staircase of single steps.
const TANGENT_STEPS: usize = 2;
/// A background colour closer to black than this (squared norm, grey
/// levels²) has no usable brightness ratio.
const DARK_NORM_SQ: f32 = 20.0 * 20.0;

/// Length (pixels) of the body's shaded side at the start of an outward
/// profile of brightness ratios to the background (`ratio[0]` the first
/// pixel outside the silhouette), or `None` when the profile does not show
/// one within `max_px`. `ratio` should hold `max_px + 1` values, fewer
/// where the profile met the frame's edge or the silhouette.
pub fn shaded_side_len(ratio: &[f32], max_px: usize) -> Option<usize> {
    let darkest = ratio
        .iter()
        .take(max_px)
        .copied()
        .fold(f32::INFINITY, f32::min);
    if darkest.is_nan() || darkest > 1.0 - MIN_DEPTH {
        return None;
    }
    let half_way = 0.5 * (darkest + 1.0);
    // The strip's last pixel still darker than half-way back to the wall;
    // the next one is the wall's.
    let last = ratio.iter().take(max_px + 1).rposition(|&r| r < half_way)?;
    let next = *ratio.get(last + 1)?;
    let sharp = next - ratio[last] >= SHARP_END_SHARE * (1.0 - darkest);
    (last < max_px && last + 1 >= MIN_LEN_PX && sharp).then_some(last + 1)
}

/// Reusable buffers of [`ShadedSides::extend`].
#[derive(Debug, Default)]
pub struct ShadedSides {
    ratio: Vec<f32>,
    added: Vec<usize>,
}

impl ShadedSides {
    /// Adds to `silhouette` (255 = person) the shaded sides found outwards
    /// of `outline` (closed, 8-connected pixel centres, such as the outer
    /// contour of the silhouette before its edge refinement by `band_px`;
    /// the search starts `2 band_px + 1` inside it), at most `max_px` wide,
    /// and holding a pixel that the per-pixel test (`codes`, see [`code`])
    /// called shadow: elsewhere the edge refinement's decision stands (the
    /// dark side of a garment of another colour than the wall's is no
    /// shadow to the per-pixel test, and where the refinement dropped it,
    /// it was a blend of more wall than garment). Returns the box
    /// `[x0, y0, x1, y1)` of the pixels added, `None` without.
    #[allow(clippy::too_many_arguments)]
    pub fn extend(
        &mut self,
        frame: &ImageBgr8,
        background: &BackgroundModel,
        codes: &ImageGray8,
        outline: &[Vec2],
        band_px: u32,
        max_px: u32,
        silhouette: &mut ImageGray8,
    ) -> Option<[u32; 4]> {
        let n = outline.len();
        if max_px == 0 || n < 2 * TANGENT_STEPS + 1 {
            return None;
        }
        let (w, h) = (frame.width as i32, frame.height as i32);
        // The outward side of the tangent: outlines of either turning
        // sense.
        let turning = signed_area(outline).signum();
        self.added.clear();
        for k in 0..n {
            let tangent = outline[(k + TANGENT_STEPS) % n] - outline[(k + n - TANGENT_STEPS) % n];
            // Outward normal, with y pointing down the image.
            let normal = Vec2::new(tangent.y, -tangent.x) * turning;
            let step = if normal.x.abs() >= normal.y.abs() {
                (normal.x.signum() as i32, 0)
            } else {
                (0, normal.y.signum() as i32)
            };
            let p = outline[k];
            let (px, py) = (p.x.round() as i32, p.y.round() as i32);
            // The index of the pixel `j` steps from the outline point, if
            // it is in the frame.
            let at = |j: i32| {
                let (x, y) = (px + j * step.0, py + j * step.1);
                (x >= 0 && y >= 0 && x < w && y < h).then(|| (y * w + x) as usize)
            };
            let inside = |j: i32| at(j).is_some_and(|i| silhouette.data[i] != 0);
            // A strip holds a shadow code, and lies between the search's
            // start and its farthest end (see below): most of the outline
            // has none there and costs only these byte reads.
            let back = 2 * band_px as i32 + 1;
            let reach = (band_px + 2 + max_px) as i32;
            if !(-back..=reach).any(|j| at(j).is_some_and(|i| codes.data[i] == code::SHADOW)) {
                continue;
            }
            // From inside the first outline to the refined edge, which the
            // refinement may have moved by the band either way.
            if !inside(-back) {
                continue;
            }
            let Some(first) = (1 - back..=reach - max_px as i32).find(|&j| !inside(j)) else {
                continue;
            };
            self.ratio.clear();
            let mut dark = false;
            for j in first..=first + max_px as i32 {
                let Some(i) = at(j).filter(|_| !inside(j)) else {
                    break;
                };
                let e = background.mean_bgr(i);
                let e_sq = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
                if e_sq < DARK_NORM_SQ {
                    dark = true;
                    break;
                }
                let c = &frame.data[3 * i..3 * i + 3];
                let dot = c[0] as f32 * e[0] + c[1] as f32 * e[1] + c[2] as f32 * e[2];
                self.ratio.push(dot / e_sq);
            }
            if dark {
                continue;
            }
            let Some(len) = shaded_side_len(&self.ratio, max_px as usize) else {
                continue;
            };
            // Every pixel of the strip was read above, so it is in the frame.
            let strip = (first..first + len as i32).filter_map(at);
            if strip.clone().any(|i| codes.data[i] == code::SHADOW) {
                self.added.extend(strip);
            }
        }
        // Set only now, so that no profile reads another's additions.
        let mut added_box: Option<[u32; 4]> = None;
        for &i in &self.added {
            silhouette.data[i] = 255;
            let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
            let b = added_box.get_or_insert([x, y, x + 1, y + 1]);
            *b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
        }
        added_box
    }
}

/// Twice the signed area of a closed polygon (positive for a clockwise
/// turn on screen, y down).
fn signed_area(points: &[Vec2]) -> f32 {
    let n = points.len();
    (0..n)
        .map(|k| {
            let (a, b) = (points[k], points[(k + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dark_strip_with_a_sharp_end_is_the_body() {
        // The hand's dark side measured on the warm-wood recording: down to
        // 0.60 of the wall, back to it in one pixel.
        let ratio = [0.96, 0.89, 0.78, 0.65, 0.60, 0.73, 0.95, 1.03];
        assert_eq!(shaded_side_len(&ratio, 7), Some(6));
    }

    #[test]
    fn a_soft_shadow_is_not() {
        // A penumbra brightening by 0.05 a pixel.
        let ratio = [0.6, 0.6, 0.62, 0.67, 0.72, 0.77, 0.82, 0.87];
        assert_eq!(shaded_side_len(&ratio, 7), None);
    }

    #[test]
    fn faint_short_or_long_strips_are_not() {
        // Not dark enough.
        assert_eq!(shaded_side_len(&[0.9, 0.85, 0.88, 1.0, 1.0], 7), None);
        // One blurred pixel outside a dark garment.
        assert_eq!(shaded_side_len(&[0.6, 1.0, 1.0, 1.0], 7), None);
        // Wider than allowed.
        let long = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0];
        assert_eq!(shaded_side_len(&long, 7), None);
        // Ends where the profile ends (the frame's edge): no sharp end seen.
        assert_eq!(shaded_side_len(&[0.5, 0.5, 0.5], 7), None);
    }

    fn frame_and_model(
        w: u32,
        h: u32,
        wall: [u8; 3],
        draw: impl Fn(u32, u32) -> Option<[u8; 3]>,
    ) -> (ImageBgr8, BackgroundModel) {
        let mut empty = ImageBgr8::new(w, h);
        for p in empty.data.chunks_exact_mut(3) {
            p.copy_from_slice(&wall);
        }
        let mut model = BackgroundModel::new(w, h, 3.0);
        model.learn(&empty).expect("learn");
        let mut frame = empty.clone();
        // The model's means are computed on first use.
        let t = super::super::SegmentConfig::default().background_thresholds();
        let mut codes = ImageGray8::new(w, h);
        model.classify(&empty, &t, &mut codes).expect("classify");
        for y in 0..h {
            for x in 0..w {
                if let Some(c) = draw(x, y) {
                    let i = 3 * (y * w + x) as usize;
                    frame.data[i..i + 3].copy_from_slice(&c);
                }
            }
        }
        (frame, model)
    }

    fn square_outline(x0: i32, y0: i32, x1: i32, y1: i32) -> Vec<Vec2> {
        let mut v = Vec::new();
        v.extend((x0..x1).map(|x| Vec2::new(x as f32, y0 as f32)));
        v.extend((y0..y1).map(|y| Vec2::new(x1 as f32, y as f32)));
        v.extend((x0 + 1..=x1).rev().map(|x| Vec2::new(x as f32, y1 as f32)));
        v.extend((y0 + 1..=y1).rev().map(|y| Vec2::new(x0 as f32, y as f32)));
        v
    }

    #[test]
    fn the_dark_side_of_a_square_is_added_on_that_side_only() {
        // A lit square x 10..=19 whose right side goes on dark for 4 more
        // columns (20..=23), on a wall of the same chromaticity.
        let wall = [80, 110, 160];
        let dark = [48, 66, 96];
        let (frame, mut model) = frame_and_model(40, 30, wall, |x, y| match (x, y) {
            (10..=19, 8..=21) => Some([130, 160, 210]),
            (20..=23, 8..=21) => Some(dark),
            _ => None,
        });
        let mut sil = ImageGray8::new(40, 30);
        for y in 8..=21 {
            for x in 10..=19 {
                sil.data[y * 40 + x] = 255;
            }
        }
        let outline = square_outline(10, 8, 19, 21);
        let mut sides = ShadedSides::default();
        let mut codes = ImageGray8::new(40, 30);
        let t = super::super::SegmentConfig::default().background_thresholds();
        model.classify(&frame, &t, &mut codes).expect("classify");
        assert_eq!(codes.data[15 * 40 + 22], code::SHADOW);
        let added = sides.extend(&frame, &model, &codes, &outline, 0, 7, &mut sil);
        // Rows 10..=19 (the corners' tangents turn) gain columns 20..=23,
        // maybe rows 8, 9, 20, 21 too.
        let [x0, y0, x1, y1] = added.expect("added");
        assert!([x0, x1] == [20, 24] && y0 <= 10 && y1 >= 20, "{added:?}");
        for y in 10..=19 {
            for x in 20..=23 {
                assert_eq!(sil.data[y * 40 + x], 255, "({x}, {y})");
            }
            assert_eq!(sil.data[y * 40 + 24], 0);
            assert_eq!(sil.data[y * 40 + 9], 0, "the lit side gains nothing");
        }
        // Either turning sense of the outline gives the same.
        let mut sil2 = ImageGray8::new(40, 30);
        for y in 8..=21 {
            for x in 10..=19 {
                sil2.data[y * 40 + x] = 255;
            }
        }
        let reversed: Vec<Vec2> = outline.iter().rev().copied().collect();
        sides.extend(&frame, &model, &codes, &reversed, 0, 7, &mut sil2);
        assert_eq!(sil.data, sil2.data);
        // Where the per-pixel test saw no shadow, nothing is added.
        let mut sil3 = sil2.clone();
        let no_shadow = ImageGray8::new(40, 30);
        for y in 8..=21 {
            for x in 20..=23 {
                sil3.data[y * 40 + x] = 0;
            }
        }
        let added = sides.extend(&frame, &model, &no_shadow, &outline, 0, 7, &mut sil3);
        assert_eq!(added, None);
    }
}
