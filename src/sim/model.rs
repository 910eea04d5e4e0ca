//! A scene turned into the simulator's world model: the true camera models,
//! each camera's gain and white balance, the robots' looks and
//! trajectories, and the floor, all fixed by the seed.

use std::path::Path;

use crate::sim::floor::FloorLook;
use crate::sim::motion::{Pose, Trajectory};
use crate::sim::noise::{stream_seed, Rng};
use crate::sim::robot::RobotLook;
use crate::sim::scene::{RobotSpec, Scene};
use crate::stitching::rig::{Colour, MarkerFamily};
use crate::stitching::{Camera, CameraPose, Distortion, Intrinsics, PixelPoint, WorldPoint};
use crate::Error;

/// Stream labels of [`stream_seed`], one per use of randomness.
pub(crate) mod stream {
    /// Per-camera gain and white balance.
    pub const GAIN: u64 = 1;
    /// Per-frame sensor noise.
    pub const NOISE: u64 = 2;
    /// Calibration noise of the written files.
    pub const CALIBRATION: u64 = 3;
    /// The floor's texture.
    pub const FLOOR: u64 = 4;
    /// Flicker phase.
    pub const FLICKER: u64 = 5;
}

/// One camera of the model.
#[derive(Debug, Clone)]
pub struct SimCamera {
    /// Its name.
    pub name: String,
    /// The true model the images are rendered with.
    pub camera: Camera,
    /// Normalised radius up to which the lens model opens out
    /// ([`Distortion::fold_radius`], infinite for most lenses); projections
    /// beyond it fold back and are not trusted.
    pub fold_radius: f64,
    /// Overall gain.
    pub gain: f64,
    /// R, G, B gains.
    pub white_balance: [f64; 3],
    /// Columns and rows of floor reference points written to the rig.
    pub floor_point_grid: [u32; 2],
}

impl SimCamera {
    /// The raw pixel of a world point when the camera sees it: in front,
    /// within the monotonic part of the lens, inside the image.
    pub fn pixel_if_visible(&self, point: WorldPoint) -> Option<PixelPoint> {
        let in_camera = self.camera.pose.camera_from_world * point.0;
        if in_camera.z <= 1e-9 {
            return None;
        }
        let radius = (in_camera.x / in_camera.z).hypot(in_camera.y / in_camera.z);
        if radius >= self.fold_radius {
            return None;
        }
        let pixel = self.camera.world_to_pixel(point)?;
        self.camera.intrinsics.contains(pixel).then_some(pixel)
    }

    /// The raw pixel of a world point, with points beyond the fold radius
    /// pulled in to it along their direction (they land outside the image):
    /// for bounding boxes, never for measurement.
    pub fn pixel_clamped(&self, point: WorldPoint) -> Option<[f64; 2]> {
        let in_camera = self.camera.pose.camera_from_world * point.0;
        if in_camera.z <= 1e-9 {
            return None;
        }
        let (x, y) = (in_camera.x / in_camera.z, in_camera.y / in_camera.z);
        let radius = x.hypot(y);
        let scale =
            if radius > 0.98 * self.fold_radius { 0.98 * self.fold_radius / radius } else { 1.0 };
        let pixel = self
            .camera
            .intrinsics
            .normalized_to_pixel(crate::stitching::NormalizedPoint::new(x * scale, y * scale));
        Some([pixel.0.x, pixel.0.y])
    }
}

/// One robot of the model.
#[derive(Debug, Clone)]
pub struct SimRobot {
    /// The robot as the scene describes it.
    pub spec: RobotSpec,
    /// Geometry and colours for tracing.
    pub look: RobotLook,
    /// Pose over time.
    pub trajectory: Trajectory,
}

impl SimRobot {
    /// World points that must all be inside an image for the marker to
    /// count as seen: every tag corner of a strip, 16 points on a rings
    /// marker's outer circle; at the marker height.
    pub fn marker_outline(&self, pose: &Pose) -> Vec<WorldPoint> {
        let marker = &self.spec.marker;
        let h = marker.height_m();
        let (sin, cos) = pose.heading_rad.sin_cos();
        let to_world = |x: f64, y: f64| {
            WorldPoint::new(
                pose.position_m.x + cos * x - sin * y,
                pose.position_m.y + sin * x + cos * y,
                h,
            )
        };
        match marker.family {
            MarkerFamily::Strip => {
                let n = marker.code.chars().count();
                let (s, p) = (marker.side_m(), marker.pitch_m());
                let mut points = Vec::with_capacity(4 * n);
                for i in 0..n {
                    let cx = ((n as f64 - 1.0) / 2.0 - i as f64) * p;
                    for (dx, dy) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
                        points.push(to_world(cx + dx * s, dy * s));
                    }
                }
                points
            }
            // The outer black square (a QR symbol without its quiet zone).
            MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr => {
                let half = marker.size_m() / 2.0;
                [(-half, -half), (half, -half), (half, half), (-half, half)]
                    .map(|(x, y)| to_world(x, y))
                    .to_vec()
            }
            MarkerFamily::Rings => {
                let r = marker.radius_m();
                (0..16)
                    .map(|k| {
                        let a = k as f64 * std::f64::consts::PI / 8.0;
                        to_world(r * a.cos(), r * a.sin())
                    })
                    .collect()
            }
        }
    }

    /// Tag (strip) or ring (rings: the ring's mid radius, on the +x side)
    /// centres at the marker height with their colours: where a renderer
    /// test expects each colour.
    pub fn tag_centres(&self, pose: &Pose) -> Vec<(WorldPoint, Colour)> {
        let marker = &self.spec.marker;
        let colours = marker.colours().unwrap_or_default();
        let h = marker.height_m();
        let (sin, cos) = pose.heading_rad.sin_cos();
        let at =
            |x: f64| WorldPoint::new(pose.position_m.x + cos * x, pose.position_m.y + sin * x, h);
        match marker.family {
            MarkerFamily::Strip => {
                let n = colours.len();
                let p = marker.pitch_m();
                colours
                    .iter()
                    .enumerate()
                    .map(|(i, c)| (at(((n as f64 - 1.0) / 2.0 - i as f64) * p), *c))
                    .collect()
            }
            MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr => Vec::new(),
            MarkerFamily::Rings => {
                let r = marker.radius_m();
                colours
                    .iter()
                    .enumerate()
                    .map(|(i, c)| (at(r * (5.0 - 2.0 * i as f64) / 6.0), *c))
                    .collect()
            }
        }
    }
}

/// The world model of a scene for one seed.
#[derive(Debug, Clone)]
pub struct SimModel {
    /// The scene.
    pub scene: Scene,
    /// The seed everything random derives from.
    pub seed: u64,
    /// Cameras in scene order.
    pub cameras: Vec<SimCamera>,
    /// Robots in scene order.
    pub robots: Vec<SimRobot>,
    /// The floor.
    pub floor: FloorLook,
}

impl SimModel {
    /// Builds the model of a validated scene. `origin` names the scene in errors.
    pub fn new(scene: &Scene, seed: u64, origin: &Path) -> Result<Self, Error> {
        let spread = scene.lighting.gain_spread;
        let mut cameras = Vec::with_capacity(scene.cameras.len());
        for (i, spec) in scene.cameras.iter().enumerate() {
            let lens_field = || format!("cameras[{i}] ({}).distortion", spec.name);
            // Validated counts: only a plumb_bob lens may leave them out.
            let distortion = if spec.distortion.is_empty() {
                Some(Distortion::NONE)
            } else {
                Distortion::from_coefficients(spec.lens, &spec.distortion)
            };
            let Some(distortion) = distortion else {
                return Err(Error::SceneField {
                    path: origin.to_path_buf(),
                    field: lens_field(),
                    reason: format!("lens {} takes {}", spec.lens.ros_name(), spec.lens.takes()),
                });
            };
            let intrinsics = Intrinsics {
                width: spec.size_px[0],
                height: spec.size_px[1],
                fx: spec.focal_px[0],
                fy: spec.focal_px[1],
                cx: spec.principal_px[0],
                cy: spec.principal_px[1],
                skew: 0.0,
                distortion,
            };
            let [x, y, z] = spec.position_m;
            let pose = CameraPose::looking_down_tilted(
                WorldPoint::new(x, y, z),
                spec.yaw_deg.to_radians(),
                spec.tilt_deg[0].to_radians(),
                spec.tilt_deg[1].to_radians(),
            );
            // Every pixel corner is traced: the whole image, out to its
            // outer pixel edges, must lie on the lens model's domain.
            if let Some(reason) = intrinsics.lens_domain_problem() {
                return Err(Error::SceneField {
                    path: origin.to_path_buf(),
                    field: lens_field(),
                    reason,
                });
            }
            let fold_radius = intrinsics.distortion.fold_radius();
            let mut rng = Rng::new(stream_seed(seed, &[stream::GAIN, i as u64]));
            let drawn_gain = 1.0 + rng.range(-spread, spread);
            let drawn_wb =
                [1.0 + rng.range(-spread, spread), 1.0, 1.0 + rng.range(-spread, spread)];
            cameras.push(SimCamera {
                name: spec.name.clone(),
                camera: Camera { intrinsics, pose },
                fold_radius,
                gain: spec.gain.unwrap_or(drawn_gain),
                white_balance: spec.white_balance.unwrap_or(drawn_wb),
                floor_point_grid: spec.floor_point_grid,
            });
        }
        let robots = scene
            .robots
            .iter()
            .map(|spec| SimRobot {
                spec: spec.clone(),
                look: RobotLook::new(spec),
                trajectory: Trajectory::new(&spec.path),
            })
            .collect();
        let floor = FloorLook::new(&scene.floor, stream_seed(seed, &[stream::FLOOR]));
        Ok(Self { scene: scene.clone(), seed, cameras, robots, floor })
    }

    /// Time of frame k, seconds.
    pub fn frame_time_s(&self, frame: u64) -> f64 {
        frame as f64 / self.scene.fps as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stitching::{Equidistant, LensModel};

    fn fisheye_scene(focal_px: f64) -> Scene {
        let text = format!(
            "duration_s = 1.0\nfps = 10\n[[cameras]]\nname = \"fish\"\nsize_px = [640, 480]\n\
             focal_px = [{focal_px}, {focal_px}]\nprincipal_px = [320.0, 240.0]\n\
             position_m = [2.0, 2.0, 2.5]\nlens = \"equidistant\"\n\
             distortion = [0.02, -0.007, 0.001, -0.0001]\n[[robots]]\nid = \"amr-01\"\n\
             marker = {{ family = \"strip\", code = \"RGB\" }}\n\
             path = {{ kind = \"still\", at_m = [2.0, 2.0] }}\n"
        );
        Scene::from_toml_str(&text, Path::new("fish.toml")).unwrap()
    }

    #[test]
    fn a_fisheye_camera_is_modelled_with_its_lens_and_written_with_it() {
        let model = SimModel::new(&fisheye_scene(305.0), 1, Path::new("fish.toml")).unwrap();
        let camera = &model.cameras[0];
        let want = Equidistant { k1: 0.02, k2: -0.007, k3: 0.001, k4: -0.0001 };
        assert_eq!(camera.camera.intrinsics.distortion, want.into());
        assert_eq!(camera.camera.intrinsics.distortion.model(), LensModel::Equidistant);
        assert_eq!(camera.fold_radius, f64::INFINITY);
        // 55 degrees off axis, along image +u, is inside the image (296 of
        // the 320 px from the centre to the border at f = 305).
        let off_axis = WorldPoint::new(2.0 + 2.3 * 55f64.to_radians().tan(), 2.0, 0.2);
        assert!(camera.pixel_if_visible(off_axis).is_some());
        let text = camera.camera.intrinsics.to_camera_info_string("fish");
        assert!(text.contains("distortion_model: equidistant\n"), "{text}");
        assert!(text.contains("data: [0.02, -0.007, 0.001, -0.0001]"), "{text}");
    }

    #[test]
    fn every_lens_model_renders_each_tag_where_its_model_projects_it() {
        use crate::pipeline::video::RgbImage;
        use crate::sim::render::CameraRenderer;
        use crate::sim::truth::truth_rows;
        // One 320x240 camera 1.8 m up; focal lengths that put the image
        // corners about 44 (plumb_bob), 68 (rational) and 73 degrees off axis.
        for (lens, focal_px, distortion) in [
            ("plumb_bob", 220.0, "[-0.06, 0.01, 0.0005, -0.0003, 0.0]"),
            (
                "rational_polynomial",
                160.0,
                "[0.6, 0.05, 0.0008, -0.0004, 0.0015, 0.95, 0.15, 0.006]",
            ),
            ("equidistant", 153.0, "[0.02, -0.007, 0.001, -0.0001]"),
        ] {
            let text = format!(
                "duration_s = 0.2\nfps = 10\n[floor]\nsize_m = [6.0, 5.0]\n[[cameras]]\n\
                 name = \"cam0\"\nsize_px = [320, 240]\nfocal_px = [{focal_px}, {focal_px}]\n\
                 principal_px = [161.3, 118.2]\nlens = \"{lens}\"\ndistortion = {distortion}\n\
                 position_m = [3.0, 2.5, 1.8]\ntilt_deg = [1.0, -0.5]\n\
                 [[robots]]\nid = \"a\"\nmarker = {{ family = \"strip\", code = \"RGB\", s = 0.12 }}\n\
                 body = {{ shape = \"cylinder\", radius_m = 0.26 }}\n\
                 path = {{ kind = \"still\", at_m = [3.1, 2.4], heading_deg = 30.0 }}\n\
                 [[robots]]\nid = \"b\"\nmarker = {{ family = \"strip\", code = \"CMY\", s = 0.12 }}\n\
                 body = {{ shape = \"cylinder\", radius_m = 0.26 }}\n\
                 path = {{ kind = \"still\", at_m = [2.2, 2.9], heading_deg = 100.0 }}\n\
                 [[robots]]\nid = \"c\"\nmarker = {{ family = \"strip\", code = \"BMG\", s = 0.12 }}\n\
                 body = {{ shape = \"cylinder\", radius_m = 0.26 }}\n\
                 path = {{ kind = \"still\", at_m = [4.3, 1.9], heading_deg = 0.0 }}\n"
            );
            let scene = Scene::from_toml_str(&text, Path::new("lens.toml")).unwrap();
            let model = SimModel::new(&scene, 5, Path::new("lens.toml")).unwrap();
            assert_eq!(model.cameras[0].camera.intrinsics.distortion.model_name(), lens);
            let rows = truth_rows(&model);
            let camera = &model.cameras[0];
            let mut image = RgbImage::new(1, 1);
            CameraRenderer::new(&model, 0).render_frame(0, &mut image);
            let mut checked = 0;
            for robot in &model.robots {
                let row = rows.iter().find(|r| r.frame == 0 && r.id == robot.spec.id).unwrap();
                if !row.visible_cams.contains(&"cam0".to_string()) {
                    continue;
                }
                for (centre, colour) in robot.tag_centres(&robot.trajectory.pose_at(0.0)) {
                    let pixel = camera.pixel_if_visible(centre).unwrap();
                    let rgb =
                        image.get(pixel.0.x.round() as u32, pixel.0.y.round() as u32).unwrap();
                    // The tag's hue, saturated: not its neighbour's, nor the margin.
                    let [r, g, b] = rgb.map(f64::from);
                    let (max, min) = (r.max(g).max(b), r.min(g).min(b));
                    let hue = match max {
                        m if m == r => 60.0 * ((g - b) / (max - min)).rem_euclid(6.0),
                        m if m == g => 60.0 * ((b - r) / (max - min) + 2.0),
                        _ => 60.0 * ((r - g) / (max - min) + 4.0),
                    };
                    let off_deg = (hue - colour.hue_deg()).rem_euclid(360.0);
                    assert!(
                        off_deg.min(360.0 - off_deg) <= 20.0 && (max - min) / max >= 0.6,
                        "{lens} {} {colour:?} at {pixel:?}: {rgb:?}",
                        robot.spec.id
                    );
                    checked += 1;
                }
            }
            // The fisheye and the rational lens see all three robots.
            let want = if lens == "plumb_bob" { 6 } else { 9 };
            eprintln!("{lens}: {checked} tags in place");
            assert!(checked >= want, "{lens}: {checked} tags checked");
        }
    }

    #[test]
    fn a_fisheye_that_would_see_past_90_degrees_is_refused_naming_the_field() {
        // f = 150 px: the corners would be 400 / 150 = 2.7 rad off axis.
        let err = SimModel::new(&fisheye_scene(150.0), 1, Path::new("fish.toml")).unwrap_err();
        let err = err.to_string();
        assert!(
            err.contains("fish.toml")
                && err.contains("cameras[0] (fish).distortion")
                && err.contains("90 degrees"),
            "{err}"
        );
    }
}
