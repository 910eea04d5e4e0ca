//! Per-camera clocks: each camera captures its frames at its own rate
//! from its own start (`cameras[].fps`, `cameras[].time_offset_s`), and
//! its video's PTS say when, on one clock shared by the rig's files.
//!
//! - Camera c's frame k is captured at scene time
//!   `time_offset_s + k / fps`; it renders `round(duration_s * fps)`
//!   frames.
//! - PTS: the capture time less [`Scene::pts_zero_s`] (0, or the earliest
//!   capture when a camera starts before t = 0: MP4 has no negative
//!   times), in ticks of 1/fps when that is exact, else of a 90 kHz-based
//!   time base (whole ticks per frame; the start rounded to ~5 us). The
//!   runner puts files on the earliest one's origin, so only the
//!   differences between cameras reach the poses.
//! - The reference camera (the highest frame rate, ties the first) paces
//!   `truth.csv`, as the fastest camera paces the runner's frame sets.

use crate::sim::scene::Scene;

/// The MPEG clock, ticks per second: a sub-frame start is counted in it.
const FINE_CLOCK_HZ: u64 = 90_000;

/// How a camera's video is stamped: the time base and frame 0's pts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PtsPlan {
    /// Ticks per second of the time base (a multiple of the camera's fps).
    pub timescale: u32,
    /// Frame 0's pts, ticks.
    pub first_pts: u64,
}

impl Scene {
    /// Camera `camera`'s frame rate: its own, else the scene's.
    pub fn camera_fps(&self, camera: usize) -> u32 {
        self.cameras.get(camera).and_then(|c| c.fps).unwrap_or(self.fps)
    }

    /// Camera `camera`'s clock offset, seconds (0 for a camera out of range).
    pub fn camera_time_offset_s(&self, camera: usize) -> f64 {
        self.cameras.get(camera).map_or(0.0, |c| c.time_offset_s)
    }

    /// Frames camera `camera` renders: `round(duration_s * fps)`.
    pub fn camera_frame_count(&self, camera: usize) -> u64 {
        (self.duration_s * self.camera_fps(camera) as f64).round().max(0.0) as u64
    }

    /// Scene time at which camera `camera` captures its frame `frame`.
    pub fn capture_time_s(&self, camera: usize, frame: u64) -> f64 {
        let fps = self.camera_fps(camera).max(1) as f64;
        let offset = self.camera_time_offset_s(camera);
        // Written so that a camera without an offset gets exactly k / fps.
        if offset == 0.0 {
            frame as f64 / fps
        } else {
            offset + frame as f64 / fps
        }
    }

    /// The camera that paces the truth: the highest frame rate, ties the
    /// first in scene order.
    pub fn reference_camera(&self) -> usize {
        let mut best = 0;
        for camera in 1..self.cameras.len() {
            if self.camera_fps(camera) > self.camera_fps(best) {
                best = camera;
            }
        }
        best
    }

    /// The shared clock's zero in scene time: 0, or the earliest first
    /// capture when a camera starts before t = 0.
    pub fn pts_zero_s(&self) -> f64 {
        (0..self.cameras.len()).map(|c| self.camera_time_offset_s(c)).fold(0.0, f64::min)
    }

    /// Time base and first pts of camera `camera`'s video.
    pub fn pts_plan(&self, camera: usize) -> PtsPlan {
        let fps = u64::from(self.camera_fps(camera).max(1));
        let start_s = self.camera_time_offset_s(camera) - self.pts_zero_s();
        let frames = start_s * fps as f64;
        if (frames - frames.round()).abs() < 1e-6 {
            // A whole number of frames late (none, by default): 1/fps, as
            // a camera without a clock of its own.
            return PtsPlan { timescale: fps as u32, first_pts: frames.round().max(0.0) as u64 };
        }
        // The smallest multiple of fps that the MPEG clock divides; fps is at
        // most 1000 (validated), so this stays below 2^31.
        let timescale = lcm(fps, FINE_CLOCK_HZ);
        PtsPlan {
            timescale: timescale as u32,
            first_pts: (start_s * timescale as f64).round().max(0.0) as u64,
        }
    }
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

fn lcm(a: u64, b: u64) -> u64 {
    a / gcd(a, b) * b
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    fn two_cameras(extra0: &str, extra1: &str) -> Scene {
        let camera = |name: &str, x: f64, extra: &str| {
            format!(
                "[[cameras]]\nname = \"{name}\"\nsize_px = [320, 240]\nfocal_px = [200.0, 200.0]\nprincipal_px = [160.0, 120.0]\nposition_m = [{x}, 1.0, 3.0]\n{extra}\n"
            )
        };
        let text = format!(
            "duration_s = 2.0\nfps = 30\n{}{}",
            camera("a", 1.0, extra0),
            camera("b", 3.0, extra1)
        );
        Scene::from_toml_str(&text, Path::new("timing.toml")).unwrap()
    }

    #[test]
    fn cameras_without_clocks_of_their_own_keep_the_scene_timing() {
        let scene = two_cameras("", "");
        assert_eq!(scene.reference_camera(), 0);
        assert_eq!(scene.pts_zero_s(), 0.0);
        for camera in 0..2 {
            assert_eq!(scene.camera_frame_count(camera), scene.frame_count());
            assert_eq!(scene.pts_plan(camera), PtsPlan { timescale: 30, first_pts: 0 });
            for k in [0, 1, 7, 59] {
                assert_eq!(scene.capture_time_s(camera, k), k as f64 / 30.0);
            }
        }
    }

    #[test]
    fn the_default_scene_is_stamped_as_before() {
        // 1/fps from 0: the writer's settings, and so its bytes, unchanged.
        let scene = Scene::default_scene();
        for camera in 0..scene.cameras.len() {
            assert_eq!(scene.pts_plan(camera), PtsPlan { timescale: scene.fps, first_pts: 0 });
            assert_eq!(scene.camera_frame_count(camera), scene.frame_count());
        }
    }

    #[test]
    fn offsets_and_rates_give_capture_times_frame_counts_and_pts() {
        let scene = two_cameras("fps = 25", "time_offset_s = 0.0166667");
        assert_eq!(scene.camera_frame_count(0), 50);
        assert_eq!(scene.camera_frame_count(1), 60);
        assert_eq!(scene.reference_camera(), 1, "30 fps beats 25");
        assert_eq!(scene.pts_plan(0), PtsPlan { timescale: 25, first_pts: 0 });
        // Half a 30 fps frame: 1500 ticks of 90 kHz.
        assert_eq!(scene.pts_plan(1), PtsPlan { timescale: 90_000, first_pts: 1500 });
        assert!((scene.capture_time_s(1, 3) - (0.0166667 + 0.1)).abs() < 1e-12);

        // A camera before t = 0 moves the clock's zero: no negative pts.
        let scene = two_cameras("time_offset_s = -0.25", "time_offset_s = 0.01");
        assert_eq!(scene.pts_zero_s(), -0.25);
        assert_eq!(scene.pts_plan(0), PtsPlan { timescale: 30, first_pts: 0 });
        assert_eq!(scene.pts_plan(1), PtsPlan { timescale: 90_000, first_pts: 23_400 });
        // Whole frames late stay in 1/fps.
        let scene = two_cameras("", "time_offset_s = 0.5");
        assert_eq!(scene.pts_plan(1), PtsPlan { timescale: 30, first_pts: 15 });
        // A rate the MPEG clock does not divide: the time base grows to fit it.
        let scene = two_cameras("fps = 7, time_offset_s = 0.01".replace(", ", "\n").as_str(), "");
        assert_eq!(scene.pts_plan(0).timescale, 630_000);
    }
}
