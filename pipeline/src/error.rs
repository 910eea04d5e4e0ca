//! The crate's one error type: every variant names its culprit (the
//! camera, file, adapter or buffer at fault) and why.

use std::path::PathBuf;

use crate::frame::FrameFault;

/// A `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in nadir's runtime.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    // The rig and the tracker.
    /// The rig or its calibration could not be had.
    #[error(transparent)]
    Rig(#[from] nadir_stitching::Error),
    /// The tracker refused its configuration or input.
    #[error(transparent)]
    Tracking(#[from] nadir_tracking::Error),
    /// Cameras whose calibration `nadir calibrate` flags: their poses
    /// would be off, so the pipeline refuses them unless
    /// [`PipelineOptions::accept_flagged_calibration`](crate::PipelineOptions::accept_flagged_calibration)
    /// is set.
    #[error("{}: poses through a flagged calibration would be wrong; `nadir calibrate` shows the residuals. Fix the camera_info or the floor points, or accept the calibration as it is (nadir run --accept-flagged)", .cameras.join("; "))]
    FlaggedCalibration {
        /// Each flagged camera with its verdict, "camera \"cam0\": SUSPICIOUS: ...".
        cameras: Vec<String>,
    },

    // Frames.
    /// A frame pushed for a camera index the rig does not have.
    #[error("camera index {index} is not in the rig (it has {cameras} cameras)")]
    UnknownCamera {
        /// The index given.
        index: usize,
        /// How many cameras the rig has.
        cameras: usize,
    },
    /// A frame of another size than its camera's calibration: the
    /// calibration does not apply (a resolution change mid-stream).
    #[error("camera {camera:?}: frame is {}x{}, its calibration is for {}x{}: the calibration does not apply", .got.0, .got.1, .expected.0, .expected.1)]
    ImageSize {
        /// The camera.
        camera: String,
        /// The frame's width and height.
        got: (u32, u32),
        /// The calibrated width and height.
        expected: (u32, u32),
    },
    /// A frame's planes do not fit its size.
    #[error("camera {camera}: {fault}")]
    Frame {
        /// The camera: its name in quotes, or its place in the frame set.
        camera: String,
        /// What is wrong with the planes.
        fault: FrameFault,
    },

    // Camera sources (FFmpeg).
    /// No camera of a run could be opened at all: the first one's error.
    #[error("no camera could be opened: {first}")]
    NoCamera {
        /// Why the first camera could not be opened.
        first: Box<Error>,
    },
    /// The source could not be opened (missing file, refused connection).
    #[error("camera {camera:?}: cannot open {source_name}: {reason}")]
    Open {
        /// Camera name.
        camera: String,
        /// File, URL or device.
        source_name: String,
        /// FFmpeg's reason.
        reason: String,
    },
    /// The source has no usable video stream, or no decoder for it.
    #[error("camera {camera:?}: {source_name}: {reason}")]
    Stream {
        /// Camera name.
        camera: String,
        /// File, URL or device.
        source_name: String,
        /// What is missing.
        reason: String,
    },
    /// Reading or decoding failed mid-stream (corrupt data, lost connection).
    #[error("camera {camera:?}: {source_name}: frame {frame}: {reason}")]
    Decode {
        /// Camera name.
        camera: String,
        /// File, URL or device.
        source_name: String,
        /// Frames delivered before the failure.
        frame: u64,
        /// FFmpeg's reason.
        reason: String,
    },
    /// A file ended before the frames its container declares (or a read
    /// error broke it off): truncated or corrupt.
    #[error(
        "camera {camera:?}: {source_name}: truncated or corrupt after {frames} frames ({why})"
    )]
    Truncated {
        /// Camera name.
        camera: String,
        /// The file.
        source_name: String,
        /// Frames delivered.
        frames: u64,
        /// What gave it away.
        why: String,
    },

    // Outputs.
    /// Poses could not be written.
    #[error("writing poses to {destination}: {source}")]
    Sink {
        /// A file path, or "stdout".
        destination: String,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// A rotation limit that does not parse.
    #[error(
        "{given:?} is neither a size (100MB, 1GiB, 500KiB) nor a duration (30s, 10min, 1h, 1d)"
    )]
    RotateLimit {
        /// The text given.
        given: String,
    },
    /// A file (a picture, a video) could not be written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// FFmpeg has no encoder of this name (FFmpeg built without libx264).
    #[error("FFmpeg has no {name} encoder")]
    NoEncoder {
        /// The encoder looked for.
        name: String,
    },
    /// Unusable video settings (odd sizes, a frame rate of zero).
    #[error("{}: {reason}", .path.display())]
    VideoSettings {
        /// The video file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A frame of another size than the video writer's.
    #[error("{}: frame is {}x{}, the video is {}x{}", .path.display(), .got.0, .got.1, .expected.0, .expected.1)]
    VideoFrameSize {
        /// The video file.
        path: PathBuf,
        /// The writer's width and height.
        expected: (u32, u32),
        /// The frame's width and height.
        got: (u32, u32),
    },
    /// An FFmpeg call writing a video failed.
    #[error("{}: {what}: {reason}", .path.display())]
    Encode {
        /// The video file.
        path: PathBuf,
        /// The step that failed, e.g. "encoding frame 12".
        what: String,
        /// FFmpeg's reason.
        reason: String,
    },

    // The GPU device.
    /// No adapter on the requested backends.
    #[error(
        "no GPU adapter for backends {backends}: {reason}; without a GPU, install lavapipe \
         (Mesa's Vulkan driver on the CPU): apt-get install mesa-vulkan-drivers"
    )]
    NoAdapter {
        /// The backends asked for, e.g. "VULKAN".
        backends: String,
        /// wgpu's own explanation.
        reason: String,
    },
    /// The fleet wears printed tags and this build cannot read them.
    #[error(
        "robot {robot:?} wears a printed tag ({family}), and this nadir was built without \
         printed-tag detection (cargo feature `tags`)"
    )]
    NoTagsFeature {
        /// The first such robot.
        robot: String,
        /// Its family.
        family: &'static str,
    },
    /// This build has no GPU backend (the `gpu` feature is off).
    #[error(
        "{what} needs the GPU backend, and this nadir was built without it (cargo feature `gpu`)"
    )]
    NoGpuFeature {
        /// What asked for it.
        what: String,
    },
    /// The adapter refused to open a device.
    #[error("adapter {adapter}: cannot open a device: {reason}")]
    RequestDevice {
        /// Adapter name and backend.
        adapter: String,
        /// wgpu's explanation.
        reason: String,
    },
    /// The device was lost (driver reset, crash, out of memory).
    #[error("adapter {adapter}: device lost: {reason}")]
    DeviceLost {
        /// Adapter name and backend.
        adapter: String,
        /// The driver's message.
        reason: String,
    },
    /// wgpu reported an error it could not return from the call that made
    /// it (validation, out of memory, internal).
    #[error("adapter {adapter}: {message}")]
    Device {
        /// Adapter name and backend.
        adapter: String,
        /// wgpu's message.
        message: String,
    },
    /// Waiting for the device failed.
    #[error("adapter {adapter}: waiting for the device failed: {reason}")]
    Poll {
        /// Adapter name and backend.
        adapter: String,
        /// wgpu's explanation.
        reason: String,
    },
    /// Mapping a read-back buffer failed, or what it held was unusable.
    #[error("adapter {adapter}: reading {buffer} back failed: {reason}")]
    Readback {
        /// Adapter name and backend.
        adapter: String,
        /// The buffer's label.
        buffer: String,
        /// What went wrong.
        reason: String,
    },
    /// A buffer, a frame or a dispatch beyond what the kernels or the
    /// device allow.
    #[error("{what} needs {need}; at most {limit} is allowed")]
    TooLarge {
        /// The resource, e.g. "camera 2: frame side, pixels".
        what: String,
        /// Required amount.
        need: u64,
        /// The limit.
        limit: u64,
    },
    /// The colour table holds a class the GPU kernels cannot pack.
    #[error(
        "colour table entry {index} has class {class}; the GPU backend packs classes below 16"
    )]
    TableClass {
        /// Table index.
        index: usize,
        /// Its class.
        class: u8,
    },
    /// More frame sets submitted than collected.
    #[error("{limit} frame sets already in flight: collect one before submitting another")]
    TooManyInFlight {
        /// The most sets in flight.
        limit: usize,
    },
    /// A ticket this detector did not issue, or one already collected.
    #[error("ticket {serial} is not in flight on this detector")]
    UnknownTicket {
        /// The ticket's serial number.
        serial: u64,
    },

    // The mosaic.
    /// A mosaic's cameras and frames do not go together.
    #[error("mosaic: {reason}")]
    Mosaic {
        /// What is wrong, naming the camera.
        reason: String,
    },

    // Runs and nodes.
    /// A run set up so that it cannot work (no camera to run here, a view
    /// without frames).
    #[error("{0}")]
    Setup(String),

    /// The web view's server: the address it was to serve on, and why it
    /// cannot.
    #[error("web view on {addr}: {reason}")]
    Web {
        /// The address asked for (--web).
        addr: String,
        /// Why it failed.
        reason: String,
    },

    /// The network (zenoh): what failed, and why.
    #[error("zenoh: {what}: {reason}")]
    Network {
        /// What was being done (opening a session, declaring a key).
        what: String,
        /// Why it failed.
        reason: String,
    },
}
