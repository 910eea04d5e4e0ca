//! Colour tuning: what colours the fleet's markers really have on each
//! camera, against the configured ranges, and ranges that would take them.
//!
//! [`survey`] runs the rig's first frames through the pipeline with
//! permissive colour ranges (any hue, low saturation and value), keeps the
//! pose lines of fleet robots decoded by their codes, and samples each
//! marker's tags (or rings) in the camera's own frame where the pose and
//! the calibration put them: the centre part of each tag, clear of its
//! edges. A tag's colour is the median HSV of its samples; it falls
//! outside the configured range when that median does. [`Survey::suggest`]
//! centres each class's hue on what was seen and widens tolerance and
//! lowers the saturation and value minimums just enough to take (with a
//! margin) all but 0.5 % of the tags' pixels, never below floors that keep grey floor out
//! and never into a neighbouring class's hues.
//!
//! ```no_run
//! let survey = nadir_pipeline::survey::survey(
//!     std::path::Path::new("rig.json"),
//!     &nadir_pipeline::survey::SurveyOptions::default(),
//!     &mut |_| {},
//! )?;
//! print!("{}", survey.report());
//! let suggested = survey.suggest();
//! # Ok::<(), nadir_pipeline::Error>(())
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use nadir_stitching::rig::{Colour, Marker, Mount};
use nadir_stitching::{load_or_fit, FloorPoint, Rig};
use nadir_tracking::CeilingCamera;

use crate::detect::lut::{rgb_to_hsv, Hsv, HsvRange};
use crate::detect::{BackendChoice, ColourTable};
use crate::engine::{Pipeline, PipelineOptions};
use crate::error::Error;
use crate::ingest::{DecodedFrame, SourceOptions, VideoSource};
use crate::site::{colour_name, SiteConfig};

/// What to sample.
#[derive(Debug, Clone)]
pub struct SurveyOptions {
    /// Frame sets read from the start of the videos.
    pub frames: u64,
}

impl Default for SurveyOptions {
    fn default() -> Self {
        Self { frames: 150 }
    }
}

/// The survey's detection ranges: every hue to its nearest class, and
/// saturation and value far below markers.md's defaults, so that markers
/// under odd lighting are still found (their codes keep the floor out).
pub fn permissive_ranges() -> Vec<HsvRange> {
    Colour::ALL
        .iter()
        .map(|&colour| HsvRange {
            hue_tolerance_deg: 30.0,
            min_saturation: PERMISSIVE_MIN_SATURATION,
            min_value: PERMISSIVE_MIN_VALUE,
            ..HsvRange::default_for(colour)
        })
        .collect()
}

const PERMISSIVE_MIN_SATURATION: f64 = 0.2;
const PERMISSIVE_MIN_VALUE: f64 = 0.1;
/// Suggestions never go below these: a grey floor under tinted light
/// reaches saturations of about 0.15.
const SUGGESTED_MIN_SATURATION_FLOOR: f64 = 0.25;
const SUGGESTED_MIN_VALUE_FLOOR: f64 = 0.12;
/// Margins beyond the 1st / 99th percentile of what was seen.
const HUE_MARGIN_DEG: f64 = 5.0;
const SATURATION_MARGIN: f64 = 0.08;
const VALUE_MARGIN: f64 = 0.06;
/// Pixels kept per class for the suggestion (about 1 MB each).
const MAX_PIXELS_PER_CLASS: usize = 40_000;
/// The share of a class's pixels a suggested range may leave out.
const PIXELS_LEFT_OUT: f64 = 0.005;
/// No suggested hue tolerance is wider (half the palette's spacing).
const MAX_HUE_TOLERANCE_DEG: f64 = 30.0;
/// A suggested minimum value is at most this share of the class's median.
const EDGE_VALUE_SHARE: f64 = 0.5;
/// A sampled pixel this far in hue from its class's median is not of it.
const NOT_THE_CLASS_DEG: f64 = 30.0;
/// A suggested hue range keeps this far from a neighbouring class's.
const HUE_GAP_DEG: f64 = 1.0;

/// One tag's colour as seen: the median of its samples.
#[derive(Debug, Clone, Copy)]
struct TagSeen {
    hsv: Hsv,
    /// Whether the configured range of its class takes it.
    inside: bool,
}

/// The survey: per camera and colour class, the tags seen.
#[derive(Debug, Clone)]
pub struct Survey {
    cameras: Vec<String>,
    configured: Vec<HsvRange>,
    /// (camera, colour) -> tags.
    tags: BTreeMap<(usize, Colour), Vec<TagSeen>>,
    /// colour -> every pixel sampled (the classifier sees pixels, not
    /// tags: a range must take a tag's pixels, not just its median).
    pixels: BTreeMap<Colour, Vec<Hsv>>,
    frame_sets: u64,
    robot_lines: u64,
}

/// Per camera and class, what the report prints.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassFigures {
    /// Tags sampled.
    pub tags: usize,
    /// Tags whose colour the configured range does not take.
    pub outside: usize,
    /// Hue median, degrees, and half the 5th-95th percentile spread.
    pub hue_deg: (f64, f64),
    /// Saturation median and 5th percentile.
    pub saturation: (f64, f64),
    /// Value median and 5th percentile.
    pub value: (f64, f64),
}

/// Reads the rig at `rig_path` and surveys its ceiling cameras' colours
/// over `options.frames` frame sets; `progress` is called with each set's
/// number.
pub fn survey(
    rig_path: &Path,
    options: &SurveyOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<Survey, Error> {
    let rig = Rig::load(rig_path)?;
    let site = SiteConfig::load(rig_path)?;
    let mut pipeline_options = PipelineOptions::default();
    site.apply(&mut pipeline_options);
    let calibration = load_or_fit(&rig, &pipeline_options.fit)?;
    let configured = site.colour_ranges();
    pipeline_options.colours = Some(ColourTable::new(&permissive_ranges()));
    pipeline_options.backend = BackendChoice::Cpu;
    pipeline_options.accept_flagged_calibration = true;
    let mut pipeline = Pipeline::new(&rig, &calibration, pipeline_options)?;
    let models = crate::engine::ceiling_cameras(&rig, &calibration);
    let source_options = SourceOptions::default();
    let mut sources: Vec<Option<VideoSource>> = rig
        .cameras
        .iter()
        .map(|camera| match camera.mount {
            Mount::Ceiling { .. } => {
                VideoSource::open(&camera.name, &camera.video, &source_options).map(Some)
            }
            Mount::Robot { .. } => Ok(None),
        })
        .collect::<Result<_, _>>()?;
    let mut survey = Survey {
        cameras: rig.cameras.iter().map(|c| c.name.clone()).collect(),
        configured,
        tags: BTreeMap::new(),
        pixels: BTreeMap::new(),
        frame_sets: 0,
        robot_lines: 0,
    };
    for set in 0..options.frames {
        let mut frames: Vec<Option<DecodedFrame>> = Vec::with_capacity(sources.len());
        for (camera, source) in sources.iter_mut().enumerate() {
            let frame = match source {
                Some(source) => source.next_frame()?,
                None => None,
            };
            let frame = frame.map(|mut frame| {
                frame.colour = pipeline.colour_of_stream(camera, frame.colour);
                pipeline.set_camera_colour(camera, frame.colour);
                frame
            });
            frames.push(frame);
        }
        if frames.iter().all(Option::is_none) {
            break;
        }
        let t_s = frames.iter().flatten().map(|f| f.t_s).fold(f64::INFINITY, f64::min);
        let views: Vec<_> = frames.iter().map(|f| f.as_ref().map(DecodedFrame::as_yuv)).collect();
        for line in pipeline.process(t_s, &views)? {
            let (Some(id), false) = (&line.id, line.coasting) else { continue };
            let Some(robot) = rig.fleet.iter().find(|r| &r.id == id) else { continue };
            survey.robot_lines += 1;
            for camera_name in &line.cameras {
                let Some(camera) = survey.cameras.iter().position(|c| c == camera_name) else {
                    continue;
                };
                let (Some(frame), Some((_, model))) =
                    (&frames[camera], models.iter().find(|(name, _)| name == camera_name))
                else {
                    continue;
                };
                let centre = FloorPoint::new(line.x_m, line.y_m);
                for (colour, samples) in
                    sample_marker(frame, model, &robot.marker, centre, line.heading_rad)
                {
                    survey.add(camera, colour, &samples);
                }
            }
        }
        survey.frame_sets += 1;
        progress(set);
    }
    Ok(survey)
}

/// Where each of a marker's colours is, as (colour, floor point at the
/// marker's height, radius of the part to sample, metres). A strip's tags
/// from the front (markers.md: position midway between the end tags,
/// heading from the last to the first); a rings beacon's discs and rings.
fn marker_parts(
    marker: &Marker,
    centre: FloorPoint,
    heading_rad: Option<f64>,
) -> Vec<(Colour, Vec<FloorPoint>, f64)> {
    match marker {
        Marker::Strip { code, side_m, pitch_m, .. } => {
            let Some(heading) = heading_rad else { return Vec::new() };
            let (dx, dy) = (heading.cos(), heading.sin());
            let half_span = (code.len() as f64 - 1.0) / 2.0;
            code.iter()
                .enumerate()
                .map(|(k, &colour)| {
                    let along = (half_span - k as f64) * pitch_m;
                    let at = FloorPoint::new(centre.0.x + along * dx, centre.0.y + along * dy);
                    // The middle half of the tag: blur and the neighbours stay out.
                    (colour, vec![at], 0.25 * side_m)
                })
                .collect()
        }
        Marker::Rings { code, radius_m, .. } => {
            let ring_at = |radius: f64| -> Vec<FloorPoint> {
                (0..8)
                    .map(|k| {
                        let angle = k as f64 * std::f64::consts::FRAC_PI_4;
                        FloorPoint::new(
                            centre.0.x + radius * angle.cos(),
                            centre.0.y + radius * angle.sin(),
                        )
                    })
                    .collect()
            };
            // Outer ring from 2r/3 to r, middle from r/3 to 2r/3, inner disc.
            let r = radius_m;
            let parts = [
                (ring_at(5.0 * r / 6.0), r / 18.0),
                (ring_at(r / 2.0), r / 18.0),
                (vec![centre], r / 6.0),
            ];
            code.iter()
                .zip(parts)
                .map(|(&colour, (points, radius))| (colour, points, radius))
                .collect()
        }
        // Black and white: no colour to survey.
        Marker::Tag { .. } => Vec::new(),
    }
}

/// The HSV samples of each of the marker's colours in `frame`.
fn sample_marker(
    frame: &DecodedFrame,
    model: &CeilingCamera,
    marker: &Marker,
    centre: FloorPoint,
    heading_rad: Option<f64>,
) -> Vec<(Colour, Vec<Hsv>)> {
    let height_m = marker.height_m();
    let planes = frame.as_yuv();
    let (width, height) = (planes.width as f64, planes.height as f64);
    let mut out = Vec::new();
    for (colour, points, radius_m) in marker_parts(marker, centre, heading_rad) {
        let mut samples = Vec::new();
        for point in points {
            let Some(pixel) = model.plane_to_pixel(point, height_m) else { continue };
            let Some(metres_per_px) = model.metres_per_pixel_at(pixel, height_m) else { continue };
            let radius_px = (radius_m / metres_per_px).max(0.5);
            let reach = radius_px.ceil() as i64;
            for dv in -reach..=reach {
                for du in -reach..=reach {
                    if ((du * du + dv * dv) as f64) > radius_px * radius_px + 0.25 {
                        continue;
                    }
                    let (u, v) = (pixel.0.x.round() + du as f64, pixel.0.y.round() + dv as f64);
                    // A tag cut by the image border is sampled only inside.
                    if u < 0.0 || v < 0.0 || u >= width || v >= height {
                        continue;
                    }
                    let (u, v) = (u as usize, v as usize);
                    let y = planes.y[v * planes.y_stride + u];
                    let chroma = (v / 2) * planes.uv_stride + u / 2;
                    let rgb = frame.colour.ycbcr_to_rgb(
                        y.into(),
                        planes.u[chroma].into(),
                        planes.v[chroma].into(),
                    );
                    samples.push(rgb_to_hsv(rgb));
                }
            }
        }
        if !samples.is_empty() {
            out.push((colour, samples));
        }
    }
    out
}

/// The circular median of hues (degrees): the sample minimising the sum
/// of angular distances, found near the mean direction.
fn hue_median(hues: &[f64]) -> f64 {
    let (s, c) = hues.iter().fold((0.0, 0.0), |(s, c), h| {
        let r = h.to_radians();
        (s + r.sin(), c + r.cos())
    });
    let mean = f64::atan2(s, c).to_degrees().rem_euclid(360.0);
    let mut offsets: Vec<f64> = hues.iter().map(|&h| signed_hue(h - mean)).collect();
    offsets.sort_by(f64::total_cmp);
    (mean + percentile(&offsets, 0.5)).rem_euclid(360.0)
}

/// An angle difference in (-180, 180].
fn signed_hue(diff: f64) -> f64 {
    let d = diff.rem_euclid(360.0);
    if d > 180.0 {
        d - 360.0
    } else {
        d
    }
}

/// The `q` quantile of sorted values (nearest rank).
fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[rank.min(sorted.len() - 1)]
}

fn sorted(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut values: Vec<f64> = values.collect();
    values.sort_by(f64::total_cmp);
    values
}

impl Survey {
    fn add(&mut self, camera: usize, colour: Colour, samples: &[Hsv]) {
        let hue = hue_median(&samples.iter().map(|s| s.hue_deg).collect::<Vec<_>>());
        let median = |f: fn(&Hsv) -> f64| percentile(&sorted(samples.iter().map(f)), 0.5);
        let hsv =
            Hsv { hue_deg: hue, saturation: median(|s| s.saturation), value: median(|s| s.value) };
        let inside = self
            .configured
            .iter()
            .find(|r| r.colour == colour)
            .is_some_and(|range| range_takes(range, hsv));
        self.tags.entry((camera, colour)).or_default().push(TagSeen { hsv, inside });
        let pixels = self.pixels.entry(colour).or_default();
        if pixels.len() < MAX_PIXELS_PER_CLASS {
            pixels.extend_from_slice(samples);
        }
    }

    /// Frame sets read.
    pub fn frame_sets(&self) -> u64 {
        self.frame_sets
    }

    /// Pose lines of fleet robots (not coasting) that were sampled.
    pub fn robot_lines(&self) -> u64 {
        self.robot_lines
    }

    /// The ranges configured now (the site section's, or the defaults).
    pub fn configured(&self) -> &[HsvRange] {
        &self.configured
    }

    /// Per camera (by name) and class: the figures of the tags seen.
    pub fn figures(&self) -> Vec<(String, Colour, ClassFigures)> {
        self.tags
            .iter()
            .map(|(&(camera, colour), tags)| {
                (self.cameras[camera].clone(), colour, class_figures(tags))
            })
            .collect()
    }

    /// Ranges for the classes seen (the configured ones for the rest),
    /// over all cameras: hue centred on the median seen, tolerance and
    /// minimums widened to take all but 0.5 % of the tags' pixels with a
    /// margin (never narrower than configured), kept clear of the
    /// neighbours' hues.
    pub fn suggest(&self) -> Vec<HsvRange> {
        let mut ranges = self.configured.clone();
        // Per class, the least tolerance that takes its pixels.
        let mut needs: Vec<f64> = ranges.iter().map(|r| r.hue_tolerance_deg).collect();
        for (range, need) in ranges.iter_mut().zip(&mut needs) {
            let Some(pixels) = self.pixels.get(&range.colour).filter(|p| !p.is_empty()) else {
                continue;
            };
            let centre = hue_median(&pixels.iter().map(|p| p.hue_deg).collect::<Vec<_>>());
            // A sample window that met the tag's edge, the robot or the
            // floor (a tag cut by a neighbour or a pose a little off) is
            // no colour of the class: those pixels are left out.
            let pixels: Vec<&Hsv> = pixels
                .iter()
                .filter(|p| {
                    signed_hue(p.hue_deg - centre).abs() <= NOT_THE_CLASS_DEG
                        && p.saturation >= PERMISSIVE_MIN_SATURATION
                        && p.value >= PERMISSIVE_MIN_VALUE
                })
                .collect();
            if pixels.is_empty() {
                continue;
            }
            let deviations = sorted(pixels.iter().map(|p| signed_hue(p.hue_deg - centre).abs()));
            let saturations = sorted(pixels.iter().map(|p| p.saturation));
            let values = sorted(pixels.iter().map(|p| p.value));
            range.hue_deg = round_to(centre, 1);
            *need = percentile(&deviations, 1.0 - PIXELS_LEFT_OUT) + HUE_MARGIN_DEG;
            range.hue_tolerance_deg = need.max(range.hue_tolerance_deg);
            range.min_saturation = round_to(
                (percentile(&saturations, PIXELS_LEFT_OUT) - SATURATION_MARGIN)
                    .min(range.min_saturation)
                    .max(SUGGESTED_MIN_SATURATION_FLOOR),
                2,
            );
            // A tag's edge cells are part black margin: under dim light
            // they fall below a minimum set just under the tag's own
            // value, and the tag shrinks by a cell a side (too small for
            // the decoder). Half the tag's value keeps them, as the
            // default 0.25 does for tags of about 0.8.
            let edge_value = EDGE_VALUE_SHARE * percentile(&values, 0.5);
            range.min_value = round_to(
                (percentile(&values, PIXELS_LEFT_OUT) - VALUE_MARGIN)
                    .min(edge_value)
                    .min(range.min_value)
                    .max(SUGGESTED_MIN_VALUE_FLOOR),
                2,
            );
        }
        share_hue_room(&mut ranges, &needs);
        for range in &mut ranges {
            range.hue_tolerance_deg = round_down(range.hue_tolerance_deg, 1);
        }
        ranges
    }

    /// The report `nadir colours` prints: per camera and class the tags,
    /// how many the configured range misses, and the HSV seen.
    pub fn report(&self) -> String {
        let mut out = format!(
            "{} frame sets, {} robot lines sampled\n{:<12} {:<8} {:>5} {:>8}  {:>16}  {:>16}  {:>16}\n",
            self.frame_sets,
            self.robot_lines,
            "camera",
            "colour",
            "tags",
            "outside",
            "hue med +-spread",
            "sat med (p5)",
            "value med (p5)"
        );
        for (camera, colour, f) in self.figures() {
            out.push_str(&format!(
                "{camera:<12} {:<8} {:>5} {:>8}  {:>9.1} +-{:>4.1}  {:>9.2} ({:.2})  {:>9.2} ({:.2})\n",
                colour_name(colour),
                f.tags,
                f.outside,
                f.hue_deg.0,
                f.hue_deg.1,
                f.saturation.0,
                f.saturation.1,
                f.value.0,
                f.value.1,
            ));
        }
        out
    }
}

fn class_figures(tags: &[TagSeen]) -> ClassFigures {
    let hue = hue_median(&tags.iter().map(|t| t.hsv.hue_deg).collect::<Vec<_>>());
    let offsets = sorted(tags.iter().map(|t| signed_hue(t.hsv.hue_deg - hue)));
    let saturations = sorted(tags.iter().map(|t| t.hsv.saturation));
    let values = sorted(tags.iter().map(|t| t.hsv.value));
    ClassFigures {
        tags: tags.len(),
        outside: tags.iter().filter(|t| !t.inside).count(),
        hue_deg: (hue, (percentile(&offsets, 0.95) - percentile(&offsets, 0.05)) / 2.0),
        saturation: (percentile(&saturations, 0.5), percentile(&saturations, 0.05)),
        value: (percentile(&values, 0.5), percentile(&values, 0.05)),
    }
}

/// Whether `range` takes `hsv` (as the colour table's rule).
fn range_takes(range: &HsvRange, hsv: Hsv) -> bool {
    signed_hue(hsv.hue_deg - range.hue_deg).abs() <= range.hue_tolerance_deg
        && hsv.saturation >= range.min_saturation
        && hsv.value >= range.min_value
}

/// Sets each class's tolerance to its share of the hue room between it
/// and each neighbour (its tolerance the smaller of the two shares), the
/// classes leaving [`HUE_GAP_DEG`] between them: the room is shared in
/// proportion to each class's tolerance, each keeping at least what it
/// needs (`needs`: the tolerance that takes its pixels) where both needs
/// fit. Filling the room matters under tinted light: a blend of two tags'
/// colours at their shared edge falls between their classes, and left in
/// a gap it becomes a stray third colour that breaks the strip's code.
fn share_hue_room(ranges: &mut [HsvRange], needs: &[f64]) {
    let wants: Vec<f64> = ranges.iter().map(|r| r.hue_tolerance_deg).collect();
    let mut order: Vec<usize> = (0..ranges.len()).collect();
    order.sort_by(|&a, &b| ranges[a].hue_deg.total_cmp(&ranges[b].hue_deg));
    let mut shares = vec![f64::INFINITY; ranges.len()];
    for k in 0..order.len() {
        let (a, b) = (order[k], order[(k + 1) % order.len()]);
        if a == b {
            continue;
        }
        let apart = (ranges[b].hue_deg - ranges[a].hue_deg).rem_euclid(360.0);
        let room = (apart - HUE_GAP_DEG).max(0.0);
        let (wa, wb) = (wants[a], wants[b]);
        let (na, nb) = (needs[a].min(wa), needs[b].min(wb));
        let (share_a, share_b) = if na + nb <= room {
            let (sa, sb) = (room * wa / (wa + wb), room * wb / (wa + wb));
            // Where a proportional share leaves one short of its need, it
            // takes its need from the other's share.
            if sa < na {
                (na, room - na)
            } else if sb < nb {
                (room - nb, nb)
            } else {
                (sa, sb)
            }
        } else {
            (na * room / (na + nb), nb * room / (na + nb))
        };
        shares[a] = shares[a].min(share_a);
        shares[b] = shares[b].min(share_b);
    }
    for (range, share) in ranges.iter_mut().zip(&shares) {
        if share.is_finite() {
            range.hue_tolerance_deg = share.min(MAX_HUE_TOLERANCE_DEG);
        }
    }
    // A class held narrow by one neighbour leaves room towards the other:
    // each side's slack is split between the two.
    let mut grow = vec![f64::INFINITY; ranges.len()];
    for k in 0..order.len() {
        let (a, b) = (order[k], order[(k + 1) % order.len()]);
        if a == b {
            continue;
        }
        let apart = (ranges[b].hue_deg - ranges[a].hue_deg).rem_euclid(360.0);
        let slack = apart - HUE_GAP_DEG - ranges[a].hue_tolerance_deg - ranges[b].hue_tolerance_deg;
        let half = (slack / 2.0).max(0.0);
        grow[a] = grow[a].min(half);
        grow[b] = grow[b].min(half);
    }
    for (range, grow) in ranges.iter_mut().zip(grow) {
        if grow.is_finite() {
            range.hue_tolerance_deg = (range.hue_tolerance_deg + grow).min(MAX_HUE_TOLERANCE_DEG);
        }
    }
}

fn round_to(x: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (x * scale).round() / scale
}

fn round_down(x: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (x * scale).floor() / scale
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tag(hue_deg: f64, saturation: f64, value: f64) -> TagSeen {
        TagSeen { hsv: Hsv { hue_deg, saturation, value }, inside: false }
    }

    fn survey_of(tags: Vec<(Colour, Vec<TagSeen>)>) -> Survey {
        Survey {
            cameras: vec!["cam0".into()],
            configured: crate::detect::lut::default_ranges(),
            pixels: tags.iter().map(|(c, t)| (*c, t.iter().map(|t| t.hsv).collect())).collect(),
            tags: tags.into_iter().map(|(c, t)| ((0, c), t)).collect(),
            frame_sets: 1,
            robot_lines: 1,
        }
    }

    #[test]
    fn hue_medians_wrap_around_red() {
        assert!((hue_median(&[350.0, 355.0, 2.0, 8.0, 359.0]) - 359.0).abs() < 1e-9);
        assert!((hue_median(&[118.0, 121.0, 125.0]) - 121.0).abs() < 1e-9);
    }

    #[test]
    fn suggestions_follow_what_was_seen_and_keep_floors_and_neighbours() {
        // Yellow seen orange-ish and dim; green as configured.
        let yellow: Vec<TagSeen> = (0..100).map(|k| tag(38.0 + (k % 7) as f64, 0.5, 0.2)).collect();
        let green: Vec<TagSeen> = (0..100).map(|_| tag(121.0, 0.8, 0.7)).collect();
        let survey = survey_of(vec![(Colour::Yellow, yellow), (Colour::Green, green)]);
        let ranges = survey.suggest();
        let of = |c: Colour| *ranges.iter().find(|r| r.colour == c).unwrap();
        let yellow = of(Colour::Yellow);
        assert!((yellow.hue_deg - 41.0).abs() < 0.6, "{yellow:?}");
        assert!(yellow.min_value <= 0.14 && yellow.min_value >= SUGGESTED_MIN_VALUE_FLOOR);
        // Every yellow tag is taken.
        for k in 0..7 {
            assert!(range_takes(
                &yellow,
                Hsv { hue_deg: 38.0 + k as f64, saturation: 0.5, value: 0.2 }
            ));
        }
        // Red (configured at 0 +- 25) and yellow do not overlap.
        let red = of(Colour::Red);
        let apart = signed_hue(yellow.hue_deg - red.hue_deg).abs();
        assert!(red.hue_tolerance_deg + yellow.hue_tolerance_deg <= apart - HUE_GAP_DEG + 1e-9);
        // Green is never narrowed below what is configured.
        let green = of(Colour::Green);
        assert!(green.hue_tolerance_deg >= 25.0, "{green:?}");
        assert_eq!((green.min_saturation, green.min_value), (0.45, 0.25));
        // Classes not seen keep their centres and minimums; the room
        // between classes is shared, never overlapped.
        let blue = of(Colour::Blue);
        assert_eq!((blue.hue_deg, blue.min_saturation, blue.min_value), (240.0, 0.45, 0.25));
        let mut by_hue = ranges.clone();
        by_hue.sort_by(|a, b| a.hue_deg.total_cmp(&b.hue_deg));
        for k in 0..by_hue.len() {
            let (a, b) = (&by_hue[k], &by_hue[(k + 1) % by_hue.len()]);
            let apart = (b.hue_deg - a.hue_deg).rem_euclid(360.0);
            let sum = a.hue_tolerance_deg + b.hue_tolerance_deg;
            assert!(sum <= apart - HUE_GAP_DEG + 0.05, "{a:?} {b:?}");
            assert!(a.hue_tolerance_deg <= MAX_HUE_TOLERANCE_DEG);
        }
    }

    #[test]
    fn a_strips_tags_are_placed_from_the_front() {
        let marker = Marker::Strip {
            code: vec![Colour::Red, Colour::Green, Colour::Blue],
            side_m: 0.08,
            pitch_m: 0.08,
            height_m: 0.2,
        };
        let parts =
            marker_parts(&marker, FloorPoint::new(1.0, 2.0), Some(std::f64::consts::FRAC_PI_2));
        let front = parts[0].1[0].0;
        assert_eq!(parts[0].0, Colour::Red);
        assert!((front.x - 1.0).abs() < 1e-12 && (front.y - 2.08).abs() < 1e-12);
        assert!((parts[2].1[0].0.y - 1.92).abs() < 1e-12);
    }
}
