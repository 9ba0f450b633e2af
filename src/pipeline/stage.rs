//! The three kinds of pipeline node. Each is a plain struct with a
//! per-frame function, so it is unit-tested by calling that function; the
//! runtime (`runtime.rs`) owns the threads and the loops around them.

use std::time::Instant;

use super::msg::Msg;

/// A boxed error from a stage's own error type.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What a stage reports when a call fails. The kind decides what the
/// runtime does next.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// This one frame cannot be handled (e.g. a degenerate silhouette). The
    /// runtime logs it, counts it as a `stage_error` drop and goes on with
    /// the next frame.
    #[error("frame skipped: {0}")]
    Frame(#[source] BoxError),
    /// The stage cannot go on (e.g. a decode error mid-stream, a disk
    /// full). The runtime logs it, stops the source, drains everything
    /// already queued and reports the failure from `PipelineHandle::wait`.
    #[error("{0}")]
    Fatal(#[source] BoxError),
}

impl StageError {
    /// A per-frame error (the frame is skipped).
    pub fn frame(error: impl Into<BoxError>) -> StageError {
        StageError::Frame(error.into())
    }

    /// A fatal error (the run stops and drains).
    pub fn fatal(error: impl Into<BoxError>) -> StageError {
        StageError::Fatal(error.into())
    }
}

/// One item produced by a [`Source`]: the payload and the source's own
/// numbering and media time, from which the runtime builds the header.
#[derive(Debug, Clone, PartialEq)]
pub struct Sourced<T> {
    /// The source's sequence number (replay: the 0-based input frame index).
    pub source_seq: u64,
    /// Media time in seconds.
    pub frame_time_s: f64,
    /// When the frame arrived, if the source knows better than the runtime
    /// (a camera: when the driver handed it over, before it was decoded, so
    /// that latency counts the decoding); `None`: when the runtime gets it.
    pub arrived: Option<Instant>,
    /// The frame (or whatever the source yields).
    pub payload: T,
}

/// The start of a pipeline (a camera, a replayed file).
pub trait Source: Send {
    type Out: Send + 'static;

    /// The next item; `Ok(None)` is the end of input. A source that paces
    /// itself (realtime replay, a camera) blocks here until the frame is due.
    fn next(&mut self) -> Result<Option<Sourced<Self::Out>>, StageError>;
}

/// A transform between the source and the sinks.
pub trait Stage: Send {
    type In: Send + 'static;
    type Out: Send + 'static;

    /// Handles one message. `Ok(None)` means "nothing to pass on for this
    /// frame" (not an error, not counted as a drop).
    fn process(&mut self, msg: Msg<Self::In>) -> Result<Option<Self::Out>, StageError>;
}

/// The end of a pipeline (a recorder, a network stream).
pub trait Sink: Send {
    type In: Send + 'static;

    /// Handles one message.
    fn consume(&mut self, msg: Msg<Self::In>) -> Result<(), StageError>;

    /// Called once at the end: when the input is drained (end of input or
    /// stop), after a fatal error from `consume`, or when the run is aborted
    /// because another node is stuck, so that files get closed in every case
    /// but this sink itself hanging.
    fn finish(&mut self) -> Result<(), StageError>;
}

// Boxed nodes are nodes, so that the application can wire trait objects
// chosen at run time (e.g. the set of sinks from the config).
impl<S: Source + ?Sized> Source for Box<S> {
    type Out = S::Out;
    fn next(&mut self) -> Result<Option<Sourced<Self::Out>>, StageError> {
        (**self).next()
    }
}

impl<S: Stage + ?Sized> Stage for Box<S> {
    type In = S::In;
    type Out = S::Out;
    fn process(&mut self, msg: Msg<Self::In>) -> Result<Option<Self::Out>, StageError> {
        (**self).process(msg)
    }
}

impl<S: Sink + ?Sized> Sink for Box<S> {
    type In = S::In;
    fn consume(&mut self, msg: Msg<Self::In>) -> Result<(), StageError> {
        (**self).consume(msg)
    }
    fn finish(&mut self) -> Result<(), StageError> {
        (**self).finish()
    }
}

/// A sink fed through a conversion, for a fan-out where every sink gets
/// the same wide message but each takes only its narrow part (see
/// [`map_sink`]). The conversion runs on the sink's own thread, so its
/// cost stays off the stages.
pub struct MapSink<A, K, F> {
    map: F,
    sink: K,
    _in: std::marker::PhantomData<fn(A)>,
}

/// `sink`, fed with `map` of each message; `map` may skip a frame or stop
/// the run with a [`StageError`] like any sink.
pub fn map_sink<A, K, F>(sink: K, map: F) -> MapSink<A, K, F>
where
    K: Sink,
    F: FnMut(&Msg<A>) -> Result<K::In, StageError> + Send,
{
    MapSink {
        map,
        sink,
        _in: std::marker::PhantomData,
    }
}

impl<A, K: std::fmt::Debug, F> std::fmt::Debug for MapSink<A, K, F> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapSink")
            .field("sink", &self.sink)
            .finish_non_exhaustive()
    }
}

impl<A, K, F> Sink for MapSink<A, K, F>
where
    A: Send + 'static,
    K: Sink,
    F: FnMut(&Msg<A>) -> Result<K::In, StageError> + Send,
{
    type In = A;

    fn consume(&mut self, msg: Msg<A>) -> Result<(), StageError> {
        let payload = (self.map)(&msg)?;
        self.sink.consume(msg.with_payload(payload))
    }

    fn finish(&mut self) -> Result<(), StageError> {
        self.sink.finish()
    }
}
