//! The rig file (`docs/spec/rig.md`): cameras, their floor reference
//! points, the fleet of markers and fixed beacons; JSON or TOML.
//!
//! [`RigFile`] is the file as written (serde, both directions: the simulator
//! writes it). [`Rig`] is the validated rig: camera_info files read, every
//! rule of rig.md and markers.md checked, paths resolved against the rig's
//! folder. [`Rig::load`] reads and validates a file, [`Rig::from_file`]
//! validates a [`RigFile`] built in memory or parsed from text
//! ([`RigFile::parse`]).
//!
//! ```no_run
//! # fn main() -> Result<(), nadir_stitching::Error> {
//! let rig = nadir_stitching::Rig::load("rig.json".as_ref())?;
//! let amr = rig.robot("amr-01").expect("in the fleet");
//! assert_eq!(rig.robot_by_code(amr.marker.code()), Some((amr, false)));
//! # Ok(())
//! # }
//! ```
//!
//! # Reading
//! - `.json` is JSON and `.toml` is TOML (extension in any case). Any other
//!   extension: JSON when the text starts with `{`, else TOML, else
//!   [`Error::UnknownRigFormat`] naming the extension.
//! - Syntax errors carry the parser's line and column ([`Error::RigSyntax`]).
//! - Unknown top-level keys are ignored, `fps` included when it is not a
//!   number (rig.md calls the frame rate an ignored key).
//! - Inside a camera, floor point, mount, fleet or beacon entry an unknown
//!   key is an error naming the entry and key ([`Error::UnknownRigKey`]);
//!   so is a missing required field or a value of the wrong type
//!   ([`Error::RigField`]). Entries are named `camera "cam0"`, `robot
//!   "amr-01"`, `camera "cam0" floor_points[3]`, `camera "up" mount`,
//!   `beacons[0]`, or by index (`cameras[2]`, `fleet[1]`) where the name or
//!   id is missing. A JSON object with one key twice keeps the last value
//!   (serde_json's behaviour; TOML rejects it as a syntax error).
//!
//! # Validation
//! Checked in this order; the first broken rule is returned.
//! - Fleet, per robot in file order: the id is non-empty and unique; code
//!   letters are R Y G C B M (upper case); a strip has 2 to 4 colours and
//!   rings exactly 3; adjacent colours differ (rings: the outer and inner
//!   ring may match, as markers.md allows); a strip code is no palindrome;
//!   `r` on a strip or `s`, `p` on rings is an error (a field that cannot
//!   mean anything is likely a mistake); `s`, `p`, `h`, `r` are positive and
//!   finite; `p >= s`. Defaults: `s` = [`DEFAULT_TAG_SIDE_M`], `p` = `s`,
//!   `h` = [`DEFAULT_MARKER_HEIGHT_M`] for both families, `r` =
//!   [`DEFAULT_RING_RADIUS_M`].
//! - Printed tags (`apriltag`, `aruco`, `qr`; markers.md, Printed tags):
//!   `apriltag` needs `tag_family` (36h11, 25h9, 16h5) and a `tag_id` in
//!   it, `aruco` a `dictionary` nadir carries (OpenCV's
//!   `DICT_{4,5,6}X{4,5,6}_{50,100,250,1000}`) and a `tag_id` in it, `qr` a
//!   non-empty `text`; `size` (default [`DEFAULT_PRINTED_TAG_SIZE_M`]) and
//!   `h` positive and finite; a colour field (`code`, `s`, `p`, `r`) on a
//!   printed tag, a tag field on a colour marker, or another family's tag
//!   field is an error naming it ([`Error::FieldNotForFamily`],
//!   [`Error::RobotField`]); no two robots wear the same printed code.
//! - Codes across the fleet: no two robots share a code, whatever their
//!   families; where either robot wears a strip, neither code is the other
//!   read backwards (one physical strip seen from its other end). Two rings
//!   codes may be each other's reverse: rings read outside in and never
//!   flip. So [`Rig::robot_by_code`] is unambiguous.
//! - Beacons: code as for rings; `r` positive and finite (required: rig.md
//!   gives no default for beacons); `x`, `y`, `z` finite. Beacon codes may
//!   repeat and may equal a robot's code: beacons are seen by robot-carried
//!   cameras, robots by ceiling cameras, and position tells repeats apart.
//! - At least one camera. Per camera in file order: the name is non-empty
//!   and unique; `video` is non-empty (its file is not opened here).
//! - A camera with a `mount`: no floor points; `mount.robot` is not empty
//!   (it need not be in the fleet: a robot that wears no marker);
//!   `mount.height` positive and finite; camera_info is required
//!   (without floor points there is nothing else to give a camera matrix).
//!   Several cameras may ride one robot.
//! - A camera without a mount is a ceiling camera: floor points present
//!   (else [`Error::NoFloorPointsNorMount`]), at least 4, every coordinate
//!   finite, and not collinear: the smallest over the largest singular value
//!   of the centred points must be at least 1e-3, checked in world metres
//!   and in pixels (the ratio is scale-free). Whether four of them are in
//!   general position is left to the homography fit, which reports it.
//! - camera_info, where named, must read as a ROS camera_info file
//!   ([`Intrinsics::from_camera_info_file`]; the error is wrapped with the
//!   camera name). With it, every floor point pixel must lie inside the
//!   image (pixel centres 0 to width - 1, half a pixel of margin).
//!
//! # Paths
//! `camera_info` and `video` resolve against the rig file's folder
//! (absolute paths stay as they are); a `video` containing `://` (a URL) or
//! starting with `/dev/` (a V4L2 device) is kept as written.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::points::{FloorPoint, PixelPoint};
use crate::Error;

mod parse;
mod validate;

/// A rig file exactly as written. Unknown top-level keys are ignored (a
/// recorder's notes, the scene's fps); unknown keys inside a camera, floor
/// point, mount, fleet or beacon entry are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigFile {
    /// The cameras.
    pub cameras: Vec<CameraEntry>,
    /// The robots and their markers.
    #[serde(default)]
    pub fleet: Vec<FleetEntry>,
    /// Fixed rings beacons.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beacons: Vec<BeaconEntry>,
    /// Frame rate of a recorded scene; informational only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fps: Option<f64>,
    /// The site's own settings (colour ranges, tracker, calibration), as
    /// written; `nadir_pipeline::site` reads and checks them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub site: Option<serde_json::Value>,
}

/// One `cameras[]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraEntry {
    /// Unique camera name.
    pub name: String,
    /// File path, `rtsp://` or `http://` URL, or V4L2 device.
    pub video: String,
    /// ROS camera_info YAML; relative to the rig's folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_info: Option<PathBuf>,
    /// Floor reference points (absent for a robot-carried camera).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub floor_points: Vec<FloorPointEntry>,
    /// Present for a camera carried by a robot, looking up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mount: Option<MountEntry>,
    /// Seconds added to this camera's timestamps (a clock known to run
    /// offset).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_offset_s: Option<f64>,
    /// The colour matrix of the camera's video where its stream says none
    /// or says it wrongly; absent: what the stream says (BT.601 if nothing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub colour_matrix: Option<ColourMatrix>,
    /// The camera's YUV range, likewise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub colour_range: Option<ColourRange>,
}

/// The YUV -> RGB matrix of a video (markers.md, Palette: the stream's own).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColourMatrix {
    /// ITU-R BT.601 (SD video, most webcams; also what a stream that says
    /// nothing is taken to be).
    #[default]
    Bt601,
    /// ITU-R BT.709 (HD video, most IP cameras).
    Bt709,
}

/// The range of a video's YUV values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColourRange {
    /// "TV" or MPEG range: Y 16..=235, U and V 16..=240.
    #[default]
    Limited,
    /// "PC" or JPEG range: 0..=255 (MJPEG webcams' yuvj420p).
    Full,
}

/// One floor reference point: world (x, y) metres seen at raw pixel (u, v).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorPointEntry {
    /// World x, y in metres on z = 0.
    pub world: [f64; 2],
    /// Raw (distorted) pixel u, v.
    pub pixel: [f64; 2],
}

/// `cameras[].mount`: a camera carried by a robot, optical axis straight up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountEntry {
    /// The carrying robot's id.
    pub robot: String,
    /// Optical centre height above the floor, metres.
    pub height: f64,
}

/// One `fleet[]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetEntry {
    /// Robot id.
    pub id: String,
    /// `strip`, `rings`, `apriltag`, `aruco` or `qr`.
    pub family: MarkerFamily,
    /// Colour letters: strip front to back, rings outside in (colour
    /// families only, where it is required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<String>,
    /// AprilTag family: `36h11`, `25h9` or `16h5` (`apriltag`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag_family: Option<String>,
    /// Tag number in its family or dictionary (`apriltag`, `aruco`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tag_id: Option<u32>,
    /// OpenCV dictionary name, e.g. `DICT_4X4_50` (`aruco`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dictionary: Option<String>,
    /// The symbol's content (`qr`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text: Option<String>,
    /// Edge of a printed code's outer black square, metres (default 0.10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<f64>,
    /// Strip tag side, metres (default 0.08).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub s: Option<f64>,
    /// Strip tag pitch, metres (default s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<f64>,
    /// Marker height above the floor, metres (default 0.20).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h: Option<f64>,
    /// Rings outer radius, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r: Option<f64>,
}

impl FleetEntry {
    /// An entry of `family` with only its id set (the family's fields to fill in).
    pub fn new(id: &str, family: MarkerFamily) -> Self {
        Self {
            id: id.to_string(),
            family,
            code: None,
            s: None,
            p: None,
            h: None,
            r: None,
            tag_family: None,
            tag_id: None,
            dictionary: None,
            text: None,
            size: None,
        }
    }
}

/// One `beacons[]` entry: a fixed rings beacon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeaconEntry {
    /// Colour letters, outside in.
    pub code: String,
    /// World x, metres.
    pub x: f64,
    /// World y, metres.
    pub y: f64,
    /// World z, metres.
    pub z: f64,
    /// Outer radius, metres.
    pub r: f64,
}

/// Marker families of markers.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MarkerFamily {
    /// N square tags on a line (colour-code strip).
    Strip,
    /// Three concentric discs (concentric beacon).
    Rings,
    /// A printed AprilTag.
    Apriltag,
    /// A printed ArUco marker.
    Aruco,
    /// A printed QR code.
    Qr,
}

impl MarkerFamily {
    /// The name in rig files.
    pub fn name(self) -> &'static str {
        match self {
            MarkerFamily::Strip => "strip",
            MarkerFamily::Rings => "rings",
            MarkerFamily::Apriltag => "apriltag",
            MarkerFamily::Aruco => "aruco",
            MarkerFamily::Qr => "qr",
        }
    }
}

/// The AprilTag families nadir reads (the AprilRobotics library's names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum AprilFamily {
    /// tag36h11: 587 codes, Hamming distance 11.
    Tag36h11,
    /// tag25h9: 35 codes.
    Tag25h9,
    /// tag16h5: 30 codes.
    Tag16h5,
}

impl AprilFamily {
    /// All of them.
    pub const ALL: [AprilFamily; 3] =
        [AprilFamily::Tag36h11, AprilFamily::Tag25h9, AprilFamily::Tag16h5];

    /// The name in rig files and pose lines: `36h11`.
    pub fn name(self) -> &'static str {
        match self {
            AprilFamily::Tag36h11 => "36h11",
            AprilFamily::Tag25h9 => "25h9",
            AprilFamily::Tag16h5 => "16h5",
        }
    }

    /// The family of that name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|family| family.name() == name)
    }

    /// How many codes the family has (ids 0 to this - 1).
    pub fn codes(self) -> u32 {
        match self {
            AprilFamily::Tag36h11 => 587,
            AprilFamily::Tag25h9 => 35,
            AprilFamily::Tag16h5 => 30,
        }
    }

    /// Edge of the outer black square in bits (data bits and border).
    pub fn black_width_bits(self) -> u32 {
        match self {
            AprilFamily::Tag36h11 => 8,
            AprilFamily::Tag25h9 => 7,
            AprilFamily::Tag16h5 => 6,
        }
    }
}

/// One of OpenCV's predefined ArUco dictionaries, `DICT_{n}X{n}_{count}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ArucoDictionary {
    /// Data bits per side (4, 5 or 6).
    pub bits: u32,
    /// Markers in the dictionary (50, 100, 250 or 1000).
    pub count: u32,
}

impl ArucoDictionary {
    /// The dictionary of an OpenCV name, `None` for a name nadir does not
    /// carry (`DICT_ARUCO_ORIGINAL`, the 7x7 and AprilTag ones).
    pub fn from_name(name: &str) -> Option<Self> {
        let rest = name.strip_prefix("DICT_")?;
        let (size, count) = rest.split_once('_')?;
        let (a, b) = size.split_once('X')?;
        let bits: u32 = a.parse().ok()?;
        let count: u32 = count.parse().ok()?;
        let known = (4..=6).contains(&bits) && [50, 100, 250, 1000].contains(&count);
        (a == b && known && name == Self { bits, count }.name()).then_some(Self { bits, count })
    }

    /// The OpenCV name: `DICT_4X4_50`.
    pub fn name(self) -> String {
        format!("DICT_{0}X{0}_{1}", self.bits, self.count)
    }
}

/// What a printed tag encodes (markers.md, Printed tags).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum TagCode {
    /// An AprilTag of a family.
    AprilTag {
        /// Its family.
        family: AprilFamily,
        /// Its number in the family.
        id: u32,
    },
    /// An ArUco marker of an OpenCV dictionary.
    Aruco {
        /// Its dictionary.
        dictionary: ArucoDictionary,
        /// Its number in the dictionary.
        id: u32,
    },
    /// A QR code.
    Qr {
        /// The symbol's content.
        text: String,
    },
}

impl TagCode {
    /// The pose lines' `code`: `36h11:7`, `DICT_4X4_50:7` or the QR text.
    pub fn code_string(&self) -> String {
        match self {
            TagCode::AprilTag { family, id } => format!("{}:{id}", family.name()),
            TagCode::Aruco { dictionary, id } => format!("{}:{id}", dictionary.name()),
            TagCode::Qr { text } => text.clone(),
        }
    }

    /// Its family.
    pub fn family(&self) -> MarkerFamily {
        match self {
            TagCode::AprilTag { .. } => MarkerFamily::Apriltag,
            TagCode::Aruco { .. } => MarkerFamily::Aruco,
            TagCode::Qr { .. } => MarkerFamily::Qr,
        }
    }

    /// The edge of the code with one cell of its white margin (markers.md
    /// asks for at least one bit; a QR code's quiet zone is four modules)
    /// over `size`, the code's black square: what must be in an image for
    /// the code to be read there. A QR code is taken as version 1 (21
    /// modules); larger versions need less.
    pub fn readable_scale(&self) -> f64 {
        let black_cells = match self {
            TagCode::AprilTag { family: AprilFamily::Tag36h11, .. } => 8.0,
            TagCode::AprilTag { family: AprilFamily::Tag25h9, .. } => 7.0,
            TagCode::AprilTag { family: AprilFamily::Tag16h5, .. } => 6.0,
            TagCode::Aruco { dictionary, .. } => f64::from(dictionary.bits) + 2.0,
            TagCode::Qr { .. } => 21.0,
        };
        (black_cells + 2.0) / black_cells
    }
}

/// The six palette colours of markers.md, in hue order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Colour {
    /// R, hue 0.
    Red,
    /// Y, hue 60.
    Yellow,
    /// G, hue 120.
    Green,
    /// C, hue 180.
    Cyan,
    /// B, hue 240.
    Blue,
    /// M, hue 300.
    Magenta,
}

impl Colour {
    /// All six, in hue order.
    pub const ALL: [Colour; 6] =
        [Colour::Red, Colour::Yellow, Colour::Green, Colour::Cyan, Colour::Blue, Colour::Magenta];

    /// The letter of markers.md.
    pub fn letter(self) -> char {
        match self {
            Colour::Red => 'R',
            Colour::Yellow => 'Y',
            Colour::Green => 'G',
            Colour::Cyan => 'C',
            Colour::Blue => 'B',
            Colour::Magenta => 'M',
        }
    }

    /// The colour of a letter, if it is one of the six.
    pub fn from_letter(letter: char) -> Option<Colour> {
        Colour::ALL.into_iter().find(|c| c.letter() == letter)
    }

    /// Nominal hue, degrees.
    pub fn hue_deg(self) -> f64 {
        60.0 * self as usize as f64
    }

    /// The sRGB print value of markers.md.
    pub fn print_srgb(self) -> [u8; 3] {
        match self {
            Colour::Red => [220, 35, 35],
            Colour::Yellow => [220, 220, 35],
            Colour::Green => [35, 180, 35],
            Colour::Cyan => [35, 200, 200],
            Colour::Blue => [35, 35, 220],
            Colour::Magenta => [200, 35, 200],
        }
    }
}

/// Default strip tag side, metres (markers.md).
pub const DEFAULT_TAG_SIDE_M: f64 = 0.08;
/// Default marker height above the floor, metres (markers.md).
pub const DEFAULT_MARKER_HEIGHT_M: f64 = 0.20;
/// Default rings outer radius, metres (rig.md is silent; nadir's choice).
pub const DEFAULT_RING_RADIUS_M: f64 = 0.10;
/// Default printed tag size (outer black square), metres (markers.md).
pub const DEFAULT_PRINTED_TAG_SIZE_M: f64 = 0.10;

/// Whether a camera's `video` is a live source: a URL (`://`) or a device
/// (`/dev/`). Such a video is taken as written, not against the rig's
/// folder; `nadir run` reconnects it and drops its oldest frames under
/// overload.
pub fn is_live_source(video: &str) -> bool {
    video.contains("://") || video.starts_with("/dev/")
}

/// `video` fit for a log, a message or a status line: the password of a
/// URL's `user:password@` (or a lone user name, often a token) becomes
/// `***`. Everything nadir prints about a camera's source goes through this.
pub fn redact_credentials(video: &str) -> std::borrow::Cow<'_, str> {
    let Some(scheme_end) = video.find("://") else { return video.into() };
    let rest = &video[scheme_end + 3..];
    let authority = &rest[..rest.find(['/', '?', '#']).unwrap_or(rest.len())];
    let Some(at) = authority.rfind('@') else { return video.into() };
    let user = match authority[..at].split_once(':') {
        Some((user, _password)) => format!("{user}:***"),
        None => "***".to_string(),
    };
    format!("{}://{user}@{}", &video[..scheme_end], &rest[at + 1..]).into()
}

/// A robot's marker, validated, with defaults filled in.
#[derive(Debug, Clone, PartialEq)]
pub enum Marker {
    /// A colour-code strip.
    Strip {
        /// Tag colours, front to back (2 to 4).
        code: Vec<Colour>,
        /// Tag side, metres.
        side_m: f64,
        /// Tag centre pitch, metres (>= side).
        pitch_m: f64,
        /// Height of the strip above the floor, metres.
        height_m: f64,
    },
    /// A concentric beacon on a robot (no heading).
    Rings {
        /// Ring colours, outside in (3).
        code: Vec<Colour>,
        /// Outer radius, metres.
        radius_m: f64,
        /// Height above the floor, metres.
        height_m: f64,
    },
    /// A printed black-and-white code (AprilTag, ArUco, QR).
    Tag {
        /// What it encodes.
        code: TagCode,
        /// Edge of the outer black square (QR: the symbol without its
        /// quiet zone), metres.
        size_m: f64,
        /// Height of the printed plane above the floor, metres.
        height_m: f64,
    },
}

impl Marker {
    /// The code as pose lines write it: letters (`"RGB"`) for colour
    /// markers, [`TagCode::code_string`] for printed tags.
    pub fn code_string(&self) -> String {
        match self {
            Marker::Tag { code, .. } => code.code_string(),
            _ => self.code().iter().map(|c| c.letter()).collect(),
        }
    }

    /// The colours of the code (none for a printed tag).
    pub fn code(&self) -> &[Colour] {
        match self {
            Marker::Strip { code, .. } | Marker::Rings { code, .. } => code,
            Marker::Tag { .. } => &[],
        }
    }

    /// The printed tag's code, if it is one.
    pub fn tag(&self) -> Option<&TagCode> {
        match self {
            Marker::Tag { code, .. } => Some(code),
            _ => None,
        }
    }

    /// Height of the marker plane above the floor, metres.
    pub fn height_m(&self) -> f64 {
        match self {
            Marker::Strip { height_m, .. }
            | Marker::Rings { height_m, .. }
            | Marker::Tag { height_m, .. } => *height_m,
        }
    }

    /// The marker's family.
    pub fn family(&self) -> MarkerFamily {
        match self {
            Marker::Strip { .. } => MarkerFamily::Strip,
            Marker::Rings { .. } => MarkerFamily::Rings,
            Marker::Tag { code, .. } => code.family(),
        }
    }
}

/// One robot of the fleet.
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// Robot id.
    pub id: String,
    /// Its marker.
    pub marker: Marker,
}

/// A fixed ceiling beacon at a known world position.
#[derive(Debug, Clone, PartialEq)]
pub struct Beacon {
    /// Colours, outside in.
    pub code: Vec<Colour>,
    /// Centre, world metres.
    pub centre: crate::points::WorldPoint,
    /// Outer radius, metres.
    pub radius_m: f64,
}

/// One floor reference point, validated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorReference {
    /// World position on the floor.
    pub world: FloorPoint,
    /// Where it is seen in the raw image.
    pub pixel: PixelPoint,
}

/// Where a camera is mounted.
#[derive(Debug, Clone, PartialEq)]
pub enum Mount {
    /// Fixed on the ceiling looking down, calibrated from floor points.
    Ceiling {
        /// At least 4, not all collinear.
        floor_points: Vec<FloorReference>,
    },
    /// Carried by a robot, looking up at beacons.
    Robot {
        /// The carrying robot's id (one of the fleet).
        robot_id: String,
        /// Optical centre height above the floor, metres.
        height_m: f64,
    },
}

/// One camera of a validated rig.
#[derive(Debug, Clone, PartialEq)]
pub struct RigCamera {
    /// Unique name.
    pub name: String,
    /// Video source: a path resolved against the rig's folder, or a URL or
    /// device as written.
    pub video: String,
    /// The camera_info file, resolved, if the rig names one.
    pub camera_info_path: Option<PathBuf>,
    /// Its intrinsics; `None` without camera_info (then distortion-free and
    /// the floor mapping is the plain pixel homography).
    pub intrinsics: Option<Intrinsics>,
    /// Ceiling or robot mount.
    pub mount: Mount,
    /// Seconds added to the camera's timestamps (rig.md `time_offset_s`;
    /// 0 when absent).
    pub time_offset_s: f64,
    /// The rig's colour matrix for this camera, overriding its stream's.
    pub colour_matrix: Option<ColourMatrix>,
    /// The rig's YUV range for this camera, overriding its stream's.
    pub colour_range: Option<ColourRange>,
}

/// A validated rig.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// The rig file it was read from (for messages and the calibration cache).
    pub path: PathBuf,
    /// Cameras in file order.
    pub cameras: Vec<RigCamera>,
    /// The fleet in file order.
    pub fleet: Vec<Robot>,
    /// Fixed beacons.
    pub beacons: Vec<Beacon>,
}

impl Rig {
    /// Reads and validates a rig file (JSON or TOML, see the module doc).
    pub fn load(path: &Path) -> Result<Rig, Error> {
        Rig::from_file(RigFile::load(path)?, path)
    }

    /// Validates a rig built in memory as if it had been read from `path`:
    /// relative paths resolve against `path`'s folder and messages name it.
    pub fn from_file(file: RigFile, path: &Path) -> Result<Rig, Error> {
        validate::validate(file, path)
    }

    /// The rig file's folder, against which relative paths resolve.
    pub fn folder(&self) -> &Path {
        self.path.parent().unwrap_or(Path::new("."))
    }

    /// The robot with this id.
    pub fn robot(&self, robot_id: &str) -> Option<&Robot> {
        self.fleet.iter().find(|robot| robot.id == robot_id)
    }

    /// The camera with this name.
    pub fn camera(&self, camera_name: &str) -> Option<&RigCamera> {
        self.cameras.iter().find(|camera| camera.name == camera_name)
    }

    /// The robot whose code reads `code` in either direction: `reversed` is
    /// true where `code` is a strip's code read back to front (so the strip
    /// was seen from its rear end). Rings match only outside in. Validation
    /// guarantees at most one match.
    pub fn robot_by_code(&self, code: &[Colour]) -> Option<(&Robot, bool)> {
        let forward = self
            .fleet
            .iter()
            .find(|robot| robot.marker.tag().is_none() && robot.marker.code() == code);
        forward.map(|robot| (robot, false)).or_else(|| {
            self.fleet
                .iter()
                .find(|robot| {
                    robot.marker.family() == MarkerFamily::Strip
                        && robot.marker.code().iter().eq(code.iter().rev())
                })
                .map(|robot| (robot, true))
        })
    }
}

impl RigFile {
    /// Reads a rig file without validating it (for tools that rewrite rigs);
    /// unknown keys and mistyped fields are still errors.
    pub fn load(path: &Path) -> Result<RigFile, Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|io_error| Error::Io { path: path.to_path_buf(), io_error })?;
        RigFile::parse(&text, path)
    }

    /// Parses rig text as if read from `path` (not opened): its extension
    /// picks JSON or TOML (module doc, "Reading") and messages name it.
    /// Not validated, like [`RigFile::load`].
    pub fn parse(text: &str, path: &Path) -> Result<RigFile, Error> {
        parse::parse_rig_text(text, path)
    }

    /// Pretty JSON, the layout of `example/rig.json`. JSON has no NaN or
    /// infinity: such values are written as `null` and fail to load again.
    pub fn to_json_pretty(&self) -> String {
        // Cannot fail: every key is a plain string and every value a
        // string, number, list or struct of them.
        serde_json::to_string_pretty(self).expect("a RigFile always serialises to JSON")
    }
}

/// ` at line L, column C` where a parser gave a position, else nothing (for
/// [`Error::RigSyntax`]'s message).
pub(crate) fn at_line(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(line), Some(column)) => format!(" at line {line}, column {column}"),
        (Some(line), None) => format!(" at line {line}"),
        _ => String::new(),
    }
}

#[cfg(test)]
mod redaction_tests {
    use super::redact_credentials;

    #[test]
    fn passwords_and_tokens_in_urls_are_redacted_and_the_rest_kept() {
        for (video, shown) in [
            ("rtsp://admin:s3cr:et@10.0.0.5:554/stream1", "rtsp://admin:***@10.0.0.5:554/stream1"),
            ("http://tok3n@cam.local/mjpeg?x=1", "http://***@cam.local/mjpeg?x=1"),
            ("rtsp://10.0.0.5/a@b", "rtsp://10.0.0.5/a@b"),
            ("rtsp://cam.local:554/live", "rtsp://cam.local:554/live"),
            ("/data/cam0@night.mp4", "/data/cam0@night.mp4"),
        ] {
            assert_eq!(redact_credentials(video), shown, "{video}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example_folder() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/example")
    }

    /// A fresh folder under the system temp dir, unique to this test.
    fn temp_folder(test: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("nadir-rig-{}-{test}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn example_rig_loads() {
        let rig = Rig::load(&example_folder().join("rig.json")).unwrap();
        assert_eq!(rig.cameras.len(), 2);
        let cam1 = rig.camera("cam1").unwrap();
        assert_eq!(cam1.video, example_folder().join("cam1.mp4").to_str().unwrap());
        assert_eq!(cam1.camera_info_path, Some(example_folder().join("cam1.yaml")));
        assert_eq!(cam1.intrinsics.as_ref().map(|k| (k.width, k.height)), Some((320, 240)));
        let Mount::Ceiling { floor_points } = &cam1.mount else { panic!("{:?}", cam1.mount) };
        assert_eq!(floor_points.len(), 9);
        assert_eq!(floor_points[8].world, FloorPoint::new(4.41, 0.43));
        assert_eq!(floor_points[8].pixel, PixelPoint::new(286.603, 215.535));
        let amr = rig.robot("amr-02").unwrap();
        assert_eq!(amr.marker.code_string(), "CBG");
        assert_eq!(amr.marker.height_m(), 0.2);
        assert!(rig.robot("amr-03").is_none());
        assert!(rig.beacons.is_empty());
    }

    #[test]
    fn robot_by_code_reads_either_direction() {
        let rig = Rig::load(&example_folder().join("rig.json")).unwrap();
        let [c, b, g] = [Colour::Cyan, Colour::Blue, Colour::Green];
        assert_eq!(
            rig.robot_by_code(&[c, b, g]).map(|(r, rev)| (r.id.as_str(), rev)),
            Some(("amr-02", false))
        );
        assert_eq!(
            rig.robot_by_code(&[g, b, c]).map(|(r, rev)| (r.id.as_str(), rev)),
            Some(("amr-02", true))
        );
        assert_eq!(rig.robot_by_code(&[c, b]), None);
        assert_eq!(rig.robot_by_code(&[g, c, b]), None);
    }

    #[test]
    fn rings_match_only_outside_in() {
        let mut file = RigFile::load(&example_folder().join("rig.json")).unwrap();
        file.fleet.push(FleetEntry {
            code: Some("YMB".into()),
            ..FleetEntry::new("amr-09", MarkerFamily::Rings)
        });
        let rig = Rig::from_file(file, &example_folder().join("rig.json")).unwrap();
        let [y, m, b] = [Colour::Yellow, Colour::Magenta, Colour::Blue];
        assert_eq!(
            rig.robot_by_code(&[y, m, b]).map(|(r, rev)| (r.id.as_str(), rev)),
            Some(("amr-09", false))
        );
        assert_eq!(rig.robot_by_code(&[b, m, y]), None);
    }

    #[test]
    fn json_round_trip_of_rig_file() {
        let file = RigFile::load(&example_folder().join("rig.json")).unwrap();
        assert_eq!(file.fps, Some(15.0));
        let text = file.to_json_pretty();
        let path = temp_folder("round-trip").join("rig.json");
        std::fs::write(&path, &text).unwrap();
        assert_eq!(RigFile::load(&path).unwrap(), file);
        // Optional fields left out stay out.
        let mut bare = file.clone();
        bare.fleet[0] = FleetEntry { s: None, p: None, h: None, ..bare.fleet[0].clone() };
        bare.fps = None;
        let text = bare.to_json_pretty();
        assert!(!text.contains("\"fps\"") && !text.contains("\"beacons\""), "{text}");
        std::fs::write(&path, &text).unwrap();
        assert_eq!(RigFile::load(&path).unwrap(), bare);
    }

    #[test]
    fn json_numbers_read_back_bit_for_bit() {
        // Found by fuzzing (fuzz/, rig_json): serde_json's default float
        // parser read the number to_json_pretty wrote one ulp off.
        let x = 1.1811111111111112e39;
        let text = format!(
            r#"{{"cameras": [{{"name": "c", "video": "v",
                "floor_points": [{{"world": [{x:e}, 0], "pixel": [0, 0]}}]}}]}}"#
        );
        let path = Path::new("/rigs/rig.json");
        let file = RigFile::parse(&text, path).unwrap();
        assert_eq!(file.cameras[0].floor_points[0].world[0], x);
        assert_eq!(RigFile::parse(&file.to_json_pretty(), path).unwrap(), file);
    }

    #[test]
    fn missing_rig_file_names_it() {
        let path = temp_folder("missing").join("no-such-rig.json");
        let err = Rig::load(&path).unwrap_err();
        assert!(matches!(&err, Error::Io { path: p, .. } if *p == path), "{err:?}");
        assert!(err.to_string().contains("no-such-rig.json"), "{err}");
    }

    /// The example rig transcribed by hand to TOML, with absolute
    /// camera_info and video paths (the temp folder has no camera files).
    fn example_as_toml() -> String {
        let folder = example_folder();
        let folder = folder.to_str().unwrap();
        let cam0 = [
            ([0.59, 2.03], [31.579, 24.27]),
            ([0.63, 1.26], [32.008, 119.671]),
            ([0.64, 0.51], [31.844, 214.871]),
            ([1.62, 2.02], [158.963, 24.176]),
            ([1.64, 1.28], [160.11, 118.941]),
            ([1.65, 0.55], [160.028, 214.671]),
            ([2.63, 2.04], [287.015, 24.39]),
            ([2.62, 1.29], [287.318, 119.439]),
            ([2.63, 0.55], [287.246, 215.527]),
        ];
        let cam1 = [
            ([2.44, 1.98], [32.505, 23.497]),
            ([2.42, 1.25], [31.791, 119.597]),
            ([2.39, 0.51], [32.304, 215.141]),
            ([3.41, 1.96], [159.985, 23.893]),
            ([3.39, 1.23], [159.316, 119.599]),
            ([3.38, 0.49], [159.898, 214.722]),
            ([4.42, 1.97], [286.637, 23.847]),
            ([4.41, 1.21], [287.325, 119.452]),
            ([4.41, 0.43], [286.603, 215.535]),
        ];
        let points = |points: &[([f64; 2], [f64; 2])]| {
            points
                .iter()
                .map(|(w, p)| {
                    format!("  {{ world = [{}, {}], pixel = [{}, {}] }},\n", w[0], w[1], p[0], p[1])
                })
                .collect::<String>()
        };
        format!(
            "fps = 15\nnotes = \"top-level keys other than cameras, fleet, beacons are ignored\"\n\n\
             [[cameras]]\nname = \"cam0\"\nvideo = \"{folder}/cam0.mp4\"\ncamera_info = \"{folder}/cam0.yaml\"\n\
             floor_points = [\n{}]\n\n\
             [[cameras]]\nname = \"cam1\"\nvideo = \"{folder}/cam1.mp4\"\ncamera_info = \"{folder}/cam1.yaml\"\n\
             floor_points = [\n{}]\n\n\
             [[fleet]]\nid = \"amr-01\"\nfamily = \"strip\"\ncode = \"RGM\"\ns = 0.08\np = 0.08\nh = 0.2\n\n\
             [[fleet]]\nid = \"amr-02\"\nfamily = \"strip\"\ncode = \"CBG\"\ns = 0.08\np = 0.08\nh = 0.2\n",
            points(&cam0),
            points(&cam1),
        )
    }

    #[test]
    fn toml_version_of_example_loads_equal() {
        let json = Rig::load(&example_folder().join("rig.json")).unwrap();
        let path = temp_folder("toml").join("rig.toml");
        std::fs::write(&path, example_as_toml()).unwrap();
        let toml = Rig::load(&path).unwrap();
        assert_eq!(toml.path, path);
        assert_eq!(Rig { path: json.path.clone(), ..toml }, json);
        assert_eq!(RigFile::load(&path).unwrap().fps, Some(15.0));
    }

    #[test]
    fn syntax_error_message_names_file_line_and_column() {
        let path = temp_folder("syntax").join("rig.json");
        std::fs::write(&path, "{\"cameras\": [\n  {\"name\": \"cam0\",,}]}").unwrap();
        let message = Rig::load(&path).unwrap_err().to_string();
        assert!(message.starts_with(path.to_str().unwrap()), "{message}");
        assert!(message.contains("malformed JSON at line 2, column 19"), "{message}");
    }
}
