//! One interface to every detection backend: submit a frame set, collect
//! its blob tables in the order the sets went in.
//!
//! [`CpuBackend`] detects on the caller's thread (spreading cameras over
//! threads), so a set is done when `submit` returns; [`GpuBackend`] uploads
//! the set and lets the device work while the caller assembles the next,
//! up to [`DetectionBackend::max_in_flight`] sets. The embeddable
//! [`Pipeline`](crate::Pipeline) and the runner of `nadir run` both drive
//! a backend through this trait only.
//!
//! ```
//! use nadir_pipeline::detect::backend::{CameraFrame, DetectionBackend};
//! use nadir_pipeline::detect::{ColourTable, CpuBackend};
//! use nadir_pipeline::frame::OwnedYuvFrame;
//!
//! let mut backend = CpuBackend::new(ColourTable::default(), 1);
//! let grey = OwnedYuvFrame::filled(64, 48, [126, 128, 128]);
//! backend.submit(&[CameraFrame { camera: 3, frame: grey.as_frame(), capture_t_s: None, colour: Default::default() }]).unwrap();
//! let tables = backend.collect(true).unwrap().expect("the CPU is done at once");
//! assert_eq!((tables[0].camera, tables[0].blobs.len()), (3, 0));
//! ```

#[cfg(feature = "gpu")]
use std::collections::VecDeque;

use nadir_tracking::BlobTable;

use super::cpu::CpuBackend;
#[cfg(feature = "gpu")]
use super::gpu::{GpuDetector, Ticket, MAX_IN_FLIGHT};
use super::{Blob, ColourTable, CELL_SIZE_PX};
use crate::error::Error;
use crate::frame::YuvFrame;
#[cfg(feature = "gpu")]
use crate::gpu::GpuContext;
use crate::video::yuv::ColourStandard;

/// A host application's own GPU device, lent to nadir's GPU stages
/// ([`GpuContext::from_host`](crate::gpu::GpuContext::from_host)).
#[cfg(feature = "gpu")]
pub type HostDevice = GpuContext;

/// A host application's own GPU device: none can be had in a build
/// without the `gpu` feature.
#[cfg(not(feature = "gpu"))]
#[derive(Debug, Clone)]
pub enum HostDevice {}

/// Which detection backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// The CPU backend ([`CpuBackend`]).
    #[default]
    Cpu,
    /// The GPU backend ([`GpuBackend`]), on the host's device if one is
    /// given, else on the best adapter (lavapipe will do).
    Gpu,
    /// A real GPU if there is one; on a CPU adapter (lavapipe) or none, the
    /// CPU backend, which is 5 to 16 times faster than lavapipe on this
    /// project's benchmarks.
    Auto,
}

/// One camera's frame of a frame set: `camera` is its index in the rig.
#[derive(Debug, Clone, Copy)]
pub struct CameraFrame<'a> {
    /// The camera's index in the rig.
    pub camera: usize,
    /// Its frame.
    pub frame: YuvFrame<'a>,
    /// When the camera took it, on the frame set's clock, if not at the
    /// set's time: its table's [`BlobTable::capture_t_s`].
    pub capture_t_s: Option<f64>,
    /// What its YUV values mean: the backend classifies it through the
    /// colour table of this standard.
    pub colour: ColourStandard,
}

/// The printed-tag half of detection: one [`TagScanner`] per camera, run on
/// the CPU beside either backend's colour detection (the luma plane as it
/// is). Empty (finds nothing) where the fleet wears no printed tag or the
/// build has no `tags` feature.
///
/// [`TagScanner`]: crate::detect::tags::TagScanner
#[derive(Debug, Default)]
pub struct TagStage {
    #[cfg(feature = "tags")]
    config: Option<crate::detect::tags::TagConfig>,
    #[cfg(feature = "tags")]
    scanners: Vec<Option<crate::detect::tags::TagScanner>>,
    /// Where the tracker expects tags, per camera.
    #[cfg(feature = "tags")]
    hints: Option<std::sync::Arc<TagHints>>,
    /// Per camera, the capture time of the frame scanned before.
    #[cfg(feature = "tags")]
    scanned_t_s: Vec<Option<f64>>,
}

/// Where the tracker expects printed tags in each camera's next frame,
/// written after each tracked set and read by every camera's scanner (in
/// its own thread in `nadir run`).
///
/// By default a scanner takes the newest hints there are. Files run at
/// full speed [`TagHints::lockstep`] instead: a frame takes the hints of
/// the set its camera's frame before joined, waiting for the tracker
/// where it is not there yet, so that which hints a frame gets does not
/// depend on how the threads were scheduled (with the newest, a busy
/// machine gave other pose lines: a QR code's recall 99.38 % and a line
/// 10 cm off in 2 of 4 runs under load, against 99.69 % in each run on
/// idle cores).
#[derive(Debug, Default)]
pub struct TagHints {
    state: std::sync::Mutex<HintState>,
    published: std::sync::Condvar,
}

#[derive(Debug, Default)]
struct HintState {
    /// The newest sets' hints, oldest first: (set time, hints per camera).
    history: std::collections::VecDeque<(f64, Vec<Vec<TagHint>>)>,
    /// In lockstep: the sets' period, seconds, and the run's stop request.
    lockstep: Option<(f64, std::sync::Arc<std::sync::atomic::AtomicBool>)>,
}

/// Sets of hints kept for scanners that lag behind the tracker.
const HINT_HISTORY_SETS: usize = 64;
/// The longest a lockstep scanner waits for the tracker: a safety net
/// only (the set it waits for needs only frames already delivered), far
/// beyond a stalled camera's timeout or the mosaic view's start.
const HINT_WAIT_LIMIT: std::time::Duration = std::time::Duration::from_secs(30);
/// A frame joins a set less than half a period after the set's time and
/// this much more (the assembler's tie slack).
const SET_WINDOW_SLACK_S: f64 = 1e-6;

/// One tag track's expected place in one camera's next frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TagHint {
    /// Its code.
    pub code: nadir_stitching::rig::TagCode,
    /// The box to look in, pixels (x0, y0, x1, y1): the print grown by
    /// the track's uncertainty and some motion.
    pub window_px: [f64; 4],
    /// The print's corners where the track's pose puts them (top-left,
    /// top-right, bottom-right, bottom-left, raw pixels), if it has a
    /// heading: a QR code is read there without finding its symbol again.
    pub corners_px: Option<[[f64; 2]; 4]>,
    /// The track's motion in this camera, pixels per frame set: the tracker
    /// runs a few sets behind the scanners, so where a frame's time is not
    /// known the tag may be up to [`TagHint::LEAD_SETS`] of it further on.
    pub motion_px: [f64; 2],
    /// The same per second.
    pub velocity_px_per_s: [f64; 2],
    /// The time the box and corners are for (the track's line's), on the
    /// frame sets' clock; `None` once moved to a frame's own time.
    pub t_s: Option<f64>,
}

impl TagHint {
    /// The most frame sets a hint is taken to lag the frame it is used on
    /// where the frame's time is not known.
    pub const LEAD_SETS: usize = 8;

    /// The hint moved on by its velocity to `frame_t_s`, a frame's capture
    /// time (where the hint has a time, and the frame is not earlier).
    pub fn at(&self, frame_t_s: Option<f64>) -> TagHint {
        let (Some(frame_t_s), Some(t_s)) = (frame_t_s, self.t_s) else { return self.clone() };
        let lead_s = frame_t_s - t_s;
        if !(lead_s >= 0.0) {
            return self.clone();
        }
        let [dx, dy] = self.velocity_px_per_s.map(|v| v * lead_s);
        let [x0, y0, x1, y1] = self.window_px;
        TagHint {
            window_px: [x0 + dx, y0 + dy, x1 + dx, y1 + dy],
            corners_px: self.corners_px.map(|c| c.map(|p| [p[0] + dx, p[1] + dy])),
            t_s: None,
            ..self.clone()
        }
    }

    /// Whether the hint is for the frame it is used on (moved to its time).
    pub fn is_current(&self) -> bool {
        self.t_s.is_none()
    }

    /// How many sets of its motion the tag may be further on than the
    /// hint says: one where the hint is current (a coasting track's speed
    /// decays while the robot's does not), else [`TagHint::LEAD_SETS`].
    pub fn lead_sets(&self) -> f64 {
        if self.is_current() {
            1.0
        } else {
            Self::LEAD_SETS as f64
        }
    }
}

impl TagHints {
    /// The hints after the set of time `t_s`: `hints[camera]`.
    pub fn set(&self, t_s: f64, hints: Vec<Vec<TagHint>>) {
        if let Ok(mut state) = self.state.lock() {
            state.history.push_back((t_s, hints));
            while state.history.len() > HINT_HISTORY_SETS {
                state.history.pop_front();
            }
        }
        self.published.notify_all();
    }

    /// Hands each frame the hints of the set its camera's frame before
    /// joined (waiting for it), the sets `period_s` apart, until `stop` is
    /// set.
    pub fn lockstep(&self, period_s: f64, stop: std::sync::Arc<std::sync::atomic::AtomicBool>) {
        if let Ok(mut state) = self.state.lock() {
            state.lockstep = Some((period_s, stop));
        }
    }

    /// Camera `camera`'s hints for its frame taken at `frame_t_s`, whose
    /// frame before was taken at `before_t_s`: the newest; in lockstep,
    /// those of the set the frame before joined (the first set less than
    /// half a period before it, or later), waited for. That set is decided
    /// without this frame, so the wait ends; a camera's first frame gets
    /// none.
    pub fn of(
        &self,
        camera: usize,
        frame_t_s: Option<f64>,
        before_t_s: Option<f64>,
    ) -> Vec<TagHint> {
        let Ok(mut state) = self.state.lock() else { return Vec::new() };
        let of_set = |hints: &Vec<Vec<TagHint>>| hints.get(camera).cloned().unwrap_or_default();
        let (Some((period_s, stop)), Some(_)) = (state.lockstep.clone(), frame_t_s) else {
            return state.history.back().map(|(_, hints)| of_set(hints)).unwrap_or_default();
        };
        let Some(before_t_s) = before_t_s else { return Vec::new() };
        // A set takes frames up to half a period after its time.
        let from_s = before_t_s - 0.5 * period_s - SET_WINDOW_SLACK_S;
        let deadline = std::time::Instant::now() + HINT_WAIT_LIMIT;
        let step = std::time::Duration::from_millis(50);
        while state.history.back().is_none_or(|(t_s, _)| *t_s < from_s)
            && !stop.load(std::sync::atomic::Ordering::Relaxed)
        {
            let now = std::time::Instant::now();
            if now >= deadline {
                tracing::warn!(
                    camera,
                    before_t_s,
                    "printed-tag hints: the tracker did not get to this camera's frame before \
                     in {} s; scanning with the newest hints",
                    HINT_WAIT_LIMIT.as_secs()
                );
                break;
            }
            match self.published.wait_timeout(state, step.min(deadline - now)) {
                Ok((next, _)) => state = next,
                Err(_) => return Vec::new(),
            }
        }
        // The set may have left the history (a camera far behind the
        // tracker): then none, rather than whichever set is oldest now.
        let trimmed = state.history.len() == HINT_HISTORY_SETS
            && state.history.front().is_some_and(|(t_s, _)| *t_s > from_s + period_s);
        if trimmed {
            return Vec::new();
        }
        let joined = state.history.iter().find(|(t_s, _)| *t_s >= from_s);
        joined.or(state.history.back()).map(|(_, hints)| of_set(hints)).unwrap_or_default()
    }
}

impl TagStage {
    /// A stage looking for the tags of `config`, also where `hints` say.
    #[cfg(feature = "tags")]
    pub fn new(
        config: Option<crate::detect::tags::TagConfig>,
        hints: Option<std::sync::Arc<TagHints>>,
    ) -> Self {
        Self { config, scanners: Vec::new(), hints, scanned_t_s: Vec::new() }
    }

    /// Camera `camera`'s tags in `frame`, taken at `t_s` on the frame
    /// sets' clock where that is known (the hints are then moved to it).
    pub fn scan(
        &mut self,
        camera: usize,
        frame: &YuvFrame<'_>,
        t_s: Option<f64>,
    ) -> Vec<nadir_tracking::TagSighting> {
        #[cfg(feature = "tags")]
        if let Some(config) = &self.config {
            if self.scanners.len() <= camera {
                self.scanners.resize_with(camera + 1, || None);
            }
            let scanner = self.scanners[camera]
                .get_or_insert_with(|| crate::detect::tags::TagScanner::for_camera(config, camera));
            if self.scanned_t_s.len() <= camera {
                self.scanned_t_s.resize(camera + 1, None);
            }
            let before_t_s = std::mem::replace(&mut self.scanned_t_s[camera], t_s);
            let hints =
                self.hints.as_ref().map(|h| h.of(camera, t_s, before_t_s)).unwrap_or_default();
            let hints: Vec<_> = hints.iter().map(|hint| hint.at(t_s)).collect();
            return scanner.scan_with_hints(frame, &hints);
        }
        let _ = (camera, frame, t_s);
        Vec::new()
    }

    /// The scanners' counts summed over cameras.
    #[cfg(feature = "tags")]
    pub fn stats(&self) -> crate::detect::tags::TagStats {
        let mut sum = crate::detect::tags::TagStats::default();
        for stats in self.scanners.iter().flatten().map(|s| s.stats()) {
            sum.full_scans += stats.full_scans;
            sum.windowed_scans += stats.windowed_scans;
            sum.skipped += stats.skipped;
            sum.weak_decodes += stats.weak_decodes;
            sum.followed_qr += stats.followed_qr;
            sum.magnified_qr += stats.magnified_qr;
        }
        sum
    }
}

/// A detection backend: frame sets in, blob tables out, in order.
pub trait DetectionBackend: Send + std::fmt::Debug {
    /// What it runs on, for the log: "cpu", "gpu: llvmpipe (...)".
    fn describe(&self) -> String;

    /// Whether a frame costs no more detected alone than in its set (the
    /// CPU): callers then detect each frame as it comes (the runner, in
    /// its camera's thread) instead of holding frames for a batch.
    fn detects_singly(&self) -> bool;

    /// The most sets that may be in flight (submitted, not collected).
    fn max_in_flight(&self) -> usize;

    /// Sets submitted and not yet collected.
    fn in_flight(&self) -> usize;

    /// Queues detection of one frame set; the planes may be reused once it
    /// returns. An empty set is allowed and gives an empty list.
    fn submit(&mut self, frames: &[CameraFrame<'_>]) -> Result<(), Error>;

    /// The oldest submitted set's tables, one per frame in submission
    /// order: `None` if it is not done and `wait` is false (or if nothing
    /// is in flight).
    fn collect(&mut self, wait: bool) -> Result<Option<Vec<BlobTable>>, Error>;

    /// The GPU device it runs on, if any: other GPU stages (the mosaic
    /// view) share it.
    fn device(&self) -> Option<HostDevice> {
        None
    }

    /// Its printed-tag stage, to set up or to read the counts of.
    fn tags(&mut self) -> &mut TagStage;
}

/// Converts one frame's raw blobs, on a grid of `(width, height)` cells
/// ([`YuvFrame::cell_grid`]), into the tracker's table: the stage boundary.
pub fn to_blob_table(
    camera: usize,
    (width_cells, height_cells): (u32, u32),
    blobs: &[Blob],
) -> BlobTable {
    BlobTable {
        camera,
        cell_size_px: CELL_SIZE_PX,
        width_cells,
        height_cells,
        blobs: blobs.iter().filter_map(Blob::to_tracking).collect(),
        capture_t_s: None,
        tags: Vec::new(),
    }
}

impl Blob {
    /// The tracker's view of this blob; `None` for a class outside the
    /// palette or an area beyond `u32` pixels.
    pub fn to_tracking(&self) -> Option<nadir_tracking::Blob> {
        Some(nadir_tracking::Blob {
            class: super::lut::colour_of(self.class)?,
            area_px: u32::try_from(self.m00 * u64::from(CELL_SIZE_PX.pow(2))).ok()?,
            m00: self.m00,
            m10: self.m10,
            m01: self.m01,
            m20: self.m20,
            m11: self.m11,
            m02: self.m02,
            bbox: nadir_tracking::CellBox {
                min_i: self.bbox.x_min,
                min_j: self.bbox.y_min,
                max_i: self.bbox.x_max,
                max_j: self.bbox.y_max,
            },
            fine: self.fine,
        })
    }
}

impl DetectionBackend for CpuBackend {
    fn describe(&self) -> String {
        "cpu".into()
    }

    fn detects_singly(&self) -> bool {
        true
    }

    fn max_in_flight(&self) -> usize {
        1
    }

    fn in_flight(&self) -> usize {
        self.done.len()
    }

    fn tags(&mut self) -> &mut TagStage {
        &mut self.tags
    }

    fn submit(&mut self, frames: &[CameraFrame<'_>]) -> Result<(), Error> {
        let views: Vec<_> = frames.iter().map(|f| Some(f.frame)).collect();
        let standards: Vec<_> = frames.iter().map(|f| f.colour).collect();
        let mut raw = std::mem::take(&mut self.scratch);
        self.detect_in(&views, &standards, &mut raw);
        let tables = frames
            .iter()
            .zip(&raw)
            .map(|(f, blobs)| BlobTable {
                capture_t_s: f.capture_t_s,
                tags: self.tags.scan(f.camera, &f.frame, f.capture_t_s),
                ..to_blob_table(f.camera, f.frame.cell_grid(), blobs)
            })
            .collect();
        self.scratch = raw;
        self.done.push_back(tables);
        Ok(())
    }

    fn collect(&mut self, _wait: bool) -> Result<Option<Vec<BlobTable>>, Error> {
        Ok(self.done.pop_front())
    }
}

/// The GPU backend behind the trait: a [`GpuDetector`] and the sets it has
/// in flight, each with its cameras and their cell grids.
#[cfg(feature = "gpu")]
#[derive(Debug)]
pub struct GpuBackend {
    detector: GpuDetector,
    /// Each set's ticket and, per frame: camera, cell grid, capture time,
    /// its printed tags (found on the CPU while the device works).
    in_flight: VecDeque<(Ticket, Vec<GpuFrameInFlight>)>,
    tags: TagStage,
}

/// What a GPU set's frame leaves for its table besides the blobs.
#[cfg(feature = "gpu")]
type GpuFrameInFlight = (usize, (u32, u32), Option<f64>, Vec<nadir_tracking::TagSighting>);

#[cfg(feature = "gpu")]
impl GpuBackend {
    /// The GPU backend on `context` (a host's device, or one opened with
    /// [`GpuContext::new`]), classifying through `table`.
    pub fn new(context: GpuContext, table: &ColourTable) -> Result<Self, Error> {
        Ok(Self {
            detector: GpuDetector::new(context, table)?,
            in_flight: VecDeque::new(),
            tags: TagStage::default(),
        })
    }

    /// The device it runs on.
    pub fn context(&self) -> &GpuContext {
        self.detector.context()
    }
}

#[cfg(feature = "gpu")]
impl DetectionBackend for GpuBackend {
    fn describe(&self) -> String {
        format!("gpu: {}", self.detector.context().adapter_name())
    }

    fn device(&self) -> Option<HostDevice> {
        Some(self.detector.context().clone())
    }

    fn tags(&mut self) -> &mut TagStage {
        &mut self.tags
    }

    fn detects_singly(&self) -> bool {
        false
    }

    fn max_in_flight(&self) -> usize {
        MAX_IN_FLIGHT
    }

    fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    fn submit(&mut self, frames: &[CameraFrame<'_>]) -> Result<(), Error> {
        let views: Vec<_> = frames.iter().map(|f| f.frame).collect();
        let standards: Vec<_> = frames.iter().map(|f| f.colour).collect();
        let ticket = self.detector.submit_in(&views, &standards)?;
        let grids = frames
            .iter()
            .map(|f| {
                let tags = self.tags.scan(f.camera, &f.frame, f.capture_t_s);
                (f.camera, f.frame.cell_grid(), f.capture_t_s, tags)
            })
            .collect();
        self.in_flight.push_back((ticket, grids));
        Ok(())
    }

    fn collect(&mut self, wait: bool) -> Result<Option<Vec<BlobTable>>, Error> {
        let Some((ticket, grids)) = self.in_flight.pop_front() else { return Ok(None) };
        let blobs = if wait {
            self.detector.collect(ticket)?
        } else {
            match self.detector.try_collect(&ticket)? {
                Some(blobs) => blobs,
                None => {
                    self.in_flight.push_front((ticket, grids));
                    return Ok(None);
                }
            }
        };
        let tables = grids
            .into_iter()
            .zip(&blobs)
            .map(|((camera, grid, capture_t_s, tags), blobs)| BlobTable {
                capture_t_s,
                tags,
                ..to_blob_table(camera, grid, blobs)
            })
            .collect();
        Ok(Some(tables))
    }
}

/// Opens the backend `choice` asks for, classifying through `table`, on
/// `host`'s device when given (GPU and auto); returns it with the reason
/// for the log.
pub fn open_backend(
    choice: BackendChoice,
    host: Option<HostDevice>,
    table: &ColourTable,
) -> Opened {
    let cpu = |reason: &str| -> Opened {
        Ok((Box::new(CpuBackend::new(table.clone(), 0)), reason.to_string()))
    };
    #[cfg(feature = "gpu")]
    let gpu = |context: GpuContext, why: &str| -> Opened {
        let reason = format!("gpu ({why}): adapter {}", context.adapter_name());
        Ok((Box::new(GpuBackend::new(context, table)?), reason))
    };
    match (choice, host) {
        (BackendChoice::Cpu, _) => cpu("cpu, as asked"),
        #[cfg(feature = "gpu")]
        (BackendChoice::Gpu | BackendChoice::Auto, Some(host)) => gpu(host, "the host's device"),
        #[cfg(feature = "gpu")]
        (BackendChoice::Gpu, None) => gpu(GpuContext::new()?, "as asked"),
        (BackendChoice::Auto, _) if !may_have_hardware_gpu() => cpu(
            "cpu (auto): no GPU device node (/dev/dri/renderD*, /dev/nvidiactl), so no GPU adapter but the CPU's",
        ),
        // A machine whose only adapter is lavapipe never opens a device.
        #[cfg(feature = "gpu")]
        (BackendChoice::Auto, None) => match GpuContext::new_unless_cpu_adapter() {
            Ok(Ok(context)) => gpu(context, "auto"),
            Ok(Err(name)) => cpu(&format!(
                "cpu (auto): the only adapter, {name}, runs on the CPU, where the CPU backend is faster"
            )),
            Err(e) => cpu(&format!("cpu (auto): no GPU adapter: {e}")),
        },
        #[cfg(not(feature = "gpu"))]
        (BackendChoice::Gpu, _) => Err(Error::NoGpuFeature { what: "the gpu backend".into() }),
        #[cfg(not(feature = "gpu"))]
        (BackendChoice::Auto, _) => cpu("cpu (auto): this nadir was built without the gpu feature"),
    }
}

/// Whether this machine may have a hardware GPU: on Linux, whether a GPU
/// device node exists (a DRM render node, which every Mesa hardware driver
/// opens, NVIDIA's own, or WSL's); elsewhere it cannot tell and says yes.
/// Without one, the only Vulkan adapter can be lavapipe, and `auto` need
/// not load a Vulkan driver (tens to hundreds of milliseconds) to learn it.
pub fn may_have_hardware_gpu() -> bool {
    if !cfg!(target_os = "linux") {
        return true;
    }
    let render_node = std::fs::read_dir("/dev/dri").is_ok_and(|entries| {
        entries.flatten().any(|e| e.file_name().to_string_lossy().starts_with("renderD"))
    });
    render_node || ["/dev/nvidiactl", "/dev/dxg"].iter().any(|p| std::path::Path::new(p).exists())
}

/// A backend being opened: an adapter probe (tens of milliseconds, more
/// on lavapipe) runs in a thread of its own, so that it overlaps loading
/// the rig and opening the cameras.
#[derive(Debug)]
pub enum BackendOpening {
    /// Opened already (the CPU, a host's device, or no thread to be had).
    Opened(Opened),
    /// Probing the adapters in this thread.
    Probing(std::thread::JoinHandle<Opened>),
}

/// A backend with the reason it was chosen, or why none could be had.
pub type Opened = Result<(Box<dyn DetectionBackend>, String), Error>;

impl BackendOpening {
    /// Starts opening `choice`'s backend: the CPU, a host's device, or
    /// `Auto` on a machine without a GPU device node at once; the others
    /// by a probe in the background.
    pub fn start(choice: BackendChoice, host: Option<HostDevice>, table: &ColourTable) -> Self {
        let probe_needed = cfg!(feature = "gpu")
            && (choice == BackendChoice::Gpu
                || (choice == BackendChoice::Auto && may_have_hardware_gpu()));
        if !probe_needed || host.is_some() {
            return Self::Opened(open_backend(choice, host, table));
        }
        let background = table.clone();
        let thread = std::thread::Builder::new()
            .name("gpu-probe".into())
            .spawn(move || open_backend(choice, None, &background));
        match thread {
            Ok(thread) => Self::Probing(thread),
            Err(_) => Self::Opened(open_backend(choice, None, table)),
        }
    }

    /// The opened backend, waiting for the probe if it still runs.
    pub fn finish(self) -> Opened {
        match self {
            Self::Opened(opened) => opened,
            Self::Probing(thread) => thread.join().unwrap_or_else(|_| {
                Err(Error::Device {
                    adapter: "unknown".into(),
                    message: "the adapter probe panicked".into(),
                })
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::OwnedYuvFrame;

    #[test]
    fn a_hint_is_moved_on_to_the_frames_time_by_its_velocity() {
        let hint = TagHint {
            code: nadir_stitching::rig::TagCode::Qr { text: "amr-01".into() },
            window_px: [100.0, 50.0, 140.0, 90.0],
            corners_px: Some([[110.0, 60.0], [130.0, 60.0], [130.0, 80.0], [110.0, 80.0]]),
            motion_px: [-1.0, 0.5],
            velocity_px_per_s: [-15.0, 7.5],
            t_s: Some(2.0),
        };
        // Frames 6 sets (0.4 s) after the hint's line: 6 px left, 3 down.
        let moved = hint.at(Some(2.4));
        assert!(moved.is_current() && !hint.is_current());
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(moved.window_px.iter().zip([94.0, 53.0, 134.0, 93.0]).all(|(a, b)| close(*a, b)));
        let corners = moved.corners_px.unwrap();
        assert!(close(corners[2][0], 124.0) && close(corners[2][1], 83.0), "{corners:?}");
        // Without the frame's time, or for an earlier frame, it stays.
        assert_eq!(hint.at(None), hint);
        assert_eq!(hint.at(Some(1.9)), hint);
    }

    /// One hint per set, its window's x0 the set's time in tenths (to
    /// tell the sets apart).
    fn publish(hints: &TagHints, t_s: f64) {
        let hint = TagHint {
            code: nadir_stitching::rig::TagCode::Qr { text: "amr-01".into() },
            window_px: [t_s * 10.0, 0.0, 10.0, 10.0],
            corners_px: None,
            motion_px: [0.0; 2],
            velocity_px_per_s: [0.0; 2],
            t_s: Some(t_s),
        };
        hints.set(t_s, vec![vec![hint]]);
    }

    fn set_of(hints: &[TagHint]) -> Option<f64> {
        hints.first().map(|h| h.window_px[0] / 10.0)
    }

    #[test]
    fn lockstep_hints_are_the_set_the_frame_before_joined_whatever_else_is_done() {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::Arc;
        let hints = Arc::new(TagHints::default());
        for t in [0.0, 0.1, 0.2, 0.3] {
            publish(&hints, t);
        }
        // Not in lockstep: the newest.
        assert_eq!(set_of(&hints.of(0, Some(0.2), Some(0.1))), Some(0.3));
        let stop = Arc::new(AtomicBool::new(false));
        hints.lockstep(0.1, stop.clone());
        // The frame before (0.1) joined set 0.1: its hints, though sets up
        // to 0.3 are done. A frame half a period off (0.15) joined it too.
        assert_eq!(set_of(&hints.of(0, Some(0.2), Some(0.1))), Some(0.1));
        assert_eq!(set_of(&hints.of(0, Some(0.25), Some(0.15))), Some(0.1));
        // A camera's first frame gets none.
        assert!(hints.of(0, Some(0.0), None).is_empty());
        // Without the frame's time (a set pushed whole): the newest.
        assert_eq!(set_of(&hints.of(0, None, None)), Some(0.3));
        // The frame before (0.4) is in a set not tracked yet: it waits.
        let waiter = {
            let hints = hints.clone();
            std::thread::spawn(move || set_of(&hints.of(0, Some(0.5), Some(0.4))))
        };
        std::thread::sleep(std::time::Duration::from_millis(150));
        assert!(!waiter.is_finished(), "it did not wait for set 0.4");
        publish(&hints, 0.4);
        publish(&hints, 0.5);
        assert_eq!(waiter.join().unwrap(), Some(0.4));
        // A stop ends a wait at once.
        let waiter = {
            let hints = hints.clone();
            std::thread::spawn(move || hints.of(0, Some(0.9), Some(0.8)))
        };
        std::thread::sleep(std::time::Duration::from_millis(100));
        let stopped = std::time::Instant::now();
        stop.store(true, Ordering::Relaxed);
        waiter.join().unwrap();
        assert!(stopped.elapsed() < std::time::Duration::from_secs(1));
    }

    #[test]
    fn the_cpu_backend_hands_back_sets_in_order_with_their_cameras() {
        let mut backend = CpuBackend::new(ColourTable::default(), 2);
        let grey = OwnedYuvFrame::filled(32, 16, [126, 128, 128]);
        let frame = grey.as_frame();
        backend
            .submit(&[CameraFrame {
                camera: 1,
                frame,
                capture_t_s: Some(0.5),
                colour: Default::default(),
            }])
            .unwrap();
        backend.submit(&[]).unwrap();
        backend
            .submit(&[
                CameraFrame { camera: 0, frame, capture_t_s: None, colour: Default::default() },
                CameraFrame {
                    camera: 2,
                    frame,
                    capture_t_s: Some(0.25),
                    colour: Default::default(),
                },
            ])
            .unwrap();
        assert_eq!(backend.in_flight(), 3);
        let cameras =
            |tables: Vec<BlobTable>| -> Vec<usize> { tables.iter().map(|t| t.camera).collect() };
        let first = backend.collect(false).unwrap().unwrap();
        assert_eq!(first[0].capture_t_s, Some(0.5), "the frame's capture time is its table's");
        assert_eq!(cameras(first), [1]);
        assert_eq!(cameras(backend.collect(false).unwrap().unwrap()), Vec::<usize>::new());
        let last = backend.collect(true).unwrap().unwrap();
        assert_eq!((last[1].camera, last[1].width_cells, last[1].height_cells), (2, 16, 8));
        assert_eq!((last[0].capture_t_s, last[1].capture_t_s), (None, Some(0.25)));
        assert!(backend.collect(true).unwrap().is_none());
    }
}
