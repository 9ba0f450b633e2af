//! Live cameras, independent of the driver API: what a camera device
//! offers and is asked for ([`VideoDevice`]), format negotiation, conversion
//! of the driver's pixels to BGR, driver-drop counting, the locking of the
//! camera's automatic controls, and [`LiveSource`], the pipeline source that
//! reconnects to an unplugged camera. The V4L2 (`v4l2/`) and nokhwa
//! (`nokhwa.rs`) back ends only implement [`VideoDevice`] and
//! [`DeviceOpener`], so everything here is unit-tested with a fake device.

pub(crate) mod controls;
mod convert;
mod device;
mod negotiate;
mod recorded;
mod source;

#[cfg(test)]
pub(crate) mod fake;

pub use controls::{
    CameraControls, ControlLock, ControlStep, StepValue, CID_AUTOGAIN, CID_AUTO_WHITE_BALANCE,
    CID_EXPOSURE_ABSOLUTE, CID_EXPOSURE_AUTO, CID_GAIN, CID_WHITE_BALANCE_TEMPERATURE,
    EXPOSURE_MANUAL, LOCK_STEPS,
};
pub use convert::{convert_frame, mjpeg_to_bgr, yuyv_to_bgr};
pub use device::{
    fourcc_text, CameraError, CaptureFormat, DeviceOpener, FormatOffer, Interval, PixelFormat,
    RawFrame, VideoDevice,
};
pub use negotiate::{negotiate, FormatRequest};
pub use recorded::{RecordedCamera, RecordedCameraOpener, DRIVER_BUFFERS};
pub use source::{
    open_live, Backoff, LiveCounters, LiveCounts, LiveOptions, LiveSource, SequenceGaps,
    DEFAULT_BACKOFF_INITIAL, DEFAULT_BACKOFF_MAX, DEFAULT_DEQUEUE_TIMEOUT,
    MAX_CONSECUTIVE_TIMEOUTS,
};
