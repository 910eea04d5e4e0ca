//! Decoding + tracking cost per frame set, for 12 and 100 robots.
//!
//!     cargo run --release -p nadir-tracking --example timing
//!
//! Renders a scene (robots driving circles under a grid of overlapping
//! 1280x720 ceiling cameras, yellow tape lanes on the floor) into blob
//! tables first, then times `Tracker::process` alone on every frame set
//! and prints the median and 90th percentile in microseconds.

use std::time::Instant;

use nadir_stitching::rig::{Colour, Marker, Robot};
use nadir_stitching::{Camera, CameraPose, FloorPoint, Intrinsics, PlumbBob, WorldPoint};
use nadir_tracking::synth::{paint_marker, paint_plane_polygon, rectangle, CellCanvas};
use nadir_tracking::{CameraMount, CameraView, FrameSet, RigView, Tracker, TrackerConfig};

const FPS: f64 = 30.0;
const FRAMES: u64 = 150;
const SPACING_M: f64 = 1.5;

/// Codes of `n` tags, adjacent colours different, no palindromes, no reverses.
fn codes(n: usize) -> Vec<Vec<Colour>> {
    let mut all: Vec<Vec<Colour>> = vec![vec![]];
    for _ in 0..n {
        let mut longer = Vec::new();
        for code in &all {
            for colour in Colour::ALL.into_iter().filter(|c| code.last() != Some(c)) {
                let mut next = code.clone();
                next.push(colour);
                longer.push(next);
            }
        }
        all = longer;
    }
    let mut kept: Vec<Vec<Colour>> = Vec::new();
    for code in all {
        let reversed: Vec<Colour> = code.iter().rev().copied().collect();
        if reversed != code && !kept.contains(&reversed) {
            kept.push(code);
        }
    }
    kept
}

fn camera(x_m: f64, y_m: f64) -> Camera {
    Camera {
        intrinsics: Intrinsics {
            width: 1280,
            height: 720,
            fx: 600.0,
            fy: 600.0,
            cx: 639.5,
            cy: 359.5,
            skew: 0.0,
            distortion: PlumbBob { k1: -0.08, k2: 0.01, p1: 0.0, p2: 0.0, k3: 0.0 }.into(),
        },
        pose: CameraPose::looking_down(WorldPoint::new(x_m, y_m, 3.0), 0.0),
    }
}

struct Scene {
    cameras: Vec<Camera>,
    fleet: Vec<Robot>,
    columns: usize,
}

/// `columns` x `rows` robots on circles 1.5 m apart; cameras every
/// 5 m x 3 m (footprints about 6 m x 3.4 m on the marker plane) over them.
fn scene(columns: usize, rows: usize, tags: usize) -> Scene {
    let fleet = codes(tags)
        .into_iter()
        .take(columns * rows)
        .enumerate()
        .map(|(k, code)| Robot {
            id: format!("amr-{k:03}"),
            marker: Marker::Strip { code, side_m: 0.08, pitch_m: 0.08, height_m: 0.2 },
        })
        .collect();
    let width = columns as f64 * SPACING_M;
    let height = rows as f64 * SPACING_M;
    let mut cameras = Vec::new();
    let (nx, ny) = ((width / 5.0).ceil() as usize, (height / 3.0).ceil() as usize);
    for j in 0..ny {
        for i in 0..nx {
            let x = width / nx as f64 * (i as f64 + 0.5) - SPACING_M / 2.0;
            let y = height / ny as f64 * (j as f64 + 0.5) - SPACING_M / 2.0;
            cameras.push(camera(x, y));
        }
    }
    Scene { cameras, fleet, columns }
}

fn frame_sets(scene: &Scene) -> Vec<FrameSet> {
    (0..FRAMES)
        .map(|k| {
            let t = k as f64 / FPS;
            let tables = scene
                .cameras
                .iter()
                .enumerate()
                .map(|(index, camera)| {
                    let mut canvas = CellCanvas::for_camera(camera, 2);
                    for lane in 0..4 {
                        let y = lane as f64 * 3.0 + 0.75;
                        let tape = rectangle(FloorPoint::new(8.0, y), 0.0, 30.0, 0.05);
                        paint_plane_polygon(&mut canvas, camera, &tape, 0.0, Some(Colour::Yellow));
                    }
                    for (r, robot) in scene.fleet.iter().enumerate() {
                        let (i, j) = (r % scene.columns, r / scene.columns);
                        // 0.5 m/s on a 0.4 m circle, each robot at its own phase.
                        let phase = r as f64 * 0.7 + t * 0.5 / 0.4;
                        let centre = FloorPoint::new(
                            i as f64 * SPACING_M + 0.4 * phase.cos(),
                            j as f64 * SPACING_M + 0.4 * phase.sin(),
                        );
                        let heading = phase + std::f64::consts::FRAC_PI_2;
                        // Far outside this camera's view: skip the projection work.
                        let seen_from = camera.pose.centre_in_world().floor();
                        if centre.distance_m(seen_from) > 4.5 {
                            continue;
                        }
                        paint_marker(&mut canvas, camera, &robot.marker, centre, heading);
                    }
                    canvas.blob_table(index)
                })
                .collect();
            FrameSet { t_s: t, frame: k, tables }
        })
        .collect()
}

fn main() -> Result<(), nadir_tracking::Error> {
    for (columns, rows, tags) in [(4, 3, 3), (10, 10, 4)] {
        let scene = scene(columns, rows, tags);
        let sets = frame_sets(&scene);
        let rig = RigView {
            cameras: scene
                .cameras
                .iter()
                .enumerate()
                .map(|(k, c)| CameraView {
                    name: format!("cam{k}"),
                    mount: CameraMount::Ceiling(c.clone().into()),
                })
                .collect(),
            fleet: scene.fleet.clone(),
            beacons: Vec::new(),
        };
        let mut tracker = Tracker::new(rig, TrackerConfig::default())?;
        let mut micros = Vec::with_capacity(sets.len());
        let mut lines_total = 0;
        let mut seen_total = 0;
        for set in &sets {
            let start = Instant::now();
            let lines = tracker.process(set)?;
            micros.push(start.elapsed().as_secs_f64() * 1e6);
            lines_total += lines.len();
            seen_total += lines.iter().filter(|l| !l.cameras.is_empty()).count();
        }
        let blobs: usize =
            sets.iter().map(|s| s.tables.iter().map(|t| t.blobs.len()).sum::<usize>()).sum();
        micros.sort_by(f64::total_cmp);
        let at = |q: f64| micros[((micros.len() - 1) as f64 * q).round() as usize];
        println!(
            "{robots:3} robots, {cameras:2} cameras, {blobs:.0} blobs/frame set: median {median:.0} us, p90 {p90:.0} us, max {max:.0} us; {lines:.1} lines/frame set, {seen:.1} seen",
            robots = scene.fleet.len(),
            cameras = scene.cameras.len(),
            blobs = blobs as f64 / sets.len() as f64,
            median = at(0.5),
            p90 = at(0.9),
            max = at(1.0),
            lines = lines_total as f64 / sets.len() as f64,
            seen = seen_total as f64 / sets.len() as f64,
        );
    }
    Ok(())
}
