//! Printed tags (markers.md, Printed tags): AprilTag and ArUco through the
//! AprilRobotics library, QR codes through `quircs` (a port of quirc) with
//! its geometry measured again, found on the luma plane
//! as the decoder gives it.
//!
//! A [`TagScanner`] serves one camera. It scans the whole frame every
//! [`TagSettings::full_scan_every`] frames and otherwise only windows
//! around the tags it found in the frame before: each tag's box moved on
//! by its motion since the frame before that, grown by the tag's own size
//! and by that motion again (a robot may speed up, stop or turn in place).
//! So a frame costs a full scan only when something new may have appeared.
//! A window is copied out of the plane (the library takes a mutable image)
//! into a pooled buffer.
//!
//! QR codes are read by quirc in the whole frame every frame, and where
//! quirc misses one (it does in about half the frames at 2 px a module),
//! it is followed: from its corners in the frame before (moved by their
//! motion) or where the tracker's hint puts it, its finder patterns'
//! centroids are settled again and its modules read there. They must
//! decode to its text, or (not decoding to another) agree with its modules
//! as last decoded (by any camera) on
//! [`QR_TEMPLATE_AGREEMENT`] of the modules away from the finder patterns
//! and by [`QR_TEMPLATE_MARGIN`] better than with any other fleet code's;
//! and no other code may have been read there this frame.
//!
//! [`TagSettings::decimate`] makes the library find quads on a decimated
//! image (corners are refined at full resolution either way): by a given
//! factor, or by default per camera by the largest its fleet's smallest
//! AprilTag or ArUco tag allows ([`decimation_for`]).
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

use crate::detect::backend::TagHint;
use crate::frame::YuvFrame;

/// How printed tags are looked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagSettings {
    /// Scan the whole frame every this many frames of a camera (1: every
    /// frame); in between, only around the tags of the frame before.
    pub full_scan_every: u32,
    /// Find quads on an image this many times smaller (1: full resolution;
    /// 1.5 or a whole number); `None`: per camera, as its smallest tag in
    /// pixels allows ([`decimation_for`], 1 where the scanner is told none).
    pub decimate: Option<f32>,
    /// Least decision margin (the library's mean contrast of the bits
    /// against their threshold, 0 to 255) of an AprilTag or ArUco decode.
    pub min_decision_margin: f32,
}

impl Default for TagSettings {
    fn default() -> Self {
        Self { full_scan_every: 10, decimate: None, min_decision_margin: 20.0 }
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
    /// QR codes' modules as decoded by any camera's scanner.
    qr_templates: Arc<std::sync::Mutex<Vec<QrTemplate>>>,
    /// Per camera, the decimation its tags allow (where the settings
    /// leave it to the camera).
    camera_decimation: Arc<Vec<f32>>,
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
        Some(Self {
            families,
            qr,
            codes: Arc::new(codes),
            settings,
            qr_templates: Arc::default(),
            camera_decimation: Arc::default(),
        })
    }

    /// Its settings.
    pub fn settings(&self) -> TagSettings {
        self.settings
    }

    /// With `decimation[camera]` for each camera whose decimation the
    /// settings leave to it ([`decimation_for`]).
    pub fn with_camera_decimation(mut self, decimation: Vec<f32>) -> Self {
        self.camera_decimation = Arc::new(decimation);
        self
    }

    /// The decimation camera `camera`'s scanner finds quads at.
    pub fn decimation(&self, camera: usize) -> f32 {
        self.settings
            .decimate
            .or_else(|| self.camera_decimation.get(camera).copied())
            .unwrap_or(1.0)
    }

    /// Whether the fleet wears AprilTag or ArUco tags (which decimation is for).
    pub fn has_quad_tags(&self) -> bool {
        self.families.is_some()
    }
}

/// Least side, pixels on the decimated image, of a tag whose quads are
/// found decimated. Rendered tags of every family are found at every
/// rotation down to 12 px and lost at 10
/// (`tags_at_the_least_decimated_size_are_found` holds this size); the
/// rest is margin for blur and the codec.
pub const MIN_DECIMATED_TAG_PX: f64 = 15.0;

/// The decimation for a camera whose smallest AprilTag or ArUco tag is
/// `smallest_tag_px` a side (anywhere in its view): 2 or 1.5 where the tag
/// stays [`MIN_DECIMATED_TAG_PX`] decimated, else 1. Never more than 2:
/// a full scan at 2 costs about a third of one at 1, and more would lose
/// tags that tilt or blur.
pub fn decimation_for(smallest_tag_px: f64) -> f32 {
    if smallest_tag_px >= 2.0 * MIN_DECIMATED_TAG_PX {
        2.0
    } else if smallest_tag_px >= 1.5 * MIN_DECIMATED_TAG_PX {
        1.5
    } else {
        1.0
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
    /// QR codes read where they were expected, quirc not finding them.
    pub followed_qr: u64,
    /// Hinted boxes magnified for quirc.
    pub magnified_qr: u64,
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
    /// The whole pixels of the box (x0, y0, x1, y1) inside an image of
    /// `size`; empty where none are.
    fn within([x0, y0, x1, y1]: [f64; 4], (width, height): (usize, usize)) -> Window {
        let clamp = |v: f64, limit: usize| v.clamp(0.0, limit as f64) as usize;
        Window {
            x0: clamp(x0.floor(), width),
            y0: clamp(y0.floor(), height),
            x1: clamp(x1.ceil(), width),
            y1: clamp(y1.ceil(), height),
        }
    }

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
    /// The QR decoder and its working buffers, once a QR code is looked for.
    qr: Option<quircs::Quirc>,
    /// Each QR code's modules as last decoded by any camera (copied from
    /// the shared ones each frame).
    qr_templates: Vec<QrTemplate>,
    /// How many modules along its motion from its hinted place a QR code
    /// was when a hint last placed one (the hints lag the frames).
    qr_hint_along: i32,
    stats: TagStats,
}

impl TagScanner {
    /// A scanner for a camera whose decimation the configuration does not
    /// know (the settings' factor, else 1).
    pub fn new(config: &TagConfig) -> Self {
        Self::for_camera(config, usize::MAX)
    }

    /// A scanner for camera `camera` of the rig.
    pub fn for_camera(config: &TagConfig, camera: usize) -> Self {
        let decimate = config.decimation(camera);
        let april =
            config.families.clone().map(|families| april::QuadDetector::new(families, decimate));
        Self {
            config: config.clone(),
            april,
            frames: 0,
            last: Vec::new(),
            buffer: Vec::new(),
            qr: None,
            qr_templates: Vec::new(),
            qr_hint_along: 0,
            stats: TagStats::default(),
        }
    }

    /// Its counts so far.
    pub fn stats(&self) -> TagStats {
        self.stats
    }

    /// The fleet's tags in `frame` (its luma plane), corners in raw pixels.
    pub fn scan(&mut self, frame: &YuvFrame<'_>) -> Vec<TagSighting> {
        self.scan_with_hints(frame, &[])
    }

    /// As [`TagScanner::scan`], also looking where `hints` say the tracker
    /// expects a tag (a track coasting out of another camera's view or a
    /// gap): in their boxes between full scans, and a QR code quirc does
    /// not find is read at its hinted corners.
    pub fn scan_with_hints(&mut self, frame: &YuvFrame<'_>, hints: &[TagHint]) -> Vec<TagSighting> {
        let (width, height) = (frame.width as usize, frame.height as usize);
        let every = u64::from(self.config.settings.full_scan_every.max(1));
        let full = self.frames % every == 0;
        self.frames += 1;
        let whole = Window { x0: 0, y0: 0, x1: width, y1: height };
        let mut found: Vec<(TagSighting, f32)> = Vec::new();
        if full {
            self.stats.full_scans += 1;
            self.scan_window(frame, whole, (true, true), &mut found);
        } else {
            // quirc finds symbols again in a window far less often than in
            // the whole frame (its threshold is the window's Otsu): QR codes
            // are read in the whole frame every frame.
            if self.config.qr {
                self.scan_window(frame, whole, (false, true), &mut found);
            }
            // A hint's box as it is: it is grown by 5 cm of motion and
            // twice the track's sigma already, and the tag's own sighting
            // takes over once found (its motion lead would cost windows
            // far larger than the tags).
            let hinted = hints.iter().map(|hint| Window::within(hint.window_px, (width, height)));
            let windows: Vec<Window> = self
                .last
                .iter()
                .filter(|(s, _)| !matches!(s.code, TagCode::Qr { .. }))
                .filter_map(|(s, v)| window_ahead(s, *v, width, height))
                .chain(hinted.filter(|w| w.x1 > w.x0 && w.y1 > w.y0))
                .collect();
            if windows.is_empty() && !self.config.qr {
                self.stats.skipped += 1;
            } else {
                self.stats.windowed_scans += 1;
            }
            for window in merge(windows) {
                self.scan_window(frame, window, (true, false), &mut found);
            }
        }
        if self.config.qr {
            self.follow_qr(frame, hints, &mut found);
            self.magnify_hinted_qr(frame, hints, &mut found);
            // A camera's first frame has nothing to follow yet: quirc also
            // reads it magnified, once (it finds a symbol at 2 px a module
            // in about half the frames, far more often at 4).
            let unread = |found: &[(TagSighting, f32)]| {
                self.config.codes.iter().any(|code| {
                    matches!(code, TagCode::Qr { .. })
                        && !found.iter().any(|(s, _)| s.code == *code)
                })
            };
            if self.frames == 1 && unread(&found) {
                self.magnify_qr(frame, whole, &mut found);
                // Four times the frame: not kept for the windows after.
                self.buffer = Vec::new();
            }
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
                    let (now, then) =
                        (centre_of_corners(&s.corners_px), centre_of_corners(&b.corners_px));
                    [now[0] - then[0], now[1] - then[1]]
                });
                (s.clone(), motion)
            })
            .collect();
        sightings
    }

    /// Reads each QR code of the frame before (moved by its motion, or
    /// where it was) and each hinted one that quirc did not find this
    /// frame at its expected corners: quirc finds a symbol at 2 to 3 px a
    /// module in only about half the frames, but the finder patterns'
    /// centroids settle from a start a module or so off and the modules
    /// read there decode or match the code's own (module doc).
    fn follow_qr(
        &mut self,
        frame: &YuvFrame<'_>,
        hints: &[TagHint],
        found: &mut Vec<(TagSighting, f32)>,
    ) {
        // Each code's modules as last decoded by any camera: a code
        // crossing into this camera's view at 2 px a module may never
        // decode here.
        if let Ok(shared) = self.config.qr_templates.lock() {
            self.qr_templates.clone_from(&shared);
        }
        let moved =
            |c: [[f64; 2]; 4], m: [f64; 2], k: f64| c.map(|p| [p[0] + k * m[0], p[1] + k * m[1]]);
        // The frame before's sightings, moved by their motion or not; the
        // hints at each set they may lag by.
        let (width, height) = (f64::from(frame.width), f64::from(frame.height));
        let inside = |c: &[[f64; 2]; 4]| {
            c.iter().all(|p| (0.0..width).contains(&p[0]) && (0.0..height).contains(&p[1]))
        };
        // Codes quirc read this frame need no places: none are made for them.
        let unread = |code: &TagCode| {
            matches!(code, TagCode::Qr { .. }) && !found.iter().any(|(s, _)| s.code == *code)
        };
        let mut predictions: Vec<QrPrediction> = self
            .last
            .iter()
            .filter(|(s, _)| unread(&s.code))
            .flat_map(|(s, m)| {
                [1.0, 0.0].map(|k| (s.code.clone(), moved(s.corners_px, *m, k), None))
            })
            .collect();
        // A code that stood still (a robot parked, or turning in place)
        // and is not where it was has driven off along its heading.
        let driven_off: Vec<QrPrediction> = self
            .last
            .iter()
            .filter(|(s, m)| {
                unread(&s.code) && f64::hypot(m[0], m[1]) < 0.25 * module_of(&s.corners_px)
            })
            .flat_map(|(s, _)| along_heading(&s.code, s.corners_px))
            .collect();
        predictions.extend(driven_off);
        for hint in hints.iter().filter(|h| unread(&h.code)) {
            if let Some(corners) = hint.corners_px {
                predictions.extend(self.hinted_starts(hint, corners));
            }
        }
        predictions
            .retain(|(code, corners, _)| inside(corners) && self.config.codes.contains(code));
        let grey = Luma {
            data: frame.y,
            width: frame.width as usize,
            height: frame.height as usize,
            stride: frame.y_stride,
        };
        for (code, start, along) in predictions {
            let TagCode::Qr { text } = &code else { continue };
            if found.iter().any(|(s, _)| s.code == code) {
                continue;
            }
            // Where another code was read this frame, this one is not.
            let taken = |corners: &[[f64; 2]; 4], found: &[(TagSighting, f32)]| {
                let (centre, edge) = (centre_of_corners(corners), edge_of(corners));
                found.iter().any(|(s, _)| {
                    let other = centre_of_corners(&s.corners_px);
                    f64::hypot(other[0] - centre[0], other[1] - centre[1]) < edge
                })
            };
            if taken(&start, found) {
                continue;
            }
            let template = self.qr_templates.iter().position(|t| t.text == *text);
            let known = template.map(|k| [self.qr_templates[k].modules]);
            let sizes: &[i32] = match &known {
                Some(one) => one,
                None => &QR_SIZES,
            };
            'sizes: for &modules in sizes {
                {
                    let Some(geometry) = QrGeometry::measure(grey, start, f64::from(modules))
                    else {
                        continue;
                    };
                    if taken(&geometry.corners(f64::from(modules)), found) {
                        continue;
                    }
                    let mut symbol = quircs::Code { size: modules, ..Default::default() };
                    geometry.sample(grey, modules, &mut symbol.cell_bitmap);
                    let payload = symbol.decode().ok().map(|data| data.payload);
                    if payload.as_ref().is_some_and(|p| p != text.as_bytes()) {
                        // Another code's place: its modules say so.
                        continue;
                    }
                    let decoded = payload.is_some();
                    // Where the modules do not decode (2 px modules blurred
                    // by the codec), they are compared with the code's own
                    // modules as decoded before, and must agree with them
                    // clearly better than with any other fleet code's
                    // known modules: codes of similar text and the same
                    // mask agree on up to about 0.87 of them, a wrong place
                    // on about half.
                    let matched = decoded
                        || template.is_some_and(|k| {
                            let agreement = self.qr_templates[k].agreement(&symbol.cell_bitmap);
                            let rival = self
                                .qr_templates
                                .iter()
                                .enumerate()
                                .filter(|&(j, t)| j != k && t.modules == modules)
                                .map(|(_, t)| t.agreement(&symbol.cell_bitmap))
                                .fold(0.0, f64::max);
                            agreement >= QR_TEMPLATE_AGREEMENT
                                && agreement >= rival + QR_TEMPLATE_MARGIN
                        });
                    if !matched {
                        continue;
                    }
                    if decoded {
                        self.keep_template(&code, modules, &symbol.cell_bitmap);
                    }
                    self.stats.followed_qr += 1;
                    if let Some(along) = along {
                        self.qr_hint_along = along;
                    }
                    let corners = geometry.refined_corners(grey, f64::from(modules));
                    found.push((TagSighting { code: code.clone(), corners_px: corners }, 0.0));
                    break 'sizes;
                }
            }
        }
    }

    /// The places a hinted QR code is tried at, nearest the likeliest
    /// first, at most [`QR_HINT_STARTS`]: a coasting track's prediction
    /// lags the frame by some sets and its speed decays while unseen, so
    /// the corners are moved whole modules along the track's motion (from
    /// 2 back to as far as [`TagHint::LEAD_SETS`] of it and 3 more) and
    /// one module to either side; around the hint itself where it does
    /// not move. The centroids settle from about a module off.
    fn hinted_starts(&self, hint: &TagHint, corners: [[f64; 2]; 4]) -> Vec<QrPrediction> {
        let (code, motion) = (&hint.code, hint.motion_px);
        let module = module_of(&corners);
        let speed = f64::hypot(motion[0], motion[1]);
        let moving = speed > 0.25 * module;
        let (along, side) = if moving {
            let u = [motion[0] / speed, motion[1] / speed];
            (u, [-u[1], u[0]])
        } else {
            ([1.0, 0.0], [0.0, 1.0])
        };
        let (reach, sides) = if moving {
            ((hint.lead_sets() * speed / module).ceil().min(21.0) as i32 + 3, 1)
        } else {
            (2, 2)
        };
        let best = self.qr_hint_along;
        let mut starts: Vec<(i32, i32)> =
            (-2..=reach).flat_map(|k| (-sides..=sides).map(move |t| (k, t))).collect();
        starts.sort_by_key(|&(k, t)| (k - best).abs() + t.abs());
        starts.truncate(QR_HINT_STARTS);
        starts
            .into_iter()
            .map(|(k, t)| {
                let (a, b) = (f64::from(k) * module, f64::from(t) * module);
                let shift = [a * along[0] + b * side[0], a * along[1] + b * side[1]];
                (code.clone(), corners.map(|p| [p[0] + shift[0], p[1] + shift[1]]), Some(k))
            })
            .collect()
    }

    /// Keeps `bitmap` as the modules of `code` (a QR code), here and for
    /// the other cameras.
    fn keep_template(&mut self, code: &TagCode, modules: i32, bitmap: &[u8]) {
        let TagCode::Qr { text } = code else { return };
        QrTemplate::keep(&mut self.qr_templates, text, modules, bitmap);
        if let Ok(mut shared) = self.config.qr_templates.lock() {
            QrTemplate::keep(&mut shared, text, modules, bitmap);
        }
    }

    fn scan_window(
        &mut self,
        frame: &YuvFrame<'_>,
        window: Window,
        families: (bool, bool),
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
        let (april, qr) = families;
        if let (true, Some(detector)) = (april, &mut self.april) {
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
        if qr && self.config.qr {
            let qr = self.qr.get_or_insert_with(quircs::Quirc::default);
            let codes: Vec<quircs::Code> = qr.identify(w, h, &self.buffer).flatten().collect();
            for mut code in codes {
                let rough = code.corners.map(|p| [f64::from(p.x), f64::from(p.y)]);
                let grey = Luma { data: &self.buffer, width: w, height: h, stride: w };
                if let Some(sighting) = read_qr(grey, rough, &mut code, &self.config.codes) {
                    self.keep_template(&sighting.code, code.size.max(21), &code.cell_bitmap);
                    // No decision margin: below any AprilTag's, so that a
                    // code seen twice keeps its better sighting.
                    let corners_px = sighting.corners_px.map(shift);
                    found.push((TagSighting { corners_px, ..sighting }, 0.0));
                }
            }
        }
    }

    /// Looks with quirc, on an image of twice the resolution, in the box
    /// of each hinted QR code not found this frame (a track coasting in
    /// from a gap or another camera's view): quirc's finder search runs in
    /// whole pixels, which at 2 px a module loses symbols that magnified
    /// it keeps. Only hinted boxes are magnified: the whole frame was
    /// tried too and cost a fifth of the QR scene's rate for no recall.
    fn magnify_hinted_qr(
        &mut self,
        frame: &YuvFrame<'_>,
        hints: &[TagHint],
        found: &mut Vec<(TagSighting, f32)>,
    ) {
        let (width, height) = (frame.width as usize, frame.height as usize);
        for hint in hints {
            let lead = hint.lead_sets();
            if !matches!(hint.code, TagCode::Qr { .. })
                || !self.config.codes.contains(&hint.code)
                || found.iter().any(|(s, _)| s.code == hint.code)
            {
                continue;
            }
            // The box holds the code's centre; grown by its edge, it
            // holds all of the code (quirc needs its finders whole).
            let grow = hint.corners_px.map_or(0.0, |c| edge_of(&c));
            let [x0, y0, x1, y1] = hint.window_px;
            let [dx, dy] = hint.motion_px.map(|m| m * lead);
            let window = Window::within(
                [
                    x0 + dx.min(0.0) - grow,
                    y0 + dy.min(0.0) - grow,
                    x1 + dx.max(0.0) + grow,
                    y1 + dy.max(0.0) + grow,
                ],
                (width, height),
            );
            let (w, h) = (window.x1 - window.x0, window.y1 - window.y0);
            if w < 16 || h < 16 || w > QR_MAGNIFIED_MAX_PX || h > QR_MAGNIFIED_MAX_PX {
                continue;
            }
            self.magnify_qr(frame, window, found);
        }
    }

    /// Runs quirc on `window` of `frame` magnified twice.
    fn magnify_qr(
        &mut self,
        frame: &YuvFrame<'_>,
        window: Window,
        found: &mut Vec<(TagSighting, f32)>,
    ) {
        let (width, height) = (frame.width as usize, frame.height as usize);
        let grey = Luma { data: frame.y, width, height, stride: frame.y_stride };
        let (w, h) = (window.x1 - window.x0, window.y1 - window.y0);
        self.stats.magnified_qr += 1;
        magnify(grey, window, &mut self.buffer);
        let qr = self.qr.get_or_insert_with(quircs::Quirc::default);
        let codes: Vec<quircs::Code> = qr.identify(2 * w, 2 * h, &self.buffer).flatten().collect();
        for mut code in codes {
            // Magnified pixel centre (2x + 0.5) is the plane's x / 2 + 0.25.
            let rough = code.corners.map(|p| {
                [
                    window.x0 as f64 + (f64::from(p.x) + 0.5) / 2.0 - 0.5,
                    window.y0 as f64 + (f64::from(p.y) + 0.5) / 2.0 - 0.5,
                ]
            });
            if let Some(sighting) = read_qr(grey, rough, &mut code, &self.config.codes) {
                self.keep_template(&sighting.code, code.size.max(21), &code.cell_bitmap);
                if !found.iter().any(|(s, _)| s.code == sighting.code) {
                    found.push((sighting, 0.0));
                }
            }
        }
    }
}

/// A symbol quirc found at `rough` (its corners in `grey`'s pixels), read
/// (markers.md's corners): quirc's corners are whole pixels and often a
/// module off, and it samples the grid through them, so the finder
/// patterns' measured centres place the symbol, and its modules are read
/// again there when quirc's own reading does not decode (`code`'s cell
/// bitmap is then that reading). `None` unless it decodes to one of `codes`.
fn read_qr(
    grey: Luma<'_>,
    rough: [[f64; 2]; 4],
    code: &mut quircs::Code,
    codes: &[TagCode],
) -> Option<TagSighting> {
    let modules = code.size.max(21);
    let geometry = QrGeometry::measure(grey, rough, f64::from(modules));
    let data = match (code.decode(), &geometry) {
        (Err(_), Some(geometry)) => {
            geometry.sample(grey, modules, &mut code.cell_bitmap);
            code.decode()
        }
        (own, _) => own,
    };
    let text = String::from_utf8(data.ok()?.payload).ok()?;
    let code_of = TagCode::Qr { text };
    if !codes.contains(&code_of) {
        return None;
    }
    let corners_px = geometry.map_or(rough, |g| g.refined_corners(grey, f64::from(modules)));
    Some(TagSighting { code: code_of, corners_px })
}

/// Writes `window` of `grey` at twice its resolution into `out`
/// (bilinear; `2 * w` by `2 * h`, row after row).
fn magnify(grey: Luma<'_>, window: Window, out: &mut Vec<u8>) {
    let (w, h) = (window.x1 - window.x0, window.y1 - window.y0);
    out.clear();
    out.reserve(4 * w * h);
    for row in 0..2 * h {
        // Source position of the magnified pixel's centre.
        let y = window.y0 as f64 + (row as f64 + 0.5) / 2.0 - 0.5;
        for column in 0..2 * w {
            let x = window.x0 as f64 + (column as f64 + 0.5) / 2.0 - 0.5;
            out.push(grey.clamped_bilinear(x, y).round() as u8);
        }
    }
}

/// Largest box, pixels a side, magnified for quirc around a hint.
const QR_MAGNIFIED_MAX_PX: usize = 400;

/// Where a QR code may be: its code, its corners, and for a hint, how
/// many modules along the hint's motion they were moved.
type QrPrediction = (TagCode, [[f64; 2]; 4], Option<i32>);

/// Most places a hinted QR code is tried at in one frame.
const QR_HINT_STARTS: usize = 60;

/// How far along its heading a still QR code is looked for, modules: a
/// robot that drives off at up to 1.5 m/s, seen at 15 frames a second,
/// moves about 17 modules of a 0.12 m code by the next frame.
const QR_DRIVE_OFF_MODULES: i32 = 18;

/// Symbol sizes tried for a QR code not yet decoded in this camera:
/// versions 1 to 4.
const QR_SIZES: [i32; 4] = [21, 25, 29, 33];

/// Least share of a followed QR code's modules outside its finder
/// patterns that must agree with its last decoded modules. A wrong place
/// gives about half; another code of similar text and the same mask up to
/// about 0.87 (hence also [`QR_TEMPLATE_MARGIN`]).
const QR_TEMPLATE_AGREEMENT: f64 = 0.8;

/// How much better a followed QR code's modules must agree with its own
/// than with any other fleet code's known modules.
const QR_TEMPLATE_MARGIN: f64 = 0.1;

/// A QR code's modules as decoded in a camera: what it is followed by.
#[derive(Debug, Clone)]
struct QrTemplate {
    text: String,
    modules: i32,
    /// quirc's cell bitmap: bit `row * modules + column` set where dark.
    bitmap: Vec<u8>,
}

impl QrTemplate {
    /// Keeps `bitmap` as `text`'s modules.
    fn keep(templates: &mut Vec<QrTemplate>, text: &str, modules: i32, bitmap: &[u8]) {
        let bytes = ((modules * modules) as usize).div_ceil(8);
        let template =
            QrTemplate { text: text.to_owned(), modules, bitmap: bitmap[..bytes].to_vec() };
        match templates.iter_mut().find(|t| t.text == text) {
            Some(slot) => *slot = template,
            None => templates.push(template),
        }
    }

    /// The share of modules outside the finder patterns and their
    /// separators (8 x 8 at three corners) on which `bitmap` agrees.
    fn agreement(&self, bitmap: &[u8]) -> f64 {
        let n = self.modules as usize;
        let bit = |b: &[u8], i: usize| b[i >> 3] >> (i & 7) & 1;
        let (mut same, mut total) = (0u32, 0u32);
        for row in 0..n {
            for column in 0..n {
                let finder =
                    (row < 8 && (column < 8 || column >= n - 8)) || (row >= n - 8 && column < 8);
                if finder {
                    continue;
                }
                let i = row * n + column;
                total += 1;
                same += u32::from(bit(&self.bitmap, i) == bit(bitmap, i));
            }
        }
        f64::from(same) / f64::from(total.max(1))
    }
}

/// A luma plane, or a window copied out of one.
#[derive(Debug, Clone, Copy)]
struct Luma<'a> {
    data: &'a [u8],
    width: usize,
    height: usize,
    stride: usize,
}

impl Luma<'_> {
    fn at(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.stride + x]
    }

    /// The bilinear value at (x, y) moved onto the plane (its border
    /// pixels continue outwards).
    fn clamped_bilinear(&self, x: f64, y: f64) -> f64 {
        let x = x.clamp(0.0, (self.width.max(1) - 1) as f64);
        let y = y.clamp(0.0, (self.height.max(1) - 1) as f64);
        self.bilinear(x, y).unwrap_or(0.0)
    }

    /// The bilinear value at pixel centre coordinates (x, y); `None`
    /// outside the plane.
    fn bilinear(&self, x: f64, y: f64) -> Option<f64> {
        if !(x >= 0.0 && y >= 0.0 && x <= (self.width - 1) as f64 && y <= (self.height - 1) as f64)
        {
            return None;
        }
        let (i, j) = (x.floor() as usize, y.floor() as usize);
        let (i1, j1) = ((i + 1).min(self.width - 1), (j + 1).min(self.height - 1));
        let (fx, fy) = (x - i as f64, y - j as f64);
        let v = |i: usize, j: usize| f64::from(self.at(i, j));
        let top = v(i, j) * (1.0 - fx) + v(i1, j) * fx;
        let bottom = v(i, j1) * (1.0 - fx) + v(i1, j1) * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }
}

/// A straight line in pixels: a point on it and its unit direction.
#[derive(Debug, Clone, Copy)]
struct Line {
    point: [f64; 2],
    direction: [f64; 2],
}

impl Line {
    /// The total-least-squares line of `points`; `None` for fewer than 2
    /// or points that spread no direction. Its residual must be small
    /// (RMS under 0.35 px): an edge that is not straight is not one.
    fn fit(points: &[[f64; 2]]) -> Option<Line> {
        if points.len() < 2 {
            return None;
        }
        let n = points.len() as f64;
        let mean = points.iter().fold([0.0; 2], |s, p| [s[0] + p[0] / n, s[1] + p[1] / n]);
        let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
        for p in points {
            let (dx, dy) = (p[0] - mean[0], p[1] - mean[1]);
            xx += dx * dx;
            xy += dx * dy;
            yy += dy * dy;
        }
        // The major axis of the scatter.
        let angle = 0.5 * (2.0 * xy).atan2(xx - yy);
        let direction = [angle.cos(), angle.sin()];
        let line = Line { point: mean, direction };
        let rms = (points.iter().map(|p| line.distance(*p).powi(2)).sum::<f64>() / n).sqrt();
        (xx + yy > 1.0 && rms < 0.35).then_some(line)
    }

    /// The line of `direction` through the mean of `points`.
    fn through_mean(points: &[[f64; 2]], direction: [f64; 2]) -> Line {
        let n = points.len().max(1) as f64;
        let point = points.iter().fold([0.0; 2], |s, p| [s[0] + p[0] / n, s[1] + p[1] / n]);
        Line { point, direction }
    }

    fn distance(&self, p: [f64; 2]) -> f64 {
        let (dx, dy) = (p[0] - self.point[0], p[1] - self.point[1]);
        (dx * self.direction[1] - dy * self.direction[0]).abs()
    }

    /// Where two lines meet; `None` if they are (nearly) parallel.
    fn meet(&self, other: &Line) -> Option<[f64; 2]> {
        let [a, b] = self.direction;
        let [c, d] = other.direction;
        let det = a * (-d) - (-c) * b;
        if det.abs() < 1e-6 {
            return None;
        }
        let (rx, ry) = (other.point[0] - self.point[0], other.point[1] - self.point[1]);
        let t = (rx * (-d) - (-c) * ry) / det;
        Some([self.point[0] + t * a, self.point[1] + t * b])
    }
}

/// Where a QR symbol lies: its top-left finder pattern's centre and one
/// module along its columns (`across`) and rows (`down`), pixels.
#[derive(Debug, Clone, Copy)]
struct QrGeometry {
    origin: [f64; 2],
    across: [f64; 2],
    down: [f64; 2],
}

impl QrGeometry {
    /// The finder patterns' centres (modules 3.5 in from the top-left,
    /// top-right and bottom-left corners): each the centroid of the
    /// darkness (below the mid grey of its window) in a window of 8 x 8
    /// modules along the symbol's axes, from `rough` and moved three
    /// times. A finder's rings are symmetric about its centre, so the
    /// centroid is the centre to a small part of a pixel; the symbol is the
    /// parallelogram they span (a code a few centimetres across has no
    /// perspective to speak of). `None` where a window leaves the image.
    fn measure(grey: Luma<'_>, rough: [[f64; 2]; 4], modules: f64) -> Option<Self> {
        let at = |(a, b): (f64, f64)| {
            // Bilinear in the symbol's unit square, (a, b) = (column, row) / modules.
            let [tl, tr, br, bl] = rough;
            let top = [tl[0] + a * (tr[0] - tl[0]), tl[1] + a * (tr[1] - tl[1])];
            let bottom = [bl[0] + a * (br[0] - bl[0]), bl[1] + a * (br[1] - bl[1])];
            [top[0] + b * (bottom[0] - top[0]), top[1] + b * (bottom[1] - top[1])]
        };
        let f = 3.5 / modules;
        let mut centres = [(f, f), (1.0 - f, f), (f, 1.0 - f)].map(at);
        let span = modules - 7.0;
        let step =
            |from: [f64; 2], to: [f64; 2]| [(to[0] - from[0]) / span, (to[1] - from[1]) / span];
        for _ in 0..3 {
            let (across, down) = (step(centres[0], centres[1]), step(centres[0], centres[2]));
            for centre in &mut centres {
                *centre = dark_centroid(grey, *centre, across, down)?;
            }
        }
        Some(Self {
            origin: centres[0],
            across: step(centres[0], centres[1]),
            down: step(centres[0], centres[2]),
        })
    }

    /// The pixel at module coordinates (column, row) from the symbol's corner.
    fn pixel(&self, column: f64, row: f64) -> [f64; 2] {
        let (a, d) = (column - 3.5, row - 3.5);
        [
            self.origin[0] + a * self.across[0] + d * self.down[0],
            self.origin[1] + a * self.across[1] + d * self.down[1],
        ]
    }

    /// The symbol's corners: top-left, top-right, bottom-right, bottom-left.
    fn corners(&self, modules: f64) -> [[f64; 2]; 4] {
        let m = modules;
        [self.pixel(0.0, 0.0), self.pixel(m, 0.0), self.pixel(m, m), self.pixel(0.0, m)]
    }

    /// The symbol's corners from its edges: the outer edges of its three
    /// finder patterns (against the quiet zone) found to a small part of a
    /// pixel where their profile crosses halfway from the ring to the
    /// white, 11 points along each; the top edge fitted to the top-left
    /// and top-right finders' points and the left edge to the top-left and
    /// bottom-left ones (a lever of the whole symbol), the right and
    /// bottom edges parallel to them through their own finder's points.
    /// The centroids' corners ([`QrGeometry::corners`]) where an edge is
    /// not found or the fit strays more than a module from them.
    fn refined_corners(&self, grey: Luma<'_>, modules: f64) -> [[f64; 2]; 4] {
        let rough = self.corners(modules);
        self.edge_corners(grey, modules)
            .filter(|refined| {
                let module = f64::hypot(self.across[0], self.across[1]);
                refined
                    .iter()
                    .zip(&rough)
                    .all(|(a, b)| f64::hypot(a[0] - b[0], a[1] - b[1]) < module)
            })
            .unwrap_or(rough)
    }

    fn edge_corners(&self, grey: Luma<'_>, modules: f64) -> Option<[[f64; 2]; 4]> {
        let m = modules;
        // Each edge segment: the module coordinate fixed (column or row),
        // the span along it, and the outward normal in module coordinates.
        let points = |fixed_column: Option<f64>,
                      fixed_row: Option<f64>,
                      from: f64,
                      outward: (f64, f64)| {
            let mut found = Vec::with_capacity(11);
            for k in 0..11 {
                let t = from + 1.0 + 0.5 * f64::from(k);
                let (column, row) = (fixed_column.unwrap_or(t), fixed_row.unwrap_or(t));
                let at = |d: f64| {
                    let [x, y] = self.pixel(column + d * outward.0, row + d * outward.1);
                    grey.bilinear(x, y)
                };
                let (dark, white) = (at(-0.5)?, at(1.0)?);
                if white < dark + 30.0 {
                    continue;
                }
                let mid = (dark + white) / 2.0;
                let mut previous = (-0.5, dark);
                for step in 1..=12 {
                    let d = -0.5 + 0.125 * f64::from(step);
                    let value = at(d)?;
                    if value >= mid {
                        let crossing = previous.0
                            + 0.125 * (mid - previous.1) / (value - previous.1).max(1e-9);
                        found.push(
                            self.pixel(column + crossing * outward.0, row + crossing * outward.1),
                        );
                        break;
                    }
                    previous = (d, value);
                }
            }
            (found.len() >= 8).then_some(found)
        };
        let top: Vec<[f64; 2]> = [
            points(None, Some(0.0), 0.0, (0.0, -1.0))?,
            points(None, Some(0.0), m - 7.0, (0.0, -1.0))?,
        ]
        .concat();
        let left: Vec<[f64; 2]> = [
            points(Some(0.0), None, 0.0, (-1.0, 0.0))?,
            points(Some(0.0), None, m - 7.0, (-1.0, 0.0))?,
        ]
        .concat();
        let right = points(Some(m), None, 0.0, (1.0, 0.0))?;
        let bottom = points(None, Some(m), 0.0, (0.0, 1.0))?;
        let top_line = Line::fit(&top)?;
        let left_line = Line::fit(&left)?;
        let right_line = Line::through_mean(&right, left_line.direction);
        let bottom_line = Line::through_mean(&bottom, top_line.direction);
        Some([
            top_line.meet(&left_line)?,
            top_line.meet(&right_line)?,
            bottom_line.meet(&right_line)?,
            bottom_line.meet(&left_line)?,
        ])
    }

    /// Reads every module at its centre (bilinear), dark below the middle
    /// of the 5th and 95th percentiles, into quirc's cell bitmap.
    fn sample(&self, grey: Luma<'_>, modules: i32, bitmap: &mut [u8]) {
        let n = modules as usize;
        let mut values = Vec::with_capacity(n * n);
        for row in 0..n {
            for column in 0..n {
                let [x, y] = self.pixel(column as f64 + 0.5, row as f64 + 0.5);
                values.push(grey.clamped_bilinear(x, y));
            }
        }
        let mut sorted = values.clone();
        sorted.sort_by(f64::total_cmp);
        let threshold = (sorted[sorted.len() / 20] + sorted[sorted.len() * 19 / 20]) / 2.0;
        bitmap.iter_mut().for_each(|b| *b = 0);
        for (i, value) in values.into_iter().enumerate() {
            if value < threshold && (i >> 3) < bitmap.len() {
                bitmap[i >> 3] |= 1 << (i & 7);
            }
        }
    }
}

/// The centroid of darkness in the window of +-4 modules (`across`,
/// `down`: one module each) around `centre`; `None` if the window leaves
/// the image or holds no contrast.
fn dark_centroid(
    grey: Luma<'_>,
    centre: [f64; 2],
    across: [f64; 2],
    down: [f64; 2],
) -> Option<[f64; 2]> {
    let (w, h) = (grey.width, grey.height);
    let half = 4.0;
    // Half the box of a square `half` modules out, along x and along y.
    let span = |half: f64| {
        (half * (across[0].abs() + down[0].abs()), half * (across[1].abs() + down[1].abs()))
    };
    // The finder itself (3.5 modules out) must be in the image; the white
    // separator around it, which weighs nothing, may be cut by the border.
    let finder = span(3.5);
    if centre[0] - finder.0 < -0.5
        || centre[1] - finder.1 < -0.5
        || centre[0] + finder.0 > w as f64 - 0.5
        || centre[1] + finder.1 > h as f64 - 0.5
    {
        return None;
    }
    let reach = span(half);
    let x0 = (centre[0] - reach.0).floor().max(0.0);
    let y0 = (centre[1] - reach.1).floor().max(0.0);
    let x1 = (centre[0] + reach.0).ceil().min((w - 1) as f64);
    let y1 = (centre[1] + reach.1).ceil().min((h - 1) as f64);
    // Pixel -> module coordinates about the centre: invert [across down].
    let det = across[0] * down[1] - across[1] * down[0];
    if det.abs() < 1e-9 {
        return None;
    }
    let to_modules = |dx: f64, dy: f64| {
        ((dx * down[1] - dy * down[0]) / det, (across[0] * dy - across[1] * dx) / det)
    };
    let mut inside = Vec::new();
    let (mut lo, mut hi) = (255u8, 0u8);
    for y in y0 as usize..=y1 as usize {
        for x in x0 as usize..=x1 as usize {
            let (a, d) = to_modules(x as f64 - centre[0], y as f64 - centre[1]);
            if a.abs() <= half && d.abs() <= half {
                let v = grey.at(x, y);
                lo = lo.min(v);
                hi = hi.max(v);
                inside.push((x, y, v));
            }
        }
    }
    if hi < lo.saturating_add(40) {
        return None;
    }
    let mid = (f64::from(lo) + f64::from(hi)) / 2.0;
    let (mut sum, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for (x, y, v) in inside {
        let weight = (mid - f64::from(v)).max(0.0);
        sum += weight;
        sx += weight * x as f64;
        sy += weight * y as f64;
    }
    (sum > 0.0).then(|| [sx / sum, sy / sum])
}

/// A QR code's module, pixels, from its corners (a version-1 code of 21
/// modules; larger versions only make it smaller, and the places tried
/// closer).
fn module_of(corners: &[[f64; 2]; 4]) -> f64 {
    (edge_of(corners) / 21.0).max(0.5)
}

/// Places a still code may have driven to by the next frame: whole
/// modules forward and back along its heading (its top edge is the
/// robot's front), nearest first, forward before back, up to
/// [`QR_DRIVE_OFF_MODULES`].
fn along_heading(code: &TagCode, corners: [[f64; 2]; 4]) -> Vec<QrPrediction> {
    let mid = |a: [f64; 2], b: [f64; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let (top, bottom) = (mid(corners[0], corners[1]), mid(corners[3], corners[2]));
    let (dx, dy) = (top[0] - bottom[0], top[1] - bottom[1]);
    let length = f64::hypot(dx, dy);
    if length <= 0.0 {
        return Vec::new();
    }
    let module = module_of(&corners);
    let step = [dx / length * module, dy / length * module];
    (1..=QR_DRIVE_OFF_MODULES)
        .flat_map(|k| [k, -k])
        .map(|k| {
            let k = f64::from(k);
            (code.clone(), corners.map(|p| [p[0] + k * step[0], p[1] + k * step[1]]), None)
        })
        .collect()
}

/// The mean of four corners, pixels.
fn centre_of_corners(corners: &[[f64; 2]; 4]) -> [f64; 2] {
    let sum = corners.iter().fold([0.0; 2], |s, c| [s[0] + c[0], s[1] + c[1]]);
    [sum[0] / 4.0, sum[1] / 4.0]
}

/// The mean edge of four corners, pixels.
fn edge_of(corners: &[[f64; 2]; 4]) -> f64 {
    (0..4)
        .map(|k| {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            f64::hypot(b[0] - a[0], b[1] - a[1])
        })
        .sum::<f64>()
        / 4.0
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
    let size = (x1 - x0).max(y1 - y0).max(MIN_WINDOW_MARGIN_PX);
    let margin = size + f64::hypot(motion[0], motion[1]);
    let window =
        Window::within([x0 - margin, y0 - margin, x1 + margin, y1 + margin], (width, height));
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

    /// A code of each AprilTag family and of three ArUco dictionaries.
    fn family_codes() -> [TagCode; 6] {
        [
            TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 7 },
            TagCode::AprilTag { family: AprilFamily::Tag25h9, id: 3 },
            TagCode::AprilTag { family: AprilFamily::Tag16h5, id: 11 },
            TagCode::Aruco { dictionary: ArucoDictionary { bits: 4, count: 50 }, id: 7 },
            TagCode::Aruco { dictionary: ArucoDictionary { bits: 6, count: 250 }, id: 201 },
            TagCode::Aruco { dictionary: ArucoDictionary { bits: 5, count: 100 }, id: 42 },
        ]
    }

    fn scan_once(code: &TagCode, frame: &OwnedYuvFrame) -> Vec<TagSighting> {
        let config = TagConfig::for_codes([code], TagSettings::default()).unwrap();
        TagScanner::new(&config).scan(&frame.as_frame())
    }

    #[test]
    fn tags_at_the_least_decimated_size_are_found() {
        let codes = &family_codes()[..5];
        for decimate in [1.5f32, 2.0] {
            let edge = f64::from(decimate) * MIN_DECIMATED_TAG_PX;
            assert_eq!(decimation_for(edge), decimate);
            assert!(decimation_for(edge - 0.5) < decimate);
            let settings = TagSettings { decimate: Some(decimate), ..TagSettings::default() };
            for code in codes {
                let config = TagConfig::for_codes([code], settings).unwrap();
                let pattern = PrintedPattern::of(code).unwrap();
                for (k, angle) in [0.0f64, 0.4, 0.8, 1.7, 3.0, -2.2, -0.9].into_iter().enumerate() {
                    let centre = [160.3 + 7.1 * k as f64, 118.6 - 3.3 * k as f64];
                    let (frame, _) = render(&pattern, (320, 240), centre, edge, angle);
                    let seen = TagScanner::new(&config).scan(&frame.as_frame());
                    assert_eq!(seen.len(), 1, "{code:?} at {angle}, {edge} px / {decimate}");
                }
            }
        }
        assert_eq!(decimation_for(f64::INFINITY), 2.0);
        assert_eq!(decimation_for(0.0), 1.0);
    }

    #[test]
    fn tags_of_every_family_decode_with_their_corners_in_order() {
        let codes = family_codes();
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

    /// A QR symbol of `text` as a pattern with its quiet zone.
    fn qr_pattern(text: &str) -> PrintedPattern {
        let qr = qrcode::QrCode::with_error_correction_level(text, qrcode::EcLevel::M).unwrap();
        let modules = qr.width();
        let cells = modules + 8;
        let mut white = vec![true; cells * cells];
        for y in 0..modules {
            for x in 0..modules {
                white[(y + 4) * cells + x + 4] = qr[(x, y)] == qrcode::Color::Light;
            }
        }
        PrintedPattern { cells, black_cells: modules, white }
    }

    #[test]
    fn qr_codes_decode_with_their_corners_in_order() {
        let code = TagCode::Qr { text: "amr-01".into() };
        let pattern = qr_pattern("amr-01");
        for module_px in [2.0, 3.0, 4.0, 5.0, 6.0] {
            let mut found = 0;
            let mut worst: f64 = 0.0;
            for (k, angle) in [0.0f64, 0.4, 1.7, 3.0, -2.2, -0.9].into_iter().enumerate() {
                let centre = [240.3 + 7.1 * k as f64, 200.6 - 3.3 * k as f64];
                let edge = module_px * pattern.black_cells as f64;
                let (frame, truth) = render(&pattern, (480, 400), centre, edge, angle);
                let seen = scan_once(&code, &frame);
                if let Some(seen) = seen.first() {
                    found += 1;
                    for (corner, truth) in seen.corners_px.iter().zip(truth) {
                        worst = worst.max(f64::hypot(corner[0] - truth[0], corner[1] - truth[1]));
                    }
                }
            }
            println!("QR at {module_px} px per module: {found} of 6, worst corner {worst:.2} px");
            // quirc alone: 2 to 3 of 6 below 5 px a module, corners up to 8.6 px off.
            assert_eq!(found, 6, "{module_px} px per module");
            assert!(worst < 0.25, "{module_px} px per module: {worst} px");
        }
    }

    /// `pattern` with a dark smudge over 6 x 6 of its data modules: more
    /// than level M corrects.
    fn smudged(mut pattern: PrintedPattern) -> PrintedPattern {
        for row in 10..16 {
            for column in 10..16 {
                pattern.white[(row + 4) * pattern.cells + column + 4] = false;
            }
        }
        pattern
    }

    #[test]
    fn qr_corners_from_the_finders_edges_turn_truer_than_from_their_centroids() {
        let pattern = qr_pattern("amr-01");
        let modules = pattern.black_cells as f64;
        let angle_of = |c: &[[f64; 2]; 4]| {
            // The top and left edges' directions, as one angle.
            let top = (c[1][1] - c[0][1]).atan2(c[1][0] - c[0][0]);
            let left = (c[0][0] - c[3][0]).atan2(-(c[0][1] - c[3][1]));
            (top, left)
        };
        let (mut centroid_worst, mut edge_worst): (f64, f64) = (0.0, 0.0);
        for k in 0..12 {
            let angle = -3.0 + 0.5 * f64::from(k);
            let centre = [240.3 + 1.37 * f64::from(k), 200.6 - 0.71 * f64::from(k)];
            let (mut frame, truth) = render(&pattern, (480, 400), centre, 2.2 * modules, angle);
            // A 3 x 3 box blur, as optics and the codec soften 2 px modules.
            let (w, h) = (480usize, 400usize);
            let sharp = frame.y.clone();
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    let mut sum = 0u32;
                    for (dx, dy) in (0..3).flat_map(|a| (0..3).map(move |b| (a, b))) {
                        sum += u32::from(sharp[(y + dy - 1) * w + x + dx - 1]);
                    }
                    frame.y[y * w + x] = (sum / 9) as u8;
                }
            }
            let grey = Luma { data: &frame.y, width: w, height: h, stride: w };
            let step =
                [(truth[1][0] - truth[0][0]) / modules, (truth[1][1] - truth[0][1]) / modules];
            let rough = truth.map(|p| [p[0] + 0.6 * step[0], p[1] + 0.6 * step[1]]);
            let geometry = QrGeometry::measure(grey, rough, modules).expect("finders found");
            let (true_top, true_left) = angle_of(&truth);
            let error = |c: &[[f64; 2]; 4]| {
                let (top, left) = angle_of(c);
                let wrap = |a: f64| {
                    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI
                };
                wrap(top - true_top).abs().max(wrap(left - true_left).abs()).to_degrees()
            };
            centroid_worst = centroid_worst.max(error(&geometry.corners(modules)));
            let refined = geometry.refined_corners(grey, modules);
            assert!(geometry.edge_corners(grey, modules).is_some(), "edges found at {angle}");
            edge_worst = edge_worst.max(error(&refined));
        }
        println!("QR edge directions at 2.2 px a module, blurred: worst {centroid_worst:.3} deg from centroids, {edge_worst:.3} deg from edges");
        assert!(edge_worst < 0.1, "{edge_worst} degrees");
        assert!(edge_worst < centroid_worst, "{edge_worst} against {centroid_worst} degrees");
    }

    #[test]
    fn a_qr_code_that_no_longer_decodes_is_followed_by_its_modules_where_hinted() {
        let (ours, other) =
            (TagCode::Qr { text: "amr-01".into() }, TagCode::Qr { text: "amr-02".into() });
        let config = TagConfig::for_codes([&ours, &other], TagSettings::default()).unwrap();
        let pattern = qr_pattern("amr-01");
        let modules = pattern.black_cells as f64;
        // One camera decodes it whole: its modules are kept for every camera.
        let (clear, _) = render(&pattern, (480, 400), [200.0, 180.0], 4.0 * modules, 0.3);
        assert_eq!(TagScanner::new(&config).scan(&clear.as_frame()).len(), 1);
        // Another sees it smudged at 2.5 px a module: it never decodes.
        let (centre, angle) = ([250.4, 190.7], 0.7);
        let (smudge, truth) = render(&smudged(pattern), (480, 400), centre, 2.5 * modules, angle);
        let mut scanner = TagScanner::new(&config);
        assert!(scanner.scan(&smudge.as_frame()).is_empty());
        // Hinted a module and a half off, it is found by its modules.
        let step = [(truth[1][0] - truth[0][0]) / modules, (truth[1][1] - truth[0][1]) / modules];
        let off =
            truth.map(|p| [p[0] + 1.5 * step[0] - 1.0 * step[1], p[1] + 1.5 * step[1] + step[0]]);
        let hint = |code: &TagCode, corners_px| TagHint {
            code: code.clone(),
            window_px: [150.0, 90.0, 350.0, 290.0],
            corners_px: Some(corners_px),
            motion_px: [0.0; 2],
            velocity_px_per_s: [0.0; 2],
            t_s: None,
        };
        let seen = scanner.scan_with_hints(&smudge.as_frame(), &[hint(&ours, off)]);
        assert_eq!(seen.len(), 1, "{seen:?}");
        assert_eq!(seen[0].code, ours);
        for (corner, truth) in seen[0].corners_px.iter().zip(truth) {
            assert!(
                f64::hypot(corner[0] - truth[0], corner[1] - truth[1]) < 0.3,
                "{seen:?} {truth:?}"
            );
        }
        // Another code there is not taken for it, nor is empty floor.
        let (another, corners) =
            render(&smudged(qr_pattern("amr-02")), (480, 400), centre, 2.5 * modules, angle);
        let mut scanner = TagScanner::new(&config);
        scanner.scan(&another.as_frame());
        assert!(scanner.scan_with_hints(&another.as_frame(), &[hint(&ours, corners)]).is_empty());
        let blank = OwnedYuvFrame::filled(480, 400, [60, 128, 128]);
        assert!(scanner.scan_with_hints(&blank.as_frame(), &[hint(&ours, truth)]).is_empty());
        // Nor is another code that reads whole where ours is hinted.
        let (whole, corners) =
            render(&qr_pattern("amr-02"), (480, 400), centre, 2.5 * modules, angle);
        let mut scanner = TagScanner::new(&config);
        scanner.scan(&blank.as_frame());
        let seen = scanner.scan_with_hints(&whole.as_frame(), &[hint(&ours, corners)]);
        assert!(seen.iter().all(|s| s.code == other), "{seen:?}");
    }

    #[test]
    fn a_still_qr_code_that_drives_off_along_its_heading_is_followed() {
        let ours = TagCode::Qr { text: "amr-01".into() };
        let config = TagConfig::for_codes([&ours], TagSettings::default()).unwrap();
        let pattern = qr_pattern("amr-01");
        let modules = pattern.black_cells as f64;
        let (centre, angle, px) = ([200.4, 180.7], 0.4, 3.0);
        // Read whole twice where it stands (a robot turning in place).
        let (clear, corners) = render(&pattern, (480, 400), centre, px * modules, angle);
        let mut scanner = TagScanner::new(&config);
        for _ in 0..2 {
            assert_eq!(scanner.scan(&clear.as_frame()).len(), 1);
        }
        // Then 8 modules on along its heading (from the bottom edge to the
        // top), smudged so that quirc cannot read it: followed there.
        let mid = |a: [f64; 2], b: [f64; 2]| [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let (top, bottom) = (mid(corners[0], corners[1]), mid(corners[3], corners[2]));
        let length = f64::hypot(top[0] - bottom[0], top[1] - bottom[1]);
        let ahead = 8.0 * px / length;
        let moved =
            [centre[0] + ahead * (top[0] - bottom[0]), centre[1] + ahead * (top[1] - bottom[1])];
        let (smudge, truth) = render(&smudged(pattern), (480, 400), moved, px * modules, angle);
        assert!(TagScanner::new(&config).scan(&smudge.as_frame()).is_empty());
        let seen = scanner.scan(&smudge.as_frame());
        assert_eq!(seen.len(), 1, "{seen:?}");
        for (corner, truth) in seen[0].corners_px.iter().zip(truth) {
            assert!(
                f64::hypot(corner[0] - truth[0], corner[1] - truth[1]) < 0.5,
                "{seen:?} {truth:?}"
            );
        }
    }

    #[test]
    fn between_full_scans_a_tag_is_found_where_the_tracker_hints() {
        let code = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 9 };
        let settings = TagSettings { full_scan_every: 100, ..TagSettings::default() };
        let config = TagConfig::for_codes([&code], settings).unwrap();
        let (blank, _) =
            render(&PrintedPattern::of(&code).unwrap(), (400, 240), [-500.0, 0.0], 40.0, 0.0);
        let (tagged, _) =
            render(&PrintedPattern::of(&code).unwrap(), (400, 240), [300.0, 120.0], 40.0, 0.5);
        for (windows, expected) in [
            (vec![], 0),
            (vec![[240.0, 60.0, 360.0, 180.0]], 1),
            (vec![[20.0, 20.0, 120.0, 120.0]], 0),
        ] {
            let hints = boxes(&code, &windows);
            let mut scanner = TagScanner::new(&config);
            // The full scan sees nothing; the tag appears after it.
            assert!(scanner.scan(&blank.as_frame()).is_empty());
            let seen = scanner.scan_with_hints(&tagged.as_frame(), &hints);
            assert_eq!(seen.len(), expected, "hints {hints:?}");
        }
    }

    /// Hints of boxes only, for `code`.
    fn boxes(code: &TagCode, windows: &[[f64; 4]]) -> Vec<TagHint> {
        windows
            .iter()
            .map(|&window_px| TagHint {
                code: code.clone(),
                window_px,
                corners_px: None,
                motion_px: [0.0; 2],
                velocity_px_per_s: [0.0; 2],
                t_s: None,
            })
            .collect()
    }

    #[test]
    fn thin_windows_and_odd_decimation_are_safe() {
        let code = TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 9 };
        let (tagged, _) =
            render(&PrintedPattern::of(&code).unwrap(), (400, 240), [200.0, 120.0], 60.0, 0.2);
        for decimate in [1.0, 1.5, 2.5, 3.0, 8.0] {
            let settings = TagSettings {
                full_scan_every: 100,
                decimate: Some(decimate),
                ..TagSettings::default()
            };
            let config = TagConfig::for_codes([&code], settings).unwrap();
            let mut scanner = TagScanner::new(&config);
            let found = scanner.scan(&tagged.as_frame()).len();
            // Slivers at the border and inside: too small to scan, never read past.
            let hints = boxes(
                &code,
                &[[0.0, 0.0, 9.0, 240.0], [391.0, 0.0, 400.0, 240.0], [100.0, 100.0, 112.0, 110.0]],
            );
            scanner.scan_with_hints(&tagged.as_frame(), &hints);
            if decimate <= 2.5 {
                assert_eq!(found, 1, "decimate {decimate}");
            }
        }
    }
}
