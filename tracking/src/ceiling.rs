//! How a ceiling camera's pixels meet the planes its markers ride on.

use nadir_stitching::camera::metres_per_pixel;
use nadir_stitching::{Camera, FloorHomography, FloorPoint, PixelPoint};
use nalgebra::Point2;

/// A fixed ceiling camera's map between raw pixels and horizontal planes.
#[derive(Debug, Clone, PartialEq)]
pub enum CeilingCamera {
    /// Calibrated with camera_info: pose and intrinsics, so a pixel maps to
    /// any plane z = h (markers ride at their height, corrected for
    /// parallax).
    Posed(Camera),
    /// Without camera_info (rig.md): distortion-free, and the floor mapping
    /// is the plain homography of the floor points, the same for every
    /// plane. A marker riding at height h is placed where its ray meets the
    /// floor, off by about h / (camera height) of its distance from the
    /// point under the camera.
    Homography {
        /// The fitted floor homography (no intrinsics).
        homography: FloorHomography,
        /// The image size, width and height in pixels; learnt from the
        /// first blob table when the rig cannot say (no camera_info).
        image_size: Option<(u32, u32)>,
    },
}

impl From<Camera> for CeilingCamera {
    fn from(camera: Camera) -> Self {
        Self::Posed(camera)
    }
}

impl CeilingCamera {
    /// A raw pixel onto the plane z = `height_m` (the floor, whatever the
    /// height, for a homography-only camera); `None` where it sees no plane.
    pub fn pixel_to_plane(&self, pixel: PixelPoint, height_m: f64) -> Option<FloorPoint> {
        match self {
            Self::Posed(camera) => camera.pixel_to_plane(pixel, height_m),
            Self::Homography { homography, .. } => homography.pixel_to_floor(pixel),
        }
    }

    /// A point of the plane z = `height_m` to its raw pixel.
    pub fn plane_to_pixel(&self, point: FloorPoint, height_m: f64) -> Option<PixelPoint> {
        match self {
            Self::Posed(camera) => camera.plane_to_pixel(point, height_m),
            Self::Homography { homography, .. } => homography.floor_to_pixel(point),
        }
    }

    /// Metres per pixel at `pixel` on the plane z = `height_m`.
    pub fn metres_per_pixel_at(&self, pixel: PixelPoint, height_m: f64) -> Option<f64> {
        metres_per_pixel(pixel, |p| self.pixel_to_plane(p, height_m))
    }

    /// Width and height in pixels, when known.
    pub fn image_size(&self) -> Option<(u32, u32)> {
        match self {
            Self::Posed(camera) => Some((camera.intrinsics.width, camera.intrinsics.height)),
            Self::Homography { image_size, .. } => *image_size,
        }
    }

    /// The principal point (the image centre without camera_info), pixels.
    pub fn principal_point(&self) -> Option<Point2<f64>> {
        match self {
            Self::Posed(camera) => Some(Point2::new(camera.intrinsics.cx, camera.intrinsics.cy)),
            Self::Homography { image_size, .. } => image_size.map(|(width, height)| {
                Point2::new((f64::from(width) - 1.0) / 2.0, (f64::from(height) - 1.0) / 2.0)
            }),
        }
    }
}
