//! A scripted camera for the unit tests: formats, controls that record
//! every write, and a queue of frames and failures.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::device::{
    CameraError, CaptureFormat, DeviceOpener, FormatOffer, Interval, RawFrame, VideoDevice,
};

/// One `set_control` call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Write(pub u32, pub i64);

/// What the next `dequeue` does.
#[derive(Debug, Clone)]
pub(crate) enum Step {
    /// A frame with these bytes and this driver sequence number.
    Frame(Vec<u8>, u32),
    /// No frame within the timeout.
    Timeout,
    /// The device vanished (ENODEV).
    Unplug,
}

/// State shared by a fake and its test, so that writes stay visible after
/// the source that owns the device is dropped.
#[derive(Debug, Default)]
pub(crate) struct Shared {
    pub values: BTreeMap<u32, i64>,
    pub writes: Vec<Write>,
    pub refused: BTreeSet<u32>,
}

/// A fake camera.
#[derive(Debug)]
pub(crate) struct FakeDevice {
    pub offers: Vec<FormatOffer>,
    pub shared: Arc<Mutex<Shared>>,
    pub steps: VecDeque<Step>,
    current: Vec<u8>,
}

impl FakeDevice {
    pub(crate) fn new(offers: Vec<FormatOffer>, shared: Arc<Mutex<Shared>>) -> FakeDevice {
        FakeDevice {
            offers,
            shared,
            steps: VecDeque::new(),
            current: Vec::new(),
        }
    }

    pub(crate) fn with_controls(values: &[(u32, i64)]) -> FakeDevice {
        let shared = Shared {
            values: values.iter().copied().collect(),
            ..Shared::default()
        };
        FakeDevice::new(Vec::new(), Arc::new(Mutex::new(shared)))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Shared> {
        self.shared.lock().expect("fake state")
    }

    pub(crate) fn writes(&self) -> Vec<Write> {
        self.lock().writes.clone()
    }

    pub(crate) fn clear_writes(&mut self) {
        self.lock().writes.clear();
    }

    pub(crate) fn refuse(&mut self, id: u32) {
        self.lock().refused.insert(id);
    }

    pub(crate) fn value(&self, id: u32) -> Option<i64> {
        self.lock().values.get(&id).copied()
    }
}

/// A 2x2 YUYV camera at 30 fps.
pub(crate) fn yuyv_2x2_offers() -> Vec<FormatOffer> {
    vec![FormatOffer {
        fourcc: *b"YUYV",
        width: 2,
        height: 2,
        intervals: vec![Interval::from_fps(30)],
    }]
}

/// A grey 2x2 YUYV frame of luma `y`.
pub(crate) fn grey_yuyv_2x2(y: u8) -> Vec<u8> {
    [y, 128, y, 128].repeat(2)
}

impl VideoDevice for FakeDevice {
    fn formats(&mut self) -> Result<Vec<FormatOffer>, CameraError> {
        Ok(self.offers.clone())
    }

    fn set_format(&mut self, wanted: &CaptureFormat) -> Result<CaptureFormat, CameraError> {
        Ok(*wanted)
    }

    fn controls(&mut self) -> Result<Vec<u32>, CameraError> {
        Ok(self.lock().values.keys().copied().collect())
    }

    fn control(&mut self, id: u32) -> Result<i64, CameraError> {
        self.lock()
            .values
            .get(&id)
            .copied()
            .ok_or(CameraError::Backend {
                device: "fake".into(),
                message: format!("no control {id:#x}"),
            })
    }

    fn set_control(&mut self, id: u32, value: i64) -> Result<(), CameraError> {
        let mut shared = self.lock();
        if shared.refused.contains(&id) {
            return Err(CameraError::Backend {
                device: "fake".into(),
                message: format!("control {id:#x} refused"),
            });
        }
        shared.writes.push(Write(id, value));
        shared.values.insert(id, value);
        Ok(())
    }

    fn dequeue(&mut self, timeout: Duration) -> Result<RawFrame<'_>, CameraError> {
        match self.steps.pop_front() {
            Some(Step::Frame(data, sequence)) => {
                self.current = data;
                Ok(RawFrame {
                    data: &self.current,
                    sequence: Some(sequence),
                })
            }
            Some(Step::Timeout) => Err(CameraError::Timeout {
                device: "fake".into(),
                timeout,
            }),
            Some(Step::Unplug) | None => Err(CameraError::Gone {
                device: "fake".into(),
                reason: "ENODEV".into(),
            }),
        }
    }
}

/// Opens fake devices from a script: each `open` takes the next entry,
/// `None` failing as an absent device node would.
#[derive(Debug)]
pub(crate) struct FakeOpener {
    pub script: VecDeque<Option<Vec<Step>>>,
    pub offers: Vec<FormatOffer>,
    pub shared: Arc<Mutex<Shared>>,
    pub opens: Arc<Mutex<u32>>,
}

impl FakeOpener {
    pub(crate) fn new(script: Vec<Option<Vec<Step>>>, controls: &[(u32, i64)]) -> FakeOpener {
        let shared = Shared {
            values: controls.iter().copied().collect(),
            ..Shared::default()
        };
        FakeOpener {
            script: script.into(),
            offers: yuyv_2x2_offers(),
            shared: Arc::new(Mutex::new(shared)),
            opens: Arc::new(Mutex::new(0)),
        }
    }
}

impl DeviceOpener for FakeOpener {
    type Device = FakeDevice;

    fn open(&mut self) -> Result<FakeDevice, CameraError> {
        *self.opens.lock().expect("opens") += 1;
        match self.script.pop_front() {
            Some(Some(steps)) => {
                let mut device = FakeDevice::new(self.offers.clone(), self.shared.clone());
                device.steps = steps.into();
                Ok(device)
            }
            _ => Err(CameraError::Open {
                device: "fake".into(),
                cause: std::io::Error::from(std::io::ErrorKind::NotFound),
            }),
        }
    }

    fn name(&self) -> String {
        "fake".to_string()
    }
}
