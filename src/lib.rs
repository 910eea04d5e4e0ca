//! nadir: robot poses from cameras on the ceiling looking straight down.
//!
//! This crate is the facade for embedding nadir and the home of the `nadir`
//! binary. The work is done by the member crates, re-exported here:
//!
//! | crate | re-exported as | what it does |
//! |---|---|---|
//! | `nadir-stitching` | [`stitching`] | camera model, floor homographies, rig file, footprints |
//! | `nadir-tracking` | [`tracking`] | marker decoding, fusion, tracks, hand-off |
//! | `nadir-pipeline` | [`pipeline`] | video ingest and encode, the GPU stage, scheduling, sinks |
//!
//! `sim` renders synthetic multi-camera scenes with ground truth, the test
//! bench of every stage, and `score` scores pose lines against it (cargo
//! feature `sim`).
//!
//! Cargo features, on by default: `gpu` (the wgpu detection backend),
//! `video` (FFmpeg sources, the threaded runner, video out), `sim` (the
//! simulator and the scorer; needs `video`), `png` (mosaic snapshots),
//! `zenoh` (poses, status and observations on the network: edge and fuse
//! nodes, `pipeline::net`); off: `tls` (zenoh's TLS transport). The
//! `nadir` binary needs `video` and `sim`. With `default-features = false` the facade is the
//! push-frames-in, poses-out [`pipeline::Pipeline`] on the CPU backend,
//! with neither FFmpeg nor wgpu.
#![deny(missing_docs)]

pub use nadir_pipeline as pipeline;
pub use nadir_stitching as stitching;
pub use nadir_tracking as tracking;

pub use error::{Error, Result};

pub mod error;
#[cfg(feature = "sim")]
pub mod score;
#[cfg(feature = "sim")]
pub mod sim;
