//! Printed tags (markers.md, Printed tags): AprilTag and ArUco through the
//! AprilRobotics library, QR codes through `rqrr`, found on the luma plane
//! as the decoder gives it.
//!
//! A [`TagScanner`] serves one camera. It scans the whole frame every
//! [`TagSettings::full_scan_every`] frames and otherwise only windows
//! around the tags it found in the frame before: each tag's box moved on
//! by its motion since the frame before that, grown by the tag's own size
//! and by that motion again (a robot may speed up, stop or turn in place).
//! So a frame costs a full scan only when something new may have appeared. A window is copied out of the plane (the library takes a
//! mutable image) into a pooled buffer. [`TagSettings::decimate`] makes the
//! library find quads on a decimated image; corners are refined at full
//! resolution either way.
//!
//! Only codes of the fleet are reported, so clutter that happens to decode
//! as some other code is never seen downstream; a decode whose bits sit
//! closer to the threshold than [`TagSettings::min_decision_margin`] is
//! dropped too. The tracker then checks each sighting's size on the plane
//! of its print (`nadir_tracking`).
//!
//! ```
//! use nadir_pipeline::detect::tags::{TagConfig, TagScanner, TagSettings};
//! use nadir_pipeline::frame::OwnedYuvFrame;
//! use nadir_stitching::rig::{AprilFamily, TagCode};
//!
//! let code = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 7 };
//! let config = TagConfig::for_codes([&code], TagSettings::default()).expect("a tag fleet");
//! let mut scanner = TagScanner::new(&config);
//! let grey = OwnedYuvFrame::filled(320, 240, [126, 128, 128]);
//! assert!(scanner.scan(&grey.as_frame()).is_empty());
//! assert_eq!(scanner.stats().full_scans, 1);
//! ```

mod april;
mod aruco;
mod aruco_data;

use std::sync::Arc;

use nadir_stitching::rig::{Robot, TagCode};
use nadir_tracking::TagSighting;

use crate::frame::YuvFrame;

/// How printed tags are looked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagSettings {
    /// Scan the whole frame every this many frames of a camera (1: every
    /// frame); in between, only around the tags of the frame before.
    pub full_scan_every: u32,
    /// Find quads on an image this many times smaller (1: full resolution).
    pub decimate: f32,
    /// Least decision margin (the library's mean contrast of the bits
    /// against their threshold, 0 to 255) of an AprilTag or ArUco decode.
    pub min_decision_margin: f32,
}

impl Default for TagSettings {
    fn default() -> Self {
        Self { full_scan_every: 10, decimate: 1.0, min_decision_margin: 20.0 }
    }
}

/// What a fleet's printed tags need: the families with their decode tables
/// (built once, shared by every camera), whether to read QR codes, the
/// codes to report, and the settings.
#[derive(Debug, Clone)]
pub struct TagConfig {
    families: Option<Arc<april::Families>>,
    qr: bool,
    codes: Arc<Vec<TagCode>>,
    settings: TagSettings,
}

impl TagConfig {
    /// The configuration for a fleet; `None` when no robot wears a printed tag.
    pub fn for_fleet(robots: &[Robot], settings: TagSettings) -> Option<Self> {
        Self::for_codes(robots.iter().filter_map(|r| r.marker.tag()), settings)
    }

    /// The configuration for these codes; `None` if there are none.
    pub fn for_codes<'a>(
        codes: impl IntoIterator<Item = &'a TagCode>,
        settings: TagSettings,
    ) -> Option<Self> {
        let codes: Vec<TagCode> = codes.into_iter().cloned().collect();
        if codes.is_empty() {
            return None;
        }
        let families = april::Families::of_codes(&codes);
        let qr = codes.iter().any(|c| matches!(c, TagCode::Qr { .. }));
        Some(Self { families, qr, codes: Arc::new(codes), settings })
    }

    /// Its settings.
    pub fn settings(&self) -> TagSettings {
        self.settings
    }
}

/// Counts of a scanner's work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TagStats {
    /// Frames scanned whole.
    pub full_scans: u64,
    /// Frames scanned in windows only.
    pub windowed_scans: u64,
    /// Frames with nothing to look at (no full scan due, no tag before).
    pub skipped: u64,
    /// Decodes of a fleet code dropped for a low decision margin.
    pub weak_decodes: u64,
}

/// A pixel box, half-open: x0..x1, y0..y1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Window {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Window {
    fn overlaps(&self, other: &Window) -> bool {
        self.x0 < other.x1 && other.x0 < self.x1 && self.y0 < other.y1 && other.y0 < self.y1
    }

    fn union(&self, other: &Window) -> Window {
        Window {
            x0: self.x0.min(other.x0),
            y0: self.y0.min(other.y0),
            x1: self.x1.max(other.x1),
            y1: self.y1.max(other.y1),
        }
    }
}

/// Least growth of a window around a tag, pixels.
const MIN_WINDOW_MARGIN_PX: f64 = 16.0;

/// One camera's printed-tag detection (module doc).
#[derive(Debug)]
pub struct TagScanner {
    config: TagConfig,
    april: Option<april::QuadDetector>,
    frames: u64,
    /// The tags of the frame before: code, corners, and their motion
    /// since the frame before that (pixels per frame).
    last: Vec<(TagSighting, [f64; 2])>,
    buffer: Vec<u8>,
    stats: TagStats,
}

impl TagScanner {
    /// A scanner for one camera.
    pub fn new(config: &TagConfig) -> Self {
        let april = config
            .families
            .clone()
            .map(|families| april::QuadDetector::new(families, config.settings.decimate));
        Self {
            config: config.clone(),
            april,
            frames: 0,
            last: Vec::new(),
            buffer: Vec::new(),
            stats: TagStats::default(),
        }
    }

    /// Its counts so far.
    pub fn stats(&self) -> TagStats {
        self.stats
    }

    /// The fleet's tags in `frame` (its luma plane), corners in raw pixels.
    pub fn scan(&mut self, frame: &YuvFrame<'_>) -> Vec<TagSighting> {
        let (width, height) = (frame.width as usize, frame.height as usize);
        let every = u64::from(self.config.settings.full_scan_every.max(1));
        let full = self.frames % every == 0;
        self.frames += 1;
        let windows = if full {
            self.stats.full_scans += 1;
            vec![Window { x0: 0, y0: 0, x1: width, y1: height }]
        } else if self.last.is_empty() {
            self.stats.skipped += 1;
            return Vec::new();
        } else {
            self.stats.windowed_scans += 1;
            merge(
                self.last.iter().filter_map(|(s, v)| window_ahead(s, *v, width, height)).collect(),
            )
        };
        let mut found: Vec<(TagSighting, f32)> = Vec::new();
        for window in windows {
            self.scan_window(frame, window, &mut found);
        }
        // One sighting per code: two windows may both hold a tag.
        found.sort_by(|a, b| b.1.total_cmp(&a.1));
        let mut sightings: Vec<TagSighting> = Vec::with_capacity(found.len());
        for (sighting, _) in found {
            if !sightings.iter().any(|s| s.code == sighting.code) {
                sightings.push(sighting);
            }
        }
        let last = std::mem::take(&mut self.last);
        self.last = sightings
            .iter()
            .map(|s| {
                let before = last.iter().find(|(b, _)| b.code == s.code);
                let motion = before.map_or([0.0; 2], |(b, _)| {
                    let (now, then) = (centre_of(s), centre_of(b));
                    [now[0] - then[0], now[1] - then[1]]
                });
                (s.clone(), motion)
            })
            .collect();
        sightings
    }

    fn scan_window(
        &mut self,
        frame: &YuvFrame<'_>,
        window: Window,
        found: &mut Vec<(TagSighting, f32)>,
    ) {
        let (w, h) = (window.x1 - window.x0, window.y1 - window.y0);
        if w < 8 || h < 8 {
            return;
        }
        self.buffer.clear();
        self.buffer.reserve(w * h);
        for row in window.y0..window.y1 {
            let start = row * frame.y_stride + window.x0;
            self.buffer.extend_from_slice(&frame.y[start..start + w]);
        }
        let offset = [window.x0 as f64, window.y0 as f64];
        let shift = |p: [f64; 2]| [p[0] + offset[0], p[1] + offset[1]];
        if let Some(detector) = &mut self.april {
            for decoded in detector.detect(&mut self.buffer, w, h, w) {
                if !self.config.codes.contains(&decoded.code) {
                    continue;
                }
                if decoded.decision_margin < self.config.settings.min_decision_margin {
                    self.stats.weak_decodes += 1;
                    continue;
                }
                let sighting =
                    TagSighting { code: decoded.code, corners_px: decoded.corners_px.map(shift) };
                found.push((sighting, decoded.decision_margin));
            }
        }
        if self.config.qr {
            let buffer = &self.buffer;
            let mut image =
                rqrr::PreparedImage::prepare_from_greyscale(w, h, |x, y| buffer[y * w + x]);
            for grid in image.detect_grids() {
                let Ok((_, text)) = grid.decode() else { continue };
                let code = TagCode::Qr { text };
                if !self.config.codes.contains(&code) {
                    continue;
                }
                // rqrr's bounds: top-left, top-right, bottom-right, bottom-left.
                let corners_px = grid.bounds.map(|p| shift([f64::from(p.x), f64::from(p.y)]));
                // No decision margin: below any AprilTag's, so that a code
                // seen twice keeps its better sighting.
                found.push((TagSighting { code, corners_px }, 0.0));
            }
        }
    }
}

/// The mean of a sighting's corners, pixels.
fn centre_of(sighting: &TagSighting) -> [f64; 2] {
    let sum = sighting.corners_px.iter().fold([0.0; 2], |s, c| [s[0] + c[0], s[1] + c[1]]);
    [sum[0] / 4.0, sum[1] / 4.0]
}

/// The window in which a tag seen in one frame is looked for in the next:
/// its box moved on by its last motion, grown by its own size and by that
/// motion again (it may speed up, stop or turn).
fn window_ahead(
    sighting: &TagSighting,
    motion: [f64; 2],
    width: usize,
    height: usize,
) -> Option<Window> {
    let xs = sighting.corners_px.map(|p| p[0] + motion[0]);
    let ys = sighting.corners_px.map(|p| p[1] + motion[1]);
    let fold = |v: [f64; 4], f: fn(f64, f64) -> f64, start: f64| v.into_iter().fold(start, f);
    let (x0, x1) = (fold(xs, f64::min, f64::INFINITY), fold(xs, f64::max, f64::NEG_INFINITY));
    let (y0, y1) = (fold(ys, f64::min, f64::INFINITY), fold(ys, f64::max, f64::NEG_INFINITY));
    if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
        return None;
    }
    let margin =
        (x1 - x0).max(y1 - y0).max(MIN_WINDOW_MARGIN_PX) + f64::hypot(motion[0], motion[1]);
    let clamp = |v: f64, limit: usize| v.clamp(0.0, limit as f64) as usize;
    let window = Window {
        x0: clamp((x0 - margin).floor(), width),
        y0: clamp((y0 - margin).floor(), height),
        x1: clamp((x1 + margin).ceil(), width),
        y1: clamp((y1 + margin).ceil(), height),
    };
    (window.x1 > window.x0 && window.y1 > window.y0).then_some(window)
}

/// Merges overlapping windows until none overlap.
fn merge(mut windows: Vec<Window>) -> Vec<Window> {
    let mut merged = true;
    while merged {
        merged = false;
        'outer: for i in 0..windows.len() {
            for j in i + 1..windows.len() {
                if windows[i].overlaps(&windows[j]) {
                    windows[i] = windows[i].union(&windows[j]);
                    windows.swap_remove(j);
                    merged = true;
                    break 'outer;
                }
            }
        }
    }
    windows
}

/// A printed code as cells, to render it (the simulator, tests): `cells`
/// per side of the whole print, its white margin included; `white[row *
/// cells + column]` from the print's top-left. `None` for QR codes (the
/// simulator draws them with its own encoder) and unknown dictionaries.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PrintedPattern {
    /// Cells per side of the whole print.
    pub cells: usize,
    /// Cells per side of the outer black square (markers.md's `size`).
    pub black_cells: usize,
    /// Whether each cell is white, row-major from the top-left.
    pub white: Vec<bool>,
}

impl PrintedPattern {
    /// The pattern of an AprilTag or ArUco code.
    pub fn of(code: &TagCode) -> Option<Self> {
        match code {
            TagCode::AprilTag { family, id } => april::pattern(*family, *id),
            TagCode::Aruco { dictionary, id } => {
                let data = aruco::data(*dictionary)?;
                let code = *data.codes.get(*id as usize)?;
                let n = data.marker_bits as usize;
                // One white cell, the black border, the bits.
                let cells = n + 4;
                let mut white = vec![false; cells * cells];
                for row in 0..cells {
                    for column in 0..cells {
                        let edge =
                            row == 0 || column == 0 || row == cells - 1 || column == cells - 1;
                        let inside = (2..n + 2).contains(&row) && (2..n + 2).contains(&column);
                        white[row * cells + column] = edge
                            || (inside
                                && aruco::bit(
                                    code,
                                    n as u32,
                                    ((column - 2) as u32, (row - 2) as u32),
                                ));
                    }
                }
                Some(Self { cells, black_cells: n + 2, white })
            }
            TagCode::Qr { .. } => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::OwnedYuvFrame;
    use nadir_stitching::rig::{AprilFamily, ArucoDictionary};

    /// A grey image with `pattern`'s black square of `edge_px` centred at
    /// `centre` (raw pixels: pixel (i, j) covers i - 0.5 ..= i + 0.5), its
    /// top edge turned `angle` from the image's (clockwise on screen), on a
    /// dark background; 4 x 4 samples per pixel. Returns the frame and the
    /// black square's true corners, top-left first, clockwise on screen.
    fn render(
        pattern: &PrintedPattern,
        (width, height): (u32, u32),
        centre: [f64; 2],
        edge_px: f64,
        angle: f64,
    ) -> (OwnedYuvFrame, [[f64; 2]; 4]) {
        let mut frame = OwnedYuvFrame::filled(width, height, [60, 128, 128]);
        let cell_px = edge_px / pattern.black_cells as f64;
        let half_print = cell_px * pattern.cells as f64 / 2.0;
        let (s, c) = angle.sin_cos();
        let to_image = |x: f64, y: f64| [centre[0] + c * x - s * y, centre[1] + s * x + c * y];
        let reach = half_print * std::f64::consts::SQRT_2 + 2.0;
        let y_stride = width as usize;
        let luma = &mut frame.y;
        for j in ((centre[1] - reach).max(0.0) as u32)
            ..((centre[1] + reach).min(f64::from(height)) as u32)
        {
            for i in ((centre[0] - reach).max(0.0) as u32)
                ..((centre[0] + reach).min(f64::from(width)) as u32)
            {
                let mut sum: f64 = 0.0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let px = f64::from(i) - 0.5 + (f64::from(sx) + 0.5) / 4.0 - centre[0];
                        let py = f64::from(j) - 0.5 + (f64::from(sy) + 0.5) / 4.0 - centre[1];
                        // Into the print's frame (x right, y down its image).
                        let (x, y) = (c * px + s * py, -s * px + c * py);
                        let (column, row) =
                            ((x + half_print) / cell_px, (y + half_print) / cell_px);
                        sum += if column < 0.0
                            || row < 0.0
                            || column >= pattern.cells as f64
                            || row >= pattern.cells as f64
                        {
                            60.0
                        } else if pattern.white[row as usize * pattern.cells + column as usize] {
                            230.0
                        } else {
                            25.0
                        };
                    }
                }
                luma[j as usize * y_stride + i as usize] = (sum / 16.0).round() as u8;
            }
        }
        let h = edge_px / 2.0;
        (frame, [to_image(-h, -h), to_image(h, -h), to_image(h, h), to_image(-h, h)])
    }

    fn scan_once(code: &TagCode, frame: &OwnedYuvFrame) -> Vec<TagSighting> {
        let config = TagConfig::for_codes([code], TagSettings::default()).unwrap();
        TagScanner::new(&config).scan(&frame.as_frame())
    }

    #[test]
    fn tags_of_every_family_decode_with_their_corners_in_order() {
        let codes = [
            TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 7 },
            TagCode::AprilTag { family: AprilFamily::Tag25h9, id: 3 },
            TagCode::AprilTag { family: AprilFamily::Tag16h5, id: 11 },
            TagCode::Aruco { dictionary: ArucoDictionary { bits: 4, count: 50 }, id: 7 },
            TagCode::Aruco { dictionary: ArucoDictionary { bits: 6, count: 250 }, id: 201 },
            TagCode::Aruco { dictionary: ArucoDictionary { bits: 5, count: 100 }, id: 42 },
        ];
        let mut worst_px: f64 = 0.0;
        for code in &codes {
            let pattern = PrintedPattern::of(code).unwrap();
            for (k, angle) in [0.0f64, 0.4, 1.7, 3.0, -2.2, -0.9].into_iter().enumerate() {
                let centre = [160.3 + 7.1 * k as f64, 118.6 - 3.3 * k as f64];
                let (frame, truth) = render(&pattern, (320, 240), centre, 48.0, angle);
                let seen = scan_once(code, &frame);
                assert_eq!(seen.len(), 1, "{code:?} at {angle}: {seen:?}");
                assert_eq!(&seen[0].code, code);
                for (corner, truth) in seen[0].corners_px.iter().zip(truth) {
                    let error = f64::hypot(corner[0] - truth[0], corner[1] - truth[1]);
                    worst_px = worst_px.max(error);
                    assert!(
                        error < 0.25,
                        "{code:?} at {angle}: {:?} vs {truth:?}",
                        seen[0].corners_px
                    );
                }
            }
        }
        println!("worst corner error {worst_px:.3} px");
    }

    #[test]
    fn another_code_or_a_blank_frame_gives_nothing() {
        let seven = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 7 };
        let eight = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 8 };
        let (frame, _) =
            render(&PrintedPattern::of(&seven).unwrap(), (320, 240), [150.0, 110.0], 50.0, 0.3);
        assert!(scan_once(&eight, &frame).is_empty());
        assert_eq!(scan_once(&seven, &frame).len(), 1);
    }

    #[test]
    fn between_full_scans_only_windows_around_the_last_tags_are_scanned() {
        let code = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 5 };
        let other = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 6 };
        let settings = TagSettings { full_scan_every: 4, ..TagSettings::default() };
        let config = TagConfig::for_codes([&code, &other], settings).unwrap();
        let mut scanner = TagScanner::new(&config);
        let pattern = PrintedPattern::of(&code).unwrap();
        for k in 0..8 {
            // It moves 6 px a frame; a second tag appears at frame 2.
            let centre = [100.0 + 6.0 * k as f64, 120.0];
            let (mut frame, _) = render(&pattern, (400, 240), centre, 40.0, 0.2);
            if k >= 2 {
                let (second, _) = render(
                    &PrintedPattern::of(&other).unwrap(),
                    (400, 240),
                    [320.0, 120.0],
                    40.0,
                    0.0,
                );
                for row in 60..180 {
                    let at = row * 400;
                    frame.y[at + 260..at + 380].copy_from_slice(&second.y[at + 260..at + 380]);
                }
            }
            let seen = scanner.scan(&frame.as_frame());
            let codes: Vec<&TagCode> = seen.iter().map(|s| &s.code).collect();
            // Frames 0 and 4 are full scans: the second tag waits for frame 4.
            let expected = if k >= 4 { vec![&code, &other] } else { vec![&code] };
            let mut codes_sorted = codes.clone();
            codes_sorted.sort();
            assert_eq!(codes_sorted, expected, "frame {k}");
        }
        assert_eq!((scanner.stats().full_scans, scanner.stats().windowed_scans), (2, 6));
    }
}
