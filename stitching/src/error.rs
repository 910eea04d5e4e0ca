//! The one error type of this crate. Every variant names the file, camera
//! or field at fault, so a message is actionable without a debugger.

use std::path::PathBuf;

/// Errors from reading rigs and camera files and from fitting geometry.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    // The reason is part of the message, not a `source`, so that a chain
    // printer (anyhow's `{:#}`) does not print it twice.
    #[error("{}: {io_error}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        io_error: std::io::Error,
    },
    /// A ROS camera_info file is malformed.
    #[error("{}: not a usable camera_info file: {reason}", .path.display())]
    CameraInfo {
        /// The camera_info file.
        path: PathBuf,
        /// What is wrong, naming the field.
        reason: String,
    },
    // --- rig file errors (rig.rs) ---
    /// A rig file whose extension is neither `.json` nor `.toml` and whose
    /// text is neither a JSON object nor a TOML table.
    #[error(
        "{}: extension {extension:?} is neither .json nor .toml, and the text is not TOML \
         either: {reason}",
        .rig.display()
    )]
    UnknownRigFormat {
        /// The rig file.
        rig: PathBuf,
        /// Its extension, empty when it has none.
        extension: String,
        /// Why the TOML parser gave up.
        reason: String,
    },
    /// A rig file that is not well-formed JSON or TOML.
    #[error("{}: malformed {format}{}: {reason}", .rig.display(), crate::rig::at_line(*.line, *.column))]
    RigSyntax {
        /// The rig file.
        rig: PathBuf,
        /// `JSON` or `TOML`.
        format: &'static str,
        /// 1-based line of the error, where the parser reports one.
        line: Option<usize>,
        /// 1-based column of the error, where the parser reports one.
        column: Option<usize>,
        /// The parser's message.
        reason: String,
    },
    /// A key that rig.md does not define inside a camera, floor point,
    /// mount, fleet or beacon entry (a misspelt field must not pass).
    #[error("{}: {entry}: unknown key {key:?} (known keys: {known})", .rig.display())]
    UnknownRigKey {
        /// The rig file.
        rig: PathBuf,
        /// The entry, e.g. `camera "cam0" mount` or `fleet[2]`.
        entry: String,
        /// The unknown key.
        key: String,
        /// The keys that entry may have, comma-separated.
        known: String,
    },
    /// A required field is missing, or a field has the wrong type.
    #[error("{}: {entry}: field {field:?}: {reason}", .rig.display())]
    RigField {
        /// The rig file.
        rig: PathBuf,
        /// The entry, e.g. `camera "cam0"`, `robot "amr-01"` or `top level`.
        entry: String,
        /// The field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A rig with no cameras.
    #[error("{}: no cameras: a rig needs at least one", .rig.display())]
    NoCameras {
        /// The rig file.
        rig: PathBuf,
    },
    /// An empty camera name, robot id or video source.
    #[error("{}: {entry}: field {field:?} is empty", .rig.display())]
    EmptyRigField {
        /// The rig file.
        rig: PathBuf,
        /// The entry, e.g. `cameras[1]`.
        entry: String,
        /// The field.
        field: &'static str,
    },
    /// Two cameras with one name.
    #[error("{}: camera {camera:?} is named twice", .rig.display())]
    DuplicateCamera {
        /// The rig file.
        rig: PathBuf,
        /// The repeated name.
        camera: String,
    },
    /// A ceiling camera with fewer than four floor points.
    #[error("{}: camera {camera:?}: {got} floor points, need at least 4", .rig.display())]
    TooFewFloorPoints {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
        /// How many it has.
        got: usize,
    },
    /// A camera with neither floor points nor a mount.
    #[error(
        "{}: camera {camera:?}: neither floor_points nor mount: a ceiling camera needs 4 or \
         more floor points, a robot-carried camera a mount",
        .rig.display()
    )]
    NoFloorPointsNorMount {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
    },
    /// A floor point with a NaN or infinite coordinate.
    #[error("{}: camera {camera:?}: floor_points[{index}].{field} is not finite", .rig.display())]
    NonFiniteFloorPoint {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
        /// The point, 0-based in file order.
        index: usize,
        /// `world` or `pixel`.
        field: &'static str,
    },
    /// A camera's floor points all lie on (or within tolerance of) one line.
    #[error(
        "{}: camera {camera:?}: floor points are collinear in {field} coordinates (spread \
         across the best line / along it = {ratio:.2e}, need at least 1e-3)",
        .rig.display()
    )]
    CollinearFloorPoints {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
        /// `world` or `pixel`.
        field: &'static str,
        /// Smallest over largest singular value of the centred points.
        ratio: f64,
    },
    /// A floor point seen outside the camera_info image.
    #[error(
        "{}: camera {camera:?}: floor_points[{index}].pixel ({u}, {v}) lies outside the \
         {width}x{height} image",
        .rig.display()
    )]
    FloorPointOutsideImage {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
        /// The point, 0-based in file order.
        index: usize,
        /// Pixel u.
        u: f64,
        /// Pixel v.
        v: f64,
        /// Image width from camera_info, pixels.
        width: u32,
        /// Image height from camera_info, pixels.
        height: u32,
    },
    /// A camera's camera_info file is missing or malformed.
    #[error("{}: camera {camera:?}: camera_info: {source}", .rig.display())]
    RigCameraInfo {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
        /// The camera_info error (names the YAML file and field).
        source: Box<Error>,
    },
    /// A robot-carried camera that also has floor points.
    #[error(
        "{}: camera {camera:?}: has both a mount (robot {robot:?}) and floor_points; a \
         robot-carried camera has no floor points",
        .rig.display()
    )]
    MountWithFloorPoints {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
        /// The robot its mount names.
        robot: String,
    },
    /// A robot-carried camera without camera_info: beacons cannot be
    /// turned into directions without a camera matrix.
    #[error(
        "{}: camera {camera:?}: a mounted camera needs camera_info (no floor points to fit)",
        .rig.display()
    )]
    MountWithoutCameraInfo {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
    },
    /// A video source path that is not valid UTF-8 once joined to the rig's folder.
    #[error("{}: camera {camera:?}: video path is not valid UTF-8", .rig.display())]
    VideoPathNotUtf8 {
        /// The rig file.
        rig: PathBuf,
        /// The camera.
        camera: String,
    },
    /// Two robots with one id.
    #[error("{}: robot {robot:?} is listed twice in the fleet", .rig.display())]
    DuplicateRobot {
        /// The rig file.
        rig: PathBuf,
        /// The repeated id.
        robot: String,
    },
    /// A code letter outside R, Y, G, C, B, M.
    #[error(
        "{}: {entry}: code {code:?}: letter {letter:?} at position {position} is not one of \
         R Y G C B M",
        .rig.display()
    )]
    BadCodeLetter {
        /// The rig file.
        rig: PathBuf,
        /// `robot "amr-01"` or `beacons[0]`.
        entry: String,
        /// The code as written.
        code: String,
        /// The offending character.
        letter: char,
        /// Its 0-based position.
        position: usize,
    },
    /// A code of the wrong length for its family.
    #[error(
        "{}: {entry}: {family} code {code:?} has {got} colours, need {need}",
        .rig.display()
    )]
    BadCodeLength {
        /// The rig file.
        rig: PathBuf,
        /// `robot "amr-01"` or `beacons[0]`.
        entry: String,
        /// `strip` or `rings`.
        family: &'static str,
        /// The code as written.
        code: String,
        /// Its length.
        got: usize,
        /// `2 to 4` or `3`.
        need: &'static str,
    },
    /// Two adjacent tags or rings of one colour.
    #[error(
        "{}: {entry}: code {code:?}: colours {position} and {} are both {letter:?}; adjacent \
         tags or rings must differ",
        .rig.display(), .position + 1
    )]
    AdjacentSameColour {
        /// The rig file.
        rig: PathBuf,
        /// `robot "amr-01"` or `beacons[0]`.
        entry: String,
        /// The code as written.
        code: String,
        /// 0-based position of the first of the pair.
        position: usize,
        /// The shared colour letter.
        letter: char,
    },
    /// A strip code that reads the same from both ends.
    #[error(
        "{}: robot {robot:?}: strip code {code:?} is a palindrome; its two ends cannot be told \
         apart",
        .rig.display()
    )]
    PalindromeCode {
        /// The rig file.
        rig: PathBuf,
        /// The robot.
        robot: String,
        /// Its code.
        code: String,
    },
    /// Two robots with one code.
    #[error("{}: robot {robot:?}: code {code:?} is already robot {other:?}'s", .rig.display())]
    DuplicateCode {
        /// The rig file.
        rig: PathBuf,
        /// The later robot in file order.
        robot: String,
        /// The shared code.
        code: String,
        /// The earlier robot.
        other: String,
    },
    /// A code that is another robot's code read backwards, with a strip on
    /// either robot (one physical strip seen from the other end).
    #[error(
        "{}: robot {robot:?}: code {code:?} is robot {other:?}'s code {other_code:?} read \
         backwards",
        .rig.display()
    )]
    ReversedCode {
        /// The rig file.
        rig: PathBuf,
        /// The later robot in file order.
        robot: String,
        /// Its code.
        code: String,
        /// The earlier robot.
        other: String,
        /// The earlier robot's code.
        other_code: String,
    },
    /// A size that must be positive and finite (s, p, h, r, mount height).
    #[error("{}: {entry}: {field} = {value} must be positive and finite", .rig.display())]
    NonPositiveSize {
        /// The rig file.
        rig: PathBuf,
        /// `robot "amr-01"`, `beacons[0]` or `camera "cam0" mount`.
        entry: String,
        /// `s`, `p`, `h`, `r` or `height`.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A beacon coordinate that is NaN or infinite.
    #[error("{}: {entry}: {field} = {value} is not finite", .rig.display())]
    NonFiniteCoordinate {
        /// The rig file.
        rig: PathBuf,
        /// `beacons[0]`.
        entry: String,
        /// `x`, `y` or `z`.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// A strip whose pitch is smaller than its tag side (tags would overlap).
    #[error(
        "{}: robot {robot:?}: pitch p = {pitch_m} is smaller than tag side s = {side_m}",
        .rig.display()
    )]
    PitchBelowSide {
        /// The rig file.
        rig: PathBuf,
        /// The robot.
        robot: String,
        /// p, metres.
        pitch_m: f64,
        /// s, metres.
        side_m: f64,
    },
    /// A geometry field of the other family (`r` on a strip, `s` or `p` on rings).
    #[error("{}: robot {robot:?}: field {field:?} does not apply to a {family} marker", .rig.display())]
    FieldNotForFamily {
        /// The rig file.
        rig: PathBuf,
        /// The robot.
        robot: String,
        /// The field.
        field: &'static str,
        /// `strip` or `rings`.
        family: &'static str,
    },
    /// A fleet entry's field is missing for its family or has a value its
    /// family cannot take (a printed tag's family, dictionary, id or text).
    #[error("{}: robot {robot:?}: field {field:?}: {reason}", .rig.display())]
    RobotField {
        /// The rig file.
        rig: PathBuf,
        /// The robot.
        robot: String,
        /// The field.
        field: &'static str,
        /// What is wrong, with what would do.
        reason: String,
    },
    // --- geometry fitting errors (homography.rs, calibration.rs) ---
    /// A camera's floor points cannot determine a homography: fewer than
    /// four, a non-finite coordinate, a repeated point, all collinear, or a
    /// configuration so close to degenerate that the fit is singular.
    #[error("camera {camera:?}: floor points are degenerate: {reason}")]
    DegenerateFloorPoints {
        /// The camera.
        camera: String,
        /// What is wrong, naming the point indices (0-based, rig order).
        reason: String,
    },
    /// A camera's pose could not be recovered from its floor homography.
    #[error("camera {camera:?}: pose fit failed: {reason}")]
    PoseFit {
        /// The camera.
        camera: String,
        /// What went wrong.
        reason: String,
    },
    /// A camera's floor footprint could not be traced.
    #[error("camera {camera:?}: footprint: {reason}")]
    Footprint {
        /// The camera.
        camera: String,
        /// What went wrong, naming the image border pixel at fault.
        reason: String,
    },
    /// A calibration cache file is not one nadir wrote.
    #[error("{}: not a usable calibration cache: {reason}", .path.display())]
    CalibrationCache {
        /// The cache file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    // --- floor mosaic errors (mosaic.rs) ---
    /// A mosaic layout parameter out of range.
    #[error("mosaic layout: {field} = {value}: {reason}")]
    MosaicLayout {
        /// `metres_per_px`, `origin`, `width_px`, `height_px`, `margin_m`
        /// or `footprints`.
        field: &'static str,
        /// The value given (a count for `footprints`).
        value: f64,
        /// The allowed range.
        reason: String,
    },
    /// A camera whose calibration cannot feed the mosaic.
    #[error("camera {camera:?}: mosaic: {reason}")]
    MosaicCamera {
        /// The camera.
        camera: String,
        /// What is wrong.
        reason: String,
    },
}
