//! Why a mosaic cannot be built or rendered.

use std::path::PathBuf;

use nadir_stitching::MosaicCamera;

use crate::frame::{FrameError, YuvFrame};

/// Errors of the mosaic kernels; each names the camera or resource at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MosaicError {
    /// A mosaic needs at least one camera.
    #[error("mosaic: no cameras")]
    NoCameras,
    /// yuv420p needs even image sides.
    #[error("camera {camera:?}: image size {width}x{height} is not even (yuv420p)")]
    OddCameraSize {
        /// The camera.
        camera: String,
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
    },
    /// One frame per camera, in the cameras' order.
    #[error("mosaic: {got} frames for {expected} cameras")]
    FrameCount {
        /// Cameras of the mosaic.
        expected: usize,
        /// Frames given.
        got: usize,
    },
    /// A frame whose size is not its camera's.
    #[error(
        "camera {camera:?}: frame is {got_width}x{got_height}, calibration says {width}x{height}"
    )]
    FrameSize {
        /// The camera.
        camera: String,
        /// Calibrated width.
        width: u32,
        /// Calibrated height.
        height: u32,
        /// Frame width.
        got_width: u32,
        /// Frame height.
        got_height: u32,
    },
    /// A frame whose planes do not fit its size.
    #[error("camera {camera:?}: {source}")]
    Frame {
        /// The camera.
        camera: String,
        /// What is wrong with the planes.
        source: FrameError,
    },
    /// New cameras for a kernel built for other image sizes.
    #[error("camera {index}: {reason}")]
    CameraMismatch {
        /// Index in the kernel's camera list.
        index: usize,
        /// What differs.
        reason: String,
    },
    /// A buffer or dispatch beyond the device's limits.
    #[error("mosaic: {what} needs {need}, the device allows {limit}")]
    TooLarge {
        /// The resource, e.g. `frame buffer bytes`.
        what: &'static str,
        /// Required amount.
        need: u64,
        /// The device limit.
        limit: u64,
    },
    /// The GPU result could not be read back.
    #[error("mosaic: reading the result back failed: {reason}")]
    Readback {
        /// The driver's reason.
        reason: String,
    },
    /// The picture could not be written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
}

/// Checks one valid frame per camera, each of its camera's size.
pub(crate) fn check_frames(
    cameras: &[MosaicCamera],
    frames: &[YuvFrame<'_>],
) -> Result<(), MosaicError> {
    if cameras.is_empty() {
        return Err(MosaicError::NoCameras);
    }
    if frames.len() != cameras.len() {
        return Err(MosaicError::FrameCount { expected: cameras.len(), got: frames.len() });
    }
    for (cam, frame) in cameras.iter().zip(frames) {
        let camera = || cam.camera_name().to_string();
        if (frame.width, frame.height) != (cam.width_px(), cam.height_px()) {
            return Err(MosaicError::FrameSize {
                camera: camera(),
                width: cam.width_px(),
                height: cam.height_px(),
                got_width: frame.width,
                got_height: frame.height,
            });
        }
        frame.validate().map_err(|source| MosaicError::Frame { camera: camera(), source })?;
    }
    Ok(())
}
