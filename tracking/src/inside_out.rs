//! Inside-out localisation: a camera carried by a robot looks up at the
//! rig's fixed rings beacons and gives the robot's pose.
//!
//! Conventions (rig.md, `mount`): the optical axis points straight up,
//! the optical centre is `height` metres above the floor over the robot's
//! reference point, image +u points to the robot's front and image +v to
//! its left. In the camera frame (OpenCV: x along +u, y along +v, z along
//! the axis) that is x = front, y = left, z = up, right-handed; seen from
//! below, the ceiling appears mirrored against a map. [`carried_camera_pose`]
//! writes this down as a [`CameraPose`].
//!
//! A beacon centred at world (bx, by, bz) seen at normalised image point
//! (xn, yn) lies `D = bz - height` above the camera, at (xn D, yn D) in the
//! robot frame (front, left). Two or more identified beacons give the
//! robot's position and heading by a least-squares 2D rigid fit
//! ([`fit_rigid_2d`], closed form). Horizontal distances |(xn D, yn D)| do
//! not depend on the camera's rotation about its axis, so when the bearings
//! disagree with the fit (a mount turned or mirrored against its
//! declaration) and three or more beacons are seen, the position comes from
//! [`trilaterate`] on the distances alone, without heading.

use std::collections::HashMap;

use nadir_stitching::rig::{Beacon, Colour};
use nadir_stitching::{CameraPose, FloorPoint, Intrinsics};
use nalgebra::{
    Isometry3, Matrix2, Matrix3, Point2, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};

use crate::blob::BlobTable;
use crate::rings::find_rings;

/// Accepted ratio of a sighting's inner-disc radius to the beacon's r/3.
const SIZE_RATIO: (f64, f64) = (0.6, 1.5);

/// The pose of a camera carried by a robot at `reference` with heading
/// `heading_rad`, its optical centre `height_m` above the floor (module doc).
pub fn carried_camera_pose(reference: FloorPoint, heading_rad: f64, height_m: f64) -> CameraPose {
    let (s, c) = heading_rad.sin_cos();
    let front = Vector3::new(c, s, 0.0);
    let left = Vector3::new(-s, c, 0.0);
    let up = Vector3::new(0.0, 0.0, 1.0);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[front, left, up]));
    let world_from_camera = Isometry3::from_parts(
        Translation3::new(reference.0.x, reference.0.y, height_m),
        UnitQuaternion::from_rotation_matrix(&rotation),
    );
    CameraPose { camera_from_world: world_from_camera.inverse() }
}

/// The result of a 2D rigid fit: the robot frame's origin and heading in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit2d {
    /// The robot's reference point, world metres.
    pub position: FloorPoint,
    /// Direction of the robot's front, radians in (-pi, pi].
    pub heading_rad: f64,
    /// Root-mean-square residual of the pairs, metres.
    pub rms_m: f64,
}

/// Least-squares rigid transform (rotation and translation, no scale) that
/// carries points in the robot frame (front, left; metres) onto their world
/// positions, each pair `(world, in_robot)`. `None` with fewer than two
/// pairs or when they coincide.
pub fn fit_rigid_2d(pairs: &[(FloorPoint, Vector2<f64>)]) -> Option<RigidFit2d> {
    if pairs.len() < 2 {
        return None;
    }
    let n = pairs.len() as f64;
    let world_mean: Vector2<f64> = pairs.iter().map(|(w, _)| w.0.coords).sum::<Vector2<f64>>() / n;
    let robot_mean: Vector2<f64> = pairs.iter().map(|(_, r)| *r).sum::<Vector2<f64>>() / n;
    let (mut dot, mut cross, mut spread) = (0.0, 0.0, 0.0);
    for (world, robot) in pairs {
        let w = world.0.coords - world_mean;
        let r = robot - robot_mean;
        dot += r.dot(&w);
        cross += r.x * w.y - r.y * w.x;
        spread += r.norm_squared();
    }
    if spread < 1e-12 {
        return None;
    }
    let heading_rad = cross.atan2(dot);
    let rotation = nalgebra::Rotation2::new(heading_rad);
    let position = world_mean - rotation * robot_mean;
    let squared: f64 = pairs
        .iter()
        .map(|(world, robot)| (world.0.coords - (position + rotation * robot)).norm_squared())
        .sum();
    Some(RigidFit2d {
        position: FloorPoint(position.into()),
        heading_rad: crate::kalman::wrap_angle(heading_rad),
        rms_m: (squared / n).sqrt(),
    })
}

/// The point whose distances to the anchors best match the given ones
/// (least squares, Gauss-Newton from the linearised solution). Each entry
/// is `(anchor, distance_m)`. `None` with fewer than three anchors or when
/// they are (nearly) collinear.
pub fn trilaterate(anchors: &[(FloorPoint, f64)]) -> Option<FloorPoint> {
    if anchors.len() < 3 {
        return None;
    }
    // Subtracting the first circle's equation from the others gives lines.
    let (p0, d0) = (anchors[0].0 .0.coords, anchors[0].1);
    let mut normal = Matrix2::zeros();
    let mut rhs = Vector2::zeros();
    for (anchor, d) in &anchors[1..] {
        let p = anchor.0.coords;
        let row = 2.0 * (p - p0);
        let value = p.norm_squared() - p0.norm_squared() - d * d + d0 * d0;
        normal += row * row.transpose();
        rhs += row * value;
    }
    let scale = normal.trace();
    if scale <= 0.0 || normal.determinant().abs() < 1e-9 * scale * scale {
        return None;
    }
    let mut point = normal.try_inverse()? * rhs;
    for _ in 0..10 {
        let mut jtj = Matrix2::zeros();
        let mut jtr = Vector2::zeros();
        for (anchor, d) in anchors {
            let delta = point - anchor.0.coords;
            let range = delta.norm();
            if range < 1e-9 {
                continue;
            }
            let gradient = delta / range;
            jtj += gradient * gradient.transpose();
            jtr += gradient * (range - d);
        }
        let Some(inverse) = jtj.try_inverse() else { break };
        let step = inverse * jtr;
        point -= step;
        if step.norm() < 1e-10 {
            break;
        }
    }
    point.iter().all(|x| x.is_finite()).then(|| FloorPoint(Point2::from(point)))
}

/// A carried camera's fix of its robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct InsideOutFix {
    pub position: FloorPoint,
    pub sigma_m: f64,
    /// Heading and its standard error; `None` from distances alone.
    pub heading: Option<(f64, f64)>,
}

/// Beacons by code.
#[derive(Debug, Clone)]
pub(crate) struct BeaconIndex {
    by_code: HashMap<[Colour; 3], Beacon>,
}

impl BeaconIndex {
    /// Indexes beacons; the caller has checked that codes are unique.
    pub fn new(beacons: &[Beacon]) -> Self {
        let by_code = beacons
            .iter()
            .filter_map(|b| Some(((b.code.as_slice()).try_into().ok()?, b.clone())))
            .collect();
        Self { by_code }
    }

    /// Locates the robot carrying a camera of these intrinsics, optical
    /// centre `height_m` above the floor, from one frame's blob table.
    pub fn locate(
        &self,
        table: &BlobTable,
        intrinsics: &Intrinsics,
        height_m: f64,
        centroid_sigma_px: f64,
    ) -> Option<InsideOutFix> {
        let sightings = find_rings(table, &vec![false; table.blobs.len()]);
        let mut pairs = Vec::new();
        let mut sigma_sum = 0.0;
        for sighting in sightings {
            let Some(beacon) = self.by_code.get(&sighting.code) else { continue };
            let depth_m = beacon.centre.0.z - height_m;
            if depth_m <= 0.0 {
                continue;
            }
            // The disc's radius in the image says whether this is the beacon at
            // its known height, not a look-alike at another distance.
            let expected_px = intrinsics.fx * beacon.radius_m / 3.0 / depth_m;
            let ratio = sighting.inner_radius_px / expected_px;
            if !(SIZE_RATIO.0..=SIZE_RATIO.1).contains(&ratio) {
                continue;
            }
            let n = intrinsics.pixel_to_normalized(sighting.centre_px).0;
            pairs.push((beacon.centre.floor(), Vector2::new(n.x, n.y) * depth_m));
            sigma_sum += centroid_sigma_px * depth_m / intrinsics.fx;
        }
        if pairs.len() < 2 {
            return None;
        }
        let count = pairs.len() as f64;
        let sigma_beacon = sigma_sum / count;
        let fit = fit_rigid_2d(&pairs)?;
        if fit.rms_m <= (4.0 * sigma_beacon).max(0.05) {
            let robot_mean: Vector2<f64> =
                pairs.iter().map(|(_, r)| *r).sum::<Vector2<f64>>() / count;
            let spread: f64 = pairs.iter().map(|(_, r)| (r - robot_mean).norm_squared()).sum();
            return Some(InsideOutFix {
                position: fit.position,
                sigma_m: sigma_beacon / count.sqrt(),
                heading: Some((fit.heading_rad, sigma_beacon / spread.sqrt())),
            });
        }
        let ranges: Vec<(FloorPoint, f64)> = pairs.iter().map(|(w, r)| (*w, r.norm())).collect();
        let position = trilaterate(&ranges)?;
        let worst =
            ranges.iter().map(|(w, d)| (w.distance_m(position) - d).abs()).fold(0.0, f64::max);
        (worst <= (4.0 * sigma_beacon).max(0.05)).then_some(InsideOutFix {
            position,
            sigma_m: sigma_beacon,
            heading: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{paint_beacon, CellCanvas};
    use nadir_stitching::{Camera, PlumbBob, WorldPoint};

    fn intrinsics() -> Intrinsics {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 300.0,
            fy: 300.0,
            cx: 320.0,
            cy: 240.0,
            skew: 0.0,
            distortion: PlumbBob { k1: -0.05, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 }.into(),
        }
    }

    fn beacons() -> Vec<Beacon> {
        let code = |s: &str| s.chars().map(|c| Colour::from_letter(c).unwrap()).collect();
        vec![
            Beacon { code: code("RGB"), centre: WorldPoint::new(1.0, 2.0, 3.0), radius_m: 0.1 },
            Beacon { code: code("CMY"), centre: WorldPoint::new(2.0, 2.5, 3.0), radius_m: 0.1 },
            Beacon { code: code("BYR"), centre: WorldPoint::new(1.4, 3.2, 2.9), radius_m: 0.1 },
        ]
    }

    #[test]
    fn the_carried_camera_sees_front_as_plus_u_and_left_as_plus_v() {
        let pose = carried_camera_pose(FloorPoint::new(1.0, 1.0), std::f64::consts::FRAC_PI_2, 0.3);
        let camera = Camera { intrinsics: intrinsics(), pose };
        // Heading +y: the front is world +y, the left is world -x.
        let centre = camera.world_to_pixel(WorldPoint::new(1.0, 1.0, 3.0)).unwrap();
        let front = camera.world_to_pixel(WorldPoint::new(1.0, 1.5, 3.0)).unwrap();
        let left = camera.world_to_pixel(WorldPoint::new(0.5, 1.0, 3.0)).unwrap();
        assert!((centre.0 - Point2::new(320.0, 240.0)).norm() < 1e-9);
        assert!(front.0.x > centre.0.x + 10.0 && (front.0.y - centre.0.y).abs() < 1e-9);
        assert!(left.0.y > centre.0.y + 10.0 && (left.0.x - centre.0.x).abs() < 1e-9);
    }

    #[test]
    fn rigid_fit_recovers_a_known_transform_and_trilateration_its_position() {
        let truth = nalgebra::Rotation2::new(2.5);
        let position = Vector2::new(0.7, -1.2);
        let robot_points =
            [Vector2::new(1.0, 0.5), Vector2::new(-0.3, 2.0), Vector2::new(0.2, -1.0)];
        let pairs: Vec<(FloorPoint, Vector2<f64>)> =
            robot_points.iter().map(|r| (FloorPoint((position + truth * r).into()), *r)).collect();
        let fit = fit_rigid_2d(&pairs).unwrap();
        assert!((fit.heading_rad - 2.5).abs() < 1e-12 && fit.rms_m < 1e-12);
        assert!((fit.position.0.coords - position).norm() < 1e-12);
        let ranges: Vec<(FloorPoint, f64)> = pairs.iter().map(|(w, r)| (*w, r.norm())).collect();
        let found = trilaterate(&ranges).unwrap();
        assert!((found.0.coords - position).norm() < 1e-9, "{found:?}");
        assert!(fit_rigid_2d(&pairs[..1]).is_none());
        assert!(trilaterate(&ranges[..2]).is_none());
        let collinear = [0.0, 1.0, 2.0].map(|x| (FloorPoint::new(x, 0.0), 1.0));
        assert!(trilaterate(&collinear).is_none());
    }

    #[test]
    fn locates_the_robot_from_rendered_beacons() {
        let index = BeaconIndex::new(&beacons());
        for (x, y, heading) in [(1.4, 2.4, 0.3), (1.6, 2.6, -2.9), (1.2, 2.7, 3.1)] {
            let camera = Camera {
                intrinsics: intrinsics(),
                pose: carried_camera_pose(FloorPoint::new(x, y), heading, 0.3),
            };
            let mut canvas = CellCanvas::for_camera(&camera, 2);
            for beacon in beacons() {
                paint_beacon(&mut canvas, &camera, &beacon);
            }
            let table = canvas.blob_table(0);
            let fix = index.locate(&table, &camera.intrinsics, 0.3, 0.5).unwrap();
            assert!(fix.position.distance_m(FloorPoint::new(x, y)) < 0.01, "{fix:?}");
            let (found, _) = fix.heading.unwrap();
            assert!(
                crate::kalman::wrap_angle(found - heading).abs() < 0.01,
                "{found} vs {heading}"
            );
        }
    }

    #[test]
    fn a_mirrored_mount_falls_back_to_distances() {
        let index = BeaconIndex::new(&beacons());
        let (x, y) = (1.5, 2.5);
        // The same camera, but its image flipped in v: bearings mirrored,
        // distances unchanged.
        let mut intrinsics = intrinsics();
        intrinsics.fy = -intrinsics.fy;
        let camera = Camera {
            intrinsics: intrinsics.clone(),
            pose: carried_camera_pose(FloorPoint::new(x, y), 0.8, 0.3),
        };
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        for beacon in beacons() {
            paint_beacon(&mut canvas, &camera, &beacon);
        }
        let table = canvas.blob_table(0);
        let declared = Intrinsics { fy: -intrinsics.fy, ..intrinsics };
        let fix = index.locate(&table, &declared, 0.3, 0.5).unwrap();
        assert!(fix.heading.is_none());
        assert!(fix.position.distance_m(FloorPoint::new(x, y)) < 0.02, "{fix:?}");
    }
}
