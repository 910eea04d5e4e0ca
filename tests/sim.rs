//! `nadir sim`: the written layout, the encoded
//! video against the truth, determinism, and the default scene's rig.

use std::path::Path;

use ffmpeg_next as ffmpeg;
use nadir::pipeline::video::yuv::ycbcr_to_rgb;
use nadir::sim::scene::default_scene_origin;
use nadir::sim::{simulate, write_metadata, Scene, SimModel, SimOptions, DEFAULT_SCENE_TOML};
use nadir::stitching::{Intrinsics, Rig, WorldPoint};

use crate::util::{nadir, nadir_unchecked, temp_dir};

/// A small, fast scene: one distorted, tilted 320x240 camera close over
/// three robots with 12 cm tags.
const SMALL_SCENE: &str = r#"
duration_s = 0.8
fps = 10
[floor]
size_m = [3.0, 2.0]
tapes = [{ from_m = [0.1, 0.35], to_m = [2.9, 0.35] }]
[lighting]
gain_spread = 0.08
vignetting = 0.1
[render]
noise_sigma = 2.0
[video]
crf = 20.0
[[cameras]]
name = "cam0"
size_px = [320, 240]
focal_px = [220.0, 221.0]
principal_px = [161.3, 118.2]
distortion = [-0.06, 0.01, 0.0005, -0.0003, 0.0]
position_m = [1.5, 1.0, 1.8]
yaw_deg = 8.0
tilt_deg = [1.5, -1.0]
[[robots]]
id = "amr-01"
marker = { family = "strip", code = "RGB", s = 0.12 }
body = { shape = "cylinder", radius_m = 0.26 }
path = { kind = "still", at_m = [0.9, 1.2], heading_deg = 30.0 }
[[robots]]
id = "amr-02"
marker = { family = "strip", code = "CMY", s = 0.12 }
body = { shape = "box", length_m = 0.5, width_m = 0.3 }
path = { kind = "waypoints", points_m = [[1.4, 0.75], [2.3, 0.75]], mode = "pingpong", speed_mps = 1.5 }
"#;

fn small_model(seed: u64) -> SimModel {
    let scene = Scene::from_toml_str(SMALL_SCENE, Path::new("small.toml")).unwrap();
    SimModel::new(&scene, seed, Path::new("small.toml")).unwrap()
}

/// A decoded frame: stream time, and its planes without padding.
struct Decoded {
    t_s: f64,
    format: ffmpeg::format::Pixel,
    width: usize,
    height: usize,
    y: Vec<u8>,
    u: Vec<u8>,
    v: Vec<u8>,
}

impl Decoded {
    fn rgb(&self, u: usize, v: usize) -> [u8; 3] {
        let c = (v / 2) * (self.width / 2) + u / 2;
        ycbcr_to_rgb(self.y[v * self.width + u].into(), self.u[c].into(), self.v[c].into())
    }
}

fn decode(path: &Path) -> Vec<Decoded> {
    ffmpeg::init().unwrap();
    let mut input = ffmpeg::format::input(&path).unwrap();
    let stream = input.streams().best(ffmpeg::media::Type::Video).unwrap();
    let index = stream.index();
    let time_base = f64::from(stream.time_base());
    let context = ffmpeg::codec::context::Context::from_parameters(stream.parameters()).unwrap();
    let mut decoder = context.decoder().video().unwrap();
    let mut frames = Vec::new();
    let mut frame = ffmpeg::frame::Video::empty();
    let mut drain = |decoder: &mut ffmpeg::decoder::Video, frames: &mut Vec<Decoded>| {
        while decoder.receive_frame(&mut frame).is_ok() {
            let (w, h) = (frame.width() as usize, frame.height() as usize);
            let plane = |i: usize, pw: usize, ph: usize| {
                let stride = frame.stride(i);
                (0..ph)
                    .flat_map(|r| frame.data(i)[r * stride..r * stride + pw].to_vec())
                    .collect::<Vec<u8>>()
            };
            frames.push(Decoded {
                t_s: frame.pts().unwrap() as f64 * time_base,
                format: frame.format(),
                width: w,
                height: h,
                y: plane(0, w, h),
                u: plane(1, w / 2, h / 2),
                v: plane(2, w / 2, h / 2),
            });
        }
    };
    for (stream, packet) in input.packets() {
        if stream.index() == index {
            decoder.send_packet(&packet).unwrap();
            drain(&mut decoder, &mut frames);
        }
    }
    decoder.send_eof().unwrap();
    drain(&mut decoder, &mut frames);
    frames
}

fn hue_saturation(rgb: [u8; 3]) -> (f64, f64) {
    let [r, g, b] = rgb.map(|c| c as f64);
    let (max, min) = (r.max(g).max(b), r.min(g).min(b));
    let chroma = max - min;
    if chroma == 0.0 {
        return (0.0, 0.0);
    }
    let hue = if max == r {
        60.0 * ((g - b) / chroma).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / chroma + 2.0)
    } else {
        60.0 * ((r - g) / chroma + 4.0)
    };
    (hue, chroma / max)
}

fn hue_distance(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

#[test]
fn encoded_frames_keep_the_tag_colours_where_the_truth_puts_them() {
    let dir = temp_dir("sim-encoded");
    let model = small_model(2);
    let summary = simulate(&model, &SimOptions::default(), &dir, &|_| {}).unwrap();
    assert_eq!(summary.frames_total(), 8);
    for file in ["cam0.mp4", "cam0.yaml", "rig.json", "truth.csv"] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    let frames = decode(&dir.join("cam0.mp4"));
    assert_eq!(frames.len(), 8);
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let camera = &model.cameras[0];
    let mut checked = 0;
    let (mut worst_hue, mut lowest_saturation) = (0.0f64, 1.0f64);
    for (k, frame) in frames.iter().enumerate() {
        assert_eq!(frame.format, ffmpeg::format::Pixel::YUV420P);
        assert_eq!((frame.width, frame.height), (320, 240));
        assert!((frame.t_s - k as f64 / 10.0).abs() < 1e-9, "frame {k} at {}", frame.t_s);
        for robot in &model.robots {
            // The truth row of this robot and frame: x, y and heading.
            let row = truth
                .lines()
                .find(|line| {
                    line.starts_with(&format!("{k},"))
                        && line.contains(&format!(",{},", robot.spec.id))
                })
                .unwrap();
            let fields: Vec<&str> = row.split(',').collect();
            assert_eq!(fields[7], "cam0", "{row}");
            let (x, y, heading): (f64, f64, f64) = (
                fields[4].parse().unwrap(),
                fields[5].parse().unwrap(),
                fields[6].parse().unwrap(),
            );
            let marker = &robot.spec.marker;
            let colours = marker.colours().unwrap();
            let n = colours.len() as f64;
            for (i, colour) in colours.iter().enumerate() {
                let along = ((n - 1.0) / 2.0 - i as f64) * marker.pitch_m();
                let centre = WorldPoint::new(
                    x + along * heading.cos(),
                    y + along * heading.sin(),
                    marker.height_m(),
                );
                let pixel = camera.camera.world_to_pixel(centre).unwrap();
                let rgb = frame.rgb(pixel.0.x.round() as usize, pixel.0.y.round() as usize);
                let (hue, saturation) = hue_saturation(rgb);
                worst_hue = worst_hue.max(hue_distance(hue, colour.hue_deg()));
                lowest_saturation = lowest_saturation.min(saturation);
                // Measured after crf 20 and 4:2:0: worst 3.1 degrees, s >= 0.79.
                assert!(
                    hue_distance(hue, colour.hue_deg()) <= 15.0 && saturation >= 0.6,
                    "frame {k} {} {colour:?}: {rgb:?} hue {hue:.0} s {saturation:.2}",
                    robot.spec.id
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 8 * 6);
    eprintln!("worst hue error {worst_hue:.1} deg, lowest saturation {lowest_saturation:.2}");
    // A flat stretch of floor keeps its luma through the encoder: compare
    // with the renderer's own frame at a floor pixel away from everything.
    let mut renderer = nadir::sim::CameraRenderer::new(&model, 0);
    let mut image = nadir::pipeline::video::RgbImage::new(1, 1);
    renderer.render_frame(0, &mut image);
    let pixel = camera.pixel_if_visible(WorldPoint::new(0.4, 1.7, 0.0)).unwrap();
    let (u0, v0) = (pixel.0.x as usize, pixel.0.y as usize);
    let mut rendered = 0.0;
    let mut decoded = 0.0;
    for v in v0 - 4..v0 + 4 {
        for u in u0 - 4..u0 + 4 {
            let [r, g, b] = image.get(u as u32, v as u32).unwrap().map(f64::from);
            rendered += 16.0 + (65.481 * r + 128.553 * g + 24.966 * b) / 255.0;
            decoded += frames[0].y[v * 320 + u] as f64;
        }
    }
    assert!(
        (rendered - decoded).abs() / 64.0 < 3.0,
        "mean luma {} vs {}",
        rendered / 64.0,
        decoded / 64.0
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn same_seed_same_truth_and_frames_other_seed_other_noise() {
    let run = |seed: u64, name: &str| {
        let dir = temp_dir(&format!("sim-{name}"));
        simulate(&small_model(seed), &SimOptions::default(), &dir, &|_| {}).unwrap();
        let truth = std::fs::read(dir.join("truth.csv")).unwrap();
        let rig = std::fs::read(dir.join("rig.json")).unwrap();
        let first = decode(&dir.join("cam0.mp4")).swap_remove(0).y;
        std::fs::remove_dir_all(&dir).unwrap();
        (truth, rig, first)
    };
    let (a, b, c) = (run(7, "seed7a"), run(7, "seed7b"), run(8, "seed8"));
    assert_eq!(a.0, b.0, "truth.csv differs for the same seed");
    assert_eq!(a.1, b.1, "rig.json differs for the same seed");
    assert_eq!(a.2, b.2, "first frame differs for the same seed");
    // The truth is geometry only; the noise follows the seed.
    assert_eq!(a.0, c.0);
    let differing = a.2.iter().zip(&c.2).filter(|(x, y)| x != y).count();
    assert!(differing > a.2.len() / 4, "only {differing} luma values differ between seeds");
}

#[test]
fn default_scene_rig_validates_and_calibration_noise_is_realistic() {
    let scene = Scene::default_scene();
    let model = SimModel::new(&scene, 1, &default_scene_origin()).unwrap();
    let clean_dir = temp_dir("sim-rig-clean");
    write_metadata(&model, &SimOptions::default(), &clean_dir).unwrap();
    let rig = Rig::load(&clean_dir.join("rig.json")).unwrap();
    assert_eq!(rig.cameras.len(), 4);
    assert_eq!(rig.fleet.len(), 12);
    for (cam, sim_cam) in rig.cameras.iter().zip(&model.cameras) {
        assert_eq!(cam.intrinsics.as_ref().unwrap(), &sim_cam.camera.intrinsics, "{}", cam.name);
    }
    let noisy_dir = temp_dir("sim-rig-noisy");
    write_metadata(&model, &SimOptions { calib_noise: true }, &noisy_dir).unwrap();
    Rig::load(&noisy_dir.join("rig.json")).unwrap();
    let clean = nadir::stitching::RigFile::load(&clean_dir.join("rig.json")).unwrap();
    let noisy = nadir::stitching::RigFile::load(&noisy_dir.join("rig.json")).unwrap();
    let (mut pixel_sq, mut world_sq, mut n) = (0.0, 0.0, 0.0);
    for (a, b) in clean.cameras.iter().zip(&noisy.cameras) {
        assert_eq!(a.floor_points.len(), 9);
        for (p, q) in a.floor_points.iter().zip(&b.floor_points) {
            pixel_sq += (p.pixel[0] - q.pixel[0]).powi(2) + (p.pixel[1] - q.pixel[1]).powi(2);
            world_sq += (p.world[0] - q.world[0]).powi(2) + (p.world[1] - q.world[1]).powi(2);
            n += 2.0;
        }
    }
    let (pixel_rms, world_rms) = ((pixel_sq / n).sqrt(), (world_sq / n).sqrt());
    assert!((0.6..1.5).contains(&pixel_rms), "pixel noise RMS {pixel_rms}");
    assert!((0.0018..0.0045).contains(&world_rms), "world noise RMS {world_rms}");
    for cam in &scene.cameras {
        let path = noisy_dir.join(format!("{}.yaml", cam.name));
        let written = Intrinsics::from_camera_info_file(&path).unwrap();
        let focal = written.fx / cam.focal_px[0] - 1.0;
        let dk1 = written.distortion.k1() - cam.distortion[0];
        assert!(focal.abs() < 0.02 && focal != 0.0, "{}: focal {focal}", cam.name);
        assert!(dk1.abs() < 0.04 && dk1 != 0.0, "{}: k1 {dk1}", cam.name);
    }
    // The uncovered strip leaves rows without any camera in truth.csv.
    let truth = std::fs::read_to_string(clean_dir.join("truth.csv")).unwrap();
    assert_eq!(truth.lines().count(), 1 + 600 * 12);
    assert!(
        truth.lines().any(|l| l.contains(",amr-02,") && l.ends_with(',')),
        "amr-02 never unseen"
    );
    assert!(truth.lines().any(|l| l.contains(';')), "no robot seen by two cameras");
    std::fs::remove_dir_all(&clean_dir).unwrap();
    std::fs::remove_dir_all(&noisy_dir).unwrap();
}

#[test]
fn cli_writes_the_default_scene_and_names_bad_fields() {
    let dir = temp_dir("sim-cli");
    let file = dir.join("scene.toml");
    let file_arg = file.to_str().unwrap();
    nadir(&["sim", "--write-default", file_arg]);
    assert_eq!(std::fs::read_to_string(&file).unwrap(), DEFAULT_SCENE_TOML);
    let bad =
        DEFAULT_SCENE_TOML.replace("noise_sigma = 2.0", "noise_sigma = 2.0\nnoise_sigme = 1.0");
    std::fs::write(&file, bad).unwrap();
    let out = dir.join("out");
    let output = nadir_unchecked(&["sim", file_arg, out.to_str().unwrap()]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("scene.toml") && stderr.contains("noise_sigme"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Two to three 320x240 cameras side by side over robots crossing at
/// 1.5 m/s; `clocks` adds each camera's own `fps` / `time_offset_s` lines.
fn clocked_scene(fps: u32, duration_s: f64, clocks: &[&str]) -> Scene {
    let mut text = format!(
        "duration_s = {duration_s}\nfps = {fps}\n[floor]\nsize_m = [4.0, 2.0]\n[render]\nnoise_sigma = 0.0\nexposure_s = 0.004\n"
    );
    for (i, extra) in clocks.iter().enumerate() {
        text.push_str(&format!(
            "[[cameras]]\nname = \"cam{i}\"\nsize_px = [320, 240]\nfocal_px = [200.0, 200.0]\nprincipal_px = [160.0, 120.0]\nposition_m = [{}, 1.0, 3.0]\ngain = 1.0\nwhite_balance = [1.0, 1.0, 1.0]\n{extra}\n",
            1.0 + 2.0 * i as f64
        ));
    }
    text.push_str(
        "[[robots]]\nid = \"amr-01\"\nmarker = { family = \"strip\", code = \"RGB\" }\npath = { kind = \"waypoints\", points_m = [[0.5, 1.0], [3.5, 1.0]], mode = \"pingpong\", speed_mps = 1.5 }\n",
    );
    Scene::from_toml_str(&text, Path::new("clocked.toml")).unwrap()
}

/// Every frame's `t_s` of each camera's video through the runner's reader,
/// on the files' earliest origin as the runner puts them.
fn decoded_times(dir: &Path, cameras: usize) -> (Vec<f64>, Vec<Vec<f64>>) {
    use nadir::pipeline::ingest::{SourceOptions, VideoSource};
    let mut sources: Vec<VideoSource> = (0..cameras)
        .map(|c| {
            let path = dir.join(format!("cam{c}.mp4"));
            VideoSource::open(&format!("cam{c}"), path.to_str().unwrap(), &SourceOptions::default())
                .unwrap()
        })
        .collect();
    let origins: Vec<f64> = sources.iter().map(|s| s.origin_s().unwrap()).collect();
    let earliest = origins.iter().copied().fold(f64::MAX, f64::min);
    let times = sources
        .iter_mut()
        .map(|source| {
            source.set_origin_s(earliest);
            std::iter::from_fn(|| source.next_frame().unwrap().map(|frame| frame.t_s)).collect()
        })
        .collect();
    (origins, times)
}

#[test]
fn an_offset_camera_pts_decode_to_its_capture_times() {
    let dir = temp_dir("sim-offset");
    // Half a 30 fps frame late, and one camera 10 ms early (before t = 0).
    let scene = clocked_scene(30, 0.5, &["", "time_offset_s = 0.0166667", "time_offset_s = -0.01"]);
    let model = SimModel::new(&scene, 3, Path::new("clocked.toml")).unwrap();
    simulate(&model, &SimOptions::default(), &dir, &|_| {}).unwrap();
    let (origins, times) = decoded_times(&dir, 3);
    // No negative PTS: the early camera starts the files' clock at 0.
    assert!(origins[2].abs() < 1e-9, "{origins:?}");
    assert!((origins[0] - 0.01).abs() < 1e-5 && (origins[1] - 0.0266667).abs() < 1e-5);
    for (camera, times) in times.iter().enumerate() {
        assert_eq!(times.len(), 15, "cam{camera}");
        for (k, t) in times.iter().enumerate() {
            // On the earliest file's origin: capture time less the earliest start.
            let want = scene.capture_time_s(camera, k as u64) + 0.01;
            // Well within the 1 ms asked for: the start is rounded to 11 us ticks.
            assert!((t - want).abs() < 2e-5, "cam{camera} frame {k}: t {t}, want {want}");
        }
    }
    // The late camera shows up half a frame after the first, frame by frame.
    for (k, (late, first)) in times[1].iter().zip(&times[0]).enumerate() {
        let late = late - first;
        assert!((late - 1.0 / 60.0).abs() < 2e-5, "frame {k}: {late}");
    }
    // The truth follows cam0 (ties go to the first camera): t = k / 30.
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    assert_eq!(truth.lines().count(), 1 + 15);
    assert!(truth.lines().nth(2).unwrap().starts_with("1,0.033333,amr-01,"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_25_fps_camera_writes_25_frames_a_second_and_the_truth_follows_the_30_fps_one() {
    let dir = temp_dir("sim-rates");
    let scene = clocked_scene(30, 1.0, &["fps = 25", ""]);
    let model = SimModel::new(&scene, 3, Path::new("clocked.toml")).unwrap();
    let summary = simulate(&model, &SimOptions::default(), &dir, &|_| {}).unwrap();
    assert_eq!(summary.camera_frames, vec![25, 30]);
    assert_eq!(summary.frames_total(), 55);
    let (_, times) = decoded_times(&dir, 2);
    assert_eq!(times[0].len(), 25);
    for (k, t) in times[0].iter().enumerate() {
        assert!((t - k as f64 / 25.0).abs() < 1e-6, "frame {k} at {t}");
    }
    assert_eq!(times[1].len(), 30);
    let rig = nadir::stitching::RigFile::load(&dir.join("rig.json")).unwrap();
    assert_eq!(rig.fps, Some(30.0), "the rig names the fastest camera's rate");
    // One row per 30 fps frame; the 25 fps camera counts where its nearest
    // frame is within half a 30 fps period: 25 of the 30 rows.
    let truth = nadir::score::read_truth(&dir.join("truth.csv")).unwrap();
    assert_eq!(truth.len(), 30);
    for (k, row) in truth.iter().enumerate() {
        assert_eq!(row.frame, k as u64);
        assert!((row.t_s - k as f64 / 30.0).abs() < 1e-6);
    }
    let near_a_25_fps_frame = |t: f64| ((t * 25.0).round() / 25.0 - t).abs() <= 0.5 / 30.0;
    assert_eq!(truth.iter().filter(|r| near_a_25_fps_frame(r.t_s)).count(), 25);
    for row in &truth {
        if row.visible_cams.iter().any(|c| c == "cam0") {
            assert!(near_a_25_fps_frame(row.t_s), "{row:?}");
        }
    }
    assert!(truth.iter().any(|r| r.visible_cams.iter().any(|c| c == "cam0")));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn each_camera_renders_the_scene_at_its_own_capture_times() {
    // Two cameras in the same place with the same response: camera 1 at
    // 15 fps half a 30 fps frame late captures the instants of camera 0's
    // odd frames, so their images are the same pixel for pixel.
    let mut scene = clocked_scene(30, 0.5, &["", "fps = 15"]);
    scene.cameras[1].position_m = scene.cameras[0].position_m;
    scene.cameras[1].time_offset_s = 1.0 / 30.0;
    let model = SimModel::new(&scene, 5, Path::new("clocked.toml")).unwrap();
    let mut a = nadir::sim::CameraRenderer::new(&model, 0);
    let mut b = nadir::sim::CameraRenderer::new(&model, 1);
    let (mut image_a, mut image_b) =
        (nadir::pipeline::video::RgbImage::new(1, 1), nadir::pipeline::video::RgbImage::new(1, 1));
    for k in 0..scene.camera_frame_count(1) {
        b.render_frame(k, &mut image_b);
        a.render_frame(2 * k + 1, &mut image_a);
        assert!(image_a.data == image_b.data, "frame {k} differs");
        a.render_frame(2 * k, &mut image_a);
        assert!(image_a.data != image_b.data, "frame {k}: the robot did not move");
    }
}

#[test]
fn the_issue_12_scenes_park_and_keep_time_as_their_comments_say() {
    use nadir::sim::timing::PtsPlan;
    use nadir::sim::truth::truth_rows;
    let load = |name: &str| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes").join(name);
        let scene = Scene::from_file(&path).unwrap();
        SimModel::new(&scene, 7, &path).unwrap()
    };
    // amr-01 parks from `start` to `end` s, its marker whole in no image.
    for (name, start, end, turn_dps) in
        [("park_edge.toml", 1.0, 6.0, 54.0), ("park_gap.toml", 1.5, 6.5, 0.0)]
    {
        let model = load(name);
        let rows = truth_rows(&model);
        let parked: Vec<_> =
            rows.iter().filter(|r| r.id == "amr-01" && r.t_s >= start && r.t_s <= end).collect();
        // 5 s at 15 fps (park_edge's ends fall on frames, park_gap's not).
        assert!((75..=76).contains(&parked.len()), "{name}: {} rows", parked.len());
        let (first, last) = (parked[0], parked[parked.len() - 1]);
        for row in &parked {
            let moved = (row.x_m - first.x_m).hypot(row.y_m - first.y_m);
            assert!(moved < 1e-3, "{name}: moved {moved} m at {}", row.t_s);
            assert!(row.visible_cams.is_empty(), "{name}: {row:?}");
        }
        let turned = (last.heading_rad.unwrap() - first.heading_rad.unwrap()).to_degrees();
        assert!(
            (turned.rem_euclid(360.0) - (turn_dps * (end - start)).rem_euclid(360.0)).abs() < 0.01,
            "{name}: turned {turned} degrees"
        );
        if name == "park_edge.toml" {
            // Half outside the left image: part of its tag corners in, part out.
            let robot = &model.robots[0];
            for row in &parked {
                let pose = robot.trajectory.pose_at(row.t_s);
                let outline = robot.marker_outline(&pose);
                let inside =
                    outline.iter().filter(|&&p| model.cameras[0].pixel_if_visible(p).is_some());
                let share = inside.count() as f64 / outline.len() as f64;
                assert!((0.25..=0.75).contains(&share), "{} s: {share} inside", row.t_s);
            }
        }
    }
    // Half a 15 fps frame late: 3000 ticks of 90 kHz, 1/30 s exactly.
    let offset = load("offset.toml");
    assert_eq!(offset.scene.pts_plan(1), PtsPlan { timescale: 90_000, first_pts: 3000 });
    let rates = load("rates.toml");
    assert_eq!((rates.scene.camera_fps(0), rates.scene.camera_fps(1)), (25, 30));
    assert_eq!(rates.scene.reference_camera(), 1);
}
