//! The floor mosaic: a bird's-eye image of the floor from every camera at
//! once, warped through a table computed once per calibration
//! ([`WarpTable`], cached on disk by [`cache`]) on the CPU or, all cameras
//! of a frame set in one dispatch, on the GPU ([`TableWarpKernel`]), byte
//! for byte alike. The view of a run ([`view`]) draws the tracks on it
//! ([`draw`]) and writes H.264 and PNG.
//!
//! Geometry comes from [`nadir_stitching::mosaic`]: mosaic pixel (col, row)
//! lies at floor point [`MosaicLayout::pixel_to_floor`] (rows run along
//! world -y, a map with +y up), and camera `c` sees it at raw pixel
//! [`MosaicCamera::floor_to_pixel`] (the camera's full model), or not at
//! all behind the camera or beyond its lens domain. The output is YUV
//! 4:2:0, what the encoder takes; RGB only for PNG.
//!
//! ```no_run
//! use nadir_pipeline::frame::{OwnedYuvFrame, YuvFrame};
//! use nadir_pipeline::mosaic::WarpTable;
//! # fn demo(cameras: &[nadir_stitching::MosaicCamera],
//! #         frames: &[Option<YuvFrame<'_>>]) -> Result<(), Box<dyn std::error::Error>> {
//! use nadir_stitching::MosaicLayout;
//! let layout = MosaicLayout::around_cameras(cameras, 0.01, 0.10)?;
//! let table = WarpTable::new(&layout, cameras)?; // once per calibration
//! let gains = table.measure_overlaps(frames)?.solve(); // now and then
//! let mut mosaic = OwnedYuvFrame::filled(0, 0, [0; 3]);
//! table.warp(frames, &gains, &mut mosaic)?; // once per frame set
//! # Ok(()) }
//! ```

pub mod cache;
#[cfg(feature = "video")]
pub mod draw;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod table;
#[cfg(test)]
mod testkit;
#[cfg(feature = "video")]
pub mod view;

#[cfg(feature = "gpu")]
pub use gpu::TableWarpKernel;
pub use nadir_stitching::{MosaicCamera, MosaicLayout};
pub use table::{CameraGains, GainEstimate, SampleTaps, TableCamera, WarpTable};
