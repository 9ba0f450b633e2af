//! The daemon's states, the commands of the control API and the board the
//! stages publish their status on (issue 6, items 3, 6, 7).
//!
//! The pipeline never waits on the API: commands reach the stages through
//! bounded channels that the stages poll without blocking
//! ([`ControlChannels`]), and the stages publish what `/status` reports
//! through atomics and short-held locks on the [`StatusBoard`]. The HTTP
//! server itself is in [`api`]; its thread and the channels are created
//! by the daemon's wiring. The board holds only its own plain types
//! ([`StreamStatus`], [`CameraStatus`]): the wiring translates.

pub mod api;
pub mod live;
pub mod phase;
pub mod server;
mod studio;

use std::fmt;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError};

use crate::skeleton::{InitPoints, Skeleton};

pub use api::{ApiConfig, ApiContext, ApiError};
pub use live::{LatestView, LiveHub, LiveStats, SubjectExtent, LIVE_QUEUE_MESSAGES};
pub use phase::{Phase, PhaseMachine, SegmentAction};
pub use server::ApiServer;

/// What the daemon is doing (issue 6, item 3), in the order a session goes
/// through them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DaemonState {
    /// Learning the empty scene (the subject must stay out of view).
    LearningBackground,
    /// The background is learnt; nobody is in view yet.
    WaitingForSubject,
    /// Someone is in view; waiting for the initial points (`POST /init`).
    Initialising,
    /// Tracking the subject.
    Tracking,
    /// The subject is gone: the last pose is held (and streamed) until the
    /// tracker re-acquires them.
    Lost,
}

impl DaemonState {
    /// Every state, in [`DaemonState::code`] order.
    pub const ALL: [DaemonState; 5] = [
        DaemonState::LearningBackground,
        DaemonState::WaitingForSubject,
        DaemonState::Initialising,
        DaemonState::Tracking,
        DaemonState::Lost,
    ];

    /// The name `/status` reports and the log prints.
    pub fn name(self) -> &'static str {
        match self {
            DaemonState::LearningBackground => "learning_background",
            DaemonState::WaitingForSubject => "waiting_for_subject",
            DaemonState::Initialising => "initialising",
            DaemonState::Tracking => "tracking",
            DaemonState::Lost => "lost",
        }
    }

    fn code(self) -> u8 {
        match self {
            DaemonState::LearningBackground => 0,
            DaemonState::WaitingForSubject => 1,
            DaemonState::Initialising => 2,
            DaemonState::Tracking => 3,
            DaemonState::Lost => 4,
        }
    }

    fn from_code(code: u8) -> DaemonState {
        DaemonState::ALL
            .get(usize::from(code))
            .copied()
            .unwrap_or(DaemonState::LearningBackground)
    }

    /// Tracking or lost: a session is under way.
    pub fn in_session(self) -> bool {
        matches!(self, DaemonState::Tracking | DaemonState::Lost)
    }
}

impl fmt::Display for DaemonState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a session's initial points came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitOrigin {
    /// `--init FILE` at start: applied at the file's `frame`; failures are
    /// fatal, as they always were for a file.
    File,
    /// `POST /init`: applied to the next frame; a failure is reported on
    /// the board and the daemon keeps waiting for another init.
    Api,
    /// Placed automatically from a still subject in an initial pose;
    /// applied to the next frame, a failure reported like an API init's.
    Auto,
}

/// The initial points of the person and the skeleton measured from them.
#[derive(Debug, Clone)]
pub struct Subject {
    pub init: InitPoints,
    pub skeleton: Skeleton,
    pub origin: InitOrigin,
}

/// One tracking session: from an init to the next init or relearn.
#[derive(Debug)]
pub struct Session {
    /// 1, 2, 3, … in the order the segment stage started them.
    pub id: u64,
    pub subject: Subject,
}

/// A command for the segment stage (the head of the estimation chain).
#[derive(Debug)]
pub enum SegmentCommand {
    /// `POST /background`: forget the background and learn it again.
    RelearnBackground,
    /// `POST /init`: start a (new) session at the next frame.
    Init(Box<Subject>),
    /// `POST /init` with `{"auto": true}`: place the initial points
    /// automatically now (as soon as the subject stands still in an
    /// initial pose), also during a session.
    AutoInit,
}

/// A command for the tracking stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrackCommand {
    /// `POST /correct`: from the next frame of `session` on, `joint`
    /// continues from `point_in_image` (input pixels).
    Correct {
        session: u64,
        joint: crate::skeleton::Joint,
        point_in_image: glam::Vec2,
    },
}

/// A command for the take recorder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordCommand {
    /// `POST /record/start`: open a take now if a session is under way.
    Start,
    /// `POST /record/stop`: close the current take.
    Stop,
}

/// Commands queued per consumer before the API answers 503: far more than
/// a person clicking can send between two frames (33 ms at 30 fps).
pub const COMMAND_QUEUE_CAPACITY: usize = 8;

/// The API's ends of the command channels.
#[derive(Debug, Clone)]
pub struct CommandSender {
    segment: Sender<SegmentCommand>,
    track: Sender<TrackCommand>,
    record: Sender<RecordCommand>,
}

/// Why a command was not queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SendError {
    #[error("the pipeline has not taken the previous commands yet; try again")]
    Busy,
    #[error("the pipeline has stopped")]
    Stopped,
}

fn try_send<T>(tx: &Sender<T>, command: T) -> Result<(), SendError> {
    tx.try_send(command).map_err(|e| match e {
        TrySendError::Full(_) => SendError::Busy,
        TrySendError::Disconnected(_) => SendError::Stopped,
    })
}

impl CommandSender {
    /// The API's ends of channels the wiring created (bounded: see
    /// [`COMMAND_QUEUE_CAPACITY`]).
    pub fn new(
        segment: Sender<SegmentCommand>,
        track: Sender<TrackCommand>,
        record: Sender<RecordCommand>,
    ) -> CommandSender {
        CommandSender {
            segment,
            track,
            record,
        }
    }

    /// Queues a command for the tracking stage without waiting.
    pub fn track(&self, command: TrackCommand) -> Result<(), SendError> {
        try_send(&self.track, command)
    }

    /// Queues a command for the segment stage without waiting.
    pub fn segment(&self, command: SegmentCommand) -> Result<(), SendError> {
        try_send(&self.segment, command)
    }

    /// Queues a command for the recorder without waiting.
    pub fn record(&self, command: RecordCommand) -> Result<(), SendError> {
        try_send(&self.record, command)
    }
}

/// The bounded command channels between the API and the stages; the
/// daemon's wiring creates them (it alone creates channels).
#[derive(Debug)]
pub struct ControlChannels {
    pub sender: CommandSender,
    pub segment: Receiver<SegmentCommand>,
    pub track: Receiver<TrackCommand>,
    pub record: Receiver<RecordCommand>,
}

/// Takes every command queued on `rx` now, without waiting.
pub fn drain<T>(rx: Option<&Receiver<T>>) -> Vec<T> {
    rx.map(|rx| rx.try_iter().collect()).unwrap_or_default()
}

/// The live stream's counters as `/status` reports them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamStatus {
    /// Clients connected now.
    pub clients: usize,
    /// Lines written to sockets, all clients together.
    pub lines_sent: u64,
    /// Lines dropped from full client buffers, all clients together.
    pub lines_dropped: u64,
    /// Median time from capture to a line written to a socket.
    pub latency_p50: Duration,
    /// 99th percentile of the same.
    pub latency_p99: Duration,
}

/// Automatic initialisation as `/status` reports it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InitStatus {
    /// Automatic placement is on (`--init auto`, or a `{"auto": true}`
    /// request not yet served).
    pub auto: bool,
    /// Why the current frame was not accepted ("not still", "arms not
    /// visible", …); `None` while nothing is refused.
    pub refusal: Option<String>,
    /// The last reason the pose of a subject who stood still was refused
    /// (what to correct: "arms not visible", "crouching", …).
    pub pose_refusal: Option<String>,
    /// The last accepted automatic init: its frame, pose and confidence.
    pub accepted: Option<AcceptedInit>,
}

/// An automatic init that was accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct AcceptedInit {
    /// Input frame index the points were placed on.
    pub frame: u64,
    /// The recognised pose (`t`, `a`, `down`).
    pub pose: String,
    /// Overall confidence, 0–1.
    pub confidence: f32,
}

/// A camera source's own counts as `/status` reports them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CameraStatus {
    /// Frames the driver dropped before mocapd saw them.
    pub driver_drops: u64,
    /// Dequeues that timed out.
    pub timeouts: u64,
    /// Times the camera was reopened after being lost.
    pub reconnects: u64,
    /// Frames that could not be converted, skipped.
    pub corrupt_frames: u64,
}

/// Reads a camera's counts when `/status` is asked (the camera source
/// keeps them; the wiring gives the API this reader).
#[derive(Clone)]
pub struct CameraReader(pub Arc<dyn Fn() -> CameraStatus + Send + Sync>);

impl fmt::Debug for CameraReader {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("CameraReader")
    }
}

/// What the stages publish for `/status`. Written by the stages (atomics,
/// or locks held only to copy a value), read by the API.
#[derive(Debug, Default)]
pub struct StatusBoard {
    state: AtomicU8,
    session: AtomicU64,
    frame_width: AtomicU32,
    frame_height: AtomicU32,
    recording: AtomicBool,
    take: Mutex<Option<PathBuf>>,
    take_started: Mutex<Option<std::time::Instant>>,
    stream: Mutex<Option<StreamStatus>>,
    init: Mutex<InitStatus>,
    last_error: Mutex<Option<String>>,
}

fn locked<T: Clone>(slot: &Mutex<T>) -> T {
    slot.lock().unwrap_or_else(PoisonError::into_inner).clone()
}

fn store<T>(slot: &Mutex<T>, value: T) {
    *slot.lock().unwrap_or_else(PoisonError::into_inner) = value;
}

impl StatusBoard {
    /// A board in [`DaemonState::LearningBackground`].
    pub fn new() -> StatusBoard {
        StatusBoard::default()
    }

    /// The state now.
    pub fn state(&self) -> DaemonState {
        DaemonState::from_code(self.state.load(Ordering::SeqCst))
    }

    /// Sets the state, logging a change.
    pub fn set_state(&self, state: DaemonState) {
        let old = DaemonState::from_code(self.state.swap(state.code(), Ordering::SeqCst));
        if old != state {
            tracing::info!(from = old.name(), to = state.name(), "daemon state");
        }
    }

    /// Starts session `id` (the segment stage, at its initial frame).
    pub fn start_session(&self, id: u64) {
        self.session.store(id, Ordering::SeqCst);
        self.set_state(DaemonState::Initialising);
    }

    /// Leaves every session (relearning the background): later reports
    /// from the stages about older sessions are ignored.
    pub fn end_sessions(&self, next_state: DaemonState) {
        self.session.store(0, Ordering::SeqCst);
        self.set_state(next_state);
    }

    /// The session now (0 = none).
    pub fn session(&self) -> u64 {
        self.session.load(Ordering::SeqCst)
    }

    /// The tracker's verdict on a frame of session `id`: tracking or lost.
    /// Ignored when that session is no longer the current one (the frame
    /// was queued before a relearn or a new init).
    pub fn report_tracking(&self, id: u64, lost: bool) {
        let new = if lost {
            DaemonState::Lost
        } else {
            DaemonState::Tracking
        };
        // Compare-and-swap, so that a relearn by the segment stage between
        // the check and the store is never overwritten.
        let mut current = self.state.load(Ordering::SeqCst);
        loop {
            let old = DaemonState::from_code(current);
            let applies =
                self.session() == id && (old.in_session() || old == DaemonState::Initialising);
            if !applies || old == new {
                return;
            }
            match self.state.compare_exchange(
                current,
                new.code(),
                Ordering::SeqCst,
                Ordering::SeqCst,
            ) {
                Ok(_) => {
                    tracing::info!(from = old.name(), to = new.name(), "daemon state");
                    return;
                }
                Err(actual) => current = actual,
            }
        }
    }

    /// Records the input's frame size (the API checks init points with it).
    pub fn set_frame_size(&self, width: u32, height: u32) {
        self.frame_width.store(width, Ordering::Relaxed);
        self.frame_height.store(height, Ordering::Relaxed);
    }

    /// The input's frame size, once a frame has arrived.
    pub fn frame_size(&self) -> Option<(u32, u32)> {
        let (w, h) = (
            self.frame_width.load(Ordering::Relaxed),
            self.frame_height.load(Ordering::Relaxed),
        );
        (w > 0 && h > 0).then_some((w, h))
    }

    /// The take being written now, if any.
    pub fn set_take(&self, take: Option<PathBuf>) {
        let changed = locked(&self.take) != take;
        self.recording.store(take.is_some(), Ordering::SeqCst);
        if changed {
            store(
                &self.take_started,
                take.as_ref().map(|_| std::time::Instant::now()),
            );
        }
        store(&self.take, take);
    }

    /// How long the take being written has been open (wall time).
    pub fn take_length(&self) -> Option<Duration> {
        locked(&self.take_started).map(|t| t.elapsed())
    }

    /// The take being written now.
    pub fn take(&self) -> Option<PathBuf> {
        locked(&self.take)
    }

    /// A take is being written.
    pub fn recording(&self) -> bool {
        self.recording.load(Ordering::SeqCst)
    }

    /// The stream server's counters, published by the stream sink.
    pub fn set_stream(&self, stats: StreamStatus) {
        store(&self.stream, Some(stats));
    }

    /// The stream server's last published counters (`None`: no stream).
    pub fn stream(&self) -> Option<StreamStatus> {
        locked(&self.stream)
    }

    /// What automatic initialisation is doing, for `/status` (the refusal
    /// is logged when it changes).
    pub fn set_init(&self, status: InitStatus) {
        let changed = locked(&self.init).refusal != status.refusal;
        if changed {
            match &status.refusal {
                Some(reason) => tracing::info!(%reason, "automatic initialisation waits"),
                None => tracing::debug!("automatic initialisation: no refusal"),
            }
        }
        store(&self.init, status);
    }

    /// The last [`InitStatus`] published.
    pub fn init(&self) -> InitStatus {
        locked(&self.init)
    }

    /// The last problem a command met inside the pipeline (an init that
    /// could not start tracking), for `/status`.
    pub fn set_last_error(&self, message: String) {
        tracing::warn!("{message}");
        store(&self.last_error, Some(message));
    }

    /// The last problem published with [`StatusBoard::set_last_error`].
    pub fn last_error(&self) -> Option<String> {
        locked(&self.last_error)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_codes_round_trip_and_names_are_snake_case() {
        for state in DaemonState::ALL {
            assert_eq!(DaemonState::from_code(state.code()), state);
            assert!(state
                .name()
                .chars()
                .all(|c| c.is_ascii_lowercase() || c == '_'));
        }
    }

    #[test]
    fn tracking_reports_of_an_old_session_are_ignored() {
        let board = StatusBoard::new();
        board.start_session(1);
        board.report_tracking(1, false);
        assert_eq!(board.state(), DaemonState::Tracking);
        board.report_tracking(1, true);
        assert_eq!(board.state(), DaemonState::Lost);
        board.end_sessions(DaemonState::LearningBackground);
        board.report_tracking(1, false);
        assert_eq!(board.state(), DaemonState::LearningBackground);
        board.start_session(2);
        board.report_tracking(1, false);
        assert_eq!(board.state(), DaemonState::Initialising);
        board.report_tracking(2, false);
        assert_eq!(board.state(), DaemonState::Tracking);
    }

    #[test]
    fn full_command_queue_is_busy_not_blocking() {
        let (segment_tx, _segment) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
        let (track_tx, _track) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
        let (record_tx, record) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
        let sender = CommandSender::new(segment_tx, track_tx, record_tx);
        for _ in 0..COMMAND_QUEUE_CAPACITY {
            sender.record(RecordCommand::Stop).expect("room");
        }
        assert_eq!(sender.record(RecordCommand::Stop), Err(SendError::Busy));
        assert_eq!(drain(Some(&record)).len(), COMMAND_QUEUE_CAPACITY);
        drop(record);
        assert_eq!(sender.record(RecordCommand::Start), Err(SendError::Stopped));
    }
}
