//! The camera model: pinhole with one of the lens models of [`crate::lens`]
//! (`plumb_bob`, `rational_polynomial`, `equidistant`), and the camera's
//! pose above the floor.
//!
//! Conventions (markers.md):
//! - camera frame: OpenCV, x right, y down, z along the optical axis;
//! - world frame: metres, z up, floor at z = 0; a ceiling camera looking
//!   straight down has its optical axis along world -z;
//! - pixels: the centre of the top-left pixel is (0, 0).
//!
//! Directions are in the method names: `pixel_to_normalized`,
//! `world_to_pixel`, `pixel_to_plane`.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

pub use crate::lens::{Distortion, Equidistant, LensModel, PlumbBob, RationalPolynomial};
use crate::points::{FloorPoint, NormalizedPoint, PixelPoint, UndistortedPixel, WorldPoint};
use crate::Error;

/// Intrinsics of one camera: image size, camera matrix and distortion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Skew (`K[0][1]`); zero for every real camera but kept for round trips.
    pub skew: f64,
    /// Lens model and its coefficients.
    pub distortion: Distortion,
}

impl Intrinsics {
    /// The camera matrix K.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// A distortion-free camera of this size with camera matrix `k`.
    pub fn from_k(width: u32, height: u32, k: &Matrix3<f64>) -> Self {
        Self {
            width,
            height,
            fx: k[(0, 0)],
            fy: k[(1, 1)],
            cx: k[(0, 2)],
            cy: k[(1, 2)],
            skew: k[(0, 1)],
            distortion: Distortion::NONE,
        }
    }

    /// Raw pixel to the normalised image plane (undistorts).
    pub fn pixel_to_normalized(&self, pixel: PixelPoint) -> NormalizedPoint {
        let distorted = self.apply_k_inverse(pixel.0);
        NormalizedPoint(self.distortion.undistort(distorted))
    }

    /// Normalised image point to raw pixel (distorts).
    pub fn normalized_to_pixel(&self, point: NormalizedPoint) -> PixelPoint {
        PixelPoint(self.apply_k(self.distortion.distort(point.0)))
    }

    /// Raw pixel to undistorted pixel (same K).
    pub fn undistort_pixel(&self, pixel: PixelPoint) -> UndistortedPixel {
        UndistortedPixel(self.apply_k(self.pixel_to_normalized(pixel).0))
    }

    /// Undistorted pixel to raw pixel.
    pub fn distort_pixel(&self, pixel: UndistortedPixel) -> PixelPoint {
        self.normalized_to_pixel(NormalizedPoint(self.apply_k_inverse(pixel.0)))
    }

    /// Whether a raw pixel lies inside the image (pixel centres 0..w-1).
    pub fn contains(&self, pixel: PixelPoint) -> bool {
        let p = pixel.0;
        p.x >= -0.5
            && p.y >= -0.5
            && p.x <= self.width as f64 - 0.5
            && p.y <= self.height as f64 - 0.5
    }

    fn apply_k(&self, p: Point2<f64>) -> Point2<f64> {
        Point2::new(self.fx * p.x + self.skew * p.y + self.cx, self.fy * p.y + self.cy)
    }

    fn apply_k_inverse(&self, p: Point2<f64>) -> Point2<f64> {
        let y = (p.y - self.cy) / self.fy;
        Point2::new((p.x - self.cx - self.skew * y) / self.fx, y)
    }

    /// Reads a ROS `camera_info` YAML file. Errors name the file and field.
    pub fn from_camera_info_file(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|io_error| Error::Io { path: path.to_path_buf(), io_error })?;
        Self::from_camera_info_str(&text)
            .map_err(|reason| Error::CameraInfo { path: path.to_path_buf(), reason })
    }

    /// Parses ROS `camera_info` YAML text; the error says which field is wrong.
    pub fn from_camera_info_str(text: &str) -> Result<Self, String> {
        let info: CameraInfoYaml = serde_yaml::from_str(text).map_err(|e| e.to_string())?;
        info.camera_matrix.check("camera_matrix")?;
        if let Some(d) = &info.distortion_coefficients {
            d.check("distortion_coefficients")?;
        }
        let k = &info.camera_matrix.data;
        if k.len() != 9 {
            return Err(format!("camera_matrix.data has {} values, need 9", k.len()));
        }
        let model = info.distortion_model.as_deref().unwrap_or("plumb_bob");
        let data = info.distortion_coefficients.map(|m| m.data);
        let distortion = Distortion::from_ros(model, data.as_deref())?;
        let intrinsics = Self {
            width: info.image_width,
            height: info.image_height,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            skew: k[1],
            distortion,
        };
        if intrinsics.fx <= 0.0 || intrinsics.fy <= 0.0 {
            return Err(format!(
                "camera_matrix has focal lengths fx = {}, fy = {}: need finite positive values",
                intrinsics.fx, intrinsics.fy
            ));
        }
        if intrinsics.width == 0 || intrinsics.height == 0 {
            return Err("image_width and image_height must be positive".into());
        }
        if let Some(reason) = intrinsics.lens_domain_problem() {
            return Err(format!("distortion_coefficients: {reason}"));
        }
        Ok(intrinsics)
    }

    /// Writes ROS `camera_info` YAML, the layout OpenCV and ROS tools write.
    pub fn to_camera_info_string(&self, camera_name: &str) -> String {
        let g = |x: f64| format_number(x);
        let coefficients = self.distortion.coefficients();
        let data: Vec<String> = coefficients.iter().map(|&c| g(c)).collect();
        format!(
            "image_width: {w}\nimage_height: {h}\ncamera_name: {camera_name}\n\
             camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{fx}, {s}, {cx}, 0, {fy}, {cy}, 0, 0, 1]\n\
             distortion_model: {model}\n\
             distortion_coefficients:\n  rows: 1\n  cols: {n}\n  data: [{data}]\n\
             rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n\
             projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{fx}, {s}, {cx}, 0, 0, {fy}, {cy}, 0, 0, 0, 1, 0]\n",
            w = self.width,
            h = self.height,
            fx = g(self.fx),
            fy = g(self.fy),
            cx = g(self.cx),
            cy = g(self.cy),
            s = g(self.skew),
            model = self.distortion.model_name(),
            n = coefficients.len(),
            data = data.join(", "),
        )
    }

    /// A pixel on the image's outer border (the pixel edges, u = -0.5 and
    /// u = width - 0.5, v likewise: where footprints run and the simulator
    /// traces its corner rays) that the lens model gives no place on the
    /// normalised plane, if there is one: no undistortion distorts back to
    /// it within 0.01 px, or the one found lies beyond the model's
    /// [`Distortion::fold_radius`] (on a branch of the model past its
    /// fold). Distortion is strongest on the border, so 64 samples per
    /// side are checked there.
    pub fn first_pixel_without_undistortion(&self) -> Option<PixelPoint> {
        let (w, h) = (self.width as f64, self.height as f64);
        let fold_radius = self.distortion.fold_radius();
        let steps = 64;
        (0..=steps)
            .flat_map(|k| {
                let f = k as f64 / steps as f64;
                let (u, v) = (f * w - 0.5, f * h - 0.5);
                [(u, -0.5), (u, h - 0.5), (-0.5, v), (w - 0.5, v)]
            })
            .map(|(u, v)| PixelPoint::new(u, v))
            .find(|&pixel| {
                let normalized = self.pixel_to_normalized(pixel);
                let back = self.normalized_to_pixel(normalized);
                let error_px = (back.0 - pixel.0).norm();
                // NaN (no convergence at all) counts as a fold too.
                error_px.is_nan() || error_px >= 0.01 || normalized.0.coords.norm() >= fold_radius
            })
    }

    /// Why some border pixel has no place on the normalised plane (see
    /// [`Intrinsics::first_pixel_without_undistortion`]), naming the pixel;
    /// `None` when every pixel has one.
    pub fn lens_domain_problem(&self) -> Option<String> {
        let pixel = self.first_pixel_without_undistortion()?;
        let (u, v) = (pixel.0.x, pixel.0.y);
        let model = self.distortion.model_name();
        if let Distortion::Equidistant(fisheye) = self.distortion {
            let distorted_radius = self.apply_k_inverse(pixel.0).coords.norm();
            let widest = fisheye.theta_d(std::f64::consts::FRAC_PI_2);
            if self.distortion.fold_radius().is_infinite() && distorted_radius >= widest {
                return Some(format!(
                    "pixel ({u:.1}, {v:.1}) would look 90 degrees or more off the optical axis (distorted radius {distorted_radius:.4}, 90 degrees is {widest:.4}): the camera model ends at 90 degrees, which a ceiling camera's view of the floor never reaches; check camera_matrix (the focal lengths) and the coefficients"
                ));
            }
        }
        Some(format!(
            "the {model} model folds back inside the image: no undistorted point maps to pixel ({u:.1}, {v:.1}), so pixels there could not be placed on the floor"
        ))
    }
}

/// Shortest decimal that round-trips the f64 exactly (Rust's `Display`).
fn format_number(x: f64) -> String {
    if x == x.trunc() && x.abs() < 1e15 {
        format!("{}", x as i64)
    } else {
        format!("{x}")
    }
}

#[derive(Deserialize)]
struct CameraInfoYaml {
    image_width: u32,
    image_height: u32,
    camera_matrix: YamlMatrix,
    distortion_model: Option<String>,
    distortion_coefficients: Option<YamlMatrix>,
}

#[derive(Deserialize)]
struct YamlMatrix {
    rows: Option<u64>,
    cols: Option<u64>,
    data: Vec<f64>,
}

impl YamlMatrix {
    /// Every value finite, and as many as `rows` x `cols` say, if they do.
    fn check(&self, field: &str) -> Result<(), String> {
        if let Some((i, x)) = self.data.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(format!("{field}.data[{i}] is {x}: need a finite number"));
        }
        match (self.rows, self.cols) {
            (Some(rows), Some(cols)) if rows.checked_mul(cols) != Some(self.data.len() as u64) => {
                Err(format!(
                    "{field} says rows: {rows}, cols: {cols}, but its data has {} values",
                    self.data.len()
                ))
            }
            _ => Ok(()),
        }
    }
}

/// Where a camera is: the rigid transform from world to camera frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraPose {
    /// Maps world points (metres) into the camera frame (metres).
    pub camera_from_world: Isometry3<f64>,
}

impl CameraPose {
    /// A camera whose optical centre is at `centre_in_world`, looking
    /// straight down (optical axis along world -z), with image +u along
    /// world direction `yaw_rad` (counter-clockwise from +x).
    ///
    /// With yaw 0, image u runs along world +x and image v along world -y,
    /// so the image shows the floor as a map with +y up.
    pub fn looking_down(centre_in_world: WorldPoint, yaw_rad: f64) -> Self {
        Self::looking_down_tilted(centre_in_world, yaw_rad, 0.0, 0.0)
    }

    /// Like [`CameraPose::looking_down`], then tilted: `tilt_x_rad` about
    /// the camera's own x axis and `tilt_y_rad` about its y axis (small
    /// mounting errors of a ceiling camera).
    pub fn looking_down_tilted(
        centre_in_world: WorldPoint,
        yaw_rad: f64,
        tilt_x_rad: f64,
        tilt_y_rad: f64,
    ) -> Self {
        let (s, c) = yaw_rad.sin_cos();
        // Columns: camera x, y, z axes expressed in world.
        let x_axis = Vector3::new(c, s, 0.0);
        let y_axis = Vector3::new(s, -c, 0.0);
        let z_axis = Vector3::new(0.0, 0.0, -1.0);
        let world_from_camera_rot = Matrix3::from_columns(&[x_axis, y_axis, z_axis]);
        let tilt = nalgebra::Rotation3::from_euler_angles(tilt_x_rad, tilt_y_rad, 0.0);
        let rotation =
            nalgebra::Rotation3::from_matrix_unchecked(world_from_camera_rot * tilt.matrix());
        let world_from_camera = Isometry3::from_parts(
            nalgebra::Translation3::from(centre_in_world.0.coords),
            nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
        );
        Self { camera_from_world: world_from_camera.inverse() }
    }

    /// The optical centre in the world frame.
    pub fn centre_in_world(&self) -> WorldPoint {
        WorldPoint(self.camera_from_world.inverse_transform_point(&Point3::origin()))
    }
}

/// A calibrated camera: intrinsics and pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Image size, K and distortion.
    pub intrinsics: Intrinsics,
    /// World to camera transform.
    pub pose: CameraPose,
}

impl Camera {
    /// A world point to its raw pixel, or `None` when it is behind the camera.
    pub fn world_to_pixel(&self, point: WorldPoint) -> Option<PixelPoint> {
        let in_camera = self.pose.camera_from_world * point.0;
        if in_camera.z <= 1e-9 {
            return None;
        }
        let normalized = NormalizedPoint::new(in_camera.x / in_camera.z, in_camera.y / in_camera.z);
        Some(self.intrinsics.normalized_to_pixel(normalized))
    }

    /// The unit ray through a raw pixel, in world coordinates.
    pub fn ray_in_world(&self, pixel: PixelPoint) -> Vector3<f64> {
        let n = self.intrinsics.pixel_to_normalized(pixel).0;
        let ray_in_camera = Vector3::new(n.x, n.y, 1.0);
        self.pose.camera_from_world.rotation.inverse_transform_vector(&ray_in_camera).normalize()
    }

    /// Where the ray through a raw pixel meets the horizontal plane
    /// z = `height_m` (markers ride at height h: project there, not onto
    /// the floor). `None` when the plane is behind the camera or parallel
    /// to the ray.
    pub fn pixel_to_plane(&self, pixel: PixelPoint, height_m: f64) -> Option<FloorPoint> {
        let centre = self.pose.centre_in_world().0;
        let ray = self.ray_in_world(pixel);
        if ray.z.abs() < 1e-12 {
            return None;
        }
        let distance = (height_m - centre.z) / ray.z;
        if distance <= 0.0 {
            return None;
        }
        let hit = centre + ray * distance;
        Some(FloorPoint(Point2::new(hit.x, hit.y)))
    }

    /// A floor point at height `height_m` to its raw pixel.
    pub fn plane_to_pixel(&self, point: FloorPoint, height_m: f64) -> Option<PixelPoint> {
        self.world_to_pixel(point.at_height(height_m))
    }

    /// Ground sampling distance at the image centre on plane z = `height_m`:
    /// metres per pixel, for sizing expected blobs.
    pub fn metres_per_pixel_at(&self, pixel: PixelPoint, height_m: f64) -> Option<f64> {
        metres_per_pixel(pixel, |p| self.pixel_to_plane(p, height_m))
    }
}

/// Metres per pixel at `pixel` under any pixel-to-plane map: the mean
/// length of one pixel step right and one down, carried onto the plane.
pub fn metres_per_pixel(
    pixel: PixelPoint,
    to_plane: impl Fn(PixelPoint) -> Option<FloorPoint>,
) -> Option<f64> {
    let a = to_plane(pixel)?;
    let b = to_plane(PixelPoint(pixel.0 + Vector2::new(1.0, 0.0)))?;
    let c = to_plane(PixelPoint(pixel.0 + Vector2::new(0.0, 1.0)))?;
    Some(0.5 * (a.distance_m(b) + a.distance_m(c)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strong_lens() -> Intrinsics {
        Intrinsics {
            width: 1280,
            height: 720,
            fx: 700.0,
            fy: 702.0,
            cx: 641.3,
            cy: 358.2,
            skew: 0.0,
            distortion: PlumbBob { k1: -0.3, k2: 0.09, p1: 0.001, p2: -0.0007, k3: -0.01 }.into(),
        }
    }

    #[test]
    fn camera_info_round_trip() {
        let intrinsics = strong_lens();
        let text = intrinsics.to_camera_info_string("cam7");
        let back = Intrinsics::from_camera_info_str(&text).unwrap();
        assert_eq!(back, intrinsics);
    }

    #[test]
    fn reads_the_example_camera_info() {
        let text = "image_width: 320\nimage_height: 240\ncamera_name: cam0\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [210, 0, 162.6, 0, 210, 117.1, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.06, 0.01, 0.0005, -0.0003, 0]\n";
        let intrinsics = Intrinsics::from_camera_info_str(text).unwrap();
        assert_eq!((intrinsics.width, intrinsics.height), (320, 240));
        assert_eq!(intrinsics.cx, 162.6);
        assert_eq!(
            intrinsics.distortion,
            PlumbBob { k1: -0.06, k2: 0.01, p1: 0.0005, p2: -0.0003, k3: 0.0 }.into()
        );
        assert_eq!(intrinsics.distortion.k1(), -0.06);
    }

    #[test]
    fn a_non_finite_value_or_a_shape_that_does_not_fit_the_data_is_named() {
        let example = "image_width: 320\nimage_height: 240\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [210, 0, 162.6, 0, 210, 117.1, 0, 0, 1]\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.06, 0.01, 0.0005, -0.0003, 0]\n";
        let nan_k1 = example.replace("[-0.06,", "[.nan,");
        let err = Intrinsics::from_camera_info_str(&nan_k1).unwrap_err();
        assert_eq!(err, "distortion_coefficients.data[0] is NaN: need a finite number");
        let inf_cx = example.replace("162.6", ".inf");
        let err = Intrinsics::from_camera_info_str(&inf_cx).unwrap_err();
        assert_eq!(err, "camera_matrix.data[2] is inf: need a finite number");
        let wrong_shape = example.replace("rows: 1\n  cols: 5", "rows: 1\n  cols: 4");
        let err = Intrinsics::from_camera_info_str(&wrong_shape).unwrap_err();
        assert_eq!(err, "distortion_coefficients says rows: 1, cols: 4, but its data has 5 values");
        let wrong_shape = example.replace("rows: 3\n  cols: 3", "rows: 3\n  cols: 4");
        let err = Intrinsics::from_camera_info_str(&wrong_shape).unwrap_err();
        assert!(err.starts_with("camera_matrix says rows: 3, cols: 4"), "{err}");
        assert!(Intrinsics::from_camera_info_str(example).is_ok());
    }

    #[test]
    fn camera_info_errors_name_the_field() {
        let err = Intrinsics::from_camera_info_str(
            "image_width: 3\nimage_height: 2\ncamera_matrix: {data: [1, 2]}\n",
        )
        .unwrap_err();
        assert!(err.contains("camera_matrix"), "{err}");
        let err = Intrinsics::from_camera_info_str(
            "image_width: 3\nimage_height: 2\ncamera_matrix: {data: [0,0,1,0,1,1,0,0,1]}\n",
        )
        .unwrap_err();
        assert!(err.contains("focal"), "{err}");
        let model = |name: &str| {
            format!("image_width: 3\nimage_height: 2\ncamera_matrix: {{data: [1,0,1,0,1,1,0,0,1]}}\ndistortion_model: {name}\n")
        };
        let err = Intrinsics::from_camera_info_str(&model("fisheye")).unwrap_err();
        assert_eq!(
            err,
            "distortion_model \"fisheye\" is not supported: use plumb_bob, rational_polynomial or equidistant"
        );
        let err = Intrinsics::from_camera_info_str(&model("equidistant")).unwrap_err();
        assert_eq!(err, "distortion_coefficients is missing: equidistant takes 4 (k1, k2, k3, k4)");
    }

    #[test]
    fn each_model_reads_its_coefficients_and_a_wrong_count_is_named() {
        let info = |model: &str, d: &str| {
            let cols = d.split(',').count();
            format!(
                "image_width: 640\nimage_height: 480\ncamera_matrix: {{rows: 3, cols: 3, data: [500,0,319.5,0,500,239.5,0,0,1]}}\ndistortion_model: {model}\ndistortion_coefficients: {{rows: 1, cols: {cols}, data: [{d}]}}\n"
            )
        };
        let read = |model: &str, d: &str| Intrinsics::from_camera_info_str(&info(model, d));
        let plumb_bob = PlumbBob { k1: -0.1, k2: 0.02, p1: 0.001, p2: -0.002, k3: 0.003 };
        // plumb_bob with trailing zeros (some tools write 8), or 4 without k3.
        for d in ["-0.1,0.02,0.001,-0.002,0.003", "-0.1,0.02,0.001,-0.002,0.003,0,0,0"] {
            assert_eq!(read("plumb_bob", d).unwrap().distortion, plumb_bob.into(), "{d}");
        }
        assert_eq!(
            read("plumb_bob", "-0.1,0.02,0.001,-0.002").unwrap().distortion,
            PlumbBob { k3: 0.0, ..plumb_bob }.into()
        );
        assert_eq!(
            read("rational_polynomial", "-0.1,0.02,0.001,-0.002,0.003,0.05,0.001,0.0002")
                .unwrap()
                .distortion,
            RationalPolynomial {
                k1: -0.1,
                k2: 0.02,
                p1: 0.001,
                p2: -0.002,
                k3: 0.003,
                k4: 0.05,
                k5: 0.001,
                k6: 0.0002
            }
            .into()
        );
        assert_eq!(
            read("equidistant", "0.05,-0.01,0.002,-0.0003").unwrap().distortion,
            Equidistant { k1: 0.05, k2: -0.01, k3: 0.002, k4: -0.0003 }.into()
        );
        let err = read("plumb_bob", "-0.1,0,0,0,0,0.5,0,0").unwrap_err();
        assert!(err.contains("data[5] = 0.5") && err.contains("plumb_bob has 5"), "{err}");
        let err = read("plumb_bob", "-0.1,0,0").unwrap_err();
        assert!(
            err.starts_with("distortion_coefficients has 3 values: plumb_bob takes 5"),
            "{err}"
        );
        let err = read("rational_polynomial", "-0.1,0,0,0,0").unwrap_err();
        assert_eq!(
            err,
            "distortion_coefficients has 5 values: rational_polynomial takes 8 (k1, k2, p1, p2, k3, k4, k5, k6)"
        );
        let err = read("equidistant", "-0.1,0,0,0,0").unwrap_err();
        assert_eq!(
            err,
            "distortion_coefficients has 5 values: equidistant takes 4 (k1, k2, k3, k4)"
        );
    }

    #[test]
    fn camera_info_round_trips_every_model() {
        let models: [Distortion; 3] = [
            PlumbBob { k1: -0.3, k2: 0.09, p1: 0.001, p2: -0.0007, k3: -0.01 }.into(),
            RationalPolynomial::wide_test_lens().into(),
            Equidistant { k1: 0.02, k2: -0.004, k3: 0.0007, k4: -0.0001 }.into(),
        ];
        for distortion in models {
            let intrinsics = Intrinsics { distortion, ..strong_lens() };
            let text = intrinsics.to_camera_info_string("cam7");
            assert!(text.contains(&format!("distortion_model: {}\n", distortion.model_name())));
            assert_eq!(Intrinsics::from_camera_info_str(&text).unwrap(), intrinsics, "{text}");
        }
    }

    #[test]
    fn a_fisheye_that_would_need_90_degrees_off_axis_is_refused_saying_so() {
        // Ideal equidistant, f = 300 px: the corner of a 1280x960 image is
        // 800 px = 2.67 rad off axis, far past 90 degrees.
        let too_wide = Intrinsics {
            width: 1280,
            height: 960,
            fx: 300.0,
            fy: 300.0,
            cx: 639.5,
            cy: 479.5,
            skew: 0.0,
            distortion: Equidistant::default().into(),
        };
        let err =
            Intrinsics::from_camera_info_str(&too_wide.to_camera_info_string("c")).unwrap_err();
        assert!(
            err.starts_with("distortion_coefficients: pixel (") && err.contains("90 degrees"),
            "{err}"
        );
        // 600 px: the corner at 1.33 rad = 76 degrees is fine.
        let fine = Intrinsics { fx: 600.0, fy: 600.0, ..too_wide };
        assert!(Intrinsics::from_camera_info_str(&fine.to_camera_info_string("c")).is_ok());
        // A fisheye polynomial that turns back at 60 degrees is a fold.
        let folding = Intrinsics {
            distortion: Equidistant { k1: -0.3, k2: 0.0, k3: 0.0, k4: 0.0 }.into(),
            ..fine
        };
        let err =
            Intrinsics::from_camera_info_str(&folding.to_camera_info_string("c")).unwrap_err();
        assert!(err.contains("equidistant model folds back"), "{err}");
    }

    #[test]
    fn a_lens_that_folds_inside_the_image_is_refused_naming_the_field() {
        // r (1 - 0.3 r^2 + 0.09 r^4 - 0.012 r^6) peaks below the corner's
        // distorted radius at f = 330 px: the corners have no undistortion.
        let folding = Intrinsics {
            width: 640,
            height: 480,
            fx: 330.0,
            fy: 330.0,
            cx: 320.0,
            cy: 240.0,
            skew: 0.0,
            distortion: PlumbBob { k1: -0.3, k2: 0.09, p1: 0.0, p2: 0.0, k3: -0.012 }.into(),
        };
        assert!(folding.first_pixel_without_undistortion().is_some());
        let err =
            Intrinsics::from_camera_info_str(&folding.to_camera_info_string("c")).unwrap_err();
        assert!(err.contains("distortion_coefficients") && err.contains("fold"), "{err}");
        // The same k1 with a monotonic polynomial is fine.
        let fine = Intrinsics {
            distortion: PlumbBob { k1: -0.3, k2: 0.08, p1: 0.0, p2: 0.0, k3: 0.0 }.into(),
            ..folding
        };
        assert_eq!(fine.first_pixel_without_undistortion(), None);
        assert!(Intrinsics::from_camera_info_str(&fine.to_camera_info_string("c")).is_ok());
    }

    #[test]
    fn distort_undistort_round_trip_over_the_whole_image() {
        for intrinsics in [
            strong_lens(),
            Intrinsics {
                distortion: PlumbBob { k1: -0.06, k2: 0.01, p1: 0.0005, p2: -0.0003, k3: 0.0 }
                    .into(),
                ..strong_lens()
            },
        ] {
            let mut worst = 0.0f64;
            for v in (0..intrinsics.height).step_by(8) {
                for u in (0..intrinsics.width).step_by(8) {
                    let raw = PixelPoint::new(u as f64, v as f64);
                    let back = intrinsics.distort_pixel(intrinsics.undistort_pixel(raw));
                    worst = worst.max((back.0 - raw.0).norm());
                }
            }
            // Corners included (the loop reaches u = 1272, v = 712; add the last pixel).
            let corner = PixelPoint::new(1279.0, 719.0);
            let back = intrinsics.distort_pixel(intrinsics.undistort_pixel(corner));
            worst = worst.max((back.0 - corner.0).norm());
            assert!(worst < 0.01, "worst round trip error {worst} px");
        }
    }

    #[test]
    fn projection_at_height_matches_an_independent_ray_plane_intersection() {
        let camera = Camera {
            intrinsics: strong_lens(),
            pose: CameraPose::looking_down_tilted(WorldPoint::new(2.0, 1.5, 3.0), 0.4, 0.03, -0.02),
        };
        let centre = camera.pose.centre_in_world().0;
        for (u, v) in [(10.0, 15.0), (640.0, 360.0), (1200.0, 700.0), (300.0, 650.0)] {
            let pixel = PixelPoint::new(u, v);
            for h in [0.0, 0.2, 0.75] {
                let hit = camera.pixel_to_plane(pixel, h).unwrap();
                // Independent: the ray through centre and the world point that
                // projects to `pixel` at depth 1 in the camera frame.
                let n = camera.intrinsics.pixel_to_normalized(pixel).0;
                let p_cam = Point3::new(n.x, n.y, 1.0);
                let p_world = camera.pose.camera_from_world.inverse_transform_point(&p_cam);
                let direction = p_world - centre;
                let t = (h - centre.z) / direction.z;
                let expected = centre + direction * t;
                assert!((hit.0.x - expected.x).abs() < 1e-9 && (hit.0.y - expected.y).abs() < 1e-9);
                // And back to the same pixel.
                let again = camera.plane_to_pixel(hit, h).unwrap();
                assert!((again.0 - pixel.0).norm() < 1e-6, "{again:?} vs {pixel:?}");
            }
        }
    }

    #[test]
    fn looking_down_maps_world_axes_as_documented() {
        let camera = Camera {
            intrinsics: Intrinsics { distortion: Distortion::NONE, ..strong_lens() },
            pose: CameraPose::looking_down(WorldPoint::new(0.0, 0.0, 3.0), 0.0),
        };
        let origin = camera.world_to_pixel(WorldPoint::new(0.0, 0.0, 0.0)).unwrap();
        let plus_x = camera.world_to_pixel(WorldPoint::new(0.1, 0.0, 0.0)).unwrap();
        let plus_y = camera.world_to_pixel(WorldPoint::new(0.0, 0.1, 0.0)).unwrap();
        assert!(plus_x.0.x > origin.0.x && (plus_x.0.y - origin.0.y).abs() < 1e-9);
        assert!(plus_y.0.y < origin.0.y && (plus_y.0.x - origin.0.x).abs() < 1e-9);
        assert!((camera.pose.centre_in_world().0 - Point3::new(0.0, 0.0, 3.0)).norm() < 1e-12);
    }
}
