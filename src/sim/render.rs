//! The renderer: one [`CameraRenderer`] per camera draws that camera's
//! frames by inverse mapping, each output pixel's ray traced into the
//! scene through the TRUE camera model (distortion included).
//!
//! Speed comes from doing the expensive things once: the ray through
//! every pixel corner (undistortion is iterative) and the static floor
//! image (concrete, tiles, tape, bright patches; anti-aliased) are
//! computed when the renderer is built. Per frame only the robots'
//! bounding boxes are traced again, then the camera response (gain,
//! white balance, vignetting, flicker) and sensor noise are applied to
//! the whole image.
//!
//! Anti-aliasing and motion blur: inside a robot's box, the surface label
//! at the four corners of each pixel is compared at the start and end of
//! the exposure; a pixel whose labels all agree is shaded once at its
//! centre, the others with n x n samples spread over the exposure's time
//! samples. Floor pixels straddling tape or joint edges are supersampled
//! the same way when the floor is built.

use crate::pipeline::video::RgbImage;
use crate::sim::model::{stream, SimModel};
use crate::sim::noise::{stream_seed, GaussianTable, Rng};
use crate::sim::robot::SHADOW_WIDTH_M;
use crate::stitching::{PixelPoint, WorldPoint};

/// Near-white that washed-out patches mix towards.
const GLARE_WHITE: f32 = 250.0;
/// Horizontal direction towards the main light, world frame.
const LIGHT_XY: [f32; 2] = [0.6, 0.8];

/// A robot at one time sample, in the form the tracer wants.
#[derive(Debug, Clone, Copy)]
struct RobotAt {
    /// Camera centre in the robot's frame.
    origin: [f32; 3],
    cos: f32,
    sin: f32,
    /// `LIGHT_XY` in the robot's frame.
    light: [f32; 2],
}

/// A robot in one frame: its time samples and its pixel box.
#[derive(Debug, Clone)]
struct RobotInFrame {
    robot: usize,
    samples: Vec<RobotAt>,
    /// Mix weight towards white of the bright patches at the robot.
    wash: f32,
    /// Pixel box, half-open: u0..u1, v0..v1.
    bbox: [usize; 4],
}

/// Renders the frames of one camera.
pub struct CameraRenderer<'m> {
    model: &'m SimModel,
    camera: usize,
    width: usize,
    height: usize,
    centre: [f32; 3],
    /// Ray directions through pixel corners, (w + 1) x (h + 1), scaled to z = -1.
    corner_rays: Vec<[f32; 3]>,
    /// The static floor, 8-bit RGB before the camera response.
    floor: Vec<u8>,
    /// Per-pixel gain: overall gain times vignetting.
    gain: Vec<f32>,
    white_balance: [f32; 3],
    flicker_phase: f64,
    noise: GaussianTable,
    /// Working buffer of the frame being drawn.
    scene_buffer: Vec<u8>,
    noise_row: Vec<f32>,
    labels: Vec<u32>,
}

impl std::fmt::Debug for CameraRenderer<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraRenderer")
            .field("camera", &self.model.cameras[self.camera].name)
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

impl<'m> CameraRenderer<'m> {
    /// Builds the renderer of camera `camera` (index into the model's cameras):
    /// rays, static floor, gain map. Costs about a second at 1280x720.
    pub fn new(model: &'m SimModel, camera: usize) -> Self {
        let sim_camera = &model.cameras[camera];
        let cam = &sim_camera.camera;
        let (width, height) = (cam.intrinsics.width as usize, cam.intrinsics.height as usize);
        let centre = cam.pose.centre_in_world().0;
        let centre = [centre.x as f32, centre.y as f32, centre.z as f32];
        let mut corner_rays = Vec::with_capacity((width + 1) * (height + 1));
        for j in 0..=height {
            for i in 0..=width {
                let ray = cam.ray_in_world(PixelPoint::new(i as f64 - 0.5, j as f64 - 0.5));
                // Every ray of a ceiling camera points down (tilt <= 30 degrees).
                let scale = -1.0 / ray.z.min(-1e-6);
                corner_rays.push([(ray.x * scale) as f32, (ray.y * scale) as f32, -1.0]);
            }
        }
        let lighting = &model.scene.lighting;
        let (cx, cy) = (cam.intrinsics.cx as f32, cam.intrinsics.cy as f32);
        let half_diagonal = ((width * width + height * height) as f32).sqrt() / 2.0;
        let mut gain = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let r = ((u as f32 - cx).hypot(v as f32 - cy) / half_diagonal).min(1.5);
                // Smooth falloff reaching `vignetting` at the corners.
                gain.push(
                    sim_camera.gain as f32
                        * (1.0 - lighting.vignetting as f32 * r * r * (0.6 + 0.4 * r * r)),
                );
            }
        }
        let flicker_phase = Rng::new(stream_seed(model.seed, &[stream::FLICKER, camera as u64]))
            .range(0.0, std::f64::consts::TAU);
        let mut renderer = Self {
            model,
            camera,
            width,
            height,
            centre,
            corner_rays,
            floor: Vec::new(),
            gain,
            white_balance: sim_camera.white_balance.map(|x| x as f32),
            flicker_phase,
            noise: GaussianTable::new(model.scene.render.noise_sigma),
            scene_buffer: vec![0; width * height * 3],
            noise_row: vec![0.0; width * 3],
            labels: Vec::new(),
        };
        renderer.floor = renderer.render_floor();
        renderer
    }

    /// Image width and height, pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width as u32, self.height as u32)
    }

    /// The scene radiance of the floor alone (no robots, no camera response, no noise).
    pub fn floor_image(&self) -> RgbImage {
        RgbImage { width: self.width as u32, height: self.height as u32, data: self.floor.clone() }
    }

    /// Draws frame `frame` (captured at this camera's time of it,
    /// [`Scene::capture_time_s`](crate::sim::Scene::capture_time_s): k / fps
    /// without a clock of its own) into `out`, which is resized as needed.
    /// The result depends only on the model (scene and seed), the camera
    /// and the frame index.
    pub fn render_frame(&mut self, frame: u64, out: &mut RgbImage) {
        let t = self.model.scene.capture_time_s(self.camera, frame);
        self.scene_buffer.copy_from_slice(&self.floor);
        let robots = self.robots_in_frame(t);
        for robot in &robots {
            let candidates: Vec<usize> =
                (0..robots.len()).filter(|&k| overlaps(&robots[k].bbox, &robot.bbox)).collect();
            self.render_box(&robots, &candidates, robot.bbox);
        }
        self.apply_camera_response(frame, t, out);
    }

    /// Rays, robot states and bounding boxes of the robots that may show in
    /// this frame at time `t`.
    fn robots_in_frame(&self, t: f64) -> Vec<RobotInFrame> {
        let render = &self.model.scene.render;
        let sim_camera = &self.model.cameras[self.camera];
        let mut out = Vec::new();
        for (index, robot) in self.model.robots.iter().enumerate() {
            let samples = if robot.trajectory.is_still() || render.exposure_s == 0.0 {
                1
            } else {
                render.time_samples as usize
            };
            let times: Vec<f64> = (0..samples)
                .map(|j| t + render.exposure_s * ((j as f64 + 0.5) / samples as f64 - 0.5))
                .collect();
            let poses: Vec<_> = times.iter().map(|&ts| robot.trajectory.pose_at(ts)).collect();
            // Bounding box of the body (and its shadow) over the exposure.
            let [hx, hy] = robot.look.half_extent_m().map(f64::from);
            let h = robot.look.height_m() as f64;
            let grow = SHADOW_WIDTH_M as f64;
            let mut bbox = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
            let mut behind = false;
            for pose in [poses[0], poses[samples / 2], poses[samples - 1]] {
                let (sin, cos) = pose.heading_rad.sin_cos();
                for (ex, ey, z) in [(hx + grow, hy + grow, 0.0), (hx, hy, h)] {
                    for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                        let (x, y) = (sx * ex, sy * ey);
                        let world = WorldPoint::new(
                            pose.position_m.x + cos * x - sin * y,
                            pose.position_m.y + sin * x + cos * y,
                            z,
                        );
                        match sim_camera.pixel_clamped(world) {
                            Some([u, v]) => {
                                bbox = [
                                    bbox[0].min(u),
                                    bbox[1].min(v),
                                    bbox[2].max(u),
                                    bbox[3].max(v),
                                ];
                            }
                            None => behind = true,
                        }
                    }
                }
            }
            if behind {
                continue;
            }
            // Two pixels of slack for the turn within the exposure and the
            // pixel footprint.
            let clip = |x: f64, hi: usize| (x.max(0.0) as usize).min(hi);
            let bbox = [
                clip((bbox[0] - 2.0).floor(), self.width),
                clip((bbox[1] - 2.0).floor(), self.height),
                clip((bbox[2] + 3.0).ceil(), self.width),
                clip((bbox[3] + 3.0).ceil(), self.height),
            ];
            if bbox[0] >= bbox[2] || bbox[1] >= bbox[3] {
                continue;
            }
            let c = self.centre;
            let samples = poses
                .iter()
                .map(|pose| {
                    let (sin, cos) = (pose.heading_rad.sin() as f32, pose.heading_rad.cos() as f32);
                    let (dx, dy) =
                        (c[0] - pose.position_m.x as f32, c[1] - pose.position_m.y as f32);
                    RobotAt {
                        origin: [dx * cos + dy * sin, -dx * sin + dy * cos, c[2]],
                        cos,
                        sin,
                        light: [
                            LIGHT_XY[0] * cos + LIGHT_XY[1] * sin,
                            -LIGHT_XY[0] * sin + LIGHT_XY[1] * cos,
                        ],
                    }
                })
                .collect();
            let centre = poses[samples_mid(poses.len())].position_m;
            out.push(RobotInFrame {
                robot: index,
                samples,
                wash: self.wash_at(centre.x as f32, centre.y as f32),
                bbox,
            });
        }
        out
    }

    /// Traces the pixels of one box against the candidate robots.
    fn render_box(&mut self, robots: &[RobotInFrame], candidates: &[usize], bbox: [usize; 4]) {
        let [u0, v0, u1, v1] = bbox;
        let (bw, bh) = (u1 - u0, v1 - v0);
        let time_samples = candidates.iter().map(|&k| robots[k].samples.len()).max().unwrap_or(1);
        let check_times: Vec<usize> =
            if time_samples > 1 { vec![0, time_samples - 1] } else { vec![0] };
        let corners = (bw + 1) * (bh + 1);
        let mut labels = std::mem::take(&mut self.labels);
        labels.clear();
        labels.resize(corners * check_times.len(), 0);
        let floor_zero = [0.0f32; 3];
        for (slot, &time) in check_times.iter().enumerate() {
            for j in 0..=bh {
                for i in 0..=bw {
                    let ray = self.corner_rays[(v0 + j) * (self.width + 1) + u0 + i];
                    labels[slot * corners + j * (bw + 1) + i] =
                        self.trace(robots, candidates, ray, time, floor_zero).1;
                }
            }
        }
        let n = self.model.scene.render.supersample.max(1) as usize;
        let mid_time = samples_mid(time_samples);
        for j in 0..bh {
            for i in 0..bw {
                let corner = |di: usize, dj: usize| (j + dj) * (bw + 1) + i + di;
                let first = labels[corner(0, 0)];
                let uniform = (0..check_times.len()).all(|slot| {
                    [corner(0, 0), corner(1, 0), corner(0, 1), corner(1, 1)]
                        .iter()
                        .all(|&c| labels[slot * corners + c] == first)
                });
                let (u, v) = (u0 + i, v0 + j);
                let pixel = (v * self.width + u) * 3;
                let floor_rgb = [0, 1, 2].map(|c| self.floor[pixel + c] as f32);
                let rays = [
                    self.corner_rays[v * (self.width + 1) + u],
                    self.corner_rays[v * (self.width + 1) + u + 1],
                    self.corner_rays[(v + 1) * (self.width + 1) + u],
                    self.corner_rays[(v + 1) * (self.width + 1) + u + 1],
                ];
                let colour = if uniform {
                    self.trace(robots, candidates, bilinear(&rays, 0.5, 0.5), mid_time, floor_rgb).0
                } else {
                    let mut sum = [0.0f32; 3];
                    for sy in 0..n {
                        for sx in 0..n {
                            let ray = bilinear(
                                &rays,
                                (sx as f32 + 0.5) / n as f32,
                                (sy as f32 + 0.5) / n as f32,
                            );
                            // Spread the time samples over the sub-pixel grid.
                            let time = (sx + sy * n + sy) % time_samples;
                            let (c, _) = self.trace(robots, candidates, ray, time, floor_rgb);
                            for k in 0..3 {
                                sum[k] += c[k];
                            }
                        }
                    }
                    sum.map(|s| s / (n * n) as f32)
                };
                for (out, value) in self.scene_buffer[pixel..pixel + 3].iter_mut().zip(colour) {
                    *out = to_u8(value);
                }
            }
        }
        self.labels = labels;
    }

    /// The colour and label seen along `ray` at time sample `time`:
    /// the nearest robot hit, else the floor (`floor_rgb`) in the robots'
    /// contact shadows. Label 0 is the floor.
    #[inline]
    fn trace(
        &self,
        robots: &[RobotInFrame],
        candidates: &[usize],
        ray: [f32; 3],
        time: usize,
        floor_rgb: [f32; 3],
    ) -> ([f32; 3], u32) {
        let mut best: Option<(f32, [f32; 3], u32)> = None;
        let mut shadow = 1.0;
        for &k in candidates {
            let robot = &robots[k];
            let at = &robot.samples[time.min(robot.samples.len() - 1)];
            let dir =
                [ray[0] * at.cos + ray[1] * at.sin, -ray[0] * at.sin + ray[1] * at.cos, ray[2]];
            let look = &self.model.robots[robot.robot].look;
            match look.trace(at.origin, dir, at.light) {
                Some(hit) => {
                    if best.is_none_or(|(t, _, _)| hit.t < t) {
                        let colour = hit.colour.map(|c| c + robot.wash * (GLARE_WHITE - c));
                        best = Some((hit.t, colour, ((robot.robot as u32 + 1) << 6) | hit.region));
                    }
                }
                None => {
                    // Rays are scaled to dz = -1: the floor is at t = origin z.
                    let t = at.origin[2];
                    shadow *=
                        look.shadow_factor(at.origin[0] + dir[0] * t, at.origin[1] + dir[1] * t);
                }
            }
        }
        match best {
            Some((_, colour, label)) => (colour, label),
            None => (floor_rgb.map(|c| c * shadow), 0),
        }
    }

    /// The static floor, anti-aliased, with the bright patches applied.
    fn render_floor(&self) -> Vec<u8> {
        let (w, h) = (self.width, self.height);
        let floor = &self.model.floor;
        let c = self.centre;
        let hit = |ray: [f32; 3]| (c[0] + ray[0] * c[2], c[1] + ray[1] * c[2]);
        let corner_labels: Vec<u8> = self
            .corner_rays
            .iter()
            .map(|&ray| {
                let (x, y) = hit(ray);
                floor.sample(x, y).1
            })
            .collect();
        let n = self.model.scene.render.supersample.max(1) as usize;
        let mut image = vec![0u8; w * h * 3];
        for v in 0..h {
            for u in 0..w {
                let idx = [
                    v * (w + 1) + u,
                    v * (w + 1) + u + 1,
                    (v + 1) * (w + 1) + u,
                    (v + 1) * (w + 1) + u + 1,
                ];
                let rays = idx.map(|i| self.corner_rays[i]);
                let (cx, cy) = hit(bilinear(&rays, 0.5, 0.5));
                let (centre_colour, label) = floor.sample(cx, cy);
                let uniform = idx.iter().all(|&i| corner_labels[i] == label);
                let colour = if uniform {
                    centre_colour
                } else {
                    let mut sum = [0.0f32; 3];
                    for sy in 0..n {
                        for sx in 0..n {
                            let (x, y) = hit(bilinear(
                                &rays,
                                (sx as f32 + 0.5) / n as f32,
                                (sy as f32 + 0.5) / n as f32,
                            ));
                            let (colour, _) = floor.sample(x, y);
                            for k in 0..3 {
                                sum[k] += colour[k];
                            }
                        }
                    }
                    sum.map(|s| s / (n * n) as f32)
                };
                let wash = self.wash_at(cx, cy);
                for k in 0..3 {
                    let washed = colour[k] + wash * (GLARE_WHITE - colour[k]);
                    image[(v * w + u) * 3 + k] = to_u8(washed);
                }
            }
        }
        image
    }

    /// Mix weight towards white of the bright patches at floor point (x, y).
    fn wash_at(&self, x: f32, y: f32) -> f32 {
        let mut weight = 0.0f32;
        for patch in &self.model.scene.lighting.patches {
            let sigma = patch.radius_m as f32 / 2.0;
            let (dx, dy) = (x - patch.centre_m[0] as f32, y - patch.centre_m[1] as f32);
            weight += patch.strength as f32 * (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp();
        }
        weight.min(1.0)
    }

    /// Gain, white balance, vignetting, flicker and noise: scene buffer -> `out`.
    fn apply_camera_response(&mut self, frame: u64, t: f64, out: &mut RgbImage) {
        let lighting = &self.model.scene.lighting;
        let flicker = 1.0
            + lighting.flicker
                * (std::f64::consts::TAU * lighting.flicker_hz * t + self.flicker_phase).sin();
        let channel_gain = self.white_balance.map(|wb| wb * flicker as f32);
        out.width = self.width as u32;
        out.height = self.height as u32;
        out.data.resize(self.width * self.height * 3, 0);
        let mut rng =
            Rng::new(stream_seed(self.model.seed, &[stream::NOISE, self.camera as u64, frame]));
        let with_noise = self.model.scene.render.noise_sigma > 0.0;
        let row_len = self.width * 3;
        for v in 0..self.height {
            if with_noise {
                self.noise.fill(&mut rng, &mut self.noise_row);
            }
            let src = &self.scene_buffer[v * row_len..(v + 1) * row_len];
            let dst = &mut out.data[v * row_len..(v + 1) * row_len];
            let gains = &self.gain[v * self.width..(v + 1) * self.width];
            for (((src, dst), noise), gain) in src
                .chunks_exact(3)
                .zip(dst.chunks_exact_mut(3))
                .zip(self.noise_row.chunks_exact(3))
                .zip(gains)
            {
                for k in 0..3 {
                    let value = src[k] as f32 * gain * channel_gain[k] + noise[k];
                    dst[k] = to_u8(value);
                }
            }
        }
    }
}

/// Rounds to the nearest 8-bit value. Float-to-int `as` saturates (and
/// maps NaN to 0), so this clamps too, without a call to `roundf`.
#[inline]
fn to_u8(value: f32) -> u8 {
    (value + 0.5) as u8
}

/// The time sample at the middle of the exposure.
fn samples_mid(samples: usize) -> usize {
    samples / 2
}

/// Whether two half-open pixel boxes intersect.
fn overlaps(a: &[usize; 4], b: &[usize; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// Bilinear interpolation between a pixel's corner rays (top-left,
/// top-right, bottom-left, bottom-right) at fractions (fx, fy).
#[inline]
fn bilinear(rays: &[[f32; 3]; 4], fx: f32, fy: f32) -> [f32; 3] {
    let mut out = [0.0; 3];
    for k in 0..3 {
        let top = rays[0][k] + fx * (rays[1][k] - rays[0][k]);
        let bottom = rays[2][k] + fx * (rays[3][k] - rays[2][k]);
        out[k] = top + fy * (bottom - top);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::Scene;
    use crate::sim::truth::truth_rows;
    use crate::stitching::rig::Colour;
    use std::path::Path;

    /// A small scene: one tilted, distorted camera close over four robots
    /// with large tags (16 px) and margins (4 px), one fast (motion blur),
    /// one with rings; gain, white balance, vignetting, flicker and noise on.
    const SMALL_SCENE: &str = r#"
duration_s = 0.6
fps = 10
[floor]
size_m = [3.0, 2.0]
tapes = [{ from_m = [0.1, 0.35], to_m = [2.9, 0.35] }]
[lighting]
gain_spread = 0.08
vignetting = 0.1
flicker = 0.03
[render]
noise_sigma = 2.0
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
[[robots]]
id = "amr-03"
marker = { family = "strip", code = "BM", s = 0.12 }
body = { shape = "cylinder", radius_m = 0.22 }
path = { kind = "circle", centre_m = [1.9, 1.45], radius_m = 0.2, speed_mps = 0.4 }
[[robots]]
id = "beacon-bot"
marker = { family = "rings", code = "GMG", r = 0.12 }
path = { kind = "still", at_m = [0.6, 0.7] }
"#;

    fn small_model(seed: u64) -> SimModel {
        let scene = Scene::from_toml_str(SMALL_SCENE, Path::new("small.toml")).unwrap();
        SimModel::new(&scene, seed, Path::new("small.toml")).unwrap()
    }

    /// HSV hue (degrees) and saturation of an 8-bit RGB pixel.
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

    fn pixel_at(image: &RgbImage, pixel: PixelPoint) -> [u8; 3] {
        image.get(pixel.0.x.round() as u32, pixel.0.y.round() as u32).unwrap()
    }

    #[test]
    fn rendered_tags_have_their_colour_where_the_true_model_projects_them() {
        let model = small_model(3);
        let rows = truth_rows(&model);
        let camera = &model.cameras[0];
        let mut renderer = CameraRenderer::new(&model, 0);
        let mut image = RgbImage::new(1, 1);
        let mut checked_tags = 0;
        let mut checked_margins = 0;
        for frame in 0..model.scene.frame_count() {
            renderer.render_frame(frame, &mut image);
            let t = model.frame_time_s(frame);
            for robot in &model.robots {
                let row = rows.iter().find(|r| r.frame == frame && r.id == robot.spec.id).unwrap();
                if !row.visible_cams.contains(&"cam0".to_string()) {
                    continue;
                }
                let pose = robot.trajectory.pose_at(t);
                for (centre, colour) in robot.tag_centres(&pose) {
                    let rgb = pixel_at(&image, camera.pixel_if_visible(centre).unwrap());
                    let (hue, saturation) = hue_saturation(rgb);
                    assert!(
                        hue_distance(hue, colour.hue_deg()) <= 20.0 && saturation >= 0.6,
                        "frame {frame} {} tag {colour:?}: rgb {rgb:?} hue {hue:.0} s {saturation:.2}",
                        robot.spec.id
                    );
                    checked_tags += 1;
                }
                // The middle of the black margin beyond each end of the strip.
                let marker = &robot.spec.marker;
                if marker.family == crate::stitching::rig::MarkerFamily::Rings {
                    continue;
                }
                let n = marker.code.len() as f64;
                let end =
                    ((n - 1.0) * marker.pitch_m() + marker.side_m()) / 2.0 + marker.side_m() / 8.0;
                let (sin, cos) = pose.heading_rad.sin_cos();
                for sign in [-1.0, 1.0] {
                    let p = WorldPoint::new(
                        pose.position_m.x + sign * end * cos,
                        pose.position_m.y + sign * end * sin,
                        marker.height_m(),
                    );
                    let rgb = pixel_at(&image, camera.pixel_if_visible(p).unwrap());
                    assert!(
                        rgb.iter().all(|&c| c < 50),
                        "frame {frame} {} margin: {rgb:?}",
                        robot.spec.id
                    );
                    checked_margins += 1;
                }
            }
        }
        // Every robot in every frame: the scene keeps them all in view.
        assert_eq!(checked_tags, 6 * (3 + 3 + 2 + 3));
        assert_eq!(checked_margins, 6 * 3 * 2);
    }

    #[test]
    fn tape_is_yellow_and_floor_is_grey() {
        let model = small_model(3);
        let camera = &model.cameras[0];
        let mut renderer = CameraRenderer::new(&model, 0);
        let mut image = RgbImage::new(1, 1);
        renderer.render_frame(0, &mut image);
        let tape =
            pixel_at(&image, camera.pixel_if_visible(WorldPoint::new(1.0, 0.35, 0.0)).unwrap());
        let (hue, saturation) = hue_saturation(tape);
        assert!(
            hue_distance(hue, Colour::Yellow.hue_deg()) <= 20.0 && saturation > 0.6,
            "{tape:?}"
        );
        let floor =
            pixel_at(&image, camera.pixel_if_visible(WorldPoint::new(0.5, 1.8, 0.0)).unwrap());
        let (_, saturation) = hue_saturation(floor);
        assert!(saturation < 0.2 && floor.iter().all(|&c| (80..180).contains(&c)), "{floor:?}");
    }

    #[test]
    fn same_seed_same_frames_other_seed_other_noise() {
        let render = |seed: u64, frame: u64| {
            let model = small_model(seed);
            let mut renderer = CameraRenderer::new(&model, 0);
            let mut image = RgbImage::new(1, 1);
            renderer.render_frame(frame, &mut image);
            image
        };
        assert_eq!(render(5, 0), render(5, 0));
        assert_eq!(render(5, 3), render(5, 3));
        let (a, b) = (render(5, 0), render(6, 0));
        let differing = a.data.iter().zip(&b.data).filter(|(x, y)| x != y).count();
        assert!(differing > a.data.len() / 2, "only {differing} values differ");
        // Same seed, consecutive frames: the noise is drawn anew per frame.
        let (c, d) = (render(5, 1), render(5, 2));
        let differing = c.data.iter().zip(&d.data).filter(|(x, y)| x != y).count();
        assert!(differing > c.data.len() / 2);
    }

    #[test]
    fn only_the_robots_boxes_change_between_frames() {
        let mut scene = Scene::from_toml_str(SMALL_SCENE, Path::new("small.toml")).unwrap();
        scene.render.noise_sigma = 0.0;
        scene.lighting.flicker = 0.0;
        let model = SimModel::new(&scene, 1, Path::new("small.toml")).unwrap();
        let mut renderer = CameraRenderer::new(&model, 0);
        let (mut a, mut b) = (RgbImage::new(1, 1), RgbImage::new(1, 1));
        renderer.render_frame(0, &mut a);
        renderer.render_frame(3, &mut b);
        let camera = &model.cameras[0];
        let robot_pixels: Vec<[f64; 2]> = [0.0, 0.3]
            .iter()
            .flat_map(|&t| model.robots.iter().map(move |r| r.trajectory.pose_at(t)))
            .filter_map(|pose| {
                camera.pixel_clamped(WorldPoint::new(pose.position_m.x, pose.position_m.y, 0.0))
            })
            .collect();
        let mut changed = 0;
        for v in 0..240u32 {
            for u in 0..320u32 {
                let near =
                    robot_pixels.iter().any(|p| (p[0] - u as f64).hypot(p[1] - v as f64) < 60.0);
                if a.get(u, v) != b.get(u, v) {
                    assert!(near, "pixel ({u}, {v}) changed far from every robot");
                    changed += 1;
                }
            }
        }
        assert!(changed > 500, "the moving robots changed only {changed} pixels");
    }

    #[test]
    fn edges_are_anti_aliased_and_blurred_along_the_motion() {
        let mut scene = Scene::from_toml_str(SMALL_SCENE, Path::new("small.toml")).unwrap();
        scene.render.noise_sigma = 0.0;
        let count_mixed = |scene: &Scene| {
            let model = SimModel::new(scene, 1, Path::new("small.toml")).unwrap();
            let mut renderer = CameraRenderer::new(&model, 0);
            let mut image = RgbImage::new(1, 1);
            renderer.render_frame(2, &mut image);
            // Pixels around the fast robot's centre that are neither tag-pure
            // nor floor: blends of cyan and black, say.
            let centre = model.robots[1].trajectory.pose_at(0.2).position_m;
            let p =
                model.cameras[0].pixel_clamped(WorldPoint::new(centre.x, centre.y, 0.2)).unwrap();
            let mut mixed = 0;
            for v in (p[1] as u32 - 25)..(p[1] as u32 + 25) {
                for u in (p[0] as u32 - 40)..(p[0] as u32 + 40) {
                    let rgb = image.get(u, v).unwrap();
                    let (_, s) = hue_saturation(rgb);
                    let max = *rgb.iter().max().unwrap();
                    if (0.15..0.6).contains(&s) && max > 40 {
                        mixed += 1;
                    }
                }
            }
            mixed
        };
        scene.render.exposure_s = 0.0;
        scene.render.supersample = 1;
        let aliased = count_mixed(&scene);
        scene.render.supersample = 4;
        let anti_aliased = count_mixed(&scene);
        scene.render.exposure_s = 0.1;
        let blurred = count_mixed(&scene);
        assert!(anti_aliased > aliased, "{anti_aliased} vs {aliased}");
        assert!(blurred > anti_aliased + 20, "{blurred} vs {anti_aliased}");
    }
}
