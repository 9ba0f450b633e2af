//! Helpers shared by the unit tests.

use proptest::test_runner::{Config, FileFailurePersistence};

/// Property tests write no regression files (the repository's layout is
/// fixed); a case worth keeping becomes an explicit unit test instead.
pub(crate) fn property_config(cases: u32) -> Config {
    Config {
        failure_persistence: Some(Box::new(FileFailurePersistence::Off)),
        ..Config::with_cases(cases)
    }
}

/// `image` as a JPEG at quality 95 (OpenCV's encoder), for the decoders'
/// tests.
pub(crate) fn encode_jpeg(image: &crate::image::ImageBgr8) -> Vec<u8> {
    use opencv::core::{Mat, Vec3b, Vector};
    use opencv::imgcodecs;
    use opencv::prelude::*;
    let mat = Mat::new_rows_cols_with_bytes::<Vec3b>(
        image.height as i32,
        image.width as i32,
        &image.data,
    )
    .expect("wrap");
    let mut buf = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, 95]);
    assert!(imgcodecs::imencode(".jpg", &mat, &mut buf, &params).expect("encode"));
    buf.to_vec()
}
