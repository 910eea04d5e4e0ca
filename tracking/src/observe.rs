//! Pixel to floor: a blob's centroid and shape carried onto the plane of a
//! marker, and the precision model that weighs observations.
//!
//! The centroid (raw, distorted pixels) is undistorted and its ray is
//! intersected with the plane z = h of the marker
//! ([`Camera::pixel_to_plane`]). The shape goes through the local Jacobian
//! of that mapping (finite differences of one pixel), so areas and second
//! moments are compared in metres whatever the perspective or distortion.
//!
//! Precision: the expected error of a centroid is `centroid_sigma_px`
//! pixels, scaled by the metres per pixel at that point (larger farther
//! from the camera) and by `1 + edge_sigma_gain * r^2`, r being the
//! distance from the principal point over the half diagonal (lens and
//! calibration errors grow towards the image edges).

use nadir_stitching::{FloorPoint, PixelPoint};

use crate::CeilingCamera;
use nalgebra::{Matrix2, Vector2};

use crate::blob::Blob;

/// A blob seen on the plane of a marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FloorBlob {
    /// Centroid on the plane, world metres.
    pub centre: FloorPoint,
    /// Second central moments on the plane, m^2.
    pub covariance_m2: Matrix2<f64>,
    /// Area on the plane, m^2.
    pub area_m2: f64,
    /// Expected standard error of `centre`, metres (module doc).
    pub sigma_m: f64,
}

impl FloorBlob {
    /// sqrt(largest / smallest eigenvalue) of the covariance: 1 for a
    /// square or disc, large for a tape lane.
    pub fn aspect(&self) -> f64 {
        let (small, large) = eigenvalues(&self.covariance_m2);
        if small <= 0.0 {
            return f64::INFINITY;
        }
        (large / small).sqrt()
    }

    /// area / (12 sqrt(det covariance)): 1 for a square, pi/3 for a disc,
    /// well below 1 for rings, L shapes and scattered clutter.
    pub fn squareness(&self) -> f64 {
        let det = self.covariance_m2.determinant();
        if det <= 0.0 {
            return 0.0;
        }
        self.area_m2 / (12.0 * det.sqrt())
    }
}

/// Eigenvalues (smaller, larger) of a symmetric 2x2 matrix.
pub(crate) fn eigenvalues(m: &Matrix2<f64>) -> (f64, f64) {
    let mean = 0.5 * (m[(0, 0)] + m[(1, 1)]);
    let half_diff = 0.5 * (m[(0, 0)] - m[(1, 1)]);
    let radius = (half_diff * half_diff + m[(0, 1)] * m[(1, 0)]).max(0.0).sqrt();
    (mean - radius, mean + radius)
}

/// The precision model's two settings (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Precision {
    pub centroid_sigma_px: f64,
    pub edge_sigma_gain: f64,
}

impl Precision {
    /// Expected error, metres, of a centroid at `pixel` where one pixel
    /// spans `metres_per_px`.
    pub fn sigma_m(&self, camera: &CeilingCamera, pixel: PixelPoint, metres_per_px: f64) -> f64 {
        // Without a known size (never, once a table was seen) no edge term.
        let r = match (camera.image_size(), camera.principal_point()) {
            (Some((width, height)), Some(centre)) => {
                let half_diagonal = 0.5 * f64::hypot(f64::from(width), f64::from(height));
                (pixel.0 - centre).norm() / half_diagonal
            }
            _ => 0.0,
        };
        self.centroid_sigma_px * metres_per_px * (1.0 + self.edge_sigma_gain * r * r)
    }
}

/// Carries a blob onto the plane z = `height_m`; `None` where the camera
/// cannot see that plane at the blob.
pub(crate) fn floor_blob(
    blob: &Blob,
    cell_size_px: u32,
    camera: &CeilingCamera,
    height_m: f64,
    precision: &Precision,
) -> Option<FloorBlob> {
    let pixel = blob.centroid_px(cell_size_px);
    let centre = camera.pixel_to_plane(pixel, height_m)?;
    let du = camera.pixel_to_plane(PixelPoint(pixel.0 + Vector2::new(1.0, 0.0)), height_m)?;
    let dv = camera.pixel_to_plane(PixelPoint(pixel.0 + Vector2::new(0.0, 1.0)), height_m)?;
    let jacobian = Matrix2::from_columns(&[du.0 - centre.0, dv.0 - centre.0]);
    let metres_per_px2 = jacobian.determinant().abs();
    let covariance_m2 = jacobian * blob.covariance_px2(cell_size_px) * jacobian.transpose();
    Some(FloorBlob {
        centre,
        covariance_m2,
        area_m2: blob.area_px2(cell_size_px) * metres_per_px2,
        sigma_m: precision.sigma_m(camera, pixel, metres_per_px2.sqrt()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{paint_marker, test_intrinsics, CellCanvas};
    use nadir_stitching::rig::{Colour, Marker};
    use nadir_stitching::{Camera, CameraPose, Intrinsics, PlumbBob, WorldPoint};

    fn camera(distortion: PlumbBob) -> Camera {
        Camera {
            intrinsics: Intrinsics { cx: 321.0, cy: 238.0, ..test_intrinsics(distortion) },
            pose: CameraPose::looking_down_tilted(WorldPoint::new(1.0, 1.0, 2.8), 0.7, 0.05, -0.03),
        }
    }

    #[test]
    fn a_tag_keeps_its_metric_size_and_shape_on_its_plane() {
        let distortion = PlumbBob { k1: -0.2, k2: 0.05, p1: 0.001, p2: 0.0, k3: 0.0 };
        for (x, y) in [(1.0, 1.0), (2.5, 2.0), (-0.3, 0.2)] {
            let camera = camera(distortion);
            let marker = Marker::Strip {
                code: vec![Colour::Red, Colour::Green],
                side_m: 0.08,
                pitch_m: 0.16,
                height_m: 0.25,
            };
            let mut canvas = CellCanvas::for_camera(&camera, 2);
            paint_marker(&mut canvas, &camera, &marker, FloorPoint::new(x, y), 1.0);
            let table = canvas.blob_table(0);
            assert_eq!(table.blobs.len(), 2, "at ({x}, {y})");
            let precision = Precision { centroid_sigma_px: 0.5, edge_sigma_gain: 1.0 };
            let red = table.blobs.iter().find(|b| b.class == Colour::Red).unwrap();
            let seen = floor_blob(red, 2, &camera.clone().into(), 0.25, &precision).unwrap();
            let truth = FloorPoint::new(x + 0.08 * 1f64.cos(), y + 0.08 * 1f64.sin());
            assert!(seen.centre.distance_m(truth) < 0.004, "{:?} vs {truth:?}", seen.centre);
            assert!((seen.area_m2 / 0.0064 - 1.0).abs() < 0.2, "area {}", seen.area_m2);
            assert!(seen.aspect() < 1.2 && (seen.squareness() - 1.0).abs() < 0.15);
            // Sub-millimetre to a few millimetres at 2.6 m with f = 420 px.
            assert!(seen.sigma_m > 0.001 && seen.sigma_m < 0.01, "{}", seen.sigma_m);
        }
    }

    #[test]
    fn precision_is_worse_towards_the_edges() {
        let camera = CeilingCamera::from(camera(PlumbBob::NONE));
        let precision = Precision { centroid_sigma_px: 0.5, edge_sigma_gain: 1.0 };
        let centre = precision.sigma_m(&camera, PixelPoint::new(321.0, 238.0), 0.006);
        let corner = precision.sigma_m(&camera, PixelPoint::new(0.0, 0.0), 0.006);
        assert!((centre - 0.003).abs() < 1e-12);
        assert!(corner > 1.9 * centre);
    }
}
