//! The studio page's live view: each frame downscaled to a JPEG with what
//! the tracker saw (silhouette outline, skin blobs, the 17 points) and the
//! pose, packed into one message for the page's WebSocket.
//!
//! Frames are taken only while a page is connected and at most `max_fps`
//! per second of media time ([`PreviewRate`]), so that a daemon nobody
//! watches pays nothing and one that is watched pays a bounded cost; the
//! encoder runs on its own thread, fed through a queue that drops its
//! oldest frame (the daemon's wiring), and what it encodes goes to
//! per-client queues that drop their oldest message (the control API's
//! live hub): a stalled browser tab never holds the pipeline up.

use std::sync::Arc;

use glam::Vec2;
use opencv::core::{Mat, Size, Vector};
use opencv::imgcodecs;
use opencv::imgproc;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::image::{ImageBgr8, WorkScale};

/// The `[studio]` section: the page's live view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreviewConfig {
    /// Most live-view frames per second sent to the page (media time).
    pub max_fps: f64,
    /// Width of the JPEG frames, pixels (never more than the input's).
    pub width: u32,
    /// JPEG quality, 1–100.
    pub jpeg_quality: u8,
}

/// 30 fps: a webcam's rate, so the page shows every frame of one; the
/// issue asks for at least 15.
const DEFAULT_MAX_FPS: f64 = 30.0;
/// 480 px wide is sharp enough to see a limb go astray at the page's
/// panel size and keeps a frame near 20 KiB at quality 70 (measured on
/// the demo recording).
const DEFAULT_WIDTH: u32 = 480;
const DEFAULT_JPEG_QUALITY: u8 = 70;
/// Outline points sent per frame at most: the page draws a polyline, and
/// a few hundred points trace a body at the live view's size.
const MAX_OUTLINE_POINTS: usize = 400;

impl Default for PreviewConfig {
    fn default() -> Self {
        PreviewConfig {
            max_fps: DEFAULT_MAX_FPS,
            width: DEFAULT_WIDTH,
            jpeg_quality: DEFAULT_JPEG_QUALITY,
        }
    }
}

impl PreviewConfig {
    /// Problems with the section, each naming its key.
    pub fn problems(&self) -> Vec<String> {
        let mut problems = Vec::new();
        if !(self.max_fps.is_finite() && (1.0..=120.0).contains(&self.max_fps)) {
            problems.push(format!(
                "studio.max_fps = {}: must be between 1 and 120",
                self.max_fps
            ));
        }
        if !(64..=3840).contains(&self.width) {
            problems.push(format!(
                "studio.width = {}: must be between 64 and 3840 pixels",
                self.width
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            problems.push(format!(
                "studio.jpeg_quality = {}: must be between 1 and 100",
                self.jpeg_quality
            ));
        }
        problems
    }
}

/// One tracked point as the page draws it (input pixels).
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewPoint {
    pub name: &'static str,
    pub point_in_image: Vec2,
    pub confidence: f32,
}

/// One skin blob as the page draws it (input pixels).
#[derive(Debug, Clone, PartialEq)]
pub struct PreviewBlob {
    pub label: &'static str,
    pub center_in_image: Vec2,
    pub radius_px: f32,
}

/// What the live view shows of one frame.
#[derive(Debug, Clone)]
pub struct PreviewFrame {
    /// The input frame index.
    pub frame: u64,
    /// Media time of the frame, s.
    pub time_s: f64,
    /// Wall clock (Unix ms) when the frame was captured: the page shows
    /// the age of what it draws from it.
    pub capture_unix_ms: f64,
    pub image: Arc<ImageBgr8>,
    /// The daemon's state name.
    pub state: &'static str,
    /// The tracked points, when a session is under way.
    pub points: Option<Vec<PreviewPoint>>,
    pub outline_in_image: Vec<Vec2>,
    pub skin: Vec<PreviewBlob>,
    /// The BVH motion line of the frame, when a session is under way.
    pub motion: Option<Vec<f32>>,
    /// `image`, the points, outline and skin are in the working image's
    /// pixels; the message gives them in the input's (the page's canvas
    /// and what it posts back), `jpeg_scale` relative to the input.
    pub scale: WorkScale,
}

/// Errors encoding a preview frame.
#[derive(Debug, thiserror::Error)]
#[error("studio live view: OpenCV {op} failed: {source}")]
pub struct PreviewError {
    op: &'static str,
    source: opencv::Error,
}

/// Which frames the live view takes: at most `max_fps` per second of
/// media time (a replay faster than real time is thinned the same way),
/// restarting when the time goes back (a new input).
#[derive(Debug, Clone, Default)]
pub struct PreviewRate {
    period_s: f64,
    last_taken_s: Option<f64>,
}

impl PreviewRate {
    pub fn new(cfg: &PreviewConfig) -> PreviewRate {
        PreviewRate {
            period_s: 1.0 / cfg.max_fps,
            last_taken_s: None,
        }
    }

    /// Whether the frame at `time_s` is taken (and if so, remembers it).
    pub fn take(&mut self, time_s: f64) -> bool {
        // A tenth of a period of slack, so that rounding in the frame
        // times never thins a 30 fps input to 15 when max_fps is 30.
        let due = match self.last_taken_s {
            Some(last) => time_s < last || time_s - last >= 0.9 * self.period_s,
            None => true,
        };
        if due {
            self.last_taken_s = Some(time_s);
        }
        due
    }
}

/// Encodes live-view frames (JPEG and the header of [`encode_message`]).
pub struct PreviewEncoder {
    cfg: PreviewConfig,
    small: Mat,
    jpeg: Vector<u8>,
}

impl std::fmt::Debug for PreviewEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PreviewEncoder")
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

impl PreviewEncoder {
    pub fn new(cfg: &PreviewConfig) -> PreviewEncoder {
        PreviewEncoder {
            cfg: cfg.clone(),
            small: Mat::default(),
            jpeg: Vector::new(),
        }
    }

    /// The page's message for `frame`.
    pub fn encode(&mut self, frame: &PreviewFrame) -> Result<Vec<u8>, PreviewError> {
        let scale = encode_jpeg(
            &frame.image,
            self.cfg.width,
            self.cfg.jpeg_quality,
            &mut self.small,
            &mut self.jpeg,
        )?;
        Ok(encode_message(
            frame,
            self.jpeg.as_slice(),
            scale,
            unix_ms_now(),
        ))
    }
}

/// The message of one frame: `u32` little-endian length of the JSON
/// header, the header (UTF-8), the JPEG bytes (the studio page's
/// protocol, README "Studio page").
pub fn encode_message(
    frame: &PreviewFrame,
    jpeg: &[u8],
    jpeg_scale: f32,
    sent_unix_ms: f64,
) -> Vec<u8> {
    let s = frame.scale.input_from_work();
    let points = frame.points.as_ref().map(|points| {
        points
            .iter()
            .map(|p| {
                json!({
                    "name": p.name,
                    "x": p.point_in_image.x * s.x,
                    "y": p.point_in_image.y * s.y,
                    "confidence": p.confidence,
                })
            })
            .collect::<Vec<_>>()
    });
    let step = frame
        .outline_in_image
        .len()
        .div_ceil(MAX_OUTLINE_POINTS)
        .max(1);
    let outline = (!frame.outline_in_image.is_empty()).then(|| {
        frame
            .outline_in_image
            .iter()
            .step_by(step)
            .map(|p| [(p.x * s.x).round(), (p.y * s.y).round()])
            .collect::<Vec<_>>()
    });
    let skin = frame
        .skin
        .iter()
        .map(|b| {
            json!({
                "label": b.label,
                "x": b.center_in_image.x * s.x,
                "y": b.center_in_image.y * s.y,
                "r": b.radius_px * (s.x * s.y).sqrt(),
            })
        })
        .collect::<Vec<_>>();
    let header = json!({
        "type": "frame",
        "frame": frame.frame,
        "time_s": frame.time_s,
        "capture_unix_ms": frame.capture_unix_ms,
        "sent_unix_ms": sent_unix_ms,
        "state": frame.state,
        "width": frame.scale.input_size.0,
        "height": frame.scale.input_size.1,
        "jpeg_scale": jpeg_scale / s.x,
        "points": points,
        "outline": outline,
        "skin": skin,
        "motion": frame.motion,
    })
    .to_string();
    let len = u32::try_from(header.len()).unwrap_or(u32::MAX);
    let mut message = Vec::with_capacity(4 + header.len() + jpeg.len());
    message.extend_from_slice(&len.to_le_bytes());
    message.extend_from_slice(header.as_bytes());
    message.extend_from_slice(jpeg);
    message
}

/// Wall-clock time now, Unix ms.
pub fn unix_ms_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

/// Downscales `image` to `width` (never up) and encodes it as JPEG into
/// `jpeg`; returns the scale (JPEG pixels per input pixel).
fn encode_jpeg(
    image: &ImageBgr8,
    width: u32,
    quality: u8,
    small: &mut Mat,
    jpeg: &mut Vector<u8>,
) -> Result<f32, PreviewError> {
    let err = |op| move |source| PreviewError { op, source };
    let mat = Mat::new_rows_cols_with_bytes::<opencv::core::Vec3b>(
        image.height as i32,
        image.width as i32,
        &image.data,
    )
    .map_err(err("Mat"))?;
    let params = Vector::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, i32::from(quality)]);
    if width >= image.width {
        imgcodecs::imencode(".jpg", &mat, jpeg, &params).map_err(err("imencode"))?;
        return Ok(1.0);
    }
    let scale = width as f32 / image.width as f32;
    let height = ((image.height as f32 * scale).round() as i32).max(1);
    imgproc::resize(
        &mat,
        small,
        Size::new(width as i32, height),
        0.0,
        0.0,
        // Area averaging: the downscale that does not alias thin limbs.
        imgproc::INTER_AREA,
    )
    .map_err(err("resize"))?;
    imgcodecs::imencode(".jpg", small, jpeg, &params).map_err(err("imencode"))?;
    Ok(scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::prelude::MatTraitConst;

    fn frame(index: u64, fps: f64) -> PreviewFrame {
        let mut image = ImageBgr8::new(64, 48);
        image.data.fill(200);
        PreviewFrame {
            frame: index,
            time_s: index as f64 / fps,
            capture_unix_ms: 1.0e12,
            image: Arc::new(image),
            state: "tracking",
            points: Some(vec![PreviewPoint {
                name: "Hips",
                point_in_image: Vec2::new(32.0, 20.0),
                confidence: 0.5,
            }]),
            outline_in_image: (0..1000).map(|i| Vec2::new(i as f32, 1.0)).collect(),
            skin: vec![],
            motion: Some(vec![0.0; 54]),
            scale: WorkScale::identity(64, 48),
        }
    }

    fn split(message: &[u8]) -> (serde_json::Value, &[u8]) {
        let len = u32::from_le_bytes(message[..4].try_into().expect("4 bytes")) as usize;
        let header = serde_json::from_slice(&message[4..4 + len]).expect("JSON header");
        (header, &message[4 + len..])
    }

    #[test]
    fn a_frame_becomes_a_header_and_a_decodable_jpeg_at_the_configured_width() {
        let cfg = PreviewConfig {
            width: 32,
            ..PreviewConfig::default()
        };
        let message = PreviewEncoder::new(&cfg)
            .encode(&frame(0, 30.0))
            .expect("encode");
        let (header, jpeg) = split(&message);
        assert_eq!(header["type"], "frame");
        assert_eq!(header["jpeg_scale"], 0.5);
        assert_eq!(header["points"][0]["name"], "Hips");
        assert_eq!(header["points"][0]["x"], 32.0);
        assert_eq!(header["motion"].as_array().map(Vec::len), Some(54));
        let outline = header["outline"].as_array().expect("outline");
        assert!(outline.len() <= MAX_OUTLINE_POINTS && outline.len() >= 300);
        let decoded = imgcodecs::imdecode(&Vector::from_slice(jpeg), imgcodecs::IMREAD_COLOR)
            .expect("a JPEG");
        assert_eq!((decoded.cols(), decoded.rows()), (32, 24));
        let mean = opencv::core::mean(&decoded, &opencv::core::no_array()).expect("mean");
        assert!((mean[0] - 200.0).abs() < 3.0, "{mean:?}");
    }

    #[test]
    fn a_working_frame_is_described_in_the_input_pixels() {
        // The 64x48 working image of a 192x144 input (scale 3): the page's
        // canvas is the input's, the JPEG a sixth of it at width 32.
        let mut f = frame(0, 30.0);
        f.scale = WorkScale::from_working_width((192, 144), 64);
        f.skin = vec![PreviewBlob {
            label: "face",
            center_in_image: Vec2::new(10.0, 5.0),
            radius_px: 2.0,
        }];
        let cfg = PreviewConfig {
            width: 32,
            ..PreviewConfig::default()
        };
        let message = PreviewEncoder::new(&cfg).encode(&f).expect("encode");
        let (header, _) = split(&message);
        assert_eq!(
            (header["width"].clone(), header["height"].clone()),
            (192.into(), 144.into())
        );
        let jpeg_scale = header["jpeg_scale"].as_f64().expect("scale");
        assert!((jpeg_scale - 1.0 / 6.0).abs() < 1e-6, "{jpeg_scale}");
        assert_eq!(header["points"][0]["x"], 96.0);
        assert_eq!(header["points"][0]["y"], 60.0);
        assert_eq!(header["skin"][0]["x"], 30.0);
        assert_eq!(header["skin"][0]["r"], 6.0);
        assert_eq!(header["outline"][0][0], 0.0);
        assert_eq!(header["outline"][0][1], 3.0);
    }

    #[test]
    fn the_rate_is_capped_in_media_time_and_restarts_on_a_new_input() {
        let taken = |max_fps: f64, fps: f64, n: u64| {
            let mut rate = PreviewRate::new(&PreviewConfig {
                max_fps,
                ..PreviewConfig::default()
            });
            (0..n).filter(|i| rate.take(*i as f64 / fps)).count()
        };
        // 1 s of a 60 fps input at 15 fps: 15 frames.
        assert_eq!(taken(15.0, 60.0, 60), 15);
        // A 30 fps input at max_fps 30 keeps every frame.
        assert_eq!(taken(30.0, 30.0, 30), 30);
        let mut rate = PreviewRate::new(&PreviewConfig::default());
        assert!(rate.take(5.0));
        assert!(!rate.take(5.01));
        assert!(rate.take(0.0), "time went back: a new input");
    }

    #[test]
    fn bad_settings_are_named() {
        let cfg = PreviewConfig {
            max_fps: 0.0,
            width: 10,
            jpeg_quality: 0,
        };
        let problems = cfg.problems().join("\n");
        for key in ["studio.max_fps", "studio.width", "studio.jpeg_quality"] {
            assert!(problems.contains(key), "{problems}");
        }
        assert!(PreviewConfig::default().problems().is_empty());
    }
}
