//! The scene simulator behind `nadir sim`: renders a scene description
//! (TOML, [`Scene`]) into camera videos, camera_info files, a rig file and
//! the ground truth, in the layout of `tests/data/example/`.
//!
//! - [`scene`]: the scene file, its defaults and validation; the built-in
//!   default scene is [`DEFAULT_SCENE_TOML`].
//! - [`SimModel`]: the scene turned into true camera models, robot looks
//!   and trajectories for one seed.
//! - [`CameraRenderer`]: one camera's frames, traced through the true
//!   model (distortion, marker height, parallax of robot sides, motion
//!   blur, anti-aliasing, gain, vignetting, flicker, noise).
//! - [`truth`]: `truth.csv`; [`simulate`] writes everything.
//!
//! Contract: for a scene and seed every output byte of the truth, the rig
//! and the rendered frames is fixed, whatever the number of cores.
//!
//! ```
//! use nadir::sim::{Scene, SimModel, truth};
//! let scene = Scene::default_scene();
//! let model = SimModel::new(&scene, 1, std::path::Path::new("<default>")).unwrap();
//! let rows = truth::truth_rows(&model);
//! assert_eq!(rows.len() as u64, scene.frame_count() * 12);
//! ```

use std::path::PathBuf;

mod default_scene;
mod floor;
pub mod model;
pub mod motion;
mod noise;
mod output;
pub mod render;
pub mod robot;
pub mod scene;
pub mod truth;

pub use default_scene::DEFAULT_SCENE_TOML;
pub use model::{SimCamera, SimModel, SimRobot};
pub use output::{
    rig_file, simulate, write_metadata, write_videos, written_intrinsics, SimOptions, SimSummary,
};
pub use render::CameraRenderer;
pub use scene::Scene;

/// Errors of the simulator; each names the file, field or camera at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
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
        video_error: crate::pipeline::video::VideoError,
    },
}
