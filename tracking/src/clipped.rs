//! Markers cut by the image border, measured through the geometry of
//! their visible part.
//!
//! A blob that reaches the border of its image is what of a tag (or of a
//! rings marker) lies inside the image, so its centroid is pulled inwards
//! by an amount that depends on where the marker is. Rather than trust
//! such a centroid loosely, the pose is fitted to it: for a hypothesised
//! pose, each part's outline is carried onto its image (through the lens),
//! clipped to the image rectangle, and its visible centroid predicted; the
//! pose is the one whose predicted centroids match the seen ones (Gauss-
//! Newton, numeric Jacobian). Whole parts take part unclipped. Two parts
//! of a strip give position and heading; one gives position given the
//! heading it starts from. The fit's covariance is the measurement's.

use nadir_stitching::{FloorPoint, PixelPoint};
use nalgebra::{DMatrix, DVector, Vector2};

use crate::kalman::wrap_angle;
use crate::CeilingCamera;

/// Points each outline edge is cut into before projection: lens
/// distortion bends a tag's edges in the image.
const EDGE_STEPS: usize = 4;
/// Gauss-Newton iterations at most.
const MAX_ITERATIONS: usize = 10;
/// A part whose fitted centroid is farther than this many sigmas from
/// the seen one was matched wrongly: no fix.
const MAX_RESIDUAL_SIGMAS: f64 = 6.0;
/// Numeric derivative steps, metres and radians.
const STEP_M: f64 = 1e-5;
const STEP_RAD: f64 = 1e-5;

/// One seen part of a marker.
#[derive(Debug, Clone)]
pub(crate) struct Part<'a> {
    /// The camera that saw it.
    pub camera: &'a CeilingCamera,
    /// The part's outline in the marker's frame (x forward, y left),
    /// metres, counter-clockwise.
    pub outline: Vec<Vector2<f64>>,
    /// Height of the marker's plane, metres.
    pub height_m: f64,
    /// Where its blob's centroid was seen, raw pixels.
    pub centroid_px: PixelPoint,
    /// Expected error of that centroid along the image's u and v axes,
    /// pixels (a cut part's is larger along the border that cuts it).
    pub sigma_px: Vector2<f64>,
    /// How far the marker moved from this camera's capture to the time
    /// the pose is fitted for, metres (cameras not in sync): it was seen
    /// this much behind the pose.
    pub behind_m: Vector2<f64>,
}

/// A marker pose on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MarkerPose {
    pub centre: FloorPoint,
    pub heading_rad: f64,
}

/// What a fit measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ClippedFix {
    pub centre: FloorPoint,
    /// Position error along its least certain direction, metres.
    pub sigma_m: f64,
    /// Heading and its sigma, when fitted.
    pub heading: Option<(f64, f64)>,
}

/// The outline of a square of side `side_m` centred `offset_m` ahead of
/// the marker's centre.
pub(crate) fn square(offset_m: f64, side_m: f64) -> Vec<Vector2<f64>> {
    let h = side_m / 2.0;
    [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(x, y)| Vector2::new(offset_m + x, y)).to_vec()
}

/// A disc of radius `radius_m` about the marker's centre, as a polygon of
/// equal area.
pub(crate) fn disc(radius_m: f64) -> Vec<Vector2<f64>> {
    const SIDES: usize = 32;
    let step = std::f64::consts::TAU / SIDES as f64;
    // The circumradius that gives the polygon the disc's area.
    let r = radius_m * (step / step.sin()).sqrt();
    (0..SIDES)
        .map(|k| Vector2::new(r * (k as f64 * step).cos(), r * (k as f64 * step).sin()))
        .collect()
}

/// Fits a marker pose to `parts`, starting from `start`; the heading too
/// when `fit_heading` (then at least two parts are needed). `None` when
/// the parts do not constrain it, a part would not be in its image at
/// all, or the parts do not agree with any pose.
pub(crate) fn fit(parts: &[Part], start: MarkerPose, fit_heading: bool) -> Option<ClippedFix> {
    let unknowns = if fit_heading { 3 } else { 2 };
    if 2 * parts.len() < unknowns || parts.is_empty() {
        return None;
    }
    let pose_of = |p: &DVector<f64>| MarkerPose {
        centre: FloorPoint::new(p[0], p[1]),
        heading_rad: if fit_heading { p[2] } else { start.heading_rad },
    };
    let residuals = |p: &DVector<f64>| -> Option<DVector<f64>> {
        let pose = pose_of(p);
        let mut r = DVector::zeros(2 * parts.len());
        for (k, part) in parts.iter().enumerate() {
            let seen = visible_centroid(part, pose)?;
            let off = (seen - part.centroid_px.0.coords).component_div(&part.sigma_px);
            r[2 * k] = off.x;
            r[2 * k + 1] = off.y;
        }
        Some(r)
    };
    let mut p = DVector::from_vec(
        [start.centre.0.x, start.centre.0.y, start.heading_rad][..unknowns].to_vec(),
    );
    let mut r = residuals(&p)?;
    let mut jacobian = DMatrix::zeros(r.len(), unknowns);
    for _ in 0..MAX_ITERATIONS {
        jacobian = numeric_jacobian(&residuals, &p, &r)?;
        let normal = jacobian.transpose() * &jacobian;
        let step = normal.clone().cholesky()?.solve(&(-jacobian.transpose() * &r));
        // Halve a step that leaves an image or does not improve.
        let mut scale = 1.0;
        let mut accepted = None;
        while scale > 1e-3 {
            let trial = &p + &step * scale;
            if let Some(trial_r) = residuals(&trial) {
                if trial_r.norm_squared() <= r.norm_squared() {
                    accepted = Some((trial, trial_r));
                    break;
                }
            }
            scale /= 2.0;
        }
        let Some((next, next_r)) = accepted else { break };
        let moved = (&next - &p).norm();
        (p, r) = (next, next_r);
        if moved < 1e-7 {
            break;
        }
    }
    if r.iter().any(|v| v.abs() > MAX_RESIDUAL_SIGMAS) {
        return None;
    }
    let covariance = (jacobian.transpose() * &jacobian).try_inverse()?;
    let (a, b, c) = (covariance[(0, 0)], covariance[(0, 1)], covariance[(1, 1)]);
    let major = 0.5 * (a + c) + (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let heading = fit_heading.then(|| (wrap_angle(p[2]), covariance[(2, 2)].max(0.0).sqrt()));
    let fix =
        ClippedFix { centre: FloorPoint::new(p[0], p[1]), sigma_m: major.max(0.0).sqrt(), heading };
    let finite =
        fix.sigma_m.is_finite() && heading.is_none_or(|(h, s)| h.is_finite() && s.is_finite());
    finite.then_some(fix)
}

fn numeric_jacobian(
    residuals: &impl Fn(&DVector<f64>) -> Option<DVector<f64>>,
    p: &DVector<f64>,
    r: &DVector<f64>,
) -> Option<DMatrix<f64>> {
    let mut jacobian = DMatrix::zeros(r.len(), p.len());
    for j in 0..p.len() {
        let step = if j < 2 { STEP_M } else { STEP_RAD };
        let mut ahead = p.clone();
        ahead[j] += step;
        let column = (residuals(&ahead)? - r) / step;
        jacobian.set_column(j, &column);
    }
    Some(jacobian)
}

/// The centroid, raw pixels, of the part of `part`'s outline (posed at
/// `pose`) that lies inside its image; `None` if none of it does or the
/// camera cannot see it.
pub(crate) fn visible_centroid(part: &Part, pose: MarkerPose) -> Option<Vector2<f64>> {
    visible_part(part, pose).map(|(centroid, _)| centroid)
}

/// The area, pixels, of the part of `part`'s outline (posed at `pose`)
/// inside its image (0 where none is).
pub(crate) fn visible_area_px2(part: &Part, pose: MarkerPose) -> f64 {
    visible_part(part, pose).map_or(0.0, |(_, area)| area)
}

/// The area, pixels, of `part`'s whole outline (posed at `pose`) in its
/// image's plane, clipped or not (0 where the camera cannot see it).
pub(crate) fn outline_area_px2(part: &Part, pose: MarkerPose) -> f64 {
    visible_part_clipped(part, pose, false).map_or(0.0, |(_, area)| area)
}

/// Centroid and area of what of `part` lies inside its image.
fn visible_part(part: &Part, pose: MarkerPose) -> Option<(Vector2<f64>, f64)> {
    visible_part_clipped(part, pose, true)
}

/// Centroid and area of `part`'s outline in its image, clipped to the
/// image rectangle when `clipped`.
fn visible_part_clipped(
    part: &Part,
    pose: MarkerPose,
    clipped: bool,
) -> Option<(Vector2<f64>, f64)> {
    let (width, height) = part.camera.image_size()?;
    let (sin, cos) = pose.heading_rad.sin_cos();
    let n = part.outline.len();
    let mut polygon = Vec::with_capacity(n * EDGE_STEPS);
    for k in 0..n {
        let (from, to) = (part.outline[k], part.outline[(k + 1) % n]);
        for step in 0..EDGE_STEPS {
            let local = from + (to - from) * (step as f64 / EDGE_STEPS as f64);
            let world = FloorPoint::new(
                pose.centre.0.x - part.behind_m.x + cos * local.x - sin * local.y,
                pose.centre.0.y - part.behind_m.y + sin * local.x + cos * local.y,
            );
            polygon.push(part.camera.plane_to_pixel(world, part.height_m)?.0.coords);
        }
    }
    // Pixel centres are at integers: the image spans -0.5 to size - 0.5.
    let (low, high) =
        (Vector2::new(-0.5, -0.5), Vector2::new(f64::from(width) - 0.5, f64::from(height) - 0.5));
    for axis in (0..2).filter(|_| clipped) {
        polygon = clip(&polygon, axis, low[axis], 1.0);
        polygon = clip(&polygon, axis, high[axis], -1.0);
    }
    polygon_centroid(&polygon)
}

/// Sutherland-Hodgman: the part of `polygon` where `sense * (p[axis] -
/// bound) >= 0`.
fn clip(polygon: &[Vector2<f64>], axis: usize, bound: f64, sense: f64) -> Vec<Vector2<f64>> {
    let inside = |p: &Vector2<f64>| sense * (p[axis] - bound) >= 0.0;
    let mut out = Vec::with_capacity(polygon.len() + 2);
    for (k, current) in polygon.iter().enumerate() {
        let previous = &polygon[(k + polygon.len() - 1) % polygon.len()];
        if inside(current) != inside(previous) {
            let t = (bound - previous[axis]) / (current[axis] - previous[axis]);
            out.push(previous + (current - previous) * t);
        }
        if inside(current) {
            out.push(*current);
        }
    }
    out
}

/// Centroid and area of a simple polygon (either orientation); `None`
/// when it has no area.
fn polygon_centroid(polygon: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    let (mut twice_area, mut sum) = (0.0, Vector2::zeros());
    for (k, a) in polygon.iter().enumerate() {
        let b = &polygon[(k + 1) % polygon.len()];
        let cross = a.x * b.y - b.x * a.y;
        twice_area += cross;
        sum += (a + b) * cross;
    }
    (twice_area.abs() > 1e-9).then(|| (sum / (3.0 * twice_area), twice_area.abs() / 2.0))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::synth::test_intrinsics;
    use nadir_stitching::{Camera, CameraPose, PlumbBob, WorldPoint};

    /// A 640x480 camera 2.8 m up, turned 0.1 rad, with some barrel.
    pub(crate) fn camera() -> CeilingCamera {
        let distortion = PlumbBob { k1: -0.05, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 };
        Camera {
            intrinsics: test_intrinsics(distortion),
            pose: CameraPose::looking_down(WorldPoint::new(0.0, 0.0, 2.8), 0.1),
        }
        .into()
    }

    #[test]
    fn a_clipped_square_has_the_centroid_of_its_inside_half() {
        let square =
            [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)].map(|(x, y)| Vector2::new(x, y));
        let half = clip(&square, 0, 1.0, 1.0);
        let (c, area) = polygon_centroid(&half).unwrap();
        assert!((c - Vector2::new(2.5, 2.0)).norm() < 1e-12, "{c}");
        assert!((area - 12.0).abs() < 1e-12);
        assert!(polygon_centroid(&clip(&square, 1, 5.0, 1.0)).is_none());
        let d = disc(1.0);
        let area: f64 = (0..d.len()).map(|k| d[k].perp(&d[(k + 1) % d.len()])).sum::<f64>() / 2.0;
        assert!((area - std::f64::consts::PI).abs() < 1e-12);
    }

    /// Three tags of a strip along `heading`, their seen centroids as the
    /// clipped model predicts them (`None`: wholly outside).
    fn seen_strip<'a>(camera: &'a CeilingCamera, truth: MarkerPose) -> Vec<Part<'a>> {
        (0..3)
            .filter_map(|k| {
                let outline = square(0.08 * (1.0 - k as f64), 0.08);
                let probe = Part {
                    camera,
                    outline,
                    height_m: 0.2,
                    centroid_px: PixelPoint::new(0.0, 0.0),
                    sigma_px: Vector2::repeat(0.3),
                    behind_m: Vector2::zeros(),
                };
                let seen = visible_centroid(&probe, truth)?;
                Some(Part { centroid_px: PixelPoint(seen.into()), ..probe })
            })
            .collect()
    }

    #[test]
    fn a_strip_cut_by_the_border_is_fitted_to_its_pose() {
        let camera = camera();
        // Centres just inside the image's top edge (v = -0.5), or across it.
        for (u, v, heading) in
            [(320.0, 2.0, 1.2), (100.0, 1.0, -1.4), (500.0, -2.0, 2.0), (40.0, 1.0, 0.3)]
        {
            let centre = camera.pixel_to_plane(PixelPoint::new(u, v), 0.2).unwrap();
            let truth = MarkerPose { centre, heading_rad: heading };
            let parts = seen_strip(&camera, truth);
            assert!(parts.len() >= 2, "{heading}");
            // Some are cut: their centroids are not their tags' centres.
            let cut = parts.iter().filter(|p| {
                let whole_centre = visible_centroid(&Part { ..(*p).clone() }, truth).unwrap();
                let middle: Vector2<f64> = p.outline.iter().sum::<Vector2<f64>>() / 4.0;
                let (sin, cos) = heading.sin_cos();
                let world = FloorPoint::new(
                    centre.0.x + cos * middle.x - sin * middle.y,
                    centre.0.y + sin * middle.x + cos * middle.y,
                );
                let projected = camera.plane_to_pixel(world, 0.2).unwrap();
                (whole_centre - projected.0.coords).norm() > 0.5
            });
            assert!(cut.count() >= 1, "{heading}");
            let start = MarkerPose {
                centre: FloorPoint::new(truth.centre.0.x + 0.02, truth.centre.0.y - 0.015),
                heading_rad: heading + 0.15,
            };
            let fix = fit(&parts, start, true).unwrap();
            assert!(fix.centre.distance_m(truth.centre) < 1e-5, "{heading}: {fix:?}");
            let (fitted, sigma) = fix.heading.unwrap();
            assert!(wrap_angle(fitted - heading).abs() < 1e-4, "{heading}: {fix:?}");
            assert!(sigma > 0.0 && sigma < 0.2, "{sigma}");
            // One part: position given the heading.
            let one =
                fit(&parts[..1], MarkerPose { heading_rad: heading, ..start }, false).unwrap();
            assert!(one.centre.distance_m(truth.centre) < 1e-5, "{one:?}");
            assert!(one.heading.is_none());
        }
    }

    #[test]
    fn parts_that_no_pose_explains_give_no_fix() {
        let camera = camera();
        let truth = MarkerPose { centre: FloorPoint::new(0.3, 0.1), heading_rad: 0.4 };
        let mut parts = seen_strip(&camera, truth);
        assert_eq!(parts.len(), 3);
        // The middle tag seen 10 px (30 sigma) off the line of the others.
        parts[1].centroid_px.0.y += 10.0;
        assert!(fit(&parts, truth, true).is_none());
        // Wholly outside its image at the start and everywhere near.
        let outside = MarkerPose { centre: FloorPoint::new(0.3, 40.0), heading_rad: 0.0 };
        assert!(fit(&seen_strip(&camera, truth), outside, true).is_none());
        // One part cannot give a heading.
        assert!(fit(&seen_strip(&camera, truth)[..1], truth, true).is_none());
    }
}
