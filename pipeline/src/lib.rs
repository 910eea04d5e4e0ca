//! nadir's runtime: video in and out (FFmpeg), the GPU stage (wgpu),
//! scheduling and sinks.
//!
//! - [`frame`]: YUV 4:2:0 frames as decoders hand them over, borrowed.
//! - [`detect`]: colour classes, connected components and blob statistics.
//! - [`ingest`]: camera sources through FFmpeg: files, RTSP, devices.
//! - [`engine`]: the synchronous [`Pipeline`] for embedding: push frames, pull poses.
//! - [`runner`]: the threaded runner of `nadir run`: a thread per camera, bounded channels.
//! - [`sink`]: pose lines to files or stdout (JSON lines, CSV).
//! - [`site`]: the rig's optional `site` section (colour ranges, tracker,
//!   calibration).
//! - [`wire`]: the observation wire format (a camera frame's blob table),
//!   for records and edge nodes.
//! - `net` (feature `zenoh`): poses, status and observations on the
//!   network; edge and fuse nodes.
//! - `web` (feature `web`): the live view in the browser, `/metrics` and
//!   `/healthz` (axum, Server-Sent Events).
//! - [`video`]: BT.601 limited-range RGB <-> YUV 4:2:0 and the H.264 MP4
//!   writer [`video::H264Writer`] (libx264), frame k at t = k / fps.
//!
//! ```
//! use nadir_pipeline::video::{RgbImage, Yuv420Image};
//! let white = Yuv420Image::from_rgb_bt601(&RgbImage::filled(4, 4, [255, 255, 255])).unwrap();
//! assert_eq!(white.y[0], 235); // limited range: white is 235, black 16
//! ```
#![deny(missing_docs)]

pub use engine::{Pipeline, PipelineOptions};
pub use error::{Error, Result};

pub mod assemble;
pub mod detect;
pub mod engine;
pub mod error;
pub mod frame;
#[cfg(feature = "gpu")]
pub mod gpu;
#[cfg(feature = "video")]
pub mod ingest;
pub mod mosaic;
#[cfg(feature = "zenoh")]
pub mod net;
#[cfg(feature = "video")]
pub mod runner;
pub mod sink;
pub mod site;
#[cfg(feature = "video")]
pub mod survey;
pub mod video;
#[cfg(feature = "web")]
pub mod web;
pub mod wire;
