//! Choosing a capture format from what the driver offers: the configured
//! one where offered, else the nearest the driver has.

use super::device::{fourcc_text, CameraError, CaptureFormat, FormatOffer, Interval, PixelFormat};

/// What the configuration asks of a camera (`capture.width`, `height`,
/// `fps`, `format`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormatRequest {
    pub width: u32,
    pub height: u32,
    /// Frames per second wanted.
    pub fps: f64,
    /// `None`: whichever converts best at the wanted size and rate.
    pub format: Option<PixelFormat>,
}

/// Picks the offer closest to `request`, in this order of importance:
/// 1. the pixel format, when the request names one (MJPG and YUYV images
///    differ in noise and bandwidth, so an explicit choice is honoured
///    before size or rate);
/// 2. the frame size (exact, else the nearest pixel count, larger on a tie:
///    the segmentation's thresholds are fractions of the subject's height
///    in pixels, so a near size works and more pixels never hurt);
/// 3. the frame rate (nearest to the wanted one, faster on a tie);
/// 4. with no format named, YUYV before MJPEG: uncompressed pixels carry
///    no JPEG block noise into the background subtraction.
///
/// Offers in formats not converted here are ignored; none left is an
/// error listing what the device offers.
pub fn negotiate(
    device: &str,
    offers: &[FormatOffer],
    request: &FormatRequest,
) -> Result<CaptureFormat, CameraError> {
    let best = offers
        .iter()
        .filter_map(|offer| PixelFormat::from_fourcc(offer.fourcc).map(|pf| (offer, pf)))
        .map(|(offer, pixel_format)| {
            let interval = best_interval(&offer.intervals, request.fps);
            let key = rank(offer, pixel_format, interval, request);
            (key, offer, interval)
        })
        .min_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
    match best {
        Some((_, offer, interval)) => Ok(CaptureFormat {
            fourcc: offer.fourcc,
            width: offer.width,
            height: offer.height,
            stride: 0,
            interval,
        }),
        None => Err(CameraError::NoUsableFormat {
            device: device.to_string(),
            offered: describe_offers(offers),
        }),
    }
}

/// The sort key of an offer: smaller is better, compared in order.
fn rank(
    offer: &FormatOffer,
    pixel_format: PixelFormat,
    interval: Option<Interval>,
    request: &FormatRequest,
) -> (u8, f64, f64, u8) {
    let format_mismatch = u8::from(request.format.is_some_and(|f| f != pixel_format));
    let wanted_px = f64::from(request.width) * f64::from(request.height);
    let offered_px = f64::from(offer.width) * f64::from(offer.height);
    let exact_size = offer.width == request.width && offer.height == request.height;
    // Relative pixel-count distance; the tiny bias makes the larger of two
    // equally distant sizes win.
    let size_distance = if exact_size {
        0.0
    } else {
        ((offered_px - wanted_px).abs() / wanted_px.max(1.0)) + 1e-9 - offered_px * 1e-15
    };
    let fps_distance = interval.map_or(f64::MAX, |i| fps_distance(i, request.fps));
    let format_preference = match pixel_format {
        PixelFormat::Yuyv => 0,
        PixelFormat::Mjpeg => 1,
    };
    (
        format_mismatch,
        size_distance,
        fps_distance,
        format_preference,
    )
}

/// Distance from the wanted rate; a rate above the wanted one is slightly
/// preferred to one equally far below.
fn fps_distance(interval: Interval, wanted_fps: f64) -> f64 {
    let fps = interval.fps();
    (fps - wanted_fps).abs() - fps * 1e-9
}

fn best_interval(intervals: &[Interval], wanted_fps: f64) -> Option<Interval> {
    intervals
        .iter()
        .copied()
        .filter(|i| i.fps() > 0.0)
        .min_by(|a, b| {
            fps_distance(*a, wanted_fps)
                .partial_cmp(&fps_distance(*b, wanted_fps))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
}

/// `MJPG 640x480 (30, 15 fps), YUYV 320x240 (30 fps)`.
pub(crate) fn describe_offers(offers: &[FormatOffer]) -> String {
    if offers.is_empty() {
        return "nothing".to_string();
    }
    offers
        .iter()
        .map(|o| {
            let rates: Vec<String> = o
                .intervals
                .iter()
                .map(|i| {
                    format!("{:.4}", i.fps())
                        .trim_end_matches('0')
                        .trim_end_matches('.')
                        .to_string()
                })
                .collect();
            format!(
                "{} {}x{} ({} fps)",
                fourcc_text(o.fourcc),
                o.width,
                o.height,
                if rates.is_empty() {
                    "?".to_string()
                } else {
                    rates.join(", ")
                }
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn offer(fourcc: &[u8; 4], width: u32, height: u32, fps: &[u32]) -> FormatOffer {
        FormatOffer {
            fourcc: *fourcc,
            width,
            height,
            intervals: fps.iter().map(|&f| Interval::from_fps(f)).collect(),
        }
    }

    fn request(format: Option<PixelFormat>) -> FormatRequest {
        FormatRequest {
            width: 640,
            height: 480,
            fps: 30.0,
            format,
        }
    }

    /// A typical UVC webcam: YUYV is bandwidth-limited at large sizes.
    fn webcam() -> Vec<FormatOffer> {
        vec![
            offer(b"YUYV", 640, 480, &[30, 15]),
            offer(b"YUYV", 1280, 720, &[10]),
            offer(b"MJPG", 1280, 720, &[30]),
            offer(b"MJPG", 640, 480, &[30, 15]),
            offer(b"MJPG", 320, 240, &[30]),
        ]
    }

    #[test]
    fn asked_mjpg_640x480_30_gets_exactly_that() {
        let got = negotiate("cam", &webcam(), &request(Some(PixelFormat::Mjpeg))).expect("ok");
        assert_eq!(
            (got.fourcc, got.width, got.height, got.interval),
            (*b"MJPG", 640, 480, Some(Interval::from_fps(30)))
        );
    }

    #[test]
    fn no_format_named_prefers_yuyv_at_the_same_size_and_rate() {
        let got = negotiate("cam", &webcam(), &request(None)).expect("ok");
        assert_eq!((got.fourcc, got.width, got.height), (*b"YUYV", 640, 480));
        assert_eq!(got.interval, Some(Interval::from_fps(30)));
    }

    #[test]
    fn named_format_beats_size_when_only_another_size_has_it() {
        // Asked MJPG 640x480 but this camera has MJPG only at 1280x720
        // and 320x240: the nearer pixel count (320x240: 0.75 off; 1280x720:
        // 2.0 off) wins over YUYV at the exact size.
        let offers = vec![
            offer(b"YUYV", 640, 480, &[30]),
            offer(b"MJPG", 1280, 720, &[30]),
            offer(b"MJPG", 320, 240, &[30]),
        ];
        let got = negotiate("cam", &offers, &request(Some(PixelFormat::Mjpeg))).expect("ok");
        assert_eq!((got.fourcc, got.width, got.height), (*b"MJPG", 320, 240));
    }

    #[test]
    fn nearest_rate_is_chosen_and_a_missing_size_falls_back_to_the_nearest() {
        // No 640x480 at all; 800x600 (0.5625 off) is nearer than 320x240
        // (0.75 off); 25 fps is nearest to 30.
        let offers = vec![
            offer(b"YUYV", 320, 240, &[30]),
            offer(b"YUYV", 800, 600, &[15, 25, 60]),
        ];
        let got = negotiate("cam", &offers, &request(None)).expect("ok");
        assert_eq!((got.width, got.height), (800, 600));
        assert_eq!(got.interval, Some(Interval::from_fps(25)));
    }

    #[test]
    fn equal_rate_distance_takes_the_faster_rate() {
        let offers = vec![offer(b"YUYV", 640, 480, &[20, 40])];
        let got = negotiate("cam", &offers, &request(None)).expect("ok");
        assert_eq!(got.interval, Some(Interval::from_fps(40)));
    }

    #[test]
    fn unconvertible_formats_are_ignored_and_none_left_is_an_error_listing_them() {
        let offers = vec![
            offer(b"H264", 640, 480, &[30]),
            offer(b"NV12", 640, 480, &[30]),
        ];
        let err = negotiate("/dev/video3", &offers, &request(None)).expect_err("none usable");
        let msg = err.to_string();
        assert!(
            msg.contains("/dev/video3") && msg.contains("H264 640x480 (30 fps)"),
            "{msg}"
        );
        let mut with_yuyv = offers.clone();
        with_yuyv.push(offer(b"YUYV", 160, 120, &[]));
        let got = negotiate("cam", &with_yuyv, &request(None)).expect("YUYV usable");
        assert_eq!((got.fourcc, got.interval), (*b"YUYV", None));
    }

    #[test]
    fn fractional_rates_are_read_from_the_interval() {
        let ntsc = Interval {
            numerator: 1001,
            denominator: 30000,
        };
        assert!((ntsc.fps() - 29.97).abs() < 0.01);
        let offers = vec![FormatOffer {
            fourcc: *b"YUYV",
            width: 640,
            height: 480,
            intervals: vec![Interval::from_fps(15), ntsc],
        }];
        let got = negotiate("cam", &offers, &request(None)).expect("ok");
        assert_eq!(got.interval, Some(ntsc));
    }
}
