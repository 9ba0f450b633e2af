//! The driver's pixels to packed BGR, inside the capture thread: YUYV with
//! OpenCV's `COLOR_YUV2BGR_YUYV`, MJPEG with `imdecode`; at the working
//! size when it is smaller than the camera's (`crate::capture::scale`).

use opencv::core::{Mat, Vec2b, Vec3b};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};

use super::device::{fourcc_text, CaptureFormat, PixelFormat};
use crate::capture::replay::image_from_mat;
use crate::capture::scale::{jpeg_to_work, yuyv_to_work};
use crate::image::{ImageBgr8, WorkScale};

/// Bytes per pixel of packed YUYV (two pixels share one U and one V).
const YUYV_BYTES_PER_PIXEL: usize = 2;

/// Converts one frame of `format` to BGR at `scale.work_size` (the
/// format's size when not scaled). The error says why (short buffer,
/// corrupt JPEG, size differing from the format's).
pub fn convert_frame(
    format: &CaptureFormat,
    data: &[u8],
    scale: &WorkScale,
) -> Result<ImageBgr8, String> {
    let scaled = !scale.is_identity();
    match PixelFormat::from_fourcc(format.fourcc) {
        Some(PixelFormat::Yuyv) if scaled => {
            let pixels = packed_yuyv(data, format.width, format.height, format.stride)?;
            yuyv_to_work(&pixels, scale)
        }
        Some(PixelFormat::Yuyv) => yuyv_to_bgr(data, format.width, format.height, format.stride),
        Some(PixelFormat::Mjpeg) if scaled => jpeg_to_work(data, scale),
        Some(PixelFormat::Mjpeg) => {
            let image = mjpeg_to_bgr(data)?;
            if (image.width, image.height) != (format.width, format.height) {
                return Err(format!(
                    "the JPEG is {}x{}, the stream is {}x{}",
                    image.width, image.height, format.width, format.height
                ));
            }
            Ok(image)
        }
        None => Err(format!(
            "pixel format {} is not converted here",
            fourcc_text(format.fourcc)
        )),
    }
}

/// The YUYV rows of a driver buffer, checked against the size and packed
/// (OpenCV's view needs contiguous rows); borrowed when already packed.
fn packed_yuyv(
    data: &[u8],
    width: u32,
    height: u32,
    stride: u32,
) -> Result<std::borrow::Cow<'_, [u8]>, String> {
    if width == 0 || height == 0 || width % 2 != 0 {
        return Err(format!(
            "YUYV needs an even, non-zero width, got {width}x{height}"
        ));
    }
    let row_bytes = width as usize * YUYV_BYTES_PER_PIXEL;
    let stride = if stride == 0 {
        row_bytes
    } else {
        stride as usize
    };
    if stride < row_bytes {
        return Err(format!(
            "row stride {stride} is shorter than a {width}-pixel row"
        ));
    }
    let rows = height as usize;
    let needed = stride * (rows - 1) + row_bytes;
    if data.len() < needed {
        return Err(format!(
            "YUYV buffer has {} bytes, {width}x{height} needs {needed}",
            data.len()
        ));
    }
    Ok(if stride == row_bytes {
        std::borrow::Cow::Borrowed(&data[..row_bytes * rows])
    } else {
        std::borrow::Cow::Owned(
            (0..rows)
                .flat_map(|r| &data[r * stride..r * stride + row_bytes])
                .copied()
                .collect(),
        )
    })
}

/// YUYV (`Y0 U Y1 V`, BT.601 as V4L2 webcams send it) to BGR. `stride` is
/// the driver's bytes per row, 0 for packed rows.
pub fn yuyv_to_bgr(data: &[u8], width: u32, height: u32, stride: u32) -> Result<ImageBgr8, String> {
    let pixels = packed_yuyv(data, width, height, stride)?;
    let src = Mat::new_rows_cols_with_bytes::<Vec2b>(height as i32, width as i32, &pixels)
        .map_err(|e| format!("wrap YUYV buffer: {e}"))?;
    let mut out = ImageBgr8::new(width, height);
    {
        let mut dst =
            Mat::new_rows_cols_with_bytes_mut::<Vec3b>(height as i32, width as i32, &mut out.data)
                .map_err(|e| format!("wrap BGR image: {e}"))?;
        imgproc::cvt_color(&src, &mut dst, imgproc::COLOR_YUV2BGR_YUYV, 0)
            .map_err(|e| format!("YUYV to BGR: {e}"))?;
    }
    Ok(out)
}

/// One MJPEG frame (a JPEG image) to BGR.
pub fn mjpeg_to_bgr(data: &[u8]) -> Result<ImageBgr8, String> {
    if data.is_empty() {
        return Err("empty MJPEG buffer".to_string());
    }
    let buf = Mat::from_slice(data).map_err(|e| format!("wrap MJPEG buffer: {e}"))?;
    let mat = imgcodecs::imdecode(&buf, imgcodecs::IMREAD_COLOR)
        .map_err(|e| format!("JPEG decode: {e}"))?;
    if mat.empty() {
        return Err(format!(
            "not a decodable JPEG ({} bytes; a frame cut short by the USB link?)",
            data.len()
        ));
    }
    image_from_mat(&mat)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::encode_jpeg;

    /// BT.601 limited range, as OpenCV's YUV2BGR_YUYV computes it.
    fn bt601_bgr(y: u8, u: u8, v: u8) -> [u8; 3] {
        let c = f64::from(y) - 16.0;
        let d = f64::from(u) - 128.0;
        let e = f64::from(v) - 128.0;
        let clamp = |x: f64| x.round().clamp(0.0, 255.0) as u8;
        [
            clamp(1.164 * c + 2.018 * d),
            clamp(1.164 * c - 0.391 * d - 0.813 * e),
            clamp(1.164 * c + 1.596 * e),
        ]
    }

    fn close(a: [u8; 3], b: [u8; 3], tolerance: u8) -> bool {
        a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= tolerance)
    }

    #[test]
    fn yuyv_pair_converts_to_known_bgr() {
        // One 2x1 pair: Y0 = 81, Y1 = 145 sharing U = 90, V = 240 (a red
        // of BT.601 at Y0, the same hue brighter at Y1). Expected values
        // from the BT.601 formula, within OpenCV's fixed-point rounding.
        let data = [81u8, 90, 145, 240];
        let image = yuyv_to_bgr(&data, 2, 1, 0).expect("converts");
        assert_eq!((image.width, image.height), (2, 1));
        let first = image.get(0, 0);
        let second = image.get(1, 0);
        assert!(close(first, bt601_bgr(81, 90, 240), 2), "{first:?}");
        assert!(close(second, bt601_bgr(145, 90, 240), 2), "{second:?}");
        // Red dominates: a swapped channel order would fail here.
        assert!(first[2] > 200 && first[0] < 30, "{first:?}");
    }

    #[test]
    fn yuyv_grey_and_padded_rows() {
        // Y = 126, U = V = 128 is mid grey 128 (1.164 × 110 = 128.0); a
        // stride of 8 bytes for 2-pixel rows adds 4 padding bytes per row,
        // filled with 0 so a misread would show as a colour cast.
        let row = [126u8, 128, 126, 128, 0, 0, 0, 0];
        let data: Vec<u8> = row.iter().chain(row.iter()).copied().collect();
        let image = yuyv_to_bgr(&data, 2, 2, 8).expect("converts");
        for (x, y) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            assert!(
                close(image.get(x, y), [128, 128, 128], 1),
                "{:?}",
                image.get(x, y)
            );
        }
    }

    #[test]
    fn short_or_odd_yuyv_buffers_are_errors() {
        assert!(yuyv_to_bgr(&[0u8; 7], 2, 2, 0)
            .expect_err("an error")
            .contains("needs 8"));
        assert!(yuyv_to_bgr(&[0u8; 6], 3, 1, 0).is_err());
        assert!(yuyv_to_bgr(&[0u8; 16], 2, 2, 2).is_err());
    }

    /// A 16x16 image of four flat quadrants (blue, green, red, white): flat
    /// 8x8 blocks survive JPEG nearly exactly.
    fn quadrants() -> ImageBgr8 {
        let mut image = ImageBgr8::new(16, 16);
        for y in 0..16 {
            for x in 0..16 {
                let bgr = match (x < 8, y < 8) {
                    (true, true) => [255, 0, 0],
                    (false, true) => [0, 255, 0],
                    (true, false) => [0, 0, 255],
                    (false, false) => [255, 255, 255],
                };
                image.set(x, y, bgr);
            }
        }
        image
    }

    #[test]
    fn mjpeg_frame_decodes_to_the_encoded_pixels_within_jpeg_tolerance() {
        // 4:2:0 chroma subsampling and quantisation move saturated colours
        // by a few tens of levels at most at quality 95 on flat blocks.
        const JPEG_TOLERANCE: u8 = 40;
        let image = quadrants();
        let jpeg = encode_jpeg(&image);
        let format = CaptureFormat {
            fourcc: *b"MJPG",
            width: 16,
            height: 16,
            stride: 0,
            interval: None,
        };
        let decoded = convert_frame(&format, &jpeg, &WorkScale::identity(16, 16)).expect("decodes");
        assert_eq!((decoded.width, decoded.height), (16, 16));
        // Quadrant centres (away from the chroma-blurred borders).
        for (x, y) in [(3, 3), (12, 3), (3, 12), (12, 12)] {
            let want = image.get(x, y);
            let got = decoded.get(x, y);
            assert!(
                close(got, want, JPEG_TOLERANCE),
                "({x},{y}): {got:?} vs {want:?}"
            );
        }
        let wrong_size = CaptureFormat {
            width: 32,
            ..format
        };
        assert!(
            convert_frame(&wrong_size, &jpeg, &WorkScale::identity(32, 16))
                .expect_err("an error")
                .contains("16x16")
        );
    }

    #[test]
    fn corrupt_mjpeg_is_an_error_not_a_panic() {
        let jpeg = encode_jpeg(&quadrants());
        assert!(mjpeg_to_bgr(&jpeg[..10]).is_err());
        assert!(mjpeg_to_bgr(&[]).is_err());
        assert!(mjpeg_to_bgr(b"definitely not a jpeg").is_err());
    }
}
