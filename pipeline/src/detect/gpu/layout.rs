//! Where each camera of a frame set lives in the GPU buffers, how its planes
//! are packed, and how the blob records read back become [`Blob`]s. Pure
//! CPU code: tested without a device.

use bytemuck::{Pod, Zeroable};

use crate::detect::{lut, subcell, Blob, CellBox};
use crate::error::Error;
use crate::frame::YuvFrame;

/// Invocations (chunks) per workgroup; `CHUNKS_PER_WORKGROUP` in
/// detect_common.wgsl. 64 fills a wave on every desktop GPU (two warps, one
/// AMD wave64) and is a multiple of lavapipe's SIMD width.
pub(crate) const CHUNKS_PER_WORKGROUP: u32 = 64;
/// Workgroups a dispatch may have along one dimension (WebGPU's minimum
/// `max_compute_workgroups_per_dimension`).
const MAX_WORKGROUPS_X: u32 = 65_535;
/// Cells per chunk, the unit of work; `CELLS_PER_CHUNK` in the classifier.
pub(crate) const CELLS_PER_CHUNK: usize = 16;
/// Bytes of one chunk's chroma row, or half of one luma row's.
const CHUNK_BYTES: usize = 16;
/// `vec4<u32>`s per uploaded chunk: its header (first run slot, chunk
/// index, row | column << 16 | (cells - 1) << 28, camera), U, V, two of the
/// top luma row and two of the bottom; `ENTRY_VEC4S` in detect_common.wgsl.
pub(crate) const ENTRY_VEC4S: usize = 7;
/// Bytes per uploaded chunk.
const ENTRY_BYTES: usize = ENTRY_VEC4S * CHUNK_BYTES;
/// Bytes before the first chunk: the chunk count, padded to a `vec4`.
const HEADER_BYTES: usize = 16;
/// u32 words per blob record; `RECORD_WORDS` in detect_common.wgsl (even:
/// a readback's offsets are multiples of 8 bytes).
pub(crate) const RECORD_WORDS: usize = 40;
/// First word of a record's sub-cell level sums (fg sum, fg count, the
/// darkest and the brightest margin sample, `subcell::LevelSums`);
/// `RECORD_LEVELS`.
pub(crate) const RECORD_LEVELS: usize = 18;
/// First word of a record's sub-cell corrections, six (low, high) pairs;
/// `RECORD_FINE`.
pub(crate) const RECORD_FINE: usize = 22;
/// First word of a record's chroma sums (interior U, V; margin U, V and
/// sample count, `subcell::LevelSums`); `RECORD_CHROMA`.
pub(crate) const RECORD_CHROMA: usize = 34;
/// Chunk rows and chunk columns around a chunk that may be coloured that
/// are uploaded too: the sub-cell kernels read the luma of a blob's margin
/// cells, up to two cells from it.
const MARGIN_CHUNK_ROWS: usize = 2;
const MARGIN_CHUNK_COLUMNS: usize = 1;
/// Bytes per blob record.
pub(crate) const RECORD_BYTES: u64 = RECORD_WORDS as u64 * 4;
/// Largest cell width or height: runs pack cell columns into 16 bits, and
/// the moment kernel relies on coordinates below 2^16.
pub(crate) const MAX_CELL_SIDE: usize = 65_535;

/// One camera's place in the buffers; `Camera` in detect_common.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub(crate) struct GpuCamera {
    /// Cells per row.
    pub cell_width: u32,
    /// Cell rows.
    pub cell_height: u32,
    /// 16-cell chunks per row.
    pub chunks_per_row: u32,
    /// Index of the camera's first chunk among the frame set's chunks.
    pub chunk_offset: u32,
    /// First run slot.
    pub slot_offset: u32,
}

/// The colour table's grey box: chroma where every luma classifies as 0.
/// The host tests each chunk's chroma against it and uploads only the
/// chunks outside it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub(crate) struct TableParams {
    /// Lowest U of the box.
    pub u_low: u32,
    /// U range above `u_low`, below 128.
    pub u_span: u32,
    /// Lowest V of the box.
    pub v_low: u32,
    /// V range above `v_low`, below 128.
    pub v_span: u32,
    /// 0 when the table has no box around (128, 128).
    pub grey_box: u32,
    _padding: [u32; 3],
}

impl TableParams {
    /// The table's [`lut::GreyBox`].
    pub fn from_table(table: &[u8]) -> Self {
        let none = Self { u_low: 0, u_span: 0, v_low: 0, v_span: 0, grey_box: 0, _padding: [0; 3] };
        lut::GreyBox::of_table(table).map_or(none, |grey| Self {
            u_low: grey.u_low.into(),
            u_span: grey.u_span.into(),
            v_low: grey.v_low.into(),
            v_span: grey.v_span.into(),
            grey_box: 1,
            ..none
        })
    }

    /// Whether (U, V) lies in the box.
    #[cfg(test)]
    fn contains(&self, u: u8, v: u8) -> bool {
        let within = |x: u8, low: u32, span: u32| (x as u32).wrapping_sub(low) <= span;
        self.grey_box != 0
            && within(u, self.u_low, self.u_span)
            && within(v, self.v_low, self.v_span)
    }

    /// Whether some cell of a chunk (its U and V, at most 16 each) may have
    /// a colour: not every (U, V) lies in the box.
    fn may_colour(&self, u: &[u8], v: &[u8]) -> bool {
        if self.grey_box == 0 {
            return true;
        }
        let [u_low, u_span, v_low, v_span] =
            [self.u_low, self.u_span, self.v_low, self.v_span].map(|x| x as u8);
        // Byte arithmetic only (as cpu.rs's GREY_CHUNK test), so that whole
        // chunks compile to SIMD: non-zero where (U, V) is outside.
        let outside = |u: u8, v: u8| {
            u.wrapping_sub(u_low).saturating_sub(u_span)
                | v.wrapping_sub(v_low).saturating_sub(v_span)
        };
        if let (Ok(u), Ok(v)) =
            (<&[u8; CELLS_PER_CHUNK]>::try_from(u), <&[u8; CELLS_PER_CHUNK]>::try_from(v))
        {
            let mut any = 0u8;
            for i in 0..CELLS_PER_CHUNK {
                any |= outside(u[i], v[i]);
            }
            return any != 0;
        }
        u.iter().zip(v).any(|(&u, &v)| outside(u, v) != 0)
    }
}

impl GpuCamera {
    fn cells(&self) -> u64 {
        self.cell_width as u64 * self.cell_height as u64
    }

    fn chunks(&self) -> u64 {
        self.chunks_per_row as u64 * self.cell_height as u64
    }
}

/// The buffer layout of one frame set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FrameSetLayout {
    /// One entry per camera, in frame order.
    pub cameras: Vec<GpuCamera>,
    /// Chunks uploaded (those that may be coloured), after
    /// [`select_chunks`](Self::select_chunks).
    pub entries: u32,
    /// Bytes of the uploaded chunks and their count.
    pub plane_bytes: u64,
    /// Run slots: cells of all cameras.
    pub cells: u64,
    /// Chunks of all cameras.
    pub chunks: u64,
    /// Per camera, the slot of its colour table (its standard's
    /// [`ColourStandard::index`](crate::video::yuv::ColourStandard::index)),
    /// after [`select_chunks`](Self::select_chunks).
    pub table_slots: Vec<u32>,
}

impl FrameSetLayout {
    /// Checks each frame and places it after the previous one; no chunk
    /// is selected yet.
    pub fn new(frames: &[YuvFrame<'_>]) -> Result<Self, Error> {
        let mut layout = Self {
            cameras: Vec::with_capacity(frames.len()),
            entries: 0,
            plane_bytes: HEADER_BYTES as u64,
            cells: 0,
            table_slots: Vec::new(),
            chunks: 0,
        };
        for (camera, frame) in frames.iter().enumerate() {
            frame.validate().map_err(|source| Error::Frame {
                camera: format!("#{camera} of the frame set"),
                fault: source,
            })?;
            let (cell_width, cell_height) = (frame.cell_width(), frame.cell_height());
            if cell_width > MAX_CELL_SIDE || cell_height > MAX_CELL_SIDE {
                return Err(Error::TooLarge {
                    what: format!(
                        "camera #{camera} of the frame set: a {}x{} frame's longest side, pixels",
                        frame.width, frame.height
                    ),
                    need: u64::from(frame.width.max(frame.height)),
                    limit: 2 * MAX_CELL_SIDE as u64,
                });
            }
            let entry = GpuCamera {
                cell_width: cell_width as u32,
                cell_height: cell_height as u32,
                chunks_per_row: cell_width.div_ceil(CELLS_PER_CHUNK) as u32,
                chunk_offset: to_u32(layout.chunks, "chunks")?,
                slot_offset: to_u32(layout.cells, "run slots")?,
            };
            layout.cells += entry.cells();
            layout.chunks += entry.chunks();
            layout.cameras.push(entry);
        }
        to_u32(layout.cells, "run slots")?;
        to_u32(layout.chunks, "chunks")?;
        Ok(layout)
    }

    /// Lists in `selected` (ascending frame-set chunk indices) the chunks
    /// whose chroma may colour a cell under their camera's table (`tables`:
    /// per frame, its table's slot and grey box) and the chunks within
    /// two rows and one column of those (the margins the sub-cell kernels
    /// read), the only ones uploaded and run: the others are floor, class
    /// 0 throughout, and no blob's margin.
    pub fn select_chunks(
        &mut self,
        frames: &[YuvFrame<'_>],
        tables: &[(u32, TableParams)],
        selected: &mut Vec<u32>,
    ) {
        selected.clear();
        self.table_slots = tables.iter().map(|&(slot, _)| slot).collect();
        let mut may = Vec::new();
        let mut near = Vec::new();
        for ((camera, frame), (_, params)) in self.cameras.iter().zip(frames).zip(tables) {
            let width = camera.cell_width as usize;
            let (columns, rows) = (camera.chunks_per_row as usize, camera.cell_height as usize);
            may.clear();
            for row in 0..rows {
                let u = &frame.u[row * frame.uv_stride..][..width];
                let v = &frame.v[row * frame.uv_stride..][..width];
                let chunks = u.chunks(CELLS_PER_CHUNK).zip(v.chunks(CELLS_PER_CHUNK));
                may.extend(chunks.map(|(u, v)| params.may_colour(u, v)));
            }
            // Dilated: along each row by MARGIN_CHUNK_COLUMNS, then down
            // the columns by MARGIN_CHUNK_ROWS.
            near.clear();
            near.resize(may.len(), false);
            for row in 0..rows {
                for column in 0..columns {
                    let lo = column.saturating_sub(MARGIN_CHUNK_COLUMNS);
                    let hi = (column + MARGIN_CHUNK_COLUMNS).min(columns - 1);
                    near[row * columns + column] =
                        may[row * columns + lo..=row * columns + hi].contains(&true);
                }
            }
            for row in 0..rows {
                let lo = row.saturating_sub(MARGIN_CHUNK_ROWS);
                let hi = (row + MARGIN_CHUNK_ROWS).min(rows - 1);
                let first = camera.chunk_offset + (row * columns) as u32;
                for column in 0..columns {
                    if (lo..=hi).any(|r| near[r * columns + column]) {
                        selected.push(first + column as u32);
                    }
                }
            }
        }
        self.entries = selected.len() as u32;
        self.plane_bytes = HEADER_BYTES as u64 + selected.len() as u64 * ENTRY_BYTES as u64;
    }

    /// Workgroups of a dispatch over the uploaded chunks, as (x, y): the
    /// kernels number invocations row-major over x, then y.
    pub fn workgroups(&self) -> (u32, u32) {
        let groups = self.entries.div_ceil(CHUNKS_PER_WORKGROUP);
        let y = groups.div_ceil(MAX_WORKGROUPS_X);
        (groups.div_ceil(y.max(1)), y)
    }

    /// Copies the `selected` chunks of the frames into `out` (`plane_bytes`
    /// long: the upload buffer's staging memory), after their count: per
    /// chunk its header, U, V and its part of both luma rows, padded to
    /// whole chunks.
    pub fn write_planes(
        &self,
        frames: &[YuvFrame<'_>],
        selected: &[u32],
        mut out: wgpu::WriteOnly<'_, [u8]>,
    ) {
        debug_assert_eq!(out.len() as u64, self.plane_bytes);
        debug_assert_eq!(selected.len(), self.entries as usize);
        let mut header = [0u8; HEADER_BYTES];
        header[..4].copy_from_slice(&self.entries.to_le_bytes());
        out.slice(..HEADER_BYTES).copy_from_slice(&header);
        let mut next = 0;
        for (index, (camera, frame)) in self.cameras.iter().zip(frames).enumerate() {
            let end = camera.chunk_offset as u64 + camera.chunks();
            let count = selected[next..].partition_point(|&chunk| (chunk as u64) < end);
            for (k, &chunk) in selected[next..next + count].iter().enumerate() {
                let table = self.table_slots.get(index).copied().unwrap_or(0);
                let entry = chunk_entry(index as u32 | table << 28, camera, frame, chunk);
                let start = HEADER_BYTES + (next + k) * ENTRY_BYTES;
                out.slice(start..start + ENTRY_BYTES).copy_from_slice(&entry);
            }
            next += count;
        }
    }

    /// The camera whose run slots hold `slot`.
    fn camera_of_slot(&self, slot: u32) -> Option<usize> {
        let after = self.cameras.partition_point(|camera| camera.slot_offset <= slot);
        let camera = after.checked_sub(1)?;
        (((slot - self.cameras[camera].slot_offset) as u64) < self.cameras[camera].cells())
            .then_some(camera)
    }

    /// Turns `records` (little-endian words, [`RECORD_WORDS`] each) into
    /// one blob table per camera, in raster order of each blob's first
    /// cell, as the CPU backend lists them.
    pub fn blobs_from_records(&self, records: &[u32]) -> Result<Vec<Vec<Blob>>, String> {
        let mut keyed: Vec<Vec<(u32, Blob)>> = vec![Vec::new(); self.cameras.len()];
        for record in records.chunks_exact(RECORD_WORDS) {
            let first_slot = record[0];
            let camera = self.camera_of_slot(first_slot).ok_or_else(|| {
                format!("blob record names run slot {first_slot}, past every camera")
            })?;
            let pair = |word: usize| record[word] as u64 | (record[word + 1] as u64) << 32;
            let moment = |index: usize| pair(6 + 2 * index);
            let mut blob = Blob {
                class: u8::try_from(record[1]).map_err(|_| format!("blob class {}", record[1]))?,
                m00: moment(0),
                m10: moment(1),
                m01: moment(2),
                m20: moment(3),
                m11: moment(4),
                m02: moment(5),
                bbox: CellBox {
                    x_min: record[2],
                    x_max: record[3],
                    y_min: record[4],
                    y_max: record[5],
                },
                fine: Default::default(),
            };
            let sums = subcell::LevelSums {
                fg_sum: record[RECORD_LEVELS],
                fg_count: record[RECORD_LEVELS + 1],
                darkest: record[RECORD_LEVELS + 2],
                brightest: record[RECORD_LEVELS + 3],
                fg_u: record[RECORD_CHROMA],
                fg_v: record[RECORD_CHROMA + 1],
                margin_u: record[RECORD_CHROMA + 2],
                margin_v: record[RECORD_CHROMA + 3],
                margin_count: record[RECORD_CHROMA + 4],
            };
            if subcell::refinable(&blob) && sums.membership().is_some() {
                let fine = |index: usize| pair(RECORD_FINE + 2 * index);
                let correction = nadir_tracking::PixelMoments {
                    m00: fine(0),
                    m10: fine(1),
                    m01: fine(2),
                    m20: fine(3),
                    m11: fine(4),
                    m02: fine(5),
                };
                blob.fine = subcell::add_moments(subcell::full_cell_moments(&blob), correction);
            }
            keyed[camera].push((first_slot, blob));
        }
        Ok(keyed
            .into_iter()
            .map(|mut blobs| {
                // The root is the first run in raster order, its slot the
                // smallest: slot order is the CPU backend's blob order.
                blobs.sort_unstable_by_key(|&(slot, _)| slot);
                blobs.into_iter().map(|(_, blob)| blob).collect()
            })
            .collect())
    }
}

/// The upload of frame-set chunk `chunk` of `camera` (`index`: its
/// frame-set camera | its colour table's slot << 28): chroma padded grey, luma padded black, so that padding never
/// looks coloured (the kernel masks padding cells out regardless).
fn chunk_entry(
    index: u32,
    camera: &GpuCamera,
    frame: &YuvFrame<'_>,
    chunk: u32,
) -> [u8; ENTRY_BYTES] {
    let local = chunk - camera.chunk_offset;
    let (row, column) = (local / camera.chunks_per_row, local % camera.chunks_per_row);
    let first = column * CELLS_PER_CHUNK as u32;
    let cells = (camera.cell_width - first).min(CELLS_PER_CHUNK as u32);
    let slot = camera.slot_offset + row * camera.cell_width + first;
    // Rows and columns fit: cell sides are below 2^16, so columns below 2^12.
    let place = row | column << 16 | (cells - 1) << 28;
    let mut entry = [0u8; ENTRY_BYTES];
    for (word, value) in [slot, chunk, place, index].into_iter().enumerate() {
        entry[4 * word..4 * word + 4].copy_from_slice(&value.to_le_bytes());
    }
    let (row, first, cells) = (row as usize, first as usize, cells as usize);
    let (chroma, luma) = entry[CHUNK_BYTES..].split_at_mut(2 * CHUNK_BYTES);
    let (u_out, v_out) = chroma.split_at_mut(CHUNK_BYTES);
    for (out, plane) in [(u_out, frame.u), (v_out, frame.v)] {
        out[..cells].copy_from_slice(&plane[row * frame.uv_stride + first..][..cells]);
        out[cells..].fill(128);
    }
    let luma_bytes = 2 * cells;
    for (half, out) in luma.chunks_exact_mut(2 * CHUNK_BYTES).enumerate() {
        let line = (2 * row + half) * frame.y_stride + 2 * first;
        out[..luma_bytes].copy_from_slice(&frame.y[line..line + luma_bytes]);
    }
    entry
}

fn to_u32(value: u64, what: &'static str) -> Result<u32, Error> {
    u32::try_from(value).map_err(|_| Error::TooLarge {
        what: format!("the frame set's {what}, 32-bit words"),
        need: value,
        limit: u32::MAX as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::OwnedYuvFrame;

    #[test]
    fn the_grey_box_holds_only_colourless_chroma() {
        let table = crate::detect::ColourTable::default();
        let params = TableParams::from_table(table.as_bytes());
        assert_eq!(params.grey_box, 1);
        assert!(params.u_span < 128 && params.v_span < 128);
        // Wide enough for a noisy grey floor.
        assert!(params.contains(124, 132) && params.contains(132, 124), "{params:?}");
        for u in 0..=255u8 {
            for v in 0..=255u8 {
                if params.contains(u, v) {
                    for y in 0..=255u8 {
                        assert_eq!(table.classify(y, u, v), 0, "({y}, {u}, {v}) in {params:?}");
                    }
                }
            }
        }
        // A table colouring grey has no box.
        let mut grey = vec![0u8; lut::TABLE_LEN];
        grey[lut::table_index(100, 128, 128)] = 1;
        assert_eq!(TableParams::from_table(&grey).grey_box, 0);
    }

    fn selected(frames: &[YuvFrame<'_>]) -> (FrameSetLayout, Vec<u32>) {
        let params = TableParams::from_table(crate::detect::ColourTable::default().as_bytes());
        let mut layout = FrameSetLayout::new(frames).unwrap();
        let mut chunks = Vec::new();
        layout.select_chunks(frames, &vec![(0, params); frames.len()], &mut chunks);
        (layout, chunks)
    }

    #[test]
    fn cameras_follow_each_other_in_whole_chunks() {
        let small = OwnedYuvFrame::filled(34, 6, [1, 2, 3]);
        let large = OwnedYuvFrame::filled(64, 4, [4, 5, 6]);
        let (layout, chunks) = selected(&[small.as_frame(), large.as_frame()]);
        let [a, b] = [layout.cameras[0], layout.cameras[1]];
        // 17 cells wide: two chunks per row, 3 rows.
        assert_eq!((a.cell_width, a.cell_height, a.chunks_per_row), (17, 3, 2));
        assert_eq!((a.chunk_offset, a.slot_offset), (0, 0));
        assert_eq!((b.chunk_offset, b.slot_offset), (6, 51));
        assert_eq!((layout.cells, layout.chunks), (51 + 64, 10));
        // Chroma far from grey: every chunk is uploaded.
        assert_eq!(chunks, (0..10).collect::<Vec<_>>());
        assert_eq!(layout.plane_bytes, 16 + 10 * 112);
        assert_eq!(layout.workgroups(), (1, 1));
    }

    #[test]
    fn only_chunks_whose_chroma_may_colour_are_uploaded() {
        let grey = [100, 128, 128];
        let mut frame = OwnedYuvFrame::filled(2 * 40, 4, grey);
        // Row 0: a coloured cell in chunk 1; row 1: in the last chunk, of
        // 8 cells (its padding is not tested).
        frame.u[17] = 200;
        frame.v[40 + 39] = 20;
        let (layout, chunks) = selected(&[frame.as_frame()]);
        // Both rows of 3 chunks lie within the margin of those two.
        assert_eq!(chunks, [0, 1, 2, 3, 4, 5]);
        assert_eq!(layout.entries, 6);
        // On a taller and wider frame: two rows and one chunk around.
        let mut larger = OwnedYuvFrame::filled(2 * 80, 2 * 8, grey);
        larger.u[3 * 80 + 17] = 200;
        let (_, chunks) = selected(&[larger.as_frame()]);
        let rows_and_columns: Vec<_> = chunks.iter().map(|&c| (c / 5, c % 5)).collect();
        let want: Vec<_> =
            (1..=5).flat_map(|row| (0..=2).map(move |column| (row, column))).collect();
        assert_eq!(rows_and_columns, want);
        // A table without a grey box uploads everything.
        let mut classes = vec![0u8; lut::TABLE_LEN];
        classes[lut::table_index(100, 128, 128)] = 1;
        let params = TableParams::from_table(&classes);
        let mut all = Vec::new();
        FrameSetLayout::new(&[frame.as_frame()]).unwrap().select_chunks(
            &[frame.as_frame()],
            &[(0, params)],
            &mut all,
        );
        assert_eq!(all, (0..6).collect::<Vec<_>>());
    }

    #[test]
    fn large_dispatches_split_over_y() {
        let mut layout = FrameSetLayout::new(&[]).unwrap();
        for entries in [0, 1, 64, 65, 65_535 * 64, 65_535 * 64 + 1, u32::MAX] {
            layout.entries = entries;
            let (x, y) = layout.workgroups();
            assert!(x <= MAX_WORKGROUPS_X && y <= MAX_WORKGROUPS_X, "{entries}: {x} x {y}");
            assert!(x as u64 * y as u64 * 64 >= entries as u64, "{entries}: {x} x {y}");
        }
    }

    #[test]
    fn chunks_are_copied_with_their_header_and_padding() {
        let mut frame = OwnedYuvFrame::filled(2, 2, [9, 7, 5]);
        frame.y = vec![1, 2, 3, 4];
        let (layout, chunks) = selected(&[frame.as_frame()]);
        let mut out = vec![0xEEu8; layout.plane_bytes as usize];
        layout.write_planes(&[frame.as_frame()], &chunks, (&mut out[..]).into());
        assert_eq!(&out[..4], &1u32.to_le_bytes());
        // Header: camera 0, row 0, column 0, chunk 0.
        assert!(out[16..32].iter().all(|&b| b == 0));
        assert_eq!((out[32], out[48]), (7, 5));
        assert!(out[33..48].iter().all(|&b| b == 128) && out[49..64].iter().all(|&b| b == 128));
        assert_eq!(&out[64..66], &[1, 2]);
        assert!(out[66..96].iter().all(|&b| b == 0));
        assert_eq!(&out[96..98], &[3, 4]);
        assert!(out[98..128].iter().all(|&b| b == 0));
    }

    #[test]
    fn strided_planes_lose_their_stride() {
        let y: Vec<u8> = (0..40).collect();
        let uv = [8u8, 9, 0, 0, 10, 11];
        let frame =
            YuvFrame { width: 4, height: 4, y: &y, y_stride: 10, u: &uv, v: &uv, uv_stride: 4 };
        let (layout, chunks) = selected(&[frame]);
        assert_eq!(chunks, [0, 1]);
        let mut out = vec![0u8; layout.plane_bytes as usize];
        layout.write_planes(&[frame], &chunks, (&mut out[..]).into());
        let entry = |k: usize| &out[16 + 112 * k..16 + 112 * (k + 1)];
        // Header: first run slot, chunk index, row | column << 16 |
        // (cells - 1) << 28, camera.
        let word =
            |k: usize, w: usize| u32::from_le_bytes(entry(k)[4 * w..4 * w + 4].try_into().unwrap());
        assert_eq!([word(1, 0), word(1, 1), word(1, 2), word(1, 3)], [2, 1, 1 | 1 << 28, 0]);
        assert_eq!((&entry(0)[16..18], &entry(1)[16..18]), (&[8, 9][..], &[10, 11][..]));
        assert_eq!(
            (&entry(0)[48..52], &entry(0)[80..84]),
            (&[0, 1, 2, 3][..], &[10, 11, 12, 13][..])
        );
        assert_eq!(&entry(1)[48..52], &[20, 21, 22, 23]);
    }

    #[test]
    fn bad_frames_name_their_camera() {
        let good = OwnedYuvFrame::filled(4, 4, [0, 0, 0]);
        let mut short = good.clone();
        short.u.pop();
        let error = FrameSetLayout::new(&[good.as_frame(), short.as_frame()]).unwrap_err();
        assert!(matches!(&error, Error::Frame { camera, .. } if camera.contains("#1")), "{error}");
        let wide = OwnedYuvFrame::filled(131_072, 2, [0, 0, 0]);
        let wide = wide.as_frame();
        let error = FrameSetLayout::new(&[wide]).unwrap_err();
        assert!(matches!(&error, Error::TooLarge { what, .. } if what.contains("#0")), "{error}");
    }

    #[test]
    fn records_become_blobs_per_camera_in_slot_order() {
        let frames = [OwnedYuvFrame::filled(8, 4, [0; 3]), OwnedYuvFrame::filled(4, 4, [0; 3])];
        let views: Vec<_> = frames.iter().map(|f| f.as_frame()).collect();
        let layout = FrameSetLayout::new(&views).unwrap();
        let record = |slot: u32, class: u32, m00: u64| {
            let mut words = vec![slot, class, 1, 2, 0, 1];
            for value in [m00, 1 << 40, 3, 4, 5, 6] {
                words.extend([value as u32, (value >> 32) as u32]);
            }
            // No levels measured: no sub-cell moments, whatever the rest says.
            words.extend([0, 0, 0, 0]);
            words.extend([7; 12]);
            words.extend([0; 6]);
            words
        };
        // Camera 0 owns slots 0..8, camera 1 slots 8..12.
        let words: Vec<u32> = [record(9, 2, 1), record(5, 1, 7), record(2, 3, 4)].concat();
        let tables = layout.blobs_from_records(&words).unwrap();
        assert_eq!(tables[0].iter().map(|b| b.class).collect::<Vec<_>>(), [3, 1]);
        assert_eq!(tables[1][0].m00, 1);
        assert_eq!(tables[1][0].m10, 1 << 40);
        assert!(!tables[1][0].fine.is_some());
        assert_eq!(tables[0][0].bbox, CellBox { x_min: 1, x_max: 2, y_min: 0, y_max: 1 });
        assert!(layout.blobs_from_records(&record(12, 1, 1)).is_err());
    }
}
