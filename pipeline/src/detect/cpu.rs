//! The CPU backend: classification, 8-connected components and blob
//! statistics in one pass over each frame, run by run.
//!
//! Each cell row is classified through the [`ColourTable`], cut into runs
//! of equal class, and each run is joined (union-find) with the runs of the
//! same class touching it in the row above, diagonals included. Moments of a
//! run have closed forms, so statistics cost per run, not per cell: the work
//! beyond classification scales with the foreground, a few percent of a
//! floor.
//!
//! Then each small blob is refined ([`subcell`]): its box and a margin of
//! cells around it, from its own runs, the frame's class image and the
//! luma plane; only cells near blobs are visited.

use super::lut::ColourTable;
use nadir_tracking::PixelMoments;

use super::subcell::{
    self, add_moments, add_pixel, full_cell_moments, ChromaLevels, LevelSums, Membership,
    WEIGHT_ONE,
};
use super::Blob;
use crate::frame::YuvFrame;
use crate::video::yuv::ColourStandard;

/// A horizontal run of cells of one class.
#[derive(Debug, Clone, Copy)]
struct Run {
    x_first: u32,
    x_last: u32,
    row: u32,
    class: u8,
}

/// Reusable buffers of the CPU backend for one camera: allocated once,
/// grown as needed, never per frame once warm.
#[derive(Debug, Default)]
pub struct CpuLabeller {
    /// The frame's class image, row by row.
    classes: Vec<u8>,
    runs: Vec<Run>,
    parent: Vec<u32>,
    blob_of_root: Vec<u32>,
    /// Blob of each run, then (refining) runs ordered by blob.
    blob_of_run: Vec<u32>,
    runs_by_blob: Vec<u32>,
    first_run_of_blob: Vec<u32>,
    /// Roles of the cells around the blob being refined, over its box
    /// and a margin ([`MEMBER`], [`ZERO`], [`OTHER`]).
    window: Vec<u8>,
    /// The blob's weighted member cells, then its weighted class-0 cells
    /// (window columns and rows), while refining.
    edges: Vec<(u32, u32)>,
    ring: Vec<(u32, u32)>,
    /// The spans of the current class row that classifying did not find
    /// all floor (whole grey chunks are skipped when finding runs).
    spans: Vec<std::ops::Range<usize>>,
}

/// Cells of margin around a blob's box in its refinement window: the
/// contract looks at most two cells out from the blob (its members lie in
/// the box).
const WINDOW_MARGIN: u32 = 2;

/// Roles of a cell to the blob being refined, as bits, so that those of a
/// neighbourhood OR together: a member of the blob ([`CellRole::Member`]),
/// ...
const MEMBER: u8 = 1;
/// ... a class-0 cell ([`CellRole::Zero`]), ...
const ZERO: u8 = 2;
/// ... or another ([`CellRole::Other`]);
const OTHER: u8 = 4;
/// and, on a class-0 cell, that it is already listed as weighted.
const LISTED: u8 = 8;

/// Whether a blob may have an interior cell (a member whose 4 axis
/// neighbours are members): without one it has no level, and no moments.
fn may_have_interior(blob: &Blob) -> bool {
    blob.m00 >= 5
        && blob.bbox.x_max - blob.bbox.x_min >= 2
        && blob.bbox.y_max - blob.bbox.y_min >= 2
}

/// One blob's refinement window: the cells of its box and
/// [`WINDOW_MARGIN`] around it, row by row from cell (`x0`, `y0`), and the
/// frame's luma and chroma (the roles apart). The contract of [`subcell`] ([`subcell::refine_blob`]
/// states it plainly) in one pass over the blob's cells and one over its
/// weighted cells.
struct Window<'a> {
    width: usize,
    x0: i64,
    y0: i64,
    frame: &'a YuvFrame<'a>,
}

impl Window<'_> {
    /// The refined moments of `blob`, whose runs are `runs` and roles
    /// `roles`; `edges` and `ring` are scratch (window cells, x and y).
    fn refine(
        &self,
        blob: &Blob,
        runs: impl Iterator<Item = Run>,
        roles: &mut [u8],
        edges: &mut Vec<(u32, u32)>,
        ring: &mut Vec<(u32, u32)>,
    ) -> PixelMoments {
        let w = self.width as isize;
        let axes = [(1, 0), (-1, 0), (0, 1), (0, -1)].map(|(dx, dy)| (dx, dy, dx + dy * w));
        let around = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)]
            .map(|(dx, dy)| (dx, dy, dx + dy * w));
        let mut sums = LevelSums::default();
        edges.clear();
        ring.clear();
        let (stride, uv_stride) = (self.frame.y_stride, self.frame.uv_stride);
        for run in runs {
            let wy = (i64::from(run.row) - self.y0) as usize;
            let first = (i64::from(run.x_first) - self.x0) as usize;
            let last = first + (run.x_last - run.x_first) as usize;
            // The run's rows of luma (two) and chroma, from its first cell.
            let (row, x_first) = (run.row as usize, run.x_first as usize);
            let top = &self.frame.y[2 * row * stride + 2 * x_first..];
            let bottom = &self.frame.y[(2 * row + 1) * stride + 2 * x_first..];
            let u_row = &self.frame.u[row * uv_stride + x_first..];
            let v_row = &self.frame.v[row * uv_stride + x_first..];
            let interior = |k: usize, sums: &mut LevelSums| {
                sums.add_interior_cell(cell_sum(top, bottom, k), u_row[k], v_row[k]);
            };
            // A cell's 3 x 3 roles ORed, as three columns sliding along
            // the run (its own MEMBER bit changes none of the tests, nor do
            // the LISTED bits set meanwhile).
            let at_row = wy * self.width;
            let column = |roles: &[u8], wx: usize| {
                roles[at_row - self.width + wx]
                    | roles[at_row + wx]
                    | roles[at_row + self.width + wx]
            };
            let (mut left, mut centre) = (column(roles, first - 1), column(roles, first));
            for wx in first..=last {
                let right = column(roles, wx + 1);
                let neighbours = left | centre | right;
                (left, centre) = (centre, right);
                let cell = at_row + wx;
                let at = |offset: isize| roles[cell.wrapping_add_signed(offset)];
                if neighbours == MEMBER {
                    interior(wx - first, &mut sums);
                    continue;
                }
                // Whether class 0 lies beside it along an axis.
                let mut axis_zero = false;
                if axes.iter().all(|&(_, _, offset)| at(offset) == MEMBER) {
                    interior(wx - first, &mut sums);
                } else {
                    // Margin samples one or two cells out across class 0.
                    for (dx, dy, offset) in axes {
                        if at(offset) & ZERO != 0 {
                            axis_zero = true;
                            let (x, y) = (wx.wrapping_add_signed(dx), wy.wrapping_add_signed(dy));
                            let (u, v) = self.chroma(x, y);
                            sums.add_margin_sample(self.sum4(x, y), u, v);
                            if at(2 * offset) & ZERO != 0 {
                                let (x, y) = (x.wrapping_add_signed(dx), y.wrapping_add_signed(dy));
                                let (u, v) = self.chroma(x, y);
                                sums.add_margin_sample(self.sum4(x, y), u, v);
                            }
                        }
                    }
                }
                if neighbours & ZERO == 0 {
                    continue;
                }
                // Against the margin only, or along an axis (into the
                // corner where two tags meet): the contract's edge cells.
                if neighbours & OTHER == 0 || axis_zero {
                    edges.push((wx as u32, wy as u32));
                }
                for (dx, dy, offset) in around {
                    let next = cell.wrapping_add_signed(offset);
                    if roles[next] == ZERO {
                        roles[next] = ZERO | LISTED;
                        let (x, y) = (wx.wrapping_add_signed(dx), wy.wrapping_add_signed(dy));
                        ring.push((x as u32, y as u32));
                    }
                }
            }
        }
        let levels = match sums.membership() {
            None => return PixelMoments::default(),
            Some(Membership::Chroma(chroma)) => {
                return self.refine_by_chroma(blob, chroma, edges, ring)
            }
            Some(Membership::Luma(levels)) => levels,
        };
        // Each luma level's weight, computed once (u8::MAX: not yet).
        let mut weights = [u8::MAX; 256];
        let mut weight = |y: u8| {
            let q = &mut weights[usize::from(y)];
            if *q == u8::MAX {
                *q = levels.weight(y) as u8;
            }
            i64::from(*q)
        };
        let mut correction = PixelMoments::default();
        let one = WEIGHT_ONE as i64;
        for &(wx, wy) in edges.iter() {
            let (u0, v0, base) = self.pixel(wx as usize, wy as usize);
            for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let q =
                    weight(self.frame.y[base + dv as usize * self.frame.y_stride + du as usize]);
                add_pixel(&mut correction, u0 + du, v0 + dv, q - one);
            }
        }
        for &(wx, wy) in ring.iter() {
            let cell = wy as usize * self.width + wx as usize;
            let (u0, v0, base) = self.pixel(wx as usize, wy as usize);
            for (du, dv) in [(0u32, 0u32), (1, 0), (0, 1), (1, 1)] {
                // A margin pixel counts only where it touches the blob.
                let (sx, sy) = (2 * du as isize - 1, (2 * dv as isize - 1) * w);
                let touching = roles[cell.wrapping_add_signed(sx)]
                    | roles[cell.wrapping_add_signed(sy)]
                    | roles[cell.wrapping_add_signed(sx + sy)];
                if touching & MEMBER == 0 {
                    continue;
                }
                let q =
                    weight(self.frame.y[base + dv as usize * self.frame.y_stride + du as usize]);
                add_pixel(&mut correction, u0 + du, v0 + dv, q);
            }
        }
        add_moments(full_cell_moments(blob), correction)
    }

    /// [`Self::refine`]'s weighted cells weighed by chroma: each cell's
    /// four pixels take its weight, margin cells whole.
    fn refine_by_chroma(
        &self,
        blob: &Blob,
        chroma: ChromaLevels,
        edges: &[(u32, u32)],
        ring: &[(u32, u32)],
    ) -> PixelMoments {
        let mut correction = PixelMoments::default();
        let one = WEIGHT_ONE as i64;
        for (cells, offset) in [(edges, -one), (ring, 0)] {
            for &(wx, wy) in cells {
                let (u, v) = self.chroma(wx as usize, wy as usize);
                let q = i64::from(chroma.weight(u, v)) + offset;
                if q == 0 {
                    continue;
                }
                let (u0, v0, _) = self.pixel(wx as usize, wy as usize);
                for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    add_pixel(&mut correction, u0 + du, v0 + dv, q);
                }
            }
        }
        add_moments(full_cell_moments(blob), correction)
    }

    /// The chroma (U, V) of window cell (`wx`, `wy`) (a cell in the grid).
    #[inline]
    fn chroma(&self, wx: usize, wy: usize) -> (u8, u8) {
        let x = (self.x0 + wx as i64) as usize;
        let y = (self.y0 + wy as i64) as usize;
        let index = y * self.frame.uv_stride + x;
        (self.frame.u[index], self.frame.v[index])
    }

    /// The pixel coordinates of window cell (`wx`, `wy`)'s top-left pixel
    /// and its index in the luma plane.
    #[inline]
    fn pixel(&self, wx: usize, wy: usize) -> (u32, u32, usize) {
        let u = 2 * (self.x0 + wx as i64) as u32;
        let v = 2 * (self.y0 + wy as i64) as u32;
        (u, v, v as usize * self.frame.y_stride + u as usize)
    }

    /// The sum of window cell (`wx`, `wy`)'s four luma pixels (a cell in
    /// the grid).
    #[inline]
    fn sum4(&self, wx: usize, wy: usize) -> u32 {
        let (_, _, base) = self.pixel(wx, wy);
        let luma = self.frame.y;
        cell_sum(&luma[base..], &luma[base + self.frame.y_stride..], 0)
    }
}

impl CpuLabeller {
    /// A labeller with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Finds every blob of `frame` into `blobs` (cleared first), ordered by
    /// each blob's first cell in raster order.
    pub fn label(&mut self, table: &ColourTable, frame: &YuvFrame<'_>, blobs: &mut Vec<Blob>) {
        blobs.clear();
        self.runs.clear();
        self.parent.clear();
        let cell_width = frame.cell_width();
        self.classes.resize(cell_width * frame.cell_height(), 0);

        let mut previous_row = 0..0;
        for row in 0..frame.cell_height() {
            let classes = &mut self.classes[row * cell_width..][..cell_width];
            classify_row(table, frame, row, classes, &mut self.spans);
            let current_start = self.runs.len();
            for span in &self.spans {
                push_runs(&classes[span.clone()], span.start, row as u32, &mut self.runs);
            }
            for index in current_start..self.runs.len() {
                self.parent.push(index as u32);
            }
            self.join_with_previous(previous_row.clone(), current_start..self.runs.len());
            previous_row = current_start..self.runs.len();
        }
        self.collect(blobs);
        self.refine(frame, blobs);
    }

    /// Fills each refinable blob's sub-cell moments ([`subcell`]).
    fn refine(&mut self, frame: &YuvFrame<'_>, blobs: &mut [Blob]) {
        // Runs grouped by blob (a counting sort), so each blob's window
        // is painted from its own runs.
        self.first_run_of_blob.clear();
        self.first_run_of_blob.resize(blobs.len() + 1, 0);
        for &blob in &self.blob_of_run {
            self.first_run_of_blob[blob as usize + 1] += 1;
        }
        for index in 0..blobs.len() {
            self.first_run_of_blob[index + 1] += self.first_run_of_blob[index];
        }
        self.runs_by_blob.clear();
        self.runs_by_blob.resize(self.runs.len(), 0);
        let mut next = self.first_run_of_blob.clone();
        for (run, &blob) in self.blob_of_run.iter().enumerate() {
            self.runs_by_blob[next[blob as usize] as usize] = run as u32;
            next[blob as usize] += 1;
        }
        let (cell_width, cell_height) = (frame.cell_width() as i64, frame.cell_height() as i64);
        for (index, blob) in blobs.iter_mut().enumerate() {
            if !subcell::refinable(blob) || !may_have_interior(blob) {
                continue;
            }
            let b = blob.bbox;
            let margin = i64::from(WINDOW_MARGIN);
            let (x0, y0) = (i64::from(b.x_min) - margin, i64::from(b.y_min) - margin);
            let width = (b.x_max - b.x_min + 1 + 2 * WINDOW_MARGIN) as usize;
            let height = (b.y_max - b.y_min + 1 + 2 * WINDOW_MARGIN) as usize;
            // Roles from the class image (outside the grid: other), then
            // the blob's own runs painted over them.
            self.window.clear();
            self.window.resize(width * height, OTHER);
            let (gx0, gx1) = (x0.max(0), (x0 + width as i64).min(cell_width));
            for (wy, row) in self.window.chunks_exact_mut(width).enumerate() {
                let y = y0 + wy as i64;
                if y < 0 || y >= cell_height || gx0 >= gx1 {
                    continue;
                }
                let classes =
                    &self.classes[(y * cell_width) as usize..][gx0 as usize..gx1 as usize];
                let roles = &mut row[(gx0 - x0) as usize..(gx1 - x0) as usize];
                for (role, &class) in roles.iter_mut().zip(classes) {
                    *role = if class == 0 { ZERO } else { OTHER };
                }
            }
            let runs =
                self.first_run_of_blob[index] as usize..self.first_run_of_blob[index + 1] as usize;
            for &run in &self.runs_by_blob[runs.clone()] {
                let run = self.runs[run as usize];
                let row = (i64::from(run.row) - y0) as usize * width;
                let first = (i64::from(run.x_first) - x0) as usize;
                let last = (i64::from(run.x_last) - x0) as usize;
                self.window[row + first..=row + last].fill(MEMBER);
            }
            let window = Window { width, x0, y0, frame };
            let runs = self.runs_by_blob[runs].iter().map(|&run| self.runs[run as usize]);
            blob.fine =
                window.refine(blob, runs, &mut self.window, &mut self.edges, &mut self.ring);
        }
    }

    /// Unions each run of the current row with the touching runs of the
    /// same class in the previous row (8-connectivity: runs touch when
    /// their column spans overlap or meet diagonally).
    fn join_with_previous(
        &mut self,
        previous: std::ops::Range<usize>,
        current: std::ops::Range<usize>,
    ) {
        let mut first_candidate = previous.start;
        for index in current {
            let run = self.runs[index];
            // Previous-row runs are sorted by column; skip those entirely left.
            while first_candidate < previous.end
                && self.runs[first_candidate].x_last + 1 < run.x_first
            {
                first_candidate += 1;
            }
            let mut above = first_candidate;
            while above < previous.end && self.runs[above].x_first <= run.x_last + 1 {
                if self.runs[above].class == run.class {
                    union(&mut self.parent, above as u32, index as u32);
                }
                above += 1;
            }
        }
    }

    fn collect(&mut self, blobs: &mut Vec<Blob>) {
        const UNASSIGNED: u32 = u32::MAX;
        self.blob_of_root.clear();
        self.blob_of_root.resize(self.runs.len(), UNASSIGNED);
        self.blob_of_run.clear();
        for index in 0..self.runs.len() {
            let root = find(&mut self.parent, index as u32) as usize;
            let run = self.runs[index];
            if self.blob_of_root[root] == UNASSIGNED {
                self.blob_of_root[root] = blobs.len() as u32;
                blobs.push(Blob::empty(run.class, run.x_first, run.row));
            }
            blobs[self.blob_of_root[root] as usize].add_run(run.x_first, run.x_last, run.row);
            self.blob_of_run.push(self.blob_of_root[root]);
        }
    }
}

/// The class image of a frame alone (cell classes, row by row), without
/// labelling: the first stage on its own, for pictures and benchmarks.
pub fn classify_frame(table: &ColourTable, frame: &YuvFrame<'_>, classes: &mut Vec<u8>) {
    let width = frame.cell_width();
    classes.resize(width * frame.cell_height(), 0);
    let mut spans = Vec::new();
    for (row, out) in classes.chunks_exact_mut(width.max(1)).enumerate().take(frame.cell_height()) {
        classify_row(table, frame, row, out, &mut spans);
    }
}

/// Classifies one row of cells into `out`; `spans` gets the parts of the
/// row that are not known to be class 0 (chunks of grey floor are).
fn classify_row(
    table: &ColourTable,
    frame: &YuvFrame<'_>,
    row: usize,
    out: &mut [u8],
    spans: &mut Vec<std::ops::Range<usize>>,
) {
    spans.clear();
    let mut open: Option<usize> = None;
    let luma_top = &frame.y[2 * row * frame.y_stride..][..frame.width as usize];
    let luma_bottom = &frame.y[(2 * row + 1) * frame.y_stride..][..frame.width as usize];
    let u = &frame.u[row * frame.uv_stride..][..out.len()];
    let v = &frame.v[row * frame.uv_stride..][..out.len()];
    let classify_cells = |cells: std::ops::Range<usize>, out: &mut [u8]| {
        for cell in cells {
            let (u, v) = (u[cell], v[cell]);
            out[cell] = if table.chroma_may_colour(u, v) {
                table.classify(cell_luma(luma_top, luma_bottom, cell), u, v)
            } else {
                0
            };
        }
    };
    let mut done = 0;
    if let Some(grey) = table.grey_box() {
        // Floor is grey: test 16 cells' chroma at once (the compiler
        // vectorises this) and skip the chunk when all lie in the box.
        while done + GREY_CHUNK <= out.len() {
            let u: &[u8; GREY_CHUNK] = u[done..done + GREY_CHUNK].try_into().expect("a chunk");
            let v: &[u8; GREY_CHUNK] = v[done..done + GREY_CHUNK].try_into().expect("a chunk");
            // Byte arithmetic only, so that it compiles to SIMD: a byte of
            // `outside` is non-zero where (U, V) lies outside the box.
            let mut outside = 0u8;
            for i in 0..GREY_CHUNK {
                outside |= u[i].wrapping_sub(grey.u_low).saturating_sub(grey.u_span)
                    | v[i].wrapping_sub(grey.v_low).saturating_sub(grey.v_span);
            }
            if outside != 0 {
                classify_cells(done..done + GREY_CHUNK, out);
                open.get_or_insert(done);
            } else {
                out[done..done + GREY_CHUNK].fill(0);
                if let Some(start) = open.take() {
                    spans.push(start..done);
                }
            }
            done += GREY_CHUNK;
        }
    }
    classify_cells(done..out.len(), out);
    let start = open.unwrap_or(done);
    if start < out.len() {
        spans.push(start..out.len());
    }
}

/// Cells whose chroma is tested against the grey box at once.
const GREY_CHUNK: usize = 16;

/// The mean luma of a cell's 2x2 block, rounded half up: the one rule every
/// backend uses.
#[inline]
pub fn cell_luma(luma_top: &[u8], luma_bottom: &[u8], cell: usize) -> u8 {
    ((cell_sum(luma_top, luma_bottom, cell) + 2) >> 2) as u8
}

/// The sum of a cell's four luma pixels, from the rows of luma it spans.
#[inline]
fn cell_sum(luma_top: &[u8], luma_bottom: &[u8], cell: usize) -> u32 {
    u32::from(luma_top[2 * cell])
        + u32::from(luma_top[2 * cell + 1])
        + u32::from(luma_bottom[2 * cell])
        + u32::from(luma_bottom[2 * cell + 1])
}

/// Appends the runs of `classes`, the cells of row `row` from column
/// `first` on.
fn push_runs(classes: &[u8], first: usize, row: u32, runs: &mut Vec<Run>) {
    let mut x = 0;
    while x < classes.len() {
        // Most cells are floor: skip zeros eight at a time.
        while x + 8 <= classes.len()
            && u64::from_ne_bytes(classes[x..x + 8].try_into().unwrap()) == 0
        {
            x += 8;
        }
        while x < classes.len() && classes[x] == 0 {
            x += 1;
        }
        if x == classes.len() {
            break;
        }
        let class = classes[x];
        let start = x;
        while x < classes.len() && classes[x] == class {
            x += 1;
        }
        runs.push(Run {
            x_first: (first + start) as u32,
            x_last: (first + x) as u32 - 1,
            row,
            class,
        });
    }
}

fn find(parent: &mut [u32], mut node: u32) -> u32 {
    while parent[node as usize] != node {
        // Path halving keeps trees flat without recursion.
        let grandparent = parent[parent[node as usize] as usize];
        parent[node as usize] = grandparent;
        node = grandparent;
    }
    node
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let root_a = find(parent, a);
    let root_b = find(parent, b);
    // The smaller index becomes the root, so a blob's root is its first run
    // in raster order.
    if root_a < root_b {
        parent[root_b as usize] = root_a;
    } else if root_b < root_a {
        parent[root_a as usize] = root_b;
    }
}

impl Blob {
    fn add_run(&mut self, x_first: u32, x_last: u32, row: u32) {
        let n = (x_last - x_first + 1) as u64;
        let (a, b, y) = (x_first as u64, x_last as u64, row as u64);
        let sum_x = n * (a + b) / 2;
        // Sum of squares a^2 + ... + b^2 from the prefix formula k(k+1)(2k+1)/6.
        let prefix = |k: u64| k * (k + 1) * (2 * k + 1) / 6;
        let sum_xx = prefix(b) - if a == 0 { 0 } else { prefix(a - 1) };
        self.m00 += n;
        self.m10 += sum_x;
        self.m01 += n * y;
        self.m20 += sum_xx;
        self.m11 += y * sum_x;
        self.m02 += n * y * y;
        self.bbox.x_min = self.bbox.x_min.min(x_first);
        self.bbox.x_max = self.bbox.x_max.max(x_last);
        self.bbox.y_min = self.bbox.y_min.min(row);
        self.bbox.y_max = self.bbox.y_max.max(row);
    }
}

/// The CPU backend for a whole frame set: one [`CpuLabeller`] per camera,
/// cameras spread over up to `threads` scoped threads (1 = all on the
/// caller's thread, which embedding hosts may prefer).
#[derive(Debug)]
pub struct CpuBackend {
    table: ColourTable,
    /// The same ranges for other colour standards, by
    /// [`ColourStandard::index`], built when a frame first needs one.
    other_standards: [Option<ColourTable>; 4],
    labellers: Vec<CpuLabeller>,
    threads: usize,
    /// Sets detected by `submit` and not yet collected (the trait's queue).
    pub(super) done: std::collections::VecDeque<Vec<nadir_tracking::BlobTable>>,
    /// Raw blob tables, reused from set to set.
    pub(super) scratch: Vec<Vec<Blob>>,
    /// Printed tags, found after the colours.
    pub(super) tags: super::backend::TagStage,
}

impl CpuBackend {
    /// A backend classifying through `table`, using at most `threads`
    /// threads (0 = the machine's available parallelism).
    pub fn new(table: ColourTable, threads: usize) -> Self {
        let threads = if threads == 0 {
            std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
        } else {
            threads
        };
        Self {
            table,
            other_standards: Default::default(),
            labellers: Vec::new(),
            threads,
            done: Default::default(),
            scratch: Vec::new(),
            tags: Default::default(),
        }
    }

    /// The same, also looking for the printed tags of `tags`.
    pub fn with_tags(mut self, tags: super::backend::TagStage) -> Self {
        self.tags = tags;
        self
    }

    /// Camera `camera`'s blob table of one frame read in `colour`, taken
    /// at `t_s` on the frame sets' clock, on the caller's thread (the
    /// runner's camera threads detect this way).
    pub fn detect_frame(
        &mut self,
        camera: usize,
        frame: &YuvFrame<'_>,
        colour: ColourStandard,
        t_s: f64,
    ) -> nadir_tracking::BlobTable {
        if self.labellers.is_empty() {
            self.labellers.push(CpuLabeller::new());
        }
        let mut blobs = self.scratch.pop().unwrap_or_default();
        let table = if colour == self.table.standard() {
            &self.table
        } else {
            let base = &self.table;
            &*self.other_standards[colour.index()].get_or_insert_with(|| base.for_standard(colour))
        };
        self.labellers[0].label(table, frame, &mut blobs);
        let mut table = super::backend::to_blob_table(camera, frame.cell_grid(), &blobs);
        table.tags = self.tags.scan(camera, frame, Some(t_s));
        self.scratch.push(blobs);
        table
    }

    /// The colour table in use.
    pub fn table(&self) -> &ColourTable {
        &self.table
    }

    /// Labels every present frame of a frame set; `tables[i]` receives
    /// camera i's blobs (cleared first; left empty for a missing frame).
    pub fn detect(&mut self, frames: &[Option<YuvFrame<'_>>], tables: &mut Vec<Vec<Blob>>) {
        let standard = self.table.standard();
        self.detect_in(frames, &vec![standard; frames.len()], tables);
    }

    /// Like [`CpuBackend::detect`], frame i read in `standards[i]`.
    pub(super) fn detect_in(
        &mut self,
        frames: &[Option<YuvFrame<'_>>],
        standards: &[ColourStandard],
        tables: &mut Vec<Vec<Blob>>,
    ) {
        tables.resize_with(frames.len(), Vec::new);
        if self.labellers.len() < frames.len() {
            self.labellers.resize_with(frames.len(), CpuLabeller::new);
        }
        for &standard in standards {
            if standard != self.table.standard() {
                self.other_standards[standard.index()]
                    .get_or_insert_with(|| self.table.for_standard(standard));
            }
        }
        let (base, others) = (&self.table, &self.other_standards);
        let table_of = |standard: ColourStandard| match &others[standard.index()] {
            Some(table) if standard != base.standard() => table,
            _ => base,
        };
        let mut work: Vec<_> = frames
            .iter()
            .zip(standards)
            .zip(self.labellers.iter_mut())
            .zip(tables.iter_mut())
            .map(|(((frame, &standard), labeller), blobs)| {
                (frame, table_of(standard), labeller, blobs)
            })
            .collect();
        let threads = self.threads.min(work.len()).max(1);
        if threads == 1 {
            for (frame, table, labeller, blobs) in work {
                label_or_clear(table, frame.as_ref(), labeller, blobs);
            }
            return;
        }
        // Interleaved chunks balance cameras of different sizes well enough.
        let per_thread = work.len().div_ceil(threads);
        std::thread::scope(|scope| {
            for chunk in work.chunks_mut(per_thread) {
                scope.spawn(move || {
                    for (frame, table, labeller, blobs) in chunk.iter_mut() {
                        label_or_clear(table, frame.as_ref(), labeller, blobs);
                    }
                });
            }
        });
    }
}

fn label_or_clear(
    table: &ColourTable,
    frame: Option<&YuvFrame<'_>>,
    labeller: &mut CpuLabeller,
    blobs: &mut Vec<Blob>,
) {
    match frame {
        Some(frame) => labeller.label(table, frame, blobs),
        None => blobs.clear(),
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::detect::oracle::{flood_fill_frame, frame_from_classes, spiral};
    use crate::detect::CellBox;
    use crate::frame::OwnedYuvFrame;

    fn label_classes(classes: &[u8], width: usize, height: usize) -> Vec<Blob> {
        let table = ColourTable::default();
        let frame = frame_from_classes(&table, classes, width, height);
        let mut blobs = Vec::new();
        CpuLabeller::new().label(&table, &frame.as_frame(), &mut blobs);
        blobs
    }

    fn flood_fill_blobs(classes: &[u8], width: usize, height: usize) -> Vec<Blob> {
        let frame = frame_from_classes(&ColourTable::default(), classes, width, height);
        flood_fill_frame(&frame.as_frame(), classes, width, height)
    }

    fn assert_matches_flood_fill(classes: &[u8], width: usize, height: usize) {
        let fast = label_classes(classes, width, height);
        let oracle = flood_fill_blobs(classes, width, height);
        // Both list blobs in raster order of their first cell: no sorting.
        assert_eq!(fast, oracle, "{width}x{height}");
    }

    #[test]
    fn adversarial_shapes_match_the_flood_fill() {
        let (w, h) = (37, 23);
        let comb: Vec<u8> =
            (0..w * h).map(|i| ((i % w) % 2 == 0 || i / w == h - 1) as u8 * 3).collect();
        let checker: Vec<u8> = (0..w * h).map(|i| (((i % w) + (i / w)) % 2) as u8 * 2).collect();
        let checker_two: Vec<u8> =
            (0..w * h).map(|i| 1 + (((i % w) + (i / w)) % 2) as u8).collect();
        let full = vec![5u8; w * h];
        let diagonal: Vec<u8> = (0..w * h).map(|i| ((i % w) == (i / w)) as u8 * 4).collect();
        let anti_diagonal: Vec<u8> =
            (0..w * h).map(|i| ((i % w) + (i / w) == w - 1) as u8 * 6).collect();
        for cells in [&comb, &checker, &checker_two, &full, &diagonal, &anti_diagonal] {
            assert_matches_flood_fill(cells, w, h);
        }
        assert_matches_flood_fill(&spiral(41), 41, 41);
        // A comb whose teeth join only at the bottom: one blob.
        assert_eq!(label_classes(&comb, w, h).len(), 1);
        // A checkerboard is one blob through its diagonals.
        assert_eq!(label_classes(&checker, w, h).len(), 1);
        assert_eq!(label_classes(&full, w, h)[0].m00, (w * h) as u64);
    }

    #[test]
    fn the_class_image_is_the_input_classes() {
        let table = ColourTable::default();
        let cells = spiral(13);
        let frame = frame_from_classes(&table, &cells, 13, 13);
        let mut classes = Vec::new();
        classify_frame(&table, &frame.as_frame(), &mut classes);
        assert_eq!(classes, cells);
    }

    #[test]
    fn a_u_shape_merges_late() {
        let blobs = label_classes(&crate::detect::oracle::U_SHAPE, 5, 4);
        assert_eq!(blobs.len(), 2);
        assert_eq!(blobs[0].m00, 11);
        assert_eq!(blobs[0].bbox, CellBox { x_min: 0, y_min: 0, x_max: 4, y_max: 3 });
        assert_eq!(blobs[1].class, 2);
        assert_eq!((blobs[1].m00, blobs[1].m10, blobs[1].m01), (2, 4, 3));
        assert_matches_flood_fill(&crate::detect::oracle::U_SHAPE, 5, 4);
    }

    #[test]
    fn the_backend_labels_cameras_of_different_sizes_on_any_thread_count() {
        let table = ColourTable::default();
        let small = frame_from_classes(&table, &spiral(9), 9, 9);
        let large = frame_from_classes(&table, &spiral(31), 31, 31);
        let frames = [Some(small.as_frame()), None, Some(large.as_frame()), Some(small.as_frame())];
        let mut expected = Vec::new();
        for threads in [1, 2, 3] {
            let mut backend = CpuBackend::new(table.clone(), threads);
            let mut tables = vec![vec![Blob::empty(1, 0, 0)]; 1];
            backend.detect(&frames, &mut tables);
            assert_eq!(tables.len(), 4);
            assert!(tables[1].is_empty());
            assert_eq!(tables[0], flood_fill_blobs(&spiral(9), 9, 9));
            assert_eq!(tables[2], flood_fill_blobs(&spiral(31), 31, 31));
            if threads == 1 {
                expected = tables.clone();
            }
            assert_eq!(tables, expected);
        }
    }

    #[test]
    fn reused_labeller_gives_the_same_table() {
        let table = ColourTable::default();
        let cells = spiral(17);
        let frame = frame_from_classes(&table, &cells, 17, 17);
        let mut labeller = CpuLabeller::new();
        let (mut first, mut second) = (Vec::new(), Vec::new());
        labeller.label(&table, &frame.as_frame(), &mut first);
        labeller.label(&table, &frame.as_frame(), &mut second);
        assert_eq!(first, second);
    }

    /// Strips of 1 to 3 tags of 4 to 44 px on margins thick and thin,
    /// the floor, the robot's top or stripes beyond.
    fn rendered_strips(width: u32, height: u32, strips: usize, seed: u64) -> OwnedYuvFrame {
        use crate::detect::fixtures::{random_strips, RandomStrips};
        let style = RandomStrips { side_px: (4.0, 44.0), extra_margin_px: 5.0, textured: true };
        random_strips(width, height, strips, seed, style)
    }

    /// The backend's blobs, sub-cell moments included, against the oracle's.
    fn assert_frame_matches_the_oracle(frame: &YuvFrame<'_>) -> usize {
        let table = ColourTable::default();
        let mut classes = Vec::new();
        classify_frame(&table, frame, &mut classes);
        let oracle = flood_fill_frame(frame, &classes, frame.cell_width(), frame.cell_height());
        let mut blobs = Vec::new();
        CpuLabeller::new().label(&table, frame, &mut blobs);
        assert_eq!(blobs, oracle);
        blobs.iter().filter(|b| b.fine.is_some()).count()
    }

    #[test]
    fn rendered_tags_refine_as_the_oracle_does() {
        let refined: usize = (0..4)
            .map(|seed| {
                assert_frame_matches_the_oracle(&rendered_strips(322, 198, 10, seed).as_frame())
            })
            .sum();
        assert!(refined >= 20, "{refined} refined blobs");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// CPU == oracle, sub-cell moments included, on rendered tags, in
        /// planes with padded rows as decoders give them.
        #[test]
        fn random_rendered_tags_match_the_oracle(
            width in 8u32..160,
            height in 8u32..100,
            strips in 1usize..10,
            seed in any::<u64>(),
            luma_padding in 0usize..9,
            chroma_padding in 0usize..5,
        ) {
            let frame = rendered_strips(2 * width, 2 * height, strips, seed);
            let pad = |plane: &[u8], row: usize, padding: usize| -> Vec<u8> {
                plane.chunks_exact(row).flat_map(|r| r.iter().copied().chain(std::iter::repeat_n(77, padding))).collect()
            };
            let (luma_row, chroma_row) = (frame.width as usize, frame.width as usize / 2);
            let (y, u, v) = (
                pad(&frame.y, luma_row, luma_padding),
                pad(&frame.u, chroma_row, chroma_padding),
                pad(&frame.v, chroma_row, chroma_padding),
            );
            let padded = YuvFrame {
                width: frame.width,
                height: frame.height,
                y: &y,
                y_stride: luma_row + luma_padding,
                u: &u,
                v: &v,
                uv_stride: chroma_row + chroma_padding,
            };
            assert_frame_matches_the_oracle(&padded);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// The grey-box chunk skip changes nothing: every cell's class is
        /// the table's class of its mean luma and chroma, for chroma
        /// crowding the box's edges, rows of any width (not only multiples
        /// of 16 cells) and padded strides.
        #[test]
        fn classification_equals_the_table_cell_by_cell(
            cell_width in 1usize..70,
            cell_height in 1usize..6,
            padding in 0usize..5,
            grey_share in 0.0f64..1.0,
            seed in any::<u64>(),
        ) {
            let table = ColourTable::default();
            let grey = table.grey_box().expect("the default table has a grey box");
            let mut state = seed | 1;
            let mut next = move || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state
            };
            // Chroma inside the box, or within 3 of one of its edges, or anywhere.
            let mut chroma = |low: u8, span: u8| -> u8 {
                let r = next();
                let pick = (r >> 11) as f64 / (1u64 << 53) as f64;
                let jitter = (r % 7) as i32 - 3;
                if pick < grey_share {
                    low.wrapping_add((r % (u64::from(span) + 1)) as u8)
                } else if pick < grey_share + (1.0 - grey_share) * 0.7 {
                    let edge = if r % 2 == 0 { i32::from(low) } else { i32::from(low) + i32::from(span) };
                    (edge + jitter).clamp(0, 255) as u8
                } else {
                    (r >> 20) as u8
                }
            };
            let (width, height) = (2 * cell_width, 2 * cell_height);
            let (y_stride, uv_stride) = (width + padding, cell_width + padding);
            let u: Vec<u8> = (0..uv_stride * cell_height).map(|_| chroma(grey.u_low, grey.u_span)).collect();
            let v: Vec<u8> = (0..uv_stride * cell_height).map(|_| chroma(grey.v_low, grey.v_span)).collect();
            let y: Vec<u8> = (0..y_stride * height).map(|i| ((i as u64 * 2_654_435_761) >> 7) as u8).collect();
            let frame = YuvFrame {
                width: width as u32,
                height: height as u32,
                y: &y,
                y_stride,
                u: &u,
                v: &v,
                uv_stride,
            };
            let mut classes = Vec::new();
            classify_frame(&table, &frame, &mut classes);
            for row in 0..cell_height {
                let top = &y[2 * row * y_stride..][..width];
                let bottom = &y[(2 * row + 1) * y_stride..][..width];
                for cell in 0..cell_width {
                    let (cu, cv) = (u[row * uv_stride + cell], v[row * uv_stride + cell]);
                    let want = table.classify(cell_luma(top, bottom, cell), cu, cv);
                    prop_assert_eq!(classes[row * cell_width + cell], want, "cell ({}, {})", cell, row);
                }
            }
        }

        #[test]
        fn random_class_images_match_the_flood_fill(
            width in 1usize..48,
            height in 1usize..40,
            density in 0.0f64..1.0,
            classes in 1u8..=6,
            seed in any::<u64>(),
        ) {
            let cells = crate::detect::oracle::noise(width, height, density, classes, seed);
            let fast = label_classes(&cells, width, height);
            let oracle = flood_fill_blobs(&cells, width, height);
            prop_assert_eq!(fast, oracle);
        }
    }
}
