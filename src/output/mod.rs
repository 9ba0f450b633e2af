//! Outputs at the end of the pipeline: the take recorder and the debug
//! video. The live BVH stream and VMC sender (DESIGN §4) join here.
mod recorder;
mod stream;
mod video;
pub mod vmc;

pub use recorder::{MotionFrame, Recorder};
pub use stream::{
    validate_avatar_name, ClientStats, StreamConfig, StreamError, StreamFormat, StreamHeader,
    StreamServer, StreamStats, DEFAULT_AVATAR_NAME, LATENCY_WINDOW_LINES, NEURON_AVATAR_INDEX,
    NEURON_FRAME_END,
};
pub use video::{VideoError, VideoFileWriter};
pub use vmc::{VmcConfig, VmcError, VmcSender, VmcSink, VmcStats};
