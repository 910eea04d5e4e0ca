//! The mosaic warp through a table computed once per calibration: for
//! every output sample (luma at full, chroma at half resolution) the one
//! or two cameras that see it, where (1/16 sample) and how much (feather
//! weights in 1/256). A frame set's warp is then a gather straight from
//! the decoders' YUV 4:2:0 planes, in integer arithmetic, into a YUV 4:2:0
//! mosaic ready for the encoder. The CPU ([`WarpTable::warp`]) and the GPU
//! kernel ([`super::gpu::TableWarpKernel`], `shaders/mosaic_warp.wgsl`)
//! read the same table and compute the same integers, byte for byte.
//!
//! Contract:
//! - geometry: output luma sample (col, row) is mosaic pixel (col, row)
//!   ([`MosaicLayout::pixel_to_floor`]); chroma sample (i, j) is centred on
//!   mosaic pixel (2i + 0.5, 2j + 0.5), and reads the cameras' chroma
//!   planes at ((u - 0.5) / 2, (v - 0.5) / 2) of raw pixel (u, v);
//! - feathering: a camera's weight is its
//!   [`MosaicCamera::border_distance_px`] capped at [`FEATHER_PX`]; the two
//!   largest are kept and normalised to 256;
//! - sampling: bilinear at 1/16 sample, positions clamped to the plane, so
//!   that a sample value `v` is in 1/256 levels (the four weights sum to
//!   256); where one mosaic pixel spans at least one camera sample, the
//!   position is the nearest whole sample (one read; the table decides);
//! - gain: luma `4096 + ((v - 4096) * g) >> 8` (arithmetic shift), chroma
//!   `v + 256 o`, each clamped to 0..=65280, per camera ([`CameraGains`]),
//!   before the blend;
//! - blend: two present cameras `(va wa + vb wb + 32768) >> 16`; one
//!   present camera (the other has no frame this time, or there is none)
//!   `(v + 128) >> 8`; none: the shaded background ([`background`], and 128
//!   for chroma).

use nadir_stitching::mosaic::MosaicPixel;
use nadir_stitching::{MosaicCamera, MosaicLayout, PixelPoint};

use crate::error::Error;
use crate::frame::{OwnedYuvFrame, YuvFrame};

/// Feather width: a camera's weight rises over this many pixels from its
/// image border, so overlaps blend over about this width.
pub const FEATHER_PX: f64 = 48.0;

/// The camera index of an unused tap.
pub const NO_CAMERA: u8 = 255;

/// The largest camera image side: positions are 16-bit, 1/16 sample.
pub const MAX_IMAGE_SIDE_PX: u32 = 4096;

/// One output sample's sources, three 32-bit words as the GPU kernel
/// reads them.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SampleTaps {
    /// Tap A's plane position, 1/16 sample: x in the low 16 bits, y in the
    /// high 16.
    pub a: u32,
    /// Tap B's, likewise.
    pub b: u32,
    /// Tap A's camera (bits 0 to 7), tap B's (8 to 15), [`NO_CAMERA`] for
    /// none, and A's weight in 1/256 (16 to 24); B weighs the rest.
    pub mix: u32,
}

impl SampleTaps {
    /// No camera sees the sample.
    pub const NONE: Self = Self { a: 0, b: 0, mix: NO_CAMERA as u32 | (NO_CAMERA as u32) << 8 };

    /// Tap A's and tap B's camera.
    pub fn cameras(&self) -> [u8; 2] {
        [(self.mix & 0xff) as u8, ((self.mix >> 8) & 0xff) as u8]
    }

    /// Tap A's weight, 1/256.
    pub fn weight_a(&self) -> u32 {
        self.mix >> 16
    }

    /// The cameras that see the sample with their weights (1/256),
    /// heaviest first.
    pub fn seen_by(&self) -> impl Iterator<Item = (u8, u32)> {
        let [a, b] = self.cameras();
        let wa = self.weight_a();
        [(a, wa), (b, 256 - wa)].into_iter().filter(|&(c, w)| c != NO_CAMERA && w > 0)
    }

    /// Whether `camera` sees the sample.
    pub fn sees(&self, camera: u8) -> bool {
        self.seen_by().any(|(c, _)| c == camera)
    }

    /// The camera that sees the sample most, if any.
    pub fn leading(&self) -> Option<u8> {
        self.seen_by().next().map(|(c, _)| c)
    }
}

/// The taps of one sample as the table builds them: camera, weight,
/// position in 1/16 sample.
type BuiltTap = (u8, u32, u32);

fn pack(taps: &[BuiltTap]) -> SampleTaps {
    match *taps {
        [] => SampleTaps::NONE,
        [(camera, _, at)] => {
            SampleTaps { a: at, b: 0, mix: camera as u32 | (NO_CAMERA as u32) << 8 | 256 << 16 }
        }
        [(ca, wa, a), (cb, _, b), ..] => {
            SampleTaps { a, b, mix: ca as u32 | (cb as u32) << 8 | wa << 16 }
        }
    }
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
/// on); the luma of sample (col, row), chroma neutral.
pub fn background(col: u32, row: u32) -> u8 {
    if ((col / 8) + (row / 8)) % 2 == 0 {
        40
    } else {
        48
    }
}

/// The precomputed warp of one rig into one mosaic layout.
#[derive(Debug, Clone, PartialEq)]
pub struct WarpTable {
    /// Output width and height, luma samples (even).
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// Each camera's name and image size (the planes the taps index), in
    /// the order frames are passed.
    pub cameras: Vec<TableCamera>,
    /// Luma: one entry per sample, rows top to bottom ([`WarpTable::luma`]).
    pub(crate) luma: Vec<SampleTaps>,
    /// Chroma: one entry per chroma sample (width / 2 x height / 2), for
    /// both chroma planes ([`WarpTable::chroma`]). Neither changes after
    /// the table is made: the plans are derived from them.
    pub(crate) chroma: Vec<SampleTaps>,
    /// The CPU warp's reading of `luma` and `chroma`, derived from them.
    plans: [Plan; 2],
}

/// The CPU warp's view of one plane's taps, derived once per table: each
/// row cut into segments of samples alike (same cameras, each tap whole
/// or not), and the taps' fields apart, so that a segment of one camera
/// streams only tap A's positions (4 bytes a sample, not 12) and no
/// sample decides its own path: on the default scene the warp takes
/// about half the time it took sample by sample over the 12-byte taps.
#[derive(Debug, Clone, PartialEq, Default)]
struct Plan {
    segments: Vec<Segment>,
    /// `segments[rows[r]..rows[r + 1]]` are row r's.
    rows: Vec<u32>,
    /// Tap A's position of every sample.
    a: Vec<u32>,
    /// Tap B's position and A's weight, of the samples of two-camera
    /// segments only (from each such segment's `pair`).
    b: Vec<u32>,
    weight_a: Vec<u16>,
}

/// Samples `start..end` of one row, alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Segment {
    start: u32,
    end: u32,
    /// Their cameras, as [`SampleTaps::cameras`].
    cameras: [u8; 2],
    /// Whether every tap A, and every tap B, is at a whole sample.
    whole: [bool; 2],
    /// Where the segment's B positions and weights start (two cameras).
    pair: u32,
}

impl Plan {
    fn new(taps: &[SampleTaps], width: usize) -> Self {
        let mut plan = Plan { rows: vec![0], ..Plan::default() };
        plan.a = taps.iter().map(|t| t.a).collect();
        // Samples alike: the same cameras, each tap whole or not.
        let key = |t: &SampleTaps| (t.mix & 0xffff, t.a & FRACTIONS == 0, t.b & FRACTIONS == 0);
        for row in taps.chunks_exact(width.max(1)) {
            let mut col = 0;
            while col < row.len() {
                let first = key(&row[col]);
                let end = col
                    + row[col..].iter().position(|t| key(t) != first).unwrap_or(row.len() - col);
                let cameras = row[col].cameras();
                let pair = plan.b.len() as u32;
                if cameras[1] != NO_CAMERA {
                    plan.b.extend(row[col..end].iter().map(|t| t.b));
                    plan.weight_a.extend(row[col..end].iter().map(|t| t.weight_a() as u16));
                }
                plan.segments.push(Segment {
                    start: col as u32,
                    end: end as u32,
                    cameras,
                    whole: [first.1, first.2],
                    pair,
                });
                col = end;
            }
            plan.rows.push(plan.segments.len() as u32);
        }
        plan
    }

    fn row(&self, row: usize) -> &[Segment] {
        &self.segments[self.rows[row] as usize..self.rows[row + 1] as usize]
    }
}

/// A camera of a [`WarpTable`]: its name (for errors) and image size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableCamera {
    /// The camera's name in the rig.
    pub name: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

/// Checks a frame set against a table's cameras: one entry per camera,
/// each present frame of its camera's size, with planes that hold it.
pub(crate) fn check_frames(
    cameras: &[TableCamera],
    frames: &[Option<YuvFrame<'_>>],
) -> Result<(), Error> {
    if frames.len() != cameras.len() {
        let reason = format!("{} frames for {} cameras", frames.len(), cameras.len());
        return Err(Error::Mosaic { reason });
    }
    for (frame, camera) in frames.iter().zip(cameras) {
        let Some(frame) = frame else { continue };
        let size = (camera.width, camera.height);
        if (frame.width, frame.height) != size {
            let got = (frame.width, frame.height);
            return Err(Error::ImageSize { camera: camera.name.clone(), got, expected: size });
        }
        frame.validate().map_err(|fault| Error::Frame { camera: camera.name.clone(), fault })?;
    }
    Ok(())
}

/// One camera's planes and corrections during a warp, with each plane's
/// corrected value of every whole sample (the fast paths: a sample at
/// whole positions is one read and one look-up per camera, equal to the
/// general path's integers).
struct Source<'a> {
    frame: YuvFrame<'a>,
    gains: CameraGains,
    /// Per plane (Y, Cb, Cr) and level: the corrected value, 1/256 levels,
    /// and rounded to a level (the value when this camera alone is blended).
    gained: [[u16; 256]; 3],
    alone: [[u8; 256]; 3],
}

impl<'a> Source<'a> {
    fn new(frame: YuvFrame<'a>, gains: CameraGains) -> Self {
        let mut gained = [[0u16; 256]; 3];
        let mut alone = [[0u8; 256]; 3];
        for level in 0..256usize {
            let q8 = (level as u32) << 8;
            let values =
                [luma_gain(gains, q8), chroma_offset(gains.cb, q8), chroma_offset(gains.cr, q8)];
            for (plane, value) in values.into_iter().enumerate() {
                gained[plane][level] = value as u16;
                alone[plane][level] = blend(Some(value), None, 256).unwrap_or(0);
            }
        }
        Self { frame, gains, gained, alone }
    }
}

/// A position's fraction bits: zero at a whole sample.
const FRACTIONS: u32 = 0x000f_000f;

/// How the warp handles a segment, given which cameras have frames.
enum Kind<'s, 'a> {
    /// One camera alone has a frame (tap 0: A, 1: B), at whole positions.
    Alone(&'s Source<'a>, usize),
    /// Both cameras have frames, at whole positions.
    Both(&'s Source<'a>, &'s Source<'a>),
    /// Neither camera has a frame: the background.
    Background,
    /// Anything else: sample by sample through the general path.
    General,
}

impl Segment {
    #[inline(always)]
    fn kind<'s, 'a>(&self, source: impl Fn(u8) -> Option<&'s Source<'a>>) -> Kind<'s, 'a> {
        let [ca, cb] = self.cameras;
        match (source(ca), source(cb)) {
            (Some(a), None) if self.whole[0] => Kind::Alone(a, 0),
            (None, Some(b)) if self.whole[1] => Kind::Alone(b, 1),
            (Some(a), Some(b)) if self.whole[0] && self.whole[1] => Kind::Both(a, b),
            (None, None) => Kind::Background,
            _ => Kind::General,
        }
    }
}

/// The byte index of whole-sample position `at` in a plane.
#[inline(always)]
fn whole_index(stride: usize, at: u32) -> usize {
    (at >> 20) as usize * stride + ((at & 0xffff) >> 4) as usize
}

/// Two corrected values blended by A's weight `weight_a` (the contract's
/// two-camera blend).
#[inline(always)]
fn mix_two(a: u16, b: u16, weight_a: u32) -> u8 {
    ((a as u32 * weight_a + b as u32 * (256 - weight_a) + 32768) >> 16) as u8
}

impl WarpTable {
    /// Computes the table of `cameras` into `layout` (its size rounded up
    /// to even for 4:2:0). At most 255 cameras, each at most
    /// [`MAX_IMAGE_SIDE_PX`] a side.
    pub fn new(layout: &MosaicLayout, cameras: &[MosaicCamera]) -> Result<Self, Error> {
        if cameras.is_empty() || cameras.len() > NO_CAMERA as usize {
            let reason = format!("{} cameras: a mosaic takes 1 to 255", cameras.len());
            return Err(Error::Mosaic { reason });
        }
        for cam in cameras {
            let (w, h) = (cam.width_px(), cam.height_px());
            if w % 2 == 1 || h % 2 == 1 || w > MAX_IMAGE_SIDE_PX || h > MAX_IMAGE_SIDE_PX {
                return Err(Error::Mosaic {
                    reason: format!(
                        "camera {:?}: image size {w}x{h} is not even (yuv420p) or over \
                         {MAX_IMAGE_SIDE_PX} a side",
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
        let cameras = cameras
            .iter()
            .map(|c| TableCamera {
                name: c.camera_name().to_string(),
                width: c.width_px(),
                height: c.height_px(),
            })
            .collect();
        Ok(Self::from_taps(width, height, cameras, luma, chroma))
    }

    /// Luma's taps: one entry per sample, rows top to bottom.
    pub fn luma(&self) -> &[SampleTaps] {
        &self.luma
    }

    /// Chroma's taps: one entry per chroma sample (width / 2 x height / 2),
    /// for both chroma planes.
    pub fn chroma(&self) -> &[SampleTaps] {
        &self.chroma
    }

    /// A table from its parts (`luma` of `width x height` samples, `chroma`
    /// of a quarter of that).
    pub(crate) fn from_taps(
        width: u32,
        height: u32,
        cameras: Vec<TableCamera>,
        luma: Vec<SampleTaps>,
        chroma: Vec<SampleTaps>,
    ) -> Self {
        let plans = [Plan::new(&luma, width as usize), Plan::new(&chroma, width as usize / 2)];
        Self { width, height, cameras, luma, chroma, plans }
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
        check_frames(&self.cameras, frames)?;
        let sources: Vec<Option<Source<'_>>> = frames
            .iter()
            .enumerate()
            .map(|(c, f)| f.map(|f| Source::new(f, gains.get(c).copied().unwrap_or_default())))
            .collect();
        let source = |camera: u8| sources.get(camera as usize).and_then(Option::as_ref);
        let (w, h) = (self.width as usize, self.height as usize);
        out.width = self.width;
        out.height = self.height;
        out.y.resize(w * h, 0);
        out.u.resize(w * h / 4, 0);
        out.v.resize(w * h / 4, 0);
        let plan = &self.plans[0];
        for (row, out) in out.y.chunks_exact_mut(w).enumerate() {
            let base = row * w;
            for segment in plan.row(row) {
                let (start, end) = (segment.start as usize, segment.end as usize);
                let out = &mut out[start..end];
                let a = &plan.a[base + start..base + end];
                let pair = segment.pair as usize..segment.pair as usize + (end - start);
                // Loops the compiler keeps tight, one per kind of segment.
                match segment.kind(source) {
                    Kind::Alone(s, tap) => {
                        let (plane, stride, lut) = (s.frame.y, s.frame.y_stride, &s.alone[0]);
                        let at = if tap == 0 { a } else { &plan.b[pair] };
                        for (&at, y) in at.iter().zip(out) {
                            *y = lut[plane[whole_index(stride, at)] as usize];
                        }
                    }
                    Kind::Both(sa, sb) => {
                        let (pa, stride_a, la) = (sa.frame.y, sa.frame.y_stride, &sa.gained[0]);
                        let (pb, stride_b, lb) = (sb.frame.y, sb.frame.y_stride, &sb.gained[0]);
                        let taps = a.iter().zip(&plan.b[pair.clone()]).zip(&plan.weight_a[pair]);
                        for (((&at_a, &at_b), &weight_a), y) in taps.zip(out) {
                            let va = la[pa[whole_index(stride_a, at_a)] as usize];
                            let vb = lb[pb[whole_index(stride_b, at_b)] as usize];
                            *y = mix_two(va, vb, u32::from(weight_a));
                        }
                    }
                    Kind::Background => {
                        for (col, y) in (start..end).zip(out) {
                            *y = background(col as u32, row as u32);
                        }
                    }
                    Kind::General => {
                        let taps = &self.luma[base + start..base + end];
                        for ((col, t), y) in (start..end).zip(taps).zip(out) {
                            let [ca, cb] = t.cameras();
                            let luma = |s: &Source<'_>, at: u32| {
                                luma_gain(s.gains, sample_q8(s.frame.y, s.frame.y_stride, at))
                            };
                            let a = source(ca).map(|s| luma(s, t.a));
                            let b = source(cb).map(|s| luma(s, t.b));
                            *y = blend(a, b, t.weight_a())
                                .unwrap_or_else(|| background(col as u32, row as u32));
                        }
                    }
                }
            }
        }
        let (cw, plan) = (w / 2, &self.plans[1]);
        let rows = out.u.chunks_exact_mut(cw).zip(out.v.chunks_exact_mut(cw));
        for (row, (out_u, out_v)) in rows.enumerate() {
            let base = row * cw;
            for segment in plan.row(row) {
                let (start, end) = (segment.start as usize, segment.end as usize);
                let outs = out_u[start..end].iter_mut().zip(&mut out_v[start..end]);
                let a = &plan.a[base + start..base + end];
                let pair = segment.pair as usize..segment.pair as usize + (end - start);
                match segment.kind(source) {
                    Kind::Alone(s, tap) => {
                        let (u_plane, v_plane, stride) = (s.frame.u, s.frame.v, s.frame.uv_stride);
                        let (u_lut, v_lut) = (&s.alone[1], &s.alone[2]);
                        let at = if tap == 0 { a } else { &plan.b[pair] };
                        for (&at, (u, v)) in at.iter().zip(outs) {
                            let i = whole_index(stride, at);
                            *u = u_lut[u_plane[i] as usize];
                            *v = v_lut[v_plane[i] as usize];
                        }
                    }
                    Kind::Both(sa, sb) => {
                        let (stride_a, stride_b) = (sa.frame.uv_stride, sb.frame.uv_stride);
                        let taps = a.iter().zip(&plan.b[pair.clone()]).zip(&plan.weight_a[pair]);
                        for (((&at_a, &at_b), &weight_a), (u, v)) in taps.zip(outs) {
                            let (ia, ib) =
                                (whole_index(stride_a, at_a), whole_index(stride_b, at_b));
                            let wa = u32::from(weight_a);
                            let ua = sa.gained[1][sa.frame.u[ia] as usize];
                            let ub = sb.gained[1][sb.frame.u[ib] as usize];
                            let va = sa.gained[2][sa.frame.v[ia] as usize];
                            let vb = sb.gained[2][sb.frame.v[ib] as usize];
                            *u = mix_two(ua, ub, wa);
                            *v = mix_two(va, vb, wa);
                        }
                    }
                    Kind::Background => {
                        for (u, v) in outs {
                            (*u, *v) = (128, 128);
                        }
                    }
                    Kind::General => {
                        let taps = &self.chroma[base + start..base + end];
                        for (t, (u, v)) in taps.iter().zip(outs) {
                            let [ca, cb] = t.cameras();
                            let chroma = |s: &Source<'_>, at: u32| {
                                let stride = s.frame.uv_stride;
                                (
                                    chroma_offset(s.gains.cb, sample_q8(s.frame.u, stride, at)),
                                    chroma_offset(s.gains.cr, sample_q8(s.frame.v, stride, at)),
                                )
                            };
                            let a = source(ca).map(|s| chroma(s, t.a));
                            let b = source(cb).map(|s| chroma(s, t.b));
                            let wa = t.weight_a();
                            *u = blend(a.map(|a| a.0), b.map(|b| b.0), wa).unwrap_or(128);
                            *v = blend(a.map(|a| a.1), b.map(|b| b.1), wa).unwrap_or(128);
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// The luma samples on a camera's footprint border (the camera sees the
    /// sample but not a 4-neighbour) and on the seams (the heaviest camera
    /// changes to the next sample): (sample index, camera), rig order of
    /// the table's cameras. For drawing footprints and seams.
    pub fn outlines(&self) -> Vec<(usize, u8)> {
        let (w, h) = (self.width as usize, self.height as usize);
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
                let leading = self.luma[index].leading();
                for (camera, _) in self.luma[index].seen_by() {
                    let border =
                        neighbours.iter().any(|n| n.is_none_or(|n| !self.luma[n].sees(camera)));
                    let seam = leading == Some(camera)
                        && neighbours
                            .iter()
                            .flatten()
                            .any(|&n| self.luma[n].leading().is_some_and(|first| first < camera));
                    if border || seam {
                        out.push((index, camera));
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
        check_frames(&self.cameras, frames)?;
        let mut estimate = GainEstimate::new(self.cameras.len());
        let w = self.width as usize;
        // Every other sample in each direction is plenty for a mean.
        for (index, taps) in self.luma.iter().enumerate() {
            if index % 2 == 1 || (index / w) % 2 == 1 {
                continue;
            }
            if let Some(pair) = overlap(taps, frames, |f, at| sample_q8(f.y, f.y_stride, at)) {
                estimate.add(0, pair);
            }
        }
        for taps in &self.chroma {
            if let Some(pair) = overlap(taps, frames, |f, at| sample_q8(f.u, f.uv_stride, at)) {
                estimate.add(1, pair);
            }
            if let Some(pair) = overlap(taps, frames, |f, at| sample_q8(f.v, f.uv_stride, at)) {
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
) -> SampleTaps {
    // At most a handful of cameras see one floor point.
    let mut seen: Vec<(f64, usize, PixelPoint)> = Vec::new();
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
    seen.truncate(2);
    let total: f64 = seen.iter().map(|s| s.0).sum();
    let mut built: Vec<BuiltTap> = Vec::with_capacity(2);
    let mut given = 0u32;
    for (slot, &(weight, camera, raw)) in seen.iter().enumerate() {
        // Weights sum to exactly 256: the last takes the rest.
        let share = if slot + 1 == seen.len() {
            256 - given
        } else {
            ((weight / total * 256.0).round() as u32).min(256 - given)
        };
        given += share;
        if share == 0 {
            continue;
        }
        let cam = &cameras[camera];
        let nearest = samples_per_mosaic_px(layout, cam, pixel, raw) >= 1.0;
        let at = if chroma {
            let at = PixelPoint::new((raw.0.x - 0.5) * 0.5, (raw.0.y - 0.5) * 0.5);
            position_q4(at, cam.width_px() / 2, cam.height_px() / 2, nearest)
        } else {
            position_q4(raw, cam.width_px(), cam.height_px(), nearest)
        };
        built.push((camera as u8, share, at));
    }
    pack(&built)
}

/// How many of the camera's samples one mosaic pixel spans around mosaic
/// pixel `pixel` (seen at raw pixel `raw`): the shorter of the steps to
/// the next column and the next row, in raw pixels.
fn samples_per_mosaic_px(
    layout: &MosaicLayout,
    cam: &MosaicCamera,
    pixel: MosaicPixel,
    raw: PixelPoint,
) -> f64 {
    let step = |dc: f64, dr: f64| {
        let next = MosaicPixel::new(pixel.0.x + dc, pixel.0.y + dr);
        cam.mosaic_to_pixel(layout, next).map_or(0.0, |p| (p.0.x - raw.0.x).hypot(p.0.y - raw.0.y))
    };
    step(1.0, 0.0).min(step(0.0, 1.0))
}

/// Plane position `at` of a `w` x `h` plane in 1/16 sample, clamped to the
/// plane: x in the low 16 bits, y in the high. `nearest` rounds it to the
/// nearest whole sample: where the camera's samples are at least as dense
/// as the mosaic's, bilinear weights would only blur what a mosaic pixel
/// skips anyway, at four reads instead of one.
fn position_q4(at: PixelPoint, w: u32, h: u32, nearest: bool) -> u32 {
    let q4 = |v: f64, n: u32| {
        let v = v.clamp(0.0, (n - 1) as f64);
        let v = if nearest { v.round() } else { v };
        (v * 16.0).round() as u32
    };
    q4(at.0.x, w) | q4(at.0.y, h) << 16
}

/// The bilinear sample at 1/16-sample position `at` of a plane, in 1/256
/// levels. A zero fraction reads no neighbour, so the plane's last row and
/// column are never passed.
#[inline(always)]
fn sample_q8(plane: &[u8], stride: usize, at: u32) -> u32 {
    let (x, y) = ((at & 0xffff) as usize, (at >> 16) as usize);
    if at & 0x000f_000f == 0 {
        // A whole sample (most of a mosaic coarser than its cameras).
        return (plane[(y >> 4) * stride + (x >> 4)] as u32) << 8;
    }
    let (fx, fy) = ((x & 15) as u32, (y & 15) as u32);
    let i = (y >> 4) * stride + (x >> 4);
    let right = (fx != 0) as usize;
    let down = if fy != 0 { stride } else { 0 };
    let at = |k: usize| plane[k] as u32;
    let top = at(i) * (16 - fx) + at(i + right) * fx;
    let bottom = at(i + down) * (16 - fx) + at(i + down + right) * fx;
    top * (16 - fy) + bottom * fy
}

/// Luma through a camera's gain about black, 1/256 levels.
#[inline(always)]
fn luma_gain(gain: CameraGains, v_q8: u32) -> u32 {
    let black = 16 * 256;
    // (65280 - 4096) * 512 fits an i32.
    let g = gain.luma_q8 as i32;
    (black + (((v_q8 as i32 - black) * g) >> 8)).clamp(0, 255 * 256) as u32
}

/// Chroma with a camera's offset, 1/256 levels.
#[inline(always)]
fn chroma_offset(offset: i8, v_q8: u32) -> u32 {
    (v_q8 as i32 + offset as i32 * 256).clamp(0, 255 * 256) as u32
}

/// The blended value of one sample from tap A's and tap B's corrected
/// samples (`None`: no such camera, or no frame), `None` if neither.
#[inline(always)]
fn blend(a: Option<u32>, b: Option<u32>, weight_a: u32) -> Option<u8> {
    let value = match (a, b) {
        (Some(a), Some(b)) => (a * weight_a + b * (256 - weight_a) + 32768) >> 16,
        (Some(v), None) | (None, Some(v)) => (v + 128) >> 8,
        (None, None) => return None,
    };
    Some(value as u8)
}

/// Both cameras' samples where two present cameras overlap, levels q8.
fn overlap(
    taps: &SampleTaps,
    frames: &[Option<YuvFrame<'_>>],
    sample: impl Fn(&YuvFrame<'_>, u32) -> u32,
) -> Option<[(usize, u32); 2]> {
    let [ca, cb] = taps.cameras();
    if ca == NO_CAMERA || cb == NO_CAMERA {
        return None;
    }
    let a = frames.get(ca as usize)?.as_ref()?;
    let b = frames.get(cb as usize)?.as_ref()?;
    Some([(ca as usize, sample(a, taps.a)), (cb as usize, sample(b, taps.b))])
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
    use nadir_stitching::camera::{Equidistant, PlumbBob};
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

    /// The warp's plain statement: every sample through the general path
    /// (bilinear at any position, one camera or two, else the background),
    /// which the segment loops of [`WarpTable::warp`] are held equal to.
    fn warp_per_sample(
        table: &WarpTable,
        frames: &[Option<YuvFrame<'_>>],
        gains: &[CameraGains],
    ) -> OwnedYuvFrame {
        let gain = |c: u8| gains.get(c as usize).copied().unwrap_or_default();
        let frame = |c: u8| frames.get(c as usize).and_then(Option::as_ref);
        let (w, h) = (table.width as usize, table.height as usize);
        let mut out = OwnedYuvFrame::filled(w as u32, h as u32, [0; 3]);
        for (index, t) in table.luma.iter().enumerate() {
            let [ca, cb] = t.cameras();
            let luma = |c: u8, at: u32| {
                frame(c).map(|f| luma_gain(gain(c), sample_q8(f.y, f.y_stride, at)))
            };
            let (col, row) = ((index % w) as u32, (index / w) as u32);
            out.y[index] = blend(luma(ca, t.a), luma(cb, t.b), t.weight_a())
                .unwrap_or_else(|| background(col, row));
        }
        for (index, t) in table.chroma.iter().enumerate() {
            let [ca, cb] = t.cameras();
            let plane = |c: u8, at: u32, v_plane: bool| {
                frame(c).map(|f| {
                    let (plane, offset) =
                        if v_plane { (f.v, gain(c).cr) } else { (f.u, gain(c).cb) };
                    chroma_offset(offset, sample_q8(plane, f.uv_stride, at))
                })
            };
            let wa = t.weight_a();
            out.u[index] = blend(plane(ca, t.a, false), plane(cb, t.b, false), wa).unwrap_or(128);
            out.v[index] = blend(plane(ca, t.a, true), plane(cb, t.b, true), wa).unwrap_or(128);
        }
        out
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// Rigs whose cameras are denser than the mosaic (whole taps: the
        /// segment loops) or sparser (bilinear), overlapping or not, with
        /// gains and missing frames.
        #[test]
        fn the_segment_warp_equals_the_per_sample_warp(
            poses in proptest::collection::vec(
                (0.0f64..2.5, 0.0f64..2.0, 1.5f64..3.0, -3.1f64..3.1), 1..=3,
            ),
            sizes in proptest::collection::vec((40u32..200, 30u32..150), 3),
            focal in proptest::collection::vec(0.6f64..1.4, 3),
            gains in proptest::collection::vec((128u16..=512, -40i8..=40, -40i8..=40), 3),
            present in proptest::collection::vec(proptest::bool::weighted(0.75), 3),
            metres_per_px in 0.006f64..0.03,
            seed in proptest::prelude::any::<u64>(),
        ) {
            let cameras: Vec<Camera> = poses
                .iter()
                .enumerate()
                .map(|(i, &(x, y, z, yaw))| {
                    let size = [sizes[i].0 * 2, sizes[i].1 * 2];
                    let f = focal[i] * size[0] as f64;
                    camera([x, y, z], yaw, [0.01, -0.01], size, f, barrel())
                })
                .collect();
            let mosaic = mosaic_cameras(&cameras);
            let layout = MosaicLayout::around_cameras(&mosaic, metres_per_px, 0.05);
            proptest::prop_assume!(layout.is_ok(), "layout refused: {:?}", layout.err());
            let table = WarpTable::new(&layout.unwrap(), &mosaic).unwrap();
            let owned: Vec<OwnedYuvFrame> = cameras
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    let (w, h) = (c.intrinsics.width, c.intrinsics.height);
                    crate::mosaic::testkit::noise_frame(w, h, seed.wrapping_add(i as u64))
                })
                .collect();
            let frames: Vec<Option<YuvFrame<'_>>> =
                owned.iter().zip(&present).map(|(f, &p)| p.then(|| f.as_frame())).collect();
            let gains: Vec<CameraGains> = gains
                .iter()
                .map(|&(luma_q8, cb, cr)| CameraGains { luma_q8, cb, cr })
                .collect();
            let mut out = OwnedYuvFrame::filled(0, 0, [0; 3]);
            table.warp(&frames, &gains, &mut out).unwrap();
            let expected = warp_per_sample(&table, &frames, &gains);
            proptest::prop_assert!(out == expected, "the segment warp differs");
        }
    }

    #[test]
    fn every_kind_of_segment_warps_as_the_per_sample_statement_on_a_dense_rig() {
        // The proptest's cases must reach the segment loops, not only the
        // general path: at 1 cm a mosaic pixel, two 640 x 360 cameras 2 m
        // up (about 0.5 cm a camera pixel) give whole taps.
        let table = WarpTable::new(
            &MosaicLayout::around_cameras(&mosaic_cameras(&two_cameras()), 0.01, 0.05).unwrap(),
            &mosaic_cameras(&two_cameras()),
        )
        .unwrap();
        let plan = &table.plans[0];
        let whole: u32 = plan
            .segments
            .iter()
            .filter(|s| s.cameras[0] != NO_CAMERA && s.whole[0])
            .map(|s| s.end - s.start)
            .sum();
        assert!(whole as usize > table.luma.len() / 2, "{whole} of {}", table.luma.len());
        let pairs = plan.segments.iter().filter(|s| s.cameras[1] != NO_CAMERA).count();
        assert!(pairs > 0, "no two-camera segment");
        // Every kind of segment against the plain statement: both frames
        // (one camera's segments and two-camera ones), the second alone
        // (tap B alone in the overlap), the first alone, neither.
        let frames: Vec<OwnedYuvFrame> = two_cameras()
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let (w, h) = (c.intrinsics.width, c.intrinsics.height);
                crate::mosaic::testkit::noise_frame(w, h, 7 + i as u64)
            })
            .collect();
        let gains = [
            CameraGains { luma_q8: 300, cb: 5, cr: -7 },
            CameraGains { luma_q8: 220, cb: -3, cr: 9 },
        ];
        for present in [[true, true], [false, true], [true, false], [false, false]] {
            let views: Vec<Option<YuvFrame<'_>>> =
                frames.iter().zip(present).map(|(f, p)| p.then(|| f.as_frame())).collect();
            let mut out = OwnedYuvFrame::filled(0, 0, [0; 3]);
            table.warp(&views, &gains, &mut out).unwrap();
            assert!(out == warp_per_sample(&table, &views, &gains), "frames {present:?}");
        }
    }

    fn warp(table: &WarpTable, frames: &[OwnedYuvFrame], gains: &[CameraGains]) -> OwnedYuvFrame {
        let views: Vec<_> = frames.iter().map(|f| Some(f.as_frame())).collect();
        let mut out = OwnedYuvFrame::filled(0, 0, [0; 3]);
        table.warp(&views, gains, &mut out).unwrap();
        out
    }

    #[test]
    fn floor_points_land_within_a_mosaic_pixel_of_their_world_position() {
        // White discs of 3 cm radius on a dark floor, one in the overlap.
        let spots = [(0.5, 0.4), (1.7, 0.8), (2.9, 1.1), (1.2, 1.3)];
        assert_spots_in_place(&two_cameras(), 0.01, 0.03, &spots);
    }

    #[test]
    fn a_fisheye_places_floor_points_within_a_mosaic_pixel_out_to_60_degrees_off_axis() {
        // 640 x 480 equidistant, about 150 degrees across the diagonal
        // (f = 305 px), 2 m up; spots seen from the image centre out to
        // about 60 degrees off axis, where a camera pixel spans 3 cm radially.
        let fisheye = Equidistant { k1: 0.02, k2: -0.007, k3: 0.001, k4: -0.0001 };
        let cameras = [camera([3.0, 3.0, 2.0], 0.3, [0.01, -0.01], [640, 480], 305.0, fisheye)];
        let spots: Vec<(f64, f64)> = [(330.0, 230.0), (600.0, 250.0), (40.0, 60.0), (560.0, 420.0)]
            .into_iter()
            .map(|(u, v)| cameras[0].pixel_to_plane(PixelPoint::new(u, v), 0.0).unwrap())
            .map(|p| (p.0.x, p.0.y))
            .collect();
        assert_spots_in_place(&cameras, 0.02, 0.07, &spots);
    }

    /// Renders white discs of `radius_m` at `spots` on a dark floor
    /// through `cameras`, warps them into a mosaic of `metres_per_px` and
    /// checks that each disc's centroid lies within a mosaic pixel of
    /// where the layout puts its centre.
    fn assert_spots_in_place(
        cameras: &[Camera],
        metres_per_px: f64,
        radius_m: f64,
        spots: &[(f64, f64)],
    ) {
        let mosaic = mosaic_cameras(cameras);
        let layout = MosaicLayout::around_cameras(&mosaic, metres_per_px, 0.05).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        let floor = |p: FloorPoint| -> [u8; 3] {
            let near = spots.iter().any(|&(x, y)| (p.0.x - x).hypot(p.0.y - y) < radius_m);
            if near {
                [250, 250, 250]
            } else {
                [40, 40, 40]
            }
        };
        let frames: Vec<_> = cameras.iter().map(|c| render_frame(c, floor)).collect();
        let out = warp(&table, &frames, &[]);
        for &(x, y) in spots {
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
            let seen = |c: u8| taps.sees(c);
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
                assert!(table.luma[index].sees(camera));
            }
        }
        // The seam: camera 1's samples whose left neighbour camera 0 leads.
        let seam = outlines
            .iter()
            .filter(|&&(i, c)| c == 1 && i % w > 0 && table.luma[i - 1].leading() == Some(0))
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
            let by_0 = taps.sees(0);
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
