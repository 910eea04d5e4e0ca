//! `nadir sim`: render a scene description into camera videos, camera_info
//! files, a rig file and the ground truth.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context as _};
use indicatif::{ProgressBar, ProgressStyle};
use nadir::sim::scene::default_scene_origin;
use nadir::sim::{simulate, Scene, SimModel, SimOptions, DEFAULT_SCENE_TOML};
use nadir::stitching::rig::{ColourMatrix, ColourRange};

/// Render a scene into videos, camera files, a rig and its ground truth.
///
///   nadir sim SCENE OUTDIR           render a scene file (TOML)
///   nadir sim --default OUTDIR       render the built-in default scene
///   nadir sim --write-default FILE   write the default scene's TOML to edit ('-': stdout)
///
/// OUTDIR gets the layout of tests/data/example/: <cam>.mp4 (H.264
/// yuv420p, BT.601 limited range unless the scene's [video] or
/// --colour-matrix/--colour-range say otherwise, frame k at t = k / fps,
/// or at the camera's own time_offset_s + k / fps), <cam>.yaml (ROS
/// camera_info), rig.json (cameras with 3x3 floor points, fleet, fps) and
/// truth.csv (frame,t,id,code,x,y,heading,visible_cams).
///
/// The same seed gives the same truth and the same frames. --calib-noise
/// perturbs only what is written (floor points ~1 px and ~3 mm, focal
/// ~0.5 %, k1 ~0.01), as a real calibration would be; the videos are always
/// rendered with the true camera models.
#[derive(Debug, clap::Args)]
#[command(
    verbatim_doc_comment,
    override_usage = "nadir sim [OPTIONS] SCENE OUTDIR\n       nadir sim [OPTIONS] --default OUTDIR\n       nadir sim --write-default FILE"
)]
pub struct Args {
    /// SCENE and OUTDIR; OUTDIR alone with --default.
    #[arg(value_name = "PATHS", num_args = 0..=2)]
    pub paths: Vec<PathBuf>,
    /// Render the built-in default scene (4 cameras, 12 robots, 20 s).
    #[arg(long, conflicts_with = "write_default")]
    pub default: bool,
    /// Write the default scene's TOML to FILE ('-' for stdout) and exit.
    #[arg(long, value_name = "FILE")]
    pub write_default: Option<PathBuf>,
    /// Seed of every random choice (noise, camera gains, floor texture).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Perturb the written calibration like a real measurement.
    #[arg(long)]
    pub calib_noise: bool,
    /// Override the scene's duration, seconds.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Override the scene's frame rate, frames per second (a camera with
    /// its own `fps` keeps it).
    #[arg(long)]
    pub fps: Option<u32>,
    /// Override the videos' colour matrix (as HD IP cameras send BT.709).
    #[arg(long, value_name = "MATRIX", value_parser = ["bt601", "bt709"])]
    pub colour_matrix: Option<String>,
    /// Override the videos' YUV range (full: yuvj420p, as MJPEG webcams).
    #[arg(long, value_name = "RANGE", value_parser = ["limited", "full"])]
    pub colour_range: Option<String>,
}

/// Runs `nadir sim`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(file) = &args.write_default {
        if !args.paths.is_empty() {
            bail!("--write-default takes no SCENE or OUTDIR");
        }
        if file.as_os_str() == "-" {
            print!("{DEFAULT_SCENE_TOML}");
        } else {
            std::fs::write(file, DEFAULT_SCENE_TOML)
                .with_context(|| format!("{}", file.display()))?;
            eprintln!("nadir sim: wrote the default scene to {}", file.display());
        }
        return Ok(ExitCode::SUCCESS);
    }
    let (mut scene, origin, out_dir) = match (args.default, args.paths.as_slice()) {
        (true, [out_dir]) => (Scene::default_scene(), default_scene_origin(), out_dir.clone()),
        (false, [scene, out_dir]) => (Scene::from_file(scene)?, scene.clone(), out_dir.clone()),
        (true, _) => bail!("--default takes exactly one path, OUTDIR"),
        (false, _) => bail!("need SCENE and OUTDIR (or --default OUTDIR, or --write-default FILE)"),
    };
    if let Some(duration_s) = args.duration {
        scene.duration_s = duration_s;
    }
    if let Some(fps) = args.fps {
        scene.fps = fps;
    }
    if let Some(matrix) = &args.colour_matrix {
        scene.video.colour_matrix =
            if matrix == "bt709" { ColourMatrix::Bt709 } else { ColourMatrix::Bt601 };
    }
    if let Some(range) = &args.colour_range {
        scene.video.colour_range =
            if range == "full" { ColourRange::Full } else { ColourRange::Limited };
    }
    // Overrides are checked like the file's own values.
    scene.validate(&origin)?;
    let model = SimModel::new(&scene, args.seed, &origin)?;
    let options = SimOptions { calib_noise: args.calib_noise };

    let frames: u64 = (0..scene.cameras.len()).map(|c| scene.camera_frame_count(c)).sum();
    let bar = ProgressBar::new(frames);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {per_sec}, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let summary = simulate(&model, &options, &out_dir, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    let one_rate = summary.camera_frames.iter().min() == summary.camera_frames.iter().max();
    let per_camera = if one_rate {
        summary.frames_per_camera.to_string()
    } else {
        // Cameras at their own rates: each one's count.
        summary.camera_frames.iter().map(u64::to_string).collect::<Vec<_>>().join("/")
    };
    println!(
        "nadir sim: {} frames ({} cameras x {}) in {:.1} s: {:.1} frames/s; video {:.2} Mbit/s per camera; wrote {}",
        summary.frames_total(),
        summary.videos.len(),
        per_camera,
        summary.elapsed.as_secs_f64(),
        summary.frames_per_second(),
        summary.mean_bitrate_bps() / 1e6,
        out_dir.display()
    );
    Ok(ExitCode::SUCCESS)
}
