//! The detector's buffers: work buffers shared by every frame set (the GPU
//! queue runs frame sets one after another), and a pool of slots, one per
//! frame set in flight, each with its own planes, camera table and
//! read-back buffer. Everything grows when a larger frame set arrives and
//! is never freed per frame.

use std::ops::Range;
use std::sync::{Arc, Mutex};

use super::kernels::{KernelBindGroups, KernelBuffers, Kernels};
use super::layout::{FrameSetLayout, GpuCamera, TableParams, RECORD_BYTES};
use crate::detect::lut::{ColourTable, TABLE_LEN};
use crate::error::Error;
use crate::frame::YuvFrame;
use crate::gpu::GpuContext;
use crate::video::yuv::ColourStandard;

/// Bytes at the start of a read-back buffer holding the record count;
/// records follow (16 keeps them aligned for any copy).
pub(crate) const COUNT_BYTES: u64 = 16;

fn buffer(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        // Bindings cannot be empty; copies need multiples of 4.
        size: size.max(16).next_multiple_of(4),
        usage,
        mapped_at_creation: false,
    })
}

/// Refuses a buffer larger than the device can bind.
fn check_size(what: &'static str, bytes: u64, limits: &wgpu::Limits) -> Result<(), Error> {
    let limit = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    if bytes > limit {
        return Err(Error::TooLarge {
            what: format!("the frame set's {what} bytes"),
            need: bytes,
            limit,
        });
    }
    Ok(())
}

/// Work buffers every frame set reuses.
#[derive(Debug)]
pub(crate) struct SharedBuffers {
    /// One colour table per colour standard, in [`ColourStandard::index`]
    /// order; a slot is written when a frame first needs it.
    pub table: wgpu::Buffer,
    /// Each written table's grey box, for the host's choice of chunks to
    /// upload; `None` for a slot not written yet.
    pub params: [Option<TableParams>; 4],
    pub runs: wgpu::Buffer,
    pub parent: wgpu::Buffer,
    pub chunk_runs: wgpu::Buffer,
    pub blob_of_slot: wgpu::Buffer,
    /// The chunks chosen for the frame set being uploaded (scratch).
    pub selected: Vec<u32>,
    cells: u64,
    chunks: u64,
    /// Records every slot's blob table holds.
    pub blob_capacity: u64,
    /// Blobs of the frame set collected last: the next read-back copies
    /// about this many records at once.
    pub recent_blobs: u64,
    /// Bumped whenever a buffer above is replaced, so slots rebind.
    pub generation: u64,
}

const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE;
const BLOB_USAGE: wgpu::BufferUsages =
    wgpu::BufferUsages::STORAGE.union(wgpu::BufferUsages::COPY_SRC);

impl SharedBuffers {
    /// `table`: the first colour table, uploaded at once (WGSL reads the
    /// bytes as little-endian words).
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        table: &ColourTable,
        blob_capacity: u64,
    ) -> Self {
        let copy_dst = wgpu::BufferUsages::COPY_DST;
        let all_tables = (TABLE_LEN * ColourStandard::ALL.len()) as u64;
        let buffer_of_tables =
            buffer(device, "detect colour tables", all_tables, STORAGE | copy_dst);
        let mut shared = Self {
            table: buffer_of_tables,
            params: [None; 4],
            runs: buffer(device, "detect runs", 0, STORAGE),
            parent: buffer(device, "detect run parents", 0, STORAGE),
            chunk_runs: buffer(device, "detect runs per chunk", 0, STORAGE | copy_dst),
            blob_of_slot: buffer(device, "detect blob of root run", 0, STORAGE),
            selected: Vec::new(),
            cells: 0,
            chunks: 0,
            blob_capacity,
            recent_blobs: 0,
            generation: 0,
        };
        shared.upload_table(queue, table);
        shared
    }

    /// Writes `table` into its standard's slot (the buffer stays bound:
    /// no rebinding needed).
    pub fn upload_table(&mut self, queue: &wgpu::Queue, table: &ColourTable) {
        let slot = table.standard().index();
        // TABLE_LEN is a multiple of 4, as write_buffer needs.
        queue.write_buffer(&self.table, (slot * TABLE_LEN) as u64, table.as_bytes());
        self.params[slot] = Some(TableParams::from_table(table.as_bytes()));
    }

    /// Grows the run and chunk buffers to hold `layout`.
    pub fn fit(
        &mut self,
        device: &wgpu::Device,
        layout: &FrameSetLayout,
        limits: &wgpu::Limits,
    ) -> Result<(), Error> {
        if layout.cells > self.cells {
            check_size("runs", layout.cells * 8, limits)?;
            self.runs = buffer(device, "detect runs", layout.cells * 8, STORAGE);
            self.parent = buffer(device, "detect run parents", layout.cells * 4, STORAGE);
            self.blob_of_slot =
                buffer(device, "detect blob of root run", layout.cells * 4, STORAGE);
            self.cells = layout.cells;
            self.generation += 1;
        }
        if layout.chunks > self.chunks {
            check_size("runs per chunk", layout.chunks * 4, limits)?;
            let usage = STORAGE | wgpu::BufferUsages::COPY_DST;
            self.chunk_runs = buffer(device, "detect runs per chunk", layout.chunks * 4, usage);
            self.chunks = layout.chunks;
            self.generation += 1;
        }
        Ok(())
    }

    /// Grows the blob tables (each slot's, as it next fits) to at least
    /// `records`.
    pub fn fit_blobs(&mut self, records: u64, limits: &wgpu::Limits) -> Result<(), Error> {
        if records > self.blob_capacity {
            let capacity = records.next_power_of_two();
            check_size("blob records", capacity * RECORD_BYTES, limits)?;
            self.blob_capacity = capacity;
        }
        Ok(())
    }

    /// Records the first read-back of a frame set of `cameras` copies:
    /// the last set's blobs with a quarter and 16 per camera to spare, so
    /// that a second copy (of the rest) is rare.
    pub fn records_to_copy(&self, cameras: usize) -> u64 {
        let guess = self.recent_blobs + self.recent_blobs / 4 + 16 * cameras as u64;
        guess.min(self.blob_capacity)
    }
}

/// Whether a slot's read-back buffer has been mapped, set by wgpu's callback.
pub(crate) type MapState = Arc<Mutex<Option<Result<(), wgpu::BufferAsyncError>>>>;

/// Asks for `range` of a read-back buffer to be mapped; the state is set
/// when it is.
pub(crate) fn map_readback(buffer: &wgpu::Buffer, range: Range<u64>) -> MapState {
    let mapped = MapState::default();
    let done = Arc::clone(&mapped);
    buffer.map_async(wgpu::MapMode::Read, range, move |result| {
        *done.lock().unwrap_or_else(|e| e.into_inner()) = Some(result);
    });
    mapped
}

/// Little-endian words of read-back bytes.
pub(crate) fn words_of(bytes: &[u8]) -> Vec<u32> {
    bytes.chunks_exact(4).map(|w| u32::from_le_bytes(w.try_into().expect("4 bytes"))).collect()
}

/// A frame set in flight in a slot.
#[derive(Debug)]
pub(crate) struct Job {
    pub serial: u64,
    pub layout: FrameSetLayout,
    pub submission: wgpu::SubmissionIndex,
    /// Records the blob table held when the job ran.
    pub blob_capacity: u64,
    /// Records copied into the read-back after the count.
    pub copied: u64,
    pub mapped: MapState,
}

/// The buffers of one frame set in flight.
#[derive(Debug)]
pub(crate) struct Slot {
    pub planes: wgpu::Buffer,
    /// Planes written through a mapping of the buffer the kernels read (a
    /// CPU adapter with `MAPPABLE_PRIMARY_BUFFERS`) rather than staged by
    /// the queue: one copy of each frame instead of two.
    direct: bool,
    /// With `direct`, whether `planes` is mapped for writing.
    planes_mapped: MapState,
    /// With `direct`, whether a mapping was asked for and not yet used.
    map_pending: bool,
    pub cameras: wgpu::Buffer,
    /// The frame set's blob table and record count: per slot, so that
    /// records can still be copied after later frame sets ran.
    pub blobs: wgpu::Buffer,
    pub blob_count: wgpu::Buffer,
    pub readback: wgpu::Buffer,
    bind_groups: Option<(u64, KernelBindGroups)>,
    pub job: Option<Job>,
}

impl Slot {
    pub fn new(device: &wgpu::Device) -> Self {
        let direct = device.features().contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS);
        let mut slot = Self {
            planes: buffer(device, "detect planes", 0, STORAGE),
            direct,
            planes_mapped: MapState::default(),
            map_pending: false,
            cameras: buffer(device, "detect cameras", 0, STORAGE | wgpu::BufferUsages::COPY_DST),
            blobs: buffer(device, "detect blob records", 0, BLOB_USAGE),
            blob_count: buffer(
                device,
                "detect blob count",
                16,
                BLOB_USAGE | wgpu::BufferUsages::COPY_DST,
            ),
            readback: buffer(
                device,
                "detect blob read-back",
                0,
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            bind_groups: None,
            job: None,
        };
        slot.new_planes(device, 0);
        slot
    }

    fn new_planes(&mut self, device: &wgpu::Device, size: u64) {
        let usage = if self.direct {
            STORAGE | wgpu::BufferUsages::MAP_WRITE
        } else {
            STORAGE | wgpu::BufferUsages::COPY_DST
        };
        self.planes = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("detect planes"),
            size: size.max(16).next_multiple_of(4),
            usage,
            mapped_at_creation: self.direct,
        });
        self.planes_mapped = Arc::new(Mutex::new(self.direct.then_some(Ok(()))));
        self.map_pending = false;
        self.bind_groups = None;
    }

    /// Grows the slot's buffers for `layout` and a blob table of
    /// `blob_capacity` records.
    pub fn fit(
        &mut self,
        device: &wgpu::Device,
        layout: &FrameSetLayout,
        blob_capacity: u64,
        limits: &wgpu::Limits,
    ) -> Result<(), Error> {
        if layout.plane_bytes > self.planes.size() {
            check_size("planes", layout.plane_bytes, limits)?;
            // The uploaded chunks vary from frame to frame: leave room, so
            // that a few more do not make a new buffer.
            let limit = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
            let room = layout.plane_bytes.next_power_of_two().min(limit & !3);
            self.new_planes(device, room.max(layout.plane_bytes));
        }
        let camera_bytes = std::mem::size_of_val(layout.cameras.as_slice()) as u64;
        if camera_bytes > self.cameras.size() {
            check_size("cameras", camera_bytes, limits)?;
            self.cameras = buffer(
                device,
                "detect cameras",
                camera_bytes,
                STORAGE | wgpu::BufferUsages::COPY_DST,
            );
            self.bind_groups = None;
        }
        if blob_capacity * RECORD_BYTES > self.blobs.size() {
            let bytes = blob_capacity * RECORD_BYTES;
            self.blobs = buffer(device, "detect blob records", bytes, BLOB_USAGE);
            self.bind_groups = None;
        }
        let readback_bytes = COUNT_BYTES + blob_capacity * RECORD_BYTES;
        if readback_bytes > self.readback.size() {
            self.readback = buffer(
                device,
                "detect blob read-back",
                readback_bytes,
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            );
        }
        Ok(())
    }

    /// The kernels' bind groups over this slot's and the shared buffers,
    /// rebuilt when any of them was replaced.
    pub fn bind_groups(
        &mut self,
        device: &wgpu::Device,
        kernels: &Kernels,
        shared: &SharedBuffers,
    ) -> &KernelBindGroups {
        if self.bind_groups.as_ref().is_none_or(|(generation, _)| *generation != shared.generation)
        {
            let buffers = KernelBuffers {
                cameras: &self.cameras,
                planes: &self.planes,
                table: &shared.table,
                runs: &shared.runs,
                parent: &shared.parent,
                chunk_runs: &shared.chunk_runs,
                blob_of_slot: &shared.blob_of_slot,
                blobs: &self.blobs,
                blob_count: &self.blob_count,
            };
            self.bind_groups = Some((shared.generation, kernels.bind_groups(device, &buffers)));
        }
        &self.bind_groups.as_ref().expect("bind groups were just built").1
    }

    /// Writes `layout`'s `selected` chunks and camera table for the next
    /// submission.
    pub fn upload(
        &mut self,
        context: &GpuContext,
        layout: &FrameSetLayout,
        frames: &[YuvFrame<'_>],
        selected: &[u32],
    ) -> Result<(), Error> {
        let queue = context.queue();
        queue.write_buffer(
            &self.cameras,
            0,
            bytemuck::cast_slice::<GpuCamera, u8>(&layout.cameras),
        );
        let refused = |what: &str| {
            context.check().err().unwrap_or_else(|| {
                let adapter = context.adapter_name().to_string();
                Error::Device { adapter, message: format!("{what} the planes buffer") }
            })
        };
        if self.direct {
            // Mapping was asked for when the slot's last job finished (or
            // is asked for now, after a failed one); the device has let go
            // of the buffer since, so a poll completes it.
            if self.map_state().is_none() {
                self.release();
                context.poll()?;
            }
            if self.map_state().is_none() {
                context.wait(None)?;
            }
            match self.map_state() {
                Some(Ok(())) => {}
                Some(Err(error)) => return Err(refused(&format!("{error}: cannot map"))),
                None => return Err(refused("the device never mapped")),
            }
            if layout.plane_bytes > 0 {
                let mut view = self
                    .planes
                    .get_mapped_range_mut(..layout.plane_bytes)
                    .map_err(|error| refused(&format!("{error}: cannot map")))?;
                layout.write_planes(frames, selected, view.slice(..));
            }
            self.planes.unmap();
            *self.planes_mapped.lock().unwrap_or_else(|e| e.into_inner()) = None;
            self.map_pending = false;
            return Ok(());
        }
        let Some(size) = wgpu::BufferSize::new(layout.plane_bytes) else {
            return Ok(());
        };
        let mut view = queue
            .write_buffer_with(&self.planes, 0, size)
            .ok_or_else(|| refused("the queue refused to stage"))?;
        layout.write_planes(frames, selected, view.slice(..));
        Ok(())
    }

    /// Copies `records` of the slot's blob table to its read-back (at their
    /// place after the count) and reads them, blocking.
    pub fn fetch_records(
        &self,
        context: &GpuContext,
        records: Range<u64>,
    ) -> Result<Vec<u32>, Error> {
        let bytes =
            COUNT_BYTES + records.start * RECORD_BYTES..COUNT_BYTES + records.end * RECORD_BYTES;
        let mut encoder =
            context.device().create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("detect blob records past the guess"),
            });
        let length = bytes.end - bytes.start;
        encoder.copy_buffer_to_buffer(
            &self.blobs,
            records.start * RECORD_BYTES,
            &self.readback,
            bytes.start,
            length,
        );
        let submission = context.queue().submit([encoder.finish()]);
        let mapped = map_readback(&self.readback, bytes.clone());
        context.wait(Some(submission))?;
        let map_error = |reason: String| {
            let adapter = context.adapter_name().to_string();
            let buffer = "detect blob read-back".to_string();
            Error::Readback { adapter, buffer, reason }
        };
        let state = mapped.lock().unwrap_or_else(|e| e.into_inner()).clone();
        match state {
            Some(Ok(())) => {}
            Some(Err(error)) => {
                context.check()?;
                return Err(map_error(error.to_string()));
            }
            None => {
                context.check()?;
                return Err(map_error("the map callback never ran".to_string()));
            }
        }
        let words = {
            let view =
                self.readback.get_mapped_range(bytes).map_err(|e| map_error(e.to_string()))?;
            words_of(&view)
        };
        self.readback.unmap();
        Ok(words)
    }

    fn map_state(&self) -> Option<Result<(), wgpu::BufferAsyncError>> {
        self.planes_mapped.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Once the slot's job is done: with `direct`, maps the planes for the
    /// next frame set now, so the wait is over by then.
    pub fn release(&mut self) {
        if self.direct && !self.map_pending && self.map_state().is_none() {
            self.map_pending = true;
            let mapped = Arc::clone(&self.planes_mapped);
            self.planes.map_async(wgpu::MapMode::Write, .., move |result| {
                *mapped.lock().unwrap_or_else(|e| e.into_inner()) = Some(result);
            });
        }
    }
}
