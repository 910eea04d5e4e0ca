//! The crate's one error type.

use std::path::PathBuf;

/// A `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// The errors of this crate (the simulator and the scorer); each names
/// the file, field, line or camera at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The scene file is not valid TOML for a scene (toml's message gives
    /// the line, column and key).
    #[error("{}: {message}", .path.display())]
    SceneParse {
        /// The scene file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A scene field has an unusable value.
    #[error("{}: {field}: {reason}", .path.display())]
    SceneField {
        /// The scene file.
        path: PathBuf,
        /// The field, e.g. `robots[3] (amr-04).marker`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A truth or pose file holds what cannot be scored.
    #[error("{}{}: {reason}", .path.display(), .line.map(|l| format!(": line {l}")).unwrap_or_default())]
    Unscorable {
        /// The file.
        path: PathBuf,
        /// Its line, from 1, if one is at fault.
        line: Option<usize>,
        /// What is wrong.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{}: {io_error}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        io_error: std::io::Error,
    },
    /// The rig file could not be serialised.
    #[error("{}: {json_error}", .path.display())]
    Json {
        /// The rig file.
        path: PathBuf,
        /// serde_json's reason.
        json_error: serde_json::Error,
    },
    /// Encoding a camera's video failed.
    #[error("camera {camera}: {video_error}")]
    Video {
        /// The camera.
        camera: String,
        /// The writer's error (names the file).
        video_error: crate::pipeline::Error,
    },
}
