//! Every sink at the end of the pipeline, each over its own narrow input
//! (the daemon's wiring hands each the part of a frame's
//! result it needs): the take recorders, the JSON Lines and mask files,
//! the debug video, the live BVH stream, the VMC sender and the studio
//! page's live view.
mod debug_video;
mod in_input;
mod jsonl;
mod preview;
mod recorder;
mod stream;
mod take_policy;
mod takes;
mod video;
pub mod vmc;

pub use debug_video::DebugVideoSink;
pub use in_input::{image_in_input, mask_in_input};
pub use jsonl::{JsonLinesSink, MasksSink};
pub use preview::{
    unix_ms_now, PreviewBlob, PreviewConfig, PreviewEncoder, PreviewError, PreviewFrame,
    PreviewPoint, PreviewRate,
};
pub use recorder::{MotionFrame, Recorder};
pub use stream::{
    validate_avatar_name, ClientStats, StreamConfig, StreamError, StreamFormat, StreamHeader,
    StreamObserver, StreamServer, StreamSink, StreamStats, DEFAULT_AVATAR_NAME,
    LATENCY_WINDOW_LINES, NEURON_AVATAR_INDEX, NEURON_FRAME_END,
};
pub use take_policy::{TakeAction, TakeCommand, TakePolicy};
pub use takes::{
    new_take_path, RecordSink, TakeFrame, TakeObserver, TakeReport, TakeSummary, TakesConfig,
    TakesSink,
};
pub use video::{VideoError, VideoFileWriter};
pub use vmc::{VmcConfig, VmcError, VmcSender, VmcSink, VmcStats};

/// Errors opening an output file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct OutputError {
    pub path: String,
    pub source: std::io::Error,
}
