//! Blob tables from rendered truth, for tests, benches and simulators.
//!
//! A [`CellCanvas`] is a camera's classification grid (one cell per
//! `cell_size_px` block of luma pixels, as the detection stage sees it).
//! Paint world polygons, markers and beacons onto it through a camera
//! model, later paint over earlier (a robot's body hides the floor), then
//! [`CellCanvas::blob_table`] finds the 4-connected components of equal
//! class and accumulates their exact moments. A cell takes the class of
//! the polygon that contains its centre (luma pixel c*i + (c-1)/2).
//!
//! Edges are subdivided in the world before projection, so lens
//! distortion bends long edges as it would in a real image.

use nadir_stitching::rig::{Beacon, Colour, Marker};
use nadir_stitching::{Camera, Distortion, FloorPoint, Intrinsics, PixelPoint, WorldPoint};
use nalgebra::Vector3;

use crate::blob::{Blob, BlobTable};

/// Longest world edge projected as one straight image segment, metres.
const MAX_SEGMENT_M: f64 = 0.02;

/// One camera's classification grid; `None` is background.
#[derive(Debug, Clone, PartialEq)]
pub struct CellCanvas {
    width_cells: u32,
    height_cells: u32,
    cell_size_px: u32,
    cells: Vec<Option<Colour>>,
    /// Printed tags painted whole into the image, decoded as a detector would.
    tags: Vec<crate::TagSighting>,
}

impl CellCanvas {
    /// An empty grid for an image of `width_px` x `height_px` luma pixels.
    /// A zero cell size is taken as 1.
    pub fn new(width_px: u32, height_px: u32, cell_size_px: u32) -> Self {
        let cell_size_px = cell_size_px.max(1);
        let width_cells = width_px.div_ceil(cell_size_px);
        let height_cells = height_px.div_ceil(cell_size_px);
        Self {
            width_cells,
            height_cells,
            cell_size_px,
            cells: vec![None; width_cells as usize * height_cells as usize],
            tags: Vec::new(),
        }
    }

    /// An empty grid of the camera's image size.
    pub fn for_camera(camera: &Camera, cell_size_px: u32) -> Self {
        Self::new(camera.intrinsics.width, camera.intrinsics.height, cell_size_px)
    }

    /// The class of cell (i, j); `None` for background or outside the grid.
    pub fn class_at(&self, i: u32, j: u32) -> Option<Colour> {
        if i >= self.width_cells || j >= self.height_cells {
            return None;
        }
        self.cells[(j * self.width_cells + i) as usize]
    }

    /// Sets every cell whose centre lies inside the polygon (even-odd rule,
    /// raw pixel corners) to `class`.
    pub fn fill_polygon(&mut self, corners: &[PixelPoint], class: Option<Colour>) {
        if corners.len() < 3 || corners.iter().any(|p| !p.0.x.is_finite() || !p.0.y.is_finite()) {
            return;
        }
        let c = f64::from(self.cell_size_px);
        let offset = (c - 1.0) / 2.0;
        let (mut lo_u, mut lo_v, mut hi_u, mut hi_v) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in corners {
            lo_u = lo_u.min(p.0.x);
            lo_v = lo_v.min(p.0.y);
            hi_u = hi_u.max(p.0.x);
            hi_v = hi_v.max(p.0.y);
        }
        // Cell index range whose centres can fall inside, clipped to the grid.
        let to_range = |lo: f64, hi: f64, n: u32| -> Option<(u32, u32)> {
            let first = ((lo - offset) / c).ceil().max(0.0);
            let last = ((hi - offset) / c).floor().min(f64::from(n) - 1.0);
            (first <= last).then_some((first as u32, last as u32))
        };
        let (Some((i0, i1)), Some((j0, j1))) =
            (to_range(lo_u, hi_u, self.width_cells), to_range(lo_v, hi_v, self.height_cells))
        else {
            return;
        };
        // Scanline even-odd fill: a cell centre is inside when it lies in
        // [x_2k, x_2k+1) of its row's sorted edge crossings.
        let mut crossings = Vec::new();
        for j in j0..=j1 {
            let v = c * f64::from(j) + offset;
            crossings.clear();
            let mut previous = corners[corners.len() - 1].0;
            for corner in corners {
                let p = corner.0;
                if (p.y > v) != (previous.y > v) {
                    crossings.push(p.x + (v - p.y) * (previous.x - p.x) / (previous.y - p.y));
                }
                previous = p;
            }
            crossings.sort_by(f64::total_cmp);
            for pair in crossings.chunks_exact(2) {
                let first = ((pair[0] - offset) / c).ceil().max(f64::from(i0));
                let end = ((pair[1] - offset) / c).ceil().min(f64::from(i1) + 1.0);
                let row = (j * self.width_cells) as usize;
                for i in (first as u32)..(end.max(first) as u32) {
                    self.cells[row + i as usize] = class;
                }
            }
        }
    }

    /// The 4-connected components of equal class as a blob table for rig
    /// camera index `camera`.
    pub fn blob_table(&self, camera: usize) -> BlobTable {
        let (w, h) = (self.width_cells, self.height_cells);
        let mut seen = vec![false; self.cells.len()];
        let mut blobs = Vec::new();
        let mut stack = Vec::new();
        let mut cells = Vec::new();
        for start in 0..self.cells.len() {
            let Some(class) = self.cells[start] else { continue };
            if seen[start] {
                continue;
            }
            seen[start] = true;
            stack.push(start);
            cells.clear();
            while let Some(index) = stack.pop() {
                let (i, j) = (index as u32 % w, index as u32 / w);
                cells.push((i, j));
                let neighbours = [
                    (i > 0).then(|| index - 1),
                    (i + 1 < w).then(|| index + 1),
                    (j > 0).then(|| index - w as usize),
                    (j + 1 < h).then(|| index + w as usize),
                ];
                for n in neighbours.into_iter().flatten() {
                    if !seen[n] && self.cells[n] == Some(class) {
                        seen[n] = true;
                        stack.push(n);
                    }
                }
            }
            blobs.extend(Blob::from_cells(class, self.cell_size_px, &cells));
        }
        BlobTable {
            camera,
            cell_size_px: self.cell_size_px,
            width_cells: w,
            height_cells: h,
            blobs,
            capture_t_s: None,
            tags: self.tags.clone(),
        }
    }
}

/// The tests' ceiling camera intrinsics: 640x480, f = 420 px, principal
/// point at the image centre, with `distortion` (6.2 mm per pixel on a
/// marker plane 2.6 m away). Override fields with `..` where a test needs.
pub fn test_intrinsics(distortion: impl Into<Distortion>) -> Intrinsics {
    Intrinsics {
        width: 640,
        height: 480,
        fx: 420.0,
        fy: 420.0,
        cx: 319.5,
        cy: 239.5,
        skew: 0.0,
        distortion: distortion.into(),
    }
}

/// Paints a polygon lying in the world plane z = `height_m` (corners in
/// order). Returns false, painting nothing, when a corner does not project
/// (behind the camera).
pub fn paint_plane_polygon(
    canvas: &mut CellCanvas,
    camera: &Camera,
    corners: &[FloorPoint],
    height_m: f64,
    class: Option<Colour>,
) -> bool {
    let corners: Vec<WorldPoint> = corners.iter().map(|c| c.at_height(height_m)).collect();
    paint_world_polygon(canvas, camera, &corners, class)
}

fn paint_world_polygon(
    canvas: &mut CellCanvas,
    camera: &Camera,
    corners: &[WorldPoint],
    class: Option<Colour>,
) -> bool {
    let mut pixels = Vec::new();
    for (k, a) in corners.iter().enumerate() {
        let b = corners[(k + 1) % corners.len()];
        let steps = ((b.0 - a.0).norm() / MAX_SEGMENT_M).ceil().max(1.0) as usize;
        for step in 0..steps {
            let t = step as f64 / steps as f64;
            let point = WorldPoint(a.0 + (b.0 - a.0) * t);
            let Some(pixel) = camera.world_to_pixel(point) else { return false };
            pixels.push(pixel);
        }
    }
    canvas.fill_polygon(&pixels, class);
    true
}

/// A rectangle centred at `centre`, `length_m` along `heading_rad` and
/// `width_m` across, corners counter-clockwise.
pub fn rectangle(
    centre: FloorPoint,
    heading_rad: f64,
    length_m: f64,
    width_m: f64,
) -> [FloorPoint; 4] {
    let (s, c) = heading_rad.sin_cos();
    let along = nalgebra::Vector2::new(c, s) * (length_m / 2.0);
    let across = nalgebra::Vector2::new(-s, c) * (width_m / 2.0);
    let p = centre.0;
    [
        FloorPoint(p + along - across),
        FloorPoint(p + along + across),
        FloorPoint(p - along + across),
        FloorPoint(p - along - across),
    ]
}

/// A disc in the horizontal plane through `centre` as a polygon.
fn disc(centre: WorldPoint, radius_m: f64) -> Vec<WorldPoint> {
    (0..64)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 64.0;
            WorldPoint(centre.0 + Vector3::new(radius_m * a.cos(), radius_m * a.sin(), 0.0))
        })
        .collect()
}

/// Paints a robot's marker with its centre at `centre` (floor x, y; the
/// marker's own height) and heading `heading_rad`, on a black margin of a
/// quarter tag (strip) or a quarter radius (rings) that hides what lies
/// beneath.
pub fn paint_marker(
    canvas: &mut CellCanvas,
    camera: &Camera,
    marker: &Marker,
    centre: FloorPoint,
    heading_rad: f64,
) {
    match marker {
        Marker::Strip { code, side_m, pitch_m, height_m } => {
            let n = code.len() as f64;
            let length_m = (n - 1.0) * pitch_m + side_m;
            let margin = rectangle(centre, heading_rad, length_m + side_m / 2.0, side_m * 1.5);
            paint_plane_polygon(canvas, camera, &margin, *height_m, None);
            let forward = nalgebra::Vector2::new(heading_rad.cos(), heading_rad.sin());
            for (k, colour) in code.iter().enumerate() {
                let offset_m = ((n - 1.0) / 2.0 - k as f64) * pitch_m;
                let tag_centre = FloorPoint(centre.0 + forward * offset_m);
                let tag = rectangle(tag_centre, heading_rad, *side_m, *side_m);
                paint_plane_polygon(canvas, camera, &tag, *height_m, Some(*colour));
            }
        }
        Marker::Rings { code, radius_m, height_m } => {
            paint_rings(canvas, camera, centre.at_height(*height_m), *radius_m, code, true);
        }
        // Black and white: no colour cells; decoded where it is whole.
        Marker::Tag { code, size_m, height_m } => {
            let square = rectangle(centre, heading_rad, *size_m, *size_m);
            paint_plane_polygon(canvas, camera, &square, *height_m, None);
            if let Some(sighting) =
                tag_sighting(camera, code, (centre, heading_rad), (*size_m, *height_m))
            {
                canvas.tags.push(sighting);
            }
        }
    }
}

/// What a detector reports of a printed tag of edge `size_m` at `height_m`
/// centred at `centre`, its top edge towards `heading_rad`: its corners
/// through the lens, `None` unless all four are inside the image.
pub fn tag_sighting(
    camera: &Camera,
    code: &nadir_stitching::rig::TagCode,
    (centre, heading_rad): (FloorPoint, f64),
    (size_m, height_m): (f64, f64),
) -> Option<crate::TagSighting> {
    let mut corners_px = [[0.0; 2]; 4];
    for (corner, p) in corners_px.iter_mut().zip(crate::print_corners(centre, heading_rad, size_m))
    {
        let pixel = camera.world_to_pixel(WorldPoint::new(p.0.x, p.0.y, height_m))?;
        if !camera.intrinsics.contains(pixel) {
            return None;
        }
        *corner = [pixel.0.x, pixel.0.y];
    }
    Some(crate::TagSighting { code: code.clone(), corners_px })
}

/// Paints a fixed ceiling beacon (for a camera looking up at it).
pub fn paint_beacon(canvas: &mut CellCanvas, camera: &Camera, beacon: &Beacon) {
    paint_rings(canvas, camera, beacon.centre, beacon.radius_m, &beacon.code, true);
}

fn paint_rings(
    canvas: &mut CellCanvas,
    camera: &Camera,
    centre: WorldPoint,
    radius_m: f64,
    code: &[Colour],
    margin: bool,
) {
    if margin {
        paint_world_polygon(canvas, camera, &disc(centre, radius_m * 1.25), None);
    }
    for (k, colour) in code.iter().take(3).enumerate() {
        let radius = radius_m * (3 - k) as f64 / 3.0;
        paint_world_polygon(canvas, camera, &disc(centre, radius), Some(*colour));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nadir_stitching::{CameraPose, Intrinsics, PlumbBob};

    fn camera() -> Camera {
        Camera {
            intrinsics: Intrinsics {
                width: 320,
                height: 240,
                fx: 210.0,
                fy: 210.0,
                cx: 159.5,
                cy: 119.5,
                skew: 0.0,
                distortion: PlumbBob::NONE.into(),
            },
            pose: CameraPose::looking_down(WorldPoint::new(0.0, 0.0, 2.2), 0.0),
        }
    }

    #[test]
    fn a_square_becomes_one_blob_with_the_expected_moments() {
        let mut canvas = CellCanvas::new(40, 30, 2);
        // Pixels 10..=19 x 6..=13: cells whose centres 2i + 0.5 lie in (9.7, 19.8).
        let corners = [(9.7, 5.7), (19.8, 5.7), (19.8, 13.8), (9.7, 13.8)]
            .map(|(u, v)| PixelPoint::new(u, v));
        canvas.fill_polygon(&corners, Some(Colour::Green));
        let table = canvas.blob_table(3);
        assert_eq!(table.camera, 3);
        assert_eq!((table.width_cells, table.height_cells), (20, 15));
        assert_eq!(table.blobs.len(), 1);
        let blob = table.blobs[0];
        assert_eq!(
            (blob.bbox.min_i, blob.bbox.max_i, blob.bbox.min_j, blob.bbox.max_j),
            (5, 9, 3, 6)
        );
        let c = blob.centroid_px(2);
        assert_eq!((c.0.x, c.0.y), (14.5, 9.5));
        assert_eq!(table.check(), Ok(()));
    }

    #[test]
    fn equal_classes_that_touch_merge_and_different_ones_do_not() {
        let mut canvas = CellCanvas::new(40, 20, 2);
        let rect = |u0: f64, u1: f64| {
            [(u0, 2.0), (u1, 2.0), (u1, 12.0), (u0, 12.0)].map(|(u, v)| PixelPoint::new(u, v))
        };
        canvas.fill_polygon(&rect(2.0, 10.0), Some(Colour::Red));
        canvas.fill_polygon(&rect(10.0, 18.0), Some(Colour::Red));
        canvas.fill_polygon(&rect(18.0, 26.0), Some(Colour::Blue));
        let table = canvas.blob_table(0);
        assert_eq!(table.blobs.len(), 2);
        let classes: Vec<Colour> = table.blobs.iter().map(|b| b.class).collect();
        assert!(classes.contains(&Colour::Red) && classes.contains(&Colour::Blue));
    }

    #[test]
    fn a_marker_projects_where_the_camera_says() {
        let camera = camera();
        let marker = Marker::Strip {
            code: vec![Colour::Red, Colour::Green, Colour::Blue],
            side_m: 0.08,
            pitch_m: 0.08,
            height_m: 0.2,
        };
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        paint_marker(&mut canvas, &camera, &marker, FloorPoint::new(0.1, -0.2), 0.3);
        let table = canvas.blob_table(0);
        assert_eq!(table.blobs.len(), 3);
        let green = table.blobs.iter().find(|b| b.class == Colour::Green).unwrap();
        let expected = camera.world_to_pixel(WorldPoint::new(0.1, -0.2, 0.2)).unwrap();
        assert!((green.centroid_px(2).0 - expected.0).norm() < 0.5);
        // A tag of 8 cm at 2 m distance and f = 210 px: 8.4 px, about 70 px^2.
        let area = green.area_px2(2);
        assert!((50.0..100.0).contains(&area), "{area}");
    }
}
