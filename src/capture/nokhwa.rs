//! Cameras through the nokhwa crate (cargo feature `nokhwa`): AVFoundation
//! on macOS, Media Foundation on Windows, V4L on Linux, for
//! `--source nokhwa:INDEX`. Frames are taken raw (MJPEG or YUYV) and
//! converted by the same OpenCV path as V4L2 frames.
//!
//! Limits of this back end, from nokhwa's API: no dequeue timeout (a frame
//! call blocks until the backend returns or fails), no driver sequence
//! numbers (no driver-drop count), and no lock of the automatic controls
//! (nokhwa has no portable switch for auto exposure / white balance / gain,
//! so [`VideoDevice::controls`] reports none and nothing is written).

use std::time::Duration;

use nokhwa::pixel_format::RgbFormat;
use nokhwa::utils::{CameraFormat, CameraIndex, FrameFormat, RequestedFormat, RequestedFormatType};
use nokhwa::{Buffer, Camera, NokhwaError};

use super::live::{
    CameraError, CaptureFormat, DeviceOpener, FormatOffer, Interval, RawFrame, VideoDevice,
};

/// A camera opened through nokhwa.
pub struct NokhwaDevice {
    name: String,
    camera: Camera,
    /// The last frame, borrowed by the caller until the next dequeue.
    current: Option<Buffer>,
}

impl std::fmt::Debug for NokhwaDevice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NokhwaDevice")
            .field("name", &self.name)
            .finish()
    }
}

fn fourcc_of(format: FrameFormat) -> [u8; 4] {
    match format {
        FrameFormat::MJPEG => *b"MJPG",
        FrameFormat::YUYV => *b"YUYV",
        FrameFormat::NV12 => *b"NV12",
        FrameFormat::GRAY => *b"GREY",
        FrameFormat::RAWRGB => *b"RGB3",
        FrameFormat::RAWBGR => *b"BGR3",
    }
}

fn frame_format_of(fourcc: [u8; 4]) -> Option<FrameFormat> {
    match &fourcc {
        b"MJPG" => Some(FrameFormat::MJPEG),
        b"YUYV" => Some(FrameFormat::YUYV),
        _ => None,
    }
}

/// nokhwa's formats as offers, one per (format, size) with its rates.
fn offers_of(formats: &[CameraFormat]) -> Vec<FormatOffer> {
    let mut offers: Vec<FormatOffer> = Vec::new();
    for format in formats {
        let fourcc = fourcc_of(format.format());
        let (width, height) = (format.width(), format.height());
        let interval = Interval::from_fps(format.frame_rate());
        match offers
            .iter_mut()
            .find(|o| (o.fourcc, o.width, o.height) == (fourcc, width, height))
        {
            Some(offer) => offer.intervals.push(interval),
            None => offers.push(FormatOffer {
                fourcc,
                width,
                height,
                intervals: vec![interval],
            }),
        }
    }
    offers
}

impl NokhwaDevice {
    fn backend(&self, what: &str, error: NokhwaError) -> CameraError {
        CameraError::Backend {
            device: self.name.clone(),
            message: format!("{what}: {error}"),
        }
    }
}

impl VideoDevice for NokhwaDevice {
    fn formats(&mut self) -> Result<Vec<FormatOffer>, CameraError> {
        let formats = self
            .camera
            .compatible_camera_formats()
            .map_err(|e| self.backend("listing formats", e))?;
        Ok(offers_of(&formats))
    }

    fn set_format(&mut self, wanted: &CaptureFormat) -> Result<CaptureFormat, CameraError> {
        let frame_format =
            frame_format_of(wanted.fourcc).ok_or_else(|| CameraError::UnsupportedFourcc {
                device: self.name.clone(),
                fourcc: super::live::fourcc_text(wanted.fourcc),
            })?;
        let fps = wanted.interval.map_or(0, |i| {
            i.fps().round().clamp(0.0, f64::from(u32::MAX)) as u32
        });
        let request = RequestedFormat::new::<RgbFormat>(RequestedFormatType::Exact(
            CameraFormat::new_from(wanted.width, wanted.height, frame_format, fps),
        ));
        let got = self
            .camera
            .set_camera_requset(request)
            .map_err(|e| self.backend("setting the format", e))?;
        Ok(CaptureFormat {
            fourcc: fourcc_of(got.format()),
            width: got.width(),
            height: got.height(),
            stride: 0,
            interval: (got.frame_rate() > 0).then(|| Interval::from_fps(got.frame_rate())),
        })
    }

    fn controls(&mut self) -> Result<Vec<u32>, CameraError> {
        Ok(Vec::new())
    }

    fn control(&mut self, id: u32) -> Result<i64, CameraError> {
        Err(CameraError::Backend {
            device: self.name.clone(),
            message: format!("control {id:#x}: controls are not handled through nokhwa"),
        })
    }

    fn set_control(&mut self, id: u32, _value: i64) -> Result<(), CameraError> {
        self.control(id).map(|_| ())
    }

    /// Blocks until nokhwa returns a frame (`_timeout` cannot be passed
    /// on); any failure is taken as the camera being gone, so that the
    /// source reopens it.
    fn dequeue(&mut self, _timeout: Duration) -> Result<RawFrame<'_>, CameraError> {
        if !self.camera.is_stream_open() {
            self.camera
                .open_stream()
                .map_err(|e| self.backend("opening the stream", e))?;
        }
        let buffer = self.camera.frame().map_err(|e| CameraError::Gone {
            device: self.name.clone(),
            reason: e.to_string(),
        })?;
        let buffer = self.current.insert(buffer);
        Ok(RawFrame {
            data: buffer.buffer(),
            sequence: None,
        })
    }
}

impl Drop for NokhwaDevice {
    fn drop(&mut self) {
        if self.camera.is_stream_open() {
            if let Err(e) = self.camera.stop_stream() {
                tracing::debug!(camera = %self.name, "stopping the stream: {e}");
            }
        }
    }
}

/// How long to wait for the user to answer macOS's camera permission
/// dialog on the first run.
const PERMISSION_WAIT: Duration = Duration::from_secs(60);

/// macOS asks the user before an app may use a camera; nokhwa must be
/// initialised (which shows the dialog) before anything else. Elsewhere
/// nokhwa reports the permission as given at once.
fn ensure_permission(name: &str) -> Result<(), CameraError> {
    if nokhwa::nokhwa_check() {
        return Ok(());
    }
    let (tx, rx) = std::sync::mpsc::channel();
    nokhwa::nokhwa_initialize(move |granted| {
        let _ = tx.send(granted);
    });
    match rx.recv_timeout(PERMISSION_WAIT) {
        Ok(true) => Ok(()),
        Ok(false) | Err(_) => Err(CameraError::Open {
            device: name.to_string(),
            cause: std::io::Error::new(
                std::io::ErrorKind::PermissionDenied,
                "camera permission not granted (macOS: System Settings → Privacy & \
                 Security → Camera)",
            ),
        }),
    }
}

/// Opens camera `index` through nokhwa.
#[derive(Debug, Clone)]
pub struct NokhwaOpener {
    pub index: u32,
}

impl DeviceOpener for NokhwaOpener {
    type Device = NokhwaDevice;

    fn open(&mut self) -> Result<NokhwaDevice, CameraError> {
        let name = self.name();
        ensure_permission(&name)?;
        let request = RequestedFormat::new::<RgbFormat>(RequestedFormatType::None);
        let camera = Camera::new(CameraIndex::Index(self.index), request).map_err(|e| {
            CameraError::Open {
                device: name.clone(),
                cause: std::io::Error::other(e.to_string()),
            }
        })?;
        Ok(NokhwaDevice {
            name,
            camera,
            current: None,
        })
    }

    fn name(&self) -> String {
        format!("nokhwa camera {}", self.index)
    }
}

/// What `mocapd devices` prints of the cameras nokhwa sees, one line
/// each with the index for `--source nokhwa:INDEX`.
pub fn describe_nokhwa_cameras() -> String {
    match nokhwa::query(nokhwa::utils::ApiBackend::Auto) {
        Ok(cameras) if cameras.is_empty() => "nokhwa: no cameras found\n".to_string(),
        Ok(cameras) => cameras
            .iter()
            .map(|c| {
                format!(
                    "nokhwa:{}: {} ({})\n",
                    c.index(),
                    c.human_name(),
                    c.description()
                )
            })
            .collect(),
        Err(e) => format!("nokhwa: cannot list cameras: {e}\n"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nokhwa_formats_group_into_offers_per_size() {
        let formats = [
            CameraFormat::new_from(640, 480, FrameFormat::YUYV, 30),
            CameraFormat::new_from(640, 480, FrameFormat::YUYV, 15),
            CameraFormat::new_from(640, 480, FrameFormat::MJPEG, 30),
            CameraFormat::new_from(1280, 720, FrameFormat::NV12, 30),
        ];
        let offers = offers_of(&formats);
        assert_eq!(offers.len(), 3);
        assert_eq!(offers[0].fourcc, *b"YUYV");
        assert_eq!(
            offers[0].intervals,
            vec![Interval::from_fps(30), Interval::from_fps(15)]
        );
        assert_eq!(frame_format_of(*b"NV12"), None);
        assert_eq!(frame_format_of(offers[1].fourcc), Some(FrameFormat::MJPEG));
    }
}
