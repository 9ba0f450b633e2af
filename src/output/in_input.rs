//! Working images back at the input's size for the outputs that are
//! images (masks, the debug video): the user's files line up with the
//! camera's or file's frames whatever size the stages worked at.

use opencv::core::{Mat, Size, ToInputArray, ToOutputArray, Vec3b};
use opencv::imgproc;

use crate::image::{ImageBgr8, ImageGray8, WorkScale};

/// A mask of the working image at the input's size; nearest-neighbour, so
/// that it stays 0 / 255.
pub fn mask_in_input(mask: &ImageGray8, scale: &WorkScale) -> Result<ImageGray8, String> {
    if scale.is_identity() {
        return Ok(mask.clone());
    }
    let (width, height) = scale.input_size;
    let src =
        Mat::new_rows_cols_with_bytes::<u8>(mask.height as i32, mask.width as i32, &mask.data)
            .map_err(|e| format!("wrap mask: {e}"))?;
    let mut out = ImageGray8::new(width, height);
    {
        let mut dst =
            Mat::new_rows_cols_with_bytes_mut::<u8>(height as i32, width as i32, &mut out.data)
                .map_err(|e| format!("wrap mask: {e}"))?;
        resize(&src, &mut dst, scale.input_size, imgproc::INTER_NEAREST)?;
    }
    Ok(out)
}

/// A BGR image of the working size (the debug drawing) at the input's
/// size, bilinear.
pub fn image_in_input(image: &ImageBgr8, scale: &WorkScale) -> Result<ImageBgr8, String> {
    if scale.is_identity() {
        return Ok(image.clone());
    }
    let (width, height) = scale.input_size;
    let src = Mat::new_rows_cols_with_bytes::<Vec3b>(
        image.height as i32,
        image.width as i32,
        &image.data,
    )
    .map_err(|e| format!("wrap image: {e}"))?;
    let mut out = ImageBgr8::new(width, height);
    {
        let mut dst =
            Mat::new_rows_cols_with_bytes_mut::<Vec3b>(height as i32, width as i32, &mut out.data)
                .map_err(|e| format!("wrap image: {e}"))?;
        resize(&src, &mut dst, scale.input_size, imgproc::INTER_LINEAR)?;
    }
    Ok(out)
}

fn resize(
    src: &impl ToInputArray,
    dst: &mut impl ToOutputArray,
    (width, height): (u32, u32),
    method: i32,
) -> Result<(), String> {
    imgproc::resize(
        src,
        dst,
        Size::new(width as i32, height as i32),
        0.0,
        0.0,
        method,
    )
    .map_err(|e| format!("resize to {width}x{height}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mask_pixel_covers_its_input_pixels() {
        // Working pixel (1, 0) of a 2x1 mask is input pixels 3..6 of a 6x3
        // input (scale 3), every row.
        let mut mask = ImageGray8::new(2, 1);
        mask.set(1, 0, 255);
        let scale = WorkScale {
            input_size: (6, 3),
            work_size: (2, 1),
        };
        let big = mask_in_input(&mask, &scale).expect("resizes");
        assert_eq!((big.width, big.height), (6, 3));
        for y in 0..3 {
            for x in 0..6 {
                assert_eq!(big.get(x, y), if x >= 3 { 255 } else { 0 }, "({x},{y})");
            }
        }
    }

    #[test]
    fn an_image_comes_back_at_the_input_size() {
        let mut image = ImageBgr8::new(4, 2);
        image.data.fill(90);
        let scale = WorkScale::from_working_width((12, 6), 4);
        let big = image_in_input(&image, &scale).expect("resizes");
        assert_eq!((big.width, big.height), (12, 6));
        assert!(big.data.iter().all(|&v| v == 90));
    }
}
