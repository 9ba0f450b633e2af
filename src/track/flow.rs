//! Pyramidal Lucas–Kanade optical flow (OpenCV's `calcOpticalFlowPyrLK`)
//! of a few points, checked forward–backward. OpenCV types stay here.

use std::ops::Range;

use glam::Vec2;
use opencv::boxed_ref::BoxedRef;
use opencv::core::{
    Mat, Point2f, Size, TermCriteria, TermCriteria_Type, ToInputArray, Vec3b, Vector,
};
use opencv::prelude::{MatTrait, MatTraitConst};
use opencv::{imgproc, video};

use super::TrackError;
use crate::image::{ImageBgr8, ImageGray8};

/// Lucas–Kanade parameters (see [`super::TrackConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowParams {
    pub window_px: u32,
    pub pyramid_levels: u32,
    pub max_iterations: u32,
    pub epsilon_px: f64,
    pub max_forward_backward_px: f32,
}

/// One point's flow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowPoint {
    /// Where the point went, pixels (its old position when rejected).
    pub point_in_image: Vec2,
    /// Found forward and backward, and back within the allowed error.
    pub ok: bool,
    /// Distance between the start and the backward flow's end, pixels
    /// (infinite when either direction failed).
    pub forward_backward_px: f32,
}

/// BT.601 luma weights (OpenCV's `COLOR_BGR2GRAY`): blue, green, red.
#[cfg(test)]
const LUMA_BGR: [f32; 3] = [0.114, 0.587, 0.299];

/// Grey levels of a BGR frame into `out` (resized to the frame).
pub fn to_gray(frame: &ImageBgr8, out: &mut ImageGray8) -> Result<(), TrackError> {
    to_gray_rows(frame, out, 0..frame.height)
}

/// Grey levels of the rows `rows` of a BGR frame into the same rows of
/// `out` (resized, and then all zero, when its size differs); the other
/// rows of `out` keep their values. OpenCV's `cvtColor` (vectorised; its
/// fixed-point rounding may differ from the exact weighted sum by one
/// level) on views of just those rows.
pub fn to_gray_rows(
    frame: &ImageBgr8,
    out: &mut ImageGray8,
    rows: std::ops::Range<u32>,
) -> Result<(), TrackError> {
    if out.width != frame.width || out.height != frame.height {
        *out = ImageGray8::new(frame.width, frame.height);
    }
    let w = frame.width as usize;
    let (y0, y1) = (
        rows.start.min(frame.height) as usize,
        rows.end.min(frame.height) as usize,
    );
    if y0 >= y1 || w == 0 {
        return Ok(());
    }
    let n = (y1 - y0) as i32;
    let src =
        Mat::new_rows_cols_with_bytes::<Vec3b>(n, w as i32, &frame.data[y0 * w * 3..y1 * w * 3])
            .map_err(cv_err("wrap BGR rows"))?;
    let mut dst =
        Mat::new_rows_cols_with_data_mut::<u8>(n, w as i32, &mut out.data[y0 * w..y1 * w])
            .map_err(cv_err("wrap gray rows"))?;
    // `dst` has the output's size and type, so cvtColor writes into the
    // borrowed rows instead of allocating.
    imgproc::cvt_color(&src, &mut dst, imgproc::COLOR_BGR2GRAY, 0)
        .map_err(cv_err("cvtColor BGR2GRAY"))
}

/// The image rows that pyramidal Lucas–Kanade of points between
/// `y_min` and `y_max` can read, with motions up to `motion_px`: the
/// top level's window and Scharr derivative, the pyramid's 5×5 smoothing
/// at every level, and the motion.
pub fn support_rows(
    p: &FlowParams,
    y_min: f32,
    y_max: f32,
    motion_px: f32,
    height: u32,
) -> std::ops::Range<u32> {
    let scale = (1u32 << p.pyramid_levels.min(16)) as f32;
    let reach = (p.window_px / 2 + 2) as f32 * scale + 2.0 * (scale - 1.0) + motion_px;
    let lo = (y_min - reach).floor().max(0.0) as u32;
    let hi = ((y_max + reach).ceil().max(0.0) as u32).min(height);
    lo..hi
}

fn cv_err(op: &'static str) -> impl FnOnce(opencv::Error) -> TrackError {
    move |source| TrackError::OpenCv { op, source }
}

/// A read-only `CV_8UC1` view of a grey image (no copy).
fn gray_view(img: &ImageGray8) -> Result<BoxedRef<'_, Mat>, TrackError> {
    Mat::new_rows_cols_with_data::<u8>(img.height as i32, img.width as i32, &img.data)
        .map_err(cv_err("wrap gray image"))
}

fn to_cv(points: &[Vec2]) -> Vector<Point2f> {
    points.iter().map(|p| Point2f::new(p.x, p.y)).collect()
}

/// Runs one direction of LK; `None` per point when OpenCV lost it.
fn lk(
    from: &impl ToInputArray,
    to: &impl ToInputArray,
    points: &Vector<Point2f>,
    p: &FlowParams,
) -> Result<Vec<Option<Vec2>>, TrackError> {
    let mut next = Vector::<Point2f>::new();
    let mut status = Vector::<u8>::new();
    let mut err = Vector::<f32>::new();
    let side = p.window_px as i32;
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        p.max_iterations as i32,
        p.epsilon_px,
    )
    .map_err(cv_err("TermCriteria"))?;
    video::calc_optical_flow_pyr_lk(
        from,
        to,
        points,
        &mut next,
        &mut status,
        &mut err,
        Size::new(side, side),
        p.pyramid_levels as i32,
        criteria,
        0,
        // OpenCV's default: rejects windows without texture.
        1e-4,
    )
    .map_err(cv_err("calcOpticalFlowPyrLK"))?;
    Ok(next
        .iter()
        .zip(status.iter())
        .map(|(q, s)| {
            let v = Vec2::new(q.x, q.y);
            (s != 0 && v.is_finite()).then_some(v)
        })
        .collect())
}

/// Tracks `points` from `prev` to `next` (same size), forward and back.
pub fn track_points(
    prev: &ImageGray8,
    next: &ImageGray8,
    points: &[Vec2],
    p: &FlowParams,
) -> Result<Vec<FlowPoint>, TrackError> {
    let (prev_m, next_m) = (gray_view(prev)?, gray_view(next)?);
    forward_backward(&prev_m, &next_m, points, p)
}

fn forward_backward(
    prev: &impl ToInputArray,
    next: &impl ToInputArray,
    points: &[Vec2],
    p: &FlowParams,
) -> Result<Vec<FlowPoint>, TrackError> {
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let forward = lk(prev, next, &to_cv(points), p)?;
    // Backward from the forward ends; lost points start where they were.
    let starts: Vec<Vec2> = forward
        .iter()
        .zip(points)
        .map(|(f, p0)| f.unwrap_or(*p0))
        .collect();
    let backward = lk(next, prev, &to_cv(&starts), p)?;
    Ok(points
        .iter()
        .zip(forward.iter().zip(&backward))
        .map(|(p0, (f, b))| match (f, b) {
            (Some(f), Some(b)) => {
                let fb = b.distance(*p0);
                let ok = fb <= p.max_forward_backward_px;
                FlowPoint {
                    point_in_image: if ok { *f } else { *p0 },
                    ok,
                    forward_backward_px: fb,
                }
            }
            _ => FlowPoint {
                point_in_image: *p0,
                ok: false,
                forward_backward_px: f32::INFINITY,
            },
        })
        .collect())
}

/// Flow between consecutive frames with each frame's image pyramid (and
/// its derivatives) built once: the forward and the backward pass, and the
/// next frame's forward pass, reuse them.
///
/// A pyramid may be built over a band of image rows only, in place inside
/// whole-image levels: the flow then runs in image coordinates on the
/// whole levels (the same arithmetic as with a whole-image pyramid), and
/// reads the same values as long as it reads inside the band.
///
/// Measured dead end: band-sized levels with the points shifted into the
/// band's rows read the same pixels, but the flow's float arithmetic on
/// smaller coordinates rounds differently (1e-5 px); the fit tracker's
/// searches amplify that, and the accuracy table lost up to 0.07 % H
/// (CMU walk).
pub struct PyramidFlow {
    params: FlowParams,
    prev: Pyramid,
    next: Pyramid,
    frames: u64,
}

impl std::fmt::Debug for PyramidFlow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PyramidFlow")
            .field("params", &self.params)
            .field("levels", &self.next.levels.len())
            .field("band", &self.next.band)
            .field("frames", &self.frames)
            .finish()
    }
}

/// One frame's pyramid: per level the image and its derivatives, each a
/// view (without the border) into its own bordered buffer.
struct Pyramid {
    /// The bordered buffers: image, derivatives, per level.
    buffers: Vec<Mat>,
    /// The views the flow reads (OpenCV's pyramid layout).
    levels: Vector<Mat>,
    /// Image size the buffers are for.
    size: (u32, u32),
    /// The image rows built last.
    band: Range<u32>,
}

impl Pyramid {
    fn empty() -> Pyramid {
        Pyramid {
            buffers: Vec::new(),
            levels: Vector::new(),
            size: (0, 0),
            band: 0..0,
        }
    }

    /// Builds the pyramid of `gray`'s rows `band` (aligned as by
    /// [`band_for`], or the whole image) in place.
    fn build(
        &mut self,
        gray: &ImageGray8,
        band: Range<u32>,
        p: &FlowParams,
    ) -> Result<(), TrackError> {
        let side = p.window_px as i32;
        let levels = p.pyramid_levels as usize;
        if self.size != (gray.width, gray.height) || self.buffers.len() != 2 * (levels + 1) {
            self.allocate(gray.width, gray.height, side, levels)?;
        }
        let w = gray.width as usize;
        let (y0, y1) = (
            band.start.min(gray.height) as usize,
            band.end.min(gray.height) as usize,
        );
        let view = Mat::new_rows_cols_with_data::<u8>(
            (y1 - y0) as i32,
            w as i32,
            &gray.data[y0 * w..y1 * w],
        )
        .map_err(cv_err("wrap gray rows"))?;
        // Views of the band's rows of every level (OpenCV fills a given
        // view of the right size in place, border included).
        let mut in_band = Vector::<Mat>::new();
        let mut expected = Vec::with_capacity(self.buffers.len());
        let (mut rows, mut first) = ((y1 - y0) as i32, y0 as i32);
        for level in 0..=levels {
            for buffer in &mut self.buffers[2 * level..2 * level + 2] {
                let inner = view_rows(buffer, side, first, rows)?;
                expected.push(inner.data());
                in_band.push(inner);
            }
            rows = (rows + 1) / 2;
            first /= 2;
        }
        build_levels(&view, &mut in_band, side, levels)?;
        let in_place = in_band.len() == expected.len()
            && in_band.iter().zip(&expected).all(|(m, e)| m.data() == *e);
        if !in_place {
            // OpenCV allocated its own levels (a band too short for all
            // levels): a whole-image pyramid instead.
            self.size = (0, 0);
            self.levels.clear();
            let whole = gray_view(gray)?;
            build_levels(&whole, &mut self.levels, side, levels)?;
        }
        self.band = band;
        Ok(())
    }

    /// Whole-image bordered buffers for `levels` levels of a `width` ×
    /// `height` image (OpenCV's level sizes), and their views.
    fn allocate(
        &mut self,
        width: u32,
        height: u32,
        side: i32,
        levels: usize,
    ) -> Result<(), TrackError> {
        self.buffers.clear();
        self.levels.clear();
        let (mut w, mut h) = (width as i32, height as i32);
        for _ in 0..=levels {
            for typ in [opencv::core::CV_8UC1, opencv::core::CV_16SC2] {
                let mut buffer = Mat::new_rows_cols_with_default(
                    h + 2 * side,
                    w + 2 * side,
                    typ,
                    opencv::core::Scalar::all(0.0),
                )
                .map_err(cv_err("allocate pyramid level"))?;
                self.levels.push(view_rows(&mut buffer, side, 0, h)?);
                self.buffers.push(buffer);
            }
            (w, h) = ((w + 1) / 2, (h + 1) / 2);
        }
        self.size = (width, height);
        Ok(())
    }
}

/// OpenCV's pyramid of `image` (with derivatives) into `levels`, in the
/// layout the flow reads.
fn build_levels(
    image: &impl ToInputArray,
    levels: &mut Vector<Mat>,
    side: i32,
    max_level: usize,
) -> Result<(), TrackError> {
    video::build_optical_flow_pyramid(
        image,
        levels,
        Size::new(side, side),
        max_level as i32,
        true,
        opencv::core::BORDER_REFLECT_101,
        opencv::core::BORDER_CONSTANT,
        false,
    )
    .map_err(cv_err("buildOpticalFlowPyramid"))?;
    Ok(())
}

/// A view (sharing the data) of `rows` image rows from `first` of a
/// buffer bordered by `side` on every side.
fn view_rows(buffer: &mut Mat, side: i32, first: i32, rows: i32) -> Result<Mat, TrackError> {
    let total = buffer.rows();
    let mut view = buffer
        .adjust_roi(0, 0, 0, 0)
        .map_err(cv_err("pyramid view"))?;
    view.adjust_roi(
        -(side + first),
        -(total - side - first - rows),
        -side,
        -side,
    )
    .map_err(cv_err("pyramid view"))?;
    Ok(view)
}

impl PyramidFlow {
    /// No frame yet.
    pub fn new(params: FlowParams) -> PyramidFlow {
        PyramidFlow {
            params,
            prev: Pyramid::empty(),
            next: Pyramid::empty(),
            frames: 0,
        }
    }

    /// The parameters the flow runs with.
    pub fn params(&self) -> &FlowParams {
        &self.params
    }

    /// Makes `gray` the current frame (the old current one becomes the
    /// previous one), its pyramid over the whole image.
    pub fn push_frame(&mut self, gray: &ImageGray8) -> Result<(), TrackError> {
        self.push_frame_rows(gray, 0..gray.height)
    }

    /// Makes `gray` the current frame, its pyramid built only over a band
    /// of rows containing `rows` (see [`band_for`]). Flow from the
    /// previous frame is the whole-image pyramid's while it reads (see
    /// [`support_rows`]) only rows that both frames' bands contain.
    pub fn push_frame_rows(
        &mut self,
        gray: &ImageGray8,
        rows: Range<u32>,
    ) -> Result<(), TrackError> {
        std::mem::swap(&mut self.prev, &mut self.next);
        let band = band_for(rows, gray.height, &self.params);
        self.next.build(gray, band, &self.params)?;
        self.frames += 1;
        Ok(())
    }

    /// Tracks `points` from the previous frame to the current one; every
    /// point fails before two frames were pushed.
    pub fn track(&self, points: &[Vec2]) -> Result<Vec<FlowPoint>, TrackError> {
        if self.frames < 2 {
            return Ok(points
                .iter()
                .map(|p| FlowPoint {
                    point_in_image: *p,
                    ok: false,
                    forward_backward_px: f32::INFINITY,
                })
                .collect());
        }
        forward_backward(&self.prev.levels, &self.next.levels, points, &self.params)
    }
}

/// Rows a band spans beyond the requested ones on each side: the
/// pyramid's rows within a few of the band's edges are smoothed with
/// reflected rows instead of the image's (2 rows of each level above the
/// image's, 16 image rows at 3 levels).
const BAND_MARGIN_ROWS: u32 = 16;

/// The rows a pyramid is built over for flow reading `rows`: grown by
/// [`BAND_MARGIN_ROWS`], starting on a multiple of the top level's scale
/// (its levels then sample the same rows as the whole image's), and tall
/// enough for all levels (OpenCV builds no level smaller than the window).
pub fn band_for(rows: Range<u32>, height: u32, p: &FlowParams) -> Range<u32> {
    let scale = 1u32 << p.pyramid_levels.min(16);
    let min_rows = (p.window_px + 1).saturating_mul(scale);
    let start = rows.start.saturating_sub(BAND_MARGIN_ROWS) / scale * scale;
    let end = rows.end.saturating_add(BAND_MARGIN_ROWS).min(height);
    // Grown downward first, then upward (keeping the alignment).
    let end = end.max(start.saturating_add(min_rows).min(height));
    let start = start.min(end.saturating_sub(min_rows)) / scale * scale;
    start..end
}

#[cfg(test)]
mod tests {
    use super::*;

    const PARAMS: FlowParams = FlowParams {
        window_px: 21,
        pyramid_levels: 3,
        max_iterations: 30,
        epsilon_px: 0.01,
        max_forward_backward_px: 2.0,
    };

    /// A smooth textured pattern (sum of sines) shifted by `(dx, dy)`.
    fn pattern(w: u32, h: u32, dx: f32, dy: f32) -> ImageGray8 {
        let mut img = ImageGray8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let (u, v) = (x as f32 - dx, y as f32 - dy);
                let val = 128.0
                    + 50.0 * (u * 0.21).sin() * (v * 0.17).cos()
                    + 40.0 * ((u + v) * 0.09).sin();
                img.set(x, y, val.clamp(0.0, 255.0) as u8);
            }
        }
        img
    }

    #[test]
    fn follows_a_shift_and_checks_it_backward() {
        let a = pattern(160, 120, 0.0, 0.0);
        let b = pattern(160, 120, 6.0, -4.0);
        let pts = [Vec2::new(60.0, 60.0), Vec2::new(100.0, 50.0)];
        let out = track_points(&a, &b, &pts, &PARAMS).expect("test value");
        for (o, p) in out.iter().zip(&pts) {
            assert!(o.ok, "{o:?}");
            assert!(
                o.point_in_image.distance(*p + Vec2::new(6.0, -4.0)) < 0.3,
                "{o:?}"
            );
            assert!(o.forward_backward_px < 0.3);
        }
    }

    #[test]
    fn pyramids_give_the_same_flow_as_images() {
        let a = pattern(160, 120, 0.0, 0.0);
        let b = pattern(160, 120, -3.0, 5.0);
        let pts = [Vec2::new(70.0, 60.0)];
        let mut flow = PyramidFlow::new(PARAMS);
        flow.push_frame(&a).expect("pyramid");
        assert!(!flow.track(&pts).expect("flow")[0].ok, "one frame: no flow");
        flow.push_frame(&b).expect("pyramid");
        let by_pyramid = flow.track(&pts).expect("flow")[0];
        let by_image = track_points(&a, &b, &pts, &PARAMS).expect("flow")[0];
        assert!(by_pyramid.ok);
        assert!(by_pyramid.point_in_image.distance(by_image.point_in_image) < 0.05);
        assert!(by_pyramid.point_in_image.distance(Vec2::new(67.0, 65.0)) < 0.3);
    }

    #[test]
    fn a_band_of_rows_gives_the_flow_of_the_whole_image() {
        let (w, h) = (160, 400);
        let frames = [
            pattern(w, h, 0.0, 0.0),
            pattern(w, h, 2.0, 3.0),
            pattern(w, h, 4.0, 7.0),
        ];
        let pts = [Vec2::new(70.0, 300.0), Vec2::new(110.0, 290.5)];
        let mut whole = PyramidFlow::new(PARAMS);
        let mut banded = PyramidFlow::new(PARAMS);
        for (k, frame) in frames.iter().enumerate() {
            // Each frame's band its own (lower and lower).
            let rows = (140 + 20 * k as u32)..h;
            whole.push_frame(frame).expect("pyramid");
            banded
                .push_frame_rows(frame, rows.clone())
                .expect("pyramid");
            assert_eq!(banded.next.band, band_for(rows, h, &PARAMS));
            assert!(banded.next.band.start > 0);
        }
        let (a, b) = (
            whole.track(&pts).expect("flow"),
            banded.track(&pts).expect("flow"),
        );
        for (a, b) in a.iter().zip(&b) {
            assert!(a.ok, "{a:?}");
            // The same arithmetic on the same values: the same bits.
            assert_eq!(a, b);
        }
    }

    #[test]
    fn bands_are_aligned_and_tall_enough() {
        // 8 rows per top-level row, 22 × 8 rows at least.
        assert_eq!(band_for(300..480, 480, &PARAMS), 280..480);
        assert_eq!(band_for(100..120, 480, &PARAMS), 80..256);
        assert_eq!(band_for(400..420, 480, &PARAMS), 304..480);
        assert_eq!(band_for(0..480, 480, &PARAMS), 0..480);
        assert_eq!(band_for(0..100, 150, &PARAMS), 0..150);
    }

    #[test]
    fn rejects_a_point_on_a_flat_image() {
        let a = ImageGray8::new(80, 80);
        let out =
            track_points(&a, &a.clone(), &[Vec2::new(40.0, 40.0)], &PARAMS).expect("test value");
        assert!(!out[0].ok);
        assert_eq!(out[0].point_in_image, Vec2::new(40.0, 40.0));
    }

    #[test]
    fn gray_of_every_pixel_matches_the_rounded_weighted_sum() {
        // 37 pixels: two blocks of 16 and a remainder.
        let mut f = ImageBgr8::new(37, 1);
        for x in 0..37u32 {
            f.set(
                x,
                0,
                [(x * 7) as u8, 255 - (x * 5) as u8, (x * 61 % 256) as u8],
            );
        }
        let mut g = ImageGray8::new(0, 0);
        to_gray(&f, &mut g).expect("test value");
        for x in 0..37u32 {
            let exact: f32 = f
                .get(x, 0)
                .iter()
                .zip(LUMA_BGR)
                .map(|(c, k)| *c as f32 * k)
                .sum();
            // OpenCV rounds its fixed-point sum: within one level.
            let got = g.get(x, 0) as f32;
            assert!((got - exact).abs() <= 1.0, "pixel {x}: {got} vs {exact}");
        }
    }

    #[test]
    fn gray_rows_convert_only_those_rows() {
        let mut f = ImageBgr8::new(4, 6);
        for y in 0..6 {
            for x in 0..4 {
                f.set(x, y, [200, 200, 200]);
            }
        }
        let mut g = ImageGray8::new(4, 6);
        to_gray_rows(&f, &mut g, 2..4).expect("test value");
        let rows: Vec<u8> = (0..6).map(|y| g.get(1, y)).collect();
        assert_eq!(rows, vec![0, 0, 200, 200, 0, 0]);
        assert_eq!(support_rows(&PARAMS, 100.0, 120.0, 10.0, 480), 0..240);
        assert_eq!(support_rows(&PARAMS, 400.0, 420.0, 10.0, 480), 280..480);
    }

    #[test]
    fn gray_weights_match_bt601() {
        let mut f = ImageBgr8::new(2, 1);
        f.set(0, 0, [255, 255, 255]);
        f.set(1, 0, [0, 0, 255]);
        let mut g = ImageGray8::new(0, 0);
        to_gray(&f, &mut g).expect("test value");
        assert_eq!(g.get(0, 0), 255);
        // 0.299 × 255 = 76.2.
        assert_eq!(g.get(1, 0), 76);
    }
}
