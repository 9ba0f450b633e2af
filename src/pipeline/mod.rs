//! The pipeline runtime: source → stages → fan-out to sinks, one thread
//! per node, bounded edges with a full-queue policy each (block, or
//! drop-oldest), per-node statistics and a drain with a deadline at
//! shutdown.
//!
//! It knows nothing of motion capture: it names no other module of the
//! crate (a test, `tests/it/layout.rs`, holds it to that). What runs on it
//! is wired by the daemon module. Nodes are plain structs implementing
//! [`Source`], [`Stage`] or [`Sink`]; the loops around them are written
//! once, in `runtime.rs`, the only place besides the daemon's wiring that
//! creates threads and channels.
//!
//! Error policy: a `StageError::Frame` skips that frame (logged, counted as
//! a `stage_error` drop, the run goes on); a `StageError::Fatal` stops the
//! source, lets everything already queued drain, runs every sink's `finish`
//! and makes [`PipelineHandle::wait`] return [`ShutdownError::Failed`]
//! naming the stage.
//!
//! ```no_run
//! # use mocapd::pipeline::*;
//! # fn demo<S, K>(source: S, sink: K) -> Result<(), Box<dyn std::error::Error>>
//! # where S: Source + 'static, S::Out: Clone, K: Sink<In = S::Out> + 'static {
//! let handle = Pipeline::source("capture", source)
//!     .sink("recorder", sink, EdgeConfig::block(16))
//!     .spawn(RunOptions { stop: install_signal_flag()?, ..RunOptions::default() })?;
//! let report = handle.wait()?;
//! eprintln!("{report}");
//! # Ok(()) }
//! ```

mod edge;
mod msg;
mod runtime;
mod stage;
mod stats;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

pub use edge::{EdgeConfig, EdgePolicy, POLL_INTERVAL};
pub use msg::{Header, Msg};
pub use runtime::{
    Pipeline, PipelineBuilder, PipelineError, PipelineHandle, RunOptions, RunReport, ShutdownError,
    StageFailure, StatsReader, StopReason, WithSinks, DEFAULT_SHUTDOWN_DEADLINE,
};
pub use stage::{map_sink, BoxError, MapSink, Sink, Source, Sourced, Stage, StageError};
pub use stats::{DropCounts, NodeKind, StageStats, StatsTable, P99_WINDOW_FRAMES};

/// Errors installing the signal handlers.
#[derive(Debug, thiserror::Error)]
#[error("cannot install the SIGINT/SIGTERM handler: {0}")]
pub struct SignalError(#[from] std::io::Error);

/// A flag raised by SIGINT or SIGTERM, to pass as [`RunOptions::stop`].
/// A second signal while the flag is already up exits the process at once
/// (exit code 1), for when the drain itself hangs.
pub fn install_signal_flag() -> Result<Arc<AtomicBool>, SignalError> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let flag = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // Registered first, so it sees the flag as it was before this
        // signal: it only fires on the second one.
        signal_hook::flag::register_conditional_shutdown(signal, 1, flag.clone())?;
        signal_hook::flag::register(signal, flag.clone())?;
    }
    Ok(flag)
}

#[cfg(test)]
mod tests;
