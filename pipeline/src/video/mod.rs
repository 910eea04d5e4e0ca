//! Video out: RGB <-> BT.601 limited-range YUV 4:2:0 ([`yuv`]) and an H.264
//! MP4 writer through FFmpeg's libx264 ([`H264Writer`]).

#[cfg(feature = "video")]
pub(crate) mod encode;
pub mod yuv;

#[cfg(feature = "video")]
pub use encode::{H264Settings, H264Writer};
pub use yuv::{RgbImage, Yuv420Image};
