//! The detection stage: YUV 4:2:0 frames in, blob tables out.
//!
//! Contract, identical for every backend:
//! - one cell per 2x2 luma block and its U, V sample; the cell's luma is the
//!   block mean rounded half up ([`cpu::cell_luma`]);
//! - the cell's class is [`lut::ColourTable::classify`] of (luma, U, V);
//! - blobs are the 8-connected components of equal non-zero class;
//! - each blob carries its class, exact integer raw moments over cell
//!   coordinates (cell (i, j) at column i, row j; its centre is luma pixel
//!   (2i + 0.5, 2j + 0.5)), its inclusive cell bounding box and its
//!   sub-cell moments over luma pixels ([`subcell`]);
//! - this raw table (class as a number, GPU record layout) is converted to
//!   the tracker's [`nadir_tracking::Blob`] at the stage boundary
//!   ([`backend::to_blob_table`]);
//! - the CPU backend lists blobs in raster order of their first cell;
//!   compare other backends' tables after [`normalize`].

/// Luma pixels per cell side: one cell per 4:2:0 chroma sample.
pub const CELL_SIZE_PX: u32 = 2;

pub mod backend;
pub mod cpu;
#[cfg(any(test, feature = "testkit"))]
pub mod fixtures;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod lut;
#[cfg(any(test, feature = "testkit"))]
pub mod oracle;
pub mod subcell;
#[cfg(feature = "tags")]
pub mod tags;

#[cfg(feature = "gpu")]
pub use backend::GpuBackend;
pub use backend::{BackendChoice, CameraFrame, DetectionBackend, HostDevice};
pub use cpu::{CpuBackend, CpuLabeller};
pub use lut::ColourTable;

/// Inclusive bounding box in cell coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CellBox {
    /// Leftmost cell column.
    pub x_min: u32,
    /// Top cell row.
    pub y_min: u32,
    /// Rightmost cell column.
    pub x_max: u32,
    /// Bottom cell row.
    pub y_max: u32,
}

/// One connected component of one colour class, in cell coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Blob {
    /// Colour class (1..=6, see [`lut::colour_of`]).
    pub class: u8,
    /// Cell count.
    pub m00: u64,
    /// Sum of cell columns.
    pub m10: u64,
    /// Sum of cell rows.
    pub m01: u64,
    /// Sum of squared columns.
    pub m20: u64,
    /// Sum of column x row.
    pub m11: u64,
    /// Sum of squared rows.
    pub m02: u64,
    /// Bounding box.
    pub bbox: CellBox,
    /// Sub-cell moments over luma pixels ([`subcell`]); all zero when the
    /// blob was not refined.
    pub fine: nadir_tracking::PixelMoments,
}

impl Blob {
    /// A blob of `class` with no cells yet, its box at cell (x, row).
    pub(crate) fn empty(class: u8, x: u32, row: u32) -> Self {
        Blob {
            class,
            m00: 0,
            m10: 0,
            m01: 0,
            m20: 0,
            m11: 0,
            m02: 0,
            bbox: CellBox { x_min: x, y_min: row, x_max: x, y_max: row },
            fine: Default::default(),
        }
    }
}

/// Sorts a blob table into a canonical order, for comparing backends.
pub fn normalize(blobs: &mut [Blob]) {
    blobs.sort_unstable();
}

/// Whether printed-tag quads can be found on a frame decimated by
/// `factor` (the AprilTag library's rule, for the flag and the site
/// section alike): 1.5 or a whole number from 1 to 8.
pub fn is_tag_decimation(factor: f64) -> bool {
    (factor == 1.5 || factor.fract() == 0.0) && (1.0..=8.0).contains(&factor)
}
