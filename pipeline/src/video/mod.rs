//! Video out: RGB <-> BT.601 limited-range YUV 4:2:0 ([`yuv`]) and an H.264
//! MP4 writer through FFmpeg's libx264 ([`H264Writer`]).

use std::path::PathBuf;

pub(crate) mod encode;
pub mod yuv;

pub use encode::{H264Settings, H264Writer};
pub use yuv::{RgbImage, Yuv420Image};

/// Errors of writing video. Each names the file at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VideoError {
    /// FFmpeg has no encoder of this name (FFmpeg built without libx264).
    #[error("FFmpeg has no {name} encoder")]
    NoEncoder {
        /// The encoder looked for.
        name: String,
    },
    /// 4:2:0 video needs even, non-zero sides.
    #[error("{}: frame size {width}x{height}: both sides must be even and non-zero", .path.display())]
    OddSize {
        /// The video file.
        path: PathBuf,
        /// Requested width, pixels.
        width: u32,
        /// Requested height, pixels.
        height: u32,
    },
    /// Unusable encoder settings.
    #[error("{}: {reason}", .path.display())]
    Settings {
        /// The video file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A frame of another size than the writer's.
    #[error("{}: frame is {}x{}, the video is {}x{}", .path.display(), .got.0, .got.1, .expected.0, .expected.1)]
    FrameSize {
        /// The video file.
        path: PathBuf,
        /// The writer's width and height.
        expected: (u32, u32),
        /// The frame's width and height.
        got: (u32, u32),
    },
    /// The encoder refused a frame.
    #[error("{}: encoding frame {frame}: {ffmpeg_error}", .path.display())]
    Encode {
        /// The video file.
        path: PathBuf,
        /// Index of the frame.
        frame: u64,
        /// FFmpeg's reason.
        ffmpeg_error: ffmpeg_next::Error,
    },
    /// Another FFmpeg call failed.
    #[error("{}: {what}: {ffmpeg_error}", .path.display())]
    Ffmpeg {
        /// The video file.
        path: PathBuf,
        /// The step that failed.
        what: &'static str,
        /// FFmpeg's reason.
        ffmpeg_error: ffmpeg_next::Error,
    },
}
