//! Frames to the working size ([`WorkScale`]) while they are decoded: a
//! JPEG (MJPEG camera frames, MJPEG files, JPEG image folders) through
//! libjpeg's DCT scaling (OpenCV's `IMREAD_REDUCED_COLOR_*`), which skips
//! most of the decoding work, then a resize for what is left; YUYV
//! averaged in its own pixel pairs before the colour conversion, so that
//! only the working pixels are converted; any other decoded frame by an
//! resize ([`shrink_interpolation`]).

use opencv::core::{Mat, Size, ToInputArray, Vec3b, Vec4b};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

use super::replay::image_from_mat;
use crate::image::{ImageBgr8, WorkScale};

/// libjpeg's DCT scaling factors that OpenCV exposes, largest first, with
/// their `imdecode` flags.
const JPEG_REDUCTIONS: [(u32, i32); 3] = [
    (8, imgcodecs::IMREAD_REDUCED_COLOR_8),
    (4, imgcodecs::IMREAD_REDUCED_COLOR_4),
    (2, imgcodecs::IMREAD_REDUCED_COLOR_2),
];

/// The size libjpeg decodes a `width`×`height` JPEG to at 1/`factor`
/// (it rounds up).
fn reduced_size((width, height): (u32, u32), factor: u32) -> (u32, u32) {
    (width.div_ceil(factor), height.div_ceil(factor))
}

/// The largest DCT reduction that still leaves at least the working size
/// (the rest is a resize), its `imdecode` flag and the size it
/// decodes to.
pub fn jpeg_reduction(scale: &WorkScale) -> (i32, (u32, u32)) {
    let (work_w, work_h) = scale.work_size;
    for (factor, flag) in JPEG_REDUCTIONS {
        let (w, h) = reduced_size(scale.input_size, factor);
        if w >= work_w && h >= work_h {
            return (flag, (w, h));
        }
    }
    (imgcodecs::IMREAD_COLOR, scale.input_size)
}

/// How to shrink `from` to `to`: by area averaging when the factor is
/// exactly 2 on both axes (OpenCV's SIMD fast path, every input pixel
/// counted once), bilinear otherwise. OpenCV's general area resize (a 3×
/// or 1.5× factor) took 2 ms per 1920×1080 frame's planes on the test
/// machine, bilinear a fraction of that; bilinear at those factors skips
/// some input pixels, which the accuracy figures at 1920×1080 (README)
/// show does not matter to segmentation.
pub fn shrink_interpolation(from: (u32, u32), to: (u32, u32)) -> i32 {
    if from.0 == 2 * to.0 && from.1 == 2 * to.1 {
        imgproc::INTER_AREA
    } else {
        imgproc::INTER_LINEAR
    }
}

/// A decoded BGR `Mat` at the working size: copied when it is that size
/// already, else resized straight into the frame's buffer.
pub fn mat_to_work(
    mat: &(impl MatTraitConst + ToInputArray),
    work_size: (u32, u32),
) -> Result<ImageBgr8, String> {
    let (width, height) = work_size;
    if (mat.cols() as u32, mat.rows() as u32) == work_size {
        return image_from_mat(mat);
    }
    let from = (mat.cols() as u32, mat.rows() as u32);
    let mut out = ImageBgr8::new(width, height);
    {
        let mut dst =
            Mat::new_rows_cols_with_bytes_mut::<Vec3b>(height as i32, width as i32, &mut out.data)
                .map_err(|e| format!("wrap BGR image: {e}"))?;
        imgproc::resize(
            mat,
            &mut dst,
            Size::new(width as i32, height as i32),
            0.0,
            0.0,
            shrink_interpolation(from, work_size),
        )
        .map_err(|e| format!("resize to {width}x{height}: {e}"))?;
    }
    Ok(out)
}

/// A JPEG of `scale.input_size` decoded at the working size. The error
/// says why (not a JPEG, cut short, another size than the stream's).
pub fn jpeg_to_work(data: &[u8], scale: &WorkScale) -> Result<ImageBgr8, String> {
    if data.is_empty() {
        return Err("empty JPEG buffer".to_string());
    }
    let (flag, reduced) = jpeg_reduction(scale);
    let buf = Mat::from_slice(data).map_err(|e| format!("wrap JPEG buffer: {e}"))?;
    let mat = imgcodecs::imdecode(&buf, flag).map_err(|e| format!("JPEG decode: {e}"))?;
    if mat.empty() {
        return Err(format!(
            "not a decodable JPEG ({} bytes; a frame cut short by the USB link?)",
            data.len()
        ));
    }
    let got = (mat.cols() as u32, mat.rows() as u32);
    if got != reduced {
        let (w, h) = scale.input_size;
        return Err(format!(
            "the JPEG is not {w}x{h} (decoded to {}x{} instead of {}x{})",
            got.0, got.1, reduced.0, reduced.1
        ));
    }
    mat_to_work(&mat, scale.work_size)
}

/// Packed YUYV rows (`Y0 U Y1 V`, `width`×`height` of `scale.input_size`)
/// to BGR at the working size. Each 4-byte pixel pair is averaged with its
/// neighbours component by component (a resize of the pairs as a
/// 4-channel image), then only the working pixels are converted: the
/// conversion is linear in Y, U and V apart from its final clamp, so
/// averaging first differs from converting first only where colours clip.
pub fn yuyv_to_work(packed: &[u8], scale: &WorkScale) -> Result<ImageBgr8, String> {
    let (width, height) = scale.input_size;
    let (work_w, work_h) = scale.work_size;
    if work_w % 2 != 0 {
        return Err(format!("YUYV needs an even working width, got {work_w}"));
    }
    let pairs = Mat::new_rows_cols_with_bytes::<Vec4b>(height as i32, (width / 2) as i32, packed)
        .map_err(|e| format!("wrap YUYV buffer: {e}"))?;
    let mut small = Mat::default();
    imgproc::resize(
        &pairs,
        &mut small,
        Size::new((work_w / 2) as i32, work_h as i32),
        0.0,
        0.0,
        shrink_interpolation(scale.input_size, scale.work_size),
    )
    .map_err(|e| format!("resize YUYV to {work_w}x{work_h}: {e}"))?;
    let small = small
        .reshape(2, work_h as i32)
        .map_err(|e| format!("YUYV pairs as pixels: {e}"))?;
    let mut out = ImageBgr8::new(work_w, work_h);
    {
        let mut dst =
            Mat::new_rows_cols_with_bytes_mut::<Vec3b>(work_h as i32, work_w as i32, &mut out.data)
                .map_err(|e| format!("wrap BGR image: {e}"))?;
        imgproc::cvt_color(&small, &mut dst, imgproc::COLOR_YUV2BGR_YUYV, 0)
            .map_err(|e| format!("YUYV to BGR: {e}"))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::encode_jpeg;

    /// Vertical stripes 16 px wide alternating two colours, `width`×`height`.
    fn stripes(width: u32, height: u32) -> ImageBgr8 {
        let mut image = ImageBgr8::new(width, height);
        for y in 0..height {
            for x in 0..width {
                let bgr = if (x / 16) % 2 == 0 {
                    [200, 40, 40]
                } else {
                    [40, 40, 200]
                };
                image.set(x, y, bgr);
            }
        }
        image
    }

    #[test]
    fn reduction_leaves_at_least_the_working_size() {
        let hd = WorkScale::from_working_width((1280, 720), 640);
        assert_eq!(
            jpeg_reduction(&hd),
            (imgcodecs::IMREAD_REDUCED_COLOR_2, (640, 360))
        );
        let full_hd = WorkScale::from_working_width((1920, 1080), 640);
        assert_eq!(
            jpeg_reduction(&full_hd),
            (imgcodecs::IMREAD_REDUCED_COLOR_2, (960, 540))
        );
        let native = WorkScale::identity(640, 480);
        assert_eq!(
            jpeg_reduction(&native),
            (imgcodecs::IMREAD_COLOR, (640, 480))
        );
    }

    #[test]
    fn jpeg_decodes_at_the_working_size_with_the_stripes_in_place() {
        // 1920x1080 → 640x360: input stripe x in 16..32 (the second, red)
        // is working x in 5.3..10.7; its middle (working x 8) stays red,
        // the first stripe's middle (working x 2) blue.
        let image = stripes(1920, 1080);
        let scale = WorkScale::from_working_width((1920, 1080), 640);
        let work = jpeg_to_work(&encode_jpeg(&image), &scale).expect("decodes");
        assert_eq!((work.width, work.height), (640, 360));
        let blue = work.get(2, 100);
        let red = work.get(8, 100);
        assert!(blue[0] > 150 && blue[2] < 90, "{blue:?}");
        assert!(red[2] > 150 && red[0] < 90, "{red:?}");
    }

    #[test]
    fn a_jpeg_of_another_size_is_an_error() {
        let scale = WorkScale::from_working_width((1280, 720), 640);
        let jpeg = encode_jpeg(&stripes(640, 480));
        let error = jpeg_to_work(&jpeg, &scale).expect_err("an error");
        assert!(error.contains("not 1280x720"), "{error}");
        assert!(jpeg_to_work(&jpeg[..20], &scale).is_err());
    }

    #[test]
    fn yuyv_is_averaged_in_pairs_then_converted() {
        // 8x2 YUYV: two grey pairs (Y 126, U = V = 128 is BGR 128), then
        // two red ones (Y 81 U 90 V 240); halved to 4x1, the left two
        // pixels stay grey and the right two red.
        let grey = [126u8, 128, 126, 128];
        let red = [81u8, 90, 81, 240];
        let row: Vec<u8> = [grey, grey, red, red].concat();
        let data: Vec<u8> = [row.clone(), row].concat();
        let scale = WorkScale {
            input_size: (8, 2),
            work_size: (4, 1),
        };
        let image = yuyv_to_work(&data, &scale).expect("converts");
        assert_eq!((image.width, image.height), (4, 1));
        let g = image.get(1, 0);
        assert!(g.iter().all(|c| c.abs_diff(128) <= 1), "{g:?}");
        let r = image.get(2, 0);
        assert!(r[2] > 200 && r[0] < 30, "{r:?}");
    }
}
