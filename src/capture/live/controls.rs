//! Locking the camera's automatic exposure, white balance and gain once the
//! background is learnt: background subtraction compares every frame with
//! the learnt background, so a camera that re-adjusts itself when the
//! person walks in turns the whole frame into "foreground". The original
//! values are remembered and written back on unlock and when the source is
//! dropped.

use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::Arc;

use super::device::{CameraError, VideoDevice};

// V4L2 control ids (linux/v4l2-controls.h), used as the common control
// vocabulary of every back end.
const CID_BASE: u32 = 0x0098_0900;
const CID_CAMERA_CLASS_BASE: u32 = 0x009a_0900;
/// `V4L2_CID_AUTO_WHITE_BALANCE` (boolean).
pub const CID_AUTO_WHITE_BALANCE: u32 = CID_BASE + 12;
/// `V4L2_CID_AUTOGAIN` (boolean).
pub const CID_AUTOGAIN: u32 = CID_BASE + 18;
/// `V4L2_CID_GAIN`.
pub const CID_GAIN: u32 = CID_BASE + 19;
/// `V4L2_CID_WHITE_BALANCE_TEMPERATURE` (kelvin).
pub const CID_WHITE_BALANCE_TEMPERATURE: u32 = CID_BASE + 26;
/// `V4L2_CID_EXPOSURE_AUTO` (menu: 0 auto, 1 manual, 2 shutter priority,
/// 3 aperture priority — UVC webcams' "auto").
pub const CID_EXPOSURE_AUTO: u32 = CID_CAMERA_CLASS_BASE + 1;
/// `V4L2_CID_EXPOSURE_ABSOLUTE` (units of 100 µs).
pub const CID_EXPOSURE_ABSOLUTE: u32 = CID_CAMERA_CLASS_BASE + 2;
/// `V4L2_EXPOSURE_MANUAL`.
pub const EXPOSURE_MANUAL: i64 = 1;

/// What a lock step writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepValue {
    /// This value (switch an automatic mode off).
    Fixed(i64),
    /// The value read before locking, so that the manual setting starts
    /// where the automatic one was (no jump in brightness or colour).
    Current,
}

/// One control written when locking.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControlStep {
    pub id: u32,
    pub value: StepValue,
    /// Written only if the device has this control too (the automatic
    /// mode the value belongs to).
    pub needs: Option<u32>,
}

/// The lock sequence, in write order; unlocking writes the originals back
/// in reverse, so each manual value is restored while its automatic mode
/// is still off, and the mode last.
pub const LOCK_STEPS: [ControlStep; 6] = [
    ControlStep {
        id: CID_EXPOSURE_AUTO,
        value: StepValue::Fixed(EXPOSURE_MANUAL),
        needs: None,
    },
    ControlStep {
        id: CID_EXPOSURE_ABSOLUTE,
        value: StepValue::Current,
        needs: Some(CID_EXPOSURE_AUTO),
    },
    ControlStep {
        id: CID_AUTO_WHITE_BALANCE,
        value: StepValue::Fixed(0),
        needs: None,
    },
    ControlStep {
        id: CID_WHITE_BALANCE_TEMPERATURE,
        value: StepValue::Current,
        needs: Some(CID_AUTO_WHITE_BALANCE),
    },
    ControlStep {
        id: CID_AUTOGAIN,
        value: StepValue::Fixed(0),
        needs: None,
    },
    ControlStep {
        id: CID_GAIN,
        value: StepValue::Current,
        needs: Some(CID_AUTOGAIN),
    },
];

/// The controls changed by a lock and their values before it.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct ControlLock {
    /// (control id, original value), in the order they were written.
    saved: Vec<(u32, i64)>,
}

impl ControlLock {
    /// Whether a lock is in force (something was written).
    pub fn is_locked(&self) -> bool {
        !self.saved.is_empty()
    }

    /// The controls written by the lock and their original values.
    pub fn saved(&self) -> &[(u32, i64)] {
        &self.saved
    }

    /// Writes [`LOCK_STEPS`] for the controls the device has, reading every
    /// original first. A control that refuses its value is skipped with a
    /// warning (some cameras list modes they reject); only what was written
    /// is restored later. Locking twice keeps the first originals. Returns
    /// how many controls were written.
    pub fn lock(&mut self, device: &mut dyn VideoDevice, name: &str) -> Result<usize, CameraError> {
        if self.is_locked() {
            return Ok(self.saved.len());
        }
        let available = device.controls()?;
        let mut plan = Vec::new();
        for step in LOCK_STEPS {
            let present = available.contains(&step.id)
                && step.needs.is_none_or(|needed| available.contains(&needed));
            if !present {
                continue;
            }
            match device.control(step.id) {
                Ok(original) => plan.push((step, original)),
                Err(e) => tracing::warn!(camera = name, "cannot read control {:#x}: {e}", step.id),
            }
        }
        for (step, original) in plan {
            let value = match step.value {
                StepValue::Fixed(v) => v,
                StepValue::Current => original,
            };
            match device.set_control(step.id, value) {
                Ok(()) => self.saved.push((step.id, original)),
                Err(e) => {
                    tracing::warn!(
                        camera = name,
                        "cannot set control {:#x} to {value}: {e}",
                        step.id
                    )
                }
            }
        }
        if self.saved.is_empty() {
            // A camera replay, or a webcam without these controls: the
            // picture may still drift when the subject walks in.
            tracing::info!(
                camera = name,
                "no exposure / white balance / gain control to lock"
            );
        } else {
            tracing::info!(
                camera = name,
                controls = self.saved.len(),
                "locked automatic exposure / white balance / gain"
            );
        }
        Ok(self.saved.len())
    }

    /// Writes the original values back in reverse order and forgets them.
    /// Every control is tried; the first failure is returned.
    pub fn unlock(&mut self, device: &mut dyn VideoDevice, name: &str) -> Result<(), CameraError> {
        let mut first_error = None;
        let restoring = !self.saved.is_empty();
        for (id, original) in self.saved.drain(..).rev() {
            if let Err(e) = device.set_control(id, original) {
                tracing::warn!(
                    camera = name,
                    "cannot restore control {id:#x} to {original}: {e}"
                );
                first_error.get_or_insert(e);
            }
        }
        if restoring && first_error.is_none() {
            tracing::info!(camera = name, "restored the camera's automatic controls");
        }
        first_error.map_or(Ok(()), Err)
    }

    /// Forgets the originals without writing (the device is gone).
    pub fn forget(&mut self) {
        self.saved.clear();
    }
}

const REQUEST_NONE: u8 = 0;
const REQUEST_LOCK: u8 = 1;
const REQUEST_UNLOCK: u8 = 2;

/// A request to lock or unlock a camera's automatic controls, made from any
/// thread (e.g. when the background is learnt or relearnt) and carried out
/// by the capture thread between two frames. Cloning shares the request.
#[derive(Debug, Clone, Default)]
pub struct CameraControls {
    request: Arc<AtomicU8>,
    locked: Arc<AtomicBool>,
}

/// A pending request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ControlRequest {
    Lock,
    Unlock,
}

impl CameraControls {
    /// A handle with nothing requested.
    pub fn new() -> CameraControls {
        CameraControls::default()
    }

    /// Asks for the automatic controls to be locked at their current values
    /// (replaces a pending unlock).
    pub fn request_lock(&self) {
        self.request.store(REQUEST_LOCK, Ordering::SeqCst);
    }

    /// Asks for the original automatic controls back (replaces a pending
    /// lock), e.g. before relearning the background.
    pub fn request_unlock(&self) {
        self.request.store(REQUEST_UNLOCK, Ordering::SeqCst);
    }

    /// Whether the capture thread has locked the controls.
    pub fn is_locked(&self) -> bool {
        self.locked.load(Ordering::SeqCst)
    }

    /// Takes the pending request, if any (capture thread).
    pub(crate) fn take_request(&self) -> Option<ControlRequest> {
        match self.request.swap(REQUEST_NONE, Ordering::SeqCst) {
            REQUEST_LOCK => Some(ControlRequest::Lock),
            REQUEST_UNLOCK => Some(ControlRequest::Unlock),
            _ => None,
        }
    }

    pub(crate) fn set_locked(&self, locked: bool) {
        self.locked.store(locked, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::live::fake::{FakeDevice, Write};

    fn webcam_controls() -> Vec<(u32, i64)> {
        vec![
            (CID_EXPOSURE_AUTO, 3),
            (CID_EXPOSURE_ABSOLUTE, 156),
            (CID_AUTO_WHITE_BALANCE, 1),
            (CID_WHITE_BALANCE_TEMPERATURE, 4600),
            (CID_AUTOGAIN, 1),
            (CID_GAIN, 12),
        ]
    }

    #[test]
    fn lock_writes_manual_values_and_unlock_restores_originals_in_reverse() {
        let mut device = FakeDevice::with_controls(&webcam_controls());
        let mut lock = ControlLock::default();
        assert_eq!(lock.lock(&mut device, "cam").expect("lock"), 6);
        assert_eq!(
            device.writes(),
            vec![
                Write(CID_EXPOSURE_AUTO, EXPOSURE_MANUAL),
                Write(CID_EXPOSURE_ABSOLUTE, 156),
                Write(CID_AUTO_WHITE_BALANCE, 0),
                Write(CID_WHITE_BALANCE_TEMPERATURE, 4600),
                Write(CID_AUTOGAIN, 0),
                Write(CID_GAIN, 12),
            ]
        );
        assert!(lock.is_locked());
        device.clear_writes();
        lock.unlock(&mut device, "cam").expect("unlock");
        assert_eq!(
            device.writes(),
            vec![
                Write(CID_GAIN, 12),
                Write(CID_AUTOGAIN, 1),
                Write(CID_WHITE_BALANCE_TEMPERATURE, 4600),
                Write(CID_AUTO_WHITE_BALANCE, 1),
                Write(CID_EXPOSURE_ABSOLUTE, 156),
                Write(CID_EXPOSURE_AUTO, 3),
            ]
        );
        assert!(!lock.is_locked());
        assert_eq!(device.value(CID_EXPOSURE_AUTO), Some(3));
    }

    #[test]
    fn missing_and_refused_controls_are_skipped_and_not_restored() {
        // No auto gain at all (so GAIN, though present, is left alone), and
        // a white balance switch that refuses writes.
        let mut device = FakeDevice::with_controls(&[
            (CID_EXPOSURE_AUTO, 3),
            (CID_EXPOSURE_ABSOLUTE, 300),
            (CID_AUTO_WHITE_BALANCE, 1),
            (CID_GAIN, 12),
        ]);
        device.refuse(CID_AUTO_WHITE_BALANCE);
        let mut lock = ControlLock::default();
        assert_eq!(lock.lock(&mut device, "cam").expect("lock"), 2);
        assert_eq!(
            lock.saved(),
            &[(CID_EXPOSURE_AUTO, 3), (CID_EXPOSURE_ABSOLUTE, 300)]
        );
        device.clear_writes();
        lock.unlock(&mut device, "cam").expect("unlock");
        assert_eq!(
            device.writes(),
            vec![
                Write(CID_EXPOSURE_ABSOLUTE, 300),
                Write(CID_EXPOSURE_AUTO, 3)
            ]
        );
    }

    #[test]
    fn locking_twice_keeps_the_first_originals() {
        let mut device = FakeDevice::with_controls(&webcam_controls());
        let mut lock = ControlLock::default();
        lock.lock(&mut device, "cam").expect("lock");
        lock.lock(&mut device, "cam").expect("lock again");
        // The second lock would otherwise save "manual" as the original.
        assert!(lock.saved().contains(&(CID_EXPOSURE_AUTO, 3)));
        assert_eq!(lock.saved().len(), 6);
    }

    #[test]
    fn handle_requests_are_taken_once_and_the_last_one_wins() {
        let controls = CameraControls::new();
        let other = controls.clone();
        assert_eq!(controls.take_request(), None);
        other.request_lock();
        other.request_unlock();
        assert_eq!(controls.take_request(), Some(ControlRequest::Unlock));
        assert_eq!(controls.take_request(), None);
        other.request_lock();
        assert_eq!(controls.take_request(), Some(ControlRequest::Lock));
    }
}
