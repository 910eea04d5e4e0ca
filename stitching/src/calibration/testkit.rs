//! Test helpers shared by the geometry tests: a deterministic RNG and
//! simulated ceiling cameras with their floor reference points.

use crate::camera::{Camera, CameraPose, Equidistant, Intrinsics, PlumbBob};
use crate::points::{PixelPoint, WorldPoint};
use crate::rig::FloorReference;

/// SplitMix64 (Steele, Lea, Flood 2014): tiny, deterministic, good enough
/// for Monte-Carlo noise in tests.
pub(crate) struct SplitMix64(u64);

impl SplitMix64 {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller).
    pub(crate) fn gaussian(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A 1280x720 lens with focal length 700 px and radial distortion `k1`
/// (k2 = -0.3 k1, which keeps the lens monotonic to the corners even at
/// k1 = -0.3; small tangential terms).
pub(crate) fn lens_1280x720(k1: f64) -> Intrinsics {
    Intrinsics {
        width: 1280,
        height: 720,
        fx: 700.0,
        fy: 700.0,
        cx: 641.3,
        cy: 358.2,
        skew: 0.0,
        distortion: PlumbBob { k1, k2: -0.3 * k1, p1: 0.0004, p2: -0.0003, k3: 0.0 }.into(),
    }
}

/// A 1280x960 equidistant fisheye of about 147 degrees diagonal field of
/// view (f = 611 px; the lens of `tests/lens_reference.rs`) with first
/// radial coefficient `k1`.
pub(crate) fn fisheye_1280x960(k1: f64) -> Intrinsics {
    Intrinsics {
        width: 1280,
        height: 960,
        fx: 611.4,
        fy: 610.9,
        cx: 642.3,
        cy: 477.8,
        skew: 0.0,
        distortion: Equidistant { k1, k2: -0.0074, k3: 0.0011, k4: -0.00013 }.into(),
    }
}

/// A ceiling camera `height_m` above the floor, slightly yawed and tilted.
pub(crate) fn ceiling_camera(intrinsics: Intrinsics, height_m: f64) -> Camera {
    Camera {
        intrinsics,
        pose: CameraPose::looking_down_tilted(
            WorldPoint::new(2.1, 1.4, height_m),
            0.3,
            0.04,
            -0.03,
        ),
    }
}

/// Floor points on a `cols` x `rows` grid of image positions spanning
/// `margin`..`1 - margin` of the image, seen by `camera`: world positions
/// exact, pixels with Gaussian noise of `noise_px` per axis.
pub(crate) fn grid_floor_points(
    camera: &Camera,
    cols: usize,
    rows: usize,
    margin: f64,
    noise_px: f64,
    rng: &mut SplitMix64,
) -> Vec<FloorReference> {
    let (w, h) = (camera.intrinsics.width as f64, camera.intrinsics.height as f64);
    let mut points = Vec::new();
    for row in 0..rows {
        for col in 0..cols {
            let fu = margin + (1.0 - 2.0 * margin) * col as f64 / (cols - 1) as f64;
            let fv = margin + (1.0 - 2.0 * margin) * row as f64 / (rows - 1) as f64;
            let pixel = PixelPoint::new(fu * (w - 1.0), fv * (h - 1.0));
            let world = camera.pixel_to_plane(pixel, 0.0).expect("grid pixel sees the floor");
            let exact = camera.world_to_pixel(world.at_height(0.0)).expect("in front");
            let noisy = PixelPoint::new(
                exact.0.x + noise_px * rng.gaussian(),
                exact.0.y + noise_px * rng.gaussian(),
            );
            points.push(FloorReference { world, pixel: noisy });
        }
    }
    points
}
