//! Outputs at the end of the pipeline: the take recorder and the debug
//! video. The live BVH stream and VMC sender (DESIGN §4) join here.
mod recorder;
mod video;
pub mod vmc;

pub use recorder::{MotionFrame, Recorder};
pub use video::{VideoError, VideoFileWriter};
pub use vmc::{VmcConfig, VmcError, VmcSender, VmcSink, VmcStats};
