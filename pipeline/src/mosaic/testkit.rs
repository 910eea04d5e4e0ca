//! Test support: the shared GPU context, cameras, synthetic frames made by
//! projecting a floor pattern through the camera model, and the GPU-vs-CPU
//! comparison.

use std::sync::OnceLock;

use nadir_stitching::camera::{CameraPose, Distortion, Intrinsics, PlumbBob};
use nadir_stitching::{Camera, FloorPoint, PixelPoint, WorldPoint};

use crate::frame::OwnedYuvFrame;
#[cfg(feature = "gpu")]
use crate::gpu::GpuContext;
use crate::video::{RgbImage, Yuv420Image};

/// One device for every test in the process (lavapipe is slow to open).
#[cfg(feature = "gpu")]
pub fn gpu() -> &'static GpuContext {
    static CONTEXT: OnceLock<GpuContext> = OnceLock::new();
    CONTEXT.get_or_init(|| match GpuContext::new() {
        Ok(context) => context,
        Err(error) => panic!("mosaic GPU tests need an adapter (lavapipe will do): {error}"),
    })
}

/// A ceiling camera at `centre` looking down with yaw and small tilts.
pub fn camera(
    centre: [f64; 3],
    yaw_rad: f64,
    tilt_rad: [f64; 2],
    size: [u32; 2],
    focal_px: f64,
    distortion: impl Into<Distortion>,
) -> Camera {
    let intrinsics = Intrinsics {
        width: size[0],
        height: size[1],
        fx: focal_px,
        fy: focal_px * 1.003,
        cx: size[0] as f64 / 2.0 - 0.7,
        cy: size[1] as f64 / 2.0 + 1.3,
        skew: 0.0,
        distortion: distortion.into(),
    };
    let centre = WorldPoint::new(centre[0], centre[1], centre[2]);
    let pose = CameraPose::looking_down_tilted(centre, yaw_rad, tilt_rad[0], tilt_rad[1]);
    Camera { intrinsics, pose }
}

/// A mild barrel lens.
pub fn barrel() -> PlumbBob {
    PlumbBob { k1: -0.08, k2: 0.012, p1: 0.0006, p2: -0.0004, k3: 0.0 }
}

/// The floor as a map: 0.5 m tiles in two greys with dark joints, a
/// darker area outside the 6 m x 4.5 m working area, and palette squares
/// (markers.md) at known spots so that misplacement shows.
pub fn floor_pattern(p: FloorPoint) -> [u8; 3] {
    let (x, y) = (p.0.x, p.0.y);
    let squares: [((f64, f64), [u8; 3]); 6] = [
        ((0.5, 0.5), [220, 35, 35]),
        ((3.0, 2.25), [220, 220, 35]),
        ((5.5, 0.5), [35, 180, 35]),
        ((5.5, 4.0), [35, 200, 200]),
        ((0.5, 4.0), [35, 35, 220]),
        ((2.95, 1.2), [200, 35, 200]),
    ];
    for ((cx, cy), colour) in squares {
        if (x - cx).abs() <= 0.15 && (y - cy).abs() <= 0.15 {
            return colour;
        }
    }
    let inside = (0.0..=6.0).contains(&x) && (0.0..=4.5).contains(&y);
    let joint = |v: f64| (v / 0.5 - (v / 0.5).round()).abs() * 0.5 < 0.006;
    if joint(x) || joint(y) {
        return if inside { [60, 60, 60] } else { [30, 30, 30] };
    }
    let checker = ((x / 0.5).floor() + (y / 0.5).floor()).rem_euclid(2.0) == 0.0;
    match (inside, checker) {
        (true, true) => [170, 165, 155],
        (true, false) => [135, 130, 125],
        (false, _) => [80, 78, 75],
    }
}

/// The frame `camera` records of a floor coloured by `floor`: each pixel
/// centre's ray meets the floor (the full lens model), BT.601 4:2:0.
pub fn render_frame(camera: &Camera, floor: impl Fn(FloorPoint) -> [u8; 3]) -> OwnedYuvFrame {
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let mut rgb = RgbImage::new(w, h);
    for v in 0..h {
        for u in 0..w {
            let colour = camera
                .pixel_to_plane(PixelPoint::new(u as f64, v as f64), 0.0)
                .map_or([0, 0, 0], &floor);
            let i = (v as usize * w as usize + u as usize) * 3;
            rgb.data[i..i + 3].copy_from_slice(&colour);
        }
    }
    let yuv = Yuv420Image::from_rgb_bt601(&rgb).expect("test cameras have even sizes");
    OwnedYuvFrame { width: w, height: h, y: yuv.y, u: yuv.u, v: yuv.v }
}

/// A frame of pseudo-random bytes (xorshift from `seed`): the steepest
/// gradients bilinear sampling can meet.
pub fn noise_frame(width: u32, height: u32, seed: u64) -> OwnedYuvFrame {
    let mut state = seed | 1;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 24) as u8
    };
    let mut frame = OwnedYuvFrame::filled(width, height, [0, 0, 0]);
    for byte in frame.y.iter_mut().chain(frame.u.iter_mut()).chain(frame.v.iter_mut()) {
        *byte = next();
    }
    frame
}
