//! The one integration-test binary (ripgrep style): helpers in `util`,
//! one module per area.
mod util;

mod accuracy;
mod api;
mod auto_start;
mod autoinit;
mod browser;
mod bvh;
mod capture;
mod cli;
mod daemon;
mod layout;
mod overlap;
mod pipeline;
mod recorder;
mod segment;
mod solve;
mod stream;
mod studio;
mod synth;
mod track;
mod vmc;
mod working;
