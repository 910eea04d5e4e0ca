//! The mosaic warp through a table computed once per calibration: for
//! every output sample (luma at full, chroma at half resolution) the
//! cameras that see it, where (integer pixel and 1/256 fractions) and how
//! much (feather weights in 1/256 that sum to 256). A frame set's warp is
//! then a gather straight from the decoders' YUV 4:2:0 planes, in integer
//! arithmetic, into a YUV 4:2:0 mosaic ready for the encoder.
//!
//! Contract (the GPU kernel computes the same integers):
//! - geometry: output luma sample (col, row) is mosaic pixel (col, row)
//!   ([`MosaicLayout::pixel_to_floor`]); chroma sample (i, j) is centred on
//!   mosaic pixel (2i + 0.5, 2j + 0.5), and reads the cameras' chroma
//!   planes at ((u - 0.5) / 2, (v - 0.5) / 2) of raw pixel (u, v);
//! - feathering: a camera's weight is its
//!   [`MosaicCamera::border_distance_px`] capped at [`FEATHER_PX`]; the two
//!   largest are kept and normalised to 256;
//! - sampling: bilinear with 8-bit fractions, clamped to the edge samples;
//! - gain: luma `16 + g (Y - 16)` and chroma `C + o` per camera
//!   ([`CameraGains`]), before the blend;
//! - a sample no camera sees is the shaded background ([`background`]).

use nadir_stitching::mosaic::MosaicPixel;
use nadir_stitching::{MosaicCamera, MosaicLayout, PixelPoint};

use crate::error::Error;
use crate::frame::{OwnedYuvFrame, YuvFrame};

/// Feather width: a camera's weight rises over this many pixels from its
/// image border, so overlaps blend over about this width.
pub const FEATHER_PX: f64 = 48.0;

/// One camera's contribution to an output sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tap {
    /// Camera index in the table's camera list.
    pub camera: u8,
    /// Weight in 1/256; the taps of a sample sum to 256 (0: unused tap).
    pub weight: u16,
    /// Integer sample column (the left of the bilinear pair).
    pub x: u16,
    /// Integer sample row (the top of the bilinear pair).
    pub y: u16,
    /// Fraction towards the right sample, 1/256.
    pub fx: u8,
    /// Fraction towards the lower sample, 1/256.
    pub fy: u8,
}

/// The taps per output sample: the two cameras that see it most.
pub const TAPS: usize = 2;

/// The precomputed warp of one rig into one mosaic layout.
#[derive(Debug, Clone, PartialEq)]
pub struct WarpTable {
    /// Output width and height, luma samples (even).
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Each camera's image size (the planes the taps index).
    pub camera_sizes: Vec<(u32, u32)>,
    /// Luma: `TAPS` taps per sample, rows top to bottom.
    pub luma: Vec<[Tap; TAPS]>,
    /// Chroma: `TAPS` taps per chroma sample (width / 2 x height / 2).
    pub chroma: Vec<[Tap; TAPS]>,
}

/// Per-camera colour corrections, measured in the overlaps
/// ([`GainEstimate`]): luma gain in 1/256, chroma offsets in levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraGains {
    /// Luma gain about black (16), 1/256: 256 is no change.
    pub luma_q8: u16,
    /// Cb offset, levels.
    pub cb: i8,
    /// Cr offset, levels.
    pub cr: i8,
}

impl Default for CameraGains {
    fn default() -> Self {
        Self { luma_q8: 256, cb: 0, cr: 0 }
    }
}

/// The shade of floor no camera sees: a dim grey checker of 8-pixel
/// squares (plainly not floor, and not black noise an encoder wastes bits
/// on); (Y, Cb, Cr) of luma sample (col, row).
pub fn background(col: u32, row: u32) -> u8 {
    if ((col / 8) + (row / 8)) % 2 == 0 {
        40
    } else {
        48
    }
}

impl WarpTable {
    /// Computes the table of `cameras` into `layout` (its size rounded up
    /// to even for 4:2:0). At most 255 cameras.
    pub fn new(layout: &MosaicLayout, cameras: &[MosaicCamera]) -> Result<Self, Error> {
        if cameras.is_empty() || cameras.len() > 255 {
            let reason = format!("{} cameras: a mosaic takes 1 to 255", cameras.len());
            return Err(Error::Mosaic { reason });
        }
        for cam in cameras {
            let (w, h) = (cam.width_px(), cam.height_px());
            if w % 2 == 1 || h % 2 == 1 || w > u16::MAX as u32 || h > u16::MAX as u32 {
                return Err(Error::Mosaic {
                    reason: format!(
                        "camera {:?}: image size {w}x{h} is not even (yuv420p) or too large",
                        cam.camera_name()
                    ),
                });
            }
        }
        let (width, height) =
            (layout.width_px.next_multiple_of(2), layout.height_px.next_multiple_of(2));
        let luma = grid(width, height, |col, row| {
            taps(layout, cameras, MosaicPixel::new(col as f64, row as f64), false)
        });
        let chroma = grid(width / 2, height / 2, |i, j| {
            let pixel = MosaicPixel::new(2.0 * i as f64 + 0.5, 2.0 * j as f64 + 0.5);
            taps(layout, cameras, pixel, true)
        });
        let camera_sizes = cameras.iter().map(|c| (c.width_px(), c.height_px())).collect();
        Ok(Self { width, height, camera_sizes, luma, chroma })
    }

    /// Warps one frame set (`frames[c]` for the table's camera `c`, `None`
    /// for a camera without a frame this time: its share goes to the
    /// other tap, or the background) into `out`.
    pub fn warp(
        &self,
        frames: &[Option<YuvFrame<'_>>],
        gains: &[CameraGains],
        out: &mut OwnedYuvFrame,
    ) -> Result<(), Error> {
        self.check(frames)?;
        let (w, h) = (self.width as usize, self.height as usize);
        out.width = self.width;
        out.height = self.height;
        out.y.resize(w * h, 0);
        out.u.resize(w * h / 4, 0);
        out.v.resize(w * h / 4, 0);
        let gain = |c: usize| gains.get(c).copied().unwrap_or_default();
        for (index, (taps, y)) in self.luma.iter().zip(out.y.iter_mut()).enumerate() {
            *y = blend(taps, frames, Plane::Y, |c, v| luma_gain(gain(c), v))
                .unwrap_or_else(|| background((index % w) as u32, (index / w) as u32));
        }
        for ((taps, u), v) in self.chroma.iter().zip(out.u.iter_mut()).zip(out.v.iter_mut()) {
            *u = blend(taps, frames, Plane::U, |c, v| chroma_offset(gain(c).cb, v)).unwrap_or(128);
            *v = blend(taps, frames, Plane::V, |c, v| chroma_offset(gain(c).cr, v)).unwrap_or(128);
        }
        Ok(())
    }

    /// Each present frame has its camera's size and valid planes.
    fn check(&self, frames: &[Option<YuvFrame<'_>>]) -> Result<(), Error> {
        if frames.len() != self.camera_sizes.len() {
            let reason = format!("{} frames for {} cameras", frames.len(), self.camera_sizes.len());
            return Err(Error::Mosaic { reason });
        }
        for (camera, (frame, &size)) in frames.iter().zip(&self.camera_sizes).enumerate() {
            let Some(frame) = frame else { continue };
            let name = || format!("#{camera} of the mosaic");
            if (frame.width, frame.height) != size {
                let got = (frame.width, frame.height);
                return Err(Error::ImageSize { camera: name(), got, expected: size });
            }
            frame.validate().map_err(|fault| Error::Frame { camera: name(), fault })?;
        }
        Ok(())
    }

    /// The luma samples on a camera's footprint border (the camera sees the
    /// sample but not a 4-neighbour) and on the seams (the heaviest camera
    /// changes to the next sample): (sample index, camera), rig order of
    /// the table's cameras. For drawing footprints and seams.
    pub fn outlines(&self) -> Vec<(usize, u8)> {
        let (w, h) = (self.width as usize, self.height as usize);
        let sees = |index: usize, camera: u8| {
            self.luma[index].iter().any(|t| t.weight > 0 && t.camera == camera)
        };
        let mut out = Vec::new();
        for row in 0..h {
            for col in 0..w {
                let index = row * w + col;
                let neighbours = [
                    (col > 0).then(|| index - 1),
                    (col + 1 < w).then(|| index + 1),
                    (row > 0).then(|| index - w),
                    (row + 1 < h).then(|| index + w),
                ];
                for tap in self.luma[index].iter().filter(|t| t.weight > 0) {
                    let border = neighbours.iter().any(|n| n.is_none_or(|n| !sees(n, tap.camera)));
                    let seam = tap.weight > 0
                        && self.luma[index][0].camera == tap.camera
                        && neighbours.iter().flatten().any(|&n| {
                            let first = self.luma[n][0];
                            first.weight > 0 && first.camera < tap.camera
                        });
                    if border || seam {
                        out.push((index, tap.camera));
                        break;
                    }
                }
            }
        }
        out
    }

    /// Measures, on one frame set, each camera's luma and chroma against
    /// its neighbours' in the overlaps: the sums [`GainEstimate::solve`]
    /// turns into gains.
    pub fn measure_overlaps(&self, frames: &[Option<YuvFrame<'_>>]) -> Result<GainEstimate, Error> {
        self.check(frames)?;
        let mut estimate = GainEstimate::new(self.camera_sizes.len());
        // Every other sample in each direction is plenty for a mean.
        for (index, taps) in self.luma.iter().enumerate().filter(|(i, _)| i % 2 == 0) {
            if (index / self.width as usize) % 2 == 1 {
                continue;
            }
            if let Some(pair) = overlap(taps, frames, Plane::Y) {
                estimate.add(0, pair);
            }
        }
        for taps in &self.chroma {
            if let Some(pair) = overlap(taps, frames, Plane::U) {
                estimate.add(1, pair);
            }
            if let Some(pair) = overlap(taps, frames, Plane::V) {
                estimate.add(2, pair);
            }
        }
        Ok(estimate)
    }
}

/// Fills a grid of `width` x `height` samples by `f(col, row)`.
fn grid<T>(width: u32, height: u32, f: impl Fn(u32, u32) -> T) -> Vec<T> {
    (0..height)
        .flat_map(|row| (0..width).map(move |col| (col, row)))
        .map(|(c, r)| f(c, r))
        .collect()
}

/// The taps of one output sample at mosaic pixel `pixel`, in the luma
/// planes or (`chroma`) the chroma planes.
fn taps(
    layout: &MosaicLayout,
    cameras: &[MosaicCamera],
    pixel: MosaicPixel,
    chroma: bool,
) -> [Tap; TAPS] {
    let mut seen: Vec<(f64, usize, PixelPoint)> = Vec::with_capacity(cameras.len());
    for (camera, cam) in cameras.iter().enumerate() {
        let Some(raw) = cam.mosaic_to_pixel(layout, pixel) else { continue };
        let weight = cam.border_distance_px(raw).min(FEATHER_PX);
        if weight.is_nan() || weight <= 0.0 {
            continue;
        }
        seen.push((weight, camera, raw));
    }
    // The two heaviest, ties by camera order, so the table is deterministic.
    seen.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    seen.truncate(TAPS);
    let total: f64 = seen.iter().map(|s| s.0).sum();
    let mut out = [Tap::default(); TAPS];
    let mut given = 0u16;
    for (slot, &(weight, camera, raw)) in seen.iter().enumerate() {
        // Weights sum to exactly 256: the last takes the rest.
        let share = if slot + 1 == seen.len() {
            256 - given
        } else {
            ((weight / total * 256.0).round() as u16).min(256 - given)
        };
        given += share;
        let cam = &cameras[camera];
        out[slot] = if chroma {
            let at = PixelPoint::new((raw.0.x - 0.5) * 0.5, (raw.0.y - 0.5) * 0.5);
            bilinear_tap(camera as u8, share, at, cam.width_px() / 2, cam.height_px() / 2)
        } else {
            bilinear_tap(camera as u8, share, raw, cam.width_px(), cam.height_px())
        };
    }
    out
}

/// Which plane of a frame a sample reads.
#[derive(Debug, Clone, Copy)]
enum Plane {
    Y,
    U,
    V,
}

impl Plane {
    /// The plane's bytes, stride, width and height.
    fn of<'a>(self, frame: &YuvFrame<'a>) -> (&'a [u8], usize, u32, u32) {
        let (w, h) = (frame.width / 2, frame.height / 2);
        match self {
            Plane::Y => (frame.y, frame.y_stride, frame.width, frame.height),
            Plane::U => (frame.u, frame.uv_stride, w, h),
            Plane::V => (frame.v, frame.uv_stride, w, h),
        }
    }
}

/// The bilinear tap at plane position `at` of a `w` x `h` plane, clamped
/// to the edge samples.
fn bilinear_tap(camera: u8, weight: u16, at: PixelPoint, w: u32, h: u32) -> Tap {
    let split = |v: f64, n: u32| -> (u16, u8) {
        let v = v.clamp(0.0, (n - 1) as f64);
        let whole = v.floor();
        let frac = ((v - whole) * 256.0).round() as u32;
        // A fraction that rounds to 256 is the next sample, exactly.
        let (whole, frac) = if frac == 256 { (whole + 1.0, 0) } else { (whole, frac) };
        ((whole as u32).min(n - 1) as u16, frac as u8)
    };
    let (x, fx) = split(at.0.x, w);
    let (y, fy) = split(at.0.y, h);
    Tap { camera, weight, x, y, fx, fy }
}

/// The bilinear sample of a tap, in 1/256 levels.
#[inline]
fn sample_q8(plane: &[u8], stride: usize, width: u32, height: u32, tap: &Tap) -> u32 {
    let (x, y) = (tap.x as usize, tap.y as usize);
    let x1 = if (tap.x as u32) + 1 < width { x + 1 } else { x };
    let y1 = if (tap.y as u32) + 1 < height { y + 1 } else { y };
    let (fx, fy) = (tap.fx as u32, tap.fy as u32);
    let at = |x: usize, y: usize| plane[y * stride + x] as u32;
    let top = at(x, y) * (256 - fx) + at(x1, y) * fx;
    let bottom = at(x, y1) * (256 - fx) + at(x1, y1) * fx;
    (top * (256 - fy) + bottom * fy + 128) >> 8
}

/// Luma through a camera's gain about black, 1/256 levels.
#[inline]
fn luma_gain(gain: CameraGains, v_q8: u32) -> u32 {
    let black = 16 * 256;
    // (65280 - 4096) * 512 fits an i32.
    let g = gain.luma_q8 as i32;
    (black + (((v_q8 as i32 - black) * g) >> 8)).clamp(0, 255 * 256) as u32
}

/// Chroma with a camera's offset, 1/256 levels.
#[inline]
fn chroma_offset(offset: i8, v_q8: u32) -> u32 {
    (v_q8 as i32 + offset as i32 * 256).clamp(0, 255 * 256) as u32
}

/// The blended value of one sample, `None` if no present camera sees it.
#[inline]
fn blend(
    taps: &[Tap; TAPS],
    frames: &[Option<YuvFrame<'_>>],
    plane: Plane,
    correct: impl Fn(usize, u32) -> u32,
) -> Option<u8> {
    let mut sum = 0u32;
    let mut weights = 0u32;
    for tap in taps.iter().filter(|t| t.weight > 0) {
        let camera = tap.camera as usize;
        let Some(frame) = &frames[camera] else { continue };
        let (data, stride, w, h) = plane.of(frame);
        let value = correct(camera, sample_q8(data, stride, w, h, tap));
        sum += value * tap.weight as u32;
        weights += tap.weight as u32;
    }
    if weights == 0 {
        return None;
    }
    // A missing camera's share goes to the others.
    Some(((sum / weights + 128) >> 8).min(255) as u8)
}

/// Both cameras' samples where two present cameras overlap, levels q8.
fn overlap(
    taps: &[Tap; TAPS],
    frames: &[Option<YuvFrame<'_>>],
    plane: Plane,
) -> Option<[(usize, u32); 2]> {
    let [a, b] = taps;
    if a.weight == 0 || b.weight == 0 {
        return None;
    }
    let sample = |tap: &Tap| -> Option<(usize, u32)> {
        let (data, stride, w, h) = plane.of(frames[tap.camera as usize].as_ref()?);
        Some((tap.camera as usize, sample_q8(data, stride, w, h, tap)))
    };
    Some([sample(a)?, sample(b)?])
}

/// Overlap statistics of one frame set: per channel and camera pair, the
/// sample count and each camera's sum there.
#[derive(Debug, Clone)]
pub struct GainEstimate {
    cameras: usize,
    /// [channel][i * cameras + j]: (count, sum of camera i, sum of camera
    /// j), i < j, sums in q8 levels.
    pairs: [Vec<(u64, f64, f64)>; 3],
}

impl GainEstimate {
    fn new(cameras: usize) -> Self {
        let empty = vec![(0, 0.0, 0.0); cameras * cameras];
        Self { cameras, pairs: [empty.clone(), empty.clone(), empty] }
    }

    fn add(&mut self, channel: usize, [(i, a), (j, b)]: [(usize, u32); 2]) {
        if i == j {
            return;
        }
        let (i, j, a, b) = if i < j { (i, j, a, b) } else { (j, i, b, a) };
        let entry = &mut self.pairs[channel][i * self.cameras + j];
        entry.0 += 1;
        entry.1 += a as f64 / 256.0;
        entry.2 += b as f64 / 256.0;
    }

    /// Per-camera gains that make overlapping cameras agree, pulled
    /// towards no change (Brown and Lowe's gain compensation: least
    /// squares of the overlap means' differences plus a prior on each
    /// gain; chroma as offsets).
    pub fn solve(&self) -> Vec<CameraGains> {
        let n = self.cameras;
        // Luma: minimise sum N_ij ((g_i m_i - 16 g_i + 16) - (g_j m_j ...))^2
        // written on (Y - 16), plus N_prior (g - 1)^2.
        let luma = solve_least_squares(n, &self.pairs[0], |m| m - 16.0, true);
        let cb = solve_least_squares(n, &self.pairs[1], |m| m, false);
        let cr = solve_least_squares(n, &self.pairs[2], |m| m, false);
        (0..n)
            .map(|c| CameraGains {
                luma_q8: (luma[c] * 256.0).round().clamp(128.0, 512.0) as u16,
                cb: cb[c].round().clamp(-40.0, 40.0) as i8,
                cr: cr[c].round().clamp(-40.0, 40.0) as i8,
            })
            .collect()
    }
}

/// Gains (`multiplicative`, on `centre`d means) or offsets solving one
/// channel's overlap least squares with a prior towards no change, as
/// Brown and Lowe weigh it: sample noise 10 levels against a gain spread
/// of 0.3 (offsets: 30 levels). A camera without overlaps keeps 1 (or 0).
fn solve_least_squares(
    n: usize,
    pairs: &[(u64, f64, f64)],
    centre: impl Fn(f64) -> f64,
    multiplicative: bool,
) -> Vec<f64> {
    let (prior, no_change) = if multiplicative {
        ((10.0f64 / 0.3).powi(2), 1.0)
    } else {
        ((10.0f64 / 30.0).powi(2), 0.0)
    };
    let mut a = nalgebra::DMatrix::<f64>::identity(n, n);
    let mut rhs = nalgebra::DVector::<f64>::from_element(n, no_change);
    for i in 0..n {
        for j in i + 1..n {
            let (count, sum_i, sum_j) = pairs[i * n + j];
            if count == 0 {
                continue;
            }
            let k = count as f64;
            let (mi, mj) = (centre(sum_i / k), centre(sum_j / k));
            for c in [i, j] {
                a[(c, c)] += k * prior;
                rhs[c] += k * prior * no_change;
            }
            if multiplicative {
                // k (g_i mi - g_j mj)^2
                a[(i, i)] += k * mi * mi;
                a[(j, j)] += k * mj * mj;
                a[(i, j)] -= k * mi * mj;
                a[(j, i)] -= k * mi * mj;
            } else {
                // k (mi + o_i - mj - o_j)^2
                let d = mi - mj;
                a[(i, i)] += k;
                a[(j, j)] += k;
                a[(i, j)] -= k;
                a[(j, i)] -= k;
                rhs[i] -= k * d;
                rhs[j] += k * d;
            }
        }
    }
    match a.lu().solve(&rhs) {
        Some(x) if x.iter().all(|v| v.is_finite()) => x.iter().copied().collect(),
        _ => vec![no_change; n],
    }
}

#[cfg(test)]
mod tests {
    use nadir_stitching::camera::PlumbBob;
    use nadir_stitching::{Camera, FloorPoint};

    use super::*;
    use crate::mosaic::testkit::{barrel, camera, render_frame};

    fn mosaic_cameras(cameras: &[Camera]) -> Vec<MosaicCamera> {
        cameras
            .iter()
            .enumerate()
            .map(|(i, c)| MosaicCamera::from_camera(&format!("cam{i}"), c).unwrap())
            .collect()
    }

    /// Two 640 x 360 cameras side by side over a 4 m x 1.5 m floor, about
    /// 0.6 m of overlap.
    fn two_cameras() -> Vec<Camera> {
        vec![
            camera([1.0, 0.75, 2.0], 0.02, [0.01, 0.0], [640, 360], 420.0, barrel()),
            camera([2.4, 0.75, 2.0], -0.03, [0.0, -0.01], [640, 360], 420.0, PlumbBob::NONE),
        ]
    }

    fn warp(table: &WarpTable, frames: &[OwnedYuvFrame], gains: &[CameraGains]) -> OwnedYuvFrame {
        let views: Vec<_> = frames.iter().map(|f| Some(f.as_frame())).collect();
        let mut out = OwnedYuvFrame::filled(0, 0, [0; 3]);
        table.warp(&views, gains, &mut out).unwrap();
        out
    }

    #[test]
    fn floor_points_land_within_a_mosaic_pixel_of_their_world_position() {
        let cameras = two_cameras();
        let mosaic = mosaic_cameras(&cameras);
        let layout = MosaicLayout::around_cameras(&mosaic, 0.01, 0.05).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        // White discs of 3 cm radius on a dark floor, one in the overlap.
        let spots = [(0.5, 0.4), (1.7, 0.8), (2.9, 1.1), (1.2, 1.3)];
        let floor = |p: FloorPoint| -> [u8; 3] {
            let near = spots.iter().any(|&(x, y)| (p.0.x - x).hypot(p.0.y - y) < 0.03);
            if near {
                [250, 250, 250]
            } else {
                [40, 40, 40]
            }
        };
        let frames: Vec<_> = cameras.iter().map(|c| render_frame(c, floor)).collect();
        let out = warp(&table, &frames, &[]);
        for (x, y) in spots {
            let want = layout.floor_to_pixel(FloorPoint::new(x, y));
            let (mut sum, mut at) = (0.0, (0.0, 0.0));
            let (c0, r0) = (want.0.x.round() as i64, want.0.y.round() as i64);
            for row in r0 - 8..=r0 + 8 {
                for col in c0 - 8..=c0 + 8 {
                    let v = out.y[row as usize * out.width as usize + col as usize] as f64;
                    let w = (v - 100.0).max(0.0);
                    sum += w;
                    at = (at.0 + w * col as f64, at.1 + w * row as f64);
                }
            }
            let got = (at.0 / sum, at.1 / sum);
            let error = (got.0 - want.0.x).hypot(got.1 - want.0.y);
            assert!(error < 1.0, "spot ({x}, {y}): at {got:?}, world says {want:?}: {error:.2} px");
        }
    }

    /// Camera 1 sees the floor brighter and bluer than camera 0 (another
    /// exposure and white balance).
    fn unequal_frames(cameras: &[Camera]) -> Vec<OwnedYuvFrame> {
        let grey = |_: FloorPoint| [120, 120, 120];
        let mut frames: Vec<_> = cameras.iter().map(|c| render_frame(c, grey)).collect();
        let brighter = &mut frames[1];
        for y in &mut brighter.y {
            *y = (16.0 + 1.3 * (*y as f64 - 16.0)).round().min(235.0) as u8;
        }
        for u in &mut brighter.u {
            *u += 6;
        }
        frames
    }

    /// The mean luma step between the columns seen by camera 0 alone and
    /// those seen by camera 1 alone, across the seam.
    fn seam_step(table: &WarpTable, out: &OwnedYuvFrame) -> f64 {
        let w = out.width as usize;
        let (mut only_0, mut only_1) = (Vec::new(), Vec::new());
        for (index, taps) in table.luma.iter().enumerate() {
            let seen = |c: u8| taps.iter().any(|t| t.weight > 0 && t.camera == c);
            let value = out.y[index] as f64;
            match (seen(0), seen(1)) {
                (true, false) if index % w > 0 => only_0.push(value),
                (false, true) => only_1.push(value),
                _ => {}
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        (mean(&only_1) - mean(&only_0)).abs()
    }

    #[test]
    fn gains_measured_in_the_overlap_hide_the_seam() {
        let cameras = two_cameras();
        let mosaic = mosaic_cameras(&cameras);
        let layout = MosaicLayout::around_cameras(&mosaic, 0.01, 0.0).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        let frames = unequal_frames(&cameras);
        let raw = seam_step(&table, &warp(&table, &frames, &[]));
        let views: Vec<_> = frames.iter().map(|f| Some(f.as_frame())).collect();
        let gains = table.measure_overlaps(&views).unwrap().solve();
        let compensated = seam_step(&table, &warp(&table, &frames, &gains));
        eprintln!("seam luma step: {raw:.2} levels uncompensated, {compensated:.2} with {gains:?}");
        assert!(raw > 25.0, "the test scene's cameras differ: {raw}");
        assert!(compensated < 1.5, "{compensated} levels across the seam");
        // Camera 1 is 6 levels bluer: the offsets close most of it.
        assert!(gains[0].cb - gains[1].cb >= 4, "{gains:?}");
    }

    #[test]
    fn outlines_follow_each_footprint_border_and_the_seam() {
        let mosaic = mosaic_cameras(&two_cameras());
        let layout = MosaicLayout::around_cameras(&mosaic, 0.02, 0.1).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        let outlines = table.outlines();
        let w = table.width as usize;
        for camera in 0..2u8 {
            let mine: Vec<_> = outlines.iter().filter(|o| o.1 == camera).collect();
            // A footprint's border is at least its perimeter's worth of samples.
            assert!(mine.len() > 2 * 60, "camera {camera}: {}", mine.len());
            for &&(index, _) in &mine {
                assert!(table.luma[index].iter().any(|t| t.weight > 0 && t.camera == camera));
            }
        }
        // The seam: camera 1's samples whose left neighbour camera 0 leads.
        let seam = outlines
            .iter()
            .filter(|&&(i, c)| {
                c == 1
                    && i % w > 0
                    && table.luma[i - 1][0].camera == 0
                    && table.luma[i - 1][0].weight > 0
            })
            .count();
        assert!(seam > 10, "{seam} seam samples");
    }

    #[test]
    fn a_camera_without_a_frame_leaves_its_share_to_the_other_or_the_background() {
        let cameras = two_cameras();
        let mosaic = mosaic_cameras(&cameras);
        let layout = MosaicLayout::around_cameras(&mosaic, 0.02, 0.1).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        let frames: Vec<_> = cameras.iter().map(|c| render_frame(c, |_| [200, 200, 200])).collect();
        let views = [Some(frames[0].as_frame()), None];
        let mut out = OwnedYuvFrame::filled(0, 0, [0; 3]);
        table.warp(&views, &[], &mut out).unwrap();
        let (w, h) = (out.width as usize, out.height as usize);
        assert_eq!((w % 2, h % 2), (0, 0));
        for (index, taps) in table.luma.iter().enumerate() {
            let by_0 = taps.iter().any(|t| t.weight > 0 && t.camera == 0);
            let v = out.y[index];
            if by_0 {
                assert!(v > 180, "sample {index}: {v}");
            } else {
                assert_eq!(v, background((index % w) as u32, (index / w) as u32));
            }
        }
        let err = table.warp(&views[..1], &[], &mut out).unwrap_err();
        assert!(err.to_string().contains("1 frames for 2 cameras"), "{err}");
    }
}
