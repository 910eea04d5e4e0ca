//! Floor homographies: the plane-to-plane map between the floor (z = 0) and
//! a camera's undistorted image, fitted once per camera from its floor
//! reference points.
//!
//! [`Homography<From, To>`] is a 3x3 projective map whose type says its
//! direction (`undist_from_floor: Homography<FloorPoint, UndistortedPixel>`).
//! [`FloorHomography`] is the fitted pair for one camera together with the
//! intrinsics that take raw pixels to undistorted ones.
//!
//! The fit ([`FloorHomography::fit`]):
//! 1. checks the points (at least 4, finite, none repeated, not collinear);
//! 2. undistorts the raw pixels with the camera's camera_info; a camera
//!    without camera_info is taken as distortion-free (rig.md), so its
//!    "undistorted" pixels are its raw pixels;
//! 3. solves the normalised DLT (Hartley: each point set centred and scaled
//!    to mean distance sqrt 2, which makes the SVD well conditioned);
//! 4. refines by Levenberg-Marquardt on the reprojection error in raw pixels
//!    (floor point -> homography -> lens distortion vs the measured pixel),
//!    the error the floor points were actually measured with.
//!
//! A degenerate set gives [`Error::DegenerateFloorPoints`] naming the camera;
//! the fit never returns NaN.

use std::marker::PhantomData;

use nalgebra::{DVector, Matrix3, Point2, Vector3, SVD};
use serde::{Deserialize, Serialize};

use crate::calibration::{lsq, Residuals};
use crate::camera::Intrinsics;
use crate::points::{FloorPoint, NormalizedPoint, PixelPoint, UndistortedPixel};
use crate::rig::FloorReference;
use crate::Error;

/// A 2-D point type a [`Homography`] can map: one frame, one unit.
pub trait PlanePoint: Copy {
    /// The coordinates.
    fn coords(self) -> Point2<f64>;
    /// A point of this frame at `coords`.
    fn from_coords(coords: Point2<f64>) -> Self;
}

macro_rules! plane_point {
    ($($t:ty),*) => {$(
        impl PlanePoint for $t {
            fn coords(self) -> Point2<f64> {
                self.0
            }
            fn from_coords(coords: Point2<f64>) -> Self {
                Self(coords)
            }
        }
    )*};
}
plane_point!(FloorPoint, PixelPoint, UndistortedPixel, NormalizedPoint);

/// A projective map of the plane from frame `From` to frame `To`:
/// `to ~ matrix * (from.x, from.y, 1)`.
///
/// Serialised as its three rows, `[[h11, h12, h13], [h21, ...], [...]]`.
pub struct Homography<From, To> {
    matrix: Matrix3<f64>,
    frames: PhantomData<fn(From) -> To>,
}

impl<From: PlanePoint, To: PlanePoint> Homography<From, To> {
    /// The map with this matrix (any non-zero scale).
    pub fn from_matrix(matrix: Matrix3<f64>) -> Self {
        Self { matrix, frames: PhantomData }
    }

    /// The matrix.
    pub fn matrix(&self) -> &Matrix3<f64> {
        &self.matrix
    }

    /// Maps a point; `None` on the line that this map sends to infinity
    /// (or when the result is not finite).
    pub fn apply(&self, point: From) -> Option<To> {
        let p = point.coords();
        let mapped = self.matrix * Vector3::new(p.x, p.y, 1.0);
        // Relative threshold: the matrix may have any scale.
        let scale = self.matrix.abs().max() * (1.0 + p.x.abs() + p.y.abs());
        if mapped.z.abs() <= 1e-12 * scale {
            return None;
        }
        let out = Point2::new(mapped.x / mapped.z, mapped.y / mapped.z);
        (out.x.is_finite() && out.y.is_finite()).then(|| To::from_coords(out))
    }

    /// The inverse map, or `None` when the matrix is singular.
    pub fn inverse(&self) -> Option<Homography<To, From>> {
        let scale = self.matrix.abs().max();
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        let inverse = (self.matrix / scale).try_inverse()?;
        inverse.iter().all(|v| v.is_finite()).then(|| Homography::from_matrix(inverse))
    }

    fn rows(&self) -> [[f64; 3]; 3] {
        let m = &self.matrix;
        [0, 1, 2].map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]])
    }
}

// Manual impls: derives would demand `From: Clone` etc. of the frame tags.
impl<From, To> Clone for Homography<From, To> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<From, To> Copy for Homography<From, To> {}
impl<From, To> PartialEq for Homography<From, To> {
    fn eq(&self, other: &Self) -> bool {
        self.matrix == other.matrix
    }
}
impl<From, To> std::fmt::Debug for Homography<From, To> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Homography({:?})", self.matrix)
    }
}

impl<From: PlanePoint, To: PlanePoint> Serialize for Homography<From, To> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.rows().serialize(serializer)
    }
}

impl<'de, From: PlanePoint, To: PlanePoint> Deserialize<'de> for Homography<From, To> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let rows = <[[f64; 3]; 3]>::deserialize(deserializer)?;
        let matrix = Matrix3::from_fn(|r, c| rows[r][c]);
        if matrix.iter().any(|v| !v.is_finite()) {
            return Err(serde::de::Error::custom("homography has a non-finite entry"));
        }
        Ok(Self::from_matrix(matrix))
    }
}

/// One camera's fitted floor homography, both directions, with the
/// intrinsics that relate its raw and undistorted pixels.
///
/// Without camera_info (`intrinsics() == None`) the camera is taken as
/// distortion-free: undistorted pixels are raw pixels, and this homography
/// is all there is of the camera (it maps the floor z = 0 only; no height
/// correction is possible, see [`crate::calibration::CameraGeometry`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "FloorHomographyRecord", into = "FloorHomographyRecord")]
pub struct FloorHomography {
    undist_from_floor: Homography<FloorPoint, UndistortedPixel>,
    floor_from_undist: Homography<UndistortedPixel, FloorPoint>,
    intrinsics: Option<Intrinsics>,
}

/// The serialised form: the forward map and the intrinsics; the inverse is
/// recomputed on reading so the two can never disagree.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FloorHomographyRecord {
    undist_from_floor: Homography<FloorPoint, UndistortedPixel>,
    intrinsics: Option<Intrinsics>,
}

impl TryFrom<FloorHomographyRecord> for FloorHomography {
    type Error = String;
    fn try_from(record: FloorHomographyRecord) -> Result<Self, String> {
        FloorHomography::new(record.undist_from_floor, record.intrinsics)
            .ok_or_else(|| "undist_from_floor is singular".to_string())
    }
}

impl From<FloorHomography> for FloorHomographyRecord {
    fn from(h: FloorHomography) -> Self {
        Self { undist_from_floor: h.undist_from_floor, intrinsics: h.intrinsics }
    }
}

impl FloorHomography {
    /// From the floor-to-image map; `None` when it is singular.
    pub fn new(
        undist_from_floor: Homography<FloorPoint, UndistortedPixel>,
        intrinsics: Option<Intrinsics>,
    ) -> Option<Self> {
        let floor_from_undist = undist_from_floor.inverse()?;
        Some(Self { undist_from_floor, floor_from_undist, intrinsics })
    }

    /// Fits the homography of camera `camera` (named in errors) to its floor
    /// points; `intrinsics` from its camera_info, if any. See the module doc.
    pub fn fit(
        camera: &str,
        intrinsics: Option<&Intrinsics>,
        points: &[FloorReference],
    ) -> Result<Self, Error> {
        let degenerate =
            |reason: String| Error::DegenerateFloorPoints { camera: camera.to_string(), reason };
        check_points(points).map_err(degenerate)?;

        let floor: Vec<Point2<f64>> = points.iter().map(|p| p.world.0).collect();
        let mut undistorted = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            let u = undistort(intrinsics, p.pixel).0;
            if !(u.x.is_finite() && u.y.is_finite()) {
                return Err(degenerate(format!("floor point {i}: pixel cannot be undistorted")));
            }
            undistorted.push(u);
        }

        let t_floor = hartley(&floor);
        let t_undist = hartley(&undistorted);
        let dlt = normalized_dlt(&floor, &undistorted, &t_floor, &t_undist).map_err(degenerate)?;
        let t_undist_inv = t_undist.try_inverse().ok_or_else(|| {
            degenerate("undistorted pixels have no spread (normalisation is singular)".into())
        })?;

        // Refine the normalised matrix on the 8-sphere's tangent plane: the
        // other right singular vectors of the DLT system are an orthonormal
        // basis of the directions orthogonal to the solution.
        let denormalize = |h_norm: &Matrix3<f64>| t_undist_inv * h_norm * t_floor;
        let on_tangent_plane = |x: &DVector<f64>| {
            let mut h_norm = dlt.solution;
            for (k, direction) in dlt.tangent.iter().enumerate() {
                h_norm += direction * x[k];
            }
            denormalize(&h_norm)
        };
        let residuals_of = |x: &DVector<f64>| {
            let h = Homography::<FloorPoint, UndistortedPixel>::from_matrix(on_tangent_plane(x));
            raw_pixel_residuals(&h, intrinsics, points)
        };
        let minimum = lsq::minimize(DVector::zeros(8), residuals_of);
        let mut matrix = on_tangent_plane(&minimum.x);
        let norm = matrix.norm();
        // Scale to unit norm with the floor points in front (w > 0): a
        // canonical form for the cache file and the pose decomposition.
        let centroid =
            floor.iter().fold(Vector3::zeros(), |acc, p| acc + Vector3::new(p.x, p.y, 1.0));
        let sign = if (matrix * centroid).z < 0.0 { -1.0 } else { 1.0 };
        matrix *= sign / norm;
        if matrix.iter().any(|v| !v.is_finite()) {
            return Err(degenerate("the fitted homography is not finite".into()));
        }
        Self::new(Homography::from_matrix(matrix), intrinsics.cloned())
            .ok_or_else(|| degenerate("the fitted homography is singular".into()))
    }

    /// Floor to undistorted image.
    pub fn undist_from_floor(&self) -> &Homography<FloorPoint, UndistortedPixel> {
        &self.undist_from_floor
    }

    /// Undistorted image to floor.
    pub fn floor_from_undist(&self) -> &Homography<UndistortedPixel, FloorPoint> {
        &self.floor_from_undist
    }

    /// The camera_info intrinsics the fit undistorted with, if any.
    pub fn intrinsics(&self) -> Option<&Intrinsics> {
        self.intrinsics.as_ref()
    }

    /// A floor point to the undistorted pixel where it is seen.
    pub fn floor_to_undistorted(&self, point: FloorPoint) -> Option<UndistortedPixel> {
        self.undist_from_floor.apply(point)
    }

    /// An undistorted pixel to the floor point it sees.
    pub fn undistorted_to_floor(&self, pixel: UndistortedPixel) -> Option<FloorPoint> {
        self.floor_from_undist.apply(pixel)
    }

    /// A raw pixel to the floor point (z = 0) it sees.
    pub fn pixel_to_floor(&self, pixel: PixelPoint) -> Option<FloorPoint> {
        self.undistorted_to_floor(undistort(self.intrinsics.as_ref(), pixel))
    }

    /// A floor point (z = 0) to the raw pixel where it is seen.
    pub fn floor_to_pixel(&self, point: FloorPoint) -> Option<PixelPoint> {
        Some(distort(self.intrinsics.as_ref(), self.floor_to_undistorted(point)?))
    }

    /// Reprojection (raw px) and floor (cm) residuals over `points`.
    pub fn residuals(&self, points: &[FloorReference]) -> Residuals {
        Residuals::measure(points, |w| self.floor_to_pixel(w), |p| self.pixel_to_floor(p))
    }
}

/// A raw pixel undistorted with camera_info's model; as is without one
/// (the camera is then distortion-free, rig.md).
fn undistort(intrinsics: Option<&Intrinsics>, pixel: PixelPoint) -> UndistortedPixel {
    intrinsics.map_or(UndistortedPixel(pixel.0), |k| k.undistort_pixel(pixel))
}

/// The inverse of [`undistort`].
fn distort(intrinsics: Option<&Intrinsics>, pixel: UndistortedPixel) -> PixelPoint {
    intrinsics.map_or(PixelPoint(pixel.0), |k| k.distort_pixel(pixel))
}

/// Raw-pixel reprojection residuals (u, v interleaved) of a floor-to-image
/// homography, with [`lsq::PENALTY_RESIDUAL`] where a point maps to
/// infinity or behind the camera's horizon.
fn raw_pixel_residuals(
    h: &Homography<FloorPoint, UndistortedPixel>,
    intrinsics: Option<&Intrinsics>,
    points: &[FloorReference],
) -> DVector<f64> {
    let mut r = DVector::zeros(2 * points.len());
    for (i, p) in points.iter().enumerate() {
        let w = (h.matrix() * Vector3::new(p.world.0.x, p.world.0.y, 1.0)).z;
        let predicted = h.apply(p.world).filter(|_| w > 0.0).map(|u| distort(intrinsics, u).0);
        match predicted {
            Some(q) => {
                r[2 * i] = q.x - p.pixel.0.x;
                r[2 * i + 1] = q.y - p.pixel.0.y;
            }
            None => {
                r[2 * i] = lsq::PENALTY_RESIDUAL;
                r[2 * i + 1] = lsq::PENALTY_RESIDUAL;
            }
        }
    }
    r
}

/// Minimum separation below which two points count as repeated: world
/// metres and raw pixels.
const REPEATED_WORLD_M: f64 = 1e-6;
const REPEATED_PIXEL_PX: f64 = 1e-6;
/// Smallest / largest eigenvalue of a normalised point set's covariance
/// below which it counts as collinear.
const COLLINEAR_RATIO: f64 = 1e-8;
/// Second-smallest / largest singular value of the normalised DLT system
/// below which the homography is not determined (for example four points
/// with three on a line).
const DLT_RANK_RATIO: f64 = 1e-7;

fn check_points(points: &[FloorReference]) -> Result<(), String> {
    if points.len() < 4 {
        return Err(format!("{} floor points, need at least 4", points.len()));
    }
    for (i, p) in points.iter().enumerate() {
        let coords = [p.world.0.x, p.world.0.y, p.pixel.0.x, p.pixel.0.y];
        if coords.iter().any(|v| !v.is_finite()) {
            return Err(format!("floor point {i} has a non-finite coordinate {coords:?}"));
        }
    }
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            if points[i].world.distance_m(points[j].world) < REPEATED_WORLD_M {
                return Err(format!("floor points {i} and {j} have the same world position"));
            }
            if (points[i].pixel.0 - points[j].pixel.0).norm() < REPEATED_PIXEL_PX {
                return Err(format!("floor points {i} and {j} have the same pixel"));
            }
        }
    }
    let world: Vec<Point2<f64>> = points.iter().map(|p| p.world.0).collect();
    let pixels: Vec<Point2<f64>> = points.iter().map(|p| p.pixel.0).collect();
    if collinear(&world) {
        return Err("all world positions lie on one line".into());
    }
    if collinear(&pixels) {
        return Err("all pixels lie on one line".into());
    }
    Ok(())
}

fn collinear(points: &[Point2<f64>]) -> bool {
    let t = hartley(points);
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let q = t * Vector3::new(p.x, p.y, 1.0);
        sxx += q.x * q.x;
        sxy += q.x * q.y;
        syy += q.y * q.y;
    }
    // Eigenvalues of the 2x2 scatter matrix, in closed form.
    let mean = 0.5 * (sxx + syy);
    let spread = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    let (small, large) = (mean - spread, mean + spread);
    large.is_nan() || large <= 0.0 || small <= COLLINEAR_RATIO * large
}

/// Hartley's normalising similarity: centroid to the origin, mean distance
/// to sqrt 2. Identity scale when the points coincide (caught elsewhere).
fn hartley(points: &[Point2<f64>]) -> Matrix3<f64> {
    let n = points.len().max(1) as f64;
    let centroid =
        points.iter().fold(Vector3::zeros(), |acc, p| acc + Vector3::new(p.x, p.y, 0.0)) / n;
    let mean_distance = points
        .iter()
        .map(|p| ((p.x - centroid.x).powi(2) + (p.y - centroid.y).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    let s = if mean_distance > 0.0 { std::f64::consts::SQRT_2 / mean_distance } else { 1.0 };
    Matrix3::new(s, 0.0, -s * centroid.x, 0.0, s, -s * centroid.y, 0.0, 0.0, 1.0)
}

struct Dlt {
    /// The normalised homography, unit Frobenius norm.
    solution: Matrix3<f64>,
    /// The eight unit directions orthogonal to it.
    tangent: Vec<Matrix3<f64>>,
}

fn normalized_dlt(
    floor: &[Point2<f64>],
    undistorted: &[Point2<f64>],
    t_floor: &Matrix3<f64>,
    t_undist: &Matrix3<f64>,
) -> Result<Dlt, String> {
    // At least nine rows so that the SVD returns all nine right vectors;
    // zero rows change nothing.
    let rows = (2 * floor.len()).max(9);
    let mut a = nalgebra::DMatrix::zeros(rows, 9);
    for (i, (f, u)) in floor.iter().zip(undistorted).enumerate() {
        let x = t_floor * Vector3::new(f.x, f.y, 1.0);
        let y = t_undist * Vector3::new(u.x, u.y, 1.0);
        let (x, y) = (x / x.z, y / y.z);
        let r = 2 * i;
        a.row_mut(r).copy_from_slice(&[-x.x, -x.y, -1.0, 0.0, 0.0, 0.0, y.x * x.x, y.x * x.y, y.x]);
        a.row_mut(r + 1).copy_from_slice(&[
            0.0,
            0.0,
            0.0,
            -x.x,
            -x.y,
            -1.0,
            y.y * x.x,
            y.y * x.y,
            y.y,
        ]);
    }
    let svd = SVD::try_new(a, false, true, 1e-15, 1000)
        .ok_or_else(|| "the DLT system did not converge".to_string())?;
    let v_t = svd.v_t.ok_or_else(|| "the DLT system gave no right singular vectors".to_string())?;
    let sigma = &svd.singular_values; // sorted descending
    if sigma[0].is_nan() || sigma[0] <= 0.0 || sigma[7] <= DLT_RANK_RATIO * sigma[0] {
        return Err(format!(
            "the points do not determine a homography (three or more on a line, or \
             nearly so): DLT singular value ratio {:.1e}",
            sigma[7] / sigma[0]
        ));
    }
    let as_matrix = |k: usize| Matrix3::from_fn(|r, c| v_t[(k, 3 * r + c)]);
    let solution = as_matrix(8);
    // A rank-deficient map squashes the floor onto a line or a point.
    let h_svd = solution.singular_values();
    if h_svd.min() <= 1e-10 * h_svd.max() {
        return Err("the fitted homography is singular".into());
    }
    // Every floor point must lie on the same side of the camera.
    let signs: Vec<f64> =
        floor.iter().map(|f| (solution * (t_floor * Vector3::new(f.x, f.y, 1.0))).z).collect();
    let positive = signs.iter().filter(|w| **w > 0.0).count();
    if positive != 0 && positive != signs.len() {
        return Err("the points are inconsistent: some map behind the camera".into());
    }
    Ok(Dlt { solution, tangent: (0..8).map(as_matrix).collect() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::testkit::{
        ceiling_camera, grid_floor_points, lens_1280x720, SplitMix64,
    };
    use crate::camera::Distortion;

    fn check_grid_error_px(h: &FloorHomography, camera: &crate::Camera) -> f64 {
        // Independent check points between the fitted ones.
        let mut worst = 0.0f64;
        for v in (40..700).step_by(70) {
            for u in (40..1260).step_by(70) {
                let pixel = PixelPoint::new(u as f64, v as f64);
                let world = camera.pixel_to_plane(pixel, 0.0).unwrap();
                let back = h.floor_to_pixel(world).unwrap();
                worst = worst.max((back.0 - pixel.0).norm());
            }
        }
        worst
    }

    #[test]
    fn recovers_a_known_camera_from_noise_free_points() {
        for k1 in [0.0, -0.06, -0.3] {
            let camera = ceiling_camera(lens_1280x720(k1), 3.0);
            let points = grid_floor_points(&camera, 3, 3, 0.08, 0.0, &mut SplitMix64::new(1));
            let h = FloorHomography::fit("cam0", Some(&camera.intrinsics), &points).unwrap();
            let residuals = h.residuals(&points);
            assert!(residuals.rms_px < 0.1, "k1 {k1}: {residuals:?}");
            assert!(residuals.rms_floor_cm < 0.01, "k1 {k1}: {residuals:?}");
            // Not just the fitted points: the whole image maps right.
            let worst = check_grid_error_px(&h, &camera);
            assert!(worst < 0.1, "k1 {k1}: worst check point {worst} px");
        }
    }

    #[test]
    fn without_camera_info_fits_the_plain_pixel_homography() {
        let intrinsics = crate::Intrinsics { distortion: Distortion::NONE, ..lens_1280x720(0.0) };
        let camera = ceiling_camera(intrinsics, 2.5);
        let points = grid_floor_points(&camera, 4, 3, 0.1, 0.0, &mut SplitMix64::new(2));
        let h = FloorHomography::fit("cam0", None, &points).unwrap();
        assert!(h.intrinsics().is_none());
        assert!(h.residuals(&points).rms_px < 1e-6);
        assert!(check_grid_error_px(&h, &camera) < 1e-6);
        // Both directions agree.
        let p = FloorPoint::new(2.0, 1.0);
        let back = h.undistorted_to_floor(h.floor_to_undistorted(p).unwrap()).unwrap();
        assert!(back.distance_m(p) < 1e-12);
    }

    #[test]
    fn degrades_gracefully_with_pixel_noise() {
        let camera = ceiling_camera(lens_1280x720(-0.06), 3.0);
        for noise_px in [0.5, 1.0, 2.0] {
            let mut rng = SplitMix64::new(7);
            let (mut rms_sum, mut worst_check) = (0.0, 0.0f64);
            let trials = 20;
            for _ in 0..trials {
                let points = grid_floor_points(&camera, 4, 3, 0.08, noise_px, &mut rng);
                let h = FloorHomography::fit("cam0", Some(&camera.intrinsics), &points).unwrap();
                rms_sum += h.residuals(&points).rms_px;
                worst_check = worst_check.max(check_grid_error_px(&h, &camera));
            }
            // Distance RMS of 2-D noise is sqrt 2 times the per-axis sigma;
            // 24 residuals less 8 parameters leave sqrt(16 / 24) of it:
            // expected 1.15 times the noise.
            let mean_rms = rms_sum / trials as f64;
            assert!(
                mean_rms > 0.95 * noise_px && mean_rms < 1.35 * noise_px,
                "noise {noise_px}: mean RMS {mean_rms}"
            );
            assert!(worst_check < 5.0 * noise_px, "noise {noise_px}: check error {worst_check} px");
        }
    }

    fn reference(world: (f64, f64), pixel: (f64, f64)) -> FloorReference {
        FloorReference {
            world: FloorPoint::new(world.0, world.1),
            pixel: PixelPoint::new(pixel.0, pixel.1),
        }
    }

    fn square() -> Vec<FloorReference> {
        vec![
            reference((0.0, 0.0), (100.0, 600.0)),
            reference((2.0, 0.0), (700.0, 600.0)),
            reference((2.0, 1.5), (700.0, 150.0)),
            reference((0.0, 1.5), (100.0, 150.0)),
            reference((1.0, 0.7), (400.0, 390.0)),
        ]
    }

    fn degenerate_reason(points: &[FloorReference]) -> String {
        match FloorHomography::fit("cam3", None, points) {
            Err(Error::DegenerateFloorPoints { camera, reason }) => {
                assert_eq!(camera, "cam3");
                reason
            }
            other => panic!("expected a degenerate-points error, got {other:?}"),
        }
    }

    #[test]
    fn degenerate_sets_are_errors_naming_the_camera() {
        assert!(FloorHomography::fit("cam3", None, &square()).is_ok());

        assert!(degenerate_reason(&square()[..3]).contains("need at least 4"));

        let mut nan = square();
        nan[2].pixel = PixelPoint::new(f64::NAN, 3.0);
        assert!(degenerate_reason(&nan).contains("floor point 2"));

        let mut repeated = square();
        repeated[4] = repeated[1];
        assert!(degenerate_reason(&repeated).contains("1 and 4"));

        let line: Vec<FloorReference> = (0..6)
            .map(|i| {
                reference(
                    (i as f64 * 0.3, 0.5 * i as f64 * 0.3),
                    (100.0 + 50.0 * i as f64, 200.0 + 7.0 * i as f64),
                )
            })
            .collect();
        assert!(degenerate_reason(&line).contains("one line"));

        // Four points, three of them on a line: a homography is undetermined.
        let three_on_a_line = vec![
            reference((0.0, 0.0), (100.0, 600.0)),
            reference((1.0, 0.0), (400.0, 600.0)),
            reference((2.0, 0.0), (700.0, 600.0)),
            reference((0.0, 1.5), (100.0, 150.0)),
        ];
        assert!(degenerate_reason(&three_on_a_line).contains("do not determine"));

        // Nearly collinear: 1e-12 m off the line.
        let mut nearly = line.clone();
        nearly[3].world = FloorPoint::new(nearly[3].world.0.x, nearly[3].world.0.y + 1e-12);
        degenerate_reason(&nearly);
    }

    #[test]
    fn serialises_as_rows_and_reads_back() {
        let h = FloorHomography::fit("cam0", Some(&lens_1280x720(-0.06)), &square()).unwrap();
        let json = serde_json::to_string(&h).unwrap();
        assert!(json.contains("\"undist_from_floor\":[["), "{json}");
        let back: FloorHomography = serde_json::from_str(&json).unwrap();
        let p = FloorPoint::new(1.3, 0.4);
        let (a, b) = (h.floor_to_pixel(p).unwrap(), back.floor_to_pixel(p).unwrap());
        assert!((a.0 - b.0).norm() < 1e-9);
        let singular = r#"{"undist_from_floor":[[1,0,0],[2,0,0],[0,0,1]],"intrinsics":null}"#;
        assert!(serde_json::from_str::<FloorHomography>(singular).is_err());
    }
}
