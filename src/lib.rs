//! mocapd: markerless motion capture from one webcam, after Mizuno et al.
//! (2009). The binary (`src/main.rs`) is a thin CLI over [`app`].
//!
//! The contracts other programs rely on are written in `README.md`, File
//! formats (the 17 joint names, `init.json`, the 2D track, the BVH
//! conventions, the live BVH stream's two formats, VMC) and Commands (the
//! CLI); the code cites those sections, nothing outside the repository.
//!
//! Layers, each importing only the ones before it (a test,
//! `tests/it/layout.rs`, fails on an import cycle between top-level
//! modules and on `pipeline` naming any other):
//! - [`image`], [`bvh`], [`skeleton`]: plain types and formats;
//! - [`pipeline`]: the runtime (nodes, edges, stats, shutdown), domain-free;
//! - the stages [`capture`], [`segment`], [`track`], [`solve`], and
//!   [`autoinit`] (the initial points placed from a segmentation); the
//!   sinks [`output`]; [`control`] (states, status board, HTTP API);
//! - [`synth`] (synthetic recordings with truth) and [`eval`] (scoring
//!   against that truth), for the tests and the measurement commands;
//! - [`daemon`]: the one module that wires the stages, the sinks and the
//!   API thread; [`config`], [`cli`], [`app`] on top.

pub mod app;
pub mod autoinit;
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
