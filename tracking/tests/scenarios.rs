//! Synthetic observation streams through the real decoding path: robots
//! are painted through `CameraPose::looking_down` cameras into blob
//! tables (`synth`), and the tracker's lines are checked against truth.

use std::f64::consts::PI;

use nadir_stitching::rig::{Beacon, Colour, FloorReference, Marker, Robot};
use nadir_stitching::{
    Camera, CameraPose, FloorHomography, FloorPoint, Intrinsics, PixelPoint, PlumbBob, WorldPoint,
};
use nadir_tracking::inside_out::carried_camera_pose;
use nadir_tracking::synth::{
    paint_beacon, paint_marker, paint_plane_polygon, rectangle, test_intrinsics, CellCanvas,
};
use nadir_tracking::{
    CameraMount, CameraView, CeilingCamera, Error, FrameSet, PoseLine, RigView, Tracker,
    TrackerConfig,
};

const FPS: f64 = 30.0;
const CAMERA_HEIGHT_M: f64 = 2.8;

fn colours(code: &str) -> Vec<Colour> {
    code.chars().map(|c| Colour::from_letter(c).unwrap()).collect()
}

fn strip(id: &str, code: &str) -> Robot {
    Robot {
        id: id.into(),
        marker: Marker::Strip { code: colours(code), side_m: 0.08, pitch_m: 0.08, height_m: 0.2 },
    }
}

/// A 640x480 ceiling camera 2.8 m up with f = 420 px and mild barrel
/// distortion: 6.2 mm per pixel on the marker plane, a tag is 6.5 chroma cells.
fn ceiling(x_m: f64, y_m: f64, yaw_rad: f64) -> Camera {
    Camera {
        intrinsics: test_intrinsics(PlumbBob { k1: -0.05, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 }),
        pose: CameraPose::looking_down(WorldPoint::new(x_m, y_m, CAMERA_HEIGHT_M), yaw_rad),
    }
}

/// A robot's truth in one frame.
#[derive(Debug, Clone, Copy)]
struct Truth {
    robot: usize,
    x: f64,
    y: f64,
    heading: f64,
}

struct Scene {
    cameras: Vec<(String, Camera)>,
    fleet: Vec<Robot>,
    /// Painted into every camera before the robots (the floor's clutter).
    floor: Vec<(Vec<FloorPoint>, Colour)>,
    /// Black polygons painted over the robots at z = 0.25 m (occluders).
    occluders: Vec<Vec<FloorPoint>>,
}

impl Scene {
    fn new(cameras: Vec<Camera>, fleet: Vec<Robot>) -> Self {
        let cameras =
            cameras.into_iter().enumerate().map(|(k, c)| (format!("cam{k}"), c)).collect();
        Self { cameras, fleet, floor: Vec::new(), occluders: Vec::new() }
    }

    fn rig(&self) -> RigView {
        RigView {
            cameras: self
                .cameras
                .iter()
                .map(|(name, c)| CameraView {
                    name: name.clone(),
                    mount: CameraMount::Ceiling(c.clone().into()),
                })
                .collect(),
            fleet: self.fleet.clone(),
            beacons: Vec::new(),
        }
    }

    fn tracker(&self) -> Tracker {
        Tracker::new(self.rig(), TrackerConfig::default()).unwrap()
    }

    fn frame_set(&self, frame: u64, robots: &[Truth]) -> FrameSet {
        self.frame_set_per_camera(frame, |_| (robots.to_vec(), None))
    }

    /// A frame set whose camera `c` sees `robots_of(c).0`, its table taken
    /// at `robots_of(c).1` (None: the set's time).
    fn frame_set_per_camera(
        &self,
        frame: u64,
        robots_of: impl Fn(usize) -> (Vec<Truth>, Option<f64>),
    ) -> FrameSet {
        let tables = self
            .cameras
            .iter()
            .enumerate()
            .map(|(index, (_, camera))| {
                let (robots, capture_t_s) = robots_of(index);
                let mut canvas = CellCanvas::for_camera(camera, 2);
                for (polygon, colour) in &self.floor {
                    paint_plane_polygon(&mut canvas, camera, polygon, 0.0, Some(*colour));
                }
                for truth in &robots {
                    let centre = FloorPoint::new(truth.x, truth.y);
                    let marker = &self.fleet[truth.robot].marker;
                    paint_marker(&mut canvas, camera, marker, centre, truth.heading);
                }
                for polygon in &self.occluders {
                    paint_plane_polygon(&mut canvas, camera, polygon, 0.25, None);
                }
                let mut table = canvas.blob_table(index);
                table.capture_t_s = capture_t_s;
                table
            })
            .collect();
        FrameSet { t_s: frame as f64 / FPS, frame, tables }
    }

    /// Runs a stream; `truth(k)` gives frame k's robots.
    fn run(
        &self,
        frames: u64,
        truth: impl Fn(u64) -> Vec<Truth>,
    ) -> Vec<(Vec<Truth>, Vec<PoseLine>)> {
        let mut tracker = self.tracker();
        (0..frames)
            .map(|k| {
                let robots = truth(k);
                let lines = tracker.process(&self.frame_set(k, &robots)).unwrap();
                (robots, lines)
            })
            .collect()
    }
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn line_for<'a>(lines: &'a [PoseLine], id: &str) -> Option<&'a PoseLine> {
    lines.iter().find(|l| l.id.as_deref() == Some(id))
}

fn position_error(line: &PoseLine, truth: &Truth) -> f64 {
    (line.x_m - truth.x).hypot(line.y_m - truth.y)
}

/// Every robot of every frame has exactly one line, with its id, within
/// `tolerance_m`, and every robot keeps one track number all along.
fn assert_tracked(scene: &Scene, run: &[(Vec<Truth>, Vec<PoseLine>)], tolerance_m: f64) {
    let mut numbers: Vec<Option<u64>> = vec![None; scene.fleet.len()];
    for (frame, (robots, lines)) in run.iter().enumerate() {
        assert_eq!(lines.len(), robots.len(), "frame {frame}: {lines:?}");
        for truth in robots {
            let id = &scene.fleet[truth.robot].id;
            let line =
                line_for(lines, id).unwrap_or_else(|| panic!("frame {frame}: no line for {id}"));
            let error = position_error(line, truth);
            assert!(
                error < tolerance_m,
                "frame {frame}: {id} is {error:.4} m off: {line:?} vs {truth:?}"
            );
            let heading_error = wrap(line.heading_rad.unwrap() - truth.heading).abs();
            assert!(heading_error < 0.1, "frame {frame}: {id} heading off by {heading_error}");
            let number = numbers[truth.robot].get_or_insert(line.track);
            assert_eq!(*number, line.track, "frame {frame}: {id} changed track");
        }
    }
}

#[test]
fn robots_crossing_keep_their_tracks() {
    let fleet = vec![strip("amr-01", "RGB"), strip("amr-02", "CMY"), strip("amr-03", "BYG")];
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], fleet);
    // Two lanes 0.5 m apart in opposite directions, and a third robot that
    // crosses both lanes at right angles, behind one robot and ahead of the
    // other (no two bodies ever overlap).
    let run = scene.run(90, |k| {
        let t = k as f64 / FPS;
        vec![
            Truth { robot: 0, x: -1.2 + 0.8 * t, y: 0.25, heading: 0.0 },
            Truth { robot: 1, x: 1.2 - 0.8 * t, y: -0.25, heading: PI },
            Truth { robot: 2, x: -0.6, y: -1.0 + 0.7 * t, heading: PI / 2.0 },
        ]
    });
    assert_tracked(&scene, &run, 0.01);
}

#[test]
fn two_robots_passing_within_0_3_m_do_not_swap() {
    let fleet = vec![strip("amr-01", "RGB"), strip("amr-02", "RBG")];
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.3)], fleet);
    let run = scene.run(75, |k| {
        let t = k as f64 / FPS;
        vec![
            Truth { robot: 0, x: -1.0 + t, y: 0.15, heading: 0.0 },
            Truth { robot: 1, x: 1.0 - t, y: -0.15, heading: PI },
        ]
    });
    assert_tracked(&scene, &run, 0.01);
    // They really came within 0.3 m.
    let closest =
        run.iter().map(|(r, _)| (r[0].x - r[1].x).hypot(r[0].y - r[1].y)).fold(f64::MAX, f64::min);
    assert!(closest <= 0.3 + 1e-9, "{closest}");
}

#[test]
fn crossing_a_seam_where_neither_camera_sees_the_whole_strip_keeps_one_track() {
    // Footprints on the marker plane are 3.96 m wide; centres 3.88 m apart
    // overlap by 8 cm, shorter than the 24 cm strip: for a while each
    // camera sees only part of it.
    let scene = Scene::new(
        vec![ceiling(0.0, 0.0, 0.0), ceiling(3.88, 0.0, 0.0)],
        vec![strip("amr-01", "RGB")],
    );
    let truth =
        |k: u64| vec![Truth { robot: 0, x: 1.2 + 0.6 * k as f64 / FPS, y: 0.3, heading: 0.05 }];
    let run = scene.run(90, truth);
    assert_tracked(&scene, &run, 0.015);
    let both = run.iter().filter(|(_, lines)| lines[0].cameras == ["cam0", "cam1"]).count();
    assert!(both >= 3, "no frame listed both cameras");
    // Frames where no camera decoded the strip, yet the track was measured:
    // check that such frames exist by decoding each camera alone.
    let mut undecoded_but_seen = 0;
    for (k, (_, lines)) in run.iter().enumerate() {
        let set = scene.frame_set(k as u64, &truth(k as u64));
        let decodable = (0..2).any(|c| {
            let mut alone = Tracker::new(scene.rig(), TrackerConfig::default()).unwrap();
            let only = FrameSet { tables: vec![set.tables[c].clone()], ..set.clone() };
            !alone.process(&only).unwrap().is_empty()
        });
        if !decodable && !lines[0].cameras.is_empty() {
            undecoded_but_seen += 1;
        }
    }
    assert!(undecoded_but_seen >= 2, "the fragment path was never exercised");
}

#[test]
fn an_uncovered_gap_is_coasted_through_on_the_same_track() {
    // Floor footprints are 4.27 m wide; centres 4.47 m apart leave 0.2 m of
    // floor uncovered (0.5 m on the marker plane, 0.2 m up).
    let scene = Scene::new(
        vec![ceiling(0.0, 0.0, 0.0), ceiling(4.467, 0.0, 0.0)],
        vec![strip("amr-01", "RGB")],
    );
    let speed = 1.5;
    let truth =
        |k: u64| vec![Truth { robot: 0, x: 1.0 + speed * k as f64 / FPS, y: -0.2, heading: 0.0 }];
    let run = scene.run(60, truth);
    let coasted: Vec<usize> = run
        .iter()
        .enumerate()
        .filter(|(_, (_, l))| l[0].cameras.is_empty())
        .map(|(k, _)| k)
        .collect();
    assert!(coasted.len() >= 3, "{coasted:?}");
    // Constant velocity: the coasted lines stay near the truth too.
    assert_tracked(&scene, &run, 0.03);
    let after = &run.last().unwrap().1[0];
    assert_eq!(after.cameras, ["cam1"]);
}

/// Cameras 4.6 m apart: on the marker plane (0.2 m up) cam0 sees x up
/// to 1.98 m and cam1 from 2.62 m, so an RGB strip (0.24 m long) along x
/// is seen by neither, not even in part, between x = 2.10 and 2.50 m.
/// Each frame's truth and lines.
type Run = Vec<(Vec<Truth>, Vec<PoseLine>)>;

fn parked_in_the_gap(park_s: f64) -> (Scene, Run, [u64; 2]) {
    let scene = Scene::new(
        vec![ceiling(0.0, 0.0, 0.0), ceiling(4.6, 0.0, 0.0)],
        vec![strip("amr-01", "RGB")],
    );
    let speed = 1.0;
    let (arrive_x, park_x) = (1.3, 2.3);
    let drive_s = (park_x - arrive_x) / speed;
    let park = [(drive_s * FPS) as u64, ((drive_s + park_s) * FPS) as u64];
    let truth = move |k: u64| {
        let t = k as f64 / FPS;
        let x = if t < drive_s {
            arrive_x + speed * t
        } else if t < drive_s + park_s {
            park_x
        } else {
            park_x + speed * (t - drive_s - park_s)
        };
        vec![Truth { robot: 0, x, y: 0.1, heading: 0.0 }]
    };
    let frames = ((drive_s + park_s + 1.0) * FPS) as u64;
    let run = scene.run(frames, truth);
    (scene, run, park)
}

#[test]
fn a_robot_parked_where_no_camera_sees_is_held_there_on_its_track() {
    let (_, run, [park_start, park_end]) = parked_in_the_gap(5.0);
    let first_track = run[0].1[0].track;
    let (mut coasted, mut covered) = (0, 0);
    for (k, (truth, lines)) in run.iter().enumerate() {
        // A line in every frame, on the one track.
        assert_eq!(lines.len(), 1, "frame {k}: {lines:?}");
        let line = &lines[0];
        assert_eq!(line.track, first_track, "frame {k}");
        if line.coasting {
            coasted += 1;
            // Every coasted line is in the unseen stretch (2.10 to 2.50 m
            // for the marker centre), and sure of no more than it knows.
            assert!((2.05..=2.55).contains(&line.x_m), "frame {k}: {line:?}");
            let error = (line.x_m - truth[0].x).hypot(line.y_m - truth[0].y);
            covered += (error <= line.sigma_m) as usize;
        }
    }
    let park_frames = (park_end - park_start) as usize;
    eprintln!("{coasted} coasted lines over {park_frames} parked frames, sigma covers {covered}");
    assert!(coasted >= park_frames - 10, "{coasted} coasted lines for {park_frames} parked frames");
    assert!(covered as f64 >= 0.95 * coasted as f64, "sigma covers {covered} of {coasted}");
    // Out of the gap, it is measured again where it is.
    let (truth, lines) = run.last().unwrap();
    assert_eq!(lines[0].cameras, ["cam1"]);
    assert!((lines[0].x_m - truth[0].x).abs() < 0.02, "{:?} {:?}", lines[0], truth[0]);
}

#[test]
fn a_robot_unseen_in_the_gap_longer_than_the_unseen_limit_is_dropped() {
    let scene = Scene::new(
        vec![ceiling(0.0, 0.0, 0.0), ceiling(4.6, 0.0, 0.0)],
        vec![strip("amr-01", "RGB")],
    );
    let config = TrackerConfig { unseen_coast_s: 4.0, ..TrackerConfig::default() };
    let mut tracker = Tracker::new(scene.rig(), config).unwrap();
    let mut last_line = 0;
    for k in 0..(8.0 * FPS) as u64 {
        let t = k as f64 / FPS;
        let robots = if t < 1.0 {
            vec![Truth { robot: 0, x: 1.3 + t, y: 0.1, heading: 0.0 }]
        } else {
            vec![]
        };
        if !tracker.process(&scene.frame_set(k, &robots)).unwrap().is_empty() {
            last_line = k;
        }
    }
    // Seen up to about x = 2.1 m (1 s): kept 4 s past it, not 2 s (coast_s)
    // and not for ever.
    let last_s = last_line as f64 / FPS;
    assert!((4.5..=5.2).contains(&last_s), "last line at {last_s} s");
}

#[test]
fn a_track_left_unseen_longer_than_coast_s_is_dropped_and_a_new_one_starts() {
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    // Every line written, however unsure (withholding has its own test).
    let config = TrackerConfig { max_sigma_m: 1e6, ..TrackerConfig::default() };
    let mut tracker = Tracker::new(scene.rig(), config).unwrap();
    let here = [Truth { robot: 0, x: 0.3, y: 0.1, heading: 1.0 }];
    let first = tracker.process(&scene.frame_set(0, &here)).unwrap();
    let mut coasting = 0;
    for k in 1..=90 {
        let lines = tracker.process(&scene.frame_set(k, &[])).unwrap();
        if k <= 60 {
            assert_eq!(lines.len(), 1, "frame {k}: still coasting (2 s)");
            assert!(lines[0].cameras.is_empty());
            assert_eq!(lines[0].x_m, first[0].x_m, "a robot at rest coasts at rest");
            coasting += 1;
        } else {
            assert!(lines.is_empty(), "frame {k}: dropped after 2 s");
        }
    }
    assert_eq!(coasting, 60);
    let again = tracker.process(&scene.frame_set(91, &here)).unwrap();
    assert_eq!(again.len(), 1);
    assert!(again[0].track > first[0].track);
}

#[test]
fn a_driving_robot_that_vanishes_in_view_is_not_extrapolated_on_at_its_speed() {
    // Seen for a second driving east at 1 m/s, then hidden (and stopped)
    // in the middle of the view, where negative information cannot place
    // it: the coast keeps its speed for coast_speed_hold_s (0.5 s), then
    // the speed decays (1 s): 0.5 + 1 (1 - e^-1.5) = 1.28 m in the 2 s
    // it coasts at most, against 2 m at constant speed.
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    let config = TrackerConfig { max_sigma_m: 1e6, ..TrackerConfig::default() };
    let mut tracker = Tracker::new(scene.rig(), config.clone()).unwrap();
    let speed = 1.0;
    let at = |k: u64| Truth { robot: 0, x: -1.0 + speed * k as f64 / FPS, y: 0.1, heading: 0.0 };
    for k in 0..29 {
        let lines = tracker.process(&scene.frame_set(k, &[at(k)])).unwrap();
        assert_eq!(lines[0].cameras, ["cam0"], "frame {k}");
    }
    let vanished_x = tracker.process(&scene.frame_set(29, &[at(29)])).unwrap()[0].x_m;
    let mut last = None;
    for k in 30..=89 {
        let lines = tracker.process(&scene.frame_set(k, &[])).unwrap();
        assert!(lines[0].coasting, "frame {k}");
        let t = (k - 29) as f64 / FPS;
        let hold = config.coast_speed_hold_s;
        let expected = if t <= hold {
            speed * t
        } else {
            speed * (hold + config.coast_speed_decay_s * (1.0 - (-(t - hold) / 1.0).exp()))
        };
        let travelled = lines[0].x_m - vanished_x;
        // The learnt speed is within a few per cent of the true one.
        let slack = 0.01 + 0.06 * expected;
        assert!((travelled - expected).abs() < slack, "frame {k}: {travelled} m, model {expected}");
        last = Some(lines[0].clone());
    }
    let last = last.unwrap();
    assert!(last.x_m - vanished_x < 1.45, "{last:?}");
    // Its sigma says how unsure that is: the robot may have stopped where
    // it vanished or driven on.
    assert!(last.sigma_m > 0.5, "{last:?}");
}

#[test]
fn sigma_grows_while_a_track_coasts_and_unsure_lines_are_withheld() {
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    let mut tracker = scene.tracker();
    // Seen for a second at rest: the filter learns it stands still.
    let here = [Truth { robot: 0, x: 0.3, y: 0.1, heading: 1.0 }];
    let mut seen_sigma = 0.0;
    for k in 0..30 {
        let lines = tracker.process(&scene.frame_set(k, &here)).unwrap();
        assert_eq!(lines.len(), 1);
        assert!(!lines[0].coasting && !lines[0].cameras.is_empty());
        seen_sigma = lines[0].sigma_m;
    }
    assert!(seen_sigma > 0.0 && seen_sigma < 0.01, "a measured robot: sigma {seen_sigma} m");
    // Then unseen: lines say they coast, their sigma rises every set, and
    // once it passes max_sigma_m (0.25 m) no line is written, counted.
    let mut last = seen_sigma;
    let mut written = 0;
    for k in 30..90 {
        let lines = tracker.process(&scene.frame_set(k, &[])).unwrap();
        if let Some(line) = lines.first() {
            assert!(line.coasting && line.cameras.is_empty(), "{line:?}");
            assert!(line.sigma_m > last, "frame {k}: sigma {} after {last}", line.sigma_m);
            assert!(line.sigma_m <= 0.25);
            last = line.sigma_m;
            written += 1;
            assert!(tracker.withheld().is_empty());
        } else {
            // Withheld, but still where the tracker expects the robot.
            let withheld = tracker.withheld();
            assert_eq!(withheld.len(), 1, "frame {k}");
            assert!(withheld[0].coasting && withheld[0].sigma_m > 0.25, "{:?}", withheld[0]);
        }
    }
    let withheld = tracker.withheld_lines();
    assert_eq!(written + withheld, 60, "{written} written, {withheld} withheld");
    assert!(written > 0 && withheld > 0, "{written} written, {withheld} withheld");
}

#[test]
fn a_robot_standing_still_for_minutes_does_not_drift() {
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "GMC")]);
    let mut tracker = scene.tracker();
    // Three minutes at 30 fps; the truth trembles by a tenth of a pixel so
    // the blob tables are not all identical.
    let mut state = 7u64;
    let mut jitter = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 40) as f64 / (1u64 << 24) as f64 - 0.5) * 0.0012
    };
    let (x, y, heading) = (0.61, -0.43, -2.2);
    let mut errors = Vec::new();
    for k in 0..(180.0 * FPS) as u64 {
        let truth = [Truth { robot: 0, x: x + jitter(), y: y + jitter(), heading }];
        let lines = tracker.process(&scene.frame_set(k, &truth)).unwrap();
        assert_eq!(lines.len(), 1);
        assert_eq!(lines[0].track, 0, "frame {k}: a new track");
        let line = &lines[0];
        errors.push((line.x_m - x, line.y_m - y, wrap(line.heading_rad.unwrap() - heading)));
    }
    let minute = (60.0 * FPS) as usize;
    let mean = |part: &[(f64, f64, f64)]| {
        let n = part.len() as f64;
        part.iter().fold((0.0, 0.0, 0.0), |a, e| (a.0 + e.0 / n, a.1 + e.1 / n, a.2 + e.2 / n))
    };
    let (first, last) = (mean(&errors[30..minute]), mean(&errors[errors.len() - minute..]));
    // No drift: the first and the last minute agree to a tenth of a millimetre.
    assert!((first.0 - last.0).hypot(first.1 - last.1) < 1e-4, "{first:?} vs {last:?}");
    assert!((first.2 - last.2).abs() < 1e-3);
    // And stay near the truth (the residual is the quantisation bias).
    for (dx, dy, dh) in &errors[30..] {
        assert!(dx.hypot(*dy) < 0.003 && dh.abs() < 0.03, "{dx} {dy} {dh}");
    }
}

#[test]
fn heading_wraps_at_plus_minus_pi() {
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGBC")]);
    // Turning at 1.2 rad/s through pi twice (ccw, then cw) while driving.
    let run = scene.run(150, |k| {
        let t = k as f64 / FPS;
        let turn = if t < 2.5 { 2.4 + 1.2 * t } else { 2.4 + 1.2 * 2.5 - 1.2 * (t - 2.5) };
        vec![Truth { robot: 0, x: -0.5 + 0.2 * t, y: 0.2, heading: wrap(turn) }]
    });
    assert_tracked(&scene, &run, 0.01);
    for (robots, lines) in &run {
        let heading = lines[0].heading_rad.unwrap();
        assert!(heading > -PI && heading <= PI);
        assert!(
            wrap(heading - robots[0].heading).abs() < 0.03,
            "{heading} vs {}",
            robots[0].heading
        );
    }
}

#[test]
fn a_code_read_backwards_gives_the_right_id_and_heading() {
    // The same strip seen from every direction: half the time the image
    // order of the tags is the reverse of the code.
    let fleet = vec![strip("amr-01", "RGY"), strip("amr-02", "YBR")];
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], fleet);
    for step in 0..16 {
        let heading = wrap(-PI + 0.01 + step as f64 * PI / 8.0);
        let mut tracker = scene.tracker();
        let robots = [
            Truth { robot: 0, x: -0.4, y: 0.3, heading },
            Truth { robot: 1, x: 0.5, y: -0.2, heading: wrap(heading + PI) },
        ];
        let lines = tracker.process(&scene.frame_set(0, &robots)).unwrap();
        assert_eq!(lines.len(), 2, "heading {heading}");
        for truth in &robots {
            let line = line_for(&lines, &scene.fleet[truth.robot].id).unwrap();
            let heading_error = wrap(line.heading_rad.unwrap() - truth.heading).abs();
            assert!(position_error(line, truth) < 0.005, "{line:?} vs {truth:?}");
            // One frame, no filtering: tags of 6.5 chroma cells along the grid
            // quantise their centroids by up to half a cell.
            assert!(heading_error < 0.05, "{line:?} vs {truth:?}");
        }
    }
}

#[test]
fn a_yellow_tape_lane_beside_a_yellow_tag_does_not_break_decoding() {
    let fleet = vec![strip("amr-01", "YGB")];
    let mut scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], fleet);
    // A 5 cm yellow lane on the floor along y = 0.2, and scattered clutter:
    // half-size yellow squares, a long green sliver, an L of blue.
    scene
        .floor
        .push((rectangle(FloorPoint::new(0.0, 0.2), 0.0, 3.5, 0.05).to_vec(), Colour::Yellow));
    scene
        .floor
        .push((rectangle(FloorPoint::new(-0.8, -0.6), 0.3, 0.04, 0.04).to_vec(), Colour::Yellow));
    scene
        .floor
        .push((rectangle(FloorPoint::new(0.9, -0.5), 1.0, 0.3, 0.02).to_vec(), Colour::Green));
    scene
        .floor
        .push((rectangle(FloorPoint::new(-0.5, 0.7), 0.0, 0.12, 0.03).to_vec(), Colour::Blue));
    scene
        .floor
        .push((rectangle(FloorPoint::new(-0.455, 0.745), 0.0, 0.03, 0.12).to_vec(), Colour::Blue));
    // The robot drives along the lane, its yellow front tag beside it (the
    // lane runs 9 cm beside the strip's edge, past the black margin), then
    // turns across it.
    let run = scene.run(90, |k| {
        let t = k as f64 / FPS;
        let heading = if t < 1.5 { 0.0 } else { (t - 1.5) * 1.0 };
        vec![Truth { robot: 0, x: -1.0 + 0.5 * t, y: 0.0 + 0.055, heading }]
    });
    assert_tracked(&scene, &run, 0.01);
    // Every frame was decoded by its marker (not only kept alive).
    assert!(run.iter().all(|(_, lines)| lines[0].cameras == ["cam0"]));
}

#[test]
fn two_strips_side_by_side_never_decode_into_a_wrong_id() {
    // Two 2-tag strips laid side by side one pitch apart (tags touching
    // across): the cross pairs R-B and G-Y are fleet codes too.
    let fleet = vec![strip("rg", "RG"), strip("by", "BY"), strip("rb", "RB"), strip("gy", "GY")];
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], fleet.clone());
    let (s, c) = (0.7f64.sin(), 0.7f64.cos());
    let across = |d: f64| (0.2 - s * d, 0.1 + c * d);
    let (x0, y0) = across(0.0);
    let (x1, y1) = across(0.08);
    let robots = [
        Truth { robot: 0, x: x0, y: y0, heading: 0.7 },
        Truth { robot: 1, x: x1, y: y1, heading: 0.7 },
    ];
    let lines = scene.tracker().process(&scene.frame_set(0, &robots)).unwrap();
    for line in &lines {
        let id = line.id.as_deref().unwrap();
        let truth = robots.iter().find(|r| fleet[r.robot].id == id);
        let truth = truth.unwrap_or_else(|| panic!("wrong id {id}: {lines:?}"));
        assert!(position_error(line, truth) < 0.01);
    }
    // Side by side with their black margins touching (centres 12 cm apart),
    // both 3-tag strips decode.
    let fleet3 = vec![strip("a", "RGB"), strip("b", "GBR")];
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], fleet3);
    let (x1, y1) = across(0.12);
    let robots = [
        Truth { robot: 0, x: x0, y: y0, heading: 0.7 },
        Truth { robot: 1, x: x1, y: y1, heading: 0.7 },
    ];
    let lines = scene.tracker().process(&scene.frame_set(0, &robots)).unwrap();
    assert_eq!(lines.len(), 2, "{lines:?}");
    for (line, truth) in lines.iter().zip(&robots) {
        assert!(position_error(line, truth) < 0.005, "{line:?}");
    }
}

#[test]
fn a_strip_cut_by_the_image_border_never_decodes_into_a_wrong_id() {
    // GBY and RGB are runs of RGBY: a cut RGBY must read as neither.
    let fleet = vec![strip("long", "RGBY"), strip("tail", "GBY"), strip("head", "RGB")];
    let camera = ceiling(0.0, 0.0, 0.0);
    let scene = Scene::new(vec![camera], fleet);
    // The marker-plane footprint ends at x = 1.98; drive the strip out
    // through the border, front first and then back first.
    for heading in [0.0, PI] {
        let mut tracker = scene.tracker();
        let mut decoded = 0;
        for k in 0..40u64 {
            let x = 1.7 + 0.01 * k as f64;
            let robots = [Truth { robot: 0, x, y: 0.1, heading }];
            for line in tracker.process(&scene.frame_set(k, &robots)).unwrap() {
                assert_eq!(
                    line.id.as_deref(),
                    Some("long"),
                    "x = {x}, heading {heading}: {line:?}"
                );
                decoded += usize::from(!line.cameras.is_empty());
            }
        }
        // Seen while inside; each cut frame either kept the track alive or coasted.
        assert!(decoded >= 10, "heading {heading}: seen in {decoded} frames");
    }
    // An end tag half occluded likewise (a fresh tracker each time: no
    // track helps). A wholly hidden end tag cannot be told from a shorter
    // code: RGBY with R under a black cover looks exactly like GBY.
    let mut occluded = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], scene.fleet.clone());
    let (x, y, heading) = (0.2, -0.3, 2.0);
    let robots = [Truth { robot: 0, x, y, heading }];
    for offset_m in [0.16, -0.16] {
        let at = FloorPoint::new(x + offset_m * heading.cos(), y + offset_m * heading.sin());
        occluded.occluders = vec![rectangle(at, heading, 0.08, 0.12).to_vec()];
        let lines = occluded.tracker().process(&occluded.frame_set(0, &robots)).unwrap();
        assert!(lines.is_empty(), "cover at {offset_m}: {lines:?}");
    }
    // Without the cover it decodes.
    occluded.occluders.clear();
    let lines = occluded.tracker().process(&occluded.frame_set(0, &robots)).unwrap();
    assert_eq!(lines[0].id.as_deref(), Some("long"));
}

#[test]
fn a_rings_robot_has_a_code_and_no_heading() {
    let rings = Robot {
        id: "cart-1".into(),
        marker: Marker::Rings { code: colours("RGB"), radius_m: 0.1, height_m: 0.5 },
    };
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![rings, strip("amr-01", "CYM")]);
    let robots = [
        Truth { robot: 0, x: 0.5, y: 0.4, heading: 0.0 },
        Truth { robot: 1, x: -0.5, y: 0.0, heading: 1.0 },
    ];
    let lines = scene.tracker().process(&scene.frame_set(0, &robots)).unwrap();
    let line = line_for(&lines, "cart-1").unwrap();
    assert_eq!(line.code.as_deref(), Some("RGB"));
    assert_eq!(line.heading_rad, None);
    assert!(position_error(line, &robots[0]) < 0.005);
    assert!(line_for(&lines, "amr-01").is_some());
}

#[test]
fn a_rings_robot_parked_across_the_image_border_is_measured_from_its_visible_part() {
    // A rings marker (r = 0.1 m, 18 px) drives to the image's top edge
    // and parks with its centre 5 px inside: two thirds of it outside,
    // its rings cut, so it cannot be read whole. Its visible part still
    // places it.
    let rings = Robot {
        id: "cart-1".into(),
        marker: Marker::Rings { code: colours("RGB"), radius_m: 0.1, height_m: 0.5 },
    };
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![rings]);
    let model = CeilingCamera::from(scene.cameras[0].1.clone());
    let park = model.pixel_to_plane(PixelPoint::new(300.0, 5.0), 0.5).unwrap();
    let start = FloorPoint::new(0.0, 0.0);
    let drive_frames = 30u64;
    let truth = move |k: u64| {
        let s = (k as f64 / drive_frames as f64).min(1.0);
        let at = start.0 + (park.0 - start.0) * s;
        vec![Truth { robot: 0, x: at.x, y: at.y, heading: 0.0 }]
    };
    let run = scene.run(drive_frames + 90, truth);
    let mut worst = 0.0f64;
    for (k, (robots, lines)) in run.iter().enumerate().skip(drive_frames as usize) {
        assert_eq!(lines.len(), 1, "frame {k}");
        let line = &lines[0];
        // Measured, not coasted, and where it is.
        assert_eq!(line.cameras, ["cam0"], "frame {k}: {line:?}");
        let error = position_error(line, &robots[0]);
        // The first frames parked settle a filter that saw 1.4 m/s.
        let bound = if k < drive_frames as usize + 10 { 0.04 } else { 0.015 };
        assert!(error < bound, "frame {k}: {error} m off: {line:?}");
        assert!(line.sigma_m > 0.0 && line.sigma_m < 0.05, "{line:?}");
        worst = worst.max(error);
    }
    eprintln!("a rings marker two thirds outside: worst error {:.2} cm", 100.0 * worst);
}

#[test]
fn a_robot_with_an_upward_camera_is_located_from_the_beacons() {
    located_from_the_beacons(vec![strip("amr-09", "RGB")]);
}

#[test]
fn a_robot_that_wears_no_marker_is_located_by_its_own_camera() {
    // rig.md: a mounted camera's robot need not be in the fleet.
    located_from_the_beacons(vec![strip("amr-01", "CBG")]);
    located_from_the_beacons(Vec::new());
}

/// amr-09 carries camera "up0" round a circle under four beacons; the
/// fleet is `fleet`, with or without it.
fn located_from_the_beacons(fleet: Vec<Robot>) {
    let intrinsics = Intrinsics {
        width: 640,
        height: 480,
        fx: 300.0,
        fy: 300.0,
        cx: 319.5,
        cy: 239.5,
        skew: 0.0,
        distortion: PlumbBob { k1: -0.05, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 }.into(),
    };
    let beacons: Vec<Beacon> =
        [("RGB", 0.0, 0.0), ("CMY", 1.2, 0.0), ("BYR", 0.0, 1.2), ("GCM", 1.2, 1.2)]
            .iter()
            .map(|(code, x, y)| Beacon {
                code: colours(code),
                centre: WorldPoint::new(*x, *y, 3.0),
                radius_m: 0.1,
            })
            .collect();
    let height_m = 0.35;
    let rig = RigView {
        cameras: vec![CameraView {
            name: "up0".into(),
            mount: CameraMount::Carried {
                robot_id: "amr-09".into(),
                height_m,
                intrinsics: intrinsics.clone(),
            },
        }],
        fleet,
        beacons: beacons.clone(),
    };
    let mut tracker = Tracker::new(rig, TrackerConfig::default()).unwrap();
    for k in 0..60u64 {
        let t = k as f64 / FPS;
        let (x, y, heading) = (0.6 + 0.3 * t.cos(), 0.6 + 0.3 * t.sin(), wrap(t + PI / 2.0 + 2.0));
        let camera = Camera {
            intrinsics: intrinsics.clone(),
            pose: carried_camera_pose(FloorPoint::new(x, y), heading, height_m),
        };
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        for beacon in &beacons {
            paint_beacon(&mut canvas, &camera, beacon);
        }
        let set = FrameSet { t_s: t, frame: k, tables: vec![canvas.blob_table(0)] };
        let lines = tracker.process(&set).unwrap();
        assert_eq!(lines.len(), 1);
        let line = &lines[0];
        assert_eq!(
            (line.id.as_deref(), line.code.as_deref(), line.track),
            (Some("amr-09"), None, 0)
        );
        assert_eq!(line.cameras, ["up0"]);
        assert!((line.x_m - x).hypot(line.y_m - y) < 0.01, "frame {k}: {line:?}");
        assert!(wrap(line.heading_rad.unwrap() - heading).abs() < 0.02);
    }
}

#[test]
fn small_tags_as_in_the_example_scene_are_tracked() {
    // The example scene (tests/data/example): 320x240, f = 210 px, about
    // 128 px per metre on the floor (camera 1.64 m up): a tag is 11.7 px,
    // under 6 chroma cells.
    let small = |x_m: f64| Camera {
        intrinsics: Intrinsics {
            width: 320,
            height: 240,
            fx: 210.0,
            fy: 210.0,
            cx: 162.6,
            cy: 117.1,
            skew: 0.0,
            distortion: PlumbBob { k1: -0.06, k2: 0.01, p1: 0.0005, p2: -0.0003, k3: 0.0 }.into(),
        },
        pose: CameraPose::looking_down(WorldPoint::new(x_m, 1.25, 1.64), 0.0),
    };
    let fleet = vec![strip("amr-01", "RGM"), strip("amr-02", "CBG")];
    let scene = Scene::new(vec![small(1.3), small(2.6)], fleet);
    let run = scene.run(60, |k| {
        let t = k as f64 / FPS;
        vec![
            Truth { robot: 0, x: 1.42, y: 0.71 + 0.3 * t, heading: wrap(-2.55 + 2.5 * t) },
            Truth { robot: 1, x: 1.6 + 0.5 * t, y: 1.5, heading: wrap(-0.76 - 2.5 * t) },
        ]
    });
    assert_tracked(&scene, &run, 0.015);
}

#[test]
fn bad_frame_sets_are_errors_that_name_what_is_wrong() {
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    let mut tracker = scene.tracker();
    let good = scene.frame_set(5, &[Truth { robot: 0, x: 0.0, y: 0.0, heading: 0.0 }]);
    assert_eq!(tracker.process(&good).unwrap().len(), 1);
    let earlier = FrameSet { t_s: 0.1, ..good.clone() };
    assert!(matches!(tracker.process(&earlier), Err(Error::TimeWentBackwards { frame: 5, .. })));
    let mut unknown = good.clone();
    unknown.tables[0].camera = 3;
    assert!(matches!(
        tracker.process(&unknown),
        Err(Error::UnknownCamera { camera: 3, cameras: 1, .. })
    ));
    let twice =
        FrameSet { tables: vec![good.tables[0].clone(), good.tables[0].clone()], ..good.clone() };
    assert!(matches!(tracker.process(&twice), Err(Error::DuplicateTable { .. })));
    let mut bad = good.clone();
    bad.tables[0].blobs[0].m00 += 1;
    let message = tracker.process(&bad).unwrap_err().to_string();
    assert!(message.contains("cam0") && message.contains("blob 0"), "{message}");
    let mut small = good.clone();
    small.tables[0].width_cells = 100;
    assert!(tracker.process(&small).unwrap_err().to_string().contains("grid"));
    // Errors left the tracker as it was: the same track goes on.
    let next = FrameSet { t_s: good.t_s + 0.1, frame: 6, ..good };
    assert_eq!(tracker.process(&next).unwrap()[0].track, 0);

    let config = TrackerConfig { coast_s: -1.0, ..TrackerConfig::default() };
    let error = Tracker::new(scene.rig(), config).unwrap_err();
    assert!(error.to_string().contains("coast_s"), "{error}");
    let mut rig = scene.rig();
    rig.cameras.push(rig.cameras[0].clone());
    assert!(matches!(
        Tracker::new(rig, TrackerConfig::default()),
        Err(Error::DuplicateCamera { .. })
    ));
}

/// A tracker of one camera "cam0" known only by the floor homography of
/// `floor_points` (no camera_info), and one strip robot "amr-01".
fn homography_only_tracker(floor_points: &[FloorReference]) -> Tracker {
    let homography = FloorHomography::fit("cam0", None, floor_points).unwrap();
    let rig = RigView {
        cameras: vec![CameraView {
            name: "cam0".into(),
            mount: CameraMount::Ceiling(CeilingCamera::Homography { homography, image_size: None }),
        }],
        fleet: vec![strip("amr-01", "RGB")],
        beacons: Vec::new(),
    };
    Tracker::new(rig, TrackerConfig::default()).unwrap()
}

#[test]
fn a_camera_without_camera_info_maps_markers_through_its_floor_homography() {
    // Distortion-free, slightly tilted: the homography is all the rig gives.
    let mut camera = ceiling(1.0, 1.0, 0.3);
    camera.intrinsics.distortion = PlumbBob::NONE.into();
    camera.pose = CameraPose::looking_down_tilted(WorldPoint::new(1.0, 1.0, 2.8), 0.3, 0.04, -0.03);
    let floor_points: Vec<FloorReference> = [-1.0, 0.0, 1.0]
        .iter()
        .flat_map(|&dx| [-0.8, 0.0, 0.8].map(move |dy| FloorPoint::new(1.0 + dx, 1.0 + dy)))
        .map(|world| FloorReference { world, pixel: camera.plane_to_pixel(world, 0.0).unwrap() })
        .collect();
    let mut tracker = homography_only_tracker(&floor_points);
    let centre = camera.pose.centre_in_world().0;
    for (frame, (x, y)) in [(1.6, 1.3), (0.5, 0.6), (1.0, 1.0)].into_iter().enumerate() {
        let mut canvas = CellCanvas::for_camera(&camera, 2);
        let marker = &strip("amr-01", "RGB").marker;
        paint_marker(&mut canvas, &camera, marker, FloorPoint::new(x, y), 0.5);
        let frame_set = FrameSet {
            t_s: frame as f64 / FPS,
            frame: frame as u64,
            tables: vec![canvas.blob_table(0)],
        };
        let lines = tracker.process(&frame_set).unwrap();
        let line = line_for(&lines, "amr-01").expect("decoded without camera_info");
        // No parallax correction: the marker (at h = 0.2 m) is placed where
        // its ray meets the floor.
        let scale = centre.z / (centre.z - 0.2);
        let on_floor = (centre.x + (x - centre.x) * scale, centre.y + (y - centre.y) * scale);
        let error = f64::hypot(line.x_m - on_floor.0, line.y_m - on_floor.1);
        assert!(error < 0.004, "frame {frame}: ({}, {}) vs {on_floor:?}", line.x_m, line.y_m);
    }
    // The first table fixed the image size: another size is refused, named.
    let small = Camera {
        intrinsics: Intrinsics { width: 320, height: 240, ..camera.intrinsics.clone() },
        ..camera.clone()
    };
    let canvas = CellCanvas::for_camera(&small, 2);
    let frame_set = FrameSet { t_s: 1.0, frame: 3, tables: vec![canvas.blob_table(0)] };
    let error = tracker.process(&frame_set).unwrap_err();
    assert!(error.to_string().contains("cam0") && error.to_string().contains("640x480"), "{error}");
}

#[test]
fn a_grid_larger_than_any_image_is_an_error_for_a_camera_without_camera_info() {
    // Found by fuzzing (fuzz/, strip_decoder): the first table of a
    // homography-only camera sets its image size, cells times cell size,
    // and that product overflowed u32.
    let camera = Camera { intrinsics: test_intrinsics(PlumbBob::NONE), ..ceiling(0.0, 0.0, 0.0) };
    let floor_points: Vec<FloorReference> = [(-1.0, -0.8), (1.0, -0.8), (1.0, 0.8), (-1.0, 0.8)]
        .map(|(x, y)| FloorPoint::new(x, y))
        .map(|world| FloorReference { world, pixel: camera.plane_to_pixel(world, 0.0).unwrap() })
        .to_vec();
    let mut tracker = homography_only_tracker(&floor_points);
    let mut table = CellCanvas::for_camera(&camera, 2).blob_table(0);
    table.width_cells = u32::MAX / 2 + 1;
    let frame_set = FrameSet { t_s: 0.0, frame: 0, tables: vec![table] };
    let error = tracker.process(&frame_set).unwrap_err();
    assert!(matches!(error, Error::BadTable { .. }), "{error:?}");
    assert!(error.to_string().contains("larger than any image"), "{error}");
    // The refused table did not set the size: a real one still can.
    let frame_set =
        FrameSet { tables: vec![CellCanvas::for_camera(&camera, 2).blob_table(0)], ..frame_set };
    assert!(tracker.process(&frame_set).is_ok());
}

/// Errors (metres) of the lines of frames both cameras see, a robot
/// crossing the seam of two overlapping cameras at 1.5 m/s, camera 1
/// taking its frames `lead_s` before the set's time; `told`: its tables
/// say so (capture_t_s).
fn seam_errors(lead_s: f64, told: bool) -> Vec<f64> {
    seam_errors_at(2.0, lead_s, told)
}

/// As [`seam_errors`], the cameras `spacing_m` apart.
fn seam_errors_at(spacing_m: f64, lead_s: f64, told: bool) -> Vec<f64> {
    let scene = Scene::new(
        vec![ceiling(0.0, 0.0, 0.0), ceiling(spacing_m, 0.0, 0.0)],
        vec![strip("amr-01", "RGB")],
    );
    let speed = 1.5;
    let at = |t_s: f64| Truth { robot: 0, x: -0.6 + speed * t_s, y: 0.1, heading: 0.0 };
    let mut tracker = scene.tracker();
    let mut errors = Vec::new();
    for k in 0..75u64 {
        let t_s = k as f64 / FPS;
        let set = scene.frame_set_per_camera(k, |camera| match camera {
            1 => (vec![at(t_s - lead_s)], told.then_some(t_s - lead_s)),
            _ => (vec![at(t_s)], None),
        });
        let lines = tracker.process(&set).unwrap();
        let line = line_for(&lines, "amr-01").expect("tracked throughout");
        // After a second the velocity is learnt; count frames both see.
        if k >= 20 && line.cameras.len() == 2 {
            let truth = at(t_s);
            errors.push((line.x_m - truth.x).hypot(line.y_m - truth.y));
        }
    }
    errors
}

fn p95(mut errors: Vec<f64>) -> f64 {
    errors.sort_by(f64::total_cmp);
    errors[((errors.len() - 1) as f64 * 0.95).round() as usize]
}

#[test]
fn a_camera_half_a_period_late_fuses_at_the_seam_as_if_in_sync() {
    let half_period = 0.5 / FPS;
    let in_sync = seam_errors(0.0, false);
    let told = seam_errors(half_period, true);
    let untold = seam_errors(half_period, false);
    assert!(in_sync.len() >= 10 && told.len() == in_sync.len(), "{} {}", in_sync.len(), told.len());
    let mean = |e: &[f64]| e.iter().sum::<f64>() / e.len() as f64;
    eprintln!(
        "means mm: {:.2} {:.2} {:.2}, n {}",
        mean(&in_sync) * 1e3,
        mean(&told) * 1e3,
        mean(&untold) * 1e3,
        in_sync.len()
    );
    let (sync, told, untold) = (p95(in_sync), p95(told), p95(untold));
    eprintln!(
        "seam p95: in sync {:.2} mm, late and told {:.2} mm, late untold {:.2} mm",
        sync * 1e3,
        told * 1e3,
        untold * 1e3
    );
    // Within 10 % of the synchronised scene's (or half a millimetre).
    assert!(told <= sync * 1.1 + 0.0005, "told {told} against in sync {sync}");
    // Untold, the late camera's view drags the fused position back.
    assert!(untold > sync + 0.004, "untold {untold} against in sync {sync}");
}

#[test]
fn a_late_cameras_loose_blobs_are_moved_to_the_sets_time_too() {
    // 3.88 m apart: at the seam each camera sees only part of the strip,
    // so the lines there come from loose blobs (fragments), not decodes.
    let half_period = 0.5 / FPS;
    let in_sync = seam_errors_at(3.88, 0.0, false);
    let told = seam_errors_at(3.88, half_period, true);
    let untold = seam_errors_at(3.88, half_period, false);
    assert!(in_sync.len() >= 3 && told.len() == in_sync.len(), "{} {}", in_sync.len(), told.len());
    let (sync, told, untold) = (p95(in_sync), p95(told), p95(untold));
    eprintln!(
        "fragment seam p95: in sync {:.2} mm, late and told {:.2} mm, late untold {:.2} mm",
        sync * 1e3,
        told * 1e3,
        untold * 1e3
    );
    assert!(told <= sync * 1.1 + 0.0005, "told {told} against in sync {sync}");
    assert!(untold > told + 0.002, "untold {untold} against told {told}");
}

#[test]
fn a_capture_time_far_from_the_set_is_an_error_naming_the_camera() {
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    let mut tracker = scene.tracker();
    let here = vec![Truth { robot: 0, x: 0.3, y: 0.1, heading: 0.0 }];
    for capture in [Some(-1.0), Some(f64::NAN)] {
        let set = scene.frame_set_per_camera(3, |_| (here.clone(), capture));
        let err = tracker.process(&set).unwrap_err();
        assert!(
            err.to_string().contains("cam0") && err.to_string().contains("capture time"),
            "{err}"
        );
    }
}

#[test]
fn a_coasting_track_stops_turning_within_a_bounded_angle_of_its_last_heading() {
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    // Every coasted line written, however unsure its position.
    let config = TrackerConfig { max_sigma_m: 1e6, ..TrackerConfig::default() };
    let mut tracker = Tracker::new(scene.rig(), config).unwrap();
    // Turning in place at 2 rad/s for a second, seen; then unseen.
    let turn = 2.0;
    let mut measured = 0.0;
    for k in 0..30u64 {
        let heading = wrap(turn * k as f64 / FPS);
        let here = [Truth { robot: 0, x: 0.3, y: 0.1, heading }];
        let lines = tracker.process(&scene.frame_set(k, &here)).unwrap();
        measured = lines[0].heading_rad.unwrap();
    }
    let limit = TrackerConfig::default().coast_max_turn_rad;
    let mut coasted = 0;
    let mut largest: f64 = 0.0;
    for k in 30..75u64 {
        let lines = tracker.process(&scene.frame_set(k, &[])).unwrap();
        let Some(line) = lines.first() else { continue };
        assert!(line.coasting);
        let off = wrap(line.heading_rad.unwrap() - measured).abs();
        largest = largest.max(off);
        assert!(off <= limit + 1e-9, "frame {k}: {off} rad from the last measured heading");
        coasted += 1;
    }
    // At the old constant turn rate it would have turned 3 rad in 1.5 s.
    assert!(coasted >= 40, "{coasted} coasted lines");
    assert!(largest > 0.1, "it does go on turning a little first: {largest}");
}

#[test]
fn a_track_seen_without_its_heading_stops_turning_as_a_coasting_one_does() {
    let mut scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    let mut tracker = scene.tracker();
    let (x, y, turn) = (0.3, 0.1, 2.0);
    // Turning in place at 2 rad/s for a second, seen whole.
    let mut last = 0.0;
    for k in 0..30u64 {
        last = wrap(turn * k as f64 / FPS);
        let robots = [Truth { robot: 0, x, y, heading: last }];
        tracker.process(&scene.frame_set(k, &robots)).unwrap();
    }
    // Then it stops, two of its tags under a cover (which also cuts a few
    // mm off the third): the one left gives its position, not its heading.
    let at = FloorPoint::new(x + 0.04 * last.cos(), y + 0.04 * last.sin());
    scene.occluders = vec![rectangle(at, last, 0.17, 0.12).to_vec()];
    let robots = [Truth { robot: 0, x, y, heading: last }];
    let mut largest: f64 = 0.0;
    let mut seen = 0;
    for k in 30..60u64 {
        let lines = tracker.process(&scene.frame_set(k, &robots)).unwrap();
        let line = lines.first().expect("a line in every frame");
        seen += usize::from(!line.cameras.is_empty());
        largest = largest.max(wrap(line.heading_rad.unwrap() - last).abs());
    }
    eprintln!("seen through one tag in {seen} of 30 frames, turned on {largest:.2} rad");
    assert!(seen >= 25, "seen through its one tag in {seen} of 30 frames");
    // Its turn dies down with `coast_turn_decay_s` (0.5 s) from the second
    // frame without a heading: about 0.07 + 0.86 rad more (measured 0.92);
    // at the measured rate it would turn 2 rad (measured 2.0 before the
    // decay).
    assert!(largest <= 1.0, "turned on {largest} rad after its heading was last seen");
}

/// Whole tags of `marker` at `centre`/`heading` inside `camera`'s image.
fn whole_tags_in_view(camera: &Camera, marker: &Marker, centre: FloorPoint, heading: f64) -> usize {
    let Marker::Strip { code, side_m, pitch_m, height_m } = marker else { return 0 };
    let n = code.len() as f64;
    let (w, h) = (camera.intrinsics.width as f64 - 0.5, camera.intrinsics.height as f64 - 0.5);
    let forward = nalgebra::Vector2::new(heading.cos(), heading.sin());
    (0..code.len())
        .filter(|&k| {
            let offset = ((n - 1.0) / 2.0 - k as f64) * pitch_m;
            let tag = FloorPoint(centre.0 + forward * offset);
            rectangle(tag, heading, *side_m, *side_m).iter().all(|corner| {
                camera
                    .plane_to_pixel(*corner, *height_m)
                    .is_some_and(|p| p.0.x >= -0.5 && p.0.y >= -0.5 && p.0.x <= w && p.0.y <= h)
            })
        })
        .count()
}

/// A robot that drives 1 s towards the image end (x = 1.98 m on the
/// marker plane) and turns in place for 5 s at `turn_rate` with its centre
/// at `park_x`: per number of whole tags in view, the worst position and
/// heading errors of its lines and the frames without one.
fn parked_at_the_edge(park_x: f64, turn_rate: f64) -> [(f64, f64, usize); 4] {
    let camera = ceiling(0.0, 0.0, 0.0);
    let scene = Scene::new(vec![camera.clone()], vec![strip("amr-01", "RGB")]);
    let marker = scene.fleet[0].marker.clone();
    let (y, drive_s) = (0.4, 1.0);
    let at = move |t: f64| {
        if t < drive_s {
            Truth { robot: 0, x: park_x - 0.8 * (drive_s - t), y, heading: 0.0 }
        } else {
            Truth { robot: 0, x: park_x, y, heading: wrap(turn_rate * (t - drive_s)) }
        }
    };
    let mut tracker = scene.tracker();
    let mut worst = [(0.0f64, 0.0f64, 0usize); 4];
    for k in 0..((drive_s + 5.0) * FPS) as u64 {
        let t = k as f64 / FPS;
        let truth = at(t);
        let lines = tracker.process(&scene.frame_set(k, &[truth])).unwrap();
        if t < drive_s {
            continue;
        }
        let centre = FloorPoint::new(truth.x, truth.y);
        let tags = whole_tags_in_view(&camera, &marker, centre, truth.heading);
        let Some(line) = line_for(&lines, "amr-01") else {
            worst[tags.min(3)].2 += 1;
            continue;
        };
        let error = position_error(line, &truth);
        let heading_error = line.heading_rad.map_or(PI, |h| wrap(h - truth.heading).abs());
        let slot = &mut worst[tags.min(3)];
        slot.0 = slot.0.max(error);
        slot.1 = slot.1.max(heading_error.to_degrees());
    }
    worst
}

#[test]
fn a_robot_parked_half_outside_the_image_turning_in_place_is_placed_by_the_tags_it_shows() {
    // Parked with its centre 6 cm inside, at and 4 cm beyond the image
    // end, turning at 0.6 and 1.25 rad/s: at 2.02 m it shows one whole tag
    // or none (the others cut) for much of each turn.
    for park_x in [1.92, 1.98, 2.02] {
        for turn_rate in [0.6, 1.25] {
            let worst = parked_at_the_edge(park_x, turn_rate);
            for (tags, (error, heading, missing)) in worst.iter().enumerate() {
                eprintln!(
                    "x {park_x} turn {turn_rate}: {tags} whole tags: worst {:.1} cm, heading {heading:.1} deg, {missing} frames without a line",
                    error * 100.0
                );
                assert_eq!(*missing, 0, "x {park_x} turn {turn_rate}: {tags} tags");
            }
            let [none, one, two, three] = worst;
            // Measured (2 px cells): 1.0, 2.1, 0.7 and 0.5 cm; before cut
            // tags gave a heading, 11 cm with none and 17 cm with one.
            assert!(none.0 <= 0.02 && one.0 <= 0.04, "{park_x} {turn_rate}: {none:?} {one:?}");
            assert!(two.0 <= 0.02 && three.0 <= 0.02, "{park_x} {turn_rate}: {two:?} {three:?}");
            // Headings, measured at most 3.8 degrees from two whole tags
            // (a tag's centroid on 2 px cells) and 3.1 from three.
            assert!(two.1 <= 4.5 && three.1 <= 3.5, "{park_x} {turn_rate}: {two:?} {three:?}");
        }
    }
}

#[test]
fn every_line_s_sigma_carries_the_calibration_s_error() {
    // A robot seen for a second: the filter's own sigma falls to about a
    // millimetre, the calibration's error (the same in every frame) stays.
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "GMC")]);
    let truth = [Truth { robot: 0, x: 0.3, y: -0.2, heading: 0.7 }];
    let last_sigma = |calibration_sigma_m: f64| {
        let config = TrackerConfig { calibration_sigma_m, ..TrackerConfig::default() };
        let mut tracker = Tracker::new(scene.rig(), config).unwrap();
        let mut sigma = f64::NAN;
        for k in 0..FPS as u64 {
            let lines = tracker.process(&scene.frame_set(k, &truth)).unwrap();
            sigma = lines[0].sigma_m;
        }
        sigma
    };
    let (alone, with) = (last_sigma(0.0), last_sigma(0.004));
    assert!(alone > 0.0 && alone < 0.002, "{alone}");
    assert!((with - alone.hypot(0.004)).abs() < 1e-9, "{with} against {alone}");
    let defaults = TrackerConfig::default().calibration_sigma_m;
    assert!((last_sigma(defaults) - alone.hypot(defaults)).abs() < 1e-9);
}

/// Mean and standard deviation.
fn spread(errors: &[f64]) -> (f64, f64) {
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<f64>() / n;
    (mean, (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt())
}

#[test]
fn a_heading_is_steadier_than_one_frame_s_yet_follows_a_turn_that_starts_dead() {
    // Driving straight for 2 s on a slant (the cells cut each frame's tags
    // differently), then turning in place at 2.5 rad/s, the issue's
    // fastest turn, for a second.
    let scene = Scene::new(vec![ceiling(0.0, 0.0, 0.0)], vec![strip("amr-01", "RGB")]);
    let (heading, speed, drive_s) = (0.3f64, 0.4, 2.0);
    let at = |t: f64| {
        let driven = speed * t.min(drive_s);
        Truth {
            robot: 0,
            x: -0.8 + driven * heading.cos(),
            y: -0.3 + driven * heading.sin(),
            heading: wrap(heading + 2.5 * (t - drive_s).max(0.0)),
        }
    };
    let mut tracker = scene.tracker();
    let (mut filtered, mut one_frame, mut turning) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..(3.0 * FPS) as u64 {
        let t = k as f64 / FPS;
        let truth = at(t);
        let set = scene.frame_set(k, &[truth]);
        let lines = tracker.process(&set).unwrap();
        let error = wrap(line_for(&lines, "amr-01").unwrap().heading_rad.unwrap() - truth.heading);
        if (0.5..drive_s).contains(&t) {
            filtered.push(error);
            // A fresh tracker's first line is that frame's measurement.
            let first = scene.tracker().process(&set).unwrap();
            one_frame.push(wrap(first[0].heading_rad.unwrap() - truth.heading));
        } else if t >= drive_s {
            turning.push(error.abs());
        }
    }
    let ((bias, steady), (single_bias, single)) = (spread(&filtered), spread(&one_frame));
    let lag = turning.iter().copied().fold(0.0, f64::max).to_degrees();
    eprintln!(
        "heading driving straight, mean / sd: filtered {:.2} / {:.2} deg, one frame {:.2} / {:.2} deg; worst while turning {lag:.2} deg",
        bias.to_degrees(), steady.to_degrees(), single_bias.to_degrees(), single.to_degrees()
    );
    assert!(single.to_degrees() > 0.2, "the cells must leave noise to filter: {single}");
    // Measured: 0.24 against 0.34 deg, 0.65 deg while turning; before the
    // measured scatter and the turn-change gate (one angular noise of 3
    // rad/s^2): 0.28 deg and 1.56 deg.
    assert!(steady < 0.8 * single, "{steady} against {single}");
    assert!(lag < 1.0, "{lag}");
}
