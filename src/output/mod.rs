//! Outputs at the end of the pipeline. Today: the take recorder. The live
//! BVH stream and VMC sender (DESIGN §4) join here.
mod recorder;

pub use recorder::{MotionFrame, Recorder};
