//! A camera that plays a recording: the JPEG frames of an MJPEG video,
//! served through the live path ([`super::LiveSource`]: format
//! negotiation, dequeue with a timeout, sequence gaps, MJPEG decoding at
//! the working size, the drop-oldest edge) at the recording's rate, looping
//! for ever as a camera never ends (`--source camera-replay:FILE`).
//!
//! What it stands in for is an MJPEG webcam after its driver: it offers one
//! format (MJPG at the recording's size and rate), keeps frames in
//! [`DRIVER_BUFFERS`] slots as a V4L2 driver's queue does, and drops the
//! oldest when the reader falls behind (a gap in the sequence numbers, as a
//! real driver reports). It has no controls. What it does not exercise is
//! the kernel side: the v4l crate's memory-mapped buffers.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio;

use super::device::{
    CameraError, CaptureFormat, DeviceOpener, FormatOffer, Interval, PixelFormat, RawFrame,
    VideoDevice,
};

/// Buffers a V4L2 webcam driver usually queues (the v4l crate's and most
/// capture programs' default is 4): a reader later than this loses frames.
pub const DRIVER_BUFFERS: u64 = 4;

/// OpenCV's FFmpeg reader hands over the compressed packets instead of
/// decoded frames with this `CAP_PROP_FORMAT` value (its "raw mode").
const CAP_FORMAT_RAW_PACKETS: f64 = -1.0;

/// The frames of one recording, shared by every device the opener opens
/// (a reconnect plays on from the same frames).
#[derive(Debug)]
struct Frames {
    jpegs: Vec<Vec<u8>>,
    width: u32,
    height: u32,
    interval: Interval,
}

/// Opens [`RecordedCamera`]s on one MJPEG recording, read once into memory
/// (so that the file system costs nothing per frame, as a driver's DMA
/// buffers cost the reader nothing).
#[derive(Debug)]
pub struct RecordedCameraOpener {
    path: PathBuf,
    frames: Arc<Frames>,
}

impl RecordedCameraOpener {
    /// Reads every JPEG packet of the MJPEG video at `path`. Errors name
    /// the file: unreadable, not a video, not Motion JPEG, or no frames.
    pub fn load(path: &Path) -> Result<RecordedCameraOpener, CameraError> {
        let device = path.display().to_string();
        let io_error = |op: &'static str, message: String| CameraError::Io {
            device: device.clone(),
            op,
            cause: std::io::Error::other(message),
        };
        std::fs::File::open(path).map_err(|cause| CameraError::Open {
            device: device.clone(),
            cause,
        })?;
        let mut capture = videoio::VideoCapture::from_file(&device, videoio::CAP_FFMPEG)
            .map_err(|e| io_error("open the recording", e.to_string()))?;
        if !capture.is_opened().unwrap_or(false) {
            return Err(io_error("open the recording", "not a video".into()));
        }
        let fourcc = capture
            .get(videoio::CAP_PROP_FOURCC)
            .map(|code| (code as u32).to_le_bytes())
            .unwrap_or([0; 4]);
        if PixelFormat::from_fourcc(fourcc) != Some(PixelFormat::Mjpeg) {
            return Err(CameraError::Backend {
                device,
                message: format!(
                    "a camera replay needs a Motion JPEG video (e.g. `ffmpeg -i IN -c:v mjpeg \
                     -q:v 3 OUT.avi`); this one is {}",
                    super::device::fourcc_text(fourcc)
                ),
            });
        }
        let fps = capture
            .get(videoio::CAP_PROP_FPS)
            .ok()
            .filter(|f| f.is_finite() && *f >= 1.0)
            .unwrap_or(crate::capture::DEFAULT_FPS);
        let dimension = |capture: &videoio::VideoCapture, prop| {
            capture
                .get(prop)
                .ok()
                .filter(|v| v.is_finite() && *v >= 1.0)
                .map_or(0, |v| v.round() as u32)
        };
        let width = dimension(&capture, videoio::CAP_PROP_FRAME_WIDTH);
        let height = dimension(&capture, videoio::CAP_PROP_FRAME_HEIGHT);
        if !capture
            .set(videoio::CAP_PROP_FORMAT, CAP_FORMAT_RAW_PACKETS)
            .unwrap_or(false)
        {
            return Err(io_error(
                "read JPEG packets",
                "OpenCV's reader has no raw mode".into(),
            ));
        }
        let mut jpegs = Vec::new();
        let mut mat = Mat::default();
        while capture
            .read(&mut mat)
            .map_err(|e| io_error("read a frame", e.to_string()))?
        {
            if mat.empty() {
                break;
            }
            let bytes = mat
                .data_bytes()
                .map_err(|e| io_error("read a frame", e.to_string()))?;
            jpegs.push(bytes.to_vec());
        }
        if jpegs.is_empty() || width == 0 || height == 0 {
            return Err(io_error("read a frame", "the video has no frames".into()));
        }
        // Whole rates (30, 25, 60) as a driver states them; others in
        // thousandths.
        let interval = if (fps - fps.round()).abs() < 1e-3 {
            Interval::from_fps(fps.round() as u32)
        } else {
            Interval {
                numerator: 1000,
                denominator: (fps * 1000.0).round() as u32,
            }
        };
        tracing::info!(
            recording = %path.display(),
            frames = jpegs.len(),
            width,
            height,
            fps,
            "camera replay: frames read"
        );
        Ok(RecordedCameraOpener {
            path: path.to_path_buf(),
            frames: Arc::new(Frames {
                jpegs,
                width,
                height,
                interval,
            }),
        })
    }

    /// Frames in one pass of the recording.
    pub fn frame_count(&self) -> usize {
        self.frames.jpegs.len()
    }
}

impl DeviceOpener for RecordedCameraOpener {
    type Device = RecordedCamera;

    fn open(&mut self) -> Result<RecordedCamera, CameraError> {
        Ok(RecordedCamera::new(self.frames.clone(), self.name()))
    }

    fn name(&self) -> String {
        format!("camera replay {}", self.path.display())
    }
}

/// One open [`RecordedCameraOpener`] device: frame `k` is due `k` frame
/// intervals after the first dequeue.
#[derive(Debug)]
pub struct RecordedCamera {
    frames: Arc<Frames>,
    name: String,
    started: Option<Instant>,
    /// The next frame to hand over (its sequence number).
    next: u64,
}

impl RecordedCamera {
    fn new(frames: Arc<Frames>, name: String) -> RecordedCamera {
        RecordedCamera {
            frames,
            name,
            started: None,
            next: 0,
        }
    }

    fn frame_interval_s(&self) -> f64 {
        let i = self.frames.interval;
        f64::from(i.numerator) / f64::from(i.denominator.max(1))
    }
}

/// The frame to hand over next and how long until it is due: `next` if
/// the reader keeps up, else the oldest still held in the driver's
/// `buffers` slots (the older ones were dropped). `elapsed_s` counts from
/// the first dequeue.
pub(crate) fn next_due(next: u64, elapsed_s: f64, interval_s: f64, buffers: u64) -> (u64, f64) {
    // The newest frame already captured.
    let newest = (elapsed_s / interval_s).floor().max(0.0) as u64;
    let oldest_held = (newest + 1).saturating_sub(buffers.max(1));
    let frame = next.max(oldest_held);
    let wait_s = (frame as f64 * interval_s - elapsed_s).max(0.0);
    (frame, wait_s)
}

impl VideoDevice for RecordedCamera {
    fn formats(&mut self) -> Result<Vec<FormatOffer>, CameraError> {
        Ok(vec![FormatOffer {
            fourcc: PixelFormat::Mjpeg.fourcc(),
            width: self.frames.width,
            height: self.frames.height,
            intervals: vec![self.frames.interval],
        }])
    }

    /// Like a driver, it gives what it has whatever is asked.
    fn set_format(&mut self, _wanted: &CaptureFormat) -> Result<CaptureFormat, CameraError> {
        Ok(CaptureFormat {
            fourcc: PixelFormat::Mjpeg.fourcc(),
            width: self.frames.width,
            height: self.frames.height,
            stride: 0,
            interval: Some(self.frames.interval),
        })
    }

    fn controls(&mut self) -> Result<Vec<u32>, CameraError> {
        Ok(Vec::new())
    }

    fn control(&mut self, id: u32) -> Result<i64, CameraError> {
        Err(CameraError::Backend {
            device: self.name.clone(),
            message: format!("a camera replay has no control {id:#x}"),
        })
    }

    fn set_control(&mut self, id: u32, _value: i64) -> Result<(), CameraError> {
        self.control(id).map(|_| ())
    }

    fn dequeue(&mut self, timeout: Duration) -> Result<RawFrame<'_>, CameraError> {
        let started = *self.started.get_or_insert_with(Instant::now);
        let interval_s = self.frame_interval_s();
        let (frame, wait_s) = next_due(
            self.next,
            started.elapsed().as_secs_f64(),
            interval_s,
            DRIVER_BUFFERS,
        );
        if wait_s > timeout.as_secs_f64() {
            std::thread::sleep(timeout);
            return Err(CameraError::Timeout {
                device: self.name.clone(),
                timeout,
            });
        }
        if wait_s > 0.0 {
            std::thread::sleep(Duration::from_secs_f64(wait_s));
        }
        self.next = frame + 1;
        let jpegs = &self.frames.jpegs;
        Ok(RawFrame {
            data: &jpegs[(frame % jpegs.len() as u64) as usize],
            // V4L2's sequence is a 32-bit counter that wraps.
            sequence: Some(frame as u32),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AT_30: f64 = 1.0 / 30.0;

    #[test]
    fn a_reader_that_keeps_up_gets_every_frame_when_it_is_due() {
        assert_eq!(next_due(0, 0.0, AT_30, 4), (0, 0.0));
        let (frame, wait) = next_due(1, 0.010, AT_30, 4);
        assert_eq!(frame, 1);
        assert!((wait - (AT_30 - 0.010)).abs() < 1e-9, "{wait}");
        // Already due: no wait.
        assert_eq!(next_due(3, 0.2, AT_30, 4).1, 0.0);
    }

    #[test]
    fn a_late_reader_gets_the_oldest_frame_still_held_and_the_rest_are_dropped() {
        // 10 intervals in, frame 10 is the newest; 4 slots hold 7..=10.
        let elapsed = 10.5 * AT_30;
        assert_eq!(next_due(2, elapsed, AT_30, 4).0, 7);
        assert_eq!(next_due(8, elapsed, AT_30, 4).0, 8);
        // One slot: only the newest.
        assert_eq!(next_due(2, elapsed, AT_30, 1).0, 10);
    }
}
