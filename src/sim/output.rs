//! Writing a simulated recording in the layout of `tests/data/example/`:
//! `<cam>.mp4`, `<cam>.yaml`, `rig.json`, `truth.csv`.
//!
//! With calibration noise on, the written calibration is perturbed the way
//! a real measurement is (floor points ~1 px and ~3 mm, focal ~0.5 %, k1
//! ~0.01); the videos are always rendered with the true model.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use crate::pipeline::video::yuv::ColourStandard;
use crate::pipeline::video::{H264Settings, H264Writer, RgbImage, Yuv420Image};
use crate::sim::model::{stream, SimModel};
use crate::sim::noise::{stream_seed, Rng};
use crate::sim::render::CameraRenderer;
use crate::sim::truth::{truth_csv, truth_rows};
use crate::stitching::rig::{CameraEntry, FleetEntry, FloorPointEntry, RigFile};
use crate::stitching::{Intrinsics, PixelPoint};
use crate::Error;

/// Floor reference points: a grid from this fraction of the image to one
/// minus it (3 x 3 by default, `floor_point_grid` per camera).
const FLOOR_POINT_MARGIN: f64 = 0.12;
/// Standard deviations of the calibration noise.
const PIXEL_NOISE_PX: f64 = 1.0;
const WORLD_NOISE_M: f64 = 0.003;
const FOCAL_NOISE_REL: f64 = 0.005;
const K1_NOISE: f64 = 0.01;

/// How to write a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SimOptions {
    /// Perturb the written calibration (not the rendering) like a real measurement.
    pub calib_noise: bool,
}

/// What [`simulate`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    /// Frames of the reference camera (every camera's, when they share
    /// the scene's rate).
    pub frames_per_camera: u64,
    /// Per camera (scene order), frames rendered.
    pub camera_frames: Vec<u64>,
    /// Per camera: name and size of its video file, bytes.
    pub videos: Vec<(String, u64)>,
    /// Wall time of rendering and encoding.
    pub elapsed: Duration,
    /// Seconds of video per camera.
    pub duration_s: f64,
}

impl SimSummary {
    /// Frames rendered over all cameras.
    pub fn frames_total(&self) -> u64 {
        self.camera_frames.iter().sum()
    }

    /// Frames rendered (and encoded) per second of wall time.
    pub fn frames_per_second(&self) -> f64 {
        self.frames_total() as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// Mean bitrate of the videos, bits per second.
    pub fn mean_bitrate_bps(&self) -> f64 {
        let bytes: u64 = self.videos.iter().map(|(_, b)| b).sum();
        8.0 * bytes as f64 / self.videos.len().max(1) as f64 / self.duration_s.max(1e-9)
    }
}

/// The intrinsics written to `<cam>.yaml`: the true ones, or perturbed.
pub fn written_intrinsics(model: &SimModel, camera: usize, options: &SimOptions) -> Intrinsics {
    let mut intrinsics = model.cameras[camera].camera.intrinsics.clone();
    if options.calib_noise {
        let mut rng = Rng::new(stream_seed(model.seed, &[stream::CALIBRATION, camera as u64, 0]));
        let focal = 1.0 + FOCAL_NOISE_REL * rng.gaussian();
        // A calibration's fx and fy err together, with a little aspect error.
        intrinsics.fx = round_to(intrinsics.fx * focal, 2);
        intrinsics.fy =
            round_to(intrinsics.fy * focal * (1.0 + 0.1 * FOCAL_NOISE_REL * rng.gaussian()), 2);
        // k1 is the first radial coefficient of every lens model.
        let k1 = round_to(intrinsics.distortion.k1() + K1_NOISE * rng.gaussian(), 5);
        *intrinsics.distortion.k1_mut() = k1;
    }
    intrinsics
}

/// The rig file: per camera its files and a grid of floor points
/// (world rounded to the centimetre, pixel through the true model;
/// perturbed with calibration noise), the fleet, and the reference
/// camera's fps (the scene's, unless a camera runs faster).
pub fn rig_file(model: &SimModel, options: &SimOptions) -> RigFile {
    let cameras = model
        .cameras
        .iter()
        .enumerate()
        .map(|(index, cam)| {
            let mut rng =
                Rng::new(stream_seed(model.seed, &[stream::CALIBRATION, index as u64, 1]));
            let intrinsics = &cam.camera.intrinsics;
            let [columns, rows] = cam.floor_point_grid;
            let fractions = |n: u32| {
                (0..n).map(move |k| {
                    FLOOR_POINT_MARGIN
                        + (1.0 - 2.0 * FLOOR_POINT_MARGIN) * k as f64 / (n - 1) as f64
                })
            };
            let mut floor_points = Vec::with_capacity((columns * rows) as usize);
            for fu in fractions(columns) {
                for fv in fractions(rows) {
                    let aim = PixelPoint::new(
                        fu * intrinsics.width as f64,
                        fv * intrinsics.height as f64,
                    );
                    let Some(floor) = cam.camera.pixel_to_plane(aim, 0.0) else { continue };
                    let world = [round_to(floor.0.x, 2), round_to(floor.0.y, 2)];
                    let Some(pixel) = cam.pixel_if_visible(crate::stitching::WorldPoint::new(
                        world[0], world[1], 0.0,
                    )) else {
                        continue;
                    };
                    let mut entry = FloorPointEntry { world, pixel: [pixel.0.x, pixel.0.y] };
                    if options.calib_noise {
                        for w in &mut entry.world {
                            *w += WORLD_NOISE_M * rng.gaussian();
                        }
                        for p in &mut entry.pixel {
                            *p += PIXEL_NOISE_PX * rng.gaussian();
                        }
                    }
                    entry.world = entry.world.map(|w| round_to(w, 4));
                    entry.pixel = entry.pixel.map(|p| round_to(p, 3));
                    floor_points.push(entry);
                }
            }
            CameraEntry {
                name: cam.name.clone(),
                video: format!("{}.mp4", cam.name),
                camera_info: Some(PathBuf::from(format!("{}.yaml", cam.name))),
                floor_points,
                mount: None,
                time_offset_s: None,
                colour_matrix: None,
                colour_range: None,
            }
        })
        .collect();
    let fleet = model
        .robots
        .iter()
        .map(|robot| {
            let marker = &robot.spec.marker;
            let strip = marker.family == crate::stitching::rig::MarkerFamily::Strip;
            let entry = FleetEntry::new(&robot.spec.id, marker.family);
            if marker.is_printed() {
                return FleetEntry {
                    tag_family: marker.tag_family.clone(),
                    tag_id: marker.tag_id,
                    dictionary: marker.dictionary.clone(),
                    text: marker.text.clone(),
                    size: Some(marker.size_m()),
                    h: Some(marker.height_m()),
                    ..entry
                };
            }
            FleetEntry {
                code: Some(marker.code.clone()),
                s: strip.then(|| marker.side_m()),
                p: strip.then(|| marker.pitch_m()),
                h: Some(marker.height_m()),
                r: (!strip).then(|| marker.radius_m()),
                ..entry
            }
        })
        .collect();
    let fps = model.scene.camera_fps(model.scene.reference_camera());
    RigFile { cameras, fleet, beacons: Vec::new(), fps: Some(fps as f64), site: None }
}

fn round_to(x: f64, decimals: i32) -> f64 {
    let scale = 10f64.powi(decimals);
    (x * scale).round() / scale
}

fn write(path: PathBuf, text: &str) -> Result<(), Error> {
    std::fs::write(&path, text).map_err(|io_error| Error::Io { path, io_error })
}

/// Writes `<cam>.yaml`, `rig.json` and `truth.csv` into `out_dir` (created if needed).
pub fn write_metadata(model: &SimModel, options: &SimOptions, out_dir: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(out_dir)
        .map_err(|io_error| Error::Io { path: out_dir.to_path_buf(), io_error })?;
    for (index, cam) in model.cameras.iter().enumerate() {
        let text = written_intrinsics(model, index, options).to_camera_info_string(&cam.name);
        write(out_dir.join(format!("{}.yaml", cam.name)), &text)?;
    }
    let rig = rig_file(model, options);
    let rig_path = out_dir.join("rig.json");
    // One-space indent, as the example rig.
    let mut json = Vec::new();
    let formatter = serde_json::ser::PrettyFormatter::with_indent(b" ");
    let mut serializer = serde_json::Serializer::with_formatter(&mut json, formatter);
    serde::Serialize::serialize(&rig, &mut serializer)
        .map_err(|json_error| Error::Json { path: rig_path.clone(), json_error })?;
    json.push(b'\n');
    std::fs::write(&rig_path, json).map_err(|io_error| Error::Io { path: rig_path, io_error })?;
    write(out_dir.join("truth.csv"), &truth_csv(&truth_rows(model)))
}

/// Renders and encodes every camera's video into `out_dir/<cam>.mp4`,
/// cameras in parallel on the available cores. `progress` is called with
/// the number of frames just finished (from worker threads).
pub fn write_videos(
    model: &SimModel,
    out_dir: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(), Error> {
    let cameras = model.cameras.len();
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get()).min(cameras).max(1);
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let results: Vec<Result<(), Error>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| loop {
                    let camera = next.fetch_add(1, Ordering::SeqCst);
                    if camera >= cameras || failed.load(Ordering::SeqCst) {
                        return Ok(());
                    }
                    if let Err(err) = write_video(model, camera, out_dir, progress, &failed) {
                        failed.store(true, Ordering::SeqCst);
                        return Err(err);
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
            .collect()
    });
    results.into_iter().collect()
}

/// The encoder settings of `camera`'s video: the scene's `[video]`, the
/// camera's rate, one thread, and PTS that say its capture times on the
/// rig's shared clock.
pub fn h264_settings(model: &SimModel, camera: usize) -> H264Settings {
    let video = &model.scene.video;
    let pts = model.scene.pts_plan(camera);
    H264Settings {
        fps: model.scene.camera_fps(camera),
        crf: video.crf,
        preset: video.preset.clone(),
        threads: 1,
        gop: video.gop,
        colour: ColourStandard { matrix: video.colour_matrix, range: video.colour_range },
        timescale: pts.timescale,
        first_pts: pts.first_pts,
    }
}

fn write_video(
    model: &SimModel,
    camera: usize,
    out_dir: &Path,
    progress: &(dyn Fn(u64) + Sync),
    failed: &AtomicBool,
) -> Result<(), Error> {
    let name = &model.cameras[camera].name;
    let settings = h264_settings(model, camera);
    let mut renderer = CameraRenderer::new(model, camera);
    let (width, height) = renderer.size();
    let video_err = |video_error| Error::Video { camera: name.clone(), video_error };
    let mut writer =
        H264Writer::create(&out_dir.join(format!("{name}.mp4")), width, height, &settings)
            .map_err(video_err)?;
    let mut rgb = RgbImage::new(width, height);
    let mut yuv = Yuv420Image::new(width, height);
    for frame in 0..model.scene.camera_frame_count(camera) {
        if failed.load(Ordering::Relaxed) {
            break;
        }
        renderer.render_frame(frame, &mut rgb);
        // Sizes are even (validated) and fixed per camera.
        yuv.set_from_rgb(&rgb, settings.colour);
        writer.write(&yuv).map_err(video_err)?;
        progress(1);
    }
    writer.finish().map_err(video_err)?;
    Ok(())
}

/// Writes the whole recording: metadata first (cheap, and usable even if
/// rendering is interrupted), then the videos.
pub fn simulate(
    model: &SimModel,
    options: &SimOptions,
    out_dir: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SimSummary, Error> {
    write_metadata(model, options, out_dir)?;
    let start = Instant::now();
    write_videos(model, out_dir, progress)?;
    let elapsed = start.elapsed();
    let videos = model
        .cameras
        .iter()
        .map(|cam| {
            let path = out_dir.join(format!("{}.mp4", cam.name));
            let bytes = std::fs::metadata(&path)
                .map(|m| m.len())
                .map_err(|io_error| Error::Io { path, io_error })?;
            Ok((cam.name.clone(), bytes))
        })
        .collect::<Result<_, Error>>()?;
    let scene = &model.scene;
    let reference = scene.reference_camera();
    Ok(SimSummary {
        frames_per_camera: scene.camera_frame_count(reference),
        camera_frames: (0..scene.cameras.len()).map(|c| scene.camera_frame_count(c)).collect(),
        videos,
        elapsed,
        duration_s: scene.camera_frame_count(reference) as f64 / scene.camera_fps(reference) as f64,
    })
}
