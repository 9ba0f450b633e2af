//! The control API's thread and the command channels between it and the
//! stages.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::Receiver;

use crate::control::{
    ApiContext, ApiServer, CommandSender, ControlChannels, COMMAND_QUEUE_CAPACITY,
};
use crate::pipeline::PipelineError;

/// New bounded command channels between the API and the stages, of
/// [`COMMAND_QUEUE_CAPACITY`] each.
pub fn control_channels() -> ControlChannels {
    let (segment_tx, segment) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
    let (record_tx, record) = crossbeam_channel::bounded(COMMAND_QUEUE_CAPACITY);
    ControlChannels {
        sender: CommandSender::new(segment_tx, record_tx),
        segment,
        record,
    }
}

/// How long the end of a run waits for the API thread to finish the
/// request in hand: a request is answered in well under a millisecond, so
/// only a client stalling mid-body (which tiny_http reads without a
/// timeout) holds it up; the daemon then exits without it.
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
            server.serve(&ctx, &flag);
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
