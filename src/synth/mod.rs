//! Synthetic webcam recordings of real motion capture (`mocapd synth`).
pub mod camera;
pub mod raycast;
pub mod body;
pub mod scene;
pub mod retarget;
