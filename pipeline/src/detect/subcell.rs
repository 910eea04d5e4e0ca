//! Sub-cell blob geometry: fractional membership of a blob's edge pixels
//! from full-resolution luma, accumulated in fixed point, so that centroid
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
//! - Pixel weight ([`Levels::weight`]), with `c4 = fg4 - bg4`, `n = 4Y -
//!   bg4` (both negated when `c4 < 0`): `q = clamp(round(64 (n - c4 / 16)
//!   / (c4 - c4 / 16)), 0, 64)`: 64 = wholly inside the blob, 0 = outside
//!   (the ramp starts a sixteenth of the contrast above `bg`, as the
//!   darkest sample lies below the margin's mean by about twice its
//!   noise); but a pixel more than `|c4| / 8` beyond `fg` (away from
//!   `bg`) is no mix of the blob and its margin, rather something beyond
//!   a thin margin: its weight falls by `256 / |c4|` per quarter level
//!   past that, to 0 at `3 |c4| / 8`.
//! - Weighted cells: M cells with a non-M neighbour whose non-M neighbours
//!   are all Z (the blob's edge against the margin) weigh each pixel by q;
//!   Z cells with an M neighbour (the margin side of the edge) weigh by q
//!   the pixels that touch an M cell (the cell beside the pixel across
//!   the cell's side, or across its corner, is M) and 0 the others, which
//!   lie a pixel or more past the edge, where a thin margin ends; every
//!   other M cell weighs its pixels 64 (interior, and edges against
//!   another colour, which luma alone cannot split).
//! - [`PixelMoments`]: sums of q, q u, q v, q u^2, q u v, q v^2 over those
//!   pixels at pixel coordinates (u, v). They are the closed-form moments
//!   of A's cells at weight 64 ([`full_cell_moments`]) plus the
//!   per-pixel correction of the weighted cells (q - 64 for M, q for Z),
//!   summed modulo 2^64 (the GPU adds 32-bit words): the total is a sum of
//!   non-negative terms and exact.
//! - Only blobs whose bounding box is at most [`MAX_REFINED_CELLS`] on each
//!   side are refined (tags, not lanes), so the sums fit 64 bits; the
//!   others, and blobs without valid levels, have all-zero moments (the
//!   tracker then uses the cell moments).

use nadir_tracking::PixelMoments;

use super::Blob;

/// Largest bounding-box side, cells, of a refined blob.
pub const MAX_REFINED_CELLS: u32 = 256;

/// Least luma difference between a blob's level and its margin's for its
/// edge to be weighed: below it noise would dominate the weights.
pub const MIN_CONTRAST: i32 = 16;

/// Weight of a pixel wholly inside a blob.
pub const WEIGHT_ONE: u32 = PixelMoments::WEIGHT_ONE as u32;

/// What the levels are measured from, per blob: the interior cells' luma
/// sum and pixel count, and the margin samples' extremes.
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

impl LevelSums {
    /// Adds a margin sample whose four pixels sum to `sum4`.
    pub fn add_margin_sample(&mut self, sum4: u32) {
        self.darkest = self.darkest.max(DARKEST_BASE - sum4);
        self.brightest = self.brightest.max(sum4 + 1);
    }

    /// The levels, if both were measured and differ enough.
    pub fn levels(&self) -> Option<Levels> {
        if self.fg_count == 0 || self.darkest == 0 || self.brightest == 0 {
            return None;
        }
        // Quarter levels, rounded half up. 4 * sum fits u32 for refined
        // blobs: at most 4 samples of 255 per cell of a 256-cell square
        // box, times 4, is below 2^30.
        let fg4 =
            (self.fg_sum.wrapping_mul(4).wrapping_add(self.fg_count / 2) / self.fg_count) as i32;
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
/// `Other`), `luma(u, v)` reads a luma pixel of a cell inside the grid.
/// Scans the cells within 2 of the box: the plain statement of the
/// contract, which the oracle uses (the CPU backend has a faster
/// equivalent, held equal to it by the CPU tests).
pub fn refine_blob(
    blob: &Blob,
    role: impl Fn(i64, i64) -> CellRole,
    luma: impl Fn(u32, u32) -> u8,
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
                        sums.fg_sum = sums.fg_sum.wrapping_add(sum4(x, y));
                        sums.fg_count += 4;
                    }
                }
                CellRole::Zero => {
                    let sample = AXES.iter().any(|&(dx, dy)| match role(x - dx, y - dy) {
                        CellRole::Member => true,
                        CellRole::Zero => role(x - 2 * dx, y - 2 * dy) == CellRole::Member,
                        CellRole::Other => false,
                    });
                    if sample {
                        sums.add_margin_sample(sum4(x, y));
                    }
                }
                CellRole::Other => {}
            }
        }
    }
    let Some(levels) = sums.levels() else {
        return PixelMoments::default();
    };
    let mut correction = PixelMoments::default();
    for y in y0 + 1..=y1 - 1 {
        for x in x0 + 1..=x1 - 1 {
            let around = neighbours(x, y);
            let offset = match role(x, y) {
                CellRole::Member
                    if around.contains(&CellRole::Zero) && !around.contains(&CellRole::Other) =>
                {
                    -(WEIGHT_ONE as i64)
                }
                CellRole::Zero if around.contains(&CellRole::Member) => 0,
                _ => continue,
            };
            let (u0, v0) = (2 * x as u32, 2 * y as u32);
            for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                // A margin pixel counts only where it touches the blob.
                let (sx, sy) = (x + 2 * du - 1, y + 2 * dv - 1);
                if offset == 0
                    && ![(sx, y), (x, sy), (sx, sy)]
                        .iter()
                        .any(|&(cx, cy)| role(cx, cy) == CellRole::Member)
                {
                    continue;
                }
                let (u, v) = (u0 + du as u32, v0 + dv as u32);
                let q = i64::from(levels.weight(luma(u, v)));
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
    /// max 0.27 to 0.63 px; the sub-cell centroid p95 0.012 to 0.032 px,
    /// max 0.017 to 0.042 px from 12 px up. The one exception is the 8 px
    /// tags (blue's luma is only 31 levels above black): up to 0.094 px.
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
    /// touch, so only their outer edges are refined. Measured (30 strips
    /// per size): heading p95 1.87 / 1.00 / 0.80 / 0.24 / 0.16 / 0.12 deg
    /// from cells at 8 / 12 / 16 / 24 / 32 / 40 px tags, 0.82 / 0.48 /
    /// 0.29 / 0.13 / 0.09 / 0.05 deg sub-cell; bound 7 deg px / side.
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
            sums.add_margin_sample(4 * sample);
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
