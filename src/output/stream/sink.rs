//! The BVH stream server as a pipeline sink.

use std::fmt;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::{StreamServer, StreamStats};
use crate::output::MotionFrame;
use crate::pipeline::{Msg, Sink, StageError};

/// How often the stream sink publishes its counters for `/status`: the
/// latency percentiles sort a window of lines, not worth doing per frame,
/// and a person reading /status sees no difference.
const STREAM_STATUS_INTERVAL: Duration = Duration::from_millis(250);

/// Told the server's counters, at most every [`STREAM_STATUS_INTERVAL`].
pub type StreamObserver = Box<dyn FnMut(StreamStats) + Send>;

/// The live BVH stream server at the end of the pipeline; it never blocks
/// on a client (each has its own bounded buffer).
pub struct StreamSink {
    server: Option<StreamServer>,
    observer: Option<(StreamObserver, Option<Instant>)>,
    /// Filled with the server's final counters when it closes.
    pub summary: Arc<Mutex<Option<StreamStats>>>,
}

impl fmt::Debug for StreamSink {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("StreamSink")
            .field("server", &self.server)
            .finish_non_exhaustive()
    }
}

impl StreamSink {
    /// Sends every frame to `server`'s clients; `observer` hears of the
    /// counters now and then.
    pub fn new(server: StreamServer, observer: Option<StreamObserver>) -> StreamSink {
        StreamSink {
            server: Some(server),
            observer: observer.map(|o| (o, None)),
            summary: Arc::new(Mutex::new(None)),
        }
    }
}

impl Sink for StreamSink {
    type In = MotionFrame;

    fn consume(&mut self, msg: Msg<MotionFrame>) -> Result<(), StageError> {
        if let Some(server) = self.server.as_mut() {
            let values = msg.payload.pose.to_bvh_values();
            server.send_frame_captured_at(&values, msg.header.capture_time);
            if let Some((observer, published)) = self.observer.as_mut() {
                if published.is_none_or(|t| t.elapsed() >= STREAM_STATUS_INTERVAL) {
                    observer(server.stats());
                    *published = Some(Instant::now());
                }
            }
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), StageError> {
        if let Some(server) = self.server.take() {
            let stats = server.close();
            if let Ok(mut slot) = self.summary.lock() {
                *slot = Some(stats);
            }
            tracing::info!(
                lines_sent = stats.lines_sent,
                lines_dropped = stats.lines_dropped,
                clients_total = stats.connected_total,
                disconnected_slow = stats.disconnected_slow,
                "stream closed"
            );
        }
        Ok(())
    }
}
