//! The one error type of this crate. Every variant names the camera, robot,
//! frame set or field at fault.

/// Errors from building a tracker or feeding it frame sets.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A rig camera has no calibrated [`nadir_stitching::Camera`].
    #[error("camera {camera:?}: no calibrated camera was given for this ceiling camera")]
    MissingCalibration {
        /// The camera's name.
        camera: String,
    },
    /// A robot-carried camera has no intrinsics (its rig entry lacks `camera_info`).
    #[error("camera {camera:?}: carried by a robot but has no camera_info (intrinsics)")]
    MissingIntrinsics {
        /// The camera's name.
        camera: String,
    },
    /// A camera name appears twice.
    #[error("camera {camera:?}: the name is used by more than one camera")]
    DuplicateCamera {
        /// The name.
        camera: String,
    },
    /// A fleet entry breaks a rule of markers.md.
    #[error("fleet robot {id:?}: {reason}")]
    Fleet {
        /// The robot id.
        id: String,
        /// What is wrong.
        reason: String,
    },
    /// Two beacons share a code, so a sighting could not say which one it is.
    #[error("beacons {first} and {second} share the code {code:?}")]
    BeaconCodeClash {
        /// Index of the first beacon in the rig.
        first: usize,
        /// Index of the second.
        second: usize,
        /// The shared code.
        code: String,
    },
    /// A tracker setting is out of range.
    #[error("tracker config field {field}: {reason}")]
    Config {
        /// The field name, as in [`crate::TrackerConfig`].
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A frame set's time is earlier than the previous one's.
    #[error(
        "frame set {frame}: t = {t_s} s is earlier than the previous frame set's {previous_t_s} s"
    )]
    TimeWentBackwards {
        /// The frame set index.
        frame: u64,
        /// Its time, seconds.
        t_s: f64,
        /// The previous frame set's time, seconds.
        previous_t_s: f64,
    },
    /// A frame set's time is not a finite number.
    #[error("frame set {frame}: t = {t_s} s is not finite")]
    BadTime {
        /// The frame set index.
        frame: u64,
        /// Its time.
        t_s: f64,
    },
    /// A blob table names a camera index the rig does not have.
    #[error("frame set {frame}: blob table for camera index {camera}, but the rig has {cameras} cameras")]
    UnknownCamera {
        /// The frame set index.
        frame: u64,
        /// The camera index in the table.
        camera: usize,
        /// How many cameras the rig has.
        cameras: usize,
    },
    /// One frame set holds two blob tables for the same camera.
    #[error("frame set {frame}: two blob tables for camera {camera:?}")]
    DuplicateTable {
        /// The frame set index.
        frame: u64,
        /// The camera's name.
        camera: String,
    },
    /// A blob table is inconsistent (grid size, moments, bounding box).
    #[error("frame set {frame}: camera {camera:?}: {reason}")]
    BadTable {
        /// The frame set index.
        frame: u64,
        /// The camera's name.
        camera: String,
        /// What is wrong, naming the blob and field.
        reason: String,
    },
}
