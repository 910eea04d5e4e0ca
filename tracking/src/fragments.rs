//! Blobs that did not decode (a strip cut by the image border, a tag
//! occluded, a strip half in each of two cameras) still tell where a
//! tracked robot is.
//!
//! Every live strip track lays out *slots*: where each of its tags should
//! be, from its current estimate (position and heading), with the tag's
//! colour. Per camera, loose blobs and slots of the same colour within the
//! association gate are matched one to one by a global minimum-cost
//! assignment (the Hungarian method; a camera sees each tag at most once),
//! so two robots passing close each get their own blobs. Each matched blob
//! then says where the robot's centre is: its position minus its slot's
//! offset along the heading. A whole tag (one that passes the tag tests of
//! strip.rs) is trusted to its centroid's precision; a cut one to half a
//! tag side. Two whole tags of different slots also give a heading.

use nadir_stitching::rig::Colour;
use nadir_stitching::{FloorPoint, PixelPoint};
use nalgebra::Vector2;

use crate::assign::assign;
use crate::clipped::{self, MarkerPose, Part};
use crate::kalman::wrap_angle;
use crate::CeilingCamera;

/// A heading from cut tags is used once the track's heading sigma is this
/// share of the cut heading's.
const WEAK_HEADING_GATE: f64 = 0.5;

/// A cut tag that shows less than this share of its area (by its blob's
/// area against the tag's in its image) is left out of a border fit: a
/// sliver of a cell or two, or a speck of its colour, says little and
/// may be wrong.
const MIN_CUT_SHARE: f64 = 0.05;

/// Cost standing for "not allowed" in the assignment.
const FORBIDDEN: f64 = 1e9;

/// A blob of a fleet colour, tag-sized or smaller, that no marker claimed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LooseBlob {
    pub camera: usize,
    /// Strip group whose plane `centre` lies on.
    pub group: usize,
    pub class: Colour,
    pub centre: FloorPoint,
    pub sigma_m: f64,
    /// Passes the whole-tag tests.
    pub whole: bool,
    /// Which image borders it reaches: (left or right, top or bottom).
    pub borders: (bool, bool),
    /// Centroid in its image, raw pixels (at its camera's capture time).
    pub centroid_px: PixelPoint,
    /// Expected error of that centroid, pixels.
    pub sigma_px: f64,
    /// Its area in its image, pixels.
    pub area_px2: f64,
}

impl LooseBlob {
    /// Whether it reaches an image border: what of a tag lies inside the image.
    pub fn at_border(&self) -> bool {
        self.borders.0 || self.borders.1
    }
}

/// A track's tag layout.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layout {
    pub group: usize,
    /// Colours front to back.
    pub code: Vec<Colour>,
    pub centre: FloorPoint,
    pub heading_rad: f64,
    /// The track's heading uncertainty, radians.
    pub heading_sigma_rad: f64,
    pub side_m: f64,
    pub pitch_m: f64,
    /// Height of the strip's plane, metres.
    pub height_m: f64,
    /// Largest blob to slot distance, metres.
    pub gate_m: f64,
}

impl Layout {
    /// Offset of tag k from the centre along the heading, metres (front > 0).
    fn offset_m(&self, tag: usize) -> f64 {
        ((self.code.len() as f64 - 1.0) / 2.0 - tag as f64) * self.pitch_m
    }

    fn forward(&self) -> Vector2<f64> {
        Vector2::new(self.heading_rad.cos(), self.heading_rad.sin())
    }

    fn slot(&self, tag: usize) -> Vector2<f64> {
        self.centre.0.coords + self.forward() * self.offset_m(tag)
    }
}

/// Matches loose blobs to the layouts' slots (each within its layout's
/// gate); returns per layout its
/// `(loose blob index, tag index)` pairs.
pub(crate) fn associate(loose: &[LooseBlob], layouts: &[Layout]) -> Vec<Vec<(usize, usize)>> {
    let mut matched = vec![Vec::new(); layouts.len()];
    let mut cameras: Vec<usize> = loose.iter().map(|b| b.camera).collect();
    cameras.sort_unstable();
    cameras.dedup();
    for camera in cameras {
        // Gated pairs first; only blobs and slots that have one enter the matrix.
        let mut pairs: Vec<(usize, (usize, usize), f64)> = Vec::new();
        for (b, blob) in loose.iter().enumerate().filter(|(_, b)| b.camera == camera) {
            for (l, layout) in layouts.iter().enumerate().filter(|(_, l)| l.group == blob.group) {
                if (layout.centre.0 - blob.centre.0).norm() > layout.pitch_m * 2.0 + layout.gate_m {
                    continue;
                }
                for (tag, colour) in layout.code.iter().enumerate() {
                    let d = (layout.slot(tag) - blob.centre.0.coords).norm();
                    if *colour == blob.class && d <= layout.gate_m {
                        pairs.push((b, (l, tag), d));
                    }
                }
            }
        }
        if pairs.is_empty() {
            continue;
        }
        let mut rows: Vec<usize> = pairs.iter().map(|p| p.0).collect();
        rows.sort_unstable();
        rows.dedup();
        let mut cols: Vec<(usize, usize)> = pairs.iter().map(|p| p.1).collect();
        cols.sort_unstable();
        cols.dedup();
        let mut costs = vec![FORBIDDEN; rows.len() * cols.len()];
        for (b, slot, d) in &pairs {
            let r = rows.binary_search(b).expect("row listed");
            let c = cols.binary_search(slot).expect("column listed");
            costs[r * cols.len() + c] = *d;
        }
        for (r, c) in assign(&costs, rows.len(), cols.len()).into_iter().enumerate() {
            let Some(c) = c else { continue };
            if costs[r * cols.len() + c] < FORBIDDEN {
                let (layout, tag) = cols[c];
                matched[layout].push((rows[r], tag));
            }
        }
    }
    matched
}

/// A measurement of a robot from its matched loose blobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FragmentFix {
    pub centre: FloorPoint,
    pub sigma_m: f64,
    pub heading: Option<(f64, f64)>,
}

/// The heading of the line through tag centroids `(offset along the
/// strip, position, sigma)`, with its sigma; `None` without two distinct
/// offsets.
fn line_heading(tags: &[(f64, Vector2<f64>, f64)]) -> Option<(f64, f64)> {
    let mean_offset = tags.iter().map(|w| w.0).sum::<f64>() / tags.len().max(1) as f64;
    let spread: f64 = tags.iter().map(|w| (w.0 - mean_offset).powi(2)).sum();
    if tags.len() < 2 || spread <= 0.0 {
        return None;
    }
    let mean_position = tags.iter().map(|w| w.1).sum::<Vector2<f64>>() / tags.len() as f64;
    let direction: Vector2<f64> =
        tags.iter().map(|w| (w.1 - mean_position) * (w.0 - mean_offset)).sum();
    let sigma_tag = (tags.iter().map(|w| w.2 * w.2).sum::<f64>() / tags.len() as f64).sqrt();
    Some((direction.y.atan2(direction.x), sigma_tag / spread.sqrt()))
}

/// Where the cameras are for a fragment fix: each camera's model (`None`
/// for one that is not a ceiling camera) and how far the robot moved
/// between that camera's capture and the set's time, metres.
pub(crate) struct FixCameras<'a> {
    pub models: &'a [Option<&'a CeilingCamera>],
    pub moved_m: Vec<Vector2<f64>>,
}

/// The robot's centre and heading from tags cut by the image border and
/// whole ones, fitted to their visible parts (clipped.rs): two tags give
/// both, one the centre given the track's heading. `None` where no matched
/// tag reaches a border, or the fit fails.
fn border_fix(
    layout: &Layout,
    loose: &[LooseBlob],
    matches: &[(usize, usize)],
    cameras: &FixCameras,
) -> Option<FragmentFix> {
    if !matches.iter().any(|&(b, _)| loose[b].at_border()) {
        return None;
    }
    let start = MarkerPose { centre: layout.centre, heading_rad: layout.heading_rad };
    let mut parts = Vec::with_capacity(matches.len());
    let mut tags = Vec::with_capacity(matches.len());
    for &(b, tag) in matches.iter().filter(|&&(b, _)| loose[b].whole || loose[b].at_border()) {
        let blob = &loose[b];
        let camera = (*cameras.models.get(blob.camera)?)?;
        let mut part = Part {
            camera,
            outline: clipped::square(layout.offset_m(tag), layout.side_m),
            height_m: layout.height_m,
            centroid_px: blob.centroid_px,
            sigma_px: Vector2::repeat(blob.sigma_px),
            behind_m: cameras.moved_m.get(blob.camera).copied().unwrap_or_default(),
        };
        if !blob.whole {
            // A thin cut part is often seen only in part along the border
            // that cuts it (its cells mix with the margin's, and the codec
            // blurs colour at the image's edge): along that border its
            // centroid is trusted the less, the less of the tag it shows.
            let outline_px2 = clipped::outline_area_px2(&part, start);
            let share = blob.area_px2 / outline_px2;
            if !(outline_px2 > 0.0 && share >= MIN_CUT_SHARE) {
                continue;
            }
            let (sides, ends) = blob.borders;
            let scale = 1.0 / share.min(1.0);
            part.sigma_px.x *= if ends { scale } else { 1.0 };
            part.sigma_px.y *= if sides { scale } else { 1.0 };
        }
        parts.push(part);
        tags.push(tag);
    }
    tags.sort_unstable();
    tags.dedup();
    let fix = clipped::fit(&parts, start, tags.len() >= 2)?;
    Some(FragmentFix { centre: fix.centre, sigma_m: fix.sigma_m, heading: fix.heading })
}

/// The robot's centre (and heading) that the matched blobs imply: fitted
/// to the visible parts where tags are cut by an image border, else from
/// the centroids (heading from two whole tags, else weakly from whole and
/// cut ones).
pub(crate) fn fragment_fix(
    layout: &Layout,
    loose: &[LooseBlob],
    matches: &[(usize, usize)],
    cameras: &FixCameras,
) -> Option<FragmentFix> {
    if let Some(fix) = border_fix(layout, loose, matches, cameras) {
        return Some(fix);
    }
    // Heading first, from whole tags: it then places the offsets of all.
    let whole: Vec<(f64, Vector2<f64>, f64)> = matches
        .iter()
        .filter(|(b, _)| loose[*b].whole)
        .map(|&(b, tag)| (layout.offset_m(tag), loose[b].centre.0.coords, loose[b].sigma_m))
        .collect();
    let mut heading = line_heading(&whole);
    // The direction the tags' offsets are taken along: the measured one,
    // or with only the weak heading below, that fused with the track's
    // (a track that knows its heading keeps it; one turning unmeasured at
    // the border follows the tags).
    let mut forward_rad = heading.map(|(h, _)| h);
    if heading.is_none() {
        // Fewer than two whole tags: a cut tag's centroid still lies on
        // the strip's line, up to half a side off along it and less across
        // it, so whole and cut tags together give a heading, a weak one:
        // enough that a robot turning at the border is followed rather
        // than extrapolated.
        let partial_sigma_m = layout.side_m / 2.0;
        let all: Vec<(f64, Vector2<f64>, f64)> = matches
            .iter()
            .map(|&(b, tag)| {
                let blob = &loose[b];
                let sigma =
                    if blob.whole { blob.sigma_m } else { blob.sigma_m.hypot(partial_sigma_m) };
                (layout.offset_m(tag), blob.centre.0.coords, sigma)
            })
            .collect();
        // Cut centroids are biased towards the image's inside: only where
        // the track's own heading has become about as unsure is it taken.
        heading = line_heading(&all)
            .filter(|&(_, weak_sigma)| layout.heading_sigma_rad >= WEAK_HEADING_GATE * weak_sigma);
        forward_rad = heading.map(|(weak_rad, weak_sigma)| {
            let (track_var, weak_var) = (layout.heading_sigma_rad.powi(2), weak_sigma.powi(2));
            let towards = wrap_angle(weak_rad - layout.heading_rad);
            layout.heading_rad + towards * track_var / (track_var + weak_var).max(f64::MIN_POSITIVE)
        });
    }
    let forward = match forward_rad {
        Some(h) => Vector2::new(h.cos(), h.sin()),
        None => layout.forward(),
    };
    // A cut tag's centroid sits in its visible part, up to half a side off:
    // it only counts when no whole tag does, and then weakly.
    let partial_sigma_m = layout.side_m / 2.0;
    let any_whole = !whole.is_empty();
    let (mut weight_sum, mut centre) = (0.0, Vector2::zeros());
    for &(b, tag) in matches {
        let blob = &loose[b];
        if any_whole && !blob.whole {
            continue;
        }
        let sigma = if blob.whole { blob.sigma_m } else { blob.sigma_m.hypot(partial_sigma_m) };
        let w = 1.0 / (sigma * sigma);
        weight_sum += w;
        centre += (blob.centre.0.coords - forward * layout.offset_m(tag)) * w;
    }
    if weight_sum <= 0.0 {
        return None;
    }
    Some(FragmentFix {
        centre: FloorPoint((centre / weight_sum).into()),
        sigma_m: 1.0 / weight_sum.sqrt(),
        heading,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(x: f64, heading_rad: f64) -> Layout {
        Layout {
            group: 0,
            code: vec![Colour::Red, Colour::Green, Colour::Blue],
            centre: FloorPoint::new(x, 0.0),
            heading_rad,
            heading_sigma_rad: 0.05,
            side_m: 0.08,
            pitch_m: 0.08,
            height_m: 0.2,
            gate_m: 0.1,
        }
    }

    fn blob(camera: usize, class: Colour, x: f64, y: f64, whole: bool) -> LooseBlob {
        LooseBlob {
            camera,
            group: 0,
            class,
            centre: FloorPoint::new(x, y),
            sigma_m: 0.002,
            whole,
            borders: (false, false),
            centroid_px: PixelPoint::new(0.0, 0.0),
            sigma_px: 0.5,
            area_px2: 144.0,
        }
    }

    #[test]
    fn two_close_robots_each_get_their_own_blobs() {
        // Robot 0 at x = 0 heading +x (R at 0.08), robot 1 at x = 0.3 heading -x
        // (R at 0.22): the red blob at 0.1 is robot 0's, the one at 0.2 robot 1's.
        let layouts = [layout(0.0, 0.0), layout(0.3, std::f64::consts::PI)];
        let loose = [blob(0, Colour::Red, 0.2, 0.0, true), blob(0, Colour::Red, 0.1, 0.0, true)];
        let matched = associate(&loose, &layouts);
        assert_eq!(matched[0], vec![(1, 0)]);
        assert_eq!(matched[1], vec![(0, 0)]);
    }

    #[test]
    fn half_a_strip_gives_the_centre_and_heading() {
        let truth = layout(1.0, 0.5);
        let forward = Vector2::new(0.5f64.cos(), 0.5f64.sin());
        let at = |k: f64| truth.centre.0.coords + forward * (0.08 * (1.0 - k));
        // Tags 1 and 2 whole in camera 0; tag 0 cut in camera 1.
        let loose = [
            blob(0, Colour::Green, at(1.0).x, at(1.0).y, true),
            blob(0, Colour::Blue, at(2.0).x, at(2.0).y, true),
            blob(1, Colour::Red, at(0.0).x - 0.01, at(0.0).y, false),
        ];
        // The prediction is 3 cm and 0.1 rad off.
        let predicted =
            Layout { centre: FloorPoint::new(1.03, 0.0), heading_rad: 0.6, ..truth.clone() };
        let matched = associate(&loose, std::slice::from_ref(&predicted));
        assert_eq!(matched[0].len(), 3);
        let cameras = FixCameras { models: &[None, None], moved_m: vec![Vector2::zeros(); 2] };
        let fix = fragment_fix(&predicted, &loose, &matched[0], &cameras).unwrap();
        let (heading, _) = fix.heading.unwrap();
        assert!((heading - 0.5).abs() < 1e-9);
        // The cut tag is left out: whole ones were matched.
        assert!(fix.centre.distance_m(truth.centre) < 0.002, "{:?}", fix.centre);
    }

    /// A strip's end cut by the image's top (or left) border to a sliver
    /// that the detection saw short (its blob 2 px off along the border,
    /// with 60 % of the visible area), beside two whole tags.
    #[test]
    fn a_sliver_seen_short_along_the_border_does_not_turn_the_heading() {
        sliver_at_the_border(false);
        sliver_at_the_border(true);
    }

    fn sliver_at_the_border(left: bool) {
        let camera = crate::clipped::tests::camera();
        // The pixel `k` in from the border, at the middle of it.
        let inward = |k: f64| {
            if left {
                PixelPoint::new(k, 240.0)
            } else {
                PixelPoint::new(320.0, k)
            }
        };
        let strip = layout(0.0, 0.0);
        let part = |tag: usize| Part {
            camera: &camera,
            outline: clipped::square(strip.offset_m(tag), strip.side_m),
            height_m: strip.height_m,
            centroid_px: PixelPoint::new(0.0, 0.0),
            sigma_px: Vector2::repeat(0.7),
            behind_m: Vector2::zeros(),
        };
        let share = |pose: MarkerPose, tag: usize| {
            let p = part(tag);
            clipped::visible_area_px2(&p, pose) / clipped::outline_area_px2(&p, pose)
        };
        // The heading that points the front tag (0) up the image (turned
        // a little off it), then the centre row at which that tag shows
        // about a fifth of itself.
        let (low, high) = (
            camera.pixel_to_plane(inward(40.0), 0.2).unwrap(),
            camera.pixel_to_plane(inward(30.0), 0.2).unwrap(),
        );
        let up = high.0 - low.0;
        let heading_rad = up.y.atan2(up.x) + 0.12;
        let truth = (0..200)
            .map(|k| {
                let centre = camera.pixel_to_plane(inward(f64::from(k) * 0.25), 0.2).unwrap();
                MarkerPose { centre, heading_rad }
            })
            .find(|&pose| {
                (0.15..0.3).contains(&share(pose, 0))
                    && share(pose, 1) > 0.999
                    && share(pose, 2) > 0.999
            })
            .expect("a pose with the front tag cut to a sliver");
        let mut loose = Vec::new();
        for tag in 0..3 {
            let p = part(tag);
            let visible = clipped::visible_area_px2(&p, truth);
            let mut centroid = clipped::visible_centroid(&p, truth).unwrap();
            let cut = tag == 0;
            if cut && left {
                centroid.y += 2.0;
            } else if cut {
                centroid.x += 2.0;
            }
            loose.push(LooseBlob {
                borders: (cut && left, cut && !left),
                centroid_px: PixelPoint(centroid.into()),
                sigma_px: if cut { 1.05 } else { 0.7 },
                area_px2: if cut { 0.6 * visible } else { visible },
                ..blob(0, strip.code[tag], 0.0, 0.0, !cut)
            });
        }
        let predicted = Layout {
            centre: FloorPoint::new(truth.centre.0.x + 0.01, truth.centre.0.y - 0.005),
            heading_rad: truth.heading_rad + 0.05,
            ..strip.clone()
        };
        let matches = [(0, 0), (1, 1), (2, 2)];
        let cameras = FixCameras { models: &[Some(&camera)], moved_m: vec![Vector2::zeros()] };
        let fix = fragment_fix(&predicted, &loose, &matches, &cameras).unwrap();
        let error_deg = |h: f64| wrap_angle(h - truth.heading_rad).abs().to_degrees();
        let (heading, _) = fix.heading.unwrap();
        assert!(error_deg(heading) < 0.5, "left {left}: {} deg", error_deg(heading));
        assert!(fix.centre.distance_m(truth.centre) < 0.002, "{fix:?}");
        // Trusted as much along the border as across it, the sliver turns
        // the heading by degrees.
        let even: Vec<Part> = (0..3)
            .map(|tag| Part {
                centroid_px: loose[tag].centroid_px,
                sigma_px: Vector2::repeat(loose[tag].sigma_px),
                ..part(tag)
            })
            .collect();
        let start = MarkerPose { centre: predicted.centre, heading_rad: predicted.heading_rad };
        let (even_heading, _) = clipped::fit(&even, start, true).unwrap().heading.unwrap();
        assert!(error_deg(even_heading) > 1.5, "left {left}: {} deg", error_deg(even_heading));
    }
}
