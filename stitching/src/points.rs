//! Points that carry their frame and unit in their type.
//!
//! Every coordinate in nadir lives in exactly one of these frames, so a
//! function's signature says what it maps from and to:
//!
//! | type | frame | unit |
//! |---|---|---|
//! | [`PixelPoint`] | raw (distorted) image, u right, v down, top-left pixel centre at (0, 0) | pixels |
//! | [`UndistortedPixel`] | the same camera with its lens distortion removed (same K) | pixels |
//! | [`NormalizedPoint`] | undistorted image plane at z = 1 of the camera frame | none |
//! | [`FloorPoint`] | world x, y on a horizontal plane (the floor or z = h) | metres |
//! | [`WorldPoint`] | world x, y, z, z up, floor at z = 0 | metres |

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

/// A point in a camera's raw, distorted image: pixels, u right, v down,
/// the centre of the top-left pixel at (0, 0) (OpenCV).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PixelPoint(pub Point2<f64>);

/// A point in a camera's image after lens distortion is removed, in pixels
/// of the same camera matrix K.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UndistortedPixel(pub Point2<f64>);

/// A point on the undistorted image plane z = 1 of the camera frame
/// (x right, y down, z along the optical axis): `K^-1 * undistorted pixel`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NormalizedPoint(pub Point2<f64>);

/// A point on a horizontal world plane (the floor, or z = h), metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorPoint(pub Point2<f64>);

/// A point in the world frame: metres, right-handed, z up, floor at z = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorldPoint(pub Point3<f64>);

impl PixelPoint {
    /// A raw pixel at (u, v).
    pub fn new(u: f64, v: f64) -> Self {
        Self(Point2::new(u, v))
    }
}

impl UndistortedPixel {
    /// An undistorted pixel at (u, v).
    pub fn new(u: f64, v: f64) -> Self {
        Self(Point2::new(u, v))
    }
}

impl NormalizedPoint {
    /// A normalised image point at (x, y).
    pub fn new(x: f64, y: f64) -> Self {
        Self(Point2::new(x, y))
    }
}

impl FloorPoint {
    /// A floor point at (x, y) metres.
    pub fn new(x_m: f64, y_m: f64) -> Self {
        Self(Point2::new(x_m, y_m))
    }

    /// This point lifted to the world plane z = `height_m`.
    pub fn at_height(self, height_m: f64) -> WorldPoint {
        WorldPoint(Point3::new(self.0.x, self.0.y, height_m))
    }

    /// Euclidean distance to another floor point, metres.
    pub fn distance_m(self, other: FloorPoint) -> f64 {
        (self.0 - other.0).norm()
    }
}

impl WorldPoint {
    /// A world point at (x, y, z) metres.
    pub fn new(x_m: f64, y_m: f64, z_m: f64) -> Self {
        Self(Point3::new(x_m, y_m, z_m))
    }

    /// The x, y of this point, dropping z.
    pub fn floor(self) -> FloorPoint {
        FloorPoint(Point2::new(self.0.x, self.0.y))
    }
}
