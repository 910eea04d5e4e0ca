//! Concentric beacon (`rings`) finding in one camera's blob table.
//!
//! A rings marker shows three blobs: the inner disc (radius r/3), the
//! middle annulus (r/3 to 2r/3) and the outer annulus (2r/3 to r). All
//! three have the same centroid, so coincident centroids alone cannot tell
//! a disc from an annulus; their sizes can. An annulus from a to b has
//! area A = pi (b^2 - a^2) and a trace of the covariance T = (a^2 + b^2)/2,
//! so its radii follow from the moments: b^2 = T + A/(2 pi),
//! a^2 = T - A/(2 pi), and its *discness* A / (2 pi T) is 1 for a disc,
//! 3/5 for the middle ring and 5/13 for the outer ring.
//!
//! A sighting is an inner disc, a middle annulus whose inner radius meets
//! the disc and whose outer radius is twice the disc's, and an outer
//! annulus that meets the middle one at three times the disc's radius,
//! all centred together, adjacent colours different. The code is read
//! from the outside in. Finding works in pixels and is scale-free; callers
//! check the absolute size against the marker they expect.

use nadir_stitching::rig::Colour;
use nadir_stitching::PixelPoint;
use nalgebra::{Point2, Vector2};

use crate::blob::BlobTable;
use crate::observe::eigenvalues;

/// Accepted discness of the inner disc.
const DISC: (f64, f64) = (0.8, 1.25);
/// Accepted discness of an annulus (middle 0.6, outer 0.385).
const ANNULUS: (f64, f64) = (0.2, 0.8);
/// Largest accepted sqrt(eigenvalue ratio) of any of the three blobs.
const MAX_ASPECT: f64 = 1.5;
/// Radius errors allowed, as a fraction of the inner disc's radius, plus
/// `SLACK_PX` pixels for quantisation at chroma resolution.
const RADIUS_TOLERANCE: f64 = 0.35;
const SLACK_PX: f64 = 1.5;

/// One rings marker seen in an image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RingsSighting {
    /// Blob indices: outer, middle, inner.
    pub blobs: [usize; 3],
    /// Colours outside in.
    pub code: [Colour; 3],
    /// Common centre, raw pixels (area-weighted mean of the three centroids).
    pub centre_px: PixelPoint,
    /// Radius of the inner disc, pixels (r/3 of the marker).
    pub inner_radius_px: f64,
}

#[derive(Debug, Clone, Copy)]
struct Round {
    blob: usize,
    class: Colour,
    centre: Point2<f64>,
    area: f64,
    inner_radius: f64,
    outer_radius: f64,
    discness: f64,
}

/// Finds every rings marker among the blobs not yet `taken`.
pub(crate) fn find_rings(table: &BlobTable, taken: &[bool]) -> Vec<RingsSighting> {
    let c = table.cell_size_px;
    let mut discs = Vec::new();
    let mut annuli = Vec::new();
    for (index, blob) in table.blobs.iter().enumerate() {
        if taken[index] || blob.m00 < 3 {
            continue;
        }
        let covariance = blob.covariance_px2(c);
        let (small, large) = eigenvalues(&covariance);
        if small <= 0.0 || (large / small).sqrt() > MAX_ASPECT {
            continue;
        }
        let area = blob.area_px2(c);
        let trace = covariance.trace();
        let half_area = area / (2.0 * std::f64::consts::PI);
        let round = Round {
            blob: index,
            class: blob.class,
            centre: blob.centroid_px(c).0,
            area,
            inner_radius: (trace - half_area).max(0.0).sqrt(),
            outer_radius: (trace + half_area).sqrt(),
            discness: half_area / trace,
        };
        if (DISC.0..=DISC.1).contains(&round.discness) {
            discs.push(round);
        }
        if (ANNULUS.0..=ANNULUS.1).contains(&round.discness) {
            annuli.push(round);
        }
    }
    let mut sightings = Vec::new();
    let mut used = vec![false; table.blobs.len()];
    for inner in &discs {
        // The disc radius from its area is the steadiest size estimate.
        let r1 = (inner.area / std::f64::consts::PI).sqrt();
        let tolerance = RADIUS_TOLERANCE * r1 + SLACK_PX;
        let concentric = |other: &Round| (other.centre - inner.centre).norm() <= 0.3 * r1 + 1.0;
        let mut best: Option<(f64, &Round, &Round)> = None;
        for middle in annuli.iter().filter(|m| m.class != inner.class && concentric(m)) {
            let middle_error =
                (middle.inner_radius - r1).abs() + (middle.outer_radius - 2.0 * r1).abs();
            if (middle.inner_radius - r1).abs() > tolerance
                || (middle.outer_radius - 2.0 * r1).abs() > tolerance
            {
                continue;
            }
            for outer in annuli
                .iter()
                .filter(|o| o.class != middle.class && o.blob != middle.blob && concentric(o))
            {
                let inner_gap = (outer.inner_radius - middle.outer_radius).abs();
                let outer_gap = (outer.outer_radius - 3.0 * r1).abs();
                if inner_gap > tolerance || outer_gap > tolerance {
                    continue;
                }
                let error = middle_error + inner_gap + outer_gap;
                if best.is_none_or(|(e, _, _)| error < e) {
                    best = Some((error, middle, outer));
                }
            }
        }
        let Some((_, middle, outer)) = best else { continue };
        if used[inner.blob] || used[middle.blob] || used[outer.blob] {
            continue;
        }
        for blob in [inner.blob, middle.blob, outer.blob] {
            used[blob] = true;
        }
        let weight = inner.area + middle.area + outer.area;
        let centre: Vector2<f64> = (inner.centre.coords * inner.area
            + middle.centre.coords * middle.area
            + outer.centre.coords * outer.area)
            / weight;
        sightings.push(RingsSighting {
            blobs: [outer.blob, middle.blob, inner.blob],
            code: [outer.class, middle.class, inner.class],
            centre_px: PixelPoint(centre.into()),
            inner_radius_px: r1,
        });
    }
    sightings
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{paint_marker, test_intrinsics, CellCanvas};
    use nadir_stitching::rig::Marker;
    use nadir_stitching::{Camera, CameraPose, FloorPoint, Intrinsics, PlumbBob, WorldPoint};

    fn camera() -> Camera {
        Camera {
            intrinsics: Intrinsics {
                cx: 320.0,
                cy: 240.0,
                ..test_intrinsics(PlumbBob { k1: -0.1, k2: 0.02, p1: 0.0, p2: 0.0, k3: 0.0 })
            },
            pose: CameraPose::looking_down(WorldPoint::new(0.0, 0.0, 2.8), 0.2),
        }
    }

    #[test]
    fn finds_rings_and_reads_them_outside_in_beside_a_strip() {
        let camera = camera();
        let rings = Marker::Rings {
            code: vec![Colour::Red, Colour::Green, Colour::Red],
            radius_m: 0.1,
            height_m: 0.3,
        };
        let strip = Marker::Strip {
            code: vec![Colour::Blue, Colour::Yellow, Colour::Green],
            side_m: 0.08,
            pitch_m: 0.08,
            height_m: 0.2,
        };
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        paint_marker(&mut canvas, &camera, &rings, FloorPoint::new(0.4, 0.3), 0.0);
        paint_marker(&mut canvas, &camera, &strip, FloorPoint::new(-0.4, 0.2), 0.7);
        let table = canvas.blob_table(0);
        let found = find_rings(&table, &vec![false; table.blobs.len()]);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!(found[0].code, [Colour::Red, Colour::Green, Colour::Red]);
        let expected = camera.world_to_pixel(WorldPoint::new(0.4, 0.3, 0.3)).unwrap();
        assert!((found[0].centre_px.0 - expected.0).norm() < 0.5);
        // r/3 = 3.3 cm at 2.5 m with f = 420 px: about 5.6 px.
        assert!((found[0].inner_radius_px - 5.6).abs() < 1.0, "{}", found[0].inner_radius_px);
    }

    #[test]
    fn a_rings_marker_missing_its_middle_is_not_read() {
        let camera = camera();
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        // A black patch over part of the middle ring (and the inner disc).
        let rings = Marker::Rings {
            code: vec![Colour::Cyan, Colour::Magenta, Colour::Blue],
            radius_m: 0.1,
            height_m: 0.3,
        };
        paint_marker(&mut canvas, &camera, &rings, FloorPoint::new(0.0, 0.0), 0.0);
        let whole = canvas.blob_table(0);
        assert_eq!(find_rings(&whole, &vec![false; whole.blobs.len()]).len(), 1);
        let centre = camera.world_to_pixel(WorldPoint::new(0.0, 0.0, 0.3)).unwrap();
        let half = 5.0;
        let hide = [(-half, -half), (half, -half), (half, half), (-half, half)]
            .map(|(du, dv)| PixelPoint::new(centre.0.x + du + 6.0, centre.0.y + dv));
        canvas.fill_polygon(&hide, None);
        let table = canvas.blob_table(0);
        assert!(find_rings(&table, &vec![false; table.blobs.len()]).is_empty());
    }
}
