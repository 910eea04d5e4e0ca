//! Printed tags (AprilTag, ArUco, QR) seen by a ceiling camera, carried
//! onto the plane of the print.
//!
//! The detection stage reports each decoded code with the four corners of
//! its outer black square in raw pixels ([`TagSighting`]). Each corner's
//! ray is intersected with the plane z = h of the robot's print, so lens
//! distortion and perspective are the camera model's, as for colour
//! markers. The centre is where the diagonals cross on that plane (the
//! centre of a square, whatever the perspective); the heading points from
//! the bottom edge to the top edge, averaged with the left-to-right edges
//! turned a quarter (markers.md: the top edge is towards the robot's
//! front). A sighting whose square on the plane is not the fleet's size
//! (within [`SIZE_TOLERANCE`]), is mirrored, or is far from square (its
//! sides' ratio beyond the same tolerance, its diagonals' beyond 1.3) is
//! dropped: a code printed at another size or height is another robot's.

use nadir_stitching::rig::TagCode;
use nadir_stitching::{FloorPoint, PixelPoint};
use nalgebra::Vector2;

use crate::fusion::Observation;
use crate::observe::Precision;
use crate::CeilingCamera;

/// The corners of a print of edge `size_m` centred at `centre` and turned
/// to `heading_rad`, on its own plane: top-left, top-right, bottom-right,
/// bottom-left seen from above (the sightings' order), the top forward and
/// the print's left the robot's left.
pub fn print_corners(centre: FloorPoint, heading_rad: f64, size_m: f64) -> [FloorPoint; 4] {
    let forward = Vector2::new(heading_rad.cos(), heading_rad.sin());
    let left = Vector2::new(-forward.y, forward.x);
    let half = size_m / 2.0;
    [(half, half), (half, -half), (-half, -half), (-half, half)].map(|(f, l)| {
        let p = centre.0 + forward * f + left * l;
        FloorPoint::new(p.x, p.y)
    })
}

/// A printed code the detection stage decoded in one frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TagSighting {
    /// What it encodes.
    pub code: TagCode,
    /// Corners of the outer black square (QR: of the symbol), raw pixels
    /// (markers.md: the top-left pixel's centre is (0, 0)), in the order of
    /// the code's reference image: top-left, top-right, bottom-right,
    /// bottom-left.
    pub corners_px: [[f64; 2]; 4],
}

/// Accepted relative difference of the seen edge length from the fleet's.
pub const SIZE_TOLERANCE: f64 = 0.25;
/// Accepted ratio of the two diagonals (a square's is 1).
const DIAGONAL_RATIO: f64 = 1.3;
/// The centre's error against a blob centroid's, as a factor. Its corners
/// are fitted along whole edges and their own noise is small (0.1 px on
/// rendered tags); what is left is mostly calibration, as for a blob.
const CENTRE_SIGMA_FACTOR: f64 = 1.0;
/// The heading's error against what the centre's sigma over the edge
/// would give, as a factor: the corners' own errors are small, and what
/// calibration adds moves both edges of the square alike. Measured
/// (`--calib-noise`, seed 7, one build), heading p95 at factors 1 / 0.7 /
/// 0.5 / 0.35: QR codes across a gap 0.84 / 0.72 / 0.70 / 0.73 degrees;
/// at 1 / 0.7 / 0.5, AprilTags across a seam 0.38 / 0.36 / 0.36 degrees.
/// Where it is too small the filter follows each sighting's noise.
const HEADING_SIGMA_FACTOR: f64 = 0.5;

/// The observation of `robot` from one sighting of its tag of edge
/// `size_m` printed at `height_m`; `None` when the camera cannot see that
/// plane there or the square is not the fleet's (module doc).
pub(crate) fn observe(
    sighting: &TagSighting,
    robot: usize,
    camera_index: usize,
    camera: &CeilingCamera,
    (size_m, height_m): (f64, f64),
    precision: &Precision,
) -> Option<Observation> {
    let mut corners = [Vector2::zeros(); 4];
    for (corner, pixel) in corners.iter_mut().zip(sighting.corners_px) {
        *corner = camera.pixel_to_plane(PixelPoint::new(pixel[0], pixel[1]), height_m)?.0.coords;
    }
    let [top_left, top_right, bottom_right, bottom_left] = corners;
    let centre = diagonals_cross(top_left, bottom_right, top_right, bottom_left)?;
    let up = (top_left - bottom_left) + (top_right - bottom_right);
    let right = (top_right - top_left) + (bottom_right - bottom_left);
    // Seen from above, the print's right is the robot's right: a quarter
    // turn anticlockwise of it points forward, as `up` does. A mirrored
    // square (or a corner order gone wrong) has them opposed.
    let forward_from_right = Vector2::new(-right.y, right.x);
    if up.dot(&forward_from_right) <= 0.0 {
        return None;
    }
    let edge_m = 0.25 * (up.norm() + right.norm());
    if ((edge_m - size_m) / size_m).abs() > SIZE_TOLERANCE {
        return None;
    }
    // A rectangle or trapezoid has equal diagonals: its sides tell it.
    let (tall, wide) = (up.norm(), right.norm());
    if (tall / wide - 1.0).abs() > SIZE_TOLERANCE {
        return None;
    }
    let diagonals = ((bottom_right - top_left).norm(), (bottom_left - top_right).norm());
    if diagonals.0.max(diagonals.1) > DIAGONAL_RATIO * diagonals.0.min(diagonals.1) {
        return None;
    }
    let forward = up.normalize() + forward_from_right.normalize();
    let heading_rad = forward.y.atan2(forward.x);

    let centre_px = {
        let sum = sighting.corners_px.iter().fold([0.0; 2], |s, c| [s[0] + c[0], s[1] + c[1]]);
        PixelPoint::new(sum[0] / 4.0, sum[1] / 4.0)
    };
    let metres_per_px = camera.metres_per_pixel_at(centre_px, height_m)?;
    let sigma_m = CENTRE_SIGMA_FACTOR * precision.sigma_m(camera, centre_px, metres_per_px);
    // The heading's lever is the edge: two edges of two corners each.
    let heading_sigma_rad = HEADING_SIGMA_FACTOR * sigma_m / edge_m;
    Some(Observation {
        robot,
        camera: camera_index,
        centre: FloorPoint::new(centre.x, centre.y),
        sigma_m,
        heading: Some((heading_rad, heading_sigma_rad)),
        from_marker: true,
        heading_lead_s: 0.0,
    })
}

/// Where segment a0-a1 crosses segment b0-b1; `None` if they are parallel
/// or cross outside either (no square).
fn diagonals_cross(
    a0: Vector2<f64>,
    a1: Vector2<f64>,
    b0: Vector2<f64>,
    b1: Vector2<f64>,
) -> Option<Vector2<f64>> {
    let (da, db) = (a1 - a0, b1 - b0);
    let denominator = da.x * db.y - da.y * db.x;
    if denominator.abs() < 1e-12 * da.norm_squared().max(db.norm_squared()) {
        return None;
    }
    let w = b0 - a0;
    let s = (w.x * db.y - w.y * db.x) / denominator;
    let t = (w.x * da.y - w.y * da.x) / denominator;
    ((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t)).then(|| a0 + da * s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::test_intrinsics;
    use nadir_stitching::rig::AprilFamily;
    use nadir_stitching::{Camera, CameraPose, PlumbBob, WorldPoint};

    fn corners_of(
        camera: &Camera,
        (x, y, heading): (f64, f64, f64),
        (size, h): (f64, f64),
    ) -> [[f64; 2]; 4] {
        let code = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 3 };
        let at = (FloorPoint::new(x, y), heading);
        crate::synth::tag_sighting(camera, &code, at, (size, h)).expect("in view").corners_px
    }

    fn setup() -> (Camera, Precision) {
        let camera = Camera {
            intrinsics: test_intrinsics(PlumbBob { k1: -0.2, k2: 0.03, p1: 0.0, p2: 0.0, k3: 0.0 }),
            pose: CameraPose::looking_down_tilted(WorldPoint::new(1.0, 1.0, 2.8), 0.4, 0.04, -0.02),
        };
        (camera, Precision { centroid_sigma_px: 0.3, edge_sigma_gain: 1.0 })
    }

    fn sighting(corners_px: [[f64; 2]; 4]) -> TagSighting {
        TagSighting { code: TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 3 }, corners_px }
    }

    #[test]
    fn centre_and_heading_come_back_through_the_lens_at_the_prints_height() {
        let (camera, precision) = setup();
        let model = CeilingCamera::from(camera.clone());
        for (x, y, heading) in [(1.0, 1.0, 0.0), (1.9, 0.3, 2.0), (0.2, 1.7, -2.9), (1.4, 1.4, 1.0)]
        {
            let corners = corners_of(&camera, (x, y, heading), (0.1, 0.2));
            let seen = observe(&sighting(corners), 4, 1, &model, (0.1, 0.2), &precision).unwrap();
            assert!(seen.centre.distance_m(FloorPoint::new(x, y)) < 1e-6, "{seen:?}");
            let (seen_heading, sigma) = seen.heading.unwrap();
            assert!(crate::wrap_angle(seen_heading - heading).abs() < 1e-6);
            assert!(sigma > 0.0 && sigma < 0.05 && seen.sigma_m < 0.01, "{seen:?}");
            assert_eq!((seen.robot, seen.camera, seen.from_marker), (4, 1, true));
        }
    }

    #[test]
    fn wrong_size_wrong_height_mirrored_or_skewed_squares_are_dropped() {
        let (camera, precision) = setup();
        let model = CeilingCamera::from(camera.clone());
        let pose = (1.2, 0.9, 0.7);
        let observe = |corners| observe(&sighting(corners), 0, 0, &model, (0.1, 0.2), &precision);
        assert!(observe(corners_of(&camera, pose, (0.1, 0.2))).is_some());
        // Printed at 0.16 m, or lying on the floor.
        assert!(observe(corners_of(&camera, pose, (0.16, 0.2))).is_none());
        assert!(observe(corners_of(&camera, pose, (0.1, 0.0))).is_some_and(|o| {
            // 2.6 against 2.8 m from the camera: 8 % larger, within tolerance.
            o.centre.distance_m(FloorPoint::new(1.2, 0.9)) > 0.005
        }));
        assert!(observe(corners_of(&camera, pose, (0.1, -1.2))).is_none());
        // A 0.125 x 0.08 m rectangle: its mean edge is 0.1 m and its
        // diagonals are equal; its sides are not.
        let (forward, left) =
            (Vector2::new(0.7f64.cos(), 0.7f64.sin()), Vector2::new(-0.7f64.sin(), 0.7f64.cos()));
        let rectangle =
            [(0.0625, 0.04), (0.0625, -0.04), (-0.0625, -0.04), (-0.0625, 0.04)].map(|(f, l)| {
                let p = Vector2::new(1.2, 0.9) + forward * f + left * l;
                let pixel = camera.world_to_pixel(WorldPoint::new(p.x, p.y, 0.2)).unwrap();
                [pixel.0.x, pixel.0.y]
            });
        assert!(observe(rectangle).is_none());
        let mut mirrored = corners_of(&camera, pose, (0.1, 0.2));
        mirrored.swap(0, 1);
        mirrored.swap(2, 3);
        assert!(observe(mirrored).is_none());
        let mut skewed = corners_of(&camera, pose, (0.1, 0.2));
        // One corner pulled out along its diagonal: a kite, not a square.
        let [a, c] = [skewed[0], skewed[2]];
        skewed[0] = [a[0] + 0.5 * (a[0] - c[0]), a[1] + 0.5 * (a[1] - c[1])];
        assert!(observe(skewed).is_none());
    }

    #[test]
    fn a_mixed_fleet_is_tracked_each_robot_by_its_own_family() {
        use crate::synth::{paint_marker, CellCanvas};
        use crate::{CameraMount, CameraView, FrameSet, RigView, Tracker, TrackerConfig};
        use nadir_stitching::rig::{Colour, Marker, Robot};
        let (camera, _) = setup();
        let strip = Marker::Strip {
            code: vec![Colour::Red, Colour::Green, Colour::Blue],
            side_m: 0.08,
            pitch_m: 0.08,
            height_m: 0.2,
        };
        let tag = |id| Marker::Tag {
            code: TagCode::AprilTag { family: AprilFamily::Tag36h11, id },
            size_m: 0.1,
            height_m: 0.25,
        };
        let fleet = [("amr-01", strip), ("amr-02", tag(3)), ("amr-03", tag(4))];
        let rig = RigView {
            cameras: vec![CameraView {
                name: "cam0".into(),
                mount: CameraMount::Ceiling(camera.clone().into()),
            }],
            fleet: fleet
                .iter()
                .map(|(id, marker)| Robot { id: id.to_string(), marker: marker.clone() })
                .collect(),
            beacons: vec![],
        };
        let mut tracker = Tracker::new(rig, TrackerConfig::default()).unwrap();
        for frame in 0..10u32 {
            let t = f64::from(frame) / 30.0;
            let poses =
                [(0.6 + 0.5 * t, 0.6, 0.3), (1.3, 1.4 - 0.4 * t, 2.0 + t), (1.6, 0.5, -1.0)];
            let mut canvas = CellCanvas::for_camera(&camera, 2);
            // amr-03's tag is painted at the wrong size: never its pose.
            for ((_, marker), (x, y, heading)) in fleet.iter().zip(poses) {
                let marker = match marker {
                    Marker::Tag { code, height_m, .. } if code == tag(4).tag().unwrap() => {
                        Marker::Tag { code: code.clone(), size_m: 0.2, height_m: *height_m }
                    }
                    other => other.clone(),
                };
                paint_marker(&mut canvas, &camera, &marker, FloorPoint::new(x, y), heading);
            }
            let set =
                FrameSet { t_s: t, frame: u64::from(frame), tables: vec![canvas.blob_table(0)] };
            let lines = tracker.process(&set).unwrap();
            assert_eq!(lines.len(), 2, "frame {frame}: {lines:?}");
            for (line, (id, code, (x, y, heading))) in
                lines.iter().zip([("amr-01", "RGB", poses[0]), ("amr-02", "36h11:3", poses[1])])
            {
                assert_eq!((line.id.as_deref(), line.code.as_deref()), (Some(id), Some(code)));
                assert!(
                    FloorPoint::new(line.x_m, line.y_m).distance_m(FloorPoint::new(x, y)) < 0.01
                );
                assert!(crate::wrap_angle(line.heading_rad.unwrap() - heading).abs() < 0.05);
            }
        }
    }
}
