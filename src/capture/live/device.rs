//! What a camera is to the rest of the crate: the [`VideoDevice`] trait
//! (formats, controls, frames), its opener, and the errors of both.

use std::fmt;
use std::time::Duration;

/// A frame interval as the driver states it: `numerator / denominator`
/// seconds per frame (V4L2 `struct v4l2_fract`, e.g. 1/30).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interval {
    pub numerator: u32,
    pub denominator: u32,
}

impl Interval {
    /// The interval of `fps` frames per second, for a whole rate.
    pub fn from_fps(fps: u32) -> Interval {
        Interval {
            numerator: 1,
            denominator: fps,
        }
    }

    /// Frames per second; 0 for a degenerate interval (numerator 0).
    pub fn fps(self) -> f64 {
        if self.numerator == 0 {
            0.0
        } else {
            f64::from(self.denominator) / f64::from(self.numerator)
        }
    }
}

/// The pixel formats whose frames are converted to BGR here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// Motion JPEG: one JPEG image per frame (decoded with OpenCV).
    Mjpeg,
    /// Packed 4:2:2 YUV, `Y0 U Y1 V` per pair of pixels.
    Yuyv,
}

impl PixelFormat {
    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Mjpeg => *b"MJPG",
            PixelFormat::Yuyv => *b"YUYV",
        }
    }

    /// The format of a four-character code; `JPEG` is MJPEG under the
    /// name some drivers use. `None` for any format not converted here.
    pub fn from_fourcc(fourcc: [u8; 4]) -> Option<PixelFormat> {
        match &fourcc {
            b"MJPG" | b"JPEG" => Some(PixelFormat::Mjpeg),
            b"YUYV" => Some(PixelFormat::Yuyv),
            _ => None,
        }
    }

    /// Parses `capture.format`'s values `mjpg` / `yuyv` (any case).
    pub fn parse(name: &str) -> Option<PixelFormat> {
        match name.to_ascii_uppercase().as_str() {
            "MJPG" | "MJPEG" => Some(PixelFormat::Mjpeg),
            "YUYV" => Some(PixelFormat::Yuyv),
            _ => None,
        }
    }
}

/// A four-character code as text (non-printable bytes as `?`).
pub fn fourcc_text(fourcc: [u8; 4]) -> String {
    fourcc
        .iter()
        .map(|&b| if b.is_ascii_graphic() { b as char } else { '?' })
        .collect()
}

/// One frame size of one pixel format offered by a device, with the frame
/// intervals it offers at that size.
#[derive(Debug, Clone, PartialEq)]
pub struct FormatOffer {
    pub fourcc: [u8; 4],
    pub width: u32,
    pub height: u32,
    /// Empty when the driver lists none (it then runs at its own rate).
    pub intervals: Vec<Interval>,
}

/// A format to capture in: asked for, or what the driver really gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CaptureFormat {
    pub fourcc: [u8; 4],
    pub width: u32,
    pub height: u32,
    /// Bytes per row of the driver's buffer (0 = packed, `width × 2` for
    /// YUYV); only meaningful in what the driver gave.
    pub stride: u32,
    /// `None`: the driver's own rate (it offers no interval to set).
    pub interval: Option<Interval>,
}

impl fmt::Display for CaptureFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {}x{}",
            fourcc_text(self.fourcc),
            self.width,
            self.height
        )?;
        match self.interval {
            Some(interval) => write!(f, " @ {:.2} fps", interval.fps()),
            None => write!(f, " @ driver's rate"),
        }
    }
}

/// One dequeued frame, borrowed from the driver's buffer until the next
/// call on the device.
#[derive(Debug)]
pub struct RawFrame<'a> {
    /// The buffer's used bytes.
    pub data: &'a [u8],
    /// The driver's buffer sequence number, where the API gives one; a gap
    /// between two frames is frames the driver dropped.
    pub sequence: Option<u32>,
}

/// A camera as the capture code needs it. Implemented over the v4l crate,
/// over nokhwa, and by a fake in the unit tests.
pub trait VideoDevice: Send {
    /// Every (pixel format, frame size) the device offers, with its frame
    /// intervals.
    fn formats(&mut self) -> Result<Vec<FormatOffer>, CameraError>;

    /// Asks for `wanted` and returns what the driver really set (drivers
    /// adjust sizes and rates to what they can do).
    fn set_format(&mut self, wanted: &CaptureFormat) -> Result<CaptureFormat, CameraError>;

    /// The ids of the controls the device has (V4L2 control ids).
    fn controls(&mut self) -> Result<Vec<u32>, CameraError>;

    /// A control's current value.
    fn control(&mut self, id: u32) -> Result<i64, CameraError>;

    /// Sets a control.
    fn set_control(&mut self, id: u32, value: i64) -> Result<(), CameraError>;

    /// The next frame, waiting at most `timeout` ([`CameraError::Timeout`]
    /// then). Streaming starts at the first call.
    fn dequeue(&mut self, timeout: Duration) -> Result<RawFrame<'_>, CameraError>;
}

/// Opens (and, after an unplug, reopens) one camera.
pub trait DeviceOpener: Send {
    type Device: VideoDevice;

    /// Opens the camera.
    fn open(&mut self) -> Result<Self::Device, CameraError>;

    /// The camera's name in messages (`/dev/video0`, `nokhwa camera 0`).
    fn name(&self) -> String;
}

/// Errors of a live camera; each names the device.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("camera {device}: cannot open it: {cause}")]
    Open {
        device: String,
        cause: std::io::Error,
    },
    #[error("camera {device}: {op} failed: {cause}")]
    Io {
        device: String,
        op: &'static str,
        cause: std::io::Error,
    },
    #[error("camera {device}: the device is gone (unplugged?): {reason}")]
    Gone { device: String, reason: String },
    #[error("camera {device}: no frame within {} ms", timeout.as_millis())]
    Timeout { device: String, timeout: Duration },
    #[error(
        "camera {device}: offers no format mocapd can convert (MJPG or YUYV needed); \
         it offers: {offered}"
    )]
    NoUsableFormat { device: String, offered: String },
    #[error("camera {device}: the driver set pixel format {fourcc}, which mocapd cannot convert")]
    UnsupportedFourcc { device: String, fourcc: String },
    #[error(
        "camera {device}: came back at {found_width}x{found_height} after a reconnect, \
         but the run started at {width}x{height}"
    )]
    SizeChanged {
        device: String,
        width: u32,
        height: u32,
        found_width: u32,
        found_height: u32,
    },
    #[error("camera {device}: frame {frame} cannot be converted to BGR: {reason}")]
    Convert {
        device: String,
        frame: u64,
        reason: String,
    },
    #[error("camera {device}: {message}")]
    Backend { device: String, message: String },
}

impl CameraError {
    /// An io error of `op`, as [`CameraError::Gone`] when the device has
    /// vanished (ENODEV, or ENXIO/EIO which some USB stacks return on
    /// unplug).
    pub fn from_io(device: &str, op: &'static str, source: std::io::Error) -> CameraError {
        const ENXIO: i32 = 6;
        const EIO: i32 = 5;
        const ENODEV: i32 = 19;
        match source.raw_os_error() {
            Some(ENODEV) | Some(ENXIO) | Some(EIO) => CameraError::Gone {
                device: device.to_string(),
                reason: format!("{op}: {source}"),
            },
            _ if source.kind() == std::io::ErrorKind::TimedOut => CameraError::Timeout {
                device: device.to_string(),
                timeout: Duration::ZERO,
            },
            _ => CameraError::Io {
                device: device.to_string(),
                op,
                cause: source,
            },
        }
    }

    /// Whether reopening the device may help (unplugged, open failing,
    /// the stream broken), as opposed to a setup that cannot work.
    pub fn is_disconnect(&self) -> bool {
        matches!(
            self,
            CameraError::Gone { .. } | CameraError::Open { .. } | CameraError::Io { .. }
        )
    }
}
