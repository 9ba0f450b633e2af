//! The control API's thread and the command channels between it and the
//! stages.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::Receiver;

use crate::control::{
    ApiContext, ApiServer, CommandSender, ControlChannels, LiveHub, COMMAND_QUEUE_CAPACITY,
    LIVE_QUEUE_MESSAGES,
};
use crate::pipeline::PipelineError;

/// New bounded command channels between the API and the stages, of
/// [`COMMAND_QUEUE_CAPACITY`] each.
pub fn control_channels() -> ControlChannels {
    let (segment_tx, segment) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
    let (track_tx, track) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
    let (record_tx, record) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
    ControlChannels {
        sender: CommandSender::new(segment_tx, track_tx, record_tx),
        segment,
        track,
        record,
    }
}

/// The studio page's live hub, over a broadcast channel whose every
/// receiver (one per page) keeps [`LIVE_QUEUE_MESSAGES`] and drops its
/// oldest beyond.
pub fn live_hub() -> Arc<LiveHub> {
    let (tx, _) = tokio::sync::broadcast::channel(LIVE_QUEUE_MESSAGES);
    Arc::new(LiveHub::new(tx))
}

/// How long the end of a run waits for the API thread: it finishes the
/// requests in hand within its own grace period (a stalled client holds
/// only its own connection, which is dropped), so this is a safety net.
pub const API_STOP_DEADLINE: Duration = Duration::from_secs(2);

/// The running control API thread.
#[derive(Debug)]
pub struct ApiThread {
    done: Arc<AtomicBool>,
    exited: Receiver<()>,
    handle: std::thread::JoinHandle<()>,
}

/// Tells [`ApiThread::stop`] the thread has exited, also by a panic.
struct ExitSignal(crossbeam_channel::Sender<()>);

impl Drop for ExitSignal {
    fn drop(&mut self) {
        let _ = self.0.send(());
    }
}

impl ApiThread {
    /// Stops the thread and joins it, or leaves it detached after
    /// `deadline` when it is stuck on a client.
    pub fn stop(self, deadline: Duration) {
        self.done.store(true, std::sync::atomic::Ordering::SeqCst);
        match self.exited.recv_timeout(deadline) {
            Ok(()) | Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                if self.handle.join().is_err() {
                    tracing::error!("control API thread panicked");
                }
            }
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => tracing::warn!(
                "control API thread still busy with a client {:.1} s after the run ended; \
                 left behind",
                deadline.as_secs_f64()
            ),
        }
    }
}

/// Starts the control API's one thread, serving until [`ApiThread::stop`].
pub fn spawn_api(server: ApiServer, ctx: ApiContext) -> Result<ApiThread, PipelineError> {
    let done = Arc::new(AtomicBool::new(false));
    let (exit_tx, exited) = crossbeam_channel::bounded(1);
    let flag = done.clone();
    let handle = std::thread::Builder::new()
        .name("api".to_string())
        .spawn(move || {
            let _exit = ExitSignal(exit_tx);
            if let Err(error) = server.serve(ctx, flag) {
                tracing::error!("{error}");
            }
        })
        .map_err(|source| PipelineError::Spawn {
            stage: "api".to_string(),
            source,
        })?;
    Ok(ApiThread {
        done,
        exited,
        handle,
    })
}
