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
//! - [`timing`]: each camera's clock (its frame rate and start) and the
//!   PTS that say it.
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

mod default_scene;
mod floor;
pub mod model;
pub mod motion;
mod noise;
mod output;
pub mod print;
pub mod render;
pub mod robot;
pub mod scene;
pub mod timing;
pub mod truth;

pub use default_scene::DEFAULT_SCENE_TOML;
pub use model::{SimCamera, SimModel, SimRobot};
pub use output::{
    h264_settings, rig_file, simulate, write_metadata, write_videos, written_intrinsics,
    SimOptions, SimSummary,
};
pub use render::CameraRenderer;
pub use scene::Scene;
