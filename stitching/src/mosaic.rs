//! The floor mosaic's geometry: where each mosaic pixel lies on the floor
//! ([`MosaicLayout`]) and where each camera sees a floor point
//! ([`MosaicCamera`]). The warp itself (sampling the cameras' frames) is
//! the pipeline's; this module is what both its GPU kernel and its CPU
//! reference compute with.
//!
//! Conventions:
//! - mosaic pixels ([`MosaicPixel`]): column right, row down, the centre of
//!   the top-left pixel at (0, 0), like camera pixels (markers.md);
//! - columns run along world +x and rows along world -y, so the mosaic
//!   reads like a map with +y up; one pixel is `metres_per_px` square;
//! - [`MosaicLayout::origin`] is the floor point at the centre of the
//!   top-left pixel.
//!
//! The default extent ([`MosaicLayout::around_footprints`]) is the union
//! of the cameras' floor footprints' bounding boxes plus a margin
//! ([`DEFAULT_MOSAIC_MARGIN_M`]) at [`DEFAULT_MOSAIC_METRES_PER_PX`].
//!
//! A camera maps the floor to its raw pixels through the floor ->
//! normalised-image homography (`[r1 r2 t]` of its pose for a posed
//! camera, `K^-1 H` for a fitted floor homography), then the lens model
//! (any of [`crate::lens`]) and K; this equals [`Camera::world_to_pixel`]
//! of (x, y, 0). A polynomial lens model folds back far outside the image
//! (a floor point well beyond the border can land inside it), so points
//! beyond the lens domain ([`MosaicCamera::max_normalized_radius2`]) are
//! not seen.
//!
//! ```
//! use nadir_stitching::mosaic::{MosaicLayout, MosaicPixel};
//! use nadir_stitching::FloorPoint;
//! let layout = MosaicLayout::new(FloorPoint::new(0.0, 4.0), 0.01, 600, 401).unwrap();
//! // Row 400 is 4 m down the map: world y = 0.
//! let floor = layout.pixel_to_floor(MosaicPixel::new(100.0, 400.0));
//! assert!((floor.0.x - 1.0).abs() < 1e-12 && floor.0.y.abs() < 1e-12);
//! ```

use nalgebra::{Matrix3, Point2, Vector2, Vector3};

use crate::calibration::CameraCalibration;
use crate::camera::{Camera, Intrinsics};
use crate::footprint::{FloorBox, Footprint};
use crate::homography::{FloorHomography, Homography, PlanePoint};
use crate::lens::Distortion;
use crate::points::{FloorPoint, NormalizedPoint, PixelPoint};
use crate::Error;

/// Default mosaic resolution: 1 cm per pixel.
pub const DEFAULT_MOSAIC_METRES_PER_PX: f64 = 0.01;
/// Default margin around the cameras' footprints, metres.
pub const DEFAULT_MOSAIC_MARGIN_M: f64 = 0.10;
/// Largest mosaic side accepted, pixels (a 0.1 mm/px typo must not
/// allocate gigabytes).
pub const MAX_MOSAIC_SIDE_PX: u32 = 16384;
/// How far beyond the image border's normalised radius a floor point may
/// lie and still be projected (factor on the radius).
const LENS_DOMAIN_MARGIN: f64 = 1.25;

/// A point of the mosaic image: column right, row down, pixels, the
/// centre of the top-left pixel at (0, 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MosaicPixel(pub Point2<f64>);

impl MosaicPixel {
    /// The mosaic point at column `col`, row `row`.
    pub fn new(col: f64, row: f64) -> Self {
        Self(Point2::new(col, row))
    }
}

impl PlanePoint for MosaicPixel {
    fn coords(self) -> Point2<f64> {
        self.0
    }
    fn from_coords(coords: Point2<f64>) -> Self {
        Self(coords)
    }
}

/// Where the mosaic lies on the floor: a north-up grid of square pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MosaicLayout {
    /// Floor point (world x, y) at the centre of the top-left pixel.
    pub origin: FloorPoint,
    /// Side of one mosaic pixel on the floor, metres.
    pub metres_per_px: f64,
    /// Columns.
    pub width_px: u32,
    /// Rows.
    pub height_px: u32,
}

impl MosaicLayout {
    /// A layout with these values, checked: finite origin, positive finite
    /// resolution, sides 1 to [`MAX_MOSAIC_SIDE_PX`].
    pub fn new(
        origin: FloorPoint,
        metres_per_px: f64,
        width_px: u32,
        height_px: u32,
    ) -> Result<Self, Error> {
        let bad = |field: &'static str, value: f64, reason: &str| Error::MosaicLayout {
            field,
            value,
            reason: reason.to_string(),
        };
        if !(metres_per_px > 0.0 && metres_per_px.is_finite()) {
            return Err(bad("metres_per_px", metres_per_px, "must be positive and finite"));
        }
        if !(origin.0.x.is_finite() && origin.0.y.is_finite()) {
            let value = if origin.0.x.is_finite() { origin.0.y } else { origin.0.x };
            return Err(bad("origin", value, "must be finite"));
        }
        for (field, side) in [("width_px", width_px), ("height_px", height_px)] {
            if side == 0 || side > MAX_MOSAIC_SIDE_PX {
                let reason = format!("must be 1 to {MAX_MOSAIC_SIDE_PX} pixels");
                return Err(bad(field, side as f64, &reason));
            }
        }
        Ok(Self { origin, metres_per_px, width_px, height_px })
    }

    /// The smallest layout at `metres_per_px` whose pixels cover `area`,
    /// centred on it.
    pub fn covering(area: FloorBox, metres_per_px: f64) -> Result<Self, Error> {
        if !(metres_per_px > 0.0 && metres_per_px.is_finite()) {
            return Err(Error::MosaicLayout {
                field: "metres_per_px",
                value: metres_per_px,
                reason: "must be positive and finite".into(),
            });
        }
        let side = |field: &'static str, extent_m: f64| -> Result<u32, Error> {
            let px = (extent_m / metres_per_px).ceil().max(1.0);
            if !(px.is_finite() && px <= MAX_MOSAIC_SIDE_PX as f64) {
                return Err(Error::MosaicLayout {
                    field,
                    value: px,
                    reason: format!(
                        "{extent_m} m at {metres_per_px} m/px exceeds {MAX_MOSAIC_SIDE_PX} pixels"
                    ),
                });
            }
            Ok(px as u32)
        };
        let width_px = side("width_px", area.width_m())?;
        let height_px = side("height_px", area.depth_m())?;
        // Spread the rounding up evenly on both sides of the area.
        let spare_x = width_px as f64 * metres_per_px - area.width_m();
        let spare_y = height_px as f64 * metres_per_px - area.depth_m();
        let origin = FloorPoint::new(
            area.min.0.x - 0.5 * spare_x + 0.5 * metres_per_px,
            area.max.0.y + 0.5 * spare_y - 0.5 * metres_per_px,
        );
        Self::new(origin, metres_per_px, width_px, height_px)
    }

    /// The default extent: the union of the footprints' bounding boxes,
    /// grown by `margin_m` on every side.
    pub fn around_footprints(
        footprints: &[Footprint],
        metres_per_px: f64,
        margin_m: f64,
    ) -> Result<Self, Error> {
        if !(margin_m >= 0.0 && margin_m.is_finite()) {
            return Err(Error::MosaicLayout {
                field: "margin_m",
                value: margin_m,
                reason: "must be zero or positive and finite".into(),
            });
        }
        let corners: Vec<FloorPoint> =
            footprints.iter().flat_map(|f| [f.bbox().min, f.bbox().max]).collect();
        let Some(mut area) = FloorBox::around(&corners) else {
            return Err(Error::MosaicLayout {
                field: "footprints",
                value: 0.0,
                reason: "no cameras to lay the mosaic out around".into(),
            });
        };
        let grow = Vector2::new(margin_m, margin_m);
        area.min.0 -= grow;
        area.max.0 += grow;
        Self::covering(area, metres_per_px)
    }

    /// [`MosaicLayout::around_footprints`] of these cameras' floor footprints.
    pub fn around_cameras(
        cameras: &[MosaicCamera],
        metres_per_px: f64,
        margin_m: f64,
    ) -> Result<Self, Error> {
        let footprints =
            cameras.iter().map(MosaicCamera::footprint).collect::<Result<Vec<_>, _>>()?;
        Self::around_footprints(&footprints, metres_per_px, margin_m)
    }

    /// The floor point at a mosaic pixel.
    pub fn pixel_to_floor(&self, pixel: MosaicPixel) -> FloorPoint {
        FloorPoint::new(
            self.origin.0.x + pixel.0.x * self.metres_per_px,
            self.origin.0.y - pixel.0.y * self.metres_per_px,
        )
    }

    /// The mosaic pixel at a floor point (any point; it may lie outside).
    pub fn floor_to_pixel(&self, point: FloorPoint) -> MosaicPixel {
        MosaicPixel::new(
            (point.0.x - self.origin.0.x) / self.metres_per_px,
            (self.origin.0.y - point.0.y) / self.metres_per_px,
        )
    }

    /// [`MosaicLayout::pixel_to_floor`] as a homography.
    pub fn floor_from_mosaic(&self) -> Homography<MosaicPixel, FloorPoint> {
        let s = self.metres_per_px;
        Homography::from_matrix(Matrix3::new(
            s,
            0.0,
            self.origin.0.x,
            0.0,
            -s,
            self.origin.0.y,
            0.0,
            0.0,
            1.0,
        ))
    }

    /// The floor area the mosaic's pixels cover (outer pixel edges).
    pub fn floor_box(&self) -> FloorBox {
        let half = 0.5 * self.metres_per_px;
        let far = self.pixel_to_floor(MosaicPixel::new(
            self.width_px as f64 - 1.0,
            self.height_px as f64 - 1.0,
        ));
        FloorBox {
            min: FloorPoint::new(self.origin.0.x - half, far.0.y - half),
            max: FloorPoint::new(far.0.x + half, self.origin.0.y + half),
        }
    }

    /// Number of mosaic pixels.
    pub fn pixel_count(&self) -> usize {
        self.width_px as usize * self.height_px as usize
    }
}

/// How one camera sees the floor z = 0, in the form the mosaic warp needs:
/// floor -> normalised image homography, lens distortion, K, image size
/// and the lens domain.
///
/// A camera known only by its floor homography (no camera_info) has K the
/// identity and no distortion: its "normalised" coordinates are its
/// pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct MosaicCamera {
    camera_name: String,
    normalized_from_floor: Homography<FloorPoint, NormalizedPoint>,
    intrinsics: Intrinsics,
    homography: FloorHomography,
    max_normalized_radius2: f64,
}

impl MosaicCamera {
    /// From a calibrated camera (pose and intrinsics).
    pub fn from_camera(camera_name: &str, camera: &Camera) -> Result<Self, Error> {
        let r = camera.pose.camera_from_world.rotation.to_rotation_matrix();
        let t = camera.pose.camera_from_world.translation.vector;
        // Camera-frame point of floor (x, y, 0) = x r1 + y r2 + t; its third
        // component is the depth, so w > 0 means in front of the camera.
        let m = r.matrix();
        let normalized_from_floor =
            Matrix3::from_columns(&[m.column(0).clone_owned(), m.column(1).clone_owned(), t]);
        Self::build(camera_name, normalized_from_floor, camera.intrinsics.clone(), true)
    }

    /// From a fitted floor homography; `width_px` x `height_px` is the
    /// image size (the video's), which must equal the camera_info's when
    /// the homography has one.
    pub fn from_floor_homography(
        camera_name: &str,
        homography: &FloorHomography,
        width_px: u32,
        height_px: u32,
    ) -> Result<Self, Error> {
        let fail = |reason: String| Error::MosaicCamera { camera: camera_name.into(), reason };
        let h = homography.undist_from_floor().matrix();
        match homography.intrinsics() {
            Some(k) => {
                if (k.width, k.height) != (width_px, height_px) {
                    return Err(fail(format!(
                        "image is {width_px}x{height_px} but camera_info says {}x{}",
                        k.width, k.height
                    )));
                }
                let k_inverse = k
                    .k()
                    .try_inverse()
                    .ok_or_else(|| fail("camera matrix K is singular".into()))?;
                Self::build(camera_name, k_inverse * h, k.clone(), true)
            }
            None => {
                if width_px == 0 || height_px == 0 {
                    return Err(fail(format!("image size {width_px}x{height_px} is empty")));
                }
                let identity = Intrinsics::from_k(width_px, height_px, &Matrix3::identity());
                Self::build(camera_name, *h, identity, false)
            }
        }
    }

    /// From a rig calibration: the posed camera where there is one, else
    /// the floor homography with this image size.
    pub fn from_calibration(
        calibration: &CameraCalibration,
        width_px: u32,
        height_px: u32,
    ) -> Result<Self, Error> {
        let name = &calibration.camera_name;
        match calibration.camera() {
            Some(camera) => {
                let k = &camera.intrinsics;
                if (k.width, k.height) != (width_px, height_px) {
                    return Err(Error::MosaicCamera {
                        camera: name.clone(),
                        reason: format!(
                            "image is {width_px}x{height_px} but camera_info says {}x{}",
                            k.width, k.height
                        ),
                    });
                }
                Self::from_camera(name, camera)
            }
            None => Self::from_floor_homography(name, &calibration.homography, width_px, height_px),
        }
    }

    fn build(
        camera_name: &str,
        normalized_from_floor: Matrix3<f64>,
        intrinsics: Intrinsics,
        has_lens: bool,
    ) -> Result<Self, Error> {
        let fail = |reason: String| Error::MosaicCamera { camera: camera_name.into(), reason };
        if normalized_from_floor.iter().any(|v| !v.is_finite()) {
            return Err(fail("floor mapping is not finite".into()));
        }
        let k = intrinsics.k();
        let undist_from_floor = Homography::from_matrix(k * normalized_from_floor);
        let homography =
            FloorHomography::new(undist_from_floor, has_lens.then(|| intrinsics.clone()))
                .ok_or_else(|| fail("floor mapping is singular".into()))?;
        let max_normalized_radius2 = if intrinsics.distortion.is_none() {
            f64::INFINITY
        } else {
            lens_domain_radius2(&intrinsics)
        };
        Ok(Self {
            camera_name: camera_name.to_string(),
            normalized_from_floor: Homography::from_matrix(normalized_from_floor),
            intrinsics,
            homography,
            max_normalized_radius2,
        })
    }

    /// The camera's name.
    pub fn camera_name(&self) -> &str {
        &self.camera_name
    }

    /// Image width, pixels.
    pub fn width_px(&self) -> u32 {
        self.intrinsics.width
    }

    /// Image height, pixels.
    pub fn height_px(&self) -> u32 {
        self.intrinsics.height
    }

    /// Floor (z = 0) to the undistorted normalised image plane; the third
    /// homogeneous coordinate is the depth (positive in front).
    pub fn normalized_from_floor(&self) -> &Homography<FloorPoint, NormalizedPoint> {
        &self.normalized_from_floor
    }

    /// Mosaic pixel to normalised image plane: [`Self::normalized_from_floor`]
    /// after [`MosaicLayout::floor_from_mosaic`], the matrix the GPU gets.
    pub fn normalized_from_mosaic(
        &self,
        layout: &MosaicLayout,
    ) -> Homography<MosaicPixel, NormalizedPoint> {
        Homography::from_matrix(
            self.normalized_from_floor.matrix() * layout.floor_from_mosaic().matrix(),
        )
    }

    /// Image size, K and distortion (K the identity and no distortion for
    /// a homography-only camera).
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The lens model.
    pub fn distortion(&self) -> &Distortion {
        &self.intrinsics.distortion
    }

    /// Largest squared normalised radius projected: the image border's,
    /// with a 25 % margin on the radius, kept below the radius where the
    /// radial distortion turns back. Infinite without distortion.
    pub fn max_normalized_radius2(&self) -> f64 {
        self.max_normalized_radius2
    }

    /// The raw pixel where the camera sees floor point `point`; `None`
    /// behind the camera or beyond the lens domain. The pixel may lie
    /// outside the image: see [`MosaicCamera::border_distance_px`].
    pub fn floor_to_pixel(&self, point: FloorPoint) -> Option<PixelPoint> {
        let h = self.normalized_from_floor.matrix();
        self.project(h * Vector3::new(point.0.x, point.0.y, 1.0))
    }

    /// [`MosaicCamera::floor_to_pixel`] of a mosaic pixel's floor point.
    pub fn mosaic_to_pixel(&self, layout: &MosaicLayout, pixel: MosaicPixel) -> Option<PixelPoint> {
        self.floor_to_pixel(layout.pixel_to_floor(pixel))
    }

    fn project(&self, homogeneous: Vector3<f64>) -> Option<PixelPoint> {
        if homogeneous.z <= 0.0 {
            return None;
        }
        let n = Point2::new(homogeneous.x / homogeneous.z, homogeneous.y / homogeneous.z);
        let radius2 = n.coords.norm_squared();
        if radius2.is_nan() || radius2 > self.max_normalized_radius2 {
            return None;
        }
        Some(self.intrinsics.normalized_to_pixel(NormalizedPoint(n)))
    }

    /// Distance from a raw pixel to the nearest image border (the outer
    /// pixel edges, u = -0.5 and u = width - 0.5, v likewise), pixels:
    /// positive inside the image, zero or negative outside. The mosaic's
    /// feather weight.
    pub fn border_distance_px(&self, pixel: PixelPoint) -> f64 {
        let (w, h) = (self.intrinsics.width as f64, self.intrinsics.height as f64);
        let (u, v) = (pixel.0.x, pixel.0.y);
        (u + 0.5).min(w - 0.5 - u).min(v + 0.5).min(h - 0.5 - v)
    }

    /// The camera's floor footprint (z = 0).
    pub fn footprint(&self) -> Result<Footprint, Error> {
        Footprint::from_homography(
            &self.camera_name,
            &self.homography,
            self.intrinsics.width,
            self.intrinsics.height,
        )
    }
}

/// See [`MosaicCamera::max_normalized_radius2`].
fn lens_domain_radius2(intrinsics: &Intrinsics) -> f64 {
    let (w, h) = (intrinsics.width as f64, intrinsics.height as f64);
    let mut border_radius2: f64 = 0.0;
    let steps = 64;
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (u, v) = (-0.5 + t * w, -0.5 + t * h);
        for pixel in [
            PixelPoint::new(u, -0.5),
            PixelPoint::new(u, h - 0.5),
            PixelPoint::new(-0.5, v),
            PixelPoint::new(w - 0.5, v),
        ] {
            let n = intrinsics.pixel_to_normalized(pixel).0;
            if n.x.is_finite() && n.y.is_finite() {
                border_radius2 = border_radius2.max(n.coords.norm_squared());
            }
        }
    }
    let wanted = border_radius2 * LENS_DOMAIN_MARGIN * LENS_DOMAIN_MARGIN;
    // Beyond the fold radius the lens model turns back.
    let fold_radius = intrinsics.distortion.fold_radius();
    wanted.min(fold_radius * fold_radius)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraPose;
    use crate::lens::PlumbBob;
    use crate::points::WorldPoint;
    use proptest::prelude::*;

    fn lens(width: u32, height: u32, f: f64, distortion: impl Into<Distortion>) -> Intrinsics {
        Intrinsics {
            width,
            height,
            fx: f,
            fy: f * 1.01,
            cx: width as f64 / 2.0 + 3.0,
            cy: height as f64 / 2.0 - 2.0,
            skew: 0.0,
            distortion: distortion.into(),
        }
    }

    fn barrel() -> PlumbBob {
        PlumbBob { k1: -0.12, k2: 0.03, p1: 0.001, p2: -0.0007, k3: 0.0 }
    }

    fn camera(x: f64, y: f64, z: f64, yaw: f64, tilt: [f64; 2], intrinsics: Intrinsics) -> Camera {
        let pose = CameraPose::looking_down_tilted(WorldPoint::new(x, y, z), yaw, tilt[0], tilt[1]);
        Camera { intrinsics, pose }
    }

    #[test]
    fn layout_maps_rows_down_to_world_minus_y_and_round_trips() {
        let layout = MosaicLayout::new(FloorPoint::new(-0.5, 3.0), 0.02, 300, 200).unwrap();
        let p = layout.pixel_to_floor(MosaicPixel::new(0.0, 0.0));
        assert_eq!((p.0.x, p.0.y), (-0.5, 3.0));
        let below = layout.pixel_to_floor(MosaicPixel::new(0.0, 10.0));
        assert!((below.0.y - 2.8).abs() < 1e-12, "{below:?}");
        let right = layout.pixel_to_floor(MosaicPixel::new(10.0, 0.0));
        assert!((right.0.x + 0.3).abs() < 1e-12, "{right:?}");
        let q = FloorPoint::new(1.234, 0.567);
        let back = layout.pixel_to_floor(layout.floor_to_pixel(q));
        assert!(back.distance_m(q) < 1e-12);
        let via_h = layout.floor_from_mosaic().apply(layout.floor_to_pixel(q)).unwrap();
        assert!(via_h.distance_m(q) < 1e-12);
        let b = layout.floor_box();
        assert!((b.width_m() - 6.0).abs() < 1e-12 && (b.depth_m() - 4.0).abs() < 1e-12);
        assert!((b.max.0.y - 3.01).abs() < 1e-12 && (b.min.0.x + 0.51).abs() < 1e-12);
    }

    #[test]
    fn layout_rejects_bad_values_naming_the_field() {
        let o = FloorPoint::new(0.0, 0.0);
        let field = |r: Result<MosaicLayout, Error>| match r {
            Err(Error::MosaicLayout { field, .. }) => field,
            other => panic!("expected a layout error, got {other:?}"),
        };
        assert_eq!(field(MosaicLayout::new(o, 0.0, 10, 10)), "metres_per_px");
        assert_eq!(field(MosaicLayout::new(o, f64::NAN, 10, 10)), "metres_per_px");
        assert_eq!(field(MosaicLayout::new(o, 0.01, 0, 10)), "width_px");
        assert_eq!(field(MosaicLayout::new(o, 0.01, 10, 20000)), "height_px");
        assert_eq!(
            field(MosaicLayout::new(FloorPoint::new(f64::INFINITY, 0.0), 0.01, 1, 1)),
            "origin"
        );
        let area = FloorBox { min: o, max: FloorPoint::new(1000.0, 1.0) };
        assert_eq!(field(MosaicLayout::covering(area, 0.01)), "width_px");
        assert_eq!(field(MosaicLayout::around_footprints(&[], 0.01, 0.1)), "footprints");
    }

    #[test]
    fn covering_centres_the_grid_on_the_area() {
        let area = FloorBox { min: FloorPoint::new(0.0, 0.0), max: FloorPoint::new(6.005, 4.5) };
        let layout = MosaicLayout::covering(area, 0.01).unwrap();
        assert_eq!((layout.width_px, layout.height_px), (601, 450));
        let b = layout.floor_box();
        assert!((b.min.0.x + 0.0025).abs() < 1e-9 && (b.max.0.x - 6.0075).abs() < 1e-9, "{b:?}");
        assert!(b.min.0.y.abs() < 1e-9 && (b.max.0.y - 4.5).abs() < 1e-9, "{b:?}");
    }

    #[test]
    fn default_extent_is_the_footprints_union_plus_margin() {
        let a = camera(1.0, 1.0, 2.5, 0.0, [0.0, 0.0], lens(320, 240, 200.0, PlumbBob::NONE));
        let b = camera(3.0, 1.5, 2.5, 0.3, [0.02, 0.0], lens(320, 240, 200.0, barrel()));
        let cameras = [
            MosaicCamera::from_camera("a", &a).unwrap(),
            MosaicCamera::from_camera("b", &b).unwrap(),
        ];
        let layout = MosaicLayout::around_cameras(&cameras, 0.01, 0.1).unwrap();
        let footprints: Vec<Footprint> = [("a", &a), ("b", &b)]
            .iter()
            .map(|(n, c)| Footprint::from_camera(n, c, 0.0).unwrap())
            .collect();
        let corners: Vec<FloorPoint> =
            footprints.iter().flat_map(|f| [f.bbox().min, f.bbox().max]).collect();
        let union = FloorBox::around(&corners).unwrap();
        let b = layout.floor_box();
        for (got, want) in [
            (b.min.0.x, union.min.0.x - 0.1),
            (b.min.0.y, union.min.0.y - 0.1),
            (b.max.0.x, union.max.0.x + 0.1),
            (b.max.0.y, union.max.0.y + 0.1),
        ] {
            // The grid rounds up to whole pixels, half on each side.
            assert!((got - want).abs() <= 0.005 + 0.002, "{got} vs {want}");
        }
    }

    #[test]
    fn lens_domain_keeps_the_image_and_stops_before_the_fold() {
        let k = lens(640, 480, 300.0, PlumbBob { k1: -0.3, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 });
        let cam = MosaicCamera::from_camera("c", &camera(0.0, 0.0, 2.0, 0.0, [0.0; 2], k)).unwrap();
        let r2 = cam.max_normalized_radius2();
        // 1 - 0.9 r^2 = 0 at r^2 = 1.11: the domain stops there.
        assert!(r2 <= 1.0 / 0.9 && r2 > 1.0 / 0.9 - 0.01, "{r2}");
        // A floor point far outside folds into the image under the bare
        // polynomial; here it is refused.
        let far = FloorPoint::new(2.6, 2.6);
        let in_camera = Vector3::new(2.6, -2.6, 2.0) / 2.0;
        let folded =
            cam.intrinsics().normalized_to_pixel(NormalizedPoint::new(in_camera.x, in_camera.y));
        assert!(cam.intrinsics().contains(folded), "test premise: {folded:?}");
        assert_eq!(cam.floor_to_pixel(far), None);
        assert!(cam.floor_to_pixel(FloorPoint::new(0.0, 0.0)).is_some());
    }

    #[test]
    fn a_fisheye_maps_like_its_camera_over_the_whole_image_and_its_footprint() {
        // The 147-degree lens of tests/lens_reference.rs.
        let mosaic_cam =
            assert_maps_like_its_camera(crate::calibration::testkit::fisheye_1280x960(0.021));
        // The corners are 74 degrees off axis (normalised radius 3.4): the
        // domain is 25 % beyond, and finite, since a fisheye is no identity.
        let r2 = mosaic_cam.max_normalized_radius2();
        assert!(r2.is_finite() && r2 > (1.2 * 3.4f64).powi(2), "{r2}");
    }

    #[test]
    fn a_rational_wide_angle_lens_maps_like_its_camera_over_the_whole_image() {
        use crate::lens::RationalPolynomial;
        // The 136-degree lens of tests/lens_reference.rs.
        assert_maps_like_its_camera(Intrinsics {
            width: 1280,
            height: 960,
            fx: 640.25,
            fy: 639.5,
            cx: 643.7,
            cy: 476.1,
            skew: 0.0,
            distortion: RationalPolynomial::wide_test_lens().into(),
        });
    }

    /// A camera of `intrinsics` 2.8 m up: its mosaic camera maps the floor
    /// point of every 32nd pixel (outer edges included) back to it within
    /// 1e-6 px, and its footprint's bounding box holds them all.
    fn assert_maps_like_its_camera(intrinsics: Intrinsics) -> MosaicCamera {
        let (w, h) = (intrinsics.width, intrinsics.height);
        let cam = camera(1.0, 2.0, 2.8, 0.3, [0.02, -0.01], intrinsics);
        let mosaic_cam = MosaicCamera::from_camera("c", &cam).unwrap();
        let footprint = mosaic_cam.footprint().unwrap();
        let b = footprint.bbox();
        let mut worst: f64 = 0.0;
        for v in (0..=h).step_by(32) {
            for u in (0..=w).step_by(32) {
                let pixel = PixelPoint::new(u as f64 - 0.5, v as f64 - 0.5);
                let floor = cam.pixel_to_plane(pixel, 0.0).unwrap();
                let got = mosaic_cam.floor_to_pixel(floor).unwrap();
                worst = worst.max((got.0 - pixel.0).norm());
                // To a centimetre: the polygon is straight between samples.
                assert!(
                    floor.0.x > b.min.0.x - 0.01
                        && floor.0.x < b.max.0.x + 0.01
                        && floor.0.y > b.min.0.y - 0.01
                        && floor.0.y < b.max.0.y + 0.01,
                    "{floor:?} outside {b:?}"
                );
            }
        }
        assert!(worst < 1e-6, "mosaic camera vs camera: {worst} px");
        mosaic_cam
    }

    #[test]
    fn border_distance_is_zero_on_the_pixel_edges() {
        let cam = MosaicCamera::from_camera(
            "c",
            &camera(0.0, 0.0, 2.0, 0.0, [0.0; 2], lens(100, 60, 80.0, PlumbBob::NONE)),
        )
        .unwrap();
        assert_eq!(cam.border_distance_px(PixelPoint::new(-0.5, 30.0)), 0.0);
        assert_eq!(cam.border_distance_px(PixelPoint::new(50.0, 59.5)), 0.0);
        assert_eq!(cam.border_distance_px(PixelPoint::new(10.0, 30.0)), 10.5);
        assert!(cam.border_distance_px(PixelPoint::new(101.0, 30.0)) < 0.0);
    }

    #[test]
    fn homography_only_camera_maps_like_its_homography() {
        let cam = camera(1.0, 2.0, 2.5, 0.4, [0.05, -0.03], lens(320, 240, 210.0, PlumbBob::NONE));
        let h = Homography::from_matrix(
            MosaicCamera::from_camera("p", &cam).unwrap().homography.undist_from_floor().matrix()
                * 3.0,
        );
        let fh = FloorHomography::new(h, None).unwrap();
        let mosaic_cam = MosaicCamera::from_floor_homography("h", &fh, 320, 240).unwrap();
        for (x, y) in [(1.0, 2.0), (0.5, 1.7), (1.6, 2.4)] {
            let p = FloorPoint::new(x, y);
            let want = cam.world_to_pixel(p.at_height(0.0)).unwrap();
            let got = mosaic_cam.floor_to_pixel(p).unwrap();
            assert!((got.0 - want.0).norm() < 1e-9, "{got:?} vs {want:?}");
        }
        assert!(MosaicCamera::from_floor_homography("h", &fh, 0, 240).is_err());
        let with_k = FloorHomography::new(h, Some(cam.intrinsics.clone())).unwrap();
        match MosaicCamera::from_floor_homography("h", &with_k, 640, 480) {
            Err(Error::MosaicCamera { camera, reason }) => {
                assert_eq!(camera, "h");
                assert!(reason.contains("640x480"), "{reason}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn calibrated_cameras_feed_the_mosaic_with_or_without_camera_info() {
        use crate::calibration::{calibrate_camera, FitOptions};
        use crate::rig::FloorReference;
        let truth = camera(1.5, 1.0, 2.6, 0.2, [0.02, -0.01], lens(320, 240, 220.0, barrel()));
        let mut points = Vec::new();
        for (du, dv) in [(0.1, 0.1), (0.5, 0.12), (0.9, 0.1), (0.12, 0.5), (0.55, 0.45)]
            .into_iter()
            .chain([(0.9, 0.55), (0.1, 0.9), (0.45, 0.88), (0.88, 0.9)])
        {
            let pixel = PixelPoint::new(du * 319.0, dv * 239.0);
            let world = truth.pixel_to_plane(pixel, 0.0).unwrap();
            points.push(FloorReference { world, pixel });
        }
        let options = FitOptions::default();
        let posed_fit =
            calibrate_camera("cam0", Some(&truth.intrinsics), &points, &options).unwrap();
        let posed = MosaicCamera::from_calibration(&posed_fit, 320, 240).unwrap();
        // Without camera_info the fit is a plain pixel homography: points
        // from a distortion-free twin of the camera, so it is exact.
        let plain_truth =
            Camera { intrinsics: lens(320, 240, 220.0, PlumbBob::NONE), pose: truth.pose };
        let plain_points: Vec<FloorReference> = points
            .iter()
            .map(|p| FloorReference {
                world: p.world,
                pixel: plain_truth.world_to_pixel(p.world.at_height(0.0)).unwrap(),
            })
            .collect();
        let plain = calibrate_camera("cam1", None, &plain_points, &options).unwrap();
        let plain_mosaic = MosaicCamera::from_calibration(&plain, 320, 240).unwrap();
        for p in &points {
            let got = posed.floor_to_pixel(p.world).unwrap();
            assert!((got.0 - p.pixel.0).norm() < 0.05, "posed: {got:?} vs {:?}", p.pixel);
            let want = plain_truth.world_to_pixel(p.world.at_height(0.0)).unwrap();
            let got = plain_mosaic.floor_to_pixel(p.world).unwrap();
            assert!((got.0 - want.0).norm() < 0.05, "plain: {got:?} vs {want:?}");
        }
        assert_eq!(plain_mosaic.max_normalized_radius2(), f64::INFINITY);
        // A homography-only camera takes the video's size; a posed one
        // must match its camera_info.
        let resized = MosaicCamera::from_calibration(&plain, 640, 480).unwrap();
        assert_eq!((resized.width_px(), resized.height_px()), (640, 480));
        let err = MosaicCamera::from_calibration(&posed_fit, 640, 480).unwrap_err();
        assert!(err.to_string().contains("cam0") && err.to_string().contains("320x240"), "{err}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn floor_to_pixel_equals_world_to_pixel(
            x in -1.0f64..5.0, y in -1.0f64..4.0, z in 1.8f64..4.0,
            yaw in -3.1f64..3.1, tx in -0.1f64..0.1, ty in -0.1f64..0.1,
            // Lenses that stay monotonic over the whole image: with k2 >= 0 and
            // f >= 350 px, k1 >= -0.1 keeps the fold outside the 640x480 image.
            f in 350.0f64..900.0, k1 in -0.1f64..0.05, k2 in 0.0f64..0.05,
            p1 in -0.002f64..0.002, p2 in -0.002f64..0.002,
            du in 0.0f64..1.0, dv in 0.0f64..1.0,
        ) {
            let k = lens(640, 480, f, PlumbBob { k1, k2, p1, p2, k3: 0.0 });
            let cam = camera(x, y, z, yaw, [tx, ty], k);
            let mosaic_cam = MosaicCamera::from_camera("c", &cam).unwrap();
            // A floor point that the camera sees at (du, dv) of its image.
            let pixel = PixelPoint::new(du * 639.0, dv * 479.0);
            let floor = cam.pixel_to_plane(pixel, 0.0).unwrap();
            let want = cam.world_to_pixel(floor.at_height(0.0)).unwrap();
            let got = mosaic_cam.floor_to_pixel(floor).unwrap();
            prop_assert!((got.0 - want.0).norm() < 1e-6, "{:?} vs {:?}", got, want);
            prop_assert!((got.0 - pixel.0).norm() < 1e-5);
            let layout = MosaicLayout::new(FloorPoint::new(x - 3.0, y + 2.0), 0.01, 600, 400).unwrap();
            let via_mosaic = mosaic_cam
                .normalized_from_mosaic(&layout)
                .apply(layout.floor_to_pixel(floor))
                .map(|n| cam.intrinsics.normalized_to_pixel(n))
                .unwrap();
            prop_assert!((via_mosaic.0 - want.0).norm() < 1e-6);
        }
    }
}
