//! Camera floor footprints: the region of a horizontal plane that a camera
//! sees, and the overlaps between cameras.
//!
//! A [`Footprint`] is the image border (the outer pixel edges, u from -0.5
//! to width - 0.5, v likewise) sampled every 16 px by default and mapped to
//! the plane z = h (default the floor, z = 0): a polygon of floor points.
//! Lens distortion bends the border, hence the dense sampling; between
//! samples the polygon is straight, so a curved edge is cut by at most
//! `step^2 * curvature / 8`, well under a millimetre at 16 px on the lenses
//! nadir meets.
//!
//! Overlaps ([`pairwise_overlaps`], [`covered_fractions`]) are integrated
//! on horizontal scan lines `row_step_m` apart (default 1 cm,
//! [`DEFAULT_ROW_STEP_M`]): exact along each line, sampled across lines, so
//! an area is off by at most about `perimeter * row_step_m / 2` (a few
//! square centimetres on a 2 m^2 overlap). No polygon clipping is needed
//! for the uses here (checking that neighbours overlap by 20 %, choosing a
//! hand-off region).

use crate::camera::Camera;
use crate::homography::FloorHomography;
use crate::points::{FloorPoint, PixelPoint};
use crate::Error;

/// Default spacing of border samples, pixels.
pub const DEFAULT_BORDER_STEP_PX: f64 = 16.0;
/// Default spacing of the scan lines that integrate overlaps, metres.
pub const DEFAULT_ROW_STEP_M: f64 = 0.01;

/// An axis-aligned box on a horizontal plane, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorBox {
    /// Smallest x and y.
    pub min: FloorPoint,
    /// Largest x and y.
    pub max: FloorPoint,
}

impl FloorBox {
    /// The smallest box holding `points`; `None` when there are none.
    pub fn around(points: &[FloorPoint]) -> Option<Self> {
        let first = points.first()?;
        let mut b = FloorBox { min: *first, max: *first };
        for p in points {
            b.min.0.x = b.min.0.x.min(p.0.x);
            b.min.0.y = b.min.0.y.min(p.0.y);
            b.max.0.x = b.max.0.x.max(p.0.x);
            b.max.0.y = b.max.0.y.max(p.0.y);
        }
        Some(b)
    }

    /// Whether the point is inside or on the edge.
    pub fn contains(&self, point: FloorPoint) -> bool {
        let p = point.0;
        p.x >= self.min.0.x && p.x <= self.max.0.x && p.y >= self.min.0.y && p.y <= self.max.0.y
    }

    /// The common part of two boxes, `None` when they are disjoint.
    pub fn intersection(&self, other: &FloorBox) -> Option<FloorBox> {
        let min = FloorPoint::new(self.min.0.x.max(other.min.0.x), self.min.0.y.max(other.min.0.y));
        let max = FloorPoint::new(self.max.0.x.min(other.max.0.x), self.max.0.y.min(other.max.0.y));
        (min.0.x < max.0.x && min.0.y < max.0.y).then_some(FloorBox { min, max })
    }

    /// Width along x, metres.
    pub fn width_m(&self) -> f64 {
        self.max.0.x - self.min.0.x
    }

    /// Depth along y, metres.
    pub fn depth_m(&self) -> f64 {
        self.max.0.y - self.min.0.y
    }
}

/// The region of the plane z = `height_m` that one camera sees.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    camera_name: String,
    height_m: f64,
    polygon: Vec<FloorPoint>,
    bbox: FloorBox,
}

impl Footprint {
    /// The footprint of a calibrated camera on the plane z = `height_m`,
    /// border sampled every [`DEFAULT_BORDER_STEP_PX`].
    pub fn from_camera(camera_name: &str, camera: &Camera, height_m: f64) -> Result<Self, Error> {
        Self::from_camera_with_step(camera_name, camera, height_m, DEFAULT_BORDER_STEP_PX)
    }

    /// Like [`Footprint::from_camera`] with border samples `step_px` apart.
    pub fn from_camera_with_step(
        camera_name: &str,
        camera: &Camera,
        height_m: f64,
        step_px: f64,
    ) -> Result<Self, Error> {
        let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
        Self::trace(camera_name, height_m, w, h, step_px, |p| camera.pixel_to_plane(p, height_m))
    }

    /// The floor (z = 0) footprint of a camera known only by its floor
    /// homography (no camera_info, so no other plane); the image size must
    /// come from the caller, for example from the video.
    pub fn from_homography(
        camera_name: &str,
        homography: &FloorHomography,
        width_px: u32,
        height_px: u32,
    ) -> Result<Self, Error> {
        Self::trace(camera_name, 0.0, width_px, height_px, DEFAULT_BORDER_STEP_PX, |p| {
            homography.pixel_to_floor(p)
        })
    }

    fn trace(
        camera_name: &str,
        height_m: f64,
        width_px: u32,
        height_px: u32,
        step_px: f64,
        pixel_to_plane: impl Fn(PixelPoint) -> Option<FloorPoint>,
    ) -> Result<Self, Error> {
        let fail = |reason: String| Error::Footprint { camera: camera_name.to_string(), reason };
        if width_px == 0 || height_px == 0 {
            return Err(fail(format!("image size {width_px} x {height_px} is empty")));
        }
        if !(step_px > 0.0 && step_px.is_finite()) {
            return Err(fail(format!("border step {step_px} px must be positive")));
        }
        let polygon = border_pixels(width_px, height_px, step_px)
            .into_iter()
            .map(|pixel| {
                pixel_to_plane(pixel).filter(|p| p.0.x.is_finite() && p.0.y.is_finite()).ok_or_else(
                    || {
                        fail(format!(
                            "border pixel ({:.1}, {:.1}) does not see the plane z = {height_m} m \
                             (it looks above the horizon)",
                            pixel.0.x, pixel.0.y
                        ))
                    },
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let bbox = FloorBox::around(&polygon).ok_or_else(|| fail("no border samples".into()))?;
        Ok(Self { camera_name: camera_name.to_string(), height_m, polygon, bbox })
    }

    /// The camera's name.
    pub fn camera_name(&self) -> &str {
        &self.camera_name
    }

    /// The plane this footprint lies on, metres above the floor.
    pub fn height_m(&self) -> f64 {
        self.height_m
    }

    /// The border polygon, in image-border order (top edge left to right,
    /// then right, bottom and left edges).
    pub fn polygon(&self) -> &[FloorPoint] {
        &self.polygon
    }

    /// The bounding box.
    pub fn bbox(&self) -> FloorBox {
        self.bbox
    }

    /// Whether the camera sees this point of the plane (even-odd rule).
    pub fn contains(&self, point: FloorPoint) -> bool {
        if !self.bbox.contains(point) {
            return false;
        }
        let (x, y) = (point.0.x, point.0.y);
        let mut inside = false;
        let n = self.polygon.len();
        for i in 0..n {
            let (a, b) = (self.polygon[i].0, self.polygon[(i + 1) % n].0);
            if (a.y > y) != (b.y > y) && x < a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y) {
                inside = !inside;
            }
        }
        inside
    }

    /// The area, square metres (shoelace formula; exact for the polygon).
    pub fn area_m2(&self) -> f64 {
        let n = self.polygon.len();
        let twice: f64 = (0..n)
            .map(|i| {
                let (a, b) = (self.polygon[i].0, self.polygon[(i + 1) % n].0);
                a.x * b.y - b.x * a.y
            })
            .sum();
        0.5 * twice.abs()
    }

    /// The x intervals inside the polygon on the line y = `y`, sorted.
    fn intervals_at(&self, y: f64) -> Vec<(f64, f64)> {
        let n = self.polygon.len();
        let mut crossings: Vec<f64> = (0..n)
            .filter_map(|i| {
                let (a, b) = (self.polygon[i].0, self.polygon[(i + 1) % n].0);
                ((a.y > y) != (b.y > y)).then(|| a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y))
            })
            .collect();
        crossings.sort_by(f64::total_cmp);
        crossings.chunks_exact(2).map(|c| (c[0], c[1])).collect()
    }
}

/// Border pixels, clockwise in the image, `step_px` apart at most, every
/// corner included exactly once.
fn border_pixels(width_px: u32, height_px: u32, step_px: f64) -> Vec<PixelPoint> {
    let (u0, v0, u1, v1) = (-0.5, -0.5, width_px as f64 - 0.5, height_px as f64 - 0.5);
    let corners = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)];
    let mut pixels = Vec::new();
    for k in 0..4 {
        let (a, b) = (corners[k], corners[(k + 1) % 4]);
        let length = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let segments = (length / step_px).ceil().max(1.0) as usize;
        for s in 0..segments {
            let t = s as f64 / segments as f64;
            pixels.push(PixelPoint::new(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
        }
    }
    pixels
}

/// The region that two footprints both see.
#[derive(Debug, Clone, PartialEq)]
pub struct Overlap {
    /// Index of the first footprint in the slice given.
    pub first: usize,
    /// Index of the second footprint (greater than `first`).
    pub second: usize,
    /// Area seen by both, square metres (scan-line integrated).
    pub area_m2: f64,
    /// Bounding box of the common region; `None` when it is empty.
    pub bbox: Option<FloorBox>,
    /// Scan-line spacing the area was integrated with, metres.
    pub row_step_m: f64,
    footprints: [Footprint; 2],
}

impl Overlap {
    /// Whether both cameras see the point.
    pub fn contains(&self, point: FloorPoint) -> bool {
        self.footprints.iter().all(|f| f.contains(point))
    }

    /// The fraction of the first footprint's area that the second sees.
    pub fn fraction_of_first(&self) -> f64 {
        fraction(self.area_m2, self.footprints[0].area_m2())
    }

    /// The fraction of the second footprint's area that the first sees.
    pub fn fraction_of_second(&self) -> f64 {
        fraction(self.area_m2, self.footprints[1].area_m2())
    }
}

fn fraction(part_m2: f64, whole_m2: f64) -> f64 {
    if whole_m2 > 0.0 {
        (part_m2 / whole_m2).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Scan lines: the y of each row over `[min_y, max_y]`, on a global grid
/// (multiples of `row_step_m` plus a half step) so that every pair is
/// integrated on the same lines.
fn scan_rows(min_y: f64, max_y: f64, row_step_m: f64) -> impl Iterator<Item = f64> {
    let first = (min_y / row_step_m - 0.5).ceil() as i64;
    let last = (max_y / row_step_m - 0.5).floor() as i64;
    (first..=last).map(move |k| (k as f64 + 0.5) * row_step_m)
}

fn intersect_intervals(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let (mut i, mut j, mut out) = (0, 0, Vec::new());
    while i < a.len() && j < b.len() {
        let lo = a[i].0.max(b[j].0);
        let hi = a[i].1.min(b[j].1);
        if lo < hi {
            out.push((lo, hi));
        }
        if a[i].1 < b[j].1 {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

/// The overlap of every pair of footprints (`first < second`), empty pairs
/// included (area 0, no bbox), integrated on scan lines `row_step_m` apart
/// ([`DEFAULT_ROW_STEP_M`] is a good choice; non-positive values fall back
/// to it).
pub fn pairwise_overlaps(footprints: &[Footprint], row_step_m: f64) -> Vec<Overlap> {
    let row_step_m =
        if row_step_m > 0.0 && row_step_m.is_finite() { row_step_m } else { DEFAULT_ROW_STEP_M };
    let mut overlaps = Vec::new();
    for i in 0..footprints.len() {
        for j in i + 1..footprints.len() {
            let (a, b) = (&footprints[i], &footprints[j]);
            let mut area_m2 = 0.0;
            let mut points = Vec::new();
            if let Some(common) = a.bbox.intersection(&b.bbox) {
                for y in scan_rows(common.min.0.y, common.max.0.y, row_step_m) {
                    for (lo, hi) in intersect_intervals(&a.intervals_at(y), &b.intervals_at(y)) {
                        area_m2 += (hi - lo) * row_step_m;
                        points.push(FloorPoint::new(lo, y - 0.5 * row_step_m));
                        points.push(FloorPoint::new(hi, y + 0.5 * row_step_m));
                    }
                }
            }
            overlaps.push(Overlap {
                first: i,
                second: j,
                area_m2,
                bbox: FloorBox::around(&points),
                row_step_m,
                footprints: [a.clone(), b.clone()],
            });
        }
    }
    overlaps
}

/// `fractions[i][j]`: the fraction of footprint i's area that footprint j
/// also sees (1 on the diagonal), from [`pairwise_overlaps`].
pub fn covered_fractions(footprints: &[Footprint], row_step_m: f64) -> Vec<Vec<f64>> {
    let n = footprints.len();
    let mut fractions = vec![vec![0.0; n]; n];
    for (i, row) in fractions.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for overlap in pairwise_overlaps(footprints, row_step_m) {
        fractions[overlap.first][overlap.second] = overlap.fraction_of_first();
        fractions[overlap.second][overlap.first] = overlap.fraction_of_second();
    }
    fractions
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::testkit::{ceiling_camera, lens_1280x720};
    use crate::camera::{CameraPose, Distortion, Intrinsics};
    use crate::points::WorldPoint;

    /// A distortion-free 640x480, f = 400 camera straight down at (x, y, 3):
    /// it sees a 4.8 m x 3.6 m rectangle of the floor.
    fn pinhole_at(x_m: f64, y_m: f64) -> Camera {
        let intrinsics = Intrinsics {
            width: 640,
            height: 480,
            fx: 400.0,
            fy: 400.0,
            cx: 319.5,
            cy: 239.5,
            skew: 0.0,
            distortion: Distortion::NONE,
        };
        Camera { intrinsics, pose: CameraPose::looking_down(WorldPoint::new(x_m, y_m, 3.0), 0.0) }
    }

    #[test]
    fn a_straight_down_pinhole_sees_a_rectangle() {
        let camera = pinhole_at(2.0, 1.0);
        let floor = Footprint::from_camera("cam0", &camera, 0.0).unwrap();
        assert!((floor.area_m2() - 4.8 * 3.6).abs() < 1e-9, "{}", floor.area_m2());
        let bbox = floor.bbox();
        assert!(
            (bbox.min.0.x - -0.4).abs() < 1e-9 && (bbox.max.0.y - 2.8).abs() < 1e-9,
            "{bbox:?}"
        );
        assert!(floor.contains(FloorPoint::new(2.0, 1.0)));
        assert!(floor.contains(FloorPoint::new(4.35, 2.75)));
        assert!(!floor.contains(FloorPoint::new(4.45, 1.0)));
        assert!(!floor.contains(FloorPoint::new(2.0, -0.85)));
        // At marker height the view is (3 - 0.2) / 3 as wide.
        let raised = Footprint::from_camera("cam0", &camera, 0.2).unwrap();
        let scale = 2.8 / 3.0;
        assert!((raised.area_m2() - 4.8 * 3.6 * scale * scale).abs() < 1e-9);
        assert_eq!(raised.height_m(), 0.2);
        // Border samples at most 16 px apart: 2 * (640 + 480) / 16 = 140.
        assert_eq!(floor.polygon().len(), 140);
    }

    #[test]
    fn the_homography_footprint_equals_the_camera_footprint_for_a_pinhole() {
        let camera = pinhole_at(2.0, 1.0);
        let points: Vec<crate::rig::FloorReference> =
            [(0.5, 0.2), (3.5, 0.1), (3.6, 2.0), (0.4, 2.2), (2.0, 1.1)]
                .iter()
                .map(|&(x, y)| {
                    let world = FloorPoint::new(x, y);
                    crate::rig::FloorReference {
                        world,
                        pixel: camera.plane_to_pixel(world, 0.0).unwrap(),
                    }
                })
                .collect();
        let h = FloorHomography::fit("cam0", None, &points).unwrap();
        let a = Footprint::from_homography("cam0", &h, 640, 480).unwrap();
        let b = Footprint::from_camera("cam0", &camera, 0.0).unwrap();
        assert!((a.area_m2() - b.area_m2()).abs() < 1e-6);
        for (p, q) in a.polygon().iter().zip(b.polygon()) {
            assert!(p.distance_m(*q) < 1e-6);
        }
    }

    #[test]
    fn dense_sampling_follows_a_distorted_border() {
        let camera = ceiling_camera(lens_1280x720(-0.3), 3.0);
        let coarse = Footprint::from_camera("cam0", &camera, 0.0).unwrap();
        let fine = Footprint::from_camera_with_step("cam0", &camera, 0.0, 1.0).unwrap();
        let relative = (coarse.area_m2() - fine.area_m2()).abs() / fine.area_m2();
        assert!(relative < 1e-3, "16 px vs 1 px border: relative area difference {relative}");
        // And a corner sample sits where the camera maps the corner.
        let corner = camera.pixel_to_plane(PixelPoint::new(-0.5, -0.5), 0.0).unwrap();
        assert!(coarse.polygon()[0].distance_m(corner) < 1e-12);
    }

    #[test]
    fn overlaps_of_side_by_side_cameras() {
        // Footprints x in [-0.4, 4.4] and [3.0, 7.8], y in [-0.8, 2.8] and
        // [-0.3, 3.3]: overlap 1.4 m x 3.1 m.
        let footprints = [
            Footprint::from_camera("a", &pinhole_at(2.0, 1.0), 0.0).unwrap(),
            Footprint::from_camera("b", &pinhole_at(5.4, 1.5), 0.0).unwrap(),
            Footprint::from_camera("c", &pinhole_at(20.0, 1.0), 0.0).unwrap(),
        ];
        let overlaps = pairwise_overlaps(&footprints, DEFAULT_ROW_STEP_M);
        assert_eq!(overlaps.len(), 3);
        let ab = &overlaps[0];
        assert_eq!((ab.first, ab.second), (0, 1));
        assert!((ab.area_m2 - 1.4 * 3.1).abs() < 1e-3 * 4.34, "{}", ab.area_m2);
        let bbox = ab.bbox.unwrap();
        assert!((bbox.min.0.x - 3.0).abs() < 1e-9 && (bbox.max.0.x - 4.4).abs() < 1e-9);
        assert!((bbox.min.0.y - -0.3).abs() < 0.011 && (bbox.max.0.y - 2.8).abs() < 0.011);
        assert!(ab.contains(FloorPoint::new(3.5, 1.0)));
        assert!(!ab.contains(FloorPoint::new(2.5, 1.0)));
        assert!(!ab.contains(FloorPoint::new(3.5, -0.5)));
        assert!((ab.fraction_of_first() - 4.34 / 17.28).abs() < 1e-3);
        // Disjoint pairs are listed, empty.
        assert_eq!(overlaps[1].area_m2, 0.0);
        assert!(overlaps[1].bbox.is_none());
        let fractions = covered_fractions(&footprints, DEFAULT_ROW_STEP_M);
        assert_eq!(fractions[0][0], 1.0);
        assert!((fractions[1][0] - 4.34 / 17.28).abs() < 1e-3);
        assert_eq!(fractions[2][0], 0.0);
    }

    #[test]
    fn scan_line_area_converges_on_a_tilted_camera() {
        let a = ceiling_camera(lens_1280x720(-0.05), 3.0);
        let mut b = a.clone();
        b.pose = CameraPose::looking_down_tilted(WorldPoint::new(5.0, 2.0, 3.1), 1.0, 0.02, 0.05);
        let footprints = [
            Footprint::from_camera("a", &a, 0.2).unwrap(),
            Footprint::from_camera("b", &b, 0.2).unwrap(),
        ];
        let coarse = pairwise_overlaps(&footprints, 0.01)[0].area_m2;
        let fine = pairwise_overlaps(&footprints, 0.0005)[0].area_m2;
        assert!(fine > 1.0, "the cameras overlap: {fine} m^2");
        assert!((coarse - fine).abs() < 0.005 * fine, "{coarse} vs {fine}");
    }

    #[test]
    fn a_camera_seeing_the_horizon_has_no_footprint() {
        let mut camera = pinhole_at(0.0, 0.0);
        // Tilted 80 degrees: the top of the image looks above the horizon.
        camera.pose =
            CameraPose::looking_down_tilted(WorldPoint::new(0.0, 0.0, 3.0), 0.0, 1.4, 0.0);
        let err = Footprint::from_camera("cam5", &camera, 0.0).unwrap_err();
        assert!(err.to_string().contains("cam5") && err.to_string().contains("horizon"), "{err}");
    }
}
