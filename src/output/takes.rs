//! The take sinks: `convert`'s one take ([`RecordSink`]) and the daemon's
//! take per tracking session in a folder ([`TakesSink`], by the
//! [`TakePolicy`]).

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crossbeam_channel::Receiver;

use super::take_policy::{TakeAction, TakeCommand, TakePolicy};
use super::{MotionFrame, OutputError, Recorder};
use crate::pipeline::{Msg, Sink, StageError};
use crate::skeleton::Skeleton;

/// What the recorder reports when its take is closed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TakeSummary {
    /// Motion lines in the closed take.
    pub frames: u64,
    /// Lines repeating the last pose for frames that never arrived.
    pub repeated: u64,
    /// Lines where the subject was lost (pose held).
    pub lost: u64,
}

/// One take for the whole run (`convert --out`). `progress` is advanced
/// per frame; `summary` is filled when the take is closed.
#[derive(Debug)]
pub struct RecordSink {
    path: PathBuf,
    frame_time_s: f64,
    recorder: Option<Recorder>,
    pub progress: Option<indicatif::ProgressBar>,
    pub summary: Arc<std::sync::Mutex<Option<TakeSummary>>>,
}

impl RecordSink {
    /// The take at `path` for `skeleton`, created now (a bad path fails
    /// before any frame is read).
    pub fn create(
        path: &Path,
        skeleton: &Skeleton,
        frame_time_s: f64,
    ) -> Result<RecordSink, crate::bvh::BvhError> {
        let recorder = Recorder::create(path, skeleton, frame_time_s)?;
        Ok(RecordSink {
            recorder: Some(recorder),
            ..RecordSink::lazy(path, frame_time_s)
        })
    }

    /// The take at `path`, created at the first frame with that frame's
    /// skeleton (an automatic init: the skeleton is measured only then).
    pub fn lazy(path: &Path, frame_time_s: f64) -> RecordSink {
        RecordSink {
            path: path.to_path_buf(),
            frame_time_s,
            recorder: None,
            progress: None,
            summary: Arc::new(std::sync::Mutex::new(None)),
        }
    }
}

impl Sink for RecordSink {
    type In = TakeFrame;

    fn consume(&mut self, msg: Msg<TakeFrame>) -> Result<(), StageError> {
        let index = msg.header.source_seq;
        let recorder = match self.recorder.as_mut() {
            Some(recorder) => recorder,
            None => self.recorder.insert(
                Recorder::create(&self.path, &msg.payload.skeleton, self.frame_time_s)
                    .map_err(StageError::fatal)?,
            ),
        };
        recorder
            .record(index, &msg.payload.motion)
            .map_err(StageError::fatal)?;
        if let Some(progress) = &self.progress {
            progress.set_position(index + 1);
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        if let Some(recorder) = self.recorder.as_mut() {
            let summary = close_take(recorder)?;
            if let Ok(mut slot) = self.summary.lock() {
                *slot = Some(summary);
            }
        }
        Ok(())
    }
}

/// Closes a take (exact `Frames:`) and says what it holds.
fn close_take(recorder: &mut Recorder) -> Result<TakeSummary, StageError> {
    let (repeated, lost) = (recorder.repeated_frames(), recorder.lost_frames());
    let frames = recorder.close().map_err(StageError::fatal)?;
    Ok(TakeSummary {
        frames,
        repeated,
        lost,
    })
}

/// A closed take and what it holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TakeReport {
    pub path: PathBuf,
    pub summary: TakeSummary,
}

/// Where a [`TakesSink`] puts takes and when it opens and closes them.
#[derive(Debug, Clone)]
pub struct TakesConfig {
    /// Folder for the takes (created).
    pub dir: PathBuf,
    /// Seconds per motion line.
    pub frame_time_s: f64,
    /// Open a take whenever tracking starts.
    pub auto: bool,
    /// Close a take after the subject has been lost this long (media s).
    pub close_after_lost_s: f64,
}

/// What [`TakesSink`] needs of a frame.
#[derive(Debug, Clone)]
pub struct TakeFrame {
    /// The tracking session (1, 2, …): a new session opens a new take.
    pub session: u64,
    /// The session's skeleton, for a new take's header.
    pub skeleton: Arc<Skeleton>,
    pub motion: MotionFrame,
    /// The session's last frame: its take closes after it.
    pub ends: bool,
}

/// Told the path of the take being recorded, `None` when none is open.
pub type TakeObserver = Box<dyn FnMut(Option<&Path>) + Send>;

/// The daemon's recorder: a take per tracking session in a folder (see
/// [`TakePolicy`]), each crash-safe through the [`Recorder`]; commands
/// (`C`, anything that converts to a [`TakeCommand`]) from `/record/start`
/// and `/record/stop`. The closed takes are listed in `takes` as they
/// close.
pub struct TakesSink<C = TakeCommand> {
    cfg: TakesConfig,
    policy: TakePolicy,
    current: Option<(PathBuf, Recorder)>,
    commands: Option<Receiver<C>>,
    observer: Option<TakeObserver>,
    pub progress: Option<indicatif::ProgressBar>,
    pub takes: Arc<std::sync::Mutex<Vec<TakeReport>>>,
}

impl<C> fmt::Debug for TakesSink<C> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TakesSink")
            .field("cfg", &self.cfg)
            .field("policy", &self.policy)
            .field("current", &self.current.as_ref().map(|(path, _)| path))
            .finish_non_exhaustive()
    }
}

impl<C> TakesSink<C> {
    /// Creates the folder now, so that a bad `record.dir` fails at start.
    /// `observer` hears of every take opened and closed.
    pub fn new(
        cfg: TakesConfig,
        commands: Option<Receiver<C>>,
        observer: Option<TakeObserver>,
    ) -> Result<TakesSink<C>, OutputError> {
        std::fs::create_dir_all(&cfg.dir).map_err(|source| OutputError {
            path: cfg.dir.display().to_string(),
            source,
        })?;
        Ok(TakesSink {
            policy: TakePolicy::new(cfg.auto, cfg.close_after_lost_s),
            cfg,
            current: None,
            commands,
            observer,
            progress: None,
            takes: Arc::new(std::sync::Mutex::new(Vec::new())),
        })
    }

    fn open(&mut self, skeleton: &Skeleton) -> Result<(), StageError> {
        let path = new_take_path(&self.cfg.dir).map_err(StageError::fatal)?;
        let recorder =
            Recorder::create(&path, skeleton, self.cfg.frame_time_s).map_err(StageError::fatal)?;
        tracing::info!(take = %path.display(), "take opened");
        if let Some(observer) = self.observer.as_mut() {
            observer(Some(&path));
        }
        self.current = Some((path, recorder));
        Ok(())
    }

    fn close(&mut self) -> Result<(), StageError> {
        let Some((path, mut recorder)) = self.current.take() else {
            return Ok(());
        };
        // The observer hears of the close only once the take's `Frames:`
        // is patched: a page that sees "not recording" may download it.
        let closed = close_take(&mut recorder);
        if let Some(observer) = self.observer.as_mut() {
            observer(None);
        }
        let summary = closed?;
        if let Ok(mut takes) = self.takes.lock() {
            takes.push(TakeReport { path, summary });
        }
        Ok(())
    }
}

impl<C: Into<TakeCommand> + Send + 'static> Sink for TakesSink<C> {
    type In = TakeFrame;

    fn consume(&mut self, msg: Msg<TakeFrame>) -> Result<(), StageError> {
        // Never waits: the API's commands are taken as they come, between
        // frames.
        let commands: Vec<C> = match self.commands.as_ref() {
            Some(rx) => rx.try_iter().collect(),
            None => Vec::new(),
        };
        for command in commands {
            if self.policy.command(command.into()) == Some(TakeAction::Close) {
                self.close()?;
            }
        }
        let index = msg.header.source_seq;
        let result = &msg.payload;
        let action = self
            .policy
            .frame(result.session, msg.header.frame_time_s, result.motion.lost);
        match action {
            TakeAction::Keep => {}
            TakeAction::Open => self.open(&result.skeleton)?,
            TakeAction::Close => self.close()?,
            TakeAction::CloseAndOpen => {
                self.close()?;
                self.open(&result.skeleton)?;
            }
        }
        if let Some((_, recorder)) = self.current.as_mut() {
            recorder
                .record(index, &result.motion)
                .map_err(StageError::fatal)?;
        }
        if result.ends {
            self.policy.end_session();
            self.close()?;
        }
        if let Some(progress) = &self.progress {
            progress.set_position(index + 1);
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        self.close()
    }
}

/// `DIR/take-YYYYmmdd-HHMMSS.bvh` (UTC), never overwriting an existing take.
pub fn new_take_path(dir: &Path) -> Result<PathBuf, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError {
        path: dir.display().to_string(),
        source,
    })?;
    let now = time::OffsetDateTime::now_utc();
    let stamp = format!(
        "{:04}{:02}{:02}-{:02}{:02}{:02}",
        now.year(),
        u8::from(now.month()),
        now.day(),
        now.hour(),
        now.minute(),
        now.second()
    );
    let mut path = dir.join(format!("take-{stamp}.bvh"));
    let mut n = 1;
    while path.exists() {
        path = dir.join(format!("take-{stamp}-{n}.bvh"));
        n += 1;
    }
    Ok(path)
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};
    use std::time::Instant;

    use super::*;
    use crate::pipeline::{Header, Msg};
    use crate::skeleton::Pose;

    fn frame(skeleton: &Arc<Skeleton>, seq: u64, ends: bool) -> Msg<TakeFrame> {
        Msg {
            header: Header {
                seq,
                source_seq: seq,
                capture_time: Instant::now(),
                frame_time_s: seq as f64 / 30.0,
            },
            payload: TakeFrame {
                session: 1,
                skeleton: skeleton.clone(),
                motion: MotionFrame {
                    pose: Pose::rest(skeleton),
                    lost: false,
                },
                ends,
            },
        }
    }

    #[test]
    fn the_observer_hears_of_a_close_only_once_the_take_is_whole() {
        let dir = tempfile::tempdir().expect("tempdir");
        let skeleton = Arc::new(crate::skeleton::synthetic_skeleton().expect("skeleton"));
        // What a page would download the moment it hears "not recording".
        let seen_at_close: Arc<Mutex<Option<String>>> = Arc::default();
        let seen = seen_at_close.clone();
        let mut open_take: Option<PathBuf> = None;
        let observer: TakeObserver = Box::new(move |take: Option<&Path>| match take {
            Some(path) => open_take = Some(path.to_path_buf()),
            None => {
                let path = open_take.take().expect("opened before closed");
                *seen.lock().expect("lock") = std::fs::read_to_string(path).ok();
            }
        });
        let cfg = TakesConfig {
            dir: dir.path().to_path_buf(),
            frame_time_s: 1.0 / 30.0,
            auto: true,
            close_after_lost_s: 3.0,
        };
        let mut sink = TakesSink::<TakeCommand>::new(cfg, None, Some(observer)).expect("sink");
        for seq in 0..5 {
            sink.consume(frame(&skeleton, seq, seq == 4))
                .expect("frame");
        }
        let text = seen_at_close
            .lock()
            .expect("lock")
            .clone()
            .expect("take read");
        let bvh = crate::bvh::Bvh::parse(&text, "take at close").expect("a whole take");
        assert_eq!(bvh.frame_count(), 5);
    }
}
