//! V4L2 cameras through the v4l crate (Linux): mmap streaming with
//! [`V4L2_BUFFERS`] buffers and a dequeue timeout, format and rate setting,
//! the lockable controls, and the listing behind `mocapd devices`.
//! Streams are stopped here, never by the v4l crate's `Drop` alone, which
//! panics on a failed stop (see `stop.rs`).

mod stop;

use std::path::{Path, PathBuf};
use std::time::Duration;

use v4l::buffer::Type as BufferType;
use v4l::control::{Control, Value};
use v4l::format::FourCC;
use v4l::frameinterval::FrameIntervalEnum;
use v4l::framesize::FrameSizeEnum;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::capture::Parameters;
use v4l::video::Capture;
use v4l::{Device, Format, Fraction};

use self::stop::stop_stream;
use super::live::{
    fourcc_text, CameraError, CaptureFormat, DeviceOpener, FormatOffer, Interval, PixelFormat,
    RawFrame, VideoDevice, LOCK_STEPS,
};

/// Driver buffers in the mmap ring: one being filled, one being read here,
/// two spare so that a slow conversion does not make the driver drop a
/// frame at once; more would only add latency.
pub const V4L2_BUFFERS: u32 = 4;

/// Standard sizes offered for a camera whose driver states a size range
/// (stepwise) instead of a list: the common webcam sizes within the range.
const STEPWISE_SIZES: [(u32, u32); 5] = [
    (320, 240),
    (640, 480),
    (800, 600),
    (1280, 720),
    (1920, 1080),
];

/// Standard rates offered within a driver's continuous interval range.
const STEPWISE_FPS: [u32; 4] = [15, 25, 30, 60];

/// A V4L2 capture device.
pub struct V4l2Device {
    name: String,
    /// Stopped by [`V4l2Device::stop_streaming`] (on a format change and
    /// in `Drop`, before `device` closes the file).
    stream: Option<Stream<'static>>,
    device: Device,
}

impl std::fmt::Debug for V4l2Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Device")
            .field("name", &self.name)
            .field("streaming", &self.stream.is_some())
            .finish()
    }
}

/// What `mocapd devices` shows of one camera.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    pub path: PathBuf,
    /// The card name (e.g. "HD Pro Webcam C920").
    pub card: String,
    pub driver: String,
    /// Bus (e.g. `usb-0000:00:14.0-1`).
    pub bus: String,
    pub formats: Vec<FormatOffer>,
}

impl V4l2Device {
    /// Opens `path`, which must be a video capture node that streams (many
    /// `/dev/video*` nodes are metadata nodes of the same camera).
    pub fn open(path: &Path) -> Result<V4l2Device, CameraError> {
        let name = path.display().to_string();
        let device = Device::with_path(path).map_err(|cause| CameraError::Open {
            device: name.clone(),
            cause,
        })?;
        let caps = device
            .query_caps()
            .map_err(|e| CameraError::from_io(&name, "VIDIOC_QUERYCAP", e))?;
        use v4l::capability::Flags;
        if !caps
            .capabilities
            .contains(Flags::VIDEO_CAPTURE | Flags::STREAMING)
        {
            return Err(CameraError::Backend {
                device: name,
                message: format!(
                    "{} is not a streaming video capture node (capabilities: {})",
                    caps.card, caps.capabilities
                ),
            });
        }
        Ok(V4l2Device {
            name,
            stream: None,
            device,
        })
    }

    /// The driver's identity (card, driver, bus).
    pub fn info(&mut self, path: &Path) -> Result<DeviceInfo, CameraError> {
        let caps = self
            .device
            .query_caps()
            .map_err(|e| CameraError::from_io(&self.name, "VIDIOC_QUERYCAP", e))?;
        Ok(DeviceInfo {
            path: path.to_path_buf(),
            card: caps.card,
            driver: caps.driver,
            bus: caps.bus,
            formats: self.formats()?,
        })
    }

    /// Stops and releases the stream, if any, through [`stop_stream`]: a
    /// failure is logged, never a panic.
    fn stop_streaming(&mut self) {
        if let Some(stream) = self.stream.take() {
            stop_stream(stream, &self.name);
        }
    }

    fn io_error(&self, op: &'static str) -> impl FnOnce(std::io::Error) -> CameraError + '_ {
        move |e| CameraError::from_io(&self.name, op, e)
    }
}

impl Drop for V4l2Device {
    /// Every way a device ends (normal close, reconnect after an unplug,
    /// an error, shutdown) stops its stream here first.
    fn drop(&mut self) {
        self.stop_streaming();
    }
}

fn interval_of(f: Fraction) -> Interval {
    Interval {
        numerator: f.numerator,
        denominator: f.denominator,
    }
}

/// Sizes of one size enumeration entry: the discrete size, or the
/// standard sizes inside a stepwise range plus its largest.
fn sizes_of(size: FrameSizeEnum) -> Vec<(u32, u32)> {
    match size {
        FrameSizeEnum::Discrete(d) => vec![(d.width, d.height)],
        FrameSizeEnum::Stepwise(s) => {
            let fits = |w: u32, h: u32| {
                (s.min_width..=s.max_width).contains(&w)
                    && (s.min_height..=s.max_height).contains(&h)
                    && (w - s.min_width) % s.step_width.max(1) == 0
                    && (h - s.min_height) % s.step_height.max(1) == 0
            };
            let mut sizes: Vec<(u32, u32)> = STEPWISE_SIZES
                .iter()
                .copied()
                .filter(|&(w, h)| fits(w, h))
                .collect();
            if !sizes.contains(&(s.max_width, s.max_height)) {
                sizes.push((s.max_width, s.max_height));
            }
            sizes
        }
    }
}

/// Intervals of one interval enumeration entry.
fn intervals_of(interval: FrameIntervalEnum) -> Vec<Interval> {
    match interval {
        FrameIntervalEnum::Discrete(f) => vec![interval_of(f)],
        FrameIntervalEnum::Stepwise(s) => {
            let (fastest, slowest) = (interval_of(s.min), interval_of(s.max));
            let mut out = vec![fastest];
            out.extend(
                STEPWISE_FPS
                    .iter()
                    .map(|&fps| Interval::from_fps(fps))
                    .filter(|i| i.fps() < fastest.fps() && i.fps() > slowest.fps()),
            );
            out.push(slowest);
            out
        }
    }
}

impl VideoDevice for V4l2Device {
    fn formats(&mut self) -> Result<Vec<FormatOffer>, CameraError> {
        let descriptions = self
            .device
            .enum_formats()
            .map_err(self.io_error("VIDIOC_ENUM_FMT"))?;
        let mut offers = Vec::new();
        for description in descriptions {
            let fourcc = description.fourcc;
            // A format whose sizes cannot be listed is still worth showing.
            let sizes = self.device.enum_framesizes(fourcc).unwrap_or_default();
            for size in sizes {
                for (width, height) in sizes_of(size.size) {
                    let intervals = self
                        .device
                        .enum_frameintervals(fourcc, width, height)
                        .unwrap_or_default()
                        .into_iter()
                        .flat_map(|i| intervals_of(i.interval))
                        .collect();
                    offers.push(FormatOffer {
                        fourcc: fourcc.repr,
                        width,
                        height,
                        intervals,
                    });
                }
            }
        }
        Ok(offers)
    }

    fn set_format(&mut self, wanted: &CaptureFormat) -> Result<CaptureFormat, CameraError> {
        // The format cannot change while buffers are mapped.
        self.stop_streaming();
        let format = Format::new(wanted.width, wanted.height, FourCC::new(&wanted.fourcc));
        let got = self
            .device
            .set_format(&format)
            .map_err(self.io_error("VIDIOC_S_FMT"))?;
        let params = match wanted.interval {
            Some(i) => self
                .device
                .set_params(&Parameters::new(Fraction::new(i.numerator, i.denominator))),
            None => self.device.params(),
        };
        // Some drivers do not support rate setting at all: their rate is
        // whatever they run at.
        let interval = params
            .ok()
            .map(|p| interval_of(p.interval))
            .filter(|i| i.fps() > 0.0);
        Ok(CaptureFormat {
            fourcc: got.fourcc.repr,
            width: got.width,
            height: got.height,
            stride: got.stride,
            interval,
        })
    }

    /// The lockable controls ([`LOCK_STEPS`]) the device has. Only those
    /// are probed: enumerating every control of an unknown driver can meet
    /// control types the v4l crate does not model.
    fn controls(&mut self) -> Result<Vec<u32>, CameraError> {
        Ok(LOCK_STEPS
            .iter()
            .map(|step| step.id)
            .filter(|&id| self.device.control(id).is_ok())
            .collect())
    }

    fn control(&mut self, id: u32) -> Result<i64, CameraError> {
        let control = self
            .device
            .control(id)
            .map_err(self.io_error("VIDIOC_G_EXT_CTRLS"))?;
        match control.value {
            Value::Integer(v) => Ok(v),
            Value::Boolean(b) => Ok(i64::from(b)),
            other => Err(CameraError::Backend {
                device: self.name.clone(),
                message: format!("control {id:#x} has a non-integer value {other:?}"),
            }),
        }
    }

    fn set_control(&mut self, id: u32, value: i64) -> Result<(), CameraError> {
        self.device
            .set_control(Control {
                id,
                value: Value::Integer(value),
            })
            .map_err(self.io_error("VIDIOC_S_EXT_CTRLS"))
    }

    fn dequeue(&mut self, timeout: Duration) -> Result<RawFrame<'_>, CameraError> {
        let name = &self.name;
        let stream = match &mut self.stream {
            Some(stream) => stream,
            slot @ None => {
                let stream =
                    Stream::with_buffers(&self.device, BufferType::VideoCapture, V4L2_BUFFERS)
                        .map_err(|e| CameraError::from_io(name, "VIDIOC_REQBUFS", e))?;
                slot.insert(stream)
            }
        };
        stream.set_timeout(timeout);
        match CaptureStream::next(stream) {
            Ok((buffer, meta)) => {
                let used = (meta.bytesused as usize).min(buffer.len());
                Ok(RawFrame {
                    data: &buffer[..used],
                    sequence: Some(meta.sequence),
                })
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => Err(CameraError::Timeout {
                device: name.clone(),
                timeout,
            }),
            Err(e) => Err(CameraError::from_io(name, "VIDIOC_DQBUF", e)),
        }
    }
}

/// Opens (and reopens) the camera at a device path.
#[derive(Debug, Clone)]
pub struct V4l2Opener {
    pub path: PathBuf,
}

impl DeviceOpener for V4l2Opener {
    type Device = V4l2Device;

    fn open(&mut self) -> Result<V4l2Device, CameraError> {
        V4l2Device::open(&self.path)
    }

    fn name(&self) -> String {
        self.path.display().to_string()
    }
}

/// `/dev/video*` device nodes, in numeric order.
pub fn video_nodes() -> Vec<PathBuf> {
    video_nodes_in(Path::new("/dev"))
}

fn video_nodes_in(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut nodes: Vec<(u32, PathBuf)> = entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name();
            let number = name.to_str()?.strip_prefix("video")?.parse::<u32>().ok()?;
            Some((number, entry.path()))
        })
        .collect();
    nodes.sort();
    nodes.into_iter().map(|(_, path)| path).collect()
}

/// The capture cameras among `/dev/video*`, with their formats; nodes that
/// are not capture devices (metadata nodes) or cannot be opened are left
/// out (logged at debug level).
pub fn list_devices() -> Vec<DeviceInfo> {
    video_nodes()
        .into_iter()
        .filter_map(|path| {
            let info = V4l2Device::open(&path).and_then(|mut device| device.info(&path));
            match info {
                Ok(info) => Some(info),
                Err(e) => {
                    tracing::debug!("skipping {}: {e}", path.display());
                    None
                }
            }
        })
        .collect()
}

/// What `mocapd devices` prints: each camera, then one line per pixel
/// format and size with its rates; a plain sentence when there is none.
pub fn describe_devices(devices: &[DeviceInfo]) -> String {
    if devices.is_empty() {
        return "no cameras found (looked at /dev/video*)\n".to_string();
    }
    let mut out = String::new();
    for device in devices {
        out.push_str(&format!(
            "{}: {} (driver {}, bus {})\n",
            device.path.display(),
            device.card,
            device.driver,
            device.bus
        ));
        if device.formats.is_empty() {
            out.push_str("  (no formats listed by the driver)\n");
        }
        for offer in &device.formats {
            let convertible = if PixelFormat::from_fourcc(offer.fourcc).is_some() {
                ""
            } else {
                "  (not usable by mocapd)"
            };
            out.push_str(&format!(
                "  {} {}x{}: {}{convertible}\n",
                fourcc_text(offer.fourcc),
                offer.width,
                offer.height,
                describe_rates(&offer.intervals)
            ));
        }
    }
    out
}

/// `30, 15, 7.5 fps`, or `rate not listed`.
fn describe_rates(intervals: &[Interval]) -> String {
    if intervals.is_empty() {
        return "rate not listed".to_string();
    }
    let rates: Vec<String> = intervals
        .iter()
        .map(|i| {
            let text = format!("{:.2}", i.fps());
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        })
        .collect();
    format!("{} fps", rates.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_listing_shows_formats_sizes_and_rates() {
        assert_eq!(
            describe_devices(&[]),
            "no cameras found (looked at /dev/video*)\n"
        );
        let camera = DeviceInfo {
            path: PathBuf::from("/dev/video0"),
            card: "HD Webcam".into(),
            driver: "uvcvideo".into(),
            bus: "usb-0000:00:14.0-1".into(),
            formats: vec![
                FormatOffer {
                    fourcc: *b"YUYV",
                    width: 640,
                    height: 480,
                    intervals: vec![
                        Interval::from_fps(30),
                        Interval {
                            numerator: 2,
                            denominator: 15,
                        },
                    ],
                },
                FormatOffer {
                    fourcc: *b"H264",
                    width: 1920,
                    height: 1080,
                    intervals: vec![],
                },
            ],
        };
        assert_eq!(
            describe_devices(&[camera]),
            "/dev/video0: HD Webcam (driver uvcvideo, bus usb-0000:00:14.0-1)\n\
             \x20 YUYV 640x480: 30, 7.5 fps\n\
             \x20 H264 1920x1080: rate not listed  (not usable by mocapd)\n"
        );
    }

    #[test]
    fn video_nodes_are_found_in_numeric_order() {
        let dir = tempfile::tempdir().expect("tmp");
        for name in ["video10", "video2", "video0", "vide", "videoX", "media0"] {
            std::fs::write(dir.path().join(name), b"").expect("write");
        }
        let nodes: Vec<String> = video_nodes_in(dir.path())
            .iter()
            .map(|p| {
                p.file_name()
                    .unwrap_or_default()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        assert_eq!(nodes, vec!["video0", "video2", "video10"]);
        assert!(video_nodes_in(&dir.path().join("absent")).is_empty());
    }

    #[test]
    fn stepwise_ranges_offer_standard_sizes_and_rates_inside_them() {
        let sizes = sizes_of(FrameSizeEnum::Stepwise(v4l::framesize::Stepwise {
            min_width: 160,
            max_width: 1280,
            step_width: 16,
            min_height: 120,
            max_height: 720,
            step_height: 8,
        }));
        // 800x600: 600 - 120 = 480 is a multiple of 8, 800 - 160 = 640 of
        // 16; 1920x1080 is outside.
        assert_eq!(sizes, vec![(320, 240), (640, 480), (800, 600), (1280, 720)]);
        let rates: Vec<f64> =
            intervals_of(FrameIntervalEnum::Stepwise(v4l::frameinterval::Stepwise {
                min: Fraction::new(1, 30),
                max: Fraction::new(1, 5),
                step: Fraction::new(1, 1),
            }))
            .iter()
            .map(|i| i.fps())
            .collect();
        assert_eq!(rates, vec![30.0, 15.0, 25.0, 5.0]);
    }

    #[test]
    fn a_missing_device_is_an_open_error_naming_it() {
        let err = V4l2Device::open(Path::new("/dev/video-does-not-exist")).expect_err("absent");
        let msg = err.to_string();
        assert!(
            msg.contains("/dev/video-does-not-exist") && msg.contains("cannot open"),
            "{msg}"
        );
    }
}
