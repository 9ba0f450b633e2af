//! [`LiveSource`]: a camera as a pipeline source. Frames are converted to
//! BGR here, in the capture thread; gaps in the driver's sequence numbers
//! are counted as driver drops; a camera that stops delivering or vanishes
//! is reopened with exponential backoff while the daemon stays up.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use super::controls::{CameraControls, ControlLock, ControlRequest};
use super::convert::convert_frame;
use super::device::{CameraError, CaptureFormat, DeviceOpener, PixelFormat, VideoDevice};
use super::negotiate::{negotiate, FormatRequest};
use crate::capture::FrameSource;
use crate::image::{ImageBgr8, WorkScale, WorkingSize};
use crate::pipeline::{Source, Sourced, StageError, POLL_INTERVAL};

/// How long a dequeue waits for a frame. A 30 fps webcam delivers every
/// 33 ms, and one that lowers its rate in dim light (auto exposure) still
/// every 100–200 ms; 2 s is far past both, yet notices a dead stream within
/// seconds.
pub const DEFAULT_DEQUEUE_TIMEOUT: Duration = Duration::from_secs(2);

/// Timeouts in a row after which the device is closed and reopened (a
/// stalled USB stream often comes back only on reopen): 3 × 2 s.
pub const MAX_CONSECUTIVE_TIMEOUTS: u32 = 3;

/// First wait before reopening a lost camera: a replugged USB camera's
/// device node reappears within a fraction of a second.
pub const DEFAULT_BACKOFF_INITIAL: Duration = Duration::from_millis(250);

/// Longest wait between reopen attempts, so that a camera plugged back in
/// after minutes resumes within seconds.
pub const DEFAULT_BACKOFF_MAX: Duration = Duration::from_secs(4);

/// How a camera is opened and run.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// The format wanted (negotiated against what the driver offers).
    pub request: FormatRequest,
    /// See [`DEFAULT_DEQUEUE_TIMEOUT`].
    pub dequeue_timeout: Duration,
    /// See [`DEFAULT_BACKOFF_INITIAL`].
    pub backoff_initial: Duration,
    /// See [`DEFAULT_BACKOFF_MAX`].
    pub backoff_max: Duration,
    /// Lock the automatic exposure, white balance and gain this many
    /// seconds after the first frame (the background-learning time);
    /// `None`: only when asked through [`CameraControls`].
    pub lock_controls_after_s: Option<f64>,
    /// Frames are converted to this size (`capture.working_width` and
    /// `working_height`), see [`WorkScale::for_input`].
    pub working: WorkingSize,
}

impl LiveOptions {
    /// The default timings for `request`, locking after `lock_after_s`.
    pub fn new(request: FormatRequest, lock_after_s: Option<f64>) -> LiveOptions {
        LiveOptions {
            request,
            dequeue_timeout: DEFAULT_DEQUEUE_TIMEOUT,
            backoff_initial: DEFAULT_BACKOFF_INITIAL,
            backoff_max: DEFAULT_BACKOFF_MAX,
            lock_controls_after_s: lock_after_s,
            working: WorkingSize::INPUT,
        }
    }
}

/// Counts of a live source, shared with whoever reports them.
#[derive(Debug, Clone, Default)]
pub struct LiveCounters(Arc<CounterCells>);

#[derive(Debug, Default)]
struct CounterCells {
    driver_drops: AtomicU64,
    timeouts: AtomicU64,
    reconnects: AtomicU64,
    corrupt_frames: AtomicU64,
}

/// A snapshot of [`LiveCounters`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LiveCounts {
    /// Frames the driver dropped (gaps in its buffer sequence numbers),
    /// before mocapd saw them.
    pub driver_drops: u64,
    /// Dequeues that timed out.
    pub timeouts: u64,
    /// Times the camera was reopened after being lost.
    pub reconnects: u64,
    /// Frames that could not be converted (e.g. a cut-off JPEG), skipped.
    pub corrupt_frames: u64,
}

impl LiveCounters {
    /// The current counts.
    pub fn snapshot(&self) -> LiveCounts {
        let c = &self.0;
        LiveCounts {
            driver_drops: c.driver_drops.load(Ordering::Relaxed),
            timeouts: c.timeouts.load(Ordering::Relaxed),
            reconnects: c.reconnects.load(Ordering::Relaxed),
            corrupt_frames: c.corrupt_frames.load(Ordering::Relaxed),
        }
    }

    fn add(cell: &AtomicU64, n: u64) {
        cell.fetch_add(n, Ordering::Relaxed);
    }
}

/// Counts the frames missing between consecutive driver sequence numbers.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SequenceGaps {
    last: Option<u32>,
}

impl SequenceGaps {
    /// Frames missing before `sequence`. The numbers may wrap around; a
    /// number that goes back (a driver restarting its count) starts
    /// afresh rather than counting four billion drops.
    pub fn observe(&mut self, sequence: u32) -> u64 {
        let gap = match self.last {
            Some(last) => {
                let step = sequence.wrapping_sub(last);
                if step == 0 || step > u32::MAX / 2 {
                    0
                } else {
                    u64::from(step - 1)
                }
            }
            None => 0,
        };
        self.last = Some(sequence);
        gap
    }

    /// Forgets the last number (a reopened device counts from 0 again).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// Exponential backoff between reopen attempts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Backoff {
    initial: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    /// Starts at `initial`, doubling up to `max`.
    pub fn new(initial: Duration, max: Duration) -> Backoff {
        Backoff {
            initial,
            max,
            next: initial,
        }
    }

    /// The wait before the next attempt.
    pub fn next_delay(&mut self) -> Duration {
        let delay = self.next;
        self.next = (self.next * 2).min(self.max);
        delay
    }

    /// Back to the initial wait (after a success).
    pub fn reset(&mut self) {
        self.next = self.initial;
    }
}

/// A live camera as a pipeline source of BGR frames. The source sequence
/// is the index of the frame delivered (0, 1, …; frames the driver dropped
/// are not numbered), the media time the seconds since the first frame.
pub struct LiveSource<O: DeviceOpener> {
    opener: O,
    name: String,
    device: Option<O::Device>,
    /// What the driver gave (a reopen must give the same size).
    format: CaptureFormat,
    /// The driver's size and the size frames are converted to.
    scale: WorkScale,
    options: LiveOptions,
    controls: CameraControls,
    lock: ControlLock,
    /// A lock was requested and not undone: it is redone after a reopen.
    want_locked: bool,
    auto_lock_pending: bool,
    gaps: SequenceGaps,
    counters: LiveCounters,
    stop: Arc<AtomicBool>,
    backoff: Backoff,
    consecutive_timeouts: u32,
    started: Option<Instant>,
    emitted: u64,
    /// When the last frame handed out came from the driver.
    last_arrival: Option<Instant>,
}

impl<O: DeviceOpener> std::fmt::Debug for LiveSource<O> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSource")
            .field("name", &self.name)
            .field("format", &self.format)
            .field("connected", &self.device.is_some())
            .field("emitted", &self.emitted)
            .finish()
    }
}

/// Negotiates and sets the format, logging what the driver really gave.
fn set_up<D: VideoDevice>(
    device: &mut D,
    name: &str,
    request: &FormatRequest,
) -> Result<CaptureFormat, CameraError> {
    let offers = device.formats()?;
    let wanted = negotiate(name, &offers, request)?;
    let got = device.set_format(&wanted)?;
    if PixelFormat::from_fourcc(got.fourcc).is_none() {
        return Err(CameraError::UnsupportedFourcc {
            device: name.to_string(),
            fourcc: super::device::fourcc_text(got.fourcc),
        });
    }
    tracing::info!(camera = name, asked = %wanted, driver_gave = %got, "camera format");
    Ok(got)
}

/// Opens the camera now (a missing device or one with no usable format is
/// an error here, before the run starts) and returns the source. `stop` is
/// the run's stop flag: waiting to reconnect ends when it is raised.
pub fn open_live<O: DeviceOpener>(
    mut opener: O,
    options: LiveOptions,
    stop: Arc<AtomicBool>,
) -> Result<LiveSource<O>, CameraError> {
    let name = opener.name();
    let mut device = opener.open()?;
    let format = set_up(&mut device, &name, &options.request)?;
    let scale = WorkScale::for_input((format.width, format.height), options.working);
    Ok(LiveSource {
        name,
        device: Some(device),
        format,
        scale,
        controls: CameraControls::new(),
        lock: ControlLock::default(),
        want_locked: false,
        auto_lock_pending: options.lock_controls_after_s.is_some(),
        gaps: SequenceGaps::default(),
        counters: LiveCounters::default(),
        stop,
        backoff: Backoff::new(options.backoff_initial, options.backoff_max),
        consecutive_timeouts: 0,
        started: None,
        emitted: 0,
        last_arrival: None,
        options,
        opener,
    })
}

/// Sleeps `delay` in short slices; `false` if `stop` was raised.
fn sleep_unless_stopped(delay: Duration, stop: &AtomicBool) -> bool {
    let until = Instant::now() + delay;
    loop {
        if stop.load(Ordering::SeqCst) {
            return false;
        }
        let now = Instant::now();
        if now >= until {
            return true;
        }
        std::thread::sleep((until - now).min(POLL_INTERVAL));
    }
}

impl<O: DeviceOpener> LiveSource<O> {
    /// The format the driver gave.
    pub fn format(&self) -> CaptureFormat {
        self.format
    }

    /// The handle to lock / unlock the camera's automatic controls.
    pub fn controls(&self) -> CameraControls {
        self.controls.clone()
    }

    /// The handle to this source's counts.
    pub fn counters(&self) -> LiveCounters {
        self.counters.clone()
    }

    /// The next frame, its index and media time; `None` once stopped.
    /// Errors are those no reopen can fix.
    pub fn next_frame(&mut self) -> Result<Option<(u64, f64, ImageBgr8)>, CameraError> {
        loop {
            if self.stop.load(Ordering::SeqCst) {
                return Ok(None);
            }
            if self.device.is_none() && !self.reconnect() {
                return Ok(None);
            }
            self.service_controls();
            let Some(device) = self.device.as_mut() else {
                continue;
            };
            match device.dequeue(self.options.dequeue_timeout) {
                Ok(raw) => {
                    let arrived = Instant::now();
                    self.consecutive_timeouts = 0;
                    if let Some(sequence) = raw.sequence {
                        let missing = self.gaps.observe(sequence);
                        if missing > 0 {
                            LiveCounters::add(&self.counters.0.driver_drops, missing);
                            tracing::debug!(camera = %self.name, missing, "driver dropped frames");
                        }
                    }
                    match convert_frame(&self.format, raw.data, &self.scale) {
                        Ok(image) => return Ok(Some(self.stamp(image, arrived))),
                        Err(reason) => {
                            LiveCounters::add(&self.counters.0.corrupt_frames, 1);
                            let error = CameraError::Convert {
                                device: self.name.clone(),
                                frame: self.emitted,
                                reason,
                            };
                            tracing::warn!("{error}; frame skipped");
                        }
                    }
                }
                Err(CameraError::Timeout { .. }) => {
                    LiveCounters::add(&self.counters.0.timeouts, 1);
                    self.consecutive_timeouts += 1;
                    tracing::warn!(
                        camera = %self.name,
                        "no frame within {} ms ({} in a row)",
                        self.options.dequeue_timeout.as_millis(),
                        self.consecutive_timeouts
                    );
                    if self.consecutive_timeouts >= MAX_CONSECUTIVE_TIMEOUTS {
                        tracing::warn!(camera = %self.name, "the stream has stalled: reopening");
                        self.close_device(true);
                    }
                }
                Err(e) if e.is_disconnect() => {
                    tracing::warn!("{e}: reconnecting");
                    self.close_device(false);
                }
                Err(e) => return Err(e),
            }
        }
    }

    fn stamp(&mut self, image: ImageBgr8, arrived: Instant) -> (u64, f64, ImageBgr8) {
        let now = arrived;
        self.last_arrival = Some(arrived);
        let started = *self.started.get_or_insert(now);
        let index = self.emitted;
        self.emitted += 1;
        (index, (now - started).as_secs_f64(), image)
    }

    /// Closes the device; `restore`: it is still there, so the controls
    /// are written back first (a reopen re-locks them if wanted, reading
    /// the true originals again).
    fn close_device(&mut self, restore: bool) {
        if let Some(mut device) = self.device.take() {
            if restore && self.lock.is_locked() {
                let _ = self.lock.unlock(&mut device, &self.name);
            }
        }
        self.lock.forget();
        self.controls.set_locked(false);
        self.gaps.reset();
        self.consecutive_timeouts = 0;
    }

    /// Reopens with backoff until it works; `false` if stopped first.
    fn reconnect(&mut self) -> bool {
        loop {
            let delay = self.backoff.next_delay();
            if !sleep_unless_stopped(delay, &self.stop) {
                return false;
            }
            match self.reopen() {
                Ok(device) => {
                    self.device = Some(device);
                    self.backoff.reset();
                    LiveCounters::add(&self.counters.0.reconnects, 1);
                    tracing::info!(camera = %self.name, "camera back: capture resumed");
                    if self.want_locked {
                        self.controls.request_lock();
                    }
                    return true;
                }
                Err(e) => tracing::warn!("{e}; retrying in {} ms", self.backoff.next.as_millis()),
            }
        }
    }

    fn reopen(&mut self) -> Result<O::Device, CameraError> {
        let mut device = self.opener.open()?;
        let format = set_up(&mut device, &self.name, &self.options.request)?;
        if (format.width, format.height) != (self.format.width, self.format.height) {
            return Err(CameraError::SizeChanged {
                device: self.name.clone(),
                width: self.format.width,
                height: self.format.height,
                found_width: format.width,
                found_height: format.height,
            });
        }
        self.format = format;
        Ok(device)
    }

    /// Carries out a pending lock / unlock request, and the timed lock.
    fn service_controls(&mut self) {
        if let (true, Some(after_s), Some(started)) = (
            self.auto_lock_pending,
            self.options.lock_controls_after_s,
            self.started,
        ) {
            if started.elapsed().as_secs_f64() >= after_s {
                self.auto_lock_pending = false;
                self.controls.request_lock();
            }
        }
        let Some(request) = self.controls.take_request() else {
            return;
        };
        let Some(device) = self.device.as_mut() else {
            return;
        };
        match request {
            ControlRequest::Lock => {
                self.want_locked = true;
                if let Err(e) = self.lock.lock(device, &self.name) {
                    tracing::warn!("{e}: automatic controls not locked");
                }
            }
            ControlRequest::Unlock => {
                self.want_locked = false;
                let _ = self.lock.unlock(device, &self.name);
            }
        }
        self.controls.set_locked(self.lock.is_locked());
    }
}

impl<O: DeviceOpener> Drop for LiveSource<O> {
    /// Gives the camera its automatic controls back.
    fn drop(&mut self) {
        if let Some(device) = self.device.as_mut() {
            if self.lock.is_locked() {
                let _ = self.lock.unlock(device, &self.name);
            }
        }
    }
}

impl<O: DeviceOpener> Source for LiveSource<O> {
    type Out = ImageBgr8;

    fn next(&mut self) -> Result<Option<Sourced<ImageBgr8>>, StageError> {
        Ok(self.next_frame().map_err(StageError::fatal)?.map(
            |(source_seq, frame_time_s, payload)| Sourced {
                source_seq,
                frame_time_s,
                arrived: self.last_arrival,
                payload,
            },
        ))
    }
}

impl<O: DeviceOpener> FrameSource for LiveSource<O> {
    fn fps(&self) -> f64 {
        self.format
            .interval
            .map(|i| i.fps())
            .filter(|fps| *fps > 0.0)
            .unwrap_or(self.options.request.fps)
    }

    fn frame_size(&self) -> (u32, u32) {
        self.scale.work_size
    }

    fn scale(&self) -> WorkScale {
        self.scale
    }

    fn frame_count_hint(&self) -> Option<u64> {
        None
    }

    fn describe(&self) -> String {
        format!("camera {} ({})", self.name, self.format)
    }

    fn is_live(&self) -> bool {
        true
    }

    fn live_counters(&self) -> Option<LiveCounters> {
        Some(self.counters())
    }

    fn camera_controls(&self) -> Option<CameraControls> {
        Some(self.controls())
    }
}

#[cfg(test)]
mod tests {
    use super::super::controls::{CID_AUTOGAIN, CID_EXPOSURE_AUTO};
    use super::super::fake::{grey_yuyv_2x2, FakeOpener, Step, Write};
    use super::*;

    fn options(lock_after_s: Option<f64>) -> LiveOptions {
        LiveOptions {
            request: FormatRequest {
                width: 2,
                height: 2,
                fps: 30.0,
                format: None,
            },
            dequeue_timeout: Duration::from_millis(5),
            backoff_initial: Duration::from_millis(1),
            backoff_max: Duration::from_millis(4),
            lock_controls_after_s: lock_after_s,
            working: WorkingSize::INPUT,
        }
    }

    fn frames(seqs: &[u32]) -> Vec<Step> {
        seqs.iter()
            .map(|&s| Step::Frame(grey_yuyv_2x2(126), s))
            .collect()
    }

    fn not_stopped() -> Arc<AtomicBool> {
        Arc::new(AtomicBool::new(false))
    }

    #[test]
    fn sequence_gaps_count_missing_frames_and_survive_wrap_and_reset() {
        let mut gaps = SequenceGaps::default();
        assert_eq!(gaps.observe(10), 0);
        assert_eq!(gaps.observe(11), 0);
        assert_eq!(gaps.observe(14), 2);
        assert_eq!(gaps.observe(14), 0);
        // Going back: a restarted count, not 4e9 drops.
        assert_eq!(gaps.observe(3), 0);
        assert_eq!(gaps.observe(u32::MAX - 1), 0);
        assert_eq!(gaps.observe(1), 2); // MAX-1 → MAX, 0 missing → 1
        gaps.reset();
        assert_eq!(gaps.observe(100), 0);
    }

    #[test]
    fn backoff_doubles_to_its_cap_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(250), Duration::from_secs(4));
        let delays: Vec<u128> = (0..7).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(delays, vec![250, 500, 1000, 2000, 4000, 4000, 4000]);
        b.reset();
        assert_eq!(b.next_delay(), Duration::from_millis(250));
    }

    #[test]
    fn frames_are_converted_numbered_and_driver_gaps_counted() {
        let opener = FakeOpener::new(vec![Some(frames(&[5, 6, 9, 10]))], &[]);
        let mut source = open_live(opener, options(None), not_stopped()).expect("opens");
        assert_eq!(source.frame_size(), (2, 2));
        assert!((source.fps() - 30.0).abs() < 1e-9);
        let mut indices = Vec::new();
        for _ in 0..4 {
            let (index, _, image) = source.next_frame().expect("ok").expect("frame");
            assert_eq!(image.get(1, 1), [128, 128, 128]);
            indices.push(index);
        }
        assert_eq!(indices, vec![0, 1, 2, 3]);
        assert_eq!(source.counters().snapshot().driver_drops, 2);
    }

    #[test]
    fn unplug_backs_off_and_resumes_after_failed_reopens() {
        // Two frames, unplug; three reopens fail (device node absent), the
        // fourth works and the stream resumes with a new sequence count.
        let script = vec![
            Some(frames(&[0, 1]).into_iter().chain([Step::Unplug]).collect()),
            None,
            None,
            None,
            Some(frames(&[0, 1, 2])),
        ];
        let opener = FakeOpener::new(script, &[]);
        let opens = opener.opens.clone();
        let mut source = open_live(opener, options(None), not_stopped()).expect("opens");
        let got: Vec<u64> = (0..5)
            .map(|_| source.next_frame().expect("ok").expect("frame").0)
            .collect();
        assert_eq!(got, vec![0, 1, 2, 3, 4]);
        assert_eq!(*opens.lock().expect("opens"), 5);
        let counts = source.counters().snapshot();
        assert_eq!(counts.reconnects, 1);
        // The restarted sequence (1 → 0) is not a gap.
        assert_eq!(counts.driver_drops, 0);
    }

    #[test]
    fn stop_ends_the_reconnect_wait() {
        let opener = FakeOpener::new(vec![Some(vec![Step::Unplug])], &[]);
        let stop = not_stopped();
        let mut opts = options(None);
        opts.backoff_initial = Duration::from_millis(50);
        opts.backoff_max = Duration::from_millis(50);
        let mut source = open_live(opener, opts, stop.clone()).expect("opens");
        let raiser = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(120));
                stop.store(true, Ordering::SeqCst);
            })
        };
        // Every reopen fails: only the stop flag ends this call.
        assert!(source.next_frame().expect("ok").is_none());
        raiser.join().expect("join");
    }

    #[test]
    fn timeouts_are_retried_then_the_stalled_device_is_reopened() {
        let stalled: Vec<Step> = frames(&[0])
            .into_iter()
            .chain(std::iter::repeat_n(Step::Timeout, 3))
            .collect();
        let script = vec![Some(stalled), Some(frames(&[0]))];
        let opener = FakeOpener::new(script, &[]);
        let mut source = open_live(opener, options(None), not_stopped()).expect("opens");
        assert_eq!(source.next_frame().expect("ok").expect("frame").0, 0);
        assert_eq!(source.next_frame().expect("ok").expect("frame").0, 1);
        let counts = source.counters().snapshot();
        assert_eq!((counts.timeouts, counts.reconnects), (3, 1));
    }

    #[test]
    fn corrupt_frames_are_skipped_and_counted() {
        let steps = vec![
            Step::Frame(vec![1, 2, 3], 0),
            Step::Frame(grey_yuyv_2x2(126), 1),
        ];
        let opener = FakeOpener::new(vec![Some(steps)], &[]);
        let mut source = open_live(opener, options(None), not_stopped()).expect("opens");
        assert_eq!(source.next_frame().expect("ok").expect("frame").0, 0);
        assert_eq!(source.counters().snapshot().corrupt_frames, 1);
    }

    #[test]
    fn controls_lock_on_request_and_are_restored_when_the_source_is_dropped() {
        let controls = [(CID_EXPOSURE_AUTO, 3), (CID_AUTOGAIN, 1)];
        let opener = FakeOpener::new(vec![Some(frames(&[0, 1, 2]))], &controls);
        let shared = opener.shared.clone();
        let mut source = open_live(opener, options(None), not_stopped()).expect("opens");
        let handle = source.controls();
        source.next_frame().expect("ok");
        assert!(shared.lock().expect("s").writes.is_empty());
        handle.request_lock();
        source.next_frame().expect("ok");
        assert!(handle.is_locked());
        assert_eq!(
            shared.lock().expect("s").writes,
            vec![Write(CID_EXPOSURE_AUTO, 1), Write(CID_AUTOGAIN, 0)]
        );
        drop(source);
        assert_eq!(
            shared.lock().expect("s").writes[2..],
            [Write(CID_AUTOGAIN, 1), Write(CID_EXPOSURE_AUTO, 3)]
        );
    }

    #[test]
    fn timed_lock_happens_after_the_background_time() {
        let controls = [(CID_AUTOGAIN, 1)];
        let opener = FakeOpener::new(vec![Some(frames(&[0, 1, 2]))], &controls);
        let shared = opener.shared.clone();
        let mut source = open_live(opener, options(Some(0.03)), not_stopped()).expect("opens");
        source.next_frame().expect("ok");
        source.next_frame().expect("ok");
        assert!(!source.controls().is_locked(), "locked before its time");
        std::thread::sleep(Duration::from_millis(40));
        source.next_frame().expect("ok");
        assert!(source.controls().is_locked());
        assert_eq!(
            shared.lock().expect("s").writes,
            vec![Write(CID_AUTOGAIN, 0)]
        );
    }
}
