//! Colour-code strip decoding (markers.md, `strip`) from one camera's
//! blob table, for one geometry group of the fleet.
//!
//! 1. Candidate tags: blobs of a colour the group uses whose area, carried
//!    onto the plane z = h, is near s^2, whose second moments are those of
//!    a square (aspect near 1, `squareness` near 1), that fill at least
//!    [`DecoderTolerances::tag_min_fill`] of their bounding box and that do not touch the image
//!    border (a cut tag has a wrong centroid). Tape lanes fail on aspect
//!    and area; clutter on shape.
//! 2. Neighbours: candidate pairs of different colours whose centres are
//!    the pitch p apart, within [`DecoderTolerances::pitch_tolerance`].
//! 3. Chains of N collinear neighbours at an even pitch, for each N the
//!    group's codes have, looked up in the fleet in both directions.
//! 4. A chain is accepted only when nothing makes it ambiguous:
//!    - no tag-shaped blob of any colour continues the line one pitch
//!      beyond either end (it would be part of a longer run);
//!    - when a longer code of the group holds the chain's colours, the
//!      positions one pitch beyond both ends must be inside the image and
//!      free of any blob, so a strip cut by the border or partly occluded
//!      never reads as a shorter code;
//!    - no tag belongs to two accepted chains (two strips side by side
//!      that chain across each other give up both rather than guess).
//!
//! Position and heading are fitted jointly to the tag centres at their
//! known pitch (least squares, each tag weighted by its centroid's
//! expected precision); heading from the last tag to the first.

use nadir_stitching::rig::Colour;
use nadir_stitching::FloorPoint;
use nalgebra::Vector2;

use crate::blob::BlobTable;
use crate::fleet::StripGroup;
use crate::observe::FloorBlob;
use crate::CeilingCamera;

/// How far a blob may be from a perfect tag, and neighbouring tags from
/// the pitch, for the strip decoder to read them (a site's `decoder`
/// settings). Looser reads more of a poorly lit or blurred floor and risks
/// clutter read as tags; tighter the reverse.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DecoderTolerances {
    /// Least tag area on the marker's plane, relative to s^2 (quantisation
    /// of small tags at chroma resolution is coarse).
    pub tag_area_ratio_min: f64,
    /// Largest tag area, relative to s^2.
    pub tag_area_ratio_max: f64,
    /// Largest sqrt(eigenvalue ratio) of a tag's second moments.
    pub tag_max_aspect: f64,
    /// Least squareness of a tag (1 for a square).
    pub tag_squareness_min: f64,
    /// Largest squareness.
    pub tag_squareness_max: f64,
    /// Least fraction of its bounding box a tag fills (0.5 for a square at
    /// 45 degrees).
    pub tag_min_fill: f64,
    /// Accepted relative error of the pitch between neighbouring tags.
    pub pitch_tolerance: f64,
}

impl Default for DecoderTolerances {
    fn default() -> Self {
        Self {
            tag_area_ratio_min: 0.5,
            tag_area_ratio_max: 1.7,
            tag_max_aspect: 1.6,
            tag_squareness_min: 0.75,
            tag_squareness_max: 1.3,
            tag_min_fill: 0.4,
            pitch_tolerance: 0.25,
        }
    }
}

impl DecoderTolerances {
    /// The settings by name, for checks and configuration files.
    pub fn fields_mut(&mut self) -> [(&'static str, &mut f64); 7] {
        [
            ("tag_area_ratio_min", &mut self.tag_area_ratio_min),
            ("tag_area_ratio_max", &mut self.tag_area_ratio_max),
            ("tag_max_aspect", &mut self.tag_max_aspect),
            ("tag_squareness_min", &mut self.tag_squareness_min),
            ("tag_squareness_max", &mut self.tag_squareness_max),
            ("tag_min_fill", &mut self.tag_min_fill),
            ("pitch_tolerance", &mut self.pitch_tolerance),
        ]
    }

    /// Checks the settings: positive and finite, each minimum at most its
    /// maximum, the fill at most 1, the aspect at least 1, the pitch
    /// tolerance below 1. The error names the field.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let mut copy = *self;
        for (field, value) in copy.fields_mut() {
            if !(value.is_finite() && *value > 0.0) {
                return Err((field, format!("{value} is not a finite value > 0")));
            }
        }
        let rules = [
            (
                "tag_area_ratio_max",
                self.tag_area_ratio_min <= self.tag_area_ratio_max,
                "at least tag_area_ratio_min",
            ),
            (
                "tag_squareness_max",
                self.tag_squareness_min <= self.tag_squareness_max,
                "at least tag_squareness_min",
            ),
            ("tag_min_fill", self.tag_min_fill <= 1.0, "at most 1"),
            ("tag_max_aspect", self.tag_max_aspect >= 1.0, "at least 1"),
            ("pitch_tolerance", self.pitch_tolerance < 1.0, "below 1"),
        ];
        for (field, holds, need) in rules {
            if !holds {
                return Err((field, format!("must be {need}")));
            }
        }
        Ok(())
    }
}
/// Largest bend between successive steps of a chain, radians.
const MAX_BEND_RAD: f64 = 0.35;
/// A candidate this close (fraction of p) to a chain's extension continues it.
const EXTENSION_RADIUS: f64 = 0.4;
/// Any blob this close (fraction of p) to the extension makes a chain that a
/// longer code contains ambiguous.
const AMBIGUITY_RADIUS: f64 = 0.6;

/// A decoded strip in one camera.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StripObservation {
    /// Fleet index of the robot.
    pub robot: usize,
    /// Midpoint of the strip on its plane, world metres.
    pub centre: FloorPoint,
    /// From the last tag to the first.
    pub heading_rad: f64,
    /// Expected error of `centre`, metres.
    pub sigma_m: f64,
    /// Expected error of `heading_rad` by the precision model (the
    /// tracker scales it by the camera's measured scatter).
    pub sigma_heading_rad: f64,
    /// How far its tags lie from the fitted pose.
    pub scatter: Scatter,
    /// Blob indices of its tags, front first.
    pub blobs: Vec<usize>,
}

/// Whether a blob (already carried onto the group's plane) looks like one
/// whole tag of the group.
pub(crate) fn is_tag(
    table: &BlobTable,
    index: usize,
    floor: &FloorBlob,
    group: &StripGroup,
    tolerances: &DecoderTolerances,
) -> bool {
    group.uses(table.blobs[index].class) && is_tag_shaped(table, index, floor, group, tolerances)
}

/// Whether a blob has a whole tag's size and shape, whatever its colour.
fn is_tag_shaped(
    table: &BlobTable,
    index: usize,
    floor: &FloorBlob,
    group: &StripGroup,
    tolerances: &DecoderTolerances,
) -> bool {
    let t = tolerances;
    let blob = &table.blobs[index];
    let area_ratio = floor.area_m2 / (group.side_m * group.side_m);
    let squareness = floor.squareness();
    (t.tag_area_ratio_min..=t.tag_area_ratio_max).contains(&area_ratio)
        && floor.aspect() <= t.tag_max_aspect
        && (t.tag_squareness_min..=t.tag_squareness_max).contains(&squareness)
        && blob.fill_ratio() >= t.tag_min_fill
        && !blob.touches_border(table.width_cells, table.height_cells)
}

struct Candidate {
    blob: usize,
    class: Colour,
    centre: Vector2<f64>,
    sigma_m: f64,
    area_m2: f64,
}

/// Decodes the strips of one geometry group. `floor[k]` is blob k carried
/// onto the group's plane; blobs with `taken[k]` belong to other markers.
pub(crate) fn decode_strips(
    table: &BlobTable,
    camera: &CeilingCamera,
    group: &StripGroup,
    floor: &[Option<FloorBlob>],
    taken: &[bool],
    tolerances: &DecoderTolerances,
) -> Vec<StripObservation> {
    let mut candidates: Vec<Candidate> = Vec::new();
    // Tag-shaped blobs of any colour: one that continues a chain's line
    // makes it ambiguous even when no code uses its colour.
    let mut tag_shaped: Vec<(usize, Vector2<f64>)> = Vec::new();
    for (index, seen) in floor.iter().enumerate() {
        let Some(seen) = seen else { continue };
        if taken[index] || !is_tag_shaped(table, index, seen, group, tolerances) {
            continue;
        }
        tag_shaped.push((index, seen.centre.0.coords));
        if group.uses(table.blobs[index].class) {
            candidates.push(Candidate {
                blob: index,
                class: table.blobs[index].class,
                centre: seen.centre.0.coords,
                sigma_m: seen.sigma_m,
                area_m2: seen.area_m2,
            });
        }
    }
    // Neighbour lists by a sweep along x: candidates sorted by x.
    candidates.sort_by(|a, b| a.centre.x.total_cmp(&b.centre.x));
    let p = group.pitch_m;
    let tolerance = tolerances.pitch_tolerance;
    let (near, far) = (p * (1.0 - tolerance), p * (1.0 + tolerance));
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); candidates.len()];
    for a in 0..candidates.len() {
        for b in a + 1..candidates.len() {
            if candidates[b].centre.x - candidates[a].centre.x > far {
                break;
            }
            let d = (candidates[b].centre - candidates[a].centre).norm();
            if (near..=far).contains(&d) && candidates[a].class != candidates[b].class {
                neighbours[a].push(b);
                neighbours[b].push(a);
            }
        }
    }

    let mut accepted: Vec<(Vec<usize>, StripObservation)> = Vec::new();
    for &length in &group.lengths {
        let mut chains = Vec::new();
        for start in 0..candidates.len() {
            extend_chains(&candidates, &neighbours, &mut vec![start], length, &mut chains);
        }
        for chain in chains {
            // Each chain is found from both ends; keep one.
            if chain[0] > chain[length - 1] {
                continue;
            }
            if let Some(observation) =
                judge_chain(camera, group, floor, &candidates, &tag_shaped, &chain)
            {
                accepted.push((chain, observation));
            }
        }
    }
    let mut claims = vec![0usize; candidates.len()];
    for (chain, _) in &accepted {
        for &c in chain {
            claims[c] += 1;
        }
    }
    accepted
        .into_iter()
        .filter(|(chain, _)| chain.iter().all(|&c| claims[c] == 1))
        .map(|(_, observation)| observation)
        .collect()
}

/// Depth-first: every straight, evenly pitched chain of `length` candidates
/// that starts with `chain`.
fn extend_chains(
    candidates: &[Candidate],
    neighbours: &[Vec<usize>],
    chain: &mut Vec<usize>,
    length: usize,
    out: &mut Vec<Vec<usize>>,
) {
    if chain.len() == length {
        out.push(chain.clone());
        return;
    }
    let last = *chain.last().expect("chains start with one candidate");
    for &next in &neighbours[last] {
        if chain.contains(&next) {
            continue;
        }
        if chain.len() >= 2 {
            let first_step = candidates[chain[1]].centre - candidates[chain[0]].centre;
            let step = candidates[next].centre - candidates[last].centre;
            let bend = first_step.angle(&step);
            let ratio = step.norm() / first_step.norm();
            if bend > MAX_BEND_RAD || !(0.8..=1.25).contains(&ratio) {
                continue;
            }
        }
        chain.push(next);
        extend_chains(candidates, neighbours, chain, length, out);
        chain.pop();
    }
}

fn judge_chain(
    camera: &CeilingCamera,
    group: &StripGroup,
    floor: &[Option<FloorBlob>],
    candidates: &[Candidate],
    tag_shaped: &[(usize, Vector2<f64>)],
    chain: &[usize],
) -> Option<StripObservation> {
    let colours: Vec<Colour> = chain.iter().map(|&c| candidates[c].class).collect();
    let found = group.lookup(&colours)?;
    let areas = chain.iter().map(|&c| candidates[c].area_m2);
    let (small, large) = areas.fold((f64::MAX, 0.0f64), |(lo, hi), a| (lo.min(a), hi.max(a)));
    if large > 2.0 * small {
        return None;
    }
    let first = candidates[chain[0]].centre;
    let last = candidates[chain[chain.len() - 1]].centre;
    let step = (last - first) / (chain.len() - 1) as f64;
    let beyond = [first - step, last + step];
    let p = group.pitch_m;
    let in_chain = |index: usize| chain.iter().any(|&c| candidates[c].blob == index);
    for point in beyond {
        let continued = tag_shaped.iter().any(|&(index, centre)| {
            !in_chain(index) && (centre - point).norm() < EXTENSION_RADIUS * p
        });
        if continued {
            return None;
        }
    }
    if group.longer_code_contains(&colours) {
        for point in beyond {
            if !tag_fully_in_image(camera, group, FloorPoint(point.into())) {
                return None;
            }
            let occupied = floor.iter().enumerate().any(|(index, seen)| {
                seen.is_some_and(|s| (s.centre.0.coords - point).norm() < AMBIGUITY_RADIUS * p)
                    && !in_chain(index)
            });
            if occupied {
                return None;
            }
        }
    }
    // Front first.
    let mut ordered: Vec<&Candidate> = chain.iter().map(|&c| &candidates[c]).collect();
    if found.reversed {
        ordered.reverse();
    }
    let fit = fit_strip(&ordered, p, group.side_m);
    Some(StripObservation {
        robot: found.robot,
        centre: fit.centre,
        heading_rad: fit.heading_rad,
        sigma_m: fit.sigma_m,
        sigma_heading_rad: fit.sigma_heading_rad,
        scatter: fit.scatter,
        blobs: ordered.iter().map(|c| c.blob).collect(),
    })
}

/// A tag whose area on its plane is off its square's by more than this
/// fraction has lost or gained part of itself (a badly coded block, a
/// neighbour's edge), and its centroid may be off by about the excess
/// times its side: in a strip of three or more tags that is added to its
/// expected error, so the others carry the fit (the seam scene's 5
/// degree heading at frame 24 came from a front tag at 0.58 of its area,
/// its centroid 2 px off). With two tags the heading is their line
/// whatever their weights, and widening its sigma was measured worse
/// (the barrel scene's thin margins vary the areas of good tags).
const AREA_DEAD_ZONE: f64 = 0.05;

/// A strip's pose fitted to its tags.
struct StripFit {
    centre: FloorPoint,
    heading_rad: f64,
    sigma_m: f64,
    sigma_heading_rad: f64,
    scatter: Scatter,
}

/// How far a strip's tags lie from its fitted pose: the sum of their
/// squared offsets over their variances in the fit, and its degrees of
/// freedom (2 per tag less the pose's 3). Were the precision model right,
/// `chi2 / dof` would average 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Scatter {
    pub chi2: f64,
    pub dof: u32,
}

/// Position and heading fitted jointly to the tags (front first) at their
/// known pitch: the least-squares pose of tags k at offsets o_k p along
/// the heading, each weighted by its centroid's expected precision (tags
/// of one strip can sit where the lens is sharper or not; a tag of the
/// wrong area is trusted less: [`AREA_DEAD_ZONE`]).
fn fit_strip(tags: &[&Candidate], pitch_m: f64, side_m: f64) -> StripFit {
    let n = tags.len();
    let weights: Vec<f64> = tags
        .iter()
        .map(|c| {
            let excess = if n < 3 {
                0.0
            } else {
                ((c.area_m2 / (side_m * side_m) - 1.0).abs() - AREA_DEAD_ZONE).max(0.0)
            };
            let area_sigma_m = excess * side_m;
            1.0 / (c.sigma_m * c.sigma_m + area_sigma_m * area_sigma_m)
        })
        .collect();
    let offsets: Vec<f64> = (0..n).map(|k| ((n as f64 - 1.0) / 2.0 - k as f64) * pitch_m).collect();
    let total: f64 = weights.iter().sum();
    let mean_centre: Vector2<f64> =
        tags.iter().zip(&weights).map(|(c, w)| c.centre * *w).sum::<Vector2<f64>>() / total;
    let mean_offset: f64 = offsets.iter().zip(&weights).map(|(o, w)| o * w).sum::<f64>() / total;
    let mut direction = Vector2::zeros();
    let mut spread = 0.0;
    for ((c, w), o) in tags.iter().zip(&weights).zip(&offsets) {
        direction += (c.centre - mean_centre) * ((o - mean_offset) * w);
        spread += w * (o - mean_offset).powi(2);
    }
    let heading_rad = direction.y.atan2(direction.x);
    let forward = Vector2::new(heading_rad.cos(), heading_rad.sin());
    let centre = mean_centre - forward * mean_offset;
    // Each tag's residual at its fit weight: a tag weighed down for its
    // area adds little (its freedom still counts), so the scatter errs low
    // there, while the residuals along the strip make it err high
    // (scatter.rs). Counting only the trusted tags, or only the residuals
    // across the strip, was measured worse on the offset scene.
    let chi2 = tags
        .iter()
        .zip(&weights)
        .zip(&offsets)
        .map(|((c, w), o)| w * (c.centre - (centre + forward * *o)).norm_squared())
        .sum();
    StripFit {
        centre: FloorPoint(centre.into()),
        heading_rad,
        sigma_m: 1.0 / total.sqrt(),
        sigma_heading_rad: 1.0 / spread.sqrt(),
        scatter: Scatter { chi2, dof: (2 * n).saturating_sub(3) as u32 },
    }
}

/// Whether a whole tag centred at `centre` (on the group's plane) lies
/// inside the image, so that a tag there would have been seen.
fn tag_fully_in_image(camera: &CeilingCamera, group: &StripGroup, centre: FloorPoint) -> bool {
    // The tracker learns a homography-only camera's size before decoding.
    let Some((width, height)) = camera.image_size() else { return false };
    let half = group.side_m / 2.0;
    [(-half, -half), (half, -half), (half, half), (-half, half)].iter().all(|(dx, dy)| {
        let corner = FloorPoint::new(centre.0.x + dx, centre.0.y + dy);
        camera.plane_to_pixel(corner, group.height_m).is_some_and(|pixel| {
            pixel.0.x >= 0.5
                && pixel.0.y >= 0.5
                && pixel.0.x <= f64::from(width) - 1.5
                && pixel.0.y <= f64::from(height) - 1.5
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::FleetIndex;
    use crate::observe::{floor_blob, Precision};
    use crate::synth::{paint_marker, paint_plane_polygon, rectangle, test_intrinsics, CellCanvas};
    use nadir_stitching::rig::{Marker, Robot};
    use nadir_stitching::{Camera, CameraPose, PlumbBob, WorldPoint};

    fn camera() -> Camera {
        Camera {
            intrinsics: test_intrinsics(PlumbBob::NONE),
            pose: CameraPose::looking_down(WorldPoint::new(0.0, 0.0, 2.8), 0.0),
        }
    }

    fn marker(code: &[Colour]) -> Marker {
        Marker::Strip { code: code.to_vec(), side_m: 0.08, pitch_m: 0.08, height_m: 0.2 }
    }

    /// Decodes one painted scene; returns (robot, centre, heading) per strip.
    fn decode(paint: impl Fn(&mut CellCanvas, &Camera)) -> Vec<(usize, FloorPoint, f64)> {
        let camera = camera();
        let robots =
            [Robot { id: "a".into(), marker: marker(&[Colour::Red, Colour::Green, Colour::Blue]) }];
        let fleet = FleetIndex::new(&robots).unwrap();
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        paint(&mut canvas, &camera);
        let table = canvas.blob_table(0);
        let precision = Precision { centroid_sigma_px: 0.5, edge_sigma_gain: 1.0 };
        let ceiling = CeilingCamera::from(camera);
        let floor: Vec<_> =
            table.blobs.iter().map(|b| floor_blob(b, 2, &ceiling, 0.2, &precision)).collect();
        let taken = vec![false; table.blobs.len()];
        decode_strips(
            &table,
            &ceiling,
            &fleet.strips[0],
            &floor,
            &taken,
            &DecoderTolerances::default(),
        )
        .into_iter()
        .map(|o| (o.robot, o.centre, o.heading_rad))
        .collect()
    }

    #[test]
    fn a_fit_s_scatter_is_its_tags_offsets_over_their_model_errors() {
        let sigma = 0.002;
        let tag = |x: f64, y: f64| Candidate {
            blob: 0,
            class: Colour::Red,
            centre: Vector2::new(x, y),
            sigma_m: sigma,
            area_m2: 0.0064,
        };
        let p = 0.08;
        let on_line = [tag(p, 0.0), tag(0.0, 0.0), tag(-p, 0.0)];
        let fit = fit_strip(&on_line.iter().collect::<Vec<_>>(), p, 0.08);
        assert_eq!(fit.scatter.dof, 3);
        assert!(fit.scatter.chi2 < 1e-12, "{:?}", fit.scatter);
        // The middle tag one sigma off, across or along: the fit takes a
        // third of it, the tags keep 2/3, -1/3, -1/3 of it: chi2 = 2/3.
        for (dx, dy) in [(0.0, sigma), (sigma, 0.0)] {
            let moved = [tag(p, 0.0), tag(dx, dy), tag(-p, 0.0)];
            let fit = fit_strip(&moved.iter().collect::<Vec<_>>(), p, 0.08);
            assert!((fit.scatter.chi2 - 2.0 / 3.0).abs() < 1e-6, "{:?}", fit.scatter);
            assert!(fit.heading_rad.abs() < 1e-9);
        }
        // A front tag at 0.6 of its area, 2 mm off the line: weighed down,
        // it turns the heading by a tenth of what it would at full weight.
        let side = 0.08;
        let shrunk = Candidate { area_m2: 0.6 * side * side, ..tag(p, 0.002) };
        let fit = fit_strip(&[&shrunk, &on_line[1], &on_line[2]], p, side);
        let whole = Candidate { area_m2: side * side, ..tag(p, 0.002) };
        let trusted = fit_strip(&[&whole, &on_line[1], &on_line[2]], p, side);
        assert!(trusted.heading_rad > 0.008, "{}", trusted.heading_rad);
        assert!(fit.heading_rad.abs() < 0.1 * trusted.heading_rad, "{}", fit.heading_rad);
        // Two tags: one degree of freedom, their distance against the pitch.
        let apart = [tag(p / 2.0 + sigma, 0.0), tag(-p / 2.0, 0.0)];
        let fit = fit_strip(&apart.iter().collect::<Vec<_>>(), p, 0.08);
        assert_eq!(fit.scatter.dof, 1);
        assert!((fit.scatter.chi2 - 0.5).abs() < 1e-6, "{:?}", fit.scatter);
    }

    #[test]
    fn decodes_position_and_heading_from_the_last_tag_to_the_first() {
        let rgb = marker(&[Colour::Red, Colour::Green, Colour::Blue]);
        for heading in [0.3, 2.0, -2.8] {
            let found = decode(|canvas, camera| {
                paint_marker(canvas, camera, &rgb, FloorPoint::new(0.4, -0.3), heading);
            });
            assert_eq!(found.len(), 1);
            let (robot, centre, heading_rad) = found[0];
            assert_eq!(robot, 0);
            assert!(centre.distance_m(FloorPoint::new(0.4, -0.3)) < 0.003, "{centre:?}");
            assert!((heading_rad - heading).abs() < 0.05, "{heading_rad} vs {heading}");
        }
    }

    #[test]
    fn a_tag_that_continues_the_line_makes_the_chain_ambiguous() {
        let rgb = marker(&[Colour::Red, Colour::Green, Colour::Blue]);
        let stray = |distance_m: f64| {
            let rgb = rgb.clone();
            decode(move |canvas, camera| {
                paint_marker(canvas, camera, &rgb, FloorPoint::new(0.0, 0.0), 0.0);
                // A lone cyan tag on the strip's line behind the blue tag.
                let tag = rectangle(FloorPoint::new(-0.08 - distance_m, 0.0), 0.0, 0.08, 0.08);
                paint_plane_polygon(canvas, camera, &tag, 0.2, Some(Colour::Cyan));
            })
        };
        assert!(stray(0.08).is_empty(), "one pitch behind: part of a longer run");
        assert_eq!(stray(0.2).len(), 1, "well apart: the strip decodes");
    }

    #[test]
    fn a_tape_lane_is_no_tag_even_where_it_is_tag_wide() {
        let camera = camera();
        let robots = [Robot { id: "a".into(), marker: marker(&[Colour::Yellow, Colour::Green]) }];
        let fleet = FleetIndex::new(&robots).unwrap();
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        let lane = rectangle(FloorPoint::new(0.0, 0.3), 0.4, 2.0, 0.08);
        paint_plane_polygon(&mut canvas, &camera, &lane, 0.0, Some(Colour::Yellow));
        let table = canvas.blob_table(0);
        let precision = Precision { centroid_sigma_px: 0.5, edge_sigma_gain: 1.0 };
        let lane_blob =
            floor_blob(&table.blobs[0], 2, &camera.clone().into(), 0.2, &precision).unwrap();
        assert!(!is_tag(&table, 0, &lane_blob, &fleet.strips[0], &DecoderTolerances::default()));
    }
}
