//! Image moments of a binary mask: area, centroid and principal axis of
//! inertia (seed step 2a).

use glam::Vec2;

use crate::image::ImageGray8;

/// Area, centroid and principal axis of the set pixels of a mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapeMoments {
    /// Number of set pixels.
    pub area_px: u64,
    /// Mean of the pixel centres, `(x + 0.5, y + 0.5)`: image coordinates
    /// have their origin at the top-left pixel's corner, as in init.json
    /// (README, File formats).
    pub centroid_in_image: Vec2,
    /// Angle of the major axis from the image's up direction, in degrees,
    /// in (-90, 90]; positive when the axis's upper end leans to image +x.
    /// 0 for an upright person.
    pub axis_deg: f32,
    /// Unit vector along the major axis pointing to its upper end (image y
    /// down, so an upright axis is `(0, -1)`).
    pub axis_up_in_image: Vec2,
    /// Standard deviation of the pixels along the major axis, pixels.
    pub major_sigma_px: f32,
    /// Standard deviation across the major axis, pixels.
    pub minor_sigma_px: f32,
}

/// Moments of the pixels of `mask` that are non-zero, or `None` for an
/// empty mask. Sums are exact integers; only the final division is float.
pub fn shape_moments(mask: &ImageGray8) -> Option<ShapeMoments> {
    shape_moments_in(mask, [0, 0, mask.width, mask.height])
}

/// Like [`shape_moments`], counting only the pixels inside `bbox`
/// (`[x0, y0, x1, y1)`, clipped to the mask): the same result when every set
/// pixel lies inside it.
pub fn shape_moments_in(mask: &ImageGray8, bbox: [u32; 4]) -> Option<ShapeMoments> {
    let width = mask.width as usize;
    if width == 0 {
        return None;
    }
    let [x0, y0, x1, y1] = super::background::clip_roi(bbox, mask.width, mask.height);
    let mut sums = MomentSums::default();
    for y in y0..y1 {
        sums.add_row(&mask.data[y * width + x0..y * width + x1], x0, y);
    }
    sums.shape()
}

/// Exact raw moment sums of set pixels, accumulated row by row (so that a
/// pass over a mask's rows doing other work can gather them too).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MomentSums {
    m00: u64,
    m10: u64,
    m01: u64,
    m20: u128,
    m11: u128,
    m02: u128,
}

impl MomentSums {
    /// Adds the set pixels of `row`, the pixels `x0..` of image row `y`.
    #[inline]
    pub fn add_row(&mut self, row: &[u8], x0: usize, y: usize) {
        for_each_set_run(row, |a, b| self.add_run(x0 + a, x0 + b, y));
    }

    /// Adds the pixels `xa..xb` of image row `y`, all set: closed forms of
    /// the sums over the run, the same integers as pixel by pixel (a
    /// silhouette row is a few long runs, and the per-pixel sums took u64
    /// lanes, two to an SSE2 register).
    #[inline]
    pub fn add_run(&mut self, xa: usize, xb: usize, y: usize) {
        if xa >= xb {
            return;
        }
        let (a, b, y) = (xa as u64, xb as u64, y as u64);
        let n = b - a;
        // Σx over a..b, and Σx² as the difference of the sums below b and a.
        let sx = (a + b - 1) * n / 2;
        let squares_below = |k: u64| k.saturating_sub(1) * k * (2 * k).saturating_sub(1) / 6;
        let sxx = squares_below(b) - squares_below(a);
        self.m00 += n;
        self.m10 += sx;
        self.m01 += n * y;
        self.m20 += sxx as u128;
        self.m11 += (sx * y) as u128;
        self.m02 += (n * y * y) as u128;
    }

    /// Area, centroid and axes of the pixels added, or `None` for none.
    pub fn shape(&self) -> Option<ShapeMoments> {
        let MomentSums {
            m00,
            m10,
            m01,
            m20,
            m11,
            m02,
        } = *self;
        if m00 == 0 {
            return None;
        }
        let n = m00 as f64;
        let cx = m10 as f64 / n;
        let cy = m01 as f64 / n;
        // Central second moments; the +0.5 pixel-centre shift cancels in them.
        let mu20 = m20 as f64 / n - cx * cx;
        let mu02 = m02 as f64 / n - cy * cy;
        let mu11 = m11 as f64 / n - cx * cy;
        let (axis_deg, axis_up) = axis_from_central_moments(mu20, mu11, mu02);
        let half_trace = 0.5 * (mu20 + mu02);
        let root = (0.25 * (mu20 - mu02).powi(2) + mu11 * mu11).sqrt();
        Some(ShapeMoments {
            area_px: m00,
            centroid_in_image: Vec2::new((cx + 0.5) as f32, (cy + 0.5) as f32),
            axis_deg,
            axis_up_in_image: axis_up,
            major_sigma_px: (half_trace + root).max(0.0).sqrt() as f32,
            minor_sigma_px: (half_trace - root).max(0.0).sqrt() as f32,
        })
    }
}

/// Calls `f(a, b)` for each maximal run `a..b` of non-zero bytes of `row`,
/// left to right. Eight bytes at a time where they are all zero or all
/// non-zero (the long runs inside and outside a silhouette), bytewise
/// around the changes.
#[inline]
pub fn for_each_set_run(row: &[u8], mut f: impl FnMut(usize, usize)) {
    const WORD: usize = 8;
    const LOW_BITS: u64 = u64::from_ne_bytes([0x01; WORD]);
    const HIGH_BITS: u64 = u64::from_ne_bytes([0x80; WORD]);
    let mut start: Option<usize> = None;
    let mut x = 0;
    while x < row.len() {
        if let Some(chunk) = row.get(x..x + WORD).and_then(|c| c.first_chunk::<WORD>()) {
            let word = u64::from_ne_bytes(*chunk);
            // The usual "has a zero byte" test, exact as a yes/no.
            let has_zero = word.wrapping_sub(LOW_BITS) & !word & HIGH_BITS != 0;
            let skip = if start.is_some() {
                !has_zero
            } else {
                word == 0
            };
            if skip {
                x += WORD;
                continue;
            }
        }
        let end = (x + WORD).min(row.len());
        for (i, &v) in row[x..end].iter().enumerate() {
            match (start, v != 0) {
                (None, true) => start = Some(x + i),
                (Some(a), false) => {
                    f(a, x + i);
                    start = None;
                }
                _ => {}
            }
        }
        x = end;
    }
    if let Some(a) = start {
        f(a, row.len());
    }
}

/// Major-axis angle from the normalised central moments (image y down):
/// `(axis_deg, unit vector to the upper end)`, conventions as in
/// [`ShapeMoments`].
pub fn axis_from_central_moments(mu20: f64, mu11: f64, mu02: f64) -> (f32, Vec2) {
    // Orientation of the major axis measured from +x toward +y (down).
    let theta = 0.5 * (2.0 * mu11).atan2(mu20 - mu02);
    let (mut ux, mut uy) = (theta.cos(), theta.sin());
    // Point the axis at its upper end; a horizontal axis points to -x so the
    // angle lands on +90 rather than -90.
    if uy > 0.0 || (uy == 0.0 && ux > 0.0) {
        ux = -ux;
        uy = -uy;
    }
    let mut axis_deg = ux.atan2(-uy).to_degrees();
    if axis_deg <= -90.0 {
        axis_deg += 180.0;
    }
    (axis_deg as f32, Vec2::new(ux as f32, uy as f32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::cv::test_draw;

    #[test]
    fn empty_mask_has_no_moments() {
        assert_eq!(shape_moments(&ImageGray8::new(8, 8)), None);
        assert_eq!(shape_moments(&ImageGray8::new(0, 0)), None);
    }

    #[test]
    fn single_pixel_centroid_is_the_pixel_centre() {
        let mut m = ImageGray8::new(5, 4);
        m.set(3, 1, 255);
        let s = shape_moments(&m).expect("one pixel");
        assert_eq!(s.area_px, 1);
        assert_eq!(s.centroid_in_image, Vec2::new(3.5, 1.5));
    }

    #[test]
    fn disc_centroid_is_its_centre() {
        let mut m = ImageGray8::new(64, 48);
        test_draw::disc(&mut m, 30, 20, 12);
        let s = shape_moments(&m).expect("disc");
        // A filled raster disc of radius 12 has about pi*r^2 pixels.
        let expected_area = std::f32::consts::PI * 12.0 * 12.0;
        assert!(
            (s.area_px as f32 - expected_area).abs() < 0.08 * expected_area,
            "area {}",
            s.area_px
        );
        assert!((s.centroid_in_image - Vec2::new(30.5, 20.5)).length() < 0.01);
        // Isotropic: both spreads equal.
        assert!((s.major_sigma_px - s.minor_sigma_px).abs() < 0.2);
    }

    #[test]
    fn ellipse_axis_matches_drawn_angle() {
        // OpenCV's angle turns the first axis from +x toward +y (down).
        for drawn_deg in [0.0f64, 17.0, 30.0, 45.0, 72.5, 90.0, 110.0, 135.0, 160.0] {
            let mut m = ImageGray8::new(200, 200);
            test_draw::ellipse(&mut m, 100, 90, 70, 25, drawn_deg);
            let s = shape_moments(&m).expect("ellipse");
            assert!((s.centroid_in_image - Vec2::new(100.5, 90.5)).length() < 0.1);
            // The major axis at drawn_deg from +x: from up it is drawn_deg - 90
            // (clockwise on screen, toward +x), folded into (-90, 90].
            let mut expected = drawn_deg - 90.0;
            if expected <= -90.0 {
                expected += 180.0;
            }
            let err = (s.axis_deg as f64 - expected + 90.0).rem_euclid(180.0) - 90.0;
            assert!(
                err.abs() < 0.5,
                "drawn {drawn_deg}: axis {} expected {expected}",
                s.axis_deg
            );
            assert!(s.major_sigma_px > 2.0 * s.minor_sigma_px);
        }
    }

    #[test]
    fn upright_bar_has_zero_axis_and_points_up() {
        let mut m = ImageGray8::new(40, 100);
        for y in 10..90 {
            for x in 15..25 {
                m.set(x, y, 255);
            }
        }
        let s = shape_moments(&m).expect("bar");
        assert!(s.axis_deg.abs() < 1e-3);
        assert!((s.axis_up_in_image - Vec2::new(0.0, -1.0)).length() < 1e-4);
    }

    #[test]
    fn leaning_right_is_positive() {
        // A diagonal line whose top is at the right: x grows as y shrinks.
        let mut m = ImageGray8::new(100, 100);
        for i in 10..90u32 {
            m.set(i, 99 - i, 255);
        }
        let s = shape_moments(&m).expect("line");
        assert!((s.axis_deg - 45.0).abs() < 0.5, "axis {}", s.axis_deg);
        assert!(s.axis_up_in_image.x > 0.0 && s.axis_up_in_image.y < 0.0);
    }

    /// The run sums equal the per-pixel sums on random rows (few and many
    /// changes, any non-zero value, any offset and length).
    #[test]
    fn run_sums_equal_pixel_sums_on_random_rows() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..3000 {
            let len = rng.random_range(0..90);
            let x0 = rng.random_range(0..3000);
            let y = rng.random_range(0..3000);
            let p_change = [0.02, 0.2, 0.7][rng.random_range(0..3)];
            let mut on = rng.random_bool(0.5);
            let row: Vec<u8> = (0..len)
                .map(|_| {
                    if rng.random_bool(p_change) {
                        on = !on;
                    }
                    if on {
                        rng.random_range(1..=255)
                    } else {
                        0
                    }
                })
                .collect();
            let mut runs = MomentSums::default();
            runs.add_row(&row, x0, y);
            let mut pixels = MomentSums::default();
            for (i, &v) in row.iter().enumerate() {
                if v != 0 {
                    let (x, y) = ((x0 + i) as u64, y as u64);
                    pixels.m00 += 1;
                    pixels.m10 += x;
                    pixels.m01 += y;
                    pixels.m20 += (x * x) as u128;
                    pixels.m11 += (x * y) as u128;
                    pixels.m02 += (y * y) as u128;
                }
            }
            assert_eq!(runs, pixels, "row {row:?} at x0 {x0}");
            let mut covered = vec![0u8; len];
            let mut last_end = None;
            for_each_set_run(&row, |a, b| {
                assert!(a < b && last_end.is_none_or(|e| e < a), "run {a}..{b}");
                covered[a..b].fill(1);
                last_end = Some(b);
            });
            let set: Vec<u8> = row.iter().map(|&v| (v != 0) as u8).collect();
            assert_eq!(covered, set, "row {row:?}");
        }
    }
}
