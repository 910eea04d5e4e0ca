//! The blob table: the contract between the detection stage (GPU or CPU)
//! and this crate.
//!
//! The detection stage classifies colours at **chroma resolution**: one
//! *cell* per `cell_size_px` x `cell_size_px` block of luma pixels (2 for
//! 4:2:0 video). Cell (i, j) is column i, row j and covers luma pixels
//! u in `c*i ..= c*i + c - 1`, v in `c*j ..= c*j + c - 1` (c = cell size).
//! A blob is one connected component of cells of one colour class.
//!
//! Every integer field of a [`Blob`] is in **cell units**, so the stage can
//! accumulate them exactly with integer atomics:
//!
//! - `m00` = number of cells, `m10` = sum of i, `m01` = sum of j,
//!   `m20` = sum of i^2, `m11` = sum of i*j, `m02` = sum of j^2;
//! - `bbox`: the smallest and largest i and j of its cells, inclusive;
//! - `area_px` = `m00 * c^2`, the area in full-resolution pixels.
//!
//! The helpers convert to full-resolution raw pixels (markers.md: the
//! centre of the top-left pixel is (0, 0)): the centre of cell i is luma
//! u = c*i + (c-1)/2 (2i + 0.5 for c = 2). [`Blob::covariance_px2`] adds
//! the spread of the c x c pixels inside each cell ((c^2 - 1)/12 per axis),
//! so it is the covariance of the blob's luma pixels, and a square of side
//! L pixels gives (L^2 - 1)/12 on each axis whatever the cell size.
//!
//! A blob may also carry [`PixelMoments`] (`fine`): the same six moments
//! over luma pixels at pixel coordinates, each pixel weighted by its
//! fractional membership in fixed point ([`PixelMoments::WEIGHT_ONE`] =
//! fully inside). The detection stage measures them where it can (its
//! README section says how); when `fine.m00` is 0 there are none, and the
//! helpers use the cell moments.

use nadir_stitching::rig::Colour;
use nadir_stitching::PixelPoint;
use nalgebra::Matrix2;

/// A bounding box in cell units, both ends inclusive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct CellBox {
    /// Smallest column i.
    pub min_i: u32,
    /// Smallest row j.
    pub min_j: u32,
    /// Largest column i.
    pub max_i: u32,
    /// Largest row j.
    pub max_j: u32,
}

impl CellBox {
    /// Number of cells inside the box.
    pub fn cells(&self) -> u64 {
        u64::from(self.max_i - self.min_i + 1) * u64::from(self.max_j - self.min_j + 1)
    }
}

/// Moments over luma pixels weighted by fractional membership: `m00` =
/// sum of w, `m10` = sum of w*u, `m01` = sum of w*v, `m20` = sum of w*u^2,
/// `m11` = sum of w*u*v, `m02` = sum of w*v^2, pixel (u, v) at its centre
/// (markers.md), w in 0..=[`PixelMoments::WEIGHT_ONE`]. All zero: none.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    serde::Serialize,
    serde::Deserialize,
)]
pub struct PixelMoments {
    /// Sum of weights.
    pub m00: u64,
    /// Sum of w*u.
    pub m10: u64,
    /// Sum of w*v.
    pub m01: u64,
    /// Sum of w*u^2.
    pub m20: u64,
    /// Sum of w*u*v.
    pub m11: u64,
    /// Sum of w*v^2.
    pub m02: u64,
}

impl PixelMoments {
    /// The weight of a pixel wholly inside the blob: 6 bits of fraction,
    /// finer than a luma step across any edge the stage refines.
    pub const WEIGHT_ONE: u64 = 64;

    /// Whether there are any (a blob without them has all zero).
    pub fn is_some(&self) -> bool {
        self.m00 > 0
    }
}

/// One connected blob of one colour class; integer fields in cell units
/// (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct Blob {
    /// The colour class of its cells.
    pub class: Colour,
    /// Area in full-resolution pixels: `m00 * cell_size_px^2`.
    pub area_px: u32,
    /// Number of cells.
    pub m00: u64,
    /// Sum of the cells' column i.
    pub m10: u64,
    /// Sum of the cells' row j.
    pub m01: u64,
    /// Sum of i^2.
    pub m20: u64,
    /// Sum of i*j.
    pub m11: u64,
    /// Sum of j^2.
    pub m02: u64,
    /// Bounding box, cells, inclusive.
    pub bbox: CellBox,
    /// Sub-cell moments, pixels; all zero when the stage measured none.
    pub fine: PixelMoments,
}

/// All blobs one camera's detection stage found in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BlobTable {
    /// Index of the camera in the rig (file order).
    pub camera: usize,
    /// Luma pixels per cell side (2 for 4:2:0 chroma).
    pub cell_size_px: u32,
    /// Width of the cell grid: ceil(image width / cell size).
    pub width_cells: u32,
    /// Height of the cell grid: ceil(image height / cell size).
    pub height_cells: u32,
    /// The blobs, in any order.
    pub blobs: Vec<Blob>,
    /// When the camera took the frame, seconds on the frame set's clock
    /// (its own timestamp, `time_offset_s` added); `None`: at the set's
    /// time. An observation is moved to the set's time by its track's
    /// motion before it is fused.
    pub capture_t_s: Option<f64>,
    /// The printed tags decoded in the same frame (empty where the fleet
    /// has none, or the stage does not look for them).
    pub tags: Vec<crate::TagSighting>,
}

impl Blob {
    /// Accumulates a blob from its cells (any order, each once). `None`
    /// when there are no cells or the area overflows `u32`.
    pub fn from_cells(class: Colour, cell_size_px: u32, cells: &[(u32, u32)]) -> Option<Blob> {
        let &(i0, j0) = cells.first()?;
        let mut blob = Blob {
            class,
            area_px: 0,
            m00: 0,
            m10: 0,
            m01: 0,
            m20: 0,
            m11: 0,
            m02: 0,
            bbox: CellBox { min_i: i0, min_j: j0, max_i: i0, max_j: j0 },
            fine: PixelMoments::default(),
        };
        for &(i, j) in cells {
            let (iu, ju) = (u64::from(i), u64::from(j));
            blob.m00 += 1;
            blob.m10 += iu;
            blob.m01 += ju;
            blob.m20 += iu * iu;
            blob.m11 += iu * ju;
            blob.m02 += ju * ju;
            blob.bbox.min_i = blob.bbox.min_i.min(i);
            blob.bbox.min_j = blob.bbox.min_j.min(j);
            blob.bbox.max_i = blob.bbox.max_i.max(i);
            blob.bbox.max_j = blob.bbox.max_j.max(j);
        }
        let cell_area = u64::from(cell_size_px) * u64::from(cell_size_px);
        blob.area_px = u32::try_from(blob.m00 * cell_area).ok()?;
        Some(blob)
    }

    /// Centroid in full-resolution raw pixels: from the sub-cell moments
    /// when there are some, else from the cells.
    pub fn centroid_px(&self, cell_size_px: u32) -> PixelPoint {
        let f = &self.fine;
        if f.is_some() {
            let n = f.m00 as f64;
            return PixelPoint::new(f.m10 as f64 / n, f.m01 as f64 / n);
        }
        let c = f64::from(cell_size_px);
        let n = self.m00 as f64;
        let offset = (c - 1.0) / 2.0;
        PixelPoint::new(c * self.m10 as f64 / n + offset, c * self.m01 as f64 / n + offset)
    }

    /// Covariance of the blob's luma pixels, pixels^2 (module doc), from
    /// the sub-cell moments when there are some.
    pub fn covariance_px2(&self, cell_size_px: u32) -> Matrix2<f64> {
        let f = &self.fine;
        if f.is_some() {
            let central = |a: u64, b: u64, ab: u64| central_moment(f.m00, a, b, ab);
            let xy = central(f.m10, f.m01, f.m11);
            return Matrix2::new(
                central(f.m10, f.m10, f.m20),
                xy,
                xy,
                central(f.m01, f.m01, f.m02),
            );
        }
        // Central moments from exact integers: n*m20 - m10^2 never cancels.
        let n = i128::from(self.m00);
        let central = |a: u64, b: u64, ab: u64| -> f64 {
            (n * i128::from(ab) - i128::from(a) * i128::from(b)) as f64 / (n * n) as f64
        };
        let c = f64::from(cell_size_px);
        let within_cell = (c * c - 1.0) / 12.0;
        let xx = c * c * central(self.m10, self.m10, self.m20) + within_cell;
        let xy = c * c * central(self.m10, self.m01, self.m11);
        let yy = c * c * central(self.m01, self.m01, self.m02) + within_cell;
        Matrix2::new(xx, xy, xy, yy)
    }

    /// Area in full-resolution pixels, from the sub-cell weights when there
    /// are some, else from `m00`.
    pub fn area_px2(&self, cell_size_px: u32) -> f64 {
        if self.fine.is_some() {
            return self.fine.m00 as f64 / PixelMoments::WEIGHT_ONE as f64;
        }
        self.m00 as f64 * f64::from(cell_size_px).powi(2)
    }

    /// Fraction of its bounding box that the blob fills.
    pub fn fill_ratio(&self) -> f64 {
        self.m00 as f64 / self.bbox.cells() as f64
    }

    /// Whether the blob reaches the first or last row or column of the grid
    /// (it may continue outside the image).
    pub fn touches_border(&self, width_cells: u32, height_cells: u32) -> bool {
        let (sides, ends) = self.borders_touched(width_cells, height_cells);
        sides || ends
    }

    /// Which borders of the grid the blob reaches: (the first or last
    /// column, the first or last row).
    pub fn borders_touched(&self, width_cells: u32, height_cells: u32) -> (bool, bool) {
        (
            self.bbox.min_i == 0 || self.bbox.max_i + 1 >= width_cells,
            self.bbox.min_j == 0 || self.bbox.max_j + 1 >= height_cells,
        )
    }

    /// Checks that the moments can come from a set of cells inside the box.
    fn check(&self, width_cells: u32, height_cells: u32, cell_size_px: u32) -> Result<(), String> {
        let b = self.bbox;
        if self.m00 == 0 {
            return Err("m00 is 0".into());
        }
        if b.min_i > b.max_i
            || b.min_j > b.max_j
            || b.max_i >= width_cells
            || b.max_j >= height_cells
        {
            return Err(format!(
                "bbox {b:?} is empty or outside the {width_cells}x{height_cells} grid"
            ));
        }
        if self.m00 > b.cells() {
            return Err(format!("m00 = {} exceeds the {} cells of its bbox", self.m00, b.cells()));
        }
        // Checked: the fields may be anything, and m00 * c^2 overflowed.
        let area = self.m00.checked_mul(u64::from(cell_size_px).pow(2));
        if area != Some(u64::from(self.area_px)) {
            let area = area.map_or("more than u64 holds".into(), |area| area.to_string());
            return Err(format!("area_px = {} but m00 * cell_size_px^2 = {area}", self.area_px));
        }
        // From here m00 <= area_px <= u32::MAX, so n * lo fits u64 and
        // n * m20 fits i128.
        let n = self.m00;
        let inside =
            |sum: u64, lo: u32, hi: u32| sum >= n * u64::from(lo) && sum <= n * u64::from(hi);
        if !inside(self.m10, b.min_i, b.max_i) || !inside(self.m01, b.min_j, b.max_j) {
            return Err("centroid (m10, m01) lies outside the bbox".into());
        }
        let not_covariance = || Err("second moments (m20, m11, m02) are not a covariance".into());
        let n = i128::from(n);
        // m10^2 may not fit i128; then it exceeds n * m20 (< 2^96) and the
        // variance would be negative.
        let variance = |sum: u64, squares: u64| {
            i128::from(sum).checked_pow(2).map(|sum2| n * i128::from(squares) - sum2)
        };
        let (Some(var_i), Some(var_j)) =
            (variance(self.m10, self.m20), variance(self.m01, self.m02))
        else {
            return not_covariance();
        };
        if var_i < 0 || var_j < 0 {
            return not_covariance();
        }
        // Non-negative variances bound m10^2 and m01^2 by n * m20 < 2^96, so
        // m10 * m01 fits i128.
        let cov = n * i128::from(self.m11) - i128::from(self.m10) * i128::from(self.m01);
        // Cauchy-Schwarz in integers; f64 for the product, which may exceed i128.
        if (cov as f64).powi(2) > var_i as f64 * var_j as f64 * (1.0 + 1e-9) {
            return not_covariance();
        }
        self.check_fine(cell_size_px)
    }

    /// Checks the sub-cell moments: a centroid within a cell of the box
    /// (fringe cells lie just outside it) and a covariance.
    fn check_fine(&self, cell_size_px: u32) -> Result<(), String> {
        let f = &self.fine;
        if !f.is_some() {
            return if *f == PixelMoments::default() {
                Ok(())
            } else {
                Err("fine moments without fine.m00".into())
            };
        }
        let (b, c) = (self.bbox, f64::from(cell_size_px));
        let n = f.m00 as f64;
        let (u, v) = (f.m10 as f64 / n, f.m01 as f64 / n);
        let span = |lo: u32, hi: u32| (c * (f64::from(lo) - 1.0), c * (f64::from(hi) + 2.0));
        let ((u_lo, u_hi), (v_lo, v_hi)) = (span(b.min_i, b.max_i), span(b.min_j, b.max_j));
        if !(u_lo..=u_hi).contains(&u) || !(v_lo..=v_hi).contains(&v) {
            return Err("fine centroid lies outside the bbox".into());
        }
        let central = |a: u64, b: u64, ab: u64| central_moment(f.m00, a, b, ab);
        let (xx, xy, yy) = (
            central(f.m10, f.m10, f.m20),
            central(f.m10, f.m01, f.m11),
            central(f.m01, f.m01, f.m02),
        );
        if !(xx >= 0.0 && yy >= 0.0 && xy * xy <= xx * yy * (1.0 + 1e-9) + 1e-9) {
            return Err("fine second moments are not a covariance".into());
        }
        Ok(())
    }
}

/// The central moment (n*ab - a*b) / n^2 of raw moments; exact integers
/// first, so nothing cancels (NaN where a product overflows i128).
fn central_moment(n: u64, a: u64, b: u64, ab: u64) -> f64 {
    let n = i128::from(n);
    match i128::from(a).checked_mul(i128::from(b)) {
        Some(product) => match n.checked_mul(i128::from(ab)) {
            Some(nab) => (nab - product) as f64 / (n as f64 * n as f64),
            None => f64::NAN,
        },
        None => f64::NAN,
    }
}

impl BlobTable {
    /// Checks every blob against the grid; the error names the blob index
    /// and field.
    pub fn check(&self) -> Result<(), String> {
        if self.cell_size_px == 0 || self.width_cells == 0 || self.height_cells == 0 {
            return Err(format!(
                "cell_size_px = {}, grid {}x{}: all must be positive",
                self.cell_size_px, self.width_cells, self.height_cells
            ));
        }
        for (index, blob) in self.blobs.iter().enumerate() {
            blob.check(self.width_cells, self.height_cells, self.cell_size_px)
                .map_err(|reason| format!("blob {index} ({:?}): {reason}", blob.class))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(i0: u32, j0: u32, side: u32) -> Vec<(u32, u32)> {
        (j0..j0 + side).flat_map(|j| (i0..i0 + side).map(move |i| (i, j))).collect()
    }

    #[test]
    fn centroid_and_covariance_are_those_of_the_luma_pixels() {
        let blob = Blob::from_cells(Colour::Red, 2, &square(3, 5, 4)).unwrap();
        // Cells 3..=6 cover luma 6..=13: centre 9.5; rows 5..=8: luma 10..=17, centre 13.5.
        let c = blob.centroid_px(2);
        assert_eq!((c.0.x, c.0.y), (9.5, 13.5));
        // An 8x8 pixel square: (64 - 1)/12 per axis, no cross term.
        let cov = blob.covariance_px2(2);
        assert!((cov[(0, 0)] - 63.0 / 12.0).abs() < 1e-12, "{cov}");
        assert!((cov[(1, 1)] - 63.0 / 12.0).abs() < 1e-12);
        assert_eq!(cov[(0, 1)], 0.0);
        assert_eq!(blob.area_px, 64);
        assert_eq!(blob.fill_ratio(), 1.0);
        assert!(blob.touches_border(7, 20));
        assert!(!blob.touches_border(8, 20));
    }

    #[test]
    fn covariance_is_exact_far_from_the_origin() {
        let blob = Blob::from_cells(Colour::Cyan, 2, &square(5000, 3000, 3)).unwrap();
        let cov = blob.covariance_px2(2);
        assert!((cov[(0, 0)] - 35.0 / 12.0).abs() < 1e-12, "{cov}");
    }

    #[test]
    fn check_names_the_bad_field() {
        let good = Blob::from_cells(Colour::Blue, 2, &square(1, 1, 3)).unwrap();
        let mut table = BlobTable {
            camera: 0,
            cell_size_px: 2,
            width_cells: 10,
            height_cells: 10,
            blobs: vec![good],
            capture_t_s: None,
            tags: Vec::new(),
        };
        assert_eq!(table.check(), Ok(()));
        table.blobs[0].area_px = 5;
        assert!(table.check().unwrap_err().contains("area_px"));
        table.blobs[0] = Blob { m20: 0, ..good };
        assert!(table.check().unwrap_err().contains("second moments"));
        table.blobs[0] = Blob { m10: 1000, ..good };
        assert!(table.check().unwrap_err().contains("centroid"));
        table.blobs[0] = Blob { bbox: CellBox { max_i: 10, ..good.bbox }, ..good };
        assert!(table.check().unwrap_err().contains("blob 0"));
        table.blobs[0] = Blob { m00: 0, ..good };
        assert!(table.check().unwrap_err().contains("m00"));
    }

    #[test]
    fn check_refuses_fields_whose_arithmetic_overflows() {
        // Found by fuzzing (fuzz/, strip_decoder): each of these overflowed
        // inside check instead of being refused.
        let good = Blob::from_cells(Colour::Blue, 2, &square(1, 1, 3)).unwrap();
        let grid = u32::MAX;
        let mut table = BlobTable {
            camera: 0,
            cell_size_px: 2,
            width_cells: grid,
            height_cells: grid,
            blobs: vec![good],
            capture_t_s: None,
            tags: Vec::new(),
        };
        let whole_grid = CellBox { min_i: 0, min_j: 0, max_i: grid - 1, max_j: grid - 1 };
        // m00 * cell_size_px^2 overflows u64.
        table.blobs[0] = Blob { m00: u64::MAX / 2, bbox: whole_grid, ..good };
        assert!(table.check().unwrap_err().contains("area_px"));
        // m10^2 overflows i128: a centroid inside the box, but no variance.
        table.cell_size_px = 1;
        let n = u64::from(u32::MAX);
        let wide = Blob {
            area_px: u32::MAX,
            m00: n,
            m10: n * u64::from(grid - 1),
            m01: n,
            bbox: whole_grid,
            ..good
        };
        table.blobs[0] = wide;
        assert!(table.check().unwrap_err().contains("second moments"));
    }
}
