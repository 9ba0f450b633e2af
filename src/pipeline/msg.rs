//! The message that travels on every edge: a header plus a typed payload.

use std::time::Instant;

/// Bookkeeping carried unchanged from the source through every stage to the
/// sinks, so that any output can be traced to the input frame it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Header {
    /// Our sequence number: 0, 1, 2, … in the order the source emitted
    /// messages. A gap seen downstream means a message was dropped.
    pub seq: u64,
    /// The source's own sequence number (for replay: the 0-based input
    /// frame index).
    pub source_seq: u64,
    /// Wall-clock instant at which the runtime received the frame from the
    /// source; latency anywhere downstream is `capture_time.elapsed()`.
    pub capture_time: Instant,
    /// Media time of the frame in seconds (for replay: index / frame rate).
    pub frame_time_s: f64,
}

/// A payload with its [`Header`].
#[derive(Debug, Clone, PartialEq)]
pub struct Msg<T> {
    /// Where the message came from.
    pub header: Header,
    /// What the previous node produced.
    pub payload: T,
}

impl<T> Msg<T> {
    /// The same header with another payload (what a stage emits).
    pub fn with_payload<U>(&self, payload: U) -> Msg<U> {
        Msg {
            header: self.header,
            payload,
        }
    }
}
