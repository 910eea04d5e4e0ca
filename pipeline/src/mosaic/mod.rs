//! The floor mosaic: a bird's-eye image of the floor rendered from every
//! camera at once, on the GPU ([`MosaicKernel`]) or the CPU
//! ([`render_mosaic_cpu`], the reference).
//!
//! Contract, identical for both backends:
//! - geometry from [`nadir_stitching::mosaic`]: mosaic pixel (col, row)
//!   lies at floor point [`MosaicLayout::pixel_to_floor`] (rows run along
//!   world -y, a map with +y up); camera `c` sees it at raw pixel
//!   [`MosaicCamera::floor_to_pixel`] (the camera's full model: floor ->
//!   normalised homography, plumb_bob, K), or not at all behind the
//!   camera or beyond its lens domain;
//! - feathering: camera `c`'s weight is its
//!   [`MosaicCamera::border_distance_px`], the distance in raw pixels to
//!   the nearest image border (outer pixel edges); a camera with weight
//!   not > 0 does not contribute; weights are normalised by their sum;
//! - sampling: bilinear with clamp to the edge samples, luma at full
//!   resolution, chroma at half resolution with chroma sample (i, j)
//!   centred on luma (2i + 0.5, 2j + 0.5) (markers.md pixel centres);
//! - colour: the weighted mean of Y, Cb, Cr, converted with BT.601 limited
//!   range to 8-bit RGB ([`crate::video::yuv::ycbcr_to_rgb`]), rounded half up;
//! - output: RGBA8, rows top to bottom, A = 255 where at least one camera
//!   sees the pixel; a pixel no camera sees is [`BACKGROUND_RGBA`]
//!   (black, alpha 0);
//! - GPU equals CPU within one level per channel (the GPU computes in
//!   f32, the CPU in f64); coverage may differ only within about 1e-3 raw
//!   pixels of an image border.
//!
//! RGBA rather than YUV: the mosaic is for people (a picture, a map
//! overlay), and every consumer of such a picture wants RGB.
//!
//! ```no_run
//! use nadir_pipeline::mosaic::{MosaicImage, MosaicKernel};
//! # fn demo(device: &wgpu::Device, queue: &wgpu::Queue,
//! #         cameras: &[nadir_stitching::MosaicCamera],
//! #         frames: &[nadir_pipeline::frame::YuvFrame<'_>]) -> Result<(), Box<dyn std::error::Error>> {
//! use nadir_stitching::MosaicLayout;
//! let layout = MosaicLayout::around_cameras(cameras, 0.01, 0.10)?;
//! let mut kernel = MosaicKernel::new(device, &layout, cameras)?;
//! let mut mosaic = MosaicImage::default();
//! kernel.render(device, queue, frames, &mut mosaic)?; // once per frame set
//! mosaic.write_ppm(std::path::Path::new("/tmp/mosaic.ppm"))?;
//! # Ok(()) }
//! ```

pub mod cpu;
mod error;
#[cfg(feature = "gpu")]
pub mod gpu;
mod image;
// Part of it (plane packing, the uniforms) serves only the GPU kernel.
#[cfg(feature = "video")]
pub mod draw;
#[cfg_attr(not(feature = "gpu"), allow(dead_code))]
mod params;
pub mod table;
#[cfg(test)]
mod testkit;
#[cfg(feature = "video")]
pub mod view;

pub use cpu::render_mosaic_cpu;
#[cfg(feature = "gpu")]
pub use gpu::MosaicKernel;
pub use image::MosaicImage;
pub use nadir_stitching::{MosaicCamera, MosaicLayout};
pub use table::{CameraGains, GainEstimate, WarpTable};

pub(crate) use error::check_frames;

/// The colour of a mosaic pixel that no camera sees: black, alpha 0.
pub const BACKGROUND_RGBA: [u8; 4] = [0, 0, 0, 0];
