//! Evaluation against ground truth, shared by the tests, the benches and
//! the measurement commands: kept out of the stage folders so that a stage
//! never depends on the synthetic recordings it is scored on.
//!
//! - [`track2d`]: a tracker's 2D error on a `mocapd synth` recording, in %
//!   of body height, beside holding the initial pose.
//! - [`pose3d`]: 3D error of a take (MPJPE after one similarity alignment,
//!   jitter) and synthetic 3D truth (random motion, projections).
//! - [`dynamics`]: acceleration error and foot skate of a take.
//! - [`sets`]: the tuning set and the report set of the accuracy tables
//!   (which clips, with which scene settings).

pub mod dynamics;
pub mod pose3d;
pub mod sets;
pub mod track2d;
