//! Geometry of nadir: how each overhead camera sees the floor.
//!
//! - [`camera`]: pinhole camera model with a lens model of [`lens`]
//!   (`plumb_bob`, `rational_polynomial`, `equidistant`), ROS camera_info
//!   in and out, pixel <-> world on any horizontal plane z = h.
//! - [`rig`]: the rig file (rig.md), read and validated.
//!
//! No GPU, no video: this crate is plain CPU geometry on nalgebra.
#![deny(missing_docs)]

pub mod cache;
pub mod calibration;
pub mod camera;
mod error;
pub mod footprint;
pub mod homography;
pub mod lens;
pub mod mosaic;
pub mod points;
pub mod rig;

pub use cache::{load_or_fit, CalibrationCache, RigCalibration};
pub use calibration::{
    calibrate_camera, CameraCalibration, CameraGeometry, FitOptions, IntrinsicsRefinement, PoseFit,
    Residuals, Verdict,
};
pub use camera::{Camera, CameraPose, Intrinsics};
pub use error::Error;
pub use footprint::{Footprint, Overlap};
pub use homography::{FloorHomography, Homography};
pub use lens::{Distortion, Equidistant, LensModel, PlumbBob, RationalPolynomial};
pub use mosaic::{MosaicCamera, MosaicLayout, MosaicPixel};
pub use points::{FloorPoint, NormalizedPoint, PixelPoint, UndistortedPixel, WorldPoint};
pub use rig::{Rig, RigFile};
