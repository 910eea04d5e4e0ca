//! What the root package's benches share.

use std::path::{Path, PathBuf};

use nadir::sim::{simulate, Scene, SimModel, SimOptions};

/// The first `seconds` of the built-in default scene (calibration noise
/// on), rendered into a fresh temporary folder named after `bench`.
pub fn render_default_scene(bench: &str, seconds: f64) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nadir-bench-{bench}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp folder");
    let mut scene = Scene::default_scene();
    scene.duration_s = seconds;
    let model = SimModel::new(&scene, 1, Path::new("<default>")).expect("default scene");
    simulate(&model, &SimOptions { calib_noise: true }, &dir, &|_| {}).expect("rendering");
    dir
}
