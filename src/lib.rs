//! mocapd: markerless motion capture from one webcam, after Mizuno et al.
//! (2009). See `README.md` for the pipeline and `../shared/DESIGN.md` for
//! the contracts.
//!
//! The binary (`src/main.rs`) is a thin CLI over [`app`].

pub mod app;
pub mod bvh;
pub mod capture;
pub mod cli;
pub mod config;
pub mod control;
pub mod daemon;
pub mod eval;
pub mod image;
pub mod output;
pub mod pipeline;
pub mod segment;
pub mod skeleton;
pub mod solve;
pub mod synth;
pub mod track;

#[cfg(test)]
mod test_support;
