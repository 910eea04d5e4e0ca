//! Checks of a mosaic's frames against its cameras.

use nadir_stitching::MosaicCamera;

use crate::error::Error;
use crate::frame::YuvFrame;

/// Checks one valid frame per camera, each of its camera's size.
pub(crate) fn check_frames(cameras: &[MosaicCamera], frames: &[YuvFrame<'_>]) -> Result<(), Error> {
    if cameras.is_empty() {
        return Err(Error::Mosaic { reason: "no cameras".into() });
    }
    if frames.len() != cameras.len() {
        return Err(Error::Mosaic {
            reason: format!("{} frames for {} cameras", frames.len(), cameras.len()),
        });
    }
    for (cam, frame) in cameras.iter().zip(frames) {
        let camera = || cam.camera_name().to_string();
        if (frame.width, frame.height) != (cam.width_px(), cam.height_px()) {
            return Err(Error::ImageSize {
                camera: camera(),
                got: (frame.width, frame.height),
                expected: (cam.width_px(), cam.height_px()),
            });
        }
        frame
            .validate()
            .map_err(|fault| Error::Frame { camera: format!("{:?}", camera()), fault })?;
    }
    Ok(())
}
