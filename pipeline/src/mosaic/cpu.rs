//! The CPU reference of the mosaic warp: the module contract in plain f64
//! Rust, one mosaic pixel at a time. The GPU kernel agrees with it within
//! one level per channel (tests in `gpu.rs`).

use nadir_stitching::mosaic::MosaicPixel;
use nadir_stitching::{MosaicCamera, MosaicLayout, PixelPoint};

use super::{check_frames, MosaicImage};
use crate::error::Error;
use crate::frame::YuvFrame;
use crate::video::yuv::ycbcr_to_rgb;

/// Renders the mosaic of `frames` (one per camera, in `cameras`' order)
/// into `out`, which is resized to the layout (its buffer is reused).
pub fn render_mosaic_cpu(
    layout: &MosaicLayout,
    cameras: &[MosaicCamera],
    frames: &[YuvFrame<'_>],
    out: &mut MosaicImage,
) -> Result<(), Error> {
    check_frames(cameras, frames)?;
    out.resize(layout.width_px, layout.height_px);
    for row in 0..layout.height_px {
        for col in 0..layout.width_px {
            let pixel = MosaicPixel::new(col as f64, row as f64);
            let rgba = mosaic_pixel(layout, cameras, frames, pixel);
            let i = (row as usize * layout.width_px as usize + col as usize) * 4;
            out.rgba[i..i + 4].copy_from_slice(&rgba);
        }
    }
    Ok(())
}

/// One mosaic pixel: the feathered blend of every camera that sees it.
fn mosaic_pixel(
    layout: &MosaicLayout,
    cameras: &[MosaicCamera],
    frames: &[YuvFrame<'_>],
    pixel: MosaicPixel,
) -> [u8; 4] {
    let mut weight_sum = 0.0;
    let mut yuv_sum = [0.0f64; 3];
    for (cam, frame) in cameras.iter().zip(frames) {
        let Some(raw) = cam.mosaic_to_pixel(layout, pixel) else {
            continue;
        };
        let weight = cam.border_distance_px(raw);
        if weight.is_nan() || weight <= 0.0 {
            continue;
        }
        let yuv = sample_yuv(frame, raw);
        weight_sum += weight;
        for (sum, value) in yuv_sum.iter_mut().zip(yuv) {
            *sum += weight * value;
        }
    }
    if weight_sum <= 0.0 {
        return super::BACKGROUND_RGBA;
    }
    let [y, cb, cr] = yuv_sum.map(|s| s / weight_sum);
    let [r, g, b] = ycbcr_to_rgb(y, cb, cr);
    [r, g, b, 255]
}

/// Bilinear Y, Cb, Cr of a raw pixel position, clamped to the edge
/// samples; chroma sample (i, j) sits at luma (2i + 0.5, 2j + 0.5).
pub fn sample_yuv(frame: &YuvFrame<'_>, raw: PixelPoint) -> [f64; 3] {
    let (u, v) = (raw.0.x, raw.0.y);
    let (w, h) = (frame.width as usize, frame.height as usize);
    let luma = bilinear(frame.y, frame.y_stride, w, h, u, v);
    let (uc, vc) = ((u - 0.5) * 0.5, (v - 0.5) * 0.5);
    let cb = bilinear(frame.u, frame.uv_stride, w / 2, h / 2, uc, vc);
    let cr = bilinear(frame.v, frame.uv_stride, w / 2, h / 2, uc, vc);
    [luma, cb, cr]
}

fn bilinear(plane: &[u8], stride: usize, w: usize, h: usize, x: f64, y: f64) -> f64 {
    let xc = x.clamp(0.0, (w - 1) as f64);
    let yc = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (xc.floor() as usize, yc.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (xc - x0 as f64, yc - y0 as f64);
    let at = |x: usize, y: usize| plane[y * stride + x] as f64;
    let top = at(x0, y0) + fx * (at(x1, y0) - at(x0, y0));
    let bottom = at(x0, y1) + fx * (at(x1, y1) - at(x0, y1));
    top + fy * (bottom - top)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::OwnedYuvFrame;

    #[rustfmt::skip]
    const LUMA_4X2: [u8; 8] = [
        10, 20, 30, 40,
        50, 60, 70, 80,
    ];

    #[test]
    fn bilinear_uses_pixel_centres_and_clamps_to_the_edge() {
        let mut frame = OwnedYuvFrame::filled(4, 2, [0, 100, 200]);
        frame.y.copy_from_slice(&LUMA_4X2);
        frame.u.copy_from_slice(&[100, 120]);
        let f = frame.as_frame();
        let at = |u: f64, v: f64| sample_yuv(&f, PixelPoint::new(u, v));
        assert_eq!(at(1.0, 0.0)[0], 20.0);
        assert_eq!(at(1.5, 0.5)[0], 45.0);
        assert_eq!(at(-0.5, -0.5)[0], 10.0);
        assert_eq!(at(3.5, 1.5)[0], 80.0);
        // Chroma sample 0 is centred on luma u = 0.5, sample 1 on 2.5.
        assert_eq!(at(0.5, 0.5)[1], 100.0);
        assert_eq!(at(2.5, 0.5)[1], 120.0);
        assert_eq!(at(1.5, 0.5)[1], 110.0);
        assert_eq!(at(3.4, 0.0)[1], 120.0);
        assert_eq!(at(1.5, 0.5)[2], 200.0);
    }

    #[test]
    fn strided_frames_sample_like_tight_ones() {
        let tight = OwnedYuvFrame::filled(4, 2, [0, 100, 200]);
        let mut tight = tight;
        tight.y.copy_from_slice(&LUMA_4X2);
        let mut padded_y = vec![255u8; 6 * 2];
        for r in 0..2 {
            padded_y[r * 6..r * 6 + 4].copy_from_slice(&LUMA_4X2[r * 4..r * 4 + 4]);
        }
        let padded = YuvFrame { y: &padded_y, y_stride: 6, ..tight.as_frame() };
        for (u, v) in [(0.3, 0.2), (2.9, 0.9), (3.5, 1.5)] {
            let p = PixelPoint::new(u, v);
            assert_eq!(sample_yuv(&padded, p), sample_yuv(&tight.as_frame(), p));
        }
    }
}
