//! Sub-cell blob geometry: fractional membership of a blob's edge pixels
//! from full-resolution luma (or, where chroma has the contrast, each edge
//! cell's chroma), accumulated in fixed point, so that centroid
//! and covariance are measured at pixel precision though classification
//! stays per cell.
//!
//! Contract (every backend; `shaders/detect_subcell.wgsl` on the GPU). For
//! a blob A, a cell is M (a member of A), Z (class 0) or neither (another
//! class, or outside the grid). `sum4(c)` is the sum of cell c's four luma
//! pixels.
//! - Levels: `fg` = the mean luma of A's interior cells (M with its 4
//!   axis neighbours M: all 8 would leave small rotated tags without
//!   any), in quarter levels (4 x the mean), rounded half up. The margin
//!   samples are the Z cells b with, for some axis direction d, b - d M,
//!   or b - d Z and b - 2d M (one or two cells out from the blob across
//!   class-0 cells); `bg` = `sum4` of the darkest of them, or of the
//!   brightest where that lies farther from `fg` (a dark tag on a bright
//!   floor). The extreme, not the mean: where the black margin is thinner
//!   than two cells the samples also see what lies beyond it (the robot's
//!   top, the floor), which a mean would average in ([`LevelSums`],
//!   [`Levels`]). They are valid when both are measured and differ by at
//!   least [`MIN_CONTRAST`] levels (either sign).
//! - Chroma levels: the mean U and V of the same interior cells, and of
//!   the margin samples (each counted once for each axis direction it is
//!   a sample along; a mean, not an extreme: beyond a thin black margin
//!   lie the robot's top and the floor, grey like the margin), in quarter
//!   levels rounded half up; `d` = interior - margin, `c2 = |d|^2`.
//!   Where `c2 >= (4 MIN_CONTRAST)^2` and `c2` exceeds the luma
//!   contrast's square (quarter levels; 0 without luma levels), the blob's
//!   edge is weighed by chroma ([`Membership::Chroma`]): a blue tag is
//!   only some 25 levels of luma above a black margin but over 100 of
//!   chroma from it, and at a camera's bitrate its luma edge is noise
//!   (issue 13's barrel scene: blue tags 1.17 of their area, 0.15 sd).
//!   Otherwise by luma ([`Membership::Luma`]) if its levels are valid.
//! - Pixel weight ([`Levels::weight`]), with `c4 = fg4 - bg4`, `n = 4Y -
//!   bg4` (both negated when `c4 < 0`): `q = clamp(round(64 (n - c4 / 16)
//!   / (c4 - c4 / 16)), 0, 64)`: 64 = wholly inside the blob, 0 = outside
//!   (the ramp starts a sixteenth of the contrast above `bg`, as the
//!   darkest sample lies below the margin's mean by about twice its
//!   noise); but a pixel more than `|c4| / 8` beyond `fg` (away from
//!   `bg`) is no mix of the blob and its margin, rather something beyond
//!   a thin margin: its weight falls by `256 / |c4|` per quarter level
//!   past that, to 0 at `3 |c4| / 8`.
//! - Chroma weight ([`ChromaLevels::weight`]) of a cell of chroma (U, V):
//!   `n = (4U - bg_u4, 4V - bg_v4) . d`, `q = clamp(floor((128 n + c2)
//!   / (2 c2)), 0, 64)`: the share of the cell the blob covers, as 4:2:0
//!   chroma is the mean over the cell; all four pixels of a weighted cell
//!   take it.
//! - Weighted cells: M cells with a non-M neighbour whose non-M neighbours
//!   are all Z (the blob's edge against the margin), and M cells with a Z
//!   axis neighbour whatever their other neighbours (where two tags of a
//!   strip meet, the edge against the margin runs on into the corner;
//!   left whole, a strip's long sides were cell-quantised at every
//!   junction), weigh each pixel by q;
//!   Z cells with an M neighbour (the margin side of the edge) weigh by q
//!   the pixels that touch an M cell (the cell beside the pixel across
//!   the cell's side, or across its corner, is M) and 0 the others, which
//!   lie a pixel or more past the edge, where a thin margin ends; every
//!   other M cell weighs its pixels 64 (interior, edges against another
//!   colour, which luma alone cannot split, and cells beside another
//!   colour that touch class 0 only across a corner). By chroma, a Z
//!   cell's four pixels all take its weight (chroma does not say which
//!   pixels of a cell are covered).
//! - [`PixelMoments`]: sums of q, q u, q v, q u^2, q u v, q v^2 over those
//!   pixels at pixel coordinates (u, v). They are the closed-form moments
//!   of A's cells at weight 64 ([`full_cell_moments`]) plus the
//!   per-pixel correction of the weighted cells (q - 64 for M, q for Z),
//!   summed modulo 2^64 (the GPU adds 32-bit words): the total is a sum of
//!   non-negative terms and exact.
//! - Only blobs whose bounding box is at most [`MAX_REFINED_CELLS`] on each
//!   side are refined (tags, not lanes), so the sums fit 64 bits; the
//!   others, and blobs without a membership (neither luma nor chroma
//!   levels), have all-zero moments (the tracker then uses the cell
//!   moments).

use nadir_tracking::PixelMoments;

use super::Blob;

/// Largest bounding-box side, cells, of a refined blob.
pub const MAX_REFINED_CELLS: u32 = 256;

/// Least luma difference between a blob's level and its margin's for its
/// edge to be weighed by luma, and least chroma distance for it to be
/// weighed by chroma: below it noise would dominate the weights.
pub const MIN_CONTRAST: i32 = 16;

/// Weight of a pixel wholly inside a blob.
pub const WEIGHT_ONE: u32 = PixelMoments::WEIGHT_ONE as u32;

/// What the levels are measured from, per blob: the interior cells' luma
/// sum and pixel count, and the margin samples' extremes; the chroma
/// sums of both.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LevelSums {
    /// Sum of the interior cells' luma pixels.
    pub fg_sum: u32,
    /// Their count.
    pub fg_count: u32,
    /// `DARKEST_BASE - sum4` of the darkest margin sample; 0: none. Kept
    /// so that the GPU takes it with `atomicMax` from a zeroed record.
    pub darkest: u32,
    /// `1 + sum4` of the brightest margin sample; 0: none.
    pub brightest: u32,
    /// Sum of the interior cells' U (`fg_count / 4` cells).
    pub fg_u: u32,
    /// Sum of their V.
    pub fg_v: u32,
    /// Sum of the margin samples' U.
    pub margin_u: u32,
    /// Sum of their V.
    pub margin_v: u32,
    /// Their count.
    pub margin_count: u32,
}

/// How a blob's edge cells are weighed: by luma or by chroma (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Membership {
    /// Each pixel by its luma.
    Luma(Levels),
    /// Each cell by its chroma.
    Chroma(ChromaLevels),
}

/// A blob's chroma levels, quarter levels: the margin's and the
/// difference to the blob's, and its square.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChromaLevels {
    bg_u4: i32,
    bg_v4: i32,
    d_u4: i32,
    d_v4: i32,
    contrast2: i32,
}

impl ChromaLevels {
    /// The fixed-point membership of a cell of chroma (`u`, `v`): its
    /// projection from the margin's chroma towards the blob's, 0 to 64.
    #[inline]
    pub fn weight(&self, u: u8, v: u8) -> i32 {
        let n = (4 * i32::from(u) - self.bg_u4) * self.d_u4
            + (4 * i32::from(v) - self.bg_v4) * self.d_v4;
        let den = 2 * self.contrast2;
        (2 * WEIGHT_ONE as i32 * n + self.contrast2).div_euclid(den).clamp(WEIGHT_MIN, WEIGHT_MAX)
    }
}

impl Membership {
    /// The weight of pixel (`y`) of a cell of chroma (`u`, `v`).
    #[inline]
    pub fn weight(&self, y: u8, u: u8, v: u8) -> i32 {
        match self {
            Membership::Luma(levels) => levels.weight(y),
            Membership::Chroma(chroma) => chroma.weight(u, v),
        }
    }

    /// Whether every pixel of a margin cell takes its weight (chroma), not
    /// only those that touch the blob.
    pub fn whole_cells(&self) -> bool {
        matches!(self, Membership::Chroma(_))
    }
}

/// [`LevelSums::darkest`] of a sample whose `sum4` is 0: one more than
/// the largest `sum4`, so that every sample is above 0.
pub const DARKEST_BASE: u32 = 4 * 255 + 1;

/// A blob's two luma levels, quarter levels, and their difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Levels {
    bg4: i32,
    contrast4: i32,
}

/// Quarter levels of `sum / count`, rounded half up (`count` > 0).
fn quarter_mean(sum: u32, count: u32) -> i32 {
    (sum.wrapping_mul(4).wrapping_add(count / 2) / count) as i32
}

impl LevelSums {
    /// Adds a margin sample whose four pixels sum to `sum4`, of chroma
    /// (`u`, `v`).
    pub fn add_margin_sample(&mut self, sum4: u32, u: u8, v: u8) {
        self.darkest = self.darkest.max(DARKEST_BASE - sum4);
        self.brightest = self.brightest.max(sum4 + 1);
        self.margin_u = self.margin_u.wrapping_add(u32::from(u));
        self.margin_v = self.margin_v.wrapping_add(u32::from(v));
        self.margin_count += 1;
    }

    /// Adds an interior cell whose four pixels sum to `sum4`, of chroma
    /// (`u`, `v`).
    pub fn add_interior_cell(&mut self, sum4: u32, u: u8, v: u8) {
        self.fg_sum = self.fg_sum.wrapping_add(sum4);
        self.fg_count += 4;
        self.fg_u = self.fg_u.wrapping_add(u32::from(u));
        self.fg_v = self.fg_v.wrapping_add(u32::from(v));
    }

    /// How the blob's edge is weighed, if at all (module doc).
    pub fn membership(&self) -> Option<Membership> {
        let luma = self.levels();
        let luma_contrast4 = luma.map_or(0, |l| l.contrast4);
        if self.fg_count >= 4 && self.margin_count > 0 {
            let cells = self.fg_count / 4;
            let bg_u4 = quarter_mean(self.margin_u, self.margin_count);
            let bg_v4 = quarter_mean(self.margin_v, self.margin_count);
            let d_u4 = quarter_mean(self.fg_u, cells) - bg_u4;
            let d_v4 = quarter_mean(self.fg_v, cells) - bg_v4;
            let contrast2 = d_u4 * d_u4 + d_v4 * d_v4;
            if contrast2 >= (4 * MIN_CONTRAST) * (4 * MIN_CONTRAST)
                && contrast2 > luma_contrast4 * luma_contrast4
            {
                return Some(Membership::Chroma(ChromaLevels {
                    bg_u4,
                    bg_v4,
                    d_u4,
                    d_v4,
                    contrast2,
                }));
            }
        }
        luma.map(Membership::Luma)
    }

    /// The levels, if both were measured and differ enough.
    pub fn levels(&self) -> Option<Levels> {
        if self.fg_count == 0 || self.darkest == 0 || self.brightest == 0 {
            return None;
        }
        // Quarter levels, rounded half up. 4 * sum fits u32 for refined
        // blobs: at most 4 samples of 255 per cell of a 256-cell square
        // box, times 4, is below 2^30.
        let fg4 = quarter_mean(self.fg_sum, self.fg_count);
        let dark4 = (DARKEST_BASE - self.darkest) as i32;
        let bright4 = self.brightest as i32 - 1;
        let bg4 = if (fg4 - dark4).abs() >= (fg4 - bright4).abs() { dark4 } else { bright4 };
        let contrast4 = fg4 - bg4;
        (contrast4.abs() >= 4 * MIN_CONTRAST).then_some(Levels { bg4, contrast4 })
    }
}

impl Levels {
    /// The fixed-point membership of a pixel of luma `y`: 64 at the blob's
    /// level, 0 at the margin's, linear between and clamped to that range
    /// (a wider clamp, -32..=96, measured worse: it lets the noise of every
    /// margin pixel in); falling back to 0 past the blob's level (module
    /// doc).
    #[inline]
    pub fn weight(&self, y: u8) -> i32 {
        let mut num = 4 * i32::from(y) - self.bg4;
        let mut den = self.contrast4;
        if den < 0 {
            (num, den) = (-num, -den);
        }
        let beyond = num - den - den / 8;
        if beyond > 0 {
            return (WEIGHT_MAX - 256 * beyond / den).max(WEIGHT_MIN);
        }
        // The darkest sample lies below the margin's level by about twice
        // its noise: the ramp starts a sixteenth of the contrast above it.
        let (num, den) = (num - den / 16, den - den / 16);
        // Rounded half up; floor division, as num may be negative.
        (2 * WEIGHT_ONE as i32 * num + den).div_euclid(2 * den).clamp(WEIGHT_MIN, WEIGHT_MAX)
    }
}

/// Least and greatest pixel weight.
pub const WEIGHT_MIN: i32 = 0;
/// See [`WEIGHT_MIN`].
pub const WEIGHT_MAX: i32 = WEIGHT_ONE as i32;

/// The moments of a blob's cells at full weight, pixels (2 x 2 per cell).
pub fn full_cell_moments(blob: &Blob) -> PixelMoments {
    let w = PixelMoments::WEIGHT_ONE;
    let (n, m10, m01) = (blob.m00, blob.m10, blob.m01);
    // Per cell (i, j): sum u = 8i + 2, sum u^2 = 16i^2 + 8i + 2,
    // sum u v = (4i + 1)(4j + 1), over its pixels u in {2i, 2i+1}, v in {2j, 2j+1}.
    PixelMoments {
        m00: w.wrapping_mul(4 * n),
        m10: w.wrapping_mul(8 * m10 + 2 * n),
        m01: w.wrapping_mul(8 * m01 + 2 * n),
        m20: w.wrapping_mul(16 * blob.m20 + 8 * m10 + 2 * n),
        m11: w.wrapping_mul(16 * blob.m11 + 4 * m10 + 4 * m01 + n),
        m02: w.wrapping_mul(16 * blob.m02 + 8 * m01 + 2 * n),
    }
}

/// Whether a blob's box is small enough to refine.
pub fn refinable(blob: &Blob) -> bool {
    blob.bbox.x_max - blob.bbox.x_min < MAX_REFINED_CELLS
        && blob.bbox.y_max - blob.bbox.y_min < MAX_REFINED_CELLS
}

/// Adds `weight` times pixel (u, v)'s monomials to `sums` (modulo 2^64;
/// `weight` may be negative).
#[inline]
pub fn add_pixel(sums: &mut PixelMoments, u: u32, v: u32, weight: i64) {
    let (u, v) = (u64::from(u), u64::from(v));
    let w = weight as u64;
    sums.m00 = sums.m00.wrapping_add(w);
    sums.m10 = sums.m10.wrapping_add(w.wrapping_mul(u));
    sums.m01 = sums.m01.wrapping_add(w.wrapping_mul(v));
    sums.m20 = sums.m20.wrapping_add(w.wrapping_mul(u * u));
    sums.m11 = sums.m11.wrapping_add(w.wrapping_mul(u * v));
    sums.m02 = sums.m02.wrapping_add(w.wrapping_mul(v * v));
}

/// `a + b` field by field, modulo 2^64.
pub fn add_moments(a: PixelMoments, b: PixelMoments) -> PixelMoments {
    PixelMoments {
        m00: a.m00.wrapping_add(b.m00),
        m10: a.m10.wrapping_add(b.m10),
        m01: a.m01.wrapping_add(b.m01),
        m20: a.m20.wrapping_add(b.m20),
        m11: a.m11.wrapping_add(b.m11),
        m02: a.m02.wrapping_add(b.m02),
    }
}

/// What a cell is to one blob.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellRole {
    /// A cell of the blob.
    Member,
    /// A class-0 cell.
    Zero,
    /// Another class, or outside the grid.
    Other,
}

/// One blob's refinement from a window around it: `role(x, y)` says what
/// cell (x, y) is to the blob (any coordinates; outside the grid is
/// `Other`), `luma(u, v)` reads a luma pixel of a cell inside the grid,
/// `chroma(x, y)` the (U, V) of cell (x, y) inside the grid.
/// Scans the cells within 2 of the box: the plain statement of the
/// contract, which the oracle uses (the CPU backend has a faster
/// equivalent, held equal to it by the CPU tests).
pub fn refine_blob(
    blob: &Blob,
    role: impl Fn(i64, i64) -> CellRole,
    luma: impl Fn(u32, u32) -> u8,
    chroma: impl Fn(u32, u32) -> (u8, u8),
) -> PixelMoments {
    if !refinable(blob) {
        return PixelMoments::default();
    }
    let b = blob.bbox;
    let (x0, x1) = (i64::from(b.x_min) - 2, i64::from(b.x_max) + 2);
    let (y0, y1) = (i64::from(b.y_min) - 2, i64::from(b.y_max) + 2);
    let sum4 = |x: i64, y: i64| {
        let (u, v) = (2 * x as u32, 2 * y as u32);
        u32::from(luma(u, v))
            + u32::from(luma(u + 1, v))
            + u32::from(luma(u, v + 1))
            + u32::from(luma(u + 1, v + 1))
    };
    const AXES: [(i64, i64); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];
    let neighbours = |x: i64, y: i64| {
        [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)]
            .map(|(dx, dy)| role(x + dx, y + dy))
    };
    let mut sums = LevelSums::default();
    for y in y0..=y1 {
        for x in x0..=x1 {
            match role(x, y) {
                CellRole::Member => {
                    if AXES.iter().all(|&(dx, dy)| role(x + dx, y + dy) == CellRole::Member) {
                        let (u, v) = chroma(x as u32, y as u32);
                        sums.add_interior_cell(sum4(x, y), u, v);
                    }
                }
                CellRole::Zero => {
                    // A sample once for each axis direction it lies along.
                    let along = AXES
                        .iter()
                        .filter(|&&(dx, dy)| match role(x - dx, y - dy) {
                            CellRole::Member => true,
                            CellRole::Zero => role(x - 2 * dx, y - 2 * dy) == CellRole::Member,
                            CellRole::Other => false,
                        })
                        .count();
                    if along > 0 {
                        let ((u, v), sample) = (chroma(x as u32, y as u32), sum4(x, y));
                        for _ in 0..along {
                            sums.add_margin_sample(sample, u, v);
                        }
                    }
                }
                CellRole::Other => {}
            }
        }
    }
    let Some(membership) = sums.membership() else {
        return PixelMoments::default();
    };
    let mut correction = PixelMoments::default();
    for y in y0 + 1..=y1 - 1 {
        for x in x0 + 1..=x1 - 1 {
            let around = neighbours(x, y);
            let axis_zero = || AXES.iter().any(|&(dx, dy)| role(x + dx, y + dy) == CellRole::Zero);
            let offset = match role(x, y) {
                CellRole::Member
                    if axis_zero()
                        || (around.contains(&CellRole::Zero)
                            && !around.contains(&CellRole::Other)) =>
                {
                    -(WEIGHT_ONE as i64)
                }
                CellRole::Zero if around.contains(&CellRole::Member) => 0,
                _ => continue,
            };
            let (u0, v0) = (2 * x as u32, 2 * y as u32);
            let (cu, cv) = chroma(x as u32, y as u32);
            for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                // By luma a margin pixel counts only where it touches the blob.
                let (sx, sy) = (x + 2 * du - 1, y + 2 * dv - 1);
                if offset == 0
                    && !membership.whole_cells()
                    && ![(sx, y), (x, sy), (sx, sy)]
                        .iter()
                        .any(|&(cx, cy)| role(cx, cy) == CellRole::Member)
                {
                    continue;
                }
                let (u, v) = (u0 + du as u32, v0 + dv as u32);
                let q = i64::from(membership.weight(luma(u, v), cu, cv));
                add_pixel(&mut correction, u, v, q + offset);
            }
        }
    }
    add_moments(full_cell_moments(blob), correction)
}

#[cfg(test)]
mod tests {
    use nadir_stitching::rig::Colour;

    use super::*;
    use crate::detect::fixtures::{render_strips, Surround, TagStrip};
    use crate::detect::{lut, CellBox, ColourTable, CpuLabeller};

    /// Uniform in [0, 1) from a 64-bit LCG: the poses of the rendered tags.
    fn uniform(state: &mut u64) -> f64 {
        *state =
            state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The largest blob of `colour`, as the tracker sees it.
    fn tag_blob(blobs: &[Blob], colour: Colour) -> Option<nadir_tracking::Blob> {
        blobs
            .iter()
            .filter(|b| lut::colour_of(b.class) == Some(colour))
            .max_by_key(|b| b.m00)
            .and_then(Blob::to_tracking)
    }

    /// Errors sorted ascending: mean, p95 and max.
    fn summary(errors: &mut [f64]) -> (f64, f64, f64) {
        errors.sort_by(f64::total_cmp);
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let p95 = errors[((errors.len() as f64 * 0.95).ceil() as usize - 1).min(errors.len() - 1)];
        (mean, p95, errors[errors.len() - 1])
    }

    /// Issue 13's centroid test: a rendered square tag (8 to 40 px, black
    /// margin of a quarter side but at least 6 px, luma noise [`NOISE`])
    /// at random sub-pixel offsets and rotations, through the CPU backend.
    /// Measured (40 tags per size, the six colours in turn; README,
    /// Detection backends): the cell centroid errs p95 0.21 to 0.39 px,
    /// max 0.27 to 0.63 px; the sub-cell centroid p95 0.007 to 0.022 px,
    /// max 0.012 to 0.030 px from 12 px up (luma only: p95 0.012 to
    /// 0.032, max 0.017 to 0.042). The one exception is the 8 px tags: up
    /// to 0.076 px (0.094 by luma alone, blue being 31 levels above black).
    /// Luma noise of the rendered tags, levels: the simulator's sensor
    /// noise (2 levels on each of R, G, B) in BT.601 luma.
    const NOISE: f64 = 1.2;

    #[test]
    fn rendered_tags_have_their_centroid_within_0_05_px() {
        let table = ColourTable::default();
        let mut labeller = CpuLabeller::new();
        let mut blobs = Vec::new();
        let mut state = 13;
        for side_px in (8..=40).step_by(4) {
            let side_px = side_px as f64;
            let (mut cell_errors, mut fine_errors) = (Vec::new(), Vec::new());
            for trial in 0..40 {
                let colour = Colour::ALL[trial % 6];
                let strip = TagStrip {
                    centre_px: (64.0 + uniform(&mut state), 64.0 + uniform(&mut state)),
                    angle_rad: uniform(&mut state) * std::f64::consts::TAU,
                    side_px,
                    margin_px: (side_px / 4.0).max(6.0),
                    colours: vec![colour],
                    surround: Surround::Floor,
                };
                let frame =
                    render_strips(128, 128, std::slice::from_ref(&strip), NOISE, trial as u64);
                labeller.label(&table, &frame.as_frame(), &mut blobs);
                let blob = tag_blob(&blobs, colour).expect("the tag is found");
                assert!(blob.fine.is_some(), "{colour:?} {side_px} px tag not refined");
                let truth = strip.tag_centre_px(0);
                let error = |blob: &nadir_tracking::Blob| {
                    let c = blob.centroid_px(2).0;
                    (c.x - truth.0).hypot(c.y - truth.1)
                };
                fine_errors.push(error(&blob));
                cell_errors.push(error(&nadir_tracking::Blob { fine: Default::default(), ..blob }));
            }
            let (cell, fine) = (summary(&mut cell_errors), summary(&mut fine_errors));
            eprintln!(
                "tag {side_px:>2} px: cell centroid error mean {:.3} p95 {:.3} max {:.3} px; \
                 sub-cell mean {:.4} p95 {:.4} max {:.4} px",
                cell.0, cell.1, cell.2, fine.0, fine.1, fine.2
            );
            assert!(fine.1 <= 0.05, "{side_px} px: sub-cell p95 {:.3} px", fine.1);
            assert!(fine.1 <= cell.1 / 5.0, "{side_px} px: {fine:?} against cells' {cell:?}");
            let bound = if side_px < 12.0 { 0.1 } else { 0.05 };
            assert!(fine.2 <= bound, "{side_px} px: sub-cell max {:.3} px", fine.2);
        }
    }

    /// The strip's heading from its first and last tags' centroids (as
    /// the strip decoder takes it), on rendered 3-tag strips: adjacent tags
    /// touch, so the edges between them stay whole, but the strip's long
    /// sides are refined up to the junctions. Measured (30 strips per
    /// size): heading p95 1.87 / 1.00 / 0.80 / 0.24 / 0.16 / 0.12 deg from
    /// cells at 8 / 12 / 16 / 24 / 32 / 40 px tags, 0.45 / 0.29 / 0.16 /
    /// 0.07 / 0.06 / 0.05 deg sub-cell (0.95 / 0.55 / 0.27 / 0.13 / 0.07 /
    /// 0.05 with the junction cells left whole; luma only 0.82 / 0.48 /
    /// 0.29 / 0.13 / 0.09 / 0.05).
    #[test]
    fn rendered_strips_have_their_heading_from_sub_cell_centroids() {
        let table = ColourTable::default();
        let mut labeller = CpuLabeller::new();
        let mut blobs = Vec::new();
        let mut state = 29;
        for side_px in [8.0, 12.0, 16.0, 24.0, 32.0, 40.0] {
            let (mut cell_errors, mut fine_errors) = (Vec::new(), Vec::new());
            for trial in 0..30 {
                let first = trial % 6;
                let colours: Vec<Colour> =
                    (0..3).map(|k| Colour::ALL[(first + 2 * k + k / 2) % 6]).collect();
                let strip = TagStrip {
                    centre_px: (96.0 + uniform(&mut state), 96.0 + uniform(&mut state)),
                    angle_rad: uniform(&mut state) * std::f64::consts::TAU,
                    side_px,
                    margin_px: (side_px / 4.0).max(6.0),
                    colours: colours.clone(),
                    surround: Surround::Floor,
                };
                let frame =
                    render_strips(192, 192, std::slice::from_ref(&strip), NOISE, trial as u64);
                labeller.label(&table, &frame.as_frame(), &mut blobs);
                let front = tag_blob(&blobs, colours[0]).expect("front tag");
                let back = tag_blob(&blobs, colours[2]).expect("back tag");
                let heading_error = |front: &nadir_tracking::Blob, back: &nadir_tracking::Blob| {
                    let (f, b) = (front.centroid_px(2).0, back.centroid_px(2).0);
                    let heading = (f.y - b.y).atan2(f.x - b.x);
                    let error = (heading - strip.angle_rad).rem_euclid(std::f64::consts::TAU);
                    error.min(std::f64::consts::TAU - error).to_degrees()
                };
                fine_errors.push(heading_error(&front, &back));
                let cells = |blob: &nadir_tracking::Blob| nadir_tracking::Blob {
                    fine: Default::default(),
                    ..*blob
                };
                cell_errors.push(heading_error(&cells(&front), &cells(&back)));
            }
            let (cell, fine) = (summary(&mut cell_errors), summary(&mut fine_errors));
            eprintln!(
                "strip of 3 x {side_px:>2} px: cell heading error mean {:.3} p95 {:.3} max {:.3} deg; \
                 sub-cell mean {:.3} p95 {:.3} max {:.3} deg",
                cell.0, cell.1, cell.2, fine.0, fine.1, fine.2
            );
            // Half the cells' p95, and 4.5 deg px / side (with the junction
            // cells left whole the 8 and 12 px strips failed both).
            assert!(fine.1 <= 0.5 * cell.1, "{side_px} px: {fine:?} against cells' {cell:?}");
            assert!(fine.1 <= 4.5 / side_px, "{side_px} px: sub-cell p95 {:.3} deg", fine.1);
        }
    }

    /// Centroid errors of `trials` rendered single tags: the cell and the
    /// sub-cell centroids' summaries, and how many tags were refined.
    fn centroid_errors(
        side_px: f64,
        margin_px: f64,
        surround: Surround,
        trials: usize,
        state: &mut u64,
    ) -> ((f64, f64, f64), (f64, f64, f64), usize) {
        let table = ColourTable::default();
        let mut labeller = CpuLabeller::new();
        let mut blobs = Vec::new();
        let (mut cell_errors, mut fine_errors, mut refined) = (Vec::new(), Vec::new(), 0);
        for trial in 0..trials {
            let colour = Colour::ALL[trial % 6];
            let strip = TagStrip {
                centre_px: (64.0 + uniform(state), 64.0 + uniform(state)),
                angle_rad: uniform(state) * std::f64::consts::TAU,
                side_px,
                margin_px,
                colours: vec![colour],
                surround,
            };
            let frame = render_strips(128, 128, std::slice::from_ref(&strip), NOISE, trial as u64);
            labeller.label(&table, &frame.as_frame(), &mut blobs);
            let blob = tag_blob(&blobs, colour).expect("the tag is found");
            refined += usize::from(blob.fine.is_some());
            let truth = strip.tag_centre_px(0);
            let error = |blob: &nadir_tracking::Blob| {
                let c = blob.centroid_px(2).0;
                (c.x - truth.0).hypot(c.y - truth.1)
            };
            fine_errors.push(error(&blob));
            cell_errors.push(error(&nadir_tracking::Blob { fine: Default::default(), ..blob }));
        }
        (summary(&mut cell_errors), summary(&mut fine_errors), refined)
    }

    /// Thin margins (2.5 and 4 px) with the robot's top, the floor or a
    /// striped floor beyond (README, Detection backends). Measured (36
    /// tags per case; 8, 12 and 24 px): sub-cell p95 0.03 to 0.12 px
    /// against the cells' 0.3 to 0.45; before the extremes, the margin-
    /// pixel rule and the fall-back beyond `fg`, up to 0.59 px.
    #[test]
    fn rendered_tags_on_thin_margins_beat_the_cells() {
        let mut state = 17;
        for surround in [
            Surround::Floor,
            Surround::RobotTop { width_px: 8.0 },
            Surround::Texture { period_px: 3.0 },
        ] {
            for side_px in [8.0, 12.0, 24.0] {
                for margin_px in [2.5, 4.0] {
                    let (cell, fine, refined) =
                        centroid_errors(side_px, margin_px, surround, 36, &mut state);
                    eprintln!(
                        "{surround:?} tag {side_px:>2} margin {margin_px}: cell p95 {:.3} max {:.3}; \
                         sub-cell mean {:.3} p95 {:.3} max {:.3} px; refined {refined}",
                        cell.1, cell.2, fine.0, fine.1, fine.2
                    );
                    assert!(refined >= 34, "{surround:?} {side_px} {margin_px}: {refined}");
                    assert!(
                        fine.1 <= 0.2 && fine.1 <= cell.1 / 2.0,
                        "{surround:?} {side_px} {margin_px}: {fine:?}"
                    );
                }
            }
        }
    }

    /// Level sums of one interior cell of luma `fg` and margin samples.
    fn sums(fg: u32, margin: &[u32]) -> LevelSums {
        let mut sums = LevelSums { fg_sum: 4 * fg, fg_count: 4, ..Default::default() };
        for &sample in margin {
            sums.add_margin_sample(4 * sample, 128, 128);
        }
        sums
    }

    #[test]
    fn weights_interpolate_between_the_levels_clamp_and_fall_back_beyond() {
        // The darkest sample is the margin: the robot's top (70) is not.
        let levels = sums(116, &[70, 16, 40]).levels().unwrap();
        assert_eq!(levels.weight(16), 0);
        assert_eq!(levels.weight(10), 0);
        // The ramp starts a sixteenth of the contrast up (22.25).
        assert_eq!(levels.weight(22), 0);
        assert_eq!(levels.weight(69), 32);
        assert_eq!(levels.weight(116), 64);
        // Up to an eighth of the contrast past the level: still 64.
        assert_eq!(levels.weight(128), 64);
        // Then down to 0 at three eighths past it.
        assert_eq!(levels.weight(141), 32);
        assert_eq!(levels.weight(154), 0);
        assert_eq!(levels.weight(200), 0);
        // A dark blob on a bright margin: the brightest sample, the
        // farther from the blob's level.
        let dark = sums(16, &[116, 20]).levels().unwrap();
        assert_eq!(dark.weight(63), 32);
        assert_eq!(dark.weight(16), 64);
        assert_eq!(dark.weight(255), 0);
        // Too little contrast, or nothing measured: no levels.
        assert_eq!(sums(30, &[16]).levels(), None);
        assert_eq!(sums(116, &[]).levels(), None);
        assert_eq!(LevelSums { fg_count: 0, ..sums(116, &[16]) }.levels(), None);
    }

    /// Level sums of 9 interior cells of luma `fg` and chroma `fg_uv`,
    /// and 12 margin samples of luma `bg` and chroma `bg_uv`.
    fn colour_sums(fg: u32, fg_uv: (u8, u8), bg: u32, bg_uv: (u8, u8)) -> LevelSums {
        let mut sums = LevelSums::default();
        for _ in 0..9 {
            sums.add_interior_cell(4 * fg, fg_uv.0, fg_uv.1);
        }
        for _ in 0..12 {
            sums.add_margin_sample(4 * bg, bg_uv.0, bg_uv.1);
        }
        sums
    }

    #[test]
    fn a_blue_tag_is_weighed_by_chroma_and_a_yellow_one_by_luma() {
        // BT.601 limited range: blue (41, 240, 110), yellow (210, 16, 146),
        // a black margin (16, 128, 128).
        let black = (16, (128, 128));
        let blue = colour_sums(41, (240, 110), black.0, black.1);
        let Some(Membership::Chroma(chroma)) = blue.membership() else {
            panic!("{:?}", blue.membership());
        };
        assert_eq!(chroma.weight(240, 110), 64);
        assert_eq!(chroma.weight(128, 128), 0);
        // A cell half covered has half the blob's chroma over the margin's.
        assert_eq!(chroma.weight(184, 119), 32);
        // Past either level: clamped.
        assert_eq!(chroma.weight(255, 100), 64);
        assert_eq!(chroma.weight(100, 140), 0);
        // Half a pixel of the cell per pixel: all four take the cell's share.
        assert!(Membership::Chroma(chroma).whole_cells());
        let yellow = colour_sums(210, (16, 146), black.0, black.1);
        assert!(matches!(yellow.membership(), Some(Membership::Luma(_))), "{yellow:?}");
        // Grey on grey: neither.
        assert_eq!(colour_sums(40, (128, 128), 30, (130, 126)).membership(), None);
        // No margin sample: nothing to weigh against.
        let mut lone = LevelSums::default();
        lone.add_interior_cell(4 * 41, 240, 110);
        assert_eq!(lone.membership(), None);
    }

    #[test]
    fn full_cells_have_the_moments_of_their_pixels() {
        let mut blob = Blob::empty(1, 3, 5);
        let cells = [(3u64, 5u64), (4, 5), (3, 6)];
        let mut direct = PixelMoments::default();
        for (i, j) in cells {
            blob.m00 += 1;
            blob.m10 += i;
            blob.m01 += j;
            blob.m20 += i * i;
            blob.m11 += i * j;
            blob.m02 += j * j;
            for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                add_pixel(&mut direct, 2 * i as u32 + du, 2 * j as u32 + dv, 64);
            }
        }
        blob.bbox = CellBox { x_min: 3, y_min: 5, x_max: 4, y_max: 6 };
        assert_eq!(full_cell_moments(&blob), direct);
    }
}
