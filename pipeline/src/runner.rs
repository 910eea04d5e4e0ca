//! The threaded runner of `nadir run`: one thread per camera decodes and
//! detects, bounded channels carry blob tables to the caller's thread,
//! which assembles frame sets by timestamp, tracks and writes poses.
//!
//! - Files: backpressure, nothing dropped; as fast as possible, or at
//!   recorded speed with `realtime`.
//! - Live sources (URLs, devices): when the tracker falls behind, a camera
//!   drops its oldest queued table (counted), so latency stays bounded.
//! - A camera that stalls is waited for at most `stall_timeout`; sets go on
//!   without it (counted) until it delivers again. One that ends or fails
//!   is reported and the others carry on.
//! - A stop request (Ctrl-C) ends the cameras; every table already
//!   received is tracked and written before `run` returns.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier, Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use nadir_stitching::rig::{is_live_source, redact_credentials};
use nadir_tracking::BlobTable;

use crate::assemble::{AssembledSet, FrameSetAssembler};
use crate::detect::backend::CameraFrame;
use crate::detect::{ColourTable, CpuBackend};
use crate::engine::{Pipeline, TrackedSet};
use crate::error::Error;
use crate::ingest::{DecodedFrame, SourceOptions, VideoSource};
use crate::sink::PoseWriter;

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Pace file sources at their recorded speed.
    pub realtime: bool,
    /// Decoder settings.
    pub source: SourceOptions,
    /// Longest wait for a camera's frame before a set goes on without it.
    pub stall_timeout: Duration,
    /// Tables queued per camera (a live camera's queue also holds at least
    /// `stall_timeout` of frames).
    pub queue_depth: usize,
    /// Stop after this many frame sets (exactly that many are written).
    pub max_frame_sets: Option<u64>,
    /// GPU backend, files: frame sets on the device at once while the next
    /// is assembled (at most [`crate::detect::gpu::MAX_IN_FLIGHT`]); live
    /// and paced runs always take 1, each set collected at once.
    pub gpu_sets_in_flight: usize,
    /// Files start over at their end, their times running on, until a
    /// stop (demos, soak tests).
    pub loop_files: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            realtime: false,
            source: SourceOptions::default(),
            stall_timeout: Duration::from_millis(500),
            queue_depth: 4,
            max_frame_sets: None,
            gpu_sets_in_flight: 3,
            loop_files: false,
        }
    }
}

/// How a camera's part in a run ended.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum CameraEnd {
    /// Still delivering (or still connecting) when the run stopped: a stop
    /// request, or `max_frame_sets` reached.
    #[default]
    Stopped,
    /// Its stream ended by itself, whole.
    EndOfStream,
    /// It could not be opened, or failed or ended early: why.
    Failed(String),
}

impl CameraEnd {
    /// Why the camera failed, if it did.
    pub fn error(&self) -> Option<&str> {
        match self {
            CameraEnd::Failed(why) => Some(why),
            CameraEnd::Stopped | CameraEnd::EndOfStream => None,
        }
    }
}

/// Per-camera counters of a run.
#[derive(Debug, Clone, Default)]
pub struct CameraStats {
    /// The camera's name.
    pub name: String,
    /// Frames decoded.
    pub frames: u64,
    /// Frames dropped under overload (live sources only).
    pub dropped: u64,
    /// Frame sets that went on without this camera.
    pub missed_sets: u64,
    /// Seconds spent decoding.
    pub decode_s: f64,
    /// Seconds spent detecting.
    pub detect_s: f64,
    /// How it ended.
    pub end: CameraEnd,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    /// Per camera, rig order.
    pub cameras: Vec<CameraStats>,
    /// Frame sets tracked.
    pub frame_sets: u64,
    /// Pose lines written.
    pub pose_lines: u64,
    /// Seconds spent tracking (fusion, decoding markers, filters).
    pub track_s: f64,
    /// Wall-clock seconds of the run.
    pub wall_s: f64,
    /// Decode-to-pose latency of the frame sets (the oldest frame of each
    /// set, from its decoder's delivery to its lines' flush): a histogram of
    /// fixed size, however long the run.
    pub latency: LatencyHistogram,
    /// Distinct tracks that wrote lines.
    pub tracks: u64,
    /// Whether a stop request ended the run.
    pub stopped: bool,
    /// Frames dropped because they came after a later frame set was tracked.
    pub out_of_order: u64,
}

impl RunStats {
    /// The p-th percentile (0..=100) of the latencies, seconds.
    pub fn latency_percentile_s(&self, p: f64) -> Option<f64> {
        self.latency.percentile_s(p)
    }
}

/// Latencies, to 0.1 % from 1 us to an hour, in a fixed ~200 KB whatever
/// the run's length (an HDR histogram): a run that lasts days keeps flat
/// memory.
#[derive(Debug, Clone)]
pub struct LatencyHistogram(hdrhistogram::Histogram<u64>);

impl Default for LatencyHistogram {
    fn default() -> Self {
        let histogram = hdrhistogram::Histogram::new_with_bounds(1, Self::MAX_US, 3)
            .expect("constant bounds are valid");
        Self(histogram)
    }
}

impl LatencyHistogram {
    /// The longest latency recorded as itself; longer ones count as this.
    const MAX_US: u64 = 3_600_000_000;

    /// Records one latency.
    pub fn record(&mut self, latency: Duration) {
        let us = u64::try_from(latency.as_micros()).unwrap_or(u64::MAX).clamp(1, Self::MAX_US);
        self.0.record(us).expect("clamped into the histogram's bounds");
    }

    /// How many latencies were recorded.
    pub fn len(&self) -> u64 {
        self.0.len()
    }

    /// Whether none was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The p-th percentile (0..=100), seconds; `None` when empty.
    pub fn percentile_s(&self, p: f64) -> Option<f64> {
        (!self.0.is_empty()).then(|| 1e-6 * self.0.value_at_quantile(p / 100.0) as f64)
    }

    /// Forgets every latency (for windowed figures).
    pub fn clear(&mut self) {
        self.0.reset();
    }
}

/// What a camera thread sends.
enum CameraMessage {
    Frame { t_s: f64, payload: Payload, delivered: Instant, decode_s: f64, detect_s: f64 },
    End(CameraEnd),
}

/// A camera's contribution to a frame set: its blob table (CPU backend,
/// detected in the camera's thread) or its frame (GPU backend, detected in
/// one batch per set).
enum Payload {
    Table(BlobTable),
    Frame(DecodedFrame),
}

/// A progress report after each frame set.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Frame sets done.
    pub frame_sets: u64,
    /// Stream time of the last set, seconds.
    pub t_s: f64,
    /// Per camera so far: frames, drops (live sources), missed sets.
    pub cameras: &'a [CameraStats],
    /// Decode-to-pose latency of this set, seconds.
    pub latency_s: Option<f64>,
}

/// Whether a camera's `video` streams live: a URL or a device
/// ([`is_live_source`]), or a path that is no regular file (a FIFO, a
/// socket, a character device). Such a source delivers when its writer
/// does, may block forever in its open, and cannot be read in lock-step
/// with files: it connects in its own thread, is stamped on arrival and
/// is connected again when it ends.
pub fn streams_live(video: &str) -> bool {
    is_live_source(video) || is_special_file(video)
}

#[cfg(unix)]
fn is_special_file(path: &str) -> bool {
    use std::os::unix::fs::FileTypeExt;
    // metadata() does not open the file, so a FIFO without a writer
    // answers at once.
    std::fs::metadata(path).is_ok_and(|m| {
        let kind = m.file_type();
        kind.is_fifo() || kind.is_socket() || kind.is_char_device() || kind.is_block_device()
    })
}

#[cfg(not(unix))]
fn is_special_file(_path: &str) -> bool {
    false
}

/// How long a stopped run waits for its camera threads before leaving
/// behind one that is stuck in an open or read that FFmpeg cannot break
/// off (a FIFO with no writer blocks in the kernel's open).
const CAMERA_STOP_GRACE: Duration = Duration::from_millis(500);

/// How often a run with every camera stalled looks for a stop.
const STOP_POLL: Duration = Duration::from_millis(50);

/// Runs `pipeline` over `sources` (rig order: name, video) into `sink`.
pub fn run(
    pipeline: &mut Pipeline,
    sources: &[(String, String)],
    sink: &mut PoseWriter,
    options: &RunOptions,
    stop: Arc<AtomicBool>,
    mut progress: impl FnMut(Progress<'_>),
) -> Result<RunStats, Error> {
    let started = Instant::now();
    let mut stats = RunStats {
        cameras: sources
            .iter()
            .map(|(name, _)| CameraStats { name: name.clone(), ..Default::default() })
            .collect(),
        ..Default::default()
    };
    // A stop also breaks off blocking network reads and connects.
    let source_options = SourceOptions { interrupt: Some(stop.clone()), ..options.source.clone() };
    let live: Vec<bool> = sources.iter().map(|(_, video)| streams_live(video)).collect();
    let (opened, first_error) = open_files(sources, &live, &source_options, &mut stats);
    // The backend was opened (its adapter probe) while the files opened.
    let detect_in_cameras = pipeline.detects_singly()?;
    let file_fps = opened.iter().flatten().flatten().find_map(VideoSource::declared_fps);
    let period_s = 1.0 / file_fps.unwrap_or(30.0);
    let plan = CameraPlan {
        sources,
        live: &live,
        source_options: &source_options,
        options,
        detect_with: detect_in_cameras.then(|| Arc::new(pipeline.colours().clone())),
        expected_sizes: (0..sources.len()).map(|c| pipeline.image_size(c)).collect(),
        queue_depth: live_queue_depth(options, period_s),
        stop: &stop,
    };
    let mut cameras = plan.spawn(opened);
    if cameras.receivers.iter().all(Option::is_none) {
        let first = first_error.expect("at least one camera failed");
        return Err(Error::NoCamera { first: Box::new(first) });
    }
    pipeline.set_frame_period(period_s);
    // GPU sets in flight: files keep the device busy while the next set is
    // assembled; live and paced runs collect each set at once (latency).
    let depth = if options.realtime || live.contains(&true) {
        1
    } else {
        options.gpu_sets_in_flight.max(1)
    };
    pipeline.set_sets_in_flight(depth);
    let mut coordinator = Coordinator {
        assembler: FrameSetAssembler::new(sources.len(), period_s),
        stalled: vec![false; sources.len()],
        period_known: file_fps.is_some(),
        writer: SetWriter {
            sink,
            drop_counters: cameras.drop_counters.clone(),
            written: cameras.written.clone(),
            newest_track: None,
            progress: &mut progress,
            deliveries: VecDeque::new(),
        },
        cameras: &mut cameras,
        options,
        stop: &stop,
        stats: &mut stats,
        stopping: None,
    };
    let result = coordinator.run(pipeline);
    let stopping = coordinator.stopping;
    stats.stopped = stop.load(Ordering::Relaxed);
    stop.store(true, Ordering::Relaxed);
    cameras.join(sources, stopping.unwrap_or_else(Instant::now) + CAMERA_STOP_GRACE);
    for (camera, counter) in cameras.drop_counters.iter().enumerate() {
        stats.cameras[camera].dropped = counter.load(Ordering::Relaxed);
    }
    stats.wall_s = started.elapsed().as_secs_f64();
    result.map(|()| stats)
}

/// Opens every file source (live ones connect in their own threads):
/// `Some(Some(source))` opened, `Some(None)` live, `None` failed (its end
/// recorded in `stats`), with the first failure.
fn open_files(
    sources: &[(String, String)],
    live: &[bool],
    source_options: &SourceOptions,
    stats: &mut RunStats,
) -> (Vec<Option<Option<VideoSource>>>, Option<Error>) {
    // Files are opened first, so that paced (realtime) cameras share one
    // clock origin and frames of one timestamp are released together. A
    // live source (URL, device) connects in its own thread, so that one
    // that is slow to answer or not up yet holds up nobody.
    let mut first_error = None;
    let opened = sources
        .iter()
        .enumerate()
        .map(|(camera, (name, video))| {
            if live[camera] {
                return Some(None);
            }
            match VideoSource::open(name, video, source_options) {
                Ok(source) => Some(Some(source)),
                Err(e) => {
                    tracing::error!("{e}");
                    stats.cameras[camera].end = CameraEnd::Failed(e.to_string());
                    first_error.get_or_insert(e);
                    None
                }
            }
        })
        .collect();
    (opened, first_error)
}

/// A live camera's queue holds a stall bound's worth of frames (at 30 fps
/// or the files' rate, at most MAX_LIVE_QUEUE_DEPTH), so that waiting for
/// a stalled neighbour drops nothing; it drops only when tracking falls
/// behind for longer, which bounds latency to about the stall bound.
fn live_queue_depth(options: &RunOptions, period_s: f64) -> usize {
    ((options.stall_timeout.as_secs_f64() / period_s.min(1.0 / 30.0)).ceil() as usize + 1)
        .clamp(options.queue_depth, MAX_LIVE_QUEUE_DEPTH.max(options.queue_depth))
}

/// What every camera thread of a run shares.
struct CameraPlan<'a> {
    sources: &'a [(String, String)],
    live: &'a [bool],
    source_options: &'a SourceOptions,
    options: &'a RunOptions,
    /// Detect in the camera threads with this table (a backend that
    /// detects frames singly), or hand frames on.
    detect_with: Option<Arc<ColourTable>>,
    expected_sizes: Vec<Option<(u32, u32)>>,
    queue_depth: usize,
    stop: &'a Arc<AtomicBool>,
}

/// The camera threads of a run and what the coordinator reads of them.
struct CameraThreads {
    receivers: Vec<Option<Receiver<CameraMessage>>>,
    handles: Vec<(usize, std::thread::JoinHandle<()>)>,
    /// Live drops, counted by the camera threads, read for progress.
    drop_counters: Vec<Arc<AtomicU64>>,
    /// Where live cameras post their declared frame rates on connecting.
    live_fps: Vec<Arc<AtomicU64>>,
    written: Arc<WrittenUpTo>,
}

impl CameraPlan<'_> {
    /// Starts a thread per opened (or live) camera.
    fn spawn(&self, opened: Vec<Option<Option<VideoSource>>>) -> CameraThreads {
        let count = self.sources.len();
        let mut threads = CameraThreads {
            receivers: Vec::new(),
            handles: Vec::new(),
            drop_counters: (0..count).map(|_| Arc::default()).collect(),
            live_fps: (0..count).map(|_| Arc::default()).collect(),
            written: Arc::new(WrittenUpTo::default()),
        };
        let paced_cameras = if self.options.realtime {
            opened.iter().zip(self.live).filter(|(s, &live)| s.is_some() && !live).count()
        } else {
            0
        };
        let pace_start = Arc::new(PaceStart::new(paced_cameras));
        let clock_origin = Instant::now();
        for (camera, source) in opened.into_iter().enumerate() {
            let Some(source) = source else {
                threads.receivers.push(None);
                continue;
            };
            let live = self.live[camera];
            let depth = if live { self.queue_depth } else { self.options.queue_depth };
            let (sender, receiver) = bounded(depth.max(1));
            let (name, video) = &self.sources[camera];
            let reopen = Reconnect {
                camera_name: name.clone(),
                source_name: video.clone(),
                options: self.source_options.clone(),
            };
            let (reconnect, replay) = match (live, self.options.loop_files) {
                (true, _) => (Some(reopen), None),
                (false, true) => (None, Some(reopen)),
                (false, false) => (None, None),
            };
            let setup = CameraSetup {
                camera,
                detect: self.detect_with.as_deref().map(|table| CpuBackend::new(table.clone(), 1)),
                expected_size: self.expected_sizes[camera],
                live,
                pacing: (self.options.realtime && !live).then(|| Pacing {
                    start: pace_start.clone(),
                    written: threads.written.clone(),
                }),
                reconnect,
                replay,
                clock_origin,
                fps_slot: threads.live_fps[camera].clone(),
            };
            let (stop, oldest) = (self.stop.clone(), receiver.clone());
            let dropped = threads.drop_counters[camera].clone();
            let handle = std::thread::Builder::new()
                .name(format!("camera-{name}"))
                .spawn(move || camera_thread(setup, source, sender, oldest, &dropped, &stop))
                .expect("spawning a camera thread");
            threads.handles.push((camera, handle));
            threads.receivers.push(Some(receiver));
        }
        threads
    }
}

impl CameraThreads {
    /// Unblocks camera threads waiting on a full queue and joins them until
    /// `grace_ends`; one still stuck then is left behind, logged.
    fn join(&mut self, sources: &[(String, String)], grace_ends: Instant) {
        self.receivers.clear();
        for (camera, handle) in self.handles.drain(..) {
            while !handle.is_finished() && Instant::now() < grace_ends {
                std::thread::sleep(Duration::from_millis(5));
            }
            if handle.is_finished() {
                let _ = handle.join();
            } else {
                tracing::warn!(
                    "camera {:?} did not stop (blocked opening or reading {}): left behind",
                    sources[camera].0,
                    redact_credentials(&sources[camera].1)
                );
            }
        }
    }
}

/// A camera's frame waiting for its set: its payload and when its decoder
/// delivered it.
struct Arrival {
    payload: Payload,
    delivered: Instant,
}

/// The caller's thread of a run: takes the cameras' frames, assembles
/// frame sets, hands them to the pipeline and writes what it tracks.
struct Coordinator<'a, P: FnMut(Progress<'_>)> {
    assembler: FrameSetAssembler<Arrival>,
    stalled: Vec<bool>,
    period_known: bool,
    writer: SetWriter<'a, P>,
    cameras: &'a mut CameraThreads,
    options: &'a RunOptions,
    stop: &'a AtomicBool,
    stats: &'a mut RunStats,
    /// When the stop came: cameras have CAMERA_STOP_GRACE from then to end.
    stopping: Option<Instant>,
}

impl<P: FnMut(Progress<'_>)> Coordinator<'_, P> {
    fn run(&mut self, pipeline: &mut Pipeline) -> Result<(), Error> {
        let mut sets_assembled = 0u64;
        loop {
            if self.options.max_frame_sets.is_some_and(|max| sets_assembled >= max) {
                self.stop.store(true, Ordering::Relaxed);
                break;
            }
            self.leave_stuck_cameras();
            self.fill_heads();
            self.learn_live_period(pipeline);
            let cameras = &self.cameras.receivers;
            let stalled = &self.stalled;
            let waits_for = |c: usize| cameras[c].is_some() && !stalled[c];
            let Some(set) = self.assembler.next_set(waits_for) else {
                if self.cameras.receivers.iter().all(Option::is_none) {
                    break;
                }
                self.wait_for_any();
                continue;
            };
            sets_assembled += 1;
            self.stats.out_of_order = self.assembler.late();
            self.submit(pipeline, set)?;
            while let Some(tracked) = pipeline.next_tracked(false)? {
                self.writer.write(self.stats, tracked)?;
            }
        }
        // Sets still in flight are tracked and written before the end.
        while let Some(tracked) = pipeline.next_tracked(true)? {
            self.writer.write(self.stats, tracked)?;
        }
        self.stats.out_of_order = self.assembler.late();
        Ok(())
    }

    /// After a stop's grace, a camera with nothing queued that has not
    /// ended is stuck where FFmpeg cannot break off: the run ends without it.
    fn leave_stuck_cameras(&mut self) {
        let stopped = self.stop.load(Ordering::Relaxed);
        if stopped && self.stopping.get_or_insert_with(Instant::now).elapsed() >= CAMERA_STOP_GRACE
        {
            for receiver in &mut self.cameras.receivers {
                if receiver.as_ref().is_some_and(Receiver::is_empty) {
                    *receiver = None;
                }
            }
        }
    }

    /// Takes a frame from every camera without one queued, waiting a
    /// bounded time for each (not at all for a stalled one).
    fn fill_heads(&mut self) {
        for camera in 0..self.cameras.receivers.len() {
            if self.assembler.has_frame(camera) {
                continue;
            }
            let Some(receiver) = &self.cameras.receivers[camera] else { continue };
            let message = if self.stalled[camera] {
                receiver.try_recv().map_err(|e| match e {
                    crossbeam_channel::TryRecvError::Empty => RecvTimeoutError::Timeout,
                    crossbeam_channel::TryRecvError::Disconnected => RecvTimeoutError::Disconnected,
                })
            } else {
                receiver.recv_timeout(self.options.stall_timeout)
            };
            let name = &self.stats.cameras[camera].name;
            match message {
                Ok(CameraMessage::Frame { t_s, payload, delivered, decode_s, detect_s }) => {
                    let camera_stats = &mut self.stats.cameras[camera];
                    camera_stats.frames += 1;
                    camera_stats.decode_s += decode_s;
                    camera_stats.detect_s += detect_s;
                    self.stalled[camera] = false;
                    self.assembler.offer(camera, t_s, Arrival { payload, delivered });
                }
                Ok(CameraMessage::End(end)) => {
                    if let Some(e) = end.error() {
                        tracing::error!("camera {name:?} ended: {e}");
                    }
                    self.stats.cameras[camera].end = end;
                    self.cameras.receivers[camera] = None;
                }
                Err(RecvTimeoutError::Timeout) => {
                    if !self.stalled[camera] && !self.stop.load(Ordering::Relaxed) {
                        tracing::warn!("camera {name:?} stalled: frame sets go on without it");
                    }
                    self.stalled[camera] = true;
                }
                Err(RecvTimeoutError::Disconnected) => self.cameras.receivers[camera] = None,
            }
        }
    }

    /// The frame period: the files' declared rate, else the first live
    /// camera's once it has connected (30 fps until then).
    fn learn_live_period(&mut self, pipeline: &mut Pipeline) {
        if self.period_known {
            return;
        }
        let fps = self
            .cameras
            .live_fps
            .iter()
            .map(|f| f64::from_bits(f.load(Ordering::Relaxed)))
            .find(|&f| f > 0.0);
        if let Some(fps) = fps {
            self.period_known = true;
            self.assembler.set_period(1.0 / fps);
            pipeline.set_frame_period(1.0 / fps);
        }
    }

    /// Nothing in hand, every live camera stalled: sleeps until one has
    /// something instead of spinning, waking now and then to see a stop.
    fn wait_for_any(&self) {
        let mut select = crossbeam_channel::Select::new();
        for receiver in self.cameras.receivers.iter().flatten() {
            select.recv(receiver);
        }
        let _ = select.ready_timeout(self.options.stall_timeout.min(STOP_POLL));
    }

    /// Hands an assembled set to the pipeline: tables detected in the
    /// camera threads, frames for the backend.
    fn submit(&mut self, pipeline: &mut Pipeline, set: AssembledSet<Arrival>) -> Result<(), Error> {
        let mut tables = Vec::new();
        let mut frames = Vec::new();
        let mut oldest_delivery: Option<Instant> = None;
        for (camera, member) in set.members.into_iter().enumerate() {
            let Some(Arrival { payload, delivered }) = member else {
                let alive = self.cameras.receivers[camera].is_some();
                if alive || self.assembler.has_frame(camera) {
                    self.stats.cameras[camera].missed_sets += 1;
                }
                continue;
            };
            oldest_delivery = Some(oldest_delivery.map_or(delivered, |o| o.min(delivered)));
            match payload {
                Payload::Table(table) => tables.push(table),
                Payload::Frame(frame) => frames.push((camera, frame)),
            }
        }
        self.writer.deliveries.push_back((oldest_delivery, frames.iter().map(|f| f.0).collect()));
        let views: Vec<_> = frames
            .iter()
            .map(|(camera, f)| CameraFrame { camera: *camera, frame: f.as_yuv() })
            .collect();
        // The planes are on the device once this returns: the frames can go.
        pipeline.submit_set(set.t_s, tables, &views)?;
        Ok(())
    }
}

/// How paced (`realtime`) files are released.
struct Pacing {
    /// Frames are released at the common start + t.
    start: Arc<PaceStart>,
    /// How far the writer has come.
    written: Arc<WrittenUpTo>,
}

/// The start of paced files' clock: once every paced camera has decoded
/// its first frame. (Started before, many cameras opening their decoders
/// and decoding their first frames at once began 0.1 to 0.2 s behind, and
/// those first sets were the run's worst: measured, 20 cameras.)
struct PaceStart {
    cameras: Barrier,
    at: OnceLock<Instant>,
}

impl PaceStart {
    fn new(cameras: usize) -> Self {
        Self { cameras: Barrier::new(cameras.max(1)), at: OnceLock::new() }
    }
}

/// One paced camera's part in the common start: it arrives with its first
/// frame, or when it ends before one, so that the others never wait on it.
struct PaceArrival<'a> {
    start: &'a PaceStart,
    origin: Option<Instant>,
}

impl PaceArrival<'_> {
    /// The clock's start, waiting for every paced camera the first time.
    fn origin(&mut self) -> Instant {
        let start = self.start;
        *self.origin.get_or_insert_with(|| {
            start.cameras.wait();
            *start.at.get_or_init(Instant::now)
        })
    }
}

impl Drop for PaceArrival<'_> {
    fn drop(&mut self) {
        self.origin();
    }
}

/// The stream time of the last frame set written, for paced cameras to
/// wait on.
struct WrittenUpTo {
    t_s: Mutex<f64>,
    changed: Condvar,
}

impl Default for WrittenUpTo {
    fn default() -> Self {
        Self { t_s: Mutex::new(f64::NEG_INFINITY), changed: Condvar::new() }
    }
}

impl WrittenUpTo {
    fn advance(&self, t_s: f64) {
        let mut written = self.t_s.lock().unwrap_or_else(|e| e.into_inner());
        *written = written.max(t_s);
        self.changed.notify_all();
    }

    /// Waits until a set at `t_s` or later is written, or `until`.
    fn wait_for(&self, t_s: f64, until: Instant) {
        let mut written = self.t_s.lock().unwrap_or_else(|e| e.into_inner());
        while *written < t_s {
            let Some(left) = until.checked_duration_since(Instant::now()) else { return };
            written = match self.changed.wait_timeout(written, left) {
                Ok((guard, _)) => guard,
                Err(poisoned) => poisoned.into_inner().0,
            };
        }
    }
}

/// The most frames a live camera's queue holds (each may be a decoded
/// frame on the GPU backend): about 2 s at 30 fps.
const MAX_LIVE_QUEUE_DEPTH: usize = 64;

/// The runner's last stage: writes each tracked set's lines and counts.
struct SetWriter<'a, P: FnMut(Progress<'_>)> {
    sink: &'a mut PoseWriter,
    drop_counters: Vec<Arc<AtomicU64>>,
    written: Arc<WrittenUpTo>,
    newest_track: Option<u64>,
    progress: &'a mut P,
    /// Per set submitted and not yet written, in order: its oldest frame's
    /// delivery and the cameras whose frames the backend detects.
    deliveries: VecDeque<(Option<Instant>, Vec<usize>)>,
}

impl<P: FnMut(Progress<'_>)> SetWriter<'_, P> {
    /// Writes one tracked set's lines, flushed, and reports progress.
    fn write(&mut self, stats: &mut RunStats, tracked: TrackedSet) -> Result<(), Error> {
        let (oldest_delivery, detected) = self.deliveries.pop_front().unwrap_or_default();
        let per_camera_s = tracked.detect_s / detected.len().max(1) as f64;
        for camera in detected {
            stats.cameras[camera].detect_s += per_camera_s;
        }
        stats.track_s += tracked.track_s;
        let write_span = tracing::info_span!("write", lines = tracked.lines.len()).entered();
        self.sink.write_frame_set(&tracked.lines)?;
        self.written.advance(tracked.t_s);
        drop(write_span);
        let latency = oldest_delivery.map(|d| d.elapsed());
        if let Some(latency) = latency {
            stats.latency.record(latency);
        }
        // Track numbers rise and are never reused, and lines come in
        // ascending number: a number above the newest seen is a new track.
        // (Counted, not remembered: memory stays flat however many tracks.)
        for line in &tracked.lines {
            if self.newest_track.is_none_or(|newest| line.track > newest) {
                self.newest_track = Some(line.track);
                stats.tracks += 1;
            }
        }
        stats.pose_lines += tracked.lines.len() as u64;
        stats.frame_sets += 1;
        for (camera, counter) in self.drop_counters.iter().enumerate() {
            stats.cameras[camera].dropped = counter.load(Ordering::Relaxed);
        }
        (self.progress)(Progress {
            frame_sets: stats.frame_sets,
            t_s: tracked.t_s,
            cameras: &stats.cameras,
            latency_s: latency.map(|l| l.as_secs_f64()),
        });
        Ok(())
    }
}

/// How a camera thread works.
struct CameraSetup {
    camera: usize,
    /// Detect in this thread (a backend that detects singly), or hand
    /// frames on.
    detect: Option<CpuBackend>,
    /// The size its calibration is for; a frame of another size ends the camera.
    expected_size: Option<(u32, u32)>,
    live: bool,
    /// Release frames at origin + t (realtime file playback).
    pacing: Option<Pacing>,
    /// For live sources: how to connect again after a failure or an end.
    reconnect: Option<Reconnect>,
    /// For files played in a loop: how to open them again at their end.
    replay: Option<Reconnect>,
    /// The run's clock origin: live frames are stamped on this clock
    /// ([`LiveClock`]).
    clock_origin: Instant,
    /// Where a live camera posts its declared frame rate (f64 bits) on
    /// connecting.
    fps_slot: Arc<AtomicU64>,
}

/// What a live camera needs to connect again.
struct Reconnect {
    camera_name: String,
    source_name: String,
    options: SourceOptions,
}

/// Stamps a live source's frames on the run's clock, so that time runs on
/// across reconnections and between cameras whose streams began at
/// different times: t = offset + PTS, where the offset is the smallest
/// (arrival - PTS) seen since the connection, allowed to creep up by
/// [`LiveClock::DRIFT`] so that a camera clock slower than ours is
/// followed. Stamps are never after their frame's arrival and never go
/// back.
///
/// The frames that arrive in a burst right after connecting (buffered
/// while FFmpeg probed the stream) are stale and would be stamped
/// together: they are refused (`None`, counted as dropped by the caller)
/// until one arrives at least half a frame period after the one before,
/// or [`LiveClock::CATCH_UP_S`] of stream time has gone by (a stream
/// that is read faster than real time, such as a recording behind a URL).
/// A frame more than [`LiveClock::REANCHOR_S`] later than the offset
/// predicts (the camera's PTS jumped back) re-anchors the offset.
#[derive(Debug)]
struct LiveClock {
    period_s: f64,
    /// (offset, arrival it was last updated at), seconds of the run clock.
    offset: Option<(f64, f64)>,
    /// Until caught up: the arrival of the last frame and the first PTS.
    catching_up: Option<(Option<f64>, Option<f64>)>,
}

impl LiveClock {
    /// How fast the offset may rise: 1 ms per second (1000 ppm).
    const DRIFT: f64 = 1e-3;
    /// Stream time after which frames are taken even if still in a burst.
    const CATCH_UP_S: f64 = 1.0;
    /// Lateness beyond which the offset is taken afresh, seconds.
    const REANCHOR_S: f64 = 1.0;

    /// A clock for a fresh connection to a stream of `period_s` frames.
    fn new(period_s: f64) -> Self {
        Self { period_s, offset: None, catching_up: Some((None, None)) }
    }

    /// The run-clock time of a frame with stream time `pts_s` that arrived
    /// at `arrival_s`; `None` for a stale frame of the connection's burst.
    fn stamp(&mut self, arrival_s: f64, pts_s: f64) -> Option<f64> {
        if let Some((last_arrival, first_pts)) = &mut self.catching_up {
            let first_pts = *first_pts.get_or_insert(pts_s);
            let gap = last_arrival.replace(arrival_s).map(|last| arrival_s - last);
            let caught_up = gap.is_some_and(|gap| gap >= 0.5 * self.period_s)
                || pts_s - first_pts >= Self::CATCH_UP_S;
            if !caught_up {
                return None;
            }
            self.catching_up = None;
        }
        let candidate = arrival_s - pts_s;
        let offset = match self.offset {
            Some((offset, then)) => {
                let crept = offset + Self::DRIFT * (arrival_s - then);
                if candidate > crept + Self::REANCHOR_S {
                    candidate
                } else {
                    crept.min(candidate)
                }
            }
            None => candidate,
        };
        self.offset = Some((offset, arrival_s));
        Some(offset + pts_s)
    }
}

/// First and longest wait between connection attempts of a live source.
const RECONNECT_BACKOFF: (Duration, Duration) =
    (Duration::from_millis(250), Duration::from_secs(8));

/// Connects `reconnect`'s source after `wait`, then waiting
/// RECONNECT_BACKOFF between tries (doubling), until it opens or a stop;
/// `None` on a stop. The first failure is a warning, later ones debug.
fn connect(reconnect: &Reconnect, mut wait: Duration, stop: &AtomicBool) -> Option<VideoSource> {
    let mut tries = 0;
    loop {
        let started = Instant::now();
        while started.elapsed() < wait {
            if stop.load(Ordering::Relaxed) {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        match VideoSource::open(&reconnect.camera_name, &reconnect.source_name, &reconnect.options)
        {
            Ok(source) => {
                tracing::info!(
                    "camera {:?}: connected to {}",
                    reconnect.camera_name,
                    redact_credentials(&reconnect.source_name)
                );
                return Some(source);
            }
            Err(_) if stop.load(Ordering::Relaxed) => return None,
            Err(e) => {
                let next = (wait * 2).clamp(RECONNECT_BACKOFF.0, RECONNECT_BACKOFF.1);
                if tries == 0 {
                    tracing::warn!("{e}; retrying, next try in {next:?}");
                } else {
                    tracing::debug!("{e}; next try in {next:?}");
                }
                wait = next;
            }
        }
        tries += 1;
    }
}

/// Decodes and detects one camera until its stream ends or a stop,
/// counting live frames dropped under overload in `dropped`.
fn camera_thread(
    setup: CameraSetup,
    source: Option<VideoSource>,
    sender: Sender<CameraMessage>,
    oldest: Receiver<CameraMessage>,
    dropped: &AtomicU64,
    stop: &AtomicBool,
) {
    let CameraSetup {
        camera,
        detect: mut detector,
        expected_size,
        live,
        pacing,
        reconnect,
        replay,
        clock_origin,
        fps_slot,
    } = setup;
    // Posts the declared frame rate and gives the connection its clock.
    let connected = |source: &VideoSource| {
        let fps = source.declared_fps();
        if let Some(fps) = fps {
            fps_slot.store(fps.to_bits(), Ordering::Relaxed);
        }
        LiveClock::new(1.0 / fps.unwrap_or(30.0))
    };
    let mut source = match (source, &reconnect) {
        (Some(source), _) => source,
        (None, Some(reconnect)) => match connect(reconnect, Duration::ZERO, stop) {
            Some(source) => source,
            None => return,
        },
        (None, None) => return,
    };
    let mut pace_arrival = pacing.as_ref().map(|p| PaceArrival { start: &p.start, origin: None });
    let mut live_clock = connected(&source);
    let frame_period_s = 1.0 / source.declared_fps().unwrap_or(30.0);
    let mut first_size = None;
    // Files in a loop: the offset of this pass's times, the last time sent.
    let mut replay_offset_s = 0.0;
    let mut last_file_t_s: Option<f64> = None;
    let end = loop {
        if stop.load(Ordering::Relaxed) {
            break CameraEnd::Stopped;
        }
        let decode_started = Instant::now();
        let decode_span = tracing::info_span!("decode", camera).entered();
        let next = source.next_frame();
        drop(decode_span);
        let frame = match (next, &reconnect) {
            (Ok(Some(frame)), _) => frame,
            // A live source that ends or breaks is connected again.
            (ended_or_failed, Some(reconnect)) => {
                if stop.load(Ordering::Relaxed) {
                    break CameraEnd::Stopped;
                }
                let why = match ended_or_failed {
                    Err(e) => e.to_string(),
                    _ => format!("{} ended", redact_credentials(&reconnect.source_name)),
                };
                tracing::warn!("camera {:?}: {why}; reconnecting", reconnect.camera_name);
                match connect(reconnect, RECONNECT_BACKOFF.0, stop) {
                    Some(again) => {
                        source = again;
                        live_clock = connected(&source);
                        continue;
                    }
                    None => break CameraEnd::Stopped,
                }
            }
            (Ok(None), None) => match &replay {
                // In a loop: the file starts over, its times running on.
                Some(replay) => match VideoSource::open(
                    &replay.camera_name,
                    &replay.source_name,
                    &replay.options,
                ) {
                    Ok(again) => {
                        replay_offset_s = last_file_t_s.map_or(0.0, |t| t + frame_period_s);
                        source = again;
                        continue;
                    }
                    Err(e) => break CameraEnd::Failed(e.to_string()),
                },
                None => break CameraEnd::EndOfStream,
            },
            (Err(e), None) => break CameraEnd::Failed(e.to_string()),
        };
        let size = frame.size();
        let (expected, said_by) = match expected_size {
            Some(expected) => (expected, "its camera_info says"),
            // Without camera_info the first frame fixes the size.
            None => (*first_size.get_or_insert(size), "its first frame was"),
        };
        if size != expected {
            break CameraEnd::Failed(format!(
                "frame {} is {}x{}, {said_by} {}x{}: resolution changed, the calibration does not apply",
                frame.index, size.0, size.1, expected.0, expected.1
            ));
        }
        let file_t_s = frame.t_s + replay_offset_s;
        if let Some(arrival) = &mut pace_arrival {
            let origin = arrival.origin();
            let due = Duration::from_secs_f64(file_t_s.max(0.0));
            if let Some(wait) = due.checked_sub(origin.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let delivered = Instant::now();
        let decode_s = (delivered - decode_started).as_secs_f64();
        let t_s = if live {
            match live_clock.stamp((delivered - clock_origin).as_secs_f64(), frame.t_s) {
                Some(t_s) => t_s,
                None => {
                    // Stale: buffered before the stream caught up.
                    dropped.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
            }
        } else {
            *last_file_t_s.insert(file_t_s)
        };
        let detect_span = tracing::info_span!("detect", camera, frame = frame.index).entered();
        if let Err(e) = frame.as_yuv().validate() {
            break CameraEnd::Failed(format!("frame {}: {e}", frame.index));
        }
        let payload = match &mut detector {
            Some(detector) => Payload::Table(detector.detect_frame(camera, &frame.as_yuv())),
            None => Payload::Frame(frame),
        };
        drop(detect_span);
        let detect_s = delivered.elapsed().as_secs_f64();
        let mut message = CameraMessage::Frame { t_s, payload, delivered, decode_s, detect_s };
        if live {
            // Overload: make room by dropping the oldest queued table.
            loop {
                match sender.try_send(message) {
                    Ok(()) => break,
                    Err(TrySendError::Full(back)) => {
                        if oldest.try_recv().is_ok() {
                            dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        message = back;
                    }
                    Err(TrySendError::Disconnected(_)) => return,
                }
            }
        } else {
            // Files: backpressure, but wake up now and then to see a stop.
            loop {
                match sender.send_timeout(message, Duration::from_millis(100)) {
                    Ok(()) => break,
                    Err(crossbeam_channel::SendTimeoutError::Timeout(back)) => {
                        if stop.load(Ordering::Relaxed) {
                            return;
                        }
                        message = back;
                    }
                    Err(crossbeam_channel::SendTimeoutError::Disconnected(_)) => return,
                }
            }
            if let (Some(pacing), Some(arrival)) = (&pacing, &mut pace_arrival) {
                // Paced: the next frame is decoded once this frame's set is
                // written (at most half a frame period after it was due),
                // so that decoding does not take the cores from the
                // detection and tracking of the frames just due (measured:
                // p50 latency 15 -> 4 ms at 12 cameras, 24 -> 5 ms at 20).
                let half_period = Duration::from_secs_f64(0.5 * frame_period_s);
                let due = arrival.origin() + Duration::from_secs_f64(t_s.max(0.0));
                pacing.written.wait_for(t_s - 0.5 * frame_period_s, due + half_period);
            }
        }
    };
    let _ = sender.send_timeout(CameraMessage::End(end), Duration::from_millis(500));
}

#[cfg(test)]
mod tests {
    use super::{LatencyHistogram, LiveClock};

    #[test]
    fn latency_percentiles_hold_to_a_tenth_of_a_percent() {
        let mut histogram = LatencyHistogram::default();
        assert_eq!(histogram.percentile_s(50.0), None);
        // 1 to 100 000 us, each once, twice over.
        for round in 0..2 {
            for us in 1..=100_000u64 {
                histogram.record(std::time::Duration::from_micros(us));
            }
            assert_eq!(histogram.len(), 100_000 * (round + 1));
        }
        for (p, want_s) in [(50.0, 0.05), (99.0, 0.099), (100.0, 0.1)] {
            let got = histogram.percentile_s(p).unwrap();
            assert!((got - want_s).abs() <= 1e-3 * want_s, "p{p}: {got} vs {want_s}");
        }
        // Beyond an hour counts as an hour, not an error.
        histogram.record(std::time::Duration::from_secs(7200));
        assert!((histogram.percentile_s(100.0).unwrap() - 3600.0).abs() < 4.0);
        histogram.clear();
        assert!(histogram.is_empty());
    }

    #[test]
    fn live_stamps_skip_the_connection_burst_then_follow_capture_and_never_go_back() {
        let mut clock = LiveClock::new(0.1);
        // 10 frames at 10 fps buffered while probing arrive within 1 ms at
        // 2 s; then the stream runs steadily with 5 ms of delay.
        let burst: Vec<_> =
            (0..10).map(|k| clock.stamp(2.0 + 1e-4 * k as f64, 0.1 * k as f64)).collect();
        assert!(burst.iter().all(Option::is_none), "{burst:?}");
        let stamps: Vec<f64> = (10..40)
            .map(|k| clock.stamp(1.005 + 0.1 * k as f64, 0.1 * k as f64).unwrap())
            .collect();
        assert!(stamps.windows(2).all(|w| w[0] < w[1]), "{stamps:?}");
        // Caught up: stamps are the capture times on the run clock.
        for (k, t) in (10..).zip(&stamps) {
            assert!((t - (1.005 + 0.1 * k as f64)).abs() < 1e-9, "frame {k}: {t}");
        }
    }

    #[test]
    fn a_stream_read_faster_than_real_time_is_taken_after_a_second_of_it() {
        let mut clock = LiveClock::new(1.0 / 30.0);
        let stamps: Vec<_> =
            (0..90).map(|k| clock.stamp(0.5 + 1e-3 * k as f64, k as f64 / 30.0)).collect();
        assert!(stamps[..30].iter().all(Option::is_none));
        assert!(stamps[30..].iter().all(Option::is_some));
    }

    #[test]
    fn live_stamps_are_never_after_arrival_and_follow_a_slow_camera_clock() {
        let mut clock = LiveClock::new(1.0 / 30.0);
        // The camera's clock runs 500 ppm slow against ours, for an hour.
        let mut last = f64::NEG_INFINITY;
        for k in 0..108_000 {
            let arrival = 0.02 + k as f64 / 30.0;
            let pts = arrival * (1.0 - 500e-6);
            let Some(t) = clock.stamp(arrival, pts) else { continue };
            assert!(t <= arrival + 1e-9 && t > last, "frame {k}: {t} vs {arrival}");
            last = t;
        }
        // Followed within the drift allowance's frame step, not 1.8 s behind.
        assert!((107_999.0 / 30.0 + 0.02) - last < 0.01, "{last}");
    }

    #[test]
    fn a_camera_whose_pts_jumps_back_is_re_anchored_not_left_behind() {
        let mut clock = LiveClock::new(0.1);
        let mut stamps = Vec::new();
        for k in 0..100 {
            // At frame 50 the camera restarts its PTS from 0 (10 s back).
            let pts = if k < 50 { 5.0 + 0.1 * k as f64 } else { 0.1 * (k - 50) as f64 };
            let arrival = 1.0 + 0.1 * k as f64;
            stamps.extend(clock.stamp(arrival, pts).map(|t| (arrival, t)));
        }
        assert!(stamps.windows(2).all(|w| w[0].1 < w[1].1));
        let (arrival, t) = *stamps.last().unwrap();
        assert!(arrival - t < 0.01, "{t} at {arrival}: left behind");
    }
}
