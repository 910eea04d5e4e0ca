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
//! [`sim`] renders synthetic multi-camera scenes with ground truth: the test
//! bench of every stage.
#![deny(missing_docs)]

pub use nadir_pipeline as pipeline;
pub use nadir_stitching as stitching;
pub use nadir_tracking as tracking;

pub use error::{Error, Result};

pub mod error;
pub mod score;
pub mod sim;
