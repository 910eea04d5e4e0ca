//! The scene description: a TOML file, parsed with serde
//! (`deny_unknown_fields` everywhere, so a misspelt key is an error that
//! names the key and its line), then checked by [`Scene::validate`].
//!
//! Units are in the field names: `_m` metres, `_px` pixels, `_deg`
//! degrees, `_s` seconds, `_mps` metres per second. Colours are 8-bit
//! sRGB triples. The world frame is markers.md's: metres, z up, floor at
//! z = 0. See `default_scene.toml` for a commented example of every field.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::stitching::rig::{
    AprilFamily, ArucoDictionary, Colour, ColourMatrix, ColourRange, MarkerFamily, TagCode,
    DEFAULT_MARKER_HEIGHT_M, DEFAULT_TAG_SIDE_M,
};
use crate::Error;

/// A whole scene: floor, lighting, cameras, robots, timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Length of the recording, seconds.
    pub duration_s: f64,
    /// Frames per second of every camera (frame k is at t = k / fps).
    pub fps: u32,
    /// The floor's extent and look.
    #[serde(default)]
    pub floor: FloorSpec,
    /// Illumination and camera response.
    #[serde(default)]
    pub lighting: LightingSpec,
    /// Sensor noise, exposure and anti-aliasing.
    #[serde(default)]
    pub render: RenderSpec,
    /// Encoder settings.
    #[serde(default)]
    pub video: VideoSpec,
    /// The ceiling cameras.
    pub cameras: Vec<CameraSpec>,
    /// The robots.
    #[serde(default)]
    pub robots: Vec<RobotSpec>,
}

/// The floor: `[0, size_m[0]] x [0, size_m[1]]`; beyond it the floor is
/// drawn darker (the edge of the working area).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FloorSpec {
    /// Extent along world x and y, metres.
    pub size_m: [f64; 2],
    /// Mean concrete colour.
    pub colour: [u8; 3],
    /// Relative amplitude of the low-frequency brightness variation.
    pub variation: f64,
    /// Tile pitch, metres; 0 for no tiles.
    pub tile_m: f64,
    /// Width of the joints between tiles, metres.
    pub joint_width_m: f64,
    /// Relative darkening of the joints.
    pub joint_darkening: f64,
    /// Floor tape lanes (drawn over the concrete).
    pub tapes: Vec<TapeSpec>,
}

impl Default for FloorSpec {
    fn default() -> Self {
        Self {
            size_m: [6.0, 4.0],
            colour: [128, 127, 124],
            variation: 0.08,
            tile_m: 0.6,
            joint_width_m: 0.005,
            joint_darkening: 0.06,
            tapes: Vec::new(),
        }
    }
}

/// A straight lane of floor tape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TapeSpec {
    /// One end of the lane's centre line, world x, y metres.
    pub from_m: [f64; 2],
    /// The other end.
    pub to_m: [f64; 2],
    /// Width, metres.
    #[serde(default = "default_tape_width")]
    pub width_m: f64,
    /// Colour letter of the palette (default `Y`: tape that looks like a yellow tag).
    #[serde(default = "default_tape_colour")]
    pub colour: char,
}

fn default_tape_width() -> f64 {
    0.05
}

fn default_tape_colour() -> char {
    'Y'
}

/// Illumination and the cameras' response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LightingSpec {
    /// Per-camera gain and white balance (R and B against G) are drawn
    /// uniformly from `1 +- gain_spread` where a camera does not set them.
    pub gain_spread: f64,
    /// Relative brightness loss in the image corners (cos^4-like falloff).
    pub vignetting: f64,
    /// Relative amplitude of the global gain modulation per frame (0: none).
    pub flicker: f64,
    /// Apparent flicker frequency (mains flicker aliased by the frame rate), Hz.
    pub flicker_hz: f64,
    /// Washed-out bright regions (skylights, glare).
    pub patches: Vec<PatchSpec>,
}

impl Default for LightingSpec {
    fn default() -> Self {
        Self {
            gain_spread: 0.0,
            vignetting: 0.0,
            flicker: 0.0,
            flicker_hz: 10.0,
            patches: Vec::new(),
        }
    }
}

/// A soft bright region: the scene colour is mixed towards white with the
/// weight `strength * exp(-d^2 / (2 (radius/2)^2))`, d the distance to the
/// centre; brighter and less saturated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatchSpec {
    /// Centre on the floor, world x, y metres.
    pub centre_m: [f64; 2],
    /// Radius (twice the Gaussian sigma), metres.
    pub radius_m: f64,
    /// Mix weight at the centre, 0..1.
    pub strength: f64,
}

/// Sensor noise, exposure (motion blur) and anti-aliasing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSpec {
    /// Standard deviation of the per-pixel, per-channel Gaussian sensor noise, 8-bit levels.
    pub noise_sigma: f64,
    /// Exposure time, seconds; moving robots are blurred over it.
    pub exposure_s: f64,
    /// Temporal samples over the exposure for moving robots.
    pub time_samples: u32,
    /// Samples per side of a pixel on marker and body edges (n x n).
    pub supersample: u32,
}

impl Default for RenderSpec {
    fn default() -> Self {
        Self { noise_sigma: 2.0, exposure_s: 0.008, time_samples: 5, supersample: 4 }
    }
}

/// Encoder settings (libx264).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VideoSpec {
    /// x264 preset.
    pub preset: String,
    /// x264 constant rate factor.
    pub crf: f32,
    /// Keyframe interval, frames.
    pub gop: u32,
    /// Colour matrix of the videos (`bt601` or `bt709`), as tagged.
    pub colour_matrix: ColourMatrix,
    /// YUV range of the videos (`limited`, or `full`: written as yuvj420p).
    pub colour_range: ColourRange,
}

impl Default for VideoSpec {
    fn default() -> Self {
        Self {
            preset: "veryfast".into(),
            crf: 27.0,
            gop: 60,
            colour_matrix: ColourMatrix::Bt601,
            colour_range: ColourRange::Limited,
        }
    }
}

/// One ceiling camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Unique name; also the stem of its files (`<name>.mp4`, `<name>.yaml`).
    pub name: String,
    /// Image width and height, pixels (even).
    pub size_px: [u32; 2],
    /// Focal lengths fx, fy, pixels.
    pub focal_px: [f64; 2],
    /// Principal point cx, cy, pixels.
    pub principal_px: [f64; 2],
    /// Lens model of `distortion`, camera_info's names: `plumb_bob` (the
    /// default), `rational_polynomial` or `equidistant` (fisheye).
    #[serde(default)]
    pub lens: crate::stitching::LensModel,
    /// The lens model's coefficients, OpenCV and ROS order: plumb_bob k1,
    /// k2, p1, p2, k3; rational_polynomial k1, k2, p1, p2, k3, k4, k5, k6;
    /// equidistant k1, k2, k3, k4. Absent: a plumb_bob lens without
    /// distortion.
    #[serde(default)]
    pub distortion: Vec<f64>,
    /// Optical centre, world x, y, z metres.
    pub position_m: [f64; 3],
    /// Direction of image +u on the floor, counter-clockwise from world +x.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Mounting tilt about the camera's own x and y axes.
    #[serde(default)]
    pub tilt_deg: [f64; 2],
    /// Overall gain; drawn from `lighting.gain_spread` when absent.
    #[serde(default)]
    pub gain: Option<f64>,
    /// Per-channel R, G, B gains; drawn from `lighting.gain_spread` when absent.
    #[serde(default)]
    pub white_balance: Option<[f64; 3]>,
    /// Columns and rows of the grid of floor reference points written to
    /// the rig (rig.md: usually 6 to 12 points); 2 to 8 each.
    #[serde(default = "default_floor_point_grid")]
    pub floor_point_grid: [u32; 2],
    /// This camera's own frame rate; the scene's `fps` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<u32>,
    /// This camera's clock: its frame k is captured at scene time
    /// `time_offset_s + k / fps` and its PTS say so. May be negative or a
    /// fraction of a frame (see [`Scene::pts_zero_s`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub time_offset_s: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Largest |time_offset_s| a camera may have, seconds.
pub const MAX_TIME_OFFSET_S: f64 = 60.0;

fn default_floor_point_grid() -> [u32; 2] {
    [3, 3]
}

/// One robot: its marker, body and motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Robot id (unique).
    pub id: String,
    /// The marker on its top.
    pub marker: MarkerSpec,
    /// The body the marker lies on; its top is at the marker height.
    #[serde(default)]
    pub body: BodySpec,
    /// How it moves.
    pub path: PathSpec,
}

/// A marker (markers.md); geometry defaults as there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerSpec {
    /// `strip`, `rings`, `apriltag`, `aruco` or `qr`.
    pub family: MarkerFamily,
    /// Colour letters: strip front to back, rings outside in (colour families).
    #[serde(default)]
    pub code: String,
    /// AprilTag family (`36h11`, `25h9`, `16h5`), as in rig files.
    #[serde(default)]
    pub tag_family: Option<String>,
    /// Tag number (`apriltag`, `aruco`).
    #[serde(default)]
    pub tag_id: Option<u32>,
    /// OpenCV dictionary name (`aruco`).
    #[serde(default)]
    pub dictionary: Option<String>,
    /// QR content (`qr`).
    #[serde(default)]
    pub text: Option<String>,
    /// Printed code's outer black square, metres (default 0.10).
    #[serde(default)]
    pub size: Option<f64>,
    /// Strip tag side, metres.
    #[serde(default)]
    pub s: Option<f64>,
    /// Strip tag pitch, metres (>= s).
    #[serde(default)]
    pub p: Option<f64>,
    /// Height above the floor, metres.
    #[serde(default)]
    pub h: Option<f64>,
    /// Rings outer radius, metres.
    #[serde(default)]
    pub r: Option<f64>,
}

impl MarkerSpec {
    /// Tag side, metres.
    pub fn side_m(&self) -> f64 {
        self.s.unwrap_or(DEFAULT_TAG_SIDE_M)
    }

    /// Tag pitch, metres.
    pub fn pitch_m(&self) -> f64 {
        self.p.unwrap_or_else(|| self.side_m())
    }

    /// Marker height, metres.
    pub fn height_m(&self) -> f64 {
        self.h.unwrap_or(DEFAULT_MARKER_HEIGHT_M)
    }

    /// Rings outer radius, metres.
    pub fn radius_m(&self) -> f64 {
        self.r.unwrap_or(crate::stitching::rig::DEFAULT_RING_RADIUS_M)
    }

    /// Printed code size, metres.
    pub fn size_m(&self) -> f64 {
        self.size.unwrap_or(crate::stitching::rig::DEFAULT_PRINTED_TAG_SIZE_M)
    }

    /// Whether it is a printed code (AprilTag, ArUco, QR).
    pub fn is_printed(&self) -> bool {
        matches!(self.family, MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr)
    }

    /// The printed code, or why its fields do not make one; `Ok(None)`
    /// for a colour marker.
    pub fn tag_code(&self) -> Result<Option<TagCode>, String> {
        let id = || self.tag_id.ok_or_else(|| "tag_id missing".to_string());
        Ok(Some(match self.family {
            MarkerFamily::Strip | MarkerFamily::Rings => return Ok(None),
            MarkerFamily::Apriltag => {
                let name = self.tag_family.as_deref().unwrap_or("");
                let family = AprilFamily::from_name(name)
                    .ok_or_else(|| format!("tag_family {name:?}: need 36h11, 25h9 or 16h5"))?;
                let id = id()?;
                if id >= family.codes() {
                    return Err(format!("tag_id {id}: family {name} has {}", family.codes()));
                }
                TagCode::AprilTag { family, id }
            }
            MarkerFamily::Aruco => {
                let name = self.dictionary.as_deref().unwrap_or("");
                let dictionary = ArucoDictionary::from_name(name)
                    .ok_or_else(|| format!("dictionary {name:?}: need e.g. DICT_4X4_50"))?;
                let id = id()?;
                if id >= dictionary.count {
                    return Err(format!("tag_id {id}: {name} has {}", dictionary.count));
                }
                TagCode::Aruco { dictionary, id }
            }
            MarkerFamily::Qr => match &self.text {
                Some(text) if !text.is_empty() => TagCode::Qr { text: text.clone() },
                _ => return Err("text missing".into()),
            },
        }))
    }

    /// The code's colours; `None` when a letter is not in the palette.
    pub fn colours(&self) -> Option<Vec<Colour>> {
        self.code.chars().map(Colour::from_letter).collect()
    }

    /// Half extents (along the robot's forward x, sideways y) of the marker
    /// with its black margin (s/4 around a strip, r/4 around rings).
    pub fn half_extent_with_margin_m(&self) -> [f64; 2] {
        match self.family {
            MarkerFamily::Strip => {
                let n = self.code.chars().count().max(1) as f64;
                let (s, p) = (self.side_m(), self.pitch_m());
                [((n - 1.0) * p + s) / 2.0 + s / 4.0, s / 2.0 + s / 4.0]
            }
            MarkerFamily::Rings => [self.radius_m() * 1.25; 2],
            // The print with its white margin (a QR code's quiet zone).
            MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr => {
                let look =
                    self.tag_code().ok().flatten().and_then(|c| crate::sim::print::look_of(&c));
                let ratio = look.map_or(1.5, |l| l.cells as f64 / l.black_cells as f64);
                [self.size_m() * ratio / 2.0; 2]
            }
        }
    }
}

/// The robot's body: a dark grey vertical prism whose top carries the marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "shape", rename_all = "lowercase")]
pub enum BodySpec {
    /// A vertical cylinder.
    Cylinder {
        /// Radius, metres.
        radius_m: f64,
        /// Body colour.
        #[serde(default = "default_body_colour")]
        colour: [u8; 3],
    },
    /// A box, its length along the robot's forward axis.
    Box {
        /// Along the forward axis, metres.
        length_m: f64,
        /// Across, metres.
        width_m: f64,
        /// Body colour.
        #[serde(default = "default_body_colour")]
        colour: [u8; 3],
    },
}

fn default_body_colour() -> [u8; 3] {
    [62, 62, 65]
}

impl Default for BodySpec {
    fn default() -> Self {
        BodySpec::Cylinder { radius_m: 0.2, colour: default_body_colour() }
    }
}

impl BodySpec {
    /// Radius of the smallest vertical cylinder about the robot's
    /// reference point containing the body, metres.
    pub fn bounding_radius_m(&self) -> f64 {
        match self {
            BodySpec::Cylinder { radius_m, .. } => *radius_m,
            BodySpec::Box { length_m, width_m, .. } => 0.5 * length_m.hypot(*width_m),
        }
    }
}

/// A robot's motion. Headings follow the direction of travel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "lowercase")]
pub enum PathSpec {
    /// Standing still.
    Still {
        /// World x, y metres.
        at_m: [f64; 2],
        /// Heading, degrees counter-clockwise from +x.
        #[serde(default)]
        heading_deg: f64,
    },
    /// A polyline at constant speed, corners rounded with arcs of
    /// `turn_radius_m` (shrunk where the segments are short); reversals
    /// turn on the spot.
    Waypoints {
        /// Vertices, world x, y metres (two or more).
        points_m: Vec<[f64; 2]>,
        /// Speed along the path, metres per second.
        speed_mps: f64,
        /// `loop` (back to the first point) or `pingpong` (back and forth).
        #[serde(default)]
        mode: WaypointMode,
        /// Corner arc radius, metres.
        #[serde(default = "default_turn_radius")]
        turn_radius_m: f64,
        /// Turning rate on the spot, degrees per second.
        #[serde(default = "default_turn_rate")]
        turn_rate_dps: f64,
        /// Distance travelled before t = 0, metres (spreads robots on one path).
        #[serde(default)]
        start_m: f64,
    },
    /// A circle at constant speed.
    Circle {
        /// Centre, world x, y metres.
        centre_m: [f64; 2],
        /// Radius, metres.
        radius_m: f64,
        /// Speed, metres per second.
        speed_mps: f64,
        /// `ccw` or `cw`.
        #[serde(default)]
        direction: Direction,
        /// Angle of the start position about the centre, degrees from +x.
        #[serde(default)]
        start_deg: f64,
    },
    /// Drives straight from `from_m` to `at_m`, parks there `dwell_s`
    /// seconds turning in place, then turns to face `to_m` and drives
    /// there and stays; without `from_m` it is parked from the start,
    /// without `to_m` it stays parked after the dwell. It does not repeat.
    Park {
        /// Start, world x, y metres (absent: parked at `at_m` from t = 0).
        #[serde(default)]
        from_m: Option<[f64; 2]>,
        /// Where it parks.
        at_m: [f64; 2],
        /// Where it drives after the dwell (absent: it stays at `at_m`).
        #[serde(default)]
        to_m: Option<[f64; 2]>,
        /// Driving speed, metres per second.
        #[serde(default = "default_park_speed")]
        speed_mps: f64,
        /// Heading on arrival when there is no `from_m` to arrive along,
        /// degrees counter-clockwise from +x (default 0; with `from_m` the
        /// arrival's direction).
        #[serde(default)]
        heading_deg: Option<f64>,
        /// Seconds parked (turning included).
        dwell_s: f64,
        /// Turning rate while parked, degrees per second, + counter-clockwise;
        /// 0 keeps the heading.
        #[serde(default)]
        turn_rate_dps: f64,
        /// Total angle turned while parked, degrees (>= 0, in the rate's
        /// sense); then still for the rest of the dwell. Absent: turning
        /// the whole dwell.
        #[serde(default)]
        turn_deg: Option<f64>,
        /// Turning rate on the spot to face `to_m` after the dwell,
        /// degrees per second.
        #[serde(default = "default_turn_rate")]
        align_rate_dps: f64,
    },
}

fn default_turn_radius() -> f64 {
    0.3
}

fn default_turn_rate() -> f64 {
    120.0
}

fn default_park_speed() -> f64 {
    1.0
}

/// How a waypoint path repeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WaypointMode {
    /// From the last point straight back to the first, and again.
    #[default]
    Loop,
    /// To the last point, turn, back to the first, turn, and again.
    Pingpong,
}

/// Sense of rotation on a circle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Counter-clockwise (seen from above).
    #[default]
    Ccw,
    /// Clockwise.
    Cw,
}

impl Scene {
    /// Parses scene TOML. `origin` names the text in errors (a file path or
    /// `<default scene>`). The result is validated.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self, Error> {
        let scene: Scene = toml::from_str(text).map_err(|err| Error::SceneParse {
            path: origin.to_path_buf(),
            message: err.to_string(),
        })?;
        scene.validate(origin)?;
        Ok(scene)
    }

    /// Reads and validates a scene file.
    pub fn from_file(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|io_error| Error::Io { path: path.to_path_buf(), io_error })?;
        Self::from_toml_str(&text, path)
    }

    /// Number of frames per camera: `round(duration_s * fps)`.
    pub fn frame_count(&self) -> u64 {
        (self.duration_s * self.fps as f64).round().max(0.0) as u64
    }

    /// Checks every rule the renderer relies on; errors name `origin` and
    /// the field.
    pub fn validate(&self, origin: &Path) -> Result<(), Error> {
        let bad = |field: String, reason: String| Error::SceneField {
            path: origin.to_path_buf(),
            field,
            reason,
        };
        if !(self.duration_s.is_finite() && self.duration_s >= 0.0 && self.duration_s <= 86_400.0) {
            return Err(bad(
                "duration_s".into(),
                format!("{} is not in 0..=86400", self.duration_s),
            ));
        }
        if self.fps == 0 || self.fps > 1000 {
            return Err(bad("fps".into(), format!("{} is not in 1..=1000", self.fps)));
        }
        self.validate_floor_and_light(origin)?;
        if self.cameras.is_empty() {
            return Err(bad("cameras".into(), "the scene has no camera".into()));
        }
        let mut names = HashSet::new();
        for (i, cam) in self.cameras.iter().enumerate() {
            let field = |name: &str| format!("cameras[{i}] ({}).{name}", cam.name);
            if cam.name.is_empty()
                || !cam.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                return Err(bad(field("name"), "use letters, digits, '_' and '-' only".into()));
            }
            if !names.insert(cam.name.as_str()) {
                return Err(bad(field("name"), "used by another camera".into()));
            }
            if cam.floor_point_grid.iter().any(|n| !(2..=8).contains(n)) {
                return Err(bad(
                    field("floor_point_grid"),
                    format!("{:?}: need 2 to 8 columns and rows", cam.floor_point_grid),
                ));
            }
            let [w, h] = cam.size_px;
            if w < 16 || h < 16 || w % 2 != 0 || h % 2 != 0 || w > 8192 || h > 8192 {
                return Err(bad(
                    field("size_px"),
                    format!("{w}x{h}: need even sides in 16..=8192"),
                ));
            }
            if !cam.focal_px.iter().all(|f| f.is_finite() && *f > 1.0) {
                return Err(bad(field("focal_px"), "need finite values > 1".into()));
            }
            let takes = cam.lens.coefficient_names().len();
            let plain =
                cam.lens == crate::stitching::LensModel::PlumbBob && cam.distortion.is_empty();
            if !plain && cam.distortion.len() != takes {
                return Err(bad(
                    field("distortion"),
                    format!(
                        "{} values, but lens {} takes {}",
                        cam.distortion.len(),
                        cam.lens.ros_name(),
                        cam.lens.takes()
                    ),
                ));
            }
            let finite = cam.principal_px.iter().chain(&cam.distortion).chain(&cam.position_m);
            if !finite.chain(&cam.tilt_deg).chain([&cam.yaw_deg]).all(|x| x.is_finite()) {
                return Err(bad(
                    field("principal_px/distortion/position_m/yaw/tilt"),
                    "not finite".into(),
                ));
            }
            if cam.tilt_deg.iter().any(|t| t.abs() > 30.0) {
                return Err(bad(
                    field("tilt_deg"),
                    "more than 30 degrees: not a ceiling camera".into(),
                ));
            }
            let lowest = cam.position_m[2];
            if lowest <= 0.5 {
                return Err(bad(
                    field("position_m"),
                    format!("z = {lowest} m: must be above 0.5 m"),
                ));
            }
            if cam.fps.is_some_and(|fps| !(1..=1000).contains(&fps)) {
                return Err(bad(
                    field("fps"),
                    format!("{}: need 1..=1000 (absent: the scene's fps)", cam.fps.unwrap_or(0)),
                ));
            }
            if !(cam.time_offset_s.is_finite() && cam.time_offset_s.abs() <= MAX_TIME_OFFSET_S) {
                return Err(bad(
                    field("time_offset_s"),
                    format!(
                        "{}: need a finite offset within +-{MAX_TIME_OFFSET_S} s",
                        cam.time_offset_s
                    ),
                ));
            }
            let gains = cam.gain.into_iter().chain(cam.white_balance.into_iter().flatten());
            if gains.into_iter().any(|g| !(g.is_finite() && (0.2..=5.0).contains(&g))) {
                return Err(bad(field("gain/white_balance"), "need values in 0.2..=5".into()));
            }
        }
        let mut ids = HashSet::new();
        let mut codes: HashSet<String> = HashSet::new();
        for (i, robot) in self.robots.iter().enumerate() {
            let field = |name: &str| format!("robots[{i}] ({}).{name}", robot.id);
            if robot.id.is_empty() || robot.id.contains([',', ';', '"', '\n']) {
                return Err(bad(field("id"), "empty or contains , ; \" or a newline".into()));
            }
            if !ids.insert(robot.id.as_str()) {
                return Err(bad(field("id"), "used by another robot".into()));
            }
            check_marker(&robot.marker).map_err(|reason| bad(field("marker"), reason))?;
            let code = match robot.marker.tag_code() {
                Ok(Some(tag)) => format!("printed {}", tag.code_string()),
                _ => robot.marker.code.clone(),
            };
            let reverse: String =
                if robot.marker.is_printed() { code.clone() } else { code.chars().rev().collect() };
            if codes.contains(&code) || codes.contains(&reverse) {
                return Err(bad(
                    field("marker.code"),
                    format!("{code} or its reverse is used by another robot"),
                ));
            }
            codes.insert(code);
            check_body(robot).map_err(|reason| bad(field("body"), reason))?;
            let top = robot.marker.height_m();
            if let Some(cam) = self.cameras.iter().find(|c| c.position_m[2] <= top + 0.3) {
                return Err(bad(
                    field("marker.h"),
                    format!("{top} m is within 0.3 m of camera {}'s height", cam.name),
                ));
            }
            check_path(&robot.path).map_err(|reason| bad(field("path"), reason))?;
        }
        Ok(())
    }

    fn validate_floor_and_light(&self, origin: &Path) -> Result<(), Error> {
        let bad = |field: String, reason: String| Error::SceneField {
            path: origin.to_path_buf(),
            field,
            reason,
        };
        let f = &self.floor;
        if !f.size_m.iter().all(|s| s.is_finite() && *s > 0.0 && *s < 1000.0) {
            return Err(bad("floor.size_m".into(), "need sizes in (0, 1000) m".into()));
        }
        if !(f.variation.is_finite() && (0.0..=0.5).contains(&f.variation)) {
            return Err(bad("floor.variation".into(), "need 0..=0.5".into()));
        }
        let tiles_ok = f.tile_m.is_finite()
            && f.tile_m >= 0.0
            && f.joint_width_m.is_finite()
            && f.joint_width_m >= 0.0
            && f.joint_width_m < f.tile_m.max(1e-3)
            && f.joint_darkening.is_finite()
            && (0.0..=1.0).contains(&f.joint_darkening);
        if !tiles_ok {
            return Err(bad(
                "floor.tile_m/joint_width_m/joint_darkening".into(),
                "need tile_m >= 0, 0 <= joint_width_m < tile_m, joint_darkening in 0..=1".into(),
            ));
        }
        for (i, tape) in f.tapes.iter().enumerate() {
            let finite = tape.from_m.iter().chain(&tape.to_m).all(|x| x.is_finite());
            if !(finite && tape.width_m.is_finite() && tape.width_m > 0.0) {
                return Err(bad(
                    format!("floor.tapes[{i}]"),
                    "need finite ends and a positive width".into(),
                ));
            }
            if Colour::from_letter(tape.colour).is_none() {
                return Err(bad(
                    format!("floor.tapes[{i}].colour"),
                    format!("{:?} is not R, Y, G, C, B or M", tape.colour),
                ));
            }
        }
        let l = &self.lighting;
        let in_range = |x: f64, hi: f64| x.is_finite() && (0.0..=hi).contains(&x);
        if !in_range(l.gain_spread, 0.5)
            || !in_range(l.vignetting, 0.9)
            || !in_range(l.flicker, 0.5)
        {
            return Err(bad(
                "lighting".into(),
                "need gain_spread in 0..=0.5, vignetting in 0..=0.9, flicker in 0..=0.5".into(),
            ));
        }
        if !in_range(l.flicker_hz, 1e4) {
            return Err(bad("lighting.flicker_hz".into(), "need a finite frequency >= 0".into()));
        }
        for (i, patch) in l.patches.iter().enumerate() {
            let ok = patch.centre_m.iter().all(|x| x.is_finite())
                && patch.radius_m.is_finite()
                && patch.radius_m > 0.0
                && in_range(patch.strength, 1.0);
            if !ok {
                return Err(bad(
                    format!("lighting.patches[{i}]"),
                    "need radius_m > 0 and strength in 0..=1".into(),
                ));
            }
        }
        let r = &self.render;
        if !in_range(r.noise_sigma, 64.0) {
            return Err(bad("render.noise_sigma".into(), "need 0..=64 levels".into()));
        }
        // Up to the fastest camera's period (camera rates are checked later:
        // a bad one is left out here so that its own error is the one told).
        let fastest = self
            .cameras
            .iter()
            .filter_map(|cam| cam.fps.filter(|fps| (1..=1000).contains(fps)))
            .fold(self.fps, u32::max);
        if !in_range(r.exposure_s, 1.0 / fastest as f64) {
            return Err(bad(
                "render.exposure_s".into(),
                format!("{} s: need 0 up to a frame period (1/{} s)", r.exposure_s, fastest),
            ));
        }
        if !(1..=16).contains(&r.time_samples) || !(1..=8).contains(&r.supersample) {
            return Err(bad(
                "render".into(),
                "need time_samples in 1..=16 and supersample in 1..=8".into(),
            ));
        }
        if !(self.video.crf.is_finite() && (0.0..=51.0).contains(&self.video.crf))
            || self.video.gop == 0
        {
            return Err(bad("video".into(), "need crf in 0..=51 and gop >= 1".into()));
        }
        Ok(())
    }
}

/// The markers.md rules for one marker.
fn check_marker(marker: &MarkerSpec) -> Result<(), String> {
    if marker.is_printed() {
        let code = marker.tag_code()?.ok_or("a printed family without a code")?;
        if crate::sim::print::look_of(&code).is_none() {
            return Err(format!("{}: cannot be drawn (QR text too long?)", code.code_string()));
        }
        let size = marker.size_m();
        if !(size.is_finite() && size > 0.0 && size < 2.0) {
            return Err(format!("size = {size}: need (0, 2) m"));
        }
        return Ok(());
    }
    let code = &marker.code;
    let colours = marker
        .colours()
        .ok_or_else(|| format!("code {code:?}: letters must be R, Y, G, C, B or M"))?;
    let positive = |name: &str, x: Option<f64>| match x {
        Some(v) if !(v.is_finite() && v > 0.0 && v < 2.0) => {
            Err(format!("{name} = {v}: need (0, 2) m"))
        }
        _ => Ok(()),
    };
    positive("s", marker.s)?;
    positive("p", marker.p)?;
    positive("h", marker.h)?;
    positive("r", marker.r)?;
    match marker.family {
        MarkerFamily::Strip => {
            if !(2..=4).contains(&colours.len()) {
                return Err(format!("strip code {code:?}: need 2 to 4 tags"));
            }
            if colours.windows(2).any(|w| w[0] == w[1]) {
                return Err(format!("strip code {code:?}: adjacent tags must differ"));
            }
            let reverse: Vec<_> = colours.iter().rev().copied().collect();
            if reverse == colours {
                return Err(format!("strip code {code:?} is a palindrome"));
            }
            if marker.pitch_m() < marker.side_m() {
                return Err(format!(
                    "p = {} is below s = {}: tags would overlap",
                    marker.pitch_m(),
                    marker.side_m()
                ));
            }
        }
        MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr => {}
        MarkerFamily::Rings => {
            if colours.len() != 3 {
                return Err(format!("rings code {code:?}: need 3 rings"));
            }
            if colours[0] == colours[1] || colours[1] == colours[2] {
                return Err(format!("rings code {code:?}: adjacent rings must differ"));
            }
        }
    }
    Ok(())
}

/// The body must be sane and carry the marker with its margin.
fn check_body(robot: &RobotSpec) -> Result<(), String> {
    let [hx, hy] = robot.marker.half_extent_with_margin_m();
    let fits = match robot.body {
        BodySpec::Cylinder { radius_m, .. } => {
            if !(radius_m.is_finite() && radius_m > 0.0 && radius_m < 5.0) {
                return Err(format!("radius_m = {radius_m}: need (0, 5) m"));
            }
            match robot.marker.family {
                // A rings marker with its margin is a disc, a strip a rectangle.
                MarkerFamily::Rings => hx <= radius_m,
                _ => hx.hypot(hy) <= radius_m,
            }
        }
        BodySpec::Box { length_m, width_m, .. } => {
            if ![length_m, width_m].iter().all(|x| x.is_finite() && *x > 0.0 && *x < 10.0) {
                return Err("length_m and width_m: need (0, 10) m".into());
            }
            hx <= length_m / 2.0 && hy <= width_m / 2.0
        }
    };
    if fits {
        Ok(())
    } else {
        Err(format!(
            "the marker with its margin ({:.3} x {:.3} m) does not fit on the body's top",
            2.0 * hx,
            2.0 * hy
        ))
    }
}

fn check_path(path: &PathSpec) -> Result<(), String> {
    let finite2 = |p: &[f64; 2]| p.iter().all(|x| x.is_finite());
    match path {
        PathSpec::Still { at_m, heading_deg } => {
            if !finite2(at_m) || !heading_deg.is_finite() {
                return Err("still: at_m and heading_deg must be finite".into());
            }
        }
        PathSpec::Waypoints {
            points_m, speed_mps, turn_radius_m, turn_rate_dps, start_m, ..
        } => {
            if points_m.len() < 2 || !points_m.iter().all(finite2) {
                return Err("waypoints: need two or more finite points".into());
            }
            let distinct =
                points_m.windows(2).any(|w| (w[0][0] - w[1][0]).hypot(w[0][1] - w[1][1]) > 1e-6);
            if !distinct {
                return Err("waypoints: all points are the same".into());
            }
            if !(speed_mps.is_finite() && (0.0..=20.0).contains(speed_mps)) {
                return Err(format!("waypoints: speed_mps = {speed_mps}: need 0..=20"));
            }
            let ok = turn_radius_m.is_finite()
                && *turn_radius_m >= 0.0
                && turn_rate_dps.is_finite()
                && *turn_rate_dps > 0.0
                && start_m.is_finite();
            if !ok {
                return Err(
                    "waypoints: need turn_radius_m >= 0, turn_rate_dps > 0, finite start_m".into(),
                );
            }
        }
        PathSpec::Park {
            from_m,
            at_m,
            to_m,
            speed_mps,
            heading_deg,
            dwell_s,
            turn_rate_dps,
            turn_deg,
            align_rate_dps,
        } => {
            let ends = from_m.iter().chain(to_m);
            if !finite2(at_m) || !ends.clone().all(finite2) {
                return Err("park: at_m, from_m and to_m must be finite".into());
            }
            if ends.clone().any(|p| (p[0] - at_m[0]).hypot(p[1] - at_m[1]) < 1e-6) {
                return Err("park: from_m and to_m must differ from at_m".into());
            }
            if ends.count() > 0
                && !(speed_mps.is_finite() && *speed_mps > 0.0 && *speed_mps <= 20.0)
            {
                return Err(format!("park: speed_mps = {speed_mps}: need (0, 20] to drive"));
            }
            match heading_deg {
                Some(_) if from_m.is_some() => return Err(
                    "park: heading_deg is the arrival's direction with from_m; give one of them"
                        .into(),
                ),
                Some(h) if !h.is_finite() => return Err("park: heading_deg must be finite".into()),
                _ => {}
            }
            if !(dwell_s.is_finite() && (0.0..=86_400.0).contains(dwell_s)) {
                return Err(format!("park: dwell_s = {dwell_s}: need 0..=86400"));
            }
            if !(turn_rate_dps.is_finite() && turn_rate_dps.abs() <= 3600.0) {
                return Err(format!("park: turn_rate_dps = {turn_rate_dps}: need -3600..=3600"));
            }
            if let Some(angle) = turn_deg {
                if !(angle.is_finite() && *angle >= 0.0) {
                    return Err(format!("park: turn_deg = {angle}: need a finite angle >= 0"));
                }
                if *angle > 0.0 && *turn_rate_dps == 0.0 {
                    return Err("park: turn_deg needs a turn_rate_dps other than 0".into());
                }
            }
            if !(align_rate_dps.is_finite() && *align_rate_dps > 0.0) {
                return Err(format!("park: align_rate_dps = {align_rate_dps}: need > 0"));
            }
        }
        PathSpec::Circle { centre_m, radius_m, speed_mps, start_deg, .. } => {
            let ok = finite2(centre_m)
                && start_deg.is_finite()
                && radius_m.is_finite()
                && *radius_m > 0.0;
            if !ok {
                return Err("circle: need a finite centre and start and radius_m > 0".into());
            }
            if !(speed_mps.is_finite() && (0.0..=20.0).contains(speed_mps)) {
                return Err(format!("circle: speed_mps = {speed_mps}: need 0..=20"));
            }
        }
    }
    Ok(())
}

/// The name used in errors for a scene that did not come from a file.
pub fn default_scene_origin() -> PathBuf {
    PathBuf::from("<default scene>")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stitching::LensModel;

    const MINIMAL: &str = r#"
duration_s = 1.0
fps = 10
[[cameras]]
name = "cam0"
size_px = [320, 240]
focal_px = [200.0, 200.0]
principal_px = [160.0, 120.0]
position_m = [1.0, 1.0, 3.0]
[[robots]]
id = "amr-01"
marker = { family = "strip", code = "RGB" }
path = { kind = "still", at_m = [1.0, 1.0] }
"#;

    fn parse(text: &str) -> Result<Scene, Error> {
        Scene::from_toml_str(text, Path::new("scene.toml"))
    }

    #[test]
    fn minimal_scene_gets_the_defaults() {
        let scene = parse(MINIMAL).unwrap();
        assert_eq!(scene.frame_count(), 10);
        assert_eq!(scene.robots[0].marker.side_m(), 0.08);
        assert_eq!(scene.robots[0].marker.pitch_m(), 0.08);
        assert_eq!(scene.robots[0].marker.height_m(), 0.20);
        assert_eq!(scene.robots[0].body, BodySpec::default());
        assert_eq!(scene.render, RenderSpec::default());
    }

    #[test]
    fn unknown_fields_name_the_file_the_field_and_the_line() {
        let text = MINIMAL.replace("fps = 10", "fps = 10\nfsp = 3");
        let err = parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("scene.toml") && err.contains("fsp") && err.contains("line 4"),
            "{err}"
        );
        let text = MINIMAL.replace("kind = \"still\"", "kind = \"still\", speed_mps = 1.0");
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("speed_mps"), "{err}");
    }

    #[test]
    fn invalid_values_name_the_field() {
        for (from, to, needle) in [
            ("code = \"RGB\"", "code = \"RGR\"", "palindrome"),
            ("code = \"RGB\"", "code = \"RRB\"", "adjacent"),
            ("code = \"RGB\"", "code = \"RXB\"", "letters"),
            ("size_px = [320, 240]", "size_px = [321, 240]", "size_px"),
            ("fps = 10", "fps = 0", "fps"),
            ("position_m = [1.0, 1.0, 3.0]", "position_m = [1.0, 1.0, 0.1]", "position_m"),
        ] {
            let err = parse(&MINIMAL.replace(from, to)).unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains("scene.toml"), "{to}: {err}");
        }
    }

    #[test]
    fn each_lens_model_takes_its_own_number_of_coefficients() {
        let with = |lens: &str| {
            MINIMAL.replace(
                "position_m = [1.0, 1.0, 3.0]",
                &format!("position_m = [1.0, 1.0, 3.0]\n{lens}"),
            )
        };
        let scene =
            parse(&with("lens = \"equidistant\"\ndistortion = [0.02, -0.007, 0.001, -0.0001]"))
                .unwrap();
        assert_eq!(scene.cameras[0].lens, LensModel::Equidistant);
        assert_eq!(parse(MINIMAL).unwrap().cameras[0].lens, LensModel::PlumbBob);
        for (lens, needle) in [
            (
                "lens = \"equidistant\"\ndistortion = [0.02, 0.0, 0.0, 0.0, 0.0]",
                "5 values, but lens equidistant takes 4 (k1, k2, k3, k4)",
            ),
            ("lens = \"equidistant\"", "0 values, but lens equidistant takes 4"),
            (
                "lens = \"rational_polynomial\"\ndistortion = [0.1, 0.0, 0.0, 0.0, 0.0]",
                "lens rational_polynomial takes 8 (k1, k2, p1, p2, k3, k4, k5, k6)",
            ),
            ("distortion = [-0.1, 0.0, 0.0, 0.0]", "4 values, but lens plumb_bob takes 5"),
        ] {
            let err = parse(&with(lens)).unwrap_err().to_string();
            assert!(
                err.contains("cameras[0] (cam0).distortion") && err.contains(needle),
                "{lens}: {err}"
            );
        }
        let err = parse(&with("lens = \"fisheye\"")).unwrap_err().to_string();
        assert!(
            err.contains("fisheye") && err.contains("equidistant") && err.contains("line"),
            "{err}"
        );
    }

    #[test]
    fn camera_clocks_and_park_paths_are_checked_naming_the_field() {
        let at = "position_m = [1.0, 1.0, 3.0]";
        let still = "path = { kind = \"still\", at_m = [1.0, 1.0] }";
        let park = |rest: &str| format!("path = {{ kind = \"park\", at_m = [1.0, 1.0], {rest} }}");
        for (from, to, needle) in [
            (at, format!("{at}\nfps = 0"), "cameras[0] (cam0).fps"),
            (at, format!("{at}\nfps = 2000"), "cameras[0] (cam0).fps"),
            (at, format!("{at}\ntime_offset_s = 90.0"), "cameras[0] (cam0).time_offset_s"),
            (at, format!("{at}\ntime_offset_s = nan"), "cameras[0] (cam0).time_offset_s"),
            // The default 8 ms exposure is longer than a 200 fps frame.
            (at, format!("{at}\nfps = 200"), "render.exposure_s"),
            (still, park("dwell_s = -1.0"), "robots[0] (amr-01).path"),
            (still, park("dwell_s = 5.0, from_m = [1.0, 1.0]"), "differ"),
            (still, park("dwell_s = 5.0, from_m = [0.0, 1.0], heading_deg = 10.0"), "heading_deg"),
            (still, park("dwell_s = 5.0, turn_deg = 90.0"), "turn_deg"),
            (still, park("dwell_s = 5.0, to_m = [2.0, 1.0], speed_mps = 0.0"), "speed_mps"),
        ] {
            let err = parse(&MINIMAL.replace(from, &to)).unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains("scene.toml"), "{to}: {err}");
        }
        let text = MINIMAL.replace(at, &format!("{at}\nfps = 25\ntime_offset_s = -0.02")).replace(
            still,
            &park("from_m = [0.0, 1.0], to_m = [2.0, 1.5], dwell_s = 5.0, turn_rate_dps = -30.0, turn_deg = 90.0"),
        );
        let scene = parse(&text).unwrap();
        assert_eq!((scene.cameras[0].fps, scene.cameras[0].time_offset_s), (Some(25), -0.02));
        assert!(matches!(scene.robots[0].path, PathSpec::Park { dwell_s: 5.0, .. }));
    }

    #[test]
    fn a_code_and_its_reverse_cannot_both_be_used() {
        let second = "\n[[robots]]\nid = \"amr-02\"\nmarker = { family = \"strip\", code = \"BGR\" }\npath = { kind = \"still\", at_m = [2.0, 1.0] }\n";
        let err = parse(&format!("{MINIMAL}{second}")).unwrap_err().to_string();
        assert!(err.contains("robots[1]") && err.contains("reverse"), "{err}");
    }

    #[test]
    fn a_marker_larger_than_its_body_is_refused() {
        let text = MINIMAL.replace(
            "marker = { family = \"strip\", code = \"RGB\" }",
            "marker = { family = \"strip\", code = \"RGBC\" }\nbody = { shape = \"box\", length_m = 0.3, width_m = 0.3 }",
        );
        let err = parse(&text).unwrap_err().to_string();
        assert!(err.contains("body") && err.contains("does not fit"), "{err}");
    }
}
