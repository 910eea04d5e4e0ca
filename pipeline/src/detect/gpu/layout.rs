//! Where each camera of a frame set lives in the GPU buffers, how its planes
//! are packed, and how the blob records read back become [`Blob`]s. Pure
//! CPU code: tested without a device.

use bytemuck::{Pod, Zeroable};

use crate::detect::{lut, Blob, CellBox};
use crate::error::Error;
use crate::frame::YuvFrame;

/// Invocations (cell rows) per workgroup; `ROWS_PER_WORKGROUP` in
/// detect_common.wgsl.
pub(crate) const ROWS_PER_WORKGROUP: u32 = 16;
/// Cells per `vec4<u32>` of chroma; `CELLS_PER_CHUNK` in the classifier.
pub(crate) const CELLS_PER_CHUNK: usize = 16;
/// Bytes of one chunk's chroma row, or half of one luma row's.
const CHUNK_BYTES: usize = 16;
/// u32 words per blob record; `RECORD_WORDS` in detect_common.wgsl.
pub(crate) const RECORD_WORDS: usize = 18;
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
    /// `vec4<u32>` index of the luma plane in the planes buffer.
    pub y_offset: u32,
    /// `vec4<u32>` index of the U plane.
    pub u_offset: u32,
    /// `vec4<u32>` index of the V plane.
    pub v_offset: u32,
    /// First run slot.
    pub slot_offset: u32,
    /// First row in the row-count buffer.
    pub row_offset: u32,
}

/// The colour table's grey box: chroma where every luma classifies as 0,
/// so the classifier can skip chunks inside it. `Params` in
/// detect_classify_runs.wgsl.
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
    /// The table's [`lut::GreyBox`] as the kernel's uniform.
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
}

impl GpuCamera {
    fn cells(&self) -> u64 {
        self.cell_width as u64 * self.cell_height as u64
    }
}

/// The buffer layout of one frame set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FrameSetLayout {
    /// One entry per camera, in frame order.
    pub cameras: Vec<GpuCamera>,
    /// Bytes of packed planes.
    pub plane_bytes: u64,
    /// Run slots: cells of all cameras.
    pub cells: u64,
    /// Cell rows of all cameras.
    pub rows: u64,
    /// Tallest camera, in cell rows.
    pub max_cell_height: u32,
}

impl FrameSetLayout {
    /// Checks each frame and places it after the previous one.
    pub fn new(frames: &[YuvFrame<'_>]) -> Result<Self, Error> {
        let mut layout = Self {
            cameras: Vec::with_capacity(frames.len()),
            plane_bytes: 0,
            cells: 0,
            rows: 0,
            max_cell_height: 0,
        };
        let mut chunk_index: u64 = 0;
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
            let chunks_per_row = cell_width.div_ceil(CELLS_PER_CHUNK) as u64;
            let chroma_chunks = chunks_per_row * cell_height as u64;
            let entry = GpuCamera {
                cell_width: cell_width as u32,
                cell_height: cell_height as u32,
                chunks_per_row: chunks_per_row as u32,
                y_offset: to_u32(chunk_index, "planes")?,
                u_offset: to_u32(chunk_index + 4 * chroma_chunks, "planes")?,
                v_offset: to_u32(chunk_index + 5 * chroma_chunks, "planes")?,
                slot_offset: to_u32(layout.cells, "run slots")?,
                row_offset: to_u32(layout.rows, "rows")?,
            };
            // Luma: two rows per cell row, twice the chunks each.
            chunk_index += 6 * chroma_chunks;
            layout.cells += entry.cells();
            layout.rows += cell_height as u64;
            layout.max_cell_height = layout.max_cell_height.max(entry.cell_height);
            layout.cameras.push(entry);
        }
        to_u32(layout.cells, "run slots")?;
        layout.plane_bytes = chunk_index * CHUNK_BYTES as u64;
        Ok(layout)
    }

    /// Workgroups along x: rows of the tallest camera.
    pub fn workgroups_x(&self) -> u32 {
        self.max_cell_height.div_ceil(ROWS_PER_WORKGROUP)
    }

    /// Copies the frames' planes into `out` (`plane_bytes` long: the
    /// upload buffer's staging memory), each row padded to whole chunks.
    pub fn write_planes(&self, frames: &[YuvFrame<'_>], mut out: wgpu::WriteOnly<'_, [u8]>) {
        debug_assert_eq!(out.len() as u64, self.plane_bytes);
        for (camera, frame) in self.cameras.iter().zip(frames) {
            let chroma_row_bytes = camera.chunks_per_row as usize * CHUNK_BYTES;
            let luma_row_bytes = 2 * chroma_row_bytes;
            let (width, cell_width) = (frame.width as usize, camera.cell_width as usize);
            let rows = camera.cell_height as usize;
            // Chroma is padded grey, so padding never makes a chunk look
            // coloured (the kernel masks padding cells out regardless).
            let planes = [
                (camera.y_offset, frame.y, frame.y_stride, width, luma_row_bytes, 2 * rows, 0),
                (
                    camera.u_offset,
                    frame.u,
                    frame.uv_stride,
                    cell_width,
                    chroma_row_bytes,
                    rows,
                    128,
                ),
                (
                    camera.v_offset,
                    frame.v,
                    frame.uv_stride,
                    cell_width,
                    chroma_row_bytes,
                    rows,
                    128,
                ),
            ];
            for (offset, plane, stride, row_bytes, padded, row_count, padding) in planes {
                let plane_start = offset as usize * CHUNK_BYTES;
                for row in 0..row_count {
                    let start = plane_start + row * padded;
                    let source = &plane[row * stride..row * stride + row_bytes];
                    out.slice(start..start + row_bytes).copy_from_slice(source);
                    out.slice(start + row_bytes..start + padded).fill(padding);
                }
            }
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
            let moment =
                |index: usize| record[6 + 2 * index] as u64 | (record[7 + 2 * index] as u64) << 32;
            let blob = Blob {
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
            };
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

    #[test]
    fn cameras_follow_each_other_in_whole_chunks() {
        let small = OwnedYuvFrame::filled(34, 6, [1, 2, 3]);
        let large = OwnedYuvFrame::filled(64, 4, [4, 5, 6]);
        let layout = FrameSetLayout::new(&[small.as_frame(), large.as_frame()]).unwrap();
        let [a, b] = [layout.cameras[0], layout.cameras[1]];
        // 17 cells wide: two chunks per row, 3 rows.
        assert_eq!((a.cell_width, a.cell_height, a.chunks_per_row), (17, 3, 2));
        assert_eq!((a.y_offset, a.u_offset, a.v_offset), (0, 24, 30));
        assert_eq!((b.y_offset, b.slot_offset, b.row_offset), (36, 51, 3));
        assert_eq!(layout.cells, 51 + 64);
        assert_eq!(layout.plane_bytes, (36 + 24) * 16);
        assert_eq!(layout.workgroups_x(), 1);
    }

    #[test]
    fn planes_are_copied_row_by_row_with_padding() {
        let mut frame = OwnedYuvFrame::filled(2, 2, [9, 7, 5]);
        frame.y = vec![1, 2, 3, 4];
        let layout = FrameSetLayout::new(&[frame.as_frame()]).unwrap();
        let mut out = vec![0xEEu8; layout.plane_bytes as usize];
        layout.write_planes(&[frame.as_frame()], (&mut out[..]).into());
        assert_eq!(&out[..2], &[1, 2]);
        assert!(out[2..32].iter().all(|&b| b == 0));
        assert_eq!(&out[32..34], &[3, 4]);
        assert_eq!((out[64], out[80]), (7, 5));
        assert!(out[65..80].iter().all(|&b| b == 128));
    }

    #[test]
    fn strided_planes_lose_their_stride() {
        let y: Vec<u8> = (0..40).collect();
        let uv = [8u8, 9, 0, 0, 10, 11];
        let frame =
            YuvFrame { width: 4, height: 4, y: &y, y_stride: 10, u: &uv, v: &uv, uv_stride: 4 };
        let layout = FrameSetLayout::new(&[frame]).unwrap();
        let mut out = vec![0u8; layout.plane_bytes as usize];
        layout.write_planes(&[frame], (&mut out[..]).into());
        assert_eq!(&out[0..4], &[0, 1, 2, 3]);
        assert_eq!(&out[32..36], &[10, 11, 12, 13]);
        let u = layout.cameras[0].u_offset as usize * 16;
        assert_eq!((&out[u..u + 2], &out[u + 16..u + 18]), (&[8, 9][..], &[10, 11][..]));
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
            words
        };
        // Camera 0 owns slots 0..8, camera 1 slots 8..12.
        let words: Vec<u32> = [record(9, 2, 1), record(5, 1, 7), record(2, 3, 4)].concat();
        let tables = layout.blobs_from_records(&words).unwrap();
        assert_eq!(tables[0].iter().map(|b| b.class).collect::<Vec<_>>(), [3, 1]);
        assert_eq!(tables[1][0].m00, 1);
        assert_eq!(tables[1][0].m10, 1 << 40);
        assert_eq!(tables[0][0].bbox, CellBox { x_min: 1, x_max: 2, y_min: 0, y_max: 1 });
        assert!(layout.blobs_from_records(&record(12, 1, 1)).is_err());
    }
}
