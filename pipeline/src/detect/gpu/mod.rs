//! The GPU backend of the detection stage (wgpu, WGSL): the same blob
//! tables as [`CpuLabeller`](crate::detect::CpuLabeller), bit for bit and in
//! the same order.
//!
//! The unit of work is the chunk, 16 cells of one cell row. The host tests
//! each chunk's chroma against the colour table's grey box (as the CPU
//! labeller does) and uploads only the chunks that may hold a colour,
//! compacted: per chunk a header (camera, row, column), its U and V and its
//! two rows of luma. On the floor scenes this is a few percent of the
//! frame (the decoder's planes are never uploaded whole); on a CPU adapter
//! the chunks are written straight into the buffer the kernels read,
//! elsewhere through the queue's staging memory. They are classified
//! through the same [`ColourTable`] bytes and the same cell-luma rule. Four
//! kernels run per frame set, one invocation per uploaded chunk, 64 to a
//! workgroup, every camera in the same dispatches:
//!
//! 1. `classify_runs` cuts the chunk into runs of equal class;
//! 2. `merge_runs` unions touching runs of the chunk to the left and the
//!    three chunks above (atomicMin union-find over run slots, Playne and
//!    Hawick);
//! 3. `roots` flattens every run to its root and gives each root a record
//!    of the compacted blob table;
//! 4. `accumulate` adds run moments (exact 64-bit sums of 32-bit words).
//!
//! Work scales with the coloured chunks, not the frame. Only the record
//! count and the records likely used (the last frame set's count with a
//! margin) are read back; if there were more, a second copy brings the
//! rest from the slot's own blob table. The host sorts each camera's
//! records by their root's run slot, which is raster order of first cells,
//! the CPU backend's order.
//!
//! [`GpuDetector::submit`] queues a frame set and returns a [`Ticket`];
//! [`GpuDetector::try_collect`] and [`GpuDetector::collect`] read results
//! back through `map_async`, so several frame sets can be in flight.
//! [`GpuDetector::detect`] does both, blocking.

mod buffers;
mod kernels;
mod layout;

use buffers::{map_readback, words_of, Job, SharedBuffers, Slot, COUNT_BYTES};
use kernels::Kernels;
use layout::{FrameSetLayout, RECORD_BYTES, RECORD_WORDS};

use super::{Blob, ColourTable};
use crate::error::Error;
use crate::frame::YuvFrame;
use crate::gpu::GpuContext;
use crate::video::yuv::ColourStandard;

/// Frame sets that may be in flight at once, each holding one slot.
pub const MAX_IN_FLIGHT: usize = 8;

/// Blob records the read-back holds per camera before it first grows.
const INITIAL_BLOBS_PER_CAMERA: u64 = 1024;

/// A frame set in flight; redeem it with [`GpuDetector::collect`] or
/// [`GpuDetector::try_collect`].
#[derive(Debug, PartialEq, Eq)]
#[must_use = "a ticket's slot stays busy until it is collected"]
pub struct Ticket {
    detector: u64,
    slot: usize,
    serial: u64,
}

static NEXT_DETECTOR_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// The GPU detection backend: kernels and pooled buffers on one device.
#[derive(Debug)]
pub struct GpuDetector {
    context: GpuContext,
    detector_id: u64,
    kernels: Kernels,
    shared: SharedBuffers,
    slots: Vec<Slot>,
    next_serial: u64,
    /// The table it was made with: other standards' tables are built from
    /// its ranges when a frame first needs one.
    base_table: ColourTable,
}

impl GpuDetector {
    /// Builds the kernels on `context`'s device and uploads `table` once.
    pub fn new(context: GpuContext, table: &ColourTable) -> Result<Self, Error> {
        let bytes = table.as_bytes();
        if let Some((index, &class)) = bytes.iter().enumerate().find(|(_, &class)| class > 15) {
            return Err(Error::TableClass { index, class });
        }
        let device = context.device();
        let kernels = Kernels::new(device);
        let shared = SharedBuffers::new(device, context.queue(), table, INITIAL_BLOBS_PER_CAMERA);
        context.check()?;
        Ok(Self {
            base_table: table.clone(),
            detector_id: NEXT_DETECTOR_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            context,
            kernels,
            shared,
            slots: Vec::new(),
            next_serial: 0,
        })
    }

    /// The device this detector runs on.
    pub fn context(&self) -> &GpuContext {
        &self.context
    }

    /// Finds every blob of every frame, blocking: one table per frame, in
    /// the CPU backend's order.
    pub fn detect(&mut self, frames: &[YuvFrame<'_>]) -> Result<Vec<Vec<Blob>>, Error> {
        let ticket = self.submit(frames)?;
        self.collect(ticket)
    }

    /// Uploads a frame set (one frame per camera, any sizes) and queues its
    /// detection; returns at once.
    pub fn submit(&mut self, frames: &[YuvFrame<'_>]) -> Result<Ticket, Error> {
        let standard = self.base_table.standard();
        self.submit_in(frames, &vec![standard; frames.len()])
    }

    /// Like [`GpuDetector::submit`], frame i read in `standards[i]`.
    pub fn submit_in(
        &mut self,
        frames: &[YuvFrame<'_>],
        standards: &[ColourStandard],
    ) -> Result<Ticket, Error> {
        self.context.check()?;
        let mut layout = FrameSetLayout::new(frames)?;
        let mut tables = Vec::with_capacity(frames.len());
        for &standard in standards
            .iter()
            .chain(std::iter::repeat(&self.base_table.standard()))
            .take(frames.len())
        {
            let slot = standard.index();
            let params = match self.shared.params[slot] {
                Some(params) => params,
                None => {
                    let table = self.base_table.for_standard(standard);
                    self.shared.upload_table(self.context.queue(), &table);
                    self.shared.params[slot].expect("set by upload_table")
                }
            };
            tables.push((slot as u32, params));
        }
        layout.select_chunks(frames, &tables, &mut self.shared.selected);
        let limits = self.context.limits();
        let device = self.context.device();
        self.shared.fit(device, &layout, &limits)?;
        let wanted_blobs = INITIAL_BLOBS_PER_CAMERA * layout.cameras.len().max(1) as u64;
        self.shared.fit_blobs(wanted_blobs, &limits)?;
        let slot_index = match self.slots.iter().position(|slot| slot.job.is_none()) {
            Some(index) => index,
            None if self.slots.len() < MAX_IN_FLIGHT => {
                self.slots.push(Slot::new(device));
                self.slots.len() - 1
            }
            None => return Err(Error::TooManyInFlight { limit: MAX_IN_FLIGHT }),
        };
        let slot = &mut self.slots[slot_index];
        slot.fit(device, &layout, self.shared.blob_capacity, &limits)?;
        slot.upload(&self.context, &layout, frames, &self.shared.selected)?;
        let serial = self.next_serial;
        self.next_serial += 1;
        let records = self.shared.records_to_copy(layout.cameras.len());
        let job = self.encode_and_submit(slot_index, layout, serial, records);
        self.slots[slot_index].job = Some(job);
        self.context.check()?;
        Ok(Ticket { detector: self.detector_id, slot: slot_index, serial })
    }

    /// Encodes and submits the kernels for the chunks in slot `slot_index`,
    /// copies the record count and the first `records` records to its
    /// read-back, and asks for them to be mapped.
    fn encode_and_submit(
        &mut self,
        slot_index: usize,
        layout: FrameSetLayout,
        serial: u64,
        records: u64,
    ) -> Job {
        let device = self.context.device();
        let slot = &mut self.slots[slot_index];
        let blob_capacity = self.shared.blob_capacity;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("detect frame set"),
        });
        encoder.clear_buffer(&slot.blob_count, 0, None);
        // Chunks not uploaded have no runs; the kernels read their count.
        encoder.clear_buffer(&self.shared.chunk_runs, 0, Some(layout.chunks * 4));
        if layout.entries > 0 {
            let groups = slot.bind_groups(device, &self.kernels, &self.shared);
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("detect frame set"),
                timestamp_writes: None,
            });
            self.kernels.encode(&mut pass, groups, layout.workgroups());
        }
        // Only the records likely used come back, not the table's capacity;
        // `finish` copies the rest if there were more.
        let copied = records.min(blob_capacity);
        encoder.copy_buffer_to_buffer(&slot.blob_count, 0, &slot.readback, 0, 4);
        if copied > 0 {
            encoder.copy_buffer_to_buffer(
                &slot.blobs,
                0,
                &slot.readback,
                COUNT_BYTES,
                copied * RECORD_BYTES,
            );
        }
        let submission = self.context.queue().submit([encoder.finish()]);
        let mapped = map_readback(&slot.readback, 0..COUNT_BYTES + copied * RECORD_BYTES);
        Job { serial, layout, submission, blob_capacity, copied, mapped }
    }

    fn job_slot(&self, ticket: &Ticket) -> Result<usize, Error> {
        let in_flight = ticket.detector == self.detector_id
            && self
                .slots
                .get(ticket.slot)
                .and_then(|slot| slot.job.as_ref())
                .is_some_and(|job| job.serial == ticket.serial);
        if in_flight {
            Ok(ticket.slot)
        } else {
            Err(Error::UnknownTicket { serial: ticket.serial })
        }
    }

    /// The blob tables of `ticket`'s frame set if the device has finished
    /// it, without blocking; after `Some`, the ticket is spent.
    pub fn try_collect(&mut self, ticket: &Ticket) -> Result<Option<Vec<Vec<Blob>>>, Error> {
        let slot = self.job_slot(ticket)?;
        self.context.poll()?;
        if self.map_state(slot)?.is_none() {
            return Ok(None);
        }
        self.finish(slot).map(Some)
    }

    /// The blob tables of `ticket`'s frame set, waiting for the device.
    pub fn collect(&mut self, ticket: Ticket) -> Result<Vec<Vec<Blob>>, Error> {
        let slot = self.job_slot(&ticket)?;
        let submission = self.slots[slot].job.as_ref().map(|job| job.submission.clone());
        self.context.wait(submission)?;
        if self.map_state(slot)?.is_none() {
            // The submission is done, so its map callback has run by now
            // unless the device failed.
            self.context.check()?;
            return Err(self.map_error("the map callback never ran".to_string()));
        }
        self.finish(slot)
    }

    /// `Some(())` once the slot's read-back is mapped.
    fn map_state(&self, slot: usize) -> Result<Option<()>, Error> {
        let job = self.slots[slot].job.as_ref().expect("slot holds a job");
        let state = job.mapped.lock().unwrap_or_else(|e| e.into_inner()).clone();
        match state {
            None => Ok(None),
            Some(Ok(())) => Ok(Some(())),
            Some(Err(error)) => {
                self.context.check()?;
                Err(self.map_error(error.to_string()))
            }
        }
    }

    fn map_error(&self, reason: String) -> Error {
        let buffer = "detect blob read-back".to_string();
        Error::Readback { adapter: self.context.adapter_name().to_string(), buffer, reason }
    }

    /// Reads a mapped slot's records and frees the slot; copies the
    /// records past the first read-back's, or runs the frame set again,
    /// blocking, if the blob table overflowed.
    fn finish(&mut self, slot_index: usize) -> Result<Vec<Vec<Blob>>, Error> {
        let (count, mut words) = {
            let slot = &self.slots[slot_index];
            let job = slot.job.as_ref().expect("slot holds a job");
            let bytes = COUNT_BYTES + job.copied * RECORD_BYTES;
            let view = slot
                .readback
                .get_mapped_range(..bytes)
                .map_err(|e| self.map_error(e.to_string()))?;
            let count = u32::from_le_bytes(view[..4].try_into().expect("4 bytes")) as u64;
            let records = count.min(job.copied) as usize;
            let end = COUNT_BYTES as usize + records * RECORD_WORDS * 4;
            (count, words_of(&view[COUNT_BYTES as usize..end]))
        };
        self.slots[slot_index].readback.unmap();
        let job = self.slots[slot_index].job.take().expect("slot holds a job");
        if count > job.blob_capacity {
            // More blobs than records: grow the table and run this frame
            // set again from the chunks still in its slot.
            let limits = self.context.limits();
            let device = self.context.device();
            self.shared.fit_blobs(count, &limits)?;
            self.slots[slot_index].fit(device, &job.layout, self.shared.blob_capacity, &limits)?;
            let rerun = self.encode_and_submit(slot_index, job.layout, job.serial, count);
            self.slots[slot_index].job = Some(rerun);
            let submission = self.slots[slot_index].job.as_ref().map(|job| job.submission.clone());
            self.context.wait(submission)?;
            if self.map_state(slot_index)?.is_none() {
                return Err(self.map_error("the map callback never ran".to_string()));
            }
            return self.finish(slot_index);
        }
        if count > job.copied {
            // More blobs than the first read-back guessed: a second copy
            // of just the rest, from the slot's own table.
            let rest = self.slots[slot_index].fetch_records(&self.context, job.copied..count)?;
            words.extend(rest);
        }
        self.shared.recent_blobs = count;
        self.slots[slot_index].release();
        job.layout.blobs_from_records(&words).map_err(|reason| Error::Readback {
            adapter: self.context.adapter_name().to_string(),
            buffer: "detect blob read-back".into(),
            reason: format!("records that cannot be blobs: {reason}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_detector_and_its_tickets_move_between_threads() {
        fn assert_send<T: Send>() {}
        assert_send::<GpuDetector>();
        assert_send::<Ticket>();
    }

    #[test]
    fn errors_name_what_is_at_fault() {
        let error =
            Error::TooLarge { what: "the frame set's runs bytes".into(), need: 9, limit: 8 };
        assert_eq!(error.to_string(), "the frame set's runs bytes needs 9; at most 8 is allowed");
        let error = Error::TooManyInFlight { limit: MAX_IN_FLIGHT };
        assert!(error.to_string().contains("collect one"), "{error}");
    }
}
